"""What a fit costs against the work it cannot avoid, both measured in the same run.

Run: ``.venv/bin/python bench/bench_fit_cost.py [--repeats 15]`` (about a minute).

1. ``PeriodicDMP(SPD(3)).fit`` on the 1000-sample drilling stiffness cycle of
   ``bench/common.py`` against one batched ``numpy.linalg.eigh`` of the same 1000 3x3
   matrices (target: the fit within 6x);
2. ``Skill().fit`` of a 60 s, 500 Hz pose recording (position + orientation, span finding
   included; :func:`rpdmp.testing.realistic_recording`, 33 cycles) against the work any fit of
   it needs: the phase estimate of the samples the fit keeps (``estimate_phase`` of the
   thinned position over the kept span) plus ``PeriodicDMP.fit`` of each channel's mean cycle
   (the Skill's own cycle, same grid; target: the Skill within 1.5x). For scale, also against
   the fit's own span finding (``Skill.find_span``: active range, period, phase, whole cycles)
   plus the same DMP fits: what the fit adds beyond finding the span; and ``find_span`` alone
   against the phase estimate and DMP fits (the share of the figure span finding takes).

The drilling samples have zero x-z and y-z entries, which makes their own eigendecomposition
about a third cheaper than that of full matrices: table 1 also gives the eigendecomposition of
1000 random full SPD matrices (seeded) for scale; the target is judged on the samples' own.

Times are process CPU time (``time.process_time``, so other load on a shared machine counts
less), the median and the best over ``--repeats`` runs; the runs of the two sides of each
ratio alternate. The SPD decompositions a fit remembers are forgotten before every run, so
each fit starts cold; table 1 also lists the batched eigendecompositions one cold fit computes
(counted in an untimed run).
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from common import drilling_stiffness_cycle, format_table, verdict

from rpdmp import PeriodicDMP, Skill
from rpdmp.manifolds import SPD
from rpdmp.manifolds.spd import clear_cache
from rpdmp.period import estimate_phase
from rpdmp.testing import realistic_recording

SPD_RATIO_TARGET = 6.0
SKILL_RATIO_TARGET = 1.5


def cpu(fn: Callable[[], object]) -> float:
    clear_cache()
    t0 = time.process_time()
    fn()
    return time.process_time() - t0


def alternate(
    a: Callable[[], object], b: Callable[[], object], repeats: int
) -> tuple[list[float], list[float]]:
    ta, tb = [], []
    a(), b()  # warm up (imports, first allocations)
    for _ in range(repeats):
        ta.append(cpu(a))
        tb.append(cpu(b))
    return ta, tb


def decompositions(fn: Callable[[], object]) -> list[int]:
    """Sizes of the batched eigendecompositions one cold run of ``fn`` computes (untimed)."""
    sizes: list[int] = []
    eigh = np.linalg.eigh

    def counting(a: np.ndarray) -> object:
        if a.ndim >= 3:
            sizes.append(int(np.prod(a.shape[:-2])))
        return eigh(a)

    clear_cache()
    np.linalg.eigh = counting  # type: ignore[assignment]
    try:
        fn()
    finally:
        np.linalg.eigh = eigh  # type: ignore[assignment]
    return sizes


def row(label: str, times: list[float]) -> list[str]:
    return [label, f"{statistics.median(times) * 1e3:.2f}", f"{min(times) * 1e3:.2f}"]


def spd_figure(repeats: int) -> str:
    cycle = drilling_stiffness_cycle(1000)
    samples = np.ascontiguousarray(cycle.samples)
    dmp = PeriodicDMP(SPD(3), 20, 48.0, 12.0)
    rng = np.random.default_rng(0)
    full = rng.standard_normal((1000, 3, 3))
    full = full @ np.swapaxes(full, -1, -2) + np.eye(3)
    t_fit, t_eigh = alternate(
        lambda: dmp.fit(samples, cycle.dt), lambda: np.linalg.eigh(samples), 3 * repeats
    )
    _, t_full = alternate(lambda: None, lambda: np.linalg.eigh(full), 3 * repeats)
    med = statistics.median(t_fit) / statistics.median(t_eigh)
    best = min(t_fit) / min(t_eigh)
    sizes = decompositions(lambda: dmp.fit(samples, cycle.dt))
    rows = [
        row("PeriodicDMP(SPD(3)).fit, 1000 samples", t_fit),
        row("numpy.linalg.eigh, 1000 3x3 matrices", t_eigh),
        row("numpy.linalg.eigh, 1000 random full SPD 3x3", t_full),
        ["ratio fit / eigh of the samples", f"{med:.2f}", f"{best:.2f}"],
        [
            "ratio fit / eigh of full matrices",
            f"{statistics.median(t_fit) / statistics.median(t_full):.2f}",
            f"{min(t_fit) / min(t_full):.2f}",
        ],
        [f"target <= {SPD_RATIO_TARGET:g}x (median)", "", verdict(med, SPD_RATIO_TARGET)],
        [
            "batched eigh in one cold fit (matrices each)",
            str(len(sizes)),
            " ".join(map(str, sizes)),
        ],
    ]
    return format_table(
        "1. SPD fit against one batched eigendecomposition (ms, CPU)", ["", "median", "best"], rows
    )


def skill_figure(repeats: int) -> str:
    rec = realistic_recording(33, seed=7, sample_rate=500.0)
    chans = {"position": rec.position, "orientation": rec.orientation}
    dur = float(rec.t[-1] - rec.t[0])
    skill = Skill().fit(rec.t, **chans)
    stride = int(skill.fit_report_["samples_thinned_by"])
    kept = slice(skill.span_.start, skill.span_.stop)  # the periodic part, thinned samples
    t_thin, p_thin = rec.t[::stride][kept], rec.position[::stride][kept]
    dt = float(skill.dt_)
    cycles = {name: np.asarray(c) for name, c in skill.cycle_.items()}
    manifolds = {name: d.manifold for name, d in skill.channels_.items()}

    def floor() -> None:
        estimate_phase(t_thin, p_thin)
        for name, c in cycles.items():
            PeriodicDMP(manifolds[name], skill.n_basis, skill.alpha_z, skill.beta_z).fit(c, dt)

    def with_span() -> None:
        Skill().find_span(rec.t, **chans)
        for name, c in cycles.items():
            PeriodicDMP(manifolds[name], skill.n_basis, skill.alpha_z, skill.beta_z).fit(c, dt)

    t_skill, t_floor = alternate(lambda: Skill().fit(rec.t, **chans), floor, repeats)
    _, t_span = alternate(lambda: None, with_span, repeats)
    _, t_find = alternate(lambda: None, lambda: Skill().find_span(rec.t, **chans), repeats)
    med = statistics.median(t_skill) / statistics.median(t_floor)
    best = min(t_skill) / min(t_floor)
    med_span = statistics.median(t_skill) / statistics.median(t_span)
    rows = [
        row(f"Skill().fit, {dur:.0f} s at 500 Hz ({rec.t.size} poses), span found", t_skill),
        row(
            f"estimate_phase ({t_thin.size} samples) + PeriodicDMP.fit x {len(cycles)} "
            f"({next(iter(cycles.values())).shape[0]}-sample mean cycle)",
            t_floor,
        ),
        ["ratio Skill / (phase + DMP fits)", f"{med:.2f}", f"{best:.2f}"],
        row("Skill().find_span (span finding, the fit's own) + the same DMP fits", t_span),
        [
            "ratio Skill / (span finding + DMP fits)",
            f"{med_span:.2f}",
            f"{min(t_skill) / min(t_span):.2f}",
        ],
        row("  of which Skill().find_span alone", t_find),
        [
            "  find_span / (phase + DMP fits)",
            f"{statistics.median(t_find) / statistics.median(t_floor):.2f}",
            f"{min(t_find) / min(t_floor):.2f}",
        ],
        [f"target <= {SKILL_RATIO_TARGET:g}x (median)", "", verdict(med, SKILL_RATIO_TARGET)],
    ]
    return format_table(
        "2. Skill fit against its phase estimate and DMP fits (ms, CPU)",
        ["", "median", "best"],
        rows,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    args = parser.parse_args()
    print(spd_figure(args.repeats))
    print(skill_figure(max(3, math.ceil(args.repeats / 2))))


if __name__ == "__main__":
    main()
