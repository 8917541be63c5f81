"""The paper's baselines: normalised classical pDMP on quaternions and Cholesky-factor SPD pDMP."""

from __future__ import annotations

import json

import numpy as np
import pytest

from rpdmp import PeriodicDMP
from rpdmp.baselines import CholeskySPDDMP, NormalizedQuaternionDMP
from rpdmp.manifolds import SPD, Euclidean, UnitQuaternion
from rpdmp.rotations import quaternion_exp, quaternion_multiply

N_SAMPLES = 400
DT = 0.005
#: reproduction thresholds for smooth cycles at N = 20 (the paper's baseline figure is 0.009)
QUAT_TOL = 1e-3
SPD_TOL = 2e-2


def quat_error(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.arccos(np.clip(np.abs(np.sum(a * b, axis=-1)), 0.0, 1.0))


@pytest.fixture(scope="module")
def quat_cycle() -> np.ndarray:
    t = 2 * np.pi * np.arange(N_SAMPLES) / N_SAMPLES
    rv = np.stack([0.5 * np.sin(t), 0.4 * np.cos(t), 0.2 * np.sin(2 * t + 0.3)], axis=-1)
    base = quaternion_exp(np.array([0.2, -0.3, 0.4]))
    return np.asarray(quaternion_multiply(quaternion_exp(0.5 * rv), base))


@pytest.fixture(scope="module")
def spd_cycle() -> np.ndarray:
    t = 2 * np.pi * np.arange(N_SAMPLES) / N_SAMPLES
    c, s = np.cos(t / 2), np.sin(t / 2)  # principal axis turns half a turn per period
    lam1 = 1500.0 + 800.0 * np.sin(t)
    lam2 = 400.0 + 100.0 * np.cos(2 * t)
    k = np.zeros((N_SAMPLES, 2, 2))
    k[:, 0, 0] = lam1 * c * c + lam2 * s * s
    k[:, 1, 1] = lam1 * s * s + lam2 * c * c
    k[:, 0, 1] = k[:, 1, 0] = (lam1 - lam2) * c * s
    return k


def test_quaternion_baseline_reproduces_smooth_cycle(quat_cycle: np.ndarray) -> None:
    model = NormalizedQuaternionDMP(n_basis=20, alpha_z=48.0, beta_z=12.0).fit(quat_cycle, DT)
    out = model.rollout(2 * N_SAMPLES)
    err = quat_error(out.reshape(2, N_SAMPLES, 4), quat_cycle[None])
    assert err[0].mean() < QUAT_TOL
    assert err[1].mean() < QUAT_TOL
    np.testing.assert_allclose(np.linalg.norm(out, axis=-1), 1.0, rtol=0, atol=1e-12)


def test_quaternion_baseline_reports_violation_before_normalisation(
    quat_cycle: np.ndarray,
) -> None:
    model = NormalizedQuaternionDMP().fit(quat_cycle, DT)
    raw = model.rollout_raw(N_SAMPLES)
    out = model.rollout(N_SAMPLES)
    expected = float(np.max(np.abs(np.linalg.norm(raw, axis=-1) - 1.0)))
    assert model.violation_ == pytest.approx(expected, rel=1e-12)
    # the classical DMP leaves the sphere, the correction puts it back
    assert 1e-9 < model.violation_ < 1e-2
    np.testing.assert_allclose(out, raw / np.linalg.norm(raw, axis=-1, keepdims=True))


def test_quaternion_baseline_is_the_classical_pdmp_on_four_coordinates(
    quat_cycle: np.ndarray,
) -> None:
    model = NormalizedQuaternionDMP(n_basis=15).fit(quat_cycle, DT)
    classical = PeriodicDMP(Euclidean(4), n_basis=15).fit(quat_cycle, DT)
    # equal up to the rounding of the unit-norm projection applied on input
    np.testing.assert_allclose(model.rollout_raw(300), classical.rollout(300), rtol=0, atol=1e-12)


def test_quaternion_baseline_makes_demo_sign_continuous(quat_cycle: np.ndarray) -> None:
    flipped = quat_cycle.copy()
    flipped[100:250] *= -1.0
    a = NormalizedQuaternionDMP().fit(quat_cycle, DT).rollout(N_SAMPLES)
    b = NormalizedQuaternionDMP().fit(flipped, DT).rollout(N_SAMPLES)
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)


def test_cholesky_baseline_reproduces_smooth_cycle(spd_cycle: np.ndarray) -> None:
    model = CholeskySPDDMP(2, n_basis=20, alpha_z=48.0, beta_z=12.0).fit(spd_cycle, DT)
    out = model.rollout(2 * N_SAMPLES)
    err = SPD(2).dist(out.reshape(2, N_SAMPLES, 2, 2), spd_cycle[None])
    assert err[0].mean() < SPD_TOL
    assert err[1].mean() < SPD_TOL
    np.testing.assert_array_equal(out, np.swapaxes(out, -1, -2))
    assert np.linalg.eigvalsh(out).min() > 0.0
    assert model.violation_ == 0.0
    assert model.min_diagonal_ > 0.0


def test_cholesky_baseline_is_independent_of_the_stiffness_unit(spd_cycle: np.ndarray) -> None:
    ref = CholeskySPDDMP(2).fit(spd_cycle, DT).rollout(N_SAMPLES)
    scaled = CholeskySPDDMP(2).fit(spd_cycle * 1e-3, DT).rollout(N_SAMPLES)
    assert SPD(2).dist(ref * 1e-3, scaled).max() < 1e-9


def test_cholesky_violation_measures_negative_diagonal() -> None:
    model = CholeskySPDDMP(2).fit(np.tile(np.diag([4.0, 9.0]), (30, 1, 1)), DT)
    # coordinates are L00, L10, L11; the goal factor diag(2, 3) sets the scale 2
    raw = np.array([[2.0, 0.0, 3.0], [1.0, 0.5, -0.5]])
    assert model.constraint_violation(raw) == pytest.approx(0.25)
    assert model.min_diagonal_ == pytest.approx(-0.5)
    assert model.constraint_violation(raw[:1]) == 0.0


@pytest.mark.parametrize("kind", ["quaternion", "cholesky"])
def test_round_trip_reproduces_rollout_bit_for_bit(
    kind: str, quat_cycle: np.ndarray, spd_cycle: np.ndarray
) -> None:
    model: NormalizedQuaternionDMP | CholeskySPDDMP
    if kind == "quaternion":
        model = NormalizedQuaternionDMP(n_basis=12, regression="lwr").fit(quat_cycle, DT)
    else:
        model = CholeskySPDDMP(2, n_basis=12, regression="lwr").fit(spd_cycle, DT)
    d = json.loads(json.dumps(model.to_dict()))
    again = type(model).from_dict(d)
    np.testing.assert_array_equal(again.rollout(500), model.rollout(500))
    assert again.regression == "lwr"
    assert again.n_basis == 12


def test_step_interface_matches_rollout(quat_cycle: np.ndarray) -> None:
    model = NormalizedQuaternionDMP().fit(quat_cycle, DT)
    state = model.initial_state()
    stepped = []
    for _ in range(50):
        stepped.append(model.point(state))
        state = model.step(state, DT)
    np.testing.assert_allclose(np.array(stepped), model.rollout(50), rtol=0, atol=1e-12)


def test_quaternion_start_of_either_sign_gives_the_same_orientations(
    quat_cycle: np.ndarray,
) -> None:
    model = NormalizedQuaternionDMP().fit(quat_cycle, DT)
    start = quat_cycle[50]
    a = model.rollout(200, y0=start)
    b = model.rollout(200, y0=-start)
    np.testing.assert_array_equal(a, b)
    assert quat_error(a[0], start) < 1e-7


def test_perturbed_start_returns_to_cycle(spd_cycle: np.ndarray) -> None:
    model = CholeskySPDDMP(2).fit(spd_cycle, DT)
    start = spd_cycle[0] * 1.5
    out = model.rollout(3 * N_SAMPLES, y0=start)
    late = SPD(2).dist(out[2 * N_SAMPLES :], spd_cycle)
    ref = SPD(2).dist(model.rollout(N_SAMPLES), spd_cycle)
    assert SPD(2).dist(out[0], start) < 1e-9
    assert late.mean() < 1.1 * ref.mean() + 1e-6


def test_invalid_samples_raise_value_error_naming_argument(
    quat_cycle: np.ndarray, spd_cycle: np.ndarray
) -> None:
    with pytest.raises(ValueError, match=r"samples.*not unit"):
        NormalizedQuaternionDMP().fit(quat_cycle * 1.01, DT)
    with pytest.raises(ValueError, match=r"samples.*positive definite"):
        CholeskySPDDMP(2).fit(-spd_cycle, DT)
    with pytest.raises(ValueError, match="samples: expected one sequence"):
        CholeskySPDDMP(2).fit(spd_cycle[0], DT)
    with pytest.raises(ValueError, match="dt"):
        NormalizedQuaternionDMP().fit(quat_cycle, 0.0)
    with pytest.raises(ValueError, match="NormalizedQuaternionDMP is not fitted"):
        NormalizedQuaternionDMP().rollout(10)
    with pytest.raises(ValueError, match="CholeskySPDDMP is not fitted"):
        CholeskySPDDMP(2).to_dict()
    fitted = CholeskySPDDMP(2).fit(spd_cycle, DT)
    with pytest.raises(ValueError, match="y0: expected one point"):
        fitted.rollout(5, y0=spd_cycle[:2])


def test_from_dict_rejects_other_models(quat_cycle: np.ndarray) -> None:
    d = NormalizedQuaternionDMP().fit(quat_cycle, DT).to_dict()
    with pytest.raises(ValueError, match="format"):
        CholeskySPDDMP.from_dict(d)
    with pytest.raises(ValueError, match="version"):
        NormalizedQuaternionDMP.from_dict({**d, "version": 99})
    inner = PeriodicDMP(UnitQuaternion()).fit(quat_cycle, DT).to_dict()
    with pytest.raises(ValueError, match="dmp: expected a DMP on Euclidean"):
        NormalizedQuaternionDMP.from_dict({**d, "dmp": inner})
