"""The drawn data: stored demonstrations and model rollouts, for comparison.

Scene tree::

    /demos/<id>/trail|frames|stiffness/<k>
    /models/<id>/rollout|frames|stiffness/<k>
"""

from __future__ import annotations

import logging
import math
import threading
from typing import TYPE_CHECKING, Any

import numpy as np

from .geometry import Array, ellipsoids, nearest_indices, sample_times, trail_segments
from .live import scale3

if TYPE_CHECKING:
    from viser import SceneNodeHandle, ViserServer

    from app.store import DemoStore

logger = logging.getLogger(__name__)

#: Most periods a model rollout may draw.
MAX_PERIODS = 20.0
#: Most rollout steps computed for one ``show_model`` (the step grows beyond it).
MAX_ROLLOUT_STEPS = 20000
#: Rollout step (s) unless the horizon needs more than MAX_ROLLOUT_STEPS.
ROLLOUT_DT = 0.002
#: Stiffness ellipsoids drawn over one cycle of a demo or model.
N_ELLIPSOIDS = 20
#: Pose frames drawn over one cycle of a demo or model.
N_FRAMES = 12

DEMO_COLOR = (40, 110, 230)
MODEL_COLOR = (240, 120, 20)


class ViewerUnavailableError(RuntimeError):
    """The viewer is not running (the API answers 503)."""


def check_periods(periods: Any) -> float:
    """``periods`` as a float in (0, MAX_PERIODS], else ValueError naming it."""
    try:
        value = float(periods)
    except (TypeError, ValueError):
        raise ValueError(f"periods: expected a number, got {periods!r}") from None
    if not math.isfinite(value) or not 0.0 < value <= MAX_PERIODS:
        raise ValueError(f"periods: expected a number in (0, {MAX_PERIODS:g}], got {periods!r}")
    return value


def rollout_grid(horizon: float) -> tuple[float, int]:
    """Step and number of samples covering ``horizon`` seconds (at most MAX_ROLLOUT_STEPS)."""
    dt = max(ROLLOUT_DT, horizon / MAX_ROLLOUT_STEPS)
    return dt, int(math.ceil(horizon / dt)) + 1


class DrawnData:
    """Demos and model rollouts drawn in one viser server (``server`` None: the viewer is
    off and every call raises :class:`ViewerUnavailableError`)."""

    def __init__(self, store: DemoStore, lock: threading.RLock) -> None:
        self.store = store
        self.server: ViserServer | None = None
        self._lock = lock
        self._nodes: dict[str, SceneNodeHandle] = {}  # shown data: name -> scene handle

    def attach(self, server: ViserServer | None) -> None:
        """Draw into ``server`` from now on (None: the viewer stopped; forget the nodes)."""
        with self._lock:
            self.server = server
            self._nodes.clear()

    def node_names(self) -> list[str]:
        """Names of the data nodes shown (demos and models), sorted."""
        with self._lock:
            return sorted(self._nodes)

    def node(self, name: str) -> Any:
        """The handle of a shown data node (KeyError if not shown)."""
        with self._lock:
            return self._nodes[name]

    def _require_server(self) -> ViserServer:
        server = self.server
        if server is None:
            raise ViewerUnavailableError("the 3D viewer is not running")
        return server

    def show_demo(self, demo_id: str) -> list[str]:
        """Draw a stored demo: its trail, pose frames over one cycle and, when it has a
        stiffness profile, ellipsoids at :data:`N_ELLIPSOIDS` phases. Returns the node names.

        Raises ``LookupError`` for an unknown id, :class:`ViewerUnavailableError` when off.
        """
        self._require_server()
        summary = self.store.get_demo(demo_id)
        demo = self.store.load_demo(demo_id)
        period = summary.get("period_s")
        period = float(period) if period else None
        t = np.asarray(demo.t, dtype=float)
        frames_at = nearest_indices(t, sample_times(t, N_FRAMES, period))
        stiff = None
        if demo.stiffness is not None and len(demo.stiffness):
            st = np.asarray(demo.stiffness_t, dtype=float)
            k_idx = nearest_indices(st, sample_times(st, N_ELLIPSOIDS, period))
            p_idx = nearest_indices(t, st[k_idx])
            stiff = (np.asarray(demo.position)[p_idx], np.asarray(demo.stiffness)[k_idx])
        return self._draw(
            f"/demos/{demo_id}",
            np.asarray(demo.position, dtype=float),
            np.asarray(demo.position)[frames_at],
            np.asarray(demo.orientation)[frames_at],
            stiff,
            DEMO_COLOR,
            "trail",
        )

    def show_model(self, model_id: str, periods: float = 1.0) -> list[str]:
        """Draw a stored model's rollout over ``periods`` cycles from phase 0, with pose frames
        and stiffness ellipsoids over its first cycle. Returns the node names.

        Raises ``LookupError`` for an unknown id, ``ValueError`` for bad ``periods`` or a model
        without a position channel, :class:`ViewerUnavailableError` when off.
        """
        from rpdmp import Skill

        periods = check_periods(periods)
        self._require_server()
        skill = Skill.from_dict(self.store.get_model(model_id))
        period = float(skill.period_)
        dt, n = rollout_grid(period * periods)
        out = skill.rollout(n, dt=dt)
        if "position" not in out:
            raise ValueError("model: it has no position channel to draw")
        position = np.asarray(out["position"], dtype=float)
        t = dt * np.arange(n)
        frames_at = nearest_indices(t, sample_times(t, N_FRAMES, period))
        orientation = out.get("orientation")
        if orientation is None:
            orientation = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
        stiff = None
        k = out.get("stiffness")
        if k is not None and np.shape(k)[-2:] == (3, 3):
            k_idx = nearest_indices(t, sample_times(t, N_ELLIPSOIDS, period))
            stiff = (position[k_idx], np.asarray(k)[k_idx])
        return self._draw(
            f"/models/{model_id}",
            position,
            position[frames_at],
            np.asarray(orientation, dtype=float)[frames_at],
            stiff,
            MODEL_COLOR,
            "rollout",
        )

    def clear(self) -> list[str]:
        """Remove every shown demo and model; returns the names removed."""
        with self._lock:
            names = sorted(self._nodes)
            for name in names:
                self._nodes.pop(name).remove()
        return names

    def _remove_group(self, prefix: str) -> None:
        for name in [n for n in self._nodes if n == prefix or n.startswith(prefix + "/")]:
            self._nodes.pop(name).remove()

    def _draw(
        self,
        group: str,
        trail: Array,
        frame_positions: Array,
        frame_wxyz: Array,
        stiff: tuple[Array, Array] | None,
        color: tuple[int, int, int],
        line: str,
    ) -> list[str]:
        segments = trail_segments(trail)
        ell = None if stiff is None else ellipsoids(stiff[1])
        with self._lock:
            scene = self._require_server().scene
            self._remove_group(group)
            added: dict[str, Any] = {}
            added[f"{group}/{line}"] = scene.add_line_segments(
                f"{group}/{line}", segments, color, thickness=3.0, thickness_units="screen"
            )
            added[f"{group}/frames"] = scene.add_batched_axes(
                f"{group}/frames",
                batched_wxyzs=frame_wxyz,
                batched_positions=frame_positions,
                axes_length=0.04,
                axes_radius=0.002,
            )
            if stiff is not None and ell is not None:
                for i in range(len(stiff[0])):
                    name = f"{group}/stiffness/{i:02d}"
                    added[name] = scene.add_icosphere(
                        name,
                        radius=1.0,
                        color=color,
                        subdivisions=2,
                        scale=scale3(ell.scale[i]),
                        wxyz=ell.wxyz[i],
                        position=stiff[0][i],
                        opacity=0.25,
                        cast_shadow=False,
                        receive_shadow=False,
                    )
            self._nodes.update(added)
        logger.info("3D viewer: %s shown (%d trail points)", group, len(segments) + 1)
        return sorted(added)
