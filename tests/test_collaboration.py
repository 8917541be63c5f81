"""The state-to-action collaboration table: behaviour, base-frame stiffness, JSON and validation."""

from __future__ import annotations

import copy
import json
import math
from typing import Any

import jsonschema
import numpy as np
import pytest

from rpdmp.collaboration import CollaborationTable, Rule, json_schema
from rpdmp.manifolds import SPD

DT = 0.002


def sawing(
    table: CollaborationTable, periods: float = 4.0, freq: float = 0.5, noise: float = 0.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A saw stroke of +-0.15 m along the task axis, starting at the centre toward the human.

    Returns times, base-frame positions (T, 3) and the noise-free task-axis velocity.
    """
    t = np.arange(0.0, periods / freq, DT)
    s = 0.15 * np.sin(2.0 * np.pi * freq * t)
    rng = np.random.default_rng(7)
    pos = np.asarray(table.origin) + np.outer(s, table.task_axis)
    pos = pos + noise * rng.standard_normal(pos.shape)
    pos[:, 2] += 0.02  # the saw sits on the wood, slightly above the origin
    return t, pos, 0.15 * 2.0 * np.pi * freq * np.cos(2.0 * np.pi * freq * t)


def test_default_table_is_compliant_toward_the_human_and_stiffens_on_the_way_back() -> None:
    table = CollaborationTable.default()
    t, pos, v = sawing(table, periods=4.0)
    tr = table.trace(t, pos)
    SPD(3).check_point(tr.stiffness, "stiffness")
    k_lo, k_hi = table.min_stiffness, table.max_stiffness
    after_first = t > 1.0 / 0.5
    toward_human = v > 0.05
    toward_robot = v < -0.05
    # Compliant (the minimum) while the person pulls the saw toward themselves, once the short
    # ramp down at the reversal is over.
    settled = toward_human & after_first & (np.abs(tr.s) < 0.14)
    assert np.all(tr.level[settled] == k_lo)
    # On the way back the robot stiffens while it is on the human's side ...
    back_far = toward_robot & (tr.s > 0) & after_first
    step = np.diff(tr.level)
    assert np.all(step[back_far[1:] & back_far[:-1]] >= 0)
    crossing = np.flatnonzero(np.diff(np.sign(tr.s)) < 0) + 1  # s goes from + to -
    assert np.all(tr.level[crossing] > 0.9 * k_hi)
    # ... and relaxes again as the saw approaches the robot.
    back_near = toward_robot & (tr.s < 0) & after_first
    assert np.all(step[back_near[1:] & back_near[:-1]] <= 0)
    assert np.any(step[back_near[1:] & back_near[:-1]] < 0)
    assert tr.level[toward_robot].mean() > 5.0 * tr.level[toward_human & after_first].mean()
    assert set(tr.zone[toward_human & (tr.s > 0.01)]) == {"near_human"}
    assert set(tr.direction[toward_robot]) == {"toward_robot"}


def test_noisy_positions_still_give_spd_and_the_same_pattern() -> None:
    table = CollaborationTable.default()
    t, pos, v = sawing(table, periods=3.0, noise=0.0005)
    k = table.evaluate(t, pos, velocities=np.outer(v, table.task_axis))
    SPD(3).check_point(k, "stiffness")
    u = table.task_axis
    level = np.einsum("i,tij,j->t", u, k, u)
    assert level[(v < -0.05) & (t > 2.0)].mean() > 5.0 * level[(v > 0.05) & (t > 2.0)].mean()


def test_rotated_task_frame_gives_off_diagonal_terms() -> None:
    table = CollaborationTable.default()
    t, pos, _ = sawing(table, periods=2.0)
    tr = table.trace(t, pos)
    k = tr.stiffness
    c = s = math.sqrt(0.5)
    np.testing.assert_allclose(k[:, 0, 1], (tr.level - table.lateral_stiffness) * c * s, atol=1e-9)
    assert np.abs(k[:, 0, 1]).max() > 100.0
    np.testing.assert_allclose(k[:, 2], np.tile([0.0, 0.0, table.normal_stiffness], (len(t), 1)))
    eig = np.linalg.eigvalsh(k)
    expected = np.sort(
        np.stack(
            [
                tr.level,
                np.full(len(t), table.lateral_stiffness),
                np.full(len(t), table.normal_stiffness),
            ],
            axis=1,
        ),
        axis=1,
    )
    np.testing.assert_allclose(eig, expected, rtol=1e-10)
    # With the task axis along base x, the matrix is diagonal.
    aligned = table.replace(axis_angle_deg=0.0)
    ka = aligned.evaluate(t, np.outer(tr.s, [1.0, 0.0, 0.0]))
    np.testing.assert_allclose(ka[:, 0, 1], 0.0, atol=1e-12)
    np.testing.assert_allclose(ka[:, 0, 0], tr.level)


def test_online_controller_reproduces_evaluate() -> None:
    table = CollaborationTable.default().replace(origin=(0.4, -0.1, 0.2), zone_threshold=0.03)
    t, pos, _ = sawing(table, periods=2.5, noise=0.0002)
    t = t + 0.001 * np.sin(t)  # non-uniform sampling
    vel = np.gradient(pos, t, axis=0)
    expected = table.evaluate(t, pos)
    ctrl = table.controller()
    dt = np.diff(t, prepend=t[0])
    online = np.array([ctrl.update(pos[i], vel[i], float(dt[i])) for i in range(len(t))])
    np.testing.assert_allclose(online, expected, rtol=1e-10, atol=1e-8)
    # The scalar (task-coordinate) form gives the same result.
    s = (pos - np.asarray(table.origin)) @ table.task_axis
    np.testing.assert_allclose(table.evaluate(t, s), expected, rtol=1e-10, atol=1e-8)
    ctrl.reset()
    np.testing.assert_allclose(ctrl.stiffness(), table.stiffness_matrix(table.initial_stiffness))


def test_dead_band_keeps_the_direction_and_the_level_is_held_before_any_motion() -> None:
    table = CollaborationTable.default()
    ctrl = table.controller()
    k0 = ctrl.update(0.05, 0.0, 0.1)  # at rest: no direction known yet
    assert ctrl.rule == -1 and ctrl.level == table.initial_stiffness
    np.testing.assert_allclose(k0, table.stiffness_matrix(table.initial_stiffness))
    ctrl.update(0.05, -0.2, 0.1)  # near the human, coming back: increase (already at max)
    ctrl.update(-0.05, -0.2, 0.1)  # near the robot, coming back: decrease by 400 N/m
    assert ctrl.level == pytest.approx(table.initial_stiffness - 400.0)
    ctrl.update(-0.05, 0.5 * table.velocity_dead_band, 0.1)  # inside the dead band
    assert ctrl.direction == -1 and ctrl.level == pytest.approx(table.initial_stiffness - 800.0)
    ctrl.update(-0.05, 0.2, 0.1)  # now clearly toward the human: compliant, down to the minimum
    assert ctrl.direction == 1 and ctrl.level == table.min_stiffness


def test_wildcard_rules_and_instant_actions() -> None:
    table = CollaborationTable(
        rules=(
            Rule("any", "toward_human", "compliant", target=200.0, rate=None),
            Rule("any", "toward_robot", "increase", target=None, rate=None),
        ),
        min_stiffness=200.0,
        max_stiffness=800.0,
        initial_stiffness=500.0,
    )
    t = np.arange(0.0, 4.0, DT)
    s = 0.1 * np.sin(np.pi * t)
    tr = table.trace(t, s)
    v = np.gradient(s, t)
    assert np.all(tr.level[v > 0.02] == 200.0)
    assert np.all(tr.level[v < -0.02] == 800.0)


# ---------------------------------------------------------------------- JSON
def test_json_round_trip_and_schema() -> None:
    table = CollaborationTable.default().replace(axis_angle_deg=30.0, origin=(0.5, 0.0, 0.1))
    doc = json.loads(json.dumps(table.to_dict()))
    assert CollaborationTable.from_dict(doc) == table
    schema = json_schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    jsonschema.validate(doc, schema)
    assert CollaborationTable.json_schema() == schema
    # The schema refuses what the parser refuses field by field.
    bad = copy.deepcopy(doc)
    bad["rules"][0]["action"] = "fast"
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, schema)
    bad["rules"][0]["action"] = "hold"  # hold with a rate
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, schema)
    bad["rules"][0]["rate"] = None
    jsonschema.validate(bad, schema)  # a hold rule with null target and rate is fine
    assert CollaborationTable.from_dict(bad).rules[0].action == "hold"
    # format and version are optional on input.
    doc.pop("format")
    doc.pop("version")
    assert CollaborationTable.from_dict(doc) == table


def _edit(path: tuple[Any, ...], value: Any) -> dict[str, Any]:
    doc = CollaborationTable.default().to_dict()
    node: Any = doc
    for key in path[:-1]:
        node = node[key]
    if value is _DELETE:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return doc


_DELETE = object()


@pytest.mark.parametrize(
    ("path", "value", "match"),
    [
        (("min_stiffness",), -5.0, r"^min_stiffness: must be > 0, got -5.0$"),
        (("lateral_stiffness",), 0, r"^lateral_stiffness: must be > 0"),
        (("normal_stiffness",), float("nan"), r"^normal_stiffness: expected a finite number"),
        (("rules", 1, "rate"), float("nan"), r"^rules\[1\]\.rate: expected a finite number"),
        (("rules", 0, "rate"), -10.0, r"^rules\[0\]\.rate: must be > 0"),
        (("rules", 0, "target"), -10.0, r"^rules\[0\]\.target: must be > 0"),
        (("rules", 3, "target"), 5000.0, r"^rules\[3\]\.target: 5000 N/m is outside"),
        (
            ("rules", 2, "action"),
            "fast",
            r"^rules\[2\]\.action: unknown action 'fast'; expected one of 'increase', "
            r"'decrease', 'compliant', 'hold'$",
        ),
        (("rules", 1, "zone"), "near_saw", r"^rules\[1\]\.zone: unknown zone 'near_saw'"),
        (("rules", 1, "zone"), 3, r"^rules\[1\]\.zone: expected a string, got int"),
        (("rules", 1, "direction"), "any", r"^rules\[1\]\.zone/direction: overlaps rules\[0\]"),
        (("rules", 3, "zone"), "any", r"^rules\[3\]\.zone/direction: overlaps rules\[0\]"),
        (("rules", 0, "target"), _DELETE, r"^rules\[0\]\.target: missing field$"),
        (("rules", 0, "speed"), 1.0, r"^rules\[0\]\.speed: unknown field"),
        (("rules", 3, "rate"), "fast", r"^rules\[3\]\.rate: expected a number or null, got str"),
        (("rules", 2), "compliant", r"^rules\[2\]: expected an object, got str"),
        (("rules", 0, "action"), "hold", r"^rules\[0\]\.rate: must be null for action 'hold'"),
        (("lateral_stiffness",), "1000", r"^lateral_stiffness: expected a number, got str"),
        (("velocity_dead_band",), True, r"^velocity_dead_band: expected a number, got bool"),
        (("max_stiffness",), 50.0, r"^max_stiffness: must be >= min_stiffness"),
        (("initial_stiffness",), 5000.0, r"^initial_stiffness: 5000 N/m is outside"),
        (("origin",), [0.0, 0.0], r"^origin: expected a list of 3 numbers"),
        (("origin", 1), None, r"^origin\[1\]: expected a number, got NoneType"),
        (("zone_threshold",), _DELETE, r"^zone_threshold: missing field$"),
        (("rules",), [], r"^rules: expected at least one rule$"),
        (("format",), "rpdmp.skill", r"^format: expected 'rpdmp.collaboration_table'"),
        (("version",), 2, r"^version: unsupported version 2"),
    ],
)
def test_invalid_tables_are_refused_with_the_row_and_field(
    path: tuple[Any, ...], value: Any, match: str
) -> None:
    with pytest.raises(ValueError, match=match):
        CollaborationTable.from_dict(_edit(path, value))


def test_a_missing_task_state_is_named() -> None:
    doc = CollaborationTable.default().to_dict()
    del doc["rules"][3]
    with pytest.raises(
        ValueError, match=r"^rules: no rule for zone 'near_human' and direction 'toward_robot'"
    ):
        CollaborationTable.from_dict(doc)
    with pytest.raises(ValueError, match=r"^table: expected an object, got list"):
        CollaborationTable.from_dict([1, 2])


def test_direct_construction_is_validated_too() -> None:
    rules = list(CollaborationTable.default().rules)
    rules[1] = Rule("near_robot", "toward_human", "soften", None, 100.0)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"^rules\[1\]\.action: unknown action 'soften'"):
        CollaborationTable(rules=tuple(rules))
    with pytest.raises(ValueError, match=r"^axis_angle_deg: expected a finite number"):
        CollaborationTable.default().replace(axis_angle_deg=math.inf)


def test_evaluation_inputs_are_validated() -> None:
    table = CollaborationTable.default()
    t = np.arange(5) * DT
    with pytest.raises(ValueError, match=r"positions: expected shape \(T, 3\) or \(T,\)"):
        table.evaluate(t, np.zeros((5, 2)))
    with pytest.raises(ValueError, match="positions: expected 5 samples to match t, got 4"):
        table.evaluate(t, np.zeros(4))
    with pytest.raises(ValueError, match="t: times must be strictly increasing"):
        table.evaluate(t[::-1], np.zeros(5))
    with pytest.raises(ValueError, match="velocities: contains NaN"):
        table.evaluate(t, np.zeros(5), velocities=np.full(5, np.nan))
    ctrl = table.controller()
    with pytest.raises(ValueError, match=r"position: expected shape \(3,\) or a number"):
        ctrl.update(np.zeros(2), 0.0, DT)
    with pytest.raises(ValueError, match="velocity: contains NaN"):
        ctrl.update(np.zeros(3), [0.0, np.nan, 0.0], DT)
    with pytest.raises(ValueError, match="dt: must be >= 0"):
        ctrl.update(np.zeros(3), np.zeros(3), -DT)
