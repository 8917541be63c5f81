"""How long a rollout can be: the step and the number of periods chosen from a step limit.

A skill with a slow cycle (a 53.7 s period) rolled out for three periods at 2 ms needs 80,000
steps; rather than refusing, the studio draws what fits the limit: first a larger step (up to
the largest the skill integrates stably at), then fewer periods (at least one). Only a rollout
whose single period does not fit at the stable step is refused. The plan says what it chose,
so the answer can tell the person (README, "Comparing a model with its demonstration").
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class RolloutPlan:
    """The rollout to run: ``n_steps`` samples ``dt`` s apart covering ``periods`` periods;
    ``note`` says in words what differs from the request ("" when nothing does)."""

    periods: float
    dt: float
    n_steps: int
    note: str = ""


def _steps(periods: float, period_s: float, dt: float) -> int:
    return max(2, round(periods * period_s / dt) + 1)


def plan_rollout(
    period_s: float,
    periods: float,
    dt: float,
    *,
    max_steps: int,
    dt_max: float,
    target_steps: int | None = None,
) -> RolloutPlan:
    """The rollout of ``periods`` periods of ``period_s`` s at step ``dt`` that fits
    ``max_steps`` samples, with the step at most ``dt_max`` (the stable step).

    A request within the limit is run as asked. Beyond it, the step is widened so that the
    rollout has about ``target_steps`` samples (default ``max_steps``: a plot needs no more,
    and each step costs time), never beyond ``dt_max``; when that is not enough, fewer periods
    are run. Raises ``ValueError`` naming the argument when even one period does not fit.
    """
    for name, value in (("period_s", period_s), ("periods", periods), ("dt", dt)):
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"{name}: expected a positive number, got {value!r}")
    n = _steps(periods, period_s, dt)
    if n <= max_steps:
        return RolloutPlan(periods, dt, n)
    # a larger step first, as large as the limit needs (never beyond the stable step)
    target = max_steps if target_steps is None else max(2, min(target_steps, max_steps))
    wide = periods * period_s / (max_steps - 1)
    if wide <= dt_max:
        wide = min(dt_max, _round_up(max(wide, periods * period_s / (target - 1))))
        n = _steps(periods, period_s, wide)
        if n <= max_steps:
            note = (
                f"{_ms(wide)} ms steps instead of {_ms(dt)} ms, so that {periods:g} periods of "
                f"{period_s:.3g} s are drawn in {n:,} samples (at most {max_steps:,})"
            )
            return RolloutPlan(periods, wide, n, note)
    # then fewer periods, at the stable step
    step = max(dt, dt_max)
    fit = math.floor((max_steps - 1) * step / period_s)
    if fit < 1:
        raise ValueError(
            f"periods: one period of {period_s:.3g} s needs "
            f"{_steps(1.0, period_s, step)} samples even at the largest stable step "
            f"({_ms(step)} ms); at most {max_steps} can be drawn"
        )
    n = _steps(fit, period_s, step)
    note = (
        f"{fit} of the {periods:g} periods asked, at {_ms(step)} ms steps: more do not fit in "
        f"{max_steps:,} samples"
    )
    return RolloutPlan(float(fit), step, n, note)


def _round_up(dt: float) -> float:
    """``dt`` rounded up to 3 significant digits (a step a person can read)."""
    e = math.floor(math.log10(dt)) - 2
    return math.ceil(dt / 10**e - 1e-9) * 10**e


def _ms(dt: float) -> str:
    return f"{dt * 1000:.3g}"


__all__ = ["RolloutPlan", "plan_rollout"]
