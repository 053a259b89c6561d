"""An independent reference estimator of the equivalent pure delay of a *held* estimate.

This is a test helper, written without reference to the package's own delay fits, so that those fits can be
checked against it. It only uses numpy and scipy.

The model
---------
An estimator produces values ``y_k`` that become available at instants ``a_k`` (strictly increasing, not
necessarily uniform) and are held until ``a_{k+1}`` (a zero-order hold). The held signal

    y_held(t) = y_k   for a_k <= t < a_{k+1}

is compared in continuous time with a smooth truth ``x(t)`` over a window ``[t0, t1]``:

    J(tau, K, c) = integral_{t0}^{t1} (y_held(t) - K x(t - tau) - c)^2 dt.

For each ``tau`` the gain ``K`` and the offset ``c`` are the closed-form (weighted linear least-squares)
minimisers, so the profile ``J(tau)`` depends on ``tau`` only; ``tau`` is found by a coarse scan over
``[0, tau_max]`` followed by a bounded Brent minimisation on the two grid cells around the best grid point.

The integral is evaluated piece by piece: the breakpoints are ``t0``, ``t1`` and every ``a_k`` strictly inside
the window; on each piece ``y_held`` is constant and ``x(t - tau)`` is smooth, so an ``n_gauss``-point
Gauss-Legendre rule is essentially exact (8 points integrate polynomials of degree 15 exactly; with content
up to ~10 Hz and pieces of ~3 ms the rule's error is far below double precision of the signal).

Why it is unbiased for a held signal
------------------------------------
The hold is *not* removed or compensated: ``y_held(t)`` enters the cost at every instant ``t`` of the window,
exactly as a consumer of the estimate (a control law reading the latest value) sees it. If
``y_k = K0 x(s_k - d0)`` is available at ``a_k = s_k + L``, then inside hold interval ``k`` (length
``h_k = a_{k+1} - a_k``) the held value lags the truth by ``d0 + L + (t - a_k)``, so the local delay sweeps
from ``d0 + L`` to ``d0 + L + h_k``. For a slowly varying ``x`` the stationarity condition ``dJ/dtau = 0``
gives, to first order in ``h``,

    tau = d0 + L + sum_k w_k h_k^2 / (2 sum_k w_k h_k),     w_k = x'(t_k)^2 (t_k: the interval's middle),

i.e. ``d0 + L`` plus half the *time-weighted* mean hold interval (for uniform intervals exactly ``h/2``;
the zero-order hold's phase is exactly ``-omega h / 2`` at every frequency, so for a uniform hold there is
no higher-order term in the phase, only the amplitude droop ``sinc(omega h / 2)`` that shows up in ``K``).
An estimator that compared only the samples ``y_k`` with ``x(a_k - tau)`` would return ``d0 + L`` and miss
the hold's half interval; one that interpolated ``y`` linearly would remove it. This one does neither.

The offset term ``c`` (rather than removing means beforehand) keeps the fit exact when ``x`` or ``y`` carry
constant offsets: removing the window means of ``y_held`` and of ``x(t - tau)`` *for each tau* with the same
quadrature is algebraically the same thing, and that is how it is computed.
"""

from __future__ import annotations

from typing import Callable, NamedTuple

import numpy as np
from scipy.optimize import minimize_scalar

__all__ = ["HeldFit", "held_fit_at", "fit_pure_delay_reference"]


class HeldFit(NamedTuple):
    """The least-squares fit at one delay.

    Attributes
    ----------
    cost : float
        ``J / (t1 - t0)``: the mean squared residual over the window [signal units^2].
    K : float
        The gain [y units per x unit].
    c : float
        The offset [y units].
    """

    cost: float
    K: float
    c: float


class _Pieces(NamedTuple):
    nodes: np.ndarray  # (P, G) quadrature instants [s]
    weights: np.ndarray  # (P, G) quadrature weights [s]
    y: np.ndarray  # (P,) the held value on each piece


def _pieces(avail_s, values, window_s, n_gauss) -> _Pieces:
    a = np.asarray(avail_s, dtype=float)
    y = np.asarray(values, dtype=float)
    if a.ndim != 1 or y.shape != a.shape:
        raise ValueError("avail_s and values must be 1-D arrays of the same length")
    if a.size < 2:
        raise ValueError("at least two samples are needed")
    if not np.all(np.isfinite(a)) or np.any(np.diff(a) <= 0):
        raise ValueError("avail_s must be finite and strictly increasing")
    t0, t1 = (float(v) for v in window_s)
    if not (np.isfinite(t0) and np.isfinite(t1) and t0 < t1):
        raise ValueError(f"window_s must be (t0, t1) with t0 < t1, got {window_s!r}")
    # The last value's hold has no known end, so the window must end at or before the last availability.
    if t0 < a[0] or t1 > a[-1]:
        raise ValueError(f"window [{t0}, {t1}] s is not inside the held record [{a[0]}, {a[-1]}] s")
    inside = a[(a > t0) & (a < t1)]
    edges = np.concatenate(([t0], inside, [t1]))
    lo, hi = edges[:-1], edges[1:]
    k = np.searchsorted(a, lo, side="right") - 1  # the sample being held on [lo, hi)
    yk = y[k]
    if not np.all(np.isfinite(yk)):
        raise ValueError("a value held inside the window is not finite")
    g, gw = np.polynomial.legendre.leggauss(int(n_gauss))
    half = 0.5 * (hi - lo)
    mid = 0.5 * (hi + lo)
    nodes = mid[:, None] + half[:, None] * g[None, :]
    weights = half[:, None] * gw[None, :]
    return _Pieces(nodes, weights, yk)


def _fit(p: _Pieces, truth: Callable, tau: float) -> HeldFit:
    t = p.nodes - tau
    x = np.asarray(truth(t.ravel()), dtype=float)
    if x.shape != (t.size,):
        raise ValueError(f"truth returned shape {x.shape} for {t.size} instants")
    x = x.reshape(t.shape)
    w = p.weights
    span = w.sum()
    xm = (w * x).sum() / span
    ym = (w.sum(axis=1) * p.y).sum() / span
    xc = x - xm
    yc = (p.y - ym)[:, None]
    sxx = (w * xc * xc).sum()
    if not sxx > 0.0:
        raise ValueError("the truth is constant over the shifted window: the delay is not identifiable")
    K = (w * xc * yc).sum() / sxx
    r = yc - K * xc
    cost = (w * r * r).sum() / span
    return HeldFit(float(cost), float(K), float(ym - K * xm))


def held_fit_at(avail_s, values, truth, *, window_s, tau_s, n_gauss=8) -> HeldFit:
    """Fit ``y_held(t) ~ K x(t - tau) + c`` over the window at one given delay.

    Parameters
    ----------
    avail_s : array_like, shape (n,)
        Instants at which the values become available, strictly increasing [s].
    values : array_like, shape (n,)
        The values, each held from its instant to the next one [y units].
    truth : callable
        ``truth(t) -> x(t)`` for a 1-D array of instants [s]; vectorised.
    window_s : (float, float)
        ``(t0, t1)``, the integration window, inside ``[avail_s[0], avail_s[-1]]`` [s].
    tau_s : float
        The delay [s].
    n_gauss : int, optional
        Gauss-Legendre points per hold piece.

    Returns
    -------
    HeldFit
        The mean squared residual, the gain and the offset.
    """
    return _fit(_pieces(avail_s, values, window_s, n_gauss), truth, float(tau_s))


def fit_pure_delay_reference(avail_s, values, truth, *, window_s, tau_max_s, n_gauss=8, n_scan=81,
                             xatol_s=1e-11) -> tuple[float, float]:
    """Equivalent pure delay and gain of a held signal, by continuous-time least squares.

    Minimises ``J(tau, K, c) = integral_{t0}^{t1} (y_held(t) - K x(t - tau) - c)^2 dt`` with ``y_held`` the
    zero-order hold of ``values`` from ``avail_s[k]`` to ``avail_s[k+1]``; ``K`` and ``c`` in closed form for each
    ``tau``, ``tau`` over ``[0, tau_max_s]`` by a scan of ``n_scan`` points and a bounded Brent minimisation.

    Parameters
    ----------
    avail_s : array_like, shape (n,)
        Instants at which the values become available, strictly increasing [s].
    values : array_like, shape (n,)
        The values, each held from its instant to the next one [y units]. Only the values held somewhere
        inside the window are read.
    truth : callable
        ``truth(t) -> x(t)`` for a 1-D array of instants [s]; vectorised; called for instants in
        ``[t0 - tau_max_s, t1]``.
    window_s : (float, float)
        ``(t0, t1)``, the fit window, inside ``[avail_s[0], avail_s[-1]]`` (the last value's hold has no known
        end) [s]; ``t0`` should be after any start-up transient.
    tau_max_s : float
        The largest delay searched, > 0 [s]. The scan step ``tau_max_s / (n_scan - 1)`` should be well under a
        quarter period of the truth's highest significant frequency.
    n_gauss : int, optional
        Gauss-Legendre points per hold piece.
    n_scan : int, optional
        Points of the coarse scan (>= 3).
    xatol_s : float, optional
        Absolute tolerance of the Brent refinement [s].

    Returns
    -------
    tau_s : float
        The equivalent pure delay, including the hold's contribution [s].
    K : float
        The gain at that delay [y units per x unit].

    Raises
    ------
    ValueError
        On malformed input, a window outside the record, or a minimum on the boundary of ``[0, tau_max_s]``
        (the true delay is then outside the search range, or at its very edge).
    """
    tau_max = float(tau_max_s)
    if not (np.isfinite(tau_max) and tau_max > 0.0):
        raise ValueError("tau_max_s must be a positive number")
    if int(n_scan) < 3:
        raise ValueError("n_scan must be at least 3")
    p = _pieces(avail_s, values, window_s, n_gauss)
    grid = np.linspace(0.0, tau_max, int(n_scan))
    costs = np.array([_fit(p, truth, tau).cost for tau in grid])
    i = int(np.argmin(costs))
    lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
    res = minimize_scalar(lambda tau: _fit(p, truth, tau).cost, bounds=(lo, hi), method="bounded",
                          options={"xatol": float(xatol_s), "maxiter": 500})
    tau = float(res.x)
    edge = 10.0 * float(xatol_s) + 1e-9 * tau_max
    if tau <= edge or tau >= tau_max - edge:
        raise ValueError(f"the delay minimum is on the boundary of [0, {tau_max}] s (tau = {tau} s)")
    return tau, _fit(p, truth, tau).K
