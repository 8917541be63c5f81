"""A drag that starts from rest with a ramp and stops mid-cycle for a settling hold.

The recordings (``tests/data/drag-hold/README.md``) come from the studio's simulation with
the circle dragged at exactly 1.500 s per turn; the end cycles of the span hold only part of a
stroke each (the ramp in, the stop before the hold), which the period must not count whole.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rpdmp import Skill

DATA = Path(__file__).parent / "data" / "drag-hold"
#: the drag's true period (s) on the simulated clock
TRUE_PERIOD = 1.5
#: the period found against the true one
PERIOD_TOLERANCE = 0.005


def _moving_turns(t: np.ndarray, p: np.ndarray) -> float:
    """Turns the hand made: from the first motion to where its speed last exceeds half its
    median while dragging, at the true period."""
    v = np.linalg.norm(np.gradient(p, t, axis=0), axis=1)
    moving = np.flatnonzero(v > 0.02)
    t0 = float(t[moving[0]])
    fast = np.flatnonzero(v > 0.5 * float(np.median(v[moving])))
    return (float(t[fast[-1]]) - t0) / TRUE_PERIOD


@pytest.mark.parametrize("name", ["drag-hold-5-turns", "drag-hold-8-turns"])
def test_the_period_leaves_out_the_ramp_in_and_the_settling_hold(name: str) -> None:
    d = np.load(DATA / f"{name}.npz")
    t = d["t"].astype(float)
    p, q = d["position"].astype(float), d["orientation"].astype(float)
    span = Skill().find_span(t, position=p, orientation=q)
    assert abs(span.period / TRUE_PERIOD - 1.0) < PERIOD_TOLERANCE, span.period
    assert abs(span.n_strokes - _moving_turns(t, p)) <= 1.0, span.n_strokes
    # the span's end cycles were measured, not counted whole
    assert span.ends_measured


def test_a_first_cycle_from_rest_that_is_part_of_a_stroke_counts_as_that_part() -> None:
    """Four turns dragged at 3.0 s each, the hand taken from rest a tenth of a turn after a
    cycle's start: the first cycle (from the motion's start, 2.7 s) is 0.9 of a stroke, not
    a whole faster one, and the period is the drag's (counted whole it read 2.943 s)."""
    d = np.load(DATA / "drag-midstroke-4-turns.npz")
    t = d["t"].astype(float)
    p, q = d["position"].astype(float), d["orientation"].astype(float)
    span = Skill().find_span(t, position=p, orientation=q)
    assert abs(span.period / 3.0 - 1.0) < PERIOD_TOLERANCE, span.period
    assert span.ends_measured
