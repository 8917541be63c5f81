"""Data shared by the benchmarks: synthetic cycles, public data loaders and error metrics.

Synthetic cycles (one period each, sampled uniformly, sample 0 follows the last sample):

- :func:`smooth_orientation_cycle`: 1000 unit quaternions (w, x, y, z), about 0.6 rad of
  rotation around a tilted mean orientation;
- :func:`smooth_rotation_cycle`: the same cycle as rotation matrices;
- :func:`wide_orientation_cycle`: an orientation cycle whose samples reach ``0.9 pi`` rad of
  rotation away from their (Frechet) mean;
- :func:`drilling_stiffness_cycle`: the drilling (rotary handle) stiffness profile of
  docs/method.md#drilling, 3 x 3 SPD, eigenvalues ``k_min = 300`` to ``k_max = 3000`` N/m;
- :func:`position_cycle`: a 3-D position cycle about 12 cm across.

Public data (``$RPDMP_SHARED_DATA``, default ``<repo>/../shared/data``, see its README):
R-LASA orientation (``*_UQ.mat``) and SPD (``*_SPD.mat``) shapes and the letter-C SPD profile.
They are discrete motions; :func:`mirror_periodic` makes them periodic the way the paper does
(the motion followed by its reverse).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import scipy.io as sio
from numpy.typing import NDArray

from rpdmp.manifolds import SO3, SPD, Euclidean, Manifold, UnitQuaternion
from rpdmp.rotations import matrix_from_quaternion, quaternion_exp, quaternion_multiply

Array = NDArray[np.float64]
REPO_ROOT = Path(__file__).resolve().parent.parent
TWO_PI = 2.0 * math.pi

#: drilling profile of docs/method.md#drilling (N/m)
K_MAX = 3000.0
K_MIN = 300.0


# ------------------------------------------------------------------------------ metrics
def quat_error(a: Array, b: Array) -> Array:
    """S^3 distance ``arccos |a . b|`` (q and -q are the same orientation) ``[...]``."""
    d = np.abs(np.sum(np.asarray(a) * np.asarray(b), axis=-1))
    return np.arccos(np.clip(d, 0.0, 1.0))


def rotation_error(a: Array, b: Array) -> Array:
    """Rotation angle of ``a^T b`` for rotation matrices ``[..., 3, 3]`` (rad)."""
    rel = np.swapaxes(a, -1, -2) @ b
    cos = (np.trace(rel, axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.arccos(np.clip(cos, -1.0, 1.0))


def spd_error(a: Array, b: Array) -> Array:
    """Affine-invariant distance ``|| logm(a^-1/2 b a^-1/2) ||_F`` ``[...]``."""
    return np.asarray(SPD(a.shape[-1]).dist(a, b))


def euclidean_error(a: Array, b: Array) -> Array:
    return np.asarray(np.linalg.norm(np.asarray(a) - np.asarray(b), axis=-1))


def metric_for(manifold: Manifold) -> Callable[[Array, Array], Array]:
    """The error used in the tables for points of ``manifold``."""
    if isinstance(manifold, UnitQuaternion):
        return quat_error
    if isinstance(manifold, SO3):
        return rotation_error
    if isinstance(manifold, SPD):
        return spd_error
    return euclidean_error


@dataclass
class Cycle:
    """One demonstrated period: ``samples`` ``[T, *point_shape]`` spaced by ``dt`` seconds."""

    name: str
    manifold: Manifold
    samples: Array
    dt: float
    unit: str
    #: for quaternions: report the rotation angle ``2 arccos |q1 . q2|`` instead of the S^3 distance
    rotation_angle: bool = False

    @property
    def metric(self) -> Callable[[Array, Array], Array]:
        if self.rotation_angle:
            return lambda a, b: 2.0 * quat_error(a, b)
        return metric_for(self.manifold)

    @property
    def error_name(self) -> str:
        if isinstance(self.manifold, UnitQuaternion):
            return "rotation angle (rad)" if self.rotation_angle else "S^3 dist arccos|q.q|"
        if isinstance(self.manifold, SO3):
            return "rotation angle (rad)"
        if isinstance(self.manifold, SPD):
            return "affine-invariant dist"
        return "distance (m)"


def cycle_errors(model: Any, cycle: Cycle, n_cycles: int = 1) -> Array:
    """Per-sample error ``[n_cycles, T]`` of ``model.rollout`` against the repeated demo."""
    n = cycle.samples.shape[0]
    out = model.rollout(n * n_cycles)
    out = out.reshape(n_cycles, n, *out.shape[1:])
    return cycle.metric(out, cycle.samples[None])


# ------------------------------------------------------------------------------ synthetic
def _rotvec_quat(rotvec: Array) -> Array:
    return np.asarray(quaternion_exp(0.5 * rotvec))


def _mean_orientation() -> Array:
    """A tilted, non-trivial mean orientation (w, x, y, z)."""
    return _rotvec_quat(np.array([0.3, -0.5, 0.9]))


def smooth_orientation_cycle(n: int = 1000, period: float = 2.0) -> Cycle:
    """A smooth orientation cycle: a few harmonics of rotation vector around a tilted mean."""
    t = TWO_PI * np.arange(n) / n
    rv = np.stack(
        [0.5 * np.sin(t) + 0.1 * np.sin(2 * t + 0.4), 0.4 * np.cos(t), 0.25 * np.sin(3 * t + 1.0)],
        axis=-1,
    )
    q = quaternion_multiply(_rotvec_quat(rv), _mean_orientation())
    return Cycle("smooth orientation (S^3)", UnitQuaternion(), q, period / n, "rad")


def smooth_rotation_cycle(n: int = 1000, period: float = 2.0) -> Cycle:
    """:func:`smooth_orientation_cycle` as rotation matrices."""
    c = smooth_orientation_cycle(n, period)
    r = matrix_from_quaternion(c.samples)
    return Cycle("smooth orientation (SO3)", SO3(), r, c.dt, "rad")


def wide_orientation_cycle(
    n: int = 1000, max_angle: float = 0.9 * math.pi, period: float = 2.0, as_matrix: bool = False
) -> Cycle:
    """An orientation cycle reaching ``max_angle`` rad of rotation away from its mean.

    The rotation vector ``a (cos t, 0.6 sin t, 0.3 sin 3t)`` is odd under ``t -> t + pi``, so
    the set of samples is closed under inversion and its Frechet mean is the identity; ``a`` is
    chosen so that the largest rotation angle is exactly ``max_angle``.
    """
    t = TWO_PI * np.arange(n) / n
    shape = np.stack([np.cos(t), 0.6 * np.sin(t), 0.3 * np.sin(3 * t)], axis=-1)
    rv = shape * (max_angle / np.linalg.norm(shape, axis=-1).max())
    q = _rotvec_quat(rv)
    if as_matrix:
        return Cycle(
            "wide orientation 0.9 pi (SO3)", SO3(), matrix_from_quaternion(q), period / n, "rad"
        )
    return Cycle("wide orientation 0.9 pi (S^3)", UnitQuaternion(), q, period / n, "rad", True)


def _drilling_profile_local(
    positions: Array, orientations: Array, center: Array, k_max: float, k_min: float
) -> Array:
    """docs/method.md#drilling: ``K_t = R_t blockdiag(R(theta_t) K0 R(theta_t)^T, k_max) R_t^T``."""
    rel = positions - center
    ang = np.unwrap(np.arctan2(rel[:, 1], rel[:, 0]))
    theta = ang - ang[0]
    c, s = np.cos(theta), np.sin(theta)
    k_ee = np.zeros((len(theta), 3, 3))
    # R(theta) diag(k_max, k_min) R(theta)^T in closed form
    k_ee[:, 0, 0] = k_max * c * c + k_min * s * s
    k_ee[:, 1, 1] = k_max * s * s + k_min * c * c
    k_ee[:, 0, 1] = k_ee[:, 1, 0] = (k_max - k_min) * c * s
    k_ee[:, 2, 2] = k_max
    r = matrix_from_quaternion(orientations)
    out = r @ k_ee @ np.swapaxes(r, -1, -2)
    return 0.5 * (out + np.swapaxes(out, -1, -2))


def drilling_stiffness_cycle(
    n: int = 1000, k_max: float = K_MAX, k_min: float = K_MIN, period: float = 2.0
) -> Cycle:
    """Stiffness of turning a rotary handle once per period (docs/method.md#drilling).

    The hand moves on a wheel of radius 10 cm while the end effector tilts slightly
    (a +-0.15 rad wobble); the stiff axis of the plane follows the handle angle. Uses
    ``rpdmp.impedance.drilling_stiffness_profile`` when that module exists.
    """
    t = TWO_PI * np.arange(n) / n
    center = np.array([0.5, 0.0, 0.3])
    pos = center + 0.1 * np.stack([np.cos(t), np.sin(t), np.zeros_like(t)], axis=-1)
    wob = np.stack([0.15 * np.sin(t), 0.1 * np.cos(t), np.zeros_like(t)], axis=-1)
    quats = _rotvec_quat(wob)
    try:  # the library's generator (same formula) when present
        from rpdmp.impedance import drilling_stiffness_profile

        k = drilling_stiffness_profile(
            pos, quats, k_max=k_max, k_min=k_min, center=center, axis=[0.0, 0.0, 1.0]
        )
    except ImportError:
        k = _drilling_profile_local(pos, quats, center, k_max, k_min)
    return Cycle("drilling stiffness (SPD 3x3)", SPD(3), k, period / n, "")


def position_cycle(n: int = 1000, period: float = 2.0) -> Cycle:
    """A 3-D position cycle about 12 cm across (an ellipse with a figure-eight height)."""
    t = TWO_PI * np.arange(n) / n
    p = np.stack(
        [
            0.5 + 0.06 * np.cos(t) + 0.01 * np.cos(2 * t),
            0.05 * np.sin(t) + 0.008 * np.sin(3 * t),
            0.4 + 0.02 * np.sin(2 * t),
        ],
        axis=-1,
    )
    return Cycle("position 12 cm (R^3)", Euclidean(3), p, period / n, "m")


# ------------------------------------------------------------------------------ public data
def shared_data_dir() -> Path:
    """``$RPDMP_SHARED_DATA``, or ``../shared/data`` beside the repository root."""
    env = os.environ.get("RPDMP_SHARED_DATA")
    return Path(env) if env else (REPO_ROOT.parent / "shared" / "data").resolve()


def mirror_periodic(x: Array) -> Array:
    """``Q' = Q`` followed by reversed ``Q``: how the paper makes a discrete motion periodic."""
    x = np.asarray(x, dtype=float)
    return np.concatenate([x, x[::-1]], axis=0)


def rlasa_shapes(kind: str) -> list[str]:
    """Names of the R-LASA shapes of ``kind`` ``"uq"`` or ``"spd"`` (sorted)."""
    suffix = {"uq": "_UQ.mat", "spd": "_SPD.mat"}[kind]
    folder = shared_data_dir() / "r-lasa" / kind
    return sorted(p.name[: -len(suffix)] for p in folder.glob(f"*{suffix}"))


def _load(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise FileNotFoundError(f"{path}: not found (set RPDMP_SHARED_DATA to the data folder)")
    return dict(sio.loadmat(str(path), squeeze_me=True, struct_as_record=False))


def load_rlasa_uq(shape: str, demo: int = 0) -> Cycle:
    """Demonstration ``demo`` of an R-LASA orientation shape, mirrored: ``[2000, 4]``."""
    d = _load(shared_data_dir() / "r-lasa" / "uq" / f"{shape}_UQ.mat")["demoUQ"][demo]
    q = np.asarray(d.quat, dtype=float).T
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return Cycle(shape, UnitQuaternion(), mirror_periodic(q), float(d.dt), "rad")


def load_rlasa_spd(shape: str, demo: int = 0) -> Cycle:
    """Demonstration ``demo`` of an R-LASA SPD shape, mirrored: ``[2000, 2, 2]``."""
    d = _load(shared_data_dir() / "r-lasa" / "spd" / f"{shape}_SPD.mat")["demoSPD"][demo]
    s = np.moveaxis(np.asarray(d.spd, dtype=float), -1, 0)
    s = 0.5 * (s + np.swapaxes(s, -1, -2))
    return Cycle(shape, SPD(2), mirror_periodic(s), float(d.dt), "")


def load_letter_c() -> Cycle:
    """Letter-C SPD profile ``S = M^T M`` mirrored: ``[200, 2, 2]``.

    ``M = [[mu0, mu1], [0, mu2]]`` is filled from ``mu[:3]`` of each of the 100 GMR steps.
    """
    d = _load(shared_data_dir() / "letter-c" / "man_gmrC.mat")
    mu = np.array([np.asarray(g.mu, dtype=float)[:3] for g in d["man_gmr"]])
    m = np.zeros((len(mu), 2, 2))
    m[:, 0, 0], m[:, 0, 1], m[:, 1, 1] = mu[:, 0], mu[:, 1], mu[:, 2]
    s = np.swapaxes(m, -1, -2) @ m
    dt = float(d["modelKin"].dt)
    return Cycle("letter-C", SPD(2), mirror_periodic(0.5 * (s + np.swapaxes(s, -1, -2))), dt, "")


# ------------------------------------------------------------------------------ tables
def fmt(x: float) -> str:
    """Compact scientific notation for a table cell."""
    if not math.isfinite(x):
        return str(x)
    return f"{x:.2e}"


def verdict(value: float, target: float | None) -> str:
    if target is None:
        return "-"
    return "PASS" if math.isfinite(value) and value <= target else "FAIL"


def format_table(title: str, header: list[str], rows: list[list[str]]) -> str:
    """A plain-text table (columns padded, header underlined) under a title."""
    cells = [header, *rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(header))]
    line = "  ".join("-" * w for w in widths)
    out = [title, "=" * len(title)]
    out.append("  ".join(h.ljust(w) for h, w in zip(header, widths, strict=True)))
    out.append(line)
    for r in rows:
        out.append("  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)))
    return "\n".join(out) + "\n"
