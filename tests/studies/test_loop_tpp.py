"""Tip-path-plane feedback in the discrete-event loop: the multiblade estimate on the
host, the 2 x 4 law, a servo per cyclic channel; the bypass against the linear multiblade model;
the stability boundary against the recommended 2x2 multiblade equivalent.

Runs are short (2-4 s of simulated time each).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from latency_model.control.des import actuator_spec, multiblade_state
from latency_model.control.des.identify import multiblade_decay
from latency_model.control.linear import TppLaw, build_loop, multiblade_flap_plant, stable_gain_limit
from latency_model.physics.flap import FlapCoefficients
from latency_model.results.run import run
from latency_model.runner import Model
from latency_model.scenario import ScenarioError, load, resolve

TPP = "scenarios/four_blades_tpp.toml"
OMEGA = 10 * math.pi


def _burst(f_hz=3.0, start_s=0.6, amplitude=0.5):
    return {"kind": "chirp", "amplitude": amplitude, "f0_hz": f_hz, "f1_hz": f_hz, "duration_s": 1.0 / f_hz,
            "start_s": start_s}


def _loop_scn(duration_s=2.0, **control):
    ov = {"control.enabled": True, "inputs.lateral_cyclic": {"kind": "none"}, "control.test_input": _burst()}
    ov.update({f"control.{k}": v for k, v in control.items()})
    return resolve(TPP, ov, duration_s=duration_s)


def _linear_loop(scn, data=None):
    r = scn.rotor
    p = multiblade_flap_plant(FlapCoefficients(r.hinge_offset_in, r.radius_in, r.lock_number, r.gravity), OMEGA)
    return build_loop(plant=p, law=TppLaw(K=scn.control.tpp_matrix()), data=data, actuator=actuator_spec(scn))


# -- scenario --------------------------------------------------------------------------------

def test_tpp_needs_every_blade_instrumented_and_three_or_more():
    with pytest.raises(ScenarioError, match=r"rotor.blades = 3, boards on blades \[1\]"):
        load("scenarios/paper_2011.toml", {"control.enabled": True, "control.law": "tpp"})
    assert load(TPP).control.enabled is False  # `run` of the file stays open loop
    assert load(TPP, {"control.enabled": True}).control.law == "tpp"


def test_tpp_gain_matrix_keys():
    c = load(TPP, {"control.tpp_k_tilt": [[0.1, 0.2], [-0.2, 0.1]]}).control
    assert c.tpp_matrix() == [[0.1, 0.2, 1.0, 0.0], [-0.2, 0.1, 0.0, 1.0]]
    c = load("scenarios/paper_2011.toml", {"control.k_beta": 0.3, "control.k_beta_dot": 0.7}).control
    assert c.tpp_matrix() == [[0.3, 0.0, 0.7, 0.0], [0.0, 0.3, 0.0, 0.7]]  # default: the diagonal
    with pytest.raises(ScenarioError, match="control.tpp_k_rate"):
        load(TPP, {"control.tpp_k_rate": [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]})
    with pytest.raises(ScenarioError, match="control.tpp_azimuth"):
        load(TPP, {"control.tpp_azimuth": "now"})


def test_multiblade_state_is_the_transform_of_a_known_tilt_and_its_rate():
    rng = np.random.default_rng(1)
    for nb in (3, 4, 5):
        psi0 = rng.uniform(0, 2 * np.pi)
        b1c, b1s, d1c, d1s, b0 = rng.normal(size=5) * 0.02
        psi = psi0 + 2 * np.pi * np.arange(nb) / nb
        beta = b0 + b1c * np.cos(psi) + b1s * np.sin(psi)
        bd = (d1c * np.cos(psi) - OMEGA * b1c * np.sin(psi) + d1s * np.sin(psi) + OMEGA * b1s * np.cos(psi))
        np.testing.assert_allclose(multiblade_state(beta, bd, psi, OMEGA), [b1c, b1s, d1c / OMEGA, d1s / OMEGA],
                                   atol=1e-15)


# -- Must show: the linear model is right (the bypass) ------------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("gain,k_tilt", [(1.0, [[0.0, 0.0], [0.0, 0.0]]), (1.5, [[0.0, 0.3], [-0.3, 0.0]]),
                                         (2.5, [[0.2, 0.0], [0.0, 0.2]])])
def test_bypassed_tpp_loop_poles_match_the_analytic_multiblade_closed_loop(gain, k_tilt):
    scn = _loop_scn(duration_s=2.5, gain=gain, tpp_k_tilt=k_tilt, bypass=True)
    m = Model(scn)
    m.run()
    fit = multiblade_decay(m.flap, m.rotor_speed, 1.1, 2.4, order=9, decimate=2)
    lp = _linear_loop(scn)
    analytic = np.linalg.eigvals(lp.A - gain * lp.B @ lp.C)
    assert analytic.size == 8  # regressing, advancing and two servo pairs
    for s in analytic:
        got = fit.poles_rad_s[np.argmin(np.abs(fit.poles_rad_s - s))]
        assert abs(got - s) <= 1e-3 * abs(s), (got, s)


# -- the discrete-event loop --------------------------------------------------------------------

def test_the_law_runs_once_per_frame_on_the_multiblade_estimate_at_the_azimuth_of_use():
    m = Model(_loop_scn(duration_s=1.0, gain=1.3, tpp_k_tilt=[[0.1, 0.2], [-0.2, 0.1]]))
    m.run()
    ctl = m.controller
    u = ctl.update_table()
    period = np.diff(u["t_update_s"])
    # one update per frame, when all 4 blades are in (the last interval of each rev is longer: the timer's remainder)
    np.testing.assert_allclose(period, 1.0 / 320.0, rtol=0.05)
    est = [np.array(e) for e in ctl.estimates]
    K = 1.3 * np.array(m.scenario.control.tpp_matrix())
    n = 0
    for t_u, f1c, f1s in zip(u["t_update_s"], u["feedback_1c_rad"], u["feedback_1s_rad"]):
        if t_u < 0.5:
            assert f1c == f1s == 0.0
            continue
        rows = [e[np.searchsorted(e[:, 0], t_u, side="right") - 1] for e in est]
        assert all(r[0] == t_u for r in rows)
        psi = float(m.rotor_speed.psi(t_u)) + 2 * np.pi * np.arange(4) / 4
        y = multiblade_state(np.array([r[1] for r in rows]), np.array([r[2] for r in rows]), psi, OMEGA)
        np.testing.assert_allclose([f1c, f1s], -K @ y, rtol=1e-12, atol=1e-18)
        n += 1
    assert n > 150
    # the blade pitch is the swashplate's: theta_1c cos psi_i + theta_1s sin psi_i of the servos
    t = np.linspace(0.6, 0.9, 7)
    for j in range(4):
        psi = np.asarray(m.rotor_speed.psi(t)) + 2 * np.pi * j / 4
        np.testing.assert_allclose(ctl.theta(t, j), ctl.servos[0].theta(t) * np.cos(psi)
                                   + ctl.servos[1].theta(t) * np.sin(psi), rtol=0, atol=1e-15)


@pytest.mark.slow
def test_zero_gain_tpp_loop_flap_is_the_open_loop_one():
    scn_c = _loop_scn(duration_s=0.8, gain=0.0, test_input={"kind": "none"})
    scn_o = resolve(scn_c, {"control.enabled": False})
    mc, mo = Model(scn_c), Model(scn_o)
    mc.run()
    mo.run()
    k = min(mc.flap.k_done, 3000)
    np.testing.assert_allclose(mc.flap.beta[:k], mo.flap.beta[:k], rtol=0, atol=1e-12)


def test_the_sample_azimuth_removes_the_rotation():
    from latency_model.studies.loop import multiblade_data_systems

    r = run(resolve(TPP, {}, duration_s=4.0))
    use = multiblade_data_systems(r.delay, r.summary["multiblade"], OMEGA, "use")
    smp = multiblade_data_systems(r.delay, r.summary["multiblade"], OMEGA, "sample")
    hold = r.delay.recommended.hold_s
    # the law holds its fixed-frame command: the rotation is Omega (tau - hold), not Omega tau
    assert use["rotated_delay"].coupling_deg == pytest.approx(math.degrees(OMEGA * (use["rotated_delay"].tau_s - hold)))
    assert use["recommended"].coupling_deg == pytest.approx(use["multiblade_fit"].coupling_deg
                                                            - math.degrees(OMEGA * hold))
    assert 3.0 < use["recommended"].coupling_deg < 7.0
    assert abs(smp["recommended"].coupling_deg) < 0.5 and smp["rotated_delay"].coupling_deg == 0.0


# -- the discrete-event boundary brackets the recommended 2x2 model's ------------------------------

@pytest.mark.slow
def test_des_tpp_loop_is_stable_below_and_unstable_above_the_recommended_limit():
    from latency_model.studies.loop import des_point, multiblade_data_systems

    scn = resolve(TPP, {}, duration_s=4.0)
    r = run(scn)
    ds = multiblade_data_systems(r.delay, r.summary["multiblade"], OMEGA, "use")
    lim = stable_gain_limit(_linear_loop(scn, ds["recommended"]))
    assert 11.0 < lim.frequency_hz < 13.0  # the advancing mode goes unstable
    below = des_point(scn, 0.85 * lim.g_max, burst_hz=lim.frequency_hz)
    above = des_point(scn, 1.15 * lim.g_max, burst_hz=lim.frequency_hz)
    assert below.damping_ratio > 0 > above.damping_ratio
    assert below.frequency_hz == pytest.approx(lim.frequency_hz, rel=0.05)
    assert below.limit_hits == {"rate": 0, "position": 0}
    # the per-blade delay without its rotation is far more conservative than the 2x2 model
    g_plain = stable_gain_limit(_linear_loop(scn, ds["pure_delay"])).g_max
    assert g_plain < 0.92 * lim.g_max
