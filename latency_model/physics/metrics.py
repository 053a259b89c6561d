"""Correlation metrics and the start-up transient (the paper's Figures 14-18).

Pure functions of arrays. Each compares a value with the truth at the value's own sample
instant; delay is measured separately (see the delay identification).
"""

from __future__ import annotations

import math

import numpy as np


def median(x) -> float:
    """The median of the values of ``x``, bit for bit :func:`numpy.median`'s (NaN if any is NaN).

    :func:`numpy.median` checks its result for NaN with :mod:`numpy.ma`, whose import costs a run's
    analysis more than all its medians; this is the same partition and the same mean of the
    middle one or two values, without it.

    Parameters
    ----------
    x : array_like
        The values (any unit; read as float64).

    Returns
    -------
    float
        Their median (the unit of ``x``); NaN when one of them is NaN or there is none.

    Examples
    --------
    >>> median([3.0, 1.0, 2.0]), median([4.0, 1.0, 3.0, 2.0]), median([1.0, float("nan")])
    (2.0, 2.5, nan)
    """
    a = np.asarray(x, dtype=np.float64).ravel()
    n = a.size
    if n == 0:
        return float("nan")
    k = n // 2
    # As numpy.median: the middle one (odd n) or two (even n) and the last (a NaN sorts there).
    part = np.partition(a, [k, -1] if n % 2 else [k - 1, k, -1])
    if math.isnan(part[-1]):
        return float("nan")
    # numpy's mean: a sum from 0.0 (so -0.0 comes out 0.0), over the count.
    return 0.0 + float(part[k]) if n % 2 else (0.0 + float(part[k - 1]) + float(part[k])) / 2



def percentile(x, q: float) -> float:
    """The ``q``-th percentile of the values of ``x``, bit for bit :func:`numpy.percentile`'s (its default
    linear interpolation; NaN if any is NaN).

    :func:`numpy.percentile` finds its order statistics through :func:`numpy.unique`, which imports
    :mod:`numpy.ma`; this is the same partition, the same virtual index and the same interpolation,
    without it.

    Parameters
    ----------
    x : array_like
        The values (any unit; read as float64).
    q : float
        The percentile, 0 to 100 [%].

    Returns
    -------
    float
        The percentile (the unit of ``x``); NaN when one of the values is NaN or there is none.

    Examples
    --------
    >>> percentile([1.0, 2.0, 3.0, 4.0], 50), percentile([1.0, 2.0, 3.0, 4.0], 99)
    (2.5, 3.9699999999999998)
    """
    if not 0 <= q <= 100:  # as numpy.percentile refuses it
        raise ValueError(f"percentile: q = {q!r}; allowed: 0 to 100 [%]")
    a = np.asarray(x, dtype=np.float64).ravel()
    n = a.size
    if n == 0:
        return float("nan")
    v = (n - 1) * (q / 100)  # numpy's virtual index of the linear method
    if v >= n - 1:  # at the top: numpy takes the last value twice, with a weight from the index -1
        lo = hi = n - 1
        gamma = v + 1
    else:
        lo = math.floor(v)
        hi = lo + 1
        gamma = v - lo
    part = np.partition(a, sorted({0, lo, hi, n - 1}))
    if math.isnan(part[-1]):
        return float("nan")
    lo_v, hi_v = float(part[lo]), float(part[hi])
    d = hi_v - lo_v
    # numpy's lerp: from the lower value below a weight of 0.5, from the upper one from there on.
    return hi_v - d * (1 - gamma) if gamma >= 0.5 else lo_v + d * gamma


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
    tol = max(rel_tol * float(np.std(truth)), 2.0 * median(env))
    below = np.nonzero(env <= tol)[0]
    if below.size == 0:
        return float(t[-1] - t[0])
    k = below[0]
    return float(t[max(k - w + 1, 0)] - t[0]) if k >= w - 1 else 0.0
