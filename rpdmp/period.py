"""Period and phase estimation for multi-cycle demonstrations.

Two stages:

1. A coarse period from a YIN-style normalised difference function (computed with FFTs, summed
   over standardised channels): the first deep minimum, refined by parabolic interpolation.
2. A phase signal: every channel is band-passed around the coarse fundamental (which removes
   drift of the mean and the harmonics), turned into an analytic signal, and the channels are
   combined after aligning their phases. Its unwrapped angle is the demonstration's phase; the
   mean period over the full cycles follows from it, and so do the cycle boundaries and a phase
   per sample for aligning cycles whose rate varies.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from .manifolds.base import Array

logger = logging.getLogger(__name__)

TWO_PI = 2.0 * math.pi
#: a dip of the normalised difference function below this counts as a candidate period
YIN_THRESHOLD = 0.35
#: a dip at a multiple of the first candidate lag this much deeper wins (octave errors)
OCTAVE_RATIO = 0.1
#: a first dip deeper than this is the period itself (a clean signal repeats at every multiple)
OCTAVE_MIN_DIP = 0.05
#: minimum number of cycles the estimator needs to see
MIN_CYCLES = 1.5
#: harmonics of the mean-cycle template used to refine the phase
N_HARMONICS = 6
#: samples used to fit the phase model (longer recordings are thinned for that fit)
REFINE_SAMPLES = 4000
#: degree of the phase model (Chebyshev series of time): at least PHASE_DEGREE, growing with
#: the number of cycles so that a rate that wobbles during the recording is followed
PHASE_DEGREE = 5
PHASE_DEGREE_PER_CYCLE = 1.0
MAX_PHASE_DEGREE = 30
#: degree of the polynomial drift of the mean modelled alongside the cycle
DRIFT_DEGREE = 2


class PeriodError(ValueError):
    """The demonstration has no clear period or too few cycles.

    ``best_period`` (s) and ``best_difference`` (normalised difference between the recording
    and itself shifted by that period: 0 repeats exactly, about 1 does not repeat) describe the
    best candidate found, when there was one.
    """

    def __init__(
        self,
        message: str,
        *,
        best_period: float | None = None,
        best_difference: float | None = None,
    ) -> None:
        super().__init__(message)
        self.best_period = best_period
        self.best_difference = best_difference


@dataclass
class PhaseEstimate:
    """Result of :func:`estimate_phase`.

    ``phase`` is the unwrapped phase per sample (rad, 0 at ``t[start]``); samples
    ``start .. stop - 1`` cover ``n_cycles`` full cycles.
    """

    period: float
    phase: Array
    start: int
    stop: int
    n_cycles: int
    coarse_period: float
    periodicity: float  # 1 - depth of the YIN dip: 1 = perfectly periodic


def _uniform(t: Array, x: Array) -> tuple[Array, Array, float]:
    dt = float(np.median(np.diff(t)))
    n = int(math.floor((t[-1] - t[0]) / dt + 1e-6)) + 1
    tu = t[0] + dt * np.arange(n)
    xu = np.stack([np.interp(tu, t, x[:, j]) for j in range(x.shape[1])], axis=1)
    return tu, xu, dt


def _standardise(x: Array, per_column: bool = True) -> Array:
    # remove a linear trend (drift of the mean) and scale to unit variance, per column or as a
    # whole
    n = x.shape[0]
    s = np.linspace(-1.0, 1.0, n)
    a = np.stack([np.ones(n), s], axis=1)
    coef, *_ = np.linalg.lstsq(a, x, rcond=None)
    r = x - a @ coef
    sd = r.std(axis=0)
    keep = sd > 1e-12 * max(float(np.abs(x).max()), 1e-300)
    if per_column:
        return r[:, keep] / sd[keep]
    total = float(np.sqrt(np.mean(sd[keep] ** 2))) if np.any(keep) else 1.0
    return r[:, keep] / total


def _difference_function(x: Array, max_lag: int) -> Array:
    """Mean over channels of d(tau) = mean_t |x_t - x_t+tau|^2 / 2, for tau = 0 .. max_lag."""
    n = x.shape[0]
    size = 1 << int(math.ceil(math.log2(2 * n)))
    spec = np.fft.rfft(x, size, axis=0)
    acf = np.fft.irfft(spec * np.conj(spec), size, axis=0)[: max_lag + 1].sum(axis=1)
    sq = np.sum(x * x, axis=1)
    csum = np.concatenate([[0.0], np.cumsum(sq)])
    lags = np.arange(max_lag + 1)
    head = csum[n - lags] - csum[0]  # sum_{t < n - tau} |x_t|^2
    tail = csum[n] - csum[lags]  # sum_{t >= tau} |x_t|^2
    overlap = (n - lags) * x.shape[1]
    return (head + tail - 2.0 * acf) / (2.0 * overlap)


def coarse_period(t: ArrayLike, x: ArrayLike, *, standardize: bool = True) -> tuple[float, float]:
    """Coarse period (s) and periodicity score of a multi-channel signal ``x`` [T, d]."""
    tt, xx = _check(t, x)
    _, xu, dt = _uniform(tt, xx)
    z = _standardise(xu, per_column=standardize)
    if z.shape[1] == 0:
        raise PeriodError("demonstration: the signal is constant; there is no period to find")
    n = z.shape[0]
    max_lag = int(n / MIN_CYCLES)
    d = _difference_function(z, max_lag)
    # cumulative-mean normalisation (YIN): d'(tau) = d(tau) * tau / sum_{k<=tau} d(k)
    cm = np.cumsum(d[1:]) / np.arange(1, max_lag + 1)
    dn = np.ones(max_lag + 1)
    dn[1:] = d[1:] / np.maximum(cm, 1e-300)
    below = np.flatnonzero(dn[2:] < YIN_THRESHOLD) + 2
    if below.size == 0:
        lag = int(np.argmin(dn[2:])) + 2 if max_lag > 2 else 0
        best = float(dn[lag]) if lag else 1.0
        raise PeriodError(
            "demonstration: no clear period (best candidate "
            f"{lag * dt:.3g} s, normalised difference {best:.2f} >= {YIN_THRESHOLD}); it "
            f"needs at least {MIN_CYCLES} similar cycles",
            best_period=lag * dt if lag else None,
            best_difference=best,
        )
    k = _local_min(dn, int(below[0]), max_lag)
    # Octave check: a strong second (or third) harmonic dips early, at a fraction of the true
    # period; a much deeper dip at a multiple of the lag is the real period.
    for mult in (2, 3):
        j = mult * k
        if j + 1 >= max_lag:
            break
        lo, hi = max(2, j - k // 4), min(max_lag, j + k // 4)
        jm = lo + int(np.argmin(dn[lo : hi + 1]))
        if dn[k] > OCTAVE_MIN_DIP and dn[jm] < OCTAVE_RATIO * dn[k]:
            k = _local_min(dn, jm, max_lag)
            break
    if k >= max_lag:
        raise PeriodError(
            f"demonstration: fewer than {MIN_CYCLES} cycles; cannot estimate the period"
        )
    # parabolic refinement around the minimum
    a, b, c = dn[k - 1], dn[k], dn[k + 1]
    den = a - 2.0 * b + c
    off = 0.5 * (a - c) / den if den > 0 else 0.0
    return (k + off) * dt, float(1.0 - dn[k])


def _local_min(dn: Array, k: int, max_lag: int) -> int:
    while k + 1 <= max_lag and dn[k + 1] < dn[k]:
        k += 1
    while k - 1 >= 2 and dn[k - 1] < dn[k]:
        k -= 1
    return k


def _check(t: ArrayLike, x: ArrayLike) -> tuple[Array, Array]:
    tt = np.asarray(t, dtype=float)
    xx = np.asarray(x, dtype=float)
    if tt.ndim != 1 or tt.size < 8:
        raise ValueError(f"t: expected a 1-D array of at least 8 times, got shape {tt.shape}")
    if xx.ndim == 1:
        xx = xx[:, None]
    if xx.ndim != 2 or xx.shape[0] != tt.size:
        raise ValueError(f"x: expected shape ({tt.size}, d), got {xx.shape}")
    if not (np.all(np.isfinite(tt)) and np.all(np.isfinite(xx))):
        raise ValueError("t, x: contain NaN or infinite values")
    if np.any(np.diff(tt) <= 0):
        raise ValueError("t: timestamps must be strictly increasing")
    return tt, xx


def _band_analytic(z: Array, dt: float, period: float) -> Array:
    """Analytic signals of the channels band-passed around 1/period (reflect-padded)."""
    n = z.shape[0]
    # Extend by one period on each side with the neighbouring cycle (x(t - P) ~ x(t)), so the
    # phase keeps running through the ends instead of folding back as with reflection.
    pad = min(n - 1, int(round(period / dt)))
    zp = np.concatenate([z[:pad], z, z[n - pad :]])
    m = zp.shape[0]
    spec = np.fft.fft(zp, axis=0)
    freq = np.fft.fftfreq(m, dt)
    f0 = 1.0 / period
    band = (freq > 0.6 * f0) & (freq < 1.5 * f0)
    spec = np.where(band[:, None], 2.0 * spec, 0.0)
    return np.fft.ifft(spec, axis=0)[pad : pad + n]


def _fourier(phase: Array, n_harmonics: int) -> tuple[Array, Array]:
    k = np.arange(1, n_harmonics + 1)
    a = np.outer(phase, k)
    c, s = np.cos(a), np.sin(a)
    basis = np.concatenate([np.ones((phase.size, 1)), c, s], axis=1)
    deriv = np.concatenate([np.zeros((phase.size, 1)), -s * k, c * k], axis=1)
    return basis, deriv


def _lsq(a: Array, b: Array) -> Array:
    """Least squares through the normal equations (a few well-conditioned columns, many rows:
    several times faster than an SVD); falls back to ``lstsq`` if they are not positive."""
    gram = a.T @ a
    gram[np.diag_indices_from(gram)] += 1e-12 * float(np.trace(gram)) / gram.shape[0]
    try:
        chol = np.linalg.cholesky(gram)
    except np.linalg.LinAlgError:
        return np.asarray(np.linalg.lstsq(a, b, rcond=None)[0])
    return np.asarray(np.linalg.solve(chol.T, np.linalg.solve(chol, a.T @ b)))


def _refine_phase(z: Array, theta: Array, degree: int, iters: int = 8) -> Array:
    """Refine a phase track by fitting ``z(t) ~ template(phi(t)) + drift(t)`` with a smooth phase.

    ``phi`` is a Chebyshev series of time (the rate may drift and wobble), the template a Fourier
    series of the mean cycle. Alternates a least-squares fit of the template with Gauss-Newton
    steps on the phase coefficients. A global smooth phase stays well defined at the ends of the
    recording, where filter-based phase estimates are biased.
    """
    n = theta.size
    s_all = np.linspace(-1.0, 1.0, n)
    # The phase is smooth and the template has a few harmonics: a few thousand samples
    # determine both; long recordings are thinned for the fit and the phase evaluated on all.
    stride = max(1, math.ceil(n / REFINE_SAMPLES))
    z, theta, s = z[::stride], theta[::stride], s_all[::stride]
    cheb = np.polynomial.chebyshev.chebvander(s, max(degree, DRIFT_DEGREE))
    phase_basis = cheb[:, : degree + 1]
    coef_phi, *_ = np.linalg.lstsq(phase_basis, theta, rcond=None)
    # slow drift of the mean is part of the model (not removed beforehand: detrending a
    # periodic signal over a fractional number of cycles would bias the phase)
    drift = cheb[:, 1 : DRIFT_DEGREE + 1]
    for _ in range(iters):
        phi = phase_basis @ coef_phi
        basis, deriv = _fourier(phi, N_HARMONICS)
        basis = np.concatenate([basis, drift], axis=1)
        deriv = np.concatenate([deriv, np.zeros_like(drift)], axis=1)
        coef = _lsq(basis, z)
        r = (z - basis @ coef).ravel()
        g = deriv @ coef  # d template / d phi, [n, d]
        jac = (g[:, :, None] * phase_basis[:, None, :]).reshape(-1, degree + 1)
        step = _lsq(jac, r)
        coef_phi = coef_phi + step
        if float(np.max(np.abs(phase_basis @ step))) < 1e-6:
            break
    return np.polynomial.chebyshev.chebval(s_all, coef_phi)


def estimate_phase(t: ArrayLike, x: ArrayLike, *, standardize: bool = True) -> PhaseEstimate:
    """Period, per-sample phase and full-cycle range of a demonstration ``x`` [T, d].

    With ``standardize`` every column is scaled to unit variance; without it the columns keep
    their relative scale (pass features already weighted, so that a quiet noisy axis does not
    count as much as the moving ones).
    """
    tt, xx = _check(t, x)
    p0, periodicity = coarse_period(tt, xx, standardize=standardize)
    tu, xu, dt = _uniform(tt, xx)
    z = _standardise(xu, per_column=standardize)
    an = _band_analytic(z, dt, p0)
    # align channel phases to the strongest channel, then sum: one phase signal for all
    power = np.mean(np.abs(an) ** 2, axis=0)
    ref = an[:, int(np.argmax(power))]
    rot = np.sum(an * np.conj(ref)[:, None], axis=0)
    combined = an @ (np.conj(rot) / np.maximum(np.abs(rot), 1e-300))
    theta_u = np.unwrap(np.angle(combined))
    if theta_u[-1] < theta_u[0]:
        theta_u = -theta_u
    raw = xu - xu.mean(axis=0)
    sd = raw.std(axis=0)
    raw = raw[:, sd > 0] / (sd[sd > 0] if standardize else float(np.sqrt(np.mean(sd**2))))
    n_est = (tu[-1] - tu[0]) / p0
    degree = int(np.clip(round(PHASE_DEGREE_PER_CYCLE * n_est) + 3, PHASE_DEGREE, MAX_PHASE_DEGREE))
    theta_u = _refine_phase(raw, theta_u - theta_u[0], degree)
    theta_u = theta_u - theta_u[0]
    theta = np.interp(tt, tu, theta_u)
    total = float(theta[-1])
    n_cycles = int(math.floor(total / TWO_PI + 1e-9))
    if n_cycles < 1:
        raise PeriodError("demonstration: fewer than one full cycle")
    # Centre the full cycles in the recording: the band-pass phase is least reliable at the ends.
    lo = 0.5 * (total - n_cycles * TWO_PI)
    start = int(np.searchsorted(theta, lo))
    end_phase = theta[start] + n_cycles * TWO_PI
    stop = int(np.searchsorted(theta, end_phase - 1e-12))
    stop = min(max(stop, start + 2), tt.size)
    # Mean period of the whole recording: its duration over the number of cycles it holds.
    period = TWO_PI * float(tt[-1] - tt[0]) / total
    phase = theta - theta[start]
    return PhaseEstimate(period, phase, start, stop, n_cycles, p0, periodicity)


def estimate_period(t: ArrayLike, x: ArrayLike) -> float:
    """Mean period (s) of a multi-cycle demonstration ``x`` [T, d] sampled at times ``t``.

    Robust to noise, a drifting mean and a slowly varying rate. Raises :class:`PeriodError`
    (a ``ValueError``) when there is no clear period or fewer than 1.5 cycles.
    """
    return estimate_phase(t, x).period


# ---------------------------------------------------------------------- cycles, one by one
#: the fundamental is searched between MIN_CYCLES per recording and this frequency (Hz); human
#: rhythmic motion is slower, and faster peaks are tremor and harmonics
MAX_FUNDAMENTAL_HZ = 5.0
#: a peak at 1/2 or 1/3 of the strongest frequency is the fundamental when the motion repeats
#: at that longer period this much better (normalised difference) than at the shorter one
SUBHARMONIC_GAIN = 0.5
#: ... and only when it does not already repeat at the shorter one: a normalised difference
#: under this is a repeat (a stroke that alternates a little, 0.03 at the stroke and 0.01 at
#: two, repeats at the stroke)
SUBHARMONIC_FLOOR = 0.1
#: the phase follows the fundamental in this band (fractions of it): wide enough for a tempo
#: that varies from stroke to stroke, below the second harmonic
PHASE_BAND = (0.5, 1.7)
#: points per cycle when cycles are compared
CYCLE_POINTS = 48


def _detrend(x: Array) -> Array:
    n = x.shape[0]
    s = np.linspace(-1.0, 1.0, n)
    a = np.stack([np.ones(n), s], axis=1)
    coef, *_ = np.linalg.lstsq(a, x, rcond=None)
    return np.asarray(x - a @ coef)


def velocity_spectrum(xu: Array, dt: float) -> tuple[Array, Array]:
    """Frequencies (Hz) and the power of the velocity of a uniformly sampled signal [n, d].

    The velocity has no drift of the mean (a slow drift has almost none), so its spectrum peaks
    at the motion's rhythm even where the mean wanders more than the motion swings.
    """
    return _detrended_velocity_spectrum(_detrend(xu), dt)


def _detrended_velocity_spectrum(xd: Array, dt: float) -> tuple[Array, Array]:
    """:func:`velocity_spectrum` of a signal whose line is already removed."""
    # channels as rows (the same numbers as along the first axis, faster)
    v = np.diff(np.ascontiguousarray(xd.T), axis=1) / dt
    n = v.shape[1]
    size = 1 << int(math.ceil(math.log2(8 * n)))  # zero padding: a finely sampled spectrum
    spec = np.fft.rfft(v * np.hanning(n), size, axis=-1).T
    return np.fft.rfftfreq(size, dt), np.sum(np.abs(spec) ** 2, axis=1)


def _transform_columns(fft: Callable[..., Array], x: Array, size: int | None = None) -> Array:
    """``fft(x, size, axis=0)`` of a signal [n, d], each column transformed as a contiguous
    row (the same numbers, several times faster than along the first axis)."""
    return np.asarray(fft(np.ascontiguousarray(x.T), size, axis=-1).T)


def _normalised_difference(x: Array, lag: int, spread: float | None = None) -> float:
    """mean |x(t + lag) - x(t)|^2 over twice the variance (0 = repeats, 1 = unrelated);
    ``spread``: ``x``'s summed variance, when known."""
    if lag < 1 or lag >= x.shape[0] - 1:
        return math.inf
    d = float(np.mean(np.sum((x[lag:] - x[:-lag]) ** 2, axis=1)))
    if spread is None:
        spread = float(np.sum(np.var(x, axis=0)))
    return d / max(2.0 * spread, 1e-300)


def _best_lag_difference(x: Array, lag: float) -> float:
    """The lowest normalised difference within 15 % of ``lag`` (samples): a wavering tempo."""
    lo, hi = max(1, int(0.85 * lag)), int(math.ceil(1.15 * lag))
    lags = np.unique(np.linspace(lo, hi, 12).astype(int))
    spread = float(np.sum(np.var(x, axis=0)))
    if x.shape[1] < 8:
        # channels as rows: each sample's squares are added channel by channel in order, as the
        # sum along a short last axis adds them (the same numbers, fewer strided passes)
        xt = np.ascontiguousarray(x.T)
        return min(_lag_difference_rows(xt, int(k), spread) for k in lags)
    return min(_normalised_difference(x, int(k), spread) for k in lags)


def _lag_difference_rows(xt: Array, lag: int, spread: float) -> float:
    """:func:`_normalised_difference` of a signal given as rows [d, n] (d < 8)."""
    if lag < 1 or lag >= xt.shape[1] - 1:
        return math.inf
    dd = xt[:, lag:] - xt[:, :-lag]
    dd *= dd
    d = float(np.mean(np.sum(dd, axis=0)))
    return d / max(2.0 * spread, 1e-300)


def fundamental(
    t: ArrayLike, channels: list[Array], *, max_hz: float = MAX_FUNDAMENTAL_HZ
) -> tuple[float, float]:
    """The rhythm of a motion: its period (s) and the share of velocity power at its peak.

    Each channel ``[T, d]`` (uniform or not; resampled) contributes its velocity spectrum
    normalised to unit power, so a channel's unit does not matter. The strongest peak between
    ``MIN_CYCLES`` per recording and ``max_hz`` is the candidate; a peak at a half or a third
    of it wins when the motion repeats at that longer period clearly better (a strong second
    harmonic). Raises :class:`PeriodError` when the recording is too short for 1.5 cycles of
    the strongest rhythm or moves not at all.
    """
    tt = np.asarray(t, dtype=float)
    dt = float(np.median(np.diff(tt)))
    n = int(math.floor((tt[-1] - tt[0]) / dt + 1e-6)) + 1
    tu = tt[0] + dt * np.arange(n)
    total = None
    uniform = []
    for c in channels:
        xu = np.stack([np.interp(tu, tt, c[:, j]) for j in range(c.shape[1])], axis=1)
        xd = _detrend(xu)
        freq, p = _detrended_velocity_spectrum(xd, dt)
        s = float(p.sum())
        if s <= 0.0 or not math.isfinite(s):
            continue
        uniform.append((xu, xd))
        total = p / s if total is None else total + p / s
    if total is None:
        raise PeriodError("demonstration: the signal is constant; there is no period to find")
    duration = n * dt
    lo = MIN_CYCLES / duration
    hi = min(max_hz, 0.25 / dt)
    band = (freq >= lo) & (freq <= hi)
    if not band.any():
        raise PeriodError(f"demonstration: fewer than {MIN_CYCLES} cycles; cannot estimate it")
    # the strongest peak must stand above the band's low edge, or the rhythm is slower than
    # the recording can show
    below = freq < lo
    i = int(np.flatnonzero(band)[np.argmax(total[band])])
    edge = float(total[below][-min(3, int(below.sum())) :].max()) if below.any() else 0.0
    if edge >= total[i] and freq[i] < 2.5 * lo:
        raise PeriodError(
            f"demonstration: fewer than {MIN_CYCLES} cycles; cannot estimate the period "
            f"(the motion's rhythm is slower than {duration / MIN_CYCLES:.3g} s)",
            best_period=1.0 / max(float(freq[i]), 1e-300),
        )
    f = _peak_frequency(freq, total, i)
    share = float(total[max(i - 4, 0) : i + 5].sum() / max(total[band].sum(), 1e-300))
    x = np.concatenate(
        [xd / max(float(np.sqrt(np.sum(np.var(u, axis=0)))), 1e-300) for u, xd in uniform],
        axis=1,
    )
    best = _best_lag_difference(x, 1.0 / (f * dt))
    for m in (2, 3) if best >= SUBHARMONIC_FLOOR else ():
        fm = f / m
        if fm < lo:
            break
        win = (freq > 0.9 * fm) & (freq < 1.1 * fm)
        if not win.any():
            continue
        j = int(np.flatnonzero(win)[np.argmax(total[win])])
        if total[j] < 1e-3 * total[i]:
            continue
        d = _best_lag_difference(x, m / (f * dt))
        if d < SUBHARMONIC_GAIN * best:
            f, best = _peak_frequency(freq, total, j), d
            break
    return 1.0 / f, share


def _peak_frequency(freq: Array, p: Array, i: int) -> float:
    if 0 < i < p.size - 1 and p[i - 1] > 0 and p[i + 1] > 0 and p[i] > 0:
        a, b, c = np.log(p[i - 1 : i + 2])
        den = a - 2.0 * b + c
        off = 0.5 * (a - c) / den if den < 0 else 0.0
        return float(freq[i] + off * (freq[1] - freq[0]))
    return float(freq[i])


def fundamental_phase(z: Array, dt: float, period: float) -> Array:
    """The unwrapped, non-decreasing phase (rad) of a uniformly sampled signal [n, d].

    Every column is band-passed around the fundamental (PHASE_BAND), turned into an analytic
    signal and aligned to the strongest; the angle of their sum is the phase. Where the motion
    stops (a pause) the phase holds.
    """
    n = z.shape[0]
    pad = min(n - 1, int(round(period / dt)))
    zp = np.concatenate([z[:pad][::-1], z, z[n - pad :][::-1]])
    spec = _transform_columns(np.fft.fft, zp)
    freq = np.fft.fftfreq(zp.shape[0], dt)
    f0 = 1.0 / period
    band = (freq > PHASE_BAND[0] * f0) & (freq < PHASE_BAND[1] * f0)
    full = _transform_columns(np.fft.ifft, np.where(band[:, None], 2.0 * spec, 0.0))
    an = np.ascontiguousarray(full[pad : pad + n])
    power = np.mean(np.abs(an) ** 2, axis=0)
    ref = an[:, int(np.argmax(power))]
    rot = np.sum(an * np.conj(ref)[:, None], axis=0)
    combined = an @ (np.conj(rot) / np.maximum(np.abs(rot), 1e-300))
    theta = np.unwrap(np.angle(combined))
    if theta[-1] < theta[0]:
        theta = -theta
    return np.asarray(np.maximum.accumulate(theta - theta[0]))


@dataclass
class Cycles:
    """Cycles cut from a recording by its phase, each compared with the median cycle.

    ``bounds`` (k + 1) are the sample positions (fractional, uniform grid) where each cycle
    starts and the last ends; ``duration`` (s) of each; ``shape`` its shape error against the
    median cycle (1 - squared correlation after removing its mean: 0 = the same shape at any
    size, 1 = unrelated); ``gain`` its size relative to the median cycle; ``centre`` how far
    its mean lies from the line through its neighbours' (in units of the median cycle's RMS
    size); ``tempo`` its duration over its neighbours' median duration.
    """

    bounds: Array
    duration: Array
    shape: Array
    gain: Array
    centre: Array
    tempo: Array
    curves: Array  # (k, CYCLE_POINTS, d), each cycle less its mean, on a uniform phase grid

    def consecutive_difference(self, k: Array) -> float:
        """Median normalised difference between consecutive cycles among ``k`` (0 = same)."""
        ks = np.asarray(k, dtype=int)
        pairs = ks[:-1][np.diff(ks) == 1]
        if pairs.size == 0:
            return math.nan
        a, b = self.curves[pairs], self.curves[pairs + 1]
        num = np.sum((a - b) ** 2, axis=(1, 2))
        den = np.sum(a * a, axis=(1, 2)) + np.sum(b * b, axis=(1, 2))
        return float(np.median(num / np.maximum(den, 1e-300)))


def _interp_samples(pos: Array, signals: tuple[Array, ...]) -> list[Array]:
    """Each signal [n, d] at fractional sample positions ``pos`` (every column as
    ``np.interp(pos, arange(n), column)`` computes it: the same numbers, one lookup for all)."""
    n = signals[0].shape[0]
    j = np.clip(np.floor(pos).astype(np.intp), 0, max(n - 2, 0))
    frac = (pos - j)[:, None]
    right, left = pos >= n - 1, pos < 0
    out = []
    for x in signals:
        lo = x[j]
        y = (x[np.minimum(j + 1, n - 1)] - lo) * frac + lo
        y[right] = x[n - 1]
        y[left] = x[0]
        out.append(y)
    return out


def _row_nanmedian(a: Array) -> Array:
    """``np.nanmedian(a, axis=1)`` of a (k, n) array with a number in every row: the middle of
    each sorted row (NaN sorts last), the mean of the two middle ones for an even count (the
    same numbers, without masked arrays' overhead)."""
    s = np.sort(a, axis=1)
    c = np.sum(~np.isnan(a), axis=1)
    hi = c // 2
    lo = np.where(c % 2 == 1, hi, hi - 1)
    rows = np.arange(a.shape[0])
    return np.asarray((s[rows, lo] + s[rows, hi]) / 2.0)


def cut_cycles(
    theta: Array, within: Array, raw: Array, dt: float, *, offset: float = 0.0
) -> Cycles:
    """Cut a uniformly sampled recording into cycles at ``theta = offset + 2 pi k``.

    ``within`` [n, d] is the motion less its drift (what the shapes are compared on), ``raw``
    [n, d] the same features with the drift (what the centres are compared on).
    """
    n = theta.size
    first = math.floor((theta[0] - offset) / TWO_PI + 1e-9) + 1  # a crossing, not the start
    last = math.floor((theta[-1] - offset) / TWO_PI + 1e-9)
    levels = offset + TWO_PI * np.arange(first, last + 1)
    # first sample at or after each level (the phase is non-decreasing), interpolated
    idx = np.arange(n, dtype=float)
    j = np.searchsorted(theta, levels, side="left")
    j = np.clip(j, 1, n - 1)
    t0, t1 = theta[j - 1], theta[j]
    frac = np.where(t1 > t0, (levels - t0) / np.where(t1 > t0, t1 - t0, 1.0), 1.0)
    bounds = np.clip(j - 1 + frac, 0.0, n - 1.0)
    k = bounds.size - 1
    d = within.shape[1]
    if k < 1:
        z = np.zeros(0)
        return Cycles(bounds, z, z, z, z, z, np.zeros((0, CYCLE_POINTS, d)))
    duration = np.diff(bounds) * dt
    grid = np.arange(CYCLE_POINTS) / CYCLE_POINTS
    # every cycle on the same phase grid at once (the phase is non-decreasing)
    target = (levels[:-1, None] + TWO_PI * grid[None, :]).ravel()
    pos = np.interp(target, theta, idx)
    cur, rawc = _interp_samples(pos, (within, raw))
    cur = cur.reshape(k, CYCLE_POINTS, d)
    curves = cur - cur.mean(axis=1, keepdims=True)
    centres = rawc.reshape(k, CYCLE_POINTS, d).mean(axis=1)
    med = np.median(curves, axis=0)
    med_sq = max(float(np.sum(med * med)), 1e-300)
    dots = np.sum(curves * med, axis=(1, 2))
    own = np.maximum(np.sum(curves * curves, axis=(1, 2)), 1e-300)
    gain = dots / med_sq
    shape = 1.0 - np.clip(dots, 0.0, None) ** 2 / (own * med_sq)
    size = math.sqrt(med_sq / CYCLE_POINTS)
    # tempo: against the median duration of the neighbours (a drifting tempo is allowed)
    # the up to six neighbours of every cycle (three either side), as a masked window
    off = np.array([-3, -2, -1, 1, 2, 3])
    nb = np.arange(k)[:, None] + off[None, :]
    inside = (nb >= 0) & (nb < k)
    nbc = np.clip(nb, 0, k - 1)
    has = inside.any(axis=1)
    near = np.where(inside, duration[nbc], np.nan)
    med_nb = _row_nanmedian(np.where(has[:, None], near, 1.0))
    tempo = np.where(has, duration / np.where(has, med_nb, 1.0), 1.0)
    sane = (shape < 0.5) & (np.abs(np.log(np.maximum(tempo, 1e-300))) < math.log(1.5))
    # the line through the sane neighbours' centres (least squares), or their mean
    w = (inside & sane[nbc]).astype(float)
    xs = nb.astype(float)
    s0, s1, s2 = w.sum(axis=1), (w * xs).sum(axis=1), (w * xs * xs).sum(axis=1)
    y = centres[nbc]  # (k, 6, d)
    sy = np.einsum("kn,knd->kd", w, y)
    sxy = np.einsum("kn,knd->kd", w * xs, y)
    det = s0 * s2 - s1 * s1
    line = (s0 >= 2) & (det > 0)
    safe_det = np.where(line, det, 1.0)
    slope = (s0[:, None] * sxy - s1[:, None] * sy) / safe_det[:, None]
    icpt = (s2[:, None] * sy - s1[:, None] * sxy) / safe_det[:, None]
    mean = sy / np.maximum(s0, 1e-300)[:, None]
    pred = np.where(line[:, None], slope * np.arange(k)[:, None] + icpt, mean)
    centre = np.where(s0 > 0, np.linalg.norm(centres - pred, axis=1) / size, math.inf)
    return Cycles(bounds, duration, shape, gain, centre, tempo, curves)
