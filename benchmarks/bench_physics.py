"""Benchmark: the physics' own per-frame cost (sensors and observer), replayed.

One run of the paper's rig records every call the timing model makes into the sensor
model (``hub_counts`` / ``board_counts``) and the host makes into the observer
(``on_frame``). The calls are then replayed, in the same order, into a fresh model's
sensors and observer, timed on their own (no SimPy, no links), and the replayed counts
and observer rows are checked against the recorded ones. The flap model's integration,
which the sensors trigger, is included in the sensors' time. Times are the process's
CPU time (``time.process_time``), which a busy machine disturbs less than wall time.
Run it on purpose (it is not a test):

    python benchmarks/bench_physics.py [--duration 30] [--repeat 5]
"""

from __future__ import annotations

import argparse
import gc
import time
from pathlib import Path

import numpy as np

from latency_model.runner import Model
from latency_model.scenario import resolve

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "scenarios" / "paper_2011.toml"


class _Rec:
    """A stand-in frame record (``frame``, ``values``)."""

    __slots__ = ("frame", "values")

    def __init__(self, frame: int, n_nodes: int):
        self.frame = frame
        self.values = [None] * n_nodes


def record(duration_s: float):
    """The sensor and observer calls of one run, and what they returned."""
    m = Model(resolve(str(PAPER), {}, duration_s))
    sens, obs = m.sensors, m.observer
    calls, frames = [], []
    hub_counts, board_counts, on_frame = sens.hub_counts, sens.board_counts, obs.on_frame

    def rec_hub(rec, start_s, offsets_s):
        out = hub_counts(rec, start_s, offsets_s)
        calls.append((0, rec.frame, start_s, offsets_s, list(out)))
        return out

    def rec_board(index, rec, start_s, offsets_s):
        out = board_counts(index, rec, start_s, offsets_s)
        calls.append((index + 1, rec.frame, start_s, offsets_s, list(out)))
        return out

    def rec_frame(rec, hub_items, hub_timer, board_items, t_avail):
        frames.append((rec.frame, [None if v is None else np.array(v) for v in rec.values], list(hub_items),
                       hub_timer, [None if b is None else list(b) for b in board_items], t_avail))
        return on_frame(rec, hub_items, hub_timer, board_items, t_avail)

    sens.hub_counts, sens.board_counts = rec_hub, rec_board
    m.host.on_frame = rec_frame  # noqa: the host calls its on_frame attribute
    m.run()
    return calls, frames, {k: np.array(v) for k, v in obs.rec.items()}


def replay(duration_s: float, calls, frames):
    """Fresh sensors and observer fed the recorded calls: (sensor s, observer s, rows)."""
    m = Model(resolve(str(PAPER), {}, duration_s))
    sens, obs = m.sensors, m.observer
    n_nodes = 1 + len(sens.boards)
    recs, out = {}, []
    keep = out.append
    gc.collect()
    t0 = time.process_time()
    for node, frame, start_s, offsets_s, _ in calls:
        rec = recs.get(frame)
        if rec is None:
            rec = recs[frame] = _Rec(frame, n_nodes)
        if node == 0:
            keep(sens.hub_counts(rec, start_s, offsets_s))
        else:
            keep(sens.board_counts(node - 1, rec, start_s, offsets_s))
    t1 = time.process_time()
    assert all(list(c[4]) == list(o) for c, o in zip(calls, out)), "counts differ on replay"
    args = []
    for frame, values, hub_items, hub_timer, board_items, t_avail in frames:
        rec = _Rec(frame, n_nodes)
        rec.values = values
        args.append((rec, hub_items, hub_timer, board_items, t_avail))
    on_frame = obs.on_frame
    gc.collect()
    t2 = time.process_time()
    for a in args:
        on_frame(*a)
    t3 = time.process_time()
    return t1 - t0, t3 - t2, recs, obs.rec


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--repeat", type=int, default=5)
    a = ap.parse_args()
    calls, frames, rows = record(a.duration)
    ts, to = [], []
    for _ in range(a.repeat):
        s, o, recs, rows2 = replay(a.duration, calls, frames)
        ts.append(s)
        to.append(o)
    for k, v in rows.items():
        assert np.array_equal(v, rows2[k], equal_nan=True), f"observer column {k} differs on replay"
    print(f"paper_2011, {a.duration:g} s simulated: {len(calls)} sensor calls, {len(frames)} observer updates, "
          f"{a.repeat} replays")
    print(f"  sensors (incl. flap model)   best {min(ts):.4f} s  [range {min(ts):.4f}-{max(ts):.4f} s]")
    print(f"  observer                     best {min(to):.4f} s  [range {min(to):.4f}-{max(to):.4f} s]")


if __name__ == "__main__":
    main()
