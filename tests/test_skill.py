"""rpdmp.Skill: fitting multi-cycle demonstrations, one shared phase, JSON round trip, validation.

The demonstrations come from :func:`make_demo` (also used by ``bench/bench_skill.py``): a few
cycles of position, orientation and stiffness generated from one true phase, with noise, a
drifting mean and a rate that varies by 10 % over the recording. The fitted skill is compared
with the noise-free cycle at the same phases.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jsonschema
import numpy as np
import pytest
from numpy.typing import NDArray

import rpdmp
from rpdmp import NotFittedError, PeriodError, Skill
from rpdmp.skill import skill_schema
from rpdmp.testing import (
    assert_spd,
    assert_unit_quaternion,
    matrix_from_quaternion,
    quaternion_distance,
    quaternion_from_rotvec,
    spd_distance,
)

Array = NDArray[np.float64]
TWO_PI = 2.0 * math.pi
SCHEMA_PATH = Path(rpdmp.__file__).resolve().parent / "schemas" / "skill.schema.json"

# ---------------------------------------------------------------------- demonstrations
#: semi-axis of the position cycle along x (m): the cycle is 12 cm across
AMPLITUDE = 0.06
POSITION_CENTER = np.array([0.45, 0.05, 0.35])
#: the orientation cycle swings about ~0.5 rad around this (tilted, far from identity) rotation
ORIENTATION_CENTER = quaternion_from_rotvec(np.array([0.4, -2.2, 0.9]))
#: noise: 5 % of the amplitude per position axis; rad per rotation-vector axis; log-stiffness
POSITION_NOISE = 0.05 * AMPLITUDE
ORIENTATION_NOISE = 0.015
STIFFNESS_NOISE = 0.05
#: total drift of the mean over the recording: 10 % of the 12 cm cycle, 10 % of the 0.5 rad
#: swing, 10 % of stiffness
POSITION_DRIFT = 0.1 * 2.0 * AMPLITUDE
ORIENTATION_DRIFT = 0.05
STIFFNESS_DRIFT = 0.1

#: targets of the issue
POSITION_TARGET = 2e-3
ORIENTATION_TARGET = 0.01


def quaternion_multiply(a: Array, b: Array) -> Array:
    """Hamilton product of quaternions ``[..., 4]`` (w, x, y, z)."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def position_at(phase: Array, offset: Array | None = None) -> Array:
    """Noise-free position cycle ``[..., 3]`` (m): an ellipse with 2nd and 3rd harmonics."""
    a, th = AMPLITUDE, np.asarray(phase, dtype=float)
    p = np.stack(
        [
            a * np.cos(th) + 0.15 * a * np.cos(2 * th + 0.4),
            0.6 * a * np.sin(th) + 0.1 * a * np.sin(2 * th),
            0.3 * a * np.sin(2 * th) + 0.1 * a * np.cos(th) + 0.05 * a * np.sin(3 * th),
        ],
        axis=-1,
    )
    return p + POSITION_CENTER + (0.0 if offset is None else offset)


def rotvec_at(phase: Array) -> Array:
    """Rotation vector of the orientation cycle about its centre ``[..., 3]`` (rad)."""
    th = np.asarray(phase, dtype=float)
    return np.stack(
        [
            0.5 * np.sin(th),
            0.3 * np.cos(th) + 0.1 * np.sin(2 * th),
            0.2 * np.sin(th + 0.7) + 0.08 * np.cos(3 * th),
        ],
        axis=-1,
    )


def orientation_at(phase: Array, offset: Array | None = None) -> Array:
    """Noise-free orientation cycle ``[..., 4]``: ``exp(r(phase) + offset) * centre``.

    ``offset`` (a rotation vector) shifts the mean in the tangent space at the centre: that is
    how the drift of the mean is generated.
    """
    r = rotvec_at(phase) + (0.0 if offset is None else offset)
    return quaternion_multiply(quaternion_from_rotvec(r), ORIENTATION_CENTER)


def _rot_z(a: Array) -> Array:
    c, s, z, o = np.cos(a), np.sin(a), np.zeros_like(a), np.ones_like(a)
    return np.stack(
        [np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2
    )


def _rot_x(a: Array) -> Array:
    c, s, z, o = np.cos(a), np.sin(a), np.zeros_like(a), np.ones_like(a)
    return np.stack(
        [np.stack([o, z, z], -1), np.stack([z, c, -s], -1), np.stack([z, s, c], -1)], -2
    )


def stiffness_at(phase: Array, log_scale: Array | float = 0.0) -> Array:
    """Noise-free stiffness cycle ``[..., 3, 3]`` (N/m), eigenvalues 300 .. 3000.

    The principal axes turn once about z per cycle and rock about x; one eigenvalue breathes.
    ``log_scale`` multiplies the whole matrix by ``exp(log_scale)`` (the drift of the mean).
    """
    th = np.asarray(phase, dtype=float)
    r = _rot_z(th) @ _rot_x(0.4 * np.sin(th))
    lam = np.stack(np.broadcast_arrays(3000.0, 300.0, 1100.0 + 500.0 * np.sin(th + 0.5)), axis=-1)
    k = (r * lam[..., None, :]) @ np.swapaxes(r, -1, -2)
    k = 0.5 * (k + np.swapaxes(k, -1, -2))
    return k * np.exp(np.asarray(log_scale, dtype=float))[..., None, None]


def _sym_apply(a: Array, fun: Any) -> Array:
    lam, vec = np.linalg.eigh(a)
    return (vec * fun(lam)[..., None, :]) @ np.swapaxes(vec, -1, -2)


@dataclass(frozen=True)
class Demo:
    """A generated demonstration and the truth behind it."""

    t: Array
    phase: Array  #: true phase per sample (rad, unwrapped)
    position: Array
    orientation: Array
    stiffness: Array
    position_drift: Array  #: (T, 3) m, added to the cycle
    orientation_drift: Array  #: (T, 3) rad, rotation vector added at the centre
    stiffness_drift: Array  #: (T,) log-scale of the stiffness
    true_period: float  #: duration / number of cycles of the true phase

    @property
    def n_true_cycles(self) -> float:
        return float((self.phase[-1] - self.phase[0]) / TWO_PI)


def make_demo(
    n_cycles: float,
    *,
    rate: str = "ramp",
    seed: int = 0,
    period: float = 1.5,
    sample_rate: float = 250.0,
    noise: float = 1.0,
    wobble_cycles: float = 0.7,
) -> Demo:
    """``n_cycles`` noisy cycles at a rate that varies by 10 % over the recording.

    ``rate``: ``"ramp"`` (the frequency rises linearly from 0.95 to 1.05 of ``1 / period``) or
    ``"wobble"`` (a slow sinusoidal wobble of +-5 %, ``wobble_cycles`` periods of it over the
    recording). The start phase, the direction of the drift and the noise come from ``seed``;
    ``noise`` scales all noise levels (0 = noise free).
    """
    rng = np.random.default_rng(seed)
    n = int(round(n_cycles * period * sample_rate)) + 1
    t = np.arange(n) / sample_rate
    s = t / t[-1]
    f0 = 1.0 / period
    if rate == "ramp":
        freq = f0 * (0.95 + 0.10 * s)
    elif rate == "wobble":
        freq = f0 * (1.0 + 0.05 * np.sin(TWO_PI * wobble_cycles * s + rng.uniform(0.0, TWO_PI)))
    else:
        raise ValueError(f"rate: expected 'ramp' or 'wobble', got {rate!r}")
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (freq[1:] + freq[:-1]) * np.diff(t))])
    phase = TWO_PI * cum + rng.uniform(0.0, TWO_PI)
    true_period = float(t[-1] * TWO_PI / (phase[-1] - phase[0]))

    direction = rng.standard_normal(3)
    direction /= np.linalg.norm(direction)
    p_drift = POSITION_DRIFT * s[:, None] * direction
    o_dir = rng.standard_normal(3)
    o_drift = ORIENTATION_DRIFT * s[:, None] * o_dir / np.linalg.norm(o_dir)
    k_drift = STIFFNESS_DRIFT * s

    position = position_at(phase, p_drift) + noise * POSITION_NOISE * rng.standard_normal((n, 3))
    r = rotvec_at(phase) + o_drift
    q = quaternion_multiply(quaternion_from_rotvec(r), ORIENTATION_CENTER)
    q_noise = quaternion_from_rotvec(noise * ORIENTATION_NOISE * rng.standard_normal((n, 3)))
    orientation = quaternion_multiply(q_noise, q)
    k = stiffness_at(phase, k_drift)
    g = rng.standard_normal((n, 3, 3)) * (noise * STIFFNESS_NOISE / math.sqrt(2.0))
    sym = 0.5 * (g + np.swapaxes(g, -1, -2))
    half = _sym_apply(k, np.sqrt)
    stiffness = half @ _sym_apply(sym, np.exp) @ half
    stiffness = 0.5 * (stiffness + np.swapaxes(stiffness, -1, -2))
    return Demo(t, phase, position, orientation, stiffness, p_drift, o_drift, k_drift, true_period)


@dataclass(frozen=True)
class Reference:
    """The noise-free cycle at the phases of a rollout, with the mean drift of the used cycles."""

    position: Array
    orientation: Array
    stiffness: Array


def used_window(demo: Demo, skill: Skill) -> slice:
    """Samples of the full cycles the skill was fitted to (from ``fit_report_``)."""
    rep: dict[str, Any] = skill.fit_report_
    start = int(np.searchsorted(demo.t - demo.t[0], rep["t_phase0_s"] - 1e-9))
    return slice(start, start + int(rep["samples_used"]))


def reference(demo: Demo, skill: Skill, learned_phase: Array) -> Reference:
    """The noise-free demonstrated cycle at learned phases ``learned_phase`` of ``skill``.

    Phase 0 of the skill is the demo time ``fit_report_["t_phase0_s"]``; learned phase ``phi``
    is then true phase ``phase(t_phase0) + phi``. The skill models one stationary cycle, so its
    mean (the goal) is the mean over the cycles it used: the drift of the mean, averaged over
    those samples, is part of the reference (the drift itself cannot be reproduced by a
    periodic skill, and comparing with the drift-free cycle would count this known offset,
    up to 6 mm, as error).
    """
    w = used_window(demo, skill)
    ph = demo.phase[w.start] + np.asarray(learned_phase, dtype=float)
    return Reference(
        position_at(ph, demo.position_drift[w].mean(axis=0)),
        orientation_at(ph, demo.orientation_drift[w].mean(axis=0)),
        stiffness_at(ph, float(demo.stiffness_drift[w].mean())),
    )


@dataclass(frozen=True)
class CycleErrors:
    position_mean: float
    position_max: float
    orientation_mean: float
    orientation_max: float
    stiffness_mean: float
    stiffness_max: float


def cycle_errors(
    demo: Demo, skill: Skill, n_grid: int = 500, *, phase_shift: float = 0.0
) -> CycleErrors:
    """Errors of one rollout period of ``skill`` against the noise-free cycle, the learned
    phase taken ``phase_shift`` (rad) behind the true phase at the span's first sample.

    Position: Euclidean distance (m); orientation: S^3 distance ``arccos |q1 . q2|`` (rad);
    stiffness: affine-invariant distance.
    """
    dt = skill.period_ / n_grid
    out = skill.rollout(n_grid, dt=dt)
    ref = reference(demo, skill, TWO_PI * np.arange(n_grid) / n_grid + phase_shift)
    ep = np.linalg.norm(out["position"] - ref.position, axis=-1)
    eq = quaternion_distance(out["orientation"], ref.orientation)
    ek = spd_distance(out["stiffness"], ref.stiffness)
    return CycleErrors(
        float(ep.mean()), float(ep.max()), float(eq.mean()), float(eq.max()),
        float(ek.mean()), float(ek.max()),
    )  # fmt: skip


def phase_anchor(demo: Demo, skill: Skill, n_grid: int = 250) -> float:
    """The shift (rad) of the learned phase against the true phase at the span's first sample
    that fits the learned position cycle best to the noise-free one (to 0.0025 rad).

    Phase 0 sits at the first cycle boundary, which is placed from one side only; the mean
    cycle is averaged over every cycle, so the two differ by a few hundredths of a radian
    under a wavering rate."""
    out = skill.rollout(n_grid, dt=skill.period_ / n_grid)["position"]
    grid = TWO_PI * np.arange(n_grid) / n_grid
    shifts = np.linspace(-0.3, 0.3, 241)
    errs = [
        float(np.linalg.norm(out - reference(demo, skill, grid + s).position, axis=-1).mean())
        for s in shifts
    ]
    return float(shifts[int(np.argmin(errs))])


def fit_full(demo: Demo, **kwargs: Any) -> Skill:
    return Skill(n_basis=30, **kwargs).fit(
        demo.t, position=demo.position, orientation=demo.orientation, stiffness=demo.stiffness
    )


@pytest.fixture(scope="module")
def demo5() -> Demo:
    return make_demo(5, rate="wobble", seed=11)


@pytest.fixture(scope="module")
def skill5(demo5: Demo) -> Skill:
    return fit_full(demo5)


# ---------------------------------------------------------------------- fitting accuracy
@pytest.mark.parametrize(
    ("n_cycles", "rate", "seed"),
    [(3, "ramp", 0), (3, "wobble", 1), (5, "ramp", 2), (10, "wobble", 3)],
)
def test_fit_averages_noise_out_and_reaches_the_targets(
    n_cycles: int, rate: str, seed: int
) -> None:
    demo = make_demo(n_cycles, rate=rate, seed=seed)
    skill = fit_full(demo)
    assert skill.period_ == pytest.approx(demo.true_period, rel=0.01)
    # phase 0 within 2.4 % of a cycle of the true phase at the span's start (over 16 seeds of
    # the 10-cycle case: at most 0.105 rad); the cycle's shape compared at that alignment
    shift = phase_anchor(demo, skill)
    assert abs(shift) <= 0.15
    err = cycle_errors(demo, skill, phase_shift=shift)
    assert err.position_mean <= POSITION_TARGET
    assert err.orientation_mean <= ORIENTATION_TARGET
    # It averages the noise out instead of copying it: even its worst point is closer to the
    # truth than a typical noisy sample (|noise| ~ sqrt(3) * 3 mm = 5.2 mm and
    # sqrt(3) * 0.015 / 2 = 0.013 rad on S^3).
    assert err.position_max < math.sqrt(3.0) * POSITION_NOISE
    assert err.orientation_max < math.sqrt(3.0) * ORIENTATION_NOISE / 2.0
    # stiffness: 5 % noise per sample, the mean cycle within a few percent
    assert err.stiffness_mean < 0.03


def test_stiffness_rollout_is_spd_for_many_cycles(skill5: Skill) -> None:
    out = skill5.rollout(int(round(20 * skill5.period_ / 0.01)), dt=0.01)
    k = out["stiffness"]
    assert k.shape[1:] == (3, 3)
    assert_spd(k, rtol=1e-12)
    lam = np.linalg.eigvalsh(k)
    # the demonstrated eigenvalue range (300 .. 3000 N/m, +-10 % drift) is kept
    assert lam.min() > 250.0 and lam.max() < 3600.0


def test_fit_report_gives_period_cycles_and_spread(demo5: Demo, skill5: Skill) -> None:
    rep: dict[str, Any] = skill5.fit_report_
    assert rep["period_s"] == skill5.period_
    assert rep["period_given"] is False
    # cycles used: the full cycles inside the recording
    assert rep["n_cycles"] == skill5.n_cycles_
    assert math.floor(demo5.n_true_cycles) - 1 <= rep["n_cycles"] <= math.floor(demo5.n_true_cycles)
    # the phase-0 time lies within the first cycle of the demonstration
    assert 0.0 <= rep["t_phase0_s"] < demo5.true_period * 1.1
    assert rep["samples_used"] == pytest.approx(
        rep["n_cycles"] * demo5.true_period * 250.0, rel=0.1
    )
    chans = rep["channels"]
    assert set(chans) == {"position", "orientation", "stiffness"}
    # the cycle-to-cycle spread is the noise: RMS distance of a sample to the mean cycle
    assert chans["position"]["spread_mean"] == pytest.approx(
        math.sqrt(3.0) * POSITION_NOISE, rel=0.15
    )
    assert chans["orientation"]["spread_mean"] == pytest.approx(
        math.sqrt(3.0) * ORIENTATION_NOISE / 2.0, rel=0.15
    )
    for c in chans.values():
        assert c["spread_max_cycle"] >= c["spread_mean"] * 0.8
        assert 0.0 <= c["cycle_fit_error_mean"] <= c["cycle_fit_error_max"]


def test_explicit_period_is_used_as_given() -> None:
    demo = make_demo(4, rate="ramp", seed=5, noise=0.0)
    skill = Skill(n_basis=30).fit(demo.t, position=demo.position, period=1.4)
    assert skill.period_ == 1.4
    assert skill.fit_report_["period_given"] is True
    assert skill.fit_report_["n_cycles"] == math.floor(demo.t[-1] / 1.4)


def test_explicit_period_shorter_than_the_recording_is_refused() -> None:
    demo = make_demo(0.8, seed=6)
    with pytest.raises(PeriodError, match="shorter than one period"):
        Skill().fit(demo.t, position=demo.position, period=1.5)


def test_quaternion_sign_flips_do_not_change_the_skill() -> None:
    demo = make_demo(3, seed=7)
    flips = np.where(np.random.default_rng(7).random(demo.t.size) < 0.5, -1.0, 1.0)
    a = Skill(n_basis=20).fit(demo.t, orientation=demo.orientation)
    b = Skill(n_basis=20).fit(demo.t, orientation=demo.orientation * flips[:, None])
    qa = a.rollout(300)["orientation"]
    qb = b.rollout(300)["orientation"]
    assert float(quaternion_distance(qa, qb).max()) < 1e-9


def test_so3_orientation_matches_the_quaternion_skill() -> None:
    demo = make_demo(3, seed=8)
    sq = Skill(n_basis=20).fit(demo.t, orientation=demo.orientation)
    rot = matrix_from_quaternion(demo.orientation)
    sr = Skill(n_basis=20, orientation="so3").fit(demo.t, orientation=rot)
    oq = sq.rollout(400)
    orr = sr.rollout(400)
    assert orr["rotation_matrix"].shape == (400, 3, 3)
    assert_unit_quaternion(orr["orientation"], atol=1e-9)
    np.testing.assert_allclose(
        matrix_from_quaternion(orr["orientation"]), orr["rotation_matrix"], atol=1e-9
    )
    # same demonstration, two manifolds: the same skill up to the fit's averaging
    assert float(quaternion_distance(oq["orientation"], orr["orientation"]).max()) < 2e-3


# ---------------------------------------------------------------------- one shared phase
def test_channels_stay_in_step_over_100_cycles(demo5: Demo, skill5: Skill) -> None:
    """Generated from one phase, the channels keep their phase relation for 100 cycles."""
    n = 150  # samples per cycle
    out = skill5.rollout(102 * n, dt=skill5.period_ / n)
    # Cycle 1 holds a small start transient (the state at phase 0 was fitted on a finer grid
    # than this dt); from cycle 2 on, cycle 102 is cycle 2 for every channel: no channel has
    # drifted against the others (a 1e-4 relative frequency mismatch would shift one by
    # 0.06 rad after 100 cycles: ~4 mm, ~0.03 rad)
    first, last = slice(n, 2 * n), slice(101 * n, 102 * n)
    dp = np.linalg.norm(out["position"][last] - out["position"][first], axis=-1)
    dq = quaternion_distance(out["orientation"][last], out["orientation"][first])
    dk = spd_distance(out["stiffness"][last], out["stiffness"][first])
    assert dp.max() < 1e-6 and dq.max() < 1e-6 and dk.max() < 1e-6
    # and the relation between channels is the demonstrated one, not merely a fixed one
    ph = skill5.phases(n, dt=skill5.period_ / n)
    ref = reference(demo5, skill5, ph)
    assert np.linalg.norm(out["position"][last] - ref.position, axis=-1).mean() < POSITION_TARGET
    assert quaternion_distance(out["orientation"][last], ref.orientation).mean() < (
        ORIENTATION_TARGET
    )


def _interp_cycle(cycle: Array, phase: float) -> Array:
    """Linear interpolation of a cycle sampled on a uniform phase grid (sample 0 at phase 0)."""
    n = cycle.shape[0]
    u = (phase % TWO_PI) / TWO_PI * n
    i = int(math.floor(u)) % n
    a = u - math.floor(u)
    return np.asarray((1.0 - a) * cycle[i] + a * cycle[(i + 1) % n], dtype=float)


def test_step_with_an_external_frequency_keeps_all_channels_on_one_phase(skill5: Skill) -> None:
    """A partner's wavering frequency (+-30 %) for 100 cycles: every channel follows it."""
    n_grid = 3000
    cycle = skill5.rollout(n_grid, dt=skill5.period_ / n_grid)
    dt = 0.01
    om0 = skill5.omega_
    state = skill5.initial_state()
    total = 0.0
    worst_p = worst_q = worst_k = 0.0
    n_steps = int(round(100 * skill5.period_ / dt))
    for k in range(n_steps):
        om = om0 * (1.0 + 0.3 * math.sin(TWO_PI * k * dt / (7.3 * skill5.period_)))
        state = skill5.step(state, dt, omega=om)
        total += om * dt
        if k >= n_steps - int(skill5.period_ / dt) * 3:  # the last three cycles
            for ch in state.channels.values():
                assert ch.phase == state.phase
            vals = state.values
            ph = state.phase
            worst_p = max(worst_p, float(np.linalg.norm(vals["position"] - _interp_cycle(
                cycle["position"], ph))))  # fmt: skip
            q_ref = _interp_cycle(cycle["orientation"], ph)
            q_ref /= np.linalg.norm(q_ref)
            worst_q = max(worst_q, float(quaternion_distance(vals["orientation"], q_ref)))
            worst_k = max(
                worst_k,
                float(spd_distance(vals["stiffness"], _interp_cycle(cycle["stiffness"], ph))),
            )
    assert state.phase == pytest.approx(total % TWO_PI, abs=1e-9)
    # each channel is where the learned cycle is at the shared phase (the DMP is frequency
    # invariant in phase; what is left is the integration error of the larger steps)
    assert worst_p < 1e-3
    assert worst_q < 5e-3
    assert worst_k < 0.02


def test_step_sequence_equals_rollout(skill5: Skill) -> None:
    n, dt = 600, 0.002
    out = skill5.rollout(n, dt=dt)
    state = skill5.initial_state()
    pos, ori, stiff = [], [], []
    for _ in range(n):
        v = state.values
        pos.append(v["position"])
        ori.append(v["orientation"])
        stiff.append(v["stiffness"])
        state = skill5.step(state, dt)
    np.testing.assert_allclose(np.array(pos), out["position"], rtol=0, atol=1e-10)
    np.testing.assert_allclose(np.array(ori), out["orientation"], rtol=0, atol=1e-10)
    # step() accumulates the phase by addition, rollout() computes it in one batch: rounding
    # differs, so compare relative to each matrix's size (off-diagonals can be near zero)
    stiff_arr = np.array(stiff)
    scale = np.linalg.norm(out["stiffness"], axis=(1, 2))[:, None, None]
    assert np.all(np.abs(stiff_arr - out["stiffness"]) <= 1e-10 * scale)
    assert_spd(stiff_arr, rtol=1e-12)


def test_initial_state_is_phase_zero_of_the_rollout(skill5: Skill) -> None:
    state = skill5.initial_state()
    out = skill5.rollout(1)
    assert state.phase == 0.0
    np.testing.assert_array_equal(state.values["position"], out["position"][0])
    np.testing.assert_array_equal(state.values["orientation"], out["orientation"][0])


def test_double_frequency_traces_the_same_path_in_half_the_time(skill5: Skill) -> None:
    dt = 0.002
    n = int(round(skill5.period_ / dt))
    slow = skill5.rollout(2 * n, dt=dt)
    fast = skill5.rollout(n, dt=dt, frequency_scale=2.0)
    ep = np.linalg.norm(fast["position"] - slow["position"][::2], axis=-1)
    eq = quaternion_distance(fast["orientation"], slow["orientation"][::2])
    ek = spd_distance(fast["stiffness"], slow["stiffness"][::2])
    # (the differences are the integration error of steps twice as long: halving dt at the
    # same frequency changes the stiffness by the same ~1e-3)
    assert ep.max() < 1e-4 and eq.max() < 1e-3 and ek.max() < 5e-3
    # one full cycle in half the period: half-way round after a quarter, back after a half
    # (within the rounding of the period to whole steps, < 1 mm at this speed)
    assert np.linalg.norm(fast["position"][n // 4] - fast["position"][0]) > 0.05
    assert np.linalg.norm(fast["position"][n // 2] - fast["position"][0]) < 1e-3


# ---------------------------------------------------------------------- JSON round trip
def _configs() -> list[tuple[str, dict[str, Any], dict[str, Any]]]:
    return [
        ("full", {}, {"position": 1, "orientation": 1, "stiffness": 1}),
        ("position only", {}, {"position": 1}),
        ("so3", {"orientation": "so3"}, {"orientation": 1, "position": 1}),
        ("spd2", {}, {"stiffness": 2}),
        ("extra channel", {}, {"position": 1, "extra": 1}),
    ]


def _fit_config(demo: Demo, params: dict[str, Any], chans: dict[str, Any]) -> Skill:
    kw: dict[str, Any] = {}
    if "position" in chans:
        kw["position"] = demo.position
    if "orientation" in chans:
        kw["orientation"] = (
            matrix_from_quaternion(demo.orientation)
            if params.get("orientation") == "so3"
            else demo.orientation
        )
    if chans.get("stiffness") == 1:
        kw["stiffness"] = demo.stiffness
    elif chans.get("stiffness") == 2:
        kw["stiffness"] = demo.stiffness[:, :2, :2]  # the task plane x-y
    if "extra" in chans:
        grip = (
            0.02
            + 0.01 * np.sin(demo.phase)
            + 0.001 * np.random.default_rng(3).standard_normal(demo.t.size)
        )
        kw["extra"] = {"gripper": grip, "force": np.stack([np.cos(demo.phase)] * 2, axis=1)}
    return Skill(n_basis=15, **params).fit(demo.t, **kw)


@pytest.fixture(scope="module")
def schema() -> dict[str, Any]:
    with SCHEMA_PATH.open(encoding="utf-8") as f:
        s: dict[str, Any] = json.load(f)
    jsonschema.Draft202012Validator.check_schema(s)
    return s


def test_the_shipped_schema_is_the_one_the_library_serves(schema: dict[str, Any]) -> None:
    assert skill_schema() == schema


@pytest.mark.parametrize(("label", "params", "chans"), _configs(), ids=[c[0] for c in _configs()])
def test_json_round_trip_is_bit_identical_and_schema_valid(
    label: str, params: dict[str, Any], chans: dict[str, Any], schema: dict[str, Any]
) -> None:
    demo = make_demo(3, seed=21, sample_rate=125.0)
    skill = _fit_config(demo, params, chans)
    doc = skill.to_dict()
    text = json.dumps(doc, allow_nan=False)  # strict JSON: no NaN or Infinity
    loaded = json.loads(text)
    jsonschema.Draft202012Validator(schema).validate(loaded)
    again = Skill.from_dict(loaded)
    a = skill.rollout(700, dt=0.002)
    b = again.rollout(700, dt=0.002)
    assert set(a) == set(b)
    for key in a:
        assert np.array_equal(a[key], b[key]), key
    assert again.period_ == skill.period_
    assert json.dumps(again.to_dict(), allow_nan=False) == text
    if chans.get("stiffness") == 2:
        assert a["stiffness"].shape == (700, 2, 2)
        assert_spd(a["stiffness"], rtol=1e-12)
    if "extra" in chans:
        assert a["gripper"].shape == (700, 1) and a["force"].shape == (700, 2)
    if params.get("orientation") == "so3":
        assert a["rotation_matrix"].shape == (700, 3, 3)


def test_a_loaded_skill_steps_bit_identically(skill5: Skill) -> None:
    again = Skill.from_dict(json.loads(json.dumps(skill5.to_dict())))
    a, b = skill5.initial_state(), again.initial_state()
    for k in range(300):
        om = skill5.omega_ * (1.0 + 0.2 * math.sin(0.05 * k))
        a = skill5.step(a, 0.002, omega=om)
        b = again.step(b, 0.002, omega=om)
    assert a.phase == b.phase
    for name in ("position", "orientation", "stiffness"):
        assert np.array_equal(a.values[name], b.values[name]), name


def test_a_skill_with_a_given_period_round_trips(schema: dict[str, Any]) -> None:
    demo = make_demo(3, seed=22, sample_rate=125.0)
    skill = Skill(n_basis=15, orientation="so3").fit(
        demo.t, orientation=demo.orientation, period=demo.true_period
    )
    doc = json.loads(json.dumps(skill.to_dict(), allow_nan=False))
    jsonschema.Draft202012Validator(schema).validate(doc)
    assert doc["fit_report"]["period_given"] is True
    a = skill.rollout(400)
    b = Skill.from_dict(doc).rollout(400)
    assert all(np.array_equal(a[k], b[k]) for k in a)


def test_schema_rejects_documents_that_are_not_skills(
    skill5: Skill, schema: dict[str, Any]
) -> None:
    validator = jsonschema.Draft202012Validator(schema)
    doc = json.loads(json.dumps(skill5.to_dict()))
    assert validator.is_valid(doc)
    bad_format = {**doc, "format": "rpdmp.periodic_dmp"}
    no_channels = {**doc, "channels": {}}
    bad_weights = json.loads(json.dumps(doc))
    bad_weights["channels"]["position"]["weights"] = "zeros"
    for bad in (bad_format, no_channels, bad_weights):
        assert not validator.is_valid(bad)


# ---------------------------------------------------------------------- validation
@pytest.fixture(scope="module")
def small() -> Demo:
    return make_demo(3, seed=31, sample_rate=100.0)


def _bad_fit_cases(d: Demo) -> list[tuple[str, dict[str, Any], str]]:
    n = d.t.size
    nan_p = d.position.copy()
    nan_p[10, 1] = np.nan
    q = d.orientation.copy()
    q[5] *= 1.1
    k = d.stiffness.copy()
    k[7] = np.diag([1000.0, -5.0, 800.0])
    k_asym = d.stiffness.copy()
    k_asym[3, 0, 1] += 100.0
    t_back = d.t.copy()
    t_back[20] = t_back[19]
    t_nan = d.t.copy()
    t_nan[4] = np.nan
    return [
        ("position shape", {"position": d.position[:, :2]}, "position"),
        ("position length", {"position": d.position[:-3]}, "position"),
        ("orientation shape", {"orientation": d.orientation[:, :3]}, "orientation"),
        ("orientation length", {"orientation": d.orientation[1:]}, "orientation"),
        ("stiffness shape", {"stiffness": np.zeros((n, 4, 4))}, "stiffness"),
        ("stiffness rectangular", {"stiffness": d.stiffness[:, :, :2]}, "stiffness"),
        ("position NaN", {"position": nan_p}, "position: contains NaN"),
        ("non-unit quaternion", {"orientation": q}, "orientation: quaternion .* not unit"),
        ("non-SPD stiffness", {"stiffness": k}, "stiffness: .*not positive definite"),
        ("asymmetric stiffness", {"stiffness": k_asym}, "stiffness: .*not symmetric"),
        ("t not increasing", {"t": t_back, "position": d.position}, "t: .*strictly increasing"),
        ("t NaN", {"t": t_nan, "position": d.position}, "t: contains NaN"),
        ("t 2-D", {"t": d.t[:, None], "position": d.position}, "t: expected a 1-D"),
        ("no channels", {}, "channels: give at least one"),
        ("reserved extra name", {"extra": {"position": d.position}}, "extra: .*reserved"),
        ("extra length", {"extra": {"grip": d.t[:-1]}}, "grip: expected"),
        (
            "period negative",
            {"position": d.position, "period": -1.0},
            "period: expected a positive",
        ),
    ]


_CASE_IDS = [c[0] for c in _bad_fit_cases(make_demo(1.7, sample_rate=20.0, seed=0))]


@pytest.mark.parametrize("case", range(len(_CASE_IDS)), ids=_CASE_IDS)
def test_fit_refuses_invalid_input_naming_the_argument(case: int, small: Demo) -> None:
    _, kwargs, match = _bad_fit_cases(small)[case]
    t = kwargs.pop("t", small.t)
    with pytest.raises(ValueError, match=match):
        Skill(n_basis=15).fit(t, **kwargs)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"orientation": "euler"}, "orientation: expected one of"),
        ({"n_basis": 1}, "n_basis"),
        ({"alpha_z": -1.0}, "alpha_z"),
        ({"samples_per_cycle": 10}, "samples_per_cycle"),
        ({"harmonics": 0}, "harmonics"),
        ({"regression": "magic"}, "regression"),
    ],
)
def test_constructor_refuses_invalid_options(kwargs: dict[str, Any], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        Skill(**kwargs)


def test_a_constant_demonstration_is_refused(small: Demo) -> None:
    still = np.broadcast_to(small.position[0], small.position.shape)
    with pytest.raises(PeriodError, match="constant"):
        Skill().fit(small.t, position=still)


def test_white_noise_is_refused_as_having_no_clear_period() -> None:
    rng = np.random.default_rng(41)
    t = np.arange(1500) / 250.0
    with pytest.raises(PeriodError, match="no clear period"):
        Skill().fit(t, position=0.4 + 0.01 * rng.standard_normal((t.size, 3)))


def test_using_a_skill_before_fit_is_refused() -> None:
    skill = Skill()
    with pytest.raises(NotFittedError, match="not fitted"):
        skill.rollout(10)
    with pytest.raises(NotFittedError, match="not fitted"):
        skill.initial_state()
    with pytest.raises(NotFittedError, match="not fitted"):
        skill.to_dict()
    assert issubclass(NotFittedError, ValueError)


def test_rollout_refuses_invalid_arguments(skill5: Skill) -> None:
    with pytest.raises(ValueError, match="dt"):
        skill5.rollout(10, dt=0.0)
    with pytest.raises(ValueError, match="n_steps"):
        skill5.rollout(0)
    with pytest.raises(ValueError, match="frequency_scale"):
        skill5.rollout(10, frequency_scale=-1.0)


def test_from_dict_refuses_wrong_documents(skill5: Skill) -> None:
    doc = json.loads(json.dumps(skill5.to_dict()))
    with pytest.raises(ValueError, match=r"format: expected 'rpdmp\.skill'"):
        Skill.from_dict({**doc, "format": "something.else"})
    with pytest.raises(ValueError, match="version: unsupported version 2"):
        Skill.from_dict({**doc, "version": 2})
    with pytest.raises(ValueError, match="d: expected a dict"):
        Skill.from_dict([doc])  # type: ignore[arg-type]
    missing = {k: v for k, v in doc.items() if k != "period"}
    with pytest.raises(ValueError, match="period: missing"):
        Skill.from_dict(missing)
    with pytest.raises(ValueError, match="channels: expected a non-empty"):
        Skill.from_dict({**doc, "channels": {}})
    off = json.loads(json.dumps(doc))
    off["channels"]["orientation"]["omega"] *= 1.001
    with pytest.raises(ValueError, match=r"channels\.orientation\.omega"):
        Skill.from_dict(off)


# ---------------------------------------------------------------------- known failures
@pytest.mark.parametrize("constant", ["stiffness", "orientation"])
def test_a_constant_channel_does_not_block_the_fit(constant: str) -> None:
    """A fixed stiffness (or a fixed orientation) next to a periodic position is a valid skill.

    The constant channel's chart coordinates are rounding noise (~1e-32); scaling them to unit
    variance for the period estimate makes them ~1e16 and every real column is then dropped as
    "constant".
    """
    demo = make_demo(4, seed=51)
    n = demo.t.size
    fixed = {
        "stiffness": np.broadcast_to(np.diag([1000.0, 500.0, 800.0]), (n, 3, 3)),
        "orientation": np.broadcast_to(quaternion_from_rotvec(np.array([0.3, -0.2, 0.5])), (n, 4)),
    }[constant]
    kwargs: dict[str, Any] = {"position": demo.position, constant: fixed}
    skill = Skill(n_basis=20).fit(demo.t, **kwargs)
    assert skill.period_ == pytest.approx(demo.true_period, rel=0.01)
    out = skill.rollout(1000)
    np.testing.assert_allclose(out[constant], np.broadcast_to(fixed[0], out[constant].shape),
                               rtol=1e-9, atol=1e-9)  # fmt: skip


def test_a_narrow_figure_eight_is_fitted_with_its_full_period() -> None:
    """A figure-eight 4 cm wide and 12 cm tall repeats every 1.5 s, not every 0.75 s.

    Its vertical axis (the larger one) moves at twice the frequency; half a period later only
    the narrow horizontal axis differs, which the coarse period search takes for a repeat.
    """
    t = np.arange(int(6 * 1.5 * 250)) / 250.0
    th = TWO_PI * t / 1.5
    rng = np.random.default_rng(52)
    p = np.stack([0.02 * np.sin(th), np.full_like(th, 0.1), 0.4 + 0.06 * np.sin(2 * th)], axis=1)
    p += 0.001 * rng.standard_normal(p.shape)
    skill = Skill(n_basis=20).fit(t, position=p)
    assert skill.period_ == pytest.approx(1.5, rel=0.01)


def test_fit_reaches_the_targets_under_a_rate_wobble_of_two_cycles_per_recording() -> None:
    """+-5 % rate wobble, two wobble periods over five cycles: the phase model (a degree-5
    polynomial of time) cannot follow it, phase 0 lands ~0.1 rad off and the mean cycle blurs."""
    demo = make_demo(5, rate="wobble", seed=53, wobble_cycles=2.0)
    skill = fit_full(demo)
    err = cycle_errors(demo, skill)
    assert err.position_mean <= POSITION_TARGET
    assert err.orientation_mean <= ORIENTATION_TARGET
