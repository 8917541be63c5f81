"""The fast paths compute the same numbers as the plain numpy they replace (bit for bit)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rpdmp import PeriodicDMP
from rpdmp.dmp import basis
from rpdmp.dmp.periodic import integrate_step
from rpdmp.manifolds import Euclidean, Manifold, UnitQuaternion
from rpdmp.period import (
    _interp_samples,
    _lag_difference_rows,
    _normalised_difference,
    _row_nanmedian,
)
from rpdmp.rotations import row_norm
from rpdmp.testing import position_cycle, smooth_quaternion_cycle


@pytest.mark.parametrize("shape", [(4,), (7, 3), (5, 4), (2, 6, 4), (1000, 3)])
def test_row_norm_is_numpys_norm(shape: tuple[int, ...]) -> None:
    rng = np.random.default_rng(3)
    x = rng.standard_normal(shape) * rng.uniform(1e-3, 1e3)
    assert np.array_equal(row_norm(x), np.linalg.norm(x, axis=-1))
    assert np.array_equal(row_norm(x, keepdims=True), np.linalg.norm(x, axis=-1, keepdims=True))


def test_interpolating_every_channel_at_once_is_numpys_interp() -> None:
    rng = np.random.default_rng(4)
    for n in (1, 2, 3, 50, 400):
        a, b = rng.standard_normal((n, 6)) * 100.0, rng.standard_normal((n, 2))
        pos = np.concatenate(
            [rng.uniform(-0.5, n - 0.5, 200), np.arange(n, dtype=float), [0.0, n - 1.0]]
        )
        ia, ib = _interp_samples(pos, (a, b))
        idx = np.arange(n, dtype=float)
        for got, x in ((ia, a), (ib, b)):
            ref = np.stack([np.interp(pos, idx, x[:, c]) for c in range(x.shape[1])], axis=1)
            assert np.array_equal(got, ref)


def test_row_median_is_numpys_nanmedian() -> None:
    rng = np.random.default_rng(5)
    for k in (1, 2, 7, 40):
        a = np.round(rng.standard_normal((k, 6)), 1)  # ties too
        a[rng.random((k, 6)) < 0.4] = np.nan
        a[:, 0] = np.where(np.isnan(a).all(axis=1), 1.0, a[:, 0])
        assert np.array_equal(_row_nanmedian(a), np.nanmedian(a, axis=1))


@pytest.mark.parametrize("width", [1, 3, 6, 7])
def test_the_lag_difference_on_rows_is_the_one_on_columns(width: int) -> None:
    rng = np.random.default_rng(6)
    x = rng.standard_normal((900, width)) * 50.0
    spread = float(np.sum(np.var(x, axis=0)))
    rows = np.ascontiguousarray(x.T)
    for lag in (0, 1, 7, 133, 898, 899):
        assert _lag_difference_rows(rows, lag, spread) == _normalised_difference(x, lag, spread)


def _reference_rollout(dmp: PeriodicDMP, n_steps: int) -> np.ndarray:
    """The rollout as one numpy step after another (no transport)."""
    h = dmp.dt_ * dmp.omega_
    phases = (h * np.arange(n_steps)) % (2.0 * math.pi)
    forcing = basis.features(phases, dmp.centers, dmp.width) @ dmp.weights_
    y, z = dmp.y0_.copy(), dmp.z0_.copy()
    out = []
    for k in range(n_steps):
        out.append(y)
        y, z, _, _ = integrate_step(
            dmp.manifold, y, z, forcing[k], dmp.goal_, h, dmp.alpha_z, dmp.beta_z, False
        )
    return np.array(out)


@pytest.mark.parametrize(
    ("manifold", "samples"),
    [
        (Euclidean(3), position_cycle(300)),
        (UnitQuaternion(), smooth_quaternion_cycle(300)),
    ],
    ids=["R3", "S3"],
)
def test_a_rollout_on_floats_is_the_step_by_step_integration(
    manifold: Manifold, samples: np.ndarray
) -> None:
    assert manifold.float_steps
    dmp = PeriodicDMP(manifold, 20).fit(samples, 0.01)
    assert np.array_equal(dmp.rollout(700), _reference_rollout(dmp, 700))
