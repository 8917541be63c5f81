"""Online learning of a periodic skill while it is demonstrated, one sample at a time.

After Gams, Ijspeert, Schaal and Lenarcic, "On-line learning and modulation of periodic
movements with nonlinear dynamical systems", Autonomous Robots 27 (2009),
doi:10.1007/s10514-009-9118-y, extended to every manifold of the library (unit quaternions,
rotation matrices, SPD stiffness). The equations are in ``docs/method.md`` (section "Online
learning"); in short, for every sample ``Y_t`` of every channel at time ``t``:

1. *warm start*: until the period is known, samples are buffered; a short-window period
   estimate (the normalised difference function of :func:`rpdmp.period.coarse_period`) on
   the buffer gives the first frequency, so no good initial guess is needed. The buffer's last
   cycles then give the chart centres, a phase per sample and a least-squares model of the cycle;
2. *weights*: recursive least squares with a forgetting factor ``lambda_t = exp(-dt / tau_w)``
   of each channel's chart coordinates ``x_t = Log_C(Y_t)`` (the manifold's own tangent
   coordinates) on the periodic DMP's normalised von Mises basis ``Phi(phi_t)``; one
   covariance serves every channel seen in the same samples. The cycle is learned where the
   data are, not as a forcing term from second differences of noisy samples (which amplify the
   noise by ``1 / dt^2``);
3. *phase and frequency*: an adaptive frequency oscillator
   (:class:`rpdmp.oscillator.AdaptiveOscillator`, a Fourier series of several harmonics) whose
   phase detector is the sample's lag along the learned cycle, every channel weighted by its
   residual variance: ``d = sum e . x'(phi) / sigma^2 / sum |x'(phi)|^2 / sigma^2`` (rad);
4. *goal*: a running mean of the chart coordinates, ``g <- g + k_t (x_t - g)``, ``G = Exp_C(g)``,
   ``k_t = dt / tau_g`` (the Frechet mean to second order in the spread about ``C``).

A :class:`Skill` is made at any moment by sampling the learned cycle on a uniform phase grid
and inverting the DMP integrator on it exactly, as :meth:`rpdmp.Skill.fit` does with its mean
cycle.

Convergence is reported at every step (:class:`OnlineStatus`): the change of the period over
the last cycle and the last cycle's residual against the model before each update.
"""

from __future__ import annotations

import collections
import itertools
import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy.linalg.blas import dger

from ._checks import TWO_PI, check_int, check_number
from .dmp import DMPState, NotFittedError, PeriodicDMP, basis
from .manifolds import SO3, SPD, Euclidean, Manifold, UnitQuaternion
from .manifolds.base import Array
from .manifolds.spd import _eigh1
from .oscillator import AdaptiveOscillator
from .period import PeriodError, coarse_period, estimate_phase
from .rotations import matrix_from_quaternion, quaternion_from_matrix
from .skill import GRID_DT, MAX_GRID, MIN_GRID, ORIENTATIONS, Skill, SkillState

__all__ = ["Handover", "OnlineSkill", "OnlineStatus"]

logger = logging.getLogger(__name__)

CHANNELS = ("position", "orientation", "stiffness")
#: a period estimate counts when its normalised-difference score is at least this (1 = exact)
WARM_SCORE = 0.7
#: ... and the buffer holds at least this many of its periods
WARM_CYCLES = 2.0
#: the warm start's period estimate is tried every this many seconds of samples
WARM_EVERY_S = 0.25
#: the warm start models this many of the last periods of the buffer
WARM_WINDOW_CYCLES = 3.0
#: relative ridge of the warm start's least-squares model
WARM_RIDGE = 1e-6
#: seconds of samples the warm-start buffer keeps at most
WARM_BUFFER_S = 40.0
#: samples the period estimate looks at (the buffer is thinned to this many)
WARM_SAMPLES = 2000
#: a sample this long (in periods) after the previous one starts a new stretch: its phase is
#: found again on the learned cycle and nothing is learned from the step across the gap
GAP_PERIODS = 0.2
#: after a pause (see OnlineSkill.pause) the hand starts from rest: for this many periods the
#: phase follows it with the frequency held and nothing is learned
RESUME_PERIODS = 0.5
#: every this many (warm start) periods the period is estimated again on the last cycles' ...
RELOCK_EVERY = 2
#: ... and when the oscillator's is off it by more than this fraction, learning restarts there
RELOCK_TOLERANCE = 0.25
#: the frequency stays within this factor of the warm start's
OMEGA_BAND = 2.0
#: phase grid searched for the phase of the first sample after a pause
REACQUIRE_GRID = 256
#: initial covariance of the recursive least squares (features sum to 1)
RLS_P0 = 1e3
#: forgetting is suspended while the covariance's trace is above this (no excitation)
RLS_P_MAX = 1e5
#: unit tolerance of quaternion samples and orthogonality tolerance of rotation samples
UNIT_TOL = 1e-3
#: largest phase lag (rad) one sample may signal to the oscillator
MAX_LAG = 0.5
#: a channel's noise counts as at least this fraction of its size in the phase detector
LAG_NOISE_FLOOR = 0.005
#: the goal's running mean takes one step every this many samples (each step
#: weighs the time since the previous one)
GOAL_EVERY = 8
#: the oscillator's own Fourier series learns from every this many samples
SERIES_EVERY = 8
#: phase grid used to measure the learned cycle's size
SIZE_GRID = 64
#: the hand-over's offset from the learned cycle decays over at least this many periods ...
HANDOVER_DECAY_PERIODS = 0.1
#: ... and at most at this fraction of the cycle's largest speed (per channel)
HANDOVER_DECAY_SHARE = 0.5
#: the decay's step fits below this fraction of the cycle's largest step (a margin for the
#: difference between the learned cycle and the DMP's rollout of it)
HANDOVER_STEP_MARGIN = 0.98
#: the largest slope of the decay profile ``s(u) = 1 - u^3 (10 - 15 u + 6 u^2)``: 30/16
DECAY_SLOPE = 1.875
SQRT2 = math.sqrt(2.0)


@dataclass(slots=True)
class OnlineStatus:
    """How far an :class:`OnlineSkill` has converged, after one sample (a snapshot: the
    learner makes a new one at every sample).

    Attributes
    ----------
    time : s, time stamp of the last sample
    warm : True once the period is known (before, only the buffer fills)
    phase : rad in [0, 2 pi), the oscillator's phase (NaN before the warm start)
    omega : rad/s, the oscillator's frequency (NaN before the warm start)
    period : s, the oscillator's period ``2 pi / omega`` (it follows a wavering rate; NaN
        before the warm start)
    cycles : completed cycles since the warm start (phase wraps)
    cycle_periods : s, durations of the last completed cycles (newest last, at most 5)
    frequency_change : relative change of the period over the last cycle,
        ``|T_k - T_k-1| / T_k`` (NaN before two cycles)
    cycle_error : per channel, RMS over the last cycle of the sample against the model
        before its update, in chart units (m; rad of rotation; whitened units for SPD)
    cycle_error_relative : the same divided by the learned cycle's RMS size
    steady_cycles : how many of the last completed cycles in a row were steady (period change
        below ``steady_tolerance`` and relative error below ``steady_error``)
    n_samples : samples fed so far
    message : what the learner is doing, in words
    """

    time: float
    warm: bool
    phase: float
    omega: float
    period: float
    cycles: int
    cycle_periods: tuple[float, ...]
    frequency_change: float
    cycle_error: Mapping[str, float]
    cycle_error_relative: Mapping[str, float]
    steady_cycles: int
    n_samples: int
    message: str

    @property
    def steady(self) -> bool:
        """Steady for two cycles in a row: the skill is ready to take over."""
        return self.steady_cycles >= 2

    def describe(self, unit: str = "cycles") -> str:
        """In words, e.g. ``"3 cycles, 2.1 s each, steady"`` (``unit`` names the cycles)."""
        if not self.warm:
            return self.message
        each = self.cycle_periods[-1] if self.cycle_periods else self.period
        if self.steady:
            word = "steady"
        elif self.steady_cycles == 1:
            word = "settling"
        elif self.cycles < 2:
            word = "learning"
        else:
            word = "not steady yet"
        return f"{self.cycles} {unit}, {each:.1f} s each, {word}"

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON types (NaN stays NaN: callers serialising to JSON map it to null)."""
        return {
            "time": self.time,
            "warm": self.warm,
            "phase": self.phase,
            "omega": self.omega,
            "period_s": self.period,
            "cycles": self.cycles,
            "cycle_periods_s": list(self.cycle_periods),
            "frequency_change": self.frequency_change,
            "cycle_error": dict(self.cycle_error),
            "cycle_error_relative": dict(self.cycle_error_relative),
            "steady_cycles": self.steady_cycles,
            "steady": self.steady,
            "n_samples": self.n_samples,
            "message": self.message,
            "summary": self.describe(),
        }


@dataclass
class _Channel:
    """One channel's learned state: chart centre, goal, and its columns of the weights."""

    name: str
    manifold: Manifold
    dim: int
    cols: slice
    centre: Array = field(default_factory=lambda: np.zeros(0))
    centre_frame: Any = None
    goal: Array = field(default_factory=lambda: np.zeros(0))
    scale: float = 1.0
    noise: float = 1.0
    size: float = 0.0
    last_error: float = math.nan
    last_point: Array | None = None
    goal_n: int = 0
    #: "euclidean", "spd" or "other": picks the chart's fast path
    kind: str = "other"
    #: the running mean of the samples' chart coordinates (the goal is Exp_C of it)
    goal_x: Array = field(default_factory=lambda: np.zeros(0))


@dataclass
class _Group:
    """Channels that have been seen in the same samples share one RLS covariance."""

    names: tuple[str, ...]
    cols: slice | Array
    #: the covariance is ``scale * cov`` (forgetting scales it; see ``_rls``)
    cov: Array
    scale: float = 1.0

    def full(self) -> Array:
        return self.scale * self.cov


class OnlineSkill:
    """A periodic skill learned online, one sample at a time (see the module docstring).

    Parameters
    ----------
    n_basis, alpha_z, beta_z, width
        The periodic DMPs' parameters (as :class:`rpdmp.Skill`); ``n_basis`` is also the
        number of features of the online regression.
    orientation : ``"quaternion"`` (S^3) or ``"so3"``: the manifold of the orientation
        channel; samples may be either unit quaternions (4,) w, x, y, z or rotation matrices
    period_guess : s, the period assumed before the first estimate (only for the status and
        the oscillator's band; the warm start does not depend on it)
    n_harmonics : harmonics of the oscillator's Fourier series
    forgetting_cycles : ``tau_w`` in periods: the RLS forgets with time constant this many
        cycles (``lambda = exp(-dt / tau_w)``)
    goal_cycles : ``tau_g`` in periods: time constant of the goal's running mean
    phase_gain, frequency_gain, learning_rate : the oscillator's ``K_phi`` (1/s),
        ``K_omega`` (1/s^2) and ``eta`` (1/s), scaled by ``omega / (2 pi)`` at the warm start
        (the defaults are for a 1 s period)
    steady_tolerance : a cycle is steady when its duration differs from the previous one's by
        less than this fraction (a person's rate wavers by about 10 % from cycle to cycle) ...
    steady_error : ... and its RMS error against the model is below this fraction of the
        cycle's size

    Examples
    --------
    >>> from rpdmp.testing import realistic_recording
    >>> rec = realistic_recording(8, rest_s=0, approach_s=0, retreat_s=0, noise=0.02)
    >>> learner = OnlineSkill(period_guess=3.0)
    >>> for i, t in enumerate(rec.t):
    ...     status = learner.update(t, position=rec.position[i], orientation=rec.orientation[i])
    >>> bool(abs(status.period - rec.period) < 0.1 * rec.period)
    True
    >>> skill = learner.to_skill()   # a Skill: rollout, to_dict, Skill.from_dict
    """

    def __init__(
        self,
        *,
        n_basis: int = 30,
        alpha_z: float = 48.0,
        beta_z: float | None = None,
        width: float | None = None,
        orientation: str = "quaternion",
        period_guess: float = 1.0,
        n_harmonics: int = 6,
        forgetting_cycles: float = 3.0,
        goal_cycles: float = 3.0,
        phase_gain: float = 30.0,
        frequency_gain: float = 150.0,
        learning_rate: float = 3.0,
        steady_tolerance: float = 0.15,
        steady_error: float = 0.5,
    ) -> None:
        self._template = Skill(n_basis, alpha_z, beta_z, width=width, orientation=orientation)
        self.n_basis = self._template.n_basis
        self.alpha_z = self._template.alpha_z
        self.beta_z = self._template.beta_z
        self.width_param = width
        self.width = basis.default_width(self.n_basis) if width is None else float(width)
        if orientation not in ORIENTATIONS:  # Skill checked it; keeps mypy's narrowing
            raise ValueError(f"orientation: expected one of {list(ORIENTATIONS)}")
        self.orientation = orientation
        self.period_guess = check_number(period_guess, "period_guess", low=0.0, strict=True)
        self.n_harmonics = check_int(n_harmonics, "n_harmonics", 1)
        self.forgetting_cycles = check_number(
            forgetting_cycles, "forgetting_cycles", low=0.0, strict=True
        )
        self.goal_cycles = check_number(goal_cycles, "goal_cycles", low=0.0, strict=True)
        self.phase_gain = check_number(phase_gain, "phase_gain", low=0.0)
        self.frequency_gain = check_number(frequency_gain, "frequency_gain", low=0.0)
        self.learning_rate = check_number(learning_rate, "learning_rate", low=0.0)
        self.steady_tolerance = check_number(
            steady_tolerance, "steady_tolerance", low=0.0, strict=True
        )
        self.steady_error = check_number(steady_error, "steady_error", low=0.0, strict=True)
        # von Mises features as one small product: psi = exp(cos(phi) hc + sin(phi) hs - h)
        c = basis.centers(self.n_basis)
        self._hc = self.width * np.cos(c)
        self._hs = self.width * np.sin(c)
        self._h = self.width
        # the same as one complex product: w e^{i (c_j - phi)} = (hc + i hs) e^{-i phi}; its real
        # part is the exponent (before - w), its imaginary part the derivative's factor
        self._hz = self._hc + 1j * self._hs
        self._z = np.empty(self.n_basis, dtype=complex)  # buffers of one update
        self._fb = np.empty((2, self.n_basis))  # psi and d psi / d phi
        self._sums = np.empty(2)
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Forget everything learned (the parameters stay)."""
        self._channels: dict[str, _Channel] = {}
        self._groups: list[_Group] = []
        self._weights = np.zeros((self.n_basis, 0))
        self._osc: AdaptiveOscillator | None = None
        self._buffer: list[tuple[float, dict[str, Array]]] = []
        self._recent: collections.deque[tuple[float, dict[str, Array]]] = collections.deque()
        self._warm_period = math.nan
        self._next_check = math.inf
        self._next_try = -math.inf
        self._t_prev = -math.inf
        self._n = 0
        self._cycles = 0
        self._wraps: list[float] = []
        self._periods: list[float] = []
        self._steady = 0
        self._freq_change = math.nan
        self._last_q: tuple[float, float, float, float] | None = None
        self._x = np.zeros(0)
        self._err2 = np.zeros(0)
        self._err_n = np.zeros(0)
        self._err_n_all = 0
        self._inv_scale = np.zeros(0)
        self._lag_weight = np.zeros(0)
        self._errors_cache: tuple[dict[str, float], dict[str, float]] | None = None
        self._goal_dt = 0.0
        self._goal_k = 0
        self._series_dt = 0.0
        self._series_k = 0
        self._rls_n = 0
        self._windup = False
        self._resume = False  # the next sample starts a new stretch (see pause)
        self._grace_until = -math.inf  # until then the hand gets going again (see pause)
        self._status = self._make_status("collecting samples to estimate the period")

    @property
    def warm(self) -> bool:
        """True once the period has been estimated and the online learning runs."""
        return self._osc is not None

    @property
    def status(self) -> OnlineStatus:
        """The status after the last sample."""
        return self._status

    @property
    def channel_names(self) -> list[str]:
        return list(self._channels)

    @property
    def phase(self) -> float:
        """The current phase (rad); NaN before the warm start."""
        return math.nan if self._osc is None else self._osc.state.phase

    @property
    def omega(self) -> float:
        """The current frequency (rad/s); NaN before the warm start."""
        return math.nan if self._osc is None else self._osc.state.omega

    @property
    def period(self) -> float:
        """The learned period (s); see :attr:`OnlineStatus.period`."""
        return self._status.period

    def goal(self, name: str) -> Array:
        """The goal of channel ``name``: ``Exp_C`` of the running mean of its chart coordinates
        (a point of its manifold; see ``docs/method.md``)."""
        ch = self._require_channel(name)
        return self._goal(ch)

    def _goal(self, ch: _Channel) -> Array:
        return np.asarray(ch.manifold.exp_coords(ch.goal_x, ch.centre))

    def set_phase(self, phase: float, *, t: float | None = None) -> None:
        """Move the oscillator to ``phase`` (rad), e.g. where a robot left the cycle after
        running the skill; learning goes on from there. ``t`` (s) is the time of that phase:
        the next sample then steps from it (no pause is seen in between)."""
        self._require_warm()
        assert self._osc is not None
        self._osc.state.phase = check_number(phase, "phase") % TWO_PI
        if t is not None:
            tt = check_number(t, "t")
            if tt < self._t_prev:
                raise ValueError(f"t: {tt!r} is before the last sample's {self._t_prev!r}")
            self._t_prev = tt
            self._wraps = []  # the cycle in progress was not seen whole: do not time it

    def pause(self, period: float | None = None) -> None:
        """The motion has stopped (the person holds the hand still, say) and samples will not
        be fed until it moves again: the frequency goes back to ``period`` (s; the caller's
        period from before the hand slowed down, by default the mean of the last two whole
        cycles), since a hand slowing to a stop drags the oscillator's frequency down with
        it, and the next sample starts a new stretch, its phase found again on the learned
        cycle as after a gap. Nothing happens before the period is found."""
        if self._osc is None:
            return
        if period is not None:
            per = check_number(period, "period", low=0.0, strict=True)
            self._osc.state.omega = TWO_PI / per
        elif len(self._periods) >= 2:
            self._osc.state.omega = TWO_PI / (0.5 * (self._periods[-1] + self._periods[-2]))
        self._resume = True
        self._wraps = []  # the cycle in progress was not seen whole: do not time it
        self._status = self._make_status("the motion stopped: waiting for it to resume")

    # ------------------------------------------------------------------ input
    def _check_sample(self, name: str, value: ArrayLike) -> Array:
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{name}: expected an array of numbers") from exc
        shape = arr.shape
        if name == "position":
            if shape != (3,):
                raise ValueError(f"position: expected shape (3,), got {shape}")
            a, b, c = arr.tolist()  # scalar checks: cheaper than reductions of tiny arrays
            if not math.isfinite(a + b + c):  # NaN and inf propagate
                raise ValueError(f"{name}: contains NaN or infinite values")
            return arr
        if name == "orientation":
            if shape == (4,):
                w, x, y, z = arr.tolist()
                n = math.sqrt(w * w + x * x + y * y + z * z)
                if not math.isfinite(n):
                    raise ValueError(f"{name}: contains NaN or infinite values")
                if abs(n - 1.0) > UNIT_TOL:
                    raise ValueError(
                        f"orientation: quaternion is not unit (| |q| - 1 | = {abs(n - 1):.3g} "
                        f"> {UNIT_TOL:g})"
                    )
                if self.orientation == "so3":
                    return np.asarray(matrix_from_quaternion(arr / n))
                last = self._last_q
                if last is not None and w * last[0] + x * last[1] + y * last[2] + z * last[3] < 0:
                    n = -n  # q and -q are one rotation: keep the samples continuous on S^3
                w, x, y, z = w / n, x / n, y / n, z / n
                self._last_q = (w, x, y, z)
                return np.array((w, x, y, z))
        fast = name == "stiffness" and shape == (3, 3)  # checked in Python floats below
        if not fast and not math.isfinite(float(arr.sum())):  # NaN and inf propagate
            raise ValueError(f"{name}: contains NaN or infinite values")
        if name == "orientation":
            if arr.shape == (3, 3):
                dev = float(np.abs(arr.T @ arr - np.eye(3)).max())
                if dev > UNIT_TOL or np.linalg.det(arr) <= 0.0:
                    raise ValueError(
                        f"orientation: not a rotation matrix (max |R^T R - I| = {dev:.3g})"
                    )
                if self.orientation == "so3":
                    return arr
                return self._check_sample("orientation", quaternion_from_matrix(arr))
            raise ValueError(
                f"orientation: expected a unit quaternion (4,) w, x, y, z or a rotation "
                f"matrix (3, 3), got shape {arr.shape}"
            )
        if arr.ndim != 2 or arr.shape[0] != arr.shape[1] or arr.shape[0] not in (2, 3):
            raise ValueError(f"stiffness: expected shape (3, 3) or (2, 2), got {arr.shape}")
        if shape == (3, 3):
            (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = arr.tolist()
            size = max(abs(a00), abs(a01), abs(a02), abs(a10), abs(a11), abs(a12))
            size = max(size, abs(a20), abs(a21), abs(a22), 1e-300)
            if not math.isfinite(a00 + a01 + a02 + a10 + a11 + a12 + a20 + a21 + a22):
                raise ValueError(f"{name}: contains NaN or infinite values")
            if max(abs(a01 - a10), abs(a02 - a20), abs(a12 - a21)) > 1e-6 * size:
                raise ValueError("stiffness: matrix is not symmetric")
            if a01 == a10 and a02 == a20 and a12 == a21:
                return arr
            return 0.5 * (arr + arr.T)
        size = float(np.abs(arr).max())
        if float(np.abs(arr - arr.T).max()) > 1e-6 * max(size, 1e-300):
            raise ValueError("stiffness: matrix is not symmetric")
        return 0.5 * (arr + arr.T)

    def update(
        self,
        t: float,
        *,
        position: ArrayLike | None = None,
        orientation: ArrayLike | None = None,
        stiffness: ArrayLike | None = None,
    ) -> OnlineStatus:
        """Feed one sample taken at time ``t`` (s, increasing); returns the status.

        Parameters
        ----------
        t : s, later than the previous sample's
        position : (3,) m
        orientation : (4,) unit quaternion w, x, y, z, or (3, 3) rotation matrix
        stiffness : (m, m) SPD matrix, m = 3 or 2, N/m

        Any subset of the channels may be given; the channels are those of the samples before
        the warm start (a channel first seen later is refused).
        """
        tt = check_number(t, "t")
        if not tt > self._t_prev:
            raise ValueError(f"t: {tt!r} is not after the previous sample's {self._t_prev!r}")
        given = {
            name: value
            for name, value in (
                ("position", position),
                ("orientation", orientation),
                ("stiffness", stiffness),
            )
            if value is not None
        }
        if not given:
            raise ValueError("channels: give at least one of position, orientation, stiffness")
        sample = {name: self._check_sample(name, v) for name, v in given.items()}
        if self._osc is None:
            self._collect(tt, sample)
        else:
            unknown = [n for n in sample if n not in self._channels]
            if unknown:
                raise ValueError(
                    f"{unknown[0]}: this channel was not in the samples before the period was "
                    f"found (the learner's channels are {list(self._channels)})"
                )
            self._learn(tt, sample)
        self._t_prev = tt
        self._n += 1
        return self._status

    # ------------------------------------------------------------------ warm start
    def _collect(self, t: float, sample: dict[str, Array]) -> None:
        for name, value in sample.items():
            if name not in self._channels:
                self._add_channel(name, value)
            if name == "stiffness" and value.shape != self._channels[name].manifold.point_shape:
                raise ValueError(
                    f"stiffness: expected shape {self._channels[name].manifold.point_shape} like "
                    f"the first samples, got {value.shape}"
                )
        self._buffer.append((t, sample))
        t0 = self._buffer[0][0]
        while t - self._buffer[0][0] > WARM_BUFFER_S:
            self._buffer.pop(0)
        self._status = self._make_status(
            f"collecting samples to estimate the period ({t - t0:.1f} s so far)"
        )
        if t < self._next_try or len(self._buffer) < 16:
            return
        self._next_try = t + WARM_EVERY_S
        period = self._estimate_period()
        if period is not None:
            self._warm_start(period)

    def _add_channel(self, name: str, value: Array) -> None:
        m: Manifold
        if name == "position":
            m = Euclidean(3)
        elif name == "orientation":
            m = UnitQuaternion() if self.orientation == "quaternion" else SO3()
        else:
            m = SPD(value.shape[0])
            m.check_point(value, "stiffness")
        start = self._weights.shape[1]
        kind = "euclidean" if name == "position" else "spd" if name == "stiffness" else "other"
        self._channels[name] = _Channel(name, m, m.dim, slice(start, start + m.dim), kind=kind)
        self._weights = np.zeros((self.n_basis, start + m.dim))

    def _buffer_coords(self, names: list[str]) -> tuple[Array, Array] | None:
        """Times and chart coordinates (at each channel's first buffered point) of the buffered
        samples that carry every channel in ``names``."""
        rows = [(t, s) for t, s in self._buffer if all(n in s for n in names)]
        if len(rows) < 16:
            return None
        t = np.array([r[0] for r in rows])
        cols = []
        for name in names:
            m = self._channels[name].manifold
            pts = np.stack([r[1][name] for r in rows])
            pts = m.make_continuous(pts)
            cols.append(m.log_coords(pts, pts[len(pts) // 2]))
        return t, np.concatenate(cols, axis=1)

    def _estimate_period(self) -> float | None:
        names = [n for n in self._channels if n != "stiffness"] or list(self._channels)
        data = self._buffer_coords(names)
        if data is None:
            return None
        t, x = data
        step = max(1, len(t) // WARM_SAMPLES)
        t, x = t[::step], x[::step]
        try:
            period, score = coarse_period(t, x)
            if score < WARM_SCORE or t[-1] - t[0] < WARM_CYCLES * period:
                return None
            # confirm on the last cycles only (the buffer may start with a rest or approach)
            keep = t >= t[-1] - 2.5 * period
            if np.count_nonzero(keep) >= 16:
                again, score2 = coarse_period(t[keep], x[keep])
                if score2 < WARM_SCORE or abs(again - period) > 0.1 * period:
                    return None
                period = again
        except (PeriodError, ValueError, np.linalg.LinAlgError):
            return None
        return float(period)

    def _warm_start(self, period: float) -> None:
        """Start the online learning from the buffer's last cycles: their phase (estimated on
        the whole window at once), chart centres, scales and a least-squares model."""
        t_end = self._buffer[-1][0]
        window = [(t, s) for t, s in self._buffer if t >= t_end - WARM_WINDOW_CYCLES * period]
        names = [n for n in self._channels if n != "stiffness"] or list(self._channels)
        rows = [(t, s) for t, s in window if all(n in s for n in names)]
        tw = np.array([r[0] for r in rows])
        for name, ch in self._channels.items():
            pts = ch.manifold.make_continuous(np.stack([s[name] for _, s in window if name in s]))
            ch.centre = ch.manifold.mean(pts, tol=1e-8)
            ch.centre_frame = ch.manifold.frame1(ch.centre)
            ch.goal_x = np.zeros(ch.dim)
            ch.goal_n = 0
            x = ch.manifold.log_coords(pts, ch.centre)
            ch.scale = max(float(np.sqrt(np.mean(np.sum(x * x, axis=1)))), 1e-9)
        xw = np.concatenate(
            [
                self._channels[n].manifold.log_coords(
                    self._channels[n].manifold.make_continuous(np.stack([r[1][n] for r in rows])),
                    self._channels[n].centre,
                )
                / self._channels[n].scale
                for n in names
            ],
            axis=1,
        )
        try:
            est = estimate_phase(tw, xw)
        except (PeriodError, ValueError, np.linalg.LinAlgError):
            return  # try again with more samples
        theta = est.phase - est.phase[-1]  # 0 at the last sample (rad, unwrapped)
        # frequency at the end of the window: the phase's slope over its last half cycle
        tail = tw >= t_end - 0.5 * est.period
        omega0 = TWO_PI / est.period
        if np.count_nonzero(tail) >= 4:
            slope = float(np.polyfit(tw[tail], theta[tail], 1)[0])
            if 0.5 * omega0 < slope < 2.0 * omega0:
                omega0 = slope
        # the least-squares model of the window (newer samples weigh more, as the RLS forgets)
        d = sum(ch.dim for ch in self._channels.values())
        self._weights = np.zeros((self.n_basis, d), order="F")  # updated in place by BLAS
        self._groups = []
        centres = basis.centers(self.n_basis)
        for name, ch in self._channels.items():
            ts = np.array([t for t, s in window if name in s])
            ys = ch.manifold.make_continuous(np.stack([s[name] for _, s in window if name in s]))
            ph = np.interp(ts, tw, theta) % TWO_PI
            feats = basis.features(ph, centres, self.width)
            w = np.exp(-(t_end - ts) / (self.forgetting_cycles * est.period))
            a = feats.T @ (feats * w[:, None])
            a[np.diag_indices_from(a)] += WARM_RIDGE * float(np.trace(a)) / self.n_basis
            xs = ch.manifold.log_coords(ys, ch.centre)
            self._weights[:, ch.cols] = np.linalg.solve(a, feats.T @ (w[:, None] * xs))
            res = xs - feats @ self._weights[:, ch.cols]
            ch.noise = float(np.sqrt(np.mean(np.sum(res * res, axis=1))))
            self._groups.append(_Group((name,), ch.cols, np.asfortranarray(np.linalg.inv(a))))
        if len(self._groups) > 1 and all(
            len([1 for _, s in window if n in s]) == len(window) for n in self._channels
        ):
            # every channel in every sample: one covariance serves them all
            self._groups = [_Group(tuple(self._channels), slice(0, d), self._groups[0].cov)]
        # The window's phase is least reliable at its end (the band-pass phase): the current
        # phase is the one at which the model fits the last tenth of a cycle best
        phase0 = self._fit_end_phase(window, t_end, omega0)
        speed = omega0 / TWO_PI  # gains are given for a 1 s period
        self._osc = AdaptiveOscillator(
            omega0,
            phase_gain=self.phase_gain * speed,
            frequency_gain=self.frequency_gain * speed * speed,
            learning_rate=self.learning_rate * speed,
            n_harmonics=self.n_harmonics,
            n_channels=d,
            tau=2.0 * est.period,
            omega_min=omega0 / OMEGA_BAND,
            omega_max=omega0 * OMEGA_BAND,
            phase0=phase0,
        )
        self._x = np.zeros(d)
        self._err2 = np.zeros(d)
        self._err_n = np.zeros(d)
        self._err_n_all = 0
        self._inv_scale = np.concatenate(
            [np.full(ch.dim, 1.0 / ch.scale) for ch in self._channels.values()]
        )
        self._set_lag_weight()
        # the cycles of the window already count: their wraps (phase 0 at the last sample)
        shifted = theta + phase0  # the oscillator's phase over the window
        k_lo = math.ceil(float(shifted[0]) / TWO_PI)
        k_hi = math.floor(float(shifted[-1]) / TWO_PI)
        wraps = [float(np.interp(k * TWO_PI, shifted, tw)) for k in range(k_lo, k_hi + 1)]
        self._wraps = wraps[-2:]
        self._periods = [b - a for a, b in itertools.pairwise(wraps)][-5:]
        self._cycles = len(wraps)
        self._steady = 0
        self._errors_cache = None
        self._buffer = []
        self._recent = collections.deque(window)
        self._warm_period = est.period
        self._next_check = t_end + RELOCK_EVERY * est.period
        self._status = self._make_status("period found: learning online")
        logger.debug("online skill: warm start at period %.4g s", est.period)

    def _fit_end_phase(
        self, window: list[tuple[float, dict[str, Array]]], t_end: float, omega: float
    ) -> float:
        """The phase at ``t_end`` at which the model best fits the window's last samples."""
        recent = [(t, s) for t, s in window if t >= t_end - 0.1 * TWO_PI / omega]
        grid = TWO_PI * np.arange(REACQUIRE_GRID) / REACQUIRE_GRID
        centres = basis.centers(self.n_basis)
        cost = np.zeros(REACQUIRE_GRID)
        pose = any(n != "stiffness" for n in self._channels)
        for name, ch in self._channels.items():
            rows = [(t, s[name]) for t, s in recent if name in s]
            if not rows or (pose and name == "stiffness"):
                continue
            ts = np.array([r[0] for r in rows])
            xs = ch.manifold.log_coords(
                ch.manifold.make_continuous(np.stack([r[1] for r in rows])), ch.centre
            )
            # phases of the recent samples for each candidate end phase: [grid, samples]
            ph = grid[:, None] - omega * (t_end - ts)[None, :]
            model = basis.features(ph, centres, self.width) @ self._weights[:, ch.cols]
            noise = max(ch.noise, LAG_NOISE_FLOOR * ch.scale)
            cost += np.sum((model - xs[None]) ** 2, axis=(1, 2)) / (noise * noise * len(ts))
        return float(grid[int(np.argmin(cost))])

    # ------------------------------------------------------------------ one online step
    def _features(self, phase: float) -> Array:
        psi = np.exp(math.cos(phase) * self._hc + math.sin(phase) * self._hs - self._h)
        return psi / float(psi.sum())

    def _chart(self, ch: _Channel, point: Array) -> Any:
        """Chart coordinates of ``point`` at the channel's centre (an array or a tuple)."""
        kind = ch.kind
        if kind == "euclidean":
            return point - ch.centre
        if kind == "spd":
            ihalf = ch.centre_frame[1]
            lam, vec = _eigh1(np.dot(np.dot(ihalf, point), ihalf))
            if lam[0] <= 0.0:
                raise ValueError(
                    f"stiffness: matrix is not positive definite (eigenvalue {lam[0]:.3g})"
                )
            if lam.size == 3:
                # Mandel coordinates of V log(L) V^T in Python floats (no small arrays)
                l0, l1, l2 = lam.tolist()
                (a0, a1, a2), (b0, b1, b2), (c0, c1, c2) = vec.tolist()
                g0, g1, g2 = math.log(l0), math.log(l1), math.log(l2)
                return (
                    a0 * a0 * g0 + a1 * a1 * g1 + a2 * a2 * g2,
                    b0 * b0 * g0 + b1 * b1 * g1 + b2 * b2 * g2,
                    c0 * c0 * g0 + c1 * c1 * g1 + c2 * c2 * g2,
                    SQRT2 * (a0 * b0 * g0 + a1 * b1 * g1 + a2 * b2 * g2),
                    SQRT2 * (a0 * c0 * g0 + a1 * c1 * g1 + a2 * c2 * g2),
                    SQRT2 * (b0 * c0 * g0 + b1 * c1 * g1 + b2 * c2 * g2),
                )
            return ch.manifold.mandel((vec * np.log(lam)) @ vec.T)  # type: ignore[attr-defined]
        return ch.manifold.log1(point, ch.centre, ch.centre_frame)

    def _learn(self, t: float, sample: dict[str, Array]) -> None:
        osc = self._osc
        assert osc is not None
        st = osc.state
        dt = t - self._t_prev if math.isfinite(self._t_prev) else 0.0
        period = TWO_PI / st.omega
        phase_before = st.phase
        gap = dt > GAP_PERIODS * period or self._resume
        if self._resume:
            self._grace_until = t + RESUME_PERIODS * period
        self._resume = False
        grace = t < self._grace_until
        x = self._x
        for name, value in sample.items():
            x[self._channels[name].cols] = self._chart(self._channels[name], value)
        if gap:
            # a pause: the motion may resume anywhere on its cycle; the phase is found again
            # as the learned cycle's point nearest this sample, and the step is not learned
            st.phase = self._nearest_phase(x, sample)
            dt = 0.0
        # features at the phase the oscillator predicts for this sample; the model's residual
        # there and its slope along the cycle give the sample's phase lag
        phase_pred = (st.phase + dt * st.omega) % TWO_PI
        c, s = math.cos(phase_pred), math.sin(phase_pred)
        z = np.multiply(self._hz, complex(c, -s), out=self._z)
        fb = self._fb
        psi = fb[0]
        np.subtract(z.real, self._h, out=psi)
        np.exp(psi, out=psi)
        np.multiply(psi, z.imag, out=fb[1])  # d psi / d phi = psi w sin(c_j - phi)
        both = np.dot(fb, self._weights)  # [psi; dpsi] @ W
        total, dsum = fb.sum(axis=1, out=self._sums).tolist()
        feats = psi / total
        pred = both[0] / total
        err = x - pred
        complete = len(sample) == len(self._channels)
        if complete:
            self._err2 += err * err
            self._err_n_all += 1
        else:
            for name, ch in self._channels.items():
                if name not in sample:
                    err[ch.cols] = 0.0
                else:
                    self._err_n[ch.cols] += 1.0
            self._err2 += err * err
        if dt > 0.0:
            # slope of the learned cycle: d/dphi of (psi / sum psi) @ W
            slope = (both[1] - pred * dsum) / total
            ws = slope * self._lag_weight
            den = float(np.dot(ws, slope)) if complete else float(ws @ (slope * (err != 0.0)))
            lag = max(-MAX_LAG, min(MAX_LAG, float(np.dot(ws, err)) / den)) if den > 0.0 else None
            self._series_dt += dt
            self._series_k += 1
            if lag is None or self._series_k >= SERIES_EVERY:
                # the oscillator's Fourier series of every channel's chart coordinates at unit
                # size (a channel missing from this sample is fed the series' own prediction),
                # fed every few samples: the phase runs on the learned cycle's lag meanwhile
                if complete:
                    osc_in = x * self._inv_scale
                else:
                    osc_in = osc.predict()
                    for name in sample:
                        cols = self._channels[name].cols
                        osc_in[cols] = x[cols] * self._inv_scale[cols]
                h, self._series_dt, self._series_k = self._series_dt, 0.0, 0
                phase_now, omega_now = st.phase, st.omega
                osc.advance(osc_in, h, detector=0.0 if lag is None else lag)
                # the series step covered h; the phase and frequency advance by dt only
                st.phase, st.omega = phase_now, omega_now
            omega_now = st.omega
            osc.advance_phase(dt, 0.0 if lag is None else lag)
            if grace:
                st.omega = omega_now

        phase = st.phase
        lam = math.exp(-dt / (self.forgetting_cycles * period)) if dt > 0.0 else 1.0
        if not grace:
            self._rls(feats, err, sample, lam)
        if dt > 0.0 and not grace:
            self._goal_dt += dt
            self._goal_k += 1
            if self._goal_k >= GOAL_EVERY:
                k = self._goal_dt / (self.goal_cycles * period)
                for name in sample:
                    self._update_goal(self._channels[name], x, k)
                self._goal_dt, self._goal_k = 0.0, 0
        if dt > 0.0 and not gap and phase < phase_before - math.pi:
            # the phase wrapped: a cycle is complete (the wrap time interpolated)
            back = phase / st.omega if st.omega > 0 else 0.0
            self._end_cycle(t - min(back, dt))
        self._recent.append((t, sample))
        while self._recent and t - self._recent[0][0] > WARM_WINDOW_CYCLES * period:
            self._recent.popleft()
        if t >= self._next_check:
            self._next_check = t + RELOCK_EVERY * self._warm_period
            self._check_lock()
        self._status = self._make_status("learning online")

    def _nearest_phase(self, x: Array, sample: Mapping[str, Any]) -> float:
        grid = TWO_PI * np.arange(REACQUIRE_GRID) / REACQUIRE_GRID
        model = basis.features(grid, basis.centers(self.n_basis), self.width) @ self._weights
        mask = np.zeros(x.size)
        for name in sample:
            mask[self._channels[name].cols] = 1.0
        cost = ((model - x) ** 2) @ (self._lag_weight * mask)
        return float(grid[int(np.argmin(cost))])

    def _rls(self, feats: Array, err: Array, present: Mapping[str, Any], lam: float) -> None:
        if len(self._groups) > 1 or len(present) < len(self._channels):
            for g in list(self._groups):
                inside = tuple(n for n in g.names if n in present)
                if inside and inside != g.names:
                    # channels seen apart from now on: split the covariance
                    self._split(g, inside)
        for g in self._groups:
            if g.names[0] not in present:
                continue
            # P = scale * cov; the update P <- (P - P f f^T P / (lam + f^T P f)) / lam is a
            # symmetric rank-one update of cov in place and a division of the scalar scale
            cf = np.dot(g.cov, feats)
            sc = g.scale
            den = lam + sc * float(np.dot(feats, cf))
            cols = g.cols
            if isinstance(cols, slice) and cols == slice(0, self._weights.shape[1]):
                self._weights = dger(sc / den, cf, err, a=self._weights, overwrite_a=True)
            else:
                self._weights[:, cols] += (sc / den) * cf[:, None] * err[cols]
            g.cov = dger(-sc / den, cf, cf, a=g.cov, overwrite_a=True)
            self._rls_n += 1
            if lam < 1.0:
                # forgetting is suspended while a part of the cycle goes unvisited (a pause)
                if self._rls_n % 64 == 0:
                    self._windup = sc * float(np.trace(g.cov)) > RLS_P_MAX
                if not self._windup:
                    g.scale = sc / lam
            if g.scale > 1e6 or g.scale < 1e-6:
                g.cov = np.asfortranarray(g.full())  # fold the scale back in
                g.scale = 1.0

    def _split(self, g: _Group, inside: tuple[str, ...]) -> None:
        outside = tuple(n for n in g.names if n not in inside)
        self._groups.remove(g)
        for names in (inside, outside):
            cols = np.concatenate(
                [
                    np.arange(self._channels[n].cols.start, self._channels[n].cols.stop)
                    for n in names
                ]
            )
            self._groups.append(_Group(names, cols, np.asfortranarray(g.full())))

    def _update_goal(self, ch: _Channel, x: Array, k: float) -> None:
        """One step of the running mean of the chart coordinates ``x[ch.cols]`` (the goal is
        its point ``Exp_C``: the Frechet mean to second order in the spread about the centre
        C, the warm start's Frechet mean; no manifold operation per sample)."""
        ch.goal_n += 1
        step = max(k, 1.0 / ch.goal_n)
        g = ch.goal_x
        g += step * (x[ch.cols] - g)

    def _set_lag_weight(self) -> None:
        """Weights of the channels in the phase detector: the inverse of each channel's
        residual variance (its noise about the learned cycle), floored at a fraction of its
        size so that no channel is trusted beyond its resolution."""
        parts = []
        pose = any(n != "stiffness" for n in self._channels)
        for name, ch in self._channels.items():
            noise = max(ch.noise, LAG_NOISE_FLOOR * ch.scale)
            # a stiffness profile repeats twice per cycle on many tasks (a stiff axis turning
            # with the hand): with a pose, the pose alone tells the phase
            use = not (pose and name == "stiffness")
            parts.append(np.full(ch.dim, 1.0 / (noise * noise) if use else 0.0))
        self._lag_weight = np.concatenate(parts)

    def _check_lock(self) -> bool:
        """Re-estimate the period on the last cycles' samples; when the oscillator has slid
        away from it (locked to a sub-harmonic, say), start again from them. True if so."""
        assert self._osc is not None
        self._buffer = list(self._recent)
        found = self._estimate_period()
        # the oscillator's period over its last cycles (their durations): its frequency also
        # swings within a cycle (a person's stroke is faster in one part than in another),
        # which is no sign of a wrong lock
        if len(self._periods) >= 2:
            osc_period = 0.5 * (self._periods[-1] + self._periods[-2])
        else:
            osc_period = TWO_PI / self._osc.state.omega
        if found is None or abs(osc_period - found) <= RELOCK_TOLERANCE * found:
            self._buffer = []
            return False
        logger.info(
            "online skill: period %.3g s is off the window's %.3g s: restarting", osc_period, found
        )
        cycles = self._cycles
        self._warm_start(found)
        self._buffer = []
        self._cycles = max(self._cycles, cycles)
        return True

    def _end_cycle(self, t_wrap: float) -> None:
        self._wraps.append(t_wrap)
        if len(self._wraps) >= 2:
            self._periods.append(self._wraps[-1] - self._wraps[-2])
            del self._periods[:-5]
        del self._wraps[:-2]
        self._cycles += 1
        grid = TWO_PI * np.arange(SIZE_GRID) / SIZE_GRID
        feats = basis.features(grid, basis.centers(self.n_basis), self.width)
        steady = True
        for ch in self._channels.values():
            x = feats @ self._weights[:, ch.cols]
            ch.size = float(np.sqrt(np.mean(np.sum((x - x.mean(axis=0)) ** 2, axis=1))))
            n = float(self._err_n[ch.cols.start]) + self._err_n_all
            ch.last_error = math.sqrt(float(self._err2[ch.cols].sum()) / n) if n else math.nan
            if math.isfinite(ch.last_error):
                ch.noise = ch.last_error
            rel = ch.last_error / max(ch.size, 1e-12)
            steady = steady and rel < self.steady_error
        if len(self._periods) >= 2:
            a, b = self._periods[-2], self._periods[-1]
            self._freq_change = abs(b - a) / b
            steady = steady and self._freq_change < self.steady_tolerance
        else:
            self._freq_change = math.nan
            steady = False
        self._steady = self._steady + 1 if steady else 0
        self._err2[:] = 0.0
        self._err_n[:] = 0.0
        self._err_n_all = 0
        self._errors_cache = None
        self._set_lag_weight()

    # ------------------------------------------------------------------ status
    def _make_status(self, message: str) -> OnlineStatus:
        osc = self._osc
        if osc is None:
            nan = math.nan
            return OnlineStatus(
                self._t_prev if math.isfinite(self._t_prev) else nan,
                False,
                nan,
                nan,
                nan,
                0,
                (),
                nan,
                {},
                {},
                0,
                self._n,
                message,
            )
        period = TWO_PI / osc.state.omega
        if self._errors_cache is None:  # rebuilt once per cycle, shared by the statuses
            self._errors_cache = (
                {n: ch.last_error for n, ch in self._channels.items()},
                {
                    n: (ch.last_error / ch.size if ch.size > 0 else math.nan)
                    for n, ch in self._channels.items()
                },
            )
        err, rel = self._errors_cache
        return OnlineStatus(
            self._t_prev,
            True,
            osc.state.phase,
            osc.state.omega,
            period,
            self._cycles,
            tuple(self._periods),
            self._freq_change,
            err,
            rel,
            self._steady,
            self._n,
            message,
        )

    # ------------------------------------------------------------------ the learned skill
    def _require_warm(self) -> None:
        if self._osc is None:
            raise NotFittedError(
                "model: the online skill has no period yet; feed it at least two cycles"
            )

    def _require_channel(self, name: str) -> _Channel:
        self._require_warm()
        if name not in self._channels:
            raise ValueError(f"name: no channel {name!r}; the channels are {list(self._channels)}")
        return self._channels[name]

    def skill_period(self) -> float:
        """The period (s) :meth:`to_skill` uses: the mean of the last two cycles' durations
        (steadier than the oscillator's, which follows the wavering rate), else ``period``."""
        self._require_warm()
        if len(self._periods) >= 2:
            return 0.5 * (self._periods[-1] + self._periods[-2])
        return self.period

    def _grid(self) -> tuple[int, float, Array]:
        period = self.skill_period()
        n = int(np.clip(round(period / GRID_DT), MIN_GRID, MAX_GRID))
        n = max(n, 2 * self.n_basis)
        return n, period, TWO_PI * np.arange(n) / n

    def cycle(self, phase: ArrayLike) -> dict[str, Array]:
        """The learned cycle at ``phase`` (rad, any shape): channel -> points ``[..., *point]``
        (orientation as the learner's manifold: quaternions or rotation matrices)."""
        self._require_warm()
        ph = np.asarray(phase, dtype=float)
        feats = basis.features(ph, basis.centers(self.n_basis), self.width)
        out = {}
        for name, ch in self._channels.items():
            out[name] = ch.manifold.exp_coords(feats @ self._weights[:, ch.cols], ch.centre)
        return out

    def to_skill(self) -> Skill:
        """The skill learned so far: a :class:`rpdmp.Skill` whose ``to_dict()`` has the layout
        of a batch fit (``Skill.from_dict`` runs it); its phase 0 is the oscillator's."""
        self._require_warm()
        n, period, grid = self._grid()
        dt = period / n
        points = self.cycle(grid)
        skill = Skill(
            self.n_basis,
            self.alpha_z,
            self.beta_z,
            width=self.width_param,
            orientation=self.orientation,
        )
        channels = {}
        for name, ch in self._channels.items():
            channels[name] = PeriodicDMP(
                ch.manifold, self.n_basis, self.alpha_z, self.beta_z, width=self.width_param
            ).fit(points[name], dt, goal=self._goal(ch), name=name)
        skill.channels_ = channels
        skill.period_ = float(period)
        skill.omega_ = float(next(iter(channels.values())).omega_)
        skill.n_cycles_ = max(1, self._cycles)
        skill.dt_ = dt
        skill.cycle_ = points
        status = self._status
        skill.fit_report_ = {
            "period_s": skill.period_,
            "n_cycles": skill.n_cycles_,
            "period_given": False,
            "period_source": "online",
            "period_verified": status.steady,
            "samples_used": self._n,
            "samples_per_cycle": n,
            "online": _json_safe(status.to_dict()),
            "warnings": [] if status.steady else [f"the online learning is {status.describe()}"],
        }
        return skill

    def start_state(
        self,
        skill: Skill,
        *,
        position: ArrayLike | None = None,
        orientation: ArrayLike | None = None,
        stiffness: ArrayLike | None = None,
    ) -> SkillState:
        """A state of ``skill`` (from :meth:`to_skill`) at the current phase, starting at the
        given points (where the hand is: no jump) with the learned cycle's velocity there.

        A channel not given starts on the learned cycle at the current phase.
        """
        self._require_warm()
        n, _, _ = self._grid()
        phase = self.phase
        delta = TWO_PI / n
        here = self.cycle(np.array([phase - delta, phase]))
        given = {"position": position, "orientation": orientation, "stiffness": stiffness}
        states: dict[str, DMPState] = {}
        for name, dmp in skill.channels_.items():
            m = dmp.manifold
            prev, cur = here[name][0], here[name][1]
            z = m.log_coords(cur, prev) / delta  # the incoming velocity, as the fit has it
            value = given.get(name)
            y = cur if value is None else self._check_sample(name, value)
            if name == "orientation" and isinstance(m, UnitQuaternion) and float(y @ cur) < 0.0:
                y = -y
            states[name] = dmp.initial_state(y0=y, z0=z, phase=phase)
        return SkillState(phase, states, skill.orientation)

    def hand_over(
        self,
        skill: Skill,
        *,
        position: ArrayLike | None = None,
        orientation: ArrayLike | None = None,
        stiffness: ArrayLike | None = None,
    ) -> Handover:
        """The robot's take-over of ``skill`` (from :meth:`to_skill`) at the current phase,
        starting at the given points (where the hand is) with no jump (see :class:`Handover`).

        The skill's state starts *on* the learned cycle at the current phase with the cycle's
        velocity there (:meth:`start_state` without points), and the hand's offset from the
        cycle is added to its reference, decaying smoothly to zero. A channel not given has no
        offset.
        """
        state = self.start_state(skill)
        given = {"position": position, "orientation": orientation, "stiffness": stiffness}
        offsets: dict[str, Array] = {}
        for name, dmp in skill.channels_.items():
            value = given.get(name)
            if value is not None:
                y = self._check_sample(name, value)
                base = state.channels[name].y
                if isinstance(dmp.manifold, UnitQuaternion) and float(y @ base) < 0.0:
                    y = -y  # the same rotation, the short way
                offsets[name] = dmp.manifold.log_coords(y, base)
        return Handover(skill, state, offsets)


def _decay(u: float) -> tuple[float, float]:
    """The decay profile ``s(u) = 1 - u^3 (10 - 15 u + 6 u^2)`` on [0, 1] and its slope (zero
    slope and curvature at both ends; the largest slope is ``DECAY_SLOPE``)."""
    u = min(max(u, 0.0), 1.0)
    return 1.0 - u**3 * (10.0 - 15.0 * u + 6.0 * u * u), -30.0 * u * u * (1.0 - u) ** 2


class Handover:
    """A skill taking over from the hand: its state on the learned cycle plus the hand's
    offset from the cycle, which decays smoothly to zero (made by :meth:`OnlineSkill.hand_over`;
    the equations are in ``docs/method.md``, "Hand-over").

    The reference of channel ``c`` is ``y_c = Exp_{x_c}(s v_c)`` (the manifold's own chart:
    ``x + s v`` for position, ``exp(s v / 2) x`` for a quaternion, ``exp(s v) X`` for a
    rotation matrix, ``X^1/2 exp(s V) X^1/2`` for SPD), where ``x_c`` is the DMP's state on
    the cycle and ``v_c = Log_{x_c(0)}(hand)``; at the start ``s = 1`` (the reference is the
    hand). ``s(u)`` is the profile of :func:`_decay` of a clock ``u`` that runs from 0 to 1 in
    ``T = max(HANDOVER_DECAY_PERIODS period, DECAY_SLOPE |v_c| / (HANDOVER_DECAY_SHARE
    V_c))`` (``V_c`` the cycle's largest speed), slowed in every step so that the decay's
    motion fits in what the cycle's own step leaves of its largest one:
    ``du = dt / T min(1, min_c (m V_c - |dx_c| / dt) T / (DECAY_SLOPE |v_c|))``
    (``m = HANDOVER_STEP_MARGIN``). By the triangle
    inequality (the metrics of position and rotations are invariant, so the offset moves the
    reference by ``|ds| |v_c|`` at most), every step moves the reference by at most
    ``max(|dx_c|, m V_c dt)``: the cycle's own step or its largest one, never more (on SPD the
    same holds to first order in the offset).

    Attributes
    ----------
    skill, state : the skill and its state on the cycle (advanced by :meth:`step`)
    offsets : channel -> ``v_c`` (chart coordinates)
    max_speed : channel -> ``V_c`` (units of the channel per s)
    duration : s, ``T``
    progress : ``u`` in [0, 1] (1: the offset is gone)
    """

    def __init__(self, skill: Skill, state: SkillState, offsets: Mapping[str, Array]) -> None:
        self.skill = skill
        self.state = state
        self.offsets = {k: np.asarray(v, dtype=float) for k, v in offsets.items()}
        self.max_speed: dict[str, float] = {}
        self._size: dict[str, float] = {}
        duration = HANDOVER_DECAY_PERIODS * skill.period_
        # the largest speed of the skill's own rollout of one period (a little below the
        # learned cycle's samples': the DMP smooths them)
        n = max(2, round(skill.period_ / skill.dt_))
        roll = skill.rollout(n + 1, dt=skill.dt_) if self.offsets else {}
        for name, v in self.offsets.items():
            m = skill.channels_[name].manifold
            key = "rotation_matrix" if isinstance(m, SO3) else name
            steps = m.dist(roll[key][1:], roll[key][:-1])
            self.max_speed[name] = float(np.max(steps)) / float(skill.dt_)
            base = state.channels[name].y
            self._size[name] = float(m.dist(base, m.exp_coords(v, base)))
            if self.max_speed[name] > 0.0:
                duration = max(
                    duration,
                    DECAY_SLOPE * self._size[name] / (HANDOVER_DECAY_SHARE * self.max_speed[name]),
                )
        self.duration = float(duration)
        self.progress = 0.0
        self._rate = 0.0  # ds/dt of the last step

    @property
    def phase(self) -> float:
        return self.state.phase

    @property
    def weight(self) -> float:
        """``s``: the fraction of the hand's offset still in the reference (1 to 0)."""
        return _decay(self.progress)[0]

    def _points(self) -> dict[str, Array]:
        s = self.weight
        out = {}
        for name, st in self.state.channels.items():
            v = self.offsets.get(name)
            if v is None or s == 0.0:
                out[name] = st.y
            else:
                out[name] = self.skill.channels_[name].manifold.exp_coords(s * v, st.y)
        return out

    @property
    def values(self) -> dict[str, Array]:
        """The reference point of each channel (as :attr:`rpdmp.SkillState.values`)."""
        out = self._points()
        if self.state.orientation == "so3" and "orientation" in out:
            out["rotation_matrix"] = out["orientation"]
            out["orientation"] = quaternion_from_matrix(out["orientation"])
        return out

    @property
    def velocities(self) -> dict[str, Array]:
        """The reference's velocity coordinates: the cycle's plus the decay's ``ds/dt v``
        (orientation: world-frame rad/s; the cycle's turned by the offset's rotation)."""
        s, rate = self.weight, self._rate
        out = {}
        for name, st in self.state.channels.items():
            vel = np.asarray(st.velocity, dtype=float)
            v = self.offsets.get(name)
            if v is not None:
                if name == "orientation":
                    rot = matrix_from_quaternion(
                        UnitQuaternion().exp_coords(s * v, np.array([1.0, 0.0, 0.0, 0.0]))
                    )
                    vel = rot @ vel
                vel = vel + rate * v
            out[name] = vel
        return out

    def step(self, dt: float, **kwargs: Any) -> Handover:
        """Advance by ``dt`` (s) in place (``kwargs`` go to :meth:`rpdmp.Skill.step`); returns
        ``self``."""
        dt = check_number(dt, "dt", low=0.0, strict=True)
        nxt = self.skill.step(self.state, dt, **kwargs)
        u = self.progress
        if u < 1.0 and self.offsets:
            factor = 1.0
            for name in self.offsets:
                size = self._size[name]
                if size <= 0.0:
                    continue
                m = self.skill.channels_[name].manifold
                own = float(m.dist(self.state.channels[name].y, nxt.channels[name].y)) / dt
                slack = max(0.0, HANDOVER_STEP_MARGIN * self.max_speed[name] - own)
                factor = min(factor, slack * self.duration / (DECAY_SLOPE * size))
            s_before = _decay(u)[0]
            self.progress = min(1.0, u + factor * dt / self.duration)
            self._rate = (_decay(self.progress)[0] - s_before) / dt
        else:
            self._rate = 0.0
        self.state = nxt
        return self


def _json_safe(value: Any) -> Any:
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    return value
