"""The public CC0 data in ../shared/data: R-LASA orientation and SPD shapes, the letter-C profile.

Each discrete motion is made periodic the paper's way (the motion followed by its reverse) and
reproduced by R-pDMP at the paper's gains. Thresholds are about 3x the errors measured by
bench/bench_datasets.py, so a regression fails loudly while rounding does not.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import scipy.io as sio

from rpdmp import PeriodicDMP
from rpdmp.manifolds import SPD, UnitQuaternion

DATA = Path(
    os.environ.get("RPDMP_SHARED_DATA", Path(__file__).resolve().parents[2] / "shared" / "data")
)
GAINS = {"alpha_z": 48.0, "beta_z": 12.0}


def load(path: Path) -> dict[str, Any]:
    if not path.is_file():
        pytest.fail(f"{path}: the shared data set is missing (set RPDMP_SHARED_DATA)")
    return dict(sio.loadmat(str(path), squeeze_me=True, struct_as_record=False))


def mirrored(x: np.ndarray) -> np.ndarray:
    return np.concatenate([x, x[::-1]], axis=0)


@pytest.mark.parametrize("shape", ["Angle", "Sshape", "Snake"])
def test_rlasa_orientation_shape_is_reproduced(shape: str) -> None:
    d = load(DATA / "r-lasa" / "uq" / f"{shape}_UQ.mat")["demoUQ"][0]
    q = np.asarray(d.quat, dtype=float).T
    q = mirrored(q / np.linalg.norm(q, axis=1, keepdims=True))
    m = UnitQuaternion()
    out = PeriodicDMP(m, n_basis=50, **GAINS).fit(q, float(d.dt)).rollout(len(q))
    err = m.dist(out, q)
    assert float(err.mean()) < 2e-3, f"{shape}: mean S^3 distance {err.mean():.3g}"
    np.testing.assert_allclose(np.linalg.norm(out, axis=1), 1.0, atol=1e-12)


@pytest.mark.parametrize("shape", ["CShape", "Leaf_2"])
def test_rlasa_spd_shape_is_reproduced(shape: str) -> None:
    d = load(DATA / "r-lasa" / "spd" / f"{shape}_SPD.mat")["demoSPD"][0]
    s = np.moveaxis(np.asarray(d.spd, dtype=float), -1, 0)
    s = mirrored(0.5 * (s + np.swapaxes(s, -1, -2)))
    m = SPD(2)
    out = PeriodicDMP(m, n_basis=50, **GAINS).fit(s, float(d.dt)).rollout(len(s))
    err = m.dist(out, s)
    assert float(err.mean()) < 2e-3, f"{shape}: mean affine-invariant distance {err.mean():.3g}"
    assert np.all(np.linalg.eigvalsh(out) > 0)


def test_letter_c_profile_is_reproduced() -> None:
    d = load(DATA / "letter-c" / "man_gmrC.mat")
    mu = np.array([np.asarray(g.mu, dtype=float)[:3] for g in d["man_gmr"]])
    upper = np.zeros((len(mu), 2, 2))
    upper[:, 0, 0], upper[:, 0, 1], upper[:, 1, 1] = mu[:, 0], mu[:, 1], mu[:, 2]
    s = np.swapaxes(upper, -1, -2) @ upper
    s = mirrored(0.5 * (s + np.swapaxes(s, -1, -2)))
    m = SPD(2)
    out = PeriodicDMP(m, n_basis=50, **GAINS).fit(s, float(d["modelKin"].dt)).rollout(len(s))
    err = m.dist(out, s)
    assert float(err.mean()) < 1.5e-2, f"letter C: mean affine-invariant distance {err.mean():.3g}"
