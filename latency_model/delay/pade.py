"""Padé approximants of a pure delay, in closed form: the one implementation.

The [n/n] Padé approximant of ``e^{−sτ}`` is ``N(−sτ)/N(sτ)`` with
``N(x) = Σ_k c_k x^k``, ``c_k = (2n − k)! n! / ((2n)! k! (n − k)!)`` (Baker & Graves-Morris,
*Padé Approximants*). Coefficients are returned in descending powers of ``s``, scaled to a
monic denominator, as python-control's ``control.pade`` returns them (equal within 1e-15
relative; the tests hold it to 1e-12 over orders 1 to 10 and delays from 0.1 µs to 100 s).

Every Padé number the package writes comes from here: the run summary's ``pade`` entry,
the delay table's ``pade_num_*``/``pade_den_*`` and the ``equivalent_model.*`` exports, so
that they agree to the last digit. python-control is imported only by
:func:`delay_transfer_function`, for a caller who asks for a ``TransferFunction`` (it costs
over 0.5 s to import).
"""

from __future__ import annotations

import math
from numbers import Real

import numpy as np

#: Phase error a Padé approximant may have up to 2/rev to be "good enough", and so chosen
#: by default [deg] (the one home of this tolerance: :mod:`latency_model.delay.export` uses it too).
PADE_TOL_DEG = 1.0
#: Highest Padé order [-]: beyond it ``τ^n`` spans more than the float range needs for any
#: delay of interest, and no use here asks for more than 3.
MAX_ORDER = 10
#: Frequencies on which the phase error is maximised, ``f_max/n … f_max`` [-].
PHASE_GRID_POINTS = 200


def _check_tau(tau_s) -> float:
    if isinstance(tau_s, bool) or not isinstance(tau_s, Real) or not (math.isfinite(tau_s) and tau_s >= 0):
        raise ValueError(f"tau_s = {tau_s!r}: allowed finite values >= 0 s")
    return float(tau_s)


def _check_order(order) -> int:
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or not 1 <= order <= MAX_ORDER:
        raise ValueError(f"order = {order!r}: allowed integers 1 to {MAX_ORDER}")
    return int(order)


def pade_coefficients(tau_s: float, order: int) -> tuple[list[float], list[float]]:
    """Numerator and denominator of the [n/n] Padé approximant of ``e^{−sτ}``.

    Parameters
    ----------
    tau_s : float
        Delay τ [s], finite, ≥ 0.
    order : int
        n, 1 to :data:`MAX_ORDER` (10) [-].

    Returns
    -------
    num, den : list of float
        Descending powers of s (s in rad/s), ``den[0] = 1``; ``([1.0], [1.0])`` for τ = 0.

    Raises
    ------
    ValueError
        For a negative or non-finite delay, or an order outside 1 to 10.

    Examples
    --------
    >>> pade_coefficients(4.5e-3, 1)
    ([-1.0, 444.44444444444446], [1.0, 444.44444444444446])
    >>> pade_coefficients(0.0, 2)
    ([1.0], [1.0])
    """
    n = _check_order(order)
    tau_s = _check_tau(tau_s)
    if tau_s == 0:
        return [1.0], [1.0]
    c = [math.factorial(2 * n - k) * math.factorial(n) / (math.factorial(2 * n) * math.factorial(k)
                                                           * math.factorial(n - k)) for k in range(n + 1)]
    # ascending powers of s: den_k = c_k τ^k, num_k = (−1)^k c_k τ^k; then monic, descending
    den_asc = [c[k] * tau_s ** k for k in range(n + 1)]
    num_asc = [(-1) ** k * den_asc[k] for k in range(n + 1)]
    lead = den_asc[n]
    return [v / lead for v in reversed(num_asc)], [v / lead for v in reversed(den_asc)]


def _continuous_phase_rad(coeffs, w) -> np.ndarray:
    """Phase of the polynomial at jω, continuous in ω, up to a constant [rad]."""
    out = np.zeros_like(w)
    for r in np.roots(coeffs):
        # arg(jω − r) = arctan((ω − Im r) / (−Re r)) + a constant (Re r ≠ 0 for a Padé root)
        out += np.arctan((w - r.imag) / -r.real)
    return out


def pade_phase_error_deg(tau_s: float, order: int, f_max_hz: float, n_points: int = PHASE_GRID_POINTS) -> float:
    """Largest phase error of the approximant against ``e^{−j2πfτ}`` up to ``f_max_hz`` [deg].

    The approximant is all-pass (no magnitude error). The error ``∠(P(j2πf) e^{j2πfτ})``
    is taken on the uniform grid ``f_max/n_points … f_max``, and unwrapped: the whole turns
    it has gone through are counted from the approximant's roots (its phase continuous in
    frequency), so the value stays right past 180° at any delay.

    Parameters
    ----------
    tau_s : float
        Delay τ [s], finite, ≥ 0.
    order : int
        Padé order n, 1 to 10 [-].
    f_max_hz : float
        Upper end of the band [Hz], finite, ≥ 0 (2/rev for the summary and the exports).
    n_points : int
        Frequencies on the grid [-], ≥ 1; default :data:`PHASE_GRID_POINTS` (200).

    Returns
    -------
    float
        ``max |∠P(j2πf) + 2πfτ|`` over the grid [deg], ≥ 0; 0 for ``f_max_hz = 0``.

    Raises
    ------
    ValueError
        For a bad delay, order, band or grid size.

    Examples
    --------
    A 4.5 ms delay up to 2/rev of a 300 rpm rotor (10 Hz):

    >>> round(pade_phase_error_deg(4.5e-3, 1, 10.0), 3)
    0.107
    """
    num, den = pade_coefficients(tau_s, order)
    if isinstance(f_max_hz, bool) or not isinstance(f_max_hz, Real) or not (math.isfinite(f_max_hz)
                                                                            and f_max_hz >= 0):
        raise ValueError(f"f_max_hz = {f_max_hz!r}: allowed finite values >= 0 Hz")
    if isinstance(n_points, bool) or not isinstance(n_points, (int, np.integer)) or n_points < 1:
        raise ValueError(f"n_points = {n_points!r}: allowed integers >= 1")
    f = np.linspace(f_max_hz / n_points, f_max_hz, n_points)
    s = 2j * math.pi * f
    resp = np.polyval(num, s) / np.polyval(den, s)
    wrapped = np.angle(resp * np.exp(s * tau_s))
    if tau_s > 0:
        # The same error, continuous in frequency (P(0) = 1: zero phase at ω = 0), tells how many
        # whole turns the wrapped one has lost; below 180° that is none, and nothing changes.
        w = np.concatenate(([0.0], 2 * math.pi * f))
        phase = _continuous_phase_rad(num, w) - _continuous_phase_rad(den, w)
        cont = (phase - phase[0])[1:] + w[1:] * tau_s
        wrapped = wrapped + 2 * math.pi * np.round((cont - wrapped) / (2 * math.pi))
    return float(np.max(np.abs(np.degrees(wrapped))))


def lowest_pade_order(tau_s: float, f_max_hz: float, tol_deg: float = PADE_TOL_DEG,
                      orders=(1, 2, 3)) -> int | None:
    """Lowest Padé order whose phase error up to ``f_max_hz`` is within ``tol_deg``.

    Parameters
    ----------
    tau_s : float
        Delay τ [s], finite, >= 0.
    f_max_hz : float
        Upper end of the band [Hz], finite, >= 0 (2/rev for the exports).
    tol_deg : float
        Largest phase error accepted [deg]; default :data:`PADE_TOL_DEG` (1°).
    orders : iterable of int
        Orders tried, in this order, each 1 to 10 [-]; default 1, 2 and 3.

    Returns
    -------
    int or None
        The first of ``orders`` with :func:`pade_phase_error_deg` <= ``tol_deg``; None
        when none is.

    Examples
    --------
    A 4.5 ms delay up to 10 Hz (2/rev at 300 rpm) needs order 1; 50 ms needs more than 3:

    >>> lowest_pade_order(4.5e-3, 10.0), lowest_pade_order(0.05, 10.0)
    (1, None)
    """
    for n in orders:
        if pade_phase_error_deg(tau_s, n, f_max_hz) <= tol_deg:
            return n
    return None
def pade_table(tau_s: float, f_max_hz: float, orders=(1, 2, 3)) -> dict:
    """Padé approximants of ``e^{−τs}`` and their phase error up to ``f_max_hz``: the run summary's ``pade`` entry.

    Parameters
    ----------
    tau_s : float
        Fitted delay τ [s]; a negative one gets no approximant.
    f_max_hz : float
        Band for the phase error [Hz], > 0; the summary passes 2/rev.
    orders : iterable of int
        Padé orders to tabulate, each 1 to 10 [-]; default 1, 2 and 3.

    Returns
    -------
    dict
        ``{"orders": {n: {"num", "den", "max_phase_error_deg"}},
        "lowest_order_within_1deg_to_2rev": n or None}``: coefficients in descending
        powers of s (s in rad/s), the error [deg] from :func:`pade_phase_error_deg`, and
        the first order within :data:`PADE_TOL_DEG`. For ``tau_s < 0`` the orders are
        empty and a ``"note"`` says why.

    Examples
    --------
    >>> t = pade_table(4.5e-3, 10.0)
    >>> t["lowest_order_within_1deg_to_2rev"], sorted(t["orders"])
    (1, [1, 2, 3])
    """
    if not tau_s >= 0:
        return {"orders": {}, "lowest_order_within_1deg_to_2rev": None,
                "note": f"the fitted delay is negative ({tau_s:.3g} s): no Padé approximant of a delay"}
    out = {}
    best = None
    for n in orders:
        num, den = pade_coefficients(tau_s, n)
        e = pade_phase_error_deg(tau_s, n, f_max_hz)
        out[n] = {"num": num, "den": den, "max_phase_error_deg": e}
        if best is None and e <= PADE_TOL_DEG:
            best = n
    return {"orders": out, "lowest_order_within_1deg_to_2rev": best}


def delay_transfer_function(tau_s: float, order: int = 3):
    """The delay as a python-control ``TransferFunction``, ``e^{−τs}`` replaced by its Padé approximant.

    Parameters
    ----------
    tau_s : float
        Delay τ [s], ≥ 0.
    order : int
        Padé order, 1 to 10 [-]; default 3 (well within 1° up to 2/rev at the delays of
        the paper's rig, see :func:`pade_table`).

    Returns
    -------
    control.TransferFunction
        Continuous time, s in rad/s, all-pass of unit gain.
    """
    import control

    num, den = pade_coefficients(tau_s, order)
    return control.TransferFunction(num, den)
