"""The fitting service: stiffness resampling, and errors of a rollout against a demonstration."""

from __future__ import annotations

import numpy as np
import pytest

from app.demo import Demonstration
from app.fitting import (
    FitError,
    compare_with_demo,
    fit_skill,
    interpolate_stiffness,
    rollout_arrays,
)
from tests.conftest import periodic_demo


def test_stiffness_is_interpolated_linearly_held_at_the_ends_and_stays_spd() -> None:
    kt = np.array([0.0, 1.0, 2.0])
    k = np.stack(
        [
            np.diag([100.0, 200.0, 300.0]),
            np.diag([300.0, 200.0, 100.0]),
            [[500.0, 100.0, 0.0], [100.0, 500.0, 0.0], [0.0, 0.0, 500.0]],
        ]
    )
    t = np.array([-1.0, 0.0, 0.5, 1.5, 3.0])
    out = interpolate_stiffness(t, kt, k)
    np.testing.assert_allclose(out[0], k[0])
    np.testing.assert_allclose(out[2], np.diag([200.0, 200.0, 200.0]))
    np.testing.assert_allclose(out[3], 0.5 * (k[1] + k[2]))
    np.testing.assert_allclose(out[4], k[2])
    assert np.all(np.linalg.eigvalsh(out) > 0)


def test_rollout_of_the_skill_compared_with_itself_has_no_error() -> None:
    demo = periodic_demo(n_cycles=4)
    skill = fit_skill(demo, {"n_basis": 20}).skill
    dt = 0.005
    roll = rollout_arrays(skill, 1000, dt)
    t = np.arange(1000) * dt
    replica = Demonstration(
        t=t,
        position=roll["position"],
        orientation=roll["orientation"],
        stiffness_t=t,
        stiffness=roll["stiffness"],
    )
    for t0 in (0.0, None):  # known phase 0, or the best shift found by search
        out = compare_with_demo(roll, dt, float(skill.period_), replica, t_phase0_s=t0)
        assert out is not None and out["phase_shift_s"] == 0.0
        for err in out["errors"].values():
            assert err["max"] < 1e-9


def test_a_rollout_shorter_than_a_period_cannot_be_compared() -> None:
    demo = periodic_demo(n_cycles=4)
    skill = fit_skill(demo, {"n_basis": 20}).skill
    roll = rollout_arrays(skill, 10, 0.005)
    assert compare_with_demo(roll, 0.005, float(skill.period_), demo) is None


def test_fit_errors_name_the_problem() -> None:
    demo = periodic_demo(n_cycles=4)
    with pytest.raises(FitError, match=r"options: .*unexpected keyword argument 'bogus'"):
        fit_skill(demo, {"bogus": 1})
    with pytest.raises(FitError, match="options: orientation: expected one of"):
        fit_skill(demo, {"orientation": "euler"})
