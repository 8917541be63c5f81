"""Slow clients bounded: how ``rpdmp serve`` runs uvicorn (see :func:`uvicorn_options`).

A client that opens a connection and then sends its request slowly, or never, holds a socket
and a file descriptor. Left alone, thousands of them exhaust the descriptors: new requests
time out and asyncio logs "Too many open files" on every accept. The studio's HTTP protocol
(:class:`GuardedH11Protocol`, uvicorn's h11 protocol with three additions) bounds them:

- **Header timeout**: a request's headers must be complete within :data:`HEADER_TIMEOUT_S`
  of the connection's start (up to 1.5 times that, spread at random, so a flood opened at
  once is not closed at once) or of the previous answer on a kept-alive connection;
  otherwise the connection is closed. Headers larger than :data:`MAX_HEADER_BYTES` are
  refused with 400 (uvicorn's ``h11_max_incomplete_event_size``).
- **Body timeout**: once the headers are in, the body must keep coming: no byte for
  :data:`BODY_IDLE_S`, or less than :data:`MIN_BODY_RATE` bytes/s on average after
  :data:`BODY_GRACE_S`, closes the connection (a loopback upload of the largest file allowed
  takes well under a second).
- **Connection cap**: at most :data:`MAX_CONNECTIONS` open HTTP connections. A new one beyond
  the cap closes the oldest connection still waiting for its request (a slow or idle client)
  rather than being refused itself, so a real request always gets in.
- **Accepting in small batches**: the event loop accepts at most :data:`ACCEPT_BATCH` new
  connections before it answers the requests of those already open, while the kernel still
  queues :data:`BACKLOG` (:class:`StudioServer`, run by :func:`serve`).

The objects built at start are frozen out of the cyclic garbage collector
(:func:`freeze_startup_objects`): with thousands of connections open, its full passes over
them stalled every answer for seconds.

Log records repeated by a flood (accept errors, timeouts, refusals) pass at most once per
:data:`LOG_EVERY_S` per message (:class:`RateLimitFilter`), with the count of those dropped.
"""

from __future__ import annotations

import gc
import logging
import os
import random
import resource
import socket
import time
from collections import OrderedDict
from typing import Any

import uvicorn
from uvicorn.protocols.http.h11_impl import H11Protocol

logger = logging.getLogger(__name__)

HEADER_TIMEOUT_S = 20.0
BODY_IDLE_S = 15.0
BODY_GRACE_S = 30.0
MIN_BODY_RATE = 16 * 1024
MAX_HEADER_BYTES = 16 * 1024
MAX_CONNECTIONS = 8192
#: pending connections the kernel queues before uvicorn accepts them
BACKLOG = 4096
#: connections the event loop accepts per wake-up (:class:`StudioServer`); the rest wait in the
#: kernel's queue while the requests of those already open are answered
ACCEPT_BATCH = 32
KEEP_ALIVE_S = 5.0
LOG_EVERY_S = 10.0


class RateLimitFilter(logging.Filter):
    """Let each message (its format string) through at most once per ``every`` seconds."""

    def __init__(self, every: float = LOG_EVERY_S) -> None:
        super().__init__()
        self.every = every
        self._last: dict[tuple[str, str], float] = {}
        self._dropped: dict[tuple[str, str], int] = {}

    def filter(self, record: logging.LogRecord) -> bool:
        key = (record.name, str(record.msg))
        now = time.monotonic()
        last = self._last.get(key)
        if last is not None and now - last < self.every:
            self._dropped[key] = self._dropped.get(key, 0) + 1
            return False
        if len(self._last) > 1000:  # many distinct messages: forget the old ones
            self._last.clear()
            self._dropped.clear()
        self._last[key] = now
        dropped = self._dropped.pop(key, 0)
        if dropped:
            record.msg = f"{record.msg} ({dropped} like it in the last {self.every:g} s not logged)"
        return True


#: loggers a flood of slow or broken clients writes to
FLOOD_LOGGERS = ("asyncio", "uvicorn.error", "websockets.server", __name__)


def install_log_limits() -> None:
    """Rate-limit the flood loggers (idempotent)."""
    for name in FLOOD_LOGGERS:
        log = logging.getLogger(name)
        if not any(isinstance(f, RateLimitFilter) for f in log.filters):
            log.addFilter(RateLimitFilter())


def raise_descriptor_limit() -> int:
    """Raise this process's open-file limit to its hard limit; returns the new soft limit."""
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    target = hard if hard != resource.RLIM_INFINITY else max(soft, 65536)
    if soft < target:
        try:
            resource.setrlimit(resource.RLIMIT_NOFILE, (target, hard))
            soft = target
        except (ValueError, OSError):
            logger.warning("could not raise the open-file limit above %d", soft)
    return int(soft)


def freeze_startup_objects() -> None:
    """Move everything allocated so far (modules, the app) out of the garbage collector's
    reach. A full collection otherwise walks every one of those objects again, and with
    thousands of open connections it ran often enough to stall every answer for seconds."""
    gc.collect()
    gc.freeze()


class GuardedH11Protocol(H11Protocol):
    """uvicorn's h11 protocol with a header timeout, a body timeout and a connection cap."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        # this server's connections waiting for a request, oldest first (shared by all its
        # connections through uvicorn's server state)
        waiting = getattr(self.server_state, "rpdmp_waiting", None)
        if waiting is None:
            waiting = OrderedDict()
            self.server_state.rpdmp_waiting = waiting  # type: ignore[attr-defined]
        self._waiting: OrderedDict[GuardedH11Protocol, None] = waiting
        self._waiting_since = time.monotonic()  # waiting for a request's headers since
        self._deadline: Any = None  # the pending header or body timer
        self._body_started = 0.0
        self._body_bytes = 0
        self._body_last = 0.0

    # -------------------------------------------------------------- timers
    def _arm(self, delay: float, callback: Any) -> None:
        if self._deadline is not None:
            self._deadline.cancel()
        self._deadline = self.loop.call_later(delay, callback)

    def _disarm(self) -> None:
        if self._deadline is not None:
            self._deadline.cancel()
            self._deadline = None

    @property
    def waiting_for_request(self) -> bool:
        return self.cycle is None or self.cycle.response_complete

    def _wait(self) -> None:
        self._waiting_since = time.monotonic()
        self._waiting[self] = None
        self._waiting.move_to_end(self)

    def _close(self, why: str) -> None:
        self._disarm()
        self._waiting.pop(self, None)
        if not self.transport.is_closing():
            logger.info("closing a slow connection: %s", why)
            self.transport.close()

    def _header_timeout(self) -> None:
        if self.waiting_for_request:
            self._close(f"no complete request headers within {HEADER_TIMEOUT_S:g} s")

    def _body_check(self) -> None:
        cycle = self.cycle
        if cycle is None or not cycle.more_body or cycle.response_complete:
            return  # the body is in (or the answer went out): nothing to bound
        now = time.monotonic()
        elapsed = now - self._body_started
        if now - self._body_last >= BODY_IDLE_S:
            self._close(f"no request body bytes for {BODY_IDLE_S:g} s")
        elif elapsed >= BODY_GRACE_S and self._body_bytes < MIN_BODY_RATE * elapsed:
            self._close(f"request body slower than {MIN_BODY_RATE} bytes/s")
        else:
            self._arm(1.0, self._body_check)

    # -------------------------------------------------------------- protocol
    def connection_made(self, transport: Any) -> None:
        super().connection_made(transport)
        if len(self.connections) > MAX_CONNECTIONS:
            self._shed()
        self._wait()
        # up to 50 % later, so a flood opened at once is not closed (and reopened) at once
        self._arm(HEADER_TIMEOUT_S * random.uniform(1.0, 1.5), self._header_timeout)

    def _shed(self) -> None:
        """Over the cap: close the connection that has waited longest for its request (or
        this new one, when every other is busy with a request)."""
        if self._waiting:
            oldest = next(iter(self._waiting))
            oldest._close(f"over {MAX_CONNECTIONS} open connections")
        else:
            self._close(f"over {MAX_CONNECTIONS} open connections, none idle")

    def connection_lost(self, exc: Exception | None) -> None:
        self._disarm()
        self._waiting.pop(self, None)
        super().connection_lost(exc)

    def data_received(self, data: bytes) -> None:
        waiting = self.waiting_for_request
        super().data_received(data)
        if waiting and not self.waiting_for_request:  # these bytes completed the headers
            self._waiting.pop(self, None)
            now = time.monotonic()
            self._body_started = self._body_last = now
            self._body_bytes = 0
            self._disarm()
            if self.cycle is not None and self.cycle.more_body:
                self._arm(1.0, self._body_check)
        elif not waiting:
            self._body_bytes += len(data)
            self._body_last = time.monotonic()

    def on_response_complete(self) -> None:
        super().on_response_complete()
        if not self.transport.is_closing() and self.waiting_for_request:
            # kept alive: the next request's headers get the same time as the first one's
            self._wait()
            self._arm(HEADER_TIMEOUT_S, self._header_timeout)

    def handle_websocket_upgrade(self, event: Any) -> None:
        self._disarm()  # a websocket lives as long as it wants (the viewer's does)
        self._waiting.pop(self, None)
        super().handle_websocket_upgrade(event)


def uvicorn_options() -> dict[str, Any]:
    """The keyword arguments ``rpdmp serve`` gives ``uvicorn.run`` besides app, host, port."""
    return {
        "http": GuardedH11Protocol,
        "timeout_keep_alive": KEEP_ALIVE_S,
        "h11_max_incomplete_event_size": MAX_HEADER_BYTES,
        "backlog": BACKLOG,
    }


class StudioServer(uvicorn.Server):
    """uvicorn's server, accepting at most :data:`ACCEPT_BATCH` connections per wake-up of the
    event loop while the kernel still queues :data:`BACKLOG` of them.

    asyncio uses one number for both: the listening socket's backlog and how many connections
    it accepts in a row before it looks at anything else. With 4096, a flood of new
    connections had the loop set up thousands of them before it read the request of one
    already open (a second and more). uvicorn is given the small number, and the sockets'
    kernel backlog is raised again once they listen."""

    async def startup(self, sockets: list[socket.socket] | None = None) -> None:
        await super().startup(sockets)
        for server in getattr(self, "servers", []):
            for listening in server.sockets:
                with socket.socket(fileno=os.dup(listening.fileno())) as dup:
                    dup.listen(BACKLOG)


def serve(app: Any, host: str, port: int, log_level: str | None = None) -> None:
    """Run ``app`` as ``rpdmp serve`` does: :func:`uvicorn_options` on a :class:`StudioServer`."""
    options = {**uvicorn_options(), "backlog": ACCEPT_BATCH}
    config = uvicorn.Config(app, host=host, port=port, log_level=log_level, **options)
    StudioServer(config).run()
