"""The fast paths give what the general ones give, bit for bit."""

import math
import random

import numpy as np
import simpy

import latency_model as lm
import latency_model.packets as pk
from latency_model.components.links import Block, Transmission
from latency_model.physics.flap import FlapCoefficients, FlapModel
from latency_model.physics.inputs import Chirp, Constant, RotorInputs, Toggle, Zero
from latency_model.rotor_speed import RotorSpeed
from latency_model.runner import PROGRESS_CHUNK_S, Model, _stop_instant
from latency_model.scenario import resolve


def test_packet_fast_encode_is_the_general_encode():
    rng = random.Random(1)
    for _ in range(2000):
        pre, width, n = rng.randint(1, 6), rng.choice([1, 2, 4]), rng.randint(1, 9)
        if rng.random() < 0.5:
            lay = pk.hub_layout(n, preamble_bytes=pre, sample_bytes=width, timer_bytes=rng.choice([0, 1, 2, 4]))
        else:
            lay = pk.board_layout("b", rng.randint(1, 5), n, preamble_bytes=pre, item_bytes=width,
                                  eop_bytes=rng.randint(1, 6), processed=rng.random() < 0.3)
        top = 1 << (8 * width)
        items = [rng.randint(-top, 2 * top) for _ in range(n)]  # some out of range: clipped
        timer = rng.randint(0, 10 ** 9)
        raw = lay.encode(items, timer)
        assert raw == lay.encode_reference(items, timer)
        assert lay.check_ok(raw)
        got, t = lay.decode(raw)
        assert got == lay.clip(items)
        bad = bytearray(raw)
        bad[rng.randrange(len(raw))] ^= rng.randint(1, 255)
        assert not lay.check_ok(bytes(bad)) or bytes(bad) == raw


def test_stop_instant_is_where_simpy_stops():
    for t_end, chunk in ((30.05, None), (0.37, None), (0.73, PROGRESS_CHUNK_S), (1.27, PROGRESS_CHUNK_S),
                         (0.1 + 0.2, 0.07)):
        env = simpy.Environment()
        if chunk is None:
            env.run(until=t_end)
        else:
            t = env.now
            while t < t_end:
                t = min(t + chunk, t_end)
                if t > env.now:
                    env.run(until=t)
        assert env.now == _stop_instant(0.0, t_end, chunk)


def test_relayed_replies_are_blocks_without_events_and_the_rest_are_events(paper_path):
    m = Model(resolve(paper_path, {"flap.enabled": False}, 0.05), keep_frames="all")
    m.run()
    kinds = {(type(tx), tx.kind) for link in (m.databus, m.slipring) for tx in link.log}
    assert kinds == {(Transmission, "sample_cmd"), (Transmission, "request"), (Transmission, "reply"),
                     (Transmission, "hub_packet"), (Block, "relay")}
    relay = next(tx for tx in m.slipring.log if tx.kind == "relay")
    assert relay.done is None and relay.byte_end_s(20) == relay.last_end_s


def test_nothing_reaches_the_host_after_the_run_stops(paper_path):
    """At 9600 baud a frame takes longer than the drain: the last relayed reply is queued
    but ends after the run stops, so the host never has it, as when it parsed blocks at
    their last byte's event."""
    r = lm.run(paper_path, overrides={"uart.baud": 9600}, duration_s=0.3132, keep_frames="all")
    m = r.model
    stop = m.slipring.horizon_s
    arrived = sum(len(tx.data) for tx in m.slipring.log if tx.last_end_s < stop)
    assert m.host.accounting["received"] == arrived < m.slipring.bytes_sent
    f = r.frames
    taken = f[~f["skipped"]]
    assert taken["host_frame_s"].isna().sum() == 1
    assert (f["estimate_s"].dropna() < stop).all()


def test_pitch_attitudes_are_the_scalar_ones():
    c = FlapCoefficients(1.3, 12.0, 3.69)
    inp = RotorInputs(Constant(0.1), Chirp(0.03, 0.5, 10.0, 2.0), Zero(), Zero(),
                      Toggle(math.radians(30), 0.25, 0.02), Zero())
    rs = RotorSpeed([(0, 300.0)])
    t = np.sort(np.random.default_rng(3).uniform(0.0, 1.9, 500))
    for lookahead in (0, 64, 2048):
        a = FlapModel(c, inputs=inp, rotor_speed=rs, n_blades=3, step_s=5e-4, t_end_s=2.0, lookahead_steps=lookahead)
        b = FlapModel(c, inputs=inp, rotor_speed=rs, n_blades=3, step_s=5e-4, t_end_s=2.0, lookahead_steps=lookahead)
        for chunk in np.array_split(t, 7):
            scalar = np.array([a.pitch_attitude(x) for x in chunk])
            assert np.array_equal(scalar, b.pitch_attitudes(chunk))
        assert a.k_done == b.k_done
