"""The closed loop in the discrete-event model: scenario, causality, bypass, boundary.

Runs are kept short (2-3 s of simulated time each).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from latency_model.control.des import ServoTrack, actuator_spec
from latency_model.control.des.identify import free_decay, matrix_pencil
from latency_model.control.linear import (
    ActuatorSpec,
    DataSystem,
    IndividualBladeLaw,
    blade_flap_plant,
    build_loop,
    closed_loop_poles,
    stable_gain_limit,
)
from latency_model.physics.flap import FlapCoefficients, forcing
from latency_model.results.run import run
from latency_model.runner import Model
from latency_model.scenario import ScenarioError, load, resolve

PAPER = "scenarios/paper_2011.toml"
RSF = "scenarios/paper_2011_rsf.toml"


def _burst(f_hz=8.0, start_s=0.6, amplitude=0.5):
    return {"kind": "chirp", "amplitude": amplitude, "f0_hz": f_hz, "f1_hz": f_hz, "duration_s": 1.0 / f_hz,
            "start_s": start_s}


def _loop_scn(duration_s=2.0, **control):
    ov = {"control.enabled": True, "inputs.lateral_cyclic": {"kind": "none"}, "control.test_input": _burst()}
    ov.update({f"control.{k}": v for k, v in control.items()})
    return resolve(PAPER, ov, duration_s=duration_s)


def _linear_loop(scn, data):
    r = scn.rotor
    p = blade_flap_plant(FlapCoefficients(r.hinge_offset_in, r.radius_in, r.lock_number, r.gravity), 10 * math.pi)
    law = IndividualBladeLaw(k_beta=scn.control.k_beta, k_beta_dot=scn.control.k_beta_dot)
    return build_loop(plant=p, law=law, data=data, actuator=actuator_spec(scn))


# -- scenario --------------------------------------------------------------------------------

def test_control_is_off_by_default_everywhere():
    for f in ("paper_2011", "paper_2011_no_coriolis", "paper_2011_pitch_rate", "paper_2011_position_error",
              "paper_2011_rsf"):
        assert load(f"scenarios/{f}.toml").control.enabled is False
    assert Model(load(PAPER, {"duration_s": 0.1})).controller is None


def test_tpp_refused_until_multiblade_estimates():
    with pytest.raises(ScenarioError, match="multiblade estimates"):
        load(PAPER, {"control.enabled": True, "control.law": "tpp"})


def test_control_needs_the_flap_model():
    with pytest.raises(ScenarioError, match="flap.enabled"):
        load(PAPER, {"control.enabled": True, "flap.enabled": False})


def test_unknown_control_key_is_named():
    with pytest.raises(ScenarioError, match="control.k_bta: unknown key"):
        load(PAPER, {"control.k_bta": 1.0})


def test_non_causal_timing_is_refused():
    scn = resolve(PAPER, {"control.enabled": True, "timing.ideal": True, "control.compute_s": 0.0},
                  duration_s=0.2)
    with pytest.raises(ScenarioError, match="not be causal"):
        Model(scn)


# -- the servo --------------------------------------------------------------------------------

def test_servo_step_matches_the_second_order_response():
    from scipy.signal import lti, step

    spec = ActuatorSpec()
    sv = ServoTrack(spec)
    sv.command(0.0, 0.01)
    t = np.linspace(0.0, 0.2, 201)
    w, z = spec.omega_rad_s, spec.damping_ratio
    _, y = step(lti([w * w], [1.0, 2 * z * w, w * w]), T=t)
    np.testing.assert_allclose(sv.theta(t), 0.01 * y, atol=1e-9)


def test_servo_is_continuous_across_updates_and_limits_position():
    sv = ServoTrack(ActuatorSpec(position_limit_deg=0.5))
    sv.command(0.0, 0.005)
    sv.command(0.05, -0.003)
    eps = 1e-12
    a, b = sv.theta(np.array([0.05 - eps, 0.05 + eps]))
    assert abs(a - b) < 1e-9
    sv2 = ServoTrack(ActuatorSpec(position_limit_deg=0.1))
    sv2.command(0.0, 0.01)  # 0.57 deg against a 0.1 deg limit
    assert np.max(np.abs(sv2.theta(np.linspace(0, 0.3, 50)))) <= math.radians(0.1) + 1e-15
    assert sv2.limit_hits["position"] > 0


# -- causality -------------------------------------------------------------------------------

def test_flap_never_integrates_past_the_present():
    scn = _loop_scn(duration_s=1.0, gain=3.0)
    m = Model(scn)
    seen = []

    def watch(env):
        while True:
            seen.append((env.now, m.flap.k_done * m.flap.h))
            yield env.timeout(1.37e-4)

    m.env.process(watch(m.env))
    m.run()
    assert len(seen) > 5000
    assert all(t_int <= now + 1e-15 for now, t_int in seen)
    # the sensors evaluated each sample when it was taken, never a predicted batch
    assert all(a.max_batch == 1 for a in m.sensors._ahead)
    assert len(m.controller.updates[0]) > 250


def test_query_beyond_the_decided_pitch_raises():
    m = Model(_loop_scn(duration_s=0.5))
    m.env.run(until=0.1)
    with pytest.raises(RuntimeError, match="causality"):
        m.flap.state(0.2, 0)


def _loop_model(scenario):
    """A 0.7 s closed loop with a burst from 0.6 s: the paper's rig ("paper") or the four-blade TPP rig ("tpp")."""
    if scenario == "paper":
        return Model(_loop_scn(duration_s=0.7, gain=3.0))
    return Model(resolve("scenarios/four_blades_tpp.toml",
                         {"control.enabled": True, "control.gain": 1.0, "inputs.lateral_cyclic": {"kind": "none"},
                          "control.test_input": _burst()}, duration_s=0.7))


@pytest.mark.parametrize("scenario", ["paper", "tpp"])
def test_a_query_at_the_present_is_one_classical_rk4_step_from_the_last_committed_one(scenario):
    # the flap state between the last committed step and the present: one RK4 step of the
    # equation of motion (forcing plus the loop's pitch) with its four stages written out here
    m = _loop_model(scenario)
    f = m.flap
    h = f.h
    m.env.run(until=(2480 + 0.6) * h)  # 0.62 s, in the burst, in the middle of a step
    now = float(m.env.now)
    t = now + np.array([0.0, 1e-6, 3e-6, 5e-6])  # the A/D's instants, within the decided pitch
    blades = np.arange(t.size) % f.nb
    b, bd, bdd = f.state(t, blades)
    kd = f.k_done
    assert kd * h < t.min()
    def acc(ti, x, v):
        om = np.asarray(f.rs.omega(ti), dtype=float)
        psi = np.asarray(f.rs.psi(ti), dtype=float) + f.offsets[blades]
        th = forcing(f.c, f.inputs, om, psi, ti) + om * om * f.c.C_theta * f.extra_pitch(ti, blades)
        return th - om * om * f.c.nu_sq * x - om * f.c.D * v

    d = t - kd * h
    x, v = f.beta[kd, blades], f.beta_dot[kd, blades]
    tk = np.full(t.shape, kd * h)
    k1x, k1v = v, acc(tk, x, v)
    k2x, k2v = v + 0.5 * d * k1v, acc(tk + 0.5 * d, x + 0.5 * d * k1x, v + 0.5 * d * k1v)
    k3x, k3v = v + 0.5 * d * k2v, acc(tk + 0.5 * d, x + 0.5 * d * k2x, v + 0.5 * d * k2v)
    k4x, k4v = v + d * k3v, acc(t, x + d * k3x, v + d * k3v)
    ref_b = x + d / 6 * (k1x + 2 * k2x + 2 * k3x + k4x)
    ref_bd = v + d / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
    assert np.abs(f.extra_pitch(t, blades)).max() > 1e-4  # the loop's pitch is in it
    np.testing.assert_allclose(b, ref_b, rtol=1e-13, atol=0)
    np.testing.assert_allclose(bd, ref_bd, rtol=1e-13, atol=0)
    np.testing.assert_allclose(bdd, acc(t, ref_b, ref_bd), rtol=1e-12, atol=0)


@pytest.mark.parametrize("scenario", ["paper", "tpp"])
def test_every_blade_pitch_at_once_is_each_blade_pitch(scenario):
    # the law's thetas (every blade in one call) and the flap model's grid of it are the
    # per-blade theta, bit for bit, across held segments and the present
    m = _loop_model(scenario)
    m.env.run(until=0.65)
    t = np.linspace(0.55, float(m.env.now), 777)
    law, f = m.controller, m.flap
    every = law.thetas(t)
    assert np.abs(every).max() > 1e-4
    for j in range(len(law.blades)):
        assert np.array_equal(every[:, j], law.theta(t, j))
    grid = f.extra_pitch(t[:, None], np.arange(f.nb)[None, :])
    assert np.array_equal(f._pitch_grid(t), grid)
    blades = np.arange(t.size) % f.nb
    assert np.array_equal(f.extra_pitch(t, blades), grid[np.arange(t.size), blades])


def test_zero_gain_closed_loop_flap_is_the_open_loop_one():
    scn_c = _loop_scn(duration_s=1.0, gain=0.0, test_input={"kind": "none"})
    scn_o = resolve(scn_c, {"control.enabled": False})
    mc, mo = Model(scn_c), Model(scn_o)
    mc.run()
    mo.run()
    k = min(mc.flap.k_done, 3900)
    np.testing.assert_allclose(mc.flap.beta[:k], mo.flap.beta[:k], rtol=0, atol=1e-12)


def test_frame_mode_holds_the_latest_estimate_on_its_own_clock():
    m = Model(_loop_scn(duration_s=1.0, gain=1.0, update="frame", frame_rate_hz=100.0, compute_s=2e-4))
    m.run()
    ctl = m.controller
    u = ctl.update_table()
    np.testing.assert_allclose(np.diff(u["t_update_s"]), 0.01, atol=1e-12)
    np.testing.assert_allclose(u["t_command_s"] - u["t_update_s"], 2e-4, atol=1e-15)
    est = np.array(ctl.estimates[0])
    for t_u, fb in zip(u["t_update_s"], u["feedback_rad"]):
        if t_u < 0.5 or t_u > est[-1, 0]:
            continue
        i = np.searchsorted(est[:, 0], t_u, side="right") - 1
        expect = -(0.0 * est[i, 1] + 1.0 * est[i, 2] / (10 * math.pi))
        assert fb == pytest.approx(expect, rel=1e-12)


# -- Must show: the linear model is right (the bypass) ------------------------------------------

@pytest.mark.parametrize("gain,k_beta", [(1.0, 0.0), pytest.param(4.0, 0.0, marks=pytest.mark.slow),
                                         pytest.param(2.0, 0.3, marks=pytest.mark.slow)])
def test_bypass_poles_match_the_analytic_closed_loop(gain, k_beta):
    scn = _loop_scn(duration_s=2.0, gain=gain, k_beta=k_beta, bypass=True)
    m = Model(scn)
    m.run()
    fit = free_decay(m.flap, 0, 0.8, 1.9, order=5, decimate=2)
    analytic = closed_loop_poles(_linear_loop(scn, DataSystem.ideal()), gain).poles_rad_s
    assert analytic.size == 4
    for s in analytic:
        got = fit.poles_rad_s[np.argmin(np.abs(fit.poles_rad_s - s))]
        assert abs(got - s) <= 1e-3 * abs(s), (got, s)


def test_matrix_pencil_recovers_known_poles():
    t = np.arange(600) * 1e-3
    y = 0.2 + 0.5 * np.exp(-3.0 * t) * np.cos(55.0 * t + 0.3) + 0.1 * np.exp(-40 * t)
    m = matrix_pencil(t, y, 4)
    s = m.dominant((2.0, 40.0))
    assert s == pytest.approx(complex(-3.0, 55.0), rel=1e-9)


# -- the discrete-event boundary brackets the equivalent model's ----------------------------------

@pytest.mark.slow
def test_des_loop_is_stable_below_and_unstable_above_the_delay_model_limit():
    from latency_model.studies.loop import data_systems, des_point

    scn = resolve(RSF, {}, duration_s=3.0)
    rep = run(scn).delay
    ds = data_systems(rep, 5.0)
    lim = stable_gain_limit(_linear_loop(scn, ds["recommended"]))
    scn_l = resolve(scn, {"control.identify_s": 2.0})
    below = des_point(scn_l, 0.9 * lim.g_max, burst_hz=lim.frequency_hz)
    above = des_point(scn_l, 1.1 * lim.g_max, burst_hz=lim.frequency_hz)
    assert below.damping_ratio > 0 > above.damping_ratio
    assert below.frequency_hz == pytest.approx(lim.frequency_hz, rel=0.05)
    assert below.limit_hits == {"rate": 0, "position": 0}


# -- CLI ----------------------------------------------------------------------------------------

def test_cli_loop_guards(tmp_path, capsys):
    from latency_model.cli import main

    assert main(["loop", RSF, "--out", str(tmp_path), "--rtol", "nan"]) == 2
    assert "--rtol" in capsys.readouterr().err
    assert main(["loop", RSF, "--out", ""]) == 2
    assert main(["loop", RSF, "--out", str(tmp_path), "--set", "control.k_bta=1"]) == 2
    assert "unknown key" in capsys.readouterr().err


def test_a_closed_loop_run_gives_its_delay_report_after_the_run():
    import latency_model as lm

    r = lm.run(RSF, duration_s=3.0, overrides={"control.enabled": True, "control.gain": 2.0})
    assert r.delay is not None
    assert 4.0e-3 < r.delay.recommended.tau_s < 5.0e-3


# -- the closed-loop frequency response (a chirp on the test input) -------------------------------

@pytest.mark.slow
def test_bypass_sweep_response_is_the_linear_closed_loop_response():
    from latency_model.control.linear import closed_loop_response
    from latency_model.studies.loop import des_frequency_response

    scn = resolve(RSF, {"control.bypass": True})
    fr, _ = des_frequency_response(scn, 2.0, band_hz=(1.0, 15.0), n_points=30)
    ref = closed_loop_response(_linear_loop(scn, DataSystem.ideal()), 2.0, fr.f_hz)[:, 0, 0]
    inband = fr.f_hz <= 8.0  # above, the ends of the 3 s sweep leak (a few %)
    ratio = fr.response[inband] / ref[inband]
    assert np.max(np.abs(np.abs(ratio) - 1)) < 0.02
    assert np.max(np.abs(np.degrees(np.angle(ratio)))) < 4.0


def test_quadratic_costs_rank_the_loops_and_mark_the_unstable_one():
    """loop.json's quadratic cost: feedback lowers the flap's RMS, the data system gives some
    of that back, and a loop past its limit has no cost (None), not a number."""
    from latency_model.control.linear import quadratic_cost
    from latency_model.studies.loop import quadratic_costs

    scn = load(RSF)
    loops = {"ideal": _linear_loop(scn, DataSystem(kind="ideal")),
             "pure_delay": _linear_loop(scn, DataSystem(kind="pure_delay", tau_s=4.475e-3))}
    q = quadratic_costs(loops, 2.0)
    ideal, delayed, open_loop = (q["models"]["ideal"]["rms_flap_deg"], q["models"]["pure_delay"]["rms_flap_deg"],
                                 q["open_loop"]["rms_flap_deg"])
    assert ideal < delayed < open_loop
    assert q["models"]["ideal"]["J_rad2"] == quadratic_cost(loops["ideal"], 2.0).value
    assert q["models"]["ideal"]["rms_flap_deg"] == pytest.approx(math.degrees(math.sqrt(
        q["models"]["ideal"]["J_rad2"])), rel=1e-15)
    g_max = stable_gain_limit(loops["pure_delay"]).g_max
    assert quadratic_costs(loops, 1.05 * g_max)["models"]["pure_delay"] is None
