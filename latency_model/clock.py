"""The hub clock's integer arithmetic, as pure functions (no SimPy).

The hub reads a free-running rev-period timer of ``timer_hz`` on every 1/rev edge, as the
rev period in whole ticks, and divides the reading by the samples per rev in integer
arithmetic (McKillip & Keller 2011, "Electronic System Delays"). These functions are that
arithmetic; :class:`latency_model.components.hub_clock.HubClock` runs it on a SimPy
timeline, and the closed forms (:mod:`latency_model.limits`, the budget studies) use it to
know the sample grid without running anything.
"""

from __future__ import annotations

import math

#: Tolerance of :func:`timer_ticks`, in ticks: simulated times are floats, so an instant
#: that is a whole number of ticks in exact arithmetic can land a hair below it.
TICK_TOLERANCE = 1e-6


def timer_ticks(t_s: float, timer_hz: float) -> int:
    """Count of a free-running timer at ``t_s``.

    Parameters
    ----------
    t_s : float
        Time since the timer was cleared [s].
    timer_hz : float
        Timer rate [Hz].

    Returns
    -------
    int
        ``floor(t_s * timer_hz)`` [tick], with :data:`TICK_TOLERANCE` so that an instant
        that is a whole number of ticks in exact arithmetic (14374.999999 for 14375) counts
        what the hardware counter would show.

    Examples
    --------
    >>> timer_ticks(0.1, 143750.0)
    14375
    """
    return math.floor(t_s * timer_hz + TICK_TOLERANCE)


def max_period_ticks(min_rpm: float, timer_hz: float) -> int:
    """Timer reading at which a rotation counts as none.

    Parameters
    ----------
    min_rpm : float
        Slowest rotation that counts as one [rpm].
    timer_hz : float
        Rev-period timer rate [Hz].

    Returns
    -------
    int
        ``60 / min_rpm`` s in ticks, rounded [tick]: a reading at or above it is no
        rotation. Rounded, not floored, so that ``min_rpm = 60 * timer_hz / (2**b - 1)``
        gives exactly the saturated count ``2**b - 1`` of a ``b``-bit timer despite float
        error.

    Examples
    --------
    >>> max_period_ticks(60 * 143750.0 / 65535, 143750.0)
    65535
    """
    return round(60.0 / min_rpm * timer_hz)


def sample_grid(rpm: float, samples_per_rev: int, timer_hz: float) -> tuple[int, int, float, float]:
    """The locked clock's sample grid at a constant rotor speed.

    Parameters
    ----------
    rpm : float
        Rotor speed [rpm], > 0.
    samples_per_rev : int
        Samples per rev, ``N`` [-].
    timer_hz : float
        Rev-period timer rate [Hz].

    Returns
    -------
    period_ticks : int
        The rev period as the timer reads it [tick].
    sub_ticks : int
        The divided period, ``period_ticks // N`` [tick].
    interval_s : float
        The interval between samples 0 .. N-1 of a rev, ``sub_ticks / timer_hz`` [s].
    last_interval_s : float
        The longer interval from sample N-1 to the next edge [s]: it takes the remainder
        ``period_ticks % N`` ticks and the fraction of a tick the timer did not count.

    Examples
    --------
    >>> sample_grid(300.0, 64, 143750.0)[:2]
    (28750, 449)
    """
    period_s = 60.0 / rpm
    period_ticks = timer_ticks(period_s, timer_hz)
    sub = period_ticks // samples_per_rev
    interval = sub / timer_hz
    return period_ticks, sub, interval, period_s - (samples_per_rev - 1) * interval
