"""Cartesian impedance control of the Panda and its small-array maths (docs/method.md).

    f_p = K_p (x_d - x_a) + D_p (xd_d - xd_a)
    f_o = K_o Log(Q_d Q_a^-1) + D_o (w_d - w_a)
    tau = J^T [f_p; f_o] + N^T (k_n (q_rest - q) - d_n qd) + g(q) + c(q, qd)

with D_p from K_p by double diagonalisation (``rpdmp.impedance.damping_from_stiffness``), a
nullspace posture term projected by N = I - J^+ J, gravity and Coriolis torques from PyBullet's
inverse dynamics, and torques clamped at the Panda's limits. Everything per step is plain numpy
on 3- to 9-vectors (scipy's Rotation costs ~100 us per call, too slow for a 1 kHz loop).
Quaternions are w, x, y, z.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from .robot import HOME_Q, TORQUE_LIMITS, VELOCITY_LIMITS, Array, RobotState
from .rotations import orientation_error_single


# ---------------------------------------------------------------------- damping
def damping_batch(stiffness: Array, mass: float) -> Array:
    """Damping ``[..., 3, 3]`` for stiffness ``[..., 3, 3]`` by double diagonalisation.

    :func:`rpdmp.impedance.damping_from_stiffness` with an isotropic nominal ``mass`` (kg):
    critical damping, mode by mode.
    """
    from rpdmp.impedance import damping_from_stiffness

    return np.asarray(damping_from_stiffness(np.asarray(stiffness, dtype=float), mass=float(mass)))


# ---------------------------------------------------------------------- the controller
@dataclass
class ImpedanceGains:
    """Gains that do not come from the skill.

    ``translational_stiffness`` is the constant K_p (N/m) when the skill has no stiffness
    channel; ``mass`` (kg) and ``rotational_inertia`` (kg m^2) are the nominal inertias the
    double diagonalisation uses for critical damping.
    """

    translational_stiffness: float = 2000.0
    mass: float = 2.0
    orientation_stiffness: float = 300.0
    rotational_inertia: float = 0.05
    nullspace_stiffness: float = 10.0
    nullspace_damping: float = 2.0
    #: Damping applied in joint space to every arm joint (N m s/rad), on top of the task terms.
    joint_damping: float = 0.2
    #: Saturation of the Cartesian errors fed to the springs (m, rad).
    max_position_error: float = 0.1
    max_orientation_error: float = 0.5
    #: Bound on the commanded wrench (N, N m): a reference moving too fast for the arm is
    #: followed with bounded force (and then stops with a status) instead of maximal torques.
    max_force: float = 150.0
    max_torque: float = 20.0
    #: Beyond this fraction of a joint's velocity limit, extra joint damping (N m s/rad, the
    #: wrist joints get a fifth) brakes it: the controller respects the Panda's speed limits.
    velocity_limit_fraction: float = 0.8
    velocity_limit_damping: float = 40.0


@dataclass
class Command:
    """Desired pose, twist and translational impedance for one control step (world frame)."""

    position: Array
    orientation: Array  # w, x, y, z
    linear_velocity: Array
    angular_velocity: Array
    stiffness: Array  # (3, 3) N/m
    damping: Array  # (3, 3) N s/m


class CartesianImpedanceController:
    """Torques for the Panda from a :class:`Command` (see the module docstring for the law).

    The Cartesian errors are saturated (``max_position_error``, ``max_orientation_error``)
    so that a reference out of reach pulls the arm with a bounded force instead of
    slamming it into its torque limits.
    """

    def __init__(self, gains: ImpedanceGains | None = None, rest: ArrayLike | None = None) -> None:
        self.gains = ImpedanceGains() if gains is None else gains
        self.rest = HOME_Q.copy() if rest is None else np.asarray(rest, dtype=float).copy()
        g = self.gains
        self.k_o = float(g.orientation_stiffness)
        self.d_o = 2.0 * float(np.sqrt(g.orientation_stiffness * g.rotational_inertia))
        self.last_wrench = np.zeros(6)
        self._eye7 = np.eye(7)
        self._reg = 1e-4 * np.eye(6)
        self._qd_soft = g.velocity_limit_fraction * VELOCITY_LIMITS
        self._limit_damping = np.array(
            [g.velocity_limit_damping] * 4 + [0.2 * g.velocity_limit_damping] * 3
        )
        self._cache_k: Array | None = None
        self._cache_d = np.zeros((3, 3))

    def constant_stiffness(self) -> tuple[Array, Array]:
        """The constant (K_p, D_p) used when a skill has no stiffness channel."""
        k = self.gains.translational_stiffness * np.eye(3)
        return k, damping_batch(k, self.gains.mass)

    def damping(self, stiffness: Array) -> Array:
        """D_p for K_p by double diagonalisation; reuses the last result while K_p is unchanged."""
        if self._cache_k is None or not np.array_equal(stiffness, self._cache_k):
            self._cache_k = stiffness.copy()
            self._cache_d = damping_batch(stiffness, self.gains.mass)
        return self._cache_d

    def torques(
        self,
        state: RobotState,
        jacobian: Array,
        bias: Array,
        cmd: Command,
        finger: Callable[[Array, Array], Array],
    ) -> Array:
        """Clamped joint torques (9,) for arm and fingers."""
        g = self.gains
        e_p = cmd.position - state.position
        n_p = math.sqrt(float(e_p @ e_p))
        if n_p > g.max_position_error:
            e_p *= g.max_position_error / n_p
        e_o = orientation_error_single(cmd.orientation, state.orientation)
        n_o = math.sqrt(float(e_o @ e_o))
        if n_o > g.max_orientation_error:
            e_o *= g.max_orientation_error / n_o
        wrench = np.empty(6)
        wrench[:3] = cmd.stiffness @ e_p + cmd.damping @ (
            cmd.linear_velocity - state.linear_velocity
        )
        wrench[3:] = self.k_o * e_o + self.d_o * (cmd.angular_velocity - state.angular_velocity)
        f_n = math.sqrt(float(wrench[:3] @ wrench[:3]))
        if f_n > g.max_force:
            wrench[:3] *= g.max_force / f_n
        m_n = math.sqrt(float(wrench[3:] @ wrench[3:]))
        if m_n > g.max_torque:
            wrench[3:] *= g.max_torque / m_n
        self.last_wrench = wrench
        q, qd = state.q[:7], state.qd[:7]
        jt = jacobian.T
        tau = jt @ wrench
        # Nullspace posture term, projected with a damped pseudo-inverse (no effect on the task).
        j_pinv = jt @ np.linalg.inv(jacobian @ jt + self._reg)
        posture = g.nullspace_stiffness * (self.rest - q) - g.nullspace_damping * qd
        tau += posture - jt @ (j_pinv.T @ posture)
        tau -= g.joint_damping * qd
        # Soft joint-speed limit: extra damping on any joint beyond a fraction of its limit.
        excess = qd - np.clip(qd, -self._qd_soft, self._qd_soft)
        tau -= self._limit_damping * excess
        out = np.empty(9)
        out[:7] = np.clip(tau + bias[:7], -TORQUE_LIMITS, TORQUE_LIMITS)
        out[7:] = bias[7:9] + finger(state.q, state.qd)
        return out
