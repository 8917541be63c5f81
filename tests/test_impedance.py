"""Damping by double diagonalisation, stiffness ellipsoids and the drilling stiffness profile."""

from __future__ import annotations

import numpy as np
import pytest

from rpdmp.impedance import (
    damping_from_stiffness,
    drilling_stiffness_profile,
    fit_circle,
    stiffness_ellipsoid,
    wheel_angle,
)
from rpdmp.manifolds import SPD
from rpdmp.rotations import matrix_from_quaternion

#: relative spread of a repeated (defective) eigenvalue computed by LAPACK, ~ sqrt(eps)
DEFECTIVE_EIG_TOL = 1e-6


def random_stiffness(rng: np.random.Generator, shape: tuple[int, ...], m: int = 3) -> np.ndarray:
    """SPD matrices with eigenvalues between 100 and 3000 N/m and random axes."""
    lam = rng.uniform(100.0, 3000.0, (*shape, m))
    q, _ = np.linalg.qr(rng.standard_normal((*shape, m, m)))
    return (q * lam[..., None, :]) @ np.swapaxes(q, -1, -2)


def closed_loop_eigs(k: np.ndarray, d: np.ndarray, mass: np.ndarray) -> np.ndarray:
    """Eigenvalues of x'' = -M^-1 (K x + D x')."""
    m = k.shape[-1]
    minv = np.linalg.inv(mass)
    a = np.zeros((2 * m, 2 * m))
    a[:m, m:] = np.eye(m)
    a[m:, :m] = -minv @ k
    a[m:, m:] = -minv @ d
    return np.linalg.eigvals(a)


def modal_frequencies(k: np.ndarray, mass: np.ndarray) -> np.ndarray:
    """Undamped natural frequencies sqrt(eig(M^-1 K)), sorted."""
    return np.sort(np.sqrt(np.real(np.linalg.eigvals(np.linalg.solve(mass, k)))))


@pytest.mark.parametrize("with_mass", [False, True])
def test_damping_is_critical_for_every_mode(with_mass: bool) -> None:
    rng = np.random.default_rng(0)
    for _ in range(5):
        k = random_stiffness(rng, ())
        mass = SPD(3).random_point(rng) + np.eye(3) if with_mass else np.eye(3)
        d = damping_from_stiffness(k, mass if with_mass else None)
        eig = closed_loop_eigs(k, d, mass)
        wn = modal_frequencies(k, mass)
        # Critical damping: every eigenvalue is real, each mode gives -wn twice.
        assert np.all(np.abs(eig.imag) < DEFECTIVE_EIG_TOL * wn.max())
        expected = np.sort(np.repeat(-wn, 2))
        np.testing.assert_allclose(np.sort(eig.real), expected, rtol=DEFECTIVE_EIG_TOL)


@pytest.mark.parametrize("zeta", [0.2, 0.7, 1.5])
def test_damping_ratio_matches_zeta(zeta: float) -> None:
    rng = np.random.default_rng(1)
    k = random_stiffness(rng, ())
    mass = np.diag([2.0, 3.0, 0.5])
    d = damping_from_stiffness(k, np.array([2.0, 3.0, 0.5]), zeta=zeta)
    np.testing.assert_allclose(d, damping_from_stiffness(k, mass, zeta=zeta), rtol=1e-10)
    eig = closed_loop_eigs(k, d, mass)
    wn = modal_frequencies(k, mass)
    if zeta < 1:
        # Complex pairs -zeta wn +- i wn sqrt(1 - zeta^2): damping ratio -Re/|lambda| = zeta.
        np.testing.assert_allclose(-eig.real / np.abs(eig), zeta, rtol=1e-9)
        np.testing.assert_allclose(np.sort(np.abs(eig)), np.sort(np.repeat(wn, 2)), rtol=1e-9)
    else:
        # Overdamped: real roots -wn (zeta +- sqrt(zeta^2 - 1)) for each mode.
        assert np.all(np.abs(eig.imag) < 1e-9 * wn.max())
        root = np.sqrt(zeta**2 - 1.0)
        expected = np.concatenate([-wn * (zeta - root), -wn * (zeta + root)])
        np.testing.assert_allclose(np.sort(eig.real), np.sort(expected), rtol=1e-8)


def test_damping_unit_mass_formula_and_batches() -> None:
    rng = np.random.default_rng(2)
    k = random_stiffness(rng, (4, 5))
    d = damping_from_stiffness(k)
    assert d.shape == (4, 5, 3, 3)
    lam, v = np.linalg.eigh(k[2, 3])
    np.testing.assert_allclose(d[2, 3], v @ np.diag(2.0 * np.sqrt(lam)) @ v.T, rtol=1e-10)
    # D commutes with K and D^2 = 4 K when zeta = 1 and M = I.
    np.testing.assert_allclose(d @ d, 4.0 * k, rtol=1e-9, atol=1e-9)
    # A batch of inertia matrices broadcasts against a single stiffness.
    masses = SPD(3).random_point(rng, 6) + np.eye(3)
    db = damping_from_stiffness(k[0, 0], masses)
    assert db.shape == (6, 3, 3)
    np.testing.assert_allclose(db[4], damping_from_stiffness(k[0, 0], masses[4]), rtol=1e-12)
    # The unchecked control-loop path gives the same matrices.
    np.testing.assert_allclose(damping_from_stiffness(k, check=False), d, rtol=1e-12, atol=1e-12)
    d12 = damping_from_stiffness(k[1, 2], check=False)
    np.testing.assert_allclose(d12, d[1, 2], rtol=1e-12, atol=1e-12)
    # Zero stiffness on an axis is allowed and gives zero damping on it.
    d0 = damping_from_stiffness(np.diag([400.0, 0.0, 100.0]))
    np.testing.assert_allclose(d0, np.diag([40.0, 0.0, 20.0]), atol=1e-12)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"K": np.ones((3, 2))}, "K: expected shape"),
        ({"K": np.array([[1.0, 2.0], [0.0, 1.0]])}, "K: matrix is not symmetric"),
        ({"K": np.diag([1.0, -1.0])}, "K: matrix is not positive semi-definite"),
        ({"K": np.diag([1.0, np.nan])}, "K: contains NaN"),
        ({"K": np.eye(2), "mass": np.diag([1.0, 0.0])}, "mass: matrix is not positive definite"),
        ({"K": np.eye(2), "mass": -1.0}, "mass: masses must be finite and > 0"),
        ({"K": np.eye(2), "mass": np.eye(3)}, "mass: expected shape"),
        ({"K": np.eye(2), "zeta": -0.1}, "zeta: expected a finite number >= 0"),
    ],
)
def test_damping_refuses_bad_input(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        damping_from_stiffness(**kwargs)


def test_ellipsoid_axes_match_eigenvalues() -> None:
    rng = np.random.default_rng(3)
    k = random_stiffness(rng, (7,))
    radii, rot = stiffness_ellipsoid(k)
    np.testing.assert_allclose(np.linalg.det(rot), 1.0, rtol=1e-12)
    np.testing.assert_allclose(
        np.swapaxes(rot, -1, -2) @ rot, np.broadcast_to(np.eye(3), k.shape), atol=1e-12
    )
    # Each column is an eigenvector with its radius as eigenvalue, largest first.
    np.testing.assert_allclose(k @ rot, rot * radii[:, None, :], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(radii, np.linalg.eigvalsh(k)[:, ::-1], rtol=1e-12)
    assert np.all(np.diff(radii, axis=-1) <= 0)
    # The quaternion describes the same rotation.
    ell = stiffness_ellipsoid(k[0], scale="compliance")
    np.testing.assert_allclose(matrix_from_quaternion(ell.quaternion), ell.rotation, atol=1e-12)
    np.testing.assert_allclose(ell.radii, 1.0 / np.sqrt(radii[0]), rtol=1e-12)
    np.testing.assert_allclose(stiffness_ellipsoid(k[0], scale="sqrt").radii, np.sqrt(radii[0]))


def test_ellipsoid_of_a_diagonal_matrix_is_aligned() -> None:
    radii, rot = stiffness_ellipsoid(np.diag([100.0, 3000.0, 300.0]))
    np.testing.assert_allclose(radii, [3000.0, 300.0, 100.0])
    np.testing.assert_allclose(np.abs(rot), [[0, 0, 1], [1, 0, 0], [0, 1, 0]], atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(rot), 1.0)
    with pytest.raises(ValueError, match="scale: unknown scale 'log'"):
        stiffness_ellipsoid(np.eye(3), scale="log")  # type: ignore[arg-type]


def wheel_demo(
    n: int = 200, turns: float = 1.0, tilt: float = 0.3
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Points on a tilted wheel (radius 0.15 m) and the angle turned, with a fixed grip."""
    theta = np.linspace(0.0, 2.0 * np.pi * turns, n)
    center = np.array([0.5, 0.1, 0.3])
    ct, st = np.cos(tilt), np.sin(tilt)
    e1 = np.array([1.0, 0.0, 0.0])
    e2 = np.array([0.0, ct, st])
    axis = np.cross(e1, e2)
    phase0 = 0.4
    pos = center + 0.15 * (
        np.cos(theta + phase0)[:, None] * e1 + np.sin(theta + phase0)[:, None] * e2
    )
    quat = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    return pos, quat, theta, center, axis


def test_circle_fit_and_wheel_angle() -> None:
    pos, _, theta, center, axis = wheel_demo(turns=0.6)
    fit = fit_circle(pos)
    np.testing.assert_allclose(fit.center, center, atol=1e-9)
    np.testing.assert_allclose(fit.axis, axis, atol=1e-9)
    np.testing.assert_allclose(fit.radius, 0.15, rtol=1e-9)
    np.testing.assert_allclose(wheel_angle(pos), theta, atol=1e-9)
    # Turning the other way round is still a positive angle about the flipped estimated axis,
    # but negative about a given axis.
    np.testing.assert_allclose(wheel_angle(pos[::-1]), theta[-1] - theta[::-1], atol=1e-9)
    np.testing.assert_allclose(
        wheel_angle(pos[::-1], center=center, axis=axis), theta[::-1] - theta[-1], atol=1e-9
    )
    with pytest.raises(ValueError, match="positions: points are collinear"):
        fit_circle(np.linspace([0, 0, 0], [1, 1, 0], 10))


def test_drilling_profile_follows_the_wheel_angle() -> None:
    pos, quat, theta, _, _ = wheel_demo(turns=1.0)
    k = drilling_stiffness_profile(pos, quat, k_max=3000.0, k_min=300.0)
    assert k.shape == (len(pos), 3, 3)
    SPD(3).check_point(k, "K")
    np.testing.assert_allclose(
        np.linalg.eigvalsh(k), np.tile([300.0, 3000.0, 3000.0], (len(pos), 1)), rtol=1e-10
    )
    # Identity orientation: the compliant axis is (-sin theta, cos theta, 0) in the EE x-y plane.
    soft = np.stack([-np.sin(theta), np.cos(theta), np.zeros_like(theta)], axis=1)
    np.testing.assert_allclose(np.einsum("ti,tij,tj->t", soft, k, soft), 300.0, rtol=1e-10)
    np.testing.assert_allclose(k[0], np.diag([3000.0, 300.0, 3000.0]), atol=1e-9)


def test_drilling_profile_rotates_with_the_end_effector() -> None:
    rng = np.random.default_rng(4)
    pos, _, _, center, axis = wheel_demo(n=50)
    q = rng.standard_normal((50, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    k_world = drilling_stiffness_profile(pos, q, center=center, axis=axis)
    k_ee = drilling_stiffness_profile(
        pos, np.tile([1.0, 0, 0, 0], (50, 1)), center=center, axis=axis
    )
    r = matrix_from_quaternion(q)
    np.testing.assert_allclose(k_world, r @ k_ee @ np.swapaxes(r, 1, 2), rtol=1e-10, atol=1e-9)
    # q and -q are the same orientation.
    np.testing.assert_allclose(
        drilling_stiffness_profile(pos, -q, center=center, axis=axis), k_world, atol=1e-9
    )


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"positions": np.zeros((5, 2))}, "positions: expected shape"),
        ({"orientations": np.ones((5, 4))}, "orientations: quaternion at index 0 is not unit"),
        ({"orientations": np.ones((4, 4)) / 2}, "orientations: expected shape"),
        ({"k_min": -1.0}, "k_min: expected a finite stiffness > 0"),
        ({"k_max": float("nan")}, "k_max: expected a finite stiffness > 0"),
        ({"k_min": 4000.0}, "k_min: must not exceed k_max"),
        ({"axis": np.zeros(3)}, "axis: must be a non-zero vector"),
    ],
)
def test_drilling_profile_refuses_bad_input(kwargs: dict, match: str) -> None:
    pos, quat, *_ = wheel_demo(n=5, turns=0.5)
    args = {"positions": pos, "orientations": quat, **kwargs}
    with pytest.raises(ValueError, match=match):
        drilling_stiffness_profile(args.pop("positions"), args.pop("orientations"), **args)
