"""Where a recording's periodic part is, and the phase of every sample in it.

A taught demonstration is framed by rest and by the approach and retreat of the hand; only the
part where the motion repeats is a cycle. The functions here take every channel's chart
coordinates (see :meth:`rpdmp.manifolds.Manifold.log_coords`) and return the period, a phase per
sample and the range of whole cycles, using :mod:`rpdmp.period` on the channels that carry the
cycle.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from .manifolds.base import Array
from .period import PeriodError, coarse_period, estimate_phase

#: motion (fraction of its 90th percentile) below which the ends of a recording count as rest
REST_FRACTION = 0.2
#: channels whose periodicity score is at least this fraction of the best one set the phase
PERIODIC_FRACTION = 0.8
#: spread (chart units: m, rad, whitened) below which a channel counts as constant
STILL = 1e-9


def active_range(t: Array, x: Array) -> tuple[int, int]:
    """Indices [a, b) between the rest at the start and at the end of a recording.

    Taught demonstrations usually begin and end still; rest is not part of the cycle and would
    hide the period. Motion is measured as the spread of the signal in a moving window (5 % of
    the recording), which sensor noise at rest does not reach: an end counts as rest while the
    spread stays below REST_FRACTION of its 90th percentile.
    """
    from scipy.ndimage import uniform_filter1d

    w = max(5, t.size // 20)
    mean = uniform_filter1d(x, w, axis=0, mode="nearest")
    var = uniform_filter1d(x * x, w, axis=0, mode="nearest") - mean * mean
    spread = np.sqrt(np.maximum(var.sum(axis=1), 0.0))
    moving = np.flatnonzero(spread > REST_FRACTION * np.percentile(spread, 90))
    if moving.size == 0 or moving[-1] + 1 - moving[0] < 8:
        return 0, t.size
    # a window sees the motion half a window before its centre reaches it: move inwards (a
    # little motion cut off at the ends is harmless, rest left in is not)
    a = int(moving[0]) + w // 2
    b = int(moving[-1]) + 1 - w // 2
    if b - a < 8:
        return 0, t.size
    return a, b


def motion_phase(tt: Array, coords: Mapping[str, Array]) -> tuple[float, Array, int, int, int]:
    """Period, per-sample phase, full-cycle range and cycle count of a demonstration.

    ``coords`` holds each channel's chart coordinates. The motion defines the cycle: the
    kinematic channels set the phase when there are any (a stiffness profile may repeat at a
    fraction of the period, or drift); the rest at either end of the recording is left out.
    """
    kinematic = [n for n in coords if n != "stiffness"] or list(coords)
    feats: dict[str, Array] = {}
    for n in kinematic:
        sd = float(np.sqrt(np.mean(np.var(coords[n], axis=0))))
        if sd > STILL:  # a constant channel carries no phase (and only rounding noise)
            feats[n] = coords[n] / sd
    if not feats:
        raise PeriodError("demonstration: every channel is constant; there is no cycle")
    a, b = active_range(tt, np.concatenate(list(feats.values()), axis=1))
    # A channel that barely moves (a hand held level while sawing) is mostly noise at
    # unit weight: only channels about as periodic as the best one set the phase.
    scores, periods = {}, {}
    for n, c in feats.items():
        try:
            periods[n], scores[n] = coarse_period(tt[a:b], c[a:b], standardize=False)
        except PeriodError:
            periods[n], scores[n] = math.nan, 0.0
    lead = max(scores, key=lambda n: scores[n])
    chosen = [
        n
        for n in feats
        if scores[n] >= PERIODIC_FRACTION * scores[lead]
        and abs(periods[n] - periods[lead]) <= 0.1 * periods[lead]
    ] or list(feats)
    x = np.concatenate([feats[n] for n in chosen], axis=1)
    est = estimate_phase(tt[a:b], x[a:b], standardize=False)
    per, n_cycles = est.period, est.n_cycles
    start, stop = a + est.start, a + est.stop
    # samples outside the active range get phases outside the used cycles
    phase = np.interp(tt, tt[a:b], est.phase, left=-1.0, right=math.inf)
    return per, phase, start, stop, n_cycles
