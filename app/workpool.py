"""Fits and rollouts in worker processes, so the server's own threads never wait behind them.

A fit holds the interpreter for seconds of numpy and Python work; run as a thread in the
server it delays every other request (``/api/health`` too). :class:`WorkPool` runs such jobs
in a :class:`concurrent.futures.ProcessPoolExecutor` (``forkserver`` start: the workers fork
from a small clean process, not from the server with its threads) with as many workers as
fits and rollouts may run at once (``RPDMP_HEAVY_WORKERS``). The worker does the numeric work
only; reading the store's index and writing models stay in the server
(:mod:`app.modelling`). A demonstration the server has decoded already (an upload is decoded
to validate it) is sent to the worker as arrays rather than read from its file again.
``RPDMP_WORK_PROCESSES=0`` runs the jobs in the calling thread instead (see the README's
settings).

A worker that dies mid-job (killed, out of memory) answers :class:`WorkerLostError` (503)
and the pool is replaced, so the next job runs. The workers run at a lower CPU priority
than the server (``nice`` +10), so requests are answered first when both want a core.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import threading
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Any, TypeVar

logger = logging.getLogger(__name__)

T = TypeVar("T")

#: modules the fork server imports once, so each worker starts with them loaded
PRELOAD = ["app.workpool", "app.fitting", "app.mcap", "rpdmp"]
#: added to the workers' niceness: the server's request threads win the CPU when both want it
WORKER_NICE = 10


class WorkerLostError(RuntimeError):
    """The worker process running a job stopped before answering (killed, out of memory)."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else "the worker process stopped"


class WorkPool:
    """Runs jobs in ``workers`` processes; :meth:`run` blocks the calling thread only."""

    def __init__(self, workers: int, context: str = "forkserver") -> None:
        if workers < 1:
            raise ValueError(f"workers: expected >= 1, got {workers}")
        self.workers = workers
        self._context = context
        self._lock = threading.Lock()
        self._executor: ProcessPoolExecutor | None = None
        self._closed = False

    def _make(self) -> ProcessPoolExecutor:
        ctx = multiprocessing.get_context(self._context)
        if self._context == "forkserver":
            ctx.set_forkserver_preload(PRELOAD)
        return ProcessPoolExecutor(
            max_workers=self.workers, mp_context=ctx, initializer=_worker_start
        )

    def _current(self) -> ProcessPoolExecutor:
        with self._lock:
            if self._closed:
                raise WorkerLostError("the server is shutting down; try again when it is back")
            if self._executor is None:
                self._executor = self._make()
            return self._executor

    def _replace(self, broken: ProcessPoolExecutor) -> None:
        with self._lock:
            if self._executor is broken:
                self._executor = None
        broken.shutdown(wait=False, cancel_futures=True)

    def start(self) -> None:
        """Start the workers now (else on the first job) so the first fit does not wait."""
        self._current().submit(_ready).result()

    def run(self, fn: Callable[..., T], *args: Any) -> T:
        """``fn(*args)`` in a worker; its exceptions are raised here (they must pickle)."""
        executor = self._current()
        try:
            future = executor.submit(fn, *args)
            return future.result()
        except BrokenProcessPool:
            self._replace(executor)
            logger.error("a worker process stopped during %s; pool restarted", fn.__name__)
            raise WorkerLostError(
                "the worker process running this job stopped before answering (killed or out "
                "of memory); the workers were restarted, try again"
            ) from None

    def pids(self) -> list[int]:
        """The worker processes' ids (for tests and monitoring)."""
        with self._lock:
            executor = self._executor
        procs = getattr(executor, "_processes", None) or {}
        return [int(pid) for pid in procs]

    def shutdown(self) -> None:
        with self._lock:
            self._closed = True
            executor, self._executor = self._executor, None
        if executor is not None:
            executor.shutdown(wait=True, cancel_futures=True)


def _ready() -> bool:
    return True


def _worker_start() -> None:
    """In each worker: a lower CPU priority than the server's (see :data:`WORKER_NICE`)."""
    try:
        os.nice(WORKER_NICE)
    except OSError:  # not allowed here: same priority as the server
        pass


# ------------------------------------------------------------------------------ jobs
# Run in a worker (or in the calling thread with the pool off): numeric work only, plain
# picklable arguments and results.


def fit_job(
    sources: Sequence[tuple[str, str | None] | Any],
    options: dict[str, Any],
    labels: Sequence[str] | None,
) -> tuple[dict[str, Any], dict[str, Any], list[str]]:
    """Fit one skill to the demos at ``sources``: each an ``(MCAP path, pose topic)`` pair,
    read here, or a decoded :class:`~app.demo.Demonstration` (sent as arrays, not read again);
    returns ``(skill.to_dict(), metrics, channels of the first demo)``. Raises ``FitError``
    or ``DemoFormatError`` as :func:`app.fitting.fit_skill_to_demos` and ``read_demo`` do."""
    from app.mcap import read_demo

    demos = [
        read_demo(Path(src[0]), topic=src[1]) if isinstance(src, tuple) else src for src in sources
    ]
    return fit_demos_job(demos, options, labels)


def fit_demos_job(
    demos: Sequence[Any], options: dict[str, Any], labels: Sequence[str] | None
) -> tuple[dict[str, Any], dict[str, Any], list[str]]:
    """:func:`fit_job` on decoded demonstrations."""
    from app.fitting import fit_skill, fit_skill_to_demos

    if labels is None:
        result = fit_skill(demos[0], options)
    else:
        result = fit_skill_to_demos(demos, options, labels)
    return result.skill.to_dict(), dict(result.metrics), list(demos[0].channels)


def rollout_job(
    skill: Any, n_steps: int, dt: float, demo: Any = None, demo_source: Any = None
) -> tuple[dict[str, Any], dict[str, Any] | None]:
    """Roll ``skill`` (a :class:`rpdmp.Skill`, or its ``to_dict()``) out for ``n_steps`` of
    ``dt`` from phase 0 and compare it with its demonstration: ``demo`` (decoded) or
    ``demo_source`` (MCAP path, pose topic); returns ``(arrays, comparison or None)``. A demo
    that is gone or no longer reads gives no comparison."""
    from app.fitting import compare_with_demo, kept_span, phase0_time, rollout_arrays
    from app.mcap import DemoFormatError, read_demo
    from rpdmp import Skill

    if isinstance(skill, dict):
        skill = Skill.from_dict(skill)
    roll = rollout_arrays(skill, n_steps, dt)
    if demo is None and demo_source is not None:
        path, topic = demo_source
        try:
            demo = read_demo(Path(path), topic=topic)
        except (OSError, DemoFormatError) as exc:
            logger.info("rollout without errors: the demo does not read (%s)", exc)
    if demo is None:
        return roll, None
    comparison = compare_with_demo(
        roll, dt, float(skill.period_), demo, t_phase0_s=phase0_time(skill), span=kept_span(skill)
    )
    return roll, comparison


def rollout_mcap_job(skill: Any, periods: float, dt: float, name: str) -> bytes:
    """A rollout of ``skill`` (or its ``to_dict()``) as an MCAP file in the studio layout."""
    import io

    from app.fitting import rollout_demo
    from app.mcap import write_demo
    from rpdmp import Skill

    if isinstance(skill, dict):
        skill = Skill.from_dict(skill)
    buf = io.BytesIO()
    write_demo(rollout_demo(skill, periods, dt, name=name), buf)
    return buf.getvalue()
