"""The mean cycle of a demonstration: one regression over every sample of its whole cycles.

Each channel's chart coordinates are modelled as a Fourier series of the phase (the cycle) plus
a slow polynomial drift of the mean (a nuisance, left out of the cycle). Fitting all cycles at
once averages the noise away; one factorisation of the normal equations serves every channel.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ._checks import TWO_PI
from .manifolds.base import Array, Manifold


def fourier_rows(phase: Array, n_harmonics: int) -> Array:
    """Rows ``1, cos(k phi), sin(k phi)`` for k = 1 .. n_harmonics, shape (1 + 2 K, n)."""
    phase = np.asarray(phase, dtype=float)
    out = np.empty((1 + 2 * n_harmonics, phase.size))
    out[0] = 1.0
    if n_harmonics:
        # e^{ik phi} as powers of e^{i phi}: one sine and cosine per sample instead of one per
        # harmonic (the product's rounding grows like k eps, negligible for a few hundred)
        z = np.exp(1j * phase)
        power = z
        for k in range(n_harmonics):
            if k:
                power = power * z
            out[1 + k] = power.real
            out[1 + n_harmonics + k] = power.imag
    return out


def fourier_design(phase: Array, n_harmonics: int) -> Array:
    """Columns ``1, cos(k phi), sin(k phi)`` for k = 1 .. n_harmonics (a view of
    :func:`fourier_rows`: rows are written along the samples, several times faster)."""
    return np.asarray(fourier_rows(phase, n_harmonics).T)


def drift_design(s: Array, degree: int) -> Array:
    """Centred powers of ``s`` in [-1, 1] (zero mean over a uniform window)."""
    cols = [s**d - (0.0 if d % 2 else 1.0 / (d + 1)) for d in range(1, degree + 1)]
    return np.stack(cols, axis=1) if cols else np.zeros((s.size, 0))


@dataclass
class MeanCycle:
    """One channel's fitted mean cycle.

    ``grid`` holds the cycle on the uniform phase grid; ``at_phase`` the model (cycle plus
    drift) at every used sample; ``dist`` each used sample's distance to it; ``per_cycle`` the
    RMS of ``dist`` per cycle.
    """

    grid: Array
    at_phase: Array
    dist: Array
    per_cycle: Array


class CycleRegression:
    """The design of the mean-cycle regression for one set of sample phases.

    Parameters
    ----------
    phase : (n,) unwrapped phase of each used sample (rad, 0 at the first cycle's start)
    n_cycles : whole cycles the samples cover
    grid_n : points of the uniform phase grid the cycle is sampled on
    n_harmonics : Fourier harmonics of the cycle
    drift_degree : degree of the polynomial drift of the mean; with ``groups``, one degree
        per group (or one for all)
    groups : (n,) index of the recording each sample comes from (0, 1, ...): each recording
        drifts on its own (its own polynomial over its own samples); default one recording
    cycle_id : (n,) index of the cycle each sample belongs to (0 .. n_cycles - 1); default
        from ``phase``
    """

    def __init__(
        self,
        phase: Array,
        n_cycles: int,
        grid_n: int,
        n_harmonics: int,
        drift_degree: int | Sequence[int],
        *,
        groups: Array | None = None,
        cycle_id: Array | None = None,
    ) -> None:
        self.phase = phase
        self.n_cycles = n_cycles
        fourier = fourier_rows(phase, n_harmonics)
        group = np.zeros(phase.size, dtype=int) if groups is None else np.asarray(groups, dtype=int)
        n_groups = int(group.max()) + 1 if group.size else 1
        degrees = (
            [int(drift_degree)] * n_groups
            if isinstance(drift_degree, (int, np.integer))
            else [int(d) for d in drift_degree]
        )
        # the design is held as rows (one per column, along the samples): built and multiplied
        # without strided copies
        blocks = [fourier]
        for g in range(n_groups):
            rows = np.flatnonzero(group == g)
            block = np.zeros((degrees[g], phase.size))
            block[:, rows] = drift_design(np.linspace(-1.0, 1.0, rows.size), degrees[g]).T
            blocks.append(block)
        full = np.concatenate(blocks, axis=0)
        nf = fourier.shape[0]
        self.full = full.T
        self.design, self.drift = self.full[:, :nf], self.full[:, nf:]
        self.grid_phase = TWO_PI * np.arange(grid_n) / grid_n
        self.grid_design = fourier_design(self.grid_phase, n_harmonics)
        if cycle_id is None:
            cycle_id = np.floor(phase / TWO_PI + 1e-9).astype(int)
        self.cycle_id = np.clip(np.asarray(cycle_id, dtype=int), 0, max(n_cycles - 1, 0))
        # the Fourier and drift columns are near-orthogonal: the normal equations are well
        # conditioned
        gram = full @ full.T
        gram[np.diag_indices_from(gram)] += 1e-12 * np.trace(gram) / gram.shape[0]
        self._chol = np.linalg.cholesky(gram)

    def solve(self, rhs: Array) -> Array:
        y1 = np.linalg.solve(self._chol, self.full.T @ rhs)
        return np.asarray(np.linalg.solve(self._chol.T, y1))

    def fit(self, m: Manifold, points: Array, coords: Array, mean: Array) -> MeanCycle:
        """The mean cycle of one channel: ``points`` and their chart ``coords`` about ``mean``."""
        coef = self.solve(coords)
        nf = self.design.shape[1]
        grid = m.exp_coords(self.grid_design @ coef[:nf], mean)
        at_phase = m.exp_coords(self.design @ coef[:nf] + self.drift @ coef[nf:], mean)
        dist = m.dist(points, at_phase)
        n = self.n_cycles
        per_cycle = np.sqrt(
            np.bincount(self.cycle_id, weights=dist**2, minlength=n)
            / np.maximum(np.bincount(self.cycle_id, minlength=n), 1)
        )
        return MeanCycle(grid, at_phase, dist, per_cycle)
