"""Padé approximants of a pure delay, in closed form (no python-control import).

The [n/n] Padé approximant of ``e^{−sτ}`` is ``N(−sτ)/N(sτ)`` with
``N(x) = Σ_k c_k x^k``, ``c_k = (2n − k)! n! / ((2n)! k! (n − k)!)`` (Baker & Graves-Morris,
*Padé Approximants*; the same coefficients as python-control's ``pade``, which the tests
check). Coefficients are returned in descending powers of ``s``, scaled to a monic
denominator, exactly as ``control.pade`` returns them. Written here so that a run's summary
and tables can carry Padé coefficients without importing python-control (over 0.5 s).
"""

from __future__ import annotations

import math

import numpy as np

#: Phase error a Padé approximant may have up to 2/rev to be "good enough", and so chosen
#: by default [deg] (the one home of this tolerance: :mod:`latency_model.delay.export` uses it too).
PADE_TOL_DEG = 1.0


def pade_coefficients(tau_s: float, order: int) -> tuple[list[float], list[float]]:
    """Numerator and denominator of the [n/n] Padé approximant of ``e^{−sτ}``.

    Parameters
    ----------
    tau_s : float
        Delay τ [s], ≥ 0.
    order : int
        n, 1 to 10.

    Returns
    -------
    num, den : list of float
        Descending powers of s, ``den[0] = 1``.

    Examples
    --------
    >>> pade_coefficients(4.5e-3, 1)
    ([-1.0, 444.44444444444446], [1.0, 444.44444444444446])
    """
    if not (isinstance(order, int) and 1 <= order <= 10):
        raise ValueError(f"order = {order!r}: allowed integers 1 to 10")
    if not (math.isfinite(tau_s) and tau_s >= 0):
        raise ValueError(f"tau_s = {tau_s!r}: allowed finite values >= 0 s")
    n = order
    if tau_s == 0:
        return [1.0], [1.0]
    c = [math.factorial(2 * n - k) * math.factorial(n) / (math.factorial(2 * n) * math.factorial(k)
                                                           * math.factorial(n - k)) for k in range(n + 1)]
    # ascending powers of s: den_k = c_k τ^k, num_k = (−1)^k c_k τ^k; then monic, descending
    den_asc = [c[k] * tau_s ** k for k in range(n + 1)]
    num_asc = [(-1) ** k * den_asc[k] for k in range(n + 1)]
    lead = den_asc[n]
    return [v / lead for v in reversed(num_asc)], [v / lead for v in reversed(den_asc)]


def pade_phase_error_deg(tau_s: float, order: int, f_max_hz: float, n_points: int = 200) -> float:
    """Largest phase error of the approximant against ``e^{−j2πfτ}`` on (0, f_max].

    Parameters
    ----------
    tau_s : float
        Delay τ [s], ≥ 0.
    order : int
        Padé order n, 1 to 10 [-].
    f_max_hz : float
        Upper end of the band [Hz], > 0 (2/rev for the run's summary).
    n_points : int
        Frequencies on the uniform grid ``f_max/n_points … f_max`` [-]; default 200.

    Returns
    -------
    float
        ``max |∠(P(j2πf) e^{j2πfτ})|`` [deg], ≥ 0. The phase is wrapped to ±180°, so the
        value is meaningful while the error stays below 180° (orders 1 to 3 up to 2/rev
        at the delays of interest); :func:`latency_model.delay.export.pade_phase_error_deg`
        unwraps it.

    Examples
    --------
    A 4.5 ms delay up to 2/rev of a 300 rpm rotor (10 Hz):

    >>> round(pade_phase_error_deg(4.5e-3, 1, 10.0), 3)
    0.107
    """
    num, den = pade_coefficients(tau_s, order)
    s = 2j * math.pi * np.linspace(f_max_hz / n_points, f_max_hz, n_points)
    resp = np.polyval(num, s) / np.polyval(den, s)
    err = np.degrees(np.angle(resp * np.exp(s * tau_s)))
    return float(np.max(np.abs(err)))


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
