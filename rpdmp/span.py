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
from dataclasses import dataclass, field

import numpy as np

from ._checks import TWO_PI
from .manifolds.base import Array
from .period import PeriodError, coarse_period, estimate_phase

#: what a user can do about a recording whose period cannot be verified
WHAT_TO_DO = (
    "record more cycles (two whole cycles at least), or declare the recording one period "
    "(one_period)"
)
#: motion (fraction of its 90th percentile) below which the ends of a recording count as rest
REST_FRACTION = 0.2
#: channels whose periodicity score is at least this fraction of the best one set the phase
PERIODIC_FRACTION = 0.8
#: spread (chart units: m, rad, whitened) below which a channel counts as constant
STILL = 1e-9
#: repeat error (mean squared difference between a cycle and the next, over twice the
#: variance of the cycles) below which the motion counts as repeating
REPEAT_THRESHOLD = 0.3
#: the repeating part is where the repeat error stays below this many times its median inside
#: the cycles, and above REPEAT_FLOOR
REPEAT_LEVEL_FACTOR = 5.0
REPEAT_FLOOR = 0.04
#: local period searched around the coarse one when measuring the repeat error (rate wobble)
LAG_RANGE = (0.8, 1.25)
#: samples per period of the signal on which the repeating part is searched
SPAN_SAMPLES_PER_PERIOD = 64
#: a cycle count this close to a whole number counts as that whole number (the span's ends are
#: known to a fraction of a cycle)
WHOLE_CYCLE_SLACK = 0.3
#: the phase is estimated on the span less this fraction of a period at either end
CORE_MARGIN = 0.25
#: a last cycle may miss this fraction of a cycle at the very end of a recording
WHOLE_CYCLE_SLIVER = 0.1
#: samples the coarse period and the phase are estimated on (longer spans are thinned)
COARSE_SAMPLES = 2000
PHASE_SAMPLES = 4000
#: a window this periodic (1 - YIN dip) needs no further cutting
CLEAR_PERIODICITY = 0.9
#: a repeating part ending this fraction of a period before the window's end reaches it
EDGE_SNAP = 0.3
#: windows (fractions cut from the start and the end) tried for the coarse period
PERIOD_WINDOWS = ((0.0, 0.0), (0.15, 0.15), (0.3, 0.0), (0.0, 0.3), (0.3, 0.3))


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


@dataclass
class Span:
    """The periodic part of a recording, as a fit uses it.

    ``phase`` is the unwrapped phase of every sample (rad, 0 at ``t[start]``, -1 before the
    range the phase is known on and +inf after it); samples ``start .. stop - 1`` are the
    ``n_cycles`` whole cycles used. ``verified`` is True when the period was confirmed by the
    motion repeating (two whole cycles or more that match each other); ``source`` says where
    the period came from (``"estimated"``, ``"given"`` or ``"one_period"``).
    ``repeat_error`` is the normalised difference between consecutive cycles (0 = identical,
    1 = unrelated), NaN when there is no second cycle to compare with.
    """

    period: float
    phase: Array
    start: int
    stop: int
    n_cycles: int
    verified: bool
    source: str
    repeat_error: float
    warnings: list[str] = field(default_factory=list)


def _features(coords: Mapping[str, Array]) -> dict[str, Array]:
    """Each moving kinematic channel scaled to unit spread (stiffness only when alone)."""
    kinematic = [n for n in coords if n != "stiffness"] or list(coords)
    feats: dict[str, Array] = {}
    for n in kinematic:
        sd = float(np.sqrt(np.mean(np.var(coords[n], axis=0))))
        if sd > STILL:  # a constant channel carries no phase (and only rounding noise)
            feats[n] = coords[n] / sd
    if not feats:
        raise PeriodError("demonstration: every channel is constant; there is no cycle")
    return feats


def _best_coarse(t: Array, x: Array) -> tuple[float, float, int, int]:
    """Coarse period, periodicity and the window [a, b) where it repeats most clearly.

    The approach and retreat around the cycles differ from every cycle and make the whole
    recording look aperiodic; windows with one or both ends cut away find the period anyway.
    """
    n = t.size
    best: tuple[float, float, int, int] | None = None
    error: PeriodError | None = None
    for f0, f1 in PERIOD_WINDOWS:
        a, b = int(f0 * n), n - int(f1 * n)
        if b - a < 16:
            continue
        try:
            per, score = coarse_period(t[a:b], x[a:b], standardize=False)
        except PeriodError as exc:
            if error is None or (
                exc.best_difference is not None
                and (error.best_difference is None or exc.best_difference < error.best_difference)
            ):
                error = exc
            continue
        if best is None or score > best[1] + 0.05:
            best = (per, score, a, b)
        if best[1] >= CLEAR_PERIODICITY:
            break  # the motion repeats clearly in this window: no need to cut it further
    if best is None:
        assert error is not None  # at least the whole window was tried
        raise error
    return best


def _repeat_error(t: Array, x: Array, period: float, var: float) -> tuple[Array, Array, Array]:
    """Times ``s``, the repeat error of the cycle starting at each, and the lag (s) used.

    The error compares the period after ``s`` with the one after it, at the local lag (within
    LAG_RANGE of ``period``) that matches best, so a wavering rate does not count.
    """
    h = period / SPAN_SAMPLES_PER_PERIOD
    tu = np.arange(t[0], t[-1], h)
    xu = np.stack([np.interp(tu, t, x[:, j]) for j in range(x.shape[1])], axis=1)
    n = tu.size
    win = SPAN_SAMPLES_PER_PERIOD
    lags = range(int(LAG_RANGE[0] * win), int(math.ceil(LAG_RANGE[1] * win)) + 1)
    n_out = n - win - lags[0]
    if n_out < 1:
        return tu[:0], np.zeros(0), np.zeros(0)
    best = np.full(n_out, np.inf)
    best_lag = np.zeros(n_out)
    for lag in lags:
        m = n - win - lag  # cycles that have a whole next cycle at this lag
        if m < 1:
            break
        e = np.sum((xu[: n - lag] - xu[lag:]) ** 2, axis=1)
        c = np.concatenate([[0.0], np.cumsum(e)])
        r = (c[win : win + m] - c[:m]) / win
        better = r < best[:m]
        best[:m][better] = r[better]
        best_lag[:m][better] = lag * h
    return tu[:n_out], best / (2.0 * max(var, 1e-300)), best_lag


def _longest_run(mask: Array) -> tuple[int, int] | None:
    """[i, j) of the longest run of True in ``mask``, or None."""
    if not mask.any():
        return None
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    k = int(np.argmax(ends - starts))
    return int(starts[k]), int(ends[k])


def _window(tt: Array, start_s: float | None, end_s: float | None) -> tuple[int, int]:
    t0 = tt[0]
    a = 0 if start_s is None else int(np.searchsorted(tt, t0 + start_s - 1e-9))
    b = tt.size if end_s is None else int(np.searchsorted(tt, t0 + end_s + 1e-9))
    if b - a < 8:
        raise ValueError(
            f"start, end: the window [{start_s}, {end_s}] s from t[0] holds {max(b - a, 0)} "
            f"samples of a {tt[-1] - t0:.3g} s recording; it needs at least 8"
        )
    return a, b


def _whole_cycles(total: float) -> int:
    near = round(total / TWO_PI)
    if near >= 1 and abs(total / TWO_PI - near) <= WHOLE_CYCLE_SLACK:
        return int(near)
    return int(math.floor(total / TWO_PI + 1e-9))


def find_span(
    tt: Array,
    coords: Mapping[str, Array],
    *,
    period: float | None = None,
    start_s: float | None = None,
    end_s: float | None = None,
    one_period: bool = False,
) -> Span:
    """The periodic part of a recording: period, phase per sample and whole cycles.

    ``coords`` holds each channel's chart coordinates at times ``tt``. The kinematic channels
    set the phase when there are any (a stiffness profile may repeat at a fraction of the
    period). Without ``start_s``/``end_s`` (seconds from ``tt[0]``) the rest at either end is
    trimmed and the span where the motion repeats is found; ``one_period`` declares the window
    one period (sample 0 follows the last sample); ``period`` (s) is used as given.
    """
    feats = _features(coords)
    user_window = start_s is not None or end_s is not None
    if user_window:
        a, b = _window(tt, start_s, end_s)
    elif one_period:
        a, b = 0, tt.size
    else:
        a, b = active_range(tt, np.concatenate(list(feats.values()), axis=1))
    step = float(np.median(np.diff(tt[a:b])))

    if one_period:
        per = float(tt[b - 1] - tt[a]) + step
        if period is not None and abs(period - per) > 0.5 * step:
            raise ValueError(
                f"period: {period:.6g} s disagrees with the declared single period "
                f"({b - a} samples, {per:.6g} s); give one or the other"
            )
        phase = _linear_phase(tt, a, b, per)
        return Span(per, phase, a, b, 1, False, "one_period", math.nan)

    # A channel that barely moves (a hand held level while sawing) is mostly noise at unit
    # weight: only channels about as periodic as the best one set the phase.
    x_all = np.concatenate(list(feats.values()), axis=1)
    if period is None:
        # the coarse period needs a few thousand samples, not every one
        k = max(1, (b - a) // COARSE_SAMPLES)
        try:
            p0, _, wa, wb = _best_coarse(tt[a:b:k], x_all[a:b:k])
        except PeriodError as exc:
            raise PeriodError(
                f"{exc}: nothing in the recording repeats clearly; {WHAT_TO_DO}",
                best_period=exc.best_period,
                best_difference=exc.best_difference,
            ) from exc
        wa, wb = wa * k, wb * k
        chosen = _periodic_channels(
            tt[a:b][wa:wb:k], {n: c[a:b][wa:wb:k] for n, c in feats.items()}
        )
    else:
        p0, wa, wb = float(period), 0, b - a
        chosen = list(feats)
    x = np.concatenate([feats[n] for n in chosen], axis=1)
    xw = x[a:b]
    var = float(np.sum(np.var(xw[wa:wb], axis=0)))
    warnings: list[str] = []

    # the repeating part of the window
    ts, rep, lag_s = _repeat_error(tt[a:b], xw, p0, var)
    # the motion repeats where the error stays near its level inside the cycles (a few times
    # it, to allow for the rate wobble), never above REPEAT_THRESHOLD
    inside = rep[rep < REPEAT_THRESHOLD]
    level = float(np.median(inside)) if inside.size else REPEAT_THRESHOLD
    good = rep < float(np.clip(REPEAT_LEVEL_FACTOR * level, REPEAT_FLOOR, REPEAT_THRESHOLD))
    run = _longest_run(good) if not user_window else None
    if run is not None:
        i, j = run
        lo = int(np.searchsorted(tt, ts[i]))
        # the last cycle that matched its successor ends one period after it
        hi = int(np.searchsorted(tt, ts[j - 1] + lag_s[j - 1] + p0))
        lo, hi = max(lo, a), min(hi, b)
        # near the window's ends the lags that would match are not all available: a part that
        # repeats up to (almost) an end of the window reaches it
        if tt[lo] - tt[a] < EDGE_SNAP * p0:
            lo = a
        if tt[b - 1] - tt[hi - 1] < EDGE_SNAP * p0:
            hi = b
        repeat = float(np.median(rep[i:j]))
    else:
        lo, hi = a, b
        repeat = float(np.median(rep)) if rep.size else math.nan
        if period is not None and not user_window and tt[b - 1] - tt[a] + step < period:
            lo, hi = 0, tt.size  # a single period: trimming "rest" would cut into it
    if user_window and rep.size and repeat >= REPEAT_THRESHOLD:
        warnings.append(
            f"the window does not repeat (repeat error {repeat:.2f}, a repeating motion stays "
            f"below {REPEAT_THRESHOLD}): it may hold rest, approach or retreat"
        )

    if period is not None:
        per = float(period)
        duration = float(tt[hi - 1] - tt[lo]) + step
        n = int(math.floor(duration / per + 1e-6))
        if n < 1:
            raise PeriodError(
                f"demonstration: {duration:.3g} s is shorter than one period ({per:.3g} s)"
            )
        # centre the whole cycles in the span
        t_start = tt[lo] + 0.5 * (duration - n * per)
        start = int(np.searchsorted(tt, t_start - 1e-9 * per))
        phase = TWO_PI * (tt - tt[start]) / per
        stop = int(np.searchsorted(phase, n * TWO_PI - 1e-9))
        verified = n >= 2 and math.isfinite(repeat) and repeat < REPEAT_THRESHOLD
        if not verified:
            warnings.append(
                f"the given period {per:.4g} s is not verified: the motion does not repeat "
                "at it over two whole cycles"
            )
        return Span(per, phase, start, stop, n, verified, "given", repeat, warnings)

    if run is None and rep.size == 0 and not user_window:
        raise PeriodError(
            f"demonstration: {(tt[b - 1] - tt[a]) / p0:.2f} cycles of a candidate period "
            f"{p0:.3g} s; a period needs two whole cycles to be verified: {WHAT_TO_DO}",
            best_period=p0,
        )
    if run is None and not user_window:
        cand = _best_coarse_or_none(tt[a:b], xw)
        raise PeriodError(
            "demonstration: no part of the recording repeats (best candidate period "
            f"{p0:.3g} s, repeat error {repeat:.2f} >= {REPEAT_THRESHOLD}, 0 = identical "
            f"cycles): {WHAT_TO_DO}",
            best_period=p0 if cand is None else cand,
            best_difference=repeat,
        )
    # The phase is estimated on the core of the span (its ends, where approach and retreat
    # blend in, would bend the smooth phase model), then extended at the rate of the
    # neighbouring half cycle to the span and half a period beyond, where a whole cycle may end.
    # (no margin where the repeating part reaches the end of the window: nothing blends in)
    margin = float(np.clip(0.5 * (tt[hi - 1] - tt[lo] - 1.7 * p0), 0.0, CORE_MARGIN * p0))
    ca = int(np.searchsorted(tt, tt[lo] + margin)) if tt[lo] - tt[a] > 0.5 * margin else lo
    cb = (
        int(np.searchsorted(tt, tt[hi - 1] - margin)) + 1
        if tt[b - 1] - tt[hi - 1] > 0.5 * margin
        else hi
    )
    # the phase is smooth: estimated on a few thousand samples, interpolated to every one
    k = max(1, (cb - ca) // PHASE_SAMPLES)
    sub = np.r_[ca:cb:k] if (cb - 1 - ca) % k == 0 else np.r_[np.r_[ca:cb:k], cb - 1]
    est = estimate_phase(tt[sub], x[sub], standardize=False)
    theta = np.interp(tt[ca:cb], tt[sub], est.phase)
    tc = tt[ca:cb]
    half = 0.5 * est.period
    k0 = min(int(np.searchsorted(tc, tc[0] + half)), tc.size - 1)
    k1 = max(int(np.searchsorted(tc, tc[-1] - half)), 0)
    rate0 = (theta[k0] - theta[0]) / max(tc[k0] - tc[0], step)
    rate1 = (theta[-1] - theta[k1]) / max(tc[-1] - tc[k1], step)
    ea = max(int(np.searchsorted(tt, tt[lo] - half)), 0)
    eb = min(int(np.searchsorted(tt, tt[hi - 1] + half)), tt.size)
    full = np.empty(eb - ea)
    full[: ca - ea] = theta[0] + rate0 * (tt[ea:ca] - tt[ca])
    full[ca - ea : cb - ea] = theta
    full[cb - ea :] = theta[-1] + rate1 * (tt[cb:eb] - tt[cb - 1])
    # whole cycles in the span (its last sample is followed by one more interval)
    span_total = float(full[hi - ea - 1] - full[lo - ea]) + rate1 * step
    # Where the repeating part runs into the recording's edge, the phase there is the least
    # reliable and a cycle cut by the edge is not whole: only cycles inside count. Between an
    # approach and a retreat the span's ends are known to a fraction of a cycle, and the
    # nearest whole number of cycles is the count.
    framed = ca > a and cb < b
    n = _whole_cycles(span_total) if framed else int(math.floor(span_total / TWO_PI + 1e-9))
    if not framed and n < 2 <= _whole_cycles(span_total):
        n = 2  # two cycles but for a sliver at the edge: enough to verify the period
    # the cycles must lie in the recording (up to a sliver of a cycle at its very ends)
    available = float(full[-1] - full[0]) + rate1 * step
    while n > 0 and n * TWO_PI > available + WHOLE_CYCLE_SLIVER * TWO_PI:
        n -= 1
    if n < 1:
        raise PeriodError("demonstration: fewer than one full cycle")
    lo_phase = float(full[lo - ea]) + 0.5 * (span_total - n * TWO_PI)
    lo_phase = float(np.clip(lo_phase, full[0], max(full[0], full[-1] - n * TWO_PI)))
    start = ea + int(np.searchsorted(full, lo_phase - 1e-9))
    stop = ea + int(np.searchsorted(full, full[start - ea] + n * TWO_PI - 1e-9))
    stop = min(max(stop, start + 2), eb)
    phase = np.interp(tt, tt[ea:eb], full - full[start - ea], left=-1.0, right=math.inf)
    # mean period: between an approach and a retreat the whole cycles used are the repeating
    # part, and their duration over their number is it; against a recording's edge, the
    # duration of the phase estimate's range over the phase it covers
    per = est.period
    if framed:
        t_end = float(np.interp(n * TWO_PI, phase[start:eb], tt[start:eb]))
        if t_end > tt[start]:
            per = (t_end - float(tt[start])) / n
    verified = n >= 2 and repeat < REPEAT_THRESHOLD
    if n < 2:
        raise PeriodError(
            f"demonstration: the motion does not repeat (one cycle of a candidate period "
            f"{per:.3g} s was found, {span_total / TWO_PI:.2f} cycles long); a period needs "
            f"two whole cycles to be verified: {WHAT_TO_DO}",
            best_period=per,
            best_difference=repeat,
        )
    return Span(per, phase, start, stop, n, verified, "estimated", repeat, warnings)


def _best_coarse_or_none(t: Array, x: Array) -> float | None:
    try:
        return _best_coarse(t, x)[0]
    except PeriodError as exc:
        return exc.best_period


def _periodic_channels(t: Array, feats: Mapping[str, Array]) -> list[str]:
    scores, periods = {}, {}
    for n, c in feats.items():
        try:
            periods[n], scores[n] = coarse_period(t, c, standardize=False)
        except PeriodError:
            periods[n], scores[n] = math.nan, 0.0
    lead = max(scores, key=lambda n: scores[n])
    return [
        n
        for n in feats
        if scores[n] >= PERIODIC_FRACTION * scores[lead]
        and abs(periods[n] - periods[lead]) <= 0.1 * periods[lead]
    ] or list(feats)


def _linear_phase(tt: Array, a: int, b: int, per: float) -> Array:
    phase = TWO_PI * (tt - tt[a]) / per
    phase[:a] = -1.0
    phase[b:] = math.inf
    return phase
