"""The 3D viewer's lifecycle: a viser server inside the FastAPI process, fed by the simulation.

The viewer is split the way viser splits its own server:

- :class:`~app.viewer.live.LiveView` (:mod:`app.viewer.live`): the nodes that follow the
  simulation (robot, hand frame, stiffness in use, task, teaching gizmo);
- :class:`~app.viewer.drawn.DrawnData` (:mod:`app.viewer.drawn`): stored demos and model
  rollouts drawn for comparison;
- :class:`~app.viewer.gui.ViewerGui` (:mod:`app.viewer.gui`): the side panel, which sees the
  viewer only through the narrow :class:`~app.viewer.gui.Panel` interface;
- :class:`ViewerService` (here): the server's lifecycle (start, stop, port, address), the
  polling thread, and the :class:`~app.viewer.gui.Panel` implementation.

Threads: viser runs its own (event loop plus a callback pool); :class:`ViewerService` adds one
daemon thread, ``viewer-poll``, that loads the robot model once and then polls
``sim.snapshot()`` at :data:`POLL_HZ`.

Security: viser has no authentication of its own. The server binds the studio's host
(``settings.host``; the studio passes 127.0.0.1) and refuses every websocket handshake that
lacks the key drawn at each start (:attr:`ViewerService.handshake_key`, sent by the studio's
proxy) or names a foreign Host or Origin (:mod:`app.viewer.guard`).
"""

from __future__ import annotations

import itertools
import logging
import threading
from typing import TYPE_CHECKING, Any

import numpy as np

from app.settings import is_loopback

from .drawn import (
    DEMO_COLOR,
    MAX_PERIODS,
    MODEL_COLOR,
    N_ELLIPSOIDS,
    N_FRAMES,
    DrawnData,
    ViewerUnavailableError,
    check_periods,
    rollout_grid,
)
from .geometry import scene_polyline, thin_indices
from .guard import HandshakeGuard, guarded_viser, new_key
from .live import LIVE_COLOR, LIVE_POINTS, LiveView, Simulation, live_segments, scale3

if TYPE_CHECKING:
    from viser import ViserServer

    from app.settings import Settings
    from app.store import DemoStore
    from app.workpool import WorkPool

    from .gui import ViewerGui

logger = logging.getLogger(__name__)

#: Snapshot polling rate of the viewer thread (Hz).
POLL_HZ = 25.0
#: Longest ``stop()`` waits for the polling thread (s).
STOP_TIMEOUT = 1.5
#: Size (height, width) of the render a new client is asked for to learn that it drew once.
FIRST_FRAME_SIZE = (24, 32)
#: Bind addresses that mean "every interface": no browser can be sent there.
WILDCARD_HOSTS = ("0.0.0.0", "::", "")


def task_outline(geometry: dict[str, Any]) -> Any:
    """What the camera frames of a task: the drill's wheel; the saw's stroke on the robot's
    side (its travel either way of the grip), not the partner's far end."""
    if geometry.get("type") == "saw":
        try:
            origin = np.asarray(geometry["origin"], dtype=float)
            axis = np.asarray(geometry["axis"], dtype=float)
            travel = float(geometry["travel"])
        except (KeyError, TypeError, ValueError):
            return None
        return origin + np.outer([-travel, travel], axis)
    return scene_polyline(geometry)


def densify(line: Any, step: float = 0.02) -> Any:
    """The polyline ``line`` (N, 3) with points at most about ``step`` m apart (what the
    camera should see of it, not only its corners)."""
    parts = [line[:1]]
    for a, b in itertools.pairwise(line):
        n = max(1, int(np.ceil(float(np.linalg.norm(b - a)) / step)))
        parts.append(a + np.outer(np.arange(1, n + 1) / n, b - a))
    return np.concatenate(parts)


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
        #: the worker processes its fits run in (``app.workpool``); None: in the caller's thread
        self.pool: WorkPool | None = None
        self.poll_hz = float(poll_hz)
        self.load_robot = load_robot
        self.server: ViserServer | None = None
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.data = DrawnData(store, self._lock)
        self.live: LiveView | None = None
        self.gui: ViewerGui | None = None
        self.errors = 0  # polling iterations that failed
        self.first_frames = 0  # clients that drew their first frame
        self._framed_scene = ""  # the scene the camera was last framed on
        #: the per-start key the studio's proxy sends to viser (see :mod:`app.viewer.guard`)
        self.handshake_key = ""
        self.guard: HandshakeGuard | None = None

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> None:
        """Bind the viser server on ``settings.host`` and start the polling thread."""
        import viser

        with self._lock:
            if self.server is not None:
                return
            host = str(self.settings.host)
            requested = int(self.settings.viser_port)
            # a fresh key per start: only the studio's proxy, which sends it, gets a websocket
            self.handshake_key = new_key()
            bound: list[int] = []
            self.guard = HandshakeGuard(self.handshake_key, lambda: bound[0] if bound else -1)
            with guarded_viser(self.guard):
                server = viser.ViserServer(host=host, port=requested, verbose=False)
            self.server = server
            port = server.get_port()
            bound.append(int(port))
            if requested and port != requested:
                logger.warning("3D viewer: port %d was busy, using %d", requested, port)
            if host in WILDCARD_HOSTS or not is_loopback(host):
                logger.warning("3D viewer on %s: viser has no access control", host)
            logger.info("3D viewer at %s", url_for(host, port))
            try:
                self._build_scene(server)
                server.on_client_connect(self._on_connect)
                self.live = LiveView(server, self.sim, self._lock)
                self.data.attach(server)
                from .gui import ViewerGui

                self.gui = ViewerGui(self, server)
            except BaseException:
                self.server = None
                self.live = None
                self.data.attach(None)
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
            self.data.attach(None)
            self.live = None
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

    def get_port(self) -> int | None:
        """The port viser bound (None when the viewer is off); as :attr:`port`."""
        return self.port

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

    # ------------------------------------------------------------------ clients
    def _on_connect(self, client: Any) -> None:
        """A new browser: a loading notification until it has drawn the scene once.

        The robot's meshes (about 2 MB) and the drawn data reach a new client after the page
        itself; software WebGL then takes seconds for the first frame. The client's answer to
        a small render request comes after every scene message before it is applied and a
        frame drawn, so the notification goes away when the scene is on screen.
        """
        try:
            note = client.add_notification(
                "Loading the 3D scene",
                "The robot's meshes and the shown data are on their way (about 2 MB); the "
                "first frame can take a few seconds without a GPU.",
                loading=True,
                with_close_button=False,
            )
        except Exception:  # a client that left at once
            return

        def wait_for_first_frame() -> None:
            try:
                client.get_render(FIRST_FRAME_SIZE[0], FIRST_FRAME_SIZE[1], timeout=120.0)
                self.first_frames += 1
            except Exception as exc:  # gone, or no frame in time: drop the message anyway
                logger.info("3D viewer: no first frame from client %s: %s", client.client_id, exc)
            try:
                note.remove()
            except Exception:
                logger.debug("3D viewer: loading notification already gone")

        threading.Thread(
            target=wait_for_first_frame, name="viewer-first-frame", daemon=True
        ).start()

    # ------------------------------------------------------------------ static scene
    def _build_scene(self, server: ViserServer) -> None:
        scene = server.scene
        scene.set_up_direction("+z")
        # shadows and image-based lighting cost more than the whole scene in software WebGL
        # (no GPU): measured here, the environment map alone halves the frame rate
        scene.configure_default_lights(enabled=True, cast_shadow=False)
        scene.configure_environment_map(hdri=None, environment_intensity=0.0)
        scene.add_grid("/grid", width=2.0, height=2.0, cell_size=0.1, section_size=0.5)
        cam = server.initial_camera
        cam.position = (1.0, 0.8, 0.7)
        cam.look_at = (0.45, 0.0, 0.3)

    # ------------------------------------------------------------------ the polling thread
    def _run(self) -> None:
        live = self.live
        if self.load_robot and live is not None:
            try:
                live.load_robot(self._stop)
            except Exception:  # the viewer still shows frames and data without the mesh
                logger.exception("3D viewer: could not load the robot model")
        gui = self.gui
        if gui is not None:
            gui.scene_ready()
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
        """Move the live view to a snapshot and show its state in the panel."""
        live, gui = self.live, self.gui
        if gui is not None:
            gui.show_status(snap)
        if live is not None:
            live.apply_snapshot(snap)
        scene = snap.get("scene") if snap.get("mode", "idle") != "idle" else None
        if scene and scene != self._framed_scene and "ee_position" in snap:
            # a run in a new scene: frame its task and the hand with what is shown
            self._framed_scene = str(scene)
            points = [np.asarray(snap["ee_position"], dtype=float)]
            line = task_outline(snap.get("scene_geometry") or {})
            if line is not None:
                points.append(densify(np.asarray(line, dtype=float)))
            # from a side where the arm does not hide the task (the robot model is posed at
            # the snapshot's joints by live.apply_snapshot above)
            arm = live.surface_points() if live is not None else None
            self.data.frame_camera(
                np.concatenate([np.reshape(p, (-1, 3)) for p in points]), obstacles=arm
            )

    # ------------------------------------------------------------------ the panel's interface
    def list_demos(self) -> list[dict[str, Any]]:
        return list(self.store.list_demos())

    def list_models(self) -> list[dict[str, Any]]:
        return list(self.store.list_models())

    def stream_hand_target(self) -> bool:
        """See :meth:`LiveView.stream_hand_target` (False when the viewer is off)."""
        live = self.live
        return False if live is None else live.stream_hand_target()

    def from_page(self, data: bytes) -> bytes:
        """A client message on its way to viser, without the gizmo stamp the studio's page
        script adds (:mod:`app.viewer.stamps`); the stamp goes to the live view."""
        from .stamps import PageStamps, take_stamp

        live = self.live
        # without a live view the stamp is still taken out (viser would refuse the message)
        return take_stamp(data, live.page_stamps if live is not None else PageStamps())

    def show_demo(self, demo_id: str) -> list[str]:
        """See :meth:`DrawnData.show_demo`."""
        return self.data.show_demo(demo_id)

    def show_model(self, model_id: str, periods: float = 1.0) -> list[str]:
        """See :meth:`DrawnData.show_model`."""
        return self.data.show_model(model_id, periods)

    def clear(self) -> list[str]:
        """Remove every shown demo and model; returns the names removed."""
        return self.data.clear()

    def set_offset(self, on: bool) -> Any:
        """Move the reproductions beside the demonstrations (or back); returns the offset.
        The panel's checkbox follows (the API may call this too)."""
        offset = self.data.set_offset(on)
        gui = self.gui
        if gui is not None and bool(gui.offset.value) != bool(on):
            gui.offset.value = bool(on)  # type: ignore[misc]
        return offset

    def fit_demo(self, demo_id: str) -> dict[str, Any]:
        """Fit a stored demo with the default options and store the model, as
        ``POST /api/models`` does (:func:`app.modelling.fit_and_store`); returns the stored
        model's summary. Raises the store's and the fit's errors (``FitError`` is a
        ``ValueError``) with a message naming the problem."""
        from app.modelling import fit_and_store

        return fit_and_store(self.store, demo_id, {}, pool=getattr(self, "pool", None))

    def replay_model(self, model_id: str, scene: str) -> dict[str, Any]:
        """Replay a stored model in ``scene`` in real time (the 3D view shows it)."""
        sim = self.sim
        if sim is None:
            raise ViewerUnavailableError("the simulation is off")
        return dict(sim.replay(model_id, scene, paced=True))

    def node_names(self) -> list[str]:
        return self.data.node_names()

    def node(self, name: str) -> Any:
        return self.data.node(name)


__all__ = [
    "DEMO_COLOR",
    "LIVE_COLOR",
    "LIVE_POINTS",
    "MAX_PERIODS",
    "MODEL_COLOR",
    "N_ELLIPSOIDS",
    "N_FRAMES",
    "POLL_HZ",
    "ViewerService",
    "ViewerUnavailableError",
    "check_periods",
    "live_segments",
    "rollout_grid",
    "scale3",
    "thin_indices",
    "url_for",
]
