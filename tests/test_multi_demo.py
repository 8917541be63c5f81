"""One skill fitted to several demonstrations, the options object, and the single-period report.

The recordings come from :func:`rpdmp.testing.realistic_recording` (rest, approach, wavering
cycles, retreat): two of them differ in seed, tempo and how long the approach takes, so their
cycles start at different phases and a fit that did not align them would average unrelated
parts of the motion.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rpdmp import FitOptions, Skill
from rpdmp.testing import realistic_recording

#: the shape error a fit of aligned recordings stays under, relative to the cycle's RMS size
#: (measured: 1.8 % aligned, 9.7 % with the phase offsets left at zero; each recording fitted
#: alone, 1.7-1.8 %)
SHAPE_FRACTION = 0.03


def channels(rec: object) -> dict[str, np.ndarray]:
    return {"position": rec.position, "orientation": rec.orientation}  # type: ignore[attr-defined]


@pytest.fixture(scope="module")
def recs() -> list[object]:
    return [
        realistic_recording(6, period=1.6, seed=1, approach_s=1.5),
        realistic_recording(5, period=1.5, seed=2, approach_s=2.3),
    ]


@pytest.fixture(scope="module")
def joint(recs: list[object]) -> Skill:
    return Skill(n_basis=25).fit([(r.t, channels(r)) for r in recs])  # type: ignore[attr-defined]


def rms_size(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum((x - x.mean(axis=0)) ** 2, axis=-1))))


def test_several_recordings_fit_one_cycle_and_each_keeps_its_own_span(
    recs: list[object], joint: Skill
) -> None:
    rep = joint.fit_report_
    assert rep["n_demos"] == 2 and len(rep["demos"]) == 2
    for rec, demo in zip(recs, rep["demos"], strict=True):
        period = rec.period  # type: ignore[attr-defined]
        assert isinstance(demo["n_cycles"], int)
        assert abs(demo["n_cycles"] - rec.n_cycles) <= 1  # type: ignore[attr-defined]
        assert demo["period_s"] == pytest.approx(period, rel=0.02)
        # the kept span lies inside the true periodic part, within one period of each end
        assert demo["span"]["start_s"] >= rec.start_s - 0.05 * period  # type: ignore[attr-defined]
        assert demo["span"]["start_s"] <= rec.start_s + period  # type: ignore[attr-defined]
        assert demo["span"]["end_s"] <= rec.end_s + 0.05 * period  # type: ignore[attr-defined]
    assert rep["n_cycles"] == sum(d["n_cycles"] for d in rep["demos"])
    assert isinstance(rep["n_cycles"], int) and joint.n_cycles_ == rep["n_cycles"]
    # the common period: the recordings' periods weighted by their cycles
    per = sum(d["n_cycles"] * d["period_s"] for d in rep["demos"]) / rep["n_cycles"]
    assert joint.period_ == pytest.approx(per, rel=1e-9)
    assert rep["span"] == rep["demos"][0]["span"]  # the first recording's, as before


def test_the_cycles_are_aligned_on_one_phase(recs: list[object], joint: Skill) -> None:
    rep = joint.fit_report_
    size = rms_size(recs[0].clean_position)  # type: ignore[attr-defined]
    # aligned, the common cycle fits every sample of both recordings about as well as the
    # recordings' own noise allows
    assert rep["errors"]["shape"]["position"]["mean"] < SHAPE_FRACTION * size
    # each recording's own mean cycle lies close to the common one
    spread = rep["demo_spread"]["position"]
    assert spread["unit"] == "m" and len(spread["per_demo"]) == 2
    assert spread["max"] < SHAPE_FRACTION * size
    # the second recording's cycles start at another phase of the motion than the first's
    assert abs(rep["demos"][1]["phase_offset"]) > 0.2


def test_a_recording_cut_at_another_phase_is_shifted_onto_the_first(recs: list[object]) -> None:
    rec = recs[0]
    t, ch = rec.t, channels(rec)  # type: ignore[attr-defined]
    # the same recording without its first 0.35 periods: the same cycles, other phase
    cut = t >= rec.start_s + 0.35 * rec.period  # type: ignore[attr-defined]
    cut_rec = (t[cut], {k: v[cut] for k, v in ch.items()})
    skill = Skill(n_basis=25).fit([(t, ch), cut_rec])
    assert skill.fit_report_["demos"][1]["phase_offset"] != 0.0
    # the same instants carry the same phase in both recordings (mod one cycle)
    first, second = skill.demo_phases_[0][cut], skill.demo_phases_[1]
    both = np.isfinite(first) & np.isfinite(second)
    assert both.sum() > 0.5 * second.size
    diff = (first[both] - second[both] + math.pi) % (2.0 * math.pi) - math.pi
    assert np.abs(diff).max() < 0.1  # rad, 1.6 % of a cycle


def test_one_recording_in_a_list_fits_as_the_plain_call(recs: list[object]) -> None:
    rec = recs[1]
    plain = Skill(n_basis=20).fit(rec.t, **channels(rec))  # type: ignore[attr-defined]
    listed = Skill(n_basis=20).fit([(rec.t, channels(rec))])  # type: ignore[attr-defined]
    assert listed.period_ == plain.period_
    assert listed.fit_report_["errors"] == plain.fit_report_["errors"]
    np.testing.assert_array_equal(listed.rollout(300)["position"], plain.rollout(300)["position"])


def test_bad_lists_of_recordings_name_the_problem(recs: list[object]) -> None:
    rec = recs[0]
    t, ch = rec.t, channels(rec)  # type: ignore[attr-defined]
    with pytest.raises(ValueError, match=r"^t: the list of recordings is empty"):
        Skill().fit([])
    with pytest.raises(ValueError, match=r"^t\[1\]: channels \['position'\] differ from the first"):
        Skill().fit([(t, ch), (t, {"position": ch["position"]})])
    with pytest.raises(ValueError, match=r"^position: with a list of \(t, channels\) recordings"):
        Skill().fit([(t, ch)], position=ch["position"])
    with pytest.raises(ValueError, match=r"^options: start, end and one_period choose the window"):
        Skill().fit([(t, ch), (t, ch)], start=1.0)
    with pytest.raises(ValueError, match=r"^t\[1\]\.position: expected shape \(T, 3\)"):
        Skill().fit([(t, ch), (t, {**ch, "position": ch["position"][:, :2]})])
    with pytest.raises(ValueError, match=r"^t\[0\]: expected a \(t, channels\) pair"):
        Skill().fit([(t, ch, 1), (t, ch)])  # type: ignore[list-item]


def test_fit_options_are_one_object_shared_by_span_period_and_fit(recs: list[object]) -> None:
    rec = recs[0]
    t, ch = rec.t, channels(rec)  # type: ignore[attr-defined]
    opts = FitOptions(period=rec.period)  # type: ignore[attr-defined]
    skill = Skill(n_basis=20)
    assert skill.estimate_period(t, **ch, options=opts) == pytest.approx(opts.period)
    span = skill.find_span(t, **ch, options=opts)
    fitted = Skill(n_basis=20).fit(t, **ch, options=opts)
    assert fitted.period_ == span.period == pytest.approx(opts.period)
    # keyword arguments of fit are shorthand for the same fields
    by_keyword = Skill(n_basis=20).fit(t, **ch, period=opts.period)
    assert by_keyword.fit_report_["errors"] == fitted.fit_report_["errors"]
    with pytest.raises(ValueError, match=r"^period: expected a positive finite number"):
        FitOptions(period=-1.0)
    with pytest.raises(ValueError, match=r"^start, end: end \(1.0\) must be after start"):
        FitOptions(start=2.0, end=1.0)
    with pytest.raises(ValueError, match=r"^one_period: expected true or false"):
        FitOptions(one_period="yes")  # type: ignore[arg-type]
    with pytest.raises(AttributeError):
        opts.period = 2.0  # type: ignore[misc]


def test_a_single_period_reports_no_cycle_to_cycle_spread() -> None:
    rec = realistic_recording(
        1, rest_s=0.0, approach_s=0.0, retreat_s=0.0, rate_wobble=0.0, noise=0.0, seed=3
    )
    skill = Skill(n_basis=20).fit(rec.t, **channels(rec), one_period=True)
    rep = skill.fit_report_
    assert rep["n_cycles"] == 1 and rep["period_verified"] is False
    assert rep["errors"]["spread"] == {"position": None, "orientation": None}
    for ch in rep["channels"].values():
        assert ch["spread_mean"] is None and ch["spread_max_cycle"] is None
        assert 0.0 <= ch["cycle_fit_error_mean"] <= ch["cycle_fit_error_max"]
        assert "fit_error_mean" not in ch
    assert rep["errors"]["shape"]["position"]["mean"] >= 0.0
    assert rep["demo_spread"] is None


def test_a_recording_given_on_the_other_quaternion_hemisphere_fits_the_same(
    recs: list[object], joint: Skill
) -> None:
    flipped = [
        (r.t, {"position": r.position, "orientation": sign * r.orientation})  # type: ignore[attr-defined]
        for r, sign in zip(recs, (1.0, -1.0), strict=True)
    ]
    skill = Skill(n_basis=25).fit(flipped)
    assert skill.fit_report_["errors"] == joint.fit_report_["errors"]
    assert skill.fit_report_["demos"] == joint.fit_report_["demos"]
