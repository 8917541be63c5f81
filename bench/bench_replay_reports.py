"""Replay reports against the work commanded: drill skills taught either way round, a replay
stopped half way, the saw; and the rollout a slow cycle gets under the step limit.

    .venv/bin/python bench/bench_replay_reports.py

Prints one table row per run: status, the task's work done and commanded (signed turns,
strokes), the fraction done and the mean tracking error.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from app.rollout_plan import plan_rollout
from app.sim.tasks import RunHooks, replay_skill, teach_scripted
from rpdmp import Skill


def fit(t, position, orientation, stiffness) -> Skill:  # type: ignore[no-untyped-def]
    return Skill(n_basis=30).fit(t, position=position, orientation=orientation, stiffness=stiffness)


def row(name: str, rep: dict, seconds: float) -> str:  # type: ignore[type-arg]
    task = rep.get("task") or {}
    return (
        f"| {name:<28} | {rep['status']:<13} | {task.get('done', float('nan')):+8.3f} | "
        f"{task.get('commanded', float('nan')):+8.3f} | {task.get('unit', ''):<7} | "
        f"{rep.get('fraction_done') or 0.0:6.3f} | "
        f"{(rep.get('mean_position_error_m') or 0.0) * 1000:6.2f} | {seconds:6.1f} |"
    )


def main() -> None:
    print(
        "| run                          | status        |     done | commanded | unit    | "
        "frac   | err mm | wall s |"
    )
    print("|---|---|---|---|---|---|---|---|")
    drill = teach_scripted("drill", 3, seed=1)
    assert drill.stiffness is not None
    forward = fit(drill.t, drill.position, drill.orientation, drill.stiffness)
    backward = fit(
        drill.t,
        drill.position[::-1].copy(),
        drill.orientation[::-1].copy(),
        drill.stiffness[::-1].copy(),
    )
    for name, skill in (("drill, taught forward", forward), ("drill, taught backward", backward)):
        t0 = time.perf_counter()
        _, rep = replay_skill(skill, "drill", 3)
        print(row(f"{name}, 3 periods", rep, time.perf_counter() - t0))
    steps = [0]

    def half_way() -> bool:
        steps[0] += 10
        return steps[0] * 1e-3 >= 1.5 * backward.period_

    t0 = time.perf_counter()
    _, rep = replay_skill(backward, "drill", 3, hooks=RunHooks(should_stop=half_way))
    print(row("drill backward, stopped at 1.5", rep, time.perf_counter() - t0))
    saw = teach_scripted("saw", 5, seed=2)
    saw_skill = fit(saw.t, saw.position, saw.orientation, saw.stiffness)
    for periods in (1, 5):
        t0 = time.perf_counter()
        _, rep = replay_skill(saw_skill, "saw", periods)
        print(row(f"saw, {periods} periods", rep, time.perf_counter() - t0))
    print()
    print("| period s | periods asked | dt asked | periods run | dt run ms | samples | note |")
    print("|---|---|---|---|---|---|---|")
    for period, periods, dt_max in ((2.5, 3, 0.01), (53.7, 3, 0.2), (53.7, 3, 0.002)):
        plan = plan_rollout(
            period, periods, 0.002, max_steps=50_000, dt_max=dt_max, target_steps=20_000
        )
        print(
            f"| {period:g} | {periods} | 0.002 | {plan.periods:g} | {plan.dt * 1000:.3g} | "
            f"{plan.n_steps} | {plan.note or '-'} |"
        )


if __name__ == "__main__":
    main()
