"""Cycles that turn a full revolution have no mean orientation: they are refused clearly."""

from __future__ import annotations

import numpy as np
import pytest

from rpdmp import PeriodicDMP
from rpdmp.manifolds import SO3, UnitQuaternion
from rpdmp.testing import matrix_from_quaternion


def full_turn(n: int = 400) -> np.ndarray:
    phase = 2.0 * np.pi * np.arange(n) / n
    q = np.stack([np.cos(phase / 2), 0.05 * np.sin(phase), 0 * phase, np.sin(phase / 2)], axis=1)
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def test_quaternion_cycle_of_a_full_turn_is_refused() -> None:
    with pytest.raises(ValueError, match=r"^samples: the orientation turns a full revolution"):
        PeriodicDMP(UnitQuaternion()).fit(full_turn(), 0.002)


def test_rotation_matrix_cycle_of_a_full_turn_is_refused() -> None:
    with pytest.raises(ValueError, match=r"^samples: the rotation reaches 3\.1\d\d rad"):
        PeriodicDMP(SO3()).fit(matrix_from_quaternion(full_turn()), 0.002)


def test_half_turn_swing_is_still_accepted() -> None:
    phase = 2.0 * np.pi * np.arange(400) / 400
    angle = 0.45 * np.pi * np.sin(phase)  # +-81 degrees about z
    q = np.stack([np.cos(angle / 2), 0 * angle, 0 * angle, np.sin(angle / 2)], axis=1)
    out = PeriodicDMP(SO3(), n_basis=30).fit(matrix_from_quaternion(q), 0.002).rollout(400)
    assert float(np.mean(SO3().dist(out, matrix_from_quaternion(q)))) < 1e-3
