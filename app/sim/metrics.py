"""Task figures computed from recorded runs (sawing strokes, periods, stiffness checks)."""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np

from .robot import Array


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
        out["steady_from_cycle"] = int(steady + 1)
    else:
        out["stroke_amplitude_m"] = float(np.ptp(s)) if len(s) else 0.0
        out["period_measured_s"] = float("nan")
        out["steady_from_cycle"] = -1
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
