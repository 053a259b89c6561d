"""Fitting an equivalent pure time delay, y(t) ≈ K x(t − τ) + c, three ways.

Pure functions of arrays. ``x`` is the truth (the flap model's β, known at any instant),
``y`` the estimate. Two cases:

* **Held estimate** (:class:`HeldSignal`): what the control law sees, each value held from
  its availability time to the next. It is piecewise constant and known *exactly* at any
  instant, so the fits evaluate the truth **once** on a grid and shift the estimate
  instead: ``y(t + τ)`` is an exact lookup (:class:`ShiftHeld`).
* **Sampled estimate** on a uniform grid (tests with injected delays): the truth is a
  callable and is evaluated at ``t − τ`` (:class:`ShiftTruth`).

**Why the grid is incommensurate with the sample period.** A held signal on a grid whose
step divides the sample period ``T`` and that starts at a sample instant sees the same set
of ages at every sample: its apparent hold delay is quantised (±T/(2m) for m points per
sample, ±195 µs on the paper's rig at T/8). :func:`incommensurate_step` makes the step
``T / (m + φ)`` with φ the golden-ratio fraction 0.618…, so the grid's phase against
the samples advances by an irrational fraction of ``T`` each step and its ages are
equidistributed over ``[0, T)`` (Weyl); the held signal is then weighted as the
continuous-time signal it is, and the zero-order hold's exact phase delay ``T/2``
appears without bias whatever the grid's starting phase (tested on pure sample-and-hold
records at 8 grid phases, 3 sample rates and 2 rotor speeds).

1. :func:`fit_time_domain`: least squares over τ, with K and c in closed form for each τ.
2. :func:`fit_frequency_domain`: CIFER-style (Tischler & Remple, *Aircraft and Rotorcraft
   System Identification*): H = G_xy / G_xx from overlapped Hann windows of several
   lengths combined into a composite; the band is where γ² ≥ 0.6; τ is the slope of a
   W_γ-weighted phase fit through the origin, with a 1σ.
3. :func:`fit_xcorr`: the peak of the normalised cross-correlation (FFT-based,
   :func:`latency_model.dsp.correlate_full`, as ``scipy.signal.correlate``), refined below one grid step by
   a cosine fit through the peak and its neighbours.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np

from latency_model.dsp import correlate_full, decimate_fir, hann_periodic, next_fast_len

COHERENCE_MIN = 0.6  # usable band: γ² >= 0.6 (CIFER practice, Tischler & Remple)
#: The cross-correlation works on a grid no coarser than this; coarser records are upsampled [s].
XCORR_MAX_STEP_S = 1.0e-3
#: A noise-free record is coherent even where its input has almost no power; there the
#: phase is set by leakage, not by the system. Points whose input power is more than this
#: below the peak are left out of the band [dB].
INPUT_DYNAMIC_RANGE_DB = 40.0
#: Long records are evaluated in chunks of this many points, to bound temporaries [-].
CHUNK_POINTS = 1 << 16
#: Golden-ratio fraction (√5 − 1)/2: the "most irrational" offset for the grid step [-].
GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0


def coherence_weight(coh):
    """CIFER's coherence weighting W_γ = [1.58 (1 − exp(−γ²))]²."""
    return (1.58 * (1.0 - np.exp(-np.asarray(coh, dtype=float)))) ** 2


@dataclass
class DelayFit:
    """A fitted delay.

    Attributes
    ----------
    method : str
        ``"time_domain"``, ``"frequency_domain"`` or ``"xcorr"``.
    tau_s : float
        Equivalent pure delay [s].
    sigma_s : float or None
        1σ uncertainty of ``tau_s`` from the method's own statistics [s].
    gain : float
        K [-].
    offset : float
        c, in the signal's unit.
    extra : dict
        Method-specific details (band, phase intercept, residual...).
    """

    method: str
    tau_s: float
    sigma_s: float | None
    gain: float
    offset: float = 0.0
    extra: dict = field(default_factory=dict)


# -- the estimate and the grid -----------------------------------------------------------
def right_index(knots: np.ndarray, u: np.ndarray) -> np.ndarray:
    """``np.searchsorted(knots, u, side="right")``, by merging when ``u`` is increasing too.

    For a grid ``u`` the ``m`` knots are looked up in the ``n`` instants,
    ``O(m log n + n)``, not each instant in the knots, ``O(n log m)`` with a cache miss
    per step. The same integers either way (tested).

    Parameters
    ----------
    knots : numpy.ndarray, shape (m,)
        Non-decreasing instants [s] (e.g. availability times of a held signal).
    u : array_like, shape (n,)
        Instants to look up [s]; the merge is used when it is 1-D, increasing and at
        least 64 long, plain ``searchsorted`` otherwise.

    Returns
    -------
    numpy.ndarray of int, shape (n,)
        For each ``u[i]`` the number of knots ``<= u[i]``, 0 to ``m``.

    Examples
    --------
    >>> right_index(np.array([0.0, 1.0, 1.0, 2.0]), np.array([-1.0, 0.0, 1.0, 1.5, 3.0])).tolist()
    [0, 1, 3, 3, 4]
    """
    u = np.asarray(u, dtype=float)
    n = u.size
    if n < 64 or u.ndim != 1 or not (np.all(u[1:] >= u[:-1])):
        return np.searchsorted(knots, u, side="right")
    lo, hi = np.searchsorted(knots, (u[0], u[-1]), side="right")
    # knot j in (u[0], u[-1]] counts from the first instant at or after it
    pos = np.searchsorted(u, knots[lo:hi], side="left")
    return lo + np.cumsum(np.bincount(pos, minlength=n)[:n])


@dataclass(frozen=True)
class HeldSignal:
    """A piecewise-constant signal: ``values[k]`` holds from ``t_avail_s[k]`` to the next.

    Parameters
    ----------
    t_avail_s : ndarray
        Increasing availability instants [s].
    values : ndarray
        The held values, same length, in the signal's unit (β [rad] for the estimator).
    """

    t_avail_s: np.ndarray
    values: np.ndarray

    def at(self, t_s) -> np.ndarray:
        """The exact value at instants ``t_s`` (NaN before the first availability).

        Examples
        --------
        >>> h = HeldSignal(np.array([0.0, 1.0]), np.array([5.0, 7.0]))
        >>> h.at(np.array([-0.5, 0.0, 0.99, 1.0, 3.0])).tolist()
        [nan, 5.0, 5.0, 7.0, 7.0]
        """
        t_s = np.asarray(t_s, dtype=float)
        idx = right_index(self.t_avail_s, t_s.reshape(-1)).reshape(t_s.shape) - 1
        out = self.values[np.clip(idx, 0, None)]
        return np.where(idx >= 0, out, np.nan)

    def box(self, t_s, width_s: float, order: int = 1) -> np.ndarray:
        """The held signal averaged by a centred B-spline kernel at instants ``t_s``, exactly.

        ``order = 1`` is the mean over ``[t − w/2, t + w/2]`` (a box of width ``w``);
        ``order = 2`` is that box applied twice (a triangle of half-width ``w``). The
        running integrals of a piecewise-constant signal are piecewise polynomials known
        exactly at any instant, so this is exact: no grid, no quadrature. The kernels are
        zero-phase (they add no delay), and their zeros at multiples of ``1/w`` (double
        zeros for ``order = 2``) remove the hold's spectral images at multiples of the
        sample rate when ``w`` is the sample period; sampled on any grid, those images
        would otherwise alias into the band.

        Parameters
        ----------
        t_s : array_like
            Instants [s]; any shape.
        width_s : float
            Kernel width ``w`` [s], > 0; the sample period removes the hold's images.
        order : {1, 2}
            1: box of width ``w``; 2: triangle of half-width ``w``.

        Returns
        -------
        numpy.ndarray
            The averaged signal at ``t_s``, shape of ``t_s``, in the signal's unit; NaN
            where the kernel reaches before the first availability.

        Examples
        --------
        >>> h = HeldSignal(np.array([0.0, 1.0, 2.0]), np.array([0.0, 1.0, 1.0]))
        >>> h.box(np.array([1.0, 1.25]), 1.0, order=1).tolist()
        [0.5, 0.75]
        >>> h.box(np.array([1.0]), 1.0, order=2).tolist()
        [0.5]
        """
        if order not in (1, 2):
            raise ValueError(f"order = {order!r}: allowed 1 (box) or 2 (triangle)")
        ta = self.t_avail_s
        mean, d, c, e = self._integrals
        t = np.asarray(t_s, dtype=float)

        def integral(u, twice):
            k = right_index(ta, u) - 1
            kk = np.clip(k, 0, None)
            s = u - ta[kk]
            val = e[kk] + c[kk] * s + 0.5 * d[kk] * s * s if twice else c[kk] + d[kk] * s
            return np.where(k >= 0, val, np.nan)

        w = width_s
        out = np.empty(t.shape)
        for a in range(0, t.size, CHUNK_POINTS):  # bounded temporaries on long records
            u = t.reshape(-1)[a:a + CHUNK_POINTS]
            if order == 1:
                v = mean + (integral(u + 0.5 * w, False) - integral(u - 0.5 * w, False)) / w
            else:
                v = mean + (integral(u + w, True) - 2.0 * integral(u, True) + integral(u - w, True)) / (w * w)
            out.reshape(-1)[a:a + CHUNK_POINTS] = v
        return out

    @functools.cached_property
    def _integrals(self):
        """The mean, the deviations from it, and the running integrals ∫ and ∫∫ of the
        deviations at the segment starts (computed once: every :meth:`box` uses them)."""
        ta, v = self.t_avail_s, self.values
        mean = float(np.mean(v))
        d = v - mean  # keeps the running integrals small: their differences are what we want
        dt = np.diff(ta)
        c = np.concatenate(([0.0], np.cumsum(d[:-1] * dt)))           # ∫ at the segment starts
        e = np.concatenate(([0.0], np.cumsum(c[:-1] * dt + 0.5 * d[:-1] * dt * dt)))  # ∫∫
        return mean, d, c, e


def held(t_avail, values, t_grid):
    """Value of a held signal at ``t_grid`` (see :meth:`HeldSignal.at`).

    Parameters
    ----------
    t_avail : array_like, shape (n,)
        Increasing availability instants [s].
    values : array_like, shape (n,)
        Value held from each instant to the next, in the signal's unit.
    t_grid : array_like
        Instants to evaluate at [s].

    Returns
    -------
    numpy.ndarray
        Shape of ``t_grid``; NaN before the first availability.

    Examples
    --------
    >>> held([0.0, 1.0], [5.0, 7.0], [0.5, 1.5]).tolist()
    [5.0, 7.0]
    """
    return HeldSignal(np.asarray(t_avail, dtype=float), np.asarray(values, dtype=float)).at(t_grid)


def uniform_grid(t0: float, t1: float, dt: float) -> np.ndarray:
    """The grid ``t0, t0 + dt, ...`` up to ``t1``.

    Parameters
    ----------
    t0, t1 : float
        First instant and upper end [s], ``t1 >= t0``.
    dt : float
        Step [s], > 0.

    Returns
    -------
    numpy.ndarray
        ``floor((t1 − t0)/dt) + 1`` instants [s]; ``t1`` itself is included when it falls
        on the grid.

    Examples
    --------
    >>> uniform_grid(1.0, 2.0, 0.25).tolist()
    [1.0, 1.25, 1.5, 1.75, 2.0]
    """
    n = int(math.floor((t1 - t0) / dt)) + 1
    return t0 + dt * np.arange(n)


def incommensurate_step(sample_period_s: float, points_per_sample: int = 8) -> float:
    """A grid step ``T / (m + φ)`` that no whole number of steps makes a whole number of
    sample periods (φ = 0.618…, the golden-ratio fraction; see the module docstring).

    Parameters
    ----------
    sample_period_s : float
        Sample period ``T`` of the held signal [s], > 0.
    points_per_sample : int
        ``m``, whole grid points per sample period [-]; default 8, so ``m + φ`` ≈ 8.6
        points per sample.

    Returns
    -------
    float
        Grid step [s].

    Examples
    --------
    >>> round(incommensurate_step(3.125e-3, 4) * 1e6, 3)   # paper rig, ~4.6 points per sample
    676.695
    """
    return sample_period_s / (points_per_sample + GOLDEN)


class ShiftHeld:
    """Truth evaluated once on the grid ``t``; the held estimate is shifted exactly.

    ``pair(τ)`` returns ``(x(t), y(t + τ))``, which compares like ``(x(t − τ), y(t))``.
    The grid must leave room: ``t[-1] + τ`` within the record for every τ tried.

    The fits ask for the same shift more than once (the cross-correlation ends where the
    frequency-domain fit starts; the halves of the record start where the whole did), so
    the shifted estimate of τ = 0 and of the last other τ asked for are kept (read-only),
    and a :meth:`part` takes its slice of them: the same numbers, evaluated once.

    Parameters
    ----------
    estimate : HeldSignal
        The held estimate.
    t : numpy.ndarray
        Uniform grid [s], at least two points.
    x, x_dot : numpy.ndarray
        Truth and its rate on ``t`` (signal unit, and signal unit per second).
    box_s : float or None
        Average the estimate over a centred box of this width [s] (:meth:`HeldSignal.box`,
        the sample period removes the hold's images); None: the held value itself.
    """

    def __init__(self, estimate: HeldSignal, t: np.ndarray, x: np.ndarray, x_dot: np.ndarray,
                 box_s: float | None = None):
        self.estimate = estimate
        self.t = t
        self.x = x
        self.x_dot = x_dot
        self.box_s = box_s
        self.step_s = float(t[1] - t[0])
        self._shifted: dict[float, np.ndarray] = {}  # τ -> y(t + τ): τ = 0 and the last other τ
        self._whole: tuple[ShiftHeld, slice] | None = None  # the pair this is a part of, and where

    def y(self, t_s) -> np.ndarray:
        """The estimate at ``t_s``: held, or its exact centred mean over ``box_s``."""
        return self.estimate.at(t_s) if not self.box_s else self.estimate.box(t_s, self.box_s)

    def pair(self, tau_s: float):
        return self.x, self.shifted(tau_s)

    def shifted(self, tau_s: float) -> np.ndarray:
        """``y(t + tau_s)`` (read-only; kept for τ = 0 and for the last other τ, see the class docstring)."""
        y = self._shifted.get(tau_s)
        if y is None and self._whole is not None:
            whole, sl = self._whole
            y = whole._shifted.get(tau_s)
            y = None if y is None else y[sl]  # elementwise: the part's own numbers
        if y is None:
            y = self.y(self.t + tau_s)
            y.flags.writeable = False
        if tau_s != 0.0:
            self._shifted = {k: v for k, v in self._shifted.items() if k == 0.0}
        self._shifted[tau_s] = y
        return y

    def rate(self, tau_s: float) -> np.ndarray:
        return self.x_dot

    def part(self, sl: slice) -> "ShiftHeld":
        p = ShiftHeld(self.estimate, self.t[sl], self.x[sl], self.x_dot[sl], self.box_s)
        p._whole = (self, sl)
        return p


class ShiftTruth:
    """A sampled estimate ``y`` on the uniform grid ``t``; the truth ``x_fn`` is evaluated at
    ``t − τ`` (exact for a callable truth).

    Parameters
    ----------
    x_fn : callable
        ``x_fn(t) -> x`` at any instants [s], vectorised.
    t : array_like
        Uniform grid [s]; its median step is the grid step.
    y : array_like
        The estimate on ``t``, in the unit of ``x``.
    """

    def __init__(self, x_fn, t: np.ndarray, y: np.ndarray):
        self.x_fn = x_fn
        self.t = np.asarray(t, dtype=float)
        self.y = np.asarray(y, dtype=float)
        self.step_s = float(np.median(np.diff(self.t)))

    def pair(self, tau_s: float):
        return self.x_fn(self.t - tau_s), self.y

    def rate(self, tau_s: float) -> np.ndarray:
        d = 1e-6 * max(self.step_s, 1e-4)
        return (self.x_fn(self.t - tau_s + d) - self.x_fn(self.t - tau_s - d)) / (2 * d)

    def part(self, sl: slice) -> "ShiftTruth":
        return ShiftTruth(self.x_fn, self.t[sl], self.y[sl])


def _lin_gain(xs, y):
    """K, c minimising Σ (y − K xs − c)², and the residual sum of squares."""
    xm, ym = xs.mean(), y.mean()
    dx = xs - xm
    vx = float(np.dot(dx, dx))
    K = float(np.dot(dx, y - ym) / vx) if vx > 0 else 0.0
    c = float(ym - K * xm)
    r = y - K * xs - c
    return K, c, float(np.dot(r, r))


# -- 1. time domain ----------------------------------------------------------------------
def fit_time_domain(x_fn, t, y, tau_max_s: float, tau_min_s: float = 0.0, n_coarse: int = 41) -> DelayFit:
    """Least-squares delay of a sampled ``y`` on the grid ``t`` against the callable truth ``x_fn``.

    Parameters
    ----------
    x_fn : callable
        The truth, ``x_fn(t) -> x`` at any instants [s], vectorised.
    t : array_like
        Uniform grid [s].
    y : array_like
        The estimate on ``t``, in the unit of ``x``.
    tau_max_s, tau_min_s : float
        Delays searched [s], ``tau_min_s < tau_max_s``; ``tau_min_s`` default 0.
    n_coarse : int
        Delays of the coarse scan that brackets the minimum [-]; default 41.

    Returns
    -------
    DelayFit
        As :func:`fit_time_domain_aligned`.

    Examples
    --------
    A 12 ms delay injected into a 2 Hz sine, recovered:

    >>> t = np.arange(0.0, 4.0, 1e-3)
    >>> x_fn = lambda u: np.sin(2 * np.pi * 2.0 * u)
    >>> fit = fit_time_domain(x_fn, t, x_fn(t - 0.012), tau_max_s=0.05)
    >>> round(fit.tau_s * 1e3, 6), round(fit.gain, 6)
    (12.0, 1.0)
    """
    return fit_time_domain_aligned(ShiftTruth(x_fn, t, y), tau_min_s, tau_max_s, n_coarse=n_coarse)


def fit_time_domain_aligned(al, tau_min_s: float, tau_max_s: float, *, n_coarse: int = 41,
                            bracket_s: tuple[float, float] | None = None) -> DelayFit:
    """Least-squares delay: minimise Σ (y(t) − K x(t − τ) − c)² over τ.

    ``al`` is a :class:`ShiftHeld` or :class:`ShiftTruth`. Unless ``bracket_s`` narrows
    it, a coarse scan of ``n_coarse`` delays brackets the minimum, then a bounded scalar
    search refines it. The 1σ uncertainty is the Gauss-Newton one,
    ``σ² = s² / Σ (K x'(t − τ))²`` with ``s²`` the residual variance, inflated for the
    residual's correlation (its lag-one autocorrelation ρ, by ``(1 + ρ)/(1 − ρ)``).

    Parameters
    ----------
    al : ShiftHeld or ShiftTruth
        The aligned pair: ``al.pair(τ)`` gives truth and estimate compared at delay τ.
    tau_min_s, tau_max_s : float
        Delays searched [s], ``tau_min_s < tau_max_s``.
    n_coarse : int
        Delays of the coarse scan [-]; default 41.
    bracket_s : (float, float) or None
        A bracket of the minimum already known [s] (clipped to the search range); it
        replaces the coarse scan.

    Returns
    -------
    DelayFit
        ``method = "time_domain"``; ``extra``: ``rss`` (residual sum of squares, signal
        unit²), ``n`` (points) and ``residual_rho`` (ρ clipped to [0, 0.999]). ``sigma_s``
        is None when the truth has no rate over the window.
    """
    def sse(tau):
        xs, ys = al.pair(tau)
        return _lin_gain(xs, ys)[2]

    if bracket_s is None:
        taus = np.linspace(tau_min_s, tau_max_s, n_coarse)
        costs = np.array([sse(v) for v in taus])
        i = int(np.argmin(costs))
        lo, hi = taus[max(i - 1, 0)], taus[min(i + 1, n_coarse - 1)]
    else:
        lo, hi = max(bracket_s[0], tau_min_s), min(bracket_s[1], tau_max_s)
    from scipy import optimize  # this search only (the run's fits are Gauss-Newton)

    res = optimize.minimize_scalar(sse, bounds=(lo, hi), method="bounded",
                                   options={"xatol": 1e-10 * max(1.0, tau_max_s)})
    tau = float(res.x)
    xs, ys = al.pair(tau)
    K, c, rss = _lin_gain(xs, ys)
    r = ys - K * xs - c
    n = ys.size
    s2 = rss / max(n - 3, 1)
    dx = al.rate(tau)
    rho = float(np.corrcoef(r[:-1], r[1:])[0, 1]) if n > 3 and np.std(r) > 0 else 0.0
    rho = min(max(rho, 0.0), 0.999)
    denom = float(np.dot(K * dx, K * dx))
    sigma = math.sqrt(s2 / denom * (1 + rho) / (1 - rho)) if denom > 0 else None
    return DelayFit("time_domain", tau, sigma, K, c, {"rss": rss, "n": n, "residual_rho": rho})


def score_variance(g, r, max_lag: int) -> float:
    """Variance of ``gᵀr`` for a fixed weight ``g`` and a stationary, correlated error ``r``.

    ``var(gᵀr) = Σ_k R_g(k) c_r(k) w(k)`` over the lags ``|k| <= max_lag``, with ``R_g(k) = Σ_t
    g_t g_{t+k}`` (the weight's own correlation sum), ``c_r(k)`` the biased autocovariance of
    ``r`` pooled over the whole record, and ``w`` the Tukey-Hanning lag window
    ``(1 + cos(πk/L))/2`` (a positive spectral window, so the result is never negative for a
    white ``r``). For white ``r`` it is the textbook ``s² Σ g²``. The autocovariance is
    estimated from every point of the record, so the variance is precise even when ``g`` is
    concentrated on a few stretches of it (e.g. a sweep's ends, where the truth's rate is
    largest), where batch means of the scores have only a few blocks that count.

    Parameters
    ----------
    g : array_like, shape (n,)
        The weight (e.g. a regressor with the others partialled out), any unit.
    r : array_like, shape (n,)
        The error (e.g. the fit residual), any unit; its mean is removed.
    max_lag : int
        ``L``, the largest lag [points], ``1 <= L < n``; several correlation times of ``r``.

    Returns
    -------
    float
        The variance, in (unit of g × unit of r)².

    Examples
    --------
    A white error gives ``σ² Σ g²``; one held for 10 points at a time, about 10 times that
    (the sum of 4000 points is a sum of 400 independent values, each counted 10 times):

    >>> rng = np.random.default_rng(0)
    >>> g = np.ones(4000)
    >>> round(score_variance(g, rng.normal(size=4000), 40) / 4000, 1)
    1.0
    >>> r = np.repeat(rng.normal(size=400), 10)
    >>> round(score_variance(g, r, 40) / (4000 * np.var(r)))
    10
    """
    g = np.asarray(g, dtype=float)
    r = np.asarray(r, dtype=float)
    r = r - r.mean()
    n = r.size
    L = int(min(max(1, max_lag), n - 1))
    nf = next_fast_len(n + L + 1)
    c_r = np.fft.irfft(np.abs(np.fft.rfft(r, nf)) ** 2, nf)[:L + 1] / n  # biased autocovariance
    R_g = np.fft.irfft(np.abs(np.fft.rfft(g, nf)) ** 2, nf)[:L + 1]
    w = 0.5 * (1.0 + np.cos(math.pi * np.arange(L + 1) / (L + 1)))
    return float(c_r[0] * R_g[0] + 2.0 * np.sum(w[1:] * c_r[1:] * R_g[1:]))


def fit_time_domain_linearized(y, x, x_dot, tau_at_s: float, *, block_points: int | None = None,
                               max_lag_points: int | None = None) -> DelayFit:
    """One Gauss-Newton step of the least-squares delay, from the truth at ``t − τ₀``.

    Solves ``y ≈ K x + c − K δ ẋ`` (``x``, ``ẋ`` the truth and its rate at ``t − τ₀``,
    ``τ₀ = tau_at_s``) for ``(K, c, δ)`` by the centred normal equations and returns
    ``τ = τ₀ + δ``. The 1σ is the Gauss-Newton one, ``σ² = s² (AᵀA)⁻¹_δδ``, inflated for the
    residual's lag-one autocorrelation ρ by ``(1 + ρ)/(1 − ρ)``.

    Parameters
    ----------
    y : array_like, shape (n,)
        The estimate on the fit grid, in the signal's unit.
    x, x_dot : numpy.ndarray, shape (n,)
        Truth and its rate at ``t − τ₀`` (signal unit, and signal unit per second).
    tau_at_s : float
        ``τ₀``, the delay the truth was evaluated at [s].
    block_points : int or None
        None: the 1σ as above. Otherwise the 1σ by batch means: δ's error is a weighted sum
        ``gᵀr`` of the residual (``g`` the rate regressor with the truth and the offset
        partialled out), whose variance is estimated as the sum of the squared partial sums
        over consecutive blocks of this many points (blocks longer than the residual's
        correlation count as independent). An AR(1) inflation of the white-noise variance
        badly overstates the error when the residual is a slow, smooth signal (the
        reconstruction's sensor error, filtered by the observer: ρ → 1); batch means do
        not assume its spectrum [-].
    max_lag_points : int or None
        Not None: the 1σ from the residual's autocovariance up to this lag
        (:func:`score_variance`: the error of δ is ``gᵀr``, its variance
        ``Σ_k R_g(k) c_r(k) w(k)``), which supersedes the two above (both are kept in
        ``extra``). It assumes the residual is stationary (12-bit steps through the
        reconstruction and the observer are: the same RMS and autocorrelation along a sweep)
        and pools its autocovariance over the whole record, so it is precise where the
        batch means are dominated by the few blocks at the ends of a sweep [points].

    Returns
    -------
    DelayFit
        ``method = "time_domain"``; ``extra``: ``rss``, ``n``, ``residual_rho``,
        ``step_s`` (δ [s]); with ``block_points`` ``sigma_ar1_s`` (the AR(1) 1σ [s]),
        ``sigma_batch_s`` and ``blocks``; with ``max_lag_points`` ``sigma_hac_s`` and
        ``max_lag_points``. Valid while ``ω δ`` is small against 1 at the signal's frequencies.

    Raises
    ------
    ValueError
        When ``x`` and ``x_dot`` are collinear (no variation of the truth to fit).
    """
    y = np.asarray(y, dtype=float)
    xc = x - x.mean()
    dc = x_dot - x_dot.mean()
    yc = y - y.mean()
    sxx, sxd, sdd = float(np.dot(xc, xc)), float(np.dot(xc, dc)), float(np.dot(dc, dc))
    sxy, sdy = float(np.dot(xc, yc)), float(np.dot(dc, yc))
    det = sxx * sdd - sxd * sxd
    if not det > 0:
        raise ValueError("the truth has no variation over the fit window: no delay to fit")
    a = (sdd * sxy - sxd * sdy) / det   # K
    bb = (sxx * sdy - sxd * sxy) / det  # −K δ
    delta = -bb / a
    r = yc - a * xc - bb * dc
    n = y.size
    rss = float(np.dot(r, r))
    s2 = rss / max(n - 3, 1)
    rr0 = float(np.dot(r[:-1], r[:-1])) * float(np.dot(r[1:], r[1:]))
    rho = float(np.dot(r[:-1], r[1:])) / math.sqrt(rr0) if rr0 > 0 else 0.0
    rho = min(max(rho, 0.0), 0.999)
    var_b = s2 * sxx / det
    sigma = math.sqrt(var_b * (1 + rho) / (1 - rho)) / abs(a)
    c = float(y.mean() - a * x.mean() - bb * x_dot.mean())
    extra = {"rss": rss, "n": n, "residual_rho": rho, "step_s": float(delta)}
    # bb = gᵀ yc with g = (sxx dc − sxd xc) / det; its error is gᵀ r.
    g = (sxx * dc - sxd * xc) / det
    if block_points is not None:
        nb = max(1, n // max(int(block_points), 1))
        scores = np.add.reduceat(g * r, np.linspace(0, n, nb + 1).astype(int)[:-1])
        extra.update({"sigma_ar1_s": sigma, "blocks": int(nb)})
        sigma = math.sqrt(float(np.dot(scores, scores)) * nb / max(nb - 1, 1)) / abs(a)
        extra["sigma_batch_s"] = sigma
    if max_lag_points is not None:
        sigma = math.sqrt(max(score_variance(g, r, max_lag_points), 0.0) * n / max(n - 3, 1)) / abs(a)
        extra.update({"sigma_hac_s": sigma, "max_lag_points": int(max_lag_points)})
    return DelayFit("time_domain", float(tau_at_s + delta), sigma, float(a), c, extra)


def fit_time_domain_gn(t, y, truth, tau0_s: float, *, iterations: int = 2, tol_s: float = 1e-9) -> DelayFit:
    """Least-squares delay by Gauss-Newton on ``(K, c, τ)``, for a held estimate.

    ``y`` is the held estimate on the grid ``t`` (exact values: the grid is not locked to
    the samples) and ``truth(t) -> (x, x_dot)`` the truth at any instants. Each pass
    evaluates the truth once at ``t − τ`` and takes a step of
    :func:`fit_time_domain_linearized`; started from a delay within a grid step (the
    cross-correlation's), the linearisation error is of order ``(ωδ)²`` and one or two
    passes converge to well below a nanosecond. The cost is smooth in τ because the truth
    is what moves: shifting the held estimate instead would make the sampled cost a
    staircase with a local minimum at every edge crossing, whose noise (12-bit
    quantisation through the reconstruction) moves the minimum by tens of µs from one
    grid to the next.

    Parameters
    ----------
    t : array_like, shape (n,)
        Fit grid [s].
    y : array_like, shape (n,)
        Held estimate on ``t``, in the signal's unit.
    truth : callable
        ``truth(t) -> (x, x_dot)`` at any instants [s].
    tau0_s : float
        Starting delay [s], within about a grid step of the answer.
    iterations : int
        Most Gauss-Newton passes [-], ≥ 1; default 2.
    tol_s : float
        Stop when a step is smaller than this [s]; default 1 ns.

    Returns
    -------
    DelayFit
        Of the last pass (:func:`fit_time_domain_linearized`), ``extra["passes"]`` added.
    """
    t = np.asarray(t, dtype=float)
    tau = float(tau0_s)
    for i in range(max(1, iterations)):
        x, xd = truth(t - tau)
        fit = fit_time_domain_linearized(y, np.asarray(x, dtype=float), np.asarray(xd, dtype=float), tau)
        tau = fit.tau_s
        if abs(fit.extra["step_s"]) < tol_s:
            break
    fit.extra["passes"] = i + 1
    return fit


# -- 3. cross-correlation ----------------------------------------------------------------
def normalized_xcorr(x, y, max_lag: int, min_lag: int = 0):
    """Pearson correlation of ``y[n]`` with ``x[n − k]`` over their overlap, for lags
    ``k = min_lag .. max_lag`` (whole samples).

    The products come from one FFT correlation (:func:`latency_model.dsp.correlate_full`,
    ``scipy.signal.correlate``'s), the overlap's sums and sums of squares from cumulative
    sums, so every lag is normalised over its own overlap (the window edges cannot bias
    the peak) at O(n log n).

    Parameters
    ----------
    x, y : array_like, shape (n,)
        Truth and estimate on one uniform grid.
    max_lag, min_lag : int
        Lag range [samples], ``-(n-1) <= min_lag <= max_lag <= n-1``; ``min_lag`` default 0.

    Returns
    -------
    ks : numpy.ndarray of int
        The lags [samples]; positive when ``y`` lags ``x``.
    r : numpy.ndarray
        Correlation coefficient at each lag [-], in [-1, 1]; 0 where an overlap has no
        variance.

    Examples
    --------
    >>> x = np.sin(np.arange(200) / 5.0)
    >>> ks, r = normalized_xcorr(x, np.roll(x, 3), 6)
    >>> int(ks[np.argmax(r)])
    3
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    n = x.size
    mx, my = x.mean(), y.mean()
    x = x - mx  # centring first keeps the cumulative sums well conditioned
    y = y - my
    full = correlate_full(y, x)  # lags -(n-1) .. n-1
    ks = np.arange(min_lag, max_lag + 1)
    sab = full[ks + (n - 1)]
    cy = np.concatenate(([0.0], np.cumsum(y)))
    cy2 = np.concatenate(([0.0], np.cumsum(y * y)))
    cx = np.concatenate(([0.0], np.cumsum(x)))
    cx2 = np.concatenate(([0.0], np.cumsum(x * x)))
    # lag k >= 0: a = y[k:], b = x[:n-k]; k < 0: a = y[:n+k], b = x[-k:]
    a0 = np.where(ks >= 0, ks, 0)
    a1 = np.where(ks >= 0, n, n + ks)
    b0 = np.where(ks >= 0, 0, -ks)
    b1 = np.where(ks >= 0, n - ks, n)
    m = (a1 - a0).astype(float)
    sa, sa2 = cy[a1] - cy[a0], cy2[a1] - cy2[a0]
    sb, sb2 = cx[b1] - cx[b0], cx2[b1] - cx2[b0]
    num = sab - sa * sb / m
    den = np.sqrt(np.maximum(sa2 - sa * sa / m, 0.0) * np.maximum(sb2 - sb * sb / m, 0.0))
    return ks, np.where(den > 0, num / np.where(den > 0, den, 1.0), 0.0)


def fit_xcorr(x_fn, t, y, tau_max_s: float, tau_min_s: float = 0.0) -> DelayFit:
    """Cross-correlation delay of a sampled ``y`` against the callable truth.

    Parameters
    ----------
    x_fn : callable
        The truth, ``x_fn(t) -> x`` at any instants [s], vectorised.
    t : array_like
        Uniform grid [s].
    y : array_like
        The estimate on ``t``, in the unit of ``x``.
    tau_max_s, tau_min_s : float
        Delays searched [s]; ``tau_min_s`` default 0.

    Returns
    -------
    DelayFit
        As :func:`fit_xcorr_aligned`.
    """
    return fit_xcorr_aligned(ShiftTruth(x_fn, t, y), tau_min_s, tau_max_s)


def fit_xcorr_aligned(al, tau_min_s: float, tau_max_s: float) -> DelayFit:
    """Delay at the peak of the cross-correlation of the estimate with the truth on the
    same uniform grid.

    The normalised correlation is computed at whole-step lags; the peak is then
    interpolated below one step by fitting ``R(τ) = A cos(ω (τ − τ*))`` through the
    peak and its two neighbours (exact for a narrow-band correlation, and without the
    bias a parabola has when the peak is only a few steps wide). Grids coarser than
    :data:`XCORR_MAX_STEP_S` are first upsampled (polyphase, linear phase).

    Parameters
    ----------
    al : ShiftHeld or ShiftTruth
        The aligned pair; ``al.pair(0)`` is correlated.
    tau_min_s, tau_max_s : float
        Delays searched [s], widened by one grid step each side.

    Returns
    -------
    DelayFit
        ``method = "xcorr"``, ``sigma_s`` None (the peak has no statistic of its own);
        ``extra``: ``grid_step_s`` [s] and ``peak_correlation`` [-]. K and c are the least
        squares ones at the delay found.

    Examples
    --------
    >>> t = np.arange(0.0, 4.0, 1e-3)
    >>> x_fn = lambda u: np.sin(2 * np.pi * 2.0 * u)
    >>> round(fit_xcorr(x_fn, t, x_fn(t - 0.0123), tau_max_s=0.05).tau_s * 1e3, 3)
    12.3
    """
    x, y = al.pair(0.0)
    dt = al.step_s
    up = int(math.ceil(dt / XCORR_MAX_STEP_S))
    if up > 1:
        from scipy import signal  # only for grids this coarse (0.7 s to import)

        x = signal.resample_poly(x, up, 1)
        y = signal.resample_poly(y, up, 1)
        edge = 20 * up
        x, y = x[edge:-edge], y[edge:-edge]
        dt = dt / up
    k0, k1 = math.floor(tau_min_s / dt) - 1, math.ceil(tau_max_s / dt) + 1
    ks, r = normalized_xcorr(x, y, k1, k0)
    i = int(np.clip(np.argmax(r), 1, r.size - 2))
    rm, r0, rp = r[i - 1], r[i], r[i + 1]
    c = (rm + rp) / (2 * r0) if r0 > 0 else 1.0
    if -1.0 < c < 1.0:
        w = math.acos(c)
        frac = math.atan2(rp - rm, 2 * r0 * math.sin(w)) / w
    else:  # flat or odd peak: parabola
        den = rm - 2 * r0 + rp
        frac = 0.5 * (rm - rp) / den if den < 0 else 0.0
    frac = max(-1.0, min(1.0, frac))
    tau = float((ks[i] + frac) * dt)
    xs, ys = al.pair(tau)
    K, cst, _ = _lin_gain(xs, ys)
    return DelayFit("xcorr", tau, None, K, cst, {"grid_step_s": dt, "peak_correlation": float(r0)})


# -- 2. frequency domain -----------------------------------------------------------------
@dataclass
class FrequencyResponse:
    """A composite frequency response estimate.

    Attributes
    ----------
    f_hz : ndarray
        Frequencies [Hz].
    H : ndarray (complex)
        G_xy / G_xx.
    coherence : ndarray
        γ² [-].
    n_averages : ndarray
        Effective number of averages behind each point [-].
    windows_s : list of float
        Window lengths combined [s].
    gxx : ndarray or None
        Composite input auto-spectrum (signal unit² per Hz), for the input's dynamic
        range in :meth:`band`; None when unknown.
    """

    f_hz: np.ndarray
    H: np.ndarray
    coherence: np.ndarray
    n_averages: np.ndarray
    windows_s: list
    gxx: np.ndarray | None = None

    def band(self, f_lo: float = 0.0, f_hi: float = np.inf, coh_min: float = COHERENCE_MIN) -> np.ndarray:
        """Boolean mask of the usable points.

        Parameters
        ----------
        f_lo, f_hi : float
            Frequency range kept [Hz], inclusive; f = 0 is never usable.
        coh_min : float
            Smallest coherence γ² kept [-]; default :data:`COHERENCE_MIN` (0.6, CIFER
            practice).

        Returns
        -------
        numpy.ndarray of bool
            True where γ² ≥ ``coh_min`` within the range and, when :attr:`gxx` is known,
            the input power is within :data:`INPUT_DYNAMIC_RANGE_DB` of its peak.
        """
        m = (self.coherence >= coh_min) & (self.f_hz >= f_lo) & (self.f_hz <= f_hi) & (self.f_hz > 0)
        if self.gxx is not None:
            m &= self.gxx >= np.nanmax(self.gxx) * 10 ** (-INPUT_DYNAMIC_RANGE_DB / 10)
        return m

    @property
    def magnitude_db(self):
        """|H| [dB]."""
        return 20 * np.log10(np.abs(self.H))

    @property
    def phase_deg(self):
        """Phase, unwrapped from the lowest frequency up [deg]."""
        return np.degrees(np.unwrap(np.angle(self.H)))


def _welch3(x, y, fs_hz: float, nper: int, nov: int, X=None):
    """Welch estimates of G_xx, G_yy and G_xy = conj(X) Y (Hann windows, one FFT per record
    and segment), as ``scipy.signal.welch``/``csd`` give them; ``scipy.signal.csd`` would
    transform each record twice for the three spectra. ``X``: the segments' transforms of ``x`` from an
    earlier call with the same ``x`` and window (returned last), not computed again."""
    step = nper - nov
    n_seg = 1 + (x.size - nper) // step
    win = hann_periodic(nper)  # scipy.signal.windows.hann(nper, sym=False)
    scale = 1.0 / (fs_hz * float(np.sum(win * win)))
    idx = np.arange(nper)[None, :] + step * np.arange(n_seg)[:, None]
    if X is None:
        X = np.fft.rfft(x[idx] * win, axis=1)
    Y = np.fft.rfft(y[idx] * win, axis=1)
    gxx = np.mean(X.real ** 2 + X.imag ** 2, axis=0) * scale
    gyy = np.mean(Y.real ** 2 + Y.imag ** 2, axis=0) * scale
    gxy = np.mean(np.conj(X) * Y, axis=0) * scale
    one_sided = np.full(gxx.shape, 2.0)
    one_sided[0] = 1.0
    if nper % 2 == 0:
        one_sided[-1] = 1.0
    f = np.fft.rfftfreq(nper, 1.0 / fs_hz)
    return f, gxx * one_sided, gyy * one_sided, gxy * one_sided, n_seg, X


def frequency_response(x, y, fs_hz: float, windows_s=None, overlap: float = 0.8, n_freq: int = 400,
                       f_range_hz=None, *, same_x: dict | None = None) -> FrequencyResponse:
    """CIFER-style composite frequency response of ``y`` to ``x`` (uniformly sampled at ``fs_hz``).

    For each window length, Welch estimates of G_xx, G_yy, G_xy with Hann windows and
    ``overlap`` (CIFER uses 80 %) are interpolated to a common log-spaced frequency grid.
    The composite spectra are their averages weighted by each window's coherence and its
    number of averages, so that at each frequency the windows that resolve it best
    dominate; H and γ² come from the composite spectra. Window lengths are rounded up to
    fast FFT sizes (:func:`latency_model.dsp.next_fast_len`, ``scipy.fft.next_fast_len``'s).

    Parameters
    ----------
    x, y : array_like, shape (n,)
        Input and output on one uniform grid (means removed here).
    fs_hz : float
        Sample rate of the grid [Hz].
    windows_s : sequence of float or None
        Window lengths [s]; None: the record length over 2, 3, 5, 8 and 12. Windows
        shorter than 16 samples or longer than the record are dropped.
    overlap : float
        Window overlap, 0 to < 1 [-]; default 0.8 (CIFER's 80 %).
    n_freq : int
        Points of the log-spaced frequency grid [-]; default 400.
    f_range_hz : (float, float) or None
        Grid range [Hz]; None: two bins of the longest window to 0.45 ``fs_hz``.
    same_x : dict or None
        Kept by a caller whose calls pass the same ``x`` array (an aligned pair of which only
        the estimate is shifted): the centred input and its segments' transforms are kept in it
        and not computed again while ``x`` is that array (which must then not be changed in
        place between the calls). None (the default): nothing kept.

    Returns
    -------
    FrequencyResponse
        H (unit of ``y`` over unit of ``x``), γ², effective averages and the composite
        input spectrum; H is NaN and γ² 0 where no window resolves the frequency.
    """
    if same_x is not None and same_x.get("x") is x:
        xc = same_x["centred"]
    else:
        xc = np.asarray(x, dtype=float) - np.mean(x)
        if same_x is not None:
            same_x.clear()
            same_x.update(x=x, centred=xc)
    x = xc
    y = np.asarray(y, dtype=float) - np.mean(y)
    T = x.size / fs_hz
    if windows_s is None:
        windows_s = [T / k for k in (2, 3, 5, 8, 12)]
    windows_s = [w for w in windows_s if w * fs_hz >= 16 and w <= T]
    lo, hi = f_range_hz if f_range_hz is not None else (2.0 / max(windows_s), 0.45 * fs_hz)
    f = np.geomspace(lo, hi, n_freq)
    sxx = np.zeros(n_freq)
    syy = np.zeros(n_freq)
    sxy = np.zeros(n_freq, dtype=complex)
    wsum = np.zeros(n_freq)
    navg = np.zeros(n_freq)
    for w in windows_s:
        nper = min(next_fast_len(int(w * fs_hz)), x.size)
        nov = int(overlap * nper)
        key = ("segments", nper, nov)
        fw, gxx, gyy, gxy, n_seg, X = _welch3(x, y, fs_hz, nper, nov, None if same_x is None else same_x.get(key))
        if same_x is not None:
            same_x[key] = X
        # Welch with 80 % overlap: about n_seg / 2.5 independent averages (Hann).
        n_eff = max(1.0, n_seg / 2.5)
        ok = f >= 2.0 * fs_hz / nper  # a window resolves down to about two bins
        gi_xx = np.interp(f, fw, gxx)
        gi_yy = np.interp(f, fw, gyy)
        gi_xy = np.interp(f, fw, gxy.real) + 1j * np.interp(f, fw, gxy.imag)
        coh = np.abs(gi_xy) ** 2 / np.maximum(gi_xx * gi_yy, 1e-300)
        wt = np.where(ok, coh * n_eff, 0.0)
        sxx += wt * gi_xx
        syy += wt * gi_yy
        sxy += wt * gi_xy
        wsum += wt
        navg += np.where(ok, coh * n_eff * n_eff, 0.0)
    good = wsum > 0
    H = np.where(good, sxy / np.where(sxx > 0, sxx, 1.0), np.nan)
    coh = np.where(good, np.abs(sxy) ** 2 / np.maximum(sxx * syy, 1e-300), 0.0)
    n_avg = np.where(good, navg / np.where(wsum > 0, wsum, 1.0), 0.0)
    gxx_c = np.where(good, sxx / np.where(wsum > 0, wsum, 1.0), 0.0)
    return FrequencyResponse(f, H, np.clip(coh, 0.0, 1.0), n_avg, list(windows_s), gxx_c)


def fit_phase_slope(fr: FrequencyResponse, band_hz=(0.0, np.inf), coh_min: float = COHERENCE_MIN,
                    unwrap: bool = True) -> DelayFit:
    """τ from the slope of a W_γ-weighted straight-line fit of the unwrapped phase vs ω.

    The 1σ uncertainty combines the phase's random error, from the coherence and the
    number of averages (Bendat & Piersol: ``σ_φ² = (1 − γ²) / (2 n γ²)``), with the
    scatter of the fit residuals, and counts the log-spaced points as independent only as
    far as the shortest window resolves them.

    Parameters
    ----------
    fr : FrequencyResponse
        The response to fit.
    band_hz : (float, float)
        Frequency range of the fit [Hz]; default everything.
    coh_min : float
        Smallest coherence γ² used [-]; default :data:`COHERENCE_MIN`.
    unwrap : bool
        Unwrap the phase around a robust first guess of the delay (needed when the
        phase turns by more than π over the band); False when the pair is already
        aligned and the residual phase is small.

    Returns
    -------
    DelayFit
        ``method = "frequency_domain"``, K the W_γ-weighted geometric mean of |H|;
        ``extra``: ``band_hz`` (used points' range [Hz]), ``n_points``,
        ``n_independent`` and ``phase_rms_residual_deg`` [deg].

    Raises
    ------
    ValueError
        With fewer than 4 usable points in the band.
    """
    m = fr.band(*band_hz, coh_min=coh_min)
    if m.sum() < 4:
        raise ValueError(f"only {int(m.sum())} frequency points with coherence >= {coh_min} in the band "
                         f"{band_hz} Hz: not enough to fit a delay")
    f = fr.f_hz[m]
    w_ = 2 * math.pi * f
    W = coherence_weight(fr.coherence[m])
    if unwrap:
        # Unwrap from a robust guess of the delay (the weighted median of the group delay
        # between neighbouring points), so one bad low-frequency point cannot slip 2π.
        dph = np.angle(fr.H[m][1:] / fr.H[m][:-1])
        gd = -dph / np.diff(w_)
        order = np.argsort(gd)
        cw = np.cumsum(np.minimum(W[1:], W[:-1])[order])
        tau_g = float(gd[order][np.searchsorted(cw, 0.5 * cw[-1])])
        ph = np.angle(fr.H[m] * np.exp(1j * w_ * tau_g)) - w_ * tau_g
    else:
        ph = np.angle(fr.H[m])
    # A pure delay with K > 0 has zero phase at ω = 0: fit the slope through the origin,
    # which also keeps poorly resolved low frequencies from levering the slope.
    sww = float(np.sum(W * w_ * w_))
    slope = float(np.sum(W * w_ * ph)) / sww
    resid = ph - slope * w_
    # 1σ: the sandwich variance of the weighted slope with each point's random phase error
    # (Bendat & Piersol: var φ = (1 − γ²) / (2 n γ²)), or with the residual scatter if that
    # is larger (model error), inflated because neighbouring points are not independent:
    # only (band / resolution of the shortest window) of them are.
    coh = np.clip(fr.coherence[m], 1e-6, 1 - 1e-12)
    var_phi = (1 - coh) / (2 * np.maximum(fr.n_averages[m], 1.0) * coh)
    var_phi = np.maximum(var_phi, resid ** 2 / 3.0)
    var_slope = float(np.sum(W * W * w_ * w_ * var_phi)) / (sww * sww)
    res_hz = 1.0 / min(fr.windows_s)
    n_ind = max(3.0, (f.max() - f.min()) / res_hz)
    inflate = max(1.0, m.sum() / n_ind)
    sigma = math.sqrt(var_slope * inflate)
    gain = float(np.exp(np.average(np.log(np.abs(fr.H[m])), weights=W)))
    return DelayFit("frequency_domain", -slope, sigma, gain, 0.0,
                    {"band_hz": [float(f.min()), float(f.max())], "n_points": int(m.sum()),
                     "n_independent": n_ind, "phase_rms_residual_deg": math.degrees(float(np.sqrt(
                         np.average(resid ** 2, weights=W))))})


def fit_frequency_domain(x_fn, t, y, band_hz=(0.0, np.inf), windows_s=None, iterations: int = 8,
                         coh_min: float = COHERENCE_MIN):
    """Frequency-domain delay of a sampled ``y`` on the uniform grid ``t`` against the callable truth ``x_fn``.

    Parameters
    ----------
    x_fn : callable
        The truth, ``x_fn(t) -> x`` at any instants [s], vectorised.
    t : array_like
        Uniform grid [s].
    y : array_like
        The estimate on ``t``, in the unit of ``x``.
    band_hz, windows_s, iterations, coh_min
        As :func:`fit_frequency_domain_aligned`.

    Returns
    -------
    fit : DelayFit
    response : FrequencyResponse
        As :func:`fit_frequency_domain_aligned`.
    """
    return fit_frequency_domain_aligned(ShiftTruth(x_fn, t, y), band_hz, windows_s=windows_s,
                                        iterations=iterations, coh_min=coh_min)


def fit_frequency_domain_aligned(al, band_hz=(0.0, np.inf), *, tau0_s: float = 0.0, windows_s=None,
                                 iterations: int = 8, coh_min: float = COHERENCE_MIN,
                                 tol_s: float = 1e-9, decimate: int = 1):
    """Frequency-domain delay from the aligned pair ``al`` (:class:`ShiftHeld` or
    :class:`ShiftTruth`).

    A windowed spectral estimate of a delayed chirp is biased in proportion to the delay:
    each window sees the input and the output at times ``τ`` apart, and over a window a
    chirp is not stationary. So the pair is first aligned by the delay found so far
    (``tau0_s`` to start with, e.g. the cross-correlation's), the residual delay is
    fitted from the phase slope, and the two are added; a few passes remove the bias.
    Returns the :class:`DelayFit` and the final :class:`FrequencyResponse` of the
    estimate against the *unshifted* truth.

    ``decimate > 1`` first low-passes and decimates both records by that factor (the same
    linear-phase FIR on both, its delay compensated: ``scipy.signal.decimate`` with
    ``zero_phase``), which leaves H unchanged below the new Nyquist frequency and makes
    the spectra that much cheaper; keep the band well below it.

    Parameters
    ----------
    al : ShiftHeld or ShiftTruth
        The aligned pair.
    band_hz : (float, float)
        Frequency range of the phase fit [Hz]; default everything.
    tau0_s : float
        Starting delay [s]; 0 (the default) also unwraps the first pass's phase.
    windows_s : sequence of float or None
        Window lengths [s] (:func:`frequency_response`).
    iterations : int
        Most align-and-fit passes [-], ≥ 1; default 8.
    coh_min : float
        Smallest coherence γ² used [-]; default :data:`COHERENCE_MIN`.
    tol_s : float
        Stop when a pass's residual delay is below this [s]; default 1 ns.
    decimate : int
        Decimation factor before the spectra [-], ≥ 1.

    Returns
    -------
    fit : DelayFit
        The total delay, ``extra["passes"]`` added; the 1σ and band are the last pass's.
    response : FrequencyResponse
        Of the estimate against the unshifted truth.
    """
    fs = 1.0 / al.step_s / max(1, decimate)
    tau = float(tau0_s)
    fit = None
    # A held estimate is what is shifted: the truth, and so its decimation and its spectra, stay the same.
    x_in, x_dec, same_x = None, None, {}
    for i in range(max(1, iterations)):
        aligned_by = tau
        x, y = al.pair(tau)
        if decimate > 1:
            if x is not x_in:
                x_in, x_dec = x, decimate_fir(x, decimate)  # scipy.signal.decimate(..., ftype="fir", zero_phase=True)
            x = x_dec
            y = decimate_fir(y, decimate)
        fr = frequency_response(x, y, fs, windows_s, same_x=same_x)
        # Unwrap only while the residual phase may be large.
        fit = fit_phase_slope(fr, band_hz, coh_min, unwrap=(i == 0 and tau0_s == 0.0))
        tau += fit.tau_s
        if abs(fit.tau_s) < tol_s:
            break
    fit.extra["passes"] = i + 1
    fit.tau_s = tau
    # The last response was of the pair aligned by ``aligned_by``: put that delay back, so
    # the response is of the estimate against the unshifted truth (for plots and models).
    fr.H = fr.H * np.exp(-2j * math.pi * fr.f_hz * aligned_by)
    return fit, fr


def pure_delay_response(f_hz, K, tau_s):
    """Frequency response of a pure delay, ``K e^{−j2πfτ}``.

    Parameters
    ----------
    f_hz : array_like
        Frequencies [Hz].
    K : float
        Gain [-].
    tau_s : float
        Delay τ [s].

    Returns
    -------
    numpy.ndarray of complex
        Shape of ``f_hz`` [-].
    """
    return K * np.exp(-2j * math.pi * np.asarray(f_hz) * tau_s)


def loes_response(f_hz, K, tau_s, T_s):
    """Frequency response of a low-order equivalent system, ``K e^{−sτ}/(Ts + 1)`` at s = j2πf.

    Parameters
    ----------
    f_hz : array_like
        Frequencies [Hz].
    K : float
        Gain [-].
    tau_s : float
        Delay τ [s].
    T_s : float
        First-order lag T [s], ≥ 0.

    Returns
    -------
    numpy.ndarray of complex
        Shape of ``f_hz`` [-].

    Examples
    --------
    At f = 1/(2πT) the lag adds −45°:

    >>> T = 0.01
    >>> round(float(np.degrees(np.angle(loes_response(1 / (2 * np.pi * T), 1.0, 0.0, T)))), 6)
    -45.0
    """
    s = 2j * math.pi * np.asarray(f_hz)
    return K * np.exp(-s * tau_s) / (T_s * s + 1.0)
