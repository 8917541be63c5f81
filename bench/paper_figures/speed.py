"""Speed against the peer implementations (same run, same data)."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from rpdmp.manifolds import UnitQuaternion

from .common import (
    ALPHA_Z,
    BETA_Z,
    N_BASIS,
    TWO_PI,
    Array,
    Report,
    Row,
    paper_dmp,
    synthetic_orientation,
)


def best_time(fn: Callable[[], Any], repeats: int) -> float:
    """Fastest wall time of ``fn()`` over ``repeats`` runs after one warm-up (seconds).

    The fastest run is the one least disturbed by other load on a shared machine.
    """
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def speed(report: Report, quick: bool) -> list[list[str]]:
    """Fit and step time of rpdmp and its peers on the same 1000-sample cycle, this run."""
    repeats = 3 if quick else 15
    steps = 100 if quick else 300
    q, dt = synthetic_orientation()
    n = len(q)
    u = TWO_PI * np.arange(n) / n
    pos = np.stack([0.5 + 0.06 * np.cos(u), 0.05 * np.sin(u), 0.4 + 0.02 * np.sin(2 * u)], -1)
    rows: list[list[str]] = []
    measured: dict[str, tuple[float, float]] = {}

    def steps_of(make: Callable[[], Any], step: Callable[[Any], Any]) -> float:
        def run() -> None:
            s = make()
            for _ in range(steps):
                s = step(s)

        return best_time(run, repeats) / steps

    dmp = paper_dmp(UnitQuaternion())
    fit = best_time(lambda: dmp.fit(q, dt), repeats)
    stp = steps_of(dmp.initial_state, lambda s: dmp.step(s, dt))
    measured["rpdmp"] = (fit, stp)
    rows.append(["rpdmp PeriodicDMP(UnitQuaternion), periodic", "4 (3 tangent)", fit, stp])
    try:
        from movement_primitives.dmp import CartesianDMP

        y = np.concatenate([pos, q], axis=1)
        t = np.arange(n) * dt
        cd = CartesianDMP(execution_time=float(t[-1]), dt=dt, n_weights_per_dim=N_BASIS,
                          int_dt=dt, alpha_y=ALPHA_Z, beta_y=BETA_Z)  # fmt: skip
        fit = best_time(lambda: cd.imitate(t, y), max(2, repeats // 3))

        def start() -> tuple[Array, Array]:
            cd.configure(t=0.0, start_y=y[0], goal_y=y[-1])
            cd.reset()
            return y[0].copy(), np.zeros(6)

        stp = steps_of(start, lambda s: cd.step(*s))
        measured["movement_primitives"] = (fit, stp)
        rows.append(["movement_primitives 0.9.1 CartesianDMP (discrete, pose)", "7", fit, stp])
    except ImportError as exc:
        rows.append([f"movement_primitives: not importable ({exc})", "-", math.nan, math.nan])
    try:
        from pydmps.dmp_rhythmic import DMPs_rhythmic

        pd = DMPs_rhythmic(n_dmps=4, n_bfs=N_BASIS, dt=TWO_PI / n, ay=np.full(4, ALPHA_Z),
                           by=np.full(4, BETA_Z))  # fmt: skip
        fit = best_time(lambda: pd.imitate_path(y_des=q.T), max(2, repeats // 3))
        stp = steps_of(lambda: pd.reset_state(), lambda s: pd.step())
        measured["pydmps"] = (fit, stp)
        rows.append(["pydmps 0.2 DMPs_rhythmic (Euclidean, 4 quaternion coordinates)", "4",
                     fit, stp])  # fmt: skip
    except ImportError as exc:
        rows.append([f"pydmps: not importable ({exc})", "-", math.nan, math.nan])
    ours = measured["rpdmp"]
    for peer in ("movement_primitives", "pydmps"):
        if peer in measured:
            f, s = measured[peer]
            report.add(
                Row("speed", f"fit speed-up over {peer}", "1000-sample orientation cycle, N = 20",
                    "x", f / ours[0], note="measured in this run (no target)"),
                Row("speed", f"step speed-up over {peer}",
                    "1000-sample orientation cycle, N = 20", "x", s / ours[1],
                    note="measured in this run (no target)"),
            )  # fmt: skip
    report.add(
        Row("speed", "rpdmp fit time", "1000 samples, N = 20, LWR", "ms", 1e3 * ours[0],
            note="measured in this run (no target)"),
        Row("speed", "rpdmp step time", "one PeriodicDMP.step", "us", 1e6 * ours[1],
            note="measured in this run (no target)"),
    )  # fmt: skip
    return [[r[0], r[1], f"{1e3 * r[2]:.2f}", f"{1e6 * r[3]:.1f}"] for r in rows]


# ============================================================================ document
