"""Reproduction of the public data sets: R-LASA orientation and SPD shapes and the letter C.

Run: ``.venv/bin/python bench/bench_datasets.py [--demo 0] [--n-basis 20 50]`` (about a
minute on 2 cores). Data from ``$RPDMP_SHARED_DATA`` (default ``<repo>/../shared/data``).

Every shape is a discrete motion made periodic the paper's way (the demonstration followed by
its reverse: 2000 samples for R-LASA, 200 for the letter C). For each shape the table gives the
mean and max error over one period of R-pDMP, of R-pDMP with parallel transport, and of the
paper's baseline (four normalised classical pDMPs for quaternions, classical pDMPs on the
Cholesky factor for SPD), and the baseline's constraint violation before its correction:
``max | |q| - 1 |`` for quaternions, ``max(0, -min L_ii) / min G_ii`` for the Cholesky factor
(0: no diagonal entry of the reproduced factor crossed zero) with the smallest reproduced
diagonal entry beside it. Errors: S^3 distance arccos|q1.q2|; affine-invariant distance.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from common import (
    Cycle,
    cycle_errors,
    fmt,
    format_table,
    load_letter_c,
    load_rlasa_spd,
    load_rlasa_uq,
    rlasa_shapes,
    shared_data_dir,
)

from rpdmp import PeriodicDMP
from rpdmp.baselines import CholeskySPDDMP, NormalizedQuaternionDMP
from rpdmp.manifolds import SPD

ALPHA_Z = 48.0
BETA_Z = 12.0
COLUMNS = ["R-pDMP mean", "max", "transport mean", "max", "baseline mean", "max"]


def _errors(model: Any, cycle: Cycle) -> tuple[float, float]:
    try:
        with np.errstate(all="ignore"):
            e = cycle_errors(model, cycle, 1)[0]
    except (ValueError, np.linalg.LinAlgError):
        return math.nan, math.nan
    return float(e.mean()), float(e.max())


def evaluate(cycle: Cycle, n_basis: int) -> list[float]:
    """[mean, max] x (R-pDMP, transport, baseline), then the violation (and min diagonal)."""
    out: list[float] = []
    for transport in (False, True):
        model = PeriodicDMP(
            cycle.manifold, n_basis=n_basis, alpha_z=ALPHA_Z, beta_z=BETA_Z, transport=transport
        ).fit(cycle.samples, cycle.dt)
        out.extend(_errors(model, cycle))
    base: NormalizedQuaternionDMP | CholeskySPDDMP
    if isinstance(cycle.manifold, SPD):
        base = CholeskySPDDMP(cycle.manifold.m, n_basis, ALPHA_Z, BETA_Z)
    else:
        base = NormalizedQuaternionDMP(n_basis, ALPHA_Z, BETA_Z)
    base.fit(cycle.samples, cycle.dt)
    out.extend(_errors(base, cycle))
    out.append(base.violation_)
    if isinstance(base, CholeskySPDDMP):
        out.append(base.min_diagonal_)
    return out


def dataset_table(title: str, cycles: list[Cycle], n_basis: int) -> str:
    spd = isinstance(cycles[0].manifold, SPD)
    extra = ["violation", "min L_ii"] if spd else ["violation"]
    header = ["shape", *COLUMNS, *extra]
    values = [evaluate(c, n_basis) for c in cycles]
    rows = [[c.name, *(fmt(v) for v in vals)] for c, vals in zip(cycles, values, strict=True)]
    arr = np.array(values)
    rows.append(["MEAN over shapes", *(fmt(float(v)) for v in np.nanmean(arr, axis=0))])
    if len(cycles) > 1:
        wins = int(np.sum(arr[:, 0] < arr[:, 4]))
        rows.append(
            [f"R-pDMP better than baseline: {wins}/{len(cycles)} shapes"] + [""] * (len(header) - 1)
        )
    return format_table(
        f"{title} (N = {n_basis}, alpha_z = {ALPHA_Z:g}, beta_z = {BETA_Z:g})", header, rows
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--demo", type=int, default=0, help="demonstration index 0..3")
    parser.add_argument("--n-basis", type=int, nargs="+", default=[20, 50])
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    print(f"data: {shared_data_dir()}, demonstration {args.demo}, mirrored to make it periodic\n")
    uq = [load_rlasa_uq(s, args.demo) for s in rlasa_shapes("uq")]
    spd = [load_rlasa_spd(s, args.demo) for s in rlasa_shapes("spd")]
    letter_c = [load_letter_c()]
    for n_basis in args.n_basis:
        print(dataset_table("R-LASA orientation (UQ), S^3 distance", uq, n_basis))
        print(dataset_table("R-LASA SPD (2x2), affine-invariant distance", spd, n_basis))
        print(dataset_table("Letter C SPD (2x2), affine-invariant distance", letter_c, n_basis))
    print(f"total time {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
