"""Wire the closed loop into a built :class:`latency_model.runner.Model`.

Two loops, chosen by ``control.bypass``:

* the **discrete-event loop** (default): a :class:`~.controller.Controller` listens to the
  observer (``observer.listeners``), and the flap model takes its servo pitch as
  ``pitch_input`` (steps committed only to the present; the sensors evaluate each sample
  when it is taken, never a predicted batch);
* the **bypass** (``control.bypass = true``): the data system is left out of the loop; the law
  is fed the flap model's true state at every RK4 stage (:class:`BypassLaw`, the flap
  model's ``coupled`` states). The timeline, sensors and observer still run, open loop.
  This is the continuous loop the linear model describes, the check of
  :func:`latency_model.control.linear.blade_flap_plant`.
"""

from __future__ import annotations

import math

import numpy as np

from latency_model.control.des.controller import Controller, ControllerSpec, TppController, multiblade_state
from latency_model.control.linear.actuator import ActuatorSpec
from latency_model.physics.inputs import make_signal
from latency_model.scenario import DRAIN_S, ScenarioError


def actuator_spec(scn):
    """:class:`latency_model.control.linear.ActuatorSpec` of ``control.actuator``."""

    a = scn.control.actuator
    return ActuatorSpec(order=a.order, bandwidth_hz=a.bandwidth_hz, damping_ratio=a.damping_ratio,
                        rate_limit_deg_s=a.rate_limit_deg_s, position_limit_deg=a.position_limit_deg)


class BypassLaw:
    """The law on the true state, with the servo, as states integrated with the flap.

    ``u = θ_test(t) − g (K_β β + K_β̇ β̇/Ω)`` (feedback 0 before ``engage_s``) drives the
    linear servo ``ẋ_a = A_a x_a + B_a u``, ``θ = C_a x_a`` (limits not applied: this is the
    linear model's loop). Needs a servo of order 1 or 2 (it carries the states).
    """

    def __init__(self, *, blade: int, law, omega_rad_s: float, actuator, test_input, engage_s: float):
        if actuator.order == 0:
            raise ScenarioError(["control.bypass = true: needs control.actuator.order = 1 or 2 (the bypass "
                                 "integrates the servo's states with the flap)"])
        self.blade = blade
        self.A, B, C = actuator.matrices()
        self.B, self.C = B.ravel(), C.ravel()
        self.x0 = np.zeros(actuator.order)
        self.kb = law.gain * law.k_beta
        self.kr = law.gain * law.k_beta_dot / omega_rad_s
        self.test = test_input
        self.engage_s = engage_s

    def deriv(self, t, x, beta, beta_dot):
        u = float(self.test.value(t))
        if t >= self.engage_s:
            u -= self.kb * beta + self.kr * beta_dot
        return self.A @ x + self.B * u, float(self.C @ x)

    def theta(self, x) -> float:
        return float(self.C @ x)


class BypassTpp:
    """The tip-path-plane law on the true state of every blade, with one servo per cyclic channel,
    as states integrated with the flap (the bypass of ``law = "tpp"``).

    At each RK4 stage: ``y = [β1c, β1s, β̇1c/Ω, β̇1s/Ω]`` of the true blade states at the
    true azimuths (:func:`~latency_model.control.des.controller.multiblade_state`),
    ``u = θ_test e_axis − g K y`` (feedback 0 before ``engage_s``) drives the servos of θ1c and
    θ1s (``ẋ_a = A_a x_a + B_a u`` per channel), and blade i's pitch is
    ``θ1c cos ψ_i + θ1s sin ψ_i``. This is the loop :func:`latency_model.control.linear.multiblade_flap_plant`
    with an ideal data system describes (exactly, for N >= 3 blades).
    """

    def __init__(self, *, n_blades: int, law, omega_rad_s: float, actuator, test_input, engage_s: float,
                 rotor_speed, test_axis: int = 0):
        if actuator.order == 0:
            raise ScenarioError(["control.bypass = true: needs control.actuator.order = 1 or 2 (the bypass "
                                 "integrates the servo's states with the flap)"])
        self.blades = tuple(range(n_blades))
        self.offsets = 2.0 * math.pi * np.arange(n_blades) / n_blades
        A, B, C = actuator.matrices()
        self.n = actuator.order
        self.A, self.B, self.C = A, B.ravel(), C.ravel()
        self.x0 = np.zeros(2 * self.n)
        self.K = law.gain * law.matrix
        self.om = float(omega_rad_s)
        self.rs = rotor_speed
        self.test = test_input
        self.engage_s = engage_s
        self.axis = int(test_axis)

    def _psi(self, t):
        return float(self.rs.psi(t)) + self.offsets

    def deriv(self, t, x, beta, beta_dot):
        psi = self._psi(t)
        u = np.zeros(2)
        u[self.axis] = float(self.test.value(t))
        if t >= self.engage_s:
            u -= self.K @ multiblade_state(beta, beta_dot, psi, self.om)
        n = self.n
        dx = np.concatenate([self.A @ x[:n] + self.B * u[0], self.A @ x[n:] + self.B * u[1]])
        return dx, self._blade_pitch(x, psi)

    def _blade_pitch(self, x, psi):
        n = self.n
        return float(self.C @ x[:n]) * np.cos(psi) + float(self.C @ x[n:]) * np.sin(psi)

    def theta(self, x, t) -> np.ndarray:
        return self._blade_pitch(x, self._psi(t))


def _sensor_lookahead_s(model) -> float:
    """How far past the present the A/D asks for the flap state [s]: the hub samples at
    ``trigger + isr_latency`` plus each channel's offset; a board triggered on command the same."""
    t = model.scenario.timing
    offs = [float(np.max(a.offsets_s)) if np.size(a.offsets_s) else 0.0
            for a in [model.hub_adc] + model.board_adcs]
    return t.isr_latency_s + max(offs)


def apply_inflow(model) -> None:
    """Couple the scenario's Pitt–Peters inflow (``flap.inflow``) to ``model``'s flap model (built,
    not run); nothing with ``flap.inflow = "none"``. The runner's hook for open-loop runs."""
    spec = model.scenario.flap.inflow_spec()
    if spec is not None and model.flap is not None and model.flap.inflow is None:
        model.flap.set_inflow(spec)


def attach_controller(model) -> None:
    """Close the loop of ``model`` (built, not run) as its scenario's ``[control]`` says."""

    scn = model.scenario
    c = scn.control
    apply_inflow(model)
    if model.flap is None or model.observer is None:
        raise ScenarioError(["control.enabled = true: the closed loop needs the flap model and the observer "
                             "(flap.enabled = true, no external signal source)"])
    omega = float(model.rotor_speed.omega(0.0))
    spec = ControllerSpec.from_scenario(scn, omega) if omega > 0 else None
    if spec is None:
        raise ScenarioError(["control.enabled = true: the rotor must turn at t = 0 (the law's rate "
                             "normalisation is the initial rotor speed)"])
    test = make_signal(c.test_input, math.pi / 180.0)
    act = actuator_spec(scn)
    tpp = c.law == "tpp"
    axis = 0 if c.tpp_test_axis == "1c" else 1
    if c.bypass:
        if tpp:
            cp = BypassTpp(n_blades=scn.rotor.blades, law=spec.law, omega_rad_s=omega, actuator=act,
                           test_input=test, engage_s=c.engage_s, rotor_speed=model.rotor_speed, test_axis=axis)
        else:
            cp = BypassLaw(blade=scn.observer.blade - 1, law=spec.law, omega_rad_s=omega, actuator=act,
                           test_input=test, engage_s=c.engage_s)
        model.flap.close_loop(coupled=cp)
        return
    look = _sensor_lookahead_s(model)
    lead = spec.lead_s + spec.compute_s
    if lead <= look:
        raise ScenarioError([
            f"control: the A/D samples {look * 1e6:.3g} us after the trigger, but a new estimate can change the "
            f"pitch {lead * 1e6:.3g} us after it reaches the law (host.rx_latency_s + host.compute_s + "
            f"control.compute_s): the loop would not be causal; make control.compute_s > "
            f"{(look - spec.lead_s) * 1e6:.3g} us"])
    if tpp:
        missing = [b for b in range(1, scn.rotor.blades + 1) if b not in model.observers]
        if missing:
            raise ScenarioError([f"control.law = 'tpp': blades {missing} have no observer (the multiblade "
                                 f"estimate needs every blade's)"])
        ctl = TppController(model.env, spec, act, test, rotor_speed=model.rotor_speed, n_blades=scn.rotor.blades,
                            test_axis=axis, azimuth=c.tpp_azimuth,
                            sample_psi=_sample_psi(model) if c.tpp_azimuth == "sample" else None)
        observers = [model.observers[b] for b in range(1, scn.rotor.blades + 1)]
    else:
        ctl = Controller(model.env, spec, act, test)
        observers = [model.observer]
    t_stop = scn.duration_s + _drain_s()
    ctl.finished_at_s = t_stop
    model.flap.close_loop(pitch_input=ctl)
    model.sensors.no_lookahead()
    for obs in observers:
        obs.listeners.append(ctl.on_estimate)
    model.controller = ctl


def _sample_psi(model):
    """``sample_psi(blade)``: blade 1's reference azimuth [rad] at the mean sample instant of the
    accelerometer channels behind that blade's newest estimate (the frame's A/D start of each
    board plus the channel's offset), as the host knows it from the hub timer."""
    frames, rs = model.frames, model.rotor_speed
    chans = {}
    for b, obs in model.observers.items():
        chans[b] = [(bi + 1, float(model.board_adcs[bi].offsets_s[ch])) for bi, ch, _, _ in obs.channels]

    def sample_psi(blade: int) -> float:
        f = int(model.observers[blade].rec["frame"][-1])
        t = np.mean([frames.adc_start_s[node][f] + off for node, off in chans[blade]])
        return float(rs.psi(t))

    return sample_psi


def _drain_s() -> float:
    return DRAIN_S
