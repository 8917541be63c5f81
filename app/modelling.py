"""Fitting a stored demonstration and storing the model, and loading a stored model to run it.

The one place that turns a demo id and fit options into a stored model: ``POST /api/models``
and the 3D viewer's "Fit and compare" both call :func:`fit_and_store`. Errors are domain errors
(``NotFoundError``, ``DemoFormatError``, ``FitError``, ``DamagedFileError``, ``StorageError``)
that the API maps to statuses in one table (``app/api/errors.py``); nothing here knows HTTP.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from app.store import DamagedFileError, DemoStore
from app.workpool import WorkPool, fit_demos_job, fit_job

if TYPE_CHECKING:
    from app.demo import Demonstration
    from rpdmp import Skill

logger = logging.getLogger(__name__)


def fit_and_store(
    store: DemoStore,
    demo_id: str | Sequence[str],
    options: dict[str, Any],
    name: str | None = None,
    pool: WorkPool | None = None,
) -> dict[str, Any]:
    """Fit a skill to stored demo ``demo_id`` (or to several demos of one skill, a sequence of
    ids) with ``options`` (those of :func:`app.fitting.fit_skill`) and store it; return the
    stored model's summary. With a sequence, ``metrics.demos`` gives each demo's kept span
    (with its ``demo_id``) and the summary lists ``demo_ids``.

    Raises ``NotFoundError`` (no such demo), ``DemoFormatError`` (its file no longer reads),
    ``FitError`` (the options or the demonstrations are refused) or ``StorageError``.

    With ``pool`` (:class:`app.workpool.WorkPool`) the demos are fitted in a worker process
    (raises ``WorkerLostError`` when it dies): those the store holds decoded are sent as
    arrays, the others are read there; the model is stored here either way."""
    several = not isinstance(demo_id, str)
    demo_ids = list(demo_id) if several else [str(demo_id)]
    summaries = [store.get_demo(i) for i in demo_ids]
    labels = [f"demo {i!r}" for i in demo_ids] if several else None
    if pool is not None:
        # A demo decoded when it was stored (or last loaded) goes to the worker as arrays, so
        # the worker does not decode the file a second time; any other is read there.
        sources: list[tuple[str, str | None] | Demonstration] = []
        for i, s in zip(demo_ids, summaries, strict=True):
            cached = store.cached_demo(i)
            sources.append(
                cached if cached is not None else (str(store.demo_path(i)), s.get("topic"))
            )
        skill_dict, metrics, channels = pool.run(fit_job, sources, options, labels)
    else:
        demos = [store.load_demo(i) for i in demo_ids]
        skill_dict, metrics, channels = fit_demos_job(demos, options, labels)
    for kept_id, kept in zip(demo_ids, metrics.get("demos") or [], strict=False):
        kept["demo_id"] = kept_id
    default_name = summaries[0]["name"]
    if len(demo_ids) > 1:
        default_name = f"{default_name} and {len(demo_ids) - 1} more"
    meta = {
        "name": name or default_name,
        "demo_id": demo_ids[0],
        "options": options,
        "channels": [c for c in channels if c != "joint_states"],
        "period_s": metrics.pop("period_s"),
        "n_cycles": metrics.pop("n_cycles"),
        "metrics": metrics,
    }
    meta["demo_ids"] = demo_ids if several else None
    stored = store.add_model(skill_dict, meta)
    logger.info("fitted demos %s: model %s", ", ".join(demo_ids), stored["id"])
    return stored


def _number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and v == v


def fit_report_problem(report: Any) -> str | None:
    """What is wrong with the parts of a stored fit report that a rollout reads, or None."""
    if not isinstance(report, dict):
        return f"expected an object, got {type(report).__name__}"
    span = report.get("span")
    if span is not None and not (
        isinstance(span, dict) and all(_number(span.get(k)) for k in ("start_s", "end_s"))
    ):
        return "span: expected start_s and end_s in seconds"
    t0 = report.get("t_phase0_s")
    if t0 is not None and not _number(t0):
        return "t_phase0_s: expected a number of seconds"
    return None


def load_skill(store: DemoStore, model_id: str) -> tuple[Skill, dict[str, Any]]:
    """The stored model ``model_id`` as a runnable skill, and its summary.

    Raises ``NotFoundError``, or ``DamagedFileError`` naming the problem when the file is not
    a skill the library can run or its fit report is damaged."""
    from rpdmp import Skill

    summary = store.get_model_summary(model_id)
    model = store.get_model(model_id)
    problem = fit_report_problem(model.get("fit_report", {}))
    if problem is not None:
        raise DamagedFileError(
            f"model {model_id!r}: its fit report is damaged ({problem}); delete it and fit again"
        )
    try:
        skill = Skill.from_dict(model)
    except (ValueError, KeyError, TypeError) as exc:
        raise DamagedFileError(
            f"model {model_id!r}: the stored model is unreadable ({exc}); delete it and fit again"
        ) from None
    return skill, summary
