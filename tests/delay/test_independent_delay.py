"""Known-answer tests of the independent reference delay estimator (``tests/delay/independent_delay.py``).

The synthetic record: a chirp ``x(t) = A sin(2 pi (f0 t + (f1 - f0) t^2 / (2 T)))``, 0.5 -> 8 Hz over T = 5 s,
A = 0.05 rad; samples at ``s_k`` with 63 intervals of 3.1235 ms and one of 3.2209 ms per rev;
``y_k = K0 x(s_k - d0)`` (+ noise, quantised), available at ``a_k = s_k + L`` and held to ``a_{k+1}``.

The expected delay
------------------
On the hold piece of sample ``k`` the held value is ``x(m_k)`` (``m_k = s_k - d0``) while the model compares it
with ``x(t - tau) = x(m_k + v - theta)``, ``v = t - a_k`` the time since the value arrived and
``theta = tau - d0 - L``. Expanding ``x`` about ``m_k`` (``q = v - theta``),

    (x(m_k) - x(m_k + q))^2 = x'^2 q^2 + x' x'' q^3 + O(q^4),

and setting ``dJ/dtheta = 0`` gives, for a piece ``v in [v0, v1]``,

    sum_pieces [ x'^2 ((v1 - theta)^2 - (v0 - theta)^2) + x' x'' ((v1 - theta)^3 - (v0 - theta)^3) ] = 0.

* First order (``x''`` term dropped, whole intervals, ``x'^2`` about constant over a rev):
  ``theta = sum h_k^2 / (2 sum h_k)`` ~ half the mean interval, so ``tau ~ d0 + L + mean(h) / 2``. For
  these intervals the time-weighted and plain means differ by 0.02 us, and the first-order value is within
  about 1 us of the fit (the ``x' x''`` term and the partial pieces at the window's edges are each worth
  ``O(h^2 / window)`` ~ 0.5 us).
* Second order: the equation above, solved numerically over the actual pieces of the window with the
  analytic derivatives of the chirp. The fit agrees with it to ~0.1 us.

The gain: the hold's amplitude droop (``sinc(omega h / 2)``) gives ``K = K0 (1 - sum h^3 x'^2 / (24 sum h x_c^2))``
to leading order (``x_c``: ``x`` minus its window mean); here about ``3.4e-4`` below ``K0``.
"""

import math

import numpy as np
import pytest
from independent_delay import fit_pure_delay_reference, held_fit_at
from scipy.optimize import brentq, minimize_scalar

A = 0.05  # [rad]
F0, F1, T_SWEEP = 0.5, 8.0, 5.0  # [Hz], [Hz], [s]
H_SHORT, H_LONG = 3.1235e-3, 3.2209e-3  # [s]
REV = np.r_[np.full(63, H_SHORT), H_LONG]
LSB = 0.05 / 2048  # [rad]
K0 = 0.93
WINDOW = (0.5, 4.5)
TAU_MAX = 0.02


def _phase(t):
    return 2 * math.pi * (F0 * t + (F1 - F0) * t * t / (2 * T_SWEEP))


def _omega(t):
    return 2 * math.pi * (F0 + (F1 - F0) * t / T_SWEEP)


def chirp(t):
    return A * np.sin(_phase(np.asarray(t, dtype=float)))


def chirp_d1(t):
    return A * np.cos(_phase(t)) * _omega(t)


def chirp_d2(t):
    return -A * np.sin(_phase(t)) * _omega(t) ** 2 + A * np.cos(_phase(t)) * 2 * math.pi * (F1 - F0) / T_SWEEP


def sample_instants(n_revs=26, t_start=0.0):
    """Sample instants over ``n_revs`` revs (63 short intervals and one long one per rev) [s]."""
    return t_start + np.r_[0.0, np.cumsum(np.tile(REV, n_revs))]


def _pieces(a, window):
    t0, t1 = window
    edges = np.r_[t0, a[(a > t0) & (a < t1)], t1]
    lo, hi = edges[:-1], edges[1:]
    k = np.searchsorted(a, lo, side="right") - 1
    return lo, hi, k


def expected_theta(a, m, window):
    """Second-order hold delay ``theta = tau - d0 - L`` (see the module docstring) [s]."""
    lo, hi, k = _pieces(a, window)
    v0, v1 = lo - a[k], hi - a[k]
    d1, d2 = chirp_d1(m[k]), chirp_d2(m[k])

    def f(th):
        return np.sum(d1 ** 2 * ((v1 - th) ** 2 - (v0 - th) ** 2) + d1 * d2 * ((v1 - th) ** 3 - (v0 - th) ** 3))

    return brentq(f, 0.0, 0.01, xtol=1e-15)


def expected_gain(a, m, window):
    """Leading-order gain with the hold's droop, over whole intervals of the window [per K0]."""
    lo, hi, k = _pieces(a, window)
    h = hi - lo
    x = chirp(m[k])
    xc = x - np.average(x, weights=h)
    return 1.0 - np.sum(h ** 3 * chirp_d1(m[k]) ** 2) / (24 * np.sum(h * xc ** 2))


def make_record(*, d0, L, n_revs=26, noise_lsb=0.0, quantise=False, seed=0, t_start=0.0):
    s = sample_instants(n_revs, t_start)
    y = K0 * chirp(s - d0)
    if noise_lsb:
        y = y + np.random.default_rng(seed).normal(0.0, noise_lsb * LSB, y.size)
    if quantise:
        y = LSB * np.round(y / LSB)
    return s + L, y, s - d0


def tau_sigma(a, m, window, sigma):
    """Standard deviation of the delay from independent per-sample errors of std ``sigma`` [s]."""
    lo, hi, k = _pieces(a, window)
    h = hi - lo
    # each sample's error is held over its own piece(s); pieces of one sample are merged by k
    hk = np.bincount(k, weights=h)
    used = np.unique(k)
    g = chirp_d1(m[used]) * hk[used]
    return sigma * math.sqrt(np.sum(g ** 2)) / (K0 * np.sum(hk[used] * chirp_d1(m[used]) ** 2))


@pytest.mark.parametrize("d0, L, window", [
    (0.7e-3, 2.1e-3, WINDOW),
    (0.0, 0.0, WINDOW),
    (0.3e-3, 1.0e-3, (0.4123, 4.7771)),  # edges inside hold intervals
    (1.9e-3, 4.4e-3, (1.0, 3.0)),
])
def test_noise_free_nonuniform_hold(d0, L, window):
    a, y, m = make_record(d0=d0, L=L)
    tau, K = fit_pure_delay_reference(a, y, chirp, window_s=window, tau_max_s=TAU_MAX)
    h = np.diff(a)
    first_order = d0 + L + h.mean() / 2
    # the time-weighted half interval and half the plain mean differ by only ~0.02 us here
    assert abs(np.sum(h ** 2) / (2 * np.sum(h)) - h.mean() / 2) < 0.05e-6
    assert abs(tau - first_order) < 2e-6
    assert abs(tau - (d0 + L + expected_theta(a, m, window))) < 0.2e-6
    assert abs(K / K0 - expected_gain(a, m, window)) < 2e-5
    assert 0 < 1 - K / K0 < 1e-3


def test_uniform_hold_adds_half_an_interval():
    h = 1 / 320
    s = np.arange(1601) * h
    tau, K = fit_pure_delay_reference(s, chirp(s), chirp, window_s=WINDOW, tau_max_s=TAU_MAX)
    assert abs(tau - h / 2) < 1e-6
    assert abs(tau - expected_theta(s, s, WINDOW)) < 0.2e-6
    assert abs(K - expected_gain(s, s, WINDOW)) < 2e-5


def test_a_sample_comparison_misses_the_hold():
    """Fitting only the samples at their availability instants finds d0 + L; the held fit adds ~h/2."""
    d0, L = 0.7e-3, 2.1e-3
    a, y, _ = make_record(d0=d0, L=L)
    sel = (a >= WINDOW[0]) & (a <= WINDOW[1])

    def cost(tau):
        X = np.c_[chirp(a[sel] - tau), np.ones(sel.sum())]
        return np.sum((y[sel] - X @ np.linalg.lstsq(X, y[sel], rcond=None)[0]) ** 2)

    naive = minimize_scalar(cost, bounds=(0.0, 0.01), method="bounded", options={"xatol": 1e-11}).x
    tau, _ = fit_pure_delay_reference(a, y, chirp, window_s=WINDOW, tau_max_s=TAU_MAX)
    assert abs(naive - (d0 + L)) < 0.1e-6
    assert abs(tau - naive - np.diff(a).mean() / 2) < 2e-6


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_quantised_noisy(seed):
    """12-bit-like steps (0.05/2048 rad) and 1-LSB Gaussian noise: within 5 sigma of the expectation.

    sigma_tau ~ 0.75 us predicted here (sigma^2 = LSB^2 (1 + 1/12) per sample over ~1280 samples; a 40-seed
    Monte Carlo gave a std of 0.64 us and a mean error of -0.11 +/- 0.10 us); the gain's sigma ~2e-5.
    """
    d0, L = 0.7e-3, 2.1e-3
    a, y, m = make_record(d0=d0, L=L, noise_lsb=1.0, quantise=True, seed=seed)
    tau, K = fit_pure_delay_reference(a, y, chirp, window_s=WINDOW, tau_max_s=TAU_MAX)
    sig = tau_sigma(a, m, WINDOW, LSB * math.sqrt(1 + 1 / 12))
    assert 0.4e-6 < sig < 1.0e-6
    assert abs(tau - (d0 + L + expected_theta(a, m, WINDOW))) < 5 * sig
    assert abs(tau - (d0 + L + np.diff(a).mean() / 2)) < 5 * sig + 1e-6
    assert abs(K / K0 - expected_gain(a, m, WINDOW)) < 1e-4


def test_constant_offsets_are_absorbed():
    a, y, _ = make_record(d0=0.7e-3, L=2.1e-3)
    ref = fit_pure_delay_reference(a, y, chirp, window_s=WINDOW, tau_max_s=TAU_MAX)
    got = fit_pure_delay_reference(a, y - 0.013, lambda t: chirp(t) + 0.02, window_s=WINDOW, tau_max_s=TAU_MAX)
    assert got[0] == pytest.approx(ref[0], abs=1e-9)
    assert got[1] == pytest.approx(ref[1], rel=1e-7)
    fit0 = held_fit_at(a, y, chirp, window_s=WINDOW, tau_s=ref[0])
    fit = held_fit_at(a, y - 0.013, lambda t: chirp(t) + 0.02, window_s=WINDOW, tau_s=ref[0])
    assert fit.K == pytest.approx(fit0.K, rel=1e-9)
    assert fit.c == pytest.approx(fit0.c - 0.013 - 0.02 * fit.K, abs=1e-10)


def test_shift_of_the_record_shifts_tau_by_exactly_delta():
    a, y, _ = make_record(d0=0.7e-3, L=2.1e-3)
    tau, K = fit_pure_delay_reference(a, y, chirp, window_s=WINDOW, tau_max_s=TAU_MAX)
    for delta in (1.234567e-3, 7.5e-3):
        w = (WINDOW[0] + delta, WINDOW[1] + delta)
        t2, k2 = fit_pure_delay_reference(a + delta, y, chirp, window_s=w, tau_max_s=TAU_MAX + delta)
        assert t2 - tau == pytest.approx(delta, abs=1e-9)
        assert k2 == pytest.approx(K, rel=1e-8)
    # time invariance: the record and the truth shifted together, far from t = 0, leave tau unchanged
    big = 1000.0
    t3, k3 = fit_pure_delay_reference(a + big, y, lambda t: chirp(t - big), window_s=(WINDOW[0] + big,
                                      WINDOW[1] + big), tau_max_s=TAU_MAX)
    assert t3 == pytest.approx(tau, abs=1e-9)
    assert k3 == pytest.approx(K, rel=1e-8)


def test_window_selects_the_held_data():
    d0, L = 0.7e-3, 2.1e-3
    a, y, m = make_record(d0=d0, L=L)
    window = (1.0017, 3.9993)
    ref = fit_pure_delay_reference(a, y, chirp, window_s=window, tau_max_s=TAU_MAX)
    # values whose hold ends by t0, or that arrive at or after t1, are not read
    bad = y.copy()
    out = (np.r_[a[1:], np.inf] <= window[0]) | (a >= window[1])
    bad[out] = np.nan
    assert fit_pure_delay_reference(a, bad, chirp, window_s=window, tau_max_s=TAU_MAX) == ref
    # the value held across t0 is read
    k = np.searchsorted(a, window[0], side="right") - 1
    assert a[k] < window[0] < a[k + 1]
    bad = y.copy()
    bad[k] += 0.01
    assert fit_pure_delay_reference(a, bad, chirp, window_s=window, tau_max_s=TAU_MAX) != ref
    # a start-up transient: excluded by the window it does no harm; included, it biases the fit
    tr = y * (1 - np.exp(-(a - a[0]) / 0.04))
    tau_after, _ = fit_pure_delay_reference(a, tr, chirp, window_s=window, tau_max_s=TAU_MAX)
    assert abs(tau_after - (d0 + L + expected_theta(a, m, window))) < 0.2e-6
    tau_with, _ = fit_pure_delay_reference(a, tr, chirp, window_s=(a[0], window[1]), tau_max_s=TAU_MAX)
    assert abs(tau_with - tau_after) > 5e-6


def test_bad_windows_and_ranges_are_refused():
    a, y, _ = make_record(d0=0.7e-3, L=2.1e-3)
    for w in [(a[0] - 1e-3, 2.0), (1.0, a[-1] + 1e-3), (2.0, 2.0), (3.0, 2.0)]:
        with pytest.raises(ValueError):
            fit_pure_delay_reference(a, y, chirp, window_s=w, tau_max_s=TAU_MAX)
    with pytest.raises(ValueError, match="boundary"):  # the true delay (~4.4 ms) is beyond tau_max
        fit_pure_delay_reference(a, y, chirp, window_s=WINDOW, tau_max_s=2e-3)
    with pytest.raises(ValueError):
        fit_pure_delay_reference(a[::-1], y, chirp, window_s=WINDOW, tau_max_s=TAU_MAX)


def test_quadrature_matches_a_dense_rule():
    a, y, _ = make_record(d0=0.7e-3, L=2.1e-3)
    window, tau = (1.00071, 1.49953), 4.0e-3
    fit = held_fit_at(a, y, chirp, window_s=window, tau_s=tau)
    n = 400_000
    t = window[0] + (np.arange(n) + 0.5) * (window[1] - window[0]) / n  # midpoint rule
    yh = y[np.searchsorted(a, t, side="right") - 1]
    X = np.c_[chirp(t - tau), np.ones(n)]
    (K, c), *_ = np.linalg.lstsq(X, yh, rcond=None)
    cost = np.mean((yh - X @ np.array([K, c])) ** 2)
    assert fit.K == pytest.approx(K, rel=1e-5)
    assert fit.c == pytest.approx(c, abs=1e-8)
    assert fit.cost == pytest.approx(cost, rel=1e-3)
    assert held_fit_at(a, y, chirp, window_s=window, tau_s=tau, n_gauss=16).cost == pytest.approx(fit.cost,
                                                                                                  rel=1e-10)
