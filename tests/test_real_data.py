"""Real and real-like recordings: gaps, pauses, drift, and the wheelchair-propulsion data.

The generated recordings carry what real kinesthetic recordings have (see
:func:`rpdmp.testing.real_like_options`); the wheelchair data is real human motion capture
with marker gaps (see ``tests/wheelchair.py``). Tolerances are declared once, here.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rpdmp import PeriodError, Skill
from rpdmp.gaps import MAX_GAP_SAMPLES, fill_gaps
from rpdmp.manifolds import SPD
from rpdmp.testing import (
    assert_spd,
    assert_unit_quaternion,
    real_like_options,
    realistic_recording,
)

from . import wheelchair

#: the period of a span against the mean of the recording's true strokes (0.84 % at most over
#: 60 recordings in bench/bench_recordings.py, 0.96 % over a second 60)
REAL_LIKE_PERIOD = 0.015
#: the same, where the pause and the hold are measured (the target of the bench's table 5)
REAL_LIKE_MEAN_STROKE = 0.01
#: the period of a real recording against its median stroke duration
REAL_PERIOD = 0.02


def span_of(rec):  # type: ignore[no-untyped-def]
    g = fill_gaps(rec.t, {"position": rec.position, "orientation": rec.orientation})
    return g, Skill().find_span(g.t, **g.channels)


@pytest.mark.parametrize("seed", [0, 3, 5, 8])
def test_a_real_like_recording_keeps_its_strokes_across_the_pause(seed: int) -> None:
    rec = realistic_recording(**real_like_options(seed))
    assert rec.pause is not None and rec.nan_gaps and rec.missing_times.size
    g, span = span_of(rec)
    t = g.t - rec.t[0]
    start, end = t[span.start], t[min(span.stop, t.size - 1)]
    # the span is the periodic part to within one cycle at both ends, the pause bridged
    assert abs(start - rec.start_s) <= rec.period
    assert abs(end - rec.end_s) <= rec.period
    assert start < rec.pause[0] and end > rec.pause[1]
    assert abs(span.n_strokes - rec.n_cycles) <= 1
    assert span.period == pytest.approx(rec.period, rel=REAL_LIKE_PERIOD)
    assert span.verified and span.source == "estimated"
    assert any("paused" in w for w in span.warnings)


@pytest.mark.parametrize("seed", [17, 19])
def test_the_period_across_a_pause_is_the_mean_stroke(seed: int) -> None:
    # the tempo drifts by 10-20 % and varies 6-7 % stroke to stroke, and the hand pauses 2 s
    # mid-recording: the period is the strokes' whole moving time over their number (the
    # pause measured and left out), not a trend fitted to some of them
    rec = realistic_recording(**real_like_options(seed))
    opts = real_like_options(seed)
    assert opts["tempo_drift"] >= 0.1 and opts["tempo_jitter"] >= 0.06 and rec.pause is not None
    _, span = span_of(rec)
    assert span.bridged and span.n_strokes == rec.n_cycles
    assert span.period == pytest.approx(rec.period, rel=REAL_LIKE_MEAN_STROKE)


@pytest.mark.parametrize("seed", [0, 5])
def test_a_fit_across_a_pause_leaves_it_out_and_reports_it(seed: int) -> None:
    rec = realistic_recording(**real_like_options(seed))
    assert rec.pause is not None
    g = fill_gaps(rec.t, {"position": rec.position, "orientation": rec.orientation})
    skill = Skill().fit(g.t, **g.channels)
    span = skill.fit_report_["span"]
    pause = (rec.pause[0] - rec.t[0], rec.pause[1] - rec.t[0])
    # the span ends where the recording's last kept cycle ends (the pause lengthens it), not
    # a whole number of periods after its start
    assert abs(span["end_s"] - rec.end_s) <= rec.period
    assert span["end_s"] - span["start_s"] > span["n_cycles"] * skill.period_ + 0.5
    # the cycles bridged across the pause are named, and they hold most of it
    bridged = span["bridged_s"]
    assert bridged and all(a < b for a, b in bridged)
    held = sum(max(0.0, min(b, pause[1]) - max(a, pause[0])) for a, b in bridged)
    assert held >= 0.5 * (pause[1] - pause[0])


def test_orientation_drift_larger_than_its_swing_does_not_set_the_period() -> None:
    # the orientation swings 0.05 rad and drifts 0.16 rad; the position carries the rhythm
    opts = real_like_options(2) | {"orientation_drift": 0.16, "pause_s": 0.0, "hold_s": 0.0}
    opts |= {"nan_gaps": 0, "missing_gaps": 0}
    rec = realistic_recording(**opts)
    span = Skill().find_span(rec.t, position=rec.position, orientation=rec.orientation)
    assert span.period == pytest.approx(rec.period, rel=REAL_LIKE_PERIOD)
    assert abs(span.n_cycles - rec.n_cycles) <= 1


def test_the_generator_has_what_it_says() -> None:
    opts = real_like_options(4)
    rec = realistic_recording(**opts)
    durations = np.diff(rec.cycle_times)
    pause = int(np.argmax(durations))
    strokes = np.delete(durations, pause)
    # tempo varying stroke to stroke and drifting; the pause inside one cycle
    jumps = np.abs(np.diff(strokes)) / strokes[1:]
    assert 0.03 < float(np.median(jumps)) < 0.15
    assert strokes[:3].mean() > strokes[-3:].mean()
    assert durations[pause] > strokes.max() + 0.8 * opts["pause_s"]
    # gaps where they were put
    nan_rows = np.flatnonzero(np.isnan(rec.position[:, 0]))
    assert nan_rows.size == sum(n for _, n in rec.nan_gaps)
    assert rec.missing_times.size and not np.isin(rec.missing_times, rec.t).any()
    # the old defaults are unchanged by the new options' existence
    a = realistic_recording(5, seed=2)
    assert a.pause is None and not a.nan_gaps and a.cycle_times.size == 6


def test_every_generated_gap_is_reported_and_filled() -> None:
    rec = realistic_recording(**real_like_options(6))
    g = fill_gaps(rec.t, {"position": rec.position, "orientation": rec.orientation})
    nan = [x for x in g.gaps if x.kind == "nan"]
    missing = [x for x in g.gaps if x.kind == "missing"]
    assert len(nan) == len(rec.nan_gaps)
    assert sorted(x.n_samples for x in nan) == sorted(n for _, n in rec.nan_gaps)
    assert sum(x.n_samples for x in missing) == rec.missing_times.size
    assert all(x.filled for x in g.gaps) and g.kept_s == (0.0, pytest.approx(rec.t[-1]))
    assert np.all(np.isfinite(g.channels["position"]))
    assert_unit_quaternion(g.channels["orientation"], atol=1e-9)
    # the filled samples lie near the truth (the clean motion between its neighbours)
    i, n = rec.nan_gaps[0]
    t_gap = rec.t[i : i + n]
    filled = g.channels["position"][np.searchsorted(g.t, t_gap)]
    truth = rec.clean_position[i : i + n]
    assert np.abs(filled - truth).max() < 0.01


def test_nan_is_refused_by_fit_pointing_at_the_gaps_helper() -> None:
    rec = realistic_recording(**real_like_options(7))
    with pytest.raises(ValueError, match=r"^position: contains NaN .*rpdmp\.gaps\.fill_gaps"):
        Skill().fit(rec.t, position=rec.position, orientation=rec.orientation)


def test_a_long_gap_splits_the_recording_and_the_longest_part_is_kept() -> None:
    t = np.arange(1000) * 0.01
    p = np.stack([np.sin(t), np.cos(t), t], axis=1)
    p[300:340] = np.nan  # 40 samples: too long to fill
    p[600] = np.nan  # one sample: filled
    keep = np.ones(t.size, dtype=bool)
    keep[800:802] = False  # two samples missing from t: filled
    g = fill_gaps(t[keep], {"position": p[keep]})
    assert [(x.kind, x.n_samples, x.filled) for x in g.gaps] == [
        ("nan", 40, False),
        ("nan", 1, True),
        ("missing", 2, True),
    ]
    assert g.parts_s == [(0.0, pytest.approx(2.99)), (pytest.approx(3.4), pytest.approx(9.99))]
    assert g.kept_s == (pytest.approx(3.4), pytest.approx(9.99))
    np.testing.assert_allclose(g.channels["position"][:, 2], g.t, atol=1e-12)  # linear: exact
    assert g.t.size == 660 and any("split the recording" in w for w in g.warnings)


def test_stiffness_gaps_are_filled_on_the_spd_geodesic() -> None:
    m = SPD(3)
    a, b = np.diag([300.0, 500.0, 800.0]), np.diag([900.0, 400.0, 800.0])
    k = np.stack([a] * 5 + [b] * 5)
    k[5:7] = np.nan
    g = fill_gaps(np.arange(10.0), {"stiffness": k})
    assert_spd(g.channels["stiffness"])
    mid = m.exp(0.5 * m.log(b, a), a)
    # sample 5 is one third of the way from sample 4 to sample 7
    np.testing.assert_allclose(g.channels["stiffness"][5], m.exp(m.log(b, a) / 3.0, a))
    assert not np.allclose(mid, g.channels["stiffness"][5])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"t": np.zeros((3, 2)), "channels": {"x": np.zeros(3)}}, r"^t: expected a 1-D"),
        ({"t": np.r_[0.0, 2.0, 1.0], "channels": {"x": np.zeros(3)}}, r"^t: .*increasing"),
        ({"t": np.arange(3.0), "channels": {}}, r"^channels: give at least one"),
        ({"t": np.arange(3.0), "channels": {"x": np.zeros(4)}}, r"^x: expected 3 samples"),
        ({"t": np.arange(3.0), "channels": {"x": np.zeros(3)}, "max_gap": -1}, r"^max_gap:"),
        ({"t": np.arange(3.0), "channels": {"x": np.full(3, np.nan)}}, r"^channels: every"),
    ],
)
def test_fill_gaps_refuses_bad_arguments_naming_them(kwargs: dict, match: str) -> None:  # type: ignore[type-arg]
    with pytest.raises(ValueError, match=match):
        fill_gaps(**kwargs)


def test_samples_missing_for_long_are_left_out_of_the_span() -> None:
    rec = realistic_recording(14, seed=21)
    t0 = rec.start_s + 3.3 * rec.period
    keep = (rec.t < t0) | (rec.t > t0 + 1.5)  # 1.5 s of samples never recorded
    span = Skill().find_span(rec.t[keep], position=rec.position[keep])
    assert any(w.startswith("samples are missing for up to 1.5") for w in span.warnings)
    assert rec.t[keep][span.start] > t0
    assert span.period == pytest.approx(rec.period, rel=0.02)


def test_strokes_that_never_agree_are_refused_saying_what_was_found() -> None:
    # twenty strokes of 1 s, each along a different direction: there is a rhythm but no
    # cycle to learn; the refusal says what it found and does not ask for more cycles
    rng = np.random.default_rng(3)
    t = np.arange(0, 20.0, 0.01)
    angle = rng.uniform(0, math.pi, 20)[np.floor(t).astype(int)]
    s = np.sin(2 * math.pi * t)
    p = 0.05 * np.stack([np.cos(angle) * s, np.sin(angle) * s, 0 * t], axis=1)
    with pytest.raises(PeriodError, match=r"cycles were cut at it") as e:
        Skill().fit(t, position=p)
    msg = str(e.value)
    assert "record more cycles" not in msg and "rejected:" in msg and "in shape" in msg
    assert e.value.best_period == pytest.approx(1.0, rel=0.05)


# ---------------------------------------------------------------------- wheelchair data
@pytest.fixture(scope="module", params=["R", "L"])
def hand(request: pytest.FixtureRequest) -> wheelchair.Hand:
    if not wheelchair.PATH.is_file():
        pytest.fail(f"{wheelchair.PATH}: the shared data set is missing (set RPDMP_SHARED_DATA)")
    return wheelchair.hand(request.param)


def test_wheelchair_gaps_are_all_reported_and_filled(hand: wheelchair.Hand) -> None:
    g = fill_gaps(hand.t, {"position": hand.position, "orientation": hand.orientation})
    found = sorted((round(x.after_s, 6), x.n_samples) for x in g.gaps)
    truth = sorted((round(float(hand.t[i - 1]), 6), j - i) for i, j in hand.missing_runs)
    assert found == truth
    assert all(x.filled for x in g.gaps) == all(
        j - i <= MAX_GAP_SAMPLES for i, j in hand.missing_runs
    )
    assert np.all(np.isfinite(g.channels["position"]))


def test_wheelchair_period_and_strokes(hand: wheelchair.Hand) -> None:
    g = fill_gaps(hand.t, {"position": hand.position, "orientation": hand.orientation})
    span = Skill().find_span(g.t, **g.channels)
    peaks = wheelchair.strokes(g.t, g.channels["position"])
    median = float(np.median(np.diff(peaks)))
    assert span.period == pytest.approx(median, rel=REAL_PERIOD)
    # whole strokes: peak to peak (the partial ones at the recording's edges do not count)
    assert abs(span.n_strokes - (peaks.size - 1)) <= 1
    assert span.verified
    skill = Skill().fit(g.t, **g.channels)
    rep = skill.fit_report_
    assert rep["period_verified"] is True and skill.period_ == pytest.approx(span.period)
    # the model is about as close to the recording as its own strokes are to each other
    for name in ("position", "orientation"):
        assert rep["errors"]["shape"][name]["mean"] < 1.5 * rep["errors"]["spread"][name]["mean"]
