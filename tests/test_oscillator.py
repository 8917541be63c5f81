"""The adaptive frequency oscillator locks to the frequency and phase of a periodic input."""

from __future__ import annotations

import numpy as np
import pytest

from rpdmp.oscillator import AdaptiveOscillator

DT = 0.002
#: a frequency estimate is "locked" while it stays within this relative error
LOCK_TOL = 0.02


def periodic_input(
    freq: np.ndarray, noise: float, seed: int, amp: float = 1.0, offset: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """A fundamental plus a second harmonic at the instantaneous frequency ``freq`` (Hz).

    Returns the signal and the true phase of its fundamental.
    """
    phase = np.cumsum(2.0 * np.pi * freq * DT)
    rng = np.random.default_rng(seed)
    y = np.sin(phase) + 0.3 * np.sin(2.0 * phase + 0.5) + noise * rng.standard_normal(len(freq))
    return offset + amp * y, phase


def phase_error(estimated: np.ndarray, true: np.ndarray, reference: slice) -> np.ndarray:
    """Wrapped phase error after removing the constant offset estimated over ``reference``."""
    d = np.exp(1j * (estimated - true))
    offset = np.mean(d[reference])
    return np.angle(d * np.conj(offset / np.abs(offset)))


def lock_index(locked: np.ndarray, start: int) -> int:
    """First sample from ``start`` on after which ``locked`` holds for good."""
    bad = np.flatnonzero(~locked[start:])
    return start + (int(bad[-1]) + 1 if bad.size else 0)


@pytest.mark.parametrize("guess_hz", [0.4, 0.9])
def test_locks_to_a_constant_frequency_from_a_wrong_guess(guess_hz: float) -> None:
    n = int(40.0 / DT)
    y, true_phase = periodic_input(np.full(n, 0.6), noise=0.05, seed=1)
    osc = AdaptiveOscillator(2.0 * np.pi * guess_hz)
    out = osc.run(y, DT)
    freq = out.omega / (2.0 * np.pi)
    late = slice(int(30.0 / DT), n)
    np.testing.assert_allclose(freq[late], 0.6, rtol=0.01)
    assert np.abs(phase_error(out.phase, true_phase, late)[late]).max() < 0.1
    # The learned series reproduces the signal: the residual is about the noise.
    assert np.sqrt(np.mean(out.error[late] ** 2)) < 0.07


@pytest.mark.parametrize(("f_before", "f_after"), [(0.5, 0.8), (0.8, 0.5)])
def test_locks_to_a_step_change_within_five_cycles(f_before: float, f_after: float) -> None:
    t = np.arange(0.0, 50.0, DT)
    t_step = 25.0
    freq = np.where(t < t_step, f_before, f_after)
    y, true_phase = periodic_input(freq, noise=0.05, seed=2)
    out = AdaptiveOscillator(2.0 * np.pi * f_before).run(y, DT)
    # Locked = frequency within 2 % and phase within 0.1 rad of the input's fundamental, up to
    # the constant offset estimated over the last 10 s.
    err = phase_error(np.unwrap(out.phase), true_phase, slice(int(40.0 / DT), None))
    locked = (np.abs(out.omega / (2.0 * np.pi * f_after) - 1.0) < LOCK_TOL) & (np.abs(err) < 0.1)
    start = lock_index(locked, int(t_step / DT))
    assert (t[start] - t_step) * f_after < 5.0
    assert np.sqrt(np.mean(err[int(40.0 / DT) :] ** 2)) < 0.03


def test_gradient_detector_ignores_the_unit_and_offset_of_the_input() -> None:
    n = int(20.0 / DT)
    y, _ = periodic_input(np.full(n, 0.7), noise=0.05, seed=3)
    a = AdaptiveOscillator(2.0 * np.pi * 0.5).run(y, DT)
    b = AdaptiveOscillator(2.0 * np.pi * 0.5).run(0.4 + 0.03 * y, DT)
    np.testing.assert_allclose(b.omega, a.omega, rtol=1e-7)
    np.testing.assert_allclose(b.y_hat, 0.4 + 0.03 * a.y_hat, atol=1e-8)


def test_several_channels_share_one_phase() -> None:
    # A 3-D position cycle (different amplitudes, offsets and phases per axis, in metres).
    n = int(40.0 / DT)
    y, true_phase = periodic_input(np.full(n, 0.6), noise=0.0, seed=6)
    rng = np.random.default_rng(6)
    pos = np.stack(
        [0.5 + 0.05 * y, -0.1 + 0.02 * np.cos(true_phase), 0.3 + 0.001 * rng.standard_normal(n)],
        axis=1,
    )
    osc = AdaptiveOscillator(2.0 * np.pi * 0.45, n_channels=3)
    out = osc.run(pos, DT)
    assert out.y_hat.shape == (n, 3)
    late = slice(int(30.0 / DT), n)
    np.testing.assert_allclose(out.omega[late] / (2.0 * np.pi), 0.6, rtol=0.01)
    assert np.abs(phase_error(out.phase, true_phase, late)[late]).max() < 0.1
    assert np.abs(out.error[late, :2]).max() < 2e-3  # the series reproduces the x and y motion
    # step() gives the same trajectory as run(), and the state round-trips.
    twin = AdaptiveOscillator(2.0 * np.pi * 0.45, n_channels=3)
    for row in pos[:500]:
        twin.step(row, DT)
    ref = AdaptiveOscillator(2.0 * np.pi * 0.45, n_channels=3)
    assert ref.run(pos[:500], DT).phase[-1] == twin.phase
    restored = AdaptiveOscillator.from_dict(twin.to_dict())
    np.testing.assert_array_equal(
        restored.run(pos[500:600], DT).phase, twin.run(pos[500:600], DT).phase
    )
    with pytest.raises(ValueError, match=r"y: expected 3 channel value\(s\), got shape \(2,\)"):
        twin.step([0.0, 1.0], DT)
    with pytest.raises(ValueError, match=r"y: expected shape \(T, 3\), got \(10,\)"):
        twin.run(np.zeros(10), DT)


def test_the_papers_sin_coupling_also_locks() -> None:
    n = int(60.0 / DT)
    y, true_phase = periodic_input(np.full(n, 0.6), noise=0.0, seed=4)
    osc = AdaptiveOscillator(
        2.0 * np.pi * 0.5, detector="sin", phase_gain=10.0, frequency_gain=10.0, learning_rate=1.0
    )
    out = osc.run(y, DT)
    late = slice(int(50.0 / DT), n)
    np.testing.assert_allclose(out.omega[late] / (2.0 * np.pi), 0.6, rtol=0.01)
    assert np.abs(phase_error(out.phase, true_phase, late)[late]).max() < 0.1


def test_step_matches_run_and_state_round_trips() -> None:
    y, _ = periodic_input(np.full(3000, 0.6), noise=0.05, seed=5)
    a = AdaptiveOscillator(3.0, n_harmonics=3)
    ran = a.run(y[:2000], DT)
    b = AdaptiveOscillator(3.0, n_harmonics=3)
    for yi in y[:2000]:
        phase, omega = b.step(float(yi), DT)
    assert (phase, omega) == (ran.phase[-1], ran.omega[-1])
    # A restored oscillator continues exactly where the original one was.
    c = AdaptiveOscillator.from_dict(a.to_dict())
    np.testing.assert_array_equal(c.run(y[2000:], DT).phase, a.run(y[2000:], DT).phase)
    a.reset()
    assert a.state.n_samples == 0 and a.omega == 3.0


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"omega0": -1.0}, "omega0: must be > 0"),
        ({"omega0": 1.0, "n_harmonics": 0}, "n_harmonics: expected an integer >= 1"),
        ({"omega0": 1.0, "detector": "pll"}, "detector: unknown detector 'pll'"),
        ({"omega0": 1.0, "phase_gain": float("nan")}, "phase_gain: expected a finite number"),
        ({"omega0": 1000.0}, "omega0: 1000.0 is outside"),
        ({"omega0": 1.0, "omega_min": 5.0, "omega_max": 2.0}, "omega_min: must be below"),
    ],
)
def test_constructor_refuses_bad_gains(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        AdaptiveOscillator(**kwargs)


def test_inputs_are_validated() -> None:
    osc = AdaptiveOscillator(1.0)
    with pytest.raises(ValueError, match="y: expected a finite number"):
        osc.step(float("nan"), DT)
    with pytest.raises(ValueError, match="dt: must be > 0"):
        osc.step(0.0, 0.0)
    with pytest.raises(ValueError, match=r"y: expected shape \(T,\)"):
        osc.run(np.zeros((3, 2)), DT)
    with pytest.raises(ValueError, match="y: contains NaN"):
        osc.run([0.0, np.inf], DT)
    with pytest.raises(ValueError, match=r"state\.alpha: expected shape \(6, 1\)"):
        AdaptiveOscillator.from_dict(
            {**osc.to_dict(), "state": {**osc.to_dict()["state"], "alpha": [0.0]}}
        )
    with pytest.raises(ValueError, match="gain: unknown field"):
        AdaptiveOscillator.from_dict({**osc.to_dict(), "gain": 1.0})
