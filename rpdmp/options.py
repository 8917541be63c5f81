"""What part of a recording a fit uses and how its period is found: one options object.

:meth:`rpdmp.Skill.find_span`, :meth:`rpdmp.Skill.estimate_period` and :meth:`rpdmp.Skill.fit`
take a :class:`FitOptions`; ``Skill.fit`` also accepts its fields as keyword arguments
(``period=``, ``start=``, ``end=``, ``one_period=``). See the README's fitting section.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np

from ._checks import check_number, check_positive

__all__ = ["FitOptions"]


@dataclass(frozen=True)
class FitOptions:
    """The span and period options of a fit, validated once when built.

    Parameters
    ----------
    period : the period in seconds, if known; otherwise estimated from the motion repeating
    start, end : the window to use, in the time of the recording's ``t``; by default the
        periodic part is found (rest, approach and retreat are left out)
    one_period : the window (the whole recording by default) is exactly one period: its
        first sample follows its last (period = samples x sample interval)

    Bad values raise ``ValueError`` naming the field.
    """

    period: float | None = None
    start: float | None = None
    end: float | None = None
    one_period: bool = False

    def __post_init__(self) -> None:
        if self.period is not None:
            object.__setattr__(self, "period", check_positive(self.period, "period"))
        for name in ("start", "end"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, check_number(value, name))
        if self.start is not None and self.end is not None and self.end <= self.start:
            raise ValueError(f"start, end: end ({self.end}) must be after start ({self.start})")
        if not isinstance(self.one_period, (bool, np.bool_)):
            raise ValueError(f"one_period: expected true or false, got {self.one_period!r}")
        object.__setattr__(self, "one_period", bool(self.one_period))

    @property
    def windowed(self) -> bool:
        """Whether the options choose the part of the recording (a window or one period)."""
        return self.start is not None or self.end is not None or self.one_period

    def updated(self, **changes: Any) -> FitOptions:
        """A copy with the given fields replaced (``None`` values leave a field as it is)."""
        known = {f.name for f in fields(self)}
        unknown = sorted(set(changes) - known)
        if unknown:
            raise ValueError(
                f"options: unknown field(s) {unknown}; expected some of {sorted(known)}"
            )
        return replace(self, **{k: v for k, v in changes.items() if v is not None})
