"""Task figures computed from recorded runs: sawing strokes, periods, stiffness checks, and the
task's progress (the drill's turns, the saw's strokes) signed against the commanded work."""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np

from .reports import TaskProgress, fraction_of
from .robot import Array

#: A drilling replay that commands fewer turns than this does not drill.
MIN_DRILL_TURNS = 0.5
#: A sawing replay whose strokes are shorter than this (m) does not saw.
MIN_SAW_STROKE = 0.02


def saw_report(s: Array, partner_force: Array, dt: float, stiffness: Array) -> dict[str, Any]:
    """Stroke per cycle (peak to peak of the saw position), period, forces, all-SPD flag.

    Cycles are cut at the saw's turning points nearest the robot (local minima of the
    position, at least half a mean period apart).
    """
    out: dict[str, Any] = {}
    eig = np.linalg.eigvalsh(stiffness) if len(stiffness) else np.zeros((0, 3))
    out["all_stiffness_spd"] = bool(len(eig) and np.all(eig[:, 0] > 0.0))
    out["min_stiffness_eigenvalue"] = float(eig[:, 0].min()) if len(eig) else float("nan")
    out["max_partner_force_n"] = float(np.max(np.abs(partner_force))) if len(partner_force) else 0.0
    strokes, periods = stroke_cycles(s, dt)
    out["strokes_m"] = strokes.tolist()
    out["cycle_periods_s"] = periods.tolist()
    if len(strokes):
        last = strokes[-min(3, len(strokes)) :]
        out["stroke_amplitude_m"] = float(np.mean(last))
        out["period_measured_s"] = float(np.mean(periods[-min(3, len(periods)) :]))
        ok = np.abs(strokes - out["stroke_amplitude_m"]) <= 0.1 * out["stroke_amplitude_m"]
        # first cycle from which every stroke stays within 10% of the steady one
        steady = next((i for i in range(len(ok)) if ok[i:].all()), len(ok))
        out["steady_from_cycle"] = int(steady + 1) if steady < len(ok) else None
    else:
        out["stroke_amplitude_m"] = float(np.ptp(s)) if len(s) else 0.0
        out["period_measured_s"] = float("nan")
        out["steady_from_cycle"] = None  # no full cycle: nothing is steady
    return out


def stroke_cycles(s: Array, dt: float) -> tuple[Array, Array]:
    """Peak-to-peak stroke (m) and duration (s) of each full cycle of a saw position trace."""
    if len(s) < 8:
        return np.zeros(0), np.zeros(0)
    x = s - np.mean(s)
    # Upward zero crossings (away from the robot) mark cycles, with hysteresis against noise:
    # the state is -1 below -band, +1 above 0 and holds its last value in between.
    band = 0.1 * float(np.std(x))
    state = np.where(x < -band, -1, np.where(x > 0.0, 1, 0))
    last = np.maximum.accumulate(np.where(state != 0, np.arange(len(x)), 0))
    held = state[last]
    idx = np.flatnonzero((held[1:] == 1) & (held[:-1] == -1)) + 1
    if len(idx) < 2:
        return np.zeros(0), np.zeros(0)
    strokes = np.array([np.ptp(s[a:b]) for a, b in itertools.pairwise(idx)])
    return strokes, np.diff(idx) * dt


#: A drilling replay is done when the wheel turned this share of its commanded turns in the
#: commanded direction (the knob lags the hand by a few degrees at the end of a run).
DRILL_DONE_FRACTION = 0.97


def drill_progress(done: float, commanded: float, *, held: bool = True) -> TaskProgress:
    """Turns done against turns commanded, signed: turning the other way is no progress."""
    frac = fraction_of(done, commanded)
    note = ""
    if abs(commanded) < MIN_DRILL_TURNS:
        note = f"the skill commands only {commanded:+.2f} turns"
    elif not held:
        note = "the hand was not on the knob"
    elif done * commanded < 0.0 and abs(done) > 0.02:
        note = f"the wheel turned the other way: {done:+.2f} turns for {commanded:+.2f} commanded"
    elif frac < DRILL_DONE_FRACTION:
        note = (
            f"the wheel turned {done:+.2f} of the {commanded:+.2f} turns commanded "
            f"({frac * 100:.0f} %)"
        )
    return TaskProgress(
        task="turn the handwheel",
        unit="turns",
        commanded=commanded,
        done=done,
        fraction_done=frac,
        completed=not note,
        note=note,
    )


#: A sawing replay is done when the saw travelled its commanded strokes but this many (the
#: first stroke starts from rest, with the partner: about 0.2 of a stroke is lost there).
SAW_STARTUP_STROKES = 0.5


#: Swings of the saw smaller than this share of the commanded stroke are jitter, not strokes.
SAW_SWING_BAND = 0.1


def swing_travel(x: Array, band: float) -> float:
    """Distance travelled by ``x`` between its turning points, ignoring reversals smaller than
    ``band`` (jitter does not add travel; the last leg counts up to its farthest point)."""
    values = np.asarray(x, dtype=float).tolist()
    if len(values) < 2:
        return 0.0
    travel = 0.0
    anchor = far = values[0]
    direction = 0
    for v in values:
        if direction == 0:
            if abs(v - anchor) > band:
                direction, far = (1 if v > anchor else -1), v
        elif (v - far) * direction > 0.0:
            far = v
        elif (far - v) * direction > band:
            travel += abs(far - anchor)
            anchor, far, direction = far, v, -direction
    return travel + abs(far - anchor)


def saw_progress(
    executed: Array, reference: Array, periods: int, *, held: bool = True
) -> tuple[TaskProgress, dict[str, float]]:
    """Strokes done against strokes commanded: the saw's travel along its guide in units of
    the commanded stroke (one stroke out and back per period of the skill)."""
    ref_stroke = float(np.ptp(reference)) if len(reference) else 0.0
    one = 2.0 * max(ref_stroke, MIN_SAW_STROKE)  # travel of one stroke, out and back
    band = SAW_SWING_BAND * max(ref_stroke, MIN_SAW_STROKE)
    ref_travel = swing_travel(reference, band)
    done_travel = swing_travel(executed, band)
    commanded = ref_travel / one if ref_stroke >= MIN_SAW_STROKE else float(periods)
    done = done_travel / one
    frac = fraction_of(done, commanded)
    note = ""
    if not held:
        note = "the hand was not on the saw's handle"
    elif done < commanded - SAW_STARTUP_STROKES:
        note = (
            f"the saw made {done:.1f} of the {commanded:.1f} strokes commanded ({frac * 100:.0f} %)"
        )
    progress = TaskProgress(
        task="saw with the partner",
        unit="strokes",
        commanded=commanded,
        done=done,
        fraction_done=frac,
        completed=not note,
        note=note,
    )
    figures = {
        "strokes_done": done,
        "commanded_strokes": commanded,
        "commanded_stroke_m": ref_stroke,
    }
    return progress, figures
