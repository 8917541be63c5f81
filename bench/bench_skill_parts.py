"""Adaptive oscillator locking, and the cost of the impedance and collaboration pieces.

Run: ``.venv/bin/python bench/bench_skill_parts.py [--seeds 5] [--repeats 15]`` (about 45 s).

Oscillator. The input is ``sin(phi) + 0.3 sin(2 phi + 0.5) + noise`` (amplitude 1, Gaussian
noise of the given standard deviation, seeded), sampled at 500 Hz, with an instantaneous
frequency that steps from ``f1`` to ``f2`` after 40 s; the oscillator starts from a wrong guess
``0.7 f1``. Columns:

- *initial lock*: cycles of ``f1`` until the frequency estimate stays within 2 % of ``f1``;
- *freq lock*: cycles of ``f2`` after the step until the frequency stays within 2 % of ``f2``;
- *lock*: cycles of ``f2`` after the step until the frequency stays within 2 % **and** the phase
  error within 0.1 rad (target: < 5 cycles). The phase error is the wrapped difference
  between the oscillator phase and the true phase of the input's fundamental, after removing
  the constant offset estimated over the last 20 s (the locked part);
- *err after freq lock*: max phase error from the frequency lock on (the phase may still be
  settling when the frequency enters its band);
- *steady err*: max and RMS phase error over the last 20 s.

Each cell is the worst (max) over ``--seeds`` noise seeds. "gradient" is the library default
(normalised phase detector); "sin" is the coupling of Gams et al. 2009 / Petric et al. 2011
(``phi' = omega - K e sin phi``, ``omega' = -K e sin phi``) with ``K = 10``, ``eta = 1``.

Timing. Medians over ``--repeats`` runs of ``time.perf_counter`` (the fastest in brackets) of
one call, or of a batch divided by its size.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from common import format_table

from rpdmp.collaboration import CollaborationTable
from rpdmp.impedance import (
    damping_from_stiffness,
    drilling_stiffness_profile,
    stiffness_ellipsoid,
)
from rpdmp.manifolds import SPD
from rpdmp.oscillator import AdaptiveOscillator

DT = 0.002
T_STEP = 40.0
T_END = 80.0
LOCK_TOL = 0.02
STEPS = ((0.5, 0.8), (0.8, 0.5), (1.0, 1.3))
NOISE = (0.0, 0.05, 0.1, 0.2)
DETECTORS: dict[str, dict[str, Any]] = {
    "gradient": {},
    "sin": {"detector": "sin", "phase_gain": 10.0, "frequency_gain": 10.0, "learning_rate": 1.0},
}


def step_signal(f1: float, f2: float, noise: float, seed: int) -> tuple[np.ndarray, ...]:
    t = np.arange(0.0, T_END, DT)
    phase = np.cumsum(2.0 * np.pi * np.where(t < T_STEP, f1, f2) * DT)
    rng = np.random.default_rng(seed)
    y = np.sin(phase) + 0.3 * np.sin(2.0 * phase + 0.5) + noise * rng.standard_normal(len(t))
    return t, phase, y


def lock_cycles(t: np.ndarray, freq: np.ndarray, target: float, t0: float, t1: float) -> float:
    sel = (t >= t0) & (t < t1)
    bad = np.flatnonzero(sel & (np.abs(freq / target - 1.0) > LOCK_TOL))
    return (float(t[bad[-1]]) + DT - t0) * target if bad.size else 0.0


def oscillator_case(
    f1: float, f2: float, noise: float, seed: int, kwargs: dict[str, Any]
) -> list[float]:
    t, phase, y = step_signal(f1, f2, noise, seed)
    out = AdaptiveOscillator(2.0 * np.pi * 0.7 * f1, **kwargs).run(y, DT)
    freq = out.omega / (2.0 * np.pi)
    init = lock_cycles(t, freq, f1, 0.0, T_STEP)
    freq_lock = lock_cycles(t, freq, f2, T_STEP, T_END)
    d = np.exp(1j * (np.unwrap(out.phase) - phase))
    steady = t >= T_END - 20.0
    offset = np.mean(d[steady])
    err = np.angle(d * np.conj(offset / abs(offset)))
    after = t >= T_STEP
    bad = np.flatnonzero(after & ((np.abs(freq / f2 - 1.0) > LOCK_TOL) | (np.abs(err) > 0.1)))
    lock = (float(t[bad[-1]]) + DT - T_STEP) * f2 if bad.size else 0.0
    if lock / f2 > T_END - T_STEP - 20.0:
        lock = math.inf
    err_after = float(np.abs(err[t >= T_STEP + freq_lock / f2]).max())
    steady_err = np.abs(err[steady])
    return [
        init,
        freq_lock,
        lock,
        err_after,
        float(steady_err.max()),
        float(np.sqrt(np.mean(steady_err**2))),
    ]


def oscillator_table(seeds: int) -> str:
    rows = []
    for name, kwargs in DETECTORS.items():
        for f1, f2 in STEPS:
            for noise in NOISE:
                res = np.array([oscillator_case(f1, f2, noise, s, kwargs) for s in range(seeds)])
                worst = res.max(axis=0)
                rows.append(
                    [name, f"{f1:.1f} -> {f2:.1f}", f"{noise:.2f}"]
                    + [f"{worst[0]:.1f}", f"{worst[1]:.2f}", f"{worst[2]:.2f}"]
                    + [f"{v:.3f}" for v in worst[3:]]
                    + ["PASS" if worst[2] < 5.0 else "FAIL"]
                )
    return (
        format_table(
            f"Adaptive oscillator: frequency step, worst of {seeds} seeds",
            [
                "detector",
                "step (Hz)",
                "noise",
                "initial lock",
                "freq lock",
                "lock",
                "err after freq lock",
                "steady err max",
                "steady err rms",
                "lock < 5 cycles",
            ],
            rows,
        )
        + "(lock times in cycles, phase errors in rad)\n"
    )


def timeit(fn: Callable[[], object], repeats: int, per: int = 1) -> tuple[float, float]:
    """(median, best) seconds per call of ``fn`` divided by ``per``."""
    fn()
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        runs.append((time.perf_counter() - t0) / per)
    return statistics.median(runs), min(runs)


def loop(fn: Callable[[], object], n: int) -> Callable[[], None]:
    def run() -> None:
        for _ in range(n):
            fn()

    return run


def cost_table(repeats: int) -> str:
    rng = np.random.default_rng(0)
    spd = SPD(3)
    k1 = spd.random_point(rng) * 1000.0
    kb = spd.random_point(rng, 10000) * 1000.0
    mass = spd.random_point(rng) + np.eye(3)
    table = CollaborationTable.default()
    ctrl = table.controller()
    pos = np.array([0.05, 0.05, 0.0])
    vel = np.array([-0.1, -0.1, 0.0])
    t = np.arange(10000) * DT
    s = 0.15 * np.sin(2.0 * np.pi * 0.5 * t)
    pos_t = np.outer(s, table.task_axis)
    osc = AdaptiveOscillator(3.0)
    theta = np.linspace(0.0, 2.0 * np.pi, 1000)
    wheel = np.stack([0.15 * np.cos(theta), 0.15 * np.sin(theta), np.zeros_like(theta)], axis=1)
    quat = np.tile([1.0, 0.0, 0.0, 0.0], (1000, 1))
    n = 1000

    def damp1() -> object:
        return damping_from_stiffness(k1)

    def damp1_fast() -> object:
        return damping_from_stiffness(k1, check=False)

    def damp1_mass() -> object:
        return damping_from_stiffness(k1, mass)

    def damp_batch() -> object:
        return damping_from_stiffness(kb)

    def update3() -> object:
        return ctrl.update(pos, vel, DT)

    def update1() -> object:
        return ctrl.update(0.05, -0.1, DT)

    cases: list[tuple[str, Callable[[], object], int, str]] = [
        ("damping_from_stiffness, one 3x3", loop(damp1, n), n, "us"),
        ("damping_from_stiffness, one 3x3, check=False", loop(damp1_fast, n), n, "us"),
        ("damping_from_stiffness, one 3x3 with inertia", loop(damp1_mass, n), n, "us"),
        ("damping_from_stiffness, batch of 10000 (per matrix)", damp_batch, 10000, "us"),
        ("damping_from_stiffness, batch of 10000 (whole call)", damp_batch, 1, "ms"),
        (
            "stiffness_ellipsoid, batch of 10000 (whole call)",
            lambda: stiffness_ellipsoid(kb),
            1,
            "ms",
        ),
        (
            "drilling_stiffness_profile, 1000 samples",
            lambda: drilling_stiffness_profile(wheel, quat),
            1,
            "ms",
        ),
        ("StiffnessController.update, (3,) position and velocity", loop(update3, n), n, "us"),
        ("StiffnessController.update, scalar task coordinate", loop(update1, n), n, "us"),
        (
            "CollaborationTable.evaluate, 10000 samples (per sample)",
            lambda: table.evaluate(t, pos_t),
            10000,
            "us",
        ),
        ("AdaptiveOscillator.step", loop(lambda: osc.step(0.3, DT), n), n, "us"),
    ]
    rows = []
    for name, fn, per, unit in cases:
        med, best = timeit(fn, repeats, per)
        scale = 1e6 if unit == "us" else 1e3
        rows.append([name, f"{med * scale:.2f} {unit}", f"({best * scale:.2f})"])
    return format_table("Per-call cost", ["call", "median", "best"], rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--repeats", type=int, default=15)
    args = parser.parse_args()
    print(f"load average: {' '.join(f'{x:.2f}' for x in os.getloadavg())}\n")
    print(oscillator_table(args.seeds))
    print(cost_table(args.repeats))


if __name__ == "__main__":
    main()
