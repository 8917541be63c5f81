"""The state-to-action collaborative model: a rule table from task state to robot stiffness.

After the sawing experiment of Abu-Dakka, Saveriano and Peternel (2024),
doi:10.1016/j.robot.2024.104763 (docs/method.md#sawing). A robot and a person pull a two-handed
saw in turn. The *task state* is read along the **task axis** ``u``, a horizontal unit vector at
``axis_angle_deg`` about the base z axis, pointing from the robot toward the human:

* zone: ``s = (p - origin) . u`` (m); ``near_human`` when ``s > zone_threshold``, otherwise
  ``near_robot``;
* direction: ``v_s = v . u`` (m/s); ``toward_human`` when ``v_s > velocity_dead_band``,
  ``toward_robot`` when ``v_s < -velocity_dead_band``; inside the dead band the previous
  direction is kept (the saw stops at each end of the stroke). Before any direction has been
  seen the level is held.

Each of the four states selects exactly one rule, whose **action** moves the *modulated*
stiffness level ``k`` (N/m) at ``rate`` (N/m/s; ``null`` = at once) toward ``target`` (N/m):

* ``increase``: ``k <- min(k + rate dt, target)`` while ``k < target`` (never lowers ``k``);
* ``decrease``: ``k <- max(k - rate dt, target)`` while ``k > target`` (never raises ``k``);
* ``compliant``: ``k`` moves to ``target`` from either side (default target: ``min_stiffness``);
* ``hold``: ``k`` is unchanged (``target`` and ``rate`` must be ``null``).

A ``null`` target means ``max_stiffness`` for ``increase`` and ``min_stiffness`` otherwise.

Only the task-axis stiffness is modulated. In the task frame ``(u, w, e_z)``, with
``w = e_z x u`` the lateral axis in the horizontal plane, the stiffness is
``diag(k, lateral_stiffness, normal_stiffness)``: the lateral axis keeps the blade in its kerf
and z holds the contact with the wood. In the base frame

    K = k u u^T + k_lat w w^T + k_z e_z e_z^T,

which has x-y off-diagonal terms ``(k - k_lat) cos(a) sin(a)`` whenever the task frame is rotated
and ``k != k_lat``. Every ``K`` is SPD because all three values are ``> 0``.

The JSON form (:meth:`CollaborationTable.to_dict`, schema :func:`json_schema`) is flat::

    {"format": "rpdmp.collaboration_table", "version": 1,
     "axis_angle_deg": 45.0, "origin": [0.0, 0.0, 0.0], "zone_threshold": 0.0,
     "velocity_dead_band": 0.01, "min_stiffness": 100.0, "max_stiffness": 1500.0,
     "initial_stiffness": 1500.0, "lateral_stiffness": 1000.0, "normal_stiffness": 2000.0,
     "rules": [{"zone": "near_robot", "direction": "toward_robot", "action": "decrease",
                "target": null, "rate": 4000.0}, ...]}

The default table is the paper's: near robot & toward robot -> decrease; near robot & toward
human -> compliant; near human & toward human -> compliant; near human & toward robot ->
increase. The robot is compliant while the person pulls the saw toward themselves and stiffens,
then relaxes, while it pulls the saw back.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from dataclasses import dataclass, field
from typing import Any, Final, Literal, NamedTuple, cast

import numpy as np
from numpy.typing import ArrayLike

from ._checks import check_number, is_number
from .manifolds.base import Array

__all__ = [
    "ACTIONS",
    "DIRECTIONS",
    "ZONES",
    "Action",
    "CollaborationTable",
    "CollaborationTrace",
    "Direction",
    "Rule",
    "StiffnessController",
    "Zone",
    "json_schema",
]

logger = logging.getLogger(__name__)

FORMAT: Final = "rpdmp.collaboration_table"
VERSION: Final = 1
Zone = Literal["near_robot", "near_human", "any"]
Direction = Literal["toward_robot", "toward_human", "any"]
Action = Literal["increase", "decrease", "compliant", "hold"]
ZONES: Final = ("near_robot", "near_human", "any")
DIRECTIONS: Final = ("toward_robot", "toward_human", "any")
ACTIONS: Final = ("increase", "decrease", "compliant", "hold")

#: the four task states (zone, direction) that the rules must cover exactly once
STATES: Final = tuple((z, d) for z in ZONES[:2] for d in DIRECTIONS[:2])
_ZONE_CODE = {"near_robot": 0, "near_human": 1}
_DIR_CODE = {"toward_robot": -1, "toward_human": 1}

_TABLE_FIELDS: Final = (
    "axis_angle_deg",
    "origin",
    "zone_threshold",
    "velocity_dead_band",
    "min_stiffness",
    "max_stiffness",
    "initial_stiffness",
    "lateral_stiffness",
    "normal_stiffness",
    "rules",
)
_RULE_FIELDS: Final = ("zone", "direction", "action", "target", "rate")


@dataclass(frozen=True)
class Rule:
    """One row of the table: conditions on the task state and an action on the stiffness.

    Attributes
    ----------
    zone : {"near_robot", "near_human", "any"}
    direction : {"toward_robot", "toward_human", "any"}
    action : {"increase", "decrease", "compliant", "hold"}
    target : float or None
        Level the action moves toward (N/m); ``None`` = the action's default bound.
    rate : float or None
        Speed of the change (N/m/s, > 0); ``None`` = immediately.

    A rule is validated when it is placed in a :class:`CollaborationTable`, where the error
    can name its row.
    """

    zone: Zone
    direction: Direction
    action: Action
    target: float | None = None
    rate: float | None = None

    def matches(self, zone: str, direction: str) -> bool:
        """Whether the rule applies to the task state ``(zone, direction)``."""
        return self.zone in (zone, "any") and self.direction in (direction, "any")

    def to_dict(self) -> dict[str, Any]:
        return {
            "zone": self.zone,
            "direction": self.direction,
            "action": self.action,
            "target": self.target,
            "rate": self.rate,
        }


def _default_rules() -> tuple[Rule, ...]:
    return (
        Rule("near_robot", "toward_robot", "decrease", target=None, rate=4000.0),
        Rule("near_robot", "toward_human", "compliant", target=None, rate=8000.0),
        Rule("near_human", "toward_human", "compliant", target=None, rate=8000.0),
        Rule("near_human", "toward_robot", "increase", target=None, rate=4000.0),
    )


# ---------------------------------------------------------------------- parsing helpers
def _check_choice(x: Any, path: str, what: str, choices: tuple[str, ...]) -> str:
    if not isinstance(x, str):
        raise ValueError(f"{path}: expected a string, got {type(x).__name__} {x!r}")
    if x not in choices:
        expected = ", ".join(repr(c) for c in choices)
        raise ValueError(f"{path}: unknown {what} {x!r}; expected one of {expected}")
    return x


def _check_keys(d: Any, path: str, fields: tuple[str, ...], optional: tuple[str, ...] = ()) -> None:
    if not isinstance(d, dict):
        raise ValueError(f"{path or 'table'}: expected an object, got {type(d).__name__}")
    sep = "." if path else ""
    for key in d:
        if key not in fields and key not in optional:
            raise ValueError(
                f"{path}{sep}{key}: unknown field; expected one of {', '.join(fields)}"
            )
    for key in fields:
        if key not in d:
            raise ValueError(f"{path}{sep}{key}: missing field")


# ---------------------------------------------------------------------- the table
@dataclass(frozen=True)
class CollaborationTable:
    """A validated state-to-action table (see the module docstring for the semantics).

    Attributes
    ----------
    rules : tuple of Rule
        Every task state (zone x direction) must match exactly one rule.
    axis_angle_deg : float
        Angle of the task axis (robot toward human) about the base z axis, degrees.
    origin : tuple of 3 floats
        Origin of the task axis in the base frame (m); zones are measured from it.
    zone_threshold : float
        ``s`` (m, along the task axis) above which the saw is near the human.
    velocity_dead_band : float
        ``|v_s|`` (m/s) below which the previous direction is kept, ``>= 0``.
    min_stiffness, max_stiffness : float
        Bounds of the modulated level (N/m), ``0 < min <= max``.
    initial_stiffness : float
        Level before the first update (N/m), within the bounds.
    lateral_stiffness : float
        Fixed stiffness of the lateral axis ``w`` in the horizontal plane (N/m), ``> 0``.
    normal_stiffness : float
        Fixed stiffness along base z, holding the contact (N/m), ``> 0``.

    Raises
    ------
    ValueError
        On construction, naming the field (``rules[i].field`` for a row) and the problem.
    """

    rules: tuple[Rule, ...] = field(default_factory=_default_rules)
    axis_angle_deg: float = 45.0
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    zone_threshold: float = 0.0
    velocity_dead_band: float = 0.01
    min_stiffness: float = 100.0
    max_stiffness: float = 1500.0
    initial_stiffness: float = 1500.0
    lateral_stiffness: float = 1000.0
    normal_stiffness: float = 2000.0

    def __post_init__(self) -> None:
        if not isinstance(self.rules, (tuple, list)):
            raise ValueError(f"rules: expected a list of rules, got {type(self.rules).__name__}")
        object.__setattr__(self, "rules", tuple(self.rules))
        check_number(self.axis_angle_deg, "axis_angle_deg")
        if not isinstance(self.origin, (tuple, list, np.ndarray)) or len(self.origin) != 3:
            raise ValueError(f"origin: expected 3 numbers [x, y, z], got {self.origin!r}")
        origin = tuple(check_number(v, f"origin[{i}]") for i, v in enumerate(self.origin))
        object.__setattr__(self, "origin", origin)
        check_number(self.zone_threshold, "zone_threshold")
        check_number(self.velocity_dead_band, "velocity_dead_band", low=0.0)
        k_lo = check_number(self.min_stiffness, "min_stiffness", low=0.0, strict=True)
        k_hi = check_number(self.max_stiffness, "max_stiffness", low=0.0, strict=True)
        if k_hi < k_lo:
            raise ValueError(f"max_stiffness: must be >= min_stiffness ({k_hi:g} < {k_lo:g})")
        k0 = check_number(self.initial_stiffness, "initial_stiffness", low=0.0, strict=True)
        if not k_lo <= k0 <= k_hi:
            raise ValueError(
                f"initial_stiffness: {k0:g} N/m is outside [min_stiffness, max_stiffness] = "
                f"[{k_lo:g}, {k_hi:g}]"
            )
        check_number(self.lateral_stiffness, "lateral_stiffness", low=0.0, strict=True)
        check_number(self.normal_stiffness, "normal_stiffness", low=0.0, strict=True)
        if not self.rules:
            raise ValueError("rules: expected at least one rule")
        for i, rule in enumerate(self.rules):
            self._check_rule(rule, f"rules[{i}]", k_lo, k_hi)
        for zone, direction in STATES:
            hits = [i for i, r in enumerate(self.rules) if r.matches(zone, direction)]
            if not hits:
                raise ValueError(
                    f"rules: no rule for zone {zone!r} and direction {direction!r}; "
                    "every task state needs exactly one rule"
                )
            if len(hits) > 1:
                raise ValueError(
                    f"rules[{hits[1]}].zone/direction: overlaps rules[{hits[0]}] (both match zone "
                    f"{zone!r} and direction {direction!r}); every task state needs exactly one "
                    "rule"
                )

    @staticmethod
    def _check_rule(rule: Any, path: str, k_lo: float, k_hi: float) -> None:
        if not isinstance(rule, Rule):
            raise ValueError(f"{path}: expected a Rule, got {type(rule).__name__}")
        _check_choice(rule.zone, f"{path}.zone", "zone", ZONES)
        _check_choice(rule.direction, f"{path}.direction", "direction", DIRECTIONS)
        action = _check_choice(rule.action, f"{path}.action", "action", ACTIONS)
        if action == "hold":
            for name in ("target", "rate"):
                if getattr(rule, name) is not None:
                    raise ValueError(f"{path}.{name}: must be null for action 'hold'")
            return
        if rule.target is not None:
            target = check_number(rule.target, f"{path}.target", low=0.0, strict=True)
            if not k_lo <= target <= k_hi:
                raise ValueError(
                    f"{path}.target: {target:g} N/m is outside [min_stiffness, max_stiffness] = "
                    f"[{k_lo:g}, {k_hi:g}]"
                )
        if rule.rate is not None:
            check_number(rule.rate, f"{path}.rate", low=0.0, strict=True)

    # ------------------------------------------------------------------ construction
    @classmethod
    def default(cls) -> CollaborationTable:
        """The paper's sawing table (task axis at 45 deg, see the module docstring)."""
        return cls()

    def replace(self, **changes: Any) -> CollaborationTable:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """Flat JSON-ready document; :meth:`from_dict` inverts it exactly."""
        return {
            "format": FORMAT,
            "version": VERSION,
            "axis_angle_deg": float(self.axis_angle_deg),
            "origin": [float(v) for v in self.origin],
            "zone_threshold": float(self.zone_threshold),
            "velocity_dead_band": float(self.velocity_dead_band),
            "min_stiffness": float(self.min_stiffness),
            "max_stiffness": float(self.max_stiffness),
            "initial_stiffness": float(self.initial_stiffness),
            "lateral_stiffness": float(self.lateral_stiffness),
            "normal_stiffness": float(self.normal_stiffness),
            "rules": [r.to_dict() for r in self.rules],
        }

    @classmethod
    def from_dict(cls, d: Any) -> CollaborationTable:
        """Parse and validate a table document (as written by :meth:`to_dict`).

        ``format`` and ``version`` are optional; every other field is required, unknown fields
        are refused. Errors name the field, e.g.
        ``rules[2].action: unknown action 'fast'; expected one of ...``.
        """
        _check_keys(d, "", _TABLE_FIELDS, optional=("format", "version"))
        if "format" in d and d["format"] != FORMAT:
            raise ValueError(f"format: expected {FORMAT!r}, got {d['format']!r}")
        if "version" in d and (not is_number(d["version"]) or d["version"] != VERSION):
            raise ValueError(f"version: unsupported version {d['version']!r}; expected {VERSION}")
        origin = d["origin"]
        if not isinstance(origin, list) or len(origin) != 3:
            raise ValueError(f"origin: expected a list of 3 numbers [x, y, z], got {origin!r}")
        rows = d["rules"]
        if not isinstance(rows, list):
            raise ValueError(f"rules: expected a list of rules, got {type(rows).__name__}")
        rules = []
        for i, row in enumerate(rows):
            path = f"rules[{i}]"
            _check_keys(row, path, _RULE_FIELDS)
            for name in ("zone", "direction", "action"):
                if not isinstance(row[name], str):
                    raise ValueError(
                        f"{path}.{name}: expected a string, got {type(row[name]).__name__}"
                    )
            for name in ("target", "rate"):
                if row[name] is not None and not is_number(row[name]):
                    raise ValueError(
                        f"{path}.{name}: expected a number or null, got {type(row[name]).__name__}"
                    )
            rules.append(
                Rule(
                    zone=cast(Zone, row["zone"]),
                    direction=cast(Direction, row["direction"]),
                    action=cast(Action, row["action"]),
                    target=None if row["target"] is None else float(row["target"]),
                    rate=None if row["rate"] is None else float(row["rate"]),
                )
            )
        numbers = {}
        for name in _TABLE_FIELDS:
            if name in ("origin", "rules"):
                continue
            numbers[name] = check_number(d[name], name)
        return cls(
            rules=tuple(rules),
            origin=(origin[0], origin[1], origin[2]),
            **numbers,
        )

    @staticmethod
    def json_schema() -> dict[str, Any]:
        """JSON Schema (draft 2020-12) of :meth:`to_dict` documents; see :func:`json_schema`."""
        return json_schema()

    # ------------------------------------------------------------------ geometry
    @property
    def task_axis(self) -> Array:
        """Unit task axis ``u`` (robot toward human) in the base frame, shape (3,)."""
        a = math.radians(self.axis_angle_deg)
        return np.array([math.cos(a), math.sin(a), 0.0])

    @property
    def task_rotation(self) -> Array:
        """Rotation ``[u, w, e_z]`` (columns) from the task frame to the base frame, (3, 3)."""
        a = math.radians(self.axis_angle_deg)
        c, s = math.cos(a), math.sin(a)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    def stiffness_matrix(self, level: ArrayLike) -> Array:
        """Base-frame stiffness ``k u u^T + k_lat w w^T + k_z e_z e_z^T``, shape (..., 3, 3).

        Parameters
        ----------
        level : array_like, shape (...)
            Modulated task-axis stiffness (N/m).
        """
        k = np.asarray(level, dtype=float)
        r = self.task_rotation
        u, w = r[:, 0], r[:, 1]
        base = self.lateral_stiffness * np.outer(w, w)
        base[2, 2] = self.normal_stiffness
        return k[..., None, None] * np.outer(u, u) + base

    def _rule_lookup(self) -> Array:
        """Rule index for (zone code, direction code + 1), -1 in the 'no direction yet' column."""
        lut = np.full((2, 3), -1, dtype=np.intp)
        for zone, direction in STATES:
            hit = next(i for i, r in enumerate(self.rules) if r.matches(zone, direction))
            lut[_ZONE_CODE[zone], _DIR_CODE[direction] + 1] = hit
        return lut

    def _resolved(self, rule: Rule) -> tuple[str, float, float | None]:
        """(action, target, rate) with the default target filled in."""
        if rule.target is not None:
            return rule.action, float(rule.target), rule.rate
        default = self.max_stiffness if rule.action == "increase" else self.min_stiffness
        return rule.action, float(default), rule.rate

    # ------------------------------------------------------------------ evaluation
    def _task_coordinates(self, x: ArrayLike, name: str, n: int, offset: float) -> Array:
        """Task-axis coordinate of (T, 3) base-frame vectors (minus ``offset``), or (T,) as is."""
        try:
            arr = np.asarray(x, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ValueError(
                f"{name}: expected an array of numbers, got {type(x).__name__}"
            ) from exc
        if arr.ndim == 2 and arr.shape[1] == 3:
            out = arr @ self.task_axis - offset
        elif arr.ndim == 1:
            out = arr
        else:
            raise ValueError(f"{name}: expected shape (T, 3) or (T,), got {arr.shape}")
        if out.shape[0] != n:
            raise ValueError(f"{name}: expected {n} samples to match t, got {out.shape[0]}")
        if not np.all(np.isfinite(out)):
            raise ValueError(f"{name}: contains NaN or infinite values")
        return out

    def trace(
        self, t: ArrayLike, positions: ArrayLike, velocities: ArrayLike | None = None
    ) -> CollaborationTrace:
        """Run the table over a state trajectory (vectorised; equals the online controller).

        Parameters
        ----------
        t : array_like, shape (T,)
            Strictly increasing times (s). The first sample is updated with ``dt = 0``.
        positions : array_like, shape (T, 3) or (T,)
            Saw positions in the base frame (m), or already the coordinate ``s`` along the
            task axis measured from ``origin``.
        velocities : array_like, shape (T, 3) or (T,), optional
            Saw velocities (m/s) in the same form; by default ``np.gradient(s, t)``.

        Returns
        -------
        CollaborationTrace
        """
        try:
            tt = np.asarray(t, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"t: expected an array of numbers, got {type(t).__name__}") from exc
        if tt.ndim != 1 or tt.shape[0] < 1:
            raise ValueError(f"t: expected shape (T,) with T >= 1, got {tt.shape}")
        if not np.all(np.isfinite(tt)):
            raise ValueError("t: contains NaN or infinite values")
        dt = np.diff(tt, prepend=tt[0])
        if np.any(dt[1:] <= 0):
            raise ValueError("t: times must be strictly increasing")
        n = tt.shape[0]
        s = self._task_coordinates(
            positions, "positions", n, float(np.dot(self.origin, self.task_axis))
        )
        if velocities is None:
            if n < 2:
                raise ValueError("velocities: needed when t has a single sample")
            vs = np.gradient(s, tt)
        else:
            vs = self._task_coordinates(velocities, "velocities", n, 0.0)
        return self._run(tt, dt, s, vs, self.initial_stiffness, 0)

    def evaluate(
        self, t: ArrayLike, positions: ArrayLike, velocities: ArrayLike | None = None
    ) -> Array:
        """Stiffness profile (T, 3, 3), SPD, in the base frame; see :meth:`trace`."""
        return self.trace(t, positions, velocities).stiffness

    def _run(
        self, t: Array, dt: Array, s: Array, vs: Array, level0: float, direction0: int
    ) -> CollaborationTrace:
        n = s.shape[0]
        zone = (s > self.zone_threshold).astype(np.intp)
        db = self.velocity_dead_band
        raw = np.where(vs > db, 1, np.where(vs < -db, -1, 0))
        # Inside the dead band keep the last decided direction (forward fill).
        idx = np.where(raw != 0, np.arange(n), -1)
        idx = np.maximum.accumulate(idx)
        direction = np.where(idx >= 0, raw[np.maximum(idx, 0)], direction0)
        rule = self._rule_lookup()[zone, direction + 1]

        level = np.empty(n)
        bounds = np.flatnonzero(np.diff(rule)) + 1
        starts = np.concatenate([[0], bounds])
        ends = np.concatenate([bounds, [n]])
        k0 = float(level0)
        # One closed-form ramp per run of constant rule (a few per cycle, not per sample).
        for a, b in zip(starts.tolist(), ends.tolist(), strict=True):
            ri = int(rule[a])
            if ri < 0:
                level[a:b] = k0
            else:
                action, target, rate = self._resolved(self.rules[ri])
                level[a:b] = _ramp(action, k0, target, rate, dt[a:b])
            k0 = float(level[b - 1])
        names_z = np.array(ZONES[:2])
        names_d = np.array(["", "toward_robot", "toward_human"])[
            np.where(direction < 0, 1, direction * 2)
        ]
        return CollaborationTrace(
            t=t,
            s=s,
            velocity=vs,
            zone=names_z[zone],
            direction=names_d,
            rule=rule,
            level=level,
            stiffness=self.stiffness_matrix(level),
        )

    def controller(self) -> StiffnessController:
        """An online controller starting at ``initial_stiffness`` with no direction yet."""
        return StiffnessController(self)


def _ramp(action: str, k0: float, target: float, rate: float | None, dt: Array) -> Array:
    """Levels after each sample of a run of one action, starting from ``k0`` (closed form)."""
    n = dt.shape[0]
    if action == "hold":
        return np.full(n, k0)
    if rate is None:
        if action == "increase":
            return np.full(n, max(k0, target))
        if action == "decrease":
            return np.full(n, min(k0, target))
        return np.full(n, target)
    travel = np.cumsum(rate * dt)
    if k0 < target and action in ("increase", "compliant"):
        return np.minimum(k0 + travel, target)
    if k0 > target and action in ("decrease", "compliant"):
        return np.maximum(k0 - travel, target)
    return np.full(n, k0)


class CollaborationTrace(NamedTuple):
    """Per-sample outcome of :meth:`CollaborationTable.trace`.

    Attributes
    ----------
    t : ndarray (T,)
    s : ndarray (T,)
        Position along the task axis from the origin (m).
    velocity : ndarray (T,)
        Velocity along the task axis (m/s).
    zone, direction : ndarray of str (T,)
        Task state; direction is ``""`` before any direction has been seen.
    rule : ndarray of int (T,)
        Index of the rule applied, -1 when holding for lack of a direction.
    level : ndarray (T,)
        Modulated task-axis stiffness (N/m).
    stiffness : ndarray (T, 3, 3)
        Base-frame SPD stiffness.
    """

    t: Array
    s: Array
    velocity: Array
    zone: np.ndarray
    direction: np.ndarray
    rule: np.ndarray
    level: Array
    stiffness: Array


class StiffnessController:
    """Online form of a :class:`CollaborationTable` (one state sample per call).

    ``update`` reads the task state, picks the rule and moves the level with the same
    per-sample law as :meth:`CollaborationTable.trace`, so running it over samples with
    ``dt = t_i - t_{i-1}`` (0 for the first) reproduces ``trace`` / ``evaluate``.

    Attributes
    ----------
    level : float
        Current modulated stiffness (N/m).
    direction : int
        Last decided direction along the task axis: +1 toward the human, -1 toward the robot,
        0 not yet known.
    rule : int
        Index of the rule applied at the last update (-1 = holding, no direction yet).
    """

    def __init__(self, table: CollaborationTable) -> None:
        self.table = table
        self._lut = table._rule_lookup()
        self._actions = [table._resolved(r) for r in table.rules]
        u = table.task_axis
        self._u = (float(u[0]), float(u[1]), float(u[2]))
        self._offset = float(np.dot(table.origin, u))
        self._uu = np.outer(u, u)
        self._base = table.stiffness_matrix(0.0)
        self.reset()

    def reset(self) -> None:
        """Back to ``initial_stiffness`` and no known direction."""
        self.level = float(self.table.initial_stiffness)
        self.direction = 0
        self.rule = -1

    def stiffness(self) -> Array:
        """Current base-frame stiffness (3, 3)."""
        return self.level * self._uu + self._base

    def _project(self, x: Any, name: str, offset: float) -> float:
        if is_number(x):
            v = float(x)
        else:
            try:
                arr = np.asarray(x, dtype=float)
            except (TypeError, ValueError) as exc:
                raise ValueError(
                    f"{name}: expected 3 numbers or one, got {type(x).__name__}"
                ) from exc
            if arr.shape != (3,):
                raise ValueError(f"{name}: expected shape (3,) or a number, got {arr.shape}")
            a0, a1, a2 = arr.tolist()
            u = self._u
            v = a0 * u[0] + a1 * u[1] + a2 * u[2] - offset
        if not math.isfinite(v):
            raise ValueError(f"{name}: contains NaN or infinite values")
        return v

    def update(self, position: ArrayLike | float, velocity: ArrayLike | float, dt: float) -> Array:
        """Advance by ``dt`` seconds with the current task state; return the stiffness.

        Parameters
        ----------
        position : array_like (3,) or float
            Saw position in the base frame (m), or the task coordinate ``s`` from the origin.
        velocity : array_like (3,) or float
            Saw velocity (m/s), in the same form.
        dt : float
            Time since the previous update (s), ``>= 0``.

        Returns
        -------
        K : ndarray, shape (3, 3)
            SPD stiffness in the base frame (a new array).
        """
        s = self._project(position, "position", self._offset)
        vs = self._project(velocity, "velocity", 0.0)
        h = check_number(dt, "dt", low=0.0)
        tab = self.table
        db = tab.velocity_dead_band
        if vs > db:
            self.direction = 1
        elif vs < -db:
            self.direction = -1
        zone = 1 if s > tab.zone_threshold else 0
        self.rule = ri = int(self._lut[zone, self.direction + 1])
        if ri >= 0:
            action, target, rate = self._actions[ri]
            k = self.level
            if action == "hold":
                pass
            elif rate is None:
                if action == "increase":
                    k = max(k, target)
                elif action == "decrease":
                    k = min(k, target)
                else:
                    k = target
            elif k < target and action in ("increase", "compliant"):
                k = min(k + rate * h, target)
            elif k > target and action in ("decrease", "compliant"):
                k = max(k - rate * h, target)
            self.level = k
        return self.level * self._uu + self._base


def json_schema() -> dict[str, Any]:
    """JSON Schema (draft 2020-12) of a collaboration table document.

    The schema checks types, names and ranges that do not depend on other fields; the rules
    that involve several fields (bounds between stiffness values, exactly one rule per task
    state) are checked by :meth:`CollaborationTable.from_dict`.
    """
    stiffness = {"type": "number", "exclusiveMinimum": 0}
    d = CollaborationTable.default().to_dict()

    def prop(schema: dict[str, Any], description: str, key: str) -> dict[str, Any]:
        return {**schema, "description": description, "default": d[key]}

    rule = {
        "type": "object",
        "additionalProperties": False,
        "required": list(_RULE_FIELDS),
        "if": {"properties": {"action": {"const": "hold"}}},
        "then": {"properties": {"target": {"type": "null"}, "rate": {"type": "null"}}},
        "properties": {
            "zone": {
                "enum": list(ZONES),
                "description": "Position zone along the task axis ('any' matches both).",
            },
            "direction": {
                "enum": list(DIRECTIONS),
                "description": "Direction of the velocity along the task axis "
                "('any' matches both).",
            },
            "action": {
                "enum": list(ACTIONS),
                "description": "What the stiffness level does while the rule applies.",
            },
            "target": {
                "type": ["number", "null"],
                "exclusiveMinimum": 0,
                "description": "Level to move toward, N/m, within [min_stiffness, max_stiffness]; "
                "null = max_stiffness for increase, min_stiffness otherwise; null for hold.",
            },
            "rate": {
                "type": ["number", "null"],
                "exclusiveMinimum": 0,
                "description": "Rate of change, N/m/s; null = immediately; null for hold.",
            },
        },
    }
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": "https://rpdmp.invalid/schemas/collaboration_table.json",
        "title": "rpdmp state-to-action collaboration table",
        "description": "Task state (zone, direction along the task axis) -> action on the "
        "task-axis stiffness. Exactly one rule must match each of the four task states.",
        "type": "object",
        "additionalProperties": False,
        "required": list(_TABLE_FIELDS),
        "properties": {
            "format": {"const": FORMAT},
            "version": {"const": VERSION},
            "axis_angle_deg": prop(
                {"type": "number"},
                "Angle of the task axis (robot toward human) about base z, degrees.",
                "axis_angle_deg",
            ),
            "origin": prop(
                {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3},
                "Origin of the task axis in the base frame, m.",
                "origin",
            ),
            "zone_threshold": prop(
                {"type": "number"},
                "Position along the task axis above which the saw is near the human, m.",
                "zone_threshold",
            ),
            "velocity_dead_band": prop(
                {"type": "number", "minimum": 0},
                "Speed along the task axis below which the last direction is kept, m/s.",
                "velocity_dead_band",
            ),
            "min_stiffness": prop(stiffness, "Lowest modulated stiffness, N/m.", "min_stiffness"),
            "max_stiffness": prop(stiffness, "Highest modulated stiffness, N/m.", "max_stiffness"),
            "initial_stiffness": prop(
                stiffness, "Modulated stiffness before the first update, N/m.", "initial_stiffness"
            ),
            "lateral_stiffness": prop(
                stiffness,
                "Fixed stiffness across the task axis in the horizontal plane, N/m.",
                "lateral_stiffness",
            ),
            "normal_stiffness": prop(
                stiffness, "Fixed stiffness along base z (contact), N/m.", "normal_stiffness"
            ),
            "rules": {
                "type": "array",
                "minItems": 1,
                "items": rule,
                "description": "The state-to-action rules.",
                "default": d["rules"],
            },
        },
    }
