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
  :func:`latency_model.control.blade_flap_plant`.
"""

from __future__ import annotations

import math

import numpy as np

from ..scenario import ScenarioError
from .controller import Controller, ControllerSpec


def actuator_spec(scn):
    """:class:`latency_model.control.ActuatorSpec` of ``control.actuator``."""
    from ..control import ActuatorSpec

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


def _sensor_lookahead_s(model) -> float:
    """How far past the present the A/D asks for the flap state [s]: the hub samples at
    ``trigger + isr_latency`` plus each channel's offset; a board triggered on command the same."""
    t = model.scenario.timing
    offs = [float(np.max(a.offsets_s)) if np.size(a.offsets_s) else 0.0
            for a in [model.hub_adc] + model.board_adcs]
    return t.isr_latency_s + max(offs)


def attach_controller(model) -> None:
    """Close the loop of ``model`` (built, not run) as its scenario's ``[control]`` says."""
    from ..physics.inputs import make_signal

    scn = model.scenario
    c = scn.control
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
    if c.bypass:
        model.flap.close_loop(coupled=BypassLaw(blade=scn.observer.blade - 1, law=spec.law, omega_rad_s=omega,
                                                actuator=act, test_input=test, engage_s=c.engage_s))
        return
    look = _sensor_lookahead_s(model)
    lead = spec.lead_s + spec.compute_s
    if lead <= look:
        raise ScenarioError([
            f"control: the A/D samples {look * 1e6:.3g} us after the trigger, but a new estimate can change the "
            f"pitch {lead * 1e6:.3g} us after it reaches the law (host.rx_latency_s + host.compute_s + "
            f"control.compute_s): the loop would not be causal; make control.compute_s > "
            f"{(look - spec.lead_s) * 1e6:.3g} us"])
    ctl = Controller(model.env, spec, act, test)
    t_stop = scn.duration_s + _drain_s()
    ctl.finished_at_s = t_stop
    model.flap.close_loop(pitch_input=ctl)
    model.sensors.no_lookahead()
    model.observer.listeners.append(ctl.on_estimate)
    model.controller = ctl


def _drain_s() -> float:
    from ..runner import DRAIN_S

    return DRAIN_S
