"""The sample cycle of the paper's rig, and the timeline against its closed form."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import latency_model as lm
from latency_model.closed_form import cycle_times


def test_paper_rig_figures(paper_path):
    r = lm.run(paper_path, duration_s=1.0)
    s = r.summary
    assert s["bytes_per_frame"]["slipring"] == 65
    assert s["slipring_bitrate_bps"] == pytest.approx(208000.0)
    # The hub divides the rev's 28,750 ticks of 143.75 kHz by 64: 449 ticks (3.1235 ms), the
    # remainder going to the last interval of each rev; the mean rate stays 320 samples/s.
    assert s["frame_period_s"] == pytest.approx(449 / 143750, abs=1e-12)
    assert s["samples_per_s"] == pytest.approx(320.0, rel=1e-12)
    assert s["frames"] == 320 and s["overruns"] == 0
    assert s["slack_s"] > 0
    assert s["critical_path"]["byte_times"] == 74  # 23 + 4 + 21 + 4 + 21 + 1
    assert s["adc_skew_s"] == pytest.approx(3e-6)
    assert s["bytes"]["host"]["discarded"] == 0
    # The closed form of the same (non-ideal) cycle matches the timeline.
    assert s["cycle_s"]["max"] == pytest.approx(s["critical_path"]["closed_form_cycle_s"], abs=1e-9)


def test_paper_rig_at_230400_overruns_without_crashing(paper_path):
    r = lm.run(paper_path, overrides={"uart.baud": 230400}, duration_s=0.5)
    s = r.summary
    assert s["overruns"] > 0
    assert s["slack_s"] < 0
    assert "OVERRUN" in lm.format_summary(s)
    # Every other trigger is skipped: the cycle needs ~1.04 frame periods.
    assert s["overruns"] == pytest.approx(s["triggers"] / 2, abs=1)
    assert r.frames.loc[r.frames["skipped"], "estimate_s"].isna().all()


def test_min_baud_of_the_critical_path_separates_fit_from_overrun(paper_path):
    s = lm.run(paper_path, duration_s=0.05).summary
    mb = s["critical_path"]["min_baud_bps"]
    assert 230400 < mb < 256000
    n_max = s["critical_path"]["max_samples_per_rev"]
    assert n_max == 68  # 200 ms / 2.932 ms
    fits = lm.run(paper_path, overrides={"clock.samples_per_rev": n_max, "flap.enabled": False}, duration_s=0.5)
    over = lm.run(paper_path, overrides={"clock.samples_per_rev": n_max + 1, "flap.enabled": False}, duration_s=0.5)
    assert fits.summary["overruns"] == 0 and over.summary["overruns"] > 0
    ok = lm.run(paper_path, overrides={"uart.baud": mb * 1.003, "uart.brg_mode": "exact"}, duration_s=0.1)
    bad = lm.run(paper_path, overrides={"uart.baud": mb * 0.997, "uart.brg_mode": "exact"}, duration_s=0.1)
    assert ok.summary["overruns"] == 0 and ok.summary["slack_s"] > 0
    assert bad.summary["slack_s"] < 0


scenario_st = st.fixed_dictionaries({
    "baud": st.floats(150_000, 2_000_000),
    "slip_baud": st.one_of(st.none(), st.floats(150_000, 2_000_000)),
    "spr": st.sampled_from([8, 16, 24, 32, 48, 64]),
    "rpm": st.floats(120, 420),
    "blades": st.integers(1, 4),
    "n_boards": st.integers(0, 3),
    "stations": st.integers(1, 3),
    "axes": st.integers(1, 3),
    "preamble": st.integers(1, 6),
    "sample_bytes": st.sampled_from([1, 2]),
    "eop": st.integers(1, 6),
    "cmd": st.integers(3, 6),
    "request_after": st.sampled_from(["tx_complete", "fifo_loaded"]),
    "ideal": st.booleans(),
})


def build(p):
    boards = [{"name": f"b{i}", "mount": "blade" if i else "shaft", "blade": 1,
               "stations_in": [2.0 + j for j in range(p["stations"])], "axes": p["axes"]}
              for i in range(p["n_boards"])]
    # 20 ms, or two frames when a frame is longer (8 samples/rev at 120 rpm: 62.5 ms)
    d = {"duration_s": max(0.02, 2 * 60.0 / p["rpm"] / p["spr"]), "seed": 7, "rotor": {"rpm": p["rpm"], "blades": p["blades"]},
         "clock": {"samples_per_rev": p["spr"]},
         "uart": {"baud": p["baud"], "brg_mode": "exact"},
         "packets": {"preamble_bytes": p["preamble"], "sample_bytes": p["sample_bytes"],
                     "eop_bytes": p["eop"], "command_bytes": p["cmd"]},
         "timing": {"ideal": p["ideal"], "request_after": p["request_after"],
                    "reply_timeout_byte_times": 1000.0},
         "flap": {"enabled": False},  # timing only: random boards need not suit an observer
         "boards": boards}
    if p["slip_baud"] is not None:
        d["links"] = {"slipring": {"baud": p["slip_baud"]}}
    return d


@given(scenario_st)
def test_timeline_matches_the_closed_form_within_1ns(p):
    """Over random bauds, rates, rotor speeds and packet sizes, every undisturbed cycle
    of the discrete-event timeline equals the closed-form sum of wire times (and, when not
    ideal, of the firmware latencies too) to 1 ns."""
    r = lm.run(build(p))
    model = r.model
    ct = cycle_times(model.cycle_params())
    f = r.frames
    # An undisturbed cycle starts on idle links: the previous frame was done in time.
    prev_done = f["host_frame_s"].shift(1).fillna(-np.inf)
    clean = f[~f["skipped"] & (prev_done + 1e-9 < f["trigger_s"]) & f["host_frame_s"].notna()]
    if p["n_boards"] == 0 or clean.empty:
        return
    got = clean["cycle_s"].to_numpy()
    assert np.max(np.abs(got - ct.cycle_s)) < 1e-9
    lat = (clean["estimate_s"] - clean["trigger_s"]).to_numpy()
    assert np.max(np.abs(lat - ct.latency_s)) < 1e-9
    if p["ideal"] and p["slip_baud"] is None and p["request_after"] == "tx_complete":
        # Pure wire-time bound: A/D conversions + critical-path byte times.
        b = model.databus_timing.byte_s
        n = r.summary["critical_path"]["byte_times"]
        assert np.max(np.abs(got - (model.hub_adc.busy_s + n * b))) < 1e-9


def test_board_trigger_on_command_delays_board_samples_by_the_command(paper_path):
    sim = lm.run(paper_path, duration_s=0.05)
    cmd = lm.run(paper_path, overrides={"adc.board_trigger": "on_command"}, duration_s=0.05)
    b = sim.model.databus_timing.byte_s
    a_sim = sim.summary["adc_start_after_trigger_s"]
    a_cmd = cmd.summary["adc_start_after_trigger_s"]
    isr = sim.model.scenario.timing.isr_latency_s
    assert a_sim["outboard"] == pytest.approx(isr, abs=1e-12)
    # Sample command leaves at trigger + isr, arrives 4 byte times later, + isr again.
    assert a_cmd["outboard"] == pytest.approx(2 * isr + 4 * b, abs=1e-12)
    assert a_cmd["hub"] == pytest.approx(isr, abs=1e-12)


def test_fifo_loaded_what_if_shortens_the_cycle(paper_path):
    base = lm.run(paper_path, duration_s=0.05).summary["cycle_s"]["max"]
    fifo = lm.run(paper_path, overrides={"timing.request_after": "fifo_loaded"}, duration_s=0.05)
    assert fifo.summary["cycle_s"]["max"] < base
    assert fifo.summary["faults"]["collisions"] == 0


def test_determinism(paper_path):
    noisy = {"sensors.noise_g": 0.01}
    a = lm.run(paper_path, duration_s=0.3, overrides=noisy, keep_frames="all")
    b = lm.run(paper_path, duration_s=0.3, overrides=noisy, keep_frames="all")
    assert a.frames.equals(b.frames)
    assert a.traces.equals(b.traces)
    assert [t.data for t in a.model.slipring.log] == [t.data for t in b.model.slipring.log]
    c = lm.run(paper_path, duration_s=0.3, overrides={**noisy, "seed": 99}, keep_frames="all")
    assert [t.data for t in c.model.slipring.log] != [t.data for t in a.model.slipring.log]
    assert c.frames[["trigger_s", "estimate_s"]].equals(a.frames[["trigger_s", "estimate_s"]])


def test_varying_rpm_and_spin_up_do_not_crash(paper_path):
    r = lm.run(paper_path, overrides={"rotor.rpm_profile": [[0.0, 0.0], [0.3, 0.0], [1.0, 320.0]],
                                      "clock.start_locked": False}, duration_s=1.5)
    f = r.frames
    assert (~f["locked"]).any() and f["locked"].any()
    assert r.summary["faults"]["collisions"] == 0
    assert math.isfinite(r.summary["latency_s"]["max"])
