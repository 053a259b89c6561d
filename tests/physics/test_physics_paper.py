"""Sensors, reconstruction and observer, coupled to the timeline: the paper's findings."""

import math

import numpy as np
import pytest
from conftest import SCENARIOS

import latency_model as lm
from latency_model.physics.observer import filter_poles

CHIRP_3S = {"kind": "chirp", "amplitude": 2.0, "f0_hz": 0.5, "f1_hz": 10.0, "duration_s": 3.0}
PERFECT = {"sensors.ideal_adc": True, "adc.sampling": "simultaneous"}


def rel_rms(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return float(np.sqrt(np.mean((a - b) ** 2)) / np.std(b))


@pytest.fixture(scope="module")
def perfect():
    return lm.run(SCENARIOS / "paper_2011_pitch_rate.toml", duration_s=3.0,
                  overrides={**PERFECT, "inputs.lateral_cyclic": CHIRP_3S})


def after_first_rev(tr, n=64):
    """The updates once the host has timed a whole rev (N sample intervals)."""
    return tr[tr["frame"] >= n]


def test_perfect_sensors_reconstruct_exactly(perfect):
    """No noise, no quantisation, no skew, true positions: the paper's exact reconstruction.

    β̈ comes straight from the matrix and is exact from the first sample; β = (Ω²β)/Ω² needs
    the rotor speed, which the host times from the packet's timer: exact once it has seen N
    intervals (one rev of the hub's grid). Before that it has only N times one interval,
    and the hub's integer division leaves a remainder: 28,750 ticks of 143.75 kHz at
    300 rpm, 64 x 449 = 28,736, so Ω reads 28750/28736 too fast and β (28736/28750)² small."""
    tr = perfect.traces
    assert rel_rms(tr["beta_ddot_recon_rad_s2"], tr["beta_ddot_true_rad_s2"]) <= 1e-9
    late = after_first_rev(tr)
    assert rel_rms(late["beta_recon_rad"], late["beta_true_rad"]) <= 1e-9
    first = tr[(tr["frame"] >= 1) & (tr["frame"] < 64)]
    ratio = first["beta_recon_rad"] / first["beta_true_rad"]
    assert ratio.to_numpy() == pytest.approx((64 * 449 / 28750) ** 2, rel=1e-9)


def test_adc_skew_alone_leaves_a_small_reconstruction_error():
    r = lm.run(SCENARIOS / "paper_2011_pitch_rate.toml", duration_s=3.0,
               overrides={"sensors.ideal_adc": True, "inputs.lateral_cyclic": CHIRP_3S})
    err = rel_rms(r.traces["beta_recon_rad"], r.traces["beta_true_rad"])
    # About 3 us of skew across the channels: far from exact, far below the signal.
    assert 1e-5 < err < 1e-2


@pytest.fixture(scope="module")
def paper_runs():
    names = ["paper_2011", "paper_2011_pitch_rate", "paper_2011_position_error", "paper_2011_no_coriolis"]
    return {n: lm.run(SCENARIOS / f"{n}.toml") for n in names}


@pytest.mark.slow
def test_estimate_tracks_after_the_transient(paper_runs):
    for name in ("paper_2011", "paper_2011_pitch_rate"):
        est = paper_runs[name].summary["estimate"]
        assert est["r2"] >= 0.99, (name, est)
        assert 0 < est["transient_s"] < 1.0, (name, est)
        assert abs(est["slope"] - 1) < 0.01


@pytest.mark.slow
def test_position_error_skews_the_slope(paper_runs):
    base = paper_runs["paper_2011_pitch_rate"].summary["reconstruction"]
    pos = paper_runs["paper_2011_position_error"].summary["reconstruction"]
    assert abs(base["slope"] - 1) < 0.005
    assert abs(pos["slope"] - 1) > 0.02  # 0.1 in on the outermost sensor


@pytest.mark.slow
def test_neglecting_coriolis_is_worse_than_the_position_error(paper_runs):
    pos = paper_runs["paper_2011_position_error"].summary["reconstruction"]
    nocor = paper_runs["paper_2011_no_coriolis"].summary["reconstruction"]
    assert nocor["r2"] < pos["r2"]
    assert nocor["rms_error_rad"] > pos["rms_error_rad"] * 0.8
    # In hover, with no body rates, the reduced model loses nothing.
    hover = lm.run(SCENARIOS / "paper_2011.toml", duration_s=3.0,
                   overrides={**PERFECT, "observer.mode": "no_coriolis", "inputs.lateral_cyclic": CHIRP_3S})
    late = after_first_rev(hover.traces)  # see test_perfect_sensors_reconstruct_exactly
    assert rel_rms(late["beta_recon_rad"], late["beta_true_rad"]) < 1e-9


@pytest.mark.slow
def test_summary_has_the_physics_keys(paper_runs):
    s = paper_runs["paper_2011"].summary
    for k in ("r2", "slope", "rms_error_rad"):
        assert k in s["reconstruction"] and k in s["estimate"]
    assert "transient_s" in s["estimate"]
    assert len(s["observer"]["poles"]) == 2 and s["observer"]["damping_ratio"] == pytest.approx(0.5)


def test_observer_poles_as_printed_and_critically_damped():
    om = 10 * math.pi
    paper = filter_poles(1.0, 1.0, om)
    assert paper["damping_ratio"] == pytest.approx(0.5)
    assert paper["natural_frequency_rad_s"] == pytest.approx(om)
    # s^2 + Ω s + Ω^2: poles at Ω(-1/2 ± j√3/2)
    p = paper["poles"][1]
    assert p.real == pytest.approx(-om / 2) and p.imag == pytest.approx(om * math.sqrt(3) / 2)
    crit = filter_poles(2.0, 1.0, om)
    assert crit["damping_ratio"] == pytest.approx(1.0)
    assert crit["poles"][0] == pytest.approx(complex(-om, 0)) and crit["poles"][1] == pytest.approx(complex(-om, 0))


def test_critically_damped_gains_track_too():
    r = lm.run(SCENARIOS / "paper_2011.toml", duration_s=4.0,
               overrides={"observer.gains": "critical", "inputs.lateral_cyclic": CHIRP_3S})
    s = r.summary
    assert s["observer"]["damping_ratio"] == pytest.approx(1.0)
    assert all(abs(complex(*z)) < 1 for z in s["observer"]["discrete_poles"])
    assert s["estimate"]["r2"] > 0.99


def test_hall_channels_measure_each_blade(perfect):
    m = perfect.model
    lsb = m.sensors.hall.lsb
    f = 5  # a frame whose blocks the model keeps (frames 0-7 by default)
    assert f in m.retained_frames
    pkt = next(tx for tx in m.slipring.log if tx.kind == "hub_packet" and tx.tag.frame == f)
    items, _ = m.hub_layout.decode(pkt.data)  # the hub packet as sent
    row = perfect.frames.set_index("frame").loc[f]
    for b in range(3):
        t = row[f"adc_hub_{2 * b}_s"]
        beta = m.flap.state(t, b)[0][0]
        assert (items[2 * b] - m.sensors.hall.mid) * lsb == pytest.approx(beta, abs=lsb)


def test_each_channel_is_sampled_at_its_own_instant(perfect):
    """With sequential sampling, the outermost normal channel is read 5 conversions after
    its board's first channel, and its value is the physics at that instant."""
    r = lm.run(SCENARIOS / "paper_2011_pitch_rate.toml", duration_s=0.2, overrides={"sensors.ideal_adc": True})
    m = r.model
    row = r.frames.set_index("frame").loc[20]
    t5 = row["adc_outboard_5_s"]
    assert t5 - row["adc_outboard_0_s"] == pytest.approx(5 * m.scenario.adc.conversion_s)
    v = m.sensors.board_values(1, np.array([[t5] * 6]))[0, 5]
    # With an ideal A/D the observer's sample is the exact value at the instant.
    tr = r.traces.set_index("frame")
    assert tr.loc[20, "acc_outboard_7.75in_normal_in_s2"] == pytest.approx(v, rel=1e-9)


@pytest.mark.slow
def test_traces_columns(paper_runs):
    tr = paper_runs["paper_2011"].traces
    for c in ("t_sample_s", "estimate_s", "beta_1_rad", "beta_dot_3_rad_s", "beta_true_rad", "beta_recon_rad",
              "beta_ddot_recon_rad_s2", "beta_hat_rad", "beta_dot_hat_rad_s", "acc_outboard_7.75in_normal_in_s2"):
        assert c in tr.columns
    assert (tr["estimate_s"] > tr["t_sample_s"]).all()


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@settings(max_examples=12, deadline=None)
@given(st.fixed_dictionaries({
    "rotor.rpm": st.floats(200, 420), "rotor.blades": st.integers(2, 4),
    "clock.samples_per_rev": st.sampled_from([32, 48, 64, 96]), "uart.baud": st.sampled_from([230400, 256000, 921600]),
    "observer.gains": st.sampled_from(["paper", "critical"]), "observer.discretization": st.sampled_from(["tustin", "zoh"]),
    "adc.board_trigger": st.sampled_from(["simultaneous", "on_command"]),
    "adc.sampling": st.sampled_from(["sequential", "simultaneous"]), "sensors.noise_g": st.sampled_from([0.0, 0.002]),
    "rotor.gravity": st.booleans(),
}))
def test_any_physics_configuration_runs_and_reports(over):
    """Whatever the configuration, a physics run finishes and its summary says what it found."""
    r = lm.run(SCENARIOS / "paper_2011_pitch_rate.toml", duration_s=1.0,
               overrides={**over, "inputs.lateral_cyclic": {**CHIRP_3S, "duration_s": 1.0}})
    s = r.summary
    assert s["frames"] > 0 and s["estimate"] is not None
    assert s["equivalent_delay_s"] is not None or "error" in s["delay_fit"]
    assert np.isfinite(r.traces["beta_true_rad"]).all()
    lm.format_summary(s)  # prints without error
