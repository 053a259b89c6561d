"""Snapshot what a set of runs produce, and compare two snapshots bit for bit.

For speed work that must change nothing observable: run this before a change
(``save before.pkl``), again after (``save after.pkl``), then ``compare``. Each case
records the frames table, the traces table, the summary (with the delay analysis), the
retained transmissions with their per-byte times and received bytes, the observer's
rows, the links' and the host's counters. Floats are compared bit for bit (NaN equal
to NaN). Run it on purpose (it is not a test):

    python benchmarks/snapshot_outputs.py save before.pkl [--quick]
    python benchmarks/snapshot_outputs.py compare before.pkl after.pkl
"""

from __future__ import annotations

import argparse
import math
import pickle
import sys
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
SCN = ROOT / "scenarios"
PAPER = SCN / "paper_2011.toml"
SPIN_UP = {"rotor.rpm_profile": [[0.0, 0.0], [0.3, 0.0], [1.0, 320.0]], "clock.start_locked": False}


def _dict_scenario(request_after: str) -> dict:
    boards = [{"name": f"b{i}", "mount": "blade" if i else "shaft", "blade": 1,
               "stations_in": [2.0 + j for j in range(2)], "axes": 3} for i in range(3)]
    return {"duration_s": 0.3, "seed": 7, "rotor": {"rpm": 420.0, "blades": 2},
            "clock": {"samples_per_rev": 40}, "uart": {"baud": 460800, "brg_mode": "exact"},
            "packets": {"preamble_bytes": 3, "sample_bytes": 1, "eop_bytes": 2, "command_bytes": 5},
            "timing": {"ideal": False, "request_after": request_after, "reply_timeout_byte_times": 1000.0},
            "links": {"slipring": {"baud": 115200}}, "flap": {"enabled": False}, "boards": boards}


#: (name, scenario, overrides, duration_s, keep_frames)
CASES = [
    ("paper_30s", PAPER, {}, 30.0, None),
    ("paper_timing_30s", PAPER, {"flap.enabled": False}, 30.0, None),
    ("paper_2s_all", PAPER, {}, 2.0, "all"),
    ("overrun_230400", PAPER, {"uart.baud": 230400}, 2.0, "all"),
    ("overrun_230400_timing", PAPER, {"uart.baud": 230400, "flap.enabled": False}, 2.0, None),
    ("noise", PAPER, {"sensors.noise_g": 0.01, "sensors.hall_noise_deg": 0.05}, 2.0, None),
    ("reply_timeout", PAPER, {"timing.reply_timeout_byte_times": 10}, 0.5, "all"),
    ("fifo", PAPER, {"timing.request_after": "fifo_loaded"}, 1.0, "all"),
    ("on_command", PAPER, {"adc.board_trigger": "on_command", "adc.sampling": "simultaneous"}, 1.0, None),
    ("ideal_adc_critical", PAPER, {"sensors.ideal_adc": True, "observer.gains": "critical",
                                   "observer.discretization": "zoh"}, 1.0, None),
    ("spin_up", PAPER, SPIN_UP, 1.5, "all"),
    ("spin_down_lost_pulse", PAPER, {"rotor.rpm_profile": [[0.0, 300.0], [0.5, 300.0], [0.9, 0.0]],
                             "flap.enabled": False}, 1.5, "all"),
    ("speed_up_short_revs", PAPER, {"rotor.rpm_profile": [[0.0, 300.0], [0.6, 420.0]],
                                    "flap.enabled": False}, 1.2, "all"),
    ("pitch_rate", SCN / "paper_2011_pitch_rate.toml", {}, 4.0, None),
    ("position_error", SCN / "paper_2011_position_error.toml", {}, 2.0, None),
    ("no_coriolis", SCN / "paper_2011_no_coriolis.toml", {}, 2.0, None),
    ("cut_at_end_9600_a", PAPER, {"uart.baud": 9600}, 0.3, "all"),
    ("cut_at_end_9600_b", PAPER, {"uart.baud": 9600}, 0.33, "all"),
    ("cut_at_end_9600_c", PAPER, {"uart.baud": 9600, "flap.enabled": False}, 0.37, "all"),
    ("cut_relay_9600", PAPER, {"uart.baud": 9600}, 0.3132, "all"),
    ("cut_relay_9600_timing", PAPER, {"uart.baud": 9600, "flap.enabled": False}, 0.3132, "all"),
    ("progress_chunks", PAPER, {"uart.baud": 9600, "_progress": True}, 1.27, "all"),
    ("progress_chunks_b", PAPER, {"_progress": True}, 0.73, None),
    ("dict_tx_complete", _dict_scenario("tx_complete"), {}, None, "all"),
    ("dict_fifo", _dict_scenario("fifo_loaded"), {}, None, "all"),
    # Closed loops (every cycle event by event) and faults from the shipped files.
    ("closed_loop", SCN / "paper_2011_rsf.toml", {"control.enabled": True, "control.gain": 0.5}, 3.0, None),
    ("closed_loop_inflow", SCN / "paper_2011_rsf.toml",
     {"control.enabled": True, "control.gain": 0.5, "flap.inflow": "pitt_peters"}, 3.0, None),
    ("faults_lost_rev", SCN / "faults_lost_rev.toml", {}, None, None),
    ("faults_dead_outboard", SCN / "faults_dead_outboard.toml", {}, None, None),
]
QUICK = {"paper_30s", "paper_timing_30s"}


def snapshot_case(scenario, overrides, duration_s, keep_frames) -> dict:
    import latency_model as lm
    from latency_model.results import RunResult
    from latency_model.runner import Model
    from latency_model.scenario import resolve

    overrides = dict(overrides)
    progress = [] if overrides.pop("_progress", False) else None
    scn = resolve(scenario, overrides, duration_s)
    m = Model(scn, keep_frames=keep_frames)
    if progress is None:
        m.run()
    else:
        m.run(lambda t, t_end: progress.append((t, t_end)))
    r = RunResult.from_model(m)
    txs = []
    for link in (m.databus, m.slipring):
        for tx in link.log:
            txs.append((link.name, tx.talker, tx.kind, tx.peer, getattr(tx.tag, "frame", -1), tx.data,
                        tx.received_data(), tx.ready_s, tx.spacing_s, tx.first_start_s, tx.last_end_s,
                        tx.corrupted, tx.byte_starts_s().tolist()))
    obs = None
    if m.observer is not None:
        obs = {k: np.array(v, copy=True) for k, v in m.observer.rec.items()}
        obs["samples"] = np.array(m.observer.samples, copy=True)
    counters = {
        "databus": (m.databus.bytes_sent, m.databus.blocks_sent, m.databus.bytes_in_window,
                    m.databus.collision_count, list(m.databus.collisions)),
        "slipring": (m.slipring.bytes_sent, m.slipring.blocks_sent, m.slipring.bytes_in_window),
        "host": (m.host.accounting, m.host.bad_packets, m.host.frames_complete, m.host.frames_incomplete),
        "hub": (m.hub.overruns, m.hub.timeouts),
        "clock": (m.clock.triggers, m.clock.short_revs, m.clock.lost_edges),
        "boards": [b.replies for b in m.boards],
        "retained": m.retained_frames,
        "edges": list(m.rev.edges_s),
        "progress": progress,
        "now": m.env.now,
    }
    text = lm.format_summary(r.summary)
    return {"frames": r.frames.copy(), "traces": None if r.traces is None else r.traces.copy(),
            "summary": r.summary.as_dict() if hasattr(r.summary, "as_dict") else r.summary, "text": text, "transmissions": r.transmissions(), "txs": txs,
            "observer": obs, "counters": counters}


def same(a, b, path="") -> list[str]:
    """Differences between two snapshot values (floats bit for bit, NaN == NaN)."""
    if isinstance(a, float) and isinstance(b, float):  # a numpy float64 scalar is a float too
        a, b = float(a), float(b)
    if type(a) is not type(b):
        return [f"{path}: type {type(a).__name__} != {type(b).__name__}"]
    if isinstance(a, pd.DataFrame):
        if list(a.columns) != list(b.columns):
            return [f"{path}: columns differ: {set(a.columns) ^ set(b.columns)}"]
        if len(a) != len(b):
            return [f"{path}: {len(a)} rows != {len(b)}"]
        out = []
        for c in a.columns:
            out += same(a[c].to_numpy(), b[c].to_numpy(), f"{path}.{c}")
        return out
    if isinstance(a, np.ndarray):
        if a.dtype != b.dtype or a.shape != b.shape:
            return [f"{path}: {a.dtype}{a.shape} != {b.dtype}{b.shape}"]
        if a.dtype.kind == "f":
            eq = (a.view(np.uint64 if a.itemsize == 8 else np.uint32) ==
                  b.view(np.uint64 if b.itemsize == 8 else np.uint32)) | (np.isnan(a) & np.isnan(b))
        elif a.dtype.kind == "O":
            eq = np.array([not same(x, y) for x, y in zip(a.ravel(), b.ravel())], dtype=bool)
        else:
            eq = a == b
        if not np.all(eq):
            i = int(np.argmin(eq.ravel()))
            return [f"{path}: {int((~eq).sum())} elements differ, first at {i}: {a.ravel()[i]!r} != {b.ravel()[i]!r}"]
        return []
    if isinstance(a, dict):
        if list(a) != list(b):
            return [f"{path}: keys differ: {set(a) ^ set(b)} (or order)"]
        return [d for k in a for d in same(a[k], b[k], f"{path}.{k}")]
    if isinstance(a, (list, tuple)):
        if len(a) != len(b):
            return [f"{path}: length {len(a)} != {len(b)}"]
        return [d for i, (x, y) in enumerate(zip(a, b)) for d in same(x, y, f"{path}[{i}]")]
    if isinstance(a, float):
        if (math.isnan(a) and math.isnan(b)) or np.float64(a).view(np.uint64) == np.float64(b).view(np.uint64):
            return []
        return [f"{path}: {a!r} != {b!r}"]
    if a != b:
        return [f"{path}: {a!r} != {b!r}"]
    return []


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("save")
    s.add_argument("path")
    s.add_argument("--quick", action="store_true", help="only the 30 s paper runs")
    s.add_argument("--only", nargs="*", help="case names")
    c = sub.add_parser("compare")
    c.add_argument("a")
    c.add_argument("b")
    args = ap.parse_args()
    if args.cmd == "save":
        out = {}
        for name, scenario, over, dur, keep in CASES:
            if args.quick and name not in QUICK or args.only and name not in args.only:
                continue
            print(f"  {name}", flush=True)
            out[name] = snapshot_case(scenario, over, dur, keep)
        Path(args.path).write_bytes(pickle.dumps(out))
        return
    a = pickle.loads(Path(args.a).read_bytes())
    b = pickle.loads(Path(args.b).read_bytes())
    bad = 0
    for name in sorted(set(a) ^ set(b)):
        print(f"{name:24s} only in {'the first' if name in a else 'the second'} snapshot: not compared")
    for name in a:
        if name not in b:
            continue
        diffs = same(a[name], b[name], name)
        print(f"{name:24s} {'identical' if not diffs else f'{len(diffs)} DIFFERENCES'}")
        for d in diffs[:10]:
            print("   ", d)
        bad += bool(diffs)
    sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()
