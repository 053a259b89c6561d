"""Fitting an equivalent pure time delay, y(t) ≈ K x(t − τ) + c, three ways.

Pure functions of arrays and a truth callable. ``x_fn(t)`` gives the true signal at any
instant (the flap model's state is available between its steps); the estimate ``y`` is
either a *held* signal (each value holds from its availability time to the next one, as
the control law sees it) or a set of *samples* at given instants. Held signals are put on
a dense uniform grid first; that is where their hold delay (about half a sample period)
comes from, and it is part of the delay a control designer must see.

1. :func:`fit_time_domain`: least squares over τ (fractional: ``x_fn`` is evaluated at
   ``t − τ``), with K and c solved in closed form for each τ.
2. :func:`frequency_response` and :func:`fit_phase_slope`: CIFER-style (Tischler &
   Remple, *Aircraft and Rotorcraft System Identification*): H = G_xy / G_xx from overlapped
   Hann windows of several lengths, combined into a composite; the usable band is where the
   coherence γ² ≥ 0.6; τ is the slope of a phase fit weighted by
   ``W_γ = [1.58 (1 − exp(−γ²))]²``, with a 1σ uncertainty.
3. :func:`fit_xcorr`: the peak of the cross-correlation, found on the grid and refined
   below one grid step by parabolic interpolation of the correlation evaluated at
   fractional lags.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import optimize, signal

COHERENCE_MIN = 0.6  # usable band: γ² >= 0.6 (CIFER practice, Tischler & Remple)
#: The cross-correlation works on a grid no coarser than this; coarser records are upsampled [s].
XCORR_MAX_STEP_S = 1.0e-3


def coherence_weight(coh):
    """CIFER's coherence weighting W_γ = [1.58 (1 − exp(−γ²))]²."""
    return (1.58 * (1.0 - np.exp(-np.asarray(coh, dtype=float)))) ** 2


@dataclass
class DelayFit:
    """A fitted delay.

    Attributes
    ----------
    method : str
    tau_s : float
        Equivalent pure delay [s].
    sigma_s : float or None
        1σ uncertainty of ``tau_s`` [s], where the method gives one.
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


# -- putting an estimate on a grid -------------------------------------------------------
def held(t_avail, values, t_grid):
    """Value of a held signal at ``t_grid``: each value holds from its availability time.

    Before the first availability the signal is NaN."""
    t_avail = np.asarray(t_avail, dtype=float)
    idx = np.searchsorted(t_avail, np.asarray(t_grid, dtype=float), side="right") - 1
    v = np.asarray(values, dtype=float)
    out = v[np.clip(idx, 0, None)]
    return np.where(idx >= 0, out, np.nan)


def uniform_grid(t0: float, t1: float, dt: float) -> np.ndarray:
    n = int(math.floor((t1 - t0) / dt)) + 1
    return t0 + dt * np.arange(n)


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
    """Least-squares delay: minimise Σ (y(t) − K x(t − τ) − c)² over τ.

    ``t``, ``y``: the estimate on its grid (uniform for held signals, the sample instants
    otherwise). A coarse scan of ``n_coarse`` delays brackets the minimum, then a bounded
    scalar search refines it. The 1σ uncertainty is the Gauss-Newton one,
    ``σ² = s² / Σ (K x'(t − τ))²`` with ``s²`` the residual variance, inflated for the
    residual's correlation (its lag-one autocorrelation ρ, by ``(1 + ρ)/(1 − ρ)``).
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)

    def sse(tau):
        return _lin_gain(x_fn(t - tau), y)[2]

    taus = np.linspace(tau_min_s, tau_max_s, n_coarse)
    costs = np.array([sse(v) for v in taus])
    i = int(np.argmin(costs))
    lo, hi = taus[max(i - 1, 0)], taus[min(i + 1, n_coarse - 1)]
    res = optimize.minimize_scalar(sse, bounds=(lo, hi), method="bounded",
                                   options={"xatol": 1e-10 * max(1.0, tau_max_s)})
    tau = float(res.x)
    xs = x_fn(t - tau)
    K, c, rss = _lin_gain(xs, y)
    r = y - K * xs - c
    n = y.size
    s2 = rss / max(n - 3, 1)
    dt = 1e-6 * max(tau_max_s, 1e-3)
    dx = (x_fn(t - tau + dt) - x_fn(t - tau - dt)) / (2 * dt)
    rho = float(np.corrcoef(r[:-1], r[1:])[0, 1]) if n > 3 and np.std(r) > 0 else 0.0
    rho = min(max(rho, 0.0), 0.999)
    denom = float(np.dot(K * dx, K * dx))
    sigma = math.sqrt(s2 / denom * (1 + rho) / (1 - rho)) if denom > 0 else None
    return DelayFit("time_domain", tau, sigma, K, c, {"rss": rss, "n": n, "residual_rho": rho})


# -- 3. cross-correlation ----------------------------------------------------------------
def normalized_xcorr(x, y, max_lag: int, min_lag: int = 0):
    """Pearson correlation of ``y[n]`` with ``x[n - k]`` over their overlap, for lags
    ``k = min_lag .. max_lag`` (whole samples). Normalising at each lag keeps the window
    edges from biasing the peak."""
    n = x.size
    ks = np.arange(min_lag, max_lag + 1)
    out = np.empty(ks.size)
    for j, k in enumerate(ks):
        if k >= 0:
            a, b = y[k:], x[: n - k]
        else:
            a, b = y[: n + k], x[-k:]
        a = a - a.mean()
        b = b - b.mean()
        d = math.sqrt(float(np.dot(a, a)) * float(np.dot(b, b)))
        out[j] = float(np.dot(a, b)) / d if d > 0 else 0.0
    return ks, out


def fit_xcorr(x_fn, t, y, tau_max_s: float, tau_min_s: float = 0.0) -> DelayFit:
    """Delay at the peak of the cross-correlation of ``y`` with the truth sampled on the
    same uniform grid ``t``.

    The normalised correlation is computed at whole-sample lags; the peak is then
    interpolated below one sample by fitting ``R(τ) = A cos(ω (τ − τ*))`` through the
    peak and its two neighbours (exact for a narrow-band correlation, and without the
    bias a parabola has when the peak is only a few samples wide)."""
    t = np.asarray(t, dtype=float)
    y_in = y
    y = np.asarray(y, dtype=float)
    dt = float(np.median(np.diff(t)))
    x = x_fn(t)
    up = int(math.ceil(dt / XCORR_MAX_STEP_S))
    if up > 1:
        # Band-limited (polyphase, linear-phase) upsampling of both records, so the peak
        # is interpolated on a fine grid; the ends, where the filter rings, are dropped.
        x = signal.resample_poly(x, up, 1)
        y = signal.resample_poly(y, up, 1)
        edge = 20 * up
        x, y = x[edge:-edge], y[edge:-edge]
        dt = dt / up
    k0, k1 = math.floor(tau_min_s / dt) - 1, math.ceil(tau_max_s / dt) + 1
    ks, r = normalized_xcorr(x, y, k1, k0)
    i = int(np.clip(np.argmax(r), 1, r.size - 2))
    rm, r0, rp = r[i - 1], r[i], r[i + 1]
    frac = 0.0
    c = (rm + rp) / (2 * r0) if r0 > 0 else 1.0
    if -1.0 < c < 1.0:
        w = math.acos(c)
        frac = math.atan2(rp - rm, 2 * r0 * math.sin(w)) / w
    else:  # flat or odd peak: parabola
        den = rm - 2 * r0 + rp
        frac = 0.5 * (rm - rp) / den if den < 0 else 0.0
    frac = max(-1.0, min(1.0, frac))
    tau = (ks[i] + frac) * dt
    K, cst, _ = _lin_gain(x_fn(t - tau), np.asarray(y_in, dtype=float))
    return DelayFit("xcorr", float(tau), None, K, cst, {"grid_step_s": dt, "peak_correlation": float(r0)})


# -- 2. frequency domain -----------------------------------------------------------------
@dataclass
class FrequencyResponse:
    """A composite frequency response estimate.

    Attributes
    ----------
    f_hz : ndarray
    H : ndarray (complex)
        G_xy / G_xx.
    coherence : ndarray
        γ² [-].
    n_averages : ndarray
        Effective number of averages behind each point.
    windows_s : list of float
        Window lengths combined [s].
    """

    f_hz: np.ndarray
    H: np.ndarray
    coherence: np.ndarray
    n_averages: np.ndarray
    windows_s: list

    def band(self, f_lo: float = 0.0, f_hi: float = np.inf, coh_min: float = COHERENCE_MIN) -> np.ndarray:
        """Boolean mask of the usable points: coherence ≥ ``coh_min`` within [f_lo, f_hi]."""
        return (self.coherence >= coh_min) & (self.f_hz >= f_lo) & (self.f_hz <= f_hi) & (self.f_hz > 0)

    @property
    def magnitude_db(self):
        return 20 * np.log10(np.abs(self.H))

    @property
    def phase_deg(self):
        """Phase, unwrapped from the lowest frequency up [deg]."""
        return np.degrees(np.unwrap(np.angle(self.H)))


def _welch3(x, y, fs_hz: float, nper: int, nov: int):
    """Welch estimates of G_xx, G_yy and G_xy = conj(X) Y (Hann windows, one FFT per record
    and segment), as ``scipy.signal.welch``/``csd`` give them."""
    step = nper - nov
    n_seg = 1 + (x.size - nper) // step
    win = signal.windows.hann(nper, sym=False)
    scale = 1.0 / (fs_hz * float(np.sum(win * win)))
    idx = np.arange(nper)[None, :] + step * np.arange(n_seg)[:, None]
    X = np.fft.rfft(x[idx] * win, axis=1)
    Y = np.fft.rfft(y[idx] * win, axis=1)
    gxx = np.mean(np.abs(X) ** 2, axis=0) * scale
    gyy = np.mean(np.abs(Y) ** 2, axis=0) * scale
    gxy = np.mean(np.conj(X) * Y, axis=0) * scale
    one_sided = np.full(gxx.shape, 2.0)
    one_sided[0] = 1.0
    if nper % 2 == 0:
        one_sided[-1] = 1.0
    f = np.fft.rfftfreq(nper, 1.0 / fs_hz)
    return f, gxx * one_sided, gyy * one_sided, gxy * one_sided, n_seg


def frequency_response(x, y, fs_hz: float, windows_s=None, overlap: float = 0.8, n_freq: int = 400,
                       f_range_hz=None) -> FrequencyResponse:
    """CIFER-style composite frequency response of ``y`` to ``x`` (uniformly sampled at ``fs_hz``).

    For each window length, Welch estimates of G_xx, G_yy, G_xy with Hann windows and
    ``overlap`` (CIFER uses 80 %) are interpolated to a common log-spaced frequency grid.
    The composite spectra are their averages weighted by each window's coherence and its
    number of averages, so that at each frequency the windows that resolve it best
    dominate; H and γ² come from the composite spectra.
    """
    x = np.asarray(x, dtype=float) - np.mean(x)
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
        nper = int(w * fs_hz)
        nov = int(overlap * nper)
        fw, gxx, gyy, gxy, n_seg = _welch3(x, y, fs_hz, nper, nov)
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
    return FrequencyResponse(f, H, np.clip(coh, 0.0, 1.0), n_avg, list(windows_s))


def fit_phase_slope(fr: FrequencyResponse, band_hz=(0.0, np.inf), coh_min: float = COHERENCE_MIN,
                    unwrap: bool = True) -> DelayFit:
    """τ from the slope of a W_γ-weighted straight-line fit of the unwrapped phase vs ω.

    The 1σ uncertainty combines the phase's random error, from the coherence and the
    number of averages (Bendat & Piersol: ``σ_φ² = (1 − γ²) / (2 n γ²)``), with the
    scatter of the fit residuals, and counts the log-spaced points as independent only as
    far as the shortest window resolves them.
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
    """Frequency-domain delay of ``y`` (on the uniform grid ``t``) against the truth ``x_fn``.

    A windowed spectral estimate of a delayed chirp is biased in proportion to the delay:
    each window sees the input and the output at times ``τ`` apart, and over a window a
    chirp is not stationary. So the truth is first shifted by the delay found so far
    (``x_fn`` is exact at any instant), the residual delay is fitted from the phase slope,
    and the two are added; a few passes remove the bias. Returns the
    :class:`DelayFit` and the final :class:`FrequencyResponse` of ``y`` against the
    *unshifted* truth.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    fs = 1.0 / float(np.median(np.diff(t)))
    tau = 0.0
    fit = None
    for i in range(max(1, iterations)):
        fr = frequency_response(x_fn(t - tau), y, fs, windows_s)
        # After the first pass the residual phase is small: no unwrapping needed.
        fit = fit_phase_slope(fr, band_hz, coh_min, unwrap=(i == 0))
        tau += fit.tau_s
        if abs(fit.tau_s) < 1e-9:
            break
    fit.tau_s = tau
    fr = frequency_response(x_fn(t - tau), y, fs, windows_s)
    # Put the delay back into the response for plots and model fits.
    fr.H = fr.H * np.exp(-2j * math.pi * fr.f_hz * tau)
    return fit, fr


# -- model fits with the CIFER cost ------------------------------------------------------
def cifer_cost(fr: FrequencyResponse, mask, H_model) -> float:
    """J = (20/n) Σ W_γ [(Δ|H| dB)² + 0.01745 (Δ∠H deg)²] over the points in ``mask``."""
    Hm = fr.H[mask]
    W = coherence_weight(fr.coherence[mask])
    dmag = 20 * np.log10(np.abs(Hm)) - 20 * np.log10(np.abs(H_model))
    dph = np.degrees(np.angle(Hm / H_model))  # wrapped difference
    n = int(mask.sum())
    return float(20.0 / n * np.sum(W * (dmag ** 2 + 0.01745 * dph ** 2)))


def pure_delay_response(f_hz, K, tau_s):
    return K * np.exp(-2j * math.pi * np.asarray(f_hz) * tau_s)


def loes_response(f_hz, K, tau_s, T_s):
    s = 2j * math.pi * np.asarray(f_hz)
    return K * np.exp(-s * tau_s) / (T_s * s + 1.0)


def fit_models(fr: FrequencyResponse, mask, tau0_s: float) -> dict:
    """Fit K e^{−τs} and the low-order equivalent K e^{−τs}/(Ts+1) by minimising the CIFER cost."""
    f = fr.f_hz[mask]
    K0 = float(np.exp(np.mean(np.log(np.abs(fr.H[mask])))))

    def j_pd(p):
        return cifer_cost(fr, mask, pure_delay_response(f, p[0], p[1]))

    r_pd = optimize.minimize(j_pd, [K0, tau0_s], method="Nelder-Mead",
                             options={"xatol": 1e-9, "fatol": 1e-10, "maxiter": 4000})

    def j_loes(p):
        return cifer_cost(fr, mask, loes_response(f, p[0], p[1], abs(p[2])))

    best = None
    for T0 in (1e-4, 1e-3, 0.3 * tau0_s):
        r = optimize.minimize(j_loes, [r_pd.x[0], tau0_s - T0, T0], method="Nelder-Mead",
                              options={"xatol": 1e-10, "fatol": 1e-10, "maxiter": 8000})
        if best is None or r.fun < best.fun:
            best = r
    K, tau, T = best.x[0], best.x[1], abs(best.x[2])
    return {"pure_delay": {"K": float(r_pd.x[0]), "tau_s": float(r_pd.x[1]), "cost": float(r_pd.fun)},
            "loes": {"K": float(K), "tau_s": float(tau), "T_s": float(T), "cost": float(best.fun)}}
