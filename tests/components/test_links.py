"""How a link builds its blocks: what the fast paths of ``SerialLink.send`` must keep.

``send`` builds each block itself (no ``__init__`` call), takes the clock reading from a
caller that has it, and leaves a collision's bookkeeping unset on a clean block. These
tests pin what that must not change: a transmission is an ordinary SimPy event with a
callback list of its own, a clean block carries no collision or line-fault marks, and
passing ``now`` gives the same block and event as letting the link read the clock.
"""

from __future__ import annotations

import random

import numpy as np
import pytest
import simpy

from latency_model import packets as pk
from latency_model.components.links import Block, HalfDuplexBus, LineFault, LinkTiming, SerialLink, Transmission
from latency_model.wire import baud_setting

B = 1e-4  # byte time [s] (100 kbaud, 10 bits per character, exact clock)


def timing(name: str) -> LinkTiming:
    return LinkTiming(name, baud_setting(100_000.0, mode="exact"), 10, 4)


def test_a_transmission_is_a_timeout_a_process_can_wait_for_with_its_own_callbacks():
    env = simpy.Environment()
    link = SerialLink(env, timing("slipring"))
    heard = []

    def rx(ev):
        heard.append(("rx", ev.route.kind, env.now))
    link.attach("rx", rx)
    route = link.route("hub", "pkt")
    got = []

    def talker(env):
        for k in range(3):
            tx = link.send(route, bytes(2 + k), env.now)
            assert isinstance(tx, Transmission) and isinstance(tx, simpy.Timeout)
            yield tx  # the process's resume joins this transmission's callbacks only
            got.append((tx.value is tx, env.now == tx.last_end_s))

    env.process(talker(env))
    env.run()
    assert got == [(True, True)] * 3
    assert [r[2] for r in heard] == pytest.approx([2 * B, 5 * B, 9 * B])
    assert route.callbacks == [rx]  # the route's list is not the events'


def test_a_block_nobody_waits_for_is_a_plain_block_without_marks():
    env = simpy.Environment()
    link = SerialLink(env, timing("slipring"))
    queued = []
    link.attach("host", lambda blk, t: queued.append((blk, t)), when_queued=True)
    blk = link.send(link.route("hub", "relay", "b1"), b"abcd", 0.0, 2 * B)
    assert type(blk) is Block and blk.done is None
    assert queued == [(blk, blk.last_end_s)]
    assert (blk.first_start_s, blk.last_end_s) == pytest.approx((0.0, 7 * B))  # paced 2B apart
    assert not blk.corrupted and blk.received_data() is blk.data and blk.collisions_s == []
    assert blk.received_times_s() == pytest.approx(blk.byte_starts_s() + B)
    assert blk.byte_starts_s() == pytest.approx([0.0, 2 * B, 4 * B, 6 * B])


def test_only_the_blocks_a_collision_hits_carry_its_intervals():
    env = simpy.Environment()
    bus = HalfDuplexBus(env, timing("databus"))
    bus.attach("probe", lambda ev: None)
    a = bus.send(bus.route("hub", "cmd"), b"\x00" * 4, 0.0)       # 0 .. 4B
    b = bus.send(bus.route("b1", "reply"), b"\x00" * 2, 2 * B)    # 2B .. 4B: overlaps
    c = bus.send(bus.route("b1", "reply"), b"\x00", 4 * B)        # clean
    env.run()
    assert a.collisions_s == b.collisions_s == [(pytest.approx(2 * B), pytest.approx(4 * B))]
    assert c.collisions_s == [] and not c.corrupted
    assert bus.delivered_bytes == 1 and bus.corrupted_bytes == 6


@pytest.mark.parametrize("half_duplex", [False, True])
def test_passing_now_gives_the_block_and_event_the_clock_would(half_duplex):
    """Two identical scripted runs, one letting the link read the clock, one passing
    ``env.now``: the same blocks, delivered at the same instants, bit for bit."""
    cls = HalfDuplexBus if half_duplex else SerialLink
    runs = []
    for pass_now in (False, True):
        env = simpy.Environment()
        link = cls(env, timing("link"))
        log = []
        link.attach("rx", lambda ev, log=log, env=env: log.append((ev.route.talker, ev.data, env.now)))
        rng = random.Random(3)
        routes = [link.route(t, "blk") for t in ("hub", "b1", "b2")]

        def talker(env, link=link, routes=routes, rng=rng, pass_now=pass_now):
            for _ in range(200):
                yield env.timeout(rng.choice([0.0, 0.3, 1.7, 4.1]) * B)
                route = rng.choice(routes)
                data = bytes(rng.randrange(256) for _ in range(rng.randint(1, 6)))
                ready = env.now + rng.choice([0.0, 0.5, 2.0]) * B
                spacing = rng.choice([0.0, 0.0, 1.5]) * B
                if pass_now:
                    link.send(route, data, ready, spacing, None, env.now)
                else:
                    link.send(route, data, ready, spacing)

        env.process(talker(env))
        env.run()
        blocks = [(tx.route.talker, tx.data, tx.first_start_s, tx.last_end_s, tx.corrupted) for tx in link.log]
        runs.append((log, blocks, getattr(link, "collision_count", None)))
    assert runs[0] == runs[1]
    assert len(runs[0][0]) == 200


def test_packet_fast_encode_is_the_general_encode_for_every_check_and_sequence():
    rng = random.Random(11)
    for _ in range(3000):
        check, seq = rng.choice(pk.CHECKS), rng.random() < 0.5
        pre, width, n = rng.randint(1, 6), rng.choice([1, 2, 4]), rng.randint(1, 9)
        if rng.random() < 0.5:
            lay = pk.hub_layout(n, preamble_bytes=pre, sample_bytes=width, timer_bytes=rng.choice([0, 1, 2, 4]),
                                check=check, sequence=seq)
        else:
            lay = pk.board_layout("b", rng.randint(1, 5), n, preamble_bytes=pre, item_bytes=width,
                                  eop_bytes=rng.randint(1, 6), processed=rng.random() < 0.3, check=check,
                                  sequence=seq)
        top = 1 << (8 * width)
        items = [rng.randint(-top, 2 * top) for _ in range(n)]  # some out of range: clipped
        timer, s = rng.randint(0, 10 ** 9), rng.randint(0, 1000)
        raw = lay.encode(items, timer, s)
        assert raw == lay.encode_reference(items, timer, s)
        assert lay.check_ok(raw)
        assert lay.sequence_of(raw) == (s & 0xFF if seq else None)


def test_a_block_every_byte_of_which_is_flagged_tells_only_the_stream_reader():
    # The event listener (a UART's receive interrupt) hears nothing; the ``when_queued``
    # reader is told, with no byte and every character flagged, so it can count them;
    # the talker's transmit-complete still fires at the last byte.
    env = simpy.Environment()
    link = SerialLink(env, timing("slipring"))
    log = []
    link.attach("irq", lambda ev: log.append(("irq", env.now)))
    link.attach("reader", lambda tx, t_s: log.append(("reader", tx.received_data(), tx.framing_errors, t_s)),
                when_queued=True)
    link.add_fault(LineFault(kind="framing", start_s=0.0, end_s=1.0, p=1.0, rng=np.random.default_rng(0)))
    route = link.route("hub", "pkt", then=lambda ev: log.append(("done", env.now)))
    link.send(route, b"\x01\x02\x03", 0.0)
    env.run()
    assert log == [("reader", b"", 3, 3 * B), ("done", 3 * B)]
    assert link.fault_counts["framing"] == 3
