"""Each fault family through its injector and the components' public hooks, as whole timelines.

As in ``tests/components/test_component_timelines.py``, each test logs ``(who, what, env.now)`` and asserts the
whole log; expected instants are short sums of round latencies (a 100 kbaud line, 8N1:
one byte time ``B`` = 100 us) or closed forms of the rotor's azimuth. Random faults are
checked against the draws of the fault's own generator, made here from the same seed.
Faults are built as :class:`~latency_model.faults.schedule.ScheduledFault` by hand and
installed with :func:`latency_model.faults.inject.install`, as the runner does.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import simpy

from latency_model import packets as pk
from latency_model.components.adc import Adc
from latency_model.components.board import Board
from latency_model.components.host import HostReceiver
from latency_model.components.links import HalfDuplexBus, LinkTiming, SerialLink
from latency_model.components.rev_source import RevSource
from latency_model.components.specs import BoardSpec, HostSpec
from latency_model.faults.inject import (
    INJECTORS,
    RPM_STEP_S,
    Injector,
    Parts,
    SensorFaults,
    injector,
    install,
    node_scales,
    register,
    speed_profile,
    wrap_source,
)
from latency_model.faults.schedule import FAULT_STREAM, ScheduledFault
from latency_model.faults.spec import KINDS
from latency_model.physics.flap import G_IN_S2
from latency_model.records import FrameColumns, FrameRecord
from latency_model.rotor_speed import RotorSpeed
from latency_model.scenario import from_dict
from latency_model.sources import RandomCounts
from latency_model.wire import baud_setting

B = 1e-4  # byte time [s]
ISR, HANDLE, TURN = 1e-6, 10e-6, 5e-6
CMD, REPLY = 4 * B, 11 * B   # a command's and a board reply's wire time [s]
INF = math.inf


def timing(name: str) -> LinkTiming:
    return LinkTiming(name, baud_setting(100_000.0, mode="exact"), 10, 4)


def approx_log(log):
    return [tuple(pytest.approx(x, abs=1e-12) if isinstance(x, float) else x for x in row) for row in log]


def fault(kind, start_s=0.0, end_s=INF, index=0, target="", **kw) -> ScheduledFault:
    return ScheduledFault(index=index, kind=kind, target=target, start_s=start_s, end_s=end_s,
                          seed=(0, FAULT_STREAM, index), **kw)


def parts(env, **kw) -> Parts:
    return Parts(**{"env": env, "boards": {}, "links": {}, "host": None, "rev": None, "source": None, **kw})


# -- the registry ------------------------------------------------------------------------
def test_every_kind_has_an_injector_and_no_component_names_a_kind():
    assert set(INJECTORS) == set(KINDS)
    components = Path(__file__).resolve().parents[2] / "latency_model" / "components"
    named = {p.name: [k for k in KINDS if k in p.read_text()] for p in components.glob("*.py")}
    assert named and all(not kinds for kinds in named.values()), named


def test_a_kind_has_one_injector_and_an_unknown_one_is_refused():
    with pytest.raises(ValueError, match="kind 'board_dead' has an injector already"):
        register("board_dead")(Injector)
    with pytest.raises(ValueError, match="kind = 'board_melted': no injector; allowed 'sensor_stuck'"):
        injector("board_melted")


def test_without_faults_the_stages_hand_back_what_they_got():
    bps = [(0.0, 300.0)]
    src = RandomCounts(None, 8, [6, 6])
    assert speed_profile(bps, [fault("board_dead", target="b1")]) is bps
    assert wrap_source(src, [fault("link_drop", rate=1.0)], ["hub"], lambda: 1 / 0, rev_channel=4) is src
    # A fault that moves the 1/rev edges needs the hub's 1/rev channel to follow them ...
    assert isinstance(wrap_source(src, [fault("rev_lost")], ["hub"], lambda: [None], rev_channel=4), SensorFaults)
    # ... except in a timing-only run (random counts: no channel to follow).
    assert wrap_source(src, [fault("rev_lost")], ["hub"], lambda: 1 / 0, rev_channel=None) is src


# -- the 1/rev pickup ---------------------------------------------------------------------
def rev_timeline(faults, breakpoints=((0.0, 300.0),), horizon_s=0.65):
    """The edges the hub gets, (who, what, env.now), from a 300 rpm rotor (edges 0.2 s apart)."""
    env = simpy.Environment()
    log = []
    rev = RevSource(env, RotorSpeed(list(breakpoints)), lambda t_s: log.append(("rev", "edge", env.now)),
                    horizon_s)
    install(faults, parts(env, rev=rev))
    env.run(until=horizon_s + 0.1)
    return log, rev


def edges(*t_s):
    return [("rev", "edge", t) for t in t_s]


def test_a_clean_pickup_gives_an_edge_at_every_pass():
    log, rev = rev_timeline([])
    assert log == approx_log(edges(0.0, 0.2, 0.4, 0.6))
    assert rev.fired_s is rev.edges_s


def test_rev_lost_gives_no_edge_for_the_passes_in_its_window():
    log, rev = rev_timeline([fault("rev_lost", 0.3, 0.5)])
    assert log == approx_log(edges(0.0, 0.2, 0.6))
    assert rev.edges_s == pytest.approx([0.0, 0.2, 0.4, 0.6]) and rev.fired_s == pytest.approx([0.0, 0.2, 0.6])


def test_rev_doubled_bounces_each_edge_in_its_window():
    log, _ = rev_timeline([fault("rev_doubled", 0.1, 0.5, delay_s=1e-3)])
    assert log == approx_log(edges(0.0, 0.2, 0.201, 0.4, 0.401, 0.6))


def test_rev_jitter_delays_each_edge_by_the_abs_of_its_own_normal_draws():
    f = fault("rev_jitter", value=1e-3)
    rng = f.rng()
    late = [abs(float(rng.normal(0.0, 1e-3))) for _ in range(4)]
    log, _ = rev_timeline([f])
    assert log == approx_log(edges(*(t + d for t, d in zip((0.0, 0.2, 0.4, 0.6), late))))


def test_rev_spurious_adds_the_instants_of_its_own_poisson_process():
    f = fault("rev_spurious", 0.1, 0.3, rate=20.0)
    rng, t, extra = f.rng(), 0.1, []
    while True:
        t += float(rng.exponential(1 / 20.0))
        if t >= 0.3:
            break
        extra.append(t)
    assert extra  # (about 4 expected)
    log, rev = rev_timeline([f])
    assert log == approx_log(edges(*sorted([0.0, 0.2, 0.4, 0.6] + extra)))
    assert len(rev.fired_s) == 4 + len(extra)


def test_a_lost_pass_draws_no_jitter_and_a_bounce_follows_the_late_edge():
    # The filter comes first: the jitter of the passes after the lost one takes the
    # generator's next draws, not those a lost pass would have used.
    jitter = fault("rev_jitter", value=1e-4, index=1)
    rng = jitter.rng()
    d = [abs(float(rng.normal(0.0, 1e-4))) for _ in range(3)]
    log, _ = rev_timeline([fault("rev_lost", 0.3, 0.5), jitter, fault("rev_doubled", 0.1, 0.3, index=2,
                                                                       delay_s=1e-3)])
    assert log == approx_log(edges(0.0 + d[0], 0.2 + d[1], 0.2 + d[1] + 1e-3, 0.6 + d[2]))


# -- the rotor speed ------------------------------------------------------------------------
def test_rpm_step_moves_the_edges_to_the_new_speed_and_back():
    # 300 rpm (5 rev/s) to 600 rpm (10 rev/s) over 1 ms at 0.3 s (1.5 revs, + 0.0075 rev in the
    # ramp), back over 1 ms at 0.5 s (3.4975 revs, + 0.0075).
    f = fault("rpm_step", 0.3, 0.5, value=600.0)
    bps = speed_profile([(0.0, 300.0)], [f])
    assert bps == [(0.0, 300.0), (0.3, 300.0), (0.3 + RPM_STEP_S, 600.0), (0.5, 600.0), (0.5 + RPM_STEP_S, 300.0)]
    second = 0.301 + (2.0 - 1.5 - 0.0075) / 10
    back = 0.501 + (4.0 - 3.505) / 5
    log, _ = rev_timeline([], bps, horizon_s=0.85)
    assert log == approx_log(edges(0.0, 0.2, second, second + 0.1, back, back + 0.2))


def test_rpm_ramp_moves_the_edges_along_the_quadratic_azimuth():
    # 5 to 10 rev/s from 0.2 s (1 rev) to 0.4 s: revs = 1 + 5 u + 12.5 u^2 (u = t - 0.2), so
    # the edge at 2 revs is at u = (sqrt(75) - 5) / 25; 2.5 revs at 0.4 s, then 10 rev/s.
    f = fault("rpm_ramp", 0.2, 0.4, value=600.0)
    bps = speed_profile([(0.0, 300.0)], [f])
    assert bps == [(0.0, 300.0), (0.2, 300.0), (0.4, 600.0)]
    log, _ = rev_timeline([], bps, horizon_s=0.6)
    assert log == approx_log(edges(0.0, 0.2, 0.2 + (math.sqrt(75.0) - 5) / 25, 0.45, 0.55))


# -- boards ---------------------------------------------------------------------------------
LAYOUT = pk.board_layout("b1", 1, 1)  # 4 + 2 + 1 + 4 = 11 bytes
FRAMES_S = (0.0, 0.005, 0.010, 0.015)


class Counting:
    """A signal source whose board count is 100 + the frame index."""

    def board_counts(self, index, rec, start_s, offsets_s):
        return [100 + rec.frame]


def board_timeline(faults):
    """A hub script: a sample command at each of FRAMES_S, the request 1 ms later."""
    env = simpy.Environment()
    bus = HalfDuplexBus(env, timing("databus"))
    frames = FrameColumns(["hub", "b1"])
    spec = BoardSpec(index=0, name="b1", address=1, layout=LAYOUT, adc=Adc(1, 1e-6), board_trigger="simultaneous",
                     isr_latency_s=ISR, command_handling_s=HANDLE, turnaround_s=TURN)
    board = Board(env, spec, bus=bus, source=Counting(), frames=frames)
    log = []
    bus.attach("probe", lambda ev: log.append((ev.route.talker, ev.route.kind, env.now)))
    install(faults, parts(env, boards={"b1": board}, links={"databus": bus}))
    cmd, req = bus.route("hub", "sample_cmd"), bus.route("hub", "request", "b1")

    def hub():
        for t in FRAMES_S:
            yield env.timeout(t - env.now)
            rec = FrameRecord(frames.append(0, 0, True, env.now), env.now, 2)
            bus.send(cmd, pk.command(pk.OP_SAMPLE, pk.BROADCAST), env.now, 0.0, rec)
            yield env.timeout(1e-3)
            bus.send(req, pk.command(pk.OP_REQUEST, 1), env.now, 0.0, rec)

    env.process(hub())
    env.run()
    replies = [tx for tx in bus.log if tx.route.talker == "b1"]
    return log, [LAYOUT.decode(tx.data)[0][0] for tx in replies], replies, board


def frame_log(t, reply_s=HANDLE):
    """One frame of :func:`board_timeline` at ``t``: command, request, and the reply
    ``reply_s`` after the request (None: no reply)."""
    out = [("hub", "sample_cmd", t + CMD), ("hub", "request", t + 1e-3 + CMD)]
    return out if reply_s is None else out + [("b1", "reply", t + 1e-3 + CMD + reply_s + REPLY)]


def test_a_clean_board_replies_to_every_request():
    log, counts, _, board = board_timeline([])
    assert log == approx_log([e for t in FRAMES_S for e in frame_log(t)])
    assert counts == [100, 101, 102, 103] and board.replies == 4


def test_board_dead_hears_nothing_in_its_window_and_keeps_its_old_samples():
    # Without power from 4 to 11 ms: frame 1 and frame 2's sample command (heard at 10.4 ms)
    # are lost; frame 2's request, heard at 11.4 ms, is answered with frame 0's samples.
    log, counts, _, _ = board_timeline([fault("board_dead", 0.004, 0.011, target="b1")])
    assert log == approx_log(frame_log(0.0) + frame_log(0.005, None) + frame_log(0.010) + frame_log(0.015))
    assert counts == [100, 100, 103]


def test_board_reset_is_silent_until_a_sample_command_gives_it_new_samples():
    log, counts, _, _ = board_timeline([fault("board_reset", 0.004, 0.011, target="b1")])
    assert log == approx_log(frame_log(0.0) + frame_log(0.005, None) + frame_log(0.010, None) + frame_log(0.015))
    assert counts == [100, 103]


def test_board_late_delays_the_replies_to_the_requests_heard_in_its_window():
    log, counts, _, board = board_timeline([fault("board_late", 0.004, 0.011, target="b1", delay_s=2e-4)])
    assert log == approx_log(frame_log(0.0) + frame_log(0.005, HANDLE + 2e-4) + frame_log(0.010) + frame_log(0.015))
    assert board.command_handling_s == pytest.approx(HANDLE, abs=1e-18)


def test_board_intermittent_misses_the_requests_of_its_window():
    # At rate 1 every request heard in the window is missed; the sample commands are heard.
    log, counts, _, _ = board_timeline([fault("board_intermittent", 0.004, 0.011, target="b1", rate=1.0)])
    assert log == approx_log(frame_log(0.0) + frame_log(0.005, None) + frame_log(0.010) + frame_log(0.015))
    assert counts == [100, 102, 103]


def test_board_corrupt_garbles_every_byte_it_sends_in_its_window_only():
    log, _, replies, _ = board_timeline([fault("board_corrupt", 0.004, 0.011, target="b1", rate=1.0)])
    assert log == approx_log([e for t in FRAMES_S for e in frame_log(t)])
    assert [tx.corrupted for tx in replies] == [False, True, False, False]
    hit = replies[1]
    assert all(a != b for a, b in zip(hit.data, hit.received_data())) and len(hit.received_data()) == LAYOUT.n_bytes


# -- line faults ----------------------------------------------------------------------------
def link_timeline(faults):
    """Three 3-byte blocks at 0, 1 and 2 ms on a slipring; the fault window is [0.5, 1.5) ms."""
    env = simpy.Environment()
    link = SerialLink(env, timing("slipring"))
    log = []
    link.attach("rx", lambda ev: log.append((ev.route.talker, ev.route.kind, env.now, ev.n_received)))
    install(faults, parts(env, links={"slipring": link}))
    route = link.route("hub", "blk")

    def talker():
        for k in range(3):
            yield env.timeout(k * 1e-3 - env.now)
            link.send(route, bytes([k, k + 1, k + 2]), env.now)

    env.process(talker())
    env.run()
    return log, link


def blocks(*n_received):
    return [("hub", "blk", k * 1e-3 + 3 * B, n) for k, n in enumerate(n_received) if n is not None]


@pytest.mark.parametrize("kind, count", [("link_drop", "dropped"), ("link_framing", "framing")])
def test_a_block_whose_every_byte_is_lost_or_flagged_interrupts_no_receiver(kind, count):
    log, link = link_timeline([fault(kind, 0.5e-3, 1.5e-3, target="slipring", rate=1.0)])
    assert log == approx_log(blocks(3, None, 3))
    assert link.fault_counts[count] == 3 and link.line_faults[0].kind == kind.split("_")[1]


def test_link_insert_puts_a_byte_after_each_one_ending_with_the_next():
    log, link = link_timeline([fault("link_insert", 0.5e-3, 1.5e-3, target="slipring", rate=1.0)])
    assert log == approx_log(blocks(3, 6, 3))
    tx = link.log[1]
    ends = [1e-3 + (k + 1) * B for k in range(3)]
    assert tx.received_times_s() == pytest.approx([ends[0], ends[1], ends[1], ends[2], ends[2], ends[2]])
    assert tx.received_data()[0::2] == tx.data


def test_a_slow_receiver_past_the_tolerance_flags_every_character_followed_back_to_back():
    # -6 % is past the 8N1 bound of -5 %: the stop-bit sample reads the next start bit.
    log, link = link_timeline([fault("baud_mismatch", 0.5e-3, 1.5e-3, target="slipring", value=-0.06)])
    assert log == approx_log(blocks(3, 1, 3))
    assert link.fault_counts["framing"] == 2


# -- the host -------------------------------------------------------------------------------
HUB_LAYOUT = pk.hub_layout(2)  # 11 bytes


def test_host_overload_computes_the_frames_taken_in_its_window_longer():
    """Frames at 0, 3, 6, 9 ms: the hub packet at the trigger, the board's 1 ms later (queued
    then, on the wire 1.1 to 2.2 ms). The host has a frame 2 us after its last byte; the
    overload (4 ms a frame, for frames taken in 3.5 to 7.5 ms) queues frame 2 behind frame 1."""
    env = simpy.Environment()
    slip = SerialLink(env, timing("slipring"))
    frames = FrameColumns(["hub", "b1"])
    log = []
    spec = HostSpec(hub_layout=HUB_LAYOUT, board_layouts=(LAYOUT,), rx_latency_s=2e-6, compute_s=20e-6)
    host = HostReceiver(env, spec, slipring=slip, frames=frames,
                        on_frame=lambda rec, hub, timer, boards, t: log.append(("host", rec.frame, t)))
    install([fault("host_overload", 3.5e-3, 7.5e-3, target="host", value=4e-3)], parts(env, host=host))
    pkt, relay = slip.route("hub", "hub_packet"), slip.route("hub", "relay", "b1")

    def hub():
        for k in range(4):
            yield env.timeout(k * 3e-3 - env.now)
            rec = FrameRecord(frames.append(0, k, True, env.now), env.now, 2)
            slip.send(pkt, HUB_LAYOUT.encode([1, 2], 7), env.now, 0.0, rec)
            yield env.timeout(1e-3)
            slip.send(relay, LAYOUT.encode([5]), env.now, 0.0, rec)

    env.process(hub())
    env.run()
    have = [k * 3e-3 + 2 * REPLY + 2e-6 for k in range(4)]
    assert log == approx_log([("host", 0, have[0] + 20e-6), ("host", 1, have[1] + 4e-3),
                              ("host", 2, have[1] + 8e-3), ("host", 3, have[1] + 8e-3 + 20e-6)])
    assert host.compute_s == 20e-6 and host.frames_dropped_stale == 0


# -- sensors --------------------------------------------------------------------------------
SCN = from_dict({"flap": {"enabled": False}, "duration_s": 1.0})
NAMES = ["hub", "inboard", "outboard"]
LSB_G = 3.0 / 2048   # the paper's +-3 g accelerometer over 2**11 counts [g/count]


class Fixed:
    """Counts mid-scale + 10 on every channel, exact values 1.0."""

    def hub_counts(self, rec, start_s, offsets_s):
        return [2058] * 8

    def board_counts(self, index, rec, start_s, offsets_s):
        rec.values[index + 1] = np.full(6, 1.0)
        return [2058] * 6


class Rec:
    def __init__(self):
        self.values = [None, None, None]


def sensor_timeline(faults, source=None):
    """The inboard board's channel 2 (a normal axis) sampled at 0.1, 0.3, 0.5 and 0.7 s."""
    env = simpy.Environment()
    src = wrap_source(source or Fixed(), faults, NAMES, lambda: node_scales(SCN, RandomCounts(None, 8, [6, 6])))
    log = []

    def sampler():
        for t in (0.1, 0.3, 0.5, 0.7):
            yield env.timeout(t - env.now)
            rec = Rec()
            c = src.board_counts(0, rec, env.now, None)
            log.append(("inboard", (c[2], c[1], float(rec.values[1][2])), env.now))
    env.process(sampler())
    env.run()
    return log


def samples(*counts, values=None):
    values = values or [1.0] * len(counts)
    return [("inboard", (c, 2058, v), t) for c, v, t in zip(counts, values, (0.1, 0.3, 0.5, 0.7))]


@pytest.mark.parametrize("kind, value, inside", [
    ("sensor_bias", 0.3, (2058 + round(0.3 / LSB_G),) * 2),
    ("sensor_drift", 0.3, (2058 + round(0.3 * 0.05 / LSB_G), 2058 + round(0.3 * 0.25 / LSB_G))),
    ("sensor_saturation", 0.001, (2048 + round(0.001 / LSB_G),) * 2),
    ("sensor_dropout", None, (0, 0)),
])
def test_a_sensor_fault_changes_its_channels_counts_in_its_window_only(kind, value, inside):
    f = fault(kind, 0.25, 0.55, target="inboard", channel=2, value=value)
    got = sensor_timeline([f])
    assert [row[:1] + (row[1][:2],) + row[2:] for row in got] == approx_log(
        [("inboard", (c, 2058), t) for c, t in zip((2058, *inside, 2058), (0.1, 0.3, 0.5, 0.7))])


def test_sensor_bias_moves_the_exact_value_by_the_same_amount_in_its_unit():
    got = sensor_timeline([fault("sensor_bias", 0.25, 0.55, target="inboard", channel=2, value=0.3)])
    biased = 2058 + round(0.3 / LSB_G)
    assert got == approx_log(samples(2058, biased, biased, 2058, values=[1.0, 1.0 + 0.3 * G_IN_S2,
                                                                           1.0 + 0.3 * G_IN_S2, 1.0]))


def test_sensor_noise_adds_its_own_generators_normal_draws():
    f = fault("sensor_noise", 0.25, 0.55, target="inboard", channel=2, value=0.01)
    rng = f.rng()
    n = [float(rng.standard_normal(1)[0]) for _ in range(2)]
    got = sensor_timeline([f])
    assert [row[1][0] for row in got] == [2058, 2058 + round(0.01 * n[0] / LSB_G), 2058 + round(0.01 * n[1] / LSB_G),
                                          2058]


def test_sensor_stuck_holds_the_first_sample_of_its_window():
    class Ramp(Fixed):
        def board_counts(self, index, rec, start_s, offsets_s):
            rec.values[index + 1] = np.full(6, start_s)
            return [2000 + round(start_s * 100)] * 6

    got = sensor_timeline([fault("sensor_stuck", 0.25, 0.55, target="inboard")], Ramp())
    assert got == approx_log([("inboard", (2010, 2010, 0.1), 0.1), ("inboard", (2030, 2030, 0.3), 0.3),
                              ("inboard", (2030, 2030, 0.3), 0.5), ("inboard", (2070, 2070, 0.7), 0.7)])


@pytest.mark.parametrize("order, inside", [(("sensor_bias", "sensor_saturation"), 2048 + round(0.1 / LSB_G)),
                                           (("sensor_saturation", "sensor_bias"), 2058 + round(0.3 / LSB_G))])
def test_sensor_faults_on_one_channel_act_in_scenario_order(order, inside):
    value = {"sensor_bias": 0.3, "sensor_saturation": 0.1}
    got = sensor_timeline([fault(k, 0.25, 0.55, index=i, target="inboard", channel=2, value=value[k])
                           for i, k in enumerate(order)])
    assert [row[1][0] for row in got] == [2058, inside, inside, 2058]


def test_the_hubs_1rev_channel_follows_the_edges_the_pickup_gave():
    class Pickup:
        edges_s = [0.0, 0.2]
        fired_s = [0.0]  # one edge lost: the levels differ by one toggle

    src = wrap_source(Fixed(), [fault("rev_lost")], NAMES, lambda: node_scales(SCN, RandomCounts(None, 8, [6, 6])),
                      rev_channel=4)
    rec = Rec()
    assert src.hub_counts(rec, 0.0, None) == [2058] * 8  # no pulse source yet: as sampled
    install([], parts(None, source=src, rev=Pickup()))
    got = src.hub_counts(rec, 0.0, None)
    assert got == [2058] * 4 + [0] + [2058] * 3  # was high (2058 >= mid): flipped low


def test_a_scheduled_fault_carries_its_scenario_entry_for_its_injector():
    from latency_model.faults.schedule import schedule
    scn = from_dict({"flap": {"enabled": False}, "duration_s": 1.0, "faults": [
        {"kind": "board_late", "target": "outboard", "start_s": 0.2, "delay_s": 1e-3},
        {"kind": "link_drop", "target": "databus", "start_s": 0.1, "duration_s": 0.2, "rate": 0.5}]})
    plan = schedule(scn)
    assert [f.spec for f in plan.faults] == list(scn.faults)
    assert [(f.target, f.start_s, f.end_s, f.delay_s, f.rate) for f in plan.faults] == [
        ("outboard", 0.2, INF, 1e-3, None), ("databus", 0.1, pytest.approx(0.3), None, 0.5)]
