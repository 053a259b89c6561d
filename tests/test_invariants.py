"""Invariants of the timeline, property-tested over random configurations."""

import numpy as np
from hypothesis import given
from test_closed_form import build, scenario_st

import latency_model as lm


def byte_intervals(log):
    rows = []
    for tx in log:
        s = tx.byte_starts_s()
        rows.append(np.column_stack([s, s + tx.link.timing.byte_s]))
    return np.concatenate(rows) if rows else np.zeros((0, 2))


def check_invariants(r):
    """Invariants of a run made with ``keep_frames="all"`` (every block in the logs)."""
    m = r.model
    # Never two talkers on the databus: the bus saw no overlap, and its log agrees.
    assert m.databus.collisions == [] and m.databus.collision_count == 0
    blocks = sorted(m.databus.log, key=lambda t: t.first_start_s)
    for a, b in zip(blocks, blocks[1:]):
        assert b.first_start_s >= a.last_end_s - 1e-12, (a, b)
    # Bytes on a link never overlap (each link, all talkers).
    for link in (m.databus, m.slipring):
        iv = byte_intervals(link.log)
        iv = iv[np.argsort(iv[:, 0])]
        assert np.all(iv[1:, 0] >= iv[:-1, 1] - 1e-12)
    # Relayed bytes arrive in order, never before they reached the hub.
    lat = m.scenario.timing.relay_latency_s
    replies = [t for t in m.databus.log if t.kind == "reply"]
    relays = [t for t in m.slipring.log if t.kind == "relay"]
    assert len(replies) == len(relays)
    for reply, relay in zip(replies, relays):
        assert (relay.tag, relay.peer) == (reply.tag, reply.talker)
        assert relay.data == reply.data
        arr = reply.byte_starts_s() + m.databus.timing.byte_s
        st = relay.byte_starts_s()
        assert np.all(st >= arr + lat - 1e-12)
        assert np.all(np.diff(st) >= m.slipring.timing.byte_s - 1e-12)
    # The slipring carries exactly the hub packet plus the relayed replies, frame by frame.
    taken = r.frames.loc[~r.frames["skipped"], "frame"].tolist()
    stream = b"".join(t.data for t in m.slipring.log)
    by_frame = {}
    for t in m.databus.log:
        if t.kind == "reply":
            by_frame.setdefault(t.tag.frame, []).append(t.data)
    packets = {t.tag.frame: t.data for t in m.slipring.log if t.kind == "hub_packet"}
    expect = b"".join(packets[f] + b"".join(by_frame.get(f, [])) for f in taken)
    assert stream == expect
    # The transmissions table is the links' logs, and the running counts agree with it.
    tt = r.transmissions()
    assert len(tt) == len(m.databus.log) + len(m.slipring.log)
    assert len(tt) == m.databus.blocks_sent + m.slipring.blocks_sent
    assert tt.loc[tt["link"] == "slipring", "n_bytes"].sum() == m.slipring.bytes_sent
    # The frame columns hold the first and last byte of every block.
    hp = tt[tt["kind"] == "hub_packet"].set_index("frame")
    fr = r.frames.set_index("frame")
    assert (fr.loc[hp.index, "slipring_hub_packet_start_s"] == hp["start_s"]).all()
    assert (fr.loc[hp.index, "slipring_hub_packet_end_s"] == hp["end_s"]).all()
    # Every byte sent is delivered or accounted for.
    acc = m.host.accounting
    assert acc["received"] == m.slipring.bytes_sent == len(stream)
    assert acc["received"] == acc["in_packets"] + acc["discarded"] + acc["buffered"]


@given(scenario_st)
def test_invariants_hold(p):
    check_invariants(lm.run(build(p), keep_frames="all"))


def test_invariants_on_the_paper_rig_and_its_overrun(paper_path):
    check_invariants(lm.run(paper_path, duration_s=0.2, keep_frames="all"))
    check_invariants(lm.run(paper_path, duration_s=0.2, overrides={"uart.baud": 230400}, keep_frames="all"))


def test_a_reply_timeout_shorter_than_the_reply_is_caught_as_collisions(paper_path):
    """The bus invariant can fail: with the hub giving up before a board has finished,
    its next request lands on the board's reply. The bus detects it, the hub and host
    see corrupted bytes, and every byte is still accounted for."""
    r = lm.run(paper_path, duration_s=0.1, overrides={"timing.reply_timeout_byte_times": 10})
    m = r.model
    assert len(m.databus.collisions) > 0 and m.databus.collision_count >= len(m.databus.collisions)
    assert r.summary["faults"]["reply_timeouts"] > 0
    assert m.host.bad_packets + m.host.frames_incomplete > 0
    acc = m.host.accounting
    assert acc["received"] == acc["in_packets"] + acc["discarded"] + acc["buffered"]
