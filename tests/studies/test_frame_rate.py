"""The frame-rate study (:mod:`latency_model.studies.frame_rate`).

Known answers on a synthetic rev (64 equal intervals at 300 rpm, the paper rig's latency, the
paper's observer gains): the exact periodic loop without a host clock is
:class:`~latency_model.control.linear.sampled.SampledLoop`; with a very fast host its limit
converges to that one; the limit and the phase margin fall monotonically as the host slows; the
discrete host loop's closed forms (an integrator behind a zero-order hold); the ZOH's phase
lag ω_c T/2 at crossover; the interface data-rate arithmetic; the ``--rates`` errors. The whole
study on the paper rig is slow (its open-loop run).
"""

from __future__ import annotations

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest

from latency_model.cli import main
from latency_model.control.linear import (
    ActuatorSpec,
    DataSystem,
    IndividualBladeLaw,
    TppLaw,
    blade_flap_plant,
    build_loop,
    margins,
    multiblade_flap_plant,
)
from latency_model.control.linear.sampled import SampledLoop, SampleSchedule, sampled_data_gain_limit
from latency_model.errors import ScenarioError
from latency_model.physics.flap import FlapCoefficients
from latency_model.studies.frame_rate import (
    DATAGRAM_OVERHEAD_BYTES,
    EstimatorTimeline,
    HostFrameLoop,
    data_rate,
    discrete_phase_margin,
    estimate_error,
    held,
    host_discrete_loop,
    host_period,
    interface_signals,
    lowest_adequate,
    parse_rates,
    tilt,
)

OMEGA = 10 * math.pi  # 300 rpm
N_SPR = 64
LATENCY_S = 2.95e-3  # the paper rig's mean trigger-to-estimate latency (frame_rate.json reference.latency_s)
COMPUTE_S = 10e-6
COEFFS = FlapCoefficients(1.3, 12.0, 3.69)
LAW = IndividualBladeLaw(k_beta_dot=1.0)
ACT = ActuatorSpec()


def _timeline(start_s: float = 0.6) -> EstimatorTimeline:
    rev = 2 * math.pi / OMEGA
    dt = rev / N_SPR
    return EstimatorTimeline(sample_s=tuple(dt * np.arange(N_SPR)), period_s=rev, latency_s=(LATENCY_S,) * N_SPR,
                             filter_dt_s=(dt,) * N_SPR, filter_omega_rad_s=OMEGA, psi0_rad=0.3, start_s=start_s)


def _host(rate, *, plant=None, law=LAW, n_blades=1, azimuth="use"):
    return HostFrameLoop(plant=plant or blade_flap_plant(COEFFS, OMEGA), law=law, actuator=ACT, timeline=_timeline(),
                         k1_per_rev=1.0, k2_per_rev=1.0, discretization="tustin", compute_s=COMPUTE_S,
                         frame_rate_hz=rate, n_blades=n_blades, azimuth=azimuth)


@pytest.fixture(scope="module")
def reference():
    loop = _host(None)
    return loop, sampled_data_gain_limit(loop, g_guess=4.0).g_max


def test_without_a_host_clock_it_is_the_sampled_data_loop(reference):
    loop, g_ref = reference
    tl = _timeline()
    sch = SampleSchedule(sample_s=tl.sample_s, period_s=tl.period_s,
                         command_delay_s=tuple(x + COMPUTE_S for x in tl.latency_s), filter_dt_s=tl.filter_dt_s,
                         filter_omega_rad_s=tl.filter_omega_rad_s)
    old = SampledLoop(plant=blade_flap_plant(COEFFS, OMEGA), law=LAW, actuator=ACT, schedule=sch, k1_per_rev=1.0,
                      k2_per_rev=1.0, discretization="tustin")
    for g in (0.5, 2.0, 4.0, 6.0):
        assert loop.spectral_radius(g) == pytest.approx(old.spectral_radius(g), rel=1e-9)
    assert g_ref == pytest.approx(sampled_data_gain_limit(old, g_guess=4.0).g_max, rel=1e-6)
    assert 3.0 < g_ref < 8.0  # the paper rig's figure is 4.9


def test_a_very_fast_host_converges_to_the_law_on_each_estimate(reference):
    _, g_ref = reference
    err = {r: sampled_data_gain_limit(_host(r), g_guess=g_ref, rtol=1e-6).g_max / g_ref - 1
           for r in (1000.0, 5000.0, 10000.0)}
    assert all(e < 0 for e in err.values())
    assert err[10000.0] == pytest.approx(0.0, abs=0.005)
    # first order in the frame period: the hold costs about T/2 of delay
    assert err[5000.0] / err[1000.0] == pytest.approx(0.2, rel=0.15)


def test_the_limit_falls_monotonically_as_the_host_slows(reference):
    _, g_ref = reference
    g = [sampled_data_gain_limit(_host(r), g_guess=g_ref).g_max for r in (50.0, 100.0, 200.0, 400.0, 1000.0)]
    assert all(a < b for a, b in zip(g, g[1:])) and g[-1] < g_ref
    # a hold of T costs about T/2 of delay: halving the rate from 100 Hz loses a lot, from 1 kHz little
    assert g[0] / g_ref < 0.7 and g[-1] / g_ref > 0.93


def test_the_host_frames_sit_where_the_run_puts_them():
    # frames at j / f_h of the run: a rev starting 0.3 ms into a 5 ms frame puts the first at 4.7 ms of the rev
    # (a shift by a multiple of 0.625 ms would only permute the pattern of 3.125 ms samples and 5 ms frames)
    a, b = _host(200.0), HostFrameLoop(plant=blade_flap_plant(COEFFS, OMEGA), law=LAW, actuator=ACT,
                                      timeline=_timeline(start_s=0.6003), k1_per_rev=1.0, k2_per_rev=1.0,
                                      discretization="tustin", compute_s=COMPUTE_S, frame_rate_hz=200.0)
    assert (a.revs, a.frames, b.frames) == (1, 40, 40)
    assert a.spectral_radius(3.0) != pytest.approx(b.spectral_radius(3.0), rel=1e-6)  # the phase is modelled


def test_tip_path_plane_loop_converges_and_falls_with_the_rate():
    plant = multiblade_flap_plant(COEFFS, OMEGA)
    law = TppLaw.diagonal(k_tilt=0.0, k_rate=1.0)
    ref = _host(None, plant=plant, law=law, n_blades=4)
    g_ref = sampled_data_gain_limit(ref, g_guess=2.0, rtol=1e-6).g_max
    err = [sampled_data_gain_limit(_host(r, plant=plant, law=law, n_blades=4), g_guess=g_ref, rtol=1e-6).g_max
           / g_ref - 1 for r in (100.0, 1000.0)]
    assert err[0] < err[1] < 0
    # the continuous equivalent: the latency, half the hold and the compute time as a delay, the rotation of
    # the azimuth the estimator transforms with (Ω × latency); the exact limit is within a few per cent of it
    tau = LATENCY_S + 0.5 * _timeline().period_s / N_SPR + COMPUTE_S
    eq = build_loop(plant=plant, law=law, actuator=ACT,
                    data=DataSystem.pure_delay(tau, coupling_deg=math.degrees(OMEGA * LATENCY_S)))
    def g_cont(lp):  # the continuous loop, as a discrete one at 20 kHz (0.3 % low; the exact-delay search is slow)
        return sampled_data_gain_limit(host_discrete_loop(lp, 20000.0), g_guess=g_ref, rtol=1e-6).g_max

    assert g_cont(eq) / g_ref - 1 == pytest.approx(0.0, abs=0.06)
    # with the wrong sign of the rotation it is not
    bad = build_loop(plant=plant, law=law, actuator=ACT,
                     data=DataSystem.pure_delay(tau, coupling_deg=-math.degrees(OMEGA * LATENCY_S)))
    assert abs(g_cont(bad) / g_ref - 1) > 0.1


def test_the_hosts_own_transform_sees_the_full_rotation():
    # the host transforms the blades' held estimates with its frame's azimuth: the rotation grows by Ω × the
    # hold's mean age (half a sample interval), which the equivalent model with that coupling reproduces
    plant = multiblade_flap_plant(COEFFS, OMEGA)
    law = TppLaw.diagonal(k_tilt=0.0, k_rate=1.0)
    g = {tr: sampled_data_gain_limit(_host(1000.0, plant=plant, law=law, n_blades=4, azimuth="use")
                                     if tr == "estimator" else
                                     HostFrameLoop(plant=plant, law=law, actuator=ACT, timeline=_timeline(),
                                                   k1_per_rev=1.0, k2_per_rev=1.0, discretization="tustin",
                                                   compute_s=COMPUTE_S, frame_rate_hz=1000.0, n_blades=4,
                                                   transform=tr), g_guess=1.8, rtol=1e-6).g_max
         for tr in ("estimator", "host")}
    assert g["host"] > 1.03 * g["estimator"]  # on this law the extra rotation adds margin
    hold = 0.5 * _timeline().period_s / N_SPR
    tau = LATENCY_S + hold + COMPUTE_S
    for tr, phi in (("estimator", LATENCY_S), ("host", LATENCY_S + hold)):
        eq = build_loop(plant=plant, law=law, actuator=ACT,
                        data=DataSystem.pure_delay(tau, coupling_deg=math.degrees(OMEGA * phi)))
        g_eq = sampled_data_gain_limit(host_discrete_loop(eq, 1000.0), g_guess=1.8, rtol=1e-6).g_max
        assert g_eq / g[tr] - 1 == pytest.approx(0.0, abs=0.04), tr


@pytest.mark.slow
def test_tip_path_plane_loop_converges_at_first_order():
    plant = multiblade_flap_plant(COEFFS, OMEGA)
    law = TppLaw.diagonal(k_tilt=0.0, k_rate=1.0)
    g_ref = sampled_data_gain_limit(_host(None, plant=plant, law=law, n_blades=4), g_guess=2.0, rtol=1e-6).g_max
    err = {r: sampled_data_gain_limit(_host(r, plant=plant, law=law, n_blades=4), g_guess=g_ref, rtol=1e-6).g_max
           / g_ref - 1 for r in (1000.0, 5000.0)}
    assert err[5000.0] / err[1000.0] == pytest.approx(0.2, rel=0.15)
    assert err[5000.0] == pytest.approx(0.0, abs=0.015)


def test_discrete_host_loop_closed_forms():
    T = 0.01
    integrator = SimpleNamespace(A=np.zeros((1, 1)), B=np.ones((1, 1)), C=np.ones((1, 1)), tau_s=0.0)
    dl = host_discrete_loop(integrator, 1 / T)  # x+ = (1 − gT) x: unstable past gT = 2
    assert (dl.lag_frames, dl.Gamma0[0, 0], dl.Gamma1[0, 0]) == (0, pytest.approx(T), 0.0)
    assert dl.spectral_radius(1.99 / T) < 1 < dl.spectral_radius(2.01 / T)
    one = SimpleNamespace(**{**vars(integrator), "tau_s": T})  # z² − z + gT: unstable past gT = 1
    dl1 = host_discrete_loop(one, 1 / T)
    assert dl1.lag_frames == 1
    assert dl1.spectral_radius(0.99 / T) < 1 < dl1.spectral_radius(1.01 / T)
    # a fraction of a frame: the input splits, none is lost
    lag = SimpleNamespace(A=-np.eye(1) * 5.0, B=np.ones((1, 1)), C=np.ones((1, 1)), tau_s=0.3 * T)
    d = host_discrete_loop(lag, 1 / T)
    assert d.Gamma0[0, 0] + d.Gamma1[0, 0] == pytest.approx((1 - math.exp(-5 * T)) / 5, rel=1e-12)
    assert d.Gamma0[0, 0] == pytest.approx((1 - math.exp(-5 * 0.7 * T)) / 5, rel=1e-12)


def test_the_hold_costs_the_phase_of_half_a_frame_at_crossover():
    lp = build_loop(plant=blade_flap_plant(COEFFS, OMEGA), law=LAW, actuator=ACT,
                    data=DataSystem.pure_delay(4.5e-3 + COMPUTE_S))
    pm_c = margins(lp, 2.0).phase_margin_deg
    for rate in (400.0, 1000.0, 5000.0):
        pm, fc = discrete_phase_margin(host_discrete_loop(lp, rate), 2.0)
        assert pm < pm_c
        assert pm_c - pm == pytest.approx(360.0 * fc * 0.5 / rate, rel=0.05)


def test_unstable_design_gain_gives_a_negative_margin():
    lp = build_loop(plant=blade_flap_plant(COEFFS, OMEGA), law=LAW, actuator=ACT, data=DataSystem.pure_delay(4.5e-3))
    dl = host_discrete_loop(lp, 50.0)
    g_max = sampled_data_gain_limit(dl, g_guess=3.0).g_max
    assert discrete_phase_margin(dl, 0.9 * g_max)[0] > 0
    assert discrete_phase_margin(dl, 1.2 * g_max)[0] < 0


def test_host_period_whole_frames():
    assert host_period(100.0, 0.2) == (1, 20)
    assert host_period(333.0, 0.2) == (5, 333)
    q, m = host_period(math.pi * 100, 0.2)  # no whole count in 64 revs: the closest
    assert abs(m / (q * 0.2) / (math.pi * 100) - 1) < 2e-3


def test_data_rate_arithmetic():
    ins, outs = interface_signals(n_blades=3, instrumented=(1,))
    assert ins == ("beta_1", "beta_dot_1", "psi", "omega")
    assert outs == ("beta_hat_1", "beta_dot_hat_1", "status")
    ins4, outs4 = interface_signals(n_blades=4, instrumented=(1, 2, 3, 4))
    assert (len(ins4), len(outs4)) == (10, 13)
    assert outs4[-5:] == ("beta_0_hat", "beta_1c_hat", "beta_1s_hat", "beta_d_hat", "status")
    assert "beta_d_hat" not in interface_signals(n_blades=3, instrumented=(1, 2, 3))[1]
    d = data_rate(n_inputs=10, n_outputs=13, rate_hz=1000.0)
    assert d["bytes_per_frame"] == 23 * 8
    assert d["one_rotor_bit_s"] == 23 * 8 * 8 * 1000.0
    # each datagram: 8 B a double + UDP 8 + IPv4 20 + Ethernet 14 + FCS 4 + preamble 8 + gap 12
    assert DATAGRAM_OVERHEAD_BYTES == 66
    assert d["network_bytes_per_frame"] == (80 + 66) + (104 + 66)
    assert d["network_bit_s"] == 8 * 316 * 1000.0
    # a one-double datagram is padded to Ethernet's 46-byte minimum IP packet
    assert data_rate(n_inputs=1, n_outputs=1, rate_hz=1.0)["network_bytes_per_frame"] == 2 * (46 + 38)
    assert data_rate(n_inputs=4, n_outputs=3, rate_hz=2000.0)["one_rotor_bit_s"] == 2 * 448000.0


def test_estimate_error_falls_with_the_rate_and_vanishes_on_the_estimates_own_clock():
    ta = np.arange(0.0, 3.0, 1 / 320)
    v = np.sin(2 * math.pi * 5.0 * ta)
    errs = [estimate_error(ta, v, frame_rate_hz=r, t0_s=0.5, t1_s=2.5)[0] for r in (50.0, 100.0, 200.0, 400.0)]
    assert all(a > b for a, b in zip(errs, errs[1:]))
    assert estimate_error(ta, v, frame_rate_hz=320.0, t0_s=0.5, t1_s=2.5)[0] < 1e-9  # frames on the estimates
    e, rms = estimate_error(ta, v, frame_rate_hz=50.0, t0_s=0.5, t1_s=2.5)
    assert rms == pytest.approx(1 / math.sqrt(2), rel=0.01)


def test_the_hosts_own_transform_turns_a_steady_tilt_by_the_estimates_age():
    # a steady tilt A (β1c = A) on 4 blades, each blade's estimate exact at its sample and held: the estimator's
    # transform at each estimate gives A exactly; the host's, with its frame's azimuth, turns it by Ω × the age
    # (uniform over a sample interval T_s for an unsynchronised host): RMS error A Ω T_s / √3
    A, Ts = 0.02, 1 / 320
    ta = np.arange(0.0, 3.0, Ts)
    offsets = 2 * math.pi * np.arange(4) / 4
    B = A * np.cos(OMEGA * ta[:, None] + offsets)

    def psi(t):
        return OMEGA * np.asarray(t)

    est = tilt(B, psi(ta))
    assert np.allclose(est, [A, 0.0], atol=1e-15)
    same, _ = estimate_error(ta, est, frame_rate_hz=1000.0, t0_s=0.5, t1_s=2.5)
    assert same < 1e-15
    err, rms = estimate_error(ta, est, frame_rate_hz=1000.0, t0_s=0.5, t1_s=2.5,
                              host_reading=lambda th: tilt(held(ta, B, th), psi(th)))
    assert rms == pytest.approx(A, rel=1e-12)
    assert err == pytest.approx(A * OMEGA * Ts / math.sqrt(3), rel=0.05)


def test_lowest_adequate_needs_every_higher_rate():
    P = SimpleNamespace
    assert lowest_adequate([P(rate_hz=r, adequate=r >= 400) for r in (50, 100, 400, 1000)]) == 400
    assert lowest_adequate([P(rate_hz=r, adequate=r != 1000) for r in (50, 400, 1000)]) is None
    assert lowest_adequate([P(rate_hz=r, adequate=r != 100) for r in (50, 100, 400)]) == 400


@pytest.mark.parametrize("text, part", [("50,abc", "'abc' is not a number"), ("0,100", "'0' is out of range"),
                                        ("nan", "'nan' is out of range"), ("100,100", "given twice"),
                                        ("", "no rate given"), ("1e6", "out of range")])
def test_bad_rates_name_the_flag_and_value(text, part):
    with pytest.raises(ScenarioError) as err:
        parse_rates(text)
    (msg,) = err.value.messages
    assert msg.startswith(f"--rates = {text!r}") and part in msg
    assert parse_rates(" 400,50 ") == (50.0, 400.0)


def test_cli_bad_rates_is_a_clean_error(tmp_path, capsys):
    assert main(["frame-rate", "scenarios/paper_2011_rsf.toml", "--rates", "50,-3", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "--rates = '50,-3'" in err and "'-3'" in err and "Traceback" not in err
    assert main(["frame-rate", "scenarios/paper_2011_rsf.toml", "--gain-tol", "5", "--out", str(tmp_path)]) == 2
    assert "--gain-tol = 5.0" in capsys.readouterr().err
    assert main(["frame-rate", "scenarios/paper_2011_rsf.toml", "--pm-tol", "nan", "--out", str(tmp_path)]) == 2
    assert "--pm-tol = nan" in capsys.readouterr().err
    assert main(["frame-rate", "scenarios/paper_2011_rsf.toml", "--rates", "50,100", "--check-rate", "75",
                 "--out", str(tmp_path)]) == 2
    assert "--check-rate = 75.0: must be one of --rates (50, 100)" in capsys.readouterr().err
    assert main(["frame-rate", "scenarios/paper_2011_rsf.toml", "--set", "control.k_beta_dot=0",
                 "--out", str(tmp_path)]) == 2
    assert "feeds nothing back" in capsys.readouterr().err


@pytest.mark.slow
def test_paper_rig_end_to_end(tmp_path, capsys):
    out = tmp_path / "fr"
    assert main(["-q", "frame-rate", "scenarios/paper_2011_rsf.toml", "--no-check", "--out", str(out)]) == 0
    doc = json.loads((out / "frame_rate.json").read_text())
    pts = doc["points"]
    assert [p["rate_hz"] for p in pts] == [50.0, 100.0, 200.0, 400.0, 1000.0, 2000.0]
    g = [p["g_max"] for p in pts]
    pm = [p["phase_margin_deg"] for p in pts]
    assert all(a < b for a, b in zip(g, g[1:])) and all(a < b for a, b in zip(pm, pm[1:]))
    assert doc["lowest_adequate_hz"] == 1000.0
    # the equivalent-model discrete loop checks the exact one
    assert all(abs(p["g_max_equivalent"] / p["g_max"] - 1) < 0.03 for p in pts)
    # the reference is loop.json's exact sampled-data limit (4.904 on the rig)
    assert doc["reference"]["g_max"] == pytest.approx(4.904, rel=2e-3)
    rows = (out / "frame_rate.csv").read_text().splitlines()
    assert len(rows) == 7 and rows[0].startswith("rate_hz,g_max,")
    assert (out / "frame_rate.png").stat().st_size > 10_000
    assert "at least 1000 Hz" in doc["answer"]
