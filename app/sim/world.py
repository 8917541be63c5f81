"""One simulated world: a PyBullet DIRECT client with the Panda and one task scene, at 1 kHz.

A :class:`World` is used from one thread only (the one that built it). :class:`RunGuard`
watches every step for NaN and runaway motion so a bad model or target ends the run with a
status instead of an exception or a frozen service.
"""

from __future__ import annotations

import logging
import math
import os
from dataclasses import dataclass
from typing import Any

import numpy as np

from .robot import VELOCITY_LIMITS, Array, Panda, RobotState
from .scenes import Scene, build_scene, check_scene

logger = logging.getLogger(__name__)

#: Physics and control period (s): 1 kHz.
DT = 1e-3
GRAVITY = 9.81


_pybullet: Any = None


def import_pybullet() -> Any:
    """``pybullet``, imported with its build banner ("pybullet build time: ...", printed by
    its C code on stderr) silenced at the file-descriptor level: a command line's stderr
    carries the studio's messages only."""
    global _pybullet
    if _pybullet is not None:
        return _pybullet
    import sys

    if "pybullet" in sys.modules:
        _pybullet = sys.modules["pybullet"]
        return _pybullet
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError):  # no usable stderr: nothing to silence
        import pybullet

        _pybullet = pybullet
        return pybullet
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), 2)
            import pybullet
    finally:
        os.dup2(saved, 2)
        os.close(saved)
    _pybullet = pybullet
    return pybullet


class World:
    """PyBullet client + Panda + scene. Call :meth:`close` (or use ``with``) to free it."""

    def __init__(self, scene: str) -> None:
        pybullet = import_pybullet()
        check_scene(scene)
        self.pb: Any = pybullet
        self.client = int(pybullet.connect(pybullet.DIRECT))
        try:
            pybullet.setGravity(0.0, 0.0, -GRAVITY, physicsClientId=self.client)
            pybullet.setTimeStep(DT, physicsClientId=self.client)
            self.robot = Panda(pybullet, self.client)
            self.scene: Scene = build_scene(scene, pybullet, self.client, self.robot.uid)
        except Exception:
            pybullet.disconnect(physicsClientId=self.client)
            raise
        self.time = 0.0
        self._closed = False

    def __enter__(self) -> World:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self.pb.disconnect(physicsClientId=self.client)

    def place(self, position: Array, orientation: Array) -> float:
        """Put the arm at rest at a pose (IK near the scene's posture) and the object under it.

        Returns the IK position residual (m): large when the pose is out of reach.
        """
        q, residual = self.robot.inverse_kinematics(
            position, orientation, rest=self.scene.rest_posture
        )
        self.robot.reset(q)
        self.scene.grasp(self.robot.read().position)
        return residual

    def step(self, robot_state: RobotState, tau: Array) -> None:
        """Apply the scene loads, the grip spring and the torques (9,), then advance DT."""
        self.scene.pre_step(DT)
        self.scene.apply_grip(robot_state)
        self.robot.apply_torques(tau)
        self.pb.stepSimulation(physicsClientId=self.client)
        self.time += DT


@dataclass
class RunGuard:
    """Stops a run on NaN, runaway joint speed or a lost reference, with a readable reason."""

    #: joint speed allowed, as a multiple of the Panda's velocity limits
    velocity_factor: float = 2.0
    #: position error (m) beyond which the run counts as lost if it lasts ``lost_time`` (s)
    lost_error: float = 0.3
    lost_time: float = 0.5
    status: str = "running"
    reason: str = ""
    _lost_for: float = 0.0

    def check(self, state: RobotState, tau: Array, position_error: float, dt: float) -> bool:
        """True while the run may go on; otherwise ``status`` and ``reason`` say why not."""
        # a sum is finite only where every term is (one reduction a step, not three)
        if not math.isfinite(
            float(state.q.sum()) + float(state.qd.sum()) + float(tau.sum()) + position_error
        ):
            return self.stop("nan", "the simulation produced NaN (state or torque)")
        speed = np.abs(state.qd[:7]) / VELOCITY_LIMITS
        if float(speed.max()) > self.velocity_factor:
            j = int(np.argmax(speed))
            return self.stop(
                "runaway",
                f"joint {j + 1} moved at {abs(state.qd[j]):.2f} rad/s, more than "
                f"{self.velocity_factor:g}x its limit {VELOCITY_LIMITS[j]:g} rad/s",
            )
        self._lost_for = self._lost_for + dt if position_error > self.lost_error else 0.0
        if self._lost_for >= self.lost_time:
            return self.stop(
                "tracking_lost",
                f"the hand stayed more than {self.lost_error:g} m from its reference for "
                f"{self.lost_time:g} s (target out of reach?)",
            )
        return True

    def stop(self, status: str, reason: str) -> bool:
        self.status, self.reason = status, reason
        logger.info("run stopped: %s (%s)", status, reason)
        return False
