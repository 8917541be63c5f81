"""Adaptive frequency oscillator with an adaptive Fourier series (online phase and frequency).

After Gams, Ijspeert, Schaal and Lenarcic, "On-line learning and modulation of periodic movements
with nonlinear dynamical systems", Autonomous Robots 27 (2009), doi:10.1007/s10514-009-9118-y,
and Petric, Gams, Ijspeert and Zlajpah, "On-line frequency adaptation and movement imitation for
rhythmic robotic tasks", IJRR 30 (2011), doi:10.1177/0278364911421511.

A phase oscillator is coupled to a truncated Fourier series of the input that it learns at the
same time; the coupling is driven by the *residual* of that series, so the feedback vanishes once
the input is represented and the oscillator then runs freely at the learned frequency:

    y_hat(phi) = sum_{i=0}^{M} alpha_i cos(i phi) + beta_i sin(i phi)
    e          = y - y_hat(phi)
    phi'       = omega + K_phi d
    omega'     =         K_omega d
    alpha_i'   = eta e cos(i phi),    beta_i' = eta e sin(i phi)

with the phase detector ``d`` either

* ``"gradient"`` (default): ``d = e * y1'(phi) / (P1 + rho * var_y)`` where
  ``y1'(phi) = -alpha_1 sin(phi) + beta_1 cos(phi)`` is the slope of the learned fundamental,
  ``P1 = (alpha_1^2 + beta_1^2) / 2`` its mean square and ``var_y`` a running variance of the
  input (time constant ``tau``). For a small phase lag ``delta`` of the input,
  ``e ~ y1'(phi) delta`` so ``d`` averages to ``delta`` (rad) whatever the amplitude, the unit of
  the input or the phase offset the series settled to: ``K_phi`` (1/s) and ``K_omega`` (1/s^2)
  are the gains of a second-order phase-locked loop, ``s^2 + K_phi s + K_omega`` (the defaults
  ``K_omega = 4``, ``K_phi = 2.8`` give a damping ratio of 0.7; the series' own adaptation,
  which absorbs part of a phase drift, adds to the phase damping). ``rho var_y`` regularises
  the start, while the series is still empty. Only the fundamental drives ``d``: weighting
  harmonics would let the oscillator slide down to sub-harmonics of the input.
* ``"sin"``: ``d = -e sin(phi)``, the equations of Gams et al. and Petric et al.
  (``phi' = omega - K e sin(phi)``, ``omega' = -K e sin(phi)`` with ``K_phi = K_omega = K``).
  Its loop gain is proportional to the amplitude of the input and to the sine of the phase
  offset at which the series settles, which changes after a frequency step; it is kept for
  comparison (see ``bench/bench_skill_parts.py``).

Several channels (a 3-D position, say) can drive one phase: each channel ``j`` has its own
series, and the detector pools them, ``d = sum_j e_j y1_j' / (sum_j P1_j + rho sum_j var_j)``
(channels weigh in by their power), ``d = -sum_j e_j sin(phi)`` for ``"sin"``.

The integration is explicit Euler with the sample interval ``dt`` of the input; ``K_phi dt``,
``eta dt`` and ``dt / tau`` must stay well below 1.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Any, Literal, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from ._checks import TINY, TWO_PI, check_int, check_number
from .manifolds.base import Array

__all__ = ["AdaptiveOscillator", "OscillatorRun", "OscillatorState"]

logger = logging.getLogger(__name__)

DETECTORS = ("gradient", "sin")


@dataclass
class OscillatorState:
    """Mutable state of :class:`AdaptiveOscillator` (``d`` = number of channels).

    Attributes
    ----------
    phase : float
        Phase ``phi`` in ``[0, 2 pi)`` (rad).
    omega : float
        Frequency estimate (rad/s).
    alpha, beta : ndarray, shape (M + 1, d)
        Fourier coefficients (units of the input); ``beta[0]`` stays 0.
    mean, var : ndarray, shape (d,)
        Running mean and variance of each input channel (time constant ``tau``).
    n_samples : int
        Samples seen since the last reset (the first one initialises ``alpha[0]`` and ``mean``).
    """

    phase: float
    omega: float
    alpha: Array
    beta: Array
    mean: Array
    var: Array
    n_samples: int = 0

    def copy(self) -> OscillatorState:
        """A deep copy."""
        return OscillatorState(
            self.phase,
            self.omega,
            self.alpha.copy(),
            self.beta.copy(),
            self.mean.copy(),
            self.var.copy(),
            self.n_samples,
        )


class OscillatorRun(NamedTuple):
    """Outputs of :meth:`AdaptiveOscillator.run`, one row per input sample (after its step).

    ``phase`` (T,) is wrapped to ``[0, 2 pi)`` (``np.unwrap`` gives the continuous phase),
    ``omega`` (T,) in rad/s. ``y_hat`` (the prediction before the update) and
    ``error = y - y_hat`` have the shape of the input, (T,) or (T, d).
    """

    phase: Array
    omega: Array
    y_hat: Array
    error: Array


class AdaptiveOscillator:
    """Adaptive frequency oscillator with an adaptive Fourier series (Gams 2009, Petric 2011).

    The equations are in the module docstring. ``step`` feeds one sample, ``run`` a sampled
    signal; the state (phase, frequency, coefficients) persists between calls.

    Parameters
    ----------
    omega0 : float
        Initial frequency guess (rad/s), inside ``[omega_min, omega_max]``.
    phase_gain : float, optional
        ``K_phi`` (1/s for the gradient detector).
    frequency_gain : float, optional
        ``K_omega`` (1/s^2 for the gradient detector).
    learning_rate : float, optional
        ``eta`` (1/s): learning rate of the Fourier coefficients.
    n_harmonics : int, optional
        ``M``: harmonics of the series (plus the constant term).
    n_channels : int, optional
        ``d``: input channels sharing the phase. With 1, inputs and predictions are scalars.
    detector : {"gradient", "sin"}, optional
        Phase detector (see the module docstring). With ``"sin"`` the gains multiply the input
        unit: ``K`` of the papers is ``phase_gain = frequency_gain = K``.
    tau : float or None, optional
        Time constant (s) of the running input variance; ``None`` is two periods of ``omega0``.
    variance_weight : float, optional
        ``rho``: weight of the input variance in the detector's normaliser, ``> 0``.
    omega_min, omega_max : float, optional
        Band (rad/s) the frequency estimate is clipped to.
    phase0 : float, optional
        Initial phase (rad).

    Examples
    --------
    >>> osc = AdaptiveOscillator(omega0=2 * np.pi * 0.4)
    >>> t = np.arange(0.0, 30.0, 0.002)
    >>> out = osc.run(np.sin(2 * np.pi * 0.6 * t), dt=0.002)
    >>> bool(abs(osc.frequency - 0.6) < 0.01)
    True
    """

    def __init__(
        self,
        omega0: float,
        *,
        phase_gain: float = 2.8,
        frequency_gain: float = 4.0,
        learning_rate: float = 2.0,
        n_harmonics: int = 5,
        n_channels: int = 1,
        detector: Literal["gradient", "sin"] = "gradient",
        tau: float | None = None,
        variance_weight: float = 0.5,
        omega_min: float = 0.1,
        omega_max: float = 200.0,
        phase0: float = 0.0,
    ) -> None:
        self.omega0 = check_number(omega0, "omega0", low=0.0, strict=True)
        self.phase_gain = check_number(phase_gain, "phase_gain", low=0.0)
        self.frequency_gain = check_number(frequency_gain, "frequency_gain", low=0.0)
        self.learning_rate = check_number(learning_rate, "learning_rate", low=0.0)
        self.n_harmonics = check_int(n_harmonics, "n_harmonics", 1)
        self.n_channels = check_int(n_channels, "n_channels", 1)
        if detector not in DETECTORS:
            raise ValueError(
                f"detector: unknown detector {detector!r}; expected one of {DETECTORS}"
            )
        self.detector: Literal["gradient", "sin"] = detector
        self.tau = (
            2.0 * TWO_PI / self.omega0
            if tau is None
            else check_number(tau, "tau", low=0.0, strict=True)
        )
        self.variance_weight = check_number(
            variance_weight, "variance_weight", low=0.0, strict=True
        )
        self.omega_min = check_number(omega_min, "omega_min", low=0.0, strict=True)
        self.omega_max = check_number(omega_max, "omega_max", low=0.0, strict=True)
        if self.omega_min >= self.omega_max:
            raise ValueError(f"omega_min: must be below omega_max ({omega_min!r} >= {omega_max!r})")
        if not self.omega_min <= self.omega0 <= self.omega_max:
            raise ValueError(
                f"omega0: {omega0!r} is outside [omega_min, omega_max] = "
                f"[{self.omega_min:g}, {self.omega_max:g}]"
            )
        self.phase0 = check_number(phase0, "phase0") % TWO_PI
        self._k = np.arange(self.n_harmonics + 1, dtype=float)
        self.state = self.initial_state()

    # ------------------------------------------------------------------ state
    def initial_state(self) -> OscillatorState:
        """The state before any input: ``phase0``, ``omega0`` and zero coefficients."""
        m, d = self.n_harmonics + 1, self.n_channels
        z = np.zeros
        return OscillatorState(self.phase0, self.omega0, z((m, d)), z((m, d)), z(d), z(d))

    def reset(self) -> None:
        """Return to :meth:`initial_state`."""
        self.state = self.initial_state()

    @property
    def phase(self) -> float:
        """Current phase (rad, in ``[0, 2 pi)``)."""
        return self.state.phase

    @property
    def omega(self) -> float:
        """Current frequency estimate (rad/s)."""
        return self.state.omega

    @property
    def frequency(self) -> float:
        """Current frequency estimate (Hz)."""
        return self.state.omega / TWO_PI

    def predict(self, phase: ArrayLike | None = None) -> Array:
        """The learned series ``y_hat(phi)`` at ``phase`` (default: the current phase).

        Returns shape ``phase.shape`` for one channel, ``phase.shape + (d,)`` otherwise.
        """
        phi = np.asarray(self.state.phase if phase is None else phase, dtype=float)
        arg = phi[..., None] * self._k
        out = np.cos(arg) @ self.state.alpha + np.sin(arg) @ self.state.beta
        return out[..., 0] if self.n_channels == 1 else out

    # ------------------------------------------------------------------ dynamics
    def _sample(self, y: Any) -> Array:
        if self.n_channels == 1 and isinstance(y, (int, float, np.integer, np.floating)):
            arr = np.array([check_number(y, "y")])
        else:
            try:
                arr = np.asarray(y, dtype=float).reshape(-1)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"y: expected numbers, got {type(y).__name__}") from exc
            if arr.shape != (self.n_channels,):
                raise ValueError(
                    f"y: expected {self.n_channels} channel value(s), got shape {np.shape(y)}"
                )
            if not np.isfinite(arr).all():
                raise ValueError("y: contains NaN or infinite values")
        return arr

    def step(self, y: float | ArrayLike, dt: float) -> tuple[float, float]:
        """Advance by one input sample.

        Parameters
        ----------
        y : float or array_like, shape (d,)
            Input sample (a number for one channel).
        dt : float
            Time since the previous sample (s), > 0.

        Returns
        -------
        phase, omega : float
            The new phase (rad, ``[0, 2 pi)``) and frequency (rad/s).
        """
        h = check_number(dt, "dt", low=0.0, strict=True)
        if self.n_channels == 1:
            if isinstance(y, (float, int, np.floating, np.integer)) and not isinstance(y, bool):
                yv = float(y)
                if not math.isfinite(yv):
                    raise ValueError(f"y: expected a finite number, got {y!r}")
            else:
                yv = float(self._sample(y)[0])
            self._step1(yv, h)
        else:
            self._step(self._sample(y), h)
        return self.state.phase, self.state.omega

    def advance(self, y: Array, dt: float, *, detector: float | None = None) -> Array:
        """:meth:`step` without the input checks, for callers that validated already (a 1 kHz
        loop): ``y`` a float array of shape (d,), ``dt`` > 0. Returns the prediction
        ``y_hat`` (d,) made before the update.

        ``detector`` (rad) replaces the phase detector ``d``: a caller with a better measure
        of the phase lag (the lag of the sample along a learned cycle of every channel, see
        :class:`rpdmp.OnlineSkill`) drives the loop with it; the Fourier series still learns.
        """
        if self.n_channels == 1 and detector is None:
            return np.array([self._step1(float(y[0]), dt)])
        return self._step(np.asarray(y, dtype=float).reshape(-1), dt, detector)

    def advance_phase(self, dt: float, detector: float) -> None:
        """Only the phase and frequency dynamics, driven by an external ``detector`` (rad):
        ``phi += dt (omega + K_phi d)``, ``omega += dt K_omega d``; the series is left as it is
        (a caller may feed it every few samples with :meth:`advance`)."""
        s = self.state
        s.phase = (s.phase + dt * (s.omega + self.phase_gain * detector)) % TWO_PI
        s.omega = min(
            max(s.omega + dt * self.frequency_gain * detector, self.omega_min), self.omega_max
        )

    def retune(self, omega: float, *, phase: float | None = None) -> None:
        """Set the frequency (rad/s, clipped to the band) and optionally the phase, keeping
        the learned series: a period found by other means (a window estimate) restarts the
        loop near lock instead of from ``omega0``."""
        om = check_number(omega, "omega", low=0.0, strict=True)
        self.state.omega = min(max(om, self.omega_min), self.omega_max)
        if phase is not None:
            self.state.phase = check_number(phase, "phase") % TWO_PI

    def _step1(self, y: float, dt: float) -> float:
        """:meth:`_step` for one channel with Python floats (3x less overhead per sample)."""
        s = self.state
        alpha, beta = s.alpha[:, 0], s.beta[:, 0]
        if s.n_samples == 0:
            alpha[0] = y
            s.mean[0] = y
        s.n_samples += 1
        arg = s.phase * self._k
        cos_k, sin_k = np.cos(arg), np.sin(arg)
        y_hat = float(cos_k @ alpha + sin_k @ beta)
        err = y - y_hat
        a = dt / self.tau
        mean = float(s.mean[0]) + a * (y - float(s.mean[0]))
        var = float(s.var[0]) + a * ((y - mean) ** 2 - float(s.var[0]))
        s.mean[0], s.var[0] = mean, var
        c1, s1 = float(cos_k[1]), float(sin_k[1])
        if self.detector == "gradient":
            a1, b1 = float(alpha[1]), float(beta[1])
            power = 0.5 * (a1 * a1 + b1 * b1) + self.variance_weight * var
            d = err * (c1 * b1 - s1 * a1) / (power + TINY)
        else:
            d = -err * s1
        step = dt * self.learning_rate * err
        alpha += step * cos_k
        beta += step * sin_k
        s.phase = (s.phase + dt * (s.omega + self.phase_gain * d)) % TWO_PI
        s.omega = min(max(s.omega + dt * self.frequency_gain * d, self.omega_min), self.omega_max)
        return y_hat

    def _step(self, y: Array, dt: float, detector: float | None = None) -> Array:
        s = self.state
        if s.n_samples == 0:
            # Start the series and the running mean at the first sample, not at 0: an offset
            # (a position of 0.5 m) must not look like a huge residual.
            s.alpha[0] = y
            s.mean[:] = y
        s.n_samples += 1
        arg = s.phase * self._k
        cos_k, sin_k = np.cos(arg), np.sin(arg)
        y_hat = cos_k @ s.alpha + sin_k @ s.beta
        err = y - y_hat
        a = dt / self.tau
        s.mean += a * (y - s.mean)
        s.var += a * ((y - s.mean) ** 2 - s.var)
        c1, s1 = float(cos_k[1]), float(sin_k[1])
        if detector is not None:
            d = float(detector)
        elif self.detector == "gradient":
            a1, b1 = s.alpha[1], s.beta[1]
            power = 0.5 * float(a1 @ a1 + b1 @ b1) + self.variance_weight * math.fsum(s.var)
            d = float(err @ (c1 * b1 - s1 * a1)) / (power + TINY)
        else:
            d = -math.fsum(err) * s1
        step = (dt * self.learning_rate) * err
        s.alpha += cos_k[:, None] * step
        s.beta += sin_k[:, None] * step
        s.phase = (s.phase + dt * (s.omega + self.phase_gain * d)) % TWO_PI
        s.omega = min(max(s.omega + dt * self.frequency_gain * d, self.omega_min), self.omega_max)
        return y_hat

    def run(self, y: ArrayLike, dt: float) -> OscillatorRun:
        """Feed a sampled signal; the state continues from (and is left at) its current value.

        Parameters
        ----------
        y : array_like, shape (T,) for one channel or (T, d)
            Input samples, uniformly spaced by ``dt``.
        dt : float
            Sample interval (s), > 0.

        Returns
        -------
        OscillatorRun
        """
        try:
            arr = np.asarray(y, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"y: expected an array of numbers, got {type(y).__name__}") from exc
        d = self.n_channels
        if d == 1 and arr.ndim == 1:
            samples = arr[:, None]
        elif arr.ndim == 2 and arr.shape[1] == d:
            samples = arr
        else:
            want = "(T,) or (T, 1)" if d == 1 else f"(T, {d})"
            raise ValueError(f"y: expected shape {want}, got {arr.shape}")
        if not np.isfinite(samples).all():
            raise ValueError("y: contains NaN or infinite values")
        h = check_number(dt, "dt", low=0.0, strict=True)
        n = samples.shape[0]
        phase, omega, y_hat = np.empty(n), np.empty(n), np.empty((n, d))
        # A nonlinear recurrence: every sample needs the state left by the previous one.
        if d == 1:
            for i, yi in enumerate(samples[:, 0].tolist()):
                y_hat[i, 0] = self._step1(yi, h)
                phase[i] = self.state.phase
                omega[i] = self.state.omega
        else:
            for i in range(n):
                y_hat[i] = self._step(samples[i], h)
                phase[i] = self.state.phase
                omega[i] = self.state.omega
        pred = y_hat.reshape(arr.shape)
        return OscillatorRun(phase=phase, omega=omega, y_hat=pred, error=arr - pred)

    # ------------------------------------------------------------------ serialisation
    _GAINS = (
        "phase_gain",
        "frequency_gain",
        "learning_rate",
        "n_harmonics",
        "n_channels",
        "detector",
        "tau",
        "variance_weight",
        "omega_min",
        "omega_max",
        "phase0",
    )

    def to_dict(self) -> dict[str, Any]:
        """Gains and current state as plain JSON types (coefficients as [M + 1][d] lists)."""
        out: dict[str, Any] = {"omega0": self.omega0}
        out.update({k: getattr(self, k) for k in self._GAINS})
        s = self.state
        out["state"] = {
            "phase": s.phase,
            "omega": s.omega,
            "alpha": s.alpha.tolist(),
            "beta": s.beta.tolist(),
            "mean": s.mean.tolist(),
            "var": s.var.tolist(),
            "n_samples": s.n_samples,
        }
        return out

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> AdaptiveOscillator:
        """Rebuild from :meth:`to_dict`; gains are validated as in the constructor."""
        if not isinstance(d, dict):
            raise ValueError(f"d: expected a dict, got {type(d).__name__}")
        if "omega0" not in d:
            raise ValueError("omega0: missing field")
        unknown = set(d) - {"omega0", "state", *cls._GAINS}
        if unknown:
            raise ValueError(f"{sorted(unknown)[0]}: unknown field")
        osc = cls(d["omega0"], **{k: d[k] for k in cls._GAINS if k in d})
        st = d.get("state")
        if st is None:
            return osc
        if not isinstance(st, dict):
            raise ValueError(f"state: expected an object, got {type(st).__name__}")
        m, nc = osc.n_harmonics + 1, osc.n_channels

        def array(key: str, shape: tuple[int, ...], low: float | None) -> Array:
            try:
                arr = np.asarray(st.get(key), dtype=float)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"state.{key}: expected numbers") from exc
            if arr.shape != shape:
                raise ValueError(f"state.{key}: expected shape {shape}, got {arr.shape}")
            if not np.isfinite(arr).all() or (low is not None and (arr < low).any()):
                raise ValueError(
                    f"state.{key}: values must be finite" + ("" if low is None else " and >= 0")
                )
            return arr

        osc.state = OscillatorState(
            phase=check_number(st.get("phase"), "state.phase") % TWO_PI,
            omega=check_number(st.get("omega"), "state.omega", low=0.0, strict=True),
            alpha=array("alpha", (m, nc), None),
            beta=array("beta", (m, nc), None),
            mean=array("mean", (nc,), None),
            var=array("var", (nc,), 0.0),
            n_samples=check_int(st.get("n_samples", 0), "state.n_samples", 0),
        )
        return osc
