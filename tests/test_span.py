"""The periodic part of a real-looking recording: span, whole cycles, period, errors, flags.

Recordings come from :func:`rpdmp.testing.realistic_recording`: rest at the home pose, an
approach, cycles at a rate wavering by 10 % with tremor and noise (5 %), a retreat and rest.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from rpdmp import PeriodError, PeriodicDMP, Skill
from rpdmp.manifolds import Euclidean
from rpdmp.testing import Recording, realistic_recording


def fit(rec: Recording, **kwargs: Any) -> Skill:
    return Skill().fit(
        rec.t,
        position=rec.position,
        orientation=rec.orientation,
        stiffness=rec.stiffness,
        **kwargs,
    )


@pytest.mark.parametrize(("n_cycles", "seed"), [(3, 0), (7, 1), (12, 2)])
def test_the_periodic_part_is_found_between_approach_and_retreat(n_cycles: int, seed: int) -> None:
    rec = realistic_recording(n_cycles, seed=seed, stiffness=seed == 1)
    skill = fit(rec)
    rep = skill.fit_report_
    span = rep["span"]
    # the kept span is the true periodic part to well within half a cycle at both ends
    assert abs(span["start_s"] - rec.start_s) < 0.25 * rec.period
    assert abs(span["end_s"] - rec.end_s) < 0.25 * rec.period
    assert span["n_cycles"] == skill.n_cycles_ == rep["n_cycles"] == n_cycles
    assert skill.period_ == pytest.approx(rec.period, rel=0.01)
    assert rep["period_verified"] is True and rep["period_source"] == "estimated"
    assert rep["warnings"] == []
    # approach and retreat are left out: the shape error is at the recording's own spread
    for name, shape in rep["errors"]["shape"].items():
        assert shape["mean"] <= 1.5 * rep["errors"]["spread"][name]["mean"], name


def test_errors_have_names_units_and_timing_counts_the_rate_wobble() -> None:
    rec = realistic_recording(8, seed=3, stiffness=True)
    errors = fit(rec).fit_report_["errors"]
    assert set(errors) == {"shape", "timing", "spread"}
    for kind in errors.values():
        assert set(kind) == {"position", "orientation", "stiffness"}
        assert kind["position"]["unit"] == "m" and kind["orientation"]["unit"] == "rad"
        assert kind["stiffness"]["unit"] == "N/m"
        for e in kind.values():
            assert 0.0 < e["mean"] <= e["max"]
    # a wavering rate shifts the recording against a model run at a constant rate
    assert errors["timing"]["position"]["mean"] > 2.0 * errors["shape"]["position"]["mean"]


def test_a_window_that_includes_the_approach_is_flagged() -> None:
    rec = realistic_recording(6, seed=4)
    skill = fit(rec, period=rec.period, start=0.0, end=rec.t[-1])
    rep = skill.fit_report_
    assert rep["span"]["start_s"] < rec.start_s - 0.5 * rec.period
    # the approach and retreat inflate the cycle-to-cycle spread: the fit says so
    assert any(w.startswith("position: the cycles differ") for w in rep["warnings"])
    assert (
        rep["errors"]["spread"]["position"]["mean"]
        > 5 * fit(rec).fit_report_["errors"]["spread"]["position"]["mean"]
    )


def test_a_user_window_is_used_as_given() -> None:
    rec = realistic_recording(8, seed=5)
    start, end = rec.start_s + 1.0, rec.end_s - 1.0
    rep = fit(rec, start=start, end=end).fit_report_
    assert rep["span"]["start_s"] >= start - 1e-9
    assert rep["span"]["end_s"] <= end + 0.1 * rec.period


def test_one_recorded_period_declared_as_such_fits_like_a_periodic_dmp() -> None:
    rec = realistic_recording(1, rest_s=0, approach_s=0, retreat_s=0, rate_wobble=0.0, seed=6)
    n = rec.t.size
    dt = float(rec.t[1] - rec.t[0])
    skill = Skill(n_basis=30).fit(rec.t, position=rec.position, one_period=True)
    rep = skill.fit_report_
    assert skill.period_ == pytest.approx(n * dt, rel=1e-12)
    assert rep["n_cycles"] == 1 and rep["period_verified"] is False
    assert rep["period_source"] == "one_period" and rep["warnings"]
    # the same as a PeriodicDMP on that period
    dmp = PeriodicDMP(Euclidean(3), n_basis=30).fit(rec.position, dt)
    err_dmp = np.linalg.norm(dmp.rollout(n) - rec.position, axis=1).mean()
    assert rep["errors"]["shape"]["position"]["mean"] < 1.2 * err_dmp + 1e-4


def test_a_given_period_of_exactly_the_recording_works() -> None:
    # one period of N samples: its period is N dt, one sample interval longer than t[-1] - t[0]
    rec = realistic_recording(1, rest_s=0, approach_s=0, retreat_s=0, rate_wobble=0.0, seed=7)
    n, dt = rec.t.size, float(rec.t[1] - rec.t[0])
    skill = Skill().fit(rec.t, position=rec.position, period=n * dt)
    assert skill.n_cycles_ == 1 and skill.fit_report_["period_verified"] is False


def test_one_period_undeclared_is_refused_with_what_to_do() -> None:
    rec = realistic_recording(1, seed=8)
    with pytest.raises(PeriodError, match=r"record more cycles .*, or declare the recording one"):
        fit(rec)


def test_a_period_from_fewer_than_two_repetitions_is_never_reported_unflagged() -> None:
    rec = realistic_recording(1, rest_s=0, approach_s=0, retreat_s=0, seed=9)
    with pytest.raises(PeriodError, match="two whole cycles at least"):
        fit(rec)


def test_no_repeating_part_says_what_was_found() -> None:
    rec = realistic_recording(0, seed=10)
    with pytest.raises(PeriodError, match=r"best candidate") as e:
        fit(rec)
    assert e.value.best_period is not None and e.value.best_period > 0
    assert e.value.best_difference is not None


def test_period_of_exactly_repeated_cycles_is_exact_and_cycles_are_whole() -> None:
    n, k, dt = 401, 6, 0.004
    phase = 2.0 * math.pi * np.arange(n * k) / n
    x = np.stack([np.cos(phase), 0.5 * np.sin(phase) + 0.2 * np.sin(2 * phase), 0 * phase], 1)
    skill = Skill().fit(dt * np.arange(n * k), position=0.05 * x)
    assert skill.period_ == pytest.approx(n * dt, rel=2e-4)
    assert float(skill.fit_report_["n_cycles"]).is_integer()


def test_a_tiny_period_is_refused_before_any_work() -> None:
    rec = realistic_recording(3, seed=11)
    with pytest.raises(ValueError, match=r"^period: 1e-07 s holds fewer than 8 samples"):
        fit(rec, period=1e-7)


def test_huge_positions_are_refused_naming_the_channel() -> None:
    rec = realistic_recording(3, seed=12)
    with pytest.raises(ValueError, match=r"^position: values up to 1e\+300"):
        Skill().fit(rec.t, position=rec.position * 0 + 1e300)


def test_a_coarse_rollout_step_is_refused_with_the_stable_limit() -> None:
    rec = realistic_recording(3, seed=13)
    skill = Skill().fit(rec.t, position=rec.position)
    with pytest.raises(ValueError, match=r"^dt: 0\.1 s is too coarse .* stable up to"):
        skill.rollout(20, dt=0.1)
    with pytest.raises(ValueError, match=r"^n_steps: .* more than"):
        skill.rollout(10**9)


def test_impossible_sizes_are_refused_naming_the_argument() -> None:
    with pytest.raises(ValueError, match=r"^n_basis: at most"):
        Skill(n_basis=10**6)
    with pytest.raises(ValueError, match=r"^samples_per_cycle: at most"):
        Skill(samples_per_cycle=10**7)
    with pytest.raises(ValueError, match=r"^harmonics: at most"):
        Skill(harmonics=10**5)


def test_a_full_turn_is_refused_naming_orientation() -> None:
    n = 2000
    t = np.arange(n) * 0.004
    angle = 2.0 * math.pi * 4 * np.arange(n) / n  # four full turns about z
    q = np.stack([np.cos(angle / 2), 0 * angle, 0 * angle, np.sin(angle / 2)], axis=1)
    p = np.stack([np.cos(angle), np.sin(angle), 0 * angle], axis=1) * 0.05
    with pytest.raises(ValueError, match=r"^orientation: .*full revolution"):
        Skill().fit(t, position=p, orientation=q, period=2.0)


def test_find_span_and_fit_agree() -> None:
    rec = realistic_recording(5, seed=14)
    span = Skill().find_span(rec.t, position=rec.position, orientation=rec.orientation)
    skill = Skill().fit(rec.t, position=rec.position, orientation=rec.orientation)
    assert span.n_cycles == skill.n_cycles_ and span.period == pytest.approx(skill.period_)
    assert rec.t[span.start] - rec.t[0] == pytest.approx(skill.fit_report_["span"]["start_s"])


def test_the_generator_is_seeded_and_variants_hold_what_they_say() -> None:
    a, b = realistic_recording(4, seed=3), realistic_recording(4, seed=3)
    np.testing.assert_array_equal(a.position, b.position)
    one = realistic_recording(1, rest_s=0, approach_s=0, retreat_s=0, rate_wobble=0.0)
    assert one.t.size == round(1.6 * 250.0) and one.start_s == 0.0
    assert realistic_recording(3, stiffness=True).stiffness is not None
    wander = realistic_recording(0)
    assert np.all(np.isnan(wander.phase))


def test_so3_orientation_reports_the_same_errors_as_quaternions() -> None:
    rec = realistic_recording(5, seed=15)
    q = Skill().fit(rec.t, position=rec.position, orientation=rec.orientation).fit_report_
    r = (
        Skill(orientation="so3")
        .fit(rec.t, position=rec.position, orientation=rec.orientation)
        .fit_report_
    )
    for kind in ("shape", "timing", "spread"):
        a, b = q["errors"][kind]["orientation"], r["errors"][kind]["orientation"]
        assert b["mean"] == pytest.approx(a["mean"], rel=0.1), kind


def _clean_cycles(n_harmonics: int) -> tuple[np.ndarray, np.ndarray]:
    """Four exactly repeated cycles of 1.25 s at 100 Hz: a circle with ``n_harmonics`` wiggles."""
    t = np.arange(500) / 100.0
    ph = 2 * np.pi * t / 1.25 + 1.0
    wiggle = sum(0.02 * np.sin(k * ph) / k for k in range(2, n_harmonics + 1))
    p = np.c_[0.5 + 0.1 * np.cos(ph), 0.1 * np.sin(ph) + wiggle, 0.4 + 0.03 * np.sin(2 * ph)]
    return t, p


def test_a_clean_recording_fitted_closely_is_not_flagged() -> None:
    # the spread of exactly repeated cycles is near zero: a shape error of a tenth of a
    # millimetre on a 20 cm circle is no sign of a bad fit
    t, p = _clean_cycles(1)
    rep = Skill(n_basis=15).fit(t, position=p).fit_report_
    assert rep["errors"]["shape"]["position"]["mean"] < 1e-3
    assert rep["warnings"] == []


def test_a_model_too_coarse_for_the_recording_is_flagged() -> None:
    # fifteen harmonics cannot be followed by four basis functions: the shape error is far
    # above the (near zero) spread and above half a percent of the motion
    t, p = _clean_cycles(15)
    rep = Skill(n_basis=4, harmonics=3).fit(t, position=p).fit_report_
    assert any(w.startswith("position: the shape error") for w in rep["warnings"])
