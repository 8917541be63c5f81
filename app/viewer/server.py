"""The 3D viewer: a viser server inside the FastAPI process, fed by the simulation's snapshots.

Threads: viser runs its own (event loop plus a callback pool); :class:`ViewerService` adds one
daemon thread, ``viewer-poll``, that loads the robot model once and then polls
``sim.snapshot()`` at :data:`POLL_HZ` to move the robot, the end-effector frame and the current
stiffness ellipsoid. Scene nodes are created once and updated through their handles.

Scene tree::

    /robot                     the Panda (ViserUrdf), joints from the snapshot
    /ee                        end-effector frame
    /stiffness/current         stiffness in use (ellipsoid, semi-axes k * STIFFNESS_SCALE m)
    /live/trail                the hand's path in the current (or last) run
    /scene/outline             the path of the drill's knob or the saw's guide
    /scene/tool                the drill's spoke to its knob or the saw, as they move
    /teach/target              the hand-target gizmo (visible while a teaching session runs)
    /demos/<id>/trail|frames|stiffness/<k>
    /models/<id>/rollout|frames|stiffness/<k>

Security: viser has no authentication of its own. The server binds the studio's host
(``settings.host``, 127.0.0.1 by default); the settings refuse a non-loopback host without a
token, but that token protects the HTTP API only, not the viewer's port.
"""

from __future__ import annotations

import logging
import math
import threading
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
from numpy.typing import NDArray

from app.settings import is_loopback

from .geometry import (
    Array,
    ellipsoids,
    nearest_indices,
    sample_times,
    scene_polyline,
    scene_tool,
    thin_indices,
    trail_segments,
)

if TYPE_CHECKING:
    from viser import (
        FrameHandle,
        IcosphereHandle,
        LineSegmentsHandle,
        SceneNodeHandle,
        TransformControlsEvent,
        TransformControlsHandle,
        ViserServer,
    )
    from viser.extras import ViserUrdf

    from app.settings import Settings
    from app.store import DemoStore

    from .gui import ViewerGui

logger = logging.getLogger(__name__)

#: Snapshot polling rate of the viewer thread (Hz).
POLL_HZ = 25.0
#: Longest ``stop()`` waits for the polling thread (s).
STOP_TIMEOUT = 1.5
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
#: Hand positions kept in the live trail of a run (60 s at the polling rate).
LIVE_POINTS = 1500
#: The live trail is redrawn every this many snapshots.
LIVE_EVERY = 5

DEMO_COLOR = (40, 110, 230)
MODEL_COLOR = (240, 120, 20)
LIVE_COLOR = (200, 40, 160)


class Simulation(Protocol):
    """What the viewer uses of :class:`app.sim.service.SimService`."""

    @property
    def mode(self) -> str: ...

    def snapshot(self) -> dict[str, Any]: ...

    def teach_start(self, scene: str) -> dict[str, Any]: ...

    def set_hand_target(self, position: Any, orientation: Any, *, wait: bool = ...) -> Any: ...

    def teach_stop(self, *, name: str | None = ...) -> dict[str, Any]: ...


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


#: Bind addresses that mean "every interface": no browser can be sent there.
WILDCARD_HOSTS = ("0.0.0.0", "::", "")


def url_for(host: str, port: int, client_host: str | None = None) -> str:
    """``http://host:port/`` (IPv6 literals in brackets). For a wildcard bind (0.0.0.0) the
    host is ``client_host``, the name the client used to reach the API, else 127.0.0.1."""
    if host in WILDCARD_HOSTS:
        host = client_host or "127.0.0.1"
    shown = f"[{host}]" if ":" in host and not host.startswith("[") else host
    return f"http://{shown}:{port}/"


class ViewerService:
    """The viser server and its polling thread. ``start()`` once, ``stop()`` on shutdown.

    Parameters
    ----------
    settings : :class:`app.settings.Settings` (``host``, ``viser_port``; port 0 picks a free one)
    store : :class:`app.store.DemoStore`, read by :meth:`show_demo` and :meth:`show_model`
    sim : :class:`app.sim.service.SimService` or anything with ``snapshot()`` (and, for
        teaching, ``mode``, ``teach_start``, ``set_hand_target``, ``teach_stop``); None shows
        stored data only
    poll_hz : snapshot polling rate
    load_robot : draw the Panda (False skips the 2 s model load, e.g. in tests)
    """

    def __init__(
        self,
        settings: Settings,
        store: DemoStore,
        sim: Simulation | None = None,
        *,
        poll_hz: float = POLL_HZ,
        load_robot: bool = True,
    ) -> None:
        if not poll_hz > 0:
            raise ValueError(f"poll_hz: expected > 0, got {poll_hz}")
        self.settings = settings
        self.store = store
        self.sim = sim
        self.poll_hz = float(poll_hz)
        self.load_robot = load_robot
        self.server: ViserServer | None = None
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._nodes: dict[str, SceneNodeHandle] = {}  # shown data: name -> scene handle
        # live nodes (created in start, updated by the polling thread)
        self.robot: ViserUrdf | None = None
        self.ee_frame: FrameHandle | None = None
        self.stiffness: IcosphereHandle | None = None
        self.gizmo: TransformControlsHandle | None = None
        self.outline: LineSegmentsHandle | None = None
        self.tool: LineSegmentsHandle | None = None
        self.live_trail: LineSegmentsHandle | None = None
        self.gui: ViewerGui | None = None
        self._joint_index: NDArray[np.intp] | None = None
        self.robot_cfg: Array | None = None
        self.updates = 0  # snapshots applied
        self.errors = 0  # polling iterations that failed
        self._reset_live_state()

    def _reset_live_state(self) -> None:
        self._last_time: tuple[Any, str] | None = None
        self._last_geometry: dict[str, Any] | None = None
        self._mode = "idle"
        self._gizmo_placed = False
        self._live: list[Array] = []
        self._live_count = 0

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> None:
        """Bind the viser server on ``settings.host`` and start the polling thread."""
        import viser

        with self._lock:
            if self.server is not None:
                return
            host = str(self.settings.host)
            requested = int(self.settings.viser_port)
            server = viser.ViserServer(host=host, port=requested, verbose=False)
            self.server = server
            port = server.get_port()
            if requested and port != requested:
                logger.warning("3D viewer: port %d was busy, using %d", requested, port)
            if host in WILDCARD_HOSTS or not is_loopback(host):
                logger.warning("3D viewer on %s: viser has no access control", host)
            logger.info("3D viewer at %s", url_for(host, port))
            self._reset_live_state()
            try:
                self._build_scene(server)
                from .gui import ViewerGui

                self.gui = ViewerGui(self, server)
            except BaseException:
                self.server = None
                server.stop()
                raise
            self._stop.clear()
            self._thread = threading.Thread(target=self._run, name="viewer-poll", daemon=True)
            self._thread.start()

    def stop(self) -> None:
        """Stop the polling thread and the viser server (frees the port); safe to call twice."""
        self._stop.set()
        thread = self._thread
        if thread is not None:
            thread.join(STOP_TIMEOUT)
            if thread.is_alive():
                logger.warning("viewer thread did not stop within %.1f s", STOP_TIMEOUT)
        with self._lock:
            server, self.server = self.server, None
            self._thread = None
            self._nodes.clear()
            self.robot = self.ee_frame = self.stiffness = self.gizmo = self.outline = None
            self.tool = None
            self.live_trail = None
            self.gui = None
        if server is not None:
            server.stop()
            logger.info("3D viewer stopped")

    @property
    def running(self) -> bool:
        return self.server is not None

    @property
    def host(self) -> str:
        return str(self.settings.host)

    @property
    def port(self) -> int | None:
        server = self.server
        return None if server is None else int(server.get_port())

    @property
    def url(self) -> str | None:
        return self.url_for_client(None)

    def url_for_client(self, client_host: str | None) -> str | None:
        """The viewer page's address as seen by a client that reached the API at
        ``client_host`` (matters only for a wildcard bind); None when the viewer is off."""
        port = self.port
        return None if port is None else url_for(self.host, port, client_host)

    @property
    def thread_alive(self) -> bool:
        thread = self._thread
        return thread is not None and thread.is_alive()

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

    # ------------------------------------------------------------------ static scene
    def _build_scene(self, server: ViserServer) -> None:
        scene = server.scene
        scene.set_up_direction("+z")
        scene.add_grid("/grid", width=2.0, height=2.0, cell_size=0.1, section_size=0.5)
        cam = server.initial_camera
        cam.position = (1.0, 0.8, 0.7)
        cam.look_at = (0.45, 0.0, 0.3)
        self.ee_frame = scene.add_frame("/ee", axes_length=0.08, axes_radius=0.004)
        self.stiffness = scene.add_icosphere(
            "/stiffness/current", radius=1.0, color=LIVE_COLOR, opacity=0.35, visible=False
        )
        self.gizmo = scene.add_transform_controls(
            "/teach/target", scale=0.15, depth_test=False, visible=False
        )
        self.gizmo.on_update(self._on_gizmo)

    def _load_robot(self) -> None:
        if not self.load_robot or self.robot is not None:
            return
        from viser.extras import ViserUrdf

        from .robot import home_joints, joint_index, load_panda_urdf

        urdf = load_panda_urdf()
        with self._lock:
            server = self.server
            if server is None or self._stop.is_set():
                return
            robot = ViserUrdf(server, urdf, root_node_name="/robot")
            self._joint_index = joint_index(list(robot.get_actuated_joint_names()))
            self.robot = robot
        self._set_joints(home_joints())

    # ------------------------------------------------------------------ the polling thread
    def _run(self) -> None:
        try:
            self._load_robot()
        except Exception:  # the viewer still shows frames and data without the mesh
            logger.exception("3D viewer: could not load the robot model")
        period = 1.0 / self.poll_hz
        while not self._stop.wait(period):
            try:
                self.poll_once()
            except Exception:  # never let one bad snapshot end the viewer
                self.errors += 1
                if self.errors <= 3 or self.errors % 100 == 0:
                    logger.exception("3D viewer: snapshot update failed (%d so far)", self.errors)

    def poll_once(self) -> None:
        """Read one snapshot from the simulation and apply it (the thread's loop body)."""
        if self.sim is not None:
            self.apply_snapshot(self.sim.snapshot())
        if self.gui is not None:
            self.gui.tick()

    def apply_snapshot(self, snap: dict[str, Any]) -> None:
        """Move the live nodes to a simulation snapshot (keys as ``SimService.snapshot()``)."""
        mode = str(snap.get("mode", "idle"))
        if mode != "idle" and self._mode == "idle":
            self._live = []  # a new run starts a new live trail
        self._update_teaching(mode, snap)
        if self.gui is not None:
            self.gui.show_status(mode, str(snap.get("status", "")), snap.get("scene"))
        geometry = snap.get("scene_geometry")
        if geometry is not None and geometry != self._last_geometry:
            self._draw_outline(geometry)
        stamp = (snap.get("time"), mode)
        if stamp == self._last_time or "ee_position" not in snap:
            return  # nothing moved since the last poll
        self._last_time = stamp
        state = snap.get("scene_state")
        if geometry is not None and state is not None:
            self._move_tool(geometry, state)
        joints = snap.get("joint_positions")
        if joints is not None:
            self._set_joints(np.asarray(joints, dtype=float))
        frame, ell = self.ee_frame, self.stiffness
        position = np.asarray(snap["ee_position"], dtype=float)
        if frame is not None:
            frame.position = position
            frame.wxyz = np.asarray(snap["ee_orientation"], dtype=float)
        if mode != "idle":
            self._extend_live(position)
        k = snap.get("stiffness")
        if ell is not None:
            if k is None:
                ell.visible = False
            else:
                e = ellipsoids(np.asarray(k, dtype=float))
                ell.scale = scale3(e.scale)
                ell.wxyz = e.wxyz
                ell.position = position
                ell.visible = True
        self.updates += 1

    def _extend_live(self, position: Array) -> None:
        live = self._live
        live.append(position)
        if len(live) > LIVE_POINTS:
            del live[: len(live) - LIVE_POINTS]
        self._live_count += 1
        if self._live_count % LIVE_EVERY:
            return
        segments = live_segments(live)
        server = self.server
        with self._lock:
            if self.live_trail is not None:
                self.live_trail.points = segments.astype(np.float32)
            elif server is not None:
                self.live_trail = server.scene.add_line_segments(
                    "/live/trail",
                    segments,
                    LIVE_COLOR,
                    thickness=2.0,
                    thickness_units="screen",
                )

    def _set_joints(self, q: Array) -> None:
        robot, index = self.robot, self._joint_index
        if robot is None or index is None or q.shape[0] <= int(index.max()):
            return
        cfg = q[index]
        robot.update_cfg(cfg)
        self.robot_cfg = cfg

    def _draw_outline(self, geometry: dict[str, Any]) -> None:
        self._last_geometry = geometry
        server = self.server
        if server is None:
            return
        line = scene_polyline(geometry)
        with self._lock:
            for handle in (self.outline, self.tool):
                if handle is not None:
                    handle.remove()
            self.outline = self.tool = None
            if line is not None:
                self.outline = server.scene.add_line_segments(
                    "/scene/outline",
                    trail_segments(line),
                    (90, 90, 90),
                    thickness=2.0,
                    thickness_units="screen",
                )

    def _move_tool(self, geometry: dict[str, Any], state: dict[str, Any]) -> None:
        points = scene_tool(geometry, state)
        server = self.server
        if points is None or server is None:
            return
        segment = points[None].astype(np.float32)  # one segment (1, 2, 3)
        with self._lock:
            if self.tool is not None:
                self.tool.points = segment
            else:
                self.tool = server.scene.add_line_segments(
                    "/scene/tool", segment, (90, 90, 90), thickness=0.015
                )

    # ------------------------------------------------------------------ teaching
    def _update_teaching(self, mode: str, snap: dict[str, Any]) -> None:
        gizmo = self.gizmo
        if gizmo is None:
            return
        if mode != "teach":
            if self._mode == "teach" or gizmo.visible:
                gizmo.visible = False
            self._gizmo_placed = False
        elif not self._gizmo_placed and "hand_target" in snap:
            target = snap["hand_target"]
            gizmo.position = np.asarray(target["position"], dtype=float)
            gizmo.wxyz = np.asarray(target["orientation"], dtype=float)
            gizmo.visible = True
            self._gizmo_placed = True
        self._mode = mode

    def _on_gizmo(self, event: TransformControlsEvent) -> None:
        """A drag of the hand-target gizmo (any phase): stream the pose to the session."""
        self.stream_hand_target()

    def stream_hand_target(self) -> bool:
        """Send the gizmo's pose as the hand target of the running teaching session, without
        waiting; False (nothing sent) when no session runs or the target was refused.

        The pose is read from the handle, not the event, so a drag callback that runs late in
        viser's thread pool still sends the latest pose.
        """
        sim, gizmo = self.sim, self.gizmo
        if sim is None or gizmo is None or getattr(sim, "mode", None) != "teach":
            return False
        try:
            sim.set_hand_target(
                np.asarray(gizmo.position, dtype=float),
                np.asarray(gizmo.wxyz, dtype=float),
                wait=False,
            )
        except Exception as exc:  # a session that just ended, a malformed pose
            logger.info("3D viewer: hand target refused: %s", exc)
            return False
        return True

    # ------------------------------------------------------------------ data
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


__all__ = [
    "MAX_PERIODS",
    "POLL_HZ",
    "ViewerService",
    "ViewerUnavailableError",
    "check_periods",
    "thin_indices",
    "url_for",
]
