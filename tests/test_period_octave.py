"""Octave errors: neither half nor twice the period."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rpdmp import Skill, estimate_period


@pytest.mark.parametrize("noise", [0.0, 5e-4])
def test_a_clean_cycle_is_not_taken_for_two(noise: float) -> None:
    # A noise-free signal repeats exactly at every multiple of its period: the first dip of
    # the difference function is already the period and must not be doubled.
    rng = np.random.default_rng(4)
    t = np.arange(30000) / 500.0  # a minute at 500 Hz
    w = 2 * math.pi / 1.25
    p = np.c_[0.5 + 0.1 * np.cos(w * t), 0.1 * np.sin(w * t), 0.4 + 0.03 * np.sin(2 * w * t)]
    p = p + noise * rng.standard_normal(p.shape)
    a = 0.4 * np.sin(w * t)
    q = np.c_[np.cos(a / 2), 0 * t, 0 * t, np.sin(a / 2)]
    assert estimate_period(t, p) == pytest.approx(1.25, rel=1e-3)
    skill = Skill(n_basis=20).fit(t, position=p, orientation=q)
    assert skill.period_ == pytest.approx(1.25, rel=1e-3)
    assert skill.n_cycles_ >= 15
