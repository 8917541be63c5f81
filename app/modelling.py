"""Fitting a stored demonstration and storing the model, and loading a stored model to run it.

The one place that turns a demo id and fit options into a stored model: ``POST /api/models``
and the 3D viewer's "Fit and compare" both call :func:`fit_and_store`. Errors are domain errors
(``NotFoundError``, ``DemoFormatError``, ``FitError``, ``DamagedFileError``, ``StorageError``)
that the API maps to statuses in one table (``app/api/errors.py``); nothing here knows HTTP.
"""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING, Any

from app.fitting import fit_skill
from app.store import DamagedFileError, DemoStore

if TYPE_CHECKING:
    from rpdmp import Skill

logger = logging.getLogger(__name__)


def fit_and_store(
    store: DemoStore, demo_id: str, options: dict[str, Any], name: str | None = None
) -> dict[str, Any]:
    """Fit a skill to stored demo ``demo_id`` with ``options`` (those of
    :func:`app.fitting.fit_skill`) and store it; return the stored model's summary.

    Raises ``NotFoundError`` (no such demo), ``DemoFormatError`` (its file no longer reads),
    ``FitError`` (the options or the demonstration are refused) or ``StorageError``."""
    summary = store.get_demo(demo_id)
    demo = store.load_demo(demo_id)
    result = fit_skill(demo, options)
    metrics = dict(result.metrics)
    meta = {
        "name": name or summary["name"],
        "demo_id": demo_id,
        "options": options,
        "channels": [c for c in demo.channels if c != "joint_states"],
        "period_s": metrics.pop("period_s"),
        "n_cycles": metrics.pop("n_cycles"),
        "metrics": metrics,
    }
    stored = store.add_model(result.skill.to_dict(), meta)
    logger.info("fitted demo %s: model %s", demo_id, stored["id"])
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
