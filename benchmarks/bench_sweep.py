"""Sweep throughput and budget speed (run on purpose; tests never time anything).

    python benchmarks/bench_sweep.py [--points 1000] [--duration 0.5]

* a timing-only sweep of the paper's rig, ``--points`` Latin-hypercube samples of baud
  (240-1000 kbaud) and rotor speed (250-350 rpm), ``--duration`` s simulated per point,
  through the sweep engine into a fresh directory, with 1 and with 2 local workers:
  points per second, the speed-up, and the whole sweep's wall time (targets: >= 1.8 x with
  2 workers, the sweep under 2 min);
* ``latency-model budget scenarios/paper_2011.toml --min-baud`` end to end (a fresh
  process, imports included; target < 3 s), and the search alone in this process.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "scenarios" / "paper_2011.toml"


def sweep_once(n_points: int, duration_s: float, workers: int) -> float:
    from latency_model.scenario import read_mapping
    from latency_model.studies import sweep

    base = read_mapping(PAPER)
    base["flap"] = {"enabled": False}
    base["duration_s"] = duration_s
    varied = sweep.sampled({"uart.baud": {"low": 240e3, "high": 1e6}, "rotor.rpm": {"low": 250.0, "high": 350.0}},
                           n_points, "lhs", seed=1)
    points = sweep.make_points(base, varied, seeds="derived", sweep_seed=1)
    with tempfile.TemporaryDirectory() as d:
        t = time.perf_counter()
        df, new, _ = sweep.run_sweep(base, points, Path(d) / "out", workers=workers)
        wall = time.perf_counter() - t
    assert new == n_points == len(df)
    return wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=1000)
    ap.add_argument("--duration", type=float, default=0.5)
    a = ap.parse_args()
    walls = {}
    for w in (1, 2):
        walls[w] = sweep_once(a.points, a.duration, w)
        print(f"sweep  {a.points} points x {a.duration:g} s simulated, {w} worker(s): {walls[w]:6.1f} s wall, "
              f"{a.points / walls[w]:6.1f} points/s", flush=True)
    print(f"speed-up with 2 workers: {walls[1] / walls[2]:.2f} x (target >= 1.8 x); "
          f"sweep on 2 workers {walls[2]:.1f} s (target < 120 s)")
    t = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "latency_model", "budget", str(PAPER), "--min-baud", "--json"],
                       capture_output=True, text=True)
    cli = time.perf_counter() - t
    assert p.returncode == 0, p.stderr
    from latency_model.scenario import read_mapping
    from latency_model.studies.budget.search import budget

    t = time.perf_counter()
    rep = budget(read_mapping(PAPER), ["min_baud", "min_achievable_baud"])
    search = time.perf_counter() - t
    print(f"budget --min-baud (paper rig): {cli:.2f} s end to end (target < 3 s), search {search:.2f} s in-process "
          f"({rep.probes} probes); min baud {rep.limits['min_baud'].value:.1f}, min achievable "
          f"{rep.limits['min_achievable_baud'].value:.1f}")


if __name__ == "__main__":
    main()
