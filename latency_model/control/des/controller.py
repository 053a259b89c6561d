"""The feedback law on the host, in the discrete-event model.

Two laws: :class:`Controller` (individual-blade feedback, below) and :class:`TppController`
(tip-path-plane feedback on the multiblade estimate of every blade, ``control.law = "tpp"``:
its docstring). Both are the flap model's ``pitch_input`` and obey the causality rule below.

Individual-blade rotor state feedback on each instrumented blade (the observer's blade):

    u = θ_test(t_u) − g (K_β β̂ + K_β̇ β̂̇ / Ω)          (:class:`latency_model.control.linear.IndividualBladeLaw`)

held from the update instant ``t_u + compute_s`` until the next update, and passed through
the servo (:mod:`latency_model.control.des.actuator`) to the blade's pitch. The update is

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

from latency_model.control.des.actuator import ServoTrack
from latency_model.control.linear import IndividualBladeLaw, TppLaw

#: The allowed values of :attr:`ControllerSpec.update`.
UPDATES = ("estimate", "frame")


@dataclass(frozen=True, kw_only=True)
class ControllerSpec:
    """What the law needs, built once from the scenario's ``[control]`` section.

    Parameters
    ----------
    law : latency_model.control.linear.IndividualBladeLaw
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
        c = scn.control
        if c.law == "tpp":
            law = TppLaw(K=c.tpp_matrix(), gain=c.gain)
            blades = tuple(range(1, scn.rotor.blades + 1))
        else:
            law = IndividualBladeLaw(k_beta=c.k_beta, k_beta_dot=c.k_beta_dot, gain=c.gain)
            blades = (scn.observer.blade,)
        return cls(law=law, omega_rad_s=omega_rad_s, update=c.update, frame_rate_hz=c.frame_rate_hz,
                   compute_s=c.compute_s, engage_s=c.engage_s,
                   lead_s=scn.host.rx_latency_s + scn.host.compute_s, blades=blades)


class _HeldLaw:
    """What both laws share as the flap model's ``pitch_input``: how far the flap model may
    commit and query, and their servos' limit hits (``env``, ``spec``, ``servos`` and
    ``finished_at_s`` are the subclass's)."""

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

    @property
    def limit_hits(self) -> dict:
        """Servo limit hits, every servo together."""
        return {k: sum(sv.limit_hits[k] for sv in self.servos) for k in ("rate", "position")}


class Controller(_HeldLaw):
    """The law and the servo of each instrumented blade, driven by the observer's estimates.

    Parameters
    ----------
    env : simpy.Environment
        The discrete-event clock (read, never advanced here).
    spec : ControllerSpec
    actuator : latency_model.control.linear.ActuatorSpec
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

    def thetas(self, t_s) -> np.ndarray:
        """:meth:`theta` of every blade at the instants ``t_s`` (n,), (n, len(blades)) [rad]."""
        t = np.asarray(t_s, dtype=float)
        if self.spec.update == "frame" and t.size:
            self._ticks_to(min(float(t.max()), self.known_until()))
        return np.stack([sv.theta(t) for sv in self.servos], axis=-1)

    # -- records --------------------------------------------------------------------------
    def update_table(self, j: int = 0) -> dict:
        """Updates of ``blades[j]`` as arrays: ``t_update_s``, ``t_command_s``, ``u_rad``, ``feedback_rad``."""
        a = np.asarray(self.updates[j], dtype=float).reshape(-1, 4)
        return {"t_update_s": a[:, 0], "t_command_s": a[:, 1], "u_rad": a[:, 2], "feedback_rad": a[:, 3]}


def multiblade_state(beta, beta_dot, psi_rad, omega_rad_s: float) -> np.ndarray:
    """``[β1c, β1s, β̇1c/Ω, β̇1s/Ω]`` [rad] of N blade values ``beta`` [rad], rates ``beta_dot``
    [rad/s] at blade azimuths ``psi_rad`` [rad] (DESIGN.md §6.1; the rate of
    ``β1c = (2/N) Σ β_i cos ψ_i`` is ``(2/N) Σ (β̇_i cos ψ_i − Ω β_i sin ψ_i)``).

    Examples
    --------
    >>> psi = 0.4 + 2 * np.pi * np.arange(4) / 4
    >>> b = 0.02 * np.cos(psi)                         # a pure, steady β1c = 0.02 rad
    >>> bd = -0.02 * 30.0 * np.sin(psi)                # its rotating-frame rate at Ω = 30 rad/s
    >>> np.round(multiblade_state(b, bd, psi, 30.0), 12) + 0.0
    array([0.02, 0.  , 0.  , 0.  ])
    """
    b = np.asarray(beta, dtype=float)
    bd = np.asarray(beta_dot, dtype=float)
    c, s = np.cos(psi_rad), np.sin(psi_rad)
    k = 2.0 / b.size
    om = float(omega_rad_s)
    return np.array([k * float(b @ c), k * float(b @ s), k * float(bd @ c - om * (b @ s)) / om,
                     k * float(bd @ s + om * (b @ c)) / om])


class TppController(_HeldLaw):
    """Tip-path-plane feedback on the host: the multiblade estimate, the 2 × 4 law, a servo per
    cyclic channel (the swashplate), and every blade's pitch from it.

    At an update at ``t_u`` (``"estimate"``: when every blade has delivered its estimate of the
    same frame, i.e. with the same availability ``t_avail``; ``"frame"``: at each tick, each
    blade's latest estimate with ``t_avail <= t_u``), the host forms

        [β̂1c, β̂1s, β̂̇1c/Ω, β̂̇1s/Ω] = T(ψ_i) [β̂_i, β̂̇_i]     (:func:`multiblade_state`)

    with the blade azimuths ψ_i of ``azimuth``: ``"use"``, the rotor's at ``t_u``
    (``ψ(t_u) + 2π(i−1)/N``; the fixed-frame view of a per-blade delay τ then rotates by Ωτ);
    ``"sample"``, each blade's at the sample instant of the estimate it holds (the
    compensated transform). Then ``[u1c, u1s] = θ_test e_axis − g K ŷ`` (feedback 0 before
    ``engage_s``), held from ``t_u + compute_s`` by the servos of θ1c and θ1s, and blade i's
    pitch is ``θ1c(t) cos ψ_i(t) + θ1s(t) sin ψ_i(t)`` at every instant (the swashplate
    turns the fixed-frame servo positions into rotating-frame pitch, continuously).

    Parameters
    ----------
    env, spec, actuator, test_input
        As :class:`Controller` (``spec.law`` a :class:`latency_model.control.linear.TppLaw`).
    rotor_speed : latency_model.rotor_speed.RotorSpeed
        The rotor's azimuth ψ(t) [rad].
    n_blades : int
    test_axis : int
        0: the test input goes to θ1c; 1: to θ1s.
    azimuth : str
        ``"use"`` or ``"sample"``.
    sample_psi : callable, optional
        ``sample_psi(blade)`` (1-based): the azimuth [rad] of blade 1's reference at the sample
        instant of that blade's newest estimate (``"sample"`` only).
    """

    def __init__(self, env, spec: ControllerSpec, actuator, test_input, *, rotor_speed, n_blades: int,
                 test_axis: int = 0, azimuth: str = "use", sample_psi=None):
        if azimuth not in ("use", "sample"):
            raise ValueError(f"azimuth={azimuth!r}: must be 'use' or 'sample'")
        if azimuth == "sample" and sample_psi is None:
            raise ValueError("azimuth='sample' needs sample_psi")
        self.env = env
        self.spec = spec
        self.test = test_input
        self.rs = rotor_speed
        self.nb = int(n_blades)
        self.blades = tuple(range(self.nb))
        self.offsets = 2.0 * math.pi * np.arange(self.nb) / self.nb
        self.axis = int(test_axis)
        self.azimuth = azimuth
        self.sample_psi = sample_psi
        self.servos = [ServoTrack(actuator), ServoTrack(actuator)]
        #: Estimates given to the law: (t_avail_s, beta_hat_rad, beta_dot_hat_rad_s, psi_ref_rad), per blade
        #: (psi_ref: the reference azimuth of the sample instant; NaN with azimuth 'use').
        self.estimates = [[] for _ in self.blades]
        self._t_avail = [[] for _ in self.blades]
        self._next_tick = 0
        #: Updates: (t_update_s, t_command_s, u_1c_rad, u_1s_rad, feedback_1c_rad, feedback_1s_rad).
        self.updates = []
        self.finished_at_s = math.inf

    def on_estimate(self, t_avail_s: float, blade: int, beta_hat_rad: float, beta_dot_hat_rad_s: float) -> None:
        """``observer.listeners`` entry of every blade's observer."""
        i = blade - 1
        psi = float(self.sample_psi(blade)) if self.azimuth == "sample" else math.nan
        self.estimates[i].append((t_avail_s, beta_hat_rad, beta_dot_hat_rad_s, psi))
        self._t_avail[i].append(t_avail_s)
        if self.spec.update == "estimate" and all(ta and ta[-1] == t_avail_s for ta in self._t_avail):
            self._update(t_avail_s, [e[-1] for e in self.estimates])

    def _update(self, t_u: float, rows) -> None:
        s = self.spec
        pilot = float(self.test.value(np.array([t_u]))[0])
        fb = np.zeros(2)
        if rows is not None and t_u >= s.engage_s:
            b = np.array([r[1] for r in rows])
            bd = np.array([r[2] for r in rows])
            if self.azimuth == "sample":
                psi = np.array([r[3] for r in rows]) + self.offsets
            else:
                psi = float(self.rs.psi(t_u)) + self.offsets
            y = multiblade_state(b, bd, psi, s.omega_rad_s)
            fb = -s.law.gain * (s.law.matrix @ y)
        u = fb.copy()
        u[self.axis] += pilot
        t_c = t_u + s.compute_s
        for k in range(2):
            self.servos[k].command(t_c, float(u[k]))
        self.updates.append((t_u, t_c, float(u[0]), float(u[1]), float(fb[0]), float(fb[1])))

    def _ticks_to(self, t_s: float) -> None:
        s = self.spec
        period = 1.0 / s.frame_rate_hz
        while True:
            t_u = self._next_tick * period
            if t_u + s.compute_s > t_s:
                return
            rows = []
            for j in range(self.nb):
                i = bisect_right(self._t_avail[j], t_u) - 1
                if i < 0:
                    rows = None
                    break
                rows.append(self.estimates[j][i])
            self._update(t_u, rows)
            self._next_tick += 1

    # -- the flap model's pitch_input interface -------------------------------------------
    def theta(self, t_s, j: int) -> np.ndarray:
        """Pitch of blade ``j`` (0-based) at the instants ``t_s`` [rad]: the swashplate's
        ``θ1c cos ψ_j + θ1s sin ψ_j``."""
        t = np.asarray(t_s, dtype=float)
        if self.spec.update == "frame" and t.size:
            self._ticks_to(min(float(t.max()), self.known_until()))
        psi = np.asarray(self.rs.psi(t), dtype=float) + self.offsets[j]
        return self.servos[0].theta(t) * np.cos(psi) + self.servos[1].theta(t) * np.sin(psi)

    def thetas(self, t_s) -> np.ndarray:
        """:meth:`theta` of every blade at the instants ``t_s`` (n,), (n, N) [rad]: the servos
        evaluated once for all the blades (the same numbers)."""
        t = np.asarray(t_s, dtype=float)
        if self.spec.update == "frame" and t.size:
            self._ticks_to(min(float(t.max()), self.known_until()))
        psi = np.asarray(self.rs.psi(t), dtype=float)[:, None] + self.offsets
        return self.servos[0].theta(t)[:, None] * np.cos(psi) + self.servos[1].theta(t)[:, None] * np.sin(psi)

    def update_table(self) -> dict:
        """Updates as arrays: ``t_update_s``, ``t_command_s``, ``u_1c_rad``, ``u_1s_rad``,
        ``feedback_1c_rad``, ``feedback_1s_rad``."""
        a = np.asarray(self.updates, dtype=float).reshape(-1, 6)
        keys = ("t_update_s", "t_command_s", "u_1c_rad", "u_1s_rad", "feedback_1c_rad", "feedback_1s_rad")
        return {k: a[:, i] for i, k in enumerate(keys)}
