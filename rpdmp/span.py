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
from .period import (
    Cycles,
    PeriodError,
    coarse_period,
    cut_cycles,
    estimate_phase,
    fundamental,
    fundamental_phase,
)

#: what a user can do about a recording whose period cannot be verified
WHAT_TO_DO = (
    "record more cycles (two whole cycles at least), or declare the recording one period "
    "(one_period)"
)
#: motion (fraction of its 90th percentile) below which the ends of a recording count as rest
REST_FRACTION = 0.2
#: spread (fraction of its median) below which the ends count as rest when cycles are judged
REST_STILL = 0.1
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
#: samples missing for more than this many steps split the recording (see rpdmp.gaps)
MAX_TIME_GAP = 3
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


def _rest_trimmed(t: Array, x: Array) -> tuple[int, int]:
    """Indices [a, b) without the rest at either end: only where the hand is still.

    The cycles are judged one by one afterwards, so nothing but stillness is cut here: the
    spread in a window of half a second stays under REST_STILL of its median.
    """
    from scipy.ndimage import uniform_filter1d

    step = float(np.median(np.diff(t)))
    w = max(3, int(round(0.5 / step)))
    if t.size < 4 * w:
        return 0, t.size
    mean = uniform_filter1d(x, w, axis=0, mode="nearest")
    var = uniform_filter1d(x * x, w, axis=0, mode="nearest") - mean * mean
    spread = np.sqrt(np.maximum(var.sum(axis=1), 0.0))
    moving = np.flatnonzero(spread > REST_STILL * float(np.median(spread)))
    if moving.size == 0 or moving[-1] + 1 - moving[0] < 8:
        return 0, t.size
    a = max(int(moving[0]) - w // 2, 0)
    b = min(int(moving[-1]) + 1 + w // 2, t.size)
    return (a, b) if b - a >= 8 else (0, t.size)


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
    #: the cycles found (start of each and end of the last, s from the recording's first
    #: sample), whether each was accepted, and which were bridged inside the span; empty when
    #: the period was given or a window chosen
    cycle_times: Array = field(default_factory=lambda: np.zeros(0))
    cycle_good: Array = field(default_factory=lambda: np.zeros(0, dtype=bool))
    bridged: list[int] = field(default_factory=list)
    #: strokes in the span: its cycles, with a pause counted by the motion around it
    n_strokes: int = 0
    #: True where the period counts the part of an end cycle the hand moved for: it started
    #: from rest in the first (a ramp in), or stopped in the last with no still run marking
    #: the hold (a settling wobble out); the cycle span is then kept over the smooth phase
    ends_measured: bool = False

    def __post_init__(self) -> None:
        if self.n_strokes == 0:
            self.n_strokes = self.n_cycles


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
    trimmed and the span where the motion repeats is found cycle by cycle (see
    ``docs/recordings.md``); ``one_period`` declares the window one period (sample 0 follows
    the last sample); ``period`` (s) is used as given.
    """
    if period is not None or start_s is not None or end_s is not None or one_period:
        return _repeat_span(
            tt, coords, period=period, start_s=start_s, end_s=end_s, one_period=one_period
        )
    feats = _features(coords)
    x_all = np.concatenate(list(feats.values()), axis=1)
    a, b = active_range(tt, x_all)
    # samples missing for longer than a few steps: the longest part without such a gap
    notes: list[str] = []
    step = float(np.median(np.diff(tt)))
    holes = np.flatnonzero(np.diff(tt[a:b]) > (MAX_TIME_GAP + 1) * step) + a
    if holes.size:
        edges = np.concatenate([[a], holes + 1, [b]])
        k = int(np.argmax(tt[edges[1:] - 1] - tt[edges[:-1]]))
        lo, hi = int(edges[k]), int(edges[k + 1])
        notes.append(
            f"samples are missing for up to {float(np.max(np.diff(tt[a:b]))):.3g} s at "
            f"{holes.size} place{'s' if holes.size != 1 else ''}; the longest part without a "
            f"gap, {tt[lo] - tt[0]:.3g} - {tt[hi - 1] - tt[0]:.3g} s, is used"
        )
        a, b = lo, hi
    if notes:
        # the gap-free part is the recording: its own rest, approach and retreat
        sub = {n: c[a:b] for n, c in coords.items()}
        aa, bb = active_range(tt[a:b], x_all[a:b])
        part = _first_span(tt[a:b], sub, aa, bb, x_all[a:b])
        phase = np.full(tt.size, -1.0)
        phase[a:b] = part.phase
        phase[b:] = math.inf
        part.phase, part.start, part.stop = phase, part.start + a, part.stop + a
        part.cycle_times = part.cycle_times + float(tt[a] - tt[0])
        part.warnings[:0] = notes
        return part
    try:
        found = _first_span(tt, coords, a, b, x_all)  # the verdict: raises when cycles disagree
    except _FewCycles as exc:
        # about two cycles filling the recording: the cycle cuts inside it hold at most one;
        # the smooth phase model over the whole recording verifies them by repetition
        try:
            return _repeat_span(tt, coords)
        except PeriodError:
            raise PeriodError(
                str(exc), best_period=exc.best_period, best_difference=exc.best_difference
            ) from None
    if found.bridged or found.n_cycles >= INTERIOR_PERIOD or found.ends_measured:
        # a pause, or enough unbroken cycles that their boundaries place the ends and the
        # period as well as one smooth phase over the span would
        return found
    # Where the cycles run unbroken, the phase model over the repeating part (one smooth
    # phase for the whole span) places the ends and the period more precisely than cycle
    # boundaries do; it is used when it agrees with the cycles.
    try:
        smooth = _repeat_span(tt, coords)
    except PeriodError:
        return found
    agree = (
        smooth.verified
        and abs(smooth.period / found.period - 1.0) < AGREE_PERIOD
        and abs(smooth.n_cycles - found.n_cycles) <= 1
        and abs(float(tt[smooth.start] - tt[found.start])) < found.period
    )
    if not agree:
        return found
    smooth.cycle_times, smooth.cycle_good = found.cycle_times, found.cycle_good
    smooth.n_strokes = smooth.n_cycles
    return smooth


def _first_span(tt: Array, coords: Mapping[str, Array], a: int, b: int, x: Array) -> Span:
    """The cycle-by-cycle span inside the active range [a, b).

    Where the cycles run into the range's ends, the trim may have cut into a stroke (small
    first strokes, a ramp in from rest, a long hold): the range trimmed of stillness only is
    tried too, and the one keeping more accepted cycles is used, so that an end stroke is
    judged and measured with the others. That is skipped where the recording rests at both
    ends and the span holds INTERIOR_PERIOD accepted cycles or more: there the trim stops in
    the approach and the retreat, and the interior cycles set the period.
    """
    error: PeriodError | None = None
    try:
        found: Span | None = _cycle_span(tt, coords, a, b)
    except PeriodError as exc:
        found, error = None, exc
    lo, hi = _rest_trimmed(tt, x)
    if found is not None and lo > 0 and hi < tt.size and _accepted(found) >= INTERIOR_PERIOD:
        return found
    if found is not None and found.cycle_times.size:
        # the run of accepted cycles stops short of the first and the last cycle cut: the trim
        # did not cut into it
        ct = found.cycle_times
        first = int(np.argmin(np.abs(ct - (tt[found.start] - tt[0]))))
        last = int(np.argmin(np.abs(ct - (tt[min(found.stop, tt.size - 1)] - tt[0]))))
        if first > 0 and last < ct.size - 1:
            return found
    lo, hi = min(lo, a), max(hi, b)
    if (lo, hi) == (a, b):
        if found is None:
            assert error is not None
            raise error
        return found
    try:
        wider = _cycle_span(tt, coords, lo, hi)
    except PeriodError:
        if found is None:
            assert error is not None
            raise error from None
        return found
    if found is None or _accepted(wider) > _accepted(found):
        return wider
    if (
        wider.ends_measured
        and not found.ends_measured
        and _accepted(wider) == _accepted(found)
        and not found.bridged
        and not wider.bridged
    ):
        return wider
    return found


def _accepted(span: Span) -> int:
    return span.n_cycles - len(span.bridged)


def _repeat_span(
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


# ---------------------------------------------------------------------- cycle by cycle
#: a cycle whose shape error against the median cycle (1 - squared correlation) is below this
#: has the cycle's shape, at any size
SHAPE_MAX = 0.3
#: a cycle this small against the median cycle is the hand holding, not a stroke
GAIN_MIN = 0.3
GAIN_MAX = 2.5
#: a cycle whose mean lies further than this (RMS sizes of the median cycle) from the line
#: through its neighbours' means has moved (a slow drift stays on the line)
CENTRE_MAX = 0.6
#: a cycle lasting more than this factor longer or shorter than its neighbours is not one
TEMPO_MAX = 1.25
#: speed (fraction of the median in a bridged stretch) below which the hand is holding
STILL_SPEED = 0.25
#: the span must hold at least this share of the cycles cut from the recording (fewer is a
#: chance agreement of a few strokes, not a repeating motion)
MIN_RUN_SHARE = 0.3
#: samples per cycle the cycles are cut and compared on (finer recordings are thinned)
CYCLE_SAMPLES = 50
#: samples a second the rhythm is sought on (eight per period of the fastest one)
FUNDAMENTAL_RATE = 40.0
#: bad cycles bridged inside a span: one, or up to this many around a pause
PAUSE_BRIDGE = 3
#: cycle-cut offsets tried (fractions of a cycle); the one keeping the most cycles is used
CUT_OFFSETS = (0.0, 0.25, 0.5, 0.75)
#: a channel whose within-cycle motion has less than this share of the best channel's
#: periodicity does not set the phase
CHANNEL_SHARE = 0.5
#: an unbroken span of fewer cycles than this is checked by the smooth phase model, which
#: places the ends and the period more precisely over so few cycles
INTERIOR_PERIOD = 8
#: the smooth phase model's span is used when its period is this close to the cycles'
AGREE_PERIOD = 0.03
#: the point of the cycle the hand holds at before the retreat sets the strokes in the last
#: cycle when it agrees with its moving time to this fraction of a cycle
HELD_PHASE_SLACK = 0.25
# where no still run marks a rest or a hold at an end of the span (the hand settles with a
# small wobble, or starts from rest with a ramp): the motion there is the speed reaching
# MOTION_SPEED of the span's, with at least QUIET_SHARE of a cycle of quieter signal beside it
MOTION_SPEED = 0.6
QUIET_SHARE = 0.5
#: numbers per block when cycle boundaries are refined (a block's arrays stay in cache)
REFINE_BLOCK = 40_000


def _uniform_channels(
    tt: Array, coords: Mapping[str, Array], a: int, b: int
) -> tuple[Array, float, dict[str, Array]]:
    t = tt[a:b]
    dt = float(np.median(np.diff(t)))
    n = int(math.floor((t[-1] - t[0]) / dt + 1e-6)) + 1
    tu = t[0] + dt * np.arange(n)
    out = {
        name: np.stack([np.interp(tu, t, c[a:b, j]) for j in range(c.shape[1])], axis=1)
        for name, c in coords.items()
    }
    return tu, dt, out


def _harmonic_share(x: Array, dt: float, period: float) -> float:
    """Share of a signal's power (above half the fundamental) at its first four harmonics."""
    n = x.shape[0]
    # each column transformed as a contiguous row: the same numbers as along axis 0, faster
    rows = np.ascontiguousarray((x * np.hanning(n)[:, None]).T)
    spec = np.sum(np.abs(np.fft.rfft(rows, axis=-1).T) ** 2, axis=1)
    f = np.fft.rfftfreq(n, dt) * period  # in harmonics of the fundamental
    above = f > 0.5
    near = np.zeros_like(above)
    for k in range(1, 5):
        near |= np.abs(f - k) < 0.2 * k
    return float(spec[near & above].sum() / max(float(spec[above].sum()), 1e-300))


def _judge(cyc: Cycles) -> tuple[Array, dict[str, Array]]:
    reasons = {
        "shape": cyc.shape >= SHAPE_MAX,
        "size": (cyc.gain < GAIN_MIN) | (cyc.gain > GAIN_MAX),
        "duration": np.abs(np.log(np.maximum(cyc.tempo, 1e-300))) > math.log(TEMPO_MAX),
        "place": ~(cyc.centre <= CENTRE_MAX),
    }
    bad = np.zeros(cyc.shape.size, dtype=bool)
    for r in reasons.values():
        bad |= r
    return ~bad, reasons


def _bridged_runs(good: Array, pause: Array) -> list[tuple[int, int, list[int]]]:
    """Runs [i, j) of good cycles joined across one bad cycle or a pause (a few bad cycles,
    one of them long or still), with the bad cycles bridged."""
    k = good.size
    runs: list[tuple[int, int]] = []
    i = 0
    while i < k:
        if good[i]:
            j = i
            while j < k and good[j]:
                j += 1
            runs.append((i, j))
            i = j
        else:
            i += 1
    merged: list[tuple[int, int, list[int]]] = []
    for r in runs:
        if merged:
            i0, j0, br = merged[-1]
            gap = list(range(j0, r[0]))
            if len(gap) == 1 or (len(gap) <= PAUSE_BRIDGE and pause[gap].any()):
                merged[-1] = (i0, r[1], br + gap)
                continue
        merged.append((r[0], r[1], []))
    return merged


def _cycle_span(tt: Array, coords: Mapping[str, Array], a: int, b: int) -> Span:
    """The span found cycle by cycle (no period given, no window): see ``docs/recordings.md``.

    The rhythm comes from the velocity spectrum; the recording is cut into cycles at its
    phase; every cycle is compared with the median cycle (shape at any size, place against its
    neighbours, duration against theirs); the span is the longest run of good cycles, across a
    single bad cycle or a pause; the period is the time the hand moved in the span over the
    strokes it made (see :func:`_mean_stroke`).
    """
    kinematic = [n for n in coords if n != "stiffness"] or list(coords)
    tu, dt, chans = _uniform_channels(tt, coords, a, b)
    moving = [n for n in kinematic if float(np.sqrt(np.mean(np.var(chans[n], axis=0)))) > STILL]
    if not moving:
        raise PeriodError("demonstration: every channel is constant; there is no cycle")
    # the rhythm (at most MAX_FUNDAMENTAL_HZ) needs no more than FUNDAMENTAL_RATE samples a second
    kf = max(1, int(1.0 / (dt * FUNDAMENTAL_RATE)))
    try:
        p0, _ = fundamental(tu[::kf], [chans[n][::kf] for n in moving])
    except PeriodError as exc:
        raise PeriodError(
            f"{exc}: {WHAT_TO_DO}", best_period=exc.best_period, best_difference=exc.best_difference
        ) from exc
    from scipy.ndimage import uniform_filter1d

    # cycles need no more than CYCLE_SAMPLES samples each to be cut and compared
    thin = max(1, int(p0 / (dt * CYCLE_SAMPLES)))
    if thin > 1:
        tu, dt = tu[::thin], dt * thin
        chans = {n: c[::thin] for n, c in chans.items()}
    # each channel weighted by its motion within a cycle (its drift removed), so that a mean
    # orientation wandering more than the hand swings does not set the phase
    win = max(3, int(round(p0 / dt)))
    within, raw, share = {}, {}, {}
    for n in moving:
        c = chans[n]
        w = c - uniform_filter1d(c, win, axis=0, mode="nearest")
        sd = float(np.sqrt(np.sum(np.var(w, axis=0))))
        if sd <= STILL:
            continue
        within[n], raw[n] = w / sd, c / sd
        share[n] = _harmonic_share(w, dt, p0)
    if not within:
        raise PeriodError("demonstration: every channel is constant; there is no cycle")
    lead = max(share.values())
    chosen = [n for n in within if share[n] >= CHANNEL_SHARE * lead]
    zw = np.concatenate([within[n] for n in chosen], axis=1)
    zr = np.concatenate([raw[n] for n in chosen], axis=1)
    theta = _hold_phase(fundamental_phase(zw, dt, p0), zw, dt, p0)

    best: tuple[int, float, Cycles, Array, dict[str, Array], tuple[int, int, list[int]] | None]
    z0 = np.zeros(0)
    empty = Cycles(z0, z0, z0, z0, z0, z0, np.zeros((0, 1, 1)))
    best = (-2, 0.0, empty, np.zeros(0, bool), {}, None)
    for off in CUT_OFFSETS:
        cyc = cut_cycles(theta, zw, zr, dt, offset=TWO_PI * off)
        good, reasons = _judge(cyc)
        pause = cyc.tempo > TEMPO_MAX  # a stroke across the others is small, not a pause
        runs = _bridged_runs(good, pause)
        run = max(runs, key=lambda r: (r[1] - r[0] - len(r[2]), -len(r[2])), default=None)
        score = -1 if run is None else run[1] - run[0] - len(run[2])
        if score > best[0]:
            best = (score, TWO_PI * off, cyc, good, reasons, run)
    score, _, cyc, good, reasons, run = best
    k = cyc.duration.size
    cycle_times = tu[0] - tt[0] + cyc.bounds * dt
    found = float(np.median(cyc.duration)) if k else p0
    if k < 2 or run is None or score < max(2, MIN_RUN_SHARE * k):
        _refuse(k, found, cyc, good, reasons, cycle_times, p0, max(score, 0))
    assert run is not None
    i, j, bridged = run
    while True:
        inside = [c for c in range(i, j) if c not in bridged]
        template = np.median(cyc.curves[inside], axis=0)
        bounds = _refine_bounds(cyc.bounds, zr, template, i, j)
        # a cycle whose refined boundary lies past either end of the signal is not whole
        # there (its samples are missing): it is left out while two cycles remain
        if len(inside) > 2 and bounds[j] > theta.size - 1:
            j -= 1
        elif len(inside) > 2 and bounds[i] < 0.0:
            i += 1
        else:
            break
        bridged = [c for c in bridged if i < c < j - 1]
    # with too few cycles to drop one, an end off the signal keeps its cut boundary
    outside = (bounds < 0.0) | (bounds > theta.size - 1)
    bounds = np.where(outside, cyc.bounds, bounds)
    duration = np.diff(bounds) * dt
    # where the hand holds still: the speed of the features with their drift, against its
    # median over the span (a hold before the retreat, a pause to regrip)
    loc = float(np.median(duration[i:j]))
    speed, h = _speed(zr, dt, loc), max(1, int(round(0.1 * loc / dt)))
    ref = float(np.median(speed[int(bounds[i]) : int(math.ceil(bounds[j])) + 1]))
    # an end cycle may run into the hold before the retreat (the hold looks like the cycle
    # stopped at its boundary): the held time is left out of the period
    held_i = _start_rest(speed, ref, bounds[i], bounds[i + 1], h)
    if held_i == 0.0 and j - i >= 2:
        # no still run: where the motion began (a start from rest without a clear stillness)
        held_i = _motion_start(speed, ref, bounds[i], bounds[i + 1], h)
    # from rest (a ramp in, maybe), the first cycle holds the part of a stroke moved in it;
    # so does one that starts as the hand starts from rest and is shorter than the next ones
    # (a stroke from rest is not faster than the next: the person took hold mid stroke, and
    # its boundary is where the motion began, not a stroke's start)
    timed_i = j - i >= 2 and (
        held_i > 0.0
        or (
            j - i >= 3
            and duration[i] < float(np.median(duration[i + 1 : min(j, i + 4)]))
            and _rest_before(speed, ref, bounds[i], h)
        )
    )
    stop_at = _hold_start(speed, ref, bounds[j - 1], bounds[j], h)
    settled = stop_at is None and j - i >= 2
    if settled:
        # no still run: where the motion ended before a settling hold
        stop_at = _motion_stop(speed, ref, bounds[j - 1], bounds[j], h)
        settled = stop_at is not None
    # (negative where the hand stops after the last boundary: it moved until then)
    held_j = 0.0 if stop_at is None else float(bounds[j]) - stop_at
    # where the hand holds at the end, the point of the cycle it holds at says how much of
    # the last cycle it made
    made = None
    if stop_at is not None and j - i >= 2 and not settled:
        template = np.median(cyc.curves[max(i, j - 5) : j - 1], axis=0)
        made = _held_phase(zr, template, bounds, j, stop_at, h)
    measured: list[int] = []
    per, strokes = _mean_stroke(
        bounds,
        i,
        j,
        bridged,
        speed,
        ref,
        h,
        dt,
        (held_i, held_j),
        made,
        (timed_i, settled),
        measured,
    )
    t_start = float(tu[0] + bounds[i] * dt)
    t_stop = float(tu[0] + bounds[j] * dt)
    start = int(np.searchsorted(tt, t_start - 1e-9 * dt))
    stop = int(np.searchsorted(tt, t_stop - 1e-9 * dt))
    stop = min(max(stop, start + 2), tt.size)
    # the phase between the refined boundaries: the fundamental's phase, stretched so that
    # each cycle runs from one boundary to the next
    idx = np.arange(theta.size, dtype=float)
    at = np.interp(bounds, idx, theta)
    ks = np.arange(bounds.size, dtype=float) - i
    pos = np.interp(tt, tu, idx)
    th_t = np.interp(pos, idx, theta)
    th = np.interp(th_t, at, TWO_PI * ks) if np.all(np.diff(at) > 0) else th_t - at[i]
    th = np.where(th_t < at[0], TWO_PI * ks[0] + th_t - at[0], th)
    th = np.where(th_t > at[-1], TWO_PI * ks[-1] + th_t - at[-1], th)
    phase = np.where(tt < tu[0], -1.0, np.where(tt > tu[-1], math.inf, th))
    warnings: list[str] = []
    for q in bridged:
        if cyc.tempo[q] > TEMPO_MAX or cyc.gain[q] < GAIN_MIN:
            warnings.append(
                f"the motion paused in cycle {q - i + 1} of the span ({cycle_times[q]:.3g} - "
                f"{cycle_times[q + 1]:.3g} s, {cyc.duration[q]:.3g} s long); the span bridges it"
            )
    inside = [c for c in range(i, j) if c not in bridged]
    repeat = cyc.consecutive_difference(np.asarray(inside))
    span = Span(
        per,
        phase,
        start,
        stop,
        j - i,
        True,
        "estimated",
        repeat,
        warnings,
        cycle_times,
        good,
        [c - i for c in bridged],
        strokes,
        bool(measured),
    )
    return span


def _end_stroke(
    duration: Array, i: int, j: int, c: int, held: float, made: float | None = None
) -> tuple[float, float]:
    """The strokes in end cycle ``c`` of the span [i, j), holding ``held`` s of stillness, and
    the time (s) they took.

    The boundary at the span's end is placed where the median cycle fits best, and next to a
    hold, an approach or a stroke cut short it fits in more than one place. Where the hand
    holds, ``made`` (the fraction of a cycle at which it stopped, see :func:`_held_phase`)
    counts, when it agrees with the moving time over the next three neighbours' median to
    HELD_PHASE_SLACK. Otherwise an end cycle moving for more than TEMPO_MAX times that
    median holds one stroke of about the median duration (the rest is not a stroke), one
    moving for less than its inverse a part of one (its moving time over the median).
    """
    # a negative ``held``: the hand stopped after the boundary, and moved until then
    moving = max(float(duration[c]) - max(held, 0.0), 0.0)
    nb = duration[c + 1 : min(c + 4, j)] if c == i else duration[max(c - 3, i) : c]
    if nb.size < 2:
        return 1.0, moving
    med = float(np.median(nb))
    ratio = moving / med
    if made is not None:
        until = max(float(duration[c]) - held, 0.0)
        share = made + max(0, round(until / med - made))
        if abs(share - until / med) < HELD_PHASE_SLACK:
            return share, until
    if ratio > TEMPO_MAX:
        return 1.0, med
    if ratio < 1.0 / TEMPO_MAX:
        return ratio, moving
    return 1.0, moving


def _timed_stroke(
    duration: Array, i: int, j: int, c: int, held: float
) -> tuple[float, float] | None:
    """The part of a stroke in end cycle ``c`` of the span [i, j) and the time (s) it took,
    where the hand started from rest or stopped for a hold ``held`` s into it (negative: that
    long after its end) with no still run marking it (see :func:`_motion_start`,
    :func:`_motion_stop`): its moving time over the median of the next three neighbours,
    or None where that is not above 0 and under 1 + HELD_PHASE_SLACK (not a part of one)."""
    nb = duration[c + 1 : min(c + 4, j)] if c == i else duration[max(c - 3, i) : c]
    if nb.size < 2:
        return None
    until = max(float(duration[c]) - held, 0.0)
    share = until / float(np.median(nb))
    if 0.0 < share < 1.0 + HELD_PHASE_SLACK:
        return share, until
    return None


def _held_phase(
    z: Array, template: Array, bounds: Array, j: int, stop_at: float, h: int
) -> float | None:
    """The cycles (fraction, past the last cycle's start) the hand made before it stopped at
    ``stop_at`` (sample) for the hold at the span's end, from the point of the median cycle
    ``template`` (the last few cycles', on the phase grid from a boundary) it holds at; None
    where the cycle before the last holds no sample."""
    n = z.shape[0]
    e = min(int(math.ceil(stop_at)), n - 1)
    at = z[e : min(e + h, n)].mean(axis=0)
    # the cycle before the last, whole: its mean places the median cycle (drift allowed)
    before = z[int(math.ceil(bounds[j - 2])) : int(math.floor(bounds[j - 1])) + 1]
    if before.shape[0] == 0:
        return None
    centre = before.mean(axis=0)
    m = template.shape[0]
    fine = np.arange(10 * m) / 10.0
    k0 = np.floor(fine).astype(int)
    frac = (fine - k0)[:, None]
    path = template[k0 % m] * (1.0 - frac) + template[(k0 + 1) % m] * frac
    q = int(np.argmin(np.sum((path - (at - centre)) ** 2, axis=1)))
    return q / (10.0 * m)


def _start_rest(speed: Array, ref: float, lo: float, hi: float, h: int) -> float:
    """Samples (fractional) at the start of the first cycle [lo, hi] during which the hand is
    still: a still run (speed under STILL_SPEED of ``ref`` for h samples or more, sought from
    h samples before the boundary) reaching into the cycle."""
    n = speed.size
    a, b = max(int(math.floor(lo)) - h, 0), min(int(math.ceil(hi)), n - 1)
    if b - a < 4:
        return 0.0
    still = speed[a : b + 1] < STILL_SPEED * ref
    if not still[0]:
        return 0.0
    moving = np.flatnonzero(~still)
    r1 = a + (int(moving[0]) if moving.size else still.size)
    if r1 - a < h:
        return 0.0
    return float(np.clip(_stop_edge(speed, r1 - 1, -1, h) - lo, 0.0, hi - lo))


def _hold_start(speed: Array, ref: float, lo: float, hi: float, h: int) -> float | None:
    """Where (fractional sample) the hand stops for a hold that begins in the last cycle
    [lo, hi] or just after it (within 2h samples), or None: a still run (speed under
    STILL_SPEED of ``ref`` for h samples or more) reaching 2h samples past the boundary."""
    n = speed.size
    a, b = max(int(math.floor(lo)), 0), min(int(math.ceil(hi)) + 2 * h, n - 1)
    if b - a < 4:
        return None
    still = speed[a : b + 1] < STILL_SPEED * ref
    if not still[-1]:
        return None
    moving = np.flatnonzero(~still)
    r0 = a + (int(moving[-1]) + 1 if moving.size else 0)
    if b + 1 - r0 < h:
        return None
    return max(_stop_edge(speed, r0, 1, h), float(lo))


def _motion_stop(speed: Array, ref: float, lo: float, hi: float, h: int) -> float | None:
    """Where (fractional sample) the hand stops in the last cycle [lo, hi] or just after it
    (within one cycle) where no still run marks the hold (it settles with a wobble), or
    None: after the last sample whose speed reaches MOTION_SPEED of ``ref``, QUIET_SHARE of a
    cycle or more of quieter signal (a hold, not the recording ending mid-stroke)."""
    n = speed.size
    cyc = hi - lo
    a, b = max(int(math.floor(lo)), 0), min(int(math.ceil(hi + cyc)), n - 1)
    if b - a < 4 or cyc <= 0.0:
        return None
    fast = np.flatnonzero(speed[a : b + 1] >= MOTION_SPEED * ref)
    if not fast.size:
        return None
    k = a + int(fast[-1])
    if k <= a or b - k < QUIET_SHARE * cyc:
        return None
    slow = np.flatnonzero(speed[k : b + 1] < 0.5 * ref)
    if not slow.size:
        return None
    return max(_stop_edge(speed, k + int(slow[0]), 1, h), float(lo))


def _rest_before(speed: Array, ref: float, lo: float, h: int) -> bool:
    """Whether the hand was still (speed under STILL_SPEED of ``ref``) for h samples or more
    within 2 h samples before sample ``lo``, and not moving at MOTION_SPEED of it there: it
    started from rest at the boundary ``lo`` (a slowing approach is still only briefly)."""
    a, b = max(int(math.floor(lo)) - 2 * h, 0), min(int(math.floor(lo)), speed.size - 1)
    if b - a < h:
        return False
    near = speed[a:b]
    return bool(
        np.count_nonzero(near < STILL_SPEED * ref) >= h and not np.any(near >= MOTION_SPEED * ref)
    )


def _motion_start(speed: Array, ref: float, lo: float, hi: float, h: int) -> float:
    """Samples (fractional) at the start of the first cycle [lo, hi] before the hand began to
    move where no still run marks the rest (0.0 where it moved from the start): the first
    sample whose speed reaches MOTION_SPEED of ``ref`` (from one cycle before the boundary),
    after QUIET_SHARE of a cycle of quieter signal, or after the start of the signal (the
    rest before it trimmed) where h samples or more of it are still (STILL_SPEED)."""
    n = speed.size
    cyc = hi - lo
    a, b = max(int(math.floor(lo - cyc)), 0), min(int(math.ceil(hi)), n - 1)
    if b - a < 4 or cyc <= 0.0:
        return 0.0
    fast = np.flatnonzero(speed[a : b + 1] >= MOTION_SPEED * ref)
    if not fast.size:
        return 0.0
    k = a + int(fast[0])
    rest = int(np.count_nonzero(speed[a:k] < STILL_SPEED * ref))
    if k >= b or (k - a < QUIET_SHARE * cyc and (a > 0 or rest < h)):
        return 0.0
    slow = np.flatnonzero(speed[a : k + 1] < 0.5 * ref)
    if not slow.size:
        return 0.0
    return float(np.clip(_stop_edge(speed, a + int(slow[-1]), -1, h) - lo, 0.0, cyc))


def _mean_stroke(
    bounds: Array,
    i: int,
    j: int,
    bridged: list[int],
    speed: Array,
    ref: float,
    h: int,
    dt: float,
    held_ends: tuple[float, float],
    made: float | None = None,
    timed: tuple[bool, bool] = (False, False),
    measured: list[int] | None = None,
) -> tuple[float, int]:
    """Mean stroke duration (s) and the strokes in the span [i, j) of cycles.

    The period is the time the hand moved in the span over the strokes it made: every stroke
    counts (the tempo varies, and a mean over some strokes is not the recording's), the time
    it held still does not. Unbroken, the span's cycles are its strokes; at either end the
    hand's stillness (``held_ends``, samples) is left out and the end cycles counted by
    :func:`_end_stroke` (``made``: see :func:`_held_phase`), or where ``timed`` (start, end)
    says no still run marked the rest or the hold, by :func:`_timed_stroke` (the cycles it
    counted are appended to ``measured``). Across a pause, the stretch of
    the bridged cycles and their neighbours (whose boundaries the stillness moves) holds
    whole strokes and the pause: the time the hand held still there is measured and left
    out, and its strokes are the rest over the other cycles' median duration.
    """
    duration = np.diff(bounds) * dt
    total = float(bounds[j] - bounds[i]) * dt
    measured = [] if measured is None else measured
    # the end cycles' strokes and moving time (a part of a stroke, or a stroke and more,
    # where a boundary went astray)
    ends = 0.0
    for c, held in ((i, held_ends[0]), (j - 1, held_ends[1])) if j - i > 1 else ():
        part = _timed_stroke(duration, i, j, c, held * dt) if timed[c != i] else None
        if part is not None:
            measured.append(c)
        share, moving = part or _end_stroke(
            duration, i, j, c, held * dt, made if c == j - 1 else None
        )
        ends += share - 1.0
        total -= float(duration[c]) - moving
    if not bridged:
        if ends == 0.0 and total == float(bounds[j] - bounds[i]) * dt:
            return total / (j - i), j - i  # nothing at the ends: the span's time, as it is
        return total / (j - i + ends), max(1, round(j - i + ends))
    stretches: list[tuple[int, int]] = []
    for g0, g1 in _groups(bridged):
        p, q = max(g0 - 1, i), min(g1 + 1, j)
        if stretches and p <= stretches[-1][1]:
            stretches[-1] = (stretches[-1][0], q)
        else:
            stretches.append((p, q))
    spanned = {c for p, q in stretches for c in range(p, q)}
    outside = [c for c in range(i, j) if c not in spanned]
    loc = float(np.median(duration[outside])) if outside else total / (j - i)
    strokes, still = len(outside), 0.0
    for p, q in stretches:
        a, b = int(math.floor(bounds[p])), min(int(math.ceil(bounds[q])) + 1, speed.size)
        run = _longest_run(speed[a:b] < STILL_SPEED * ref)
        held = 0.0 if run is None else _held_time(speed, a + run[0], a + run[1], h) * dt
        if held < 0.5 * loc:
            held = 0.0  # a slow stroke, not a pause
        moving = float(bounds[q] - bounds[p]) * dt - held
        strokes += max(1, round(moving / loc))
        still += held
    return (total - still) / (strokes + ends), max(1, round(strokes + ends))


def _held_time(speed: Array, r0: int, r1: int, h: int) -> float:
    """Samples (fractional) the hand held still around the still run [r0, r1)."""
    return max(_stop_edge(speed, r1 - 1, -1, h) - _stop_edge(speed, r0, 1, h), 0.0)


def _stop_edge(speed: Array, r: int, step: int, h: int) -> float:
    """Where (fractional sample) the hand stopped before still sample ``r`` (``step`` = 1) or
    started again after it (``step`` = -1).

    The speed is a difference over 2h samples: where the hand stops at a sample it falls from
    the speed before the stop (h samples earlier) to zero (h samples later), and crosses half
    the speed before at the stop itself; likewise where it starts again.
    """
    n = speed.size
    far = int(np.clip(r - step * 2 * h, 0, n - 1))
    half = 0.5 * float(speed[far])
    k = r
    while 0 < k < n - 1 and k != far and speed[k - step] < half:
        k -= step
    k0 = k - step  # at or above half; k below it
    if not 0 <= k0 < n:
        return float(k)
    v0, v1 = float(speed[k0]), float(speed[k])
    frac = (v0 - half) / (v0 - v1) if v0 > v1 else 0.0
    return k0 + step * float(np.clip(frac, 0.0, 1.0))


def _speed(z: Array, dt: float, per: float) -> Array:
    """Speed per sample over a tenth of a period either side (sensor noise averages out)."""
    h = max(1, int(round(0.1 * per / dt)))
    n = z.shape[0]
    ahead = z[np.minimum(np.arange(n) + h, n - 1)]
    behind = z[np.maximum(np.arange(n) - h, 0)]
    return np.asarray(np.linalg.norm(ahead - behind, axis=1) / (2 * h * dt))


def _hold_phase(theta: Array, z: Array, dt: float, per: float) -> Array:
    """The phase with the whole cycles it runs on while the hand holds still taken out.

    Smoothed over about a cycle, the fundamental's phase keeps advancing through a pause or a
    hold. Inside each still stretch (speed under STILL_SPEED of the median for half a period
    or more) it holds; after it the phase resumes where it stopped and joins the
    fundamental's phase (less the whole cycles it ran on) over the next period.
    """

    if z.shape[0] < 4:
        return theta
    v = _speed(z, dt, per)
    still = v < STILL_SPEED * float(np.median(v))
    out = theta.copy()
    d = np.diff(np.concatenate([[0], still.astype(np.int8), [0]]))
    runs = zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist(), strict=True)
    n = theta.size
    blend = max(1, int(round(per / dt)))
    for i, j in runs:
        if (j - i) * dt < 0.5 * per or i == 0 or j >= n:
            continue
        # the hand resumes where it stopped: the phase holds over the stretch and picks up
        # at its value there; the fundamental's phase, which rings on through the stillness,
        # is followed again a period later, less the whole cycles it ran on
        held = float(out[i])
        m = round((float(out[j]) - held) / TWO_PI)
        out[i:j] = held
        out[j:] -= TWO_PI * m
        e = float(out[j]) - held
        ramp = np.clip(1.0 - np.arange(n - j) / blend, 0.0, None)
        out[j:] -= e * ramp
    return np.asarray(np.maximum.accumulate(out))


def _groups(cycles: list[int]) -> list[tuple[int, int]]:
    """Consecutive cycle numbers grouped as [first, last + 1)."""
    out: list[tuple[int, int]] = []
    for c in cycles:
        if out and out[-1][1] == c:
            out[-1] = (out[-1][0], c + 1)
        else:
            out.append((c, c + 1))
    return out


def _refine_bounds(bounds: Array, z: Array, template: Array, i: int, j: int) -> Array:
    """Cycle boundaries (fractional samples) moved to where the median cycle fits best.

    The fundamental's phase is smoothed over about a cycle and is biased where the motion
    changes (next to an approach, a pause, the ends); around each boundary the recording is
    matched against the median cycle at the local period (a free offset absorbs the drift),
    on both sides inside the span and on the inner side at its ends.
    """
    m = template.shape[0]
    out = bounds.copy()
    n = z.shape[0]
    shifts = np.linspace(-0.25, 0.25, 41)
    ks = np.arange(max(i, 0), min(j, bounds.size - 1) + 1)
    if ks.size == 0:
        return out
    # every boundary at once: its window of samples padded to the longest, masked
    b = bounds[ks]
    nxt = np.minimum(ks + 1, bounds.size - 1)
    prv = np.maximum(ks - 1, 0)
    left = np.where(ks > 0, bounds[ks] - bounds[prv], bounds[nxt] - bounds[ks])
    right = np.where(ks + 1 < bounds.size, bounds[nxt] - bounds[ks], left)
    per = 0.5 * (left + right)
    lo = np.where(ks > i, b - 0.5 * per, b)
    hi = np.where(ks < j, b + 0.5 * per, b)
    first = np.maximum(0, np.ceil(lo)).astype(int)
    last = np.minimum(n - 1, np.floor(hi)).astype(int)
    count = last - first + 1
    use = count >= 4
    if not use.any():
        return out
    ks, b, per, first, count = ks[use], b[use], per[use], first[use], count[use]
    width = int(count.max())
    idx = first[:, None] + np.arange(width)[None, :]  # (K, L)
    mask = np.arange(width)[None, :] < count[:, None]
    # channel-major copies (d, K, L): the per-sample arithmetic then runs along the samples
    xt = np.ascontiguousarray(np.moveaxis(z[np.minimum(idx, n - 1)], 2, 0))
    tpl = np.ascontiguousarray(template.T)  # (d, m), and each column's successor
    tpl_next = np.ascontiguousarray(np.roll(template, -1, axis=0).T)
    rows = np.arange(ks.size)

    def errors(sh: Array) -> Array:
        """Squared misfit (K, S) of each boundary's window at shifts ``sh`` (K, S)."""
        out = np.empty(sh.shape)
        # boundaries per block: a block's arrays stay in cache
        block = max(1, REFINE_BLOCK // (sh.shape[1] * width * z.shape[1]))
        for k0 in range(0, ks.size, block):
            kb = slice(k0, k0 + block)
            pk = per[kb, None, None]
            u = (idx[kb, None, :] - b[kb, None, None] - sh[kb, :, None] * pk) / pk * m
            u = np.mod(u, m)  # (k, S, L)
            i0 = np.floor(u).astype(int)
            frac = u - i0
            i0 %= m
            model = tpl.take(i0, axis=1)  # (d, k, S, L)
            upper = tpl_next.take(i0, axis=1)
            model *= 1.0 - frac
            upper *= frac
            model += upper
            r = np.subtract(xt[:, kb, None, :], model, out=model)
            mk = mask[None, kb, None, :]
            r *= mk
            # each window's sum over its samples, added in sample order (as over (K, S, L, d)):
            # samples first, so that the sum runs along them
            by_sample = np.ascontiguousarray(np.moveaxis(r, -1, 0))
            r -= (np.sum(by_sample, axis=0) / count[None, kb, None])[..., None]
            r *= mk
            r *= r
            # summed over samples and channels in (K, S, L, d) order
            out[kb] = np.sum(np.ascontiguousarray(r.transpose(1, 2, 3, 0)), axis=(2, 3))
        return out

    # the best of every fourth shift, then every shift within four of it
    coarse = np.arange(0, shifts.size, 4)
    e_coarse = errors(np.broadcast_to(shifts[coarse], (ks.size, coarse.size)))
    qc = coarse[np.argmin(e_coarse, axis=1)]
    # every shift within five of the best coarse one: those at four and at zero are known
    errs = np.full((ks.size, shifts.size), np.inf)
    known = np.clip(qc[:, None] + np.array([-4, 0, 4])[None, :], 0, shifts.size - 1)
    errs[rows[:, None], known] = e_coarse[rows[:, None], known // 4]
    new = np.clip(qc[:, None] + np.array([-5, -3, -2, -1, 1, 2, 3, 5]), 0, shifts.size - 1)
    errs[rows[:, None], new] = errors(shifts[new])
    q = np.argmin(errs, axis=1)
    off = shifts[q]
    inner = (q > 0) & (q < shifts.size - 1)
    qa, qc = np.clip(q - 1, 0, shifts.size - 1), np.clip(q + 1, 0, shifts.size - 1)
    ea, eb, ec = errs[rows, qa], errs[rows, q], errs[rows, qc]
    den = ea - 2.0 * eb + ec
    ok = inner & (den > 0) & np.isfinite(den)
    off = off + np.where(ok, 0.5 * (ea - ec) / np.where(ok, den, 1.0), 0.0) * (
        shifts[1] - shifts[0]
    )
    out[ks] = b + off * per
    out[i : j + 1] = np.maximum.accumulate(out[i : j + 1])
    return out


class _FewCycles(PeriodError):
    """Fewer than two cycles lie wholly inside the recording (two cycles filling it exactly
    are checked by the smooth phase model instead, which reaches its edges)."""


def _refuse(
    k: int,
    found: float,
    cyc: Cycles,
    good: Array,
    reasons: dict[str, Array],
    cycle_times: Array,
    p0: float,
    run: int,
) -> None:
    """Raise the PeriodError that says what was found and what would work."""
    if k < 2:
        raise _FewCycles(
            f"demonstration: the motion does not repeat (best candidate period {p0:.3g} s: "
            f"{k} whole cycle{'s' if k != 1 else ''} of it were found); a period needs two "
            f"whole cycles to be verified: {WHAT_TO_DO}",
            best_period=p0,
            best_difference=math.nan,
        )
    why = ", ".join(f"{int(r.sum())} in {name}" for name, r in reasons.items() if int(r.sum()) > 0)
    diff = cyc.consecutive_difference(np.arange(k))
    # the longest stretch of cycles at least alike in shape, as a window to try
    alike = (cyc.shape < SHAPE_MAX).astype(np.int8)
    d = np.diff(np.concatenate([[0], alike, [0]]))
    runs = list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist(), strict=True))
    hint = ""
    if runs:
        i, j = max(runs, key=lambda r: r[1] - r[0])
        if j - i >= 3:
            hint = (
                f" the strokes at {cycle_times[i]:.3g} - {cycle_times[j]:.3g} s look most "
                f"alike: try that window (start, end) with period {found:.3g} s"
            )
    advice = hint or f" try period {found:.3g} s if that is the rhythm, or a window around it"
    if not hint and not good.any():
        advice = f" nothing in the recording repeats: {WHAT_TO_DO}"
    raise PeriodError(
        f"demonstration: no clear period: too few cycles in a row agree (best candidate "
        f"period {found:.3g} s: {k} cycles were cut at it, {int(good.sum())} accepted, at most "
        f"{run} in a row; rejected: {why}; "
        f"consecutive cycles differ by {diff:.2f}, 0 = identical);{advice}",
        best_period=found,
        best_difference=diff,
    )
