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
import time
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


def fit_skill(demo: Demonstration, options: dict[str, Any]) -> FitResult:
    """Fit a :class:`rpdmp.Skill` to every channel of ``demo``; raise :class:`FitError`."""
    from rpdmp import Skill

    arrays = demo_arrays(demo)
    options = dict(options)
    period = options.pop("period_s", None)
    started = time.perf_counter()
    try:
        skill = Skill(**options)
    except TypeError as exc:
        raise FitError(f"options: {exc}") from exc
    except ValueError as exc:
        raise FitError(f"options: {exc}") from exc
    try:
        skill.fit(
            demo.t,
            position=arrays.get("position"),
            orientation=arrays.get("orientation"),
            stiffness=arrays.get("stiffness"),
            period=period,
        )
    except ValueError as exc:
        raise FitError(f"the demonstration cannot be fitted: {exc}") from exc
    fit_s = time.perf_counter() - started
    metrics = reproduction_metrics(skill, demo, arrays)
    report = dict(skill.fit_report_)
    metrics.update(
        period_s=float(skill.period_),
        n_cycles=int(skill.n_cycles_),
        fit_time_s=fit_s,
        fit_report=_jsonable(report),
    )
    return FitResult(skill, metrics)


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
    err: dict[str, NDArray[Any]] = {}
    if "position" in ref and "position" in out:
        err["position"] = np.linalg.norm(ref["position"] - out["position"], axis=-1)
    if "orientation" in ref and "orientation" in out:
        a, b = ref["orientation"], out["orientation"]
        sign = np.where(np.sum(a * b, axis=-1) < 0.0, -1.0, 1.0)[..., None]
        # rotation angle from the chord between the quaternions: accurate near zero (arccos
        # of the dot product is not)
        chord = np.linalg.norm(a - sign * b, axis=-1)
        err["orientation"] = 4.0 * np.arcsin(np.clip(chord / 2.0, 0.0, 1.0))
    if "stiffness" in ref and "stiffness" in out:
        err["stiffness"] = np.linalg.norm(ref["stiffness"] - out["stiffness"], axis=(-2, -1))
    return err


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
) -> dict[str, Any] | None:
    """Mean and max error per channel of a rollout (from phase 0, step ``dt``) against ``demo``.

    Each demo sample is compared with the rollout sample nearest its time. The rollout is
    shifted so that its phase 0 falls at ``t_phase0_s`` of the demo (the fit reports it); when
    that is unknown, the shift within one period that matches best is used. Demo samples past
    the end of the rollout are left out. None when the rollout is shorter than one period.

    ``fold=True`` compares every demo sample with the rollout's first period at the same
    phase (needs ``t_phase0_s``): the error of the learned cycle against every demonstrated
    cycle, from a rollout of one period only.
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


def reproduction_metrics(
    skill: Skill, demo: Demonstration, ref: dict[str, Array] | None = None
) -> dict[str, Any]:
    """Errors of the learned cycle against every demonstrated cycle (see ``fold``), at the
    demo's median sample interval; a full-length rollout when the phase 0 time is unknown."""
    t = np.asarray(demo.t, dtype=np.float64)
    dt = float(np.median(np.diff(t)))
    period = float(skill.period_)
    n_period = max(1, round(period / dt))
    demo_phase = getattr(skill, "demo_phase_", None)
    if demo_phase is not None and len(demo_phase) == len(t):
        return phase_aligned_errors(skill, demo, demo_phase, dt, ref)
    t0 = phase0_time(skill)
    n_steps = n_period + 2 if t0 is not None else round((t[-1] - t[0]) / dt) + n_period + 2
    roll = rollout_arrays(skill, n_steps, dt)
    out = compare_with_demo(roll, dt, period, demo, ref, t0, fold=t0 is not None)
    if out is None:  # pragma: no cover - the rollout spans the demo plus one period
        raise FitError("rollout too short to compare with the demonstration")
    return out


def phase_aligned_errors(
    skill: Skill,
    demo: Demonstration,
    demo_phase: NDArray[Any],
    dt: float,
    ref: dict[str, Array] | None = None,
) -> dict[str, Any]:
    """Errors of the learned cycle against every sample of the cycles the fit used, each
    compared with the rollout at the phase the fit estimated for it (so a demonstrator's
    wavering rate does not count as error; cycle-to-cycle variation does)."""
    ref = demo_arrays(demo) if ref is None else ref
    cycle = getattr(skill, "cycle_", None)
    if cycle:
        # the fit already rolled one period out on its phase grid
        roll = {k: np.asarray(v, dtype=np.float64) for k, v in cycle.items()}
        if skill.orientation == "so3" and "orientation" in roll:
            from rpdmp.rotations import quaternion_from_matrix

            roll["orientation"] = quaternion_from_matrix(roll["orientation"])
        n_period = len(next(iter(roll.values())))
        roll = {k: np.concatenate([v, v[:1]]) for k, v in roll.items()}  # phase 2 pi = 0
    else:
        n_period = max(2, round(float(skill.period_) / dt))
        roll = rollout_arrays(skill, n_period + 1, float(skill.period_) / n_period)
    used = np.isfinite(demo_phase)
    wrapped = np.mod(demo_phase[used], 2.0 * np.pi)
    idx = np.minimum(np.round(wrapped / (2.0 * np.pi) * n_period).astype(np.int64), n_period)
    aligned = {k: v[idx] for k, v in roll.items()}
    errors = _channel_errors({k: v[used] for k, v in ref.items()}, aligned)
    return {
        "dt_s": float(skill.period_) / n_period,
        "alignment": "phase",
        "n_compared": int(used.sum()),
        "errors": {
            name: {"mean": float(np.mean(e)), "max": float(np.max(e)), "unit": _UNITS[name]}
            for name, e in errors.items()
        },
    }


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
