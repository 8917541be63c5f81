"""Impedance pieces: damping by double diagonalisation, stiffness ellipsoids, drilling profile.

Notation (docs/method.md#impedance). A Cartesian impedance ``M x'' + D x' + K x = f_ext`` with
stiffness ``K`` and inertia ``M`` (both SPD, ``[..., m, m]``) is critically damped, mode by mode,
when ``D`` is chosen by *double diagonalisation*: with ``K~ = M^-1/2 K M^-1/2 = V diag(l) V^T``,

    D = 2 zeta M^1/2 V diag(sqrt(l)) V^T M^1/2,

so that in the modal coordinates ``q = V^T M^1/2 x`` every mode obeys
``q_i'' + 2 zeta sqrt(l_i) q_i' + l_i q_i = 0`` (natural frequency ``sqrt(l_i)``, damping ratio
``zeta``). With ``M = I`` this is ``K = V diag(l) V^T``, ``D = V diag(2 zeta sqrt(l)) V^T``.

The drilling profile follows the rotary-handle task of Abu-Dakka, Saveriano and Peternel (2024),
doi:10.1016/j.robot.2024.104763: a stiffness ellipse in the end-effector x-y plane that turns with
the angle of the hand around the wheel, stiff (``k_max``) along the end-effector z axis.
"""

from __future__ import annotations

import logging
import math
from typing import Literal, NamedTuple

import numpy as np
from numpy.typing import ArrayLike
from scipy.linalg.lapack import dsyev as _dsyev

from ._checks import EPS, PSD_TOL, SYM_TOL, TINY, UNIT_TOL
from .manifolds.base import Array
from .rotations import matrix_from_quaternion, quaternion_from_matrix

__all__ = [
    "CircleFit",
    "StiffnessEllipsoid",
    "damping_from_stiffness",
    "drilling_stiffness_profile",
    "fit_circle",
    "stiffness_ellipsoid",
    "wheel_angle",
]

logger = logging.getLogger(__name__)


def _mT(a: Array) -> Array:
    return np.swapaxes(a, -1, -2)


def _as_square(x: ArrayLike, name: str) -> Array:
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected an array of numbers, got {type(x).__name__}") from exc
    if arr.ndim < 2 or arr.shape[-1] != arr.shape[-2] or arr.shape[-1] == 0:
        raise ValueError(f"{name}: expected shape (..., m, m), got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name}: contains NaN or infinite values")
    arr_t = _mT(arr)
    if arr.ndim == 2:  # one matrix: plain reductions and floats are several times cheaper
        bad = float(np.abs(arr - arr_t).max()) > SYM_TOL * max(float(np.abs(arr).max()), TINY)
    else:
        asym = np.abs(arr - arr_t).max(axis=(-1, -2), initial=0.0)
        size = np.abs(arr).max(axis=(-1, -2), initial=0.0)
        bad = bool((asym > SYM_TOL * np.maximum(size, TINY)).any())
    if bad:
        raise ValueError(f"{name}: matrix is not symmetric (relative asymmetry > {SYM_TOL:g})")
    return 0.5 * (arr + arr_t)


def _eigh(a: Array) -> tuple[Array, Array]:
    """Eigen-decomposition; one small matrix goes straight to LAPACK dsyev (4x less overhead)."""
    if a.ndim == 2:
        lam, vec, info = _dsyev(a)
        if info == 0:
            return lam, vec
    return np.linalg.eigh(a)


def _eigh_checked(a: Array, name: str, *, strict: bool) -> tuple[Array, Array]:
    """Eigen-decomposition of symmetric ``a``; refuse negative (or, if strict, zero) eigenvalues."""
    lam, vec = _eigh(a)
    rel = a.shape[-1] * EPS if strict else PSD_TOL
    if lam.ndim == 1:  # eigenvalues ascending: lam[0] smallest, lam[-1] largest
        tol = rel * max(abs(float(lam[0])), abs(float(lam[-1])), TINY)
        bad = float(lam[0]) <= tol if strict else float(lam[0]) < -tol
    else:
        scale = np.maximum(np.abs(lam).max(axis=-1, initial=0.0), TINY)
        low = lam[..., 0]
        bad = bool((low <= rel * scale).any() if strict else (low < -rel * scale).any())
    if bad:
        kind = "positive definite" if strict else "positive semi-definite"
        raise ValueError(
            f"{name}: matrix is not {kind} (smallest eigenvalue {float(np.min(lam[..., 0])):.3g})"
        )
    return np.maximum(lam, 0.0), vec


def damping_from_stiffness(
    K: ArrayLike, mass: ArrayLike | float | None = None, zeta: float = 1.0, *, check: bool = True
) -> Array:
    """Damping matrices by double diagonalisation.

    .. math::

        \\tilde K = M^{-1/2} K M^{-1/2} = V \\,\\mathrm{diag}(l)\\, V^T, \\qquad
        D = 2\\zeta\\, M^{1/2} V \\,\\mathrm{diag}(\\sqrt{l})\\, V^T M^{1/2}

    The closed loop ``M x'' + D x' + K x = 0`` then has, for every mode ``i``, the
    characteristic polynomial ``s^2 + 2 zeta sqrt(l_i) s + l_i``: critically damped (a repeated
    real root ``-sqrt(l_i)``) for ``zeta = 1``.

    Parameters
    ----------
    K : array_like, shape (..., m, m)
        Symmetric positive semi-definite stiffness (N/m or N m/rad). Zero eigenvalues are allowed
        (an axis with no stiffness gets no damping).
    mass : None, float or array_like, shape (m,) or (..., m, m), optional
        Inertia. ``None`` is unit mass per axis; a positive scalar is an isotropic mass; a vector
        is a diagonal inertia; a matrix must be SPD and broadcast against ``K``.
    zeta : float, optional
        Damping ratio, ``>= 0`` (1 = critical damping).
    check : bool, optional
        Validate the inputs (default). ``False`` skips every check for a control loop that
        feeds one SPD ``K`` per step from a trusted source (an SPD-pDMP rollout) with
        ``mass=None``: about 3x cheaper for one 3x3; negative eigenvalues are then clipped to 0.

    Returns
    -------
    D : ndarray, shape (..., m, m)
        Symmetric positive semi-definite damping (N s/m).

    Raises
    ------
    ValueError
        If ``K`` is not square, symmetric and PSD, has NaN, ``mass`` is not SPD or does not
        broadcast, or ``zeta`` is negative or not finite.
    """
    if not check and mass is None:
        lam, vec = _eigh(np.asarray(K, dtype=float))
        return (vec * (2.0 * float(zeta) * np.sqrt(np.maximum(lam, 0.0)))[..., None, :]) @ _mT(vec)
    k = _as_square(K, "K")
    m = k.shape[-1]
    if isinstance(zeta, bool) or not isinstance(zeta, (int, float, np.floating, np.integer)):
        raise ValueError(f"zeta: expected a real number, got {type(zeta).__name__}")
    if not math.isfinite(zeta) or zeta < 0:
        raise ValueError(f"zeta: expected a finite number >= 0, got {zeta!r}")
    two_zeta = 2.0 * float(zeta)

    if mass is None:
        lam, vec = _eigh_checked(k, "K", strict=False)
        return (vec * (two_zeta * np.sqrt(lam))[..., None, :]) @ _mT(vec)

    try:
        mass_arr = np.asarray(mass, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"mass: expected a number or an array, got {type(mass).__name__}") from exc
    if mass_arr.ndim == 0 or mass_arr.ndim == 1:
        mvec = np.broadcast_to(mass_arr, (m,)) if mass_arr.ndim == 0 else mass_arr
        if mvec.shape != (m,):
            raise ValueError(
                f"mass: expected a scalar, shape ({m},) or (..., {m}, {m}), got {mass_arr.shape}"
            )
        if not np.all(np.isfinite(mvec)) or np.any(mvec <= 0):
            raise ValueError("mass: masses must be finite and > 0")
        r = np.sqrt(mvec)
        # M^-1/2 K M^-1/2 and M^1/2 (.) M^1/2 are row/column scalings for a diagonal inertia.
        lam, vec = _eigh_checked(k / r[:, None] / r[None, :], "K", strict=False)
        s = (vec * (two_zeta * np.sqrt(lam))[..., None, :]) @ _mT(vec)
        return s * r[:, None] * r[None, :]

    mm = _as_square(mass_arr, "mass")
    if mm.shape[-1] != m:
        raise ValueError(f"mass: expected shape (..., {m}, {m}) to match K, got {mm.shape}")
    try:
        np.broadcast_shapes(mm.shape, k.shape)
    except ValueError as exc:
        raise ValueError(f"mass: shape {mm.shape} does not broadcast with K {k.shape}") from exc
    mlam, mvec_ = _eigh_checked(mm, "mass", strict=True)
    r = np.sqrt(mlam)
    half = (mvec_ * r[..., None, :]) @ _mT(mvec_)
    ihalf = (mvec_ / r[..., None, :]) @ _mT(mvec_)
    kt = ihalf @ k @ ihalf
    lam, vec = _eigh_checked(0.5 * (kt + _mT(kt)), "K", strict=False)
    d = half @ ((vec * (two_zeta * np.sqrt(lam))[..., None, :]) @ _mT(vec)) @ half
    return 0.5 * (d + _mT(d))


class StiffnessEllipsoid(NamedTuple):
    """Principal geometry of stiffness matrices; unpacks as ``radii, rotation``.

    Attributes
    ----------
    radii : ndarray, shape (..., m)
        Semi-axis lengths, largest first.
    rotation : ndarray, shape (..., m, m)
        Proper rotation (``det = +1``) whose column ``j`` is the principal axis of ``radii[j]``;
        ``K = rotation @ diag(l) @ rotation.T``.
    """

    radii: Array
    rotation: Array

    @property
    def quaternion(self) -> Array:
        """Orientation of the ellipsoid as a unit quaternion ``(..., 4)`` w, x, y, z (m = 3)."""
        if self.rotation.shape[-1] != 3:
            raise ValueError("quaternion: only defined for 3x3 stiffness matrices")
        return quaternion_from_matrix(self.rotation)


def stiffness_ellipsoid(
    K: ArrayLike,
    scale: Literal["eigenvalue", "sqrt", "compliance"] = "eigenvalue",
) -> StiffnessEllipsoid:
    """Principal axes and a proper rotation of stiffness matrices, for viewers.

    ``K = R diag(l) R^T`` with eigenvalues ``l`` sorted in decreasing order. The columns of ``R``
    are the principal axes; each column's sign is chosen so that its largest-magnitude
    component is positive (for ``j < m-1``) and the last column is flipped if needed so that
    ``det R = +1``. The sign choice only changes the rotation, never the ellipsoid.

    Parameters
    ----------
    K : array_like, shape (..., m, m)
        Symmetric positive semi-definite stiffness.
    scale : {"eigenvalue", "sqrt", "compliance"}, optional
        Radii = ``l`` (the force ellipsoid ``{K u : |u| = 1}``, N/m), ``sqrt(l)``, or
        ``1/sqrt(l)`` (the energy level set ``x^T K x = 1``; needs SPD ``K``).

    Returns
    -------
    StiffnessEllipsoid
        ``(radii (..., m), rotation (..., m, m))``; ``.quaternion`` gives w, x, y, z for m = 3.
    """
    k = _as_square(K, "K")
    if scale not in ("eigenvalue", "sqrt", "compliance"):
        raise ValueError(
            f"scale: unknown scale {scale!r}; expected one of 'eigenvalue', 'sqrt', 'compliance'"
        )
    lam, vec = _eigh_checked(k, "K", strict=scale == "compliance")
    lam = lam[..., ::-1]
    vec = vec[..., :, ::-1]
    # Deterministic signs: largest-magnitude entry of each axis positive, then fix handedness.
    idx = np.argmax(np.abs(vec), axis=-2)[..., None, :]
    sign = np.sign(np.take_along_axis(vec, idx, axis=-2))
    sign = np.where(sign == 0, 1.0, sign)
    vec = vec * sign
    det = np.linalg.det(vec)
    vec[..., :, -1] *= np.where(det < 0, -1.0, 1.0)[..., None]
    if scale == "eigenvalue":
        radii = lam
    elif scale == "sqrt":
        radii = np.sqrt(lam)
    else:
        radii = 1.0 / np.sqrt(lam)
    return StiffnessEllipsoid(radii=radii, rotation=vec)


class CircleFit(NamedTuple):
    """A circle in 3-D: ``center (3,)``, unit ``axis (3,)`` (normal of its plane), ``radius``."""

    center: Array
    axis: Array
    radius: float


def _as_points(x: ArrayLike, name: str, min_rows: int) -> Array:
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected an array of numbers, got {type(x).__name__}") from exc
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"{name}: expected shape (T, 3), got {arr.shape}")
    if arr.shape[0] < min_rows:
        raise ValueError(f"{name}: expected at least {min_rows} samples, got {arr.shape[0]}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: contains NaN or infinite values")
    return arr


def _as_vec3(x: ArrayLike, name: str, *, unit: bool) -> Array:
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected 3 numbers, got {type(x).__name__}") from exc
    if arr.shape != (3,):
        raise ValueError(f"{name}: expected shape (3,), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: contains NaN or infinite values")
    if unit:
        n = float(np.linalg.norm(arr))
        if n <= np.finfo(float).tiny:
            raise ValueError(f"{name}: must be a non-zero vector")
        arr = arr / n
    return arr


def _plane_basis(axis: Array) -> tuple[Array, Array]:
    """Two unit vectors completing ``axis`` to a right-handed frame ``(e1, e2, axis)``."""
    helper = np.eye(3)[int(np.argmin(np.abs(axis)))]
    e1 = np.cross(helper, axis)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(axis, e1)


def fit_circle(
    positions: ArrayLike, *, center: ArrayLike | None = None, axis: ArrayLike | None = None
) -> CircleFit:
    """Fit a circle to 3-D points (plane by SVD, then an algebraic least-squares circle).

    The plane normal is the least-significant singular vector of the centred points (unless
    ``axis`` is given); in that plane the circle ``|u - c|^2 = r^2`` is fitted linearly
    (Kasa's fit), which also works on arcs. The sign of an estimated axis is chosen so that the
    points turn positively (counter-clockwise, right-hand rule) about it from first to last.

    Parameters
    ----------
    positions : array_like, shape (T, 3)
        Points on (or near) the circle, T >= 3.
    center : array_like, shape (3,), optional
        Known centre; then only the axis (if missing) and the radius are estimated.
    axis : array_like, shape (3,), optional
        Known axis (any length); its sign is kept.

    Returns
    -------
    CircleFit
    """
    p = _as_points(positions, "positions", 3)
    c_given = None if center is None else _as_vec3(center, "center", unit=False)
    a_given = None if axis is None else _as_vec3(axis, "axis", unit=True)
    mean = p.mean(axis=0) if c_given is None else c_given
    if a_given is None:
        _, sv, vt = np.linalg.svd(p - mean, full_matrices=False)
        if sv[1] <= 1e-9 * max(sv[0], np.finfo(float).tiny):
            raise ValueError(
                "positions: points are collinear or identical; they do not span a circle"
            )
        n = vt[2]
    else:
        n = a_given
    e1, e2 = _plane_basis(n)
    rel = p - mean
    uv = np.stack([rel @ e1, rel @ e2], axis=-1)
    if c_given is None:
        # |u|^2 = 2 c.u + (r^2 - |c|^2): linear in (c, r^2 - |c|^2)
        a = np.column_stack([2.0 * uv, np.ones(len(uv))])
        b = np.sum(uv * uv, axis=1)
        sol, _, rank, _ = np.linalg.lstsq(a, b, rcond=None)
        if rank < 3:
            raise ValueError("positions: points are collinear in the plane of the circle")
        c_uv = sol[:2]
        c3 = mean + c_uv[0] * e1 + c_uv[1] * e2
        uv = uv - c_uv
    else:
        c3 = c_given
    radius = float(np.mean(np.linalg.norm(uv, axis=1)))
    if radius <= np.finfo(float).tiny:
        raise ValueError("positions: all points coincide with the circle centre")
    if a_given is None:
        ang = np.unwrap(np.arctan2(uv[:, 1], uv[:, 0]))
        if ang[-1] < ang[0]:
            n = -n
    return CircleFit(center=c3, axis=n, radius=radius)


def wheel_angle(
    positions: ArrayLike, *, center: ArrayLike | None = None, axis: ArrayLike | None = None
) -> Array:
    """Angle ``theta_t`` (rad, unwrapped, ``theta_0 = 0``) of points around a wheel.

    Measured right-handed about ``axis`` from the first sample; centre and axis come from
    :func:`fit_circle` when not given (then the demonstrated rotation is positive).

    Parameters
    ----------
    positions : array_like, shape (T, 3)
    center, axis : array_like, shape (3,), optional

    Returns
    -------
    theta : ndarray, shape (T,)
    """
    p = _as_points(positions, "positions", 1)
    if center is None or axis is None:
        fit = fit_circle(p, center=center, axis=axis)
        c, n = fit.center, fit.axis
    else:
        c, n = _as_vec3(center, "center", unit=False), _as_vec3(axis, "axis", unit=True)
    e1, e2 = _plane_basis(n)
    rel = p - c
    u, v = rel @ e1, rel @ e2
    if np.any(np.hypot(u, v) <= 1e-12 * max(1.0, float(np.abs(rel).max(initial=0.0)))):
        raise ValueError("positions: a sample lies on the wheel axis; its angle is undefined")
    ang = np.unwrap(np.arctan2(v, u))
    return ang - ang[0]


def drilling_stiffness_profile(
    positions: ArrayLike,
    orientations: ArrayLike,
    *,
    k_max: float = 3000.0,
    k_min: float = 300.0,
    center: ArrayLike | None = None,
    axis: ArrayLike | None = None,
) -> Array:
    """Stiffness profile of the rotary-handle (drilling) task, docs/method.md#drilling.

    .. math::

        K^{ee}_t = \\mathrm{blockdiag}\\big(R(\\theta_t) K_0 R(\\theta_t)^T,\\; k_{max}\\big),
        \\quad K_0 = \\mathrm{diag}(k_{max}, k_{min}), \\qquad
        K_t = R_t K^{ee}_t R_t^T

    ``theta_t`` is the angle of the demonstrated position around the wheel from the start
    (:func:`wheel_angle`), ``R(theta)`` the planar rotation in the end-effector x-y plane and
    ``R_t`` the end-effector orientation. The eigenvalues of every ``K_t`` are
    ``(k_max, k_max, k_min)``.

    Parameters
    ----------
    positions : array_like, shape (T, 3)
        End-effector positions (m) on the wheel.
    orientations : array_like, shape (T, 4)
        End-effector orientations as unit quaternions w, x, y, z (tolerance ``UNIT_TOL``).
    k_max, k_min : float, optional
        Stiff and compliant values (N/m), ``k_max >= k_min > 0``.
    center, axis : array_like, shape (3,), optional
        Wheel centre and axis; estimated by :func:`fit_circle` when not given.

    Returns
    -------
    K : ndarray, shape (T, 3, 3)
        SPD stiffness in the world (base) frame.
    """
    p = _as_points(positions, "positions", 1)
    try:
        q = np.asarray(orientations, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"orientations: expected an array of numbers, got {type(orientations).__name__}"
        ) from exc
    if q.shape != (p.shape[0], 4):
        raise ValueError(
            f"orientations: expected shape ({p.shape[0]}, 4) to match positions, got {q.shape}"
        )
    if not np.all(np.isfinite(q)):
        raise ValueError("orientations: contains NaN or infinite values")
    qn = np.linalg.norm(q, axis=1)
    if np.any(np.abs(qn - 1.0) > UNIT_TOL):
        i = int(np.argmax(np.abs(qn - 1.0)))
        raise ValueError(f"orientations: quaternion at index {i} is not unit (|q| = {qn[i]:.6g})")
    for name, val in (("k_max", k_max), ("k_min", k_min)):
        if isinstance(val, bool) or not isinstance(val, (int, float, np.floating, np.integer)):
            raise ValueError(f"{name}: expected a number, got {type(val).__name__}")
        if not np.isfinite(val) or val <= 0:
            raise ValueError(f"{name}: expected a finite stiffness > 0, got {val!r}")
    if k_min > k_max:
        raise ValueError(f"k_min: must not exceed k_max ({k_min!r} > {k_max!r})")

    theta = wheel_angle(p, center=center, axis=axis)
    c, s = np.cos(theta), np.sin(theta)
    # R(theta) diag(k_max, k_min) R(theta)^T = k_min I + (k_max - k_min) u u^T, u = (c, s)
    dk = float(k_max) - float(k_min)
    kee = np.zeros((p.shape[0], 3, 3))
    kee[:, 0, 0] = k_min + dk * c * c
    kee[:, 1, 1] = k_min + dk * s * s
    kee[:, 0, 1] = kee[:, 1, 0] = dk * c * s
    kee[:, 2, 2] = k_max
    r = matrix_from_quaternion(q / qn[:, None])
    out = r @ kee @ _mT(r)
    return 0.5 * (out + _mT(out))
