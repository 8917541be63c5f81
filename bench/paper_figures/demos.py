"""Stored simulation demonstrations and the skills fitted to them (figures 7 and 8)."""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from rpdmp import Skill

from .common import PAPER, REPO_ROOT, TWO_PI, Array


def sim_api() -> Any:
    """The studio's simulation (imported late: PyBullet is only needed for Fig. 7 and 8)."""
    from app.sim import tasks

    return tasks


def stored_demo(scene: str) -> tuple[Any, str] | None:
    """The sample recording of ``scene`` in ``recordings/`` (the studio's own MCAP), if any."""
    from app.mcap import read_demo

    for meta in sorted((REPO_ROOT / "recordings").glob("*.meta.json")):
        info = json.loads(meta.read_text())
        mcap = meta.with_name(meta.name.replace(".meta.json", ".mcap"))
        if info.get("scene") == scene and mcap.is_file():
            return read_demo(mcap), f"the sample recording '{info.get('name', mcap.name)}'"
    return None


def fit_skill(demo: Any, paper: bool) -> Skill:
    kw: dict[str, Any] = PAPER if paper else {}
    return Skill(**kw).fit(
        demo.t, position=demo.position, orientation=demo.orientation, stiffness=demo.stiffness
    )


def learned_at_demo_phase(skill: Skill, channel: str, dt: float = 0.002) -> tuple[Array, Array]:
    """The skill's ``channel`` at the phase the fit gave each demonstrated sample, and a mask."""
    phase = np.asarray(skill.demo_phase_, dtype=float)
    n_per = max(8, round(skill.period_ / dt))
    cyc = skill.rollout(n_per, dt=skill.period_ / n_per)[channel]
    ok = np.isfinite(phase)
    idx = np.round(np.where(ok, phase, 0.0) / TWO_PI * n_per).astype(int) % n_per
    return cyc[idx], ok


def sym6(k: Array) -> dict[str, Array]:
    return {
        "Kxx": k[:, 0, 0], "Kyy": k[:, 1, 1], "Kzz": k[:, 2, 2],
        "Kxy": k[:, 0, 1], "Kxz": k[:, 0, 2], "Kyz": k[:, 1, 2],
    }  # fmt: skip
