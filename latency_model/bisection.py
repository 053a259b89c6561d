"""The one bisection every limit search uses: a monotone yes/no question bisected to a tolerance.

A limit (the minimum baud, the maximum rpm or samples per rev, a stable-gain limit) is where a monotone
predicate ``fits(x)`` changes from true to false. :func:`bisect_geometric` halves the ratio between a value
that fits and one that does not (geometric midpoints: the quantities are positive and span decades);
:func:`bisect_integer` does the same on whole numbers.
"""

from __future__ import annotations

import math
from typing import Callable


def bisect_geometric(fits: Callable[[float], bool], ok: float, bad: float, *, rel_tol: float,
                     max_iter: int = 200) -> tuple[float, float]:
    """Bisect between a value that fits and one that does not, at geometric midpoints.

    Parameters
    ----------
    fits : callable
        ``fits(x) -> bool``, monotone between ``ok`` and ``bad``.
    ok : float
        A value that fits (> 0) [the quantity's unit].
    bad : float
        A value that does not fit (> 0), above or below ``ok`` [the same unit].
    rel_tol : float
        Stop when the larger of the two ends is within ``1 + rel_tol`` of the smaller [-].
    max_iter : int
        Most predicate calls [-]; 200 halvings reach any tolerance a float can hold.

    Returns
    -------
    ok, bad : float
        The last value that fitted and the last that did not, within ``rel_tol`` of each other.

    Examples
    --------
    >>> ok, bad = bisect_geometric(lambda baud: baud >= 236800.0, 1e6, 9600.0, rel_tol=1e-9)
    >>> round(ok), ok >= 236800.0 > bad
    (236800, True)
    """
    for _ in range(max_iter):
        if max(ok, bad) / min(ok, bad) <= 1.0 + rel_tol:
            break
        mid = math.sqrt(ok * bad)
        if fits(mid):
            ok = mid
        else:
            bad = mid
    return ok, bad


def bisect_integer(fits: Callable[[int], bool], lo: int, hi: int) -> int:
    """The largest integer in ``[lo, hi]`` that fits, for a predicate true up to it and false above.

    Parameters
    ----------
    fits : callable
        ``fits(n) -> bool``, true up to the limit and false above it.
    lo, hi : int
        The range searched [-].

    Returns
    -------
    int
        The largest ``n`` that fits; ``lo - 1`` when not even ``lo`` fits.

    Examples
    --------
    >>> bisect_integer(lambda n: n <= 144, 1, 1000)
    144
    """
    if not fits(lo):
        return lo - 1
    if fits(hi):
        return hi
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if fits(mid):
            lo = mid
        else:
            hi = mid
    return lo
