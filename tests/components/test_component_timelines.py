"""Each timing component alone, in a small scripted SimPy environment.

As SimPy's own tests do, each test appends ``(what, env.now)`` to a log and asserts the
whole log: the test reads as the component's timeline. Times are built from one byte
time ``B`` (100 kbaud, 8N1, an ideal baud clock: 10 bits = 100 us) and round latencies,
so every expected instant is a short sum written out by hand.
"""

from __future__ import annotations

import dataclasses

import pytest
import simpy

from latency_model import packets as pk
from latency_model.components.adc import Adc
from latency_model.components.board import Board
from latency_model.components.computing_board import ComputingBoard
from latency_model.components.host import HostReceiver
from latency_model.components.hub import Hub
from latency_model.components.links import HalfDuplexBus, LinkTiming, SerialLink
from latency_model.components.specs import BoardSpec, HostSpec, HubSpec
from latency_model.records import FrameColumns, FrameRecord
from latency_model.wire import baud_setting

B = 1e-4  # byte time [s]
ISR, BUILD, RELAY, TURN, HANDLE = 1e-6, 5e-6, 1e-6, 5e-6, 10e-6
CONV = 1e-6  # A/D conversion per channel [s]


def timing(name: str) -> LinkTiming:
    return LinkTiming(name, baud_setting(100_000.0, mode="exact"), 10, 4)


def approx_log(log):
    return [tuple(pytest.approx(x, abs=1e-12) if isinstance(x, float) else x for x in row) for row in log]


def probe(link, log, name="probe"):
    """A listener that logs every block it hears as (talker, kind, env.now)."""
    link.attach(name, lambda ev: log.append((ev.route.talker, ev.route.kind, ev.env.now)))


HUB_LAYOUT = pk.hub_layout(2)                       # 4 + 2 x 2 + 2 + 1 = 11 bytes
BOARD_LAYOUT = pk.board_layout("b1", 1, 1)         # 4 + 1 x 2 + 1 + 4 = 11 bytes


class Zeros:
    """A signal source of zero counts."""

    def hub_counts(self, rec, start_s, offsets_s):
        return [0] * HUB_LAYOUT.n_items

    def board_counts(self, index, rec, start_s, offsets_s):
        return [0] * BOARD_LAYOUT.n_items


# -- links ----------------------------------------------------------------------------
def test_serial_link_owns_the_byte_time():
    env = simpy.Environment()
    link = SerialLink(env, timing("slipring"))
    log = []
    probe(link, log)
    r = link.route("a", "first")
    link.send(r, b"abc", 0.0)                        # 0 .. 3B
    link.send(link.route("a", "second"), b"de", B)   # ready at B, UART busy until 3B
    link.send(link.route("c", "paced"), b"xyz", 0.0, 2 * B)  # bytes ready 2B apart
    env.run()
    # Two blocks ending at 5B are delivered in the order they were queued (SimPy's order).
    assert log == approx_log([("a", "first", 3 * B), ("a", "second", 5 * B), ("c", "paced", 5 * B)])
    assert link.bytes_sent == 8 and link.blocks_sent == 3
    paced = link.log[2]
    assert list(paced.byte_starts_s()) == pytest.approx([0.0, 2 * B, 4 * B])


def test_half_duplex_bus_detects_and_counts_a_collision():
    env = simpy.Environment()
    bus = HalfDuplexBus(env, timing("databus"))
    log = []
    bus.attach("probe", lambda ev: log.append((ev.route.talker, ev.corrupted, env.now)))
    bus.send(bus.route("hub", "cmd"), b"\x00" * 4, 0.0)       # 0 .. 4B
    bus.send(bus.route("b1", "reply"), b"\x00" * 2, 2 * B)    # 2B .. 4B: overlaps
    bus.send(bus.route("b1", "reply"), b"\x00" * 1, 4 * B)    # after the overlap: clean
    env.run()
    assert log == approx_log([("hub", True, 4 * B), ("b1", True, 4 * B), ("b1", False, 5 * B)])
    assert bus.collision_count == 1
    assert bus.collisions == [(pytest.approx(2 * B), "hub", "b1")]
    assert bus.last_talker == "b1" and bus.last_end_s == pytest.approx(5 * B)
    assert bus.last_tx_by("hub").last_end_s == pytest.approx(4 * B)
    garbled = bus.log[0].received_data()
    assert garbled[:2] == b"\x00\x00" and garbled[2:] == b"\xff\xff"


def test_a_full_duplex_link_keeps_no_half_duplex_state():
    link = SerialLink(simpy.Environment(), timing("slipring"))
    assert not hasattr(link, "last_talker") and not hasattr(link, "last_tx_by")


# -- board ------------------------------------------------------------------------------
def board_spec(trigger="simultaneous"):
    return BoardSpec(index=0, name="b1", address=1, layout=BOARD_LAYOUT, adc=Adc(1, CONV), board_trigger=trigger,
                     isr_latency_s=ISR, command_handling_s=HANDLE, turnaround_s=TURN)


@pytest.mark.parametrize("trigger, adc_start", [("simultaneous", ISR), ("on_command", 4 * B + ISR)])
def test_board_samples_on_the_command_and_answers_its_request(trigger, adc_start):
    env = simpy.Environment()
    bus = HalfDuplexBus(env, timing("databus"))
    frames = FrameColumns(["hub", "b1"])
    board = Board(env, board_spec(trigger), bus=bus, source=Zeros(), frames=frames)
    log = []
    probe(bus, log)
    rec = FrameRecord(frames.append(0, 0, True, 0.0), 0.0, 2)

    def hub():
        bus.send(bus.route("hub", "sample_cmd"), pk.command(pk.OP_SAMPLE, pk.BROADCAST), 0.0, 0.0, rec)
        yield env.timeout(1e-3)
        bus.send(bus.route("hub", "request", "b2"), pk.command(pk.OP_REQUEST, 2), env.now, 0.0, rec)  # not for b1
        yield env.timeout(1e-3)
        bus.send(bus.route("hub", "request", "b1"), pk.command(pk.OP_REQUEST, 1), env.now, 0.0, rec)

    env.process(hub())
    env.run()
    # Request ends at 2 ms + 4B; the reply is ready after max(handling, turnaround).
    assert log == approx_log([("hub", "sample_cmd", 4 * B), ("hub", "request", 1e-3 + 4 * B),
                              ("hub", "request", 2e-3 + 4 * B), ("b1", "reply", 2e-3 + 4 * B + HANDLE + 11 * B)])
    assert frames.adc_start_s[1][0] == pytest.approx(adc_start)
    assert board.replies == 1
    assert bus.log[-1].data == BOARD_LAYOUT.encode([0])


def test_board_spec_refuses_an_unknown_trigger():
    with pytest.raises(ValueError, match="board_trigger = 'late'"):
        dataclasses.replace(board_spec(), board_trigger="late")


# -- on-board processing ----------------------------------------------------------------
SHAFT_LAYOUT = pk.board_layout("shaft", 1, 1)    # 11 bytes
BLADE_LAYOUT = pk.estimate_layout("blade", 2)     # 4 + 2 x 2 + 1 + 4 = 13 bytes
COMPUTE = 2e-3  # the blade board's observer update [s]


class FrameCounts:
    """A signal source: board ``i`` samples ``10 (i + 1) + frame``."""

    def board_counts(self, index, rec, start_s, offsets_s):
        return [10 * (index + 1) + rec.frame]


class StubObserver:
    """The blade's observer, reduced to its inputs: it logs them and returns a fixed estimate."""

    timer_hz = 1e6

    def __init__(self, env, log):
        self.env, self.log = env, log

    def board_update(self, rec, toggle, timer, items):
        self.log.append(("blade", ("update", rec.frame, toggle, timer, items[0], items[1]), self.env.now))
        return 0.01, -0.5


def test_a_computing_board_hears_the_shaft_reply_and_replies_with_its_estimate():
    """Frame 0 (the rev's first, opcode T) at 0, frame 1 at 10 ms; the shaft board is asked
    1 ms after the trigger, the blade board 3 ms after. The blade's update starts when the
    shaft reply is in (plus its interrupt latency) and takes COMPUTE: its reply is ready
    then, after the request's handling time."""
    env = simpy.Environment()
    bus = HalfDuplexBus(env, timing("databus"))
    frames = FrameColumns(["hub", "shaft", "blade"])
    log = []
    common = dict(adc=Adc(1, CONV), board_trigger="simultaneous", isr_latency_s=ISR, command_handling_s=HANDLE,
                  turnaround_s=TURN)
    Board(env, BoardSpec(index=0, name="shaft", address=1, layout=SHAFT_LAYOUT, **common), bus=bus,
          source=FrameCounts(), frames=frames)
    blade_spec = BoardSpec(index=1, name="blade", address=2, layout=BLADE_LAYOUT, peers=((0, SHAFT_LAYOUT),),
                           observer_compute_s=COMPUTE, **common)
    blade = ComputingBoard(env, blade_spec, bus=bus, source=FrameCounts(), frames=frames,
                           observer=StubObserver(env, log))
    probe(bus, log)

    def hub():
        for f, (t, op) in enumerate([(0.0, pk.OP_SAMPLE_REV), (0.01, pk.OP_SAMPLE)]):
            yield env.timeout(t - env.now)
            rec = FrameRecord(frames.append(0, f, True, env.now), env.now, 3)
            bus.send(bus.route("hub", "sample_cmd"), pk.command(op, pk.BROADCAST), env.now, 0.0, rec)
            yield env.timeout(1e-3)
            bus.send(bus.route("hub", "request", "shaft"), pk.command(pk.OP_REQUEST, 1), env.now, 0.0, rec)
            yield env.timeout(2e-3)
            bus.send(bus.route("hub", "request", "blade"), pk.command(pk.OP_REQUEST, 2), env.now, 0.0, rec)

    env.process(hub())
    env.run()
    shaft_end = 1e-3 + 4 * B + HANDLE + 11 * B
    blade_ready = max(3e-3 + 4 * B + HANDLE, shaft_end + ISR + COMPUTE)
    assert blade_ready == shaft_end + ISR + COMPUTE
    expected = []
    for f, t in enumerate((0.0, 0.01)):
        expected += [("hub", "sample_cmd", t + 4 * B), ("hub", "request", t + 1e-3 + 4 * B),
                     ("shaft", "reply", t + shaft_end),
                     # At the request's last byte (the board hears it before the probe): the
                     # toggle flipped on the rev's first command, the timer latched at the trigger.
                     ("blade", ("update", f, True, round(t * 1e6), [10 + f], [20 + f]), t + 3e-3 + 4 * B),
                     ("hub", "request", t + 3e-3 + 4 * B), ("blade", "reply", t + blade_ready + 13 * B)]
    assert log == approx_log(expected)
    replies = [tx for tx in bus.log if tx.route.talker == "blade"]
    assert [BLADE_LAYOUT.decode(tx.data)[0] for tx in replies] == [pk.encode_estimate(0.01, -0.5)] * 2
    assert blade.replies == 2


def test_a_board_spec_with_peers_is_a_computing_boards_and_one_without_a_boards():
    env = simpy.Environment()
    bus, frames = HalfDuplexBus(env, timing("databus")), FrameColumns(["hub", "b1"])
    with pytest.raises(ValueError, match="board 'b1': a spec with peers is a ComputingBoard's"):
        Board(env, dataclasses.replace(board_spec(), peers=((0, BOARD_LAYOUT),)), bus=bus, source=Zeros(),
              frames=frames)
    with pytest.raises(ValueError, match="board 'b1': a spec with peers is a ComputingBoard's"):
        ComputingBoard(env, board_spec(), bus=bus, source=Zeros(), frames=frames)


# -- hub --------------------------------------------------------------------------------
def hub_spec(**kw):
    base = dict(layout=HUB_LAYOUT, adc=Adc(2, CONV), boards=(("b1", 1),), timer_hz=1e6, isr_latency_s=ISR,
                packet_build_s=BUILD, relay_latency_s=RELAY, turnaround_s=TURN, reply_timeout_byte_times=32.0,
                request_after="tx_complete", command_bytes=4, eop=pk.EOP[:4], horizon_s=1.0)
    base.update(kw)
    return HubSpec(**base)


def scripted_board(env, bus, answer=True):
    """A board reduced to its script: on a request for address 1, reply after HANDLE."""
    def on_rx(ev):
        cmd = pk.parse_command(ev.data)
        if answer and cmd == (pk.OP_REQUEST, 1):
            bus.send(bus.route("b1", "reply", "b1"), BOARD_LAYOUT.encode([0]), env.now + HANDLE, 0.0, ev.tag)
    bus.attach("b1", on_rx, hears={"hub"})


def run_hub(answer=True, **kw):
    env = simpy.Environment()
    bus, slip = HalfDuplexBus(env, timing("databus")), SerialLink(env, timing("slipring"))
    frames = FrameColumns(["hub", "b1"])
    scripted_board(env, bus, answer)

    def recorder(k, rev, locked, t_s):
        return FrameRecord(frames.append(rev, k, locked, t_s), t_s, 2)

    hub = Hub(env, hub_spec(**kw), buses=[bus], slipring=slip, source=Zeros(), recorder=recorder, frames=frames)
    log = []
    probe(bus, log, "bus_probe")
    probe(slip, log, "slip_probe")
    env.process(_trigger_at(env, hub, [0.0]))
    env.run()
    return hub, frames, log


def _trigger_at(env, hub, times):
    for t in times:
        yield env.timeout(t - env.now)
        hub.on_trigger(0, 0, True)


def test_hub_cycle_sample_packet_request_relay():
    hub, frames, log = run_hub()
    packet_end = ISR + 2 * CONV + BUILD + 11 * B
    request_end = packet_end + ISR + 4 * B
    reply_start = request_end + HANDLE
    relay_start = reply_start + B + RELAY          # the first byte, relayed as it arrives
    assert log == approx_log([
        ("hub", "sample_cmd", ISR + 4 * B),
        ("hub", "hub_packet", packet_end),
        ("hub", "request", request_end),
        ("b1", "reply", reply_start + 11 * B),
        ("hub", "relay", relay_start + 11 * B),
    ])
    assert frames.hub_done_s[0] == pytest.approx(reply_start + 11 * B)
    assert not hub.busy and hub.timeouts == 0 and hub.overruns == 0


def test_hub_times_out_a_silent_board():
    hub, frames, log = run_hub(answer=False)
    packet_end = ISR + 2 * CONV + BUILD + 11 * B
    request_end = packet_end + ISR + 4 * B
    assert log == approx_log([("hub", "sample_cmd", ISR + 4 * B), ("hub", "hub_packet", packet_end),
                              ("hub", "request", request_end)])
    assert hub.timeouts == 1 and frames.timeouts[0] == 1
    assert frames.hub_done_s[0] == pytest.approx(request_end + 32 * B)


def test_hub_fifo_loaded_polls_before_the_packet_ends():
    hub, frames, log = run_hub(request_after="fifo_loaded")
    # The last byte enters the 4-byte FIFO when byte 11 - 1 - 4 = 6 starts.
    request_ready = ISR + 2 * CONV + BUILD + 6 * B + ISR
    assert [e for e in log if e[1] == "request"] == approx_log([("hub", "request", request_ready + 4 * B)])


def test_hub_spec_refuses_an_unknown_policy():
    with pytest.raises(ValueError, match="request_after = 'never'"):
        hub_spec(request_after="never")


# -- host -------------------------------------------------------------------------------
def test_host_assembles_a_frame_and_runs_the_observer_after_its_compute_time():
    env = simpy.Environment()
    slip = SerialLink(env, timing("slipring"))
    frames = FrameColumns(["hub", "b1"])
    log = []
    spec = HostSpec(hub_layout=HUB_LAYOUT, board_layouts=(BOARD_LAYOUT,), rx_latency_s=2e-6, compute_s=20e-6)
    host = HostReceiver(env, spec, slipring=slip, frames=frames,
                        on_frame=lambda rec, hub, timer, boards, t: log.append(("estimate", rec.frame, t)))
    rec = FrameRecord(frames.append(0, 0, True, 0.0), 0.0, 2)

    def hub():
        slip.send(slip.route("hub", "hub_packet"), HUB_LAYOUT.encode([1, 2], 7), 0.0, 0.0, rec)
        yield env.timeout(2e-3)
        log.append(("noise", env.now))
        slip.send(slip.route("hub", "noise"), b"\x13\x37", env.now, 0.0, rec)
        slip.send(slip.route("hub", "relay", "b1"), BOARD_LAYOUT.encode([5]), env.now, B, rec)

    env.process(hub())
    env.run()
    end = 2e-3 + 2 * B + 11 * B
    assert log == approx_log([("noise", 2e-3), ("estimate", 0, end + 2e-6 + 20e-6)])
    assert frames.host_frame_s[0] == pytest.approx(end + 2e-6)
    from latency_model.components.host import REASONS

    assert host.accounting == {"received": 24, "in_packets": 22, "discarded": 2,
                               "rejected": {**dict.fromkeys(REASONS, 0), "noise": 2}, "buffered": 0}
    assert host.frames_complete == 1
