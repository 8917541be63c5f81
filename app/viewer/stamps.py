"""When the person moved the gizmo: the page's own time of each dragged pose.

viser's client sends a dragged gizmo's pose at most every 50 ms, and a page drawn without a GPU
sends it later still (up to half a second when a frame takes long), so the time a pose reaches
the studio says little about when the mouse was there. The studio's proxy therefore adds a
small script to the viser page (:func:`inject`) that writes into each gizmo update message, as
``rpdmp_t``, the time (ms since the epoch, the page's clock) of the latest pointer move, the
one the pose comes from. The proxy takes that field out again before viser reads the message
(:func:`take_stamp`) and hands it to :class:`PageStamps`, which the viewer reads when the
update arrives (one stamp per update, in order), turned into the studio's clock: the page's
clock plus the smallest offset seen between a stamp's arrival and its time (the clocks'
offset and the quickest delivery).
"""

from __future__ import annotations

import collections
import threading
import time

#: The field the page adds to a gizmo update (the proxy removes it).
FIELD = "rpdmp_t"
#: Client messages longer than this (bytes) are never gizmo updates (render answers are MB).
MAX_UPDATE_BYTES = 4096
#: Stamps kept waiting for their update (more are stale: a page that sends no updates).
MAX_WAITING = 16
#: A stamp further than this (s) from its update's arrival is not trusted (another client's).
MAX_LATE_S = 1.0

_SCRIPT = b"""<script>
(() => {
  // rpdmp studio: stamp each gizmo update with the time of the pointer move it comes from
  let moved = 0;
  addEventListener("pointermove", (e) => {
    moved = performance.timeOrigin + e.timeStamp;
  }, true);
  const post = Worker.prototype.postMessage;
  Worker.prototype.postMessage = function (data, ...rest) {
    try {
      if (moved > 0 && data && data.type === "send" && data.message &&
          data.message.type === "TransformControlsUpdateMessage") {
        data = {...data, message: {...data.message, rpdmp_t: moved}};
      }
    } catch (err) { /* a stamp is optional */ }
    return post.call(this, data, ...rest);
  };
})();
</script>"""


def take_stamp(data: bytes, stamps: PageStamps) -> bytes:
    """A client message for viser without the page's stamp (given to ``stamps``); any other
    message unchanged."""
    if len(data) > MAX_UPDATE_BYTES or FIELD.encode() not in data:
        return data
    import msgspec

    try:
        mapping = msgspec.msgpack.decode(data)
    except msgspec.DecodeError:
        return data
    if not isinstance(mapping, dict) or FIELD not in mapping:
        return data
    stamp = mapping.pop(FIELD)
    if isinstance(stamp, (int, float)) and not isinstance(stamp, bool):
        stamps.receive(float(stamp))
    return msgspec.msgpack.encode(mapping)


def inject(html: bytes) -> bytes:
    """The viser page with the stamping script in its head (unchanged without a head)."""
    if b"</head>" not in html or _SCRIPT in html:
        return html
    return html.replace(b"</head>", _SCRIPT + b"</head>", 1)


class PageStamps:
    """Page times of the gizmo's updates, waiting for their updates (thread-safe)."""

    def __init__(self) -> None:
        self._waiting: collections.deque[float] = collections.deque(maxlen=MAX_WAITING)
        self._offset: float | None = None  # studio clock minus page clock (s), smallest seen
        self._lock = threading.Lock()

    def receive(self, page_ms: float, now: float | None = None) -> None:
        """A page time (ms since the epoch) arrived at ``now`` (``time.perf_counter()``)."""
        page = float(page_ms) / 1000.0
        if not page > 0.0:
            return
        arrived = time.perf_counter() if now is None else now
        with self._lock:
            offset = arrived - page
            self._offset = offset if self._offset is None else min(self._offset, offset)
            self._waiting.append(page)

    def take(self, now: float | None = None) -> float | None:
        """The studio-clock time (``time.perf_counter()``) of the oldest waiting stamp, for
        the update that arrives now; None when there is none (or it cannot be this one's)."""
        arrived = time.perf_counter() if now is None else now
        with self._lock:
            if not self._waiting or self._offset is None:
                return None
            at = self._waiting.popleft() + self._offset
        if not arrived - MAX_LATE_S <= at <= arrived + 1e-3:
            return None
        return min(at, arrived)

    def clear(self) -> None:
        """Forget waiting stamps (a drag ended: any left are not for a coming update)."""
        with self._lock:
            self._waiting.clear()
