"""The 1/rev pulse: a SimPy timeout at each pass of the pickup.

The edge times come from the rotor's azimuth (:class:`latency_model.rotor_speed.RotorSpeed`),
so a varying rotor speed moves them. A stopped rotor gives no edges, and the hub clock
falls back to free-running.

**Hooks** (how the pickup and its wiring fail, for a fault injector or a test). Each pass
of the pickup at ``t`` goes through them in this order:

1. :meth:`RevSource.add_edge_filter`: ``keep(t)`` false for any filter, and the pass gives
   no edge (an open pickup or wiring);
2. :meth:`RevSource.add_edge_delay`: the edge comes the sum of the ``delay(t)`` late (a
   noisy threshold);
3. :meth:`RevSource.add_extra_edges`: further edges ``after(t)`` seconds after the (late)
   edge (contact bounce).

:meth:`RevSource.add_edge_times` adds edges at instants of their own, whatever the rotor
does (noise pickup). The edges the hub sees are in :attr:`RevSource.fired_s`;
:attr:`RevSource.edges_s` stays the pickup's true passes. Without hooks the passes are
the edges, at no cost.
"""

from __future__ import annotations

import math

from latency_model.rotor_speed import RotorSpeed


class RevSource:
    """Fires ``on_edge(t_s)`` at every 1/rev edge up to ``horizon_s``.

    Parameters
    ----------
    env : simpy.Environment
    rotor : RotorSpeed
    on_edge : callable
        Called with the edge time [s] (the hub's input-capture interrupt).
    horizon_s : float
        No edges are generated after this time [s].

    Attributes
    ----------
    edges_s : list of float
        The pickup's passes [s].
    fired_s : list of float
        The edges the hub saw [s]: ``edges_s`` itself until a hook is added, then a list
        of its own.
    settled : bool
        False while an edge is being handed to the hub before the edges that follow from
        it are scheduled (a hook's extra edges, or the next of :meth:`add_edge_times`):
        every edge still to come is then not yet a SimPy event.
    on_unsure : callable or None
        Called (no arguments) when the first hook is added: from then on a scheduled pass
        may give no edge, or a late one (:meth:`sure_edge_s`).
    """

    def __init__(self, env, rotor: RotorSpeed, on_edge, horizon_s: float):
        self.env = env
        self.rotor = rotor
        self.on_edge = on_edge
        self.horizon_s = horizon_s
        self.edges_s: list[float] = []
        self.fired_s = self.edges_s
        self._deliver = on_edge
        self._keep: list = []
        self._delays: list = []
        self._extras: list = []
        self.settled = True
        self.on_unsure = None
        self._next_s = math.inf  # when the next pass's timeout fires (as SimPy forms it), inf: none
        # Edge times as Python floats (the same doubles): a numpy scalar here would make
        # every event time after it a numpy scalar, and all timeline arithmetic slower.
        t = float(rotor.next_edge_at_or_after(env.now))
        if math.isfinite(t) and t <= horizon_s:
            env.timeout(t - env.now).callbacks.append(self._edge)
            self._next_s = env.now + (t - env.now)

    def _edge(self, ev) -> None:
        # The next edge's timeout is started before the edge is handled, as a process
        # that yields it after calling ``on_edge`` (which only interrupted the clock) would.
        env = self.env
        now = env.now
        self.edges_s.append(now)
        t = float(self.rotor.next_edge_after(now))
        if math.isfinite(t) and t <= self.horizon_s:
            env.timeout(t - env.now).callbacks.append(self._edge)
            self._next_s = now + (t - now)
        else:
            self._next_s = math.inf
        self._deliver(now)

    def sure_edge_s(self) -> float:
        """The instant of the next edge that is sure to reach ``on_edge`` at that instant [s]:
        the next pass's, while no hook is added (every pass is then an edge); inf with hooks,
        or with no pass scheduled."""
        return self._next_s if self._deliver is self.on_edge else math.inf

    # -- hooks --------------------------------------------------------------------------
    def add_edge_filter(self, keep) -> None:
        """Let a pass of the pickup give an edge only if ``keep`` says so.

        Parameters
        ----------
        keep : callable
            ``keep(t_s) -> bool`` for the pass at ``t_s`` [s]; False for any filter: no
            edge, and the other hooks are not asked.
        """
        self._shaped()
        self._keep.append(keep)

    def add_edge_delay(self, delay) -> None:
        """Delay the edges.

        Parameters
        ----------
        delay : callable
            ``delay(t_s) -> float``: how late the edge of the pass at ``t_s`` comes [s],
            >= 0 (the delays of every hook add up, in the order they were added).
        """
        self._shaped()
        self._delays.append(delay)

    def add_extra_edges(self, after) -> None:
        """Follow an edge by more edges.

        Parameters
        ----------
        after : callable
            ``after(t_s)`` -> iterable of float: for the pass at ``t_s``, further edges
            this long after its (delayed) edge [s], > 0.
        """
        self._shaped()
        self._extras.append(after)

    def add_edge_times(self, next_s, after_s: float) -> None:
        """Edges at instants of their own: ``t1 = next_s(after_s)``, ``t2 = next_s(t1)``, ...

        Parameters
        ----------
        next_s : callable
            ``next_s(t_s) -> float``: the next such edge after ``t_s`` [s]; inf: no more.
            It is asked for the next one when an edge fires (so it may draw at random).
        after_s : float
            Where the sequence starts [s]. Edges after ``horizon_s`` are not fired.
        """
        self._shaped()
        self._next_edge(next_s, after_s)

    # -- the shaped path -----------------------------------------------------------------
    def _shaped(self) -> None:
        """From the first hook on, passes go through :meth:`_pass`, and the edges the hub
        sees get a list of their own."""
        if self._deliver is self.on_edge:
            self.fired_s = list(self.edges_s)
            self._deliver = self._pass
            if self.on_unsure is not None:
                self.on_unsure()

    def _fire(self, t_s: float) -> None:
        self.fired_s.append(t_s)
        self.on_edge(t_s)

    def _later(self, delay_s: float) -> None:
        self.env.timeout(delay_s).callbacks.append(lambda ev: self._fire(self.env.now))

    def _pass(self, t_s: float) -> None:
        """A pickup pass at ``t_s`` [s], through the hooks."""
        for keep in self._keep:
            if not keep(t_s):
                return
        delay = 0.0
        for d in self._delays:
            delay += d(t_s)
        if delay > 0.0:
            self._later(delay)
        else:
            self.settled = not self._extras
            self._fire(t_s)
        for after in self._extras:
            for dt in after(t_s):
                self._later(delay + dt)
        self.settled = True

    def _next_edge(self, next_s, after_s: float) -> None:
        """Start the timeout to the next edge of ``next_s`` after ``after_s`` [s]."""
        t = next_s(after_s)
        if math.isfinite(t) and t <= self.horizon_s:
            def fire(ev):
                self.settled = False
                self._fire(self.env.now)
                self._next_edge(next_s, t)
                self.settled = True
            self.env.timeout(max(t - self.env.now, 0.0)).callbacks.append(fire)
