"""Gaps in a recording: samples that are NaN (a marker not seen) or missing from ``t``.

Motion capture loses markers for a frame or two; a recorder drops samples. :func:`fill_gaps`
interpolates short gaps along each channel's geodesic (straight lines for positions, slerp for
orientations, the affine-invariant geodesic for stiffness), splits the recording at long ones
and keeps its longest good part, and reports every gap it found. :meth:`rpdmp.Skill.fit` refuses
NaN; pass a recording with gaps through :func:`fill_gaps` first (see ``docs/recordings.md``).

    from rpdmp.gaps import fill_gaps
    g = fill_gaps(t, {"position": P, "orientation": Q})
    skill = Skill().fit(g.t, **g.channels)
    g.gaps        # every gap: where, how long, NaN or missing, filled or split at
    g.warnings    # what was done, in words
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from .manifolds import SO3, SPD, Euclidean, Manifold, UnitQuaternion
from .manifolds.base import Array

__all__ = ["MAX_GAP_SAMPLES", "Gap", "GapsFilled", "describe", "fill_gaps"]

#: gaps up to this many samples are interpolated; longer ones split the recording
MAX_GAP_SAMPLES = 3
#: a time step this many nominal steps long or more means samples are missing
MISSING_STEP = 1.5


@dataclass(frozen=True)
class Gap:
    """One gap: ``kind`` "nan" (samples present, values NaN; ``channels`` names which) or
    "missing" (samples absent from ``t``); it begins after the sample at ``after_s`` and ends
    before the one at ``before_s`` (s from ``t[0]``); ``n_samples`` samples are lost;
    ``filled`` says whether it was interpolated (else the recording was split there)."""

    kind: str
    after_s: float
    before_s: float
    n_samples: int
    filled: bool
    channels: tuple[str, ...] = ()


@dataclass
class GapsFilled:
    """The result of :func:`fill_gaps`: the recording's longest good part, gaps filled.

    ``t`` and ``channels`` are that part (``t`` in the time of the input); ``kept_s`` its
    (first, last) time from the input's ``t[0]``; ``parts_s`` every good part the long gaps
    left; ``gaps`` every gap found (filled or not); ``warnings`` says what was done.
    """

    t: Array
    channels: dict[str, Array]
    gaps: list[Gap]
    kept_s: tuple[float, float]
    parts_s: list[tuple[float, float]]
    warnings: list[str] = field(default_factory=list)

    @property
    def n_filled(self) -> int:
        """Samples interpolated (NaN and missing together)."""
        return int(sum(g.n_samples for g in self.gaps if g.filled))


def _manifold(name: str, arr: Array) -> Manifold:
    if name == "orientation" and arr.shape[1:] == (4,):
        return UnitQuaternion()
    if name == "orientation" and arr.shape[1:] == (3, 3):
        return SO3()
    if name == "stiffness" and arr.ndim == 3 and arr.shape[1] == arr.shape[2]:
        return SPD(arr.shape[1])
    return Euclidean(int(np.prod(arr.shape[1:])) if arr.ndim > 1 else 1)


def _runs(mask: Array) -> list[tuple[int, int]]:
    """[i, j) of every run of True in ``mask``."""
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist(), strict=True))


def _geodesic_fill(m: Manifold, x: Array, t: Array, i: int, j: int) -> None:
    """Fill x[i:j] in place on the geodesic from x[i - 1] to x[j] (by time)."""
    a, b = x[i - 1], x[j]
    s = (t[i:j] - t[i - 1]) / (t[j] - t[i - 1])
    flat = isinstance(m, Euclidean)
    if flat:
        x[i:j] = a + s.reshape((-1,) + (1,) * (x.ndim - 1)) * (b - a)
        return
    if isinstance(m, UnitQuaternion) and float(np.sum(a * b)) < 0.0:
        b = -b  # the short way round
    v = m.log(b, a)
    x[i:j] = np.stack([m.exp(si * v, a) for si in s])


def fill_gaps(
    t: ArrayLike, channels: Mapping[str, ArrayLike], *, max_gap: int = MAX_GAP_SAMPLES
) -> GapsFilled:
    """Fill short gaps, split at long ones and keep the longest good part; report them all.

    ``channels`` maps a name to (T, ...) samples at the times ``t`` (T,), as
    :meth:`rpdmp.Skill.fit` takes them (``position`` (T, 3), ``orientation`` (T, 4) w, x, y, z
    or (T, 3, 3), ``stiffness`` (T, m, m), others Euclidean). A sample is a gap in a channel
    when any of its values is NaN; samples are missing where a time step is at least
    ``MISSING_STEP`` times the median one. Gaps of up to ``max_gap`` samples (at least one
    good sample on either side) are interpolated along the channel's geodesic; longer ones,
    and NaN at the very ends, split the recording.
    """
    tt = np.asarray(t, dtype=float)
    if tt.ndim != 1 or tt.size < 2:
        raise ValueError(f"t: expected a 1-D array of at least 2 times, got shape {tt.shape}")
    if not np.all(np.isfinite(tt)):
        raise ValueError("t: contains NaN or infinite values (times cannot be interpolated)")
    if np.any(np.diff(tt) <= 0):
        raise ValueError("t: timestamps must be strictly increasing")
    if isinstance(max_gap, bool) or not isinstance(max_gap, (int, np.integer)) or max_gap < 0:
        raise ValueError(f"max_gap: expected a whole number of samples >= 0, got {max_gap!r}")
    if not channels:
        raise ValueError("channels: give at least one channel")
    data: dict[str, Array] = {}
    for name, v in channels.items():
        arr = np.array(v, dtype=float)
        if arr.ndim == 0 or arr.shape[0] != tt.size:
            raise ValueError(f"{name}: expected {tt.size} samples (one per time in t)")
        data[name] = arr
    t0 = float(tt[0])
    step = float(np.median(np.diff(tt)))
    gaps: list[Gap] = []

    # 1. missing samples: insert their times (they become NaN gaps to fill or split at)
    dts = np.diff(tt)
    lost = np.maximum(np.rint(dts / step).astype(int) - 1, 0)
    lost[dts < MISSING_STEP * step] = 0
    missing_at: list[tuple[int, int]] = []  # (index in the new arrays, count)
    if lost.any():
        # every sample moves up by the samples missing before it; the missing ones are spread
        # evenly over their interval
        ks = np.flatnonzero(lost)
        counts = lost[ks]
        kept_at = np.arange(tt.size) + np.concatenate(([0], np.cumsum(lost)))
        tt_new = np.empty(tt.size + int(counts.sum()))
        tt_new[kept_at] = tt
        inserted = np.ones(tt_new.size, dtype=bool)
        inserted[kept_at] = False
        k_of = np.repeat(ks, counts)
        n_of = np.repeat(counts, counts)
        within = np.arange(n_of.size) - np.repeat(np.cumsum(counts) - counts, counts) + 1
        tt_new[inserted] = tt[k_of] + (tt[k_of + 1] - tt[k_of]) * within / (n_of + 1)
        missing_at = [(int(kept_at[k]) + 1, int(c)) for k, c in zip(ks, counts, strict=True)]
        for name, arr in data.items():
            full = np.full((tt_new.size, *arr.shape[1:]), np.nan)
            full[~inserted] = arr
            data[name] = full
        tt = tt_new
    else:
        inserted = np.zeros(tt.size, dtype=bool)

    # 2. runs of NaN per channel, and the samples where any channel has a long one
    n = tt.size
    cut = np.zeros(n, dtype=bool)
    for name, arr in data.items():
        bad = ~np.all(np.isfinite(arr.reshape(n, -1)), axis=1)
        m = _manifold(name, arr)
        for i, j in _runs(bad):
            short = j - i <= max_gap and i > 0 and j < n
            if short:
                _geodesic_fill(m, arr, tt, i, j)
            else:
                cut[i:j] = True
            if not np.all(inserted[i:j]):  # NaN values (missing samples are reported once)
                gaps.append(
                    Gap(
                        "nan",
                        float(tt[max(i - 1, 0)] - t0),
                        float(tt[min(j, n - 1)] - t0),
                        int(np.sum(~inserted[i:j])),
                        short,
                        (name,),
                    )
                )
    for i, k in missing_at:
        j = i + k
        gaps.append(Gap("missing", float(tt[i - 1] - t0), float(tt[j] - t0), k, not cut[i:j].any()))
    gaps = _merge(gaps)

    # 3. split at the long gaps; keep the longest good part
    parts = [(i, j) for i, j in _runs(~cut) if j - i >= 2]
    if not parts:
        raise ValueError("channels: every sample is inside a long gap; nothing is left to use")
    parts_s = [(float(tt[i] - t0), float(tt[j - 1] - t0)) for i, j in parts]
    i, j = max(parts, key=lambda p: float(tt[p[1] - 1] - tt[p[0]]))
    warnings: list[str] = []
    filled = [g for g in gaps if g.filled]
    if filled:
        warnings.append(
            f"{len(filled)} short gap{'s' if len(filled) != 1 else ''} "
            f"({sum(g.n_samples for g in filled)} samples) interpolated"
        )
    long_gaps = [g for g in gaps if not g.filled]
    if long_gaps:
        warnings.append(
            f"{len(long_gaps)} gap{'s' if len(long_gaps) != 1 else ''} longer than {max_gap} "
            f"samples split the recording into {len(parts)} parts; the longest, "
            f"{tt[i] - t0:.3g} - {tt[j - 1] - t0:.3g} s, is kept"
        )
    return GapsFilled(
        tt[i:j].copy(),
        {name: arr[i:j].copy() for name, arr in data.items()},
        gaps,
        (float(tt[i] - t0), float(tt[j - 1] - t0)),
        parts_s,
        warnings,
    )


def _merge(gaps: list[Gap]) -> list[Gap]:
    """One entry per NaN gap seen in several channels at the same samples."""
    out: dict[tuple[str, float, float], Gap] = {}
    for g in gaps:
        key = (g.kind, g.after_s, g.before_s)
        if key in out:
            h = out[key]
            out[key] = Gap(
                h.kind,
                h.after_s,
                h.before_s,
                max(h.n_samples, g.n_samples),
                h.filled and g.filled,
                h.channels + g.channels,
            )
        else:
            out[key] = g
    return sorted(out.values(), key=lambda g: (g.after_s, g.kind))


def describe(gaps: list[Gap]) -> str:
    """The gaps in one line, for a report."""
    if not gaps:
        return "no gaps"
    parts = [
        f"{g.n_samples} {g.kind} after {g.after_s:.3f} s ({'filled' if g.filled else 'split'})"
        for g in gaps
    ]
    return f"{len(gaps)} gap{'s' if len(gaps) != 1 else ''}: " + "; ".join(parts)
