"""Invariants of the timeline, property-tested over random configurations."""

import numpy as np
from hypothesis import given

import latency_model as lm
from test_cycle import build, scenario_st


def byte_intervals(log):
    rows = []
    for tx in log:
        s = tx.byte_starts_s()
        rows.append(np.column_stack([s, s + tx.link.timing.byte_s]))
    return np.concatenate(rows) if rows else np.zeros((0, 2))


def check_invariants(r):
    m = r.model
    # Never two talkers on the databus: the bus saw no overlap, and its log agrees.
    assert m.databus.collisions == []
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
    for rec in m.records:
        for reply, relay in zip(rec.replies, rec.relays):
            assert relay.data == reply.data
            arr = reply.byte_starts_s() + m.databus.timing.byte_s
            st = relay.byte_starts_s()
            assert np.all(st >= arr + lat - 1e-12)
            assert np.all(np.diff(st) >= m.slipring.timing.byte_s - 1e-12)
    # The slipring carries exactly the hub packet plus the relayed replies, frame by frame.
    taken = [rec for rec in m.records if not rec.skipped]
    stream = b"".join(t.data for t in m.slipring.log)
    expect = b"".join(rec.hub_packet.data + b"".join(x.data for x in rec.replies) for rec in taken)
    assert stream == expect
    # The transmissions table is the links' logs.
    tt = r.transmissions()
    assert len(tt) == len(m.databus.log) + len(m.slipring.log)
    assert tt.loc[tt["link"] == "slipring", "n_bytes"].sum() == m.slipring.bytes_sent
    # Every byte sent is delivered or accounted for.
    acc = m.host.accounting
    assert acc["received"] == m.slipring.bytes_sent == len(stream)
    assert acc["received"] == acc["in_packets"] + acc["discarded"] + acc["buffered"]


@given(scenario_st)
def test_invariants_hold(p):
    check_invariants(lm.run(build(p)))


def test_invariants_on_the_paper_rig_and_its_overrun(paper_path):
    check_invariants(lm.run(paper_path, duration_s=0.2))
    check_invariants(lm.run(paper_path, duration_s=0.2, overrides={"uart.baud": 230400}))


def test_a_reply_timeout_shorter_than_the_reply_is_caught_as_collisions(paper_path):
    """The bus invariant can fail: with the hub giving up before a board has finished,
    its next request lands on the board's reply. The bus detects it, the hub and host
    see corrupted bytes, and every byte is still accounted for."""
    r = lm.run(paper_path, duration_s=0.1, overrides={"timing.reply_timeout_byte_times": 10})
    m = r.model
    assert len(m.databus.collisions) > 0
    assert r.summary["faults"]["reply_timeouts"] > 0
    assert m.host.bad_packets + m.host.frames_incomplete > 0
    acc = m.host.accounting
    assert acc["received"] == acc["in_packets"] + acc["discarded"] + acc["buffered"]
