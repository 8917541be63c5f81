"""Bad input at the public boundary raises ValueError naming the argument and the problem."""

from __future__ import annotations

import json
import math
import re
from typing import Any

import numpy as np
import pytest

from rpdmp import PeriodicDMP
from rpdmp.dmp import NotFittedError
from rpdmp.manifolds import SO3, SPD, Euclidean, Manifold, UnitQuaternion, manifold_from_dict
from rpdmp.testing import (
    drilling_stiffness_cycle,
    position_cycle,
    rotation_matrix_cycle,
    smooth_quaternion_cycle,
)

Array = np.ndarray
DT = 0.01
N = 60


@pytest.fixture
def quats() -> Array:
    return smooth_quaternion_cycle(N)


@pytest.fixture
def fitted(quats: Array) -> PeriodicDMP:
    return PeriodicDMP(UnitQuaternion(), n_basis=20, alpha_z=48.0, beta_z=12.0).fit(quats, DT)


def fit(m: Manifold, samples: Any, dt: Any = DT) -> PeriodicDMP:
    return PeriodicDMP(m, n_basis=20, alpha_z=48.0, beta_z=12.0).fit(samples, dt)


# ---------------------------------------------------------------------- samples
@pytest.mark.parametrize(
    ("m", "samples", "pattern"),
    [
        (
            UnitQuaternion(),
            smooth_quaternion_cycle(N)[:, :3],
            r"samples: expected shape \(\.\.\., 4\)",
        ),
        (UnitQuaternion(), smooth_quaternion_cycle(N)[None], r"samples: expected one sequence"),
        (UnitQuaternion(), smooth_quaternion_cycle(N)[0], r"samples: expected one sequence"),
        (SO3(), smooth_quaternion_cycle(N), r"samples: expected shape \(\.\.\., 3, 3\)"),
        (
            SPD(3),
            drilling_stiffness_cycle(N)[:, :2, :2],
            r"samples: expected shape \(\.\.\., 3, 3\)",
        ),
        (Euclidean(3), np.zeros((N, 2)), r"samples: expected shape \(\.\.\., 3\)"),
        (Euclidean(3), "not numbers", r"samples: expected an array of numbers"),
        (Euclidean(3), [[0.0, 1.0, 2.0], [1.0, 2.0]], r"samples: expected an array of numbers"),
    ],
    ids=[
        "S3-3cols",
        "S3-batch",
        "S3-one-point",
        "SO3-quats",
        "SPD3-2x2",
        "R3-2cols",
        "str",
        "ragged",
    ],
)
def test_wrong_shapes(m: Manifold, samples: Any, pattern: str) -> None:
    with pytest.raises(ValueError, match=pattern):
        fit(m, samples)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize(
    ("m", "demo"),
    [
        (Euclidean(3), position_cycle(N)),
        (UnitQuaternion(), smooth_quaternion_cycle(N)),
        (SO3(), rotation_matrix_cycle(N)),
        (SPD(3), drilling_stiffness_cycle(N)),
    ],
    ids=["R3", "S3", "SO3", "SPD3"],
)
def test_nan_and_inf_samples(m: Manifold, demo: Array, bad: float) -> None:
    samples = demo.copy()
    samples.reshape(N, -1)[17, 1] = bad
    with pytest.raises(ValueError, match=r"samples: contains NaN or infinite values"):
        fit(m, samples)


def test_non_unit_quaternion_beyond_tolerance(quats: Array) -> None:
    samples = quats.copy()
    samples[7] *= 1.0 + 2e-6
    with pytest.raises(ValueError, match=r"samples: quaternion at index \(7,\) is not unit"):
        fit(UnitQuaternion(), samples)


def test_nearly_unit_quaternion_is_accepted_and_normalised(quats: Array) -> None:
    samples = quats.copy()
    samples[0] *= 1.0 + 5e-7
    dmp = fit(UnitQuaternion(), samples)
    np.testing.assert_allclose(np.linalg.norm(dmp.y0_), 1.0, atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(dmp.rollout(5), axis=-1), 1.0, atol=1e-12)


def test_non_orthogonal_rotation_matrix() -> None:
    samples = rotation_matrix_cycle(N)
    samples[4] *= 1.001
    with pytest.raises(ValueError, match=r"samples: matrix is not orthogonal"):
        fit(SO3(), samples)


def test_nearly_orthogonal_matrix_is_accepted_and_cleaned() -> None:
    samples = rotation_matrix_cycle(N)
    samples[0] += 3e-7 * np.random.default_rng(0).standard_normal((3, 3))
    dmp = fit(SO3(), samples)
    np.testing.assert_allclose(dmp.y0_.T @ dmp.y0_, np.eye(3), atol=1e-14)
    np.testing.assert_allclose(dmp.y0_, samples[0], atol=1e-6)


def test_slightly_asymmetric_matrix_is_accepted_and_symmetrised() -> None:
    samples = drilling_stiffness_cycle(N)
    samples[0, 0, 1] *= 1.0 + 1e-12
    dmp = fit(SPD(3), samples)
    np.testing.assert_array_equal(dmp.y0_, dmp.y0_.T)


def test_rotation_matrix_with_determinant_minus_one() -> None:
    samples = rotation_matrix_cycle(N)
    samples[4] = -samples[4]  # orthogonal, a reflection
    with pytest.raises(ValueError, match=r"samples: matrix has determinant <= 0"):
        fit(SO3(), samples)


def test_non_symmetric_matrix() -> None:
    samples = drilling_stiffness_cycle(N)
    samples[5, 0, 1] += 1.0
    with pytest.raises(ValueError, match=r"samples: matrix is not symmetric"):
        fit(SPD(3), samples)


@pytest.mark.parametrize(
    "eigs", [(300.0, -1.0, 3000.0), (300.0, 0.0, 3000.0)], ids=["negative", "zero"]
)
def test_non_positive_definite_matrix(eigs: tuple[float, float, float]) -> None:
    samples = drilling_stiffness_cycle(N)
    samples[5] = np.diag(eigs)
    with pytest.raises(ValueError, match=r"samples: matrix is not positive definite"):
        fit(SPD(3), samples)


@pytest.mark.parametrize("n", [3, 10, 19])
def test_fewer_samples_than_basis_functions(quats: Array, n: int) -> None:
    with pytest.raises(ValueError, match=rf"samples: {n} samples are too few .*n_basis = 20"):
        fit(UnitQuaternion(), quats[:n])


def test_goal_is_validated(quats: Array) -> None:
    dmp = PeriodicDMP(UnitQuaternion())
    with pytest.raises(ValueError, match=r"goal: quaternion .* is not unit"):
        dmp.fit(quats, DT, goal=[2.0, 0.0, 0.0, 0.0])


# ---------------------------------------------------------------------- time step
@pytest.mark.parametrize("dt", [0.0, -0.01, math.nan, math.inf])
def test_fit_rejects_bad_dt(quats: Array, dt: float) -> None:
    with pytest.raises(ValueError, match=r"dt: expected a positive finite number"):
        fit(UnitQuaternion(), quats, dt)


def test_fit_rejects_non_numeric_dt(quats: Array) -> None:
    with pytest.raises(ValueError, match=r"dt: expected a positive number"):
        fit(UnitQuaternion(), quats, "fast")


@pytest.mark.parametrize("dt", [0.0, -0.01, math.nan])
def test_rollout_rejects_bad_dt(fitted: PeriodicDMP, dt: float) -> None:
    with pytest.raises(ValueError, match=r"dt: expected a positive finite number"):
        fitted.rollout(10, dt=dt)


@pytest.mark.parametrize("dt", [0.0, -0.01, math.nan])
def test_step_rejects_bad_dt(fitted: PeriodicDMP, dt: float) -> None:
    # step() is the control-loop entry point: dt <= 0 or NaN must not silently corrupt the state
    state = fitted.initial_state()
    with pytest.raises(ValueError, match=r"dt: expected a positive"):
        fitted.step(state, dt)


# ---------------------------------------------------------------------- use before fit
@pytest.mark.parametrize(
    "call",
    [
        lambda d: d.rollout(10),
        lambda d: d.to_dict(),
        lambda d: d.initial_state(),
        lambda d: d.forcing(0.5),
        lambda d: d.partial_fit([0.1], [[0.0, 0.0, 0.0]]),
    ],
    ids=["rollout", "to_dict", "initial_state", "forcing", "partial_fit"],
)
def test_use_before_fit(call: Any) -> None:
    dmp = PeriodicDMP(UnitQuaternion())
    with pytest.raises(
        NotFittedError, match=r"model: this PeriodicDMP is not fitted yet; call fit\(\)"
    ):
        call(dmp)
    assert issubclass(NotFittedError, ValueError)


# ---------------------------------------------------------------------- hyperparameters
@pytest.mark.parametrize(
    ("kwargs", "pattern"),
    [
        ({"n_basis": 1}, r"n_basis: expected an integer >= 2, got 1"),
        ({"n_basis": 0}, r"n_basis: expected an integer >= 2"),
        ({"n_basis": 2.5}, r"n_basis: expected an integer >= 2, got 2\.5"),
        ({"n_basis": True}, r"n_basis: expected an integer >= 2, got True"),
        ({"n_basis": "20"}, r"n_basis: expected an integer >= 2"),
        ({"alpha_z": 0.0}, r"alpha_z: expected a positive finite number"),
        ({"alpha_z": -48.0}, r"alpha_z: expected a positive finite number"),
        ({"alpha_z": math.nan}, r"alpha_z: expected a positive finite number"),
        ({"alpha_z": "fast"}, r"alpha_z: expected a positive number"),
        ({"beta_z": 0.0}, r"beta_z: expected a positive finite number"),
        ({"width": -1.0}, r"width: expected a positive finite number"),
        (
            {"regression": "ridge"},
            r"regression: unknown method 'ridge'; expected one of \['lstsq', 'lwr', 'rls'\]",
        ),
        ({"forgetting": 0.0}, r"forgetting: expected 0 < forgetting <= 1"),
        ({"forgetting": 1.5}, r"forgetting: expected 0 < forgetting <= 1"),
    ],
    ids=lambda v: re.sub(r"\W+", "-", str(v))[:30],
)
def test_bad_hyperparameters(kwargs: dict[str, Any], pattern: str) -> None:
    with pytest.raises(ValueError, match=pattern):
        PeriodicDMP(UnitQuaternion(), **kwargs)


def test_manifold_must_be_a_manifold() -> None:
    with pytest.raises(ValueError, match=r"manifold: expected a Manifold, got str"):
        PeriodicDMP("UnitQuaternion")  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("make", "pattern"),
    [
        (lambda: Euclidean(0), r"n: expected a positive integer, got 0"),
        (lambda: Euclidean(3.0), r"n: expected a positive integer, got 3\.0"),  # type: ignore[arg-type]
        (lambda: SPD(0), r"m: expected a positive integer, got 0"),
        (lambda: SPD(True), r"m: expected a positive integer, got True"),
    ],
    ids=["R0", "R3.0", "SPD0", "SPDTrue"],
)
def test_bad_manifold_dimensions(make: Any, pattern: str) -> None:
    with pytest.raises(ValueError, match=pattern):
        make()


# ---------------------------------------------------------------------- rollout options
@pytest.mark.parametrize(
    ("kwargs", "pattern"),
    [
        ({"n_steps": 0}, r"n_steps: expected a positive integer, got 0"),
        ({"n_steps": 2.5}, r"n_steps: expected a positive integer, got 2\.5"),
        ({"n_steps": True}, r"n_steps: expected a positive integer"),
        ({"frequency_scale": 0.0}, r"frequency_scale: expected a positive finite number"),
        ({"frequency_scale": math.inf}, r"frequency_scale: expected a positive finite number"),
        ({"amplitude": -1.0}, r"amplitude: expected a finite number >= 0"),
        ({"amplitude": math.nan}, r"amplitude: expected a finite number >= 0"),
        ({"y0": [1.0, 0.0, 0.0]}, r"y0: expected shape \(\.\.\., 4\)"),
        ({"y0": [[1.0, 0.0, 0.0, 0.0]] * 2}, r"y0: expected one point of shape \(4,\)"),
        ({"y0": [2.0, 0.0, 0.0, 0.0]}, r"y0: quaternion .* is not unit"),
        ({"y0": [math.nan, 0.0, 0.0, 1.0]}, r"y0: contains NaN or infinite values"),
        ({"z0": [1.0, 0.0]}, r"z0: expected 3 finite numbers, got shape \(2,\)"),
        ({"z0": [1.0, math.nan, 0.0]}, r"z0: expected 3 finite numbers"),
        ({"phase": math.inf}, r"phase: expected a finite number"),
    ],
    ids=lambda v: re.sub(r"\W+", "-", str(v))[:30],
)
def test_bad_rollout_options(fitted: PeriodicDMP, kwargs: dict[str, Any], pattern: str) -> None:
    n_steps = kwargs.pop("n_steps", 10)
    with pytest.raises(ValueError, match=pattern):
        fitted.rollout(n_steps, **kwargs)


def test_partial_fit_rejects_bad_targets(fitted: PeriodicDMP) -> None:
    with pytest.raises(ValueError, match=r"target: contains NaN or infinite values"):
        fitted.partial_fit([0.1], [[1.0, math.nan, 0.0]])
    with pytest.raises(ValueError, match=r"target"):
        fitted.partial_fit([0.1, 0.2], [[1.0, 2.0, 0.0]])  # 2 phases, 1 target


# ---------------------------------------------------------------------- Frechet mean arguments
def test_mean_rejects_bad_weights_and_empty_input(quats: Array) -> None:
    m = UnitQuaternion()
    pattern = r"weights: expected n non-negative finite numbers with positive sum"
    for w in (-np.ones(N), np.ones(3), np.zeros(N), np.full(N, math.nan)):
        with pytest.raises(ValueError, match=pattern):
            m.mean(quats, weights=w)
    with pytest.raises(ValueError, match=r"points: expected shape"):
        m.mean(quats[:0])


def test_check_point_names_the_argument() -> None:
    with pytest.raises(ValueError, match=r"^stiffness: matrix is not positive definite"):
        SPD(2).check_point(np.diag([1.0, -1.0]), "stiffness")
    with pytest.raises(ValueError, match=r"^orientation: quaternion at index \(1,\) is not unit"):
        UnitQuaternion().check_point([[1.0, 0, 0, 0], [1.0, 1.0, 0, 0]], "orientation")


# ---------------------------------------------------------------------- from_dict
def _model_dict(fitted: PeriodicDMP) -> dict[str, Any]:
    d: dict[str, Any] = json.loads(json.dumps(fitted.to_dict()))
    return d


@pytest.mark.parametrize(
    ("change", "pattern"),
    [
        ({"format": "rpdmp.skill"}, r"format: expected 'rpdmp\.periodic_dmp', got 'rpdmp\.skill'"),
        ({"format": None}, r"format: expected 'rpdmp\.periodic_dmp'"),
        ({"version": 2}, r"version: unsupported version 2"),
        ({"version": "1"}, r"version: unsupported version '1'"),
        ({"manifold": {"type": "Sphere"}}, r"manifold: unknown manifold description"),
        ({"n_basis": 0}, r"n_basis: expected an integer >= 2"),
        ({"alpha_z": -1.0}, r"alpha_z: expected a positive finite number"),
        ({"regression": "ridge"}, r"regression: unknown method 'ridge'"),
        ({"weights": [[math.nan] * 3] * 20}, r"weights: contains NaN or infinite values"),
        ({"goal": [math.inf, 0.0, 0.0, 0.0]}, r"goal: contains NaN or infinite values"),
        ({"centers": [0.0, 1.0]}, r"centers: expected 20 values"),
    ],
    ids=lambda v: re.sub(r"\W+", "-", str(v))[:30],
)
def test_from_dict_rejects_bad_descriptions(
    fitted: PeriodicDMP, change: dict[str, Any], pattern: str
) -> None:
    with pytest.raises(ValueError, match=pattern):
        PeriodicDMP.from_dict({**_model_dict(fitted), **change})


@pytest.mark.parametrize("key", ["weights", "goal", "omega", "y0", "manifold"])
def test_from_dict_names_a_missing_key(fitted: PeriodicDMP, key: str) -> None:
    d = _model_dict(fitted)
    del d[key]
    with pytest.raises(ValueError, match=rf"{key}: missing from the model description"):
        PeriodicDMP.from_dict(d)


@pytest.mark.parametrize(
    ("key", "value"),
    [("weights", [[1.0, 2.0, 3.0]] * 19), ("goal", [1.0, 0.0, 0.0]), ("z0", [0.0, 0.0])],
)
def test_from_dict_names_a_wrongly_shaped_array(fitted: PeriodicDMP, key: str, value: Any) -> None:
    with pytest.raises(ValueError, match=rf"^{key}: "):
        PeriodicDMP.from_dict({**_model_dict(fitted), key: value})


def test_from_dict_rejects_non_dicts() -> None:
    with pytest.raises(ValueError, match=r"d: expected a dict, got list"):
        PeriodicDMP.from_dict([1, 2])  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"manifold: unknown manifold description"):
        manifold_from_dict({"type": "SE3"})
