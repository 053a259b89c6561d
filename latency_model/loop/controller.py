"""The feedback law on the host, in the discrete-event model (issue 8).

Individual-blade rotor state feedback on each instrumented blade (the observer's blade):

    u = θ_test(t_u) − g (K_β β̂ + K_β̇ β̂̇ / Ω)          (:class:`latency_model.control.IndividualBladeLaw`)

held from the update instant ``t_u + compute_s`` until the next update, and passed through
the servo (:mod:`latency_model.loop.actuator`) to the blade's pitch. The update is

* ``"estimate"``: one per new estimate, ``t_u`` = the instant the observer's estimate is
  available to the law (``t_avail``, the host's timeline);
* ``"frame"``: one per tick of the control computer's own clock, ``t_u = j / f_frame``
  (j = 0, 1, ...), holding the latest estimate with ``t_avail <= t_u`` (a flight simulation's
  50-200 Hz loop).

The test input is read at ``t_u`` too (a digital law reads the pilot when it runs). Before
``engage_s`` the feedback term is 0 (the observer's start-up transient is not fed back).
Ω is a constant of the law: the scenario's initial rotor speed.

**Causality.** The observer hands an estimate to the law (``observer.listeners``) no later
than ``lead_s = host.rx_latency_s + host.compute_s`` before ``t_avail``: the host calls it
when the frame's last block is read, and the estimate is available after the receive latency
and the compute. An estimate the law has not been given yet therefore changes the pitch only
after ``env.now + lead_s + compute_s``: up to that instant (:meth:`Controller.known_until`)
the pitch is decided, and the flap model may be evaluated there (the A/D samples a few µs
after the trigger that starts the cycle); beyond it the flap model refuses. Integration steps
are committed only to ``env.now`` (:meth:`Controller.committed_until`).
"""

from __future__ import annotations

import math
from bisect import bisect_right
from dataclasses import dataclass

import numpy as np

from .actuator import ServoTrack

#: The allowed values of :attr:`ControllerSpec.update`.
UPDATES = ("estimate", "frame")


@dataclass(frozen=True, kw_only=True)
class ControllerSpec:
    """What the law needs, built once from the scenario's ``[control]`` section.

    Parameters
    ----------
    law : latency_model.control.IndividualBladeLaw
        K_β, K_β̇ [rad/rad] and the loop gain g [-].
    omega_rad_s : float
        Ω of the law's rate normalisation [rad/s].
    update : str
        ``"estimate"`` or ``"frame"``.
    frame_rate_hz : float
        Control frame rate for ``"frame"`` [Hz].
    compute_s : float
        Law compute time, update to command [s].
    engage_s : float
        Feedback is zero before this instant [s].
    lead_s : float
        Shortest time from an estimate reaching the law to its availability [s] (module docstring).
    blades : tuple of int
        The instrumented blades, 1-based (the observer's).
    """

    law: object
    omega_rad_s: float
    update: str = "estimate"
    frame_rate_hz: float = 100.0
    compute_s: float = 0.0
    engage_s: float = 0.0
    lead_s: float = 0.0
    blades: tuple = (1,)

    def __post_init__(self):
        if self.update not in UPDATES:
            raise ValueError(f"update={self.update!r}: must be one of {', '.join(map(repr, UPDATES))}")
        if not (math.isfinite(self.omega_rad_s) and self.omega_rad_s > 0):
            raise ValueError(f"omega_rad_s={self.omega_rad_s!r}: the loop needs a turning rotor (> 0 rad/s)")

    @classmethod
    def from_scenario(cls, scn, omega_rad_s: float) -> "ControllerSpec":
        from ..control import IndividualBladeLaw

        c = scn.control
        law = IndividualBladeLaw(k_beta=c.k_beta, k_beta_dot=c.k_beta_dot, gain=c.gain)
        return cls(law=law, omega_rad_s=omega_rad_s, update=c.update, frame_rate_hz=c.frame_rate_hz,
                   compute_s=c.compute_s, engage_s=c.engage_s,
                   lead_s=scn.host.rx_latency_s + scn.host.compute_s, blades=(scn.observer.blade,))


class Controller:
    """The law and the servo of each instrumented blade, driven by the observer's estimates.

    Parameters
    ----------
    env : simpy.Environment
        The discrete-event clock (read, never advanced here).
    spec : ControllerSpec
    actuator : latency_model.control.ActuatorSpec
    test_input : latency_model.physics.inputs.Signal
        Pilot/test pitch [rad].

    The flap model's ``pitch_input`` interface: :attr:`blades` (0-based), :meth:`theta`,
    :meth:`committed_until`, :meth:`known_until`.
    """

    def __init__(self, env, spec: ControllerSpec, actuator, test_input):
        self.env = env
        self.spec = spec
        self.test = test_input
        self.blades = tuple(b - 1 for b in spec.blades)
        self.servos = [ServoTrack(actuator) for _ in self.blades]
        #: Estimates given to the law: (t_avail_s, beta_hat_rad, beta_dot_hat_rad_s), per blade.
        self.estimates = [[] for _ in self.blades]
        self._t_avail = [[] for _ in self.blades]
        self._next_tick = 0
        #: Updates: (t_update_s, t_command_s, u_rad, feedback_rad), per blade.
        self.updates = [[] for _ in self.blades]
        #: The run's stop instant [s]: from there on nothing new reaches the law, the pitch is
        #: decided everywhere (held after the last update), and the flap may be read anywhere.
        self.finished_at_s = math.inf

    # -- the observer's hook ---------------------------------------------------------------
    def on_estimate(self, t_avail_s: float, blade: int, beta_hat_rad: float, beta_dot_hat_rad_s: float) -> None:
        """``observer.listeners`` entry: a new estimate of ``blade`` (1-based)."""
        j = self.blades.index(blade - 1)
        self.estimates[j].append((t_avail_s, beta_hat_rad, beta_dot_hat_rad_s))
        self._t_avail[j].append(t_avail_s)
        if self.spec.update == "estimate":
            self._update(j, t_avail_s, (beta_hat_rad, beta_dot_hat_rad_s))

    def _update(self, j: int, t_u: float, est) -> None:
        s = self.spec
        pilot = float(self.test.value(np.array([t_u]))[0])
        fb = 0.0
        if est is not None and t_u >= s.engage_s:
            fb = s.law.command(beta=est[0], beta_dot=est[1], omega_rad_s=s.omega_rad_s)
        t_c = t_u + s.compute_s
        self.servos[j].command(t_c, pilot + fb)
        self.updates[j].append((t_u, t_c, pilot + fb, fb))

    def _ticks_to(self, t_s: float) -> None:
        """Frame mode: make the updates whose commands start by ``t_s``."""
        s = self.spec
        period = 1.0 / s.frame_rate_hz
        while True:
            t_u = self._next_tick * period
            if t_u + s.compute_s > t_s:
                return
            for j in range(len(self.blades)):
                i = bisect_right(self._t_avail[j], t_u) - 1
                est = self.estimates[j][i][1:] if i >= 0 else None
                self._update(j, t_u, est)
            self._next_tick += 1

    # -- the flap model's pitch_input interface -------------------------------------------
    def theta(self, t_s, j: int) -> np.ndarray:
        """Servo pitch of ``blades[j]`` at the instants ``t_s`` [rad]."""
        t = np.asarray(t_s, dtype=float)
        if self.spec.update == "frame" and t.size:
            self._ticks_to(min(float(t.max()), self.known_until()))
        return self.servos[j].theta(t)

    def committed_until(self) -> float:
        """The flap model commits steps up to the present [s]."""
        now = float(self.env.now)
        return math.inf if now >= self.finished_at_s else now

    def known_until(self) -> float:
        """The pitch is decided up to here [s] (module docstring)."""
        now = float(self.env.now)
        if now >= self.finished_at_s:
            return math.inf
        return now + self.spec.lead_s + self.spec.compute_s

    # -- records --------------------------------------------------------------------------
    def update_table(self, j: int = 0) -> dict:
        """Updates of ``blades[j]`` as arrays: ``t_update_s``, ``t_command_s``, ``u_rad``, ``feedback_rad``."""
        a = np.asarray(self.updates[j], dtype=float).reshape(-1, 4)
        return {"t_update_s": a[:, 0], "t_command_s": a[:, 1], "u_rad": a[:, 2], "feedback_rad": a[:, 3]}
