"""Simulation figures: speed, drilling replay accuracy, sawing stroke, robustness.

Run: ``.venv/bin/python bench/bench_sim.py [--quick]``. Prints one table per figure:

1. headless 1 kHz physics + control + recorder, as a multiple of real time (wall clock and
   process CPU time; the machine is shared, so CPU time is the load-independent figure);
2. drilling: skills fitted to scripted demonstrations (several seeds), replayed under
   Cartesian impedance control: mean/max position and orientation tracking errors, wheel
   turns done vs commanded;
3. sawing: the table-driven collaborative stroke (cycles to steady state) and the replay of
   the learned SPD stiffness with the partner (stroke ratio, all-SPD);
4. robustness: random models (some far out of reach, some wild) replayed and random hand
   targets taught through the :class:`~app.sim.service.SimService` thread: statuses, NaN,
   exceptions that escaped the thread.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
import threading
import time
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from app.demo import Demonstration
from app.sim.scenes import SawScene
from app.sim.service import SimService, SimStateError
from app.sim.tasks import replay_skill, saw_report, teach_scripted
from app.sim.world import World
from rpdmp import Skill


def fit(demo: Demonstration) -> Skill:
    """The skill as the studio fits it (period estimated from all channels)."""
    return Skill(n_basis=30).fit(
        demo.t, position=demo.position, orientation=demo.orientation, stiffness=demo.stiffness
    )


def table(title: str, header: list[str], rows: list[list[Any]]) -> None:
    def fmt(v: Any) -> str:
        if isinstance(v, float):
            return f"{v:.4g}"
        return str(v)

    cells = [[fmt(v) for v in r] for r in rows]
    widths = [max(len(h), *(len(r[i]) for r in cells)) for i, h in enumerate(header)]
    print(f"\n## {title}\n")
    print("| " + " | ".join(h.ljust(w) for h, w in zip(header, widths, strict=True)) + " |")
    print("|" + "|".join("-" * (w + 2) for w in widths) + "|")
    for r in cells:
        print("| " + " | ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) + " |")


def timed(fn: Any, *args: Any, **kwargs: Any) -> tuple[Any, float, float]:
    c0, w0 = time.process_time(), time.perf_counter()
    out = fn(*args, **kwargs)
    return out, time.perf_counter() - w0, time.process_time() - c0


def saw_axis() -> tuple[np.ndarray, np.ndarray]:
    with World("saw") as world:
        scene = world.scene
        assert isinstance(scene, SawScene)
        return scene.origin.copy(), scene.axis.copy()


# ---------------------------------------------------------------------- figures
def bench_speed(periods: int) -> list[list[Any]]:
    rows = []
    demo, wall, cpu = timed(teach_scripted, "drill", periods, seed=0)
    rows.append(
        [
            "teach drill (virtual hand)",
            demo.duration_s,
            wall,
            demo.duration_s / wall,
            demo.duration_s / cpu,
        ]
    )
    skill = fit(demo)
    (ex, _), wall, cpu = timed(replay_skill, skill, "drill", periods)
    rows.append(
        ["replay drill (impedance)", ex.duration_s, wall, ex.duration_s / wall, ex.duration_s / cpu]
    )
    demo, wall, cpu = timed(teach_scripted, "saw", periods, seed=0)
    rows.append(
        [
            "saw with table + partner",
            demo.duration_s,
            wall,
            demo.duration_s / wall,
            demo.duration_s / cpu,
        ]
    )
    return rows


def bench_drill(seeds: list[int], periods: int) -> list[list[Any]]:
    rows = []
    for seed in seeds:
        demo = teach_scripted("drill", periods, seed=seed)
        skill = fit(demo)
        _, rep = replay_skill(skill, "drill", periods)
        rows.append(
            [
                seed,
                skill.period_,
                rep["status"],
                1e3 * rep["mean_position_error_m"],
                1e3 * rep["max_position_error_m"],
                rep["mean_orientation_error_deg"],
                rep["max_orientation_error_deg"],
                rep["wheel_turns"],
                rep["commanded_turns"],
                rep["all_turns_completed"],
            ]
        )
    return rows


def bench_saw(seeds: list[int], periods: int) -> list[list[Any]]:
    origin, axis = saw_axis()
    rows = []
    for seed in seeds:
        demo = teach_scripted("saw", periods, seed=seed)
        assert demo.stiffness is not None
        s = (demo.position - origin) @ axis
        taught = saw_report(s, np.zeros(1), float(demo.t[1] - demo.t[0]), demo.stiffness)
        skill = fit(demo)
        _, rep = replay_skill(skill, "saw", periods)
        ratio = rep["stroke_amplitude_m"] / taught["stroke_amplitude_m"]
        rows.append(
            [
                seed,
                taught["stroke_amplitude_m"],
                taught["period_measured_s"],
                taught["steady_from_cycle"],
                taught["all_stiffness_spd"],
                rep["status"],
                rep["stroke_amplitude_m"],
                rep["period_measured_s"],
                rep["steady_from_cycle"],
                ratio,
                abs(ratio - 1.0) <= 0.1,
                rep["all_stiffness_spd"],
                rep["max_partner_force_n"],
                rep["max_grip_force_n"],
            ]
        )
    return rows


def random_skill(rng: np.random.Generator) -> Skill:
    """A periodic pose path anywhere in a 2 m box (often out of reach), any speed."""
    wild = rng.random() < 0.15  # some models move faster than any arm can
    period = float(rng.uniform(0.4, 1.0) if wild else rng.uniform(1.0, 3.0))
    t = np.arange(0.0, 2.0 * period, 0.004)
    ph = 2.0 * math.pi * t / period
    center = rng.uniform([-1.0, -1.0, -0.5], [1.0, 1.0, 1.2])
    amp = rng.uniform(0.0, 0.4 if wild else 0.15, size=3)
    pos = center + amp * np.stack([np.cos(ph), np.sin(ph), np.sin(2 * ph)], axis=1)
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    ang = rng.uniform(0.0, 1.5) * np.sin(ph)
    q0 = rng.normal(size=4)
    q0 /= np.linalg.norm(q0)
    dq = np.concatenate([np.cos(ang / 2)[:, None], np.sin(ang / 2)[:, None] * axis], axis=1)
    w0, v0 = q0[0], q0[1:]
    quat = np.concatenate(
        [
            (dq[:, 0] * w0 - dq[:, 1:] @ v0)[:, None],
            dq[:, :1] * v0 + w0 * dq[:, 1:] + np.cross(dq[:, 1:], v0),
        ],
        axis=1,
    )
    kw: dict[str, Any] = {}
    if rng.random() < 0.5:
        lam = rng.uniform(50.0, 5000.0, size=3)
        kw["stiffness"] = (
            np.broadcast_to(np.diag(lam), (len(t), 3, 3)) * (1.0 + 0.3 * np.sin(ph))[:, None, None]
        )
    return Skill(n_basis=15).fit(t, position=pos, orientation=quat, period=period, **kw)


def bench_robustness(n_models: int, n_targets: int, seed: int = 7) -> list[list[Any]]:
    rng = np.random.default_rng(seed)
    sim = SimService()
    sim.start()
    escaped: list[str] = []
    statuses: Counter[str] = Counter()
    nan_runs = 0
    unclear = 0
    wall0 = time.perf_counter()
    for _ in range(n_models):
        scene = "drill" if rng.random() < 0.5 else "saw"
        try:
            skill = random_skill(rng)
            out = sim.replay_skill(skill, scene, 1)
        except ValueError as exc:  # refused by the library before running: a clear status too
            statuses[f"refused: {type(exc).__name__}"] += 1
            continue
        except Exception as exc:
            escaped.append(repr(exc))
            continue
        rep = out["report"]
        statuses[rep["status"]] += 1
        if rep["status"] not in ("completed",) and not rep.get("reason"):
            unclear += 1
        nan_runs += int(rep["status"] == "nan")
    model_wall = time.perf_counter() - wall0
    t_statuses: Counter[str] = Counter()
    t_nan = t_refused = 0
    wall0 = time.perf_counter()
    for _ in range(n_targets):
        scene = "drill" if rng.random() < 0.5 else "saw"
        try:
            sim.teach_start(scene)
            for _ in range(3):
                p = rng.uniform([-1.5, -1.5, -0.8], [1.5, 1.5, 1.8])
                q = rng.normal(size=4)
                try:
                    sim.set_hand_target(p.tolist(), (q / np.linalg.norm(q)).tolist())
                except ValueError:  # outside the reach box: refused, the session goes on
                    t_refused += 1
                time.sleep(0.15)
            snap = sim.snapshot()
            finite = all(
                np.all(np.isfinite(np.asarray(snap.get(k, [0.0]), dtype=float)))
                for k in ("joint_positions", "ee_position", "ee_orientation")
            )
            t_nan += int(not finite)
            status = str(snap.get("status", ""))
            try:
                summary = sim.teach_stop()
                saved = "saved" if summary.get("n_samples", 0) > 0 else "empty"
            except SimStateError:  # no motion of the person's reached the hand: not saved
                saved = "not saved"
                if sim.mode == "teach":  # too short to save: the session went on
                    sim.teach_stop(save=False)
            t_statuses[f"{saved}, {status.split(':')[0]}"] += 1
        except Exception as exc:
            escaped.append(repr(exc))
            if sim.mode == "teach":
                sim.teach_stop(save=False)
    target_wall = time.perf_counter() - wall0
    alive = sim.running
    sim.stop()
    rows = [
        ["random models replayed", n_models, dict(statuses), nan_runs, unclear, model_wall],
        [
            f"random hand targets taught ({t_refused} of {3 * n_targets} outside the reach "
            "box, refused)",
            n_targets,
            dict(t_statuses),
            t_nan,
            0,
            target_wall,
        ],
        ["exceptions escaping the thread", len(escaped), escaped[:3], "-", "-", alive],
    ]
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer seeds and random runs")
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING)
    seeds = [0, 1] if args.quick else [0, 1, 2, 3]
    n_rand = 20 if args.quick else 100

    table(
        "Headless speed (1 kHz physics + control + recorder)",
        ["run", "sim s", "wall s", "x real time (wall)", "x real time (CPU)"],
        bench_speed(4),
    )
    table(
        "Drilling: replay of a skill fitted to a scripted demo (4 turns)",
        [
            "seed",
            "period s",
            "status",
            "mean pos mm",
            "max pos mm",
            "mean ori deg",
            "max ori deg",
            "turns done",
            "turns commanded",
            "all turns",
        ],
        bench_drill(seeds, 4),
    )
    table(
        "Sawing: table-driven stroke vs replay of the learned SPD stiffness (6 cycles)",
        [
            "seed",
            "table stroke m",
            "table period s",
            "steady from cycle",
            "table SPD",
            "replay status",
            "replay stroke m",
            "replay period s",
            "replay steady from",
            "stroke ratio",
            "within 10%",
            "replay SPD",
            "max partner N",
            "max grip N",
        ],
        bench_saw(seeds, 6),
    )
    table(
        "Robustness through the SimService thread",
        ["what", "runs", "statuses", "NaN", "no reason given", "wall s / thread alive"],
        bench_robustness(n_rand, n_rand),
    )
    print(f"\nthreads left: {[t.name for t in threading.enumerate()]}")


if __name__ == "__main__":
    main()
