"""The host's time axis and rotor speed, from the hub packet's timer and 1/rev toggle.

**Time axis.** The host's time of an update is the hub packet's timer, unwrapped
(``timer_bits`` wide, at ``timer_hz``); the sample interval is the difference of two
consecutive timer values. Without a timer in the packet, the frames are taken
``nominal_dt_s`` apart.

**Rotor speed.** Ω is ``2π`` over the interval between the last two edges of the hub's
1/rev toggle channel. Before two toggles have been seen it is assumed from the last N
sample intervals, which span one rev of the hub's grid, and before N intervals from N
times the last one: in that first rev the speed is off by the remainder of the hub's
integer division of the rev period, ``(period_ticks mod N) / period_ticks`` (4.9e-4 at
300 rpm and 64 samples/rev with the Fcy/256 timer). Such updates are counted
(:attr:`RotorSpeedEstimate.assumed_updates`).

**Lost 1/rev pulses, stopped rotor.** Once Ω has been measured from two toggles, no
toggle for ``lost_pulse_revs`` measured rev periods (or for ``60 / min_rpm`` s, whichever
is shorter) is declared (``"rev", "lost"``) and Ω is 0 (no estimate) from that update on:
the bound is ``lost_pulse_revs × period`` plus at most one frame interval. Ω is measured
again from two fresh toggles; a rev period longer than ``60 / min_rpm`` is no rotation.
A frame interval longer than ``gap_dt_s`` once the filter has run (a silent hub) leaves
the period unknown in the same way (``"rev", "unknown"``): the host saw no toggle because
it saw nothing.
"""

from __future__ import annotations

import math
from collections import deque

__all__ = ["TWO_PI", "REV_TOLERANCE", "RotorSpeedEstimate"]

#: 2π [rad/rev] (the same double as ``2.0 * math.pi``).
TWO_PI = 2.0 * math.pi

#: A 1/rev interval off the measured rev period by more than this fraction of it is not
#: a rev [-] (see the module docstring for why 25 %).
REV_TOLERANCE = 0.25


class RotorSpeedEstimate:
    """The host's clock and its measured rotor speed, one update at a time.

    Parameters
    ----------
    samples_per_rev : int
        N, the hub's samples per rev [-].
    timer_hz : float
        The hub packet's timer rate [Hz].
    timer_bits : int
        Width of the timer field [bit] (0: no timer in the packet).
    toggle_index : int
        Hub channel of the 1/rev toggle (``2 N_b``).
    toggle_threshold : int
        Count at and above which the toggle channel is high (the Hall channels' mid-scale).
    nominal_dt_s : float
        Frame interval assumed before the timer gives one [s].
    min_rpm : float
        With no 1/rev toggle for ``60 / min_rpm`` s the rotor is taken as stopped [rpm].
    lost_pulse_revs : float
        No toggle within this many measured rev periods: pulses lost [rev].
    gap_dt_s : float
        A frame interval longer than this, once the filter has run, leaves the rev period
        unknown [s].
    rev_tolerance : float
        A 1/rev interval off the measured rev period by more than this fraction of it
        is inconsistent [-] (:data:`REV_TOLERANCE`).
    events : list, optional
        Where the declarations ``(t_s, frame, "rev", what, reason)`` go (the observer's
        log); a new list if not given.

    Attributes
    ----------
    t_host : float or None
        Host time of the last update [s].
    omega_known_from_s : float or None
        When the first estimate with Ω measured from two 1/rev toggles was available
        (None until then) [s]; updates before it had an assumed Ω (:attr:`assumed_updates`).
    assumed_updates : int
        Updates whose Ω was assumed from the sample intervals [-].
    stale_omega_s : list of (float, float)
        Host-time windows ``(last toggle, declaration)`` [s] of each lost-pulse
        declaration: the updates in them used an Ω that was stale, which the host could
        only know afterwards (the metrics and delay fits leave them out).
    """

    def __init__(self, *, samples_per_rev: int, timer_hz: float, timer_bits: int, toggle_index: int,
                 toggle_threshold: int, nominal_dt_s: float, min_rpm: float, lost_pulse_revs: float,
                 gap_dt_s: float, rev_tolerance: float = REV_TOLERANCE, events: list | None = None):
        self.n = samples_per_rev
        self.timer_hz = timer_hz
        self.timer_mod = 1 << timer_bits if timer_bits else 0
        self.toggle_index = toggle_index
        self.toggle_threshold = toggle_threshold
        self.nominal_dt = nominal_dt_s
        #: With no 1/rev toggle for this long the host takes the rotor as stopped [s].
        self.stale_s = 60.0 / min_rpm
        self.lost_pulse_revs = lost_pulse_revs
        self.gap_dt_s = gap_dt_s
        self.rev_tolerance = rev_tolerance
        self.events = [] if events is None else events
        self.t_host = None
        self.timer_prev = None
        self.toggle_prev = None
        self.edges: list[float] = []  # host times of the toggle's edges since Ω was last unknown [s]
        self.t_start = None
        # Host times of the last N + 1 updates: N sample intervals are one rev of the hub's
        # grid, whatever the remainder of its integer division went to the last interval.
        self._t_last = deque(maxlen=samples_per_rev + 1)
        self.omega_known_from_s = None
        self.assumed_updates = 0
        self._edges_fresh = True  # False after lost pulses: Ω needs two new toggles
        self.stale_omega_s: list = []
        # The last rev period Ω was measured from (None while Ω is unknown), the reference
        # a new edge's interval is checked against [s]; and whether Ω waits for three
        # consistent fresh edges after an inconsistent one.
        self._period_s = None
        self._confirm = False
        #: Inconsistent 1/rev edges declared [-].
        self.inconsistent_edges = 0

    def update(self, hub_items, hub_timer, frame: int, t_avail: float, ran: bool) -> tuple[float, float]:
        """The sample interval and rotor speed of one update.

        Parameters
        ----------
        hub_items : sequence of int
            The hub packet's counts (the toggle at :attr:`toggle_index`).
        hub_timer : int or None
            The hub packet's timer [tick] (None: none in the packet).
        frame : int
            The frame's index (for the declarations).
        t_avail : float
            When the update's estimate is available [s] (for the declarations).
        ran : bool
            Whether the filter has run (before that a long first interval is no gap).

        Returns
        -------
        (dt_s, omega_rad_s) : tuple of float
            The sample interval [s] and the rotor speed [rad/s] (0: none measured).
        """
        # Host time axis from the hub timer (unwrapped), and the sample interval.
        if self.timer_mod and hub_timer is not None:
            if self.timer_prev is None:
                dt = self.nominal_dt
                self.t_host = hub_timer / self.timer_hz
            else:
                dt = ((hub_timer - self.timer_prev) % self.timer_mod) / self.timer_hz
                self.t_host += dt
            self.timer_prev = hub_timer
        else:
            dt = self.nominal_dt
            self.t_host = (self.t_host or 0.0) + dt
        t_host = self.t_host
        self._t_last.append(t_host)
        high = hub_items[self.toggle_index] >= self.toggle_threshold
        prev = self.toggle_prev
        edges = self.edges
        if prev is not None and high != prev:
            self._edge(t_host, frame, t_avail, ran and dt > self.gap_dt_s)
        self.toggle_prev = high
        if self.t_start is None:
            self.t_start = t_host
        if self._confirm:
            return dt, 0.0  # after an inconsistent edge Ω waits for three consistent ones
        if len(edges) >= 2:
            last = edges[-1]
            period = last - edges[-2]
            stale = self.stale_s
            if period > stale:
                return dt, 0.0  # slower than the slowest rotation the hub can time: none
            bound = self.lost_pulse_revs * period
            if t_host - last > (bound if bound < stale else stale):
                # Lost pulses or a stopped rotor: none from here until two fresh toggles.
                self.stale_omega_s.append((last, t_host))
                del edges[:]
                self._period_s = None
                self._edges_fresh = False
                self.events.append((t_avail, frame, "rev", "lost", "no 1/rev toggle"))
                return dt, 0.0
            if ran and dt > self.gap_dt_s:
                # A gap in the frames (checked after the lost-pulse bound): the host saw no
                # toggle in it because it saw nothing, not because pulses were lost. The
                # toggles it missed leave the period unknown: Ω is measured again, from two
                # fresh toggles.
                if edges or self._edges_fresh:
                    self.events.append((t_avail, frame, "rev", "unknown", "frame gap"))
                del edges[:]
                self._period_s = None
                self._edges_fresh = False
                return dt, 0.0
            if not self._edges_fresh:
                self._edges_fresh = True
                self.events.append((t_avail, frame, "rev", "measured", "two fresh toggles"))
            if self.omega_known_from_s is None:
                self.omega_known_from_s = t_avail
            self._period_s = period
            return dt, TWO_PI / period
        if not self._edges_fresh:
            return dt, 0.0  # after lost pulses Ω is measured again, never assumed
        last_edge = edges[-1] if edges else self.t_start
        if t_host - last_edge > self.stale_s:
            return dt, 0.0  # no 1/rev toggle for too long: the rotor is not turning
        t_last = self._t_last
        if len(t_last) > self.n and t_last[-1] > t_last[0]:
            # Before two toggles: the last N intervals. (N x one interval would be off by the
            # division's remainder: -0.05 % on 449-tick intervals at 300 rpm, +3 % on the
            # longer last one.)
            self.assumed_updates += 1
            return dt, 2.0 * math.pi / (t_last[-1] - t_last[0])
        if 0 < dt < math.inf:
            # Before two 1/rev toggles the data do not give Ω: assume the frames are 1/N rev
            # apart (wrong if triggers were skipped).
            self.assumed_updates += 1
            return dt, 2.0 * math.pi / (self.n * dt)
        return dt, 0.0

    def _edge(self, t_host: float, frame: int, t_avail: float, gap: bool) -> None:
        """A toggle edge at host time ``t_host`` [s]: accepted, or declared inconsistent.

        Parameters
        ----------
        t_host : float
            Host time of the update that saw the edge [s].
        frame : int
            The frame's index (for the declarations).
        t_avail : float
            When the update's estimate is available [s] (for the declarations).
        gap : bool
            The update ends a frame gap: the edges it missed leave the period unknown
            (declared by :meth:`update`), so this one is not checked against it.
        """
        edges = self.edges
        tol = self.rev_tolerance
        ref = self._period_s
        if ref is not None and edges and not gap and abs((t_host - edges[-1]) - ref) > tol * ref:
            # Not a rev of the measured period: no estimate from here until three fresh
            # edges agree (this one may be the spurious one, so it cannot start a rev).
            self.inconsistent_edges += 1
            self.events.append((t_avail, frame, "rev", "inconsistent",
                                f"1/rev interval off the rev period by more than {tol:.0%}"))
            self._period_s = None
            self._confirm = True
            self._edges_fresh = False
            edges[:] = [t_host]
            return
        edges.append(t_host)
        if self._confirm and len(edges) >= 3:
            older = edges[-2] - edges[-3]
            if abs((edges[-1] - edges[-2]) - older) <= tol * older:
                self._confirm = False  # two consistent fresh revs: Ω is measured again
            else:
                del edges[:-2]
