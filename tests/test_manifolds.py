"""Properties and reference values of the manifolds R^n, S^3, SO(3) and SPD(m).

Every property runs over all manifolds, several batch shapes and three kinds of samples:
``random`` (independent points), ``near`` (pairs 1e-7 apart: the Taylor branches) and ``far``
(near-antipodal quaternions, rotations by almost pi, SPD matrices with eigenvalues from 1e-3 to
1e5, Euclidean points 1e3 apart). Reference samples are built with :mod:`rpdmp.testing`, which
does not use the code under test.
"""

from __future__ import annotations

import math
from decimal import Decimal, localcontext
from typing import Any

import numpy as np
import pytest
import scipy.linalg

from rpdmp.manifolds import SO3, SPD, Euclidean, Manifold, UnitQuaternion
from rpdmp.testing import (
    assert_quaternion_equal,
    assert_rotation_matrix,
    assert_spd,
    assert_unit_quaternion,
    drilling_stiffness_cycle,
    matrix_from_quaternion,
    position_cycle,
    quaternion_distance,
    quaternion_from_rotvec,
    rotation_angle,
    smooth_quaternion_cycle,
    spd_distance,
)

Array = np.ndarray
EPS = float(np.finfo(float).eps)

MANIFOLDS: list[Manifold] = [Euclidean(3), UnitQuaternion(), SO3(), SPD(3), SPD(2)]
MANIFOLD_IDS = ["R3", "S3", "SO3", "SPD3", "SPD2"]
SHAPES: list[tuple[int, ...]] = [(), (5,), (2, 3)]
KINDS = ["random", "near", "far"]

#: tolerances of the properties, by kind of sample (declared once, see STYLE.md)
TOL = {"random": 1e-10, "near": 1e-10, "far": 1e-8}
#: SPD matrices with eigenvalues 1e-3 .. 1e5 are stored to eps * cond = 2e-8 relative precision
#: in their small eigen-directions, which bounds every affine-invariant quantity
SPREAD_TOL = 1e-6
#: tolerance of the Taylor-branch checks against 40-digit references (a few thousand ulps:
#: a two-term series at the switch point is 3e-13 off, harmless in absolute terms)
SERIES_RTOL = 1e-12
#: distance between near pairs; angular gap of the far (near-antipodal) pairs
NEAR = 1e-7
FAR_GAP = 1e-7
#: far pairs used for parallel transport, whose formula is ill-conditioned at the antipode
TRANSPORT_FAR_GAP = 1e-3


def tol(m: Manifold, kind: str) -> float:
    return SPREAD_TOL if kind == "far" and isinstance(m, SPD) else TOL[kind]


def transport_tol(m: Manifold, kind: str) -> float:
    # the ambient SPD transport multiplies by S^1/2 and S^-1/2: one more factor of the spread
    return (
        10 * SPREAD_TOL
        if kind == "far" and isinstance(m, SPD)
        else 1e-10
        if kind != "far"
        else 1e-8
    )


manifolds = pytest.mark.parametrize("m", MANIFOLDS, ids=MANIFOLD_IDS)
shapes = pytest.mark.parametrize("shape", SHAPES, ids=lambda s: "x".join(map(str, s)) or "single")
kinds = pytest.mark.parametrize("kind", KINDS)


# ---------------------------------------------------------------------- sample generators
def _rng(*key: Any) -> np.random.Generator:
    """A generator seeded from the test's parameters (deterministic, distinct per case)."""
    # hash() of a str is salted per process; a weighted sum of code points is stable
    seed = sum((i + 1) * ord(ch) for i, ch in enumerate(repr(key))) % (2**32)
    return np.random.default_rng(seed)


def _unit(v: Array) -> Array:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _orthogonal(rng: np.random.Generator, shape: tuple[int, ...], m: int) -> Array:
    q, r = np.linalg.qr(rng.standard_normal((*shape, m, m)))
    return q * np.sign(np.diagonal(r, axis1=-2, axis2=-1))[..., None, :]


def _spd(rng: np.random.Generator, shape: tuple[int, ...], m: int, log_eigs: Array) -> Array:
    v = _orthogonal(rng, shape, m)
    s = (v * np.exp(log_eigs)[..., None, :]) @ np.swapaxes(v, -1, -2)
    return 0.5 * (s + np.swapaxes(s, -1, -2))


def _rotation(
    rng: np.random.Generator, shape: tuple[int, ...], angle: float | None = None
) -> Array:
    if angle is None:
        return matrix_from_quaternion(_unit(rng.standard_normal((*shape, 4))))
    axis = _unit(rng.standard_normal((*shape, 3)))
    return matrix_from_quaternion(quaternion_from_rotvec(angle * axis))


def random_points(m: Manifold, rng: np.random.Generator, shape: tuple[int, ...]) -> Array:
    if isinstance(m, Euclidean):
        return rng.standard_normal((*shape, m.n))
    if isinstance(m, UnitQuaternion):
        return _unit(rng.standard_normal((*shape, 4)))
    if isinstance(m, SO3):
        return _rotation(rng, shape)
    assert isinstance(m, SPD)
    return _spd(rng, shape, m.m, rng.normal(0.0, 1.0, (*shape, m.m)))


def spread_spd(rng: np.random.Generator, shape: tuple[int, ...], m: int) -> Array:
    """SPD matrices whose eigenvalues span 1e-3 .. 1e5 (random eigenvectors)."""
    log_eigs = np.broadcast_to(np.log(np.logspace(-3.0, 5.0, m)), (*shape, m))
    return _spd(rng, shape, m, log_eigs)


def spread_spd_pair(
    rng: np.random.Generator, shape: tuple[int, ...], m: int
) -> tuple[Array, Array]:
    """A spread SPD matrix S and S^1/2 W S^1/2 with W a random SPD matrix of moderate spread.

    Two independent spread matrices would be 1e16 apart in condition number (beyond float64);
    this pair is a unit or so apart in the affine-invariant metric, like consecutive stiffness
    samples at very different scales.
    """
    v = _orthogonal(rng, shape, m)
    lam = np.broadcast_to(np.logspace(-3.0, 5.0, m), (*shape, m))
    s = (v * lam[..., None, :]) @ np.swapaxes(v, -1, -2)
    half = (v * np.sqrt(lam)[..., None, :]) @ np.swapaxes(v, -1, -2)
    w = _spd(rng, shape, m, rng.normal(0.0, 0.7, (*shape, m)))
    p = half @ w @ half
    return s, 0.5 * (p + np.swapaxes(p, -1, -2))


def pair(
    m: Manifold, rng: np.random.Generator, shape: tuple[int, ...], kind: str, gap: float = FAR_GAP
) -> tuple[Array, Array]:
    """(base, point) pairs of the given kind."""
    if kind == "far" and isinstance(m, SPD):
        return spread_spd_pair(rng, shape, m.m)
    base = random_points(m, rng, shape)
    if kind == "random":
        return base, random_points(m, rng, shape)
    eps = NEAR if kind == "near" else gap
    if isinstance(m, Euclidean):
        step = (
            1e3 * rng.standard_normal(base.shape)
            if kind == "far"
            else eps * rng.standard_normal(base.shape)
        )
        return base, base + step
    if isinstance(m, UnitQuaternion):
        anchor = base if kind == "near" else -base
        return base, _unit(anchor + eps * rng.standard_normal(base.shape))
    if isinstance(m, SO3):
        angle = eps if kind == "near" else math.pi - eps
        return base, _rotation(rng, shape, angle) @ base
    assert isinstance(m, SPD)
    noise = rng.standard_normal(base.shape)
    return base, base + eps * (noise + np.swapaxes(noise, -1, -2))


def injectivity_coords_norm(m: Manifold) -> float:
    """Largest coordinate norm for which Log(Exp(v)) = v (coordinates of the shortest geodesic)."""
    if isinstance(m, UnitQuaternion):
        return 2.0 * math.pi  # coords are omega = 2 x (S^3 tangent vector), S^3 radius pi
    if isinstance(m, SO3):
        return math.pi
    return 3.0


def random_coords(
    m: Manifold, rng: np.random.Generator, shape: tuple[int, ...], kind: str
) -> Array:
    direction = _unit(rng.standard_normal((*shape, m.dim)))
    limit = injectivity_coords_norm(m)
    if kind == "near":
        norm = np.full((*shape, 1), NEAR)
    elif kind == "far":
        norm = np.full((*shape, 1), 0.98 * limit)
    else:
        norm = rng.uniform(0.0, 0.9 * limit, (*shape, 1))
    return norm * direction


# ---------------------------------------------------------------------- comparisons
def assert_points_close(m: Manifold, actual: Array, desired: Array, tol: float) -> None:
    assert actual.shape == desired.shape
    if isinstance(m, SPD):
        # a matrix of condition number k is itself only known to about eps * k
        bound = tol + 100 * EPS * np.linalg.cond(desired)
        d = spd_distance(actual, desired)
        assert np.all(d <= bound), f"affine-invariant distance {d.max():.3g}"
    elif isinstance(m, Euclidean):
        np.testing.assert_allclose(actual, desired, rtol=tol, atol=tol)
    else:
        np.testing.assert_allclose(actual, desired, rtol=0.0, atol=tol)


def assert_tangent_close(
    m: Manifold, actual: Array, desired: Array, base: Array, tol: float
) -> None:
    assert actual.shape == desired.shape
    err = m.norm(actual - desired, base)
    size = m.norm(desired, base)
    assert np.all(err <= tol * (1.0 + size)), f"max tangent error {np.max(err):.3g}"


def assert_in_tangent_space(m: Manifold, vec: Array, base: Array, tol: float) -> None:
    """The ambient vector is tangent at ``base``."""
    if isinstance(m, UnitQuaternion):
        np.testing.assert_allclose(
            np.sum(vec * base, axis=-1), 0.0, atol=tol * (1 + np.abs(vec).max())
        )
    elif isinstance(m, SO3):
        w = vec @ np.swapaxes(base, -1, -2)
        np.testing.assert_allclose(w, -np.swapaxes(w, -1, -2), atol=tol * (1 + np.abs(w).max()))
    elif isinstance(m, SPD):
        scale = np.abs(vec).max(axis=(-1, -2), keepdims=True)
        np.testing.assert_allclose(vec / scale, np.swapaxes(vec, -1, -2) / scale, atol=tol)
    assert vec.shape == base.shape


# ---------------------------------------------------------------------- basic properties
@manifolds
@shapes
def test_random_point_is_valid_with_requested_shape(m: Manifold, shape: tuple[int, ...]) -> None:
    pts = m.random_point(np.random.default_rng(0), shape if shape else None)
    assert pts.shape == (*shape, *m.point_shape)
    np.testing.assert_array_equal(m.check_point(pts).shape, pts.shape)
    if isinstance(m, UnitQuaternion):
        assert_unit_quaternion(pts)
    elif isinstance(m, SO3):
        assert_rotation_matrix(pts)
    elif isinstance(m, SPD):
        assert_spd(pts)


@manifolds
@shapes
@kinds
def test_exp_of_log_is_identity(m: Manifold, shape: tuple[int, ...], kind: str) -> None:
    base, point = pair(m, _rng("exp-log", m, shape, kind), shape, kind)
    v = m.log(point, base)
    assert v.shape == point.shape
    assert_points_close(m, m.exp(v, base), point, tol(m, kind))
    assert_points_close(m, m.exp_coords(m.log_coords(point, base), base), point, tol(m, kind))


@manifolds
@shapes
@kinds
def test_log_of_exp_is_identity(m: Manifold, shape: tuple[int, ...], kind: str) -> None:
    rng = _rng("log-exp", m, shape, kind)
    base = random_points(m, rng, shape)
    c = random_coords(m, rng, shape, kind)
    v = m.from_coords(c, base)
    assert_tangent_close(m, m.log(m.exp(v, base), base), v, base, tol(m, kind))
    np.testing.assert_allclose(
        m.log_coords(m.exp_coords(c, base), base),
        c,
        rtol=0.0,
        atol=tol(m, kind) * (1 + np.abs(c).max()),
    )


@manifolds
@shapes
@kinds
def test_coords_round_trip_and_norm(m: Manifold, shape: tuple[int, ...], kind: str) -> None:
    rng = _rng("coords", m, shape, kind)
    base = (
        random_points(m, rng, shape)
        if kind != "far" or not isinstance(m, SPD)
        else spread_spd(rng, shape, m.m)
    )
    c = random_coords(m, rng, shape, "random")
    v = m.from_coords(c, base)
    assert v.shape == base.shape
    assert_in_tangent_space(m, v, base, 1e-12)
    np.testing.assert_allclose(
        m.to_coords(v, base), c, rtol=0.0, atol=tol(m, kind) * (1 + np.abs(c).max())
    )
    np.testing.assert_allclose(
        m.norm(v, base), m.coords_norm_scale() * np.linalg.norm(c, axis=-1), rtol=tol(m, kind)
    )


@manifolds
@shapes
@kinds
def test_log_coords_and_exp_coords_match_ambient_maps(
    m: Manifold, shape: tuple[int, ...], kind: str
) -> None:
    rng = _rng("fused", m, shape, kind)
    base, point = pair(m, rng, shape, kind)
    np.testing.assert_allclose(
        m.log_coords(point, base),
        m.to_coords(m.log(point, base), base),
        rtol=tol(m, kind),
        atol=tol(m, kind),
    )
    c = random_coords(m, rng, shape, kind)
    assert_points_close(m, m.exp_coords(c, base), m.exp(m.from_coords(c, base), base), tol(m, kind))


@manifolds
@shapes
@kinds
def test_distance_is_symmetric_and_zero_on_the_diagonal(
    m: Manifold, shape: tuple[int, ...], kind: str
) -> None:
    a, b = pair(m, _rng("dist-sym", m, shape, kind), shape, kind)
    dab, dba = m.dist(a, b), m.dist(b, a)
    assert dab.shape == shape
    assert np.all(dab >= 0)
    np.testing.assert_allclose(dab, dba, rtol=tol(m, kind), atol=1e-14)
    np.testing.assert_allclose(m.dist(a, a), 0.0, atol=1e-7 if kind == "far" else 1e-12)


@manifolds
@shapes
@kinds
def test_distance_equals_norm_of_log(m: Manifold, shape: tuple[int, ...], kind: str) -> None:
    a, b = pair(m, _rng("dist-log", m, shape, kind), shape, kind)
    d = m.dist(a, b)
    np.testing.assert_allclose(m.norm(m.log(b, a), a), d, rtol=tol(m, kind), atol=1e-14)
    np.testing.assert_allclose(
        m.coords_norm_scale() * np.linalg.norm(m.log_coords(b, a), axis=-1),
        d,
        rtol=tol(m, kind),
        atol=1e-14,
    )


@manifolds
@shapes
def test_triangle_inequality(m: Manifold, shape: tuple[int, ...]) -> None:
    rng = _rng("triangle", m, shape)
    a, b = pair(m, rng, shape, "random")
    c = random_points(m, rng, shape)
    near_b = pair(m, rng, shape, "near")[1]
    for x, y, z in [(a, b, c), (a, c, b), (b, a, c), (a, b, near_b)]:
        assert np.all(m.dist(x, z) <= m.dist(x, y) + m.dist(y, z) + 1e-12)


# ---------------------------------------------------------------------- Frechet mean
@manifolds
@pytest.mark.parametrize("kind", ["random", "far"])
@pytest.mark.parametrize("n", [1, 7])
def test_mean_of_identical_points_is_that_point(m: Manifold, kind: str, n: int) -> None:
    rng = _rng("mean-same", m, kind, n)
    p = (
        spread_spd(rng, (), m.m)
        if kind == "far" and isinstance(m, SPD)
        else random_points(m, rng, ())
    )
    if isinstance(m, UnitQuaternion) and kind == "far":
        p = p * np.sign(p[0]) * -1.0  # w < 0: the other hemisphere, a distinct point of S^3
    assert_points_close(
        m, m.mean(np.stack([p] * n)), p, 1e-12 if kind == "random" else tol(m, kind)
    )


@manifolds
@pytest.mark.parametrize("t", [0.0, 0.25, 0.7, 1.0])
def test_weighted_mean_of_two_points_lies_on_their_geodesic(m: Manifold, t: float) -> None:
    rng = _rng("mean-geodesic", m, t)
    p1 = random_points(m, rng, ())
    c = 0.5 * injectivity_coords_norm(m) * _unit(rng.standard_normal(m.dim))
    p2 = m.exp_coords(c, p1)
    expected = m.exp_coords(t * c, p1)
    got = m.mean(np.stack([p1, p2]), weights=np.array([1.0 - t, t]))
    assert_points_close(m, got, expected, 1e-10)


@manifolds
def test_weighted_mean_satisfies_the_first_order_condition(m: Manifold) -> None:
    rng = _rng("mean-weights", m)
    center = random_points(m, rng, ())
    pts = m.exp_coords(0.3 * rng.standard_normal((10, m.dim)), center)
    w = rng.uniform(0.1, 2.0, 10)
    g = m.mean(pts, weights=w)
    grad = np.einsum("n,nd->d", w / w.sum(), m.log_coords(pts, g))
    np.testing.assert_allclose(grad, 0.0, atol=1e-10)
    # scaling the weights changes nothing; uniform weights equal no weights
    assert_points_close(m, m.mean(pts, weights=7.0 * w), g, 1e-10)
    assert_points_close(m, m.mean(pts, weights=np.ones(10)), m.mean(pts), 1e-10)
    if isinstance(m, Euclidean):
        np.testing.assert_allclose(g, np.average(pts, axis=0, weights=w), atol=1e-12)


@pytest.mark.parametrize("ratio", [1e3, 1e4])
def test_mean_of_anisotropic_rotated_spd_matrices(
    ratio: float, caplog: pytest.LogCaptureFixture
) -> None:
    # Stiffness 1000:1 whose axes rock by +-0.3 rad (e.g. 3000 and 3 N/m): the samples are far
    # apart in the affine-invariant metric, where a unit Karcher step overshoots.
    m = SPD(2)
    rots = [
        np.array([[math.cos(t), -math.sin(t)], [math.sin(t), math.cos(t)]]) for t in (-0.3, 0, 0.3)
    ]
    pts = np.stack([r @ np.diag([ratio, 1.0]) @ r.T for r in rots])
    with caplog.at_level("WARNING", logger="rpdmp"):
        g = m.mean(pts)
    np.testing.assert_allclose(np.mean(m.log_coords(pts, g), axis=0), 0.0, atol=1e-9)
    # by the mirror symmetry of the samples, the mean is diagonal
    assert abs(g[0, 1]) <= 1e-9 * abs(g[0, 0])
    assert not [r for r in caplog.records if "no convergence" in r.getMessage()]


def test_rotation_mean_of_an_unordered_cluster_near_pi() -> None:
    # quaternion_from_matrix picks w >= 0, so near a rotation by pi the signs of a cluster's
    # quaternions disagree; the mean must not depend on the order of the samples
    m = SO3()
    rng = np.random.default_rng(12)
    center = np.diag([1.0, -1.0, -1.0])
    pts = m.exp_coords(0.2 * rng.standard_normal((30, 3)), center)
    for order in (np.arange(30), rng.permutation(30)):
        g = m.mean(pts[order])
        np.testing.assert_allclose(np.mean(m.log_coords(pts, g), axis=0), 0.0, atol=1e-12)
        assert float(m.dist(g, center)) < 0.2


def test_quaternion_mean_does_not_identify_q_with_minus_q() -> None:
    # S^3, not SO(3): the mean of samples around -q is near -q
    m = UnitQuaternion()
    rng = np.random.default_rng(3)
    center = -_unit(np.array([0.9, 0.1, -0.2, 0.3]))
    pts = m.exp_coords(0.2 * rng.standard_normal((20, 3)), center)
    assert float(m.mean(pts) @ center) > 0.95


# ---------------------------------------------------------------------- parallel transport
@manifolds
@shapes
@kinds
def test_parallel_transport_preserves_inner_product(
    m: Manifold, shape: tuple[int, ...], kind: str
) -> None:
    rng = _rng("pt-inner", m, shape, kind)
    base, end = pair(m, rng, shape, kind, gap=TRANSPORT_FAR_GAP)
    u = m.from_coords(rng.standard_normal((*shape, m.dim)), base)
    v = m.from_coords(rng.standard_normal((*shape, m.dim)), base)
    pu, pv = m.parallel_transport(u, base, end), m.parallel_transport(v, base, end)
    assert_in_tangent_space(m, pu, end, 1e-9)
    t = transport_tol(m, kind)
    np.testing.assert_allclose(m.inner(pu, pv, end), m.inner(u, v, base), rtol=t, atol=t)
    np.testing.assert_allclose(m.norm(pu, end), m.norm(u, base), rtol=t)


@manifolds
@shapes
@kinds
def test_transport_coords_equals_transport_of_ambient_vector(
    m: Manifold, shape: tuple[int, ...], kind: str
) -> None:
    rng = _rng("pt-coords", m, shape, kind)
    base, end = pair(m, rng, shape, kind, gap=TRANSPORT_FAR_GAP)
    c = rng.standard_normal((*shape, m.dim))
    expected = m.to_coords(m.parallel_transport(m.from_coords(c, base), base, end), end)
    t = transport_tol(m, kind)
    np.testing.assert_allclose(m.transport_coords(c, base, end), expected, rtol=t, atol=t)


@manifolds
@shapes
@pytest.mark.parametrize("kind", ["random", "near"])
def test_transport_of_geodesic_velocity(m: Manifold, shape: tuple[int, ...], kind: str) -> None:
    # The geodesic's velocity is parallel along it: P_{a->b}(Log_a b) = -Log_b a
    a, b = pair(m, _rng("pt-geodesic", m, shape, kind), shape, kind)
    assert_tangent_close(m, m.parallel_transport(m.log(b, a), a, b), -m.log(a, b), b, 1e-9)


# ---------------------------------------------------------------------- single-point fast paths
@manifolds
@kinds
def test_single_point_fast_paths_equal_batched_maps(m: Manifold, kind: str) -> None:
    rng = _rng("fast", m, kind)
    for gap in (FAR_GAP, TRANSPORT_FAR_GAP, FAR_GAP, TRANSPORT_FAR_GAP, 0.1):
        t = 1e-12 if kind != "far" else tol(m, kind)
        base, point = pair(m, rng, (), kind, gap=gap)
        fb = m.frame1(base)
        np.testing.assert_allclose(
            m.log1(point, base, fb), m.log_coords(point, base), rtol=t, atol=t
        )
        base, point = pair(m, rng, (), kind, gap=max(gap, TRANSPORT_FAR_GAP))
        fb, fp = m.frame1(base), m.frame1(point)
        c = random_coords(m, rng, (), kind)
        assert_points_close(m, m.exp1(c, base, fb), m.exp_coords(c, base), t)
        c = rng.standard_normal(m.dim)
        np.testing.assert_allclose(
            m.transport1(c, base, point, fb, fp),
            m.transport_coords(c, base, point),
            rtol=transport_tol(m, kind),
            atol=transport_tol(m, kind),
        )


# ---------------------------------------------------------------------- Taylor branches
def _dsin(x: Decimal) -> Decimal:
    term, total, k = x, x, 1
    while abs(term) > Decimal(10) ** -45:
        term = -term * x * x / ((2 * k) * (2 * k + 1))
        total += term
        k += 1
    return total


def _dcos(x: Decimal) -> Decimal:
    term, total, k = Decimal(1), Decimal(1), 1
    while abs(term) > Decimal(10) ** -45:
        term = -term * x * x / ((2 * k - 1) * (2 * k))
        total += term
        k += 1
    return total


def _datan(x: Decimal) -> Decimal:
    assert abs(x) < Decimal("0.5")
    term, total, k = x, x, 1
    while abs(term) > Decimal(10) ** -45:
        term = -term * x * x
        total += term / (2 * k + 1)
        k += 1
    return total


def _dvec(v: Array) -> list[Decimal]:
    return [Decimal(float(x)) for x in v]


def _dnorm(v: list[Decimal]) -> Decimal:
    return sum((x * x for x in v), Decimal(0)).sqrt()


def ref_quaternion_exp_coords(c: Array) -> Array:
    """``exp`` of the rotation vector ``c`` at the identity, 40 digits: (cos t/2, sin(t/2)/t c)."""
    with localcontext() as ctx:
        ctx.prec = 40
        v = _dvec(c)
        t = _dnorm(v)
        k = _dsin(t / 2) / t
        return np.array([float(_dcos(t / 2))] + [float(k * x) for x in v])


def ref_quaternion_log_coords(q: Array) -> Array:
    """``2 atan2(|v|, w) v / |v|`` of a (rounded) quaternion near the identity, 40 digits."""
    with localcontext() as ctx:
        ctx.prec = 40
        w, *v = _dvec(q)
        s = _dnorm(v)
        k = 2 * _datan(s / w) / s
        return np.array([float(k * x) for x in v])


def ref_rotation_exp_coords(c: Array) -> Array:
    """Rodrigues' formula at 40 digits, returned as ``R - I`` (the informative part)."""
    with localcontext() as ctx:
        ctx.prec = 40
        x, y, z = _dvec(c)
        t = _dnorm([x, y, z])
        a = _dsin(t) / t
        b = (1 - _dcos(t)) / (t * t)
        k = [[Decimal(0), -z, y], [z, Decimal(0), -x], [-y, x, Decimal(0)]]
        k2 = [[sum(k[i][j] * k[j][l] for j in range(3)) for l in range(3)] for i in range(3)]
        return np.array([[float(a * k[i][j] + b * k2[i][j]) for j in range(3)] for i in range(3)])


def ref_rotation_log_coords(r: Array) -> Array:
    """Rotation vector of a (rounded) rotation matrix near the identity, 40 digits."""
    with localcontext() as ctx:
        ctx.prec = 40
        d = [[Decimal(float(x)) for x in row] for row in r]
        a = [(d[2][1] - d[1][2]) / 2, (d[0][2] - d[2][0]) / 2, (d[1][0] - d[0][1]) / 2]
        s = _dnorm(a)
        cos = (d[0][0] + d[1][1] + d[2][2] - 1) / 2
        k = _datan(s / cos) / s
        return np.array([float(k * x) for x in a])


#: rotation angles from deep inside the series branches to past their switch points
SERIES_ANGLES = [1e-10, 1e-8, 1e-6, 1e-5, 1e-4, 1e-3, 2.4e-3, 4.5e-3, 6e-3, 0.1]


def _directions(n: int = 4) -> Array:
    return _unit(np.random.default_rng(11).standard_normal((n, 3)))


@pytest.mark.parametrize("angle", SERIES_ANGLES)
def test_quaternion_exp_near_zero_matches_high_precision(angle: float) -> None:
    m = UnitQuaternion()
    e = np.array([1.0, 0.0, 0.0, 0.0])
    for c in angle * _directions():
        ref = ref_quaternion_exp_coords(c)
        for got in (m.exp_coords(c, e), m.exp1(c, e, m.frame1(e)), m.exp(np.r_[0.0, 0.5 * c], e)):
            assert abs(got[0] - ref[0]) <= 2e-16
            np.testing.assert_allclose(got[1:], ref[1:], rtol=SERIES_RTOL, atol=0)


@pytest.mark.parametrize("angle", SERIES_ANGLES)
def test_quaternion_log_near_zero_matches_high_precision(angle: float) -> None:
    m = UnitQuaternion()
    e = np.array([1.0, 0.0, 0.0, 0.0])
    for c in angle * _directions():
        q = quaternion_from_rotvec(c)
        ref = ref_quaternion_log_coords(q)
        np.testing.assert_allclose(
            m.log_coords(q, e), ref, rtol=SERIES_RTOL, atol=0, err_msg="log_coords"
        )
        np.testing.assert_allclose(
            m.log1(q, e, m.frame1(e)), ref, rtol=SERIES_RTOL, atol=0, err_msg="log1"
        )
        np.testing.assert_allclose(
            m.log(q, e)[1:], 0.5 * ref, rtol=SERIES_RTOL, atol=0, err_msg="log"
        )
        assert m.log(q, e)[0] == 0.0


@pytest.mark.parametrize("angle", SERIES_ANGLES)
def test_rotation_exp_near_zero_matches_high_precision(angle: float) -> None:
    m = SO3()
    eye = np.eye(3)
    for c in angle * _directions():
        ref = ref_rotation_exp_coords(c)
        for got in (m.exp_coords(c, eye), m.exp1(c, eye, m.frame1(eye))):
            off = ~np.eye(3, dtype=bool)
            np.testing.assert_allclose((got - eye)[off], ref[off], rtol=SERIES_RTOL, atol=0)
            np.testing.assert_allclose(np.diag(got - eye), np.diag(ref), rtol=1e-10, atol=2e-16)


@pytest.mark.parametrize("angle", SERIES_ANGLES)
def test_rotation_log_near_zero_matches_high_precision(angle: float) -> None:
    m = SO3()
    eye = np.eye(3)
    for c in angle * _directions():
        r = matrix_from_quaternion(quaternion_from_rotvec(c))
        ref = ref_rotation_log_coords(r)
        np.testing.assert_allclose(
            m.log_coords(r, eye), ref, rtol=SERIES_RTOL, atol=0, err_msg="log_coords"
        )
        np.testing.assert_allclose(
            m.log1(r, eye, m.frame1(eye)), ref, rtol=SERIES_RTOL, atol=0, err_msg="log1"
        )
        np.testing.assert_allclose(m.dist(eye, r), np.linalg.norm(ref), rtol=SERIES_RTOL)


@pytest.mark.parametrize("m", [Euclidean(3), SPD(3), SPD(2)], ids=["R3", "SPD3", "SPD2"])
@pytest.mark.parametrize("size", [1e-10, 1e-7, 1e-5])
def test_tiny_tangent_vectors_without_series(m: Manifold, size: float) -> None:
    # No Taylor branch: the maps must lose no more than rounding of the base point's scale
    rng = _rng("tiny", m, size)
    base = random_points(m, rng, (4,))
    c = size * _unit(rng.standard_normal((4, m.dim)))
    back = m.log_coords(m.exp_coords(c, base), base)
    np.testing.assert_allclose(back, c, rtol=0, atol=1e-14 * (1 + np.abs(base).max()))
    np.testing.assert_allclose(
        m.dist(base, m.exp_coords(c, base)), size, rtol=0, atol=1e-14 * (1 + np.abs(base).max())
    )


# ---------------------------------------------------------------------- reference values
SQ = math.sqrt(0.5)
Q_IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])
Q_Z90 = np.array([SQ, 0.0, 0.0, SQ])
Q_X90 = np.array([SQ, SQ, 0.0, 0.0])
R_Z90 = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
R_X90 = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def _qmul(a: Array, b: Array) -> Array:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ]
    )


def test_quaternion_maps_of_a_90_degree_rotation_about_z() -> None:
    m = UnitQuaternion()
    np.testing.assert_allclose(m.log_coords(Q_Z90, Q_IDENTITY), [0, 0, math.pi / 2], atol=1e-15)
    np.testing.assert_allclose(m.log(Q_Z90, Q_IDENTITY), [0, 0, 0, math.pi / 4], atol=1e-15)
    np.testing.assert_allclose(m.exp_coords([0, 0, math.pi / 2], Q_IDENTITY), Q_Z90, atol=1e-15)
    np.testing.assert_allclose(m.exp([0, 0, 0, math.pi / 4], Q_IDENTITY), Q_Z90, atol=1e-15)
    np.testing.assert_allclose(m.dist(Q_IDENTITY, Q_Z90), math.pi / 4, rtol=1e-15)
    # world-frame coordinates: the rotation that takes x90 to z90 * x90 is z90
    np.testing.assert_allclose(
        m.log_coords(_qmul(Q_Z90, Q_X90), Q_X90), [0, 0, math.pi / 2], atol=1e-15
    )


def test_quaternion_maps_at_pi_and_two_pi() -> None:
    m = UnitQuaternion()
    qx180 = np.array([0.0, 1.0, 0.0, 0.0])
    np.testing.assert_allclose(m.log_coords(qx180, Q_IDENTITY), [math.pi, 0, 0], atol=1e-15)
    np.testing.assert_allclose(m.dist(Q_IDENTITY, qx180), math.pi / 2, rtol=1e-15)
    # -1 is the antipode of 1 on S^3: distance pi, a log of length 2 pi in coordinates
    np.testing.assert_allclose(m.dist(Q_IDENTITY, -Q_IDENTITY), math.pi, rtol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(m.log_coords(-Q_IDENTITY, Q_IDENTITY)), 2 * math.pi)
    np.testing.assert_allclose(
        m.exp_coords(m.log_coords(-Q_IDENTITY, Q_IDENTITY), Q_IDENTITY), -Q_IDENTITY, atol=1e-15
    )


def test_quaternion_parallel_transport_formula_on_s3() -> None:
    m = UnitQuaternion()
    x, y = Q_IDENTITY, np.array([0.0, 1.0, 0.0, 0.0])
    # the geodesic's own velocity turns with it; an orthogonal direction is unchanged
    np.testing.assert_allclose(
        m.parallel_transport([0, 1.0, 0, 0], x, y), [-1.0, 0, 0, 0], atol=1e-15
    )
    np.testing.assert_allclose(
        m.parallel_transport([0, 0, 1.0, 0], x, y), [0, 0, 1.0, 0], atol=1e-15
    )
    # P(v) = v - (y . v) / (1 + x . y) (x + y) on random data
    rng = np.random.default_rng(5)
    a, b = _unit(rng.standard_normal((6, 4))), _unit(rng.standard_normal((6, 4)))
    v = rng.standard_normal((6, 4))
    v -= np.sum(v * a, axis=-1, keepdims=True) * a
    yv = np.sum(b * v, axis=-1, keepdims=True)
    expected = v - yv / (1.0 + np.sum(a * b, axis=-1, keepdims=True)) * (a + b)
    np.testing.assert_allclose(m.parallel_transport(v, a, b), expected, atol=1e-12)


def test_quaternion_coordinates_are_world_angular_velocity() -> None:
    m = UnitQuaternion()
    q = _unit(np.array([0.3, -0.5, 0.6, 0.2]))
    omega = np.array([0.1, -0.2, 0.3])
    # dq/dt = 1/2 (0, omega) q
    np.testing.assert_allclose(
        m.from_coords(omega, q), 0.5 * _qmul(np.r_[0.0, omega], q), atol=1e-15
    )
    np.testing.assert_allclose(m.coords_norm_scale(), 0.5)


def test_rotation_maps_of_a_90_degree_rotation_about_z() -> None:
    m = SO3()
    eye = np.eye(3)
    np.testing.assert_allclose(m.exp_coords([0, 0, math.pi / 2], eye), R_Z90, atol=1e-15)
    np.testing.assert_allclose(m.log_coords(R_Z90, eye), [0, 0, math.pi / 2], atol=1e-15)
    w = np.array([[0.0, -math.pi / 2, 0.0], [math.pi / 2, 0.0, 0.0], [0.0, 0.0, 0.0]])
    np.testing.assert_allclose(m.log(R_Z90, eye), w, atol=1e-15)
    np.testing.assert_allclose(m.exp(w, eye), R_Z90, atol=1e-15)
    np.testing.assert_allclose(m.dist(eye, R_Z90), math.pi / 2, rtol=1e-15)
    # world frame: Exp_R(omega) = expm([omega]x) R
    np.testing.assert_allclose(m.log_coords(R_Z90 @ R_X90, R_X90), [0, 0, math.pi / 2], atol=1e-15)
    np.testing.assert_allclose(m.exp_coords([0, 0, math.pi / 2], R_X90), R_Z90 @ R_X90, atol=1e-15)
    np.testing.assert_allclose(m.inner(w, w, eye), (math.pi / 2) ** 2, rtol=1e-15)


def test_rotation_log_at_pi() -> None:
    m = SO3()
    for axis in np.eye(3):
        r = 2.0 * np.outer(axis, axis) - np.eye(3)  # rotation by pi about axis
        got = m.log_coords(r, np.eye(3))
        np.testing.assert_allclose(np.abs(got), math.pi * axis, atol=1e-15)
        np.testing.assert_allclose(m.exp_coords(got, np.eye(3)), r, atol=1e-15)


def test_rotation_parallel_transport_rotates_by_half_the_angle() -> None:
    m = SO3()
    theta = 1.2
    end = m.exp_coords([0, 0, theta], np.eye(3))
    got = m.transport_coords([1.0, 0, 0], np.eye(3), end)
    np.testing.assert_allclose(got, [math.cos(theta / 2), math.sin(theta / 2), 0.0], atol=1e-15)


@pytest.mark.parametrize("mm", [2, 3])
def test_spd_exp_and_log_match_expm_and_logm(mm: int) -> None:
    m = SPD(mm)
    rng = np.random.default_rng(mm)
    a = rng.standard_normal((mm, mm))
    b = 0.5 * (a + a.T)
    eye = np.eye(mm)
    np.testing.assert_allclose(m.exp(b, eye), scipy.linalg.expm(b), rtol=1e-13)
    p = scipy.linalg.expm(b)
    np.testing.assert_allclose(m.log(p, eye), scipy.linalg.logm(p), atol=1e-13)
    # at a general base point S: S^1/2 expm(S^-1/2 B S^-1/2) S^1/2
    s = random_points(m, rng, ())
    h = scipy.linalg.sqrtm(s).real
    ih = np.linalg.inv(h)
    np.testing.assert_allclose(m.exp(b, s), h @ scipy.linalg.expm(ih @ b @ ih) @ h, rtol=1e-11)
    np.testing.assert_allclose(m.log(p, s), h @ scipy.linalg.logm(ih @ p @ ih).real @ h, atol=1e-11)
    np.testing.assert_allclose(
        m.log_coords(p, s), m.mandel(scipy.linalg.logm(ih @ p @ ih).real), atol=1e-11
    )


def test_mandel_ordering_and_scaling() -> None:
    r2 = math.sqrt(2.0)
    s3 = np.array([[1.0, 4.0, 5.0], [4.0, 2.0, 6.0], [5.0, 6.0, 3.0]])
    np.testing.assert_allclose(SPD(3).mandel(s3), [1, 2, 3, 4 * r2, 5 * r2, 6 * r2], rtol=1e-15)
    np.testing.assert_allclose(SPD(3).unmandel(SPD(3).mandel(s3)), s3, rtol=1e-15)
    s2 = np.array([[1.0, 3.0], [3.0, 2.0]])
    np.testing.assert_allclose(SPD(2).mandel(s2), [1, 2, 3 * r2], rtol=1e-15)
    # at the identity the coordinates are the Mandel vector; its norm is the Frobenius norm
    np.testing.assert_allclose(SPD(3).to_coords(s3, np.eye(3)), SPD(3).mandel(s3), rtol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(SPD(3).mandel(s3)), np.linalg.norm(s3), rtol=1e-15)
    assert SPD(3).dim == 6 and SPD(2).dim == 3


def test_spd_distance_of_diagonal_matrices() -> None:
    a, b = np.array([1.0, 20.0, 300.0]), np.array([4.0, 5.0, 3000.0])
    expected = math.sqrt(float(np.sum(np.log(a / b) ** 2)))
    np.testing.assert_allclose(SPD(3).dist(np.diag(a), np.diag(b)), expected, rtol=1e-14)
    np.testing.assert_allclose(
        SPD(3).log_coords(np.diag(b), np.diag(a))[:3], np.log(b / a), rtol=1e-14
    )


def test_spd_parallel_transport_formula() -> None:
    # P(B) = E B E^T with E = (A S^-1)^1/2
    m = SPD(3)
    rng = np.random.default_rng(8)
    s, a = random_points(m, rng, (2,))
    x = rng.standard_normal((3, 3))
    b = x + x.T
    e = scipy.linalg.sqrtm(a @ np.linalg.inv(s)).real
    np.testing.assert_allclose(m.parallel_transport(b, s, a), e @ b @ e.T, rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("scale", [1e-3, 1e3])
def test_spd_coordinates_do_not_depend_on_the_unit(scale: float) -> None:
    m = SPD(3)
    rng = np.random.default_rng(4)
    s, p = random_points(m, rng, (2,))
    np.testing.assert_allclose(m.log_coords(scale * p, scale * s), m.log_coords(p, s), atol=1e-12)
    np.testing.assert_allclose(m.dist(scale * s, scale * p), m.dist(s, p), rtol=1e-12)
    c = rng.standard_normal(6)
    np.testing.assert_allclose(m.exp_coords(c, scale * s), scale * m.exp_coords(c, s), rtol=1e-12)


def test_spd_with_eigenvalues_from_1e_minus_3_to_1e5() -> None:
    m = SPD(3)
    rng = np.random.default_rng(6)
    s, p = spread_spd_pair(rng, (), 3)
    np.testing.assert_allclose(m.check_point(s), s, rtol=1e-15)
    np.testing.assert_allclose(m.dist(s, 10.0 * s), math.sqrt(3) * math.log(10.0), rtol=SPREAD_TOL)
    np.testing.assert_allclose(m.dist(s, p), spd_distance(s, p), rtol=SPREAD_TOL)
    assert_points_close(m, m.mean(np.stack([s, p]), weights=[1.0, 0.0]), s, SPREAD_TOL)
    mid = m.mean(np.stack([s, p]))
    np.testing.assert_allclose(m.dist(s, mid), 0.5 * m.dist(s, p), rtol=SPREAD_TOL)
    assert_spd(mid)


def test_frechet_mean_of_spread_spd_matrices_converges_without_warning(
    caplog: pytest.LogCaptureFixture,
) -> None:
    # The Karcher iteration must stop once it reaches the precision the data allows, instead
    # of running to max_iter and warning (each iteration costs a pass over every sample).
    m = SPD(3)
    s, p = spread_spd_pair(np.random.default_rng(7), (), 3)
    cluster = m.exp_coords(0.1 * np.random.default_rng(8).standard_normal((20, 6)), s)
    with caplog.at_level("WARNING", logger="rpdmp"):
        for pts in (np.stack([s] * 5), cluster, np.stack([s, p])):
            m.mean(pts)
    assert not [r for r in caplog.records if "no convergence" in r.getMessage()]


def test_euclidean_maps_are_vector_operations() -> None:
    m = Euclidean(3)
    x, y = np.array([1.0, 2.0, 3.0]), np.array([-1.0, 0.5, 7.0])
    np.testing.assert_array_equal(m.log(y, x), y - x)
    np.testing.assert_array_equal(m.exp(y - x, x), y)
    np.testing.assert_allclose(m.dist(x, y), np.linalg.norm(y - x), rtol=1e-15)
    np.testing.assert_array_equal(m.parallel_transport(y, x, y), y)
    np.testing.assert_allclose(m.mean(np.stack([x, y])), 0.5 * (x + y), rtol=1e-15)


# ---------------------------------------------------------------------- sign continuity
def test_make_continuous_flips_sign_jumps() -> None:
    m = UnitQuaternion()
    q = smooth_quaternion_cycle(200, max_angle=2.0)
    rng = np.random.default_rng(9)
    flips = np.where(rng.random(200) < 0.3, -1.0, 1.0)
    flips[0] = -1.0
    jumpy = q * flips[:, None]
    out = m.make_continuous(jumpy)
    np.testing.assert_array_equal(out[0], jumpy[0])  # the first sample keeps its sign
    assert np.all(np.sum(out[1:] * out[:-1], axis=-1) > 0)
    np.testing.assert_allclose(out, -q, atol=0)
    assert_quaternion_equal(out, jumpy)


@pytest.mark.parametrize("m", [Euclidean(3), SO3(), SPD(3)], ids=["R3", "SO3", "SPD3"])
def test_make_continuous_is_identity_elsewhere(m: Manifold) -> None:
    pts = random_points(m, np.random.default_rng(1), (10,))
    np.testing.assert_array_equal(m.make_continuous(pts), pts)


# ---------------------------------------------------------------------- equality, serialisation
@manifolds
def test_manifold_description_round_trip(m: Manifold) -> None:
    from rpdmp.manifolds import manifold_from_dict

    again = manifold_from_dict(m.to_dict())
    assert again == m and type(again) is type(m) and again.point_shape == m.point_shape
    assert hash(again) == hash(m)
    assert Euclidean(2) != Euclidean(3) and SPD(2) != SPD(3)


# ---------------------------------------------------------------------- rpdmp.testing references
def test_testing_distances_on_reference_values() -> None:
    np.testing.assert_allclose(quaternion_distance(Q_IDENTITY, Q_Z90), math.pi / 4, rtol=1e-15)
    np.testing.assert_allclose(quaternion_distance(Q_Z90, -Q_Z90), 0.0, atol=1e-16)  # q == -q
    np.testing.assert_allclose(rotation_angle(np.eye(3), R_Z90), math.pi / 2, rtol=1e-15)
    r = SO3().exp_coords([0.0, math.pi - 1e-9, 0.0], np.eye(3))
    np.testing.assert_allclose(rotation_angle(np.eye(3), r), math.pi - 1e-9, rtol=1e-15)
    a, b = np.diag([1.0, 2.0, 3.0]), np.diag([2.0, 2.0, 30.0])
    np.testing.assert_allclose(
        spd_distance(a, b), math.hypot(math.log(2), math.log(10)), rtol=1e-14
    )
    np.testing.assert_allclose(
        matrix_from_quaternion(quaternion_from_rotvec([0.0, 0.0, math.pi / 2])), R_Z90, atol=1e-15
    )


def test_testing_assertions_accept_and_reject() -> None:
    q = _unit(np.array([0.2, -0.4, 0.5, 0.7]))
    assert_quaternion_equal(-q, q, atol=1e-15)
    with pytest.raises(AssertionError):
        assert_quaternion_equal(q, Q_IDENTITY)
    with pytest.raises(AssertionError):
        assert_unit_quaternion(1.0 + 1e-9 * q)
    assert_rotation_matrix(R_Z90)
    for bad in (1.001 * R_Z90, -R_Z90):
        with pytest.raises(AssertionError):
            assert_rotation_matrix(bad)
    assert_spd(np.diag([1e-3, 1e5]))
    for bad in (np.array([[2.0, 1.0], [1.0 + 1e-9, 2.0]]), np.diag([1.0, -1e-9])):
        with pytest.raises(AssertionError):
            assert_spd(bad)


def test_testing_cycles_are_one_smooth_period() -> None:
    q = smooth_quaternion_cycle(500, max_angle=1.3)
    assert_unit_quaternion(q)
    steps = quaternion_distance(q, np.roll(q, -1, axis=0))  # steps[-1] is the wrap 499 -> 0
    np.testing.assert_allclose(steps[-1], 0.5 * (steps[-2] + steps[0]), rtol=0.01)
    np.testing.assert_allclose(2 * quaternion_distance(q, Q_IDENTITY).max(), 1.3, rtol=1e-12)
    assert not np.allclose(q, smooth_quaternion_cycle(500, max_angle=1.3, seed=1))
    k = drilling_stiffness_cycle(400, orientation=R_X90)
    assert_spd(k)
    lam = np.linalg.eigvalsh(k)
    np.testing.assert_allclose(lam[:, 0], 300.0, rtol=1e-12)
    np.testing.assert_allclose(lam[:, -1], 3000.0, rtol=1e-12)
    p = position_cycle(300, size=0.12)
    np.testing.assert_allclose(np.ptp(p[:, 0]), 0.12, rtol=1e-3)
    jumps = np.linalg.norm(np.diff(p, axis=0, append=p[:1]), axis=-1)
    np.testing.assert_allclose(jumps[-1], 0.5 * (jumps[-2] + jumps[0]), rtol=0.01)


@pytest.mark.parametrize("m", [2, 3])
def test_spd_logs_of_nearby_points_match_the_eigendecomposition(m: int) -> None:
    # Logs between nearby SPD points (consecutive samples) take a series; far ones an
    # eigendecomposition: both agree with scipy's logm, in one batch mixing the two.
    rng = np.random.default_rng(3)
    spd = SPD(m)
    base = spd.random_point(rng, 300)
    a = rng.standard_normal((300, m, m))
    a = 0.5 * (a + np.swapaxes(a, -1, -2))
    size = np.r_[np.full(100, 1e-9), np.full(100, 0.05), np.full(100, 1.5)]
    a *= (size / np.linalg.norm(a, axis=(1, 2)))[:, None, None]
    half = np.array([scipy.linalg.sqrtm(b).real for b in base])
    pts = half @ np.array([scipy.linalg.expm(x) for x in a]) @ half
    (got,) = spd.log_coords_many((pts,), base)
    want = spd.mandel(a)
    # the rounding of building the points (about 1e-14 here) bounds the agreement
    assert np.abs(got - want).max() < 1e-12
    # exact for matrices commuting with the identity shift: diagonal steps
    d = np.zeros((80, m, m))
    d[:, range(m), range(m)] = rng.uniform(-0.1, 0.1, (80, m))
    (diag,) = spd.log_coords_many((np.eye(m) * np.exp(d),), np.broadcast_to(np.eye(m), d.shape))
    np.testing.assert_allclose(diag[:, :m], d[:, range(m), range(m)], rtol=1e-13, atol=1e-16)
