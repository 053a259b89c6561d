"""The steady state of the locked sample cycle at constant rotor speed: pure arithmetic.

No SimPy. This is the closed form that brackets the discrete-event searches of
:mod:`latency_model.studies.budget.search`, and the source of the limits a plain ``run`` prints
(tests hold the two to the same answers).

One undisturbed cycle (:func:`latency_model.closed_form.cycle_times`, from an idle start)
has three times that matter from its trigger:

* ``r``: the hub packet is ready for the slipring (interrupt latency + hub A/D + build);
* ``H``: the hub is free again (the last board's end-of-packet has arrived): *hub busy*;
* ``C``: the frame's last relayed byte has left the slipring: the *cycle*.

``C > H`` by at least one slipring byte: the hub relays the last reply byte after it has
arrived. Two things go wrong when the sample interval ``T`` is short:

* **hub busy**: ``H > T``. The next trigger finds the hub polling, and is skipped (an
  overrun).
* **slipring carry-over**: ``C - r > T``. The next frame's hub packet is ready before the
  slipring has finished the previous frame, and waits ``d = C - r - T``. The whole next
  cycle (packet, requests, replies, relays) moves by ``d``, so the delay carries from frame
  to frame: ``d[k+1] = max(0, d[k] + C - r - T[k])`` (a Lindley recursion), and the hub is
  busy ``H + d[k]``.

The locked clock's intervals are not all equal (:func:`latency_model.clock.sample_grid`):
``N - 1`` divided periods and a longer last one up to the next 1/rev edge,
which can absorb a carry-over that builds up within the rev. From an idle start the
recursion is periodic from the first rev on when the carry-over's growth over a rev
``S = sum(C - r - T[k])`` is at most 0; when ``S > 0`` it grows without end, and some later
trigger overruns. So the cycle fits, for ever, when ``S <= 0`` and ``H + d[k] <= T[k]`` for
every sample of the periodic rev. A negative ``C - r - T`` everywhere (no carry-over at all)
is the familiar "cycle fits the sample interval up to ``r``".
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: A periodic regime may differ between revs by float noise of the timeline [s].
PERIODIC_TOL_S = 1e-10


@dataclass(frozen=True)
class SteadyState:
    """The periodic regime of the locked cycle (or why there is none).

    Attributes
    ----------
    fits : bool
        No overrun, ever: ``S <= 0`` and ``H + d[k] <= T[k]`` for every sample.
    binding : str
        What limits the cycle here: ``"hub_busy"`` (smallest margin is the hub being free
        for the next trigger) or ``"slipring_carry_over"`` (the carry-over grows from rev to
        rev, ``S > 0``, or is what pushes the hub past a trigger).
    hub_slack_s : float
        ``min_k T[k] - H - d[k]`` over the periodic rev (over the third rev when there is
        none) [s]; negative means overruns.
    cycle_slack_s : float
        ``min_k T[k] - C - d[k]``: the next trigger against the frame's last byte [s].
    carry_over_s : float
        Largest ``d[k]`` of the periodic rev [s].
    growth_per_rev_s : float
        ``S``: how much the carry-over grows per rev when it does not settle [s].
    """

    fits: bool
    binding: str
    hub_slack_s: float
    cycle_slack_s: float
    carry_over_s: float
    growth_per_rev_s: float


def periodic_regime(cycle_s: float, hub_busy_s: float, ready_s: float, intervals_s) -> SteadyState:
    """Run the carry-over recursion over revs of ``intervals_s`` from an idle start.

    Parameters
    ----------
    cycle_s, hub_busy_s, ready_s : float
        ``C``, ``H`` and ``r`` of one undisturbed cycle [s].
    intervals_s : sequence of float
        Trigger-to-trigger intervals of one rev, from the 1/rev edge [s].

    Returns
    -------
    SteadyState
        Slacks and carry-over of the third rev, which is periodic when the recursion
        settles (the carry-over at the start of rev 3 no larger than at rev 2, within
        :data:`PERIODIC_TOL_S`).

    Examples
    --------
    The paper's rig at 128 samples/rev and 484.2 kbaud: the cycle (1564.7 us) is longer
    than the interval (224 ticks of 143.75 kHz, 1558.3 us), by less than the 9.4 us before
    the next hub packet is ready, so nothing carries over, and the hub (free at 1543.0 us)
    never overruns:

    >>> T = 224 / 143750
    >>> s = periodic_regime(1564.7e-6, 1543.0e-6, 9.4e-6, [T] * 127 + [0.2 - 127 * T])
    >>> s.fits, s.binding, round(s.hub_slack_s * 1e6, 1), round(s.cycle_slack_s * 1e6, 1)
    (True, 'hub_busy', 15.3, -6.4)
    """
    t = np.asarray(intervals_s, dtype=float)
    excess = cycle_s - ready_s - t
    growth = math.fsum(excess)
    # Lindley from an idle start, over three revs: d = E - running min of E (E_0 = 0).
    e3 = np.tile(excess, 3)
    cum = np.concatenate(([0.0], np.cumsum(e3)))
    d = (cum - np.minimum.accumulate(cum))[:-1]
    n = t.size
    starts = d[::n]
    d_rev = d[2 * n:]  # the third rev: periodic when the recursion settles
    hub_slack = float(np.min(t - hub_busy_s - d_rev))
    cycle_slack = float(np.min(t - cycle_s - d_rev))
    carry = float(np.max(d_rev))
    settles = starts[2] <= starts[1] + PERIODIC_TOL_S and growth <= PERIODIC_TOL_S
    fits = bool(settles and hub_slack >= 0.0)
    if not settles:
        binding = "slipring_carry_over"
    else:
        # At the margin: does the hub run out of time by itself, or because a carry-over
        # has built up? With none at the tightest sample, it is the hub's own busy time.
        own = float(np.min(t - hub_busy_s))
        binding = "slipring_carry_over" if carry > 0.0 and hub_slack < own else "hub_busy"
    return SteadyState(fits, binding, hub_slack, cycle_slack, carry, growth)


def locked_regime(cycle_s: float, hub_busy_s: float, ready_s: float, *, interval_s: float, last_interval_s: float,
                  samples_per_rev: int) -> SteadyState:
    """:func:`periodic_regime` of the locked clock's rev: ``samples_per_rev - 1`` intervals of
    ``interval_s`` and a last one of ``last_interval_s`` (:func:`latency_model.clock.sample_grid`).

    The same numbers as ``periodic_regime(..., [interval_s] * (N - 1) + [last_interval_s])``,
    bit for bit. When no interval is shorter than the cycle after ``r`` (every excess
    ``C - r - T[k] <= 0``), the running sum of the excesses never rises, so the carry-over
    ``d`` is 0.0 exactly at every sample and the slacks are those of the two intervals:
    that case is computed without the recursion (a bisection of the limits spends most of
    its calls there); any other case runs it.

    Parameters
    ----------
    cycle_s, hub_busy_s, ready_s : float
        ``C``, ``H`` and ``r`` of one undisturbed cycle [s].
    interval_s, last_interval_s : float
        The divided interval and the last interval up to the next 1/rev edge [s].
    samples_per_rev : int
        ``N`` [-], at least 1.

    Returns
    -------
    SteadyState
    """
    n = samples_per_rev
    e, e_last = cycle_s - ready_s - interval_s, cycle_s - ready_s - last_interval_s
    if not (n >= 1 and e_last <= 0.0 and (n == 1 or e <= 0.0)):
        return periodic_regime(cycle_s, hub_busy_s, ready_s, [interval_s] * (n - 1) + [last_interval_s])
    ts = (interval_s, last_interval_s) if n > 1 else (last_interval_s,)
    growth = math.fsum([e] * (n - 1) + [e_last])
    hub_slack = min(t - hub_busy_s for t in ts)
    return SteadyState(hub_slack >= 0.0, "hub_busy", hub_slack, min(t - cycle_s for t in ts), 0.0, growth)
