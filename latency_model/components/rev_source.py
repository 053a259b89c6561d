"""The 1/rev pulse: a SimPy process that fires at each pass of the pickup.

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
        self.process = env.process(self._run())

    def _run(self):
        env = self.env
        t = self.rotor.next_edge_at_or_after(env.now)
        while math.isfinite(t) and t <= self.horizon_s:
            yield env.timeout(t - env.now)
            self.edges_s.append(env.now)
            self.on_edge(env.now)
            t = self.rotor.next_edge_after(env.now)
