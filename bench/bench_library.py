"""Reproduction accuracy of rpdmp.PeriodicDMP on synthetic cycles.

Run: ``.venv/bin/python bench/bench_library.py`` (about a minute on 2 cores).

Prints one table per figure (paper gains alpha_z = 48, beta_z = 12; library default basis width
and integrator unless a column says otherwise), then the stiffness-unit invariance, the error
of cycle 1 / 2 / 10 / 100, and the basis-width comparison. Errors are over one period of the
rollout started at the first demonstrated sample: S^3 distance arccos|q1.q2| (or the rotation
angle where the figure asks for one), rotation angle for SO3, affine-invariant distance for SPD,
metres for positions. The "target" column is the issue's threshold.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from common import (
    Cycle,
    cycle_errors,
    drilling_stiffness_cycle,
    fmt,
    format_table,
    position_cycle,
    smooth_orientation_cycle,
    smooth_rotation_cycle,
    verdict,
    wide_orientation_cycle,
)

from rpdmp import PeriodicDMP
from rpdmp.baselines import CholeskySPDDMP, NormalizedQuaternionDMP
from rpdmp.manifolds import SPD, UnitQuaternion
from rpdmp.rotations import matrix_from_quaternion

ALPHA_Z = 48.0
BETA_Z = 12.0


@dataclass
class Figure:
    """One figure of the issue: a cycle and its targets keyed by (n_basis, transport)."""

    cycle: Cycle
    targets: dict[tuple[int, bool], float]
    note: str = ""


def rpdmp_model(
    cycle: Cycle,
    n_basis: int,
    *,
    transport: bool = False,
    regression: str = "lstsq",
    width: float | None = None,
    goal: Any = None,
) -> PeriodicDMP:
    model = PeriodicDMP(
        cycle.manifold,
        n_basis=n_basis,
        alpha_z=ALPHA_Z,
        beta_z=BETA_Z,
        width=width,
        regression=regression,
        transport=transport,
    )
    return model.fit(cycle.samples, cycle.dt, goal=goal)


def baseline_model(cycle: Cycle, n_basis: int, regression: str = "lstsq") -> Any | None:
    """The paper's baseline for the cycle's manifold (None where there is none)."""
    if isinstance(cycle.manifold, UnitQuaternion):
        return NormalizedQuaternionDMP(n_basis, ALPHA_Z, BETA_Z, regression=regression).fit(
            cycle.samples, cycle.dt
        )
    if isinstance(cycle.manifold, SPD):
        return CholeskySPDDMP(
            cycle.manifold.m, n_basis, ALPHA_Z, BETA_Z, regression=regression
        ).fit(cycle.samples, cycle.dt)
    return None


def errors(model: Any, cycle: Cycle, n_cycles: int = 2) -> np.ndarray:
    """Per-sample error [n_cycles, T]; NaN where the rollout failed (logged in the table)."""
    try:
        with np.errstate(all="ignore"):
            return cycle_errors(model, cycle, n_cycles)
    except (ValueError, np.linalg.LinAlgError):
        return np.full((n_cycles, cycle.samples.shape[0]), math.nan)


def figure_table(fig: Figure) -> str:
    c = fig.cycle
    header = ["model", "N", "regression", "transport", "mean", "max", "mean cycle 2", "target", ""]
    rows: list[list[str]] = []
    for n_basis in (20, 50):
        for regression in ("lstsq", "lwr"):
            for transport in (False, True):
                e = errors(rpdmp_model(c, n_basis, transport=transport, regression=regression), c)
                target = fig.targets.get((n_basis, transport)) if regression == "lstsq" else None
                mean = float(e[0].mean())
                rows.append(
                    [
                        "R-pDMP",
                        str(n_basis),
                        regression,
                        "yes" if transport else "no",
                        fmt(mean),
                        fmt(float(e[0].max())),
                        fmt(float(e[1].mean())),
                        "-" if target is None else f"<= {target:g}",
                        verdict(mean, target),
                    ]
                )
        for regression in ("lstsq", "lwr"):
            base = baseline_model(c, n_basis, regression)
            if base is None:
                continue
            e = errors(base, c)
            name = type(base).__name__
            rows.append(
                [
                    f"{name} (violation {fmt(base.violation_)})",
                    str(n_basis),
                    regression,
                    "-",
                    fmt(float(e[0].mean())),
                    fmt(float(e[0].max())),
                    fmt(float(e[1].mean())),
                    "-",
                    "-",
                ]
            )
    title = f"Figure: {c.name}, {c.samples.shape[0]} samples, error = {c.error_name}"
    out = format_table(title, header, rows)
    return out + (f"note: {fig.note}\n" if fig.note else "")


def wide_so3_table() -> str:
    """The 0.9 pi cycle as rotation matrices: the SO(3) Frechet mean vs the S^3 mean as goal."""
    cq = wide_orientation_cycle()
    cr = wide_orientation_cycle(as_matrix=True)
    goal_s3 = matrix_from_quaternion(UnitQuaternion().mean(cq.samples))
    goal_so3 = cr.manifold.mean(cr.samples)
    header = ["goal", "N", "angle goal->I", "max angle demo->goal", "mean", "max", "target", ""]
    rows = []
    for label, goal in (("SO(3) Frechet mean (default)", None), ("S^3 mean (goal=)", goal_s3)):
        g = goal_so3 if goal is None else goal
        reach = float(np.max(cr.metric(np.broadcast_to(g, cr.samples.shape), cr.samples)))
        for n_basis in (20, 50):
            e = errors(rpdmp_model(cr, n_basis, goal=goal), cr)
            target = 0.002 if n_basis == 50 else None
            rows.append(
                [
                    label,
                    str(n_basis),
                    f"{float(cr.metric(g, np.eye(3))):.3f}",
                    f"{reach / math.pi:.3f} pi",
                    fmt(float(e[0].mean())),
                    fmt(float(e[0].max())),
                    "-" if target is None else f"<= {target:g}",
                    verdict(float(e[0].mean()), target),
                ]
            )
    return format_table(
        "Figure: wide orientation 0.9 pi as rotation matrices (SO3), error = rotation angle (rad)",
        header,
        rows,
    )


def scale_table() -> str:
    """Drilling profile with every stiffness multiplied by 1e-3, 1, 1e3 (unit independence)."""
    base = drilling_stiffness_cycle()
    header = ["model", "N", "transport", "x1e-3", "x1", "x1e3", "max |ratio - 1|", "target", ""]
    rows = []
    configs: list[tuple[str, int, bool]] = [
        ("R-pDMP", 20, False),
        ("R-pDMP", 50, False),
        ("R-pDMP", 50, True),
        ("CholeskySPDDMP", 20, False),
    ]
    for name, n_basis, transport in configs:
        means = []
        for scale in (1e-3, 1.0, 1e3):
            c = Cycle(base.name, base.manifold, base.samples * scale, base.dt, base.unit)
            if name == "R-pDMP":
                model: Any = rpdmp_model(c, n_basis, transport=transport)
            else:
                model = baseline_model(c, n_basis)
            means.append(float(errors(model, c)[0].mean()))
        dev = max(abs(means[0] / means[1] - 1.0), abs(means[2] / means[1] - 1.0))
        target = 0.1 if name == "R-pDMP" else None
        rows.append(
            [
                name,
                str(n_basis),
                "yes" if transport else "no",
                *(fmt(m) for m in means),
                fmt(dev),
                "-" if target is None else "<= 0.1",
                verdict(dev, target),
            ]
        )
    return format_table(
        "Drilling stiffness: mean affine-invariant error when every stiffness is scaled",
        header,
        rows,
    )


def cycles_table(quick: bool) -> str:
    """Error of cycle 1, 2, 10, 100 of one long rollout (must not grow)."""
    n_cycles = 10 if quick else 100
    header = ["cycle", "N", "cycle 1", "cycle 2", "cycle 10", f"cycle {n_cycles}", "target", ""]
    rows = []
    cases: list[tuple[Cycle, int]] = [
        (smooth_orientation_cycle(), 20),
        (smooth_rotation_cycle(), 20),
        (wide_orientation_cycle(), 20),
        (wide_orientation_cycle(), 50),
        (drilling_stiffness_cycle(), 20),
        (position_cycle(), 20),
    ]
    for c, n_basis in cases:
        e = errors(rpdmp_model(c, n_basis), c, n_cycles).mean(axis=1)
        # the test: cycle 100 no larger than cycle 2, within 10 % (plus rounding floor)
        ok = e[-1] <= 1.1 * e[1] + 1e-12
        rows.append(
            [
                c.name,
                str(n_basis),
                fmt(float(e[0])),
                fmt(float(e[1])),
                fmt(float(e[9])),
                fmt(float(e[-1])),
                f"c{n_cycles} <= 1.1 c2",
                "PASS" if ok else "FAIL",
            ]
        )
    return format_table(
        f"Long rollouts: mean error of cycle k (N basis, lstsq, no transport, {n_cycles} cycles)",
        header,
        rows,
    )


def width_table() -> str:
    """Mean error against the basis width h = factor * N (library default factor 1.0)."""
    factors = (0.25, 0.5, 1.0, 1.5, 2.5)
    header = ["cycle", "N", "regression", *(f"h={f:g}N" for f in factors)]
    rows = []
    for c in (
        smooth_orientation_cycle(),
        smooth_rotation_cycle(),
        drilling_stiffness_cycle(),
        position_cycle(),
    ):
        for n_basis in (20, 50):
            for regression in ("lstsq", "lwr"):
                cells = []
                for f in factors:
                    model = rpdmp_model(c, n_basis, regression=regression, width=f * n_basis)
                    cells.append(fmt(float(errors(model, c, 1)[0].mean())))
                rows.append([c.name, str(n_basis), regression, *cells])
    return format_table(
        "Basis width: mean error over one period (the paper uses h = 2.5 N with lwr)",
        header,
        rows,
    )


def figures() -> list[Figure]:
    return [
        Figure(smooth_orientation_cycle(), {(20, False): 1e-3, (50, False): 2e-4}),
        Figure(smooth_rotation_cycle(), {(20, False): 2e-3}),
        Figure(
            wide_orientation_cycle(),
            {(50, False): 2e-3},
            "samples reach 0.9 pi rad of rotation from their Frechet mean (the identity)",
        ),
        Figure(
            drilling_stiffness_cycle(),
            {(20, False): 5e-3, (50, False): 5e-3, (50, True): 2e-3},
            "eigenvalues 300..3000 N/m (rpdmp.impedance.drilling_stiffness_profile)",
        ),
        Figure(position_cycle(), {(20, False): 2e-4}),
    ]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="10 instead of 100 cycles")
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    np.seterr(all="ignore")
    print(f"alpha_z = {ALPHA_Z:g}, beta_z = {BETA_Z:g}, library default width h = 1.0 N\n")
    for fig in figures():
        print(figure_table(fig))
    print(wide_so3_table())
    print(scale_table())
    print(cycles_table(args.quick))
    print(width_table())
    print(f"total time {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
