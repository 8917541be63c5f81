"""Outcomes of the periodic DMP on every manifold: accuracy, constraints, stability, modulation.

Thresholds are the ones the library promises at the paper's gains alpha_z = 48,
beta_z = 12 with the default basis width and integrator. The synthetic cycles come from
:mod:`rpdmp.testing` (one smooth period each, sample 0 follows the last sample).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache

import numpy as np
import pytest

from rpdmp import PeriodicDMP
from rpdmp.dmp.periodic import demo_forcing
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
    rotation_angle,
    rotation_matrix_cycle,
    smooth_quaternion_cycle,
    spd_distance,
)

Array = np.ndarray
DT = 0.01
#: the paper's gains
ALPHA_Z, BETA_Z = 48.0, 12.0
#: how much the error of a later cycle may exceed the second one's
CYCLE_GROWTH = 1.10
#: tolerance of "unchanged" comparisons between equivalent settings (10 %)
SAME_ERROR = 0.10


def euclidean_error(a: Array, b: Array) -> Array:
    return np.linalg.norm(np.asarray(a) - np.asarray(b), axis=-1)


def rotation_error_s3(a: Array, b: Array) -> Array:
    """Rotation angle between quaternions (twice the S^3 distance arccos |q1 . q2|)."""
    return 2.0 * quaternion_distance(a, b)


@dataclass(frozen=True)
class Case:
    """A manifold, a demonstration generator, the error measure and the promised threshold."""

    name: str
    manifold: Manifold
    demo: Callable[[int], Array]
    error: Callable[[Array, Array], Array]
    threshold: float

    def __repr__(self) -> str:
        return self.name


def _drilling_in_world(n: int) -> Array:
    """The drilling profile seen in the world frame while the end effector also rotates."""
    return drilling_stiffness_cycle(n, orientation=rotation_matrix_cycle(n, max_angle=0.4, seed=3))


def _spd2_cycle(n: int) -> Array:
    return drilling_stiffness_cycle(n)[:, :2, :2]


CASES = [
    # 12 cm position cycle: mean error <= 0.2 mm
    Case("R3", Euclidean(3), position_cycle, euclidean_error, 2e-4),
    # S^3: mean arccos |q1 . q2| <= 0.001 at N = 20
    Case("S3", UnitQuaternion(), smooth_quaternion_cycle, quaternion_distance, 1e-3),
    # the same cycle as rotation matrices: mean rotation error <= 0.002 rad
    Case("SO3", SO3(), rotation_matrix_cycle, rotation_angle, 2e-3),
    # drilling profile (300 .. 3000 N/m): mean affine-invariant distance <= 0.005
    Case("SPD3", SPD(3), _drilling_in_world, spd_distance, 5e-3),
    Case("SPD2", SPD(2), _spd2_cycle, spd_distance, 5e-3),
]
cases = pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])


def make_dmp(
    case: Case,
    n_basis: int = 20,
    *,
    transport: bool = False,
    regression: str = "lstsq",
    width: float | None = None,
) -> PeriodicDMP:
    return PeriodicDMP(
        case.manifold,
        n_basis=n_basis,
        alpha_z=ALPHA_Z,
        beta_z=BETA_Z,
        transport=transport,
        regression=regression,
        width=width,
    )


def assert_on_manifold(m: Manifold, out: Array) -> None:
    """Unit norm / orthogonality / symmetric positive definiteness to 1e-12 (relative)."""
    assert np.all(np.isfinite(out))
    if isinstance(m, UnitQuaternion):
        assert_unit_quaternion(out, atol=1e-12)
    elif isinstance(m, SO3):
        assert_rotation_matrix(out, atol=1e-12)
    elif isinstance(m, SPD):
        assert_spd(out, rtol=1e-12)


def cycle_errors(case: Case, out: Array, demo: Array) -> Array:
    """Mean error of each complete cycle of a rollout against the demonstration."""
    n = demo.shape[0]
    k = out.shape[0] // n
    per_cycle = out[: k * n].reshape(k, n, *demo.shape[1:])
    return np.asarray(case.error(per_cycle, demo[None])).mean(axis=1)


def assert_plain_json(obj: object, path: str = "model") -> None:
    """Only dict / list / str / int / float / bool / None, no numpy scalars, no NaN."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            assert type(k) is str, f"{path}: key {k!r}"
            assert_plain_json(v, f"{path}.{k}")
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            assert_plain_json(v, f"{path}[{i}]")
    else:
        assert type(obj) in (str, int, float, bool, type(None)), f"{path}: {type(obj).__name__}"
        assert not (type(obj) is float and not math.isfinite(obj)), f"{path}: {obj}"


# ---------------------------------------------------------------------- reproduction accuracy
@cases
def test_reproduction_error_below_threshold(case: Case) -> None:
    demo = case.demo(1000)
    dmp = make_dmp(case)
    assert dmp.fit(demo, DT) is dmp
    out = dmp.rollout(1000)
    assert out.shape == (1000, *case.manifold.point_shape)
    np.testing.assert_array_equal(out[0], case.manifold.check_point(demo[0]))
    err = float(np.mean(case.error(out, demo)))
    assert err <= case.threshold, f"{case.name}: mean error {err:.3g} > {case.threshold:g}"
    assert_on_manifold(case.manifold, out)


@pytest.mark.parametrize(
    ("case", "n_basis", "transport", "threshold"),
    [
        (CASES[1], 50, False, 2e-4),  # S^3, N = 50: mean arccos |q1 . q2| <= 0.0002
        (CASES[1], 20, True, 1e-3),
        (CASES[2], 20, True, 2e-3),
        (CASES[3], 50, False, 5e-3),  # drilling, N = 50: <= 0.005
        (CASES[3], 50, True, 2e-3),  # drilling, N = 50, parallel transport: <= 0.002
        (CASES[3], 20, True, 5e-3),
    ],
    ids=[
        "S3-N50",
        "S3-transport",
        "SO3-transport",
        "SPD3-N50",
        "SPD3-N50-transport",
        "SPD3-transport",
    ],
)
def test_reproduction_error_with_more_basis_functions_and_transport(
    case: Case, n_basis: int, transport: bool, threshold: float
) -> None:
    demo = case.demo(1000)
    out = make_dmp(case, n_basis, transport=transport).fit(demo, DT).rollout(1000)
    err = float(np.mean(case.error(out, demo)))
    assert err <= threshold, f"{case.name}: mean error {err:.3g} > {threshold:g}"
    assert_on_manifold(case.manifold, out)


@pytest.mark.parametrize("m", [UnitQuaternion(), SO3()], ids=["S3", "SO3"])
def test_orientation_cycle_reaching_0_9_pi_from_its_mean(m: Manifold) -> None:
    # Odd harmonics only: the samples are symmetric about the identity, their mean, and reach
    # exactly 0.9 pi rad of rotation away from it.
    q = smooth_quaternion_cycle(1000, max_angle=0.9 * math.pi, harmonics=(1, 3))
    is_s3 = isinstance(m, UnitQuaternion)
    demo = q if is_s3 else matrix_from_quaternion(q)
    error: Callable[[Array, Array], Array] = rotation_error_s3 if is_s3 else rotation_angle
    dmp = PeriodicDMP(m, n_basis=50, alpha_z=ALPHA_Z, beta_z=BETA_Z).fit(demo, DT)
    reach = error(demo, np.broadcast_to(dmp.goal_, demo.shape))
    np.testing.assert_allclose(reach.max(), 0.9 * math.pi, rtol=1e-3)  # it swings that far
    err = float(np.mean(error(dmp.rollout(1000), demo)))
    assert err <= 2e-3, f"mean rotation error {err:.3g} rad > 0.002"


@pytest.mark.parametrize("case", CASES[:3], ids=["R3", "S3", "SO3"])
def test_transport_changes_nothing_where_velocity_coordinates_are_parallel(case: Case) -> None:
    # In R^n and in world-frame angular velocity coordinates, the transport of a geodesic's own
    # velocity leaves its coordinates unchanged: both variants must learn the same model.
    demo = case.demo(300)
    plain = make_dmp(case).fit(demo, DT)
    moved = make_dmp(case, transport=True).fit(demo, DT)
    scale = float(np.abs(plain.weights_).max())
    np.testing.assert_allclose(moved.weights_, plain.weights_, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(moved.rollout(600), plain.rollout(600), rtol=0, atol=1e-9)


@pytest.mark.parametrize("scale", [1e-3, 1e3])
def test_spd_error_does_not_depend_on_the_stiffness_unit(scale: float) -> None:
    case = CASES[3]
    demo = case.demo(1000)
    ref = float(np.mean(spd_distance(make_dmp(case).fit(demo, DT).rollout(1000), demo)))
    scaled = scale * demo
    out = make_dmp(case).fit(scaled, DT).rollout(1000)
    err = float(np.mean(spd_distance(out, scaled)))
    assert abs(err - ref) <= SAME_ERROR * ref, f"error {err:.3g} at x{scale:g} vs {ref:.3g}"
    assert_spd(out, rtol=1e-12)


def spread_stiffness_cycle(n: int) -> Array:
    """Stiffness whose eigenvalues span 6e-4 .. 1.4e5 while its axes rock by +-0.03 rad."""
    phi = 2 * np.pi * np.arange(n) / n
    lam = np.stack(
        [
            1e-3 * np.exp(0.5 * np.sin(phi)),
            10.0 * np.exp(0.5 * np.cos(phi)),
            1e5 * np.exp(0.3 * np.sin(2 * phi)),
        ],
        axis=-1,
    )
    theta = 0.4 + 0.03 * np.sin(phi)
    v = np.zeros((n, 3, 3))
    v[:, 0, 0] = v[:, 1, 1] = np.cos(theta)
    v[:, 1, 0] = np.sin(theta)
    v[:, 0, 1] = -np.sin(theta)
    v[:, 2, 2] = 1.0
    k = (v * lam[:, None, :]) @ np.swapaxes(v, -1, -2)
    return np.asarray(0.5 * (k + np.swapaxes(k, -1, -2)))


def test_spd_with_eigenvalues_from_1e_minus_3_to_1e5() -> None:
    demo = spread_stiffness_cycle(1000)
    out = make_dmp(CASES[3]).fit(demo, DT).rollout(1000)
    err = float(np.mean(spd_distance(out, demo)))
    assert err <= 5e-3, f"mean affine-invariant distance {err:.3g}"
    assert_spd(out, rtol=1e-12)
    # the smallest eigenvalue (1e-8 of the largest) is reproduced, not lost to rounding
    np.testing.assert_allclose(
        np.linalg.eigvalsh(out)[:, 0], np.linalg.eigvalsh(demo)[:, 0], rtol=0.01
    )


def test_anisotropic_rocking_stiffness_cycle() -> None:
    # 3000 N/m and 3 N/m axes rocking by +-0.3 rad: smooth (consecutive samples 0.08 apart),
    # but spread wide in the affine-invariant metric, which the goal (Frechet mean) must handle
    n = 1000
    theta = 0.3 * np.sin(2 * np.pi * np.arange(n) / n)
    c, s = np.cos(theta), np.sin(theta)
    r = np.stack([np.stack([c, -s], axis=-1), np.stack([s, c], axis=-1)], axis=-2)
    demo = r @ np.diag([3000.0, 3.0]) @ np.swapaxes(r, -1, -2)
    demo = 0.5 * (demo + np.swapaxes(demo, -1, -2))
    dmp = make_dmp(CASES[4]).fit(demo, DT)
    out = dmp.rollout(n)
    err = float(np.mean(spd_distance(out, demo)))
    assert err <= 5e-3, f"mean affine-invariant distance {err:.3g}"
    assert_spd(out, rtol=1e-12)


def test_quaternion_sign_jumps_in_the_demo_do_not_matter() -> None:
    q = smooth_quaternion_cycle(400)
    flips = np.where(np.random.default_rng(2).random(400) < 0.3, -1.0, 1.0)
    flips[0] = 1.0
    m = UnitQuaternion()
    clean = PeriodicDMP(m, alpha_z=ALPHA_Z, beta_z=BETA_Z).fit(q, DT).rollout(400)
    jumpy = PeriodicDMP(m, alpha_z=ALPHA_Z, beta_z=BETA_Z).fit(q * flips[:, None], DT).rollout(400)
    np.testing.assert_allclose(jumpy, clean, atol=1e-12)
    assert float(np.mean(quaternion_distance(jumpy, q))) <= 1e-3


# ---------------------------------------------------------------------- long runs and stability
@cache
def long_run(name: str) -> tuple[Array, Array]:
    """A 200-sample demonstration and 100 cycles of its rollout (shared by two tests)."""
    case = next(c for c in CASES if c.name == name)
    demo = case.demo(200)
    return demo, make_dmp(case).fit(demo, DT).rollout(100 * 200)


@cases
def test_error_of_cycle_100_is_no_larger_than_cycle_2(case: Case) -> None:
    demo, out = long_run(case.name)
    errors = cycle_errors(case, out, demo)
    assert errors.shape == (100,)
    assert float(errors[1]) <= case.threshold * 2  # coarse 200-sample cycle, still accurate
    assert float(errors[99]) <= CYCLE_GROWTH * float(errors[1]), (
        f"cycle 100 error {errors[99]:.3g} > 1.1 x cycle 2 error {errors[1]:.3g}"
    )
    assert float(errors.max()) <= CYCLE_GROWTH * float(errors[1])


@cases
def test_long_rollout_stays_on_the_manifold(case: Case) -> None:
    _, out = long_run(case.name)
    assert_on_manifold(case.manifold, out)


@cases
@pytest.mark.parametrize("size", [0.3, 2.5])
def test_perturbed_start_converges_back_onto_the_cycle(case: Case, size: float) -> None:
    demo = case.demo(200)
    dmp = make_dmp(case).fit(demo, DT)
    nominal = cycle_errors(case, dmp.rollout(3 * 200), demo)
    m = case.manifold
    # size rad (rotations), size in log-stiffness (SPD), size / 10 m (positions)
    kick = np.full(m.dim, size / math.sqrt(m.dim)) * (0.1 if isinstance(m, Euclidean) else 1.0)
    y0 = m.exp_coords(kick, dmp.y0_)
    out = dmp.rollout(3 * 200, y0=y0)
    start = float(case.error(out[0], demo[0]))
    assert start >= 0.02  # the perturbation is real: a hundred times the nominal error
    errors = cycle_errors(case, out, demo)
    assert float(errors[0]) > float(nominal[0])
    # within one period the transient (time constant 1 / (24 Omega)) has died out
    np.testing.assert_allclose(errors[1:], nominal[1:], rtol=1e-3)
    assert_on_manifold(m, out)


# ---------------------------------------------------------------------- modulation
@cases
def test_twice_the_frequency_traces_the_same_path(case: Case) -> None:
    demo = case.demo(1000)
    dmp = make_dmp(case).fit(demo, DT)
    fast = dmp.rollout(3 * 500, frequency_scale=2.0)
    # same dt, twice the frequency: sample k of a cycle is at the phase of demo sample 2k
    err = float(np.mean(case.error(fast[1000:], demo[::2])))
    assert err <= case.threshold, f"{case.name}: error at 2x frequency {err:.3g}"
    # with dt halved too, the phase step is identical and so is every sample
    np.testing.assert_array_equal(
        dmp.rollout(700, frequency_scale=2.0, dt=DT / 2), dmp.rollout(700)
    )


@cases
def test_half_the_frequency_or_a_finer_dt_trace_the_same_path(case: Case) -> None:
    demo = case.demo(1000)
    dmp = make_dmp(case).fit(demo, DT)
    slow = dmp.rollout(4000, frequency_scale=0.5)  # two cycles of 2000 samples
    err = float(np.mean(case.error(slow[2000::2], demo)))
    assert err <= case.threshold, f"{case.name}: error at half frequency {err:.3g}"
    # a control loop at dt / 2 runs the learned frequency with twice the samples per cycle
    fine = dmp.rollout(4000, dt=DT / 2)
    np.testing.assert_array_equal(fine, slow)


def test_amplitude_scales_the_deviation_from_the_goal_exactly_in_rn() -> None:
    case = CASES[0]
    demo = case.demo(500)
    dmp = make_dmp(case).fit(demo, DT)
    ref = dmp.rollout(1500)[1000:] - dmp.goal_
    for r in (0.0, 0.5, 1.5):
        out = dmp.rollout(1500, amplitude=r)[1000:] - dmp.goal_
        np.testing.assert_allclose(out, r * ref, rtol=0, atol=1e-12)


@pytest.mark.parametrize("case", CASES[1:4], ids=["S3", "SO3", "SPD3"])
@pytest.mark.parametrize("r", [0.5, 1.5])
def test_amplitude_scales_the_deviation_from_the_goal_on_manifolds(case: Case, r: float) -> None:
    demo = case.demo(500)
    dmp = make_dmp(case).fit(demo, DT)
    m = case.manifold
    ref = np.linalg.norm(m.log_coords(dmp.rollout(1500)[1000:], dmp.goal_), axis=-1)
    out = dmp.rollout(1500, amplitude=r)[1000:]
    dev = np.linalg.norm(m.log_coords(out, dmp.goal_), axis=-1)
    np.testing.assert_allclose(dev.mean() / ref.mean(), r, rtol=0.02)
    assert_on_manifold(m, out)


# ---------------------------------------------------------------------- regression methods
@cases
def test_rls_converges_to_the_batch_least_squares_weights(case: Case) -> None:
    demo = case.demo(500)
    batch = make_dmp(case).fit(demo, DT)
    rls = make_dmp(case, regression="rls").fit(demo, DT)
    scale = float(np.abs(batch.weights_).max())
    np.testing.assert_allclose(rls.weights_, batch.weights_, rtol=0, atol=1e-6 * scale)
    e_batch = float(np.mean(case.error(batch.rollout(500), demo)))
    e_rls = float(np.mean(case.error(rls.rollout(500), demo)))
    assert e_rls <= case.threshold
    np.testing.assert_allclose(e_rls, e_batch, rtol=0.01)


def test_lwr_reaches_paper_accuracy_and_improves_with_more_basis_functions() -> None:
    # The paper's regression and basis width (h = 2.5 N): Quat-pDMP reported 0.008
    case = CASES[1]
    demo = case.demo(1000)
    errors = []
    for n_basis in (50, 100):
        dmp = make_dmp(case, n_basis, regression="lwr", width=2.5 * n_basis).fit(demo, DT)
        errors.append(float(np.mean(quaternion_distance(dmp.rollout(1000), demo))))
    assert errors[0] <= 0.01
    assert errors[1] <= 0.7 * errors[0]


def test_online_rls_adapts_to_a_new_cycle() -> None:
    # Fit one cycle, then stream the forcing targets of a larger one sample by sample
    m = Euclidean(3)
    old, new = position_cycle(500), position_cycle(500, size=0.16)  # same mean
    dmp = PeriodicDMP(m, alpha_z=ALPHA_Z, beta_z=BETA_Z, regression="rls", forgetting=0.99).fit(
        old, DT
    )
    target, _ = demo_forcing(m, new, DT, dmp.omega_, 48.0, 12.0, dmp.goal_, False)
    phase = 2 * np.pi * np.arange(500) / 500
    before = float(np.mean(euclidean_error(dmp.rollout(1000)[500:], new)))
    for _ in range(2):
        for k in range(500):
            dmp.partial_fit(phase[k], target[k])
    after = float(np.mean(euclidean_error(dmp.rollout(1000)[500:], new)))
    batch = float(np.mean(euclidean_error(make_dmp(CASES[0]).fit(new, DT).rollout(500), new)))
    assert before > 1e-2
    assert after <= 2e-4 and after <= 2.0 * batch


# ---------------------------------------------------------------------- serialisation and steps
@cases
@pytest.mark.parametrize(
    ("transport", "regression"), [(False, "lstsq"), (True, "rls")], ids=["default", "transport-rls"]
)
def test_json_round_trip_reproduces_the_rollout_bit_for_bit(
    case: Case, transport: bool, regression: str
) -> None:
    demo = case.demo(300)
    dmp = make_dmp(case, transport=transport, regression=regression).fit(demo, DT)
    d = dmp.to_dict()
    assert_plain_json(d)
    text = json.dumps(d, allow_nan=False)
    again = PeriodicDMP.from_dict(json.loads(text))
    assert again.get_params() == dmp.get_params()
    assert again.to_dict() == json.loads(text)  # a second round trip changes nothing
    np.testing.assert_array_equal(again.rollout(700), dmp.rollout(700))
    np.testing.assert_array_equal(
        again.rollout(50, frequency_scale=1.7, amplitude=0.8),
        dmp.rollout(50, frequency_scale=1.7, amplitude=0.8),
    )


@cases
def test_step_sequence_equals_rollout(case: Case) -> None:
    demo = case.demo(200)
    dmp = make_dmp(case).fit(demo, DT)
    state = dmp.initial_state()
    before = state.copy()
    ys = []
    for _ in range(450):  # more than two cycles: the phase wraps at 2 pi
        ys.append(state.y)
        state = dmp.step(state, DT)
        assert 0.0 <= state.phase < 2 * math.pi
    np.testing.assert_array_equal(before.y, dmp.initial_state().y)  # step returns a new state
    out = dmp.rollout(450)
    scale = float(np.abs(out).max())
    np.testing.assert_allclose(np.array(ys), out, rtol=0, atol=1e-12 * scale)


@cases
def test_step_velocity_integrates_to_the_next_point(case: Case) -> None:
    # DMPState.velocity is what a controller tracks: Exp_y(dt * velocity) is the next point
    demo = case.demo(200)
    dmp = make_dmp(case).fit(demo, DT)
    m = case.manifold
    state = dmp.initial_state()
    for _ in range(30):
        nxt = dmp.step(state, DT)
        assert nxt.velocity.shape == (m.dim,)
        expected = m.exp_coords(DT * nxt.velocity, state.y)
        np.testing.assert_allclose(nxt.y, expected, rtol=1e-12, atol=1e-12 * np.abs(expected).max())
        state = nxt


def test_rollout_starts_at_the_given_state_and_phase() -> None:
    case = CASES[1]
    demo = case.demo(400)
    dmp = make_dmp(case).fit(demo, DT)
    # starting on the cycle at phase 2 pi k / n continues the rollout from sample k
    full = dmp.rollout(600)
    state = dmp.initial_state()
    for _ in range(100):
        state = dmp.step(state, DT)
    part = dmp.rollout(500, y0=full[100], z0=state.z, phase=2 * np.pi * 100 / 400)
    assert_quaternion_equal(part, full[100:], atol=1e-10)
