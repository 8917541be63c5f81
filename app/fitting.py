"""Fitting skills to demonstrations and measuring how well they reproduce them.

The service layer between the store and the library: it turns a stored
:class:`~app.demo.Demonstration` into the arrays :meth:`rpdmp.Skill.fit` takes (stiffness,
sampled at its own times, is interpolated onto the pose times), and compares a rollout with
the demonstration. The rollout starts at phase 0 of the learned cycle, which need not be where
the recording starts, so the comparison first finds the time shift of the rollout that best
matches the demonstration's positions (and orientations when there is no position channel).
"""

from __future__ import annotations

import logging
import re
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from app.demo import Demonstration

if TYPE_CHECKING:
    from rpdmp import Skill

logger = logging.getLogger(__name__)

Array = NDArray[np.float64]

#: most shifts tried when aligning a rollout with a demonstration (then refined locally)
MAX_COARSE_SHIFTS = 400
#: most demo samples used to score each shift
MAX_SCORE_SAMPLES = 2000


class FitError(ValueError):
    """The library refused the demonstration or the options; the message says why."""


@dataclass
class FitResult:
    skill: Skill
    metrics: dict[str, Any]


def interpolate_stiffness(t: Array, stiffness_t: Array, stiffness: Array) -> Array:
    """Stiffness ``(S, 3, 3)`` sampled at ``stiffness_t`` resampled at ``t`` -> ``(T, 3, 3)``.

    Linear in the matrix entries, held constant outside the sampled range: a convex
    combination of two SPD matrices is SPD, so the result stays SPD.
    """
    k = np.asarray(stiffness, dtype=np.float64).reshape(len(stiffness), -1)
    kt = np.asarray(stiffness_t, dtype=np.float64)
    if len(kt) == 1:
        return np.broadcast_to(k.reshape(1, 3, 3), (len(t), 3, 3)).copy()
    i = np.clip(np.searchsorted(kt, t, side="right"), 1, len(kt) - 1)
    w = np.clip((t - kt[i - 1]) / (kt[i] - kt[i - 1]), 0.0, 1.0)[:, None]
    return ((1.0 - w) * k[i - 1] + w * k[i]).reshape(len(t), 3, 3)


def demo_arrays(demo: Demonstration) -> dict[str, Array]:
    """The channels of ``demo`` on its pose times, as :meth:`rpdmp.Skill.fit` takes them."""
    out = {
        "position": np.asarray(demo.position, dtype=np.float64),
        "orientation": np.asarray(demo.orientation, dtype=np.float64),
    }
    if demo.stiffness is not None and demo.stiffness_t is not None and len(demo.stiffness):
        out["stiffness"] = interpolate_stiffness(demo.t, demo.stiffness_t, demo.stiffness)
    return out


#: a recording shorter than this, or with fewer samples, cannot hold a cycle of a skill
MIN_DEMO_DURATION_S = 0.5
MIN_DEMO_SAMPLES = 16
#: fewest samples a period may hold (a shorter period_s cannot be fitted)
MIN_SAMPLES_PER_PERIOD = 8
#: samples the listing's period estimate uses (a few per mille are enough there)
PERIOD_SAMPLES = 4000
#: the span options, handled here rather than passed to the Skill constructor
SPAN_OPTIONS = ("period_s", "start_s", "end_s", "one_period")


def check_demo_usable(demo: Demonstration) -> None:
    """Raise ``ValueError`` when ``demo`` is too short to hold a cycle of a skill, or still.

    Called before a demonstration is stored: a fit of such a recording can only fail.
    """
    n = len(demo.t)
    duration = float(demo.t[-1] - demo.t[0]) if n else 0.0
    if n < MIN_DEMO_SAMPLES or duration < MIN_DEMO_DURATION_S:
        raise ValueError(
            f"demonstration: {duration:.3g} s and {n} samples are too short to hold a cycle of "
            f"the motion (at least {MIN_DEMO_DURATION_S:g} s and {MIN_DEMO_SAMPLES} samples); "
            "record at least one whole cycle, better several"
        )
    pos = np.asarray(demo.position, dtype=np.float64)
    quat = np.asarray(demo.orientation, dtype=np.float64)
    if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(quat))):
        raise ValueError("demonstration: the poses contain NaN or infinite values")
    if float(np.ptp(pos, axis=0).max()) == 0.0 and float(np.ptp(quat, axis=0).max()) == 0.0:
        raise ValueError("demonstration: the hand never moves; there is no cycle to learn")


def check_fit_options(demo: Demonstration, options: dict[str, Any]) -> None:
    """Bounds of the span options against the recording, checked before any work.

    ``period_s`` must hold at least MIN_SAMPLES_PER_PERIOD samples and fit in the recording;
    ``start_s``/``end_s`` must lie in it, in order. Raises :class:`FitError`.
    """
    t = np.asarray(demo.t, dtype=np.float64)
    duration = float(t[-1] - t[0]) if t.size else 0.0
    step = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    period = options.get("period_s")
    if period is not None:
        if period < MIN_SAMPLES_PER_PERIOD * step:
            raise FitError(
                f"period_s: {period:.3g} s holds fewer than {MIN_SAMPLES_PER_PERIOD} samples of "
                f"this recording (one every {step:.3g} s); at least "
                f"{MIN_SAMPLES_PER_PERIOD * step:.3g} s"
            )
        if period > duration + step * (1.0 + 1e-9):
            raise FitError(
                f"period_s: {period:.4g} s is longer than the recording ({duration + step:.4g} s)"
            )
    start, end = options.get("start_s"), options.get("end_s")
    for name, value in (("start_s", start), ("end_s", end)):
        if value is not None and not 0.0 <= value <= duration + step:
            raise FitError(
                f"{name}: {value:.4g} s is outside the recording (0 to {duration:.4g} s)"
            )
    if start is not None and end is not None and end <= start:
        raise FitError(f"end_s: {end:.4g} s is before the start ({start:.4g} s)")
    if start is not None and end is not None and end - start < MIN_SAMPLES_PER_PERIOD * step:
        raise FitError(
            f"start_s, end_s: the window {start:.4g} to {end:.4g} s is too short (at least "
            f"{MIN_SAMPLES_PER_PERIOD} samples)"
        )


def fit_skill(demo: Demonstration, options: dict[str, Any]) -> FitResult:
    """Fit a :class:`rpdmp.Skill` to every channel of ``demo``; raise :class:`FitError`.

    ``options`` are the Skill's constructor options plus ``period_s``, ``start_s``,
    ``end_s`` (seconds from the recording's start) and ``one_period``.
    """
    return fit_skill_to_demos([demo], options)


def fit_skill_to_demos(
    demos: Sequence[Demonstration], options: dict[str, Any], labels: Sequence[str] | None = None
) -> FitResult:
    """Fit one :class:`rpdmp.Skill` to several demonstrations of it; raise :class:`FitError`.

    Every demo must hold the same channels. ``options`` as for :func:`fit_skill`, except that
    with several demos the window options (``start_s``, ``end_s``, ``one_period``) are refused:
    the periodic part of each demo is found on its own. ``labels`` name the demos in errors
    (default ``demo 0``, ``demo 1``, ...). ``metrics["demos"]`` holds each demo's kept span.
    """
    from rpdmp import FitOptions, Skill

    if not demos:
        raise FitError("demos: give at least one demonstration")
    names = list(labels) if labels is not None else [f"demo {i}" for i in range(len(demos))]
    options = dict(options)
    span = {k: options.pop(k, None) for k in SPAN_OPTIONS}
    if len(demos) > 1:
        window = [k for k in ("start_s", "end_s", "one_period") if span[k]]
        if window:
            raise FitError(
                f"{', '.join(window)}: a window is chosen in one demonstration; with several "
                "the periodic part of each is found (fit them one by one to choose windows)"
            )
    arrays = [demo_arrays(d) for d in demos]
    for name, arr in zip(names[1:], arrays[1:], strict=True):
        if sorted(arr) != sorted(arrays[0]):
            raise FitError(
                f"demo_ids: {name} has the channels {sorted(arr)} but {names[0]} has "
                f"{sorted(arrays[0])}; demonstrations fitted together need the same channels"
            )
    for name, demo in zip(names, demos, strict=True):
        try:
            check_fit_options(demo, {**span, **options})
        except FitError as exc:
            raise FitError(str(exc) if len(demos) == 1 else f"{name}: {exc}") from exc
    try:
        skill = Skill(**options)
    except TypeError as exc:
        raise FitError(f"options: {exc}") from exc
    except ValueError as exc:
        raise FitError(f"options: {exc}") from exc
    started = time.perf_counter()
    try:
        if len(demos) == 1:
            demo, arr = demos[0], arrays[0]
            t0 = float(demo.t[0])
            skill.fit(
                demo.t,
                position=arr.get("position"),
                orientation=arr.get("orientation"),
                stiffness=arr.get("stiffness"),
                options=FitOptions(
                    period=span["period_s"],
                    start=None if span["start_s"] is None else t0 + span["start_s"],
                    end=None if span["end_s"] is None else t0 + span["end_s"],
                    one_period=bool(span["one_period"]),
                ),
            )
        else:
            skill.fit(
                [(d.t, a) for d, a in zip(demos, arrays, strict=True)],
                options=FitOptions(period=span["period_s"]),
            )
    except ValueError as exc:
        if len(demos) == 1:
            raise FitError(f"the demonstration cannot be fitted: {exc}") from exc
        # the library numbers the recordings t[0], t[1], ...: say which demo instead
        text = re.sub(
            r"\bt\[(\d+)\](\.)?",
            lambda m: names[int(m.group(1))] + (": " if m.group(2) else ""),
            str(exc),
        )
        raise FitError(f"the demonstrations cannot be fitted together: {text}") from exc
    fit_s = time.perf_counter() - started
    metrics = fit_metrics(skill)
    metrics.update(fit_time_s=fit_s, fit_report=_jsonable(dict(skill.fit_report_)))
    return FitResult(skill, metrics)


def fit_metrics(skill: Skill) -> dict[str, Any]:
    """What a fit used and how well it fits, as every summary reports it.

    ``shape``, ``timing``, ``spread``: per channel ``{mean, max, unit}`` (see
    :mod:`rpdmp.errors`); ``errors`` is ``shape`` under its older name; ``span``:
    ``{start_s, end_s, n_cycles}`` (seconds from the recording's start); ``demos``: per
    demonstration its kept span, ``n_cycles``, ``period_s``, ``period_verified`` and phase
    offset; ``demo_spread``: per channel how far each demonstration's own mean cycle lies from
    the common one (None for one demonstration); ``period_s``,
    ``n_cycles``, ``period_verified``, ``period_source``, ``repeat_error`` and ``warnings``.
    """
    rep = skill.fit_report_
    errors = rep.get("errors") or {}
    out: dict[str, Any] = {
        "period_s": float(skill.period_),
        "n_cycles": int(skill.n_cycles_),
        "period_verified": bool(rep.get("period_verified", False)),
        "period_source": rep.get("period_source", "estimated"),
        "repeat_error": rep.get("repeat_error"),
        "span": rep.get("span"),
        "demos": rep.get("demos"),
        "demo_spread": rep.get("demo_spread"),
        "shape": errors.get("shape", {}),
        "timing": errors.get("timing", {}),
        "spread": errors.get("spread", {}),
        "errors": errors.get("shape", {}),
        "alignment": "phase",
        "warnings": list(rep.get("warnings", [])),
    }
    return dict(_jsonable(out))


def demo_period(demo: Demonstration) -> dict[str, Any]:
    """The period and the periodic span a fit would find in ``demo`` (listing precision).

    ``{"period_s", "n_cycles" (whole cycles), "span": {start_s, end_s, n_cycles},
    "period_verified"}``; every value None when no repeating part is found.
    """
    from rpdmp import Skill

    none: dict[str, Any] = {
        "period_s": None,
        "n_cycles": None,
        "span": None,
        "period_verified": None,
    }
    # The listing needs a period to a few per mille, not the fit's precision: thin the samples.
    stride = max(1, len(demo.t) // PERIOD_SAMPLES)
    t = np.asarray(demo.t[::stride], dtype=np.float64)
    try:
        span = Skill().find_span(
            t, position=demo.position[::stride], orientation=demo.orientation[::stride]
        )
    except ValueError as exc:
        logger.info("demo %r: no period estimated (%s)", demo.name, exc)
        return none
    start_s = float(t[span.start] - t[0])
    return {
        "period_s": float(span.period),
        "n_cycles": int(span.n_cycles),
        "span": {
            "start_s": start_s,
            "end_s": start_s + span.n_cycles * float(span.period),
            "n_cycles": int(span.n_cycles),
        },
        "period_verified": bool(span.verified),
    }


def rollout_arrays(skill: Skill, n_steps: int, dt: float) -> dict[str, Array]:
    """Position, orientation (w, x, y, z) and stiffness of a rollout from phase 0."""
    out = skill.rollout(n_steps, dt=dt)
    return {
        k: np.asarray(out[k], dtype=np.float64)
        for k in ("position", "orientation", "stiffness")
        if k in out
    }


def _channel_errors(ref: dict[str, Array], out: dict[str, Array]) -> dict[str, NDArray[Any]]:
    """Per-sample errors: position (m), orientation angle (rad), stiffness Frobenius (N/m)."""
    from rpdmp.errors import channel_distance

    return {name: channel_distance(name, ref[name], out[name]) for name in ref if name in out}


def _best_shift(
    ref: dict[str, Array], roll: dict[str, Array], roll_idx: NDArray[np.int64], n_period: int
) -> int:
    """The rollout offset (samples, within one period) that best matches the demonstration.

    Demo sample ``i`` is compared with rollout sample ``roll_idx[i] + shift``.
    """
    key = "position" if "position" in ref and "position" in roll else "orientation"
    n = len(roll_idx)
    sub = np.linspace(0, n - 1, min(n, MAX_SCORE_SAMPLES)).astype(np.int64)
    a = ref[key][sub]
    b_all = roll[key]
    if key == "orientation":  # q and -q are one rotation: compare on one hemisphere
        a = a * np.where(a[:, :1] < 0, -1.0, 1.0)
        b_all = b_all * np.where(b_all[:, :1] < 0, -1.0, 1.0)

    def score(shifts: NDArray[np.int64]) -> NDArray[np.float64]:
        b = b_all[shifts[:, None] + roll_idx[sub][None, :]]  # (n_shifts, n_sub, d)
        return np.asarray(np.mean(np.sum((b - a[None]) ** 2, axis=-1), axis=1))

    step = max(1, n_period // MAX_COARSE_SHIFTS)
    coarse = np.arange(0, n_period, step, dtype=np.int64)
    best = int(coarse[np.argmin(score(coarse))])
    fine = np.arange(max(0, best - step), min(n_period, best + step + 1), dtype=np.int64)
    return int(fine[np.argmin(score(fine))])


def compare_with_demo(
    roll: dict[str, Array],
    dt: float,
    period_s: float,
    demo: Demonstration,
    ref: dict[str, Array] | None = None,
    t_phase0_s: float | None = None,
    *,
    fold: bool = False,
    span: tuple[float, float] | None = None,
) -> dict[str, Any] | None:
    """Mean and max error per channel of a rollout (from phase 0, step ``dt``) against ``demo``.

    Each demo sample is compared with the rollout sample nearest its time. The rollout is
    shifted so that its phase 0 falls at ``t_phase0_s`` of the demo (the fit reports it); when
    that is unknown, the shift within one period that matches best is used. Demo samples past
    the end of the rollout are left out. None when the rollout is shorter than one period.

    ``fold=True`` compares every demo sample with the rollout's first period at the same
    phase (needs ``t_phase0_s``): the error of the learned cycle against every demonstrated
    cycle, from a rollout of one period only. ``span`` (start_s, end_s from the demo's
    start) limits the comparison to the part of the recording the fit kept: with the
    rollout's phase 0 at its start, this is the fit's timing error.
    """
    ref = demo_arrays(demo) if ref is None else ref
    t = np.asarray(demo.t, dtype=np.float64)
    n_roll = min(len(v) for v in roll.values())
    n_period = max(1, round(period_s / dt))
    if fold:
        if t_phase0_s is None:
            raise ValueError("t_phase0_s: needed to fold the demonstration onto one period")
        since = ((t - t[0] - t_phase0_s) % period_s) / dt
        roll_idx = np.minimum(np.round(since).astype(np.int64), n_period)
        t_phase0_s, n_period = 0.0, 1  # the rollout index already holds the phase
    else:
        roll_idx = np.round((t - t[0]) / dt).astype(np.int64)
    usable = roll_idx + n_period <= n_roll
    if span is not None:
        rel = t - t[0]
        usable &= (rel >= span[0] - 1e-9) & (rel <= span[1] + 1e-9)
    if not usable.any():
        return None
    ref = {k: v[usable] for k, v in ref.items()}
    roll_idx = roll_idx[usable]
    if t_phase0_s is None:
        shift = _best_shift(ref, roll, roll_idx, n_period)
    else:
        shift = round(((-t_phase0_s) % period_s) / dt) % n_period
    aligned = {k: v[roll_idx + shift] for k, v in roll.items()}
    errors = _channel_errors(ref, aligned)
    return {
        "dt_s": dt,
        "phase_shift_s": shift * dt,
        "n_compared": len(roll_idx),
        "errors": {
            name: {"mean": float(np.mean(e)), "max": float(np.max(e)), "unit": _UNITS[name]}
            for name, e in errors.items()
        },
    }


def phase0_time(skill: Skill) -> float | None:
    """Demo time (s from its start) of the learned cycle's phase 0, when the fit reports it."""
    value = skill.fit_report_.get("t_phase0_s")
    return float(value) if isinstance(value, (int, float)) else None


def kept_span(skill: Skill) -> tuple[float, float] | None:
    """``(start_s, end_s)`` of the span the fit kept (s from the demo's start), if reported."""
    span = skill.fit_report_.get("span")
    if isinstance(span, dict):
        try:
            return float(span["start_s"]), float(span["end_s"])
        except (KeyError, TypeError, ValueError):
            return None
    return None


def max_stable_dt(skill: Skill) -> float:
    """Largest time step (s) at which every channel of ``skill`` integrates stably."""
    from rpdmp.dmp.periodic import STABLE_STEP

    return min(STABLE_STEP / (d.omega_ * d.alpha_z) for d in skill.channels_.values())


_UNITS = {"position": "m", "orientation": "rad", "stiffness": "N/m"}


def rollout_demo(
    skill: Skill, periods: float, dt: float = 0.002, name: str = "rollout"
) -> Demonstration:
    """``periods`` periods of the skill from phase 0 as a :class:`Demonstration`."""
    n_steps = max(2, round(periods * float(skill.period_) / dt) + 1)
    out = rollout_arrays(skill, n_steps, dt)
    t = np.arange(n_steps) * dt
    position = out.get("position", np.zeros((n_steps, 3)))
    orientation = out.get("orientation", np.tile([1.0, 0.0, 0.0, 0.0], (n_steps, 1)))
    stiffness = out.get("stiffness")
    return Demonstration(
        t=t,
        position=position,
        orientation=orientation,
        stiffness_t=t if stiffness is not None else None,
        stiffness=stiffness,
        name=name,
        source="rollout",
        start_ns=0,
    )


def _jsonable(x: Any) -> Any:
    """Numbers, arrays and nested containers as plain JSON values (NaN becomes None)."""
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (np.floating, float)):
        f = float(x)
        return f if np.isfinite(f) else None
    if isinstance(x, (np.integer, int)) and not isinstance(x, bool):
        return int(x)
    if isinstance(x, (str, bool)) or x is None:
        return x
    return str(x)
