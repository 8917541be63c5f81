"""The live view: the simulated robot, its hand, the stiffness in use, the task and the gizmo.

:class:`LiveView` owns the scene nodes that follow the simulation. The viewer's polling thread
feeds it one snapshot at a time (:meth:`LiveView.apply_snapshot`); nodes are created once and
then updated through their handles.

Scene tree::

    /robot                     the Panda (ViserUrdf), joints from the snapshot
    /ee                        end-effector frame
    /stiffness/current         stiffness in use (ellipsoid, semi-axes k * STIFFNESS_SCALE m)
    /live/trail/<k>            the hand's path in the current (or last) run, in chunks of
                               LIVE_CHUNK points (only the newest chunk changes)
    /scene/outline             the path of the drill's knob or the saw's guide
    /scene/tool                the drill's spoke to its knob or the saw, as they move
    /scene/body                the drill's handwheel (a disc) or the saw's blade (a box)
    /scene/knob                the drill's crank knob (a ball), as it moves
    /teach/target              the hand-target gizmo (visible while a teaching session runs)
"""

from __future__ import annotations

import logging
import threading
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
from numpy.typing import NDArray

from app.sim.scenes import quaternion_from_matrix

from .geometry import Array, ellipsoids, scene_polyline, scene_tool, trail_segments
from .stamps import PageStamps

if TYPE_CHECKING:
    from viser import (
        FrameHandle,
        IcosphereHandle,
        LineSegmentsHandle,
        TransformControlsEvent,
        TransformControlsHandle,
        ViserServer,
    )
    from viser.extras import ViserUrdf

logger = logging.getLogger(__name__)

#: Hand positions kept in the live trail of a run (60 s at the polling rate).
LIVE_POINTS = 1500
#: The live trail is sent in chunks of this many points: a new point changes only the newest
#: chunk (about 1 KB), not the whole path.
LIVE_CHUNK = 50
#: The live trail's newest chunk is redrawn every this many snapshots.
LIVE_EVERY = 2
LIVE_COLOR = (200, 40, 160)
#: Size of the teaching gizmo (m) when the scene does not say: arrows long and thick enough to
#: grab with a mouse.
GIZMO_SCALE = 0.2
#: The gizmo's size as a fraction of the task's extent (the saw's stroke, the drill's wheel).
GIZMO_OF_TASK = 0.45
#: Smallest and largest gizmo (m).
GIZMO_RANGE = (0.2, 0.35)


def task_extent(geometry: dict[str, Any] | None) -> float | None:
    """How far (m) the hand travels in a task: the drill's wheel diameter, the saw's stroke
    (its travel either way); None for free space."""
    if not geometry:
        return None
    try:
        if geometry.get("type") == "drill":
            return 2.0 * float(geometry["radius"])
        if geometry.get("type") == "saw":
            return 2.0 * float(geometry["travel"])
    except (KeyError, TypeError, ValueError):
        return None
    return None


def gizmo_scale(geometry: dict[str, Any] | None) -> float:
    """The teaching gizmo's size (m) for a task, so that it reads at the camera's framing."""
    extent = task_extent(geometry)
    if extent is None:
        return GIZMO_SCALE
    return float(np.clip(GIZMO_OF_TASK * extent, *GIZMO_RANGE))


#: Points on the robot's surface the camera framing avoids looking through.
SURFACE_POINTS = 1500
#: Moves smaller than these (rad for joints, m for the hand) are not sent to the browsers: a
#: still arm sends nothing, so software WebGL has nothing to redraw.
JOINT_STILL = 5e-4
HAND_STILL = 2e-4


class Simulation(Protocol):
    """What the viewer uses of :class:`app.sim.service.SimService`."""

    @property
    def mode(self) -> str: ...

    def snapshot(self) -> dict[str, Any]: ...

    def teach_start(self, scene: str, *, name: str | None = ...) -> dict[str, Any]: ...

    def teach_rename(self, name: str | None) -> dict[str, Any]: ...

    def set_hand_target(
        self, position: Any, orientation: Any, *, wait: bool = ..., stamp: float | None = ...
    ) -> Any: ...

    def teach_stop(self, *, name: str | None = ...) -> dict[str, Any]: ...

    def replay(
        self, model_id: str, scene: str, periods: int | None = ..., *, paced: bool = ...
    ) -> dict[str, Any]: ...


def scale3(radii: Array) -> tuple[float, float, float]:
    """Three semi-axes as the plain tuple viser's ``scale`` takes."""
    a, b, c = (float(x) for x in radii)
    return a, b, c


def live_segments(points: list[Array]) -> Array:
    """The live trail as a fixed number (LIVE_POINTS - 1) of segments: the path so far, then
    zero-length segments at its end (viser keeps one colour per segment, so the count stays)."""
    p = np.asarray(points, dtype=float).reshape(-1, 3)[-LIVE_POINTS:]
    p = np.concatenate([p, np.repeat(p[-1:], LIVE_POINTS - len(p), axis=0)])
    return np.stack([p[:-1], p[1:]], axis=1)


class LiveView:
    """The nodes that follow the simulation, in one viser server.

    Parameters
    ----------
    server : the viser server (the nodes are built at once)
    sim : the simulation (``mode`` and ``set_hand_target`` for the gizmo), or None
    lock : the viewer's lock around scene changes
    """

    def __init__(self, server: ViserServer, sim: Simulation | None, lock: threading.RLock):
        self.server = server
        self.sim = sim
        self._lock = lock
        self.robot: ViserUrdf | None = None
        self.urdf: Any = None  # the robot's yourdfpy model, posed as drawn
        self.outline: LineSegmentsHandle | None = None
        self.tool: LineSegmentsHandle | None = None
        self.live_trail: LineSegmentsHandle | None = None
        self.body: Any = None  # the wheel disc or the saw blade
        self.knob: Any = None  # the drill's knob
        self._saw_wxyz = np.array([1.0, 0.0, 0.0, 0.0])
        self._joint_index: NDArray[np.intp] | None = None
        self.robot_cfg: Array | None = None
        self.updates = 0  # snapshots applied
        self.last: dict[str, Any] = {}  # the last snapshot applied
        self._last_time: tuple[Any, str, Any] | None = None
        self._last_geometry: dict[str, Any] | None = None
        self._mode = "idle"
        self._gizmo_placed = False
        self._live: list[Array] = []
        self._live_count = 0
        self._live_chunks: list[Any] = []  # handles of /live/trail/<k>, oldest first
        self._live_first = 0  # index in the run's path of the first point of chunk 0
        self._run_key: Any = None  # what identifies the run the live trail belongs to
        self._sent: dict[str, Any] = {}  # the last values sent, by what they move
        scene = server.scene
        self.ee_frame: FrameHandle = scene.add_frame("/ee", axes_length=0.08, axes_radius=0.004)
        self.stiffness: IcosphereHandle = scene.add_icosphere(
            "/stiffness/current", radius=1.0, color=LIVE_COLOR, opacity=0.35, visible=False
        )
        self.gizmo: TransformControlsHandle = scene.add_transform_controls(
            "/teach/target", scale=GIZMO_SCALE, line_width=4.0, depth_test=False, visible=False
        )
        self.gizmo.on_update(self._on_gizmo)
        #: the page's times of the gizmo's updates (fed by the studio's proxy)
        self.page_stamps = PageStamps()

    # ------------------------------------------------------------------ the robot model
    def load_robot(self, cancelled: threading.Event) -> None:
        """Load and draw the Panda (about 2 s); returns early when ``cancelled`` is set."""
        if self.robot is not None:
            return
        from viser.extras import ViserUrdf

        from .robot import (
            CheapMeshes,
            decimate_meshes,
            home_joints,
            joint_index,
            link_color,
            load_panda_urdf,
        )

        urdf = load_panda_urdf()
        if cancelled.is_set():
            return
        try:
            triangles = decimate_meshes(urdf)
            logger.info("3D viewer: the Panda drawn with %d triangles", triangles)
        except Exception:  # no simplifier: the full meshes still draw, only slower
            logger.exception("3D viewer: could not decimate the Panda's meshes")
        # Built outside the lock: sending the meshes to connected browsers takes seconds
        # under software rendering, and drawing demos or models (which take the lock) must
        # not wait for it; the robot's nodes live under /robot, apart from theirs.
        colors = [link_color(m) for m in urdf.scene.geometry.values()]
        robot = ViserUrdf(
            CheapMeshes(self.server, colors),  # type: ignore[arg-type]
            urdf,
            root_node_name="/robot",
            mesh_color_override=(0.8, 0.8, 0.8),  # plain meshes; CheapMeshes colours them
        )
        with self._lock:
            if cancelled.is_set():
                return
            self._joint_index = joint_index(list(robot.get_actuated_joint_names()))
            self.robot = robot
            self.urdf = urdf
        self._set_joints(home_joints())

    def _set_joints(self, q: Array) -> None:
        robot, index = self.robot, self._joint_index
        if robot is None or index is None or q.shape[0] <= int(index.max()):
            return
        cfg = q[index]
        last = self.robot_cfg
        if last is not None and float(np.max(np.abs(cfg - last))) < JOINT_STILL:
            return
        robot.update_cfg(cfg)
        self.robot_cfg = cfg

    def surface_points(self, most: int = SURFACE_POINTS) -> Array | None:
        """Points (N, 3) on the drawn robot's surface at its current joints (the decimated
        meshes' vertices, thinned to at most ``most``), or None without a robot model."""
        urdf = self.urdf
        if urdf is None:
            return None
        with self._lock:
            scene = urdf.scene
            parts = []
            for node in scene.graph.nodes_geometry:
                transform, name = scene.graph[node]
                if name not in scene.geometry:  # merged into its link's first piece
                    continue
                v = np.asarray(scene.geometry[name].vertices, dtype=float)
                parts.append(v @ transform[:3, :3].T + transform[:3, 3])
        if not parts:
            return None
        points = np.concatenate(parts)
        step = max(1, len(points) // most)
        return np.asarray(points[::step])

    def _changed(self, key: str, value: Array, tol: float) -> bool:
        """Whether ``value`` moved more than ``tol`` since it was last sent (and remember it)."""
        last = self._sent.get(key)
        if last is not None and last.shape == value.shape:
            if float(np.max(np.abs(value - last))) < tol:
                return False
        self._sent[key] = value.copy()
        return True

    # ------------------------------------------------------------------ snapshots
    def apply_snapshot(self, snap: dict[str, Any]) -> None:
        """Move the live nodes to a simulation snapshot (keys as ``SimService.snapshot()``)."""
        mode = str(snap.get("mode", "idle"))
        run = snap.get("session_id") or snap.get("scene")
        if mode != "idle" and (self._mode == "idle" or run != self._run_key):
            self.clear_live()  # a new run (or session) starts a new live trail
            self._run_key = run
        self.last = snap
        self._update_teaching(mode, snap)
        geometry = snap.get("scene_geometry")
        if geometry is not None and geometry != self._last_geometry:
            self._draw_outline(geometry)
        stamp = (snap.get("time"), mode, run)  # a new run may start at the same time
        if stamp == self._last_time or "ee_position" not in snap:
            return  # nothing moved since the last poll
        self._last_time = stamp
        state = snap.get("scene_state")
        if geometry is not None and state is not None:
            self._move_tool(geometry, state)
        joints = snap.get("joint_positions")
        if joints is not None:
            self._set_joints(np.asarray(joints, dtype=float))
        position = np.asarray(snap["ee_position"], dtype=float)
        wxyz = np.asarray(snap["ee_orientation"], dtype=float)
        moved = self._changed("ee", np.r_[position, wxyz], HAND_STILL)
        if moved:
            self.ee_frame.position = position
            self.ee_frame.wxyz = wxyz
        if mode != "idle" and moved:
            self._extend_live(position)
        k = snap.get("stiffness")
        ell = self.stiffness
        if k is None:
            if ell.visible:
                ell.visible = False
        else:
            kk = np.asarray(k, dtype=float)
            if self._changed("stiffness", np.r_[kk.ravel() * 1e-4, position], HAND_STILL):
                e = ellipsoids(kk)
                ell.scale = scale3(e.scale)
                ell.wxyz = e.wxyz
                ell.position = position
            if not ell.visible:
                ell.visible = True
        self.updates += 1

    def clear_live(self) -> None:
        """Remove the live trail (a new run or session starts its own)."""
        with self._lock:
            for handle in self._live_chunks:
                handle.remove()
            self._live_chunks = []
            self._live = []
            self._live_count = 0
            if self.live_trail is not None:
                self.live_trail.remove()
                self.live_trail = None

    def _extend_live(self, position: Array) -> None:
        live = self._live
        live.append(position)
        self._live_count += 1
        if self._live_count % LIVE_EVERY:
            return
        # chunk k holds points [k * step, k * step + LIVE_CHUNK) of the kept path and shares
        # its first point with the end of chunk k - 1, so the path has no gaps
        step = LIVE_CHUNK - 1
        with self._lock:
            while len(live) > LIVE_POINTS + step:  # forget the oldest chunk
                if self._live_chunks:
                    oldest = self._live_chunks.pop(0)
                    if oldest is not None:
                        oldest.remove()
                del live[:step]
                self._live_first += 1
            k = max(0, (len(live) - 2) // step)
            while len(self._live_chunks) <= k:
                self._live_chunks.append(None)
            pts = np.asarray(live[k * step : k * step + LIVE_CHUNK], dtype=np.float32)
            if len(pts) < 2:
                return
            segments = np.stack([pts[:-1], pts[1:]], axis=1)
            handle = self._live_chunks[k]
            if handle is not None and len(handle.points) == len(segments):
                handle.points = segments
                return
            if handle is not None:
                handle.remove()
            self._live_chunks[k] = self.server.scene.add_line_segments(
                f"/live/trail/{self._live_first + k:05d}",
                segments,
                LIVE_COLOR,
                thickness=2.0,
                thickness_units="screen",
            )

    def live_path(self) -> Array:
        """The live trail's points as drawn (N, 3): every chunk's, in order."""
        with self._lock:
            parts = [np.asarray(h.points).reshape(-1, 3) for h in self._live_chunks if h]
        if not parts:
            return np.zeros((0, 3))
        return np.concatenate(parts)

    def _draw_outline(self, geometry: dict[str, Any]) -> None:
        self._last_geometry = geometry
        self._sent.pop("tool", None)  # new bodies: place them at once
        line = scene_polyline(geometry)
        with self._lock:
            for handle in (self.outline, self.tool, self.body, self.knob):
                if handle is not None:
                    handle.remove()
            self.outline = self.tool = self.body = self.knob = None
            self._add_task_bodies(geometry)
            if line is not None:
                self.outline = self.server.scene.add_line_segments(
                    "/scene/outline",
                    trail_segments(line),
                    (90, 90, 90),
                    thickness=2.0,
                    thickness_units="screen",
                )

    def _add_task_bodies(self, geometry: dict[str, Any]) -> None:
        """The handwheel as a disc and its knob as a ball, or the saw's blade as a box."""
        scene = self.server.scene
        try:
            kind = geometry.get("type")
            if kind == "drill":
                axis = np.asarray(geometry["axis"], dtype=float)
                e1 = np.asarray(geometry["e1"], dtype=float)
                e2 = np.asarray(geometry["e2"], dtype=float)
                self.body = scene.add_cylinder(
                    "/scene/body",
                    radius=float(geometry["radius"]) + 0.02,
                    height=0.015,
                    color=(150, 150, 150),
                    opacity=0.6,
                    wxyz=quaternion_from_matrix(np.stack([e1, e2, axis], axis=1)),
                    position=np.asarray(geometry["center"], dtype=float),
                    cast_shadow=False,
                )
                self.knob = scene.add_icosphere(
                    "/scene/knob", radius=0.018, color=(60, 60, 60), visible=False
                )
            elif kind == "saw":
                axis = np.asarray(geometry["axis"], dtype=float)
                side = np.cross([0.0, 0.0, 1.0], axis)
                side /= np.linalg.norm(side)
                self._saw_wxyz = quaternion_from_matrix(
                    np.stack([side, np.cross(axis, side), axis], axis=1)
                )
                self.body = scene.add_box(
                    "/scene/body",
                    color=(150, 150, 150),
                    dimensions=(0.005, 0.06, float(geometry["length"])),
                    wxyz=self._saw_wxyz,
                    opacity=0.8,
                    visible=False,
                    cast_shadow=False,
                )
        except (KeyError, TypeError, ValueError):
            logger.info("3D viewer: no task bodies for geometry %r", geometry.get("type"))

    def _move_tool(self, geometry: dict[str, Any], state: dict[str, Any]) -> None:
        points = scene_tool(geometry, state)
        if points is None or not self._changed("tool", points.ravel(), HAND_STILL):
            return
        if self.knob is not None and geometry.get("type") == "drill":
            self.knob.position = points[1]
            if not self.knob.visible:
                self.knob.visible = True
        elif self.body is not None and geometry.get("type") == "saw":
            self.body.position = 0.5 * (points[0] + points[1])
            if not self.body.visible:
                self.body.visible = True
        segment = points[None].astype(np.float32)  # one segment (1, 2, 3)
        with self._lock:
            if self.tool is not None:
                self.tool.points = segment
            else:
                self.tool = self.server.scene.add_line_segments(
                    "/scene/tool", segment, (90, 90, 90), thickness=0.015
                )

    # ------------------------------------------------------------------ teaching
    def _update_teaching(self, mode: str, snap: dict[str, Any]) -> None:
        gizmo = self.gizmo
        if mode != "teach":
            if self._mode == "teach" or gizmo.visible:
                gizmo.visible = False
            self._gizmo_placed = False
        elif not self._gizmo_placed and "hand_target" in snap:
            target = snap["hand_target"]
            scale = gizmo_scale(snap.get("scene_geometry"))
            if getattr(gizmo, "scale", None) != scale:
                gizmo.scale = scale  # type: ignore[attr-defined]
            gizmo.position = np.asarray(target["position"], dtype=float)
            gizmo.wxyz = np.asarray(target["orientation"], dtype=float)
            gizmo.visible = True
            self._gizmo_placed = True
        self._mode = mode

    async def _on_gizmo(self, event: TransformControlsEvent) -> None:
        """A drag of the hand-target gizmo (any phase): stream the pose to the session.

        A coroutine, so viser runs it in its event loop as the pose arrives (not later in its
        thread pool): each pose is sent when it came, with the page's time of the pointer move
        it comes from when the page sent one (:mod:`app.viewer.stamps`). Sending only queues
        the pose (:meth:`stream_hand_target`), so the loop is not held.
        """
        phase = getattr(event, "phase", "update")
        stamp = self.page_stamps.take() if phase == "update" else None
        if phase == "end":
            self.page_stamps.clear()
        self.stream_hand_target(stamp)

    def stream_hand_target(self, stamp: float | None = None) -> bool:
        """Send the gizmo's pose as the hand target of the running teaching session, without
        waiting; False (nothing sent) when no session runs or the target was refused.

        The pose is read from the handle, the newest the viewer has; ``stamp`` is when the
        person put it there (``time.perf_counter()``), else it counts from its arrival.
        """
        sim, gizmo = self.sim, self.gizmo
        if sim is None or getattr(sim, "mode", None) != "teach":
            return False
        try:
            extra = {} if stamp is None else {"stamp": stamp}
            sim.set_hand_target(
                np.asarray(gizmo.position, dtype=float),
                np.asarray(gizmo.wxyz, dtype=float),
                wait=False,
                **extra,
            )
        except Exception as exc:  # a session that just ended, a malformed pose
            logger.info("3D viewer: hand target refused: %s", exc)
            return False
        return True
