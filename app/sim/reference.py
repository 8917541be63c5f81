"""The replay reference: a skill's rollout sampled at the replay's dt, with twist and gains."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .controller import CartesianImpedanceController, Command, damping_batch
from .robot import Array
from .rotations import angular_velocity_from_quats


@dataclass
class Reference:
    """A sampled reference at REPLAY_DT: pose, twist, stiffness and damping per sample."""

    position: Array
    orientation: Array
    velocity: Array
    angular_velocity: Array
    stiffness: Array
    damping: Array
    has_stiffness: bool
    #: equilibrium the controller pulls to, when it is not the skill's position (saw)
    setpoint: Array | None = None
    setpoint_velocity: Array | None = None

    def __len__(self) -> int:
        return len(self.position)

    def position_at(self, i: int, frac: float) -> Array:
        j = min(i + 1, len(self) - 1)
        return (1.0 - frac) * self.position[i] + frac * self.position[j]

    def command(self, i: int, frac: float) -> Command:
        """Linear interpolation between samples ``i`` and ``i + 1`` (``frac`` in [0, 1))."""
        j = min(i + 1, len(self) - 1)
        a, b = 1.0 - frac, frac
        q = a * self.orientation[i] + b * self.orientation[j]
        p = self.position if self.setpoint is None else self.setpoint
        v = self.velocity if self.setpoint_velocity is None else self.setpoint_velocity
        return Command(
            a * p[i] + b * p[j],
            q / np.linalg.norm(q),
            a * v[i] + b * v[j],
            a * self.angular_velocity[i] + b * self.angular_velocity[j],
            a * self.stiffness[i] + b * self.stiffness[j],
            a * self.damping[i] + b * self.damping[j],
        )


def skill_reference(
    skill: Any,
    n: int,
    dt: float,
    controller: CartesianImpedanceController,
    default_orientation: Array | None = None,
) -> Reference:
    """The skill's rollout (``n`` samples at ``dt`` from phase 0) with its twist and gains.

    A skill without orientation holds ``default_orientation``; a task-plane stiffness
    (2, 2) acts in base x-y, with the controller's constant stiffness along z.
    """
    with np.errstate(all="ignore"):  # a diverging model is reported below, not warned about
        out = skill.rollout(n, dt=dt)
    if "position" not in out:
        raise ValueError("skill: replay needs a skill with a position channel")
    pos = np.asarray(out["position"], dtype=float)
    if "orientation" in out:
        ori = np.asarray(out["orientation"], dtype=float)
    else:
        if default_orientation is None:
            raise ValueError("skill: no orientation channel and no default orientation")
        ori = np.broadcast_to(np.asarray(default_orientation, dtype=float), (len(pos), 4)).copy()
    if pos.shape != (n, 3) or ori.shape != (n, 4):
        raise ValueError(f"skill: unexpected rollout shapes {pos.shape}, {ori.shape}")
    if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(ori))):
        raise FloatingPointError("the skill's rollout contains NaN or infinite values")
    ori = ori / np.linalg.norm(ori, axis=1, keepdims=True)
    has_k = "stiffness" in out and out["stiffness"] is not None
    if has_k:
        k = np.asarray(out["stiffness"], dtype=float)
        if k.shape == (n, 2, 2):
            k2 = k
            k = np.zeros((n, 3, 3))
            k[:, :2, :2] = k2
            k[:, 2, 2] = controller.gains.translational_stiffness
        if k.shape != (n, 3, 3) or not np.all(np.isfinite(k)):
            raise FloatingPointError(
                "the skill's stiffness rollout is not a finite (n, 3, 3) array"
            )
        k = 0.5 * (k + np.swapaxes(k, 1, 2))
        try:
            d = damping_batch(k, controller.gains.mass)
        except ValueError as exc:  # not SPD: the model cannot be run
            raise FloatingPointError(f"the skill's stiffness is unusable: {exc}") from exc
    else:
        k0, d0 = controller.constant_stiffness()
        k = np.broadcast_to(k0, (n, 3, 3)).copy()
        d = np.broadcast_to(d0, (n, 3, 3)).copy()
    vel = np.gradient(pos, dt, axis=0) if n > 1 else np.zeros((n, 3))
    return Reference(pos, ori, vel, angular_velocity_from_quats(ori, dt), k, d, has_k)
