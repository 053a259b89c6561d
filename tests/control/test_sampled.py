"""The exact sampled-data stability limit of the individual-blade loop, and the loop study's
models against it: the README's "always on the safe side".

Known answers: sampled fast, the loop with a sample-and-hold and a command ``d`` after each
sample is the continuous loop with the pure delay ``d + T/2`` (the hold's mean delay; the Tustin
filter fed consistent inputs is transparent to O(T²)), and the gap closes as T².
"""

import math

import numpy as np
import pytest
from conftest import SCENARIOS

import latency_model as lm
from latency_model.control.des import actuator_spec
from latency_model.control.linear import (
    ActuatorSpec,
    DataSystem,
    IndividualBladeLaw,
    blade_flap_plant,
    build_loop,
    stable_gain_limit,
)
from latency_model.control.linear.data_system import delay_after_estimate_s
from latency_model.control.linear.sampled import (
    SampledLoop,
    SampleSchedule,
    sampled_data_gain_limit,
    schedule_from_timeline,
)
from latency_model.physics.flap import FlapCoefficients
from latency_model.scenario import load, resolve
from latency_model.studies.loop import data_systems, sampled_data_limit

OMEGA = 10 * math.pi
PLANT = blade_flap_plant(FlapCoefficients(1.3, 12.0, 3.69), OMEGA)
LAW = IndividualBladeLaw(k_beta=0.0, k_beta_dot=1.0)
RSF = SCENARIOS / "paper_2011_rsf.toml"


def _uniform(n, d, disc="tustin"):
    T = 2 * math.pi / OMEGA / n
    sch = SampleSchedule(sample_s=tuple(np.arange(n) * T), period_s=n * T, command_delay_s=(d,) * n,
                         filter_dt_s=(T,) * n, filter_omega_rad_s=OMEGA)
    return T, SampledLoop(plant=PLANT, law=LAW, actuator=ActuatorSpec(), schedule=sch, k1_per_rev=1.0,
                          k2_per_rev=1.0, discretization=disc)


def _model_limit(tau_s):
    return stable_gain_limit(build_loop(plant=PLANT, law=LAW, data=DataSystem.pure_delay(tau_s),
                                        actuator=ActuatorSpec())).g_max


def test_sampled_fast_the_limit_is_the_pure_delay_d_plus_half_a_sample_and_converges_as_t_squared():
    errs = []
    for n in (128, 256, 512):
        T, loop = _uniform(n, 1.5e-4)
        g = sampled_data_gain_limit(loop, g_guess=5.0).g_max
        errs.append(g / _model_limit(1.5e-4 + T / 2) - 1.0)
    assert abs(errs[-1]) < 2e-4
    assert errs[0] / errs[1] == pytest.approx(4.0, rel=0.15) and errs[1] / errs[2] == pytest.approx(4.0, rel=0.15)


def test_the_zoh_filter_adds_another_half_sample():
    """``discretization = "zoh"`` holds the filter's inputs over the interval (physics/complementary.py):
    a second hold, T/2 more than Tustin's, so the loop is the pure delay ``d + T``."""
    errs = []
    for n in (256, 512):
        T, loop = _uniform(n, 1.5e-4, "zoh")
        errs.append(sampled_data_gain_limit(loop, g_guess=5.0).g_max / _model_limit(1.5e-4 + T) - 1.0)
    assert abs(errs[-1]) < 2e-5 and errs[0] / errs[1] == pytest.approx(4.0, rel=0.15)


def test_the_limit_is_where_the_spectral_radius_crosses_one():
    _, loop = _uniform(64, 2e-3)
    lim = sampled_data_gain_limit(loop, g_guess=4.0, rtol=1e-9)
    assert loop.spectral_radius(lim.g_max * (1 - 1e-6)) < 1.0 < loop.spectral_radius(lim.g_max * (1 + 1e-6))
    assert lim.spectral_radius_at_half < 1.0


def test_a_schedule_refuses_a_command_after_the_next_sample():
    with pytest.raises(ValueError, match="before the next sample"):
        SampleSchedule(sample_s=(0.0, 1e-3), period_s=2e-3, command_delay_s=(1e-4, 1.1e-3), filter_dt_s=(1e-3,) * 2,
                       filter_omega_rad_s=OMEGA)
    with pytest.raises(ValueError, match="start at 0"):
        SampleSchedule(sample_s=(1e-4, 1e-3), period_s=2e-3, command_delay_s=(0.0, 0.0), filter_dt_s=(1e-3,) * 2,
                       filter_omega_rad_s=OMEGA)


def test_the_delay_after_the_estimate_is_the_law_compute_and_half_a_control_frame():
    assert delay_after_estimate_s(compute_s=10e-6) == 10e-6
    assert delay_after_estimate_s(compute_s=10e-6, update="frame", frame_rate_hz=200.0) == pytest.approx(2.51e-3)
    d = DataSystem.loes(tau_s=1e-3, T_s=2e-3, K=0.9, coupling_deg=3.0).delayed(1e-5)
    assert (d.kind, d.tau_s, d.T_s, d.K, d.coupling_deg) == ("loes", pytest.approx(1.01e-3), 2e-3, 0.9, 3.0)
    assert DataSystem.ideal().delayed(1e-5) == DataSystem.ideal()
    with pytest.raises(ValueError, match="update = 'fast'"):
        delay_after_estimate_s(compute_s=0.0, update="fast")


@pytest.fixture(scope="module")
def paper_rsf_30s():
    """The paper's rig, open loop, on the 30 s record of the README's table."""
    scn = load(RSF)
    return scn, lm.run(resolve(scn, {"control.enabled": False}))


def test_the_readme_safety_claim_holds_against_the_exact_sampled_data_limit(paper_rsf_30s):
    """The recommended model with the law's compute time (10 µs) is on the safe side of the exact
    sampled-data limit of the paper's rig (the same loop, its real sample instants: 63 intervals
    of 3123.478 µs and a last one of 3220.870 µs; the 2949.58 µs latency; the Tustin filter at the
    host's measured intervals; the hold)."""
    scn, r = paper_rsf_30s
    c = scn.control
    after = delay_after_estimate_s(compute_s=c.compute_s, update=c.update, frame_rate_hz=c.frame_rate_hz)
    assert after == 10e-6
    act = actuator_spec(scn)

    def g_max(d):
        return stable_gain_limit(build_loop(plant=PLANT, law=LAW, data=d, actuator=act)).g_max

    rec = data_systems(r.delay, 5.0, after_s=after)["recommended"]
    bare = data_systems(r.delay, 5.0)["recommended"]
    assert rec.tau_s == pytest.approx(bare.tau_s + 10e-6, abs=1e-15)
    sd = sampled_data_limit(scn, r, g_max(rec))
    assert sd["intervals_s"] == [pytest.approx(3123.478261e-6, abs=1e-12), pytest.approx(3220.869565e-6, abs=1e-12)]
    assert sd["latency_s"] == pytest.approx(2949.58e-6, abs=0.01e-6)
    assert sd["g_max"] == pytest.approx(4.9039, abs=1e-4)
    # The safety claim, and how close the model is (the README's 0.0-3.3 %).
    assert -0.033 <= sd["recommended_error"] <= 0.0
    assert sd["recommended_g_max"] == g_max(rec) <= sd["g_max"]


def test_one_rev_of_a_run_has_the_hub_clocks_intervals():
    """The hub divides the measured rev by 64 in whole timer ticks: 63 equal intervals and a
    longer last one that ends on the next 1/rev edge (0.2 s in all)."""
    scn = resolve(load(RSF), {"control.enabled": False, "duration_s": 1.2})
    r = lm.run(scn)
    tr = r.traces
    ft = r.frame_table
    f0 = int(np.asarray(ft["frame"])[(np.asarray(ft["k_in_rev"]) == 0) & (np.asarray(ft["trigger_s"]) > 0.6)][0])
    sel = tr[tr["frame"] >= f0].iloc[:65]
    sch = schedule_from_timeline(sel["t_sample_s"], sel["estimate_s"], sel["dt_s"], sel["omega_meas_rad_s"],
                                 samples_per_rev=64, compute_s=10e-6)
    iv = sch.intervals_s
    assert np.allclose(iv[:63], iv[0], rtol=0, atol=1e-12) and iv[63] > iv[0]
    assert sch.period_s == pytest.approx(0.2, abs=1e-9)
    assert iv[63] - iv[0] < 64 * 256 / 36.8e6  # under one timer tick per interval of the rev
    assert sch.filter_dt_s[0] == pytest.approx(iv[63]) and sch.filter_dt_s[1] == pytest.approx(iv[0])
