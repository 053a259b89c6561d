"""Benchmark: the paper's rig for 30 s of simulated time, against 1,000,000 bare SimPy timeouts.

Prints each speed figure of the paper's rig as a ratio to the bare
timeouts measured in the same process (the machine's speed cancels out; on a shared
machine, repeat and read the range):

* timing alone: ``Model.run`` with ``flap.enabled = false`` (target <= 0.5);
* simulation alone: ``Model.run`` of the full model: timing, flap model, sensors,
  observer (target <= 1.0);
* simulation + all analysis: ``Model.run`` then ``RunResult.from_model`` (tables,
  summary, delay fits) (target <= 1.5);
* the whole ``latency-model run scenarios/paper_2011.toml`` process, from a subprocess,
  against the bare timeouts measured just before it (target <= 2.5).
* the delay analysis (fits, decomposition, LOES, Padé, plant identification) over the
  same run's simulation time (target <= 0.25), and ``RunResult.from_model`` (tables,
  summaries and the delay analysis) over it.

Each figure is the best of ``--repeat`` runs over the best of the bare timeouts (on a
busy machine both minima are the least disturbed runs), with the range and median of each
run's ratio to the bare timeouts measured just before it. On a shared virtual machine
whose speed drifts over seconds (the bare timeouts alone can range over 2x in a day)
the best-over-best pairs runs from different periods; the per-run ratios compare runs
seconds apart, and their median is the steadier figure. The CPU-time ratios of the same
runs are printed too.
Events per frame come from one more run whose environment counts the events it
processes (kept out of the timed runs). Peak memory (RSS at 30, 300, 600 s) is
``benchmarks/bench_memory.py``. Run it on purpose (it is not a test):

    python benchmarks/bench_paper_rig.py [--duration 30] [--repeat 3] [--no-process]
"""

from __future__ import annotations

import argparse
import gc
import resource
import subprocess
import sys
import time
from pathlib import Path

import latency_model as lm
from latency_model.results import RunResult
from latency_model.results.run import delay_analysis
from latency_model.runner import Model
from latency_model.scenario import resolve

from bench_figures import bare_timeouts as _bare_timeouts  # this folder: the script's own directory is on the path

ROOT = Path(__file__).resolve().parents[1]


#: CPU seconds of the figures, beside their wall seconds (the same runs): on a shared
#: virtual machine the wall time includes time the machine gave to others (steal, a
#: host's other guests), the CPU time of this process does not.
CPU: dict[str, list] = {}


def bare_timeouts() -> float:
    """Wall time of 10**6 bare SimPy timeouts in one process [s] (CPU time in :data:`CPU`);
    the timing itself is :func:`bench_figures.bare_timeouts`."""
    wall, cpu = _bare_timeouts()
    CPU.setdefault("bare", []).append(cpu)
    return wall


def count_events(scn) -> tuple[int, int]:
    """(events processed, triggers) of one run, counted by wrapping the environment's
    ``step`` (public API: ``Environment.run`` calls ``self.step()``)."""
    m = Model(scn)
    env = m.env
    n = 0
    step = env.step

    def counting_step():
        nonlocal n
        n += 1
        step()

    env.step = counting_step
    m.run()
    return n, m.frames.n


def timed(fn, key: str | None = None) -> float:
    gc.collect()
    c = time.process_time()
    t = time.perf_counter()
    fn()
    if key is not None:
        CPU.setdefault(key, []).append(time.process_time() - c)
    return time.perf_counter() - t


def whole_process(scenario: str, duration_s: float) -> float:
    """Wall time of ``latency-model run <scenario> --duration <d>`` in a fresh process, as a
    user runs it (text summary to stdout, no files) [s]."""
    exe = Path(sys.executable).with_name("latency-model")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "latency_model"]
    cmd += ["run", scenario, "--duration", repr(duration_s)]
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True, cwd=ROOT)
    wall = time.perf_counter() - t
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    CPU.setdefault("process", []).append(r1.ru_utime + r1.ru_stime - r0.ru_utime - r0.ru_stime)
    return wall


def figure(label: str, ratios: list[float], seconds: list[float], bare_best_s: float, target: float | None) -> None:
    """Best wall time over best bare time (both the least disturbed on a shared machine),
    and the range of the ratios of each run to the bare timeouts just before it."""
    best = min(seconds)
    tgt = f"(target <= {target})" if target is not None else ""
    med = sorted(ratios)[len(ratios) // 2]
    print(f"  {label:38s} {best:7.3f} s = {best / bare_best_s:.2f} x bare"
          f"  [per-run ratios {min(ratios):.2f}-{max(ratios):.2f}, median {med:.2f}] {tgt}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration", type=float, default=30.0, help="simulated time [s]")
    ap.add_argument("--scenario", default=str(ROOT / "scenarios" / "paper_2011.toml"))
    ap.add_argument("--repeat", type=int, default=3, help="runs per figure (best and range shown)")
    ap.add_argument("--no-process", action="store_true", help="skip the whole-process figure")
    args = ap.parse_args()

    timing = resolve(args.scenario, {"flap.enabled": False}, args.duration)
    full = resolve(args.scenario, {}, args.duration)
    rows = {k: ([], []) for k in ("timing", "sim", "analysis", "process")}
    shares = {"result": [], "delay": []}  # analysis time over the same run's simulation time
    bares = []
    result = None
    for _ in range(args.repeat):
        # Each figure against the bare timeouts measured just before it.
        for key, fn in (("timing", lambda: Model(timing).run()), ("sim", None), ("analysis", None)):
            bare = bare_timeouts()
            bares.append(bare)
            if key == "sim":
                t = timed(lambda: Model(full).run(), "sim")
            elif key == "analysis":
                def run_and_analyse():
                    nonlocal result
                    t0 = time.perf_counter()
                    m = Model(full)
                    m.run()
                    t1 = time.perf_counter()
                    result = RunResult.from_model(m)
                    shares["result"].append((time.perf_counter() - t1) / (t1 - t0))
                    shares["sim_s"] = t1 - t0
                t = timed(run_and_analyse, "analysis")
                # The delay analysis alone (fits, decomposition, LOES, Padé, plant
                # identification), once more on the finished run, with the BLAS
                # thread limit RunResult uses.
                from threadpoolctl import threadpool_limits
                with threadpool_limits(limits=1, user_api="blas"):
                    ta = timed(lambda: delay_analysis(result, full))
                shares["delay"].append(ta / shares["sim_s"])
            else:
                t = timed(fn, "timing")
            rows[key][0].append(t / bare)
            rows[key][1].append(t)
        if not args.no_process:
            bare = bare_timeouts()
            t = whole_process(args.scenario, args.duration)
            rows["process"][0].append(t / bare)
            rows["process"][1].append(t)

    print(f"{Path(args.scenario).stem}, {args.duration:g} s simulated, {args.repeat} runs per figure")
    print(f"  1,000,000 bare SimPy timeouts        {min(bares):7.3f} s  [range {min(bares):.3f}-{max(bares):.3f} s]")
    bare = min(bares)
    figure("timing alone (Model.run)", *rows["timing"], bare, 0.5)
    figure("simulation alone (full model)", *rows["sim"], bare, 1.0)
    figure("simulation + all analysis", *rows["analysis"], bare, 1.5)
    if not args.no_process:
        figure("whole `latency-model run` process", *rows["process"], bare, 2.5)
    cb = min(CPU["bare"])
    cpu = ", ".join(f"{k} {min(CPU[k]) / cb:.2f}" for k in ("timing", "sim", "analysis", "process") if k in CPU)
    print(f"  the same, CPU time over CPU time       {cpu} x bare (bare {cb:.3f} s CPU)")
    print(f"  delay analysis / simulation            {min(shares['delay']):.2f}  [range {min(shares['delay']):.2f}-"
          f"{max(shares['delay']):.2f}] (target <= 0.25; fits, decomposition, LOES, Pade, plant identification)")
    print(f"  RunResult.from_model / simulation      {min(shares['result']):.2f}  [range {min(shares['result']):.2f}-"
          f"{max(shares['result']):.2f}] (tables, summaries and the delay analysis)")
    for label, scn in (("timing alone", timing), ("full model", full)):
        events, triggers = count_events(scn)
        print(f"  events per trigger, {label:18s} {events / max(triggers, 1):.2f} ({events} events, {triggers} triggers)")
    print(f"  peak RSS of this process             {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB"
          " (per duration: benchmarks/bench_memory.py)")
    print("  " + lm.format_summary(result.summary).splitlines()[5].strip())


if __name__ == "__main__":
    main()
