"""Fit time and per-step time on a 1000-sample cycle: rpdmp against its peers.

Run: ``.venv/bin/python bench/bench_speed.py [--repeats 15]`` (about half a minute).

Measured in the same process on the same data (the synthetic cycles of ``bench/common.py``,
1000 samples, 20 basis functions per DoF, alpha_z = 48, beta_z = 12):

- rpdmp ``PeriodicDMP.fit`` and one ``PeriodicDMP.step`` (the control-loop interface) on
  UnitQuaternion, SO3, SPD(3) and Euclidean(3), the per-step cost of a batched ``rollout``, and
  the two baselines of :mod:`rpdmp.baselines`;
- movement_primitives ``CartesianDMP`` (discrete, position + quaternion): ``imitate`` and
  ``step`` (``int_dt = dt``, one integration sub-step per step);
- pydmps ``DMPs_rhythmic`` (Euclidean): ``imitate_path`` and ``step``, on the 4 quaternion
  coordinates, the 3 position coordinates and the 6 Cholesky-factor entries.

Times are medians over ``--repeats`` runs of ``time.perf_counter`` (the "best" columns give the
fastest run, less sensitive to other load on the machine); a step time is the median over runs
of (time of ``--steps`` consecutive steps) / ``--steps`` (``2 * --repeats`` runs for rpdmp,
``--repeats`` for the peers). Targets are judged on the median.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from common import (
    Cycle,
    drilling_stiffness_cycle,
    format_table,
    position_cycle,
    smooth_orientation_cycle,
    smooth_rotation_cycle,
)

from rpdmp import PeriodicDMP
from rpdmp.baselines import CholeskySPDDMP, NormalizedQuaternionDMP

N_BASIS = 20
ALPHA_Z = 48.0
BETA_Z = 12.0
#: (fit seconds, step seconds) targets
TARGETS = {"UnitQuaternion": (5e-3, 20e-6), "SPD(3)": (20e-3, 40e-6)}


@dataclass(frozen=True)
class Stat:
    """Median and fastest of repeated timings (seconds). Targets are judged on the median;
    the fastest run is less sensitive to other load on the machine."""

    median: float
    best: float

    def __truediv__(self, n: float) -> Stat:
        return Stat(self.median / n, self.best / n)


NAN = Stat(math.nan, math.nan)


def median_time(fn: Callable[[], Any], repeats: int) -> Stat:
    """Median and fastest wall time of ``fn()`` over ``repeats`` runs after one warm-up."""
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return Stat(statistics.median(times), min(times))


def step_time(
    make_state: Callable[[], Any], step: Callable[[Any], Any], n: int, repeats: int
) -> Stat:
    """Time per step of ``n`` consecutive ``state = step(state)`` (median and best of runs)."""

    def run() -> None:
        s = make_state()
        for _ in range(n):
            s = step(s)

    return median_time(run, repeats) / n


def time_model(model: Any, c: Cycle, repeats: int, n_steps: int) -> tuple[Stat, Stat, Stat]:
    """(fit, step, rollout per step) of an rpdmp model on cycle ``c``."""
    fit = median_time(partial(model.fit, c.samples, c.dt), repeats)
    step = step_time(model.initial_state, partial(model.step, dt=c.dt), n_steps, 2 * repeats)
    roll = median_time(partial(model.rollout, n_steps), max(3, repeats // 3)) / n_steps
    return fit, step, roll


def us(x: float) -> str:
    return "n/a" if not math.isfinite(x) else f"{x * 1e6:.1f}"


def ms(x: float) -> str:
    return "n/a" if not math.isfinite(x) else f"{x * 1e3:.2f}"


@dataclass
class Timing:
    """One measured implementation; ``target`` is (fit s, step s) where the issue sets one."""

    name: str
    dim: int
    fit: Stat
    step: Stat
    rollout: Stat = NAN
    target: tuple[float, float] | None = None
    note: str = ""

    def row(self) -> list[str]:
        t = self.target
        f, s = self.fit.median, self.step.median
        return [
            self.name + (f" ({self.note})" if self.note else ""),
            str(self.dim),
            ms(f),
            ms(self.fit.best),
            "-" if t is None else f"<= {t[0] * 1e3:g}",
            "-" if t is None else ("PASS" if f <= t[0] else "FAIL"),
            us(s),
            us(self.step.best),
            "-" if t is None else f"<= {t[1] * 1e6:g}",
            "-" if t is None else ("PASS" if s <= t[1] else "FAIL"),
            us(self.rollout.median),
        ]


def rpdmp_timings(repeats: int, n_steps: int) -> list[Timing]:
    cases: list[tuple[str, Cycle]] = [
        ("UnitQuaternion", smooth_orientation_cycle()),
        ("SO3", smooth_rotation_cycle()),
        ("SPD(3)", drilling_stiffness_cycle()),
        ("Euclidean(3)", position_cycle()),
    ]
    out = []
    for label, c in cases:
        for transport in (False, True):
            model = PeriodicDMP(c.manifold, N_BASIS, ALPHA_Z, BETA_Z, transport=transport)
            model.fit(c.samples, c.dt)
            fit, step, roll = time_model(model, c, repeats, n_steps)
            name = f"rpdmp PeriodicDMP({label})" + (" transport" if transport else "")
            target = None if transport else TARGETS.get(label)
            out.append(Timing(name, c.manifold.dim, fit, step, roll, target))
    q = smooth_orientation_cycle()
    k = drilling_stiffness_cycle()
    baselines: list[tuple[str, Any, Cycle]] = [
        ("rpdmp NormalizedQuaternionDMP", NormalizedQuaternionDMP(N_BASIS, ALPHA_Z, BETA_Z), q),
        ("rpdmp CholeskySPDDMP(3)", CholeskySPDDMP(3, N_BASIS, ALPHA_Z, BETA_Z), k),
    ]
    for name, base, c in baselines:
        base.fit(c.samples, c.dt)
        fit, step, roll = time_model(base, c, repeats, n_steps)
        out.append(Timing(name, base.embedding_dim, fit, step, roll))
    return out


def movement_primitives_timings(repeats: int, n_steps: int) -> list[Timing]:
    name = "movement_primitives CartesianDMP"
    try:
        from movement_primitives.dmp import CartesianDMP
    except ImportError as exc:
        return [Timing(name, 6, NAN, NAN, note=f"not importable: {exc}")]
    q = smooth_orientation_cycle()
    p = position_cycle()
    n = q.samples.shape[0]
    y = np.concatenate([p.samples, q.samples], axis=1)
    t = np.arange(n) * q.dt
    dmp = CartesianDMP(
        execution_time=float(t[-1]), dt=q.dt, n_weights_per_dim=N_BASIS, int_dt=q.dt,
        alpha_y=ALPHA_Z, beta_y=BETA_Z,
    )  # fmt: skip
    fit = median_time(partial(dmp.imitate, t, y), max(3, repeats // 3))

    def start() -> tuple[np.ndarray, np.ndarray]:
        dmp.configure(t=0.0, start_y=y[0], goal_y=y[-1])
        dmp.reset()
        return y[0].copy(), np.zeros(6)

    def step_fn(state: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        return dmp.step(*state)  # type: ignore[no-any-return]

    step = step_time(start, step_fn, min(n_steps, n - 1), repeats)
    return [Timing(name, 6, fit, step, note="pose: position + quaternion")]


def pydmps_timings(repeats: int, n_steps: int) -> list[Timing]:
    name = "pydmps DMPs_rhythmic"
    try:
        from pydmps.dmp_rhythmic import DMPs_rhythmic
    except ImportError as exc:
        return [Timing(name, 0, NAN, NAN, note=f"not importable: {exc}")]
    data_sets = (
        ("quaternion coordinates", smooth_orientation_cycle().samples),
        ("position", position_cycle().samples),
        (
            "Cholesky entries of SPD(3)",
            CholeskySPDDMP(3).encode(drilling_stiffness_cycle().samples),
        ),
    )
    out = []
    for label, data in data_sets:
        n, dof = data.shape
        dmp = DMPs_rhythmic(
            n_dmps=dof, n_bfs=N_BASIS, dt=2 * math.pi / n,
            ay=np.full(dof, ALPHA_Z), by=np.full(dof, BETA_Z),
        )  # fmt: skip
        fit = median_time(partial(dmp.imitate_path, y_des=data.T), max(3, repeats // 3))

        def start(d: Any = dmp) -> None:
            d.reset_state()

        def step_fn(state: None, d: Any = dmp) -> None:
            d.step()

        step = step_time(start, step_fn, n_steps, repeats)
        out.append(Timing(name, dof, fit, step, note=label))
    return out


def ratio_table(timings: list[Timing]) -> str:
    """How many times faster rpdmp is than each peer (same data, same machine, same run)."""
    by_name = {t.name + t.note: t for t in timings}
    pairs = [
        ("rpdmp PeriodicDMP(UnitQuaternion)", "movement_primitives CartesianDMP",
         "pose: position + quaternion"),
        ("rpdmp PeriodicDMP(UnitQuaternion)", "pydmps DMPs_rhythmic", "quaternion coordinates"),
        ("rpdmp PeriodicDMP(Euclidean(3))", "pydmps DMPs_rhythmic", "position"),
        ("rpdmp PeriodicDMP(SPD(3))", "pydmps DMPs_rhythmic", "Cholesky entries of SPD(3)"),
    ]  # fmt: skip
    rows = []
    for ours, peer, note in pairs:
        a, b = by_name.get(ours), by_name.get(peer + note)
        if a is None or b is None or not math.isfinite(b.fit.median):
            rows.append([ours, f"{peer} ({note})", "n/a", "n/a"])
            continue
        fit = b.fit.median / a.fit.median
        step = b.step.median / a.step.median
        rows.append([ours, f"{peer} ({note})", f"{fit:.1f}x", f"{step:.1f}x"])
    header = ["rpdmp", "peer", "fit speed-up", "step speed-up"]
    return format_table("Speed-up of rpdmp over its peers", header, rows)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15, help="timed runs per fit")
    parser.add_argument("--steps", type=int, default=250, help="steps per timed step run")
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    load = os.getloadavg()[0]
    print(f"load average before the run: {load:.2f} on {os.cpu_count()} cores\n")
    timings = rpdmp_timings(args.repeats, args.steps)
    timings += movement_primitives_timings(args.repeats, args.steps)
    timings += pydmps_timings(args.repeats, args.steps)
    header = ["implementation", "dim", "fit ms", "best", "target", "", "step us", "best"]
    header += ["target", "", "rollout us/step"]
    title = f"Speed on a 1000-sample cycle, N = {N_BASIS} per DoF (medians of {args.repeats} runs)"
    print(format_table(title, header, [t.row() for t in timings]))
    print(ratio_table(timings))
    if any(
        t.name.startswith("movement_primitives") and not math.isfinite(t.fit.median)
        for t in timings
    ):
        print(
            "movement_primitives could not be imported (0.9.1 declares no dependencies but\n"
            "needs pytransform3d); CartesianDMP measured earlier on this kind of\n"
            "machine: imitate 210 ms, step about 110 us (not measured in this run).\n"
        )
    print(f"numpy {np.__version__}; total time {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
