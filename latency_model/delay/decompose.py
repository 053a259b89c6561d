"""Where the fitted delay comes from: timeline terms, the hold, the observer and the sensors.

A held estimate of a linear, sampled observer relates to the truth, below the sampling
Nyquist frequency, as

    Ĥ(f) = H_obs(f) · H_sensor(f) · e^{−j2πf·age} · ZOH(f),   ZOH(f) = sinc(fT) e^{−jπfT}

so its phase delay is ``age + T/2 + τ_obs(f) + τ_sensor(f)``. ``age`` (sample instant to
availability) splits along the timeline into A/D sample age, transport and compute; the
hold adds exactly ``T/2`` (for uneven intervals Δ_k, the time-weighted mean age of the
held value, ``Σ Δ_k²/2 / Σ Δ_k``). The two frequency-dependent terms enter each fit with
that fit's own weighting of frequencies, to first order in the phase:

* time-domain least squares and the cross-correlation peak weight ``τ(f)`` by
  ``f² S_xx(f)`` (S_xx the truth's power spectrum): minimising ``∫ |y − K x(t−τ)|²`` is
  minimising ``Σ S_xx |Ĥ − K e^{−jωτ}|²``, whose stationarity condition is
  ``Σ S_xx ω² (τ(ω) − τ) ≈ 0``;
* the frequency-domain phase slope through the origin weights ``τ(f)`` by ``W_γ f²`` on
  its log-spaced band points.

The observer term comes from the discrete filter itself: for the least-squares methods, the
filter run on the exact truth at the update instants and fitted by the same synchronous least
squares as the estimate (:func:`observer_on_truth`; exact in the phase, where the f² S_xx
mean of the analytic delay is first order); for the phase slope, its transfer function
(:func:`observer_delay_s`) weighted by ``W_γ f²``. The sensor term (A/D skew and quantisation through the
ill-conditioned reconstruction, position errors, neglected terms) is what the *measured*
sample-synchronous delay of the estimate (β̂_k against β at its sample instant, no hold)
adds to the observer's analytic one, measured with the same weighting.
"""

from __future__ import annotations

import math

import numpy as np

from latency_model.delay.fit import coherence_weight, frequency_response
from latency_model.dsp import next_fast_len
from latency_model.physics.complementary import ComplementaryFilter
from latency_model.physics.observer import filter_matrices


def observer_response(obs, omega_rad_s: float, dt_s: float, f_hz) -> np.ndarray:
    """Frequency response β̂_k / β(t_k) of the discrete observer with consistent inputs
    (β_r = β, β̈_r = β̈), for its configured gains and discretisation.

    With ``y_k = Φ y_{k−1} + G (u_k + u_{k−1})`` (Tustin) or ``G u_{k−1}`` (ZOH) and
    ``u = (Ω²β, β̈) = (Ω², −ω²) e^{jωt}``: ``Y = (I − Φ z⁻¹)⁻¹ G u d(z)``.

    Parameters
    ----------
    obs : KinematicObserver or ObserverSpec-like
        Anything with ``k1``, ``k2`` (gains per rev [-]) and ``method``
        (``"tustin"`` or ``"zoh"``), as the run's observer has.
    omega_rad_s : float
        Rotor speed Ω [rad/s], > 0.
    dt_s : float
        Observer step, the sample period [s].
    f_hz : array_like
        Frequencies [Hz], below the sampling Nyquist frequency ``1/(2 dt_s)``.

    Returns
    -------
    numpy.ndarray of complex
        The response at each frequency [-], at least 1-D.
    """

    K1, K2 = obs.k1 * omega_rad_s, obs.k2 * omega_rad_s
    P, G = filter_matrices(K1, K2, omega_rad_s, dt_s, obs.method)
    P, G = np.array(P, dtype=float), np.array(G, dtype=float)
    w = 2 * math.pi * np.atleast_1d(np.asarray(f_hz, dtype=float))
    zi = np.exp(-1j * w * dt_s)  # z⁻¹
    u0, u1 = omega_rad_s ** 2, -w * w
    drive = (1 + zi) if obs.method == "tustin" else zi
    g0 = (G[0, 0] * u0 + G[0, 1] * u1) * drive
    g1 = (G[1, 0] * u0 + G[1, 1] * u1) * drive
    # (I − Φ z⁻¹)⁻¹ row 0, by the 2×2 inverse
    a, b = 1 - P[0, 0] * zi, -P[0, 1] * zi
    c, d = -P[1, 0] * zi, 1 - P[1, 1] * zi
    y0 = (d * g0 - b * g1) / (a * d - b * c)
    return y0 / omega_rad_s ** 2


def observer_delay_s(obs, omega_rad_s: float, dt_s: float, f_hz) -> np.ndarray:
    """Phase delay of the discrete observer, ``−∠H_obs(f) / (2πf)``.

    Parameters
    ----------
    obs : KinematicObserver or ObserverSpec-like
        As :func:`observer_response`.
    omega_rad_s : float
        Rotor speed Ω [rad/s].
    dt_s : float
        Observer step [s].
    f_hz : array_like
        Frequencies [Hz], > 0.

    Returns
    -------
    numpy.ndarray
        Phase delay at each frequency [s] (the phase wrapped to ±π, so valid while it
        is under half a period).
    """
    w = 2 * math.pi * np.atleast_1d(np.asarray(f_hz, dtype=float))
    return -np.angle(observer_response(obs, omega_rad_s, dt_s, f_hz)) / w


def lsq_weights(x_grid, step_s: float, f_max_hz: float):
    """Frequencies and the time-domain fit's weights ``f² S_xx(f)`` of the truth on its grid (periodogram, no taper).

    Parameters
    ----------
    x_grid : array_like, shape (n,)
        The truth on the fit's uniform grid, in its unit (β [rad]).
    step_s : float
        Grid step [s].
    f_max_hz : float
        Frequencies kept are ``0 < f < f_max_hz`` [Hz] (the sampling Nyquist frequency).

    Returns
    -------
    f : numpy.ndarray
        Frequencies of the periodogram [Hz].
    weights : numpy.ndarray
        ``f² |X(f)|²`` at each, unnormalised (only ratios matter, :func:`weighted`).
    """
    x = np.asarray(x_grid, dtype=float)
    # No taper: the least-squares fit weighs every instant of the window alike, and for a
    # sweep the instant sets the frequency (a Hann taper would take weight from both ends of it).
    x = x - x.mean()
    n = next_fast_len(x.size)
    X = np.fft.rfft(x, n)
    f = np.fft.rfftfreq(n, step_s)
    keep = (f > 0) & (f < f_max_hz)
    return f[keep], (X.real[keep] ** 2 + X.imag[keep] ** 2) * f[keep] ** 2


def fd_weights(fr, mask):
    """Frequencies and the phase-slope fit's weights ``W_γ f²`` on its band points.

    Parameters
    ----------
    fr : FrequencyResponse
        The response the phase slope was fitted to.
    mask : numpy.ndarray of bool
        Its band points.

    Returns
    -------
    f : numpy.ndarray
        Band frequencies [Hz].
    weights : numpy.ndarray
        ``W_γ f²`` at each [Hz²], unnormalised.
    """
    f = fr.f_hz[mask]
    return f, coherence_weight(fr.coherence[mask]) * f * f


def weighted(tau_f, weights) -> float:
    """Weighted mean of a frequency-dependent delay, ``Σ w τ / Σ w``.

    Parameters
    ----------
    tau_f : array_like
        Delay at each frequency [s].
    weights : array_like
        A fit's weight at each frequency (:func:`lsq_weights`, :func:`fd_weights`), ≥ 0.

    Returns
    -------
    float
        The delay that fit sees [s].

    Examples
    --------
    >>> weighted(np.array([1e-3, 3e-3]), np.array([3.0, 1.0]))
    0.0015
    """
    return float(np.sum(weights * tau_f) / np.sum(weights))


def synchronous_delay_lsq(x, x_dot, y) -> float:
    """Delay of samples ``y_k`` against the truth at the same instants, by least squares on ``y ≈ K (x − τ ẋ) + c``.

    First order in τ, which is enough for the observer's tens of µs.

    Parameters
    ----------
    x, x_dot : array_like, shape (n,)
        Truth and its rate at the sample instants ([rad], [rad/s]).
    y : array_like, shape (n,)
        Estimate of each sample [rad].

    Returns
    -------
    float
        τ [s]; NaN when the fitted gain is 0.

    Examples
    --------
    >>> t = np.linspace(0.0, 1.0, 1000)
    >>> w = 2 * np.pi * 2.0
    >>> round(synchronous_delay_lsq(np.sin(w * t), w * np.cos(w * t), np.sin(w * (t - 20e-6))) * 1e6, 3)
    20.0
    """
    A = np.vstack([x, x_dot, np.ones_like(x)]).T
    (a, b, _), *_ = np.linalg.lstsq(A, y, rcond=None)
    return float(-b / a) if a != 0 else math.nan


def synchronous_delay_fd(x, y, fs_hz: float, band_hz, windows_s=None) -> float:
    """Delay of samples ``y_k`` against the truth at the same instants, as the frequency-domain fit weights it.

    The phase of ``y`` against ``x`` is fitted through the origin with weights ``W_γ f²``
    over ``band_hz`` where γ² ≥ 0.6 (no unwrapping: the delay is a small fraction of a
    period).

    Parameters
    ----------
    x, y : array_like, shape (n,)
        Truth and estimate at the sample instants [rad].
    fs_hz : float
        Sample rate [Hz] (the samples taken as uniform).
    band_hz : (float, float)
        Band of the phase fit [Hz].
    windows_s : sequence of float or None
        Window lengths [s] (:func:`latency_model.delay.fit.frequency_response`).

    Returns
    -------
    float
        τ [s]; NaN with fewer than 4 usable points in the band.
    """
    fr = frequency_response(x, y, fs_hz, windows_s)
    m = fr.band(*band_hz)
    if m.sum() < 4:
        return math.nan
    w = 2 * math.pi * fr.f_hz[m]
    W = coherence_weight(fr.coherence[m])
    ph = np.angle(fr.H[m])
    return float(-np.sum(W * w * ph) / np.sum(W * w * w))


def timeline_terms(t_sample_s, trigger_s, host_s, t_avail_s) -> dict:
    """The timeline's share of the delay, each weighted by how long its estimate is held.

    Parameters
    ----------
    t_sample_s, trigger_s, host_s, t_avail_s : array_like, shape (n,)
        Per estimate, in availability order: its sample instant, its frame's trigger, when
        the host had the frame, and when the estimate became available [s]. Estimate k is
        held for ``Δ_k = t_avail[k+1] − t_avail[k]``, so the last one carries no weight.

    Returns
    -------
    dict of str to float
        ``adc_sample_age_s`` (trigger − sample instant: negative when the samples are
        taken after the trigger), ``transport_s`` (trigger → host has the frame),
        ``compute_s`` (host → estimate available) and ``hold_s`` (Σ Δ²/2 / Σ Δ), each
        time-weighted [s].
    """
    t_av = np.asarray(t_avail_s, dtype=float)
    d = np.diff(t_av)
    w = d / d.sum()
    sl = slice(0, d.size)
    return {"adc_sample_age_s": float(np.dot(w, (trigger_s - t_sample_s)[sl])),
            "transport_s": float(np.dot(w, (host_s - trigger_s)[sl])),
            "compute_s": float(np.dot(w, (t_av - host_s)[sl])),
            "hold_s": float(0.5 * np.dot(d, d) / d.sum())}


#: The observer has settled when its slowest mode has decayed by this factor from the
#: filter's start from rest (80 dB: the start-up error, at most the coning angle, then sits
#: below the 12-bit sensors' resolution of the cyclic flap) [-].
SETTLE_DECAY = 1e-4


def settle_time_s(obs, omega_rad_s: float, dt_s: float, decay: float = SETTLE_DECAY) -> float:
    """Time for the discrete observer's slowest mode to decay by ``decay`` [s].

    The complementary filter starts from rest; its start-up error decays as the largest
    eigenvalue magnitude ``|λ|`` of its transition matrix per step, so it is down by
    ``decay`` after ``ln(decay) / ln|λ|`` steps. Every delay fit starts that long after
    the filter's first update (the same rule for every method).

    Parameters
    ----------
    obs : KinematicObserver or ObserverSpec-like
        Anything with ``k1``, ``k2`` (gains per rev [-]) and ``method`` (``"tustin"`` or ``"zoh"``).
    omega_rad_s : float
        Rotor speed Ω [rad/s], > 0.
    dt_s : float
        Observer step, the sample period [s], > 0.
    decay : float
        Remaining fraction of the start-up error [-], 0 < decay < 1; default :data:`SETTLE_DECAY`.

    Returns
    -------
    float
        The settling time [s]; infinite when the filter does not decay (``|λ| ≥ 1``).

    Examples
    --------
    The paper's gains K1 = K2 = Ω at 300 rpm and 320 samples/s: poles at ζ = 0.5, ω_n = Ω,
    so the envelope decays as e^{−Ωt/2}: ln(10⁴)/(5π) = 0.586 s in continuous time, 0.587 s
    for the Tustin filter at that step.

    >>> class Obs:
    ...     k1, k2, method = 1.0, 1.0, "tustin"
    >>> round(settle_time_s(Obs, 10 * math.pi, 1 / 320), 3)
    0.587
    """
    P, _ = filter_matrices(obs.k1 * omega_rad_s, obs.k2 * omega_rad_s, omega_rad_s, dt_s, obs.method)
    lam = float(np.max(np.abs(np.linalg.eigvals(np.array(P, dtype=float)))))
    if not lam < 1.0:
        return math.inf
    return math.log(decay) / math.log(lam) * dt_s


def observer_on_truth(obs, omega_rad_s: float, t_s, beta_rad, beta_ddot_rad_s2) -> np.ndarray:
    """The observer's estimate with exact inputs: its discrete filter run on the truth.

    The filter (:class:`~latency_model.physics.complementary.ComplementaryFilter`, the
    run's gains and discretisation) is started from rest and stepped at the given
    instants, with ``β_r Ω² = Ω² β`` and ``β̈_r = β̈`` exact, as a reconstruction from ideal
    sensors gives them. Fitted against the truth by the same synchronous least squares as the
    run's estimate (:func:`synchronous_delay_lsq`), it is the observer's share of the delay
    exactly as that fit weighs frequencies, without the first-order expansion of
    :func:`weighted` (second order matters where the filter's phase delay changes fast
    with frequency: 5 to 20 µs at 32 to 40 samples/rev).

    Parameters
    ----------
    obs : KinematicObserver or ObserverSpec-like
        Anything with ``k1``, ``k2`` (gains per rev [-]) and ``method`` (``"tustin"`` or ``"zoh"``).
    omega_rad_s : float
        Rotor speed Ω [rad/s], > 0.
    t_s : array_like, shape (n,)
        The update instants (the sample instants) [s], increasing.
    beta_rad, beta_ddot_rad_s2 : array_like, shape (n,)
        The true β [rad] and β̈ [rad/s²] at them.

    Returns
    -------
    numpy.ndarray, shape (n,)
        The estimate β̂ at each instant [rad].

    Examples
    --------
    On a single sine it is the filter's analytic phase delay (:func:`observer_delay_s`):
    63.0 µs at 10 Hz and 320 samples/s.

    >>> class Obs:
    ...     k1, k2, method = 1.0, 1.0, "tustin"
    >>> om, w = 10 * math.pi, 2 * math.pi * 10.0
    >>> t = np.arange(0.0, 4.0, 1 / 320)
    >>> b = observer_on_truth(Obs, om, t, np.sin(w * t), -w * w * np.sin(w * t))
    >>> round(synchronous_delay_lsq(np.sin(w * t[640:]), w * np.cos(w * t[640:]), b[640:]) * 1e6, 1)
    63.0
    >>> round(float(observer_delay_s(Obs, om, 1 / 320, 10.0)[0]) * 1e6, 1)
    63.0
    """
    f = ComplementaryFilter(k1_per_rev=obs.k1, k2_per_rev=obs.k2, discretization=obs.method)
    t = np.asarray(t_s, dtype=float)
    u1 = omega_rad_s ** 2 * np.asarray(beta_rad, dtype=float)
    u2 = np.asarray(beta_ddot_rad_s2, dtype=float)
    dt = np.diff(t, prepend=t[0])
    a, b, d = u1.ravel().tolist(), u2.ravel().tolist(), dt.ravel().tolist()
    if len(d) > 1 and bool(np.all(dt.ravel()[1:] > 0)):
        # The first update starts the filter; the rest are steady steps at one speed (the same numbers).
        out = [f.step(a[0], b[0], omega_rad_s, d[0])[0]] + f.steps(a[1:], b[1:], omega_rad_s, d[1:])[0]
    else:
        out = [f.step(x, y, omega_rad_s, h)[0] for x, y, h in zip(a, b, d)]
    return np.array(out, dtype=float).reshape(t.shape)
