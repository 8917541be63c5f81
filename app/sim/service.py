"""The simulation service: one thread owns PyBullet; commands in through a queue, snapshots out.

PyBullet is not thread-safe, so exactly one thread (``sim``) builds worlds and steps them.
Callers (the HTTP routes, the viewer) use :class:`SimService` methods, which validate their
arguments in the caller's thread (so bad commands fail at once with a precise error), put a
command on the queue and wait for its result. The thread never dies of a failed command: the
exception goes back to the caller and the snapshot's ``status`` says what happened.

Modes: ``idle``; ``teach`` (an interactive session: the arm follows a virtual hand whose
target the caller moves, paced to real time at 1 kHz); ``scripted`` (a scripted teacher,
unpaced); ``replay`` (a skill under impedance control, paced or not). Teaching while a replay
runs, or replaying while someone teaches, is refused with :class:`SimBusyError`.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .guide import check_reach
from .scenes import SCENES, check_scene
from .tasks import (
    MAX_PERIODS,
    RunHooks,
    check_partner_rate,
    check_periods,
    replay_skill,
    snapshot_of,
    teach_scripted,
)
from .teaching import MAX_TEACH_SECONDS, InteractiveSession, check_name
from .world import DT

logger = logging.getLogger(__name__)

#: A teaching snapshot is published every this many 1 ms steps (100 Hz: viewers poll at 25).
PUBLISH_EVERY_STEPS = 10
#: Most 1 ms steps the teaching session may lag behind the wall clock before its clock slows:
#: a stall shorter than this (the machine busy drawing, the online learner's periodic work,
#: a machine a little too slow for real time while the person drags) is caught up at full
#: speed afterwards, and the recording keeps the person's pace (the hand on screen follows
#: the gizmo that much later meanwhile); Stop and save first runs the steps still due.
MAX_LAG_STEPS = 2000
#: Longest the teaching loop sleeps between two wake-ups (s): it then runs the 1 ms steps due
#: (about four); waking for every step cost a seventh of a core in thread switches.
TEACH_WAKE_S = 0.004
#: Longest a caller waits for a command (s).
COMMAND_TIMEOUT = 900.0
#: Why a command that needs the idle simulation is refused, by the mode it is in.
BUSY_REASONS = {
    "teach": "a teaching session is running; stop it first",
    "replay": "a replay is running; wait for it to finish",
    "scripted": "a scripted teaching run is in progress; wait for it to finish",
}


class SimError(Exception):
    """A command the simulation refuses; ``status_code`` is the HTTP status to answer with."""

    status_code = 400

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else self.__class__.__name__


class SimBusyError(SimError):
    """The simulation is doing something that excludes this command (409)."""

    status_code = 409


class SimStateError(SimError):
    """The command needs a state the simulation is not in, e.g. no teaching session (409)."""

    status_code = 409


class SimNotFoundError(SimError):
    """A model (or other resource) the command names does not exist (404)."""

    status_code = 404


class SimUnavailableError(SimError):
    """The simulation thread is not running (503)."""

    status_code = 503


@dataclass
class _Command:
    kind: str
    args: dict[str, Any]
    future: Future[Any] = field(default_factory=Future)


def _check_vector(value: Any, n: int, name: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected {n} numbers") from exc
    if arr.shape != (n,):
        raise ValueError(f"{name}: expected {n} numbers, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: contains NaN or infinite values")
    return arr


class SimService:
    """Owns the simulation thread. ``start()`` once, ``stop()`` on shutdown (idempotent).

    Parameters
    ----------
    store : the demo store (:class:`app.store.DemoStore`): taught and executed demos are saved
        with ``store.add_demo``, replayed models read with ``store.get_model`` and the
        collaboration table with ``store.get_table``. Without a store nothing is saved.
    settings : the service settings (unused by the simulation itself for now).
    """

    def __init__(self, store: Any = None, settings: Any = None) -> None:
        self.store = store
        self.settings = settings
        self._queue: queue.Queue[_Command | None] = queue.Queue()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._mode = "idle"
        self._snapshot: dict[str, Any] = {"mode": "idle", "status": "not started"}
        # interactive teaching state (touched by the sim thread only)
        self._session: InteractiveSession | None = None
        self._teach_t0 = 0.0
        self._teach_frozen = False
        self._ended = ""  # why the last session ended by itself (time limit), for the 409
        self._published_k = 0  # the teaching step of the last published snapshot
        self._paused_shown = False  # the paused session's snapshot is published
        #: seconds of wall clock the running session's clock skipped (the machine too busy
        #: for real time for longer than MAX_LAG_STEPS allows); 0 while it keeps up
        self.teach_skipped_s = 0.0

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> None:
        with self._lock:
            if self._thread is not None and self._thread.is_alive():
                return
            self._stop.clear()
            self._thread = threading.Thread(target=self._run, name="sim", daemon=True)
            self._thread.start()
            self._snapshot = {"mode": "idle", "status": "ready"}
        logger.info("simulation thread started")

    def stop(self, timeout: float = 10.0) -> None:
        """Stop the thread (interrupting any run) and wait for it; safe to call twice."""
        thread = self._thread
        if thread is None:
            return
        self._stop.set()
        self._queue.put(None)
        thread.join(timeout)
        if thread.is_alive():
            logger.warning("simulation thread did not stop within %.1f s", timeout)
            return
        with self._lock:
            self._thread = None
            self._mode = "idle"
            self._snapshot = {"mode": "idle", "status": "stopped"}
        logger.info("simulation thread stopped")

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    @property
    def mode(self) -> str:
        return self._mode

    def snapshot(self) -> dict[str, Any]:
        """The latest state (a copy): mode, scene, status, joints, end-effector pose (w, x, y,
        z), stiffness in use, scene state. Cheap and thread-safe; poll it at any rate."""
        with self._lock:
            snap = dict(self._snapshot)
        snap["mode"] = self._mode
        return snap

    # ------------------------------------------------------------------ commands (any thread)
    def teach_start(
        self, scene: str, *, name: str | None = None, timeout: float = 60.0
    ) -> dict[str, Any]:
        """Begin an interactive teaching session in ``scene`` (saved later under ``name``
        unless the stop names it); returns the first snapshot, with the ``session_id``."""
        check_scene(scene)
        name = check_name(name)
        self._claim("teach")
        args = {"scene": scene, "name": name}
        return self._call("teach_start", args, timeout, release_on_error=True)

    def teach_rename(self, name: str | None) -> dict[str, Any]:
        """Name the running session (every client's stop then saves under it); returns
        ``{"session_id", "name"}``."""
        name = check_name(name)
        if self._mode != "teach":
            raise SimStateError(self._no_session_reason())
        return dict(self._call("teach_name", {"name": name}, 10.0))

    def set_hand_target(
        self, position: Any, orientation: Any, *, wait: bool = True, stamp: float | None = None
    ) -> dict[str, Any]:
        """Move the dragged target: position (3,) m inside the reach box
        (:func:`app.sim.guide.check_reach`), orientation (4,) w, x, y, z. The scene's guide
        makes the hand target of it (the knob's angle, the saw's slide, or the pose itself).

        ``wait=False`` queues the target and returns at once (for a viewer's gizmo that
        streams targets); the result is then the target as given. Such a target is
        time-stamped (``stamp``, a ``time.perf_counter()`` time: when the person put the gizmo
        there; default: now, on arrival) and played back on the session's clock
        (:class:`app.sim.teaching.DragPath`): the recording follows the drag's pace even
        when targets arrive in bursts or the simulation runs behind the wall clock.
        """
        p = check_reach(_check_vector(position, 3, "position"))
        q = _check_vector(orientation, 4, "orientation")
        nq = float(np.linalg.norm(q))
        if not 0.5 < nq < 2.0:
            raise ValueError(
                f"orientation: expected a unit quaternion w, x, y, z, got norm {nq:.3g}"
            )
        if self._mode != "teach":
            raise SimStateError(self._no_session_reason())
        args: dict[str, Any] = {"position": p, "orientation": q / nq}
        if not wait:
            now = time.perf_counter()
            args["stamp"] = now if stamp is None else min(float(stamp), now)
            self._queue.put(_Command("teach_target", args))
            return {"position": p.tolist(), "orientation": (q / nq).tolist()}
        return dict(self._call("teach_target", args, 10.0))

    def teach_stop(
        self, *, name: str | None = None, save: bool = True, timeout: float = 60.0
    ) -> dict[str, Any]:
        """End the session; the person's part of the recording is saved as a demo under
        ``name`` (else the session's name) and its summary returned (with a ``message``).
        A recording too short to read back is refused (409) and the session goes on.
        ``save=False`` ends the session and keeps nothing (``{"saved": False, ...}``)."""
        name = check_name(name)
        if self._mode != "teach":
            raise SimStateError(self._no_session_reason())
        args = {"name": name, "save": bool(save), "at": time.perf_counter()}
        return dict(self._call("teach_stop", args, timeout))

    def teach_handover(
        self, *, stiffness: str | None = None, timeout: float = 10.0
    ) -> dict[str, Any]:
        """The robot continues the taught motion (the online skill, from the current phase,
        where the hand is), with the hand-over's ``stiffness`` (see
        :data:`app.sim.online.HANDOVER_STIFFNESS`); refused (409) until the period is steady
        for two cycles."""
        if self._mode != "teach":
            raise SimStateError(self._no_session_reason())
        return dict(self._call("teach_handover", {"stiffness": stiffness}, timeout))

    def teach_takeback(self, *, timeout: float = 10.0) -> dict[str, Any]:
        """Control back to the person (as a drag does); the online learner continues."""
        if self._mode != "teach":
            raise SimStateError(self._no_session_reason())
        return dict(self._call("teach_takeback", {}, timeout))

    def teach_scripted(
        self,
        scene: str,
        periods: int,
        *,
        seed: int = 0,
        partner_rate: float = 0.5,
        timeout: float = COMMAND_TIMEOUT,
    ) -> dict[str, Any]:
        """A scripted teacher performs ``periods`` cycles; the demo is saved, summary returned.

        ``partner_rate`` (Hz, 0.1 to 2) is the sawing partner's rate (saw only).
        """
        check_scene(scene)
        check_periods(periods)
        check_partner_rate(partner_rate)
        self._claim("scripted")
        args = {
            "scene": scene,
            "periods": periods,
            "seed": int(seed),
            "partner_rate": float(partner_rate),
        }
        return dict(self._call("scripted", args, timeout, release_on_error=True))

    def replay(
        self,
        model_id: str,
        scene: str,
        periods: int | None = None,
        *,
        paced: bool = False,
        timeout: float = COMMAND_TIMEOUT,
    ) -> dict[str, Any]:
        """Replay a stored model; returns ``{"report": ..., "demo": summary or None}``."""
        check_scene(scene)
        if periods is not None:
            check_periods(periods)
        label = model_id
        if self.store is not None:
            try:
                summary = self.store.get_model_summary(model_id)
                label = str(summary.get("name") or model_id)
            except (KeyError, LookupError, AttributeError, OSError, ValueError):
                summary = {}
            taught = self._taught_scene(summary)
            if taught and taught != scene and scene != "free":
                alone = "" if taught == "free" else " (or in 'free' for the motion alone)"
                raise ValueError(
                    f"scene: model {label!r} was taught in the {taught} scene, not {scene}; "
                    f"replay it in '{taught}'{alone}"
                )
        return self.replay_skill(
            self._load_skill(model_id),
            scene,
            periods,
            paced=paced,
            timeout=timeout,
            name=f"replay of {label} ({scene})",
        )

    def replay_skill(
        self,
        skill: Any,
        scene: str,
        periods: int | None = None,
        *,
        paced: bool = False,
        timeout: float = COMMAND_TIMEOUT,
        name: str | None = None,
    ) -> dict[str, Any]:
        """Replay an in-memory :class:`rpdmp.Skill` (same result as :meth:`replay`); the
        executed run is stored under ``name`` (default ``"replay (<scene>)"``)."""
        check_scene(scene)
        if periods is not None:
            check_periods(periods)
        self._claim("replay")
        args = {
            "skill": skill,
            "scene": scene,
            "periods": periods,
            "paced": bool(paced),
            "name": name or f"replay ({scene})",
        }
        return dict(self._call("replay", args, timeout, release_on_error=True))

    # ------------------------------------------------------------------ helpers (caller side)
    def _taught_scene(self, model_summary: dict[str, Any]) -> str:
        """The scene of the demo a model was fitted to ("" when unknown or not a sim scene)."""
        demo_id = model_summary.get("demo_id") if isinstance(model_summary, dict) else None
        if not demo_id or self.store is None:
            return ""
        try:
            scene = self.store.get_demo(str(demo_id)).get("scene")
        except (KeyError, LookupError, AttributeError, OSError, ValueError):
            return ""
        return scene if isinstance(scene, str) and scene in SCENES else ""

    def _load_skill(self, model_id: str) -> Any:
        from rpdmp import Skill

        if self.store is None:
            raise SimNotFoundError(f"model {model_id!r} not found (no store)")
        try:
            model = self.store.get_model(model_id)
        except LookupError as exc:
            raise SimNotFoundError(str(exc) or f"model {model_id!r} not found") from None
        try:
            return Skill.from_dict(model)
        except ValueError as exc:
            raise ValueError(f"model: {exc}") from exc

    def _claim(self, mode: str) -> None:
        """Enter ``mode`` (teach, scripted, replay) from idle, or refuse with the reason."""
        if not self.running:
            raise SimUnavailableError("the simulation is not running")
        with self._lock:
            if self._mode != "idle":
                raise SimBusyError(
                    BUSY_REASONS.get(self._mode, f"the simulation is busy ({self._mode})")
                )
            self._mode = mode

    def _release(self) -> None:
        with self._lock:
            self._mode = "idle"

    def _call(
        self, kind: str, args: dict[str, Any], timeout: float, *, release_on_error: bool = False
    ) -> Any:
        if not self.running:
            if release_on_error:
                self._release()
            raise SimUnavailableError("the simulation is not running")
        cmd = _Command(kind, args)
        self._queue.put(cmd)
        try:
            return cmd.future.result(timeout)
        except TimeoutError:
            raise SimBusyError(
                f"the simulation did not answer {kind!r} within {timeout:g} s"
            ) from None

    def _publish(self, snap: dict[str, Any]) -> None:
        with self._lock:
            self._snapshot = snap

    # ------------------------------------------------------------------ the simulation thread
    def _run(self) -> None:
        while not self._stop.is_set():
            session = self._session
            behind = (
                session is not None
                and not (session.paused or self._teach_frozen)
                and time.perf_counter() - self._teach_t0 > (session.k + 1) * DT
            )
            try:  # behind the wall clock: no sleep, catch up
                cmd = (
                    self._queue.get_nowait()
                    if behind
                    else self._queue.get(timeout=TEACH_WAKE_S if session is not None else 0.1)
                )
            except queue.Empty:
                cmd = None
            if cmd is not None:
                self._execute(cmd)
            if self._session is not None:
                try:
                    self._advance_teaching()
                except Exception as exc:  # never let a teaching step kill the thread
                    logger.exception("teaching step failed")
                    self._teach_frozen = True
                    self._publish({"mode": "teach", "status": f"stopped: error: {exc}"})
        self._close_teaching()
        # Fail whatever is still queued so no caller waits forever.
        while True:
            try:
                left = self._queue.get_nowait()
            except queue.Empty:
                break
            if left is not None and not left.future.done():
                left.future.set_exception(SimUnavailableError("the simulation stopped"))

    def _execute(self, cmd: _Command) -> None:
        handler: Callable[[dict[str, Any]], Any] = getattr(self, f"_do_{cmd.kind}")
        try:
            result = handler(cmd.args)
        except Exception as exc:  # the thread must survive any failed command
            logger.warning("simulation command %s failed: %s", cmd.kind, exc)
            if cmd.kind == "teach_start":
                self._close_teaching()
            if cmd.kind in ("teach_start", "scripted", "replay"):
                self._release()
            self._publish({"mode": self._mode, "status": f"error: {exc}"})
            cmd.future.set_exception(exc)
            return
        cmd.future.set_result(result)

    def _hooks(self, paced: bool) -> RunHooks:
        return RunHooks(should_stop=self._stop.is_set, publish=self._publish, paced=paced)

    def _save(self, demo: Any) -> dict[str, Any] | None:
        if self.store is None:
            return None
        summary: dict[str, Any] = self.store.add_demo(demo)
        return summary

    # teaching -----------------------------------------------------------
    def _do_teach_start(self, args: dict[str, Any]) -> dict[str, Any]:
        self._close_teaching()
        table = self.store.get_table() if self.store is not None else None
        session = InteractiveSession(args["scene"], table=table, name=args.get("name"))
        self._session = session
        self._paused_shown = False
        self._teach_t0 = time.perf_counter()
        self.teach_skipped_s = 0.0
        self._teach_frozen = False
        self._ended = ""
        self._published_k = 0
        snap = self._teach_snapshot("teaching")
        self._publish(snap)
        return snap

    def _teach_snapshot(self, status: str) -> dict[str, Any]:
        session = self._session
        assert session is not None
        snap = snapshot_of(session.world, session.session.stiffness, status, "teach")
        snap.update(session.feedback())
        return snap

    def _do_teach_target(self, args: dict[str, Any]) -> dict[str, Any]:
        if self._session is None:
            raise SimStateError(self._no_session_reason())
        session = self._session
        if session.paused:
            # the person may be back: the simulated clock goes on from now, without a burst
            self._teach_t0 = time.perf_counter() - session.k * DT
        stamp = args.get("stamp")
        # on the session's clock, as the wall clock runs it (the simulation may lag behind it)
        at = None if stamp is None else float(stamp) - self._teach_t0
        arrived = time.perf_counter() - self._teach_t0
        if session.drag(args["position"], args["orientation"], at=at, arrived=arrived):
            self._paused_shown = False
        out = session.feedback()
        out.update(position=args["position"].tolist(), orientation=args["orientation"].tolist())
        return out

    def _do_teach_name(self, args: dict[str, Any]) -> dict[str, Any]:
        if self._session is None:
            raise SimStateError(self._no_session_reason())
        self._session.name = args["name"]
        self._publish(self._teach_snapshot("paused" if self._session.paused else "teaching"))
        return {"session_id": self._session.id, "name": self._session.name}

    def _do_teach_handover(self, args: dict[str, Any]) -> dict[str, Any]:
        return self._online_command("handover", args.get("stiffness"))

    def _do_teach_takeback(self, args: dict[str, Any]) -> dict[str, Any]:
        return self._online_command("takeback")

    def _online_command(self, which: str, *args: Any) -> dict[str, Any]:
        from .online import HandoverRefused

        if self._session is None:
            raise SimStateError(self._no_session_reason())
        try:
            out = getattr(self._session.online, which)(*args)
        except HandoverRefused as exc:
            raise SimStateError(str(exc)) from None
        snap = self._teach_snapshot("teaching")
        self._publish(snap)
        return {**out, **snap}

    def _no_session_reason(self) -> str:
        if self._ended:
            return f"no teaching session: {self._ended}; start a new one with /api/teach/start"
        return "no teaching session: start one with /api/teach/start"

    def _advance_teaching(self) -> None:
        """Step the teaching session up to wall-clock time (at most 50 ms per call); at the
        session's time limit, end it and save what was recorded."""
        session = self._session
        if session is None or self._teach_frozen:
            return
        if session.paused:
            # nobody there: hold the simulation (nothing recorded, the time limit waits)
            self._teach_t0 = time.perf_counter() - session.k * DT
            if not self._paused_shown:
                self._paused_shown = True
                self._publish(self._teach_snapshot("paused"))
            return
        due = int((time.perf_counter() - self._teach_t0) / DT) - session.k
        if due > MAX_LAG_STEPS:
            # a machine too busy for real time: slow the simulated clock down instead of
            # falling ever further behind the person (that part of the drag is skipped)
            skipped = (due - MAX_LAG_STEPS) * DT
            self._teach_t0 += skipped
            session.drag_path.shift(-skipped)
            self.teach_skipped_s += skipped
            due = MAX_LAG_STEPS
        for _ in range(min(max(due, 0), 50)):
            if session.time >= MAX_TEACH_SECONDS:
                self._end_teaching(
                    f"the session reached its {MAX_TEACH_SECONDS:g} s limit", save=True
                )
                return
            if not session.step():
                self._teach_frozen = True  # no further steps; teach_stop saves what exists
                snap = self._teach_snapshot(f"stopped: {session.stopped_reason}")
                snap["message"] = (
                    f"The arm stopped ({session.stopped_reason}). Stop and save keeps what "
                    "was recorded."
                )
                self._publish(snap)
                return
        if due > 0 and session.k - self._published_k >= PUBLISH_EVERY_STEPS:
            self._published_k = session.k
            self._publish(self._teach_snapshot("teaching"))

    def _catch_up(self, until: float) -> None:
        """Run the teaching steps still due at ``until`` (a perf_counter time: when Stop was
        asked), so that a simulation behind the wall clock records the person's motion up to
        the click."""
        session = self._session
        if session is None or self._teach_frozen or session.paused:
            return
        due = min(int((until - self._teach_t0) / DT) - session.k, MAX_LAG_STEPS)
        for _ in range(max(due, 0)):
            if session.time >= MAX_TEACH_SECONDS or not session.step():
                return

    def _end_teaching(self, why: str, *, save: bool) -> None:
        """End the session from the simulation thread (time limit): save it when it can be
        read back, and leave a message in the snapshot and for the next target."""
        session = self._session
        assert session is not None
        summary: dict[str, Any] | None = None
        problem = session.recording_problem()
        message = why
        if save and problem is None:
            self._publish({**self._teach_snapshot("saving"), "message": f"{why}: saving"})
            try:
                demo = session.demonstration()
                summary = self._save(demo) or demo.summary()
            except Exception as exc:  # a full disk: say so, keep the thread
                logger.exception("saving the teaching session failed")
                message = f"{why}; saving failed: {exc}"
            else:
                message = (
                    f"{why}; it was saved as demo {summary.get('id', '')} "
                    f"({summary.get('name', '')}, {summary.get('n_samples', 0)} samples)"
                )
        elif problem is not None:
            message = f"{why}; nothing was saved: {problem}"
        self._ended = message
        self._close_teaching()
        self._release()
        snap: dict[str, Any] = {
            "mode": "idle",
            "status": "ended",
            "message": message,
            "session_id": session.id,
            "name": session.name,
        }
        if summary is not None:
            snap["last"] = summary
        self._publish(snap)

    def _do_teach_stop(self, args: dict[str, Any]) -> dict[str, Any]:
        session = self._session
        if session is None:
            raise SimStateError(self._no_session_reason())
        ended = {"session_id": session.id, "name": args.get("name") or session.name}
        if not args.get("save", True):
            self._close_teaching()
            self._release()
            message = "the session was stopped; nothing was saved"
            self._ended = ""
            self._publish({"mode": "idle", "status": "ready", "message": message, **ended})
            return {"saved": False, "message": message, **ended}
        problem = session.recording_problem()
        if problem is not None and session.too_short:
            raise SimStateError(f"cannot save yet: {problem}")  # the session goes on
        self._publish({**self._teach_snapshot("saving"), "message": "saving the recording"})
        self._catch_up(float(args.get("at", time.perf_counter())))
        try:
            if problem is not None:
                message = f"the session was stopped; nothing was saved: {problem}"
                self._publish({"mode": "idle", "status": "ready", "message": message, **ended})
                raise SimStateError(message)
            demo = session.demonstration(args.get("name"))
            summary = self._save(demo) or demo.summary()
            online = self._save_online(session, summary)
        finally:
            self._close_teaching()
            self._release()
        out = dict(summary)
        out["online_model"] = online
        out["message"] = (
            f"saved demo {summary.get('id', '')} ({summary.get('name', '')}): "
            f"{summary.get('n_samples', 0)} samples, {summary.get('duration_s', 0.0):.1f} s"
        )
        out["saved"] = True
        out["session_id"] = session.id
        self._ended = ""
        self._publish(
            {
                "mode": "idle",
                "status": "ready",
                "last": summary,
                "message": out["message"],
                **ended,
                "name": summary.get("name"),
            }
        )
        return out

    def _save_online(self, session: InteractiveSession, demo: dict[str, Any]) -> Any:
        """The session's online skill stored as a model next to its recording (None when
        there is none); a failure to store it does not lose the recording."""
        from .online import save_online_model

        try:
            return save_online_model(self.store, session.online, demo)
        except Exception:
            logger.exception("saving the online skill failed")
            return None

    def _close_teaching(self) -> None:
        if self._session is not None:
            self._session.close()
        self._session = None

    # runs ------------------------------------------------------------------
    def _do_scripted(self, args: dict[str, Any]) -> dict[str, Any]:
        try:
            table = self.store.get_table() if self.store is not None else None
            demo = teach_scripted(
                args["scene"],
                args["periods"],
                seed=args["seed"],
                table=table,
                partner_rate=args["partner_rate"],
                hooks=self._hooks(paced=False),
            )
            summary = self._save(demo) or demo.summary()
        finally:
            self._release()
        self._publish({"mode": "idle", "status": "ready", "last": summary})
        return summary

    def _do_replay(self, args: dict[str, Any]) -> dict[str, Any]:
        try:
            table = self.store.get_table() if self.store is not None else None
            demo, report = replay_skill(
                args["skill"],
                args["scene"],
                args["periods"],
                table=table,
                hooks=self._hooks(paced=args["paced"]),
            )
            demo.name = str(args["name"])
            summary = self._save(demo) if demo.n_samples >= 2 else None
        finally:
            self._release()
        self._publish({"mode": "idle", "status": f"replay {report['status']}"})
        return {
            "report": report,
            "demo": summary,
            "demo_id": None if summary is None else summary.get("id"),
        }


__all__ = [
    "MAX_PERIODS",
    "MAX_TEACH_SECONDS",
    "SimBusyError",
    "SimError",
    "SimNotFoundError",
    "SimService",
    "SimStateError",
    "SimUnavailableError",
]
