"""The 1/rev pulse: a SimPy timeout at each pass of the pickup.

The edge times come from the rotor's azimuth (:class:`latency_model.rotor_speed.RotorSpeed`),
so a varying rotor speed moves them. A stopped rotor gives no edges, and the hub clock
falls back to free-running.
"""

from __future__ import annotations

import math

from ..rotor_speed import RotorSpeed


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
    """

    def __init__(self, env, rotor: RotorSpeed, on_edge, horizon_s: float):
        self.env = env
        self.rotor = rotor
        self.on_edge = on_edge
        self.horizon_s = horizon_s
        self.edges_s: list[float] = []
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
        self.on_edge(now)
