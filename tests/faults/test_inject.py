"""Fault injection: every fault kind has the effect the hardware's failure would have,
checked against a closed form, a known answer or an invariant; the bytes balance; faults
are deterministic; no faults means no change."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import latency_model as lm
from latency_model.clock import sample_grid
from latency_model.components.host import HOST_STATUS, REASONS
from latency_model.components.links import frame_bits, resample_characters
from latency_model.faults.inject import RPM_STEP_S, SensorFaults, node_scales, speed_profile
from latency_model.faults.schedule import schedule
from latency_model.faults.spec import KINDS
from latency_model.runner import Model
from latency_model.scenario import ScenarioError, from_dict

TIMING = {"flap": {"enabled": False}}


def scenario(faults, duration_s=1.0, **extra):
    return from_dict({**TIMING, "duration_s": duration_s, "faults": faults, **extra})


def built(faults, duration_s=1.0, keep_frames=None, **extra):
    m = Model(scenario(faults, duration_s, **extra), keep_frames=keep_frames)
    m.run()
    return m


def frames_of(m) -> pd.DataFrame:
    return lm.results.RunResult.from_model(m).frames


def binomial_ok(k: int, n: int, p: float, z: float = 5.0) -> bool:
    mean = n * p
    return abs(k - mean) <= z * math.sqrt(max(mean * (1 - p), 1e-12)) + 1


# -- the scenario's [[faults]] list -------------------------------------------------------
@pytest.mark.parametrize("fault, message", [
    ({"kind": "board_dead", "target": "nope", "start_s": 0.1},
     "faults[0].target = 'nope': kind 'board_dead' needs a board; allowed 'inboard', 'outboard'"),
    ({"kind": "link_ber", "target": "inboard", "start_s": 0.1, "rate": 1e-3},
     "faults[0].target = 'inboard': kind 'link_ber' needs a link; allowed 'databus', 'slipring'"),
    ({"kind": "sensor_bias", "target": "hub", "channel": 8, "start_s": 0.1, "value": 1.0},
     "faults[0].channel = 8: 'hub' has 8 channels; allowed 0 to 7"),
    ({"kind": "rev_lost", "target": "rev", "start_s": 2.0},
     "faults[0].start_s = 2.0: the window must start before the run ends (duration_s = 1 s)"),
    ({"kind": "link_drop", "target": "slipring", "start_s": 0.1, "rate": 0.1, "value": 1},
     "faults[0].value: unknown key (allowed here: target, start_s, duration_s, kind, rate)"),
    ({"kind": "link_drop", "target": "slipring", "start_s": 0.1, "rate": True},
     "faults[0].rate = true: a boolean is not allowed here (booleans are not numbers)"),
    ({"kind": "rev_jitter", "target": "rev", "start_s": 0.1, "value": math.nan},
     "faults[0].value = nan: Input should be a finite number"),
    ({"kind": "host_overload", "target": "host", "start_s": math.inf, "value": 0.01},
     "faults[0].start_s = inf: Input should be a finite number"),
    ({"kind": "rpm_ramp", "target": "rotor", "start_s": 0.1, "value": 200.0},
     "faults[0].duration_s: required key is missing"),
    ({"kind": "board_melted", "target": "inboard", "start_s": 0.1}, "faults[0].kind = 'board_melted': allowed"),
    ({"target": "inboard", "start_s": 0.1}, "faults[0].kind: required key is missing; allowed 'sensor_stuck'"),
    (3, "faults[0] = 3: expected a table with a kind"),
])
def test_a_bad_fault_is_refused_in_one_line_naming_key_value_and_what_is_allowed(fault, message):
    with pytest.raises(ScenarioError) as err:
        scenario([fault])
    assert len(err.value.messages) == 1
    assert err.value.messages[0].startswith(message)


def test_every_kind_validates_and_schedules_with_its_own_stream():
    targets = {"sensor": "outboard", "board": "outboard", "link": "slipring", "rev": "rev", "rotor": "rotor",
               "host": "host"}
    from latency_model.faults import spec
    faults = []
    for model in spec.FAULT_MODELS:
        kind = model.model_fields["kind"].annotation.__args__[0]
        # (a dead board and a reset one both set ``alive``: not on one board at once)
        f = {"kind": kind, "target": "inboard" if kind == "board_dead" else targets[model.TARGET],
             "start_s": 0.5}
        for k in ("value", "rate", "delay_s"):
            if k in model.model_fields:
                f[k] = 0.01
        if "duration_s" in model.model_fields and model.model_fields["duration_s"].is_required():
            f["duration_s"] = 0.1
        faults.append(f)
    scn = scenario(faults)
    plan = schedule(scn)
    assert [f.kind for f in plan.faults] == list(KINDS)
    assert all(f.seed == (scn.seed, 7, i) for i, f in enumerate(plan.faults))
    assert plan.faults[0].end_s == math.inf and plan.faults[9].end_s == pytest.approx(0.6)


def test_no_faults_is_the_run_without_the_key():
    a = lm.run({**TIMING}, duration_s=0.3)
    b = lm.run({**TIMING, "faults": []}, duration_s=0.3)
    pd.testing.assert_frame_equal(a.frames, b.frames)
    assert a.summary == b.summary
    assert "faults" not in a.summary["scenario"] and "injected_faults" not in a.summary


def test_a_clean_link_delivers_the_sent_bytes_themselves():
    m = built([{"kind": "link_ber", "target": "databus", "start_s": 0.1, "rate": 0.0}], 0.2, keep_frames="all")
    for tx in m.slipring.log:
        assert tx.received_data() is tx.data
        np.testing.assert_array_equal(tx.received_times_s(), tx.byte_starts_s() + m.slipring.byte_s)


# -- determinism -------------------------------------------------------------------------
MIXED = [{"kind": "link_ber", "target": "slipring", "start_s": 0.1, "rate": 1e-3},
         {"kind": "link_drop", "target": "databus", "start_s": 0.2, "duration_s": 0.2, "rate": 0.01},
         {"kind": "board_intermittent", "target": "inboard", "start_s": 0.1, "rate": 0.2},
         {"kind": "rev_jitter", "target": "rev", "start_s": 0.0, "value": 1e-4},
         {"kind": "rev_spurious", "target": "rev", "start_s": 0.3, "rate": 5.0},
         {"kind": "sensor_noise", "target": "outboard", "start_s": 0.0, "value": 0.1},
         {"kind": "board_corrupt", "target": "outboard", "start_s": 0.0, "rate": 0.01}]


def test_same_seed_and_faults_give_identical_outputs():
    runs = [lm.run({**TIMING, "faults": MIXED}, duration_s=0.6) for _ in range(2)]
    pd.testing.assert_frame_equal(runs[0].frames, runs[1].frames)
    assert runs[0].summary == runs[1].summary
    other = lm.run({**TIMING, "faults": MIXED, "seed": 5}, duration_s=0.6)
    assert other.summary["faults"] != runs[0].summary["faults"]


def test_faults_draw_from_their_own_streams_not_the_runs():
    # A fault that changes nothing (a window past the last byte) leaves the run's own
    # random counts, and so every byte, as they were.
    a = built([], 0.3, keep_frames="all")
    b = built([{"kind": "link_ber", "target": "slipring", "start_s": 0.29, "duration_s": 1e-9, "rate": 0.5}],
              0.3, keep_frames="all")
    assert [tx.data for tx in a.slipring.log] == [tx.data for tx in b.slipring.log]


# -- link faults ---------------------------------------------------------------------------
def test_ber_corrupts_characters_at_the_closed_form_rate():
    p = 1e-3
    m = built([{"kind": "link_ber", "target": "slipring", "start_s": 0.0, "rate": p}], 2.0)
    n = m.slipring.bytes_sent  # every character starts in the window
    fc = m.slipring.fault_counts
    bits = m.slipring_timing.bits_per_byte
    assert binomial_ok(fc["bit_errors"], n * bits, p)
    assert binomial_ok(fc["chars_hit"], n, 1 - (1 - p) ** bits)
    # A flipped start or stop bit (8N1: 2 of the 10) is a framing error the UART flags.
    assert binomial_ok(fc["framing"], n, 1 - (1 - p) ** 2)


def test_drop_insert_and_framing_change_what_is_received_consistently():
    faults = [{"kind": "link_drop", "target": "slipring", "start_s": 0.0, "rate": 0.02},
              {"kind": "link_insert", "target": "slipring", "start_s": 0.0, "rate": 0.02},
              {"kind": "link_framing", "target": "slipring", "start_s": 0.0, "rate": 0.02}]
    m = built(faults, 0.5, keep_frames="all")
    fc = m.slipring.fault_counts
    n = m.slipring.bytes_sent
    assert binomial_ok(fc["dropped"], n, 0.02) and binomial_ok(fc["inserted"], n, 0.02)
    assert binomial_ok(fc["framing"], n, 0.02 * 0.98)  # a lost byte cannot be flagged too
    changed = 0
    for tx in m.slipring.log:
        got, times = tx.received_data(), tx.received_times_s()
        assert len(got) == len(times) == tx.n_received
        assert times.dtype == np.float64
        assert np.all(np.diff(times) >= 0) and (not len(times) or times[-1] <= tx.last_end_s)
        changed += got is not tx.data
    assert changed > 0


def test_a_block_with_nothing_received_interrupts_no_receiver():
    m = built([{"kind": "link_drop", "target": "databus", "start_s": 0.2, "duration_s": 0.1, "rate": 1.0}], 0.5)
    f = frames_of(m)
    inside = (f["trigger_s"] > 0.21) & (f["trigger_s"] < 0.29)
    # The boards hear no command: no reply, the hub times out on each of them.
    assert f.loc[inside, "databus_reply_inboard_start_s"].isna().all()
    assert (f.loc[inside & ~f["skipped"], "timeouts"] == 2).all()
    assert (f.loc[f["trigger_s"] > 0.32, "timeouts"] == 0).all()


# -- baud mismatch ---------------------------------------------------------------------------
def tolerance(n_bits: int) -> tuple[float, float]:
    """The receiver's baud error range in which every sample of back-to-back characters
    falls in its own bit: ((N - 0.5) / N - 1, (N - 0.5) / (N - 1) - 1]."""
    return (n_bits - 0.5) / n_bits - 1.0, (n_bits - 0.5) / (n_bits - 1) - 1.0


@pytest.mark.parametrize("n_bits", [10, 11])  # 8N1 (the paper), 8E1
def test_the_uart_tolerance_sits_at_its_closed_form(n_bits):
    lo, hi = tolerance(n_bits)
    rng = np.random.default_rng(1)
    vals = rng.integers(0, 256, 200).astype(np.uint8)
    bit_s = 1e-5
    starts = np.arange(vals.size) * n_bits * bit_s  # back to back
    frames = frame_bits(vals, 8, 1 if n_bits == 11 else 0, n_bits)
    chars = np.arange(vals.size - 1)  # the last one is followed by idle line
    stop = n_bits - 1

    def stop_errors(rel):
        return int((resample_characters(starts, frames, bit_s, rel, chars)[:, stop] == 0).sum())

    def all_bits_ok(rel):
        return np.array_equal(resample_characters(starts, frames, bit_s, rel, chars), frames[chars])

    eps = 1e-4
    assert all_bits_ok(lo + eps) and all_bits_ok(hi - eps) and all_bits_ok(0.0)
    assert stop_errors(lo - eps) == chars.size  # slow: the next start bit
    assert 0 < stop_errors(hi + eps) < chars.size  # fast: the last data/parity bit, 0 or 1
    assert not all_bits_ok(lo - eps) and not all_bits_ok(hi + eps)


def test_baud_mismatch_on_the_slipring_flags_characters_only_past_the_tolerance():
    lo, hi = tolerance(10)
    ok = built([{"kind": "baud_mismatch", "target": "slipring", "start_s": 0.0, "value": lo + 1e-3}], 0.2)
    assert ok.slipring.fault_counts["framing"] == 0
    assert ok.slipring.fault_counts["dropped"] == 0
    bad = built([{"kind": "baud_mismatch", "target": "slipring", "start_s": 0.0, "value": lo - 1e-3}], 0.2)
    # Every character followed back to back by another is flagged: all but the last of a burst.
    assert bad.slipring.fault_counts["framing"] > 0.8 * bad.slipring.bytes_sent
    fast = built([{"kind": "baud_mismatch", "target": "slipring", "start_s": 0.0, "value": hi + 1e-3}], 0.2)
    assert 0 < fast.slipring.fault_counts["framing"] < fast.slipring.bytes_sent


# -- board faults ---------------------------------------------------------------------------
def test_a_dead_board_never_replies_the_hub_times_out_every_frame_and_frames_keep_coming():
    m = built([{"kind": "board_dead", "target": "outboard", "start_s": 1.0}], 2.0)
    f = frames_of(m)
    after = f["trigger_s"] > 1.0 + 1e-3
    assert f.loc[after, "databus_reply_outboard_start_s"].isna().all()
    assert f.loc[~after & (f["trigger_s"] < 0.99), "databus_reply_outboard_start_s"].notna().all()
    taken = after & ~f["skipped"]
    assert (f.loc[taken, "timeouts"] == 1).all()
    assert f.loc[taken, "databus_reply_inboard_start_s"].notna().all()
    # The clock does not care: triggers go on at 64 per rev (a timeout cycle is shorter).
    assert f.loc[after, "trigger_s"].diff().median() == pytest.approx(sample_grid(300.0, 64, 143750.0)[2])
    assert m.hub.timeouts == int(f["timeouts"].sum())


def test_a_reset_board_is_silent_while_it_reboots_then_replies():
    m = built([{"kind": "board_reset", "target": "inboard", "start_s": 0.3, "duration_s": 0.1}], 0.6)
    f = frames_of(m)
    t = f["trigger_s"]
    assert f.loc[(t > 0.301) & (t < 0.399), "databus_reply_inboard_start_s"].isna().all()
    assert f.loc[t > 0.401, "databus_reply_inboard_start_s"].notna().all()


def test_a_late_board_replies_delay_s_later_in_the_window_only():
    d = 2e-4
    m = built([{"kind": "board_late", "target": "outboard", "start_s": 0.3, "duration_s": 0.2, "delay_s": d}], 0.7)
    f = frames_of(m)
    gap = f["databus_reply_outboard_start_s"] - f["databus_request_outboard_end_s"]
    t = f["trigger_s"]
    base = m.scenario.timing.command_handling_s
    assert gap[t < 0.29].to_numpy() == pytest.approx(base, abs=1e-9)
    assert gap[(t > 0.301) & (t < 0.499)].to_numpy() == pytest.approx(base + d, abs=1e-9)
    assert gap[t > 0.501].to_numpy() == pytest.approx(base, abs=1e-9)


def test_an_intermittent_board_misses_requests_at_its_rate():
    rate = 0.3
    m = built([{"kind": "board_intermittent", "target": "inboard", "start_s": 0.0, "rate": rate}], 2.0)
    f = frames_of(m)
    asked = f["databus_request_inboard_start_s"].notna()
    missed = asked & f["databus_reply_inboard_start_s"].isna()
    assert binomial_ok(int(missed.sum()), int(asked.sum()), rate)
    assert f.loc[asked, "databus_reply_outboard_start_s"].notna().all()


def test_a_corrupting_board_corrupts_only_its_own_replies():
    m = built([{"kind": "board_corrupt", "target": "outboard", "start_s": 0.0, "rate": 0.05}], 0.3,
              keep_frames="all")
    hit = [tx for tx in m.databus.log if tx.received_data() != tx.data]
    assert hit and all(tx.talker == "outboard" and tx.kind == "reply" for tx in hit)
    for tx in hit:
        assert len(tx.received_data()) == len(tx.data)  # XORed, never lost or added
    assert m.host.bad_packets > 0


# -- 1/rev, rotor and host ---------------------------------------------------------------------
def test_a_lost_rev_free_runs_the_clock_then_it_relocks():
    m = built([{"kind": "rev_lost", "target": "rev", "start_s": 0.3, "duration_s": 0.4}], 1.5)
    f = frames_of(m)
    assert m.clock.lost_edges == 1
    t = f["trigger_s"]
    free = f[~f["locked"]]
    # Lost at 1.5 rev periods after the last edge (0.2 s), free-running at fallback_hz ...
    assert free["trigger_s"].min() == pytest.approx(0.2 + 1.5 * 28750 / 143750.0, abs=1e-6)
    assert free["trigger_s"].diff().dropna().to_numpy() == pytest.approx(1 / m.scenario.clock.fallback_hz)
    assert (free["k_in_rev"] == -1).all()
    # ... and locked again at the second edge after the pulse returns (edges at 0.8, 1.0 s).
    assert f.loc[t >= 1.0 - 1e-9, "locked"].all() and not f.loc[(t > 0.6) & (t < 0.99), "locked"].any()
    assert len(m.rev.fired_s) == len(m.rev.edges_s) - 2  # the edges at 0.4 and 0.6 s


def test_doubled_spurious_and_jittered_edges():
    d = built([{"kind": "rev_doubled", "target": "rev", "start_s": 0.1, "duration_s": 0.5, "delay_s": 1e-3}], 1.0)
    inside = [t for t in d.rev.edges_s if 0.1 <= t < 0.6]
    assert len(d.rev.fired_s) == len(d.rev.edges_s) + len(inside)
    assert sorted(set(d.rev.fired_s) - set(d.rev.edges_s)) == pytest.approx([t + 1e-3 for t in inside])
    assert d.clock.short_revs > 0  # the bounce restarts the rev

    rate, dur = 50.0, 3.0
    s = built([{"kind": "rev_spurious", "target": "rev", "start_s": 0.0, "rate": rate}], dur)
    extra = len(s.rev.fired_s) - len(s.rev.edges_s)
    assert abs(extra - rate * dur) < 5 * math.sqrt(rate * dur)

    sigma = 2e-4
    j = built([{"kind": "rev_jitter", "target": "rev", "start_s": 0.0, "value": sigma}], 30.0)
    late = np.array(j.rev.fired_s) - np.array(j.rev.edges_s)
    assert np.all(late >= 0)
    # E|N(0, s)| = s sqrt(2 / pi); its standard error over n edges is s sqrt(1 - 2/pi) / sqrt(n).
    assert abs(late.mean() - sigma * math.sqrt(2 / math.pi)) < 5 * sigma * 0.6 / math.sqrt(late.size)


def test_an_rpm_step_changes_the_frame_period_to_the_new_rpm():
    m = built([{"kind": "rpm_step", "target": "rotor", "start_s": 0.5, "duration_s": 1.0, "value": 240.0}], 2.5)
    f = frames_of(m)
    t = f["trigger_s"]
    period = f["trigger_s"].diff()
    for lo, hi, rpm in ((0.05, 0.45, 300.0), (0.9, 1.45, 240.0), (2.0, 2.45, 300.0)):
        assert period[(t > lo) & (t < hi)].median() == pytest.approx(sample_grid(rpm, 64, 143750.0)[2], abs=1e-12)
    assert float(m.rotor_speed.omega(1.0)) == pytest.approx(240 * 2 * math.pi / 60)


def test_an_rpm_ramp_reaches_its_value_and_holds_it():
    bps = speed_profile([(0.0, 300.0)], schedule(scenario(
        [{"kind": "rpm_ramp", "target": "rotor", "start_s": 0.5, "duration_s": 1.0, "value": 200.0}], 3.0)).faults)
    assert bps == [(0.0, 300.0), (0.5, 300.0), (1.5, 200.0)]
    steps = speed_profile([(0.0, 300.0)], schedule(scenario(
        [{"kind": "rpm_step", "target": "rotor", "start_s": 0.5, "duration_s": 1.0, "value": 200.0}], 3.0)).faults)
    assert steps == [(0.0, 300.0), (0.5, 300.0), (0.5 + RPM_STEP_S, 200.0), (1.5, 200.0),
                     (1.5 + RPM_STEP_S, 300.0)]


def test_an_overloaded_host_queues_frames_then_catches_up():
    m = built([{"kind": "host_overload", "target": "host", "start_s": 0.3, "duration_s": 0.1, "value": 5e-3}], 1.0)
    f = frames_of(m)
    t, lat = f["trigger_s"], f["latency_s"]
    assert lat[t < 0.29].max() < 3.2e-3
    # Each frame in the window waits for the one before: the latency grows by 5 ms less
    # the frame period per frame (or the host drops stale frames).
    inside = lat[(t > 0.31) & (t < 0.4)].dropna()
    assert inside.max() > 5e-3 or m.host.frames_dropped_stale > 0
    assert lat[t > 0.8].max() < 3.2e-3
    assert m.host.compute_s == m.scenario.host.compute_s


# -- sensor faults --------------------------------------------------------------------------
class _Fixed:
    """A source of constant counts (mid-scale + 10) and exact values."""

    top = 4096

    def hub_counts(self, rec, start_s, offsets_s):
        return [2058] * 8

    def board_counts(self, index, rec, start_s, offsets_s):
        rec.values[index + 1] = np.full(6, 1.0)
        return [2058] * 6


class _Rec:
    def __init__(self):
        self.values = [None, None, None]


@pytest.mark.parametrize("kind, value, expect", [
    ("sensor_dropout", None, 0),
    ("sensor_bias", 0.3, 2058 + round(0.3 * 2048 / 3.0)),
    ("sensor_drift", 0.3, 2058 + round(0.3 * 0.5 * 2048 / 3.0)),    # at 0.5 s into the window
    ("sensor_saturation", 0.001, 2048 + round(0.001 * 2048 / 3.0)),
])
def test_sensor_faults_change_the_counts_by_the_boards_lsb(kind, value, expect):
    f = {"kind": kind, "target": "inboard", "channel": 2, "start_s": 0.5, "duration_s": 1.0}
    if value is not None:
        f["value"] = value
    scn = scenario([f], 2.0)
    src = SensorFaults(_Fixed(), schedule(scn).faults, ["hub", "inboard", "outboard"],
                       node_scales(scn, lm.sources.RandomCounts(None, 8, [6, 6])))
    rec = _Rec()
    assert src.board_counts(0, rec, 0.2, None) == [2058] * 6          # before the window
    got = src.board_counts(0, rec, 1.0, None)
    assert got[2] == expect and got[:2] + got[3:] == [2058] * 5       # channel 2 only (radial is 0)
    assert src.board_counts(0, rec, 1.6, None) == [2058] * 6          # after it
    assert src.board_counts(1, rec, 1.0, None) == [2058] * 6          # another board


def test_a_stuck_channel_holds_its_first_value_and_the_exact_values_follow():
    scn = scenario([{"kind": "sensor_stuck", "target": "outboard", "start_s": 0.5}], 2.0)
    calls = iter(range(100, 200))

    class Ramp(_Fixed):
        def board_counts(self, index, rec, start_s, offsets_s):
            c = next(calls)
            rec.values[index + 1] = np.full(6, float(c))
            return [c] * 6

    src = SensorFaults(Ramp(), schedule(scn).faults, ["hub", "inboard", "outboard"],
                       node_scales(scn, lm.sources.RandomCounts(None, 8, [6, 6])))
    rec = _Rec()
    assert src.board_counts(1, rec, 0.1, None) == [100] * 6
    held = [src.board_counts(1, rec, t, None) for t in (0.5, 0.6, 0.7)]
    assert held == [[101] * 6] * 3
    assert list(rec.values[2]) == [101.0] * 6  # ideal_adc's exact values are stuck too


def test_sensor_noise_on_the_hub_is_in_counts_from_the_faults_own_stream():
    m = built([{"kind": "sensor_noise", "target": "hub", "channel": 0, "start_s": 0.0, "value": 100.0}], 0.2,
              keep_frames="all")
    clean = built([], 0.2, keep_frames="all")
    lay = m.hub_layout
    got = [lay.decode(tx.data)[0][0] for tx in m.slipring.log if tx.kind == "hub_packet"]
    ref = [lay.decode(tx.data)[0][0] for tx in clean.slipring.log if tx.kind == "hub_packet"]
    diff = np.array(got) - np.array(ref)
    unclipped = diff[(np.array(got) > 0) & (np.array(got) < 4095)]
    assert 60 < unclipped.std() < 140
    other = [lay.decode(tx.data)[0][1] for tx in m.slipring.log if tx.kind == "hub_packet"]
    assert other == [lay.decode(tx.data)[0][1] for tx in clean.slipring.log if tx.kind == "hub_packet"]


# -- byte accounting ------------------------------------------------------------------------
ONE_OF_EACH = {
    "sensor_stuck": {"target": "outboard"}, "sensor_dropout": {"target": "hub", "channel": 1},
    "sensor_bias": {"target": "inboard", "value": 0.5}, "sensor_drift": {"target": "inboard", "value": 1.0},
    "sensor_noise": {"target": "outboard", "value": 0.2}, "sensor_saturation": {"target": "outboard", "value": 0.5},
    "board_dead": {"target": "outboard"}, "board_intermittent": {"target": "inboard", "rate": 0.3},
    "board_late": {"target": "outboard", "delay_s": 1e-3}, "board_reset": {"target": "inboard", "duration_s": 0.1},
    "board_corrupt": {"target": "outboard", "rate": 0.02},
    "link_ber": {"target": "slipring", "rate": 1e-3}, "link_drop": {"target": "databus", "rate": 0.01},
    "link_insert": {"target": "slipring", "rate": 0.01}, "link_framing": {"target": "databus", "rate": 0.01},
    "baud_mismatch": {"target": "slipring", "value": -0.06}, "rev_lost": {"target": "rev", "duration_s": 0.2},
    "rev_spurious": {"target": "rev", "rate": 20.0}, "rev_doubled": {"target": "rev", "delay_s": 1e-3},
    "rev_jitter": {"target": "rev", "value": 1e-3}, "rpm_step": {"target": "rotor", "value": 360.0},
    "rpm_ramp": {"target": "rotor", "value": 150.0, "duration_s": 0.3},
    "host_overload": {"target": "host", "value": 4e-3, "duration_s": 0.1},
}


def check_balance(m):
    b = lm.results.RunResult.from_model(m).summary["bytes"]
    # The host parses what the slipring's receiver got (its rejections counted by reason),
    # so the slipring's line faults balance too.
    assert set(b["links"]["slipring"]["rejected_by_reason"]) == set(REASONS)
    for name, e in [("total", b), *b["links"].items()]:
        assert e["balanced"], (name, e)
        assert e["sent"] + e["inserted"] == e["delivered"] + e["rejected"] + e["dropped"] + e["in_flight"]
        assert min(e[k] for k in ("sent", "inserted", "delivered", "rejected", "dropped", "in_flight")) >= 0
        assert e["rejected"] == sum(e["rejected_by_reason"].values())
        assert e["dropped"] == sum(e["dropped_by_reason"].values())
    assert b["sent"] == sum(e["sent"] for e in b["links"].values())
    return b


def test_one_of_each_kind_is_covered():
    assert set(ONE_OF_EACH) == set(KINDS)


@pytest.mark.parametrize("kind", KINDS)
def test_bytes_balance_with_every_kind(kind):
    m = built([{"kind": kind, "start_s": 0.2, **ONE_OF_EACH[kind]}], 0.6, keep_frames="all")
    b = check_balance(m)
    # A databus's delivered bytes are those of the blocks received intact (counted here from the log).
    intact = sum(tx.n_received for tx in m.databus.log if not tx.corrupted and tx not in m.databus.late_blocks)
    assert b["links"]["databus"]["delivered"] == intact


def test_bytes_balance_without_faults_and_with_a_full_relay_buffer():
    b = check_balance(built([], 0.3))
    assert b["delivered"] == b["sent"] and b["rejected"] == b["dropped"] == 0
    slow = built([], 0.2, hub={"relay_buffer_bytes": 8}, links={"slipring": {"baud": 64000.0}})
    b = check_balance(slow)
    assert b["dropped_by_reason"]["relay_buffer"] > 0


#: The rates of the balance grid [-] (``rev_spurious``: [1/s]), and the relative baud
#: errors of ``baud_mismatch`` (inside, at and far past the UART's tolerance).
RATES = (0.0, 1e-5, 0.5, 1.0)
BAUD_ERRORS = (0.0, 1e-5, -0.06, 0.06, -0.49, 0.49)


def balance_grid():
    """(kind, fault) over every kind: a kind with a ``rate`` at every rate of RATES, a link
    kind on the slipring and on the databus, ``baud_mismatch`` at BAUD_ERRORS; the others as
    in ONE_OF_EACH."""
    out = []
    for kind in sorted(KINDS):
        base = {k: v for k, v in ONE_OF_EACH[kind].items() if k != "duration_s" or kind in ("rpm_ramp", "board_reset")}
        targets = ("slipring", "databus") if kind.startswith("link_") or kind == "baud_mismatch" else (base["target"],)
        key, values = ("value", BAUD_ERRORS) if kind == "baud_mismatch" else \
            ("rate", RATES) if "rate" in base else (None, (None,))
        for target in targets:
            for v in values:
                out.append((kind, {**base, "kind": kind, "target": target, "start_s": 0.05,
                                   **({key: v} if key else {})}))
    return out


def test_the_balance_grid_covers_every_kind_and_rate():
    grid = balance_grid()
    assert {k for k, _ in grid} == set(KINDS)
    rated = {k for k in KINDS if "rate" in ONE_OF_EACH[k]}
    for k in rated:
        for target in {f["target"] for kk, f in grid if kk == k}:
            assert sorted(f["rate"] for kk, f in grid if kk == k and f["target"] == target) == sorted(RATES)


@pytest.mark.parametrize("sequence", [False, True])
@pytest.mark.parametrize("kind, fault", balance_grid(), ids=lambda x: x if isinstance(x, str) else
                         f"{x['target']}-{x.get('rate', x.get('value', ''))}")
def test_every_byte_is_in_one_bucket_for_every_kind_at_every_rate(kind, fault, sequence):
    extra = {"packets": {"check": "crc8", "sequence": True}} if sequence else {}
    try:
        scn = scenario([fault], 0.25, **extra)
    except ScenarioError as err:
        # The two rates outside a kind's range are refused, in one line naming them.
        assert (kind, fault["rate"]) in {("link_ber", 1.0), ("rev_spurious", 0.0)}, err.messages
        assert err.messages[0].startswith(f"faults[0].rate = {fault['rate']}")
        return
    m = Model(scn, keep_frames="all")
    m.run()
    b = check_balance(m)
    slip = b["links"]["slipring"]
    fc = m.slipring.fault_counts
    # Every character the slipring's UART flagged is rejected as framing (those of blocks
    # the run ended before included, which are in flight instead).
    assert slip["rejected_by_reason"]["framing"] == fc["framing"] - m.slipring.late_flagged
    if kind in ("link_drop", "link_framing") and fault["rate"] == 1.0:
        # Nothing gets through after 0.05 s: every byte the line took is in the fault's own
        # bucket (a block of which the receiver got nothing included).
        e, link = b["links"][fault["target"]], m.buses.get(fault["target"], m.slipring)
        if kind == "link_drop":
            assert e["dropped_by_reason"]["line"] == link.fault_counts["dropped"] > 0
        else:
            assert e["rejected_by_reason"]["framing"] == link.fault_counts["framing"] - link.late_flagged > 0
        # No block that started after the fault's start was delivered.
        assert all(tx.corrupted for tx in link.log if tx.first_start_s >= 0.05)


def test_a_slipring_block_whose_every_byte_fails_framing_is_rejected_as_framing():
    m = built([{"kind": "link_framing", "target": "slipring", "start_s": 0.1, "rate": 1.0}], 0.3)
    b = check_balance(m)
    slip = b["links"]["slipring"]
    # From 0.1 s on not one byte reaches the host's parser: all are flagged by its UART.
    assert slip["rejected_by_reason"]["framing"] == m.slipring.fault_counts["framing"] - m.slipring.late_flagged
    assert m.host.accounting["rejected"]["framing"] == slip["rejected_by_reason"]["framing"]
    assert slip["sent"] == slip["delivered"] + slip["rejected_by_reason"]["framing"] + slip["in_flight"]
    assert lm.results.RunResult.from_model(m).summary["frames_complete"] < 0.4 * m.clock.triggers


def test_frames_the_host_drops_are_counted_in_the_summary():
    m = built([{"kind": "host_overload", "target": "host", "start_s": 0.1, "duration_s": 0.2, "value": 20e-3}], 0.5)
    r = lm.results.RunResult.from_model(m)
    dropped = int((r.frames["host_status"] == HOST_STATUS.index("dropped_stale")).sum())
    assert r.summary["frames_dropped"] == dropped == m.host.frames_dropped_stale > 0
    assert built([], 0.2).host.frames_dropped_stale == 0


fault_lists = st.lists(st.sampled_from(sorted(KINDS)).flatmap(
    lambda k: st.builds(lambda t0, dur: {"kind": k, "start_s": t0, **ONE_OF_EACH[k],
                                         **({"duration_s": dur} if "duration_s" not in ONE_OF_EACH[k] else {})},
                        st.floats(0.0, 0.35), st.floats(0.01, 0.3))), min_size=1, max_size=4)


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(fault_lists)
def test_bytes_balance_for_random_fault_lists(faults):
    try:
        model = built(faults, 0.4)
    except ScenarioError as err:  # two faults on one board attribute at once are refused
        assume("overlaps" not in str(err))
        raise
    check_balance(model)


@pytest.mark.parametrize("ideal_adc", [False, True])
def test_a_sensor_fault_reaches_the_observer_in_both_adc_modes(ideal_adc):
    def recon(faults):
        m = Model(from_dict({"duration_s": 0.6, "sensors": {"ideal_adc": ideal_adc}, "faults": faults}))
        m.run()
        rec = m.observer.rec
        return np.asarray(rec["frame"]), np.asarray(rec["beta_ddot_recon_rad_s2"])

    f0, clean = recon([])
    f1, biased = recon([{"kind": "sensor_bias", "target": "outboard", "start_s": 0.3, "value": 0.5}])
    assert np.array_equal(f0, f1)
    t = f0 * (0.2 / 64)  # the frame's trigger, at 64 samples per 0.2 s rev
    np.testing.assert_array_equal(clean[t < 0.29], biased[t < 0.29])
    assert np.all(np.abs(biased[t > 0.31] - clean[t > 0.31]) > 1.0)


def test_a_reply_lost_whole_is_timed_out_not_waited_for():
    clean = frames_of(built([], 0.3))
    k = 40
    t_req = float(clean.loc[k, "databus_request_outboard_end_s"])
    # From just after frame k's last request: its reply and everything after is lost.
    m = built([{"kind": "link_drop", "target": "databus", "start_s": t_req + 1e-6, "rate": 1.0}], 0.3)
    f = frames_of(m)
    assert f.loc[k, "timeouts"] == 1 and not math.isnan(f.loc[k, "hub_done_s"])
    later = f[(f.index > k) & ~f["skipped"]]
    assert len(later) > 20 and (later["timeouts"] == 2).all()


def test_the_hubs_1rev_channel_follows_the_edges_the_pickup_gave():
    def toggles(faults):
        m = Model(from_dict({"duration_s": 1.2, "faults": faults}), keep_frames="all")
        m.run()
        lay, ch = m.hub_layout, 2 * m.scenario.rotor.blades
        pk = [(tx.tag.trigger_s, lay.decode(tx.data)[0][ch]) for tx in m.slipring.log if tx.kind == "hub_packet"]
        t = np.array([p[0] for p in pk])
        high = np.array([p[1] for p in pk]) > 2048
        return t, high, m

    t0, h0, _ = toggles([])
    t1, h1, m = toggles([{"kind": "rev_lost", "target": "rev", "start_s": 0.3, "duration_s": 0.4}])
    # Healthy: a level change at every pass (0.2 s apart); lost: none from the last edge
    # before the window (0.2 s) to the first after it (0.8 s).
    changes0 = t0[1:][np.diff(h0.astype(int)) != 0]
    changes1 = t1[1:][np.diff(h1.astype(int)) != 0]
    assert changes0 == pytest.approx([0.2, 0.4, 0.6, 0.8, 1.0], abs=4e-3)
    assert not np.any((changes1 > 0.21) & (changes1 < 0.79))
    assert np.any(np.abs(changes1 - 0.8) < 8e-3)


def test_with_parity_a_single_bit_error_is_always_flagged():
    """8E1: one flipped bit in a character (data, parity, start or first stop) is always seen
    by the receiving UART (parity or framing error), so almost every character hit is flagged;
    only two flips among data and parity bits of one character pass the parity check."""
    r = lm.run({"flap": {"enabled": False}, "uart": {"parity": "even", "baud": 460800},
                "faults": [{"kind": "link_ber", "target": "slipring", "start_s": 0.0, "rate": 2e-3}]},
               duration_s=1.0)
    line = r.summary["faults"]["line"]["slipring"]
    assert line["chars_hit"] > 300
    assert line["framing"] >= 0.98 * line["chars_hit"]
    assert line["framing"] <= line["chars_hit"]


def test_overlapping_faults_on_one_board_attribute_are_refused():
    """A reset ending inside a dead window would bring the board back while it is dead."""
    base = {"flap": {"enabled": False}, "duration_s": 2.0}
    with pytest.raises(ScenarioError, match=r"faults\[1\]: 'board_dead' on 'outboard' from 1.02 s overlaps faults\[0\]"):
        from_dict({**base, "faults": [
            {"kind": "board_reset", "target": "outboard", "start_s": 1.0, "duration_s": 0.05},
            {"kind": "board_dead", "target": "outboard", "start_s": 1.02, "duration_s": 0.5}]})
    # Back to back, or on different boards, is fine.
    from_dict({**base, "faults": [
        {"kind": "board_reset", "target": "outboard", "start_s": 1.0, "duration_s": 0.05},
        {"kind": "board_dead", "target": "outboard", "start_s": 1.05, "duration_s": 0.5},
        {"kind": "board_dead", "target": "inboard", "start_s": 1.0}]})


def test_after_a_slipring_outage_longer_than_127_cycles_frames_resume_with_sequence_numbers():
    # 0.45 s without a byte at ~320 Hz: 144 cycles, so the hub's 8-bit count is 144 ahead
    # of the last cycle the host saw (a forward distance outside 1..127: it looks old).
    # The host re-anchors on the first hub packet after 127 cycle times and every frame
    # after the outage is complete again; nothing was rejected as stale.
    m = built([{"kind": "link_drop", "target": "slipring", "start_s": 0.2, "duration_s": 0.45, "rate": 1.0}], 0.9,
              packets={"check": "crc8", "sequence": True})
    f = frames_of(m)
    t, st_ = f["trigger_s"].to_numpy(), f["host_status"].to_numpy()
    gap = (t > 0.2) & (t < 0.64)
    assert (gap & (t < 0.199 + 0.45 - 3.2e-3) & (st_ != 0)).sum() == 0
    assert (st_[t > 0.66] == HOST_STATUS.index("complete")).all()
    assert (t[gap].size > 128) and m.host.stale_hub == {"duplicate": 0, "replay": 0}
    check_balance(m)
