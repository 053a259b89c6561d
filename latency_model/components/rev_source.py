"""The 1/rev pulse: a SimPy timeout at each pass of the pickup.

The edge times come from the rotor's azimuth (:class:`latency_model.rotor_speed.RotorSpeed`),
so a varying rotor speed moves them. A stopped rotor gives no edges, and the hub clock
falls back to free-running.

**Faults** (issue 7; :mod:`latency_model.faults`), for pickup passes in their window:

* ``rev_lost``: the pass gives no edge (the pickup or its wiring is open);
* ``rev_jitter``: the edge comes ``abs(N(0, value))`` late (a noisy threshold);
* ``rev_doubled``: a second edge follows ``delay_s`` after the (possibly late) edge
  (contact bounce);
* ``rev_spurious``: extra edges at the instants of a Poisson process of ``rate`` [1/s]
  in the window (noise pickup), whatever the rotor does.

Each draws from its own generator. The edges the hub sees are in :attr:`RevSource.fired_s`;
:attr:`RevSource.edges_s` stays the pickup's true passes.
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
    faults : sequence of ScheduledFault, optional
        The 1/rev faults (``rev_lost``, ``rev_jitter``, ``rev_doubled``, ``rev_spurious``).

    Attributes
    ----------
    edges_s : list of float
        The pickup's passes [s].
    fired_s : list of float
        The edges the hub saw, faults included (only with faults; else ``edges_s``) [s].
    """

    def __init__(self, env, rotor: RotorSpeed, on_edge, horizon_s: float, faults=()):
        self.env = env
        self.rotor = rotor
        self.on_edge = on_edge
        self.horizon_s = horizon_s
        self.edges_s: list[float] = []
        self.fired_s = self.edges_s
        self._deliver = on_edge
        if faults:
            self._faults = [(f, f.rng()) for f in faults]
            self.fired_s = []
            self._deliver = self._faulty
            for f, rng in self._faults:
                if f.kind == "rev_spurious":
                    self._next_spurious(f, rng, f.start_s)
        # Edge times as Python floats (the same doubles): a numpy scalar here would make
        # every event time after it a numpy scalar, and all timeline arithmetic slower.
        t = float(rotor.next_edge_at_or_after(env.now))
        if math.isfinite(t) and t <= horizon_s:
            env.timeout(t - env.now).callbacks.append(self._edge)

    def _edge(self, ev) -> None:
        # The next edge's timeout is started before the edge is handled, as a process
        # that yields it after calling ``on_edge`` (which only interrupted the clock) would.
        env = self.env
        now = env.now
        self.edges_s.append(now)
        t = float(self.rotor.next_edge_after(now))
        if math.isfinite(t) and t <= self.horizon_s:
            env.timeout(t - env.now).callbacks.append(self._edge)
        self._deliver(now)

    # -- faults ----------------------------------------------------------------------
    def _fire(self, t_s: float) -> None:
        self.fired_s.append(t_s)
        self.on_edge(t_s)

    def _later(self, delay_s: float) -> None:
        self.env.timeout(delay_s).callbacks.append(lambda ev: self._fire(self.env.now))

    def _faulty(self, t_s: float) -> None:
        """A pickup pass at ``t_s`` under the faults active then."""
        on = [(f, rng) for f, rng in self._faults if f.start_s <= t_s < f.end_s]
        if any(f.kind == "rev_lost" for f, _ in on):
            return
        delay = 0.0
        for f, rng in on:
            if f.kind == "rev_jitter":
                delay += abs(float(rng.normal(0.0, f.value)))
        if delay > 0.0:
            self._later(delay)
        else:
            self._fire(t_s)
        for f, _ in on:
            if f.kind == "rev_doubled":
                self._later(delay + f.delay_s)

    def _next_spurious(self, f, rng, after_s: float) -> None:
        """Start the timeout to the next spurious edge of fault ``f`` after ``after_s``."""
        t = after_s + float(rng.exponential(1.0 / f.rate))
        if t < f.end_s and t <= self.horizon_s:
            def fire(ev, f=f, rng=rng, t=t):
                self._fire(self.env.now)
                self._next_spurious(f, rng, t)
            self.env.timeout(max(t - self.env.now, 0.0)).callbacks.append(fire)
