"""The host receiver: packet checks against published check values, hand-made byte
streams with known answers, and a fuzz test of corrupted slipring streams.

Known answers: the CRC catalogue's check values (the CRC of ``b"123456789"``): CRC-8 with
polynomial 0x07 and init 0 ("CRC-8/SMBUS") is 0xF4; CRC-16/CCITT-FALSE (poly 0x1021, init
0xFFFF) is 0x29B1 (Greg Cook, "Catalogue of parametrised CRC algorithms").
"""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import latency_model as lm
from latency_model import packets as pk
from latency_model.components.host import HOST_STATUS, NEWER_MAX, REASONS, Receiver
from latency_model.runner import Model
from latency_model.scenario import resolve

CHECKS = ("additive", "crc8", "crc16")


def paper_layouts(check="additive", sequence=False):
    """The paper's packets: the hub's 8 channels, two boards of 6."""
    kw = {"check": check, "sequence": sequence}
    return pk.hub_layout(8, **kw), [pk.board_layout("inboard", 1, 6, **kw), pk.board_layout("outboard", 2, 6, **kw)]


def frame_packets(hub, boards, cycle, rng=None):
    """The packets of one cycle, hub first (counts from ``rng``, or a fixed pattern)."""
    if rng is None:
        counts = [[(cycle * 37 + 11 * k + 5 * j) % 4096 for k in range(lay.n_items)]
                  for j, lay in enumerate([hub] + boards)]
    else:
        counts = [[int(v) for v in rng.integers(0, 4096, lay.n_items)] for lay in [hub] + boards]
    out = [hub.encode(counts[0], 1000 + 97 * cycle, cycle)]
    out += [lay.encode(c, 0, cycle) for lay, c in zip(boards, counts[1:])]
    return out


def balanced(rx):
    a = rx.accounting
    return a["received"] == a["in_packets"] + a["discarded"] + a["buffered"] == \
        a["in_packets"] + sum(a["rejected"].values()) + a["buffered"]


# -- checks: known answers ----------------------------------------------------------------
def test_crc_check_values_from_the_catalogue():
    assert pk.crc8(b"123456789") == 0xF4
    assert pk.crc16(b"123456789") == 0x29B1
    # Appended big-endian with no final XOR, a CRC leaves a zero register (what check_ok uses).
    msg = b"rotor state"
    assert pk.crc8(msg + bytes([pk.crc8(msg)])) == 0
    assert pk.crc16(msg + pk.crc16(msg).to_bytes(2, "big")) == 0


def test_packet_sizes_follow_the_check_and_the_sequence_number():
    for check, extra in (("additive", 0), ("crc8", 0), ("crc16", 1)):
        for seq in (0, 1):
            hub, boards = paper_layouts(check, bool(seq))
            assert hub.n_bytes == 23 + extra + seq
            assert [b.n_bytes for b in boards] == [21 + extra + seq] * 2
    # A command keeps its size: the sequence number takes a sync byte's place.
    fmt = pk.command_format(4, "crc16", True)
    assert len(fmt.encode(pk.OP_SAMPLE, 0, 7)) == 4 and fmt.parse(fmt.encode(pk.OP_SAMPLE, 0, 7)) == (0x53, 0, 7)
    assert pk.command_format(4).encode(pk.OP_REQUEST, 2) == pk.command(pk.OP_REQUEST, 2)


@pytest.mark.parametrize("check", CHECKS)
def test_swapped_adjacent_bytes_pass_the_additive_check_only(check):
    hub, boards = paper_layouts(check)
    raw = bytearray(boards[0].encode([0x0102, 0x0304, 5, 6, 7, 8]))
    raw[4], raw[5] = raw[5], raw[4]  # the first sample's two bytes
    assert boards[0].check_ok(bytes(raw)) == (check == "additive")


@pytest.mark.parametrize("check", CHECKS)
def test_compensating_plus_minus_one_passes_the_additive_check_only(check):
    hub, _ = paper_layouts(check)
    raw = bytearray(hub.encode([100, 200, 300, 400, 500, 600, 700, 800], 1234))
    raw[5] += 1
    raw[7] -= 1
    assert hub.check_ok(bytes(raw)) == (check == "additive")


@pytest.mark.parametrize("check", CHECKS)
def test_a_flipped_sender_id_is_caught_by_a_crc(check):
    """Inboard and outboard have the same layout: with the additive check (which does
    not cover the sender id) inboard's packet with the id flipped is taken as outboard's."""
    hub, boards = paper_layouts(check)
    raw = bytearray(boards[0].encode([1, 2, 3, 4, 5, 6]))
    raw[3] = boards[1].sender_id
    rx = Receiver(hub, boards)
    rx.feed(hub.encode([0] * 8, 1) + bytes(raw))
    if check == "additive":
        assert rx.delivered == [] and rx.open_frame.boards == (None, bytes(raw))  # taken as outboard's
    else:
        acc = rx.accounting  # (the last 2 bytes wait: they could start a preamble)
        assert acc["rejected"]["bad_check"] + acc["buffered"] == len(raw) and rx.open_frame.boards == (None, None)


@pytest.mark.parametrize("check", CHECKS)
def test_an_all_zero_payload_checks_only_with_the_additive_check(check):
    hub, _ = paper_layouts(check)
    zero = hub.preamble + bytes(hub.n_bytes - len(hub.preamble))
    assert hub.check_ok(zero) == (check == "additive")


# -- the receiver on hand-made streams ---------------------------------------------------
def test_the_receiver_resynchronises_and_names_the_reason_of_every_rejected_byte():
    hub, boards = paper_layouts("crc16", True)
    f0, f1, f2 = (frame_packets(hub, boards, c) for c in range(3))
    unknown = f0[1][:3] + b"\x09" + b"\x11" * 5  # a sync sequence, then no known sender
    short = f1[1][:10] + f1[1][11:]               # inboard's reply with a byte lost
    bad = bytearray(f1[2])
    bad[8] ^= 0x40                                # outboard's with a bit flipped
    stream = b"\xff\xfe" + b"".join(f0) + unknown + f1[0] + short + bytes(bad) + b"".join(f2)
    rx = Receiver(hub, boards)
    for k in range(0, len(stream), 7):  # in chunks that cut packets
        rx.feed(stream[k:k + 7])
    st_ = [(f.sequence, f.complete, [b is not None for b in f.boards]) for f in rx.delivered]
    assert st_ == [(0, True, [True, True]), (1, False, [False, False]), (2, True, [True, True])]
    rej = rx.accounting["rejected"]
    assert rej["noise"] == 2 + 5
    assert rej["unknown_sender"] == 4
    assert rej["bad_size"] == len(short)
    assert rej["bad_check"] == len(bad)
    assert sum(rej.values()) == rej["noise"] + 4 + len(short) + len(bad)
    assert rx.accounting["in_packets"] == sum(map(len, f0 + f2)) + len(f1[0])
    assert balanced(rx) and rx.accounting["buffered"] == 0


@pytest.mark.parametrize("sequence", [False, True])
def test_losing_outboard_n_and_hub_n_plus_1_never_gives_a_mixed_frame(sequence):
    """Without a cycle check, hub N plus the boards of N+1 would make one "complete" frame."""
    hub, boards = paper_layouts("crc8", sequence)
    f = [frame_packets(hub, boards, c) for c in range(4)]
    stream = f[0] + [f[1][0], f[1][1]] + [f[2][1], f[2][2]] + f[3]  # lost: outboard 1, hub 2
    rx = Receiver(hub, boards)
    for p in stream:
        rx.feed(p)
    got = [(f_.sequence if sequence else f_.hub, f_.complete, f_.boards) for f_ in rx.delivered]
    key = (lambda c: c) if sequence else (lambda c: f[c][0])
    assert got == [(key(0), True, (f[0][1], f[0][2])), (key(1), False, (f[1][1], None)),
                   (key(3), True, (f[3][1], f[3][2]))]
    rej = rx.accounting["rejected"]
    assert rej["other_cycle"] == len(f[2][1]) and rej["no_frame"] == len(f[2][2])
    assert balanced(rx)


def test_with_sequence_numbers_an_old_reply_is_stale_and_a_later_one_closes_the_frame():
    hub, boards = paper_layouts("crc16", True)
    f = [frame_packets(hub, boards, c) for c in range(3)]
    rx = Receiver(hub, boards)
    for p in [f[1][0], f[0][2], f[1][1], f[2][2]]:  # hub 1, outboard 0 (old), inboard 1, outboard 2 (later)
        rx.feed(p)
    assert [(x.sequence, x.complete, x.boards) for x in rx.delivered] == [(1, False, (f[1][1], None))]
    assert rx.accounting["rejected"]["stale_sequence"] == len(f[0][2])
    assert rx.accounting["rejected"]["other_cycle"] == len(f[2][2])


def feed_all(rx, packets):
    for p in packets:
        rx.feed(p)
    return rx


def test_with_sequence_numbers_a_duplicated_or_replayed_hub_packet_is_rejected_and_counted():
    hub, boards = paper_layouts("crc16", True)
    f = [frame_packets(hub, boards, c) for c in range(4)]
    # Cycle 1 whole; its hub packet and outboard again (a duplicate); cycle 2; cycle 0's
    # hub packet and inboard (a replay); cycle 3.
    rx = feed_all(Receiver(hub, boards), [*f[1], f[1][0], f[1][2], *f[2], f[0][0], f[0][1], *f[3]])
    assert [(x.sequence, x.complete) for x in rx.delivered] == [(1, True), (2, True), (3, True)]
    assert [x.boards for x in rx.delivered] == [tuple(f[c][1:]) for c in (1, 2, 3)]
    assert rx.stale_hub == {"duplicate": 1, "replay": 1}
    a = rx.accounting
    # The repeated hub packets, and the boards that came with them (no frame open: frame 1
    # and frame 2 had closed complete).
    assert a["rejected"]["stale_sequence"] == 2 * len(f[0][0])
    assert a["rejected"]["no_frame"] == len(f[1][2]) + len(f[0][1])
    assert a["in_packets"] == sum(len(p) for c in (1, 2, 3) for p in f[c])
    assert balanced(rx)


def test_a_duplicated_hub_packet_inside_an_open_frame_does_not_deliver_a_board_twice():
    hub, boards = paper_layouts("crc8", True)
    f = frame_packets(hub, boards, 5)
    rx = feed_all(Receiver(hub, boards), [f[0], f[1], f[0], f[1], f[2]])
    assert [(x.sequence, x.complete, x.boards) for x in rx.delivered] == [(5, True, (f[1], f[2]))]
    assert rx.stale_hub == {"duplicate": 1, "replay": 0}
    assert rx.accounting["rejected"]["stale_sequence"] == len(f[0]) + len(f[1])


@pytest.mark.parametrize("last, seq, newer", [
    (10, 11, True), (10, 10 + NEWER_MAX, True), (10, 10 + NEWER_MAX + 1, False),  # distance 127 / 128
    (10, 10, False), (10, 9, False), (255, 0, True), (250, 120, True), (0, 255, False), (200, 72, False),
])
def test_newer_is_a_forward_distance_of_1_to_127_modulo_256(last, seq, newer):
    hub, boards = paper_layouts("crc16", True)
    rx = feed_all(Receiver(hub, boards), [*frame_packets(hub, boards, last), frame_packets(hub, boards, seq)[0]])
    assert [x.sequence for x in rx.delivered] == [last]
    if newer:
        assert rx.open_frame.sequence == seq and rx.stale_hub == {"duplicate": 0, "replay": 0}
    else:
        assert rx.open_frame is None
        assert rx.stale_hub == {"duplicate": int(seq == last), "replay": int(seq != last)}


def feed_timed(rx, timed):
    """Feed (arrival of the last byte [s], packet) pairs, the bytes of each 1 us apart."""
    for t_s, p in timed:
        rx.feed(p, [t_s - 1e-6 * (len(p) - 1 - k) for k in range(len(p))])
    return rx


def test_a_hub_packet_after_127_cycle_times_of_silence_re_anchors_the_receiver():
    # Cycles 10 and 11 at 1 ms: the cycle time is 1 ms. Then 200 cycles are lost: 211
    # (forward distance 200: it looks old) arrives 200 ms later, past 127 cycle times, and
    # is taken; 212 and 213 follow.
    hub, boards = paper_layouts("crc16", True)
    period = 1e-3

    def cycle(c, t_s):
        return [(t_s + 0.1e-3 * j, p) for j, p in enumerate(frame_packets(hub, boards, c))]

    rx = feed_timed(Receiver(hub, boards), cycle(10, 0.0) + cycle(11, period) +
                    [x for c in (211, 212, 213) for x in cycle(c, (c - 10) * period)])
    assert [(x.sequence, x.complete) for x in rx.delivered] == [(10, True), (11, True), (211, True), (212, True),
                                                               (213, True)]
    assert rx.stale_hub == {"duplicate": 0, "replay": 0}
    # A replay of cycle 10 only just within 127 cycle times of the last hub packet is not.
    rx = feed_timed(Receiver(hub, boards), cycle(10, 0.0) + cycle(11, period) +
                    cycle(10, period + NEWER_MAX * period - 1e-6) + cycle(12, 2 * period + NEWER_MAX * period))
    assert [x.sequence for x in rx.delivered] == [10, 11, 12]
    assert rx.stale_hub == {"duplicate": 0, "replay": 1}
    # ... and just past it, it is taken (re-anchored): the cost of bounding an outage.
    rx = feed_timed(Receiver(hub, boards), cycle(10, 0.0) + cycle(11, period) +
                    cycle(10, period + NEWER_MAX * period + 1e-5))
    assert [x.sequence for x in rx.delivered] == [10, 11, 10]


def test_a_hub_packet_wrongly_accepted_far_ahead_does_not_shorten_the_cycle_time():
    # A packet numbered 100 ahead, 0.5 ms after the last: the cycle time stays 1 ms (it is
    # measured only over forward distances 1 and 2), so a replay 100 ms later is refused.
    hub, boards = paper_layouts("crc16", True)
    rx = Receiver(hub, boards)
    feed_timed(rx, [(0.0, frame_packets(hub, boards, 10)[0]), (1e-3, frame_packets(hub, boards, 11)[0]),
                    (1.5e-3, frame_packets(hub, boards, 111)[0]), (0.1, frame_packets(hub, boards, 11)[0])])
    assert rx.stale_hub == {"duplicate": 0, "replay": 1}


def test_without_sequence_numbers_a_repeated_hub_packet_still_opens_a_frame():
    # Nothing to compare: the rule needs sequence numbers.
    hub, boards = paper_layouts("crc16", False)
    f = frame_packets(hub, boards, 1)
    rx = feed_all(Receiver(hub, boards), [*f, *f])
    assert [x.complete for x in rx.delivered] == [True, True]
    assert rx.stale_hub == {"duplicate": 0, "replay": 0}


# -- fuzz: random corruptions, insertions, deletions and reorders -------------------------
N_FRAMES, N_DIRTY = 6, 3  # frames in a stream; the first N_DIRTY may be corrupted

ops_st = st.lists(st.tuples(st.sampled_from(["flip", "insert", "delete", "swap", "move", "copy"]),
                            st.integers(0, 10**6), st.integers(1, 255), st.integers(1, 30)),
                  min_size=1, max_size=8)


def corrupt(data: bytes, ops, limit: int) -> bytes:
    """Apply ``ops`` (kind, position, value, length) to the first ``limit`` bytes."""
    head, tail = bytearray(data[:limit]), data[limit:]
    for kind, pos, val, length in ops:
        if not head:
            break
        i = pos % len(head)
        if kind == "flip":
            head[i] ^= val
        elif kind == "insert":
            head[i:i] = bytes([val]) * (1 + length % 3)
        elif kind == "delete":
            del head[i:i + 1 + length % 3]
        elif kind == "swap" and i + 1 < len(head):
            head[i], head[i + 1] = head[i + 1], head[i]
        elif kind == "move":  # a chunk moved elsewhere (reordered bytes)
            chunk = head[i:i + length]
            del head[i:i + length]
            j = (pos // 7) % (len(head) + 1)
            head[j:j] = chunk
        elif kind == "copy":  # a chunk copied elsewhere (duplicated or replayed bytes)
            j = (pos // 7) % (len(head) + 1)
            head[j:j] = head[i:i + length]
    return bytes(head) + tail


def judge(rx, hub, boards, frames):
    """Check a receiver's output against the frames sent; returns the counts."""
    layouts = {lay.sender_id: lay for lay in [hub] + boards}
    sent = {p: c for c, fr in enumerate(frames) for p in fr}
    out = {"bad_check": 0, "mixed": 0, "undetected": 0}
    for f in rx.delivered:
        pkts = [f.hub] + [b for b in f.boards if b is not None]
        if not all(layouts[p[len(hub.preamble) - 1]].check_ok(p) for p in pkts):
            out["bad_check"] += 1
        cycles = {sent[p] for p in pkts if p in sent}
        out["mixed"] += len(cycles) > 1
        out["undetected"] += any(p not in sent for p in pkts)
        if hub.sequence_at is not None:
            assert {p[hub.sequence_at] for p in pkts} == {f.sequence}
    return out


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(["crc8", "crc16"]), ops_st, st.integers(1, 40), st.integers(0, 2**32 - 1))
def test_fuzzed_streams_never_crash_never_mix_cycles_and_resynchronise(check, ops, chunk, seed):
    hub, boards = paper_layouts(check, True)
    rng = np.random.default_rng(seed)
    frames = [frame_packets(hub, boards, c, rng) for c in range(N_FRAMES)]
    clean = b"".join(b"".join(fr) for fr in frames)
    dirty_bytes = sum(map(len, [p for fr in frames[:N_DIRTY] for p in fr]))
    stream = corrupt(clean, ops, dirty_bytes)
    rx = Receiver(hub, boards)
    for k in range(0, len(stream), chunk):
        rx.feed(stream[k:k + chunk])
    out = judge(rx, hub, boards, frames)
    assert out["bad_check"] == 0 and out["mixed"] == 0
    assert balanced(rx)
    # Resynchronised within one frame of clean data: every clean frame after the first
    # is delivered complete and exact, the last one too.
    # Never back in time, and no board packet in two frames.
    sent = {p: c for c, fr in enumerate(frames) for p in fr}
    cycles = [sent[f.hub] for f in rx.delivered if f.hub in sent]
    assert cycles == sorted(set(cycles))
    boards_in = [b for f in rx.delivered for b in f.boards if b is not None]
    assert len(boards_in) == len(set(boards_in))
    done = {f.sequence: f for f in rx.delivered}
    for c in range(N_DIRTY + 1, N_FRAMES):
        assert c in done and done[c].complete and (done[c].hub, *done[c].boards) == tuple(frames[c])
    assert rx.open_frame is None and rx.accounting["buffered"] == 0


@settings(max_examples=60, deadline=None)
@given(ops_st, st.integers(1, 40), st.integers(0, 2**32 - 1))
def test_the_additive_receiver_never_crashes_and_accounts_for_every_byte(ops, chunk, seed):
    hub, boards = paper_layouts("additive", False)
    rng = np.random.default_rng(seed)
    frames = [frame_packets(hub, boards, c, rng) for c in range(N_FRAMES)]
    stream = corrupt(b"".join(b"".join(fr) for fr in frames), ops, 3 * 65)
    rx = Receiver(hub, boards)
    for k in range(0, len(stream), chunk):
        rx.feed(stream[k:k + chunk])
    assert judge(rx, hub, boards, frames)["bad_check"] == 0 and balanced(rx)


@settings(max_examples=80, deadline=None)
@given(st.integers(0, 8 * 25 - 1), st.integers(1, 0xFFFF), st.integers(0, 2**32 - 1))
def test_crc16_detects_every_burst_of_up_to_16_bits(bit, pattern, seed):
    """A CRC of degree 16 detects every error burst of length <= 16 (Peterson & Brown 1961)."""
    hub, _ = paper_layouts("crc16", True)
    rng = np.random.default_rng(seed)
    raw = hub.encode([int(v) for v in rng.integers(0, 4096, 8)], int(rng.integers(0, 65536)), 3)
    x = int.from_bytes(raw, "big") ^ ((pattern << bit) & ((1 << (8 * len(raw))) - 1))
    bad = x.to_bytes(len(raw), "big")
    assert bad == raw or not hub.check_ok(bad)


# -- the host in a run ---------------------------------------------------------------------
def test_crc16_with_sequence_numbers_on_the_paper_rig(paper_path):
    res = lm.run(paper_path, duration_s=0.2,
                 overrides={"packets.check": "crc16", "packets.sequence": True, "flap.enabled": False})
    s, fr = res.summary, res.frames
    assert s["bytes_per_frame"]["slipring"] == 25 + 2 * 23
    taken = fr[~fr["skipped"]]
    st_ = taken["host_status"].to_numpy()
    assert (st_[:-1] == HOST_STATUS.index("complete")).all()
    acc = res.model.host.accounting
    assert sum(acc["rejected"].values()) == 0 and acc["discarded"] == 0
    assert set(acc["rejected"]) == set(REASONS)


def test_default_scenario_dump_does_not_echo_the_new_options(paper_path):
    scn = resolve(paper_path, {}, 0.1)
    d = scn.model_dump(mode="json")
    assert "check" not in d["packets"] and "sequence" not in d["packets"]
    assert "max_queue_frames" not in d["host"]
    d2 = resolve(paper_path, {"packets.check": "crc8", "host.max_queue_frames": 0}, 0.1).model_dump(mode="json")
    assert d2["packets"]["check"] == "crc8" and d2["host"]["max_queue_frames"] == 0


def test_sequence_numbers_need_a_four_byte_command(paper_path):
    with pytest.raises(lm.ScenarioError, match="command_bytes = 3"):
        resolve(paper_path, {"packets.sequence": True, "packets.command_bytes": 3}, 0.1)
    with pytest.raises(lm.ScenarioError, match="check"):
        resolve(paper_path, {"packets.check": "crc32"}, 0.1)


def test_collisions_give_partial_frames_and_every_byte_is_accounted_for(paper_path):
    r = lm.run(paper_path, duration_s=0.1, overrides={"timing.reply_timeout_byte_times": 10,
                                                      "flap.enabled": False})
    m, fr = r.model, r.frames
    st_ = fr["host_status"].to_numpy()
    assert (st_ == HOST_STATUS.index("partial")).sum() == m.host.frames_incomplete > 0
    assert fr.loc[st_ == 2, "host_frame_s"].isna().all() and fr.loc[st_ == 1, "host_frame_s"].notna().all()
    acc = m.host.accounting
    assert acc["received"] == acc["in_packets"] + sum(acc["rejected"].values()) + acc["buffered"]


def test_a_host_that_falls_behind_drops_stale_frames(paper_path):
    # A 10 ms update on ~3.1 ms frames: the queue fills, and beyond 2 waiting frames
    # every frame is dropped (never computed).
    r = lm.run(paper_path, duration_s=0.2, overrides={"host.compute_s": 10e-3, "flap.enabled": False})
    m, fr = r.model, r.frames
    st_ = fr["host_status"].to_numpy()
    dropped = st_ == HOST_STATUS.index("dropped_stale")
    assert dropped.sum() == m.host.frames_dropped_stale > 0
    assert fr.loc[dropped, "estimate_s"].isna().all()
    est = fr.loc[st_ == 1, "estimate_s"].to_numpy()
    assert np.all(np.diff(est) >= 10e-3 - 1e-12)  # one frame at a time
    # Never more than max_queue_frames + 1 (in progress) frames ahead of a computed one.
    have = fr.loc[st_ == 1, "host_frame_s"].to_numpy()
    ahead = [(est[:k] > h).sum() for k, h in enumerate(have)]
    assert max(ahead) <= 2
    r0 = lm.run(paper_path, duration_s=0.2, overrides={"host.compute_s": 10e-3, "host.max_queue_frames": 1000,
                                                       "flap.enabled": False})
    assert (r0.frames["host_status"] == 3).sum() == 0


def test_a_board_reset_mid_cycle_loses_that_reply_only(paper_path):
    scn = resolve(paper_path, {"flap.enabled": False}, 0.1)
    first = Model(scn)
    first.run()
    t_cmd = float(first.frames.sample_cmd_s[1][10])  # frame 10's sample command has been heard
    m = Model(scn)
    m.env.timeout(t_cmd + 1e-6).callbacks.append(lambda ev: m.boards[1].reset())
    m.run()
    st_ = np.asarray(m.frames.host_status[: m.frames.n])
    taken = np.asarray(m.frames.skipped[: m.frames.n]) == 0  # the timeout may cost the next trigger
    assert st_[10] == HOST_STATUS.index("partial") and m.hub.timeouts == 1
    others = taken.copy()
    others[10] = others[-1] = False
    assert (st_[others] == 1).all() and (st_[~taken] == 0).all()


@pytest.mark.parametrize("sequence", [False, True])
def test_take_packets_is_feeding_them_one_chunk_each(sequence):
    hub = pk.hub_layout(2, check="crc16", sequence=sequence)
    b1 = pk.board_layout("b1", 1, 2, check="crc16", sequence=sequence)
    b2 = pk.board_layout("b2", 2, 1, check="crc16", sequence=sequence)
    cycles = [(hub.encode([1, 2], 7, s), b1.encode([3, 4], 0, s), b2.encode([5], 0, s)) for s in (1, 2, 2, 3)]
    fed, taken = Receiver(hub, [b1, b2]), Receiver(hub, [b1, b2])
    for k, (h, x, y) in enumerate(cycles):
        for j, raw in enumerate((h, x, y)):
            fed.feed(raw, [10.0 * k + j] * len(raw), tag=k)
        taken.take_packets(k, [(hub, h, 10.0 * k), (b1, x, 10.0 * k + 1), (b2, y, 10.0 * k + 2)])
    assert fed.delivered == taken.delivered and len(fed.delivered) == (3 if sequence else 4)
    assert fed.accounting == taken.accounting


@given(st.lists(st.integers(-70000, 70000), min_size=3, max_size=3), st.sampled_from([1, 2]))
def test_ints_in_the_item_range_come_back_unchanged_and_others_clipped(items, width):
    lay = pk.board_layout("b", 1, 3, item_bytes=width)
    lo, hi = lay.item_range
    assert (lo, hi) == (0, (1 << 8 * width) - 1)
    back = lay.decode(lay.encode(items))[0]
    assert back == [min(max(v, lo), hi) for v in items]
    assert (back == items) == all(lo <= v <= hi for v in items)
    assert pk.hub_layout(2).timer_modulus == 1 << 16 and pk.hub_layout(2, timer_bytes=0).timer_modulus == 0
