"""A skill follows a partner whose rate changes, through the adaptive oscillator."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rpdmp import Skill
from rpdmp.oscillator import AdaptiveOscillator


@pytest.fixture(scope="module")
def skill() -> Skill:
    t = np.arange(0.0, 8.0, 0.004)
    phase = 2 * math.pi * 0.5 * t
    position = np.stack([0.1 * np.sin(phase), 0.05 * np.cos(phase), 0 * phase], axis=1)
    return Skill(n_basis=20).fit(t, position=position)


def test_skill_runs_at_the_partners_frequency_after_a_step_change(skill: Skill) -> None:
    dt = 0.002
    t = np.arange(0.0, 30.0, dt)
    freq = np.where(t < 10.0, 0.5, 0.8)  # Hz: the partner speeds up at t = 10 s
    partner = np.sin(2 * math.pi * np.cumsum(freq) * dt)
    state = skill.initial_state(oscillator=AdaptiveOscillator(omega0=2 * math.pi * 0.5))
    phases = np.empty(t.size)
    for k in range(t.size):
        state = skill.step(state, dt, partner=float(partner[k]), phase_gain=2.0)
        phases[k] = state.phase
    # the skill's rate over the last 10 s, from its unwrapped phase
    late = t >= 20.0
    rate = np.polyfit(t[late], np.unwrap(phases[late]), 1)[0] / (2 * math.pi)
    assert abs(rate - 0.8) < 0.01, f"skill runs at {rate:.3f} Hz, partner at 0.8 Hz"
    assert np.all(np.isfinite(state.values["position"]))


def test_partner_without_an_oscillator_is_refused(skill: Skill) -> None:
    with pytest.raises(ValueError, match=r"^partner: this state has no oscillator"):
        skill.step(skill.initial_state(), 0.002, partner=0.3)


def test_from_dict_refuses_a_channel_on_the_wrong_manifold(skill: Skill) -> None:
    import json

    doc = json.loads(json.dumps(skill.to_dict()))
    doc["channels"]["orientation"] = doc["channels"]["position"]
    with pytest.raises(ValueError, match=r"^channels\.orientation\.manifold: Euclidean\(3\)"):
        Skill.from_dict(doc)
