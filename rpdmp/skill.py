"""A robot skill: position, orientation and stiffness DMPs driven by one phase.

Running separate primitives lets position and orientation drift out of phase; a :class:`Skill`
shares one phase and one frequency between all of its channels, so they stay in step for any
number of cycles, under frequency modulation and with an external phase source (an adaptive
oscillator that follows a partner).

Fitting from a real demonstration (several noisy cycles at a wavering rate):

1. the period and a phase per sample are estimated from all channels together
   (:mod:`rpdmp.period`), which aligns the cycles even when the rate varies;
2. each channel's mean cycle is fitted to *all* samples of the full cycles at once: a Fourier
   series of the phase in the tangent space at the channel's Frechet mean, with a slow
   polynomial drift of the mean as nuisance terms. Averaging over cycles removes the noise;
3. a :class:`~rpdmp.dmp.PeriodicDMP` per channel is fitted to the mean cycle sampled on a
   uniform phase grid.
"""

from __future__ import annotations

import copy
import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, cast

import numpy as np
from numpy.typing import ArrayLike

from . import errors as fit_errors
from ._checks import TWO_PI, check_int, check_positive
from ._document import check_header
from .cycle import CycleRegression, fourier_design
from .dmp import DMPState, NotFittedError, PeriodicDMP
from .manifolds import SO3, SPD, Euclidean, Manifold, UnitQuaternion
from .manifolds.base import Array
from .options import FitOptions
from .oscillator import AdaptiveOscillator
from .period import PeriodError
from .rotations import matrix_from_quaternion, quaternion_from_matrix
from .span import Span, find_span

logger = logging.getLogger(__name__)

FORMAT = "rpdmp.skill"
VERSION = 1
ORIENTATIONS = ("quaternion", "so3")
#: default grid spacing of the fitted mean cycle (s): the studio's control period
GRID_DT = 0.002
#: bounds on the number of grid samples per cycle
MIN_GRID, MAX_GRID = 200, 2000
#: samples a fit works on at most (longer recordings are thinned evenly)
MAX_FIT_SAMPLES = 10000
#: samples used to place each channel's chart centre (its Frechet mean)
CHART_SAMPLES = 1000
#: the chart centre need not be the exact mean: any point near it serves (chart units)
CHART_TOL = 1e-4
#: fewest samples a given period may hold
MIN_PERIOD_SAMPLES = 8
#: largest magnitude of a Euclidean channel's values (their squares must stay finite)
MAX_MAGNITUDE = 1e12
#: largest grid of the mean cycle and most Fourier harmonics a skill accepts
MAX_SAMPLES_PER_CYCLE = 100_000
MAX_HARMONICS = 500
#: degree of the slow drift of the mean modelled while fitting the mean cycle
DRIFT_DEGREE = 2

#: most recordings one fit takes
MAX_RECORDINGS = 100
#: channel names with a fixed meaning (any other is an extra Euclidean channel)
KNOWN_CHANNELS = ("position", "orientation", "stiffness")
RESERVED = (*KNOWN_CHANNELS, "rotation_matrix")

__all__ = [
    "FORMAT",
    "VERSION",
    "FitOptions",
    "PeriodError",
    "Recording",
    "Skill",
    "SkillState",
    "skill_schema",
]

#: one demonstration as :meth:`Skill.fit` takes it in a list: ``(t, {"position": P, ...})``
Recording = tuple[ArrayLike, Mapping[str, ArrayLike]]


def is_recording_list(t: Any) -> bool:
    """Whether ``t`` is a list of ``(t, channels)`` recordings rather than one array of times."""
    if isinstance(t, np.ndarray) or not isinstance(t, (list, tuple)):
        return False
    return len(t) == 0 or any(
        isinstance(item, (tuple, list)) and len(item) == 2 and isinstance(item[1], Mapping)
        for item in t
    )


@dataclass
class _Recording:
    """One validated recording: all its times, the thinned times and channels, chart coords."""

    t_full: Array
    t: Array
    stride: int
    data: dict[str, tuple[Manifold, Array]]
    coords: dict[str, Array] = field(default_factory=dict)


def _largest_finite(values: Sequence[float]) -> float | None:
    finite = [float(v) for v in values if np.isfinite(v)]
    return max(finite) if finite else None


def _align(
    recs: Sequence[_Recording],
    spans: Sequence[Span],
    means: Mapping[str, Array],
    grid_n: int,
    n_harm: int,
) -> tuple[list[float], list[dict[str, Array]]]:
    """Phase offsets that put every recording's cycle on the first one's phase, and each
    recording's own mean cycle on the common phase grid.

    Each recording's mean cycle is fitted on its own; recording k's offset d is the circular
    shift that best matches its cycle (centred, each channel scaled by the first recording's
    within-cycle motion) to the first's: its sample at phase p is at p - d of the first.
    """
    kinematic = [n for n in recs[0].data if n in ("position", "orientation")]
    keys = kinematic or list(recs[0].data)
    grid_phase = TWO_PI * np.arange(grid_n) / grid_n
    # each recording's Fourier coefficients per channel (its drift left out)
    coefs: list[tuple[int, dict[str, Array]]] = []
    for r, s in zip(recs, spans, strict=True):
        ph = s.phase[s.start : s.stop]
        nh = min(n_harm, max(1, (ph.size - 1) // 4))
        reg = CycleRegression(ph, s.n_cycles, grid_n, nh, DRIFT_DEGREE if s.n_cycles >= 2 else 0)
        coefs.append(
            (
                nh,
                {
                    name: reg.solve(c[s.start : s.stop])[: 1 + 2 * nh]
                    for name, c in r.coords.items()
                },
            )
        )

    def cycle_coords(k: int, name: str, shift: float = 0.0) -> Array:
        nh, c = coefs[k]
        return np.asarray(fourier_design(grid_phase + shift, nh) @ c[name])

    weights = {}
    for name in keys:
        var = float(np.sum(np.var(cycle_coords(0, name), axis=0)))
        weights[name] = 1.0 / math.sqrt(max(var, 1e-300))

    def features(k: int) -> Array:
        cols = [cycle_coords(k, n) for n in keys]
        return np.concatenate(
            [(g - g.mean(axis=0)) * weights[n] for g, n in zip(cols, keys, strict=True)], axis=1
        )

    f0 = np.fft.rfft(features(0), axis=0)
    offsets = [0.0]
    for k in range(1, len(recs)):
        fk = np.fft.rfft(features(k), axis=0)
        # corr[s] = sum over the grid of cycle_k(phi + s) . cycle_0(phi)
        corr = np.fft.irfft(np.sum(fk * np.conj(f0), axis=1), n=grid_n)
        i = int(np.argmax(corr))
        # parabola through the peak and its neighbours: a sub-sample shift
        a, b, c = corr[i - 1], corr[i], corr[(i + 1) % grid_n]
        den = a - 2.0 * b + c
        frac = 0.5 * (a - c) / den if den < 0 else 0.0
        d = TWO_PI * (i + frac) / grid_n
        offsets.append(float((d + math.pi) % TWO_PI - math.pi))
    own = [
        {
            name: m.exp_coords(cycle_coords(k, name, d), means[name])
            for name, (m, _) in recs[0].data.items()
        }
        for k, d in enumerate(offsets)
    ]
    return offsets, own


def skill_schema() -> dict[str, Any]:
    """The JSON Schema of the model document written by :meth:`Skill.to_dict`."""
    import json
    from importlib.resources import files

    text = files("rpdmp").joinpath("schemas/skill.schema.json").read_text(encoding="utf-8")
    return dict(json.loads(text))


@dataclass
class SkillState:
    """State of a skill: the shared phase and each channel's DMP state."""

    phase: float
    channels: dict[str, DMPState]
    orientation: str = "quaternion"
    #: adaptive oscillator that follows a partner's periodic signal (see :meth:`Skill.step`)
    oscillator: AdaptiveOscillator | None = None
    #: skill phase minus oscillator phase, captured at the first synchronised step
    phase_offset: float | None = None

    @property
    def values(self) -> dict[str, Array]:
        """Current point of each channel; orientation always as a w, x, y, z quaternion."""
        out = {name: st.y for name, st in self.channels.items()}
        if self.orientation == "so3" and "orientation" in out:
            out["rotation_matrix"] = out["orientation"]
            out["orientation"] = quaternion_from_matrix(out["orientation"])
        return out

    @property
    def velocities(self) -> dict[str, Array]:
        """Velocity coordinates per channel: m/s, world-frame rad/s, whitened 1/s for SPD."""
        return {name: st.velocity for name, st in self.channels.items()}

    def copy(self) -> SkillState:
        return SkillState(
            self.phase,
            {k: v.copy() for k, v in self.channels.items()},
            self.orientation,
            copy.deepcopy(self.oscillator),
            self.phase_offset,
        )


class Skill:
    """Position, orientation and stiffness periodic DMPs sharing one phase.

    Parameters
    ----------
    n_basis, alpha_z, beta_z, width, regression, transport
        Passed to every channel's :class:`~rpdmp.dmp.PeriodicDMP`.
    orientation : ``"quaternion"`` (S^3, default) or ``"so3"`` (rotation matrices)
    samples_per_cycle : grid size of the fitted mean cycle; default ``period / 2 ms`` (200..2000)
    harmonics : Fourier harmonics of the mean cycle; default ``max(5, n_basis // 2)``

    Learned attributes: ``period_`` (s), ``omega_`` (rad/s), ``channels_`` (name ->
    PeriodicDMP), ``n_cycles_``, ``fit_report_`` (dict: period, cycles used, spread per
    channel, reproduction error of the mean cycle per channel), ``demo_phase_`` (phase of each
    demonstrated sample, NaN outside the cycles used) and ``cycle_`` (one period of each
    channel's rollout on the fit's phase grid, ``samples_per_cycle`` points); neither is
    serialised.
    """

    def __init__(
        self,
        n_basis: int = 30,
        alpha_z: float = 48.0,
        beta_z: float | None = None,
        *,
        width: float | None = None,
        regression: str = "lstsq",
        transport: bool = False,
        orientation: str = "quaternion",
        samples_per_cycle: int | None = None,
        harmonics: int | None = None,
    ) -> None:
        # Validate once by building a template DMP (same messages as PeriodicDMP).
        self._template = PeriodicDMP(
            Euclidean(1),
            n_basis,
            alpha_z,
            beta_z,
            width=width,
            regression=regression,
            transport=transport,
        )
        self.n_basis = self._template.n_basis
        self.alpha_z = self._template.alpha_z
        self.beta_z = self._template.beta_z
        self.width = width
        self.regression = regression
        self.transport = bool(transport)
        if orientation not in ORIENTATIONS:
            raise ValueError(
                f"orientation: expected one of {list(ORIENTATIONS)}, got {orientation!r}"
            )
        self.orientation = orientation
        if samples_per_cycle is not None:
            samples_per_cycle = check_int(
                samples_per_cycle, "samples_per_cycle", max(2 * self.n_basis, 8)
            )
            if samples_per_cycle > MAX_SAMPLES_PER_CYCLE:
                raise ValueError(
                    f"samples_per_cycle: at most {MAX_SAMPLES_PER_CYCLE}, got {samples_per_cycle}"
                )
        self.samples_per_cycle = samples_per_cycle
        if harmonics is not None:
            harmonics = check_int(harmonics, "harmonics", 1)
            if harmonics > MAX_HARMONICS:
                raise ValueError(f"harmonics: at most {MAX_HARMONICS}, got {harmonics}")
        self.harmonics = harmonics

    def __repr__(self) -> str:
        chans = list(getattr(self, "channels_", {}))
        return f"Skill(n_basis={self.n_basis}, orientation={self.orientation!r}, channels={chans})"

    # ------------------------------------------------------------------ fitting
    def _manifold_for(self, name: str, arr: Array) -> Manifold:
        if name == "orientation":
            return UnitQuaternion() if self.orientation == "quaternion" else SO3()
        if name == "stiffness":
            if arr.ndim != 3 or arr.shape[1] != arr.shape[2] or arr.shape[1] not in (2, 3):
                raise ValueError(
                    f"stiffness: expected shape (T, 3, 3) or (T, 2, 2), got {arr.shape}"
                )
            return SPD(arr.shape[1])
        if name == "position":
            return Euclidean(3)
        if arr.ndim == 1:
            return Euclidean(1)
        if arr.ndim != 2:
            raise ValueError(f"{name}: expected shape (T, n) for an extra channel, got {arr.shape}")
        return Euclidean(arr.shape[1])

    def _check_channel(self, name: str, value: ArrayLike, n: int) -> tuple[Manifold, Array]:
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{name}: expected an array of numbers") from exc
        if arr.ndim == 0 or arr.shape[0] != n:
            raise ValueError(f"{name}: expected {n} samples (one per time in t), got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(
                f"{name}: contains NaN or infinite values; rpdmp.gaps.fill_gaps fills short gaps "
                "and keeps the longest good part (see docs/recordings.md)"
            )
        if name == "orientation":
            if arr.shape[1:] == (4,):
                arr = UnitQuaternion().check_point(arr, name)
                if self.orientation == "so3":
                    arr = matrix_from_quaternion(arr)
            elif arr.shape[1:] == (3, 3):
                arr = SO3().check_point(arr, name)
                if self.orientation == "quaternion":
                    arr = quaternion_from_matrix(arr)
            else:
                raise ValueError(
                    f"orientation: expected shape (T, 4) quaternions w, x, y, z or (T, 3, 3) "
                    f"rotation matrices, got {arr.shape}"
                )
        if name == "position" and arr.shape[1:] != (3,):
            raise ValueError(f"position: expected shape (T, 3), got {arr.shape}")
        if arr.ndim == 1:
            arr = arr[:, None]
        m = self._manifold_for(name, arr)
        arr = m.check_point(arr, name)
        if isinstance(m, Euclidean):
            big = float(np.abs(arr).max()) if arr.size else 0.0
            if big > MAX_MAGNITUDE:
                raise ValueError(
                    f"{name}: values up to {big:.3g} are beyond {MAX_MAGNITUDE:g}: squares and "
                    "spreads of them overflow; give them in a unit that keeps them smaller"
                )
        return m, m.make_continuous(arr)

    def _given(
        self,
        position: ArrayLike | None,
        orientation: ArrayLike | None,
        stiffness: ArrayLike | None,
        extra: Mapping[str, ArrayLike] | None,
    ) -> dict[str, Any]:
        """The channels given by keyword, by name (extra names must not be reserved)."""
        given: dict[str, Any] = {}
        for name, value in (
            ("position", position),
            ("orientation", orientation),
            ("stiffness", stiffness),
        ):
            if value is not None:
                given[name] = value
        for name, value in (extra or {}).items():
            if name in RESERVED:
                raise ValueError(f"extra: channel name {name!r} is reserved")
            given[str(name)] = value
        if not given:
            raise ValueError("channels: give at least one of position, orientation, stiffness")
        return given

    def _validate(self, t: ArrayLike, given: Mapping[str, Any], stride: int | None) -> _Recording:
        """Check one recording's times and channels, then thin it (``stride`` None: to
        MAX_FIT_SAMPLES samples)."""
        tt = np.asarray(t, dtype=float)
        if tt.ndim != 1 or tt.size < 8:
            raise ValueError(f"t: expected a 1-D array of at least 8 times, got shape {tt.shape}")
        if not np.all(np.isfinite(tt)):
            raise ValueError("t: contains NaN or infinite values")
        if np.any(np.diff(tt) <= 0):
            raise ValueError("t: timestamps must be strictly increasing")
        data = {name: self._check_channel(name, v, tt.size) for name, v in given.items()}
        # Long, fast recordings (a minute at 500 Hz) hold far more samples than the mean cycle
        # needs: thin them evenly (validation and sign continuity used every sample).
        if stride is None:
            stride = max(1, math.ceil(tt.size / MAX_FIT_SAMPLES))
        rec = _Recording(tt, tt, stride, data)
        if stride > 1:
            rec.t = tt[::stride]
            rec.data = {name: (m, y[::stride]) for name, (m, y) in data.items()}
        return rec

    def _recordings(
        self,
        t: ArrayLike | Sequence[Recording],
        position: ArrayLike | None,
        orientation: ArrayLike | None,
        stiffness: ArrayLike | None,
        extra: Mapping[str, ArrayLike] | None,
    ) -> tuple[list[_Recording], dict[str, Array]]:
        """Validate, thin and chart one recording or several: (recordings, chart centres).

        Several recordings must hold the same channels; they share each channel's chart
        centre (the Frechet mean over all of them)."""
        if not is_recording_list(t):
            given = self._given(position, orientation, stiffness, extra)
            recs = [self._validate(cast(ArrayLike, t), given, None)]
        else:
            recs = self._validate_many(t, position, orientation, stiffness, extra)
        # Chart coordinates at each channel's Frechet mean: for the phase estimate and the fit.
        means: dict[str, Array] = {}
        for name, (m, _) in recs[0].data.items():
            pooled = np.concatenate([r.data[name][1] for r in recs])
            # the chart centre needs no more than a few thousand samples to be well placed
            means[name] = m.mean(pooled[:: max(1, pooled.shape[0] // CHART_SAMPLES)], tol=CHART_TOL)
        for r in recs:
            r.coords = {name: m.log_coords(y, means[name]) for name, (m, y) in r.data.items()}
        return recs, means

    def _validate_many(
        self,
        demos: Any,
        position: ArrayLike | None,
        orientation: ArrayLike | None,
        stiffness: ArrayLike | None,
        extra: Mapping[str, ArrayLike] | None,
    ) -> list[_Recording]:
        """Several ``(t, channels)`` recordings of one skill, validated and thinned alike."""
        for name, value in (
            ("position", position),
            ("orientation", orientation),
            ("stiffness", stiffness),
            ("extra", extra),
        ):
            if value is not None:
                raise ValueError(
                    f"{name}: with a list of (t, channels) recordings, give the channels inside "
                    "each recording"
                )
        items = list(demos)
        if not items:
            raise ValueError("t: the list of recordings is empty; give at least one (t, channels)")
        if len(items) > MAX_RECORDINGS:
            raise ValueError(f"t: at most {MAX_RECORDINGS} recordings, got {len(items)}")
        givens: list[tuple[ArrayLike, dict[str, Any]]] = []
        for i, item in enumerate(items):
            if not (isinstance(item, (tuple, list)) and len(item) == 2):
                raise ValueError(
                    f"t[{i}]: expected a (t, channels) pair, got {type(item).__name__}"
                )
            ti, chans = item
            if not isinstance(chans, Mapping):
                raise ValueError(
                    f"t[{i}]: channels must be a mapping name -> samples, got "
                    f"{type(chans).__name__}"
                )
            extra_i = {k: v for k, v in chans.items() if k not in KNOWN_CHANNELS}
            try:
                given = self._given(
                    chans.get("position"),
                    chans.get("orientation"),
                    chans.get("stiffness"),
                    extra_i or None,
                )
            except ValueError as exc:
                raise ValueError(f"t[{i}].{exc}") from exc
            if givens and sorted(given) != sorted(givens[0][1]):
                raise ValueError(
                    f"t[{i}]: channels {sorted(given)} differ from the first recording's "
                    f"{sorted(givens[0][1])}; every recording of one skill needs the same channels"
                )
            givens.append((ti, given))
        total = sum(int(np.size(ti)) for ti, _ in givens)
        stride = max(1, math.ceil(total / MAX_FIT_SAMPLES))
        recs = []
        for i, (ti, given) in enumerate(givens):
            try:
                recs.append(self._validate(ti, given, stride))
            except ValueError as exc:
                raise ValueError(f"t[{i}].{exc}") from exc
        first = recs[0]
        for i, r in enumerate(recs[1:], start=1):
            for name, (m, y) in r.data.items():
                if m != first.data[name][0]:
                    raise ValueError(
                        f"t[{i}].{name}: {m!r} differs from the first recording's "
                        f"{first.data[name][0]!r}"
                    )
                if isinstance(m, UnitQuaternion):
                    # q and -q are one rotation: put every recording on the first one's side
                    ref = first.data[name][1][first.data[name][1].shape[0] // 2]
                    if float(np.mean(y @ ref)) < 0.0:
                        r.data[name] = (m, -y)
        return recs

    def find_span(
        self,
        t: ArrayLike,
        *,
        position: ArrayLike | None = None,
        orientation: ArrayLike | None = None,
        stiffness: ArrayLike | None = None,
        extra: Mapping[str, ArrayLike] | None = None,
        options: FitOptions | None = None,
    ) -> Span:
        """The periodic part :meth:`fit` would use (see :class:`rpdmp.span.Span`), without
        fitting. Its ``start``/``stop`` index the samples of ``t`` (thinned recordings are
        mapped back). ``options`` (:class:`~rpdmp.FitOptions`) as for :meth:`fit`."""
        recs, _ = self._recordings(t, position, orientation, stiffness, extra)
        rec = recs[0]
        t_full, tt, stride = rec.t_full, rec.t, rec.stride
        span = self._span(tt, rec.coords, options or FitOptions())
        if stride == 1:
            return span
        lo = int(np.searchsorted(t_full, tt[span.start]))
        hi = int(np.searchsorted(t_full, tt[span.stop - 1])) + 1
        phase = np.interp(t_full, tt, np.where(np.isfinite(span.phase), span.phase, np.nan))
        phase[t_full < tt[0]] = -1.0
        return replace(span, phase=phase, start=lo, stop=hi)

    def estimate_period(
        self,
        t: ArrayLike,
        *,
        position: ArrayLike | None = None,
        orientation: ArrayLike | None = None,
        stiffness: ArrayLike | None = None,
        extra: Mapping[str, ArrayLike] | None = None,
        options: FitOptions | None = None,
    ) -> float:
        """The period (s) :meth:`fit` would find for this demonstration, without fitting."""
        recs, _ = self._recordings(t, position, orientation, stiffness, extra)
        return self._span(recs[0].t, recs[0].coords, options or FitOptions()).period

    @staticmethod
    def _span(tt: Array, coords: Mapping[str, Array], options: FitOptions) -> Span:
        per = options.period
        step = float(np.median(np.diff(tt)))
        if per is not None and per < MIN_PERIOD_SAMPLES * step:
            raise ValueError(
                f"period: {per:.3g} s holds fewer than {MIN_PERIOD_SAMPLES} samples (one every "
                f"{step:.3g} s); a period must be at least {MIN_PERIOD_SAMPLES * step:.3g} s"
            )
        t0 = float(tt[0])
        return find_span(
            tt,
            coords,
            period=per,
            start_s=None if options.start is None else options.start - t0,
            end_s=None if options.end is None else options.end - t0,
            one_period=options.one_period,
        )

    def fit(
        self,
        t: ArrayLike | Sequence[Recording],
        *,
        position: ArrayLike | None = None,
        orientation: ArrayLike | None = None,
        stiffness: ArrayLike | None = None,
        extra: Mapping[str, ArrayLike] | None = None,
        period: float | None = None,
        start: float | None = None,
        end: float | None = None,
        one_period: bool = False,
        options: FitOptions | None = None,
    ) -> Skill:
        """Fit the skill to a demonstration of one or more cycles, or to several.

        Parameters
        ----------
        t : (T,) sample times in seconds, strictly increasing; or a list of recordings of the
            same skill, ``[(t1, {"position": P1, "orientation": Q1}), (t2, {...}), ...]``,
            each a ``(t, channels)`` pair with the same channel names (``position``,
            ``orientation``, ``stiffness`` and any extra Euclidean channel)
        position : (T, 3) metres
        orientation : (T, 4) unit quaternions w, x, y, z, or (T, 3, 3) rotation matrices
        stiffness : (T, m, m) SPD matrices, m = 3 or 2 (a task plane), N/m
        extra : more Euclidean channels, name -> (T,) or (T, n)
        period, start, end, one_period : shorthand for the fields of ``options``
            (:class:`~rpdmp.FitOptions`: the period if known, the window to use, a window of
            exactly one period); given ones override the fields of ``options``
        options : a :class:`~rpdmp.FitOptions`

        Several recordings: each one's periodic part is found on its own (``period`` applies
        to all; a window does not), their cycles are aligned on one phase (the first
        recording's), one mean cycle is fitted to all of them and the period is their mean
        period weighted by cycles.

        ``fit_report_`` says what was used and how well it fits: the kept span
        (``span``: ``start_s``, ``end_s`` from ``t[0]``, ``n_cycles``; of the first recording),
        ``demos`` (per recording: its ``span``, ``n_cycles``, ``period_s``,
        ``period_verified``, ``phase_offset``), ``period_verified``, the ``shape``, ``timing``
        and ``spread`` errors per channel (see :mod:`rpdmp.errors`; ``spread`` is None per
        channel for a single period), ``demo_spread`` (how far each recording's own mean cycle
        lies from the common one; None for one recording) and ``warnings``.
        """
        opts = (options if options is not None else FitOptions()).updated(
            period=period, start=start, end=end, one_period=one_period or None
        )
        recs, means = self._recordings(t, position, orientation, stiffness, extra)
        if len(recs) > 1 and opts.windowed:
            raise ValueError(
                "options: start, end and one_period choose the window of one recording; with "
                "several recordings the periodic part of each is found (cut them beforehand)"
            )
        spans = [self._span(r.t, r.coords, opts) for r in recs]
        for i, (r, span) in enumerate(zip(recs, spans, strict=True)):
            label = "" if len(recs) == 1 else f"t[{i}]."
            # a cycle the goal attractor cannot encode (a full turn) is refused before any work
            phase, start_i, stop = span.phase, span.start, span.stop
            first = min(int(np.searchsorted(phase, TWO_PI)), stop) if span.n_cycles > 1 else stop
            for name, (m, y) in r.data.items():
                m.check_cycle(y[start_i:first], means[name], label + name)
            used = stop - start_i
            if used < max(2 * self.n_basis, 8):
                raise ValueError(
                    f"{label}t: only {used} samples in the full cycles; need at least "
                    f"{max(2 * self.n_basis, 8)}"
                )
        n_cycles = sum(s.n_cycles for s in spans)
        per = float(sum(s.n_cycles * s.period for s in spans) / n_cycles)
        grid_n = self.samples_per_cycle or int(np.clip(round(per / GRID_DT), MIN_GRID, MAX_GRID))
        grid_n = max(grid_n, 2 * self.n_basis)
        n_used = sum(s.stop - s.start for s in spans)
        n_harm = self.harmonics or max(5, self.n_basis // 2)
        n_harm = min(n_harm, max(1, (n_used - 1) // 4))
        dt_grid = per / grid_n

        # one phase for every recording: the first recording's (the others shifted onto it)
        offsets = [0.0] * len(recs)
        own_cycles: list[dict[str, Array]] = []
        if len(recs) > 1:
            offsets, own_cycles = _align(recs, spans, means, grid_n, n_harm)
        # a cycle bridged across a pause is in the span but not in the mean cycle: its samples
        # (the hand holding, regripping) are left out of the regression and the errors
        own_ids = [
            np.clip(np.floor(s.phase[s.start : s.stop] / TWO_PI + 1e-9), 0, s.n_cycles - 1).astype(
                int
            )
            for s in spans
        ]
        use = [~np.isin(c, s.bridged) for c, s in zip(own_ids, spans, strict=True)]
        n_fitted = [s.n_cycles - len(set(s.bridged)) for s in spans]
        phases = [
            (s.phase[s.start : s.stop] - off)[u]
            for s, off, u in zip(spans, offsets, use, strict=True)
        ]
        groups = np.concatenate([np.full(p.size, k) for k, p in enumerate(phases)])
        cycle_base = np.cumsum([0, *n_fitted])
        cycle_id = np.concatenate(
            [
                cycle_base[k]
                + c[u]
                - np.searchsorted(np.unique(np.asarray(s.bridged, dtype=int)), c[u])
                for k, (s, c, u) in enumerate(zip(spans, own_ids, use, strict=True))
            ]
        ).astype(int)
        ph_used = np.concatenate(phases)
        regression = CycleRegression(
            ph_used,
            int(sum(n_fitted)),
            grid_n,
            n_harm,
            [DRIFT_DEGREE if s.n_cycles >= 2 else 0 for s in spans],
            groups=groups,
            cycle_id=cycle_id,
        )

        channels: dict[str, PeriodicDMP] = {}
        cycles: dict[str, Array] = {}
        report_channels: dict[str, dict[str, Any]] = {}
        errors: dict[str, dict[str, dict[str, Any] | None]] = {k: {} for k in fit_errors.NAMES}
        demo_spread: dict[str, dict[str, Any]] = {}
        scale: dict[str, float] = {}
        # the model run forward in time from each span's start, at the learned period (its
        # rollout from phase 0 repeats every period, so one period of it serves every cycle)
        time_phase = np.concatenate(
            [
                (TWO_PI * (r.t[s.start : s.stop] - r.t[s.start]) / per - off)[u]
                for r, s, off, u in zip(recs, spans, offsets, use, strict=True)
            ]
        )
        single_period = n_cycles < 2
        for name, (m, _) in recs[0].data.items():
            kept = np.concatenate(
                [
                    r.data[name][1][s.start : s.stop][u]
                    for r, s, u in zip(recs, spans, use, strict=True)
                ]
            )
            kept_coords = np.concatenate(
                [
                    r.coords[name][s.start : s.stop][u]
                    for r, s, u in zip(recs, spans, use, strict=True)
                ]
            )
            mc = regression.fit(m, kept, kept_coords, means[name])
            cycle, dist, per_cycle = mc.grid, mc.dist, mc.per_cycle
            dmp = PeriodicDMP(
                m,
                self.n_basis,
                self.alpha_z,
                self.beta_z,
                width=self.width,
                regression=self.regression,
                transport=self.transport,
            ).fit(cycle, dt_grid, name=name)
            rep = dmp.rollout(grid_n)
            err = m.dist(rep, cycle)
            channels[name] = dmp
            cycles[name] = rep
            errors["shape"][name] = fit_errors.summary(
                name,
                fit_errors.channel_distance(
                    name, kept, fit_errors.interpolate_cycle(name, rep, ph_used)
                ),
            )
            errors["timing"][name] = fit_errors.summary(
                name,
                fit_errors.channel_distance(
                    name, kept, fit_errors.interpolate_cycle(name, rep, time_phase)
                ),
            )
            # one period has nothing to compare with: no cycle-to-cycle spread
            errors["spread"][name] = (
                None
                if single_period
                else fit_errors.summary(name, fit_errors.channel_distance(name, kept, mc.at_phase))
            )
            # the cycle's size: RMS distance of its samples from their mean, in the errors' unit
            centre = np.broadcast_to(means[name], kept.shape)
            size = fit_errors.channel_distance(name, kept, centre)
            scale[name] = float(np.sqrt(np.mean(size**2)))
            report_channels[name] = {
                "manifold": m.to_dict(),
                "spread_mean": None if single_period else float(np.sqrt(np.mean(dist**2))),
                "spread_max_cycle": None if single_period else float(per_cycle.max()),
                "cycle_fit_error_mean": float(err.mean()),
                "cycle_fit_error_max": float(err.max()),
            }
            if own_cycles:
                # each recording's own mean cycle against the common one, RMS over the cycle
                rms = [
                    float(
                        np.sqrt(np.mean(fit_errors.channel_distance(name, own[name], cycle) ** 2))
                    )
                    for own in own_cycles
                ]
                demo_spread[name] = {
                    "mean": float(np.mean(rms)),
                    "max": float(np.max(rms)),
                    "per_demo": rms,
                    "unit": fit_errors.UNITS.get(name, ""),
                }

        self.channels_ = channels
        # phase of every demonstrated sample (rad, unwrapped; phase 0 = the learned cycle's
        # start), NaN outside the full cycles used: compares a demo with the skill sample by
        # sample even when its rate wavers
        self.demo_phases_ = []
        for r, s, off in zip(recs, spans, offsets, strict=True):
            tf, tt = r.t_full, r.t
            inside = (tf >= tt[s.start]) & (tf <= tt[s.stop - 1])
            demo_phase = np.full(tf.size, np.nan)
            demo_phase[inside] = np.interp(
                tf[inside], tt[s.start : s.stop], s.phase[s.start : s.stop] - off
            )
            self.demo_phases_.append(demo_phase)
        self.demo_phase_ = self.demo_phases_[0]
        self.cycle_ = cycles
        self.period_ = per
        self.omega_ = TWO_PI / self.period_
        self.n_cycles_ = int(n_cycles)
        self.dt_ = dt_grid
        self.span_ = spans[0]
        self.spans_ = spans
        warnings: list[str] = []
        demos: list[dict[str, Any]] = []
        for i, (r, s, off) in enumerate(zip(recs, spans, offsets, strict=True)):
            label = "" if len(recs) == 1 else f"recording {i}: "
            warnings += [label + w for w in s.warnings]
            if s.source == "one_period":
                warnings.append(
                    "the period is the declared single period; it is not verified by repetition"
                )
            t_start = float(r.t[s.start] - r.t[0])
            span_rep: dict[str, Any] = {
                "start_s": t_start,
                "end_s": t_start + s.n_cycles * s.period,
                "n_cycles": int(s.n_cycles),
            }
            if s.bridged:
                # across a pause the span lasts longer than its cycles at the period: its own
                # end, and the cycles bridged (in the span, not in the mean cycle)
                ph = s.phase[s.start : s.stop]
                tk = r.t[s.start : s.stop] - r.t[0]
                span_rep["end_s"] = float(r.t[s.stop - 1] - r.t[0])
                span_rep["bridged_s"] = [
                    [float(tk[ph >= TWO_PI * q][0]), float(tk[ph < TWO_PI * (q + 1)][-1])]
                    for q in sorted(set(s.bridged))
                    if np.any(ph >= TWO_PI * q) and np.any(ph < TWO_PI * (q + 1))
                ]
            demos.append(
                {
                    "span": span_rep,
                    "n_cycles": int(s.n_cycles),
                    "period_s": float(s.period),
                    "period_verified": bool(s.verified),
                    "t_phase0_s": t_start,
                    "phase_offset": float(off),
                }
            )
        warnings += fit_errors.flag_shape(errors, scale)
        self.fit_report_: dict[str, Any] = {
            "period_s": self.period_,
            "n_cycles": self.n_cycles_,
            "n_demos": len(recs),
            "period_given": opts.period is not None,
            "period_source": spans[0].source,
            "period_verified": all(bool(s.verified) for s in spans),
            "repeat_error": _largest_finite([s.repeat_error for s in spans]),
            "span": dict(demos[0]["span"]),
            "demos": demos,
            "t_phase0_s": demos[0]["t_phase0_s"],
            "samples_thinned_by": int(recs[0].stride),
            "samples_used": int(ph_used.size),
            "samples_per_cycle": int(grid_n),
            "harmonics": int(n_harm),
            "errors": errors,
            "demo_spread": demo_spread or None,
            "warnings": warnings,
            "channels": report_channels,
        }
        logger.debug("fitted skill: %s", self.fit_report_)
        return self

    # ------------------------------------------------------------------ running
    def _require_fit(self) -> None:
        if not hasattr(self, "channels_"):
            raise NotFittedError("model: this Skill is not fitted yet; call fit() first")

    @property
    def channel_names(self) -> list[str]:
        self._require_fit()
        return list(self.channels_)

    def initial_state(self, *, oscillator: AdaptiveOscillator | None = None) -> SkillState:
        """The state at phase 0 of the learned cycle.

        ``oscillator`` (an :class:`~rpdmp.oscillator.AdaptiveOscillator`) lets :meth:`step`
        follow a partner: pass the partner's signal as ``partner=`` at every step.
        """
        self._require_fit()
        return SkillState(
            0.0,
            {k: d.initial_state() for k, d in self.channels_.items()},
            self.orientation,
            oscillator,
        )

    def step(
        self,
        state: SkillState,
        dt: float,
        *,
        frequency_scale: float = 1.0,
        amplitude: float = 1.0,
        omega: float | None = None,
        partner: float | ArrayLike | None = None,
        phase_gain: float = 0.0,
    ) -> SkillState:
        """Advance every channel by ``dt`` with one shared phase and frequency.

        ``omega`` (rad/s) overrides the learned frequency. ``partner`` is one sample of a
        partner's periodic signal: the state's adaptive oscillator estimates the partner's
        frequency from it and the skill runs at that frequency; with ``phase_gain`` > 0 (1/s)
        the skill's phase is also pulled toward the oscillator's, keeping the phase relation
        it had at the first synchronised step.
        """
        self._require_fit()
        om = self.omega_ * frequency_scale if omega is None else float(omega)
        offset = state.phase_offset
        if partner is not None:
            osc = state.oscillator
            if osc is None:
                raise ValueError(
                    "partner: this state has no oscillator; use "
                    "skill.initial_state(oscillator=AdaptiveOscillator(...))"
                )
            osc_phase, om = osc.step(partner, dt)
            if offset is None:
                offset = state.phase - osc_phase
            if phase_gain:
                err = (osc_phase + offset - state.phase + math.pi) % TWO_PI - math.pi
                om = om + phase_gain * err
        new: dict[str, DMPState] = {}
        for name, dmp in self.channels_.items():
            st = state.channels[name]
            st.phase = state.phase
            new[name] = dmp.step(st, dt, amplitude=amplitude, omega=om)
        return SkillState(
            (state.phase + dt * om) % TWO_PI, new, self.orientation, state.oscillator, offset
        )

    def rollout(
        self,
        n_steps: int,
        dt: float = GRID_DT,
        *,
        frequency_scale: float = 1.0,
        amplitude: float = 1.0,
    ) -> dict[str, Array]:
        """Integrate ``n_steps`` samples from phase 0; returns channel -> array.

        ``{"position": (n, 3), "orientation": (n, 4) w-x-y-z, "stiffness": (n, m, m), ...}``
        (with ``orientation="so3"`` also ``"rotation_matrix": (n, 3, 3)``).
        """
        self._require_fit()
        dt = check_positive(dt, "dt")
        out: dict[str, Array] = {}
        for name, dmp in self.channels_.items():
            out[name] = dmp.rollout(
                n_steps, dt=dt, frequency_scale=frequency_scale, amplitude=amplitude
            )
        if self.orientation == "so3" and "orientation" in out:
            out["rotation_matrix"] = out["orientation"]
            out["orientation"] = quaternion_from_matrix(out["orientation"])
        return out

    def phases(self, n_steps: int, dt: float = GRID_DT, frequency_scale: float = 1.0) -> Array:
        """Phase of each rollout sample."""
        self._require_fit()
        return (self.omega_ * frequency_scale * dt * np.arange(n_steps)) % TWO_PI

    # ------------------------------------------------------------------ serialisation
    def to_dict(self) -> dict[str, Any]:
        """The model document: plain JSON types, versioned; see ``rpdmp/schemas/``."""
        self._require_fit()
        return {
            "format": FORMAT,
            "version": VERSION,
            "period": self.period_,
            "omega": self.omega_,
            "orientation": self.orientation,
            "params": {
                "n_basis": self.n_basis,
                "alpha_z": self.alpha_z,
                "beta_z": self.beta_z,
                "width": self.width,
                "regression": self.regression,
                "transport": self.transport,
                "samples_per_cycle": self.samples_per_cycle,
                "harmonics": self.harmonics,
            },
            "n_cycles": self.n_cycles_,
            "dt": self.dt_,
            "channels": {name: dmp.to_dict() for name, dmp in self.channels_.items()},
            "fit_report": self.fit_report_,
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Skill:
        """Rebuild a skill from :meth:`to_dict` (rollouts are bit-identical)."""
        check_header(d, FORMAT, VERSION)
        try:
            p = d["params"]
            skill = cls(
                n_basis=p["n_basis"],
                alpha_z=p["alpha_z"],
                beta_z=p["beta_z"],
                width=p.get("width"),
                regression=p.get("regression", "lstsq"),
                transport=p.get("transport", False),
                orientation=d.get("orientation", "quaternion"),
                samples_per_cycle=p.get("samples_per_cycle"),
                harmonics=p.get("harmonics"),
            )
            chans = d["channels"]
            if not isinstance(chans, Mapping) or not chans:
                raise ValueError("channels: expected a non-empty object of channel models")
            skill.channels_ = {str(k): PeriodicDMP.from_dict(v) for k, v in chans.items()}
            skill.period_ = float(d["period"])
            skill.omega_ = float(d["omega"])
            skill.n_cycles_ = int(d.get("n_cycles", 1))
            skill.dt_ = float(d["dt"])
            skill.fit_report_ = dict(d.get("fit_report", {}))
        except KeyError as exc:
            raise ValueError(f"{exc.args[0]}: missing from the skill document") from exc
        expected: dict[str, tuple[type[Manifold], ...]] = {
            "position": (Euclidean,),
            "orientation": (UnitQuaternion,) if skill.orientation == "quaternion" else (SO3,),
            "stiffness": (SPD,),
        }
        for name, dmp in skill.channels_.items():
            kinds = expected.get(name, (Euclidean,))
            if not isinstance(dmp.manifold, kinds) or (
                name == "position" and dmp.manifold.point_shape != (3,)
            ):
                raise ValueError(
                    f"channels.{name}.manifold: {dmp.manifold!r} does not fit the {name} "
                    f"channel (expected {' or '.join(k.__name__ for k in kinds)})"
                )
            if not math.isclose(dmp.omega_, skill.omega_, rel_tol=1e-12):
                raise ValueError(
                    f"channels.{name}.omega: {dmp.omega_} differs from the skill's "
                    f"{skill.omega_}; channels must share one frequency"
                )
        return skill
