"""rpdmp: Riemannian periodic dynamic movement primitives.

Periodic DMPs whose state lives on the manifold of the data: positions (R^n), orientations
(unit quaternions S^3 or rotation matrices SO(3)) and stiffness (SPD matrices), after
F. Abu-Dakka, M. Saveriano, L. Peternel, "Learning periodic skills for robotic manipulation:
Insights on orientation and impedance", Robotics and Autonomous Systems 180 (2024) 104763,
doi:10.1016/j.robot.2024.104763.
"""

from __future__ import annotations

from .dmp import DMPState, NotFittedError, PeriodicDMP
from .online import Handover, OnlineSkill, OnlineStatus
from .options import FitOptions
from .period import PeriodError, estimate_period
from .skill import Skill, SkillState

__all__ = [
    "DMPState",
    "FitOptions",
    "Handover",
    "NotFittedError",
    "OnlineSkill",
    "OnlineStatus",
    "PeriodError",
    "PeriodicDMP",
    "Skill",
    "SkillState",
    "estimate_period",
]
__version__ = "0.1.0"
