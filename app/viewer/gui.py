"""The viewer's side panel: show stored demos and models, teach, fit, compare and replay.

The panel sees the viewer only through :class:`Panel` (implemented by
:class:`app.viewer.server.ViewerService`). Callbacks run in viser's thread pool; they call the
same methods as the HTTP API and report errors in the panel, never raise.

While a teaching session runs, :meth:`ViewerGui.show_status` (called by the polling thread with
each snapshot) shows what the studio sees: the hand against its target, whether the arm
follows and why not, the cycles and period recognised so far, whether they are enough to fit,
and the time left in the session.
"""

from __future__ import annotations

import logging
import threading
import time
from typing import TYPE_CHECKING, Any, Protocol

from viser import Icon

from app.demo import MAX_LABEL_CHARS, clean_label
from app.sim.scenes import SCENES

from .drawn import DEMO_COLOR, MODEL_COLOR
from .live import LIVE_COLOR

if TYPE_CHECKING:
    from viser import ViserServer

    from .live import Simulation

logger = logging.getLogger(__name__)

#: Seconds between refreshes of the demo and model list.
LIST_REFRESH_S = 3.0
NOTHING = "(nothing stored)"
#: Shortest interval (s) between two updates of the live feedback text.
FEEDBACK_EVERY_S = 0.25


def _label(kind: str, summary: dict[str, Any]) -> str:
    return f"{kind}: {summary.get('name') or '?'} [{summary['id']}]"


def _swatch(color: tuple[int, int, int], text: str) -> str:
    r, g, b = color
    return (
        f'<span style="display:inline-block;width:0.9em;height:0.9em;margin-right:0.35em;'
        f'background:rgb({r},{g},{b});border-radius:2px"></span>{text}'
    )


LEGEND_HTML = (
    '<div style="font-size:0.85em;line-height:1.6">'
    + "<br>".join(
        (
            _swatch(DEMO_COLOR, "demonstration (trail, frames, stiffness)"),
            _swatch(MODEL_COLOR, "reproduction: the model's rollout"),
            _swatch(LIVE_COLOR, "live hand path and stiffness in use"),
        )
    )
    + "<br>Frames: dark line = tool x, light line = tool z (approach)."
    "<br>Ellipsoids: stiffness, 1 cm per 1000 N/m, at 8 phases of a cycle.</div>"
)


def report_lines(report: dict[str, Any]) -> list[str]:
    """A replay report in words with units: the short form of :mod:`app.sim.reports`."""
    from app.sim.reports import SUMMARY_KEYS, report_text

    return report_text(report, indent="", keys=SUMMARY_KEYS)


class Panel(Protocol):
    """What the panel needs of the viewer: the store's lists, drawing, fitting, the simulation."""

    @property
    def sim(self) -> Simulation | None: ...

    def list_demos(self) -> list[dict[str, Any]]: ...

    def list_models(self) -> list[dict[str, Any]]: ...

    def show_demo(self, demo_id: str) -> list[str]: ...

    def show_model(self, model_id: str, periods: float = ...) -> list[str]: ...

    def clear(self) -> list[str]: ...

    def set_offset(self, on: bool) -> Any: ...

    def fit_demo(self, demo_id: str) -> dict[str, Any]: ...

    def replay_model(self, model_id: str, scene: str) -> dict[str, Any]: ...


class ViewerGui:
    """The GUI handles of one viewer (built in ``ViewerService.start``)."""

    def __init__(self, service: Panel, server: ViserServer) -> None:
        self.service = service
        gui = server.gui
        self._items: dict[str, tuple[str, str]] = {}
        self._last_refresh = 0.0
        self._status_text = ""
        self._feedback_text = ""
        self._feedback_at = 0.0
        self.saved: dict[str, Any] | None = None  # the demo saved last (for fit and compare)
        self.fitted: dict[str, Any] | None = None  # the model fitted to it
        self.busy = threading.Lock()  # one long action (save, fit, replay) at a time
        self.session_id: str | None = None  # the session the teaching messages belong to
        self._shown_name: str | None = None  # the session name last shown in the name box
        with gui.add_folder("Teaching"):
            self.scene = gui.add_dropdown("Scene", SCENES)
            self.name = gui.add_text("Name", "", hint=f"at most {MAX_LABEL_CHARS} characters")
            self.name.on_update(lambda _: self._bound_name())
            self.teach_start = gui.add_button("Start teaching", icon=Icon.PLAYER_PLAY)
            self.teach_stop = gui.add_button("Stop and save", icon=Icon.DEVICE_FLOPPY)
            self.status = gui.add_markdown("")
            self.feedback = gui.add_markdown("")
            self.time_left = gui.add_progress_bar(100.0, visible=False)
            self.teach_message = gui.add_markdown("")
            self.fit = gui.add_button("Fit and compare", icon=Icon.CHART_LINE, disabled=True)
            self.replay = gui.add_button(
                "Replay in the same scene", icon=Icon.REPEAT, disabled=True
            )
            self.fit_message = gui.add_markdown("")
            self.hint = gui.add_markdown(
                "Drag the gizmo's arrows or planes (not the background, which turns the "
                "camera). Drill: drag around the wheel. Saw: drag along its guide. Free: the "
                "hand follows; the rings teach the orientation."
            )
        with gui.add_folder("Demos and models"):
            self.item = gui.add_dropdown("Item", (NOTHING,))
            self.periods = gui.add_number("Periods", 1.0, min=0.1, max=20.0, step=0.1)
            self.show = gui.add_button("Show", icon=Icon.EYE)
            self.clear = gui.add_button("Clear", icon=Icon.TRASH)
            self.offset = gui.add_checkbox(
                "Reproduction beside", False, hint="move the reproductions beside the demos"
            )
            self.message = gui.add_markdown("")
            self.legend = gui.add_html(LEGEND_HTML)
        self.show.on_click(lambda _: self.show_selected())
        self.clear.on_click(lambda _: self.clear_all())
        self.teach_start.on_click(lambda _: self._answer(self.start_teaching))
        self.teach_stop.on_click(lambda _: self._answer(self.stop_teaching))
        self.fit.on_click(lambda _: self._answer(self.fit_and_compare))
        self.replay.on_click(lambda _: self._answer(self.replay_fitted))
        self.offset.on_update(lambda _: self.service.set_offset(bool(self.offset.value)))
        self.name.on_update(lambda _: self.rename_session())
        if service.sim is None:
            for handle in (self.scene, self.name, self.teach_start, self.teach_stop):
                handle.disabled = True
            self.teach_message.content = "Simulation off: teaching is unavailable."
        self.refresh()

    def _answer(self, action: Any) -> None:
        """A button's click: ``action`` runs in a thread of its own, so viser's callback pool
        (which also carries the gizmo's drag updates) is free at once and the panel's first
        message reaches the browser without waiting for the work (saving, building a scene)."""
        threading.Thread(target=action, name="viewer-panel", daemon=True).start()

    def _bound_name(self) -> None:
        """A typed name is cleaned and cut as the API cleans names (control characters
        dropped, at most :data:`~app.demo.MAX_LABEL_CHARS`), so no client can store more."""
        value = str(self.name.value)
        clean = clean_label(value) or ""
        if clean != value.strip() or len(value) > MAX_LABEL_CHARS:
            self.name.value = clean  # type: ignore[misc]

    # ------------------------------------------------------------------ list
    def refresh(self) -> None:
        """Reload the demo and model list from the store (keeps the current choice)."""
        items: dict[str, tuple[str, str]] = {}
        for s in self.service.list_demos():
            items[_label("demo", s)] = ("demo", s["id"])
        for s in self.service.list_models():
            items[_label("model", s)] = ("model", s["id"])
        self._last_refresh = time.monotonic()
        if items == self._items:
            return
        self._items = items
        options = tuple(items) or (NOTHING,)
        current = self.item.value
        self.item.options = options
        # viser types the setter wider than the getter, which mypy reads as read-only
        self.item.value = current if current in options else options[-1]  # type: ignore[misc]

    def tick(self) -> None:
        """Called by the polling thread: refresh the list now and then."""
        if time.monotonic() - self._last_refresh >= LIST_REFRESH_S:
            self.refresh()

    def scene_ready(self) -> None:
        """The robot model is loaded (the loading notice of each browser says the rest)."""

    def follow_session(self, snap: dict[str, Any]) -> None:
        """Messages belong to a session: a new one (started here or by another client) clears
        the last one's, and the name box shows the session's name."""
        sid = snap.get("session_id")
        if not sid or sid == self.session_id:
            name = snap.get("name")
            if sid and name != self._shown_name and snap.get("mode") == "teach":
                self._shown_name = name
                if str(self.name.value).strip() != (name or ""):
                    self.name.value = name or ""  # type: ignore[misc]
            return
        if snap.get("mode") == "teach":
            self.teach_message.content = "Teaching: drag the gizmo, then stop and save."
            self.fit_message.content = ""
            self.saved = self.fitted = None
            self.fit.disabled = self.replay.disabled = True
            self._shown_name = snap.get("name")
            self.name.value = self._shown_name or ""  # type: ignore[misc]
            if snap.get("scene") in SCENES and self.scene.value != snap["scene"]:
                self.scene.value = snap["scene"]  # type: ignore[misc]
        # last: whoever sees the new session's id sees the panel already cleared for it
        self.session_id = str(sid)

    def rename_session(self) -> None:
        """The name box changed: the running session takes the name (every client's stop
        then saves under it)."""
        sim = self.service.sim
        name = str(self.name.value).strip() or None
        if sim is None or sim.mode != "teach" or name == self._shown_name:
            return
        try:
            sim.teach_rename(name)
        except Exception as exc:  # the session just ended, a name too long
            self.teach_message.content = f"Cannot name the session: {exc}"
            return
        self._shown_name = name

    def show_status(self, snap: dict[str, Any]) -> None:
        """Show a simulation snapshot: mode, status and, while teaching, the live feedback."""
        self.follow_session(snap)
        mode, status = str(snap.get("mode", "idle")), str(snap.get("status", ""))
        scene = snap.get("scene")
        where = f" ({scene})" if scene else ""
        text = f"**{mode}**{where}: {status}" if status else f"**{mode}**{where}"
        if text != self._status_text:
            self._status_text = text
            self.status.content = text
            teaching = mode == "teach"
            self.teach_stop.disabled = not teaching
            self.teach_start.disabled = mode != "idle"
            if (
                status == "ended"
                and snap.get("message")
                and snap.get("session_id")
                in (
                    None,
                    self.session_id,
                )
            ):
                # the session ended by itself (time limit): say so, offer to fit what was saved
                self.teach_message.content = f"Session ended: {snap['message']}."
                last = snap.get("last")
                if isinstance(last, dict) and last.get("id"):
                    self._saved(last)
        feedback = self.feedback_text(snap) if mode == "teach" else ""
        now = time.monotonic()
        if feedback != self._feedback_text and (
            not feedback or now - self._feedback_at >= FEEDBACK_EVERY_S
        ):
            self._feedback_at = now
            self._feedback_text = feedback
            self.feedback.content = feedback
        if mode == "teach" and snap.get("time_limit_s"):
            left, limit = float(snap.get("time_left_s", 0.0)), float(snap["time_limit_s"])
            percent = round(max(0.0, min(100.0, 100.0 * left / limit)), 1)
            if percent != self.time_left.value:  # a message to every client: only on change
                self.time_left.value = percent  # type: ignore[misc]
            if not self.time_left.visible:
                self.time_left.visible = True
        elif self.time_left.visible:
            self.time_left.visible = False

    @staticmethod
    def feedback_text(snap: dict[str, Any]) -> str:
        """The live teaching feedback as markdown, in plain words (empty without a session)."""
        if "hand_error_m" not in snap:
            return ""
        lines = []
        blocked = snap.get("blocked") or []
        if snap.get("paused"):
            pass
        elif blocked:
            why = "; ".join(str(b.get("message", "")) for b in blocked)
            lines.append(f"**The arm cannot follow**: {why}.")
        elif not snap.get("following"):
            err = float(snap.get("hand_error_m") or 0.0) * 100.0
            lines.append(f"The hand is catching up ({err:.0f} cm behind).")
        progress = snap.get("progress")
        if progress:
            lines.append(f"**{progress}**" if snap.get("ready_to_fit") else str(progress))
        left = float(snap.get("time_left_s", 0.0))
        limit = float(snap.get("time_limit_s", 0.0))
        if limit and left < 120.0:
            lines.append(f"{int(left // 60)}:{int(left % 60):02d} left; then it saves by itself.")
        return "  \n".join(lines)

    # ------------------------------------------------------------------ callbacks
    def show_selected(self) -> None:
        """Show the demo or model chosen in the dropdown (the "Show" button)."""
        choice = self._items.get(self.item.value)
        if choice is None:
            self.message.content = "Nothing to show: upload or teach a demo first."
            return
        kind, item_id = choice
        try:
            if kind == "demo":
                self.service.show_demo(item_id)
            else:
                self.service.show_model(item_id, periods=float(self.periods.value))
        except (LookupError, ValueError) as exc:
            self.message.content = f"Cannot show {kind} {item_id}: {exc}"
            return
        except Exception as exc:
            logger.exception("3D viewer: show %s %s failed", kind, item_id)
            self.message.content = f"Cannot show {kind} {item_id}: {type(exc).__name__}"
            return
        self.message.content = f"Showing {kind} {item_id}."

    def clear_all(self) -> None:
        self.service.clear()
        self.message.content = ""

    def start_teaching(self) -> None:
        """Start a teaching session in the chosen scene ("Start teaching")."""
        sim = self.service.sim
        if sim is None:
            return
        scene = str(self.scene.value)
        # answer the click at once; building the scene takes a moment
        self.teach_start.disabled = True
        self.teach_message.content = f"Starting a session in the {scene} scene ..."
        self.fit_message.content = ""
        try:
            snap = sim.teach_start(scene, name=str(self.name.value).strip() or None)
        except Exception as exc:  # busy, stopped: say why in the panel
            self.teach_message.content = f"Cannot start teaching: {exc}"
            self.teach_start.disabled = sim.mode != "idle"
            return
        self.follow_session(snap)
        self.teach_message.content = "Teaching: drag the gizmo, then stop and save."

    def stop_teaching(self) -> None:
        """End the session and save the demo under the typed name ("Stop and save")."""
        sim = self.service.sim
        if sim is None:
            return
        if not self.busy.acquire(blocking=False):
            self.teach_message.content = "Busy: wait for the running action to finish."
            return
        self.teach_stop.disabled = True
        self.teach_message.content = "Saving the recording ..."
        try:
            # the name box shows the session's name (typed here or on the page)
            summary = sim.teach_stop(name=clean_label(str(self.name.value)))
        except Exception as exc:
            self.teach_message.content = f"Cannot stop teaching: {exc}"
            self.teach_stop.disabled = sim.mode != "teach"
            return
        finally:
            self.busy.release()
        self.teach_message.content = str(
            summary.get("message") or f"Saved demo {summary.get('id', '')}."
        )
        self._saved(summary)
        self.refresh()

    def _saved(self, summary: dict[str, Any]) -> None:
        self.saved = summary
        self.fitted = None
        self.fit.disabled = False
        self.replay.disabled = True
        self.fit_message.content = (
            f"Next: fit demo {summary.get('id')} and compare it with its reproduction."
        )

    def fit_and_compare(self) -> None:
        """Fit the demo saved last, draw it against the model's rollout ("Fit and compare")."""
        saved = self.saved
        if saved is None:
            self.fit_message.content = "Teach and save a demo first."
            return
        if not self.busy.acquire(blocking=False):
            self.fit_message.content = "Busy: wait for the running action to finish."
            return
        self.fit.disabled = True
        self.fit_message.content = f"Fitting demo {saved.get('id')} ..."
        try:
            model = self.service.fit_demo(str(saved["id"]))
            self.service.clear()
            self.service.show_demo(str(saved["id"]))
            self.service.show_model(str(model["id"]), periods=1.0)
        except Exception as exc:
            self.fit_message.content = f"Cannot fit demo {saved.get('id')}: {exc}"
            self.fit.disabled = False
            return
        finally:
            self.busy.release()
        self.fitted = model
        self.replay.disabled = self.service.sim is None
        errors = (model.get("metrics") or {}).get("errors") or {}
        parts = []
        for channel, e in errors.items():
            if isinstance(e, dict) and "mean" in e:
                parts.append(f"{channel} {e['mean']:.3g} {e.get('unit', '')}".strip())
        period = model.get("period_s")
        shown = f"period {period:.3f} s, " if isinstance(period, (int, float)) else ""
        self.fit_message.content = (
            f"Model {model['id']} fitted ({shown}{model.get('n_cycles', '?')} cycles): blue is "
            f"the demonstration, orange the reproduction. Mean fit error: "
            f"{', '.join(parts) or 'n/a'}."
        )
        self.refresh()

    def replay_fitted(self) -> None:
        """Replay the fitted model in the demo's scene, in real time ("Replay")."""
        model, saved = self.fitted, self.saved
        if model is None or saved is None:
            self.fit_message.content = "Fit a demo first."
            return
        scene = str(saved.get("scene") or self.scene.value)
        if not self.busy.acquire(blocking=False):
            self.fit_message.content = "Busy: wait for the running action to finish."
            return
        self.replay.disabled = True
        self.fit_message.content = f"Replaying model {model['id']} in the {scene} scene ..."
        try:
            result = self.service.replay_model(str(model["id"]), scene)
        except Exception as exc:
            self.fit_message.content = f"Cannot replay model {model['id']}: {exc}"
            return
        finally:
            self.busy.release()
            self.replay.disabled = False
        report = result.get("report") or {}
        self.fit_message.content = f"Replay of model {model['id']} in {scene}:  \n" + "  \n".join(
            report_lines(report)
        )
        self.refresh()
