"""The one-event replay of clean sample cycles gives the full path's timeline exactly.

Property: over random rigs and fault lists, a run with the replay and one with every
cycle on the full path (``Model(..., replay=False)``) have bit-identical frames, link,
host, hub, board and clock counters, retained blocks and observer rows.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from latency_model.components.replay import _exact
from latency_model.records import FrameColumns, Retention
from latency_model.results import RunResult
from latency_model.runner import Model
from latency_model.scenario import ScenarioError, from_dict, resolve


def _state(m: Model) -> dict:
    """Everything a run leaves that the replay could change."""
    frames = RunResult.from_model(m).frames
    txs = [(lk.name, tx.talker, tx.kind, tx.peer, tx.tag.frame if tx.tag is not None else -1, tx.data,
            tx.received_data(), tx.ready_s, tx.spacing_s, tx.first_start_s, tx.last_end_s, tx.corrupted)
           for lk in (*m.buses.values(), m.slipring) for tx in lk.log]
    links = [(lk.bytes_sent, lk.blocks_sent, lk.bytes_in_window, lk.corrupted_bytes, lk.late_bytes,
              lk.late_flagged, len(lk.late_blocks), dict(lk.fault_counts))
             for lk in (*m.buses.values(), m.slipring)]
    buses = [(b.delivered_bytes, b.collision_count, list(b.collisions), b.last_end_s, b.last_talker)
             for b in m.buses.values()]
    obs = None
    if m.observer is not None:
        obs = {k: np.array(v, copy=True) for k, v in m.observer.rec.items()}
    return {"frames": {c: np.asarray(frames[c]) for c in frames.columns}, "txs": txs, "links": links,
            "buses": buses, "host": (m.host.accounting, m.host.bad_packets, m.host.frames_complete,
                                     m.host.frames_incomplete, m.host.frames_dropped_stale),
            "hub": (m.hub.overruns, m.hub.timeouts, m.hub.dropped_bytes, m.hub.max_backlog_bytes),
            "boards": [b.replies for b in m.boards],
            "clock": (m.clock.triggers, m.clock.short_revs, m.clock.lost_edges),
            "retained": m.retained_frames, "edges": list(m.rev.fired_s), "now": m.env.now, "obs": obs}


def _same(a, b, path="") -> list[str]:
    """Differences between two states (floats bit for bit, NaN equal to NaN)."""
    if isinstance(a, dict):
        if set(a) != set(b):
            return [f"{path}: keys {sorted(set(a) ^ set(b))}"]
        return [d for k in a for d in _same(a[k], b[k], f"{path}.{k}")]
    if isinstance(a, (list, tuple)):
        if len(a) != len(b):
            return [f"{path}: length {len(a)} != {len(b)}"]
        return [d for k, (x, y) in enumerate(zip(a, b)) for d in _same(x, y, f"{path}[{k}]")]
    if isinstance(a, np.ndarray):
        ok = a.shape == b.shape and a.dtype == b.dtype and (
            np.array_equal(a.view(np.uint8), b.view(np.uint8)) if a.dtype.kind == "f" else np.array_equal(a, b))
        return [] if ok else [f"{path}: arrays differ"]
    if isinstance(a, float) and isinstance(b, float) and a != a and b != b:
        return []
    return [] if (type(a) is type(b) and a == b) else [f"{path}: {a!r} != {b!r}"]


def _both(scn, keep_frames=None) -> tuple[Model, dict, dict]:
    fast, full = Model(scn, keep_frames=keep_frames), Model(scn, keep_frames=keep_frames, replay=False)
    fast.run()
    full.run()
    assert full.replay is None
    return fast, _state(fast), _state(full)


def test_paper_rig_replays_nearly_every_cycle_and_matches_the_full_path():
    scn = resolve("scenarios/paper_2011.toml", {"flap.enabled": False}, 1.0)
    fast, a, b = _both(scn)
    n = fast.frames.n
    # Frames 0-7 are retained (full path); a cycle the host's watchdog or a rev edge
    # falls in takes it too; the rest are replayed.
    assert fast.replay is not None and 0.9 * n < fast.replay.replayed < n
    assert _same(a, b) == []


def test_physics_run_with_faults_matches_the_full_path():
    faults = [{"kind": "board_dead", "target": "outboard", "start_s": 0.2, "duration_s": 0.05},
              {"kind": "sensor_noise", "target": "inboard", "start_s": 0.1, "value": 0.05},
              {"kind": "rev_jitter", "target": "rev", "start_s": 0.3, "duration_s": 0.1, "value": 1e-4},
              {"kind": "host_overload", "target": "host", "start_s": 0.45, "duration_s": 0.05, "value": 0.01}]
    scn = resolve("scenarios/paper_2011.toml", {"faults": faults}, 0.7)
    fast, a, b = _both(scn)
    assert fast.replay.replayed > 50
    assert _same(a, b) == []


def test_a_closed_loop_run_takes_every_cycle_event_by_event():
    """With the loop closed the pitch is committed only up to the present: a replayed cycle, reading
    its sensors at the trigger, would have the flap model integrate in other segments than the full
    path (the same state to rounding, not bit for bit), so the model does not replay."""
    scn = resolve("scenarios/paper_2011_rsf.toml", {"control.enabled": True, "control.gain": 0.5}, 0.5)
    fast, full = Model(scn), Model(scn, replay=False)
    fast.run()
    full.run()
    assert fast.replay is None
    assert _same(_state(fast), _state(full)) == []
    assert _same(*(np.array(m.flap.beta[:m.flap.k_done + 1]) for m in (fast, full))) == []
    assert fast.observer.log.n > 100  # frames went through the observer


def _counting(model: Model) -> list:
    """``model``'s SimPy events, counted as they are scheduled."""
    n, schedule = [0], model.env.schedule

    def counted(*args, **kwargs):
        n[0] += 1
        return schedule(*args, **kwargs)
    model.env.schedule = counted
    return n


def test_a_frame_nothing_times_is_taken_at_its_trigger_without_an_event():
    """When nothing the host calls reads the present (an observer without listeners), a
    replayed cycle's frame is taken at its trigger: one event fewer per replayed cycle, the
    same run. A listener attached (it hears each estimate at its instant), the frame is
    taken at the cycle's last instant, by an event."""
    scn = resolve("scenarios/paper_2011.toml", {}, 0.5)
    early, timed, heard = Model(scn), Model(scn), Model(scn)
    timed.replay.timeless = lambda: False
    heard.observer.listeners.append(lambda *estimate: None)
    counts = [_counting(m) for m in (early, timed, heard)]
    for m in (early, timed, heard):
        m.run()
    assert early.replay.replayed == timed.replay.replayed == heard.replay.replayed > 100
    assert counts[1][0] - counts[0][0] == early.replay.replayed and counts[2][0] == counts[1][0]
    assert _same(_state(early), _state(timed)) == [] and _same(_state(heard), _state(timed)) == []


def test_a_callback_given_to_the_model_takes_each_frame_at_the_cycle_s_last_instant():
    """An ``on_frame`` given to :class:`Model` may read the present: it is called when the full
    path's host takes the frame (the cycle's last instant), not at the trigger."""
    scn = resolve("scenarios/paper_2011.toml", {"flap.enabled": False}, 0.3)
    seen, models = [], []
    for replay in (True, False):
        got = []
        m = Model(scn, on_frame=lambda rec, hub, timer, items, t_s: got.append((rec.frame, m.env.now, t_s)),
                  replay=replay)
        m.run()
        seen.append(got)
        models.append(m)
    assert models[0].replay.replayed > 50 and models[1].replay is None and len(seen[1]) > 50
    assert seen[0] == seen[1]


@pytest.mark.parametrize("flap", [True, False])
def test_a_frame_the_host_does_not_take_whole_goes_to_it_packet_by_packet(flap, monkeypatch):
    """The replay hands a clean frame to the host by its size (``take_whole``); if the host
    declines it, the frame's stand-in packets go through ``take_packets``: the same run."""
    scn = resolve("scenarios/paper_2011.toml", {"flap.enabled": flap}, 0.4)
    fast, a, b = _both(scn)
    declined = Model(scn)
    monkeypatch.setattr(declined.host, "take_whole", lambda *args: False)
    declined.run()
    assert declined.replay.replayed == fast.replay.replayed > 100
    assert _same(_state(declined), a) == [] and _same(a, b) == []


def test_retained_frames_keep_their_blocks():
    scn = resolve("scenarios/paper_2011.toml", {"flap.enabled": False}, 0.3)
    fast, a, b = _both(scn, keep_frames={3, 40, 41})
    assert 40 in fast.retained_frames and fast.replay.replayed > 0
    assert _same(a, b) == []


_FAULTS = {
    "board_dead": lambda d, b: {"target": b},
    "board_late": lambda d, b: {"target": b, "delay_s": d(st.sampled_from([1e-5, 2e-4, 5e-3]))},
    "board_reset": lambda d, b: {"target": b, "duration_s": d(st.sampled_from([1e-4, 0.01]))},
    "board_intermittent": lambda d, b: {"target": b, "rate": 0.3},
    "board_corrupt": lambda d, b: {"target": b, "rate": 0.01},
    "link_ber": lambda d, b: {"target": d(st.sampled_from(["databus", "slipring"])), "rate": 1e-3},
    "link_drop": lambda d, b: {"target": d(st.sampled_from(["databus", "slipring"])), "rate": 0.02},
    "link_insert": lambda d, b: {"target": "slipring", "rate": 0.02},
    "baud_mismatch": lambda d, b: {"target": "slipring", "value": 0.06},
    "rev_lost": lambda d, b: {"target": "rev"},
    "rev_spurious": lambda d, b: {"target": "rev", "rate": 30.0},
    "rev_doubled": lambda d, b: {"target": "rev", "delay_s": 1e-3},
    "rev_jitter": lambda d, b: {"target": "rev", "value": 2e-4},
    "rpm_step": lambda d, b: {"target": "rotor", "value": 360.0},
    "host_overload": lambda d, b: {"target": "host", "value": d(st.sampled_from([1e-3, 0.02]))},
    "sensor_stuck": lambda d, b: {"target": b},
}


@st.composite
def rigs(draw):
    """A timing rig (random boards, bauds, rotor, clock, policies) with a few faults."""
    n_boards = draw(st.integers(1, 3))
    boards = [{"name": f"b{k}", "mount": "shaft" if k == 0 else "blade", "stations_in": [2.0, 3.0 + k]}
              for k in range(n_boards)]
    d = {"duration_s": draw(st.sampled_from([0.2, 0.31, 0.4])), "seed": draw(st.integers(0, 99)),
         "flap": {"enabled": False}, "boards": boards,
         "rotor": {"rpm": draw(st.sampled_from([180.0, 300.0, 420.0]))},
         "clock": {"samples_per_rev": draw(st.sampled_from([16, 32, 64]))},
         "uart": {"baud": draw(st.sampled_from([115200, 256000, 460800, 921600]))},
         "links": {"slipring": {"baud": draw(st.sampled_from([115200, 921600, 921600]))}},
         "hub": {"relay": draw(st.sampled_from(["byte", "packet"]))},
         "adc": {"board_trigger": draw(st.sampled_from(["simultaneous", "on_command"]))},
         "packets": {"eop_bytes": draw(st.sampled_from([1, 4])), "sequence": draw(st.booleans())},
         "timing": {"reply_timeout_byte_times": draw(st.sampled_from([10.0, 1000.0, 1000.0])),
                    "ideal": draw(st.booleans())}}
    faults = []
    for kind in draw(st.lists(st.sampled_from(sorted(_FAULTS)), max_size=2, unique=True)):
        f = {"kind": kind, "start_s": draw(st.sampled_from([0.0, 0.03, 0.07]))}
        f.update(_FAULTS[kind](draw, f"b{draw(st.integers(0, n_boards - 1))}"))
        if "duration_s" not in f and draw(st.integers(0, 3)):
            f["duration_s"] = draw(st.sampled_from([0.005, 0.01, 0.04]))
        faults.append(f)
    d["faults"] = faults
    return d


@pytest.mark.slow
@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(rigs())
def test_replay_and_full_path_give_identical_timelines(d):
    try:
        scn = from_dict(d)
    except ScenarioError:
        return  # a combination the scenario refuses (none is drawn on purpose)
    fast, a, b = _both(scn)
    event("replayed" if fast.replay is not None and fast.replay.replayed else "full path only")
    assert _same(a, b) == []


def test_pinned_frames_are_the_chosen_ones():
    cols = FrameColumns(["hub", "b"], 16)
    assert [f for f in range(12) if Retention(cols).pinned(f)] == list(range(8))
    assert all(Retention(cols, "all").pinned(f) for f in range(12))
    assert [f for f in range(12) if Retention(cols, {3, 9}).pinned(f)] == [3, 9]


def test_exact_counts_are_ints_in_the_field_s_range():
    """What a packet field gives back unchanged: ints in its range; a source that vouches
    for ints (``int_counts``) has only the range checked."""
    assert _exact([0, 5, 4095], 0, 4095) and _exact([0, 5, 4095], 0, 4095, True)
    assert not _exact([0, 5, 4096], 0, 4095, True) and not _exact([-1, 5], 0, 4095, True)
    assert not _exact([0, 5.0], 0, 4095) and not _exact([0, True], 0, 4095) and not _exact([], 0, 4095, True)
