"""The viewer's side panel: pick a stored demo or model and show it; teach from the browser.

The panel sees the viewer only through :class:`Panel` (implemented by
:class:`app.viewer.server.ViewerService`). Callbacks run in viser's thread pool; they call the
same methods as the HTTP API and report errors in the panel, never raise.
"""

from __future__ import annotations

import logging
import time
from typing import TYPE_CHECKING, Any, Protocol

from viser import Icon

from app.sim.scenes import SCENES

if TYPE_CHECKING:
    from viser import ViserServer

    from .live import Simulation

logger = logging.getLogger(__name__)

#: Seconds between refreshes of the demo and model list.
LIST_REFRESH_S = 3.0
NOTHING = "(nothing stored)"


def _label(kind: str, summary: dict[str, Any]) -> str:
    return f"{kind}: {summary.get('name') or '?'} [{summary['id']}]"


class Panel(Protocol):
    """What the panel needs of the viewer: the store's lists, drawing, the simulation."""

    @property
    def sim(self) -> Simulation | None: ...

    def list_demos(self) -> list[dict[str, Any]]: ...

    def list_models(self) -> list[dict[str, Any]]: ...

    def show_demo(self, demo_id: str) -> list[str]: ...

    def show_model(self, model_id: str, periods: float = ...) -> list[str]: ...

    def clear(self) -> list[str]: ...


class ViewerGui:
    """The GUI handles of one viewer (built in ``ViewerService.start``)."""

    def __init__(self, service: Panel, server: ViserServer) -> None:
        self.service = service
        gui = server.gui
        self._items: dict[str, tuple[str, str]] = {}
        self._last_refresh = 0.0
        self._status_text = ""
        with gui.add_folder("Demos and models"):
            self.item = gui.add_dropdown("Item", (NOTHING,))
            self.periods = gui.add_number("Periods", 1.0, min=0.1, max=20.0, step=0.1)
            self.show = gui.add_button("Show", icon=Icon.EYE)
            self.clear = gui.add_button("Clear", icon=Icon.TRASH)
            self.message = gui.add_markdown("")
        with gui.add_folder("Teaching"):
            self.scene = gui.add_dropdown("Scene", SCENES)
            self.name = gui.add_text("Name", "")
            self.teach_start = gui.add_button("Start teaching", icon=Icon.PLAYER_PLAY)
            self.teach_stop = gui.add_button("Stop and save", icon=Icon.DEVICE_FLOPPY)
            self.status = gui.add_markdown("")
            self.teach_message = gui.add_markdown("")
            gui.add_markdown("Drag the gizmo at the hand: the arm follows it compliantly.")
        self.show.on_click(lambda _: self.show_selected())
        self.clear.on_click(lambda _: self.clear_all())
        self.teach_start.on_click(lambda _: self.start_teaching())
        self.teach_stop.on_click(lambda _: self.stop_teaching())
        if service.sim is None:
            for handle in (self.scene, self.name, self.teach_start, self.teach_stop):
                handle.disabled = True
            self.teach_message.content = "Simulation off: teaching is unavailable."
        self.refresh()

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

    def show_status(self, snap: dict[str, Any]) -> None:
        """Show a simulation snapshot's mode and status (called by the polling thread)."""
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
        try:
            sim.teach_start(str(self.scene.value))
        except Exception as exc:  # busy, stopped: say why in the panel
            self.teach_message.content = f"Cannot start teaching: {exc}"
            return
        self.teach_message.content = "Teaching: drag the gizmo, then stop and save."

    def stop_teaching(self) -> None:
        """End the session and save the demo under the typed name ("Stop and save")."""
        sim = self.service.sim
        if sim is None:
            return
        try:
            summary = sim.teach_stop(name=str(self.name.value).strip() or None)
        except Exception as exc:
            self.teach_message.content = f"Cannot stop teaching: {exc}"
            return
        saved = f"Saved demo {summary.get('id', '')} ({summary.get('name', '')})."
        self.teach_message.content = saved
        self.refresh()
