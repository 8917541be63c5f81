"""The SPD manifold remembers the decompositions a fit repeats: never a stale one."""

from __future__ import annotations

import numpy as np

from rpdmp import PeriodicDMP
from rpdmp.manifolds import SPD
from rpdmp.manifolds.spd import clear_cache, eigh


def spd_samples(n: int, seed: int) -> np.ndarray:
    a = np.random.default_rng(seed).standard_normal((n, 3, 3))
    return a @ np.swapaxes(a, -1, -2) + 0.5 * np.eye(3)


def test_a_remembered_decomposition_is_the_fresh_one_and_read_only() -> None:
    clear_cache()
    s = spd_samples(200, 0)
    lam, vec = eigh(s, remember=True)
    again = eigh(s.copy(), remember=True)  # equal content, another array: the same answer
    assert again[0] is lam and again[1] is vec
    fresh = np.linalg.eigh(s)
    np.testing.assert_array_equal(lam, fresh[0])
    np.testing.assert_array_equal(vec, fresh[1])
    assert not lam.flags.writeable and not vec.flags.writeable


def test_a_changed_array_is_decomposed_again() -> None:
    clear_cache()
    s = spd_samples(200, 1)
    lam, _ = eigh(s, remember=True)
    s[5] *= 2.0  # same object, new content
    lam2, _ = eigh(s, remember=True)
    np.testing.assert_allclose(lam2[5], 2.0 * lam[5], rtol=1e-12)
    np.testing.assert_array_equal(lam2[:5], lam[:5])


def test_fits_of_different_cycles_in_turn_match_fits_from_cold() -> None:
    t = 2.0 * np.pi * np.arange(400) / 400
    base = SPD(3)
    cycles = []
    for k in (1.0, 2.0):
        d = np.zeros((t.size, 3, 3))
        d[:, 0, 0], d[:, 1, 1], d[:, 2, 2] = 300 + 100 * k * np.sin(t), 500.0, 800 + 50 * np.cos(t)
        d[:, 0, 1] = d[:, 1, 0] = 40 * np.sin(2 * t)
        cycles.append(d)
    warm = [PeriodicDMP(base, 15).fit(c, 0.002).rollout(400) for c in cycles * 2]
    cold = []
    for c in cycles:
        clear_cache()
        cold.append(PeriodicDMP(SPD(3), 15).fit(c, 0.002).rollout(400))
    for i, out in enumerate(warm):
        np.testing.assert_array_equal(out, cold[i % 2])
