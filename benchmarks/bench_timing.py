"""Benchmark: the paper's rig for 30 s of simulated time, against 1,000,000 bare SimPy timeouts.

Prints the wall time of each, the ratio, events per frame and peak memory (tracemalloc).
Run it on purpose (it is not a test):

    python benchmarks/bench_timing.py [--duration 30] [--physics]
"""

from __future__ import annotations

import argparse
import gc
import time
import tracemalloc
from pathlib import Path

import simpy

import latency_model as lm
from latency_model.results import RunResult
from latency_model.runner import Model, resolve

ROOT = Path(__file__).resolve().parents[1]


def bare_timeouts(n: int = 1_000_000) -> float:
    """Wall time of ``n`` bare SimPy timeouts in one process [s]."""
    def proc(env):
        for _ in range(n):
            yield env.timeout(1e-6)

    env = simpy.Environment()
    env.process(proc(env))
    t = time.perf_counter()
    env.run()
    return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--duration", type=float, default=30.0, help="simulated time [s]")
    ap.add_argument("--scenario", default=str(ROOT / "scenarios" / "paper_2011.toml"))
    ap.add_argument("--repeat", type=int, default=3, help="take the best of this many runs")
    args = ap.parse_args()

    scn = resolve(args.scenario, duration_s=args.duration)
    bare = min(bare_timeouts() for _ in range(args.repeat))

    best_model = best_total = float("inf")
    for _ in range(args.repeat):
        gc.collect()
        t0 = time.perf_counter()
        model = Model(scn)
        model.run()
        t1 = time.perf_counter()
        result = RunResult.from_model(model)
        t2 = time.perf_counter()
        best_model = min(best_model, t1 - t0)
        best_total = min(best_total, t2 - t0)
    events = next(model.env._eid)  # SimPy numbers every scheduled event
    frames = result.summary["frames"]

    gc.collect()
    tracemalloc.start()
    m = Model(scn)
    m.run()
    RunResult.from_model(m)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()

    print(f"scenario                  {scn.name}, {args.duration:g} s simulated, {frames} frames")
    print(f"1,000,000 bare timeouts   {bare:.3f} s")
    print(f"model run (timeline)      {best_model:.3f} s   = {best_model / bare:.2f} x bare "
          f"(target <= 0.5)")
    print(f"run + results table       {best_total:.3f} s   = {best_total / bare:.2f} x bare")
    print(f"simulated s per wall s    {args.duration / best_model:.1f}")
    print(f"events per frame          {events / max(frames, 1):.2f}")
    print(f"peak memory (tracemalloc) {peak / 2**20:.1f} MiB")
    print(lm.format_summary(result.summary).splitlines()[5])


if __name__ == "__main__":
    main()
