"""Correlation metrics and the start-up transient (the paper's Figures 14-18).

Pure functions of arrays. Each compares a value with the truth at the value's own sample
instant; delay is measured separately (see the delay identification).
"""

from __future__ import annotations

import numpy as np


def correlation(truth, value) -> dict:
    """Least-squares line ``value = slope * truth + intercept`` and how well it fits.

    Parameters
    ----------
    truth, value : array_like
        The true and the compared values, sample by sample (the same unit); pairs with a
        non-finite member are left out.

    Returns
    -------
    dict
        ``slope`` [-], ``intercept`` (the values' unit), ``r2`` (coefficient of
        determination of that line, the squared correlation) [-], ``rms_error`` (RMS of
        ``value - truth``, the values' unit), ``relative_rms_error`` (over the RMS of the
        truth's variation) [-], ``n`` (pairs used). Without variation in the truth (fewer
        than 3 pairs, or a constant truth) all but ``rms_error`` and ``n`` are None;
        ``r2`` is None too for constant values.
    """
    x = np.asarray(truth, dtype=float)
    y = np.asarray(value, dtype=float)
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    sx = float(np.std(x)) if x.size else 0.0
    if x.size < 3 or sx <= 1e-12 * (1.0 + float(np.max(np.abs(x)))):
        # No variation to correlate against (a run too short for its inputs).
        return {"slope": None, "intercept": None, "r2": None,
                "rms_error": float(np.sqrt(np.mean((y - x) ** 2))) if x.size else None,
                "relative_rms_error": None, "n": int(x.size)}
    dx, dy = x - x.mean(), y - y.mean()
    vx, vy, cxy = float(np.mean(dx * dx)), float(np.mean(dy * dy)), float(np.mean(dx * dy))
    slope = cxy / vx
    err = y - x
    rms = float(np.sqrt(np.mean(err ** 2)))
    return {"slope": slope, "intercept": float(y.mean() - slope * x.mean()),
            "r2": cxy * cxy / (vx * vy) if vy > 0 else None,
            "rms_error": rms, "relative_rms_error": rms / sx, "n": int(x.size)}


def transient_end_s(t, truth, value, window: int = 64, rel_tol: float = 0.05) -> float:
    """When the start-up transient is over [s, from the first sample] (the paper's Figure 18).

    The error envelope is the RMS of ``value - truth`` over a trailing window of
    ``window`` samples (one rev at 64 samples/rev). The transient is over at the start of
    the first window whose envelope is below ``tol = max(rel_tol * RMS(truth variation),
    2 * median(envelope))``; the median term keeps a steady error (sensor, position or
    delay effects) from being taken for a transient. Later excursions (a manoeuvre, a
    fault) are not start-up and do not move the answer.

    Parameters
    ----------
    t : array_like
        Sample instants [s].
    truth, value : array_like
        The true and the estimated values at them (the same unit).
    window : int
        Samples in the trailing RMS window [-] (at most a quarter of the samples).
    rel_tol : float
        The envelope's tolerance relative to the RMS of the truth's variation [-].

    Returns
    -------
    float
        Time from the first sample to the end of the transient [s] (0: none; the whole
        span when the envelope never drops below the tolerance).
    """
    t = np.asarray(t, dtype=float)
    e = np.asarray(value, dtype=float) - np.asarray(truth, dtype=float)
    n = e.size
    if n == 0:
        return 0.0
    w = max(1, min(window, n // 4 or 1))
    # Trailing-window RMS; the first w - 1 points average over what there is so far.
    csum = np.cumsum(e * e)
    lagged = np.concatenate((np.zeros(w), csum[:-w])) if n > w else np.zeros(n)
    env = np.sqrt((csum - lagged[:n]) / np.minimum(np.arange(1, n + 1), w))
    tol = max(rel_tol * float(np.std(truth)), 2.0 * float(np.median(env)))
    below = np.nonzero(env <= tol)[0]
    if below.size == 0:
        return float(t[-1] - t[0])
    k = below[0]
    return float(t[max(k - w + 1, 0)] - t[0]) if k >= w - 1 else 0.0
