"""Pitt-Peters dynamic inflow in the time-domain flap model: off by default,
the linear model's poles, and the quasi-steady hover limit of momentum theory."""

from __future__ import annotations

import math

import numpy as np
import pytest

from latency_model.control.des.identify import matrix_pencil
from latency_model.control.linear import PittPetersSpec, inflow_blocks, multiblade_flap_plant
from latency_model.physics.flap import FlapCoefficients, FlapModel
from latency_model.physics.inflow import hover_inflow_bemt, inflow_coefficients, thrust_coefficient_bemt
from latency_model.physics.inputs import RotorInputs, Signal, make_signal
from latency_model.rotor_speed import RotorSpeed
from latency_model.runner import Model
from latency_model.scenario import ScenarioError, load, resolve

TPP = "scenarios/four_blades_tpp.toml"
OMEGA = 10 * math.pi
COEFFS = FlapCoefficients(1.3, 12.0, 3.69, gravity=False)


class Step(Signal):
    """``a + b`` from ``t_s`` on, ``a`` before [rad]."""

    def __init__(self, a, b, t_s):
        self.a, self.b, self.t = a, b, t_s

    def value(self, t):
        t = np.asarray(t, dtype=float)
        return self.a + self.b * (t >= self.t)

    def rate(self, t):
        return np.zeros_like(np.asarray(t, dtype=float))


def _inputs(collective, lateral):
    none = make_signal(load(TPP).inputs.roll_rate, 1.0)
    return RotorInputs(collective, lateral, none, none, none, none)


def _flap(inputs, spec, t_end=3.0, coeffs=COEFFS, nb=4):
    rs = RotorSpeed([(0.0, 300.0)], 0.0)
    return FlapModel(coeffs, inputs=inputs, rotor_speed=rs, n_blades=nb, step_s=2.5e-4, t_end_s=t_end,
                     lookahead_steps=0, inflow=spec), rs


def test_inflow_is_off_by_default_and_named_when_refused():
    for f in ("paper_2011", "paper_2011_rsf", "four_blades_one_bus", "four_blades_tpp"):
        assert load(f"scenarios/{f}.toml").flap.inflow == "none"
    # Open loop too: the runner couples the inflow to the flap model.
    assert load(TPP, {"flap.inflow": "pitt_peters"}).flap.inflow == "pitt_peters"
    with pytest.raises(ScenarioError, match="flap.inflow = 'pitt_peters': needs a constant rotor speed"):
        load(TPP, {"flap.inflow": "pitt_peters",
                   "faults": [{"kind": "rpm_step", "target": "rotor", "start_s": 0.5, "value": 280.0}]})
    with pytest.raises(ScenarioError, match="3 or more blades"):
        load("scenarios/paper_2011.toml", {"flap.inflow": "pitt_peters", "rotor.blades": 2,
                                           "control.enabled": True})


def test_the_time_domain_coefficients_are_the_linear_blocks():
    spec = PittPetersSpec()
    ic = inflow_coefficients(spec, COEFFS, OMEGA)
    b = inflow_blocks(spec, COEFFS, OMEGA, collective=True)
    assert b.inflow_to_inflow[0, 0] == pytest.approx(-ic.h_harmonic * ic.decay_harmonic, rel=1e-15)
    assert b.inflow_to_inflow[2, 2] == pytest.approx(-ic.h_uniform * ic.decay_uniform, rel=1e-15)
    assert b.pitch_to_inflow[0, 0] == pytest.approx(ic.h_harmonic * ic.pitch_harmonic, rel=1e-15)
    assert b.pitch_to_inflow[2, 2] == pytest.approx(ic.h_uniform * ic.pitch_uniform, rel=1e-15)
    assert b.flap_to_inflow[0, 2] == pytest.approx(-ic.h_harmonic * ic.rate_harmonic / OMEGA, rel=1e-15)
    assert b.inflow_to_flap[5, 2] == pytest.approx(-OMEGA ** 2 * ic.flap_uniform, rel=1e-15)
    assert b.inflow_to_flap[2, 0] == pytest.approx(-OMEGA ** 2 * ic.flap_harmonic, rel=1e-15)


@pytest.mark.parametrize("nb", [3, 4])
def test_flap_with_inflow_has_the_linear_multiblade_poles(nb):
    burst = make_signal(resolve(TPP, {"control.test_input": {"kind": "chirp", "amplitude": 1.0, "f0_hz": 3.0,
                                                             "f1_hz": 3.0, "duration_s": 1 / 3.0, "start_s": 0.2}}
                                ).control.test_input, math.pi / 180)
    flap, rs = _flap(_inputs(make_signal(load(TPP).inputs.collective, math.pi / 180), burst), PittPetersSpec(),
                     nb=nb, t_end=2.0)
    flap.ensure(1.7)
    h = flap.h
    k = np.arange(int(0.65 / h), int(1.65 / h), 4)
    psi = np.asarray(rs.psi(k * h))[:, None] + flap.offsets
    b1c = 2 / nb * (flap.beta[k] * np.cos(psi)).sum(1)
    fit = matrix_pencil(k * h, b1c, 7)
    analytic = np.linalg.eigvals(multiblade_flap_plant(COEFFS, OMEGA, inflow=PittPetersSpec()).A)
    assert analytic.size == 6  # regressing, advancing, the harmonic inflow pair
    for s in analytic:
        got = fit.poles_rad_s[np.argmin(np.abs(fit.poles_rad_s - s))]
        assert abs(got - s) <= 1e-3 * abs(s), (got, s)


def test_a_collective_step_settles_to_the_momentum_theory_hover_inflow():
    eps = 0.0
    coeffs = FlapCoefficients(0.0, 12.0, 3.69, gravity=False)
    th0, dth = math.radians(10.0), math.radians(0.2)
    lam_trim = hover_inflow_bemt(PittPetersSpec(), th0, eps)
    spec = PittPetersSpec(c_t_trim=2 * lam_trim ** 2)  # trim consistent with the collective
    none = make_signal(load(TPP).inputs.roll_rate, 1.0)
    flap, _ = _flap(_inputs(Step(th0, dth, 0.1), none), spec, t_end=2.0, coeffs=coeffs, nb=3)
    flap.ensure(1.8)  # ~15 time constants of the uniform inflow (0.117 s)
    lam = spec.lambda_trim + flap.inflow_x[flap.k_done, 2]
    exact = hover_inflow_bemt(spec, th0 + dth, eps)
    # momentum theory with blade-element thrust: λ = sqrt(C_T / 2), C_T = (σa/2)(θ0/3 − λ/2)
    assert exact == pytest.approx(math.sqrt(thrust_coefficient_bemt(spec, th0 + dth, exact, eps) / 2), rel=1e-12)
    # the linearised model's steady state is it to second order in the step (|δλ/λ|² ≈ 3e-4)
    assert lam == pytest.approx(exact, rel=5e-4)
    assert abs(lam - exact) < 0.05 * abs(exact - lam_trim)
    assert np.abs(flap.inflow_x[: flap.k_done + 1, :2]).max() < 1e-12  # no cyclic inflow from a collective step


def test_closed_loop_run_with_inflow_at_zero_gain_is_the_open_loop_flap_with_inflow():
    ov = {"control.enabled": True, "control.gain": 0.0, "flap.inflow": "pitt_peters",
          "inputs.lateral_cyclic": {"kind": "chirp", "amplitude": 1.0, "f0_hz": 3.0, "f1_hz": 3.0,
                                    "duration_s": 1 / 3.0, "start_s": 0.2}}
    m = Model(resolve(TPP, ov, duration_s=0.6))
    m.run()
    assert m.flap.inflow is not None
    inputs = _inputs(make_signal(m.scenario.inputs.collective, math.pi / 180),
                     make_signal(m.scenario.inputs.lateral_cyclic, math.pi / 180))
    ref, _ = _flap(inputs, m.scenario.flap.inflow_spec(), t_end=1.0)
    ref.ensure(0.55)
    k = min(m.flap.k_done, ref.k_done)
    np.testing.assert_allclose(m.flap.beta[:k], ref.beta[:k], rtol=0, atol=1e-12)
    np.testing.assert_allclose(m.flap.inflow_x[:k], ref.inflow_x[:k], rtol=0, atol=1e-14)
    assert np.abs(ref.inflow_x[:k, 0]).max() > 1e-4  # the inflow did move
