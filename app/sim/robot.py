"""The simulated Franka Emika Panda: loading, state, kinematics and dynamics through PyBullet.

PyBullet orders quaternions x, y, z, w; the studio uses w, x, y, z. The conversion happens here,
in :func:`app.quaternions.xyzw_from_wxyz` and :func:`app.quaternions.wxyz_from_xyzw`.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from app.quaternions import wxyz_from_xyzw

logger = logging.getLogger(__name__)

Array = NDArray[np.float64]

#: Arm joints (0..6) and the two finger joints of pybullet_data's panda.urdf.
ARM_JOINTS: tuple[int, ...] = (0, 1, 2, 3, 4, 5, 6)
FINGER_JOINTS: tuple[int, ...] = (9, 10)
MOVABLE_JOINTS: tuple[int, ...] = ARM_JOINTS + FINGER_JOINTS
#: ``panda_grasptarget``: the point between the fingertips.
EE_LINK = 11
#: Franka's published joint torque limits (N m) for joints 1..7.
TORQUE_LIMITS = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])
#: Franka's published joint velocity limits (rad/s) for joints 1..7.
VELOCITY_LIMITS = np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61])
JOINT_LOWER = np.array([-2.9671, -1.8326, -2.9671, -3.1416, -2.9671, -0.0873, -2.9671])
JOINT_UPPER = np.array([2.9671, 1.8326, 2.9671, 0.0, 2.9671, 3.8223, 2.9671])
#: A comfortable posture with the hand in front of the robot (nullspace rest posture).
HOME_Q = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785])
JOINT_NAMES: list[str] = [f"panda_joint{i + 1}" for i in range(7)] + [
    "panda_finger_joint1",
    "panda_finger_joint2",
]
FINGER_OPEN = 0.02


@dataclass
class RobotState:
    """One reading of the arm: joints (arm + fingers) and the end-effector pose and twist."""

    q: Array  # (9,) rad / m
    qd: Array  # (9,)
    position: Array  # (3,) m, world
    orientation: Array  # (4,) w, x, y, z
    linear_velocity: Array  # (3,) m/s
    angular_velocity: Array  # (3,) rad/s


class Panda:
    """A torque-controlled Panda in a PyBullet client (fixed base at the world origin).

    Parameters
    ----------
    pb : the ``pybullet`` module (or a ``bullet_client.BulletClient``)
    client : physics client id
    """

    def __init__(self, pb: Any, client: int) -> None:
        import pybullet_data

        self.pb = pb
        self.client = client
        pb.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=client)
        self.uid = int(
            pb.loadURDF(
                "franka_panda/panda.urdf",
                useFixedBase=True,
                flags=pb.URDF_USE_INERTIA_FROM_FILE,
                physicsClientId=client,
            )
        )
        for j in range(-1, pb.getNumJoints(self.uid, physicsClientId=client)):
            # No hidden damping: the controller's dynamic model must be the simulated one.
            pb.changeDynamics(
                self.uid, j, linearDamping=0.0, angularDamping=0.0, physicsClientId=client
            )
        # The default velocity motors would fight torque control: switch them off once.
        pb.setJointMotorControlArray(
            self.uid,
            list(MOVABLE_JOINTS),
            pb.VELOCITY_CONTROL,
            forces=[0.0] * len(MOVABLE_JOINTS),
            physicsClientId=client,
        )
        self._zeros9 = [0.0] * len(MOVABLE_JOINTS)
        self.reset(HOME_Q)

    # ------------------------------------------------------------------ state
    def reset(self, q_arm: ArrayLike) -> None:
        """Teleport the arm to ``q_arm`` (7,) at rest, fingers half open."""
        q = np.asarray(q_arm, dtype=float)
        for j, v in zip(ARM_JOINTS, q, strict=True):
            self.pb.resetJointState(self.uid, j, float(v), 0.0, physicsClientId=self.client)
        for j in FINGER_JOINTS:
            self.pb.resetJointState(self.uid, j, FINGER_OPEN, 0.0, physicsClientId=self.client)

    def read(self) -> RobotState:
        pb, uid, c = self.pb, self.uid, self.client
        js = pb.getJointStates(uid, MOVABLE_JOINTS, physicsClientId=c)
        q = np.array([s[0] for s in js])
        qd = np.array([s[1] for s in js])
        ls = pb.getLinkState(
            uid, EE_LINK, computeLinkVelocity=1, computeForwardKinematics=1, physicsClientId=c
        )
        return RobotState(
            q=q,
            qd=qd,
            position=np.array(ls[4]),
            orientation=wxyz_from_xyzw(ls[5]),
            linear_velocity=np.array(ls[6]),
            angular_velocity=np.array(ls[7]),
        )

    def jacobian(self, q: Array) -> Array:
        """Geometric Jacobian (6, 7) of the end-effector (linear rows first), world frame."""
        jl, ja = self.pb.calculateJacobian(
            self.uid,
            EE_LINK,
            [0.0, 0.0, 0.0],
            q.tolist(),
            self._zeros9,
            self._zeros9,
            physicsClientId=self.client,
        )
        return np.vstack([np.asarray(jl)[:, :7], np.asarray(ja)[:, :7]])

    def bias_torques(self, q: Array, qd: Array) -> Array:
        """Gravity + Coriolis torques (9,): inverse dynamics at zero joint acceleration."""
        tau = self.pb.calculateInverseDynamics(
            self.uid, q.tolist(), qd.tolist(), self._zeros9, physicsClientId=self.client
        )
        return np.asarray(tau)

    def apply_torques(self, tau: Array) -> None:
        """Command joint torques (9,) for the next simulation step."""
        self.pb.setJointMotorControlArray(
            self.uid,
            list(MOVABLE_JOINTS),
            self.pb.TORQUE_CONTROL,
            forces=tau.tolist(),
            physicsClientId=self.client,
        )

    def finger_torques(self, q: Array, qd: Array) -> Array:
        """A stiff PD that keeps both fingers at their grasp opening (2,)."""
        return 200.0 * (FINGER_OPEN - q[7:9]) - 5.0 * qd[7:9]

    def inverse_kinematics(
        self,
        position: ArrayLike,
        orientation_wxyz: ArrayLike,
        rest: ArrayLike | None = None,
        *,
        iterations: int = 300,
    ) -> tuple[Array, float]:
        """Arm joints (7,) reaching a pose near the ``rest`` posture, and the residual (m).

        Damped least squares on the pose error with the posture pulled toward ``rest`` in the
        nullspace, joints kept inside their limits. An unreachable pose gives the closest
        reachable one (check the residual). The arm's simulated state is left unchanged.
        """
        from .rotations import orientation_error

        pb, c = self.pb, self.client
        saved = [s[0] for s in pb.getJointStates(self.uid, MOVABLE_JOINTS, physicsClientId=c)]
        rest_q = HOME_Q if rest is None else np.asarray(rest, dtype=float)
        target_p = np.asarray(position, dtype=float)
        target_q = np.asarray(orientation_wxyz, dtype=float)
        q = rest_q.copy()
        lo, hi = JOINT_LOWER + 0.02, JOINT_UPPER - 0.02
        residual = np.inf
        for _ in range(iterations):
            self.reset(q)
            ls = pb.getLinkState(self.uid, EE_LINK, computeForwardKinematics=1, physicsClientId=c)
            e = np.concatenate(
                [
                    target_p - np.asarray(ls[4]),
                    orientation_error(target_q, wxyz_from_xyzw(ls[5])),
                ]
            )
            residual = float(np.linalg.norm(e[:3]))
            if residual < 1e-5 and float(np.linalg.norm(e[3:])) < 1e-4:
                break
            jac = self.jacobian(np.array([*q, FINGER_OPEN, FINGER_OPEN]))
            jjt = jac @ jac.T + 1e-3 * np.eye(6)
            j_pinv = jac.T @ np.linalg.inv(jjt)
            step = j_pinv @ np.clip(e, -0.1, 0.1) + 0.1 * (np.eye(7) - j_pinv @ jac) @ (rest_q - q)
            q = np.clip(q + step, lo, hi)
        self.reset(saved[:7])
        return q, residual
