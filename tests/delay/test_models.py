"""The equivalent-model fits (closed-form regressions and the profile over T) reach the
least-squares solution scipy.optimize.least_squares finds for the same CIFER cost."""

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import optimize

from latency_model.delay.fit import FrequencyResponse, coherence_weight, loes_response, pure_delay_response
from latency_model.delay.models import _jacobian, _residuals, fit_loes, fit_pure_delay


def _response(K, tau, T, noise, seed, f_hi=15.0, n=120):
    rng = np.random.default_rng(seed)
    f = np.geomspace(0.2, f_hi, n)
    H = loes_response(f, K, tau, T) * (1 + noise * (rng.standard_normal(n) + 1j * rng.standard_normal(n)))
    coh = rng.uniform(0.6, 1.0, n)
    return FrequencyResponse(f, H, coh, np.ones(n), [1.0]), np.ones(n, dtype=bool)


def _lsq(fr, mask, T_model, x0, lb, ub):
    H, f, W = fr.H[mask], fr.f_hz[mask], coherence_weight(fr.coherence[mask])

    def resid(p):
        return _residuals(H, W, pure_delay_response(f, *p) if T_model is None else loes_response(f, *p))

    def jac(p):
        return _jacobian(f, W, p[0], None if T_model is None else p[2])

    return optimize.least_squares(resid, x0, jac=jac, bounds=(lb, ub), xtol=1e-15, ftol=1e-15, gtol=1e-15)


@settings(max_examples=40, deadline=None)
@given(K=st.floats(0.8, 1.2), tau=st.floats(1e-3, 8e-3), noise=st.floats(0.0, 0.05), seed=st.integers(0, 10**6))
def test_pure_delay_is_the_least_squares_solution(K, tau, noise, seed):
    fr, mask = _response(K, tau, 0.0, noise, seed)
    fit = fit_pure_delay(fr, mask, tau * 1.05, 40.0)
    hi = max(2.0 * abs(tau * 1.05), 0.5 / 15.0)
    ref = _lsq(fr, mask, None, [1.0, min(tau * 1.05, hi)], [1e-6, 0.0], [np.inf, hi])
    assert fit.cost <= 2 * ref.cost * (1 + 1e-9) + 1e-15
    assert math.isclose(fit.tau_s, ref.x[1], rel_tol=1e-7, abs_tol=1e-10)
    assert math.isclose(fit.K, ref.x[0], rel_tol=1e-8)


@settings(max_examples=30, deadline=None)
@given(K=st.floats(0.8, 1.2), tau=st.floats(1e-3, 5e-3), T=st.floats(0.0, 4e-3), noise=st.floats(0.0, 0.03),
       seed=st.integers(0, 10**6))
def test_loes_is_at_least_as_good_as_least_squares_from_several_starts(K, tau, T, noise, seed):
    """The profile scan is global over 0 <= T <= 2 tau_pd: its cost is never above the best
    of least_squares started from the old fit's three starts and from the truth, and where
    the cost has one clear minimum the parameters agree."""
    fr, mask = _response(K, tau, T, noise, seed)
    tpd = tau + T
    fit = fit_loes(fr, mask, tpd, 40.0)
    hi = 2 * tpd
    starts = [[1.0, max(tpd - T0, 0.0), T0] for T0 in (0.05 * tpd, 0.5 * tpd, 0.9 * tpd)] + [[K, tau, min(T, hi)]]
    refs = [_lsq(fr, mask, "loes", x0, [1e-6, 0.0, 0.0], [np.inf, hi, hi]) for x0 in starts]
    ref = min(refs, key=lambda r: r.cost)
    assert fit.cost <= 2 * ref.cost * (1 + 1e-7) + 1e-12
    if noise < 0.01 and T > 2e-4:
        assert math.isclose(fit.T_s, ref.x[2], rel_tol=1e-4, abs_tol=1e-8)
        assert math.isclose(fit.tau_s, ref.x[1], rel_tol=1e-4, abs_tol=1e-8)


def test_loes_recovers_a_known_lag():
    fr, mask = _response(0.97, 2.9e-3, 1.6e-3, 0.0, 1)
    fit = fit_loes(fr, mask, 4.5e-3, 40.0)
    assert math.isclose(fit.K, 0.97, rel_tol=1e-9)
    assert math.isclose(fit.tau_s, 2.9e-3, rel_tol=1e-7)
    assert math.isclose(fit.T_s, 1.6e-3, rel_tol=1e-7)
    assert fit.cost < 1e-12


@settings(max_examples=25, deadline=None)
@given(T=st.floats(0.0, 4e-3), noise=st.floats(0.0, 0.05), seed=st.integers(0, 10**6))
def test_loes_from_a_start_is_the_local_least_squares_from_it(T, noise, seed):
    """start= (the record's halves from the whole record's fit) follows the profile
    downhill from the start's T: never above the half's cost at the start's T, the same
    data from their own fit give that fit back, and on clean data (one minimum) it is
    where least_squares started at the start goes. (On noisy data two local methods can
    stop in different local minima; the README's paper run gives the same halves.)"""
    fr, mask = _response(1.0, 2.5e-3, T, noise, seed)
    tpd = 2.5e-3 + T
    whole = fit_loes(fr, mask, tpd, 40.0)
    again = fit_loes(fr, mask, tpd, 40.0, start=whole)
    assert math.isclose(again.T_s, whole.T_s, rel_tol=1e-6, abs_tol=1e-9)
    assert again.cost <= whole.cost * (1 + 1e-9) + 1e-15
    half = np.zeros_like(mask)
    half[: mask.size // 2] = True
    h = fit_loes(fr, half, tpd, 20.0, start=whole)
    hi = 2 * tpd
    ref = _lsq(fr, half, "loes", [whole.K, min(whole.tau_s, hi), min(whole.T_s, hi)], [1e-6, 0.0, 0.0],
               [np.inf, hi, hi])
    H, f, W = fr.H[half], fr.f_hz[half], coherence_weight(fr.coherence[half])
    r0 = _residuals(H, W, loes_response(f, h.K, h.tau_s, whole.T_s))  # best K, tau at another T cost more
    assert h.cost <= float(r0 @ r0) * (1 + 1e-12) + 1e-15
    if noise < 0.01 and T > 2e-4:
        assert h.cost <= 2 * ref.cost * (1 + 1e-7) + 1e-12
        assert math.isclose(h.T_s, ref.x[2], rel_tol=1e-4, abs_tol=1e-8)
