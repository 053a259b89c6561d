"""Benchmark: peak memory (RSS) of the paper's rig for 30, 300 and 600 s of simulated time.

Each duration runs in a fresh subprocess, so that one run's peak does not hide the
next. For each it reports the peak RSS of the whole process (``ru_maxrss``) after the
imports, after ``Model.run`` (the simulation), after the frame and trace tables, and
after the whole :class:`RunResult` (which adds the delay analysis), then the growth per
simulated second between the shortest and the longest run. Run it on purpose (it is not
a test):

    python benchmarks/bench_memory.py [--durations 30 300 600] [--timing-only]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = r"""
import json, resource, sys, time
def peak():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # KiB -> MiB (Linux)
import latency_model as lm
from latency_model.results import RunResult, summarize
from latency_model.records import frame_columns
from latency_model.runner import Model
from latency_model.scenario import resolve
out = {"import": peak()}
scn = resolve(sys.argv[1], json.loads(sys.argv[3]), float(sys.argv[2]))
t = time.perf_counter()
m = Model(scn)
m.run()
out["run_wall_s"] = time.perf_counter() - t
out["run"] = peak()
offsets = [m.hub_adc.offsets_s] + [a.offsets_s for a in m.board_adcs]
frames = frame_columns(m.frames, offsets)
if m.observer is not None:
    from latency_model.results.physics import trace_columns
    traces = trace_columns(m, frames)
out["tables"] = peak()
del frames
traces = None
t = time.perf_counter()
RunResult.from_model(m)
out["result_wall_s"] = time.perf_counter() - t
out["result"] = peak()
print(json.dumps(out))
"""


def measure(scenario: str, duration_s: float, overrides: dict) -> dict:
    """Peak RSS [MiB] at each stage of one run, in a fresh interpreter."""
    res = subprocess.run([sys.executable, "-c", CHILD, scenario, str(duration_s), json.dumps(overrides)],
                         capture_output=True, text=True, check=True)
    return json.loads(res.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--durations", type=float, nargs="+", default=[30.0, 300.0, 600.0], help="simulated times [s]")
    ap.add_argument("--scenario", default=str(ROOT / "scenarios" / "paper_2011.toml"))
    ap.add_argument("--timing-only", action="store_true", help="flap.enabled = false")
    args = ap.parse_args()
    over = {"flap.enabled": False} if args.timing_only else {}
    print(f"peak RSS [MiB] of a fresh process, {Path(args.scenario).stem}"
          f"{' (timing only)' if args.timing_only else ' (timing + physics)'}")
    print(f"{'simulated s':>12} {'imports':>8} {'Model.run':>10} {'+ tables':>9} {'+ RunResult':>12}"
          f" {'run wall s':>11} {'result wall s':>14}")
    rows = []
    for d in args.durations:
        r = measure(args.scenario, d, over)
        rows.append((d, r))
        print(f"{d:12g} {r['import']:8.0f} {r['run']:10.0f} {r['tables']:9.0f} {r['result']:12.0f}"
              f" {r['run_wall_s']:11.1f} {r['result_wall_s']:14.1f}", flush=True)
    if len(rows) >= 2:
        (d0, a), (d1, b) = rows[0], rows[-1]
        for stage in ("run", "tables", "result"):
            print(f"growth to '{stage}': {(b[stage] - a[stage]) / (d1 - d0):.3f} MiB per simulated s")


if __name__ == "__main__":
    main()
