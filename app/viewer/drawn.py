"""The drawn data: stored demonstrations and model rollouts, for comparison.

Scene tree::

    /demos/<id>/trail|frames|stiffness/<k>
    /models/<id>/rollout|frames|stiffness/<k>

Demonstrations are blue and reproductions orange (:data:`DEMO_COLOR`, :data:`MODEL_COLOR`),
both as thick trails; pose frames are drawn in their series' shades (not RGB axes) and the
stiffness ellipsoids at :data:`N_ELLIPSOIDS` phases of one cycle. Each demo or model is one
group (a frame node at ``/demos/<id>`` or ``/models/<id>``): "offset" moves every model group
beside the demonstrations (along -y) without redrawing. After each change the camera frames
what is shown.
"""

from __future__ import annotations

import logging
import math
import threading
from typing import TYPE_CHECKING, Any

import numpy as np

from .geometry import (
    Array,
    bounds,
    camera_framing,
    clear_view_direction,
    ellipsoids,
    frame_segments,
    nearest_indices,
    offset_direction,
    sample_times,
    trail_segments,
    view_direction,
)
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
#: Stiffness ellipsoids drawn over one cycle of a demo or model (few, so they stay apart).
N_ELLIPSOIDS = 8
#: Pose frames drawn over one cycle of a demo or model.
N_FRAMES = 12
#: Trail width (screen pixels): visible at the default camera.
TRAIL_THICKNESS = 5.0
#: Pose frame axis length (m).
FRAME_LENGTH = 0.04
#: Gap (m) between the demonstrations and the reproductions moved beside them.
OFFSET_GAP = 0.08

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
        self._groups: dict[str, Any] = {}  # group frame handles: "/demos/<id>" -> handle
        self._extent: dict[str, Array] = {}  # group -> its drawn points (for framing)
        self.offset_models = False
        self.framed: tuple[Array, Array] | None = None  # the last camera (position, look-at)

    def attach(self, server: ViserServer | None) -> None:
        """Draw into ``server`` from now on (None: the viewer stopped; forget the nodes)."""
        with self._lock:
            self.server = server
            self._nodes.clear()
            self._groups.clear()
            self._extent.clear()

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
            for group in list(self._groups):
                self._remove_group(group)
        return names

    def _remove_group(self, prefix: str) -> None:
        for name in [n for n in self._nodes if n == prefix or n.startswith(prefix + "/")]:
            self._nodes.pop(name).remove()
        handle = self._groups.pop(prefix, None)
        if handle is not None:
            handle.remove()
        self._extent.pop(prefix, None)

    # ------------------------------------------------------------------ comparison layout
    def model_offset(self) -> Array:
        """Where the model groups go when offset: beside the demos, in the demos' own plane
        (:func:`~app.viewer.geometry.offset_direction`: along -y unless the cycle's plane
        says otherwise, to their left in the default view, away from the panel), clear of
        them, so the camera sees both face-on."""
        demos = [p for g, p in self._extent.items() if g.startswith("/demos/")]
        models = [p for g, p in self._extent.items() if g.startswith("/models/")]
        if not demos or not models:
            shown = demos or models
            u = offset_direction(np.concatenate(shown)) if shown else offset_direction([])
            return np.asarray((0.25 + OFFSET_GAP) * u)
        d, m = np.concatenate(demos), np.concatenate(models)
        u = offset_direction(d)
        shift = float((d @ u).max() - (m @ u).min()) + OFFSET_GAP
        return np.asarray(max(shift, OFFSET_GAP) * u)

    def current_offset(self) -> Array:
        """The offset (m) applied to the model groups now (zeros when they sit on the demos)."""
        with self._lock:
            return self.model_offset() if self.offset_models else np.zeros(3)

    def set_offset(self, on: bool) -> Array:
        """Move the reproductions beside the demonstrations (``on``) or back onto them;
        returns the offset now applied (m)."""
        with self._lock:
            self.offset_models = bool(on)
            offset = self.model_offset() if on else np.zeros(3)
            for group, handle in self._groups.items():
                if group.startswith("/models/"):
                    handle.position = offset
            self.frame_camera()
        return offset

    def frame_camera(
        self, extra: Array | None = None, obstacles: Array | None = None
    ) -> tuple[Array, Array] | None:
        """Point the camera (new clients and connected ones) at everything shown, and at the
        ``extra`` points (N, 3) (the live task and hand); with ``obstacles`` (points on the
        robot's surface) from a side where the robot hides as little of them as possible
        (:func:`app.viewer.geometry.clear_view_direction`)."""
        server = self.server
        if server is None:
            return None
        offset = self.model_offset() if self.offset_models else np.zeros(3)
        sets = [p + (offset if g.startswith("/models/") else 0.0) for g, p in self._extent.items()]
        if extra is not None:
            sets.append(np.asarray(extra, dtype=float).reshape(-1, 3))
        box = bounds(*sets)
        if box is None:
            return None
        direction = view_direction(np.concatenate(sets))
        if obstacles is not None and len(obstacles) and extra is not None:
            direction = clear_view_direction(*box, extra, obstacles, preferred=direction)
        position, look_at = camera_framing(*box, direction=direction)
        server.initial_camera.position = position
        server.initial_camera.look_at = look_at
        for client in server.get_clients().values():
            client.camera.position = position
            client.camera.look_at = look_at
        self.framed = (position, look_at)
        return self.framed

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
        frame_points, frame_colors = frame_segments(
            frame_positions, frame_wxyz, FRAME_LENGTH, color
        )
        with self._lock:
            scene = self._require_server().scene
            self._remove_group(group)
            root = scene.add_frame(group, show_axes=False)
            if group.startswith("/models/") and self.offset_models:
                root.position = self.model_offset()
            self._groups[group] = root
            added: dict[str, Any] = {}
            added[f"{group}/{line}"] = scene.add_line_segments(
                f"{group}/{line}",
                segments,
                color,
                thickness=TRAIL_THICKNESS,
                thickness_units="screen",
            )
            added[f"{group}/frames"] = scene.add_line_segments(
                f"{group}/frames",
                frame_points,
                frame_colors.astype(np.uint8),
                thickness=3.0,
                thickness_units="screen",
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
            self._extent[group] = segments.reshape(-1, 3)
            if self.offset_models:
                for g, handle in self._groups.items():
                    if g.startswith("/models/"):
                        handle.position = self.model_offset()
            self.frame_camera()
        logger.info("3D viewer: %s shown (%d trail points)", group, len(segments) + 1)
        return sorted(added)
