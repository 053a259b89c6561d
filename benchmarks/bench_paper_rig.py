"""Benchmark: the paper's rig for 30 s of simulated time, against 1,000,000 bare SimPy timeouts.

Two runs of the same scenario: the timing model alone (``flap.enabled = false``), and the
full model (timing, flap model, sensors, observer). For each it prints the wall time (best
of ``--repeat``), the ratio to the bare timeouts measured in the same run, simulated
seconds per wall second, events per frame, and peak memory (tracemalloc, and the
process's peak RSS). Run it on purpose (it is not a test):

    python benchmarks/bench_paper_rig.py [--duration 30] [--repeat 3]
"""

from __future__ import annotations

import argparse
import gc
import resource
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


def measure(scn, repeat: int):
    """Best wall times of (model run, run + results), the last model, and its result."""
    best_model = best_total = float("inf")
    for _ in range(repeat):
        gc.collect()
        t0 = time.perf_counter()
        model = Model(scn)
        model.run()
        t1 = time.perf_counter()
        result = RunResult.from_model(model)
        t2 = time.perf_counter()
        best_model = min(best_model, t1 - t0)
        best_total = min(best_total, t2 - t0)
    gc.collect()
    tracemalloc.start()
    m = Model(scn)
    m.run()
    RunResult.from_model(m)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return best_model, best_total, model, result, peak


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration", type=float, default=30.0, help="simulated time [s]")
    ap.add_argument("--scenario", default=str(ROOT / "scenarios" / "paper_2011.toml"))
    ap.add_argument("--repeat", type=int, default=3, help="take the best of this many runs")
    args = ap.parse_args()

    bare = min(bare_timeouts() for _ in range(args.repeat))
    print(f"1,000,000 bare SimPy timeouts   {bare:.3f} s")
    for label, over, target in (("timing model alone", {"flap.enabled": False}, 0.5),
                                ("full model (timing + flap + sensors + observer)", {}, 1.0)):
        scn = resolve(args.scenario, over, args.duration)
        t_model, t_total, model, result, peak = measure(scn, args.repeat)
        frames = result.summary["frames"]
        events = next(model.env._eid)  # SimPy numbers every event it schedules
        print(f"\n{label}: {scn.name}, {args.duration:g} s simulated, {frames} frames")
        print(f"  model run                   {t_model:.3f} s = {t_model / bare:.2f} x bare (target <= {target})")
        print(f"  run + results tables        {t_total:.3f} s = {t_total / bare:.2f} x bare")
        print(f"  simulated s per wall s      {args.duration / t_model:.1f}")
        print(f"  events per frame            {events / max(frames, 1):.2f}")
        print(f"  peak traced memory          {peak / 2**20:.1f} MiB")
    print(f"\npeak RSS of this process      {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB")
    print(lm.format_summary(result.summary).splitlines()[5])


if __name__ == "__main__":
    main()
