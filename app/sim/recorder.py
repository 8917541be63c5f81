"""Recording a simulated run as a :class:`~app.demo.Demonstration` (pose, joints, stiffness)."""

from __future__ import annotations

import time

import numpy as np

from app.demo import Demonstration

from .robot import JOINT_NAMES, Array, RobotState


class Recorder:
    """Samples the end-effector pose, joint states and (optionally) stiffness at a fixed rate.

    Storage is preallocated for ``capacity`` samples and doubles when it runs out, so a
    sample costs a few array writes (no per-sample Python objects).
    """

    def __init__(self, dt: float, *, stiffness: bool = False, capacity: int = 4096) -> None:
        if not dt > 0:
            raise ValueError(f"dt: expected a positive sample interval, got {dt!r}")
        self.dt = float(dt)
        self.with_stiffness = bool(stiffness)
        self.n = 0
        self._alloc(max(int(capacity), 16))
        self.start_ns = time.time_ns()

    def _alloc(self, cap: int) -> None:
        def grow(old: Array | None, shape: tuple[int, ...]) -> Array:
            new = np.zeros((cap, *shape))
            if old is not None:
                new[: self.n] = old[: self.n]
            return new

        self._p = grow(getattr(self, "_p", None), (3,))
        self._q = grow(getattr(self, "_q", None), (4,))
        self._jq = grow(getattr(self, "_jq", None), (9,))
        self._jv = grow(getattr(self, "_jv", None), (9,))
        self._je = grow(getattr(self, "_je", None), (9,))
        self._k = grow(getattr(self, "_k", None), (3, 3))
        self.capacity = cap

    def add(self, state: RobotState, effort: Array, stiffness: Array | None = None) -> None:
        if self.n == self.capacity:
            self._alloc(2 * self.capacity)
        i = self.n
        self._p[i] = state.position
        q = state.orientation
        # Keep the recorded quaternions continuous on S^3 (q and -q are the same rotation).
        if i and float(q @ self._q[i - 1]) < 0.0:
            q = -q
        self._q[i] = q
        self._jq[i] = state.q
        self._jv[i] = state.qd
        self._je[i] = effort
        if self.with_stiffness and stiffness is not None:
            self._k[i] = stiffness
        self.n += 1

    @property
    def positions(self) -> Array:
        return self._p[: self.n]

    @property
    def orientations(self) -> Array:
        return self._q[: self.n]

    @property
    def stiffness(self) -> Array:
        """The recorded stiffness samples (n, 3, 3) (zeros when none were given)."""
        return self._k[: self.n]

    def demonstration(
        self, *, name: str, scene: str, source: str, stiffness: Array | None = None
    ) -> Demonstration:
        """The recorded samples as a demonstration (``stiffness`` overrides the recorded one)."""
        n = self.n
        t = np.arange(n) * self.dt
        k = (
            stiffness
            if stiffness is not None
            else (self._k[:n].copy() if self.with_stiffness else None)
        )
        return Demonstration(
            t=t,
            position=self._p[:n].copy(),
            orientation=self._q[:n] / np.linalg.norm(self._q[:n], axis=1, keepdims=True),
            stiffness_t=None if k is None else t.copy(),
            stiffness=k,
            joint_t=t.copy(),
            joint_names=list(JOINT_NAMES),
            joint_positions=self._jq[:n].copy(),
            joint_velocities=self._jv[:n].copy(),
            joint_efforts=self._je[:n].copy(),
            name=name,
            robot="panda",
            scene=scene,
            source=source,
            frame_id="world",
            start_ns=self.start_ns,
        )
