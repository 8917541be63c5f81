"""Period and phase estimation (rpdmp.estimate_period, rpdmp.period.estimate_phase).

Demonstrations come from :func:`tests.test_skill.make_demo`: noisy cycles (5 % of the
amplitude), a drifting mean (10 % of the cycle) and a rate that varies by 10 % over the
recording. The "true period" is the recording's duration over its number of true cycles.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rpdmp import PeriodError, Skill, estimate_period
from rpdmp.period import estimate_phase

from .test_skill import make_demo

TWO_PI = 2.0 * math.pi


@pytest.mark.parametrize("rate", ["ramp", "wobble"])
@pytest.mark.parametrize("n_cycles", [3, 5, 10])
@pytest.mark.parametrize("seed", [0, 1])
def test_period_within_one_percent(n_cycles: int, rate: str, seed: int) -> None:
    demo = make_demo(n_cycles, rate=rate, seed=100 * n_cycles + seed, period=1.2 + 0.3 * seed)
    est = estimate_period(demo.t, demo.position)
    assert est == pytest.approx(demo.true_period, rel=0.01)


def test_period_from_position_and_orientation_together() -> None:
    demo = make_demo(4, rate="wobble", seed=7)
    x = np.concatenate([demo.position, demo.orientation], axis=1)
    assert estimate_period(demo.t, x) == pytest.approx(demo.true_period, rel=0.01)


def test_phase_follows_the_true_phase_and_marks_the_full_cycles() -> None:
    demo = make_demo(5.4, rate="ramp", seed=3)
    est = estimate_phase(demo.t, demo.position)
    assert est.n_cycles == 5
    true = demo.phase - demo.phase[est.start]
    assert np.abs(est.phase - true).max() < 0.05
    assert est.phase[est.start] == 0.0
    # start .. stop - 1 hold five full true cycles (to one sample: 0.025 rad at this rate)
    covered = demo.phase[est.stop - 1] - demo.phase[est.start]
    assert covered == pytest.approx(5 * TWO_PI, abs=0.06)
    assert est.period == pytest.approx(demo.true_period, rel=0.01)
    assert 0.0 < est.periodicity <= 1.0


def test_the_clean_cycle_is_perfectly_periodic() -> None:
    demo = make_demo(4, rate="ramp", seed=4, noise=0.0)
    noisy = make_demo(4, rate="ramp", seed=4)
    clean = estimate_phase(demo.t, demo.position).periodicity
    assert clean > 0.95
    assert estimate_phase(noisy.t, noisy.position).periodicity < clean


def test_jittered_offset_and_gappy_timestamps() -> None:
    demo = make_demo(5, rate="ramp", seed=5)
    rng = np.random.default_rng(5)
    # recorder timestamps: a Unix-epoch offset and +-1 ms jitter of a 4 ms sample period
    t_rec = 1.7e9 + demo.t + rng.uniform(-1e-3, 1e-3, demo.t.size)
    assert estimate_period(t_rec, demo.position) == pytest.approx(demo.true_period, rel=0.01)
    # 10 % of the samples dropped
    keep = np.sort(rng.choice(demo.t.size, int(0.9 * demo.t.size), replace=False))
    assert estimate_period(demo.t[keep], demo.position[keep]) == pytest.approx(
        demo.true_period, rel=0.01
    )


def test_the_sample_rate_does_not_matter() -> None:
    slow = make_demo(5, rate="wobble", seed=6, sample_rate=100.0)
    fast = make_demo(5, rate="wobble", seed=6, sample_rate=500.0)
    assert slow.true_period == pytest.approx(fast.true_period, rel=1e-3)
    a = estimate_period(slow.t, slow.position)
    b = estimate_period(fast.t, fast.position)
    assert a == pytest.approx(b, rel=0.005)


def test_a_constant_column_is_ignored() -> None:
    demo = make_demo(3, rate="ramp", seed=8)
    x = np.concatenate([demo.position, np.full((demo.t.size, 1), 0.7)], axis=1)
    assert estimate_period(demo.t, x) == pytest.approx(demo.true_period, rel=0.01)


# ---------------------------------------------------------------------- refusals
@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("dims", [1, 3])
def test_white_noise_has_no_clear_period(seed: int, dims: int) -> None:
    rng = np.random.default_rng(seed)
    t = np.arange(2000) / 250.0
    with pytest.raises(PeriodError, match="no clear period"):
        estimate_period(t, rng.standard_normal((t.size, dims)))


def test_a_random_walk_has_no_clear_period() -> None:
    rng = np.random.default_rng(9)
    t = np.arange(2000) / 250.0
    with pytest.raises(PeriodError, match="no clear period"):
        estimate_period(t, np.cumsum(rng.standard_normal((t.size, 3)), axis=0))


@pytest.mark.parametrize("n_cycles", [0.7, 1.0, 1.2, 1.4])
def test_fewer_than_one_and_a_half_cycles_are_refused(n_cycles: float) -> None:
    demo = make_demo(n_cycles, rate="ramp", seed=10)
    with pytest.raises(PeriodError, match=r"1\.5 .*cycles"):
        estimate_period(demo.t, demo.position)
    with pytest.raises(PeriodError, match=r"1\.5 .*cycles"):
        Skill().fit(demo.t, position=demo.position, orientation=demo.orientation)


def test_a_constant_signal_is_refused() -> None:
    t = np.arange(500) / 250.0
    with pytest.raises(PeriodError, match="constant"):
        estimate_period(t, np.full((t.size, 3), 0.25))


def test_period_error_is_a_value_error() -> None:
    assert issubclass(PeriodError, ValueError)


@pytest.mark.parametrize(
    ("t", "x", "match"),
    [
        (np.arange(5.0), np.zeros(5), "t: expected a 1-D array of at least 8"),
        (np.zeros((20, 2)), np.zeros(20), "t: expected a 1-D"),
        (np.arange(20.0), np.zeros((19, 2)), r"x: expected shape \(20, d\)"),
        (np.r_[np.arange(10.0), 5.0, np.arange(11.0, 20.0)], np.zeros(20), "t: .*increasing"),
        (np.arange(20.0), np.r_[np.zeros(10), np.nan, np.zeros(9)], "NaN"),
        (np.r_[np.arange(19.0), np.inf], np.zeros(20), "NaN or infinite"),
    ],
)
def test_invalid_arguments_are_refused(t: np.ndarray, x: np.ndarray, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        estimate_period(t, x)


# ---------------------------------------------------------------------- known failures
def test_a_dominant_second_harmonic_is_not_taken_for_the_period() -> None:
    """x(t) = cos(theta) + 3 cos(2 theta) repeats every 1.5 s, not every 0.75 s.

    At the half-period lag the signal does not repeat (its difference there is
    2 |cos theta|, a fifth of the signal's power), but that dip is below the YIN threshold and
    is taken as the period.
    """
    t = np.arange(int(6 * 1.5 * 250)) / 250.0
    th = TWO_PI * t / 1.5
    x = np.cos(th) + 3.0 * np.cos(2.0 * th)
    assert estimate_period(t, x) == pytest.approx(1.5, rel=0.01)


def test_phase_follows_a_rate_wobble_of_two_cycles_per_recording() -> None:
    """A +-5 % rate wobble with two periods over five cycles (a person speeding up and slowing
    down twice): the phase should still be tracked to 0.05 rad (0.8 % of a cycle)."""
    demo = make_demo(5, rate="wobble", seed=12, wobble_cycles=2.0)
    est = estimate_phase(demo.t, demo.position)
    err = est.phase - (demo.phase - demo.phase[est.start])
    assert np.abs(err).max() < 0.05
