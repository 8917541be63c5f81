"""Kinesthetic teaching: a virtual hand pulls the compliant, gravity-compensated arm.

The hand is a 6-DoF spring-damper from the end-effector to a target pose (about
300 N/m and 30 N s/m is a stable teaching model), with force and torque limits so that a
target out of reach stretches the arm instead of throwing it. The arm itself only gets gravity
and Coriolis compensation, joint damping (so it stops when the hand lets go) and a weak
nullspace posture term. The :class:`ScriptedDrillTeacher` moves the hand target like a person
turning the handwheel: a wavering rate and small tremor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .robot import TORQUE_LIMITS, VELOCITY_LIMITS, Array, RobotState
from .rotations import orientation_error_single, quat_from_rotvec_single, quat_multiply_single
from .scenes import DrillScene


@dataclass
class VirtualHand:
    """Spring-damper hand with saturation (SI units)."""

    stiffness: float = 300.0
    damping: float = 30.0
    rot_stiffness: float = 20.0
    rot_damping: float = 1.5
    max_force: float = 80.0
    max_torque: float = 10.0

    def wrench(
        self,
        state: RobotState,
        position: Array,
        orientation: Array,
        velocity: Array | None = None,
    ) -> Array:
        """Wrench (6,) [force; torque] the hand applies to the end-effector, world frame.

        ``velocity`` is the target's own velocity: the damping then acts on the hand's speed
        relative to the target (a hand that follows a moving target does not brake it).
        """
        v = state.linear_velocity if velocity is None else state.linear_velocity - velocity
        f = self.stiffness * (position - state.position) - self.damping * v
        m = self.rot_stiffness * orientation_error_single(orientation, state.orientation)
        m -= self.rot_damping * state.angular_velocity
        nf, nm = math.sqrt(float(f @ f)), math.sqrt(float(m @ m))
        if nf > self.max_force:
            f *= self.max_force / nf
        if nm > self.max_torque:
            m *= self.max_torque / nm
        return np.concatenate([f, m])


_DAMPED_EYE6 = 1e-4 * np.eye(6)


@dataclass
class TeachingArm:
    """The arm's own torques while it is taught: compensation, damping, posture."""

    joint_damping: float = 2.0
    wrist_damping: float = 0.5
    posture_stiffness: float = 2.0
    #: beyond this fraction of a joint's speed limit, extra damping (N m s/rad) brakes it
    velocity_limit_fraction: float = 0.8
    velocity_limit_damping: float = 20.0

    def torques(
        self, state: RobotState, jacobian: Array, bias: Array, rest: Array, fingers: Array
    ) -> Array:
        """Motor torques (9,), clamped at the Panda's limits."""
        q, qd = state.q[:7], state.qd[:7]
        damp = self._damping()
        jjt = jacobian @ jacobian.T + _DAMPED_EYE6
        # the posture pull projected into the nullspace, (I - J^T (J J^T)^-1 J) x, without
        # forming the 7 x 7 projector (the loop runs at 1 kHz)
        pull = self.posture_stiffness * (rest - q)
        pull -= jacobian.T @ np.linalg.solve(jjt, jacobian @ pull)
        tau = bias[:7] - damp * qd + pull
        soft = self.velocity_limit_fraction * VELOCITY_LIMITS
        tau -= self.velocity_limit_damping * (qd - np.minimum(np.maximum(qd, -soft), soft))
        out = np.empty(9)
        out[:7] = np.minimum(np.maximum(tau, -TORQUE_LIMITS), TORQUE_LIMITS)
        out[7:] = bias[7:9] + fingers
        return out

    def _damping(self) -> Array:
        """Joint damping (7,) N m s/rad, built once for the gains in use."""
        key = (self.joint_damping, self.wrist_damping)
        cached = self.__dict__.get("_damping_cache")
        if cached is None or cached[0] != key:
            cached = (key, np.array([self.joint_damping] * 4 + [self.wrist_damping] * 3))
            self.__dict__["_damping_cache"] = cached
        return cached[1]


class SmoothNoise:
    """Band-limited noise (a first-order low-pass of white noise), unit-free, per dimension."""

    def __init__(self, rng: np.random.Generator, dim: int, scale: float, cutoff_hz: float):
        self.rng, self.scale = rng, float(scale)
        self.alpha = 1.0 - math.exp(-2.0 * math.pi * cutoff_hz * 1e-3)
        self.value = np.zeros(dim)
        self._gain = math.sqrt((2.0 - self.alpha) / self.alpha)  # keeps the output std ~ scale

    def step(self) -> Array:
        w = self.rng.standard_normal(self.value.shape) * self.scale * self._gain
        self.value += self.alpha * (w - self.value)
        return self.value


class ScriptedDrillTeacher:
    """A person turning the handwheel ``periods`` times: wavering rate, wrist wobble, tremor.

    Call :meth:`target` every 1 ms step; it returns the hand target (position, orientation).
    """

    def __init__(
        self,
        scene: DrillScene,
        *,
        period: float = 2.5,
        rng: np.random.Generator,
        wobble: float = 0.30,
        tremor: float = 0.001,
    ) -> None:
        self.scene = scene
        self.rate = 1.0 / period
        self.rng = rng
        self.wobble = wobble
        self.phase_offsets = rng.uniform(0.0, 2.0 * math.pi, size=2)
        self.theta = scene.start_angle
        self.turned = 0.0
        self.time = 0.0
        self.pos_noise = SmoothNoise(rng, 3, tremor, 3.0)
        self.rot_noise = SmoothNoise(rng, 3, 0.01, 2.0)
        # The hand leads the knob slightly: it has to pull the wheel against its load.
        self.lead = 0.15

    @property
    def cycles(self) -> float:
        """Turns the hand has made so far (the wheel's own turns lag them)."""
        return self.turned / (2.0 * math.pi)

    def current_rate(self) -> float:
        t, (a, b) = self.time, self.phase_offsets
        ramp = min(1.0, self.time / 0.8)  # a person starts gently
        wave = (
            1.0
            + 0.08 * math.sin(2.0 * math.pi * t / 7.3 + a)
            + 0.04 * math.sin(2.0 * math.pi * t / 3.1 + b)
        )
        return self.rate * wave * (0.3 + 0.7 * ramp)

    def target(self, dt: float) -> tuple[Array, Array]:
        self.time += dt
        d = 2.0 * math.pi * self.current_rate() * dt
        self.turned += d
        self.theta += d
        th = self.theta + self.lead * min(1.0, self.time / 0.8)
        rel = self.turned
        pos = self.scene.grip_at(th) + self.pos_noise.step()
        orient = self.scene.hand_orientation(
            th, wobble=self.wobble * math.sin(rel), tilt=0.08 * math.sin(2.0 * rel)
        )
        orient = quat_multiply_single(quat_from_rotvec_single(self.rot_noise.step()), orient)
        return pos, orient


class ScriptedWipeTeacher:
    """A person wiping a table in free space: an ellipse of ``size`` m (long, short semi-axes)
    at ``period`` s per cycle, with a wavering rate, a wrist that rolls with the stroke and
    tremor. Call :meth:`target` every 1 ms step."""

    def __init__(
        self,
        center: Array,
        orientation: Array,
        *,
        period: float = 2.0,
        rng: np.random.Generator,
        size: tuple[float, float] = (0.08, 0.05),
        tremor: float = 0.001,
    ) -> None:
        self.center = np.asarray(center, dtype=float)
        self.orientation = np.asarray(orientation, dtype=float)
        self.rate = 1.0 / period
        self.size = size
        self.phase_offset = float(rng.uniform(0.0, 2.0 * math.pi))
        self.phase = 0.0
        self.time = 0.0
        self.pos_noise = SmoothNoise(rng, 3, tremor, 3.0)

    @property
    def cycles(self) -> float:
        return self.phase / (2.0 * math.pi)

    def target(self, dt: float) -> tuple[Array, Array]:
        self.time += dt
        ramp = min(1.0, self.time / 0.8)
        wave = 1.0 + 0.06 * math.sin(2.0 * math.pi * self.time / 6.1 + self.phase_offset)
        self.phase += 2.0 * math.pi * self.rate * wave * (0.3 + 0.7 * ramp) * dt
        a, b = self.size
        # start at the ellipse's near end so the hand does not jump at t = 0
        ph = self.phase
        offset = np.array([a * (math.cos(ph) - 1.0), b * math.sin(ph), 0.0])
        pos = self.center + offset + self.pos_noise.step()
        roll = quat_from_rotvec_single(np.array([0.15 * math.sin(ph), 0.0, 0.0]))
        return pos, quat_multiply_single(roll, self.orientation)
