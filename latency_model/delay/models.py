"""Equivalent models of the estimate, fitted to its frequency response with the CIFER cost.

Two models of the estimate against the truth: the pure delay ``K e^{−τs}`` and the
low-order equivalent system (LOES) ``K e^{−τs}/(Ts + 1)``. Both minimise the CIFER cost
(Tischler & Remple, *Aircraft and Rotorcraft System Identification*, 2nd ed., ch. 11)

    J = (20/n) Σ W_γ [(Δ|H| dB)² + 0.01745 (Δ∠H deg)²]

over the band where γ² ≥ 0.6, within bounds taken from the data. The cost separates: the
magnitude residual depends on K (and T), the phase residual on τ (and T), and each is
linear in ``ln K`` and in ``τ`` for a given T. So the pure delay is two weighted linear
regressions (the phase one iterated while the wrapped phase difference changes branch),
and the LOES is the same for each T, minimised over ``0 ≤ T ≤ 2 τ_pd`` (variable
projection: a scan of the profile cost, then golden-section refinement). This is exact
least squares, the solution ``scipy.optimize.least_squares`` reaches (tested against it),
without importing ``scipy.optimize`` on the run path (0.3–0.6 s on the reference
machine). The residuals' Jacobian (analytic) gives, as CIFER reports them:

* the **Cramér–Rao bound** of each parameter, ``CR_i = √(F⁻¹)_ii``, with the Fisher
  information ``F = Jᵀ J / s²``, ``s² = J_min / (2n − p)`` the residual variance of one
  weighted residual, and the points counted as independent only as far as the shortest
  window resolves them (``n_independent / n``);
* the **insensitivity** ``I_i = 1/√F_ii``, the bound with the other parameters held.

CIFER's guidelines: CR ≤ 20 % and I ≤ 10 % of the parameter's value for a parameter to
be well identified. The LOES lag T is flagged *not identifiable* when it is within its own
1σ of zero, fails the 20 % guideline, or when its whole effect in the band (magnitude
roll-off and the phase curvature τ cannot absorb) is below 1 dB and 7.57°, the amounts
the CIFER cost weighs alike: a lag that small is fitted to the noise of the magnitude,
and moves from one record to the next.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np

from latency_model.delay.fit import FrequencyResponse, coherence_weight, loes_response, pure_delay_response

#: CIFER's phase weight in the cost: 0.01745 dB² per deg² (1 dB ≈ 7.57°) [dB²/deg²].
PHASE_WEIGHT = 0.01745
#: CIFER guideline: J ≤ 50 gives a model "nearly indistinguishable" from the data [-].
COST_ADEQUATE = 50.0
#: CIFER guidelines for a well-identified parameter: CR ≤ 20 %, insensitivity ≤ 10 % [-].
CR_MAX_FRACTION = 0.20
INSENSITIVITY_MAX_FRACTION = 0.10
#: The CIFER cost weighs 1 dB of magnitude like 7.57° of phase (0.01745 dB²/deg²). A lag
#: whose whole effect in the band is smaller than both is below what the cost resolves,
#: however small its statistical bound [dB], [deg].
SIGNATURE_DB = 1.0
SIGNATURE_DEG = 7.57


@dataclass(frozen=True, kw_only=True)
class ModelFit:
    """A fitted equivalent model.

    Attributes
    ----------
    kind : str
        ``"pure_delay"`` or ``"loes"``.
    K : float
        Gain [-].
    tau_s : float
        Delay [s].
    T_s : float or None
        LOES lag [s] (None for the pure delay).
    cost : float
        CIFER cost J [-].
    cr : dict
        Cramér–Rao bound of each parameter (``K`` [-], ``tau_s`` [s], ``T_s`` [s]).
    insensitivity : dict
        Insensitivity of each parameter, same units.
    sigma : dict or None
        The reported 1σ of each parameter: the Cramér–Rao bound and the record-length
        spread (half the difference between the two halves of the record), combined.
    record_length : dict or None
        That record-length spread, same units.
    identifiable : bool
        Every parameter meets CIFER's CR guideline (and T is clear of zero).
    note : str
        Why a parameter is not identifiable, or "".
    """

    kind: str
    K: float
    tau_s: float
    T_s: float | None
    cost: float
    cr: dict
    insensitivity: dict
    identifiable: bool
    note: str = ""
    sigma: dict | None = None
    record_length: dict | None = None

    def response(self, f_hz):
        """The model's frequency response at ``f_hz`` [Hz] (complex, [-])."""
        if self.kind == "loes":
            return loes_response(f_hz, self.K, self.tau_s, self.T_s)
        return pure_delay_response(f_hz, self.K, self.tau_s)

    def as_dict(self) -> dict:
        return {"K": self.K, "tau_s": self.tau_s, "T_s": self.T_s, "cost": self.cost,
                "cramer_rao": dict(self.cr), "insensitivity": dict(self.insensitivity),
                "record_length": dict(self.record_length or {}), "sigma": dict(self.sigma or self.cr),
                "identifiable": self.identifiable, "note": self.note}


def cifer_cost(fr: FrequencyResponse, mask, H_model) -> float:
    """The CIFER cost of a model, J = (20/n) Σ W_γ [(Δ|H| dB)² + 0.01745 (Δ∠H deg)²].

    Parameters
    ----------
    fr : FrequencyResponse
        The measured response and its coherence.
    mask : numpy.ndarray of bool
        The points of ``fr`` in the cost (the usable band, :meth:`FrequencyResponse.band`);
        ``n`` is their number.
    H_model : array_like of complex
        The model's response at those points, ``fr.f_hz[mask]`` [-].

    Returns
    -------
    float
        J [-], ≥ 0; at most :data:`COST_ADEQUATE` (50) for an adequate model (CIFER
        guideline, Tischler & Remple ch. 11). The phase difference is wrapped to ±180°.
    """
    r = _residuals(fr.H[mask], coherence_weight(fr.coherence[mask]), H_model)
    return float(np.dot(r, r))


def _residuals(H, W, H_model) -> np.ndarray:
    n = H.size
    sw = np.sqrt(20.0 / n * W)
    dmag = 20 * np.log10(np.abs(H) / np.abs(H_model))
    dph = np.degrees(np.angle(H / H_model))  # wrapped difference
    return np.concatenate([sw * dmag, sw * math.sqrt(PHASE_WEIGHT) * dph])


def _jacobian(f_hz, W, K: float, T_s: float | None) -> np.ndarray:
    """The Jacobian of :func:`_residuals` for ``K e^{−sτ}`` (``T_s`` None: columns K, τ)
    or ``K e^{−sτ}/(Ts + 1)`` (columns K, τ, T), analytic: with ω = 2πf,
    ``∂Δ|H|dB = −(20/ln 10) ∂ln|H_m|`` and ``∂Δ∠H = −(180/π) ∂∠H_m``, where
    ``ln|H_m| = ln K − ½ ln(1 + ω²T²)`` and ``∠H_m = −ωτ − atan(ωT)``."""
    n = f_hz.size
    sw = np.sqrt(20.0 / n * W)
    w = 2 * math.pi * f_hz
    mag, ph = -20.0 / math.log(10.0) * sw, 180.0 / math.pi * math.sqrt(PHASE_WEIGHT) * sw
    cols = [np.concatenate([mag / K, np.zeros(n)]), np.concatenate([np.zeros(n), ph * w])]
    if T_s is not None:
        q = 1.0 / (1.0 + (w * T_s) ** 2)
        cols.append(np.concatenate([-mag * w * w * T_s * q, ph * w * q]))
    return np.column_stack(cols)


def _bounds_report(res, names, values, n_points: int, n_independent: float):
    """Cramér–Rao bounds and insensitivities from a least-squares result."""
    J = res.jac
    p = J.shape[1]
    s2 = 2.0 * float(res.cost) / max(2 * n_points - p, 1)  # res.cost = ½ Σ r²
    s2 = max(s2, 1e-300)
    # Neighbouring log-spaced points are not independent: scale the information.
    F = (J.T @ J) / s2 * min(1.0, n_independent / max(n_points, 1))
    # Parameters the data cannot tell apart (e.g. τ and T at T = 0, where their columns
    # coincide) have an infinite bound; the others come from the pseudo-inverse.
    evals, evecs = np.linalg.eigh(F)
    null = evals <= 1e-12 * max(float(evals.max()), 1e-300)
    cov = (evecs[:, ~null] / evals[~null]) @ evecs[:, ~null].T
    blind = np.any(np.abs(evecs[:, null]) > 1e-6, axis=1) if null.any() else np.zeros(p, dtype=bool)
    cr = {k: (math.inf if blind[i] else float(math.sqrt(max(cov[i, i], 0.0)))) for i, k in enumerate(names)}
    ins = {k: (float(1.0 / math.sqrt(F[i, i])) if F[i, i] > 0 else math.inf) for i, k in enumerate(names)}
    return cr, ins


#: Points of the profile scan over T of the LOES fit, and golden-section iterations after it.
LOES_T_SCAN = 96
LOES_T_GOLDEN = 60


def _gain_lsq(mag_db, sw2, sw2_sum=None) -> float:
    """K minimising Σ sw² (mag_db − 20 log10 K)² (the weighted mean in dB), K ≥ 1e-6 (``sw2_sum``:
    ``np.sum(sw2)`` when the caller has it)."""
    return max(10.0 ** (float(np.dot(sw2, mag_db) / (np.sum(sw2) if sw2_sum is None else sw2_sum)) / 20.0), 1e-6)


def _delay_lsq(phase_rad, w, sw2, tau0_s: float, lo: float, hi: float) -> float:
    """τ in [lo, hi] minimising Σ sw² wrap(φ + ωτ)², from ``tau0_s``: the weighted regression
    of the wrapped difference on ω, repeated until the wrapping stops changing (a local
    minimum, as a local least-squares method started at ``tau0_s`` finds)."""
    return _delay_lsq_wrapped(phase_rad, w, sw2, tau0_s, lo, hi)[0]


def _delay_lsq_wrapped(phase_rad, w, sw2, tau0_s: float, lo: float, hi: float, sww: float | None = None):
    """:func:`_delay_lsq`'s τ, and the wrapped difference wrap(φ + ωτ) at that τ when its last step
    computed it (the step that found τ unchanged: most of them), else None."""
    tau = min(max(tau0_s, lo), hi)
    if sww is None:
        sww = float(np.dot(sw2, w * w))
    for _ in range(50):
        d = np.angle(np.exp(1j * (phase_rad + w * tau)))  # wrapped to (−π, π]
        new = min(max(tau - float(np.dot(sw2, w * d)) / sww, lo), hi)
        if abs(new - tau) <= 1e-15 + 1e-13 * abs(tau):
            return new, (d if new == tau else None)
        tau = new
    return tau, None


def _lsq_result(H, W, f, K, tau, T):
    """The result of the fit at (K, τ[, T]), as ``_bounds_report`` reads it: ``x``,
    ``cost`` (½ Σ r², scipy's convention) and ``jac`` (analytic)."""
    model = pure_delay_response(f, K, tau) if T is None else loes_response(f, K, tau, T)
    r = _residuals(H, W, model)
    x = np.array([K, tau] if T is None else [K, tau, T])
    return SimpleNamespace(x=x, cost=0.5 * float(np.dot(r, r)), jac=_jacobian(f, W, K, T))


def fit_pure_delay(fr: FrequencyResponse, mask, tau0_s: float, n_independent: float) -> ModelFit:
    """Fit ``K e^{−τs}`` to the points in ``mask`` by minimising the CIFER cost.

    K is the W_γ-weighted mean of the magnitude in dB, τ the weighted regression of the
    wrapped phase on ω (module docstring); both are exact least squares of the cost.

    Parameters
    ----------
    fr : FrequencyResponse
        The measured response.
    mask : numpy.ndarray of bool
        The usable points of ``fr``.
    tau0_s : float
        Starting delay [s] (the phase-slope fit's); τ is searched in
        ``[0, max(2 |tau0_s|, 0.5 / f_max)]``, so that a wrap of the phase cannot run away.
    n_independent : float
        How many of the points count as independent for the bounds [-] (the phase-slope
        fit's ``extra["n_independent"]``).

    Returns
    -------
    ModelFit
        ``kind = "pure_delay"``; identifiable when τ > 0 and its Cramér–Rao bound is
        within :data:`CR_MAX_FRACTION` (20 %) of it.
    """
    H = fr.H[mask]
    f = fr.f_hz[mask]
    W = coherence_weight(fr.coherence[mask])
    # τ cannot be negative for a causal estimate; a wrap of the phase bounds it above.
    hi = max(2.0 * abs(tau0_s), 0.5 / float(f.max()))

    sw2 = 20.0 / H.size * W
    K = _gain_lsq(20 * np.log10(np.abs(H)), sw2)
    tau = _delay_lsq(np.angle(H), 2 * math.pi * f, sw2, tau0_s, 0.0, hi)
    res = _lsq_result(H, W, f, K, tau, None)
    cr, ins = _bounds_report(res, ["K", "tau_s"], res.x, int(mask.sum()), n_independent)
    K, tau = float(res.x[0]), float(res.x[1])
    ok = cr["tau_s"] <= CR_MAX_FRACTION * abs(tau) if tau > 0 else False
    return ModelFit(kind="pure_delay", K=K, tau_s=tau, T_s=None, cost=float(2 * res.cost), cr=cr, insensitivity=ins,
                    identifiable=ok, note="" if ok else "the delay's Cramér-Rao bound exceeds 20 % of it")


def fit_loes(fr: FrequencyResponse, mask, tau_pd_s: float, n_independent: float,
             halves: list[ModelFit] | None = None, start: ModelFit | None = None) -> ModelFit:
    """Fit ``K e^{−τs}/(Ts + 1)`` to the points in ``mask`` by minimising the CIFER cost.

    For each T, K is the weighted mean of the magnitude (less the lag's roll-off) and τ
    the weighted regression of the phase (less ``atan(ωT)``) from ``τ_pd − T``; the
    profile cost of T is scanned over ``0 ≤ T ≤ 2 τ_pd`` at :data:`LOES_T_SCAN` points and
    refined by golden section in the best point's cell. Bounds: 0 ≤ T ≤ 2 τ_pd and
    0 ≤ τ ≤ 2 τ_pd (a first-order lag adds at most its T to the phase delay, so together
    they cannot exceed the pure delay by much).

    ``start``, a fit to refine instead of scanning: T followed downhill from its T, a scan
    cell at a time, to the minimum it lies in, τ's regression from its τ (the halves of a
    record start from the whole record's fit, so that they stay in the same minimum and on
    the same branch of the wrapped phase, as a local least-squares method started there).

    ``halves``, the same fit on each half of the record, add a record-length term to each
    parameter's uncertainty, ``σ = √(CR² + (Δ/2)²)`` with Δ the difference between the
    halves: the Cramér–Rao bound counts the residual as random, but a model error that
    depends on which part of the sweep is fitted is not, and it is what moves T from one
    record to the next. T is identifiable only when that σ is within CIFER's 20 % of T.

    Parameters
    ----------
    fr : FrequencyResponse
        The measured response.
    mask : numpy.ndarray of bool
        The usable points of ``fr``.
    tau_pd_s : float
        The pure delay fitted to the same points [s] (floored at 1 µs); it sets the
        bounds ``0 ≤ T, τ ≤ 2 τ_pd``.
    n_independent : float
        How many of the points count as independent for the bounds [-].
    halves : list of two ModelFit, or None
        LOES fits of each half of the record, for the record-length term; None: none.
    start : ModelFit or None
        A LOES fit to refine from instead of scanning T.

    Returns
    -------
    ModelFit
        ``kind = "loes"``, with ``sigma`` and ``record_length``; ``identifiable`` False
        and ``note`` saying why when T fails a guideline or is below the cost's
        resolution (:data:`SIGNATURE_DB`, :data:`SIGNATURE_DEG`).
    """
    H = fr.H[mask]
    f = fr.f_hz[mask]
    w = 2 * math.pi * f
    W = coherence_weight(fr.coherence[mask])
    tpd = max(tau_pd_s, 1e-6)
    hi = 2.0 * tpd

    sw2 = 20.0 / H.size * W
    mag = 20 * np.log10(np.abs(H))
    ph = np.angle(H)
    pw = PHASE_WEIGHT * (180.0 / math.pi) ** 2

    sw2_sum, sww = np.sum(sw2), float(np.dot(sw2, w * w))
    profiled = {}  # T -> profile(T): the search asks again for points it has evaluated

    def profile(T):
        """K and τ best for this T (closed form), and the cost J there."""
        known = profiled.get(T)
        if known is not None:
            return known
        wT = w * T
        mag_t = mag + 10 * np.log10(1 + wT ** 2)  # the magnitude less the lag's roll-off
        ph_t = ph + np.arctan(wT)  # the phase less the lag's
        K = _gain_lsq(mag_t, sw2, sw2_sum)
        tau0 = start.tau_s if start is not None else tpd - T
        tau, dp = _delay_lsq_wrapped(ph_t, w, sw2, tau0, 0.0, hi, sww)
        dm = mag_t - 20 * math.log10(K)
        if dp is None:
            dp = np.angle(np.exp(1j * (ph_t + w * tau)))
        profiled[T] = out = float(np.dot(sw2, dm * dm) + pw * np.dot(sw2, dp * dp)), K, tau
        return out

    cell = hi / (LOES_T_SCAN - 1)
    if start is None:
        # The profile over 0 <= T <= hi: a scan, then golden section in the best point's cell.
        Ts = np.linspace(0.0, hi, LOES_T_SCAN)
        costs = [profile(T)[0] for T in Ts]
        i = int(np.argmin(costs))
        a, b = Ts[max(i - 1, 0)], Ts[min(i + 1, Ts.size - 1)]
    else:
        # From a given fit (a half of the record from the whole record's): downhill from its
        # T in steps of a scan cell until the profile rises again, so that it stays in the
        # same minimum, then golden section in the last bracket.
        T0 = min(max(start.T_s, 0.0), hi)
        j0 = profile(T0)[0]
        lo_T, hi_T = max(T0 - cell, 0.0), min(T0 + cell, hi)
        step = cell if profile(hi_T)[0] < min(j0, profile(lo_T)[0]) else -cell
        prev, cur, jcur = T0 - step, T0, j0
        while 0.0 < cur < hi:
            nxt = min(max(cur + step, 0.0), hi)
            jn = profile(nxt)[0]
            if jn >= jcur:
                break
            prev, cur, jcur = cur, nxt, jn
        Ts, costs, i = [cur], [jcur], 0
        a, b = sorted((min(max(prev, 0.0), hi), min(max(cur + step, 0.0), hi)))
    g = (math.sqrt(5.0) - 1.0) / 2.0
    c, d = b - g * (b - a), a + g * (b - a)
    jc, jd = profile(c)[0], profile(d)[0]
    for _ in range(LOES_T_GOLDEN):
        if jc <= jd:
            b, d, jd = d, c, jc
            c = b - g * (b - a)
            jc = profile(c)[0]
        else:
            a, c, jc = c, d, jd
            d = a + g * (b - a)
            jd = profile(d)[0]
    cands = [(costs[i], Ts[i]), (jc, c), (jd, d), (profile(a)[0], a), (profile(b)[0], b)]
    T_best = min(cands)[1]
    _, K_best, tau_best = profile(T_best)
    best = _lsq_result(H, W, f, K_best, tau_best, T_best)
    cr, ins = _bounds_report(best, ["K", "tau_s", "T_s"], best.x, int(mask.sum()), n_independent)
    K, tau, T = (float(v) for v in best.x)
    spread = {k: 0.0 for k in cr}
    if halves and len(halves) == 2:
        a, b = halves
        spread = {"K": abs(a.K - b.K) / 2, "tau_s": abs(a.tau_s - b.tau_s) / 2, "T_s": abs(a.T_s - b.T_s) / 2}
    sigma = {k: math.sqrt(cr[k] ** 2 + spread[k] ** 2) for k in cr}
    notes = []
    if not T - sigma["T_s"] > 0:
        notes.append(f"T = {T * 1e6:.1f} us is within its 1-sigma ({sigma['T_s'] * 1e6:.1f} us) of 0")
    elif sigma["T_s"] > CR_MAX_FRACTION * T:
        notes.append(f"T's 1-sigma is {100 * sigma['T_s'] / T:.0f} % of T (CIFER: <= 20 %)")
    # What T does inside the band, beyond what τ can absorb: the magnitude roll-off at the
    # top of the band, and the phase curvature (atan(ωT) less its best line through 0).
    mag_db = 10 * math.log10(1 + (w.max() * T) ** 2)
    ph = np.arctan(w * T)
    curv_deg = math.degrees(float(np.max(np.abs(ph - w * (np.sum(W * w * ph) / np.sum(W * w * w))))))
    if not notes and mag_db < SIGNATURE_DB and curv_deg < SIGNATURE_DEG:
        notes.append(f"T's effect in the band ({mag_db:.2f} dB roll-off, {curv_deg:.2f} deg phase curvature) is "
                     f"below what the CIFER cost resolves ({SIGNATURE_DB:g} dB, {SIGNATURE_DEG:g} deg)")
    if ins["T_s"] > INSENSITIVITY_MAX_FRACTION * max(T, 1e-12) and not notes:
        notes.append(f"T's insensitivity is {100 * ins['T_s'] / max(T, 1e-12):.0f} % of T (CIFER: <= 10 %)")
    ok = not notes
    return ModelFit(kind="loes", K=K, tau_s=tau, T_s=T, cost=float(2 * best.cost), cr=cr, insensitivity=ins,
                    identifiable=ok, note="; ".join(notes) + ("; T not identifiable from this record" if notes else ""),
                    sigma=sigma, record_length=spread)
