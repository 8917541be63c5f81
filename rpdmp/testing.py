"""Assertions and synthetic cycles for testing code that uses rpdmp (numpy only).

In the style of ``pytransform3d``'s ``assert_*`` helpers: each assertion raises
``AssertionError`` with a message that says which element failed and by how much. The
comparison helpers know the geometry (``q`` and ``-q`` are the same rotation). The cycle
generators return exactly one period of a smooth periodic signal, sampled without repeating the
first sample at the end (sample 0 follows sample ``n - 1``), as :meth:`rpdmp.PeriodicDMP.fit`
expects.

Quaternions are ``[..., 4]`` in w, x, y, z order; rotation matrices ``[..., 3, 3]``; SPD
matrices ``[..., m, m]``. These helpers are implemented independently of
:mod:`rpdmp.manifolds` so that tests can use them as references.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .rotations import quaternion_multiply

Array = NDArray[np.float64]

__all__ = [
    "Recording",
    "assert_quaternion_equal",
    "assert_rotation_matrix",
    "assert_spd",
    "assert_unit_quaternion",
    "drilling_stiffness_cycle",
    "matrix_from_quaternion",
    "position_cycle",
    "quaternion_distance",
    "quaternion_from_rotvec",
    "real_like_options",
    "realistic_recording",
    "rotation_angle",
    "rotation_matrix_cycle",
    "smooth_quaternion_cycle",
    "spd_distance",
]


# ---------------------------------------------------------------------- conversions
def quaternion_from_rotvec(rotvec: ArrayLike) -> Array:
    """Unit quaternions ``[..., 4]`` (w, x, y, z) of rotation vectors ``[..., 3]`` (radians)."""
    r = np.asarray(rotvec, dtype=float)
    angle = np.linalg.norm(r, axis=-1, keepdims=True)
    half = 0.5 * angle
    # sin(a/2)/a, with its series below 1e-4 (error < 1e-18 there)
    small = angle < 1e-4
    safe = np.where(small, 1.0, angle)
    k = np.where(small, 0.5 - angle**2 / 48.0, np.sin(half) / safe)
    return np.concatenate([np.cos(half), k * r], axis=-1)


def matrix_from_quaternion(q: ArrayLike) -> Array:
    """Rotation matrices ``[..., 3, 3]`` of unit quaternions ``[..., 4]`` (w, x, y, z)."""
    a = np.asarray(q, dtype=float)
    w, x, y, z = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    rows = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ]
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


# ---------------------------------------------------------------------- distances
def quaternion_distance(q1: ArrayLike, q2: ArrayLike) -> Array:
    """``arccos |q1 . q2|`` (half the rotation angle between them), accurate near 0 and pi/2."""
    a = np.asarray(q1, dtype=float)
    b = np.asarray(q2, dtype=float)
    sign = np.where(np.sum(a * b, axis=-1, keepdims=True) < 0, -1.0, 1.0)
    b = b * sign
    return 2.0 * np.arctan2(np.linalg.norm(a - b, axis=-1), np.linalg.norm(a + b, axis=-1))


def rotation_angle(r1: ArrayLike, r2: ArrayLike) -> Array:
    """Angle in [0, pi] of the rotation ``r1^T r2`` between rotation matrices ``[..., 3, 3]``."""
    m = np.swapaxes(np.asarray(r1, dtype=float), -1, -2) @ np.asarray(r2, dtype=float)
    anti = 0.5 * np.stack(
        [m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]],
        axis=-1,
    )
    cos = 0.5 * (np.trace(m, axis1=-2, axis2=-1) - 1.0)
    return np.arctan2(np.linalg.norm(anti, axis=-1), cos)


def spd_distance(a: ArrayLike, b: ArrayLike) -> Array:
    """Affine-invariant distance ``|| logm(A^-1/2 B A^-1/2) ||_F`` (computed via Cholesky)."""
    sa = np.asarray(a, dtype=float)
    sb = np.asarray(b, dtype=float)
    low = np.linalg.cholesky(sa)
    x = np.linalg.solve(low, sb)
    m = np.linalg.solve(low, np.swapaxes(x, -1, -2))
    lam = np.linalg.eigvalsh(0.5 * (m + np.swapaxes(m, -1, -2)))
    return np.sqrt(np.sum(np.log(lam) ** 2, axis=-1))


# ---------------------------------------------------------------------- assertions
def assert_unit_quaternion(q: ArrayLike, atol: float = 1e-12) -> None:
    """Assert that every quaternion in ``q`` ``[..., 4]`` has norm 1 within ``atol``."""
    a = np.asarray(q, dtype=float)
    if a.shape[-1:] != (4,):
        raise AssertionError(f"expected quaternions of shape (..., 4), got {a.shape}")
    dev = np.abs(np.linalg.norm(a, axis=-1) - 1.0)
    if not np.all(np.isfinite(a)) or (dev.size and float(dev.max()) > atol):
        i = np.unravel_index(int(np.nanargmax(dev)), dev.shape) if dev.size else ()
        raise AssertionError(f"quaternion {i} is not unit: | |q| - 1 | = {dev[i]:.3g} > {atol:g}")


def assert_quaternion_equal(
    actual: ArrayLike, desired: ArrayLike, atol: float = 1e-9, err_msg: str = ""
) -> None:
    """Assert that quaternions represent the same rotations (``q`` and ``-q`` are equal).

    ``atol`` bounds the componentwise difference after aligning the signs.
    """
    a = np.asarray(actual, dtype=float)
    d = np.asarray(desired, dtype=float)
    a, d = np.broadcast_arrays(a, d)
    sign = np.where(np.sum(a * d, axis=-1, keepdims=True) < 0, -1.0, 1.0)
    np.testing.assert_allclose(a, d * sign, rtol=0.0, atol=atol, err_msg=err_msg)


def assert_rotation_matrix(r: ArrayLike, atol: float = 1e-12) -> None:
    """Assert ``R^T R = I`` (max abs entry within ``atol``) and ``det R = 1``, ``[..., 3, 3]``."""
    a = np.asarray(r, dtype=float)
    if a.shape[-2:] != (3, 3):
        raise AssertionError(f"expected rotation matrices of shape (..., 3, 3), got {a.shape}")
    ortho = np.abs(np.swapaxes(a, -1, -2) @ a - np.eye(3)).max(axis=(-1, -2))
    worst = float(ortho.max()) if ortho.size else 0.0
    if not np.all(np.isfinite(a)) or worst > atol:
        raise AssertionError(f"matrix is not orthogonal: max |R^T R - I| = {worst:.3g} > {atol:g}")
    det = np.atleast_1d(np.linalg.det(a)).ravel()
    worst_det = float(det[int(np.argmax(np.abs(det - 1.0)))])
    if abs(worst_det - 1.0) > 10 * atol:
        raise AssertionError(f"det R is not 1: {worst_det!r}")


def assert_spd(s: ArrayLike, rtol: float = 1e-12) -> None:
    """Assert that matrices ``[..., m, m]`` are symmetric and positive definite.

    Symmetric: ``max |S - S^T| <= rtol * max |S|``. Positive definite: the smallest eigenvalue is
    positive (the Cholesky factorisation succeeds and no eigenvalue is <= 0).
    """
    a = np.asarray(s, dtype=float)
    if a.ndim < 2 or a.shape[-1] != a.shape[-2]:
        raise AssertionError(f"expected square matrices of shape (..., m, m), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise AssertionError("matrix contains NaN or infinite values")
    asym = np.abs(a - np.swapaxes(a, -1, -2)).max(axis=(-1, -2))
    size = np.abs(a).max(axis=(-1, -2))
    rel = asym / np.maximum(size, np.finfo(float).tiny)
    if rel.size and float(rel.max()) > rtol:
        raise AssertionError(
            f"matrix is not symmetric: relative asymmetry {rel.max():.3g} > {rtol:g}"
        )
    lam = np.linalg.eigvalsh(0.5 * (a + np.swapaxes(a, -1, -2)))
    if np.any(lam[..., 0] <= 0):
        raise AssertionError(f"matrix is not positive definite: eigenvalue {lam[..., 0].min():.3g}")
    try:
        np.linalg.cholesky(a)
    except np.linalg.LinAlgError as exc:
        raise AssertionError("matrix is not positive definite (Cholesky failed)") from exc


# ---------------------------------------------------------------------- synthetic cycles
def _phase(n: int) -> Array:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"n: expected a positive integer, got {n!r}")
    return 2.0 * np.pi * np.arange(n) / n


def smooth_quaternion_cycle(
    n: int = 1000,
    *,
    max_angle: float = 1.0,
    harmonics: Sequence[int] = (1, 2, 3),
    center: ArrayLike | None = None,
    seed: int = 0,
) -> Array:
    """One period of a smooth orientation cycle as unit quaternions ``[n, 4]`` (w, x, y, z).

    The rotation vector ``r(phi) = sum_k (a_k cos k phi + b_k sin k phi) / k^2`` (random
    ``a_k, b_k`` from ``seed``) is scaled so that ``max |r| = max_angle`` rad, then
    ``q(phi) = exp(r(phi) / 2) * center``. With odd harmonics only, ``r(phi + pi) = -r(phi)``:
    the samples are symmetric about ``center``, which is then their Frechet mean, and they reach
    exactly ``max_angle`` of rotation away from it.
    """
    phi = _phase(n)
    rng = np.random.default_rng(seed)
    r = np.zeros((n, 3))
    for k in harmonics:
        a, b = rng.standard_normal((2, 3))
        r += (np.cos(k * phi)[:, None] * a + np.sin(k * phi)[:, None] * b) / float(k) ** 2
    r *= float(max_angle) / float(np.linalg.norm(r, axis=-1).max())
    q = quaternion_from_rotvec(r)
    if center is not None:
        c = np.asarray(center, dtype=float)
        q = quaternion_multiply(q, c / np.linalg.norm(c))
    return q


def rotation_matrix_cycle(
    n: int = 1000,
    *,
    max_angle: float = 1.0,
    harmonics: Sequence[int] = (1, 2, 3),
    center: ArrayLike | None = None,
    seed: int = 0,
) -> Array:
    """:func:`smooth_quaternion_cycle` as rotation matrices ``[n, 3, 3]``."""
    q = smooth_quaternion_cycle(
        n, max_angle=max_angle, harmonics=harmonics, center=center, seed=seed
    )
    return matrix_from_quaternion(q)


def position_cycle(
    n: int = 1000, *, size: float = 0.12, center: ArrayLike = (0.5, 0.0, 0.4)
) -> Array:
    """One period of a smooth 3-D position cycle ``[n, 3]`` in metres.

    A tilted ellipse of diameter ``size`` with a second harmonic (figure-of-eight component)
    along z: its extent along x is ``size``.
    """
    phi = _phase(n)
    half = 0.5 * float(size)
    p = np.stack(
        [
            half * np.cos(phi),
            0.6 * half * np.sin(phi) + 0.1 * half * np.sin(2.0 * phi),
            0.3 * half * np.sin(2.0 * phi) + 0.1 * half * np.cos(phi),
        ],
        axis=-1,
    )
    return p + np.asarray(center, dtype=float)


def drilling_stiffness_cycle(
    n: int = 1000,
    *,
    k_min: float = 300.0,
    k_max: float = 3000.0,
    orientation: ArrayLike | None = None,
) -> Array:
    """The drilling (rotary handle) stiffness profile, ``[n, 3, 3]`` N/m.

    ``K_t = R_t blockdiag(R(theta_t) diag(k_max, k_min) R(theta_t)^T, k_max) R_t^T`` with the
    handle angle ``theta_t = 2 pi t / n`` (one turn per period) and the end-effector orientation
    ``R_t`` (``orientation`` ``[n, 3, 3]`` or one ``[3, 3]`` matrix; identity by default).
    """
    theta = _phase(n)
    c, s = np.cos(theta), np.sin(theta)
    k = np.zeros((n, 3, 3))
    # R(theta) diag(k_max, k_min) R(theta)^T written out
    k[:, 0, 0] = k_max * c * c + k_min * s * s
    k[:, 1, 1] = k_max * s * s + k_min * c * c
    k[:, 0, 1] = k[:, 1, 0] = (k_max - k_min) * c * s
    k[:, 2, 2] = k_max
    if orientation is not None:
        r = np.broadcast_to(np.asarray(orientation, dtype=float), (n, 3, 3))
        k = r @ k @ np.swapaxes(r, -1, -2)
        k = 0.5 * (k + np.swapaxes(k, -1, -2))
    return k


# ---------------------------------------------------------------------- realistic recordings
@dataclass(frozen=True)
class Recording:
    """A generated recording as a person makes one, with the truth it was made from.

    ``t`` (T,) s from 0; ``position`` (T, 3) m; ``orientation`` (T, 4) w, x, y, z;
    ``stiffness`` (T, 3, 3) N/m or None. The periodic part is ``start_s .. end_s`` (s from
    ``t[0]``), ``n_cycles`` whole cycles of mean period ``period`` (s); ``phase`` is the true
    phase of every sample (rad, 0 at ``start_s``; NaN outside the periodic part).
    ``clean_position`` is the position without noise or tremor.
    ``cycle_times`` holds the true start of every cycle and the end of the last
    (``n_cycles + 1`` times, s from ``t[0]``); ``pause`` the (start, end) of a mid-recording
    pause (or None); ``nan_gaps`` the (first index, length) of every run of NaN samples and
    ``missing_times`` the times of the samples left out of ``t`` (missing samples).
    """

    t: Array
    position: Array
    orientation: Array
    stiffness: Array | None
    period: float
    n_cycles: int
    start_s: float
    end_s: float
    phase: Array
    clean_position: Array
    cycle_times: Array = field(default_factory=lambda: np.zeros(0))
    pause: tuple[float, float] | None = None
    nan_gaps: tuple[tuple[int, int], ...] = ()
    missing_times: Array = field(default_factory=lambda: np.zeros(0))


def _rotvec_from_quaternion(q: Array) -> Array:
    q = np.where(q[..., :1] < 0.0, -q, q)
    s = np.linalg.norm(q[..., 1:], axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, q[..., :1])
    return np.where(s > 1e-12, angle / np.where(s > 1e-12, s, 1.0), 2.0) * q[..., 1:]


def _min_jerk(s: Array) -> Array:
    s = np.clip(s, 0.0, 1.0)
    return s**3 * (10.0 - 15.0 * s + 6.0 * s * s)


def _cycle_pose(phi: Array, size: float) -> tuple[Array, Array, Array]:
    """Position offset, rotation vector and stiffness of the cycle at phases ``phi``."""
    half = 0.5 * size
    pos = np.stack(
        [
            half * (np.cos(phi) + 0.2 * np.cos(2.0 * phi)),
            0.6 * half * np.sin(phi) + 0.1 * half * np.sin(2.0 * phi),
            0.3 * half * np.sin(2.0 * phi) + 0.1 * half * np.cos(phi),
        ],
        axis=-1,
    )
    rot = np.stack(
        [0.35 * np.sin(phi), 0.2 * np.cos(phi) + 0.05 * np.sin(2.0 * phi), 0.1 * np.sin(phi)],
        axis=-1,
    )
    # the drilling-like profile: a stiff axis turning once per cycle in the x-y plane
    c, s = np.cos(0.5 * phi), np.sin(0.5 * phi)
    k = np.zeros((*phi.shape, 3, 3))
    k[..., 0, 0] = 3000.0 * c * c + 300.0 * s * s
    k[..., 1, 1] = 3000.0 * s * s + 300.0 * c * c
    k[..., 0, 1] = k[..., 1, 0] = 2700.0 * c * s
    k[..., 2, 2] = 1500.0
    return pos, rot, k


def _smooth_wander(rng: np.random.Generator, n: int, width: int) -> Array:
    """A smooth random motion (n, 3) of unit peak, correlated over about ``width`` samples."""
    if n == 0:
        return np.zeros((0, 3))
    kernel = np.hanning(max(3, width))
    steps = rng.standard_normal((n + kernel.size, 3))
    walk = np.stack([np.convolve(steps[:, j], kernel, "valid")[:n] for j in range(3)], axis=1)
    return walk / max(float(np.abs(walk).max()), 1e-300)


def _rot_z(angle: Array, v: Array) -> Array:
    c, s = np.cos(angle), np.sin(angle)
    return np.stack([c * v[:, 0] - s * v[:, 1], s * v[:, 0] + c * v[:, 1], v[:, 2]], axis=1)


def _runs(
    rng: np.random.Generator, count: int, longest: int, lo: int, hi: int
) -> list[tuple[int, int]]:
    """``count`` non-overlapping runs (first index, length 1..longest) inside [lo, hi)."""
    if count <= 0 or hi - lo < 4 * count * (longest + 1):
        return []
    slots = np.sort(rng.choice((hi - lo) // (2 * longest + 2), count, replace=False))
    return [(lo + int(k) * (2 * longest + 2) + 1, int(rng.integers(1, longest + 1))) for k in slots]


def realistic_recording(
    n_cycles: int = 8,
    *,
    period: float = 1.6,
    sample_rate: float = 250.0,
    rate_wobble: float = 0.10,
    noise: float = 0.05,
    rest_s: float = 0.5,
    approach_s: float = 1.5,
    retreat_s: float = 1.5,
    size: float = 0.12,
    stiffness: bool = False,
    tempo_jitter: float = 0.0,
    tempo_drift: float = 0.0,
    orientation_swing: float = 1.0,
    orientation_drift: float = 0.0,
    position_drift: float = 0.0,
    first_stroke: float = 1.0,
    ramp_cycles: float = 2.0,
    pause_s: float = 0.0,
    pause_turn: float = 0.0,
    hold_s: float = 0.0,
    residual: float = 0.03,
    nan_gaps: int = 0,
    missing_gaps: int = 0,
    gap_samples: int = 3,
    seed: int = 0,
) -> Recording:
    """What a person records when teaching a rhythmic motion (seeded, numpy only).

    Rest at the robot's home pose, an approach to the cycle, ``n_cycles`` cycles whose rate
    wavers by ``rate_wobble`` (fraction of the mean rate, slowly), hand tremor (about 8.5 Hz)
    and sensor noise together ``noise`` times the cycle's RMS size, a retreat and rest again.
    Position, orientation (about 0.4 rad of swing) and optionally a stiffness profile.

    What real kinesthetic recordings have besides (all off by default; see
    :func:`real_like_options` for measured values, and ``docs/recordings.md``):

    - ``tempo_jitter``: each stroke's duration varies by this fraction (standard deviation);
      ``tempo_drift``: the stroke duration drifts from ``(1 + d/2)`` to ``(1 - d/2)`` times
      ``period`` over the recording (both smoothed, so the rate stays continuous);
    - ``orientation_swing``: the within-cycle orientation swing scaled by this factor;
      ``orientation_drift`` (rad): the mean orientation turns this much over the cycles;
      ``position_drift`` (m): the cycle's centre moves this much (mostly down, in z);
    - ``first_stroke``: the first stroke's amplitude relative to the others, ramping up to the
      full stroke over ``ramp_cycles`` cycles;
    - ``pause_s``: a pause (regripping) in the middle cycle, during which the hand holds with
      ``residual`` (fraction of ``size``) of slow motion and after which the stroke axis has
      turned by ``pause_turn`` rad about z;
    - ``hold_s``: the hand holds still (with the same residual motion) after the last cycle,
      before the retreat;
    - ``nan_gaps`` runs of NaN position and orientation samples and ``missing_gaps`` runs of
      samples left out of ``t`` (each 1 .. ``gap_samples`` long), inside the cycles.

    ``period`` of the returned recording is the cycles' mean duration (pause left out).

    Variants: ``n_cycles=1`` with ``rest_s = approach_s = retreat_s = 0`` and
    ``rate_wobble=0`` is exactly one period of ``round(period * sample_rate)`` samples (sample
    0 follows the last); ``n_cycles=0`` is a motion that never repeats (a smooth wander of
    ``4 * period`` seconds) between the approach and the retreat.
    """
    rng = np.random.default_rng(seed)
    # the properties of real recordings draw from their own generator, so that the default
    # recordings stay what they were
    rng2 = np.random.default_rng([int(seed), 7])
    dt = 1.0 / float(sample_rate)
    home = np.array([0.45, -0.25, 0.55])
    centre = np.array([0.55, 0.05, 0.35])
    q_home = np.array([0.0, 1.0, 0.0, 0.0])
    q_centre = quaternion_from_rotvec(np.array([np.pi - 0.3, 0.2, 0.1]))
    q_centre = quaternion_multiply(q_centre, np.array([1.0, 0.0, 0.0, 0.0]))
    tempo = tempo_jitter != 0.0 or tempo_drift != 0.0
    pause: tuple[float, float] | None = None
    n_pause = n_hold = 0
    i_pause = 0
    cycle_times = np.zeros(0)

    # the cycles: the phase as a function of time, at a slowly wavering rate
    if n_cycles > 0:
        n_fine = max(2, int(round(n_cycles * period * 1.5 / dt)))
        tf = np.arange(n_fine) * dt
        psi = rng.uniform(0.0, 2.0 * np.pi, 2)
        slow = 0.7 * np.sin(2.0 * np.pi * tf / (3.7 * period) + psi[0]) + 0.3 * np.sin(
            2.0 * np.pi * tf / (1.9 * period) + psi[1]
        )
        rate = (1.0 + rate_wobble * slow) * 2.0 * np.pi / period
        if tempo:
            # stroke durations drifting and varying stroke to stroke; the rate between them
            # smoothed over half a stroke
            dur = period * np.linspace(1 + 0.5 * tempo_drift, 1 - 0.5 * tempo_drift, n_cycles)
            dur = dur * np.maximum(1.0 + tempo_jitter * rng2.standard_normal(n_cycles), 0.3)
            edges = np.concatenate([[0.0], np.cumsum(dur)])
            k = np.clip(np.searchsorted(edges, tf, side="right") - 1, 0, n_cycles - 1)
            base = 2.0 * np.pi / dur[k]
            w = np.hanning(max(3, int(0.5 * period / dt)))
            padded = np.concatenate([np.full(w.size, base[0]), base, np.full(w.size, base[-1])])
            base = np.convolve(padded, w / w.sum(), "same")[w.size : w.size + base.size]
            rate = base * (1.0 + rate_wobble * slow)
        ph = np.concatenate([[0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * dt)])
        cycles_s = float(np.interp(2.0 * np.pi * n_cycles, ph, tf))
        n_cyc = int(round(cycles_s / dt))
        t_cyc = np.arange(n_cyc) * dt
        phi = np.interp(t_cyc, tf, ph)
        if rate_wobble == 0.0 and not tempo:
            phi = 2.0 * np.pi * t_cyc / (n_cyc * dt / n_cycles)
        mean_period = n_cyc * dt / n_cycles
        cycle_times = np.interp(2.0 * np.pi * np.arange(n_cycles + 1), phi, t_cyc)
        cycle_times[-1] = n_cyc * dt
        if pause_s > 0.0 and n_cycles >= 2:
            # the phase stalls somewhere in the middle cycle while the hand regrips
            p_stall = 2.0 * np.pi * (n_cycles // 2 + rng2.uniform(0.1, 0.9))
            i_pause = int(np.searchsorted(phi, p_stall))
            n_pause = int(round(pause_s / dt))
            phi = np.concatenate([phi[:i_pause], np.full(n_pause, phi[i_pause]), phi[i_pause:]])
            pause = (i_pause * dt, (i_pause + n_pause) * dt)
            later = cycle_times >= i_pause * dt
            cycle_times = np.where(later, cycle_times + n_pause * dt, cycle_times)
        n_cycles_samples = phi.size
        n_hold = int(round(hold_s / dt))
        phi = np.concatenate([phi, np.full(n_hold, phi[-1] if phi.size else 0.0)])
        n_cyc = phi.size
        c_pos, c_rot, c_k = _cycle_pose(phi, size)
        if first_stroke != 1.0:
            amp = 1.0 - (1.0 - first_stroke) * np.clip(1.0 - phi / (2 * np.pi * ramp_cycles), 0, 1)
            c_pos, c_rot = c_pos * amp[:, None], c_rot * amp[:, None]
        c_rot = c_rot * float(orientation_swing)
        if n_pause:
            turn = np.zeros(n_cyc)
            turn[i_pause : i_pause + n_pause] = pause_turn * _min_jerk(np.arange(n_pause) / n_pause)
            turn[i_pause + n_pause :] = pause_turn
            c_pos, c_rot = _rot_z(turn, c_pos), _rot_z(turn, c_rot)
        if n_pause or n_hold:
            # the held hand is not perfectly still
            still = np.zeros(n_cyc, dtype=bool)
            still[i_pause : i_pause + n_pause] = True
            still[n_cycles_samples:] = True
            c_pos[still] += residual * size * _smooth_wander(rng2, int(still.sum()), int(0.6 / dt))
        s = np.arange(n_cyc) / max(n_cyc - 1, 1)
        drift_dir = np.array([0.15, 0.1, -1.0]) / np.linalg.norm([0.15, 0.1, -1.0])
        c_pos = c_pos + centre + float(position_drift) * s[:, None] * drift_dir
    else:  # a wander: smoothed random walk, never repeating
        n_cyc = int(round(4.0 * period / dt))
        n_cycles_samples = n_cyc
        phi = np.full(n_cyc, np.nan)
        steps = rng.standard_normal((n_cyc, 6))
        kernel = np.hanning(max(3, int(0.4 * period / dt)))
        walk = np.stack(
            [np.convolve(np.cumsum(steps[:, j]), kernel / kernel.sum(), "same") for j in range(6)],
            axis=1,
        )
        walk -= walk.mean(axis=0)
        walk /= np.abs(walk).max(axis=0)
        c_pos = centre + 0.5 * size * walk[:, :3]
        c_rot = 0.3 * walk[:, 3:]
        c_k = np.broadcast_to(np.diag([1500.0, 1500.0, 1500.0]), (n_cyc, 3, 3)).copy()
        mean_period = math.nan
        s = np.zeros(n_cyc)
    if orientation_drift != 0.0:
        axis = np.array([0.3, 1.0, 0.2]) / np.linalg.norm([0.3, 1.0, 0.2])
        turned = quaternion_from_rotvec(float(orientation_drift) * s[:, None] * axis)
        q_mean = quaternion_multiply(turned, q_centre)
        c_q = quaternion_multiply(quaternion_from_rotvec(c_rot), q_mean)
    else:
        c_q = quaternion_multiply(quaternion_from_rotvec(c_rot), q_centre)

    # rest, approach, cycles, retreat, rest
    n_rest, n_app, n_ret = (int(round(x / dt)) for x in (rest_s, approach_s, retreat_s))
    k_home = np.diag([1000.0, 1000.0, 1000.0])
    parts_p, parts_q, parts_k = [], [], []

    def move(p0: Array, p1: Array, q0: Array, q1: Array, k0: Array, k1: Array, n: int) -> None:
        if n == 0:
            return
        s = _min_jerk(np.arange(n) / n)[:, None]
        parts_p.append(p0 + s * (p1 - p0))
        if float(q0 @ q1) < 0.0:
            q1 = -q1
        rel = _rotvec_from_quaternion(
            quaternion_multiply(q1, q0 * np.array([1.0, -1.0, -1.0, -1.0]))
        )
        parts_q.append(quaternion_multiply(quaternion_from_rotvec(s * rel), q0))
        parts_k.append(k0 + s[:, :, None] * (k1 - k0))

    move(home, home, q_home, q_home, k_home, k_home, n_rest)
    move(home, c_pos[0], q_home, c_q[0], k_home, c_k[0], n_app)
    parts_p.append(c_pos)
    parts_q.append(c_q)
    parts_k.append(c_k)
    move(c_pos[-1], home, c_q[-1], q_home, c_k[-1], k_home, n_ret)
    move(home, home, q_home, q_home, k_home, k_home, n_rest)
    clean = np.concatenate(parts_p)
    q = np.concatenate(parts_q)
    k = np.concatenate(parts_k)
    n = clean.shape[0]
    t = np.arange(n, dtype=np.float64) * dt
    q = q * np.where(np.sum(q * q_centre, axis=-1, keepdims=True) < 0.0, -1.0, 1.0)

    # tremor (about 8.5 Hz, a slowly varying direction) and white sensor noise, half each
    cyc = c_pos[:n_cycles_samples]
    rms = float(np.sqrt(np.mean(np.sum((cyc - cyc.mean(axis=0)) ** 2, axis=1))))
    level = float(noise) * rms / math.sqrt(2.0)
    trem_dir = rng.standard_normal(3)
    trem = np.sin(2.0 * np.pi * 8.5 * t + rng.uniform(0, 2 * np.pi))[:, None] * trem_dir
    trem *= level / max(float(np.sqrt(np.mean(np.sum(trem**2, axis=1)))), 1e-300)
    position = clean + trem + rng.standard_normal((n, 3)) * (level / math.sqrt(3.0))
    rot_rms = 0.25 * float(orientation_swing)
    q_noise = quaternion_from_rotvec(
        rng.standard_normal((n, 3)) * (float(noise) * rot_rms / math.sqrt(3.0))
    )
    orientation = quaternion_multiply(q_noise, q)
    stiff = None
    if stiffness:
        g = rng.standard_normal((n, 3, 3)) * (float(noise) * 20.0)
        stiff = k + 0.5 * (g + np.swapaxes(g, -1, -2))
    start = n_rest + n_app
    phase = np.full(n, np.nan)
    phase[start : start + n_cycles_samples] = phi[:n_cycles_samples]
    if pause is not None:
        pause = (pause[0] + start * dt, pause[1] + start * dt)

    # gaps: samples missing from t, then runs of NaN poses (indices of the returned arrays)
    missing = np.zeros(0)
    lo, hi = start, start + n_cycles_samples
    # one draw for both kinds, so that a NaN run never touches a missing one (together they
    # would make one long gap)
    both = _runs(rng2, missing_gaps + nan_gaps, gap_samples, lo, hi)
    order = rng2.permutation(len(both))
    drop = sorted(both[int(k)] for k in order[:missing_gaps])
    nan_at = sorted(both[int(k)] for k in order[missing_gaps:])
    gone = np.concatenate([np.arange(i, i + m) for i, m in drop]) if drop else np.zeros(0, int)
    if drop:
        missing = t[gone]
        keep = np.setdiff1d(np.arange(n), gone)
        t, position, orientation = t[keep], position[keep], orientation[keep]
        phase, clean = phase[keep], clean[keep]
        stiff = None if stiff is None else stiff[keep]
    holes = tuple((int(i - np.sum(gone < i)), m) for i, m in nan_at)
    if holes:
        position, orientation = position.copy(), orientation.copy()
        for i, m in holes:
            position[i : i + m] = np.nan
            orientation[i : i + m] = np.nan
    return Recording(
        np.asarray(t, dtype=np.float64),
        position,
        orientation,
        stiff,
        float(mean_period) if pause is None else float((cycle_times[-1] - n_pause * dt) / n_cycles),
        int(n_cycles),
        start * dt,
        (start + n_cycles_samples) * dt,
        phase,
        clean,
        cycle_times + start * dt,
        pause,
        holes,
        missing,
    )


def real_like_options(seed: int = 0) -> dict[str, Any]:
    """Options of :func:`realistic_recording` with the properties measured on real
    kinesthetic recordings (reach, 16-26 strokes, retract), drawn from ``seed``.

    Orientation swinging about 0.05 rad within a stroke and drifting 0.06-0.16 rad over the
    recording; strokes of about 1.1 s varying 6-7 % stroke to stroke and drifting by 10-20 %;
    the centre drifting about 67 mm (mostly in z); the first strokes at half size; a 2 s pause
    in the middle after which the stroke axis has turned by up to 24 degrees; a 1-3 s hold
    before the retreat; a few short gaps (NaN and missing samples).
    """
    rng = np.random.default_rng([int(seed), 11])
    return {
        "n_cycles": int(rng.integers(16, 27)),
        "period": float(rng.uniform(0.9, 1.3)),
        "sample_rate": float(rng.choice([100.0, 200.0, 250.0])),
        "rate_wobble": 0.0,
        "noise": 0.03,
        "size": float(rng.uniform(0.08, 0.14)),
        "tempo_jitter": float(rng.uniform(0.06, 0.07)),
        "tempo_drift": float(rng.uniform(0.1, 0.2)),
        "orientation_swing": 0.125,
        "orientation_drift": float(rng.uniform(0.06, 0.16)),
        "position_drift": 0.067,
        "first_stroke": float(rng.uniform(0.4, 0.6)),
        "ramp_cycles": 2.0,
        "pause_s": 2.0,
        "pause_turn": float(np.deg2rad(rng.uniform(0.0, 24.0))),
        "hold_s": float(rng.uniform(1.0, 3.0)),
        "nan_gaps": 4,
        "missing_gaps": 4,
        "gap_samples": 3,
        "seed": int(seed),
    }
