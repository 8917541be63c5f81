"""The Riemannian periodic DMP: pure functions plus a thin class holding parameters.

Notation (see :mod:`rpdmp.dmp`): Y point on the manifold M, z scaled velocity in coordinates
of T_Y M, phi phase, Omega = 2 pi / period, G goal (Frechet mean of one demonstrated period),
f(phi) forcing term, r amplitude modulator.

    z' = Omega (alpha_z (beta_z Log_Y(G) - z) + r f(phi))
    Y' = Omega z          (integrated with Exp_Y)
    phi' = Omega

Discretisation. The integrator is a leapfrog / trapezoidal scheme: with step h = dt Omega,

    u_t   = ( z_t (1 - c) + h (alpha_z beta_z L_t + r f_t) ) / (1 + c),   c = h alpha_z / 2
    Y_t+1 = Exp_Yt(h u_t)
    z_t+1 = u_t                 (or its parallel transport from Y_t to Y_t+1)

It is second-order accurate, unconditionally stable for the damping term, and the fit inverts
exactly the same scheme: for a demonstration sampled at the rollout's dt, a forcing term that
matched the targets exactly would reproduce the samples to rounding error, so the only error
left is the regression error of the basis.
"""

from __future__ import annotations

import copy
import logging
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .._checks import TWO_PI, check_int, check_positive
from .._document import check_header
from ..manifolds import Euclidean, Manifold, manifold_from_dict
from ..manifolds.base import Array
from . import basis
from .regression import RecursiveLeastSquares, check_method, fit_lstsq, fit_lwr

logger = logging.getLogger(__name__)

FORMAT = "rpdmp.periodic_dmp"
VERSION = 1
#: most basis functions a DMP accepts
MAX_BASIS = 2000
#: largest phase step times alpha_z the integrator takes (beyond it a rollout may diverge)
STABLE_STEP = 3.0
#: most numbers a rollout returns (n_steps times the size of a point)
MAX_ROLLOUT_VALUES = 50_000_000
#: Karcher-mean tolerance for the goal (step norm in coordinates: 1e-3 rad, or 0.1 % of a
#: stiffness): the fit is exact for any goal near the centre of the cycle, so the mean need
#: not be converged to rounding
GOAL_TOL = 1e-3
#: samples of the cycle the goal's mean is taken over (evenly spaced, at least): for the same
#: reason a hundred or so place it as well as every sample, and on SPD each Karcher iteration
#: costs a batched eigendecomposition of the samples it averages
GOAL_SAMPLES = 128
#: steps a float rollout collects before writing them to its array
ROLLOUT_CHUNK = 4096


class NotFittedError(ValueError):
    """Raised when a model is used before ``fit``."""


@dataclass
class DMPState:
    """State of a periodic DMP: point ``y``, scaled velocity coordinates ``z``, phase."""

    y: Array
    z: Array
    phase: float = 0.0
    #: velocity coordinates of the last step (``Omega * u``; world-frame angular velocity for
    #: rotations, m/s for positions), for controllers
    velocity: Array = field(default_factory=lambda: np.zeros(0))
    #: cached decomposition of ``y`` (manifold-specific); None means "compute when needed"
    frame: Any = field(default=None, repr=False, compare=False)

    def copy(self) -> DMPState:
        return DMPState(self.y.copy(), self.z.copy(), float(self.phase), self.velocity.copy())


# ---------------------------------------------------------------------- pure functions
def demo_forcing(
    manifold: Manifold,
    samples: Array,
    dt: float,
    omega: float,
    alpha_z: float,
    beta_z: float,
    goal: Array,
    transport: bool,
) -> tuple[Array, Array]:
    """Forcing-term targets ``f_t`` [T, d] and incoming states ``z_t`` [T, d] of one period.

    The period is treated as circular: sample 0 follows sample T-1.
    """
    h = dt * omega
    nxt = np.roll(samples, -1, axis=0)
    step, att = manifold.log_coords_many((nxt, goal), samples)
    u = step / h  # velocity from t to t+1, at Y_t
    prev_u = np.roll(u, 1, axis=0)
    if transport:
        z_in = manifold.transport_coords(prev_u, np.roll(samples, 1, axis=0), samples)
    else:
        z_in = prev_u
    c = 0.5 * h * alpha_z
    f = (u * (1.0 + c) - z_in * (1.0 - c)) / h - alpha_z * beta_z * att
    return f, z_in


def integrate_step(
    manifold: Manifold,
    y: Array,
    z: Array,
    forcing: Array,
    goal: Array,
    h: float,
    alpha_z: float,
    beta_z: float,
    transport: bool,
    frame: Any = None,
) -> tuple[Array, Array, Array, Any]:
    """One leapfrog step of length ``h = dt * Omega`` for a single point.

    Returns ``(y_next, z_next, u, frame_next)``; ``frame_next`` is the cached decomposition of
    ``y_next`` when the step had to compute it anyway, else None.
    """
    if frame is None:
        frame = manifold.frame1(y)
    att = manifold.log1(goal, y, frame)
    c = 0.5 * h * alpha_z
    u = (z * (1.0 - c) + h * (alpha_z * beta_z * att + forcing)) / (1.0 + c)
    y_next = manifold.exp1(h * u, y, frame)
    if transport and not manifold.velocity_coords_parallel:
        # A geodesic's own velocity is parallel along it; only coordinates that rotate with the
        # base point (whitened SPD) need the explicit transport.
        frame_next = manifold.frame1(y_next)
        return y_next, manifold.transport1(u, y, y_next, frame, frame_next), u, frame_next
    return y_next, u, u, None


# ---------------------------------------------------------------------- the class
class PeriodicDMP:
    """Periodic DMP on a Riemannian manifold (R-pDMP; the classical pDMP on ``Euclidean(n)``).

    Abu-Dakka, Saveriano, Peternel (2024), doi:10.1016/j.robot.2024.104763.

    Parameters
    ----------
    manifold : Manifold, default ``Euclidean(1)``
    n_basis : number of von Mises basis functions N
    alpha_z, beta_z : gains; ``beta_z`` defaults to ``alpha_z / 4`` (critical damping)
    width : basis width h; default ``1.0 * n_basis``, ``2.5 * n_basis`` for LWR (see
        :mod:`rpdmp.dmp.basis`)
    regression : ``"lstsq"`` (global least squares, default), ``"lwr"`` (the paper's locally
        weighted regression) or ``"rls"`` (recursive least squares)
    transport : use parallel transport for the covariant derivative of z
    forgetting : RLS forgetting factor in (0, 1]

    Learned attributes end in ``_``: ``goal_``, ``weights_`` [N, dim], ``omega_``, ``period_``,
    ``dt_``, ``y0_``, ``z0_``, ``n_samples_``.
    """

    def __init__(
        self,
        manifold: Manifold | None = None,
        n_basis: int = 20,
        alpha_z: float = 48.0,
        beta_z: float | None = None,
        *,
        width: float | None = None,
        regression: str = "lstsq",
        transport: bool = False,
        forgetting: float = 1.0,
    ) -> None:
        from ..manifolds import Euclidean

        self.manifold = Euclidean(1) if manifold is None else manifold
        if not isinstance(self.manifold, Manifold):
            raise ValueError(f"manifold: expected a Manifold, got {type(manifold).__name__}")
        n_basis = check_int(n_basis, "n_basis", 2)
        if n_basis > MAX_BASIS:
            raise ValueError(f"n_basis: at most {MAX_BASIS}, got {n_basis}")
        self.n_basis = int(n_basis)
        self.alpha_z = check_positive(alpha_z, "alpha_z")
        self.beta_z = self.alpha_z / 4.0 if beta_z is None else check_positive(beta_z, "beta_z")
        self.regression = check_method(regression)
        self.width = (
            basis.default_width(self.n_basis, self.regression)
            if width is None
            else check_positive(width, "width")
        )
        self.transport = bool(transport)
        if not 0.0 < float(forgetting) <= 1.0:
            raise ValueError(f"forgetting: expected 0 < forgetting <= 1, got {forgetting!r}")
        self.forgetting = float(forgetting)
        self.centers = basis.centers(self.n_basis)
        self._rls: RecursiveLeastSquares | None = None
        self._basis_cache: tuple[Array, Array, Array, Array] | None = None

    def __repr__(self) -> str:
        return (
            f"PeriodicDMP({self.manifold!r}, n_basis={self.n_basis}, alpha_z={self.alpha_z:g}, "
            f"beta_z={self.beta_z:g}, regression={self.regression!r}, transport={self.transport})"
        )

    # ------------------------------------------------------------------ fitting
    def check_samples(self, samples: ArrayLike, name: str = "samples") -> Array:
        """Validate one sequence of points ``[T, *point_shape]`` and make it continuous."""
        y = self.manifold.check_point(samples, name)
        if y.ndim != 1 + len(self.manifold.point_shape):
            raise ValueError(
                f"{name}: expected one sequence of shape (T, *{self.manifold.point_shape}), "
                f"got {y.shape}"
            )
        if y.shape[0] < max(self.n_basis, 4):
            raise ValueError(
                f"{name}: {y.shape[0]} samples are too few (need at least n_basis = "
                f"{self.n_basis} and at least 4)"
            )
        return self.manifold.make_continuous(y)

    def fit(
        self,
        samples: ArrayLike,
        dt: float,
        *,
        goal: ArrayLike | None = None,
        name: str = "samples",
    ) -> PeriodicDMP:
        """Learn from one period of samples ``[T, *point_shape]`` spaced by ``dt`` seconds.

        The period is ``T * dt`` (sample 0 follows sample T-1). ``goal`` defaults to the
        Frechet mean of the samples. ``name`` is the argument errors name (a skill passes its
        channel's name).
        """
        dt = check_positive(dt, "dt")
        y = self.check_samples(samples, name)
        n = y.shape[0]
        omega = TWO_PI / (n * dt)
        # The goal only has to be a fixed point near the centre of the cycle (the fit is exact
        # for whichever goal it uses), so the mean need not be converged to rounding error.
        g = (
            self.manifold.mean(
                y[:: max(1, n // GOAL_SAMPLES)], tol=GOAL_TOL, initial=self.manifold._goal_start(y)
            )
            if goal is None
            else self.manifold.check_point(goal, "goal")
        )
        # a cycle the goal attractor cannot encode (e.g. a full turn) is refused here
        self.manifold.check_cycle(y, g, name)
        f, z_in = demo_forcing(
            self.manifold, y, dt, omega, self.alpha_z, self.beta_z, g, self.transport
        )
        phase = TWO_PI * np.arange(n) / n
        self.weights_ = self._regress(phase, f)
        self.goal_ = g
        self.omega_ = omega
        self.period_ = n * dt
        self.dt_ = dt
        self.y0_ = y[0].copy()
        self.z0_ = z_in[0].copy()
        self.n_samples_ = n
        return self

    def _regress(self, phase: Array, f: Array) -> Array:
        if self.regression == "lwr":
            return fit_lwr(basis.activations(phase, self.centers, self.width), f)
        phi = basis.features(phase, self.centers, self.width)
        if self.regression == "lstsq":
            return fit_lstsq(phi, f)
        self._rls = RecursiveLeastSquares(self.n_basis, f.shape[1], self.forgetting)
        self._rls.update_batch(phi, f)
        return self._rls.weights.copy()

    def partial_fit(self, phase: ArrayLike, target: ArrayLike) -> PeriodicDMP:
        """Online update of the weights with forcing-term targets at given phases (RLS).

        Requires a fitted model (for goal and frequency); ``phase`` [k], ``target`` [k, dim].
        """
        self._require_fit()
        ph = np.atleast_1d(np.asarray(phase, dtype=float))
        tg = np.asarray(target, dtype=float)
        if tg.size != len(ph) * self.manifold.dim:
            raise ValueError(
                f"target: expected shape ({len(ph)}, {self.manifold.dim}) to match phase, "
                f"got {tg.shape}"
            )
        tg = tg.reshape(len(ph), self.manifold.dim)
        if not (np.all(np.isfinite(ph)) and np.all(np.isfinite(tg))):
            raise ValueError("target: contains NaN or infinite values")
        if self._rls is None:
            self._rls = RecursiveLeastSquares(self.n_basis, self.manifold.dim, self.forgetting)
            self._rls.weights = self.weights_.copy()
            self._rls.cov = np.eye(self.n_basis) * 1e2
        self._rls.update_batch(basis.features(ph, self.centers, self.width), tg)
        self.weights_ = self._rls.weights.copy()
        return self

    def forcing(self, phase: ArrayLike) -> Array:
        """Learned forcing term ``f(phi)`` ``[..., dim]``."""
        self._require_fit()
        return basis.features(phase, self.centers, self.width) @ self.weights_

    # ------------------------------------------------------------------ running
    def _require_fit(self) -> None:
        if not hasattr(self, "weights_"):
            raise NotFittedError("model: this PeriodicDMP is not fitted yet; call fit() first")

    def initial_state(
        self, y0: ArrayLike | None = None, z0: ArrayLike | None = None, phase: float = 0.0
    ) -> DMPState:
        """The state at the first demonstrated sample, or at a given point/velocity/phase."""
        self._require_fit()
        if y0 is None:
            y = self.y0_.copy()
            z = self.z0_.copy() if z0 is None else np.asarray(z0, float).copy()
        else:
            y = self.manifold.check_point(y0, "y0")
            if y.shape != self.manifold.point_shape:
                raise ValueError(
                    f"y0: expected one point of shape {self.manifold.point_shape}, got {y.shape}"
                )
            z = np.zeros(self.manifold.dim) if z0 is None else np.asarray(z0, float).copy()
        if z.shape != (self.manifold.dim,) or not np.all(np.isfinite(z)):
            raise ValueError(
                f"z0: expected {self.manifold.dim} finite numbers, got shape {z.shape}"
            )
        ph = float(phase)
        if not math.isfinite(ph):
            raise ValueError(f"phase: expected a finite number, got {phase!r}")
        return DMPState(y, z, ph % TWO_PI, np.zeros(self.manifold.dim))

    def step(
        self,
        state: DMPState,
        dt: float,
        *,
        frequency_scale: float = 1.0,
        amplitude: float = 1.0,
        omega: float | None = None,
    ) -> DMPState:
        """Advance ``state`` by ``dt`` seconds and return the new state (the input is unchanged).

        ``omega`` (rad/s) overrides the learned frequency, e.g. from an adaptive oscillator.
        """
        self._require_fit()
        if not dt > 0.0 or dt == math.inf:  # cheap check that also refuses NaN
            raise ValueError(f"dt: expected a positive finite number, got {dt!r}")
        om = (self.omega_ * frequency_scale) if omega is None else float(omega)
        h = dt * om
        f = self._forcing1(state.phase, amplitude)
        y, z, u, frame = integrate_step(
            self.manifold,
            state.y,
            state.z,
            f,
            self.goal_,
            h,
            self.alpha_z,
            self.beta_z,
            self.transport,
            state.frame,
        )
        return DMPState(y, z, (state.phase + h) % TWO_PI, om * u, frame)

    def _forcing1(self, phase: float, amplitude: float) -> Array:
        # psi_i = exp(h cos(phi) cos(c_i) + h sin(phi) sin(c_i) - h): one small matmul and one
        # exp per step; the normaliser sum(psi) comes out of the same product as a last column.
        cache = self._basis_cache
        if cache is None or cache[0] is not self.weights_ or cache[1] is not self.centers:
            lin = np.stack(
                [self.width * np.cos(self.centers), self.width * np.sin(self.centers),
                 np.full(self.n_basis, -self.width)]
            )  # fmt: skip
            w1 = np.concatenate([self.weights_, np.ones((self.n_basis, 1))], axis=1)
            cache = (self.weights_, self.centers, lin, w1)
            self._basis_cache = cache
        psi = np.exp(np.array([math.cos(phase), math.sin(phase), 1.0]) @ cache[2])
        r = psi @ cache[3]
        return r[:-1] * (amplitude / r[-1])

    def rollout(
        self,
        n_steps: int,
        *,
        dt: float | None = None,
        y0: ArrayLike | None = None,
        z0: ArrayLike | None = None,
        phase: float = 0.0,
        frequency_scale: float = 1.0,
        amplitude: float = 1.0,
    ) -> Array:
        """Integrate ``n_steps`` samples ``[n_steps, *point_shape]``; sample 0 is the start.

        Starts at the first demonstrated sample (phase 0) unless ``y0`` (and optionally ``z0``,
        ``phase``) are given; ``dt`` defaults to the demonstration's.
        """
        self._require_fit()
        if isinstance(n_steps, bool) or not isinstance(n_steps, (int, np.integer)) or n_steps < 1:
            raise ValueError(f"n_steps: expected a positive integer, got {n_steps!r}")
        step_dt = self.dt_ if dt is None else check_positive(dt, "dt")
        check_positive(frequency_scale, "frequency_scale")
        if not math.isfinite(float(amplitude)) or float(amplitude) < 0:
            raise ValueError(f"amplitude: expected a finite number >= 0, got {amplitude!r}")
        size = n_steps * int(np.prod(self.manifold.point_shape))
        if size > MAX_ROLLOUT_VALUES:
            raise ValueError(
                f"n_steps: {n_steps} steps of {self.manifold.point_shape} points are "
                f"{size:.3g} numbers, more than {MAX_ROLLOUT_VALUES:.3g}; roll out in pieces "
                "with step()"
            )
        om = self.omega_ * float(frequency_scale)
        h = step_dt * om
        if dt is not None and step_dt > self.dt_ and h * self.alpha_z > STABLE_STEP:
            raise ValueError(
                f"dt: {step_dt:.3g} s is too coarse for this DMP (period "
                f"{TWO_PI / om:.3g} s, alpha_z {self.alpha_z:g}): its integration is stable up to "
                f"{STABLE_STEP / (om * self.alpha_z):.3g} s; use a smaller dt"
            )
        state = self.initial_state(y0, z0, phase)
        # Forcing values along the (state-independent) phase are computed in one batch.
        phases = (state.phase + h * np.arange(n_steps)) % TWO_PI
        forcing = float(amplitude) * (
            basis.features(phases, self.centers, self.width) @ self.weights_
        )
        out = np.empty((n_steps, *self.manifold.point_shape))
        y, z, frame = state.y, state.z, None
        m, g, a, b, tr = self.manifold, self.goal_, self.alpha_z, self.beta_z, self.transport
        if tr and not m.velocity_coords_parallel:
            for k in range(n_steps):
                out[k] = y
                y, z, _, frame = integrate_step(m, y, z, forcing[k], g, h, a, b, tr, frame)
            return out
        # integrate_step without transport, inlined (the same operations in the same order, so
        # the same numbers): the per-step call overhead is a third of a long rollout's time
        c = 0.5 * h * a
        keep, gain, den = 1.0 - c, a * b, 1.0 + c
        if m.float_steps:
            # on plain floats: numpy's per-call overhead is most of a step's time on a point of
            # a few numbers
            return _rollout_floats(m, out, y, z, g, forcing, h, keep, gain, den)
        frame1, log1, exp1 = m.frame1, m.log1, m.exp1
        for k in range(n_steps):
            out[k] = y
            fr = frame1(y)
            u = (z * keep + h * (gain * log1(g, y, fr) + forcing[k])) / den
            y = exp1(h * u, y, fr)
            z = u
        return out

    # ------------------------------------------------------------------ serialisation
    def get_params(self) -> dict[str, Any]:
        return {
            "manifold": self.manifold.to_dict(),
            "n_basis": self.n_basis,
            "alpha_z": self.alpha_z,
            "beta_z": self.beta_z,
            "width": self.width,
            "regression": self.regression,
            "transport": self.transport,
            "forgetting": self.forgetting,
        }

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON types; ``from_dict`` rebuilds a model whose rollout is bit-identical."""
        self._require_fit()
        return {
            "format": FORMAT,
            "version": VERSION,
            **self.get_params(),
            "centers": self.centers.tolist(),
            "omega": self.omega_,
            "period": self.period_,
            "dt": self.dt_,
            "n_samples": self.n_samples_,
            "goal": self.goal_.tolist(),
            "weights": self.weights_.tolist(),
            "y0": self.y0_.tolist(),
            "z0": self.z0_.tolist(),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> PeriodicDMP:
        check_header(d, FORMAT, VERSION)
        try:
            m = manifold_from_dict(d["manifold"])
            dmp = cls(
                m,
                n_basis=int(d["n_basis"]),
                alpha_z=d["alpha_z"],
                beta_z=d["beta_z"],
                width=d["width"],
                regression=d.get("regression", "lstsq"),
                transport=bool(d.get("transport", False)),
                forgetting=d.get("forgetting", 1.0),
            )
            dmp.centers = np.asarray(d["centers"], dtype=float)
            dmp.omega_ = float(d["omega"])
            dmp.period_ = float(d["period"])
            dmp.dt_ = float(d["dt"])
            dmp.n_samples_ = int(d["n_samples"])
            dmp.goal_ = _array_field(d, "goal", m.point_shape)
            dmp.weights_ = _array_field(d, "weights", (dmp.n_basis, m.dim))
            dmp.y0_ = _array_field(d, "y0", m.point_shape)
            dmp.z0_ = _array_field(d, "z0", (m.dim,))
        except KeyError as exc:
            raise ValueError(f"{exc.args[0]}: missing from the model description") from exc
        if dmp.centers.shape != (dmp.n_basis,):
            raise ValueError(
                f"centers: expected {dmp.n_basis} values, got shape {dmp.centers.shape}"
            )
        for name in ("goal_", "weights_", "y0_", "z0_"):
            if not np.all(np.isfinite(getattr(dmp, name))):
                raise ValueError(f"{name[:-1]}: contains NaN or infinite values")
        return dmp

    def copy(self) -> PeriodicDMP:
        return copy.deepcopy(self)


def _rollout_floats(
    m: Manifold,
    out: Array,
    y: Array,
    z: Array,
    goal: Array,
    forcing: Array,
    h: float,
    keep: float,
    gain: float,
    den: float,
) -> Array:
    """The rollout's leapfrog steps (no transport) on lists of floats, written to ``out``
    (n_steps, *point_shape) in chunks: the same operations as the numpy loop."""
    flat = out.reshape(out.shape[0], -1)
    if isinstance(m, Euclidean):
        # R^n: log is g - y and exp is y + v, so every coordinate runs on its own
        for c, (gc, yc, zc) in enumerate(zip(goal.tolist(), y.tolist(), z.tolist(), strict=True)):
            col = []
            for fc in forcing[:, c].tolist():
                col.append(yc)
                uc = (zc * keep + h * (gain * (gc - yc) + fc)) / den
                yc = yc + h * uc
                zc = uc
            flat[:, c] = col
        return out
    log1, exp1 = m.log1_floats, m.exp1_floats
    gl, yl, zl = goal.ravel().tolist(), y.ravel().tolist(), z.tolist()
    chunk = ROLLOUT_CHUNK
    for k0 in range(0, out.shape[0], chunk):
        rows = []
        for fk in forcing[k0 : k0 + chunk].tolist():
            rows.append(yl)
            att = log1(gl, yl)
            ul = [
                (zi * keep + h * (gain * ai + fi)) / den
                for zi, ai, fi in zip(zl, att, fk, strict=True)
            ]
            yl = exp1([h * ui for ui in ul], yl)
            zl = ul
        flat[k0 : k0 + len(rows)] = rows
    return out


def _array_field(d: dict[str, Any], name: str, shape: tuple[int, ...]) -> Array:
    try:
        arr = np.asarray(d[name], dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected an array of numbers") from exc
    if arr.shape != shape:
        raise ValueError(f"{name}: expected shape {shape}, got {arr.shape}")
    return arr
