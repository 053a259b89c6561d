"""Correlation metrics and the start-up transient (the paper's Figures 14-18).

Pure functions of arrays. Each compares a value with the truth at the value's own sample
instant; delay is measured separately (see the delay identification).
"""

from __future__ import annotations

import numpy as np


def correlation(truth, value) -> dict:
    """Least-squares line ``value = slope * truth + intercept`` and how well it fits.

    Returns ``slope``, ``intercept``, ``r2`` (coefficient of determination of that line,
    the squared correlation), ``rms_error`` (RMS of ``value - truth``, in the values'
    unit), ``relative_rms_error`` (over the RMS of the truth's variation), ``n``.
    """
    x = np.asarray(truth, dtype=float)
    y = np.asarray(value, dtype=float)
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    if x.size < 3 or np.ptp(x) == 0:
        return {"slope": None, "intercept": None, "r2": None, "rms_error": None,
                "relative_rms_error": None, "n": int(x.size)}
    slope, intercept = np.polyfit(x, y, 1)
    r = np.corrcoef(x, y)[0, 1]
    err = y - x
    return {"slope": float(slope), "intercept": float(intercept), "r2": float(r * r),
            "rms_error": float(np.sqrt(np.mean(err ** 2))),
            "relative_rms_error": float(np.sqrt(np.mean(err ** 2)) / np.std(x)), "n": int(x.size)}


def transient_end_s(t, truth, value, window: int = 64, rel_tol: float = 0.05) -> float:
    """When the start-up transient is over [s, from the first sample] (the paper's Figure 18).

    The error envelope is the RMS of ``value - truth`` over a moving window of
    ``window`` samples (one rev at 64 samples/rev). The transient is over once the
    envelope stays below ``tol = max(rel_tol * RMS(truth variation), 2 * RMS(error over
    the last half))``: the second term keeps a steady error (sensor, position or delay
    effects) from being mistaken for a transient.
    """
    t = np.asarray(t, dtype=float)
    e = np.asarray(value, dtype=float) - np.asarray(truth, dtype=float)
    n = e.size
    if n == 0:
        return 0.0
    w = max(1, min(window, n // 4 or 1))
    env = np.sqrt(np.convolve(e * e, np.ones(w) / w, mode="full")[w - 1: n + w - 1])  # trailing window
    half = e[n // 2:]
    tol = max(rel_tol * float(np.std(truth)), 2.0 * float(np.sqrt(np.mean(half ** 2))))
    bad = np.nonzero(env > tol)[0]
    if bad.size == 0:
        return 0.0
    last = bad[-1]
    return float(t[min(last + 1, n - 1)] - t[0])
