"""The studies' wall time as ratios to bare SimPy timeouts measured beside them (run on purpose; tests never time).

    python benchmarks/bench_studies.py [--repeat 3] [--only loop faults budget tpp] [--tree DIR] [--against DIR]

Each study is the whole command a user runs, in a fresh process (imports included):

* ``loop``:   ``latency-model loop scenarios/paper_2011_rsf.toml --out TMP`` (target <= 8 x);
* ``tpp``:    ``latency-model loop scenarios/four_blades_tpp.toml --out TMP`` (target < 120 s);
* ``faults``: ``latency-model faults scenarios/faults_dead_outboard.toml --out TMP`` (target <= 2.5 x);
* ``budget``: ``latency-model budget scenarios/paper_2011.toml`` (target <= 1.5 x).

Each run is paired with 1,000,000 bare SimPy timeouts measured in a fresh process just
before it (the measurement of ``benchmarks/bench_paper_rig.py``); the figure is the
median of the per-run ratios, with their range, and the CPU-time ratio (the study's
children's user + system time over the bare process's). On a machine shared with other
work the wall ratios move with the load; the CPU ratios move less.

The children may write ``__pycache__`` (a user's Python keeps compiled modules; a setting
that stops it would add the compiling of every module to every start).

``--tree DIR`` runs the commands of another checkout of the project (its ``latency_model``
on ``PYTHONPATH``); ``--against DIR`` runs another checkout's alternately with it, each run
beside its own bare timeouts: the before- and after-numbers of a change, paired.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

BARE = """
import time, simpy
def proc(env):
    for _ in range(1_000_000):
        yield env.timeout(1e-6)
env = simpy.Environment()
env.process(proc(env))
t = time.perf_counter()
env.run()
print(time.perf_counter() - t)
"""

#: name -> (arguments after ``latency-model``, whether it takes --out, target, target kind)
STUDIES = {
    "loop": (["loop", "scenarios/paper_2011_rsf.toml"], True, 8.0, "ratio"),
    "faults": (["faults", "scenarios/faults_dead_outboard.toml"], True, 2.5, "ratio"),
    "budget": (["budget", "scenarios/paper_2011.toml"], False, 1.5, "ratio"),
    "tpp": (["loop", "scenarios/four_blades_tpp.toml"], True, 120.0, "seconds"),
}


def _timed(cmd: list[str], env: dict) -> tuple[float, float, str]:
    """(wall [s], children's CPU [s], stdout) of one command."""
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=env["BENCH_CWD"])
    wall = time.perf_counter() - t
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if p.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({p.returncode}):\n{p.stderr[-2000:]}")
    return wall, r1.ru_utime + r1.ru_stime - r0.ru_utime - r0.ru_stime, p.stdout


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--only", nargs="*", choices=sorted(STUDIES), default=["loop", "faults", "budget"])
    ap.add_argument("--tree", type=Path, default=ROOT, help="checkout whose latency_model runs (default: this one)")
    ap.add_argument("--against", type=Path, default=None,
                    help="another checkout, run alternately with --tree (each run beside its own bare timeouts)")
    a = ap.parse_args()
    trees = [t.resolve() for t in ([a.against] if a.against else []) + [a.tree]]
    envs = {}
    for tree in trees:
        env = {**os.environ, "PYTHONPATH": str(tree), "BENCH_CWD": str(tree)}
        # A user's Python keeps compiled modules: compiling every module on every start is not the study's cost.
        env.pop("PYTHONDONTWRITEBYTECODE", None)
        envs[tree] = env
    print(f"trees {', '.join(map(str, trees))}; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs "
          f"at the start")
    for name in a.only:
        args, out, target, kind = STUDIES[name]
        got = {t: ([], [], []) for t in trees}
        for _ in range(a.repeat):
            for tree in trees:
                env = envs[tree]
                ratios, cpu_ratios, walls = got[tree]
                bare_wall, bare_cpu, text = _timed([sys.executable, "-c", BARE], env)
                bare = float(text.strip())
                with tempfile.TemporaryDirectory() as d:
                    cmd = [sys.executable, "-m", "latency_model", "-q", *args] + (["--out", d] if out else [])
                    wall, cpu, _ = _timed(cmd, env)
                ratios.append(wall / bare)
                cpu_ratios.append(cpu / bare_cpu)
                walls.append(wall)
                print(f"  {name:7s} {tree.name:14s} {wall:7.2f} s wall, {cpu:7.2f} s CPU; bare timeouts {bare:.3f} s "
                      f"({bare_cpu:.2f} s CPU of their process): {wall / bare:.2f} x "
                      f"(load average {os.getloadavg()[0]:.1f})", flush=True)
        tgt = f"target <= {target:g} x" if kind == "ratio" else f"target < {target:g} s"
        for tree in trees:
            ratios, cpu_ratios, walls = got[tree]
            print(f"{name:7s} {tree.name:14s} median {statistics.median(ratios):.2f} x bare "
                  f"[range {min(ratios):.2f}-{max(ratios):.2f}], CPU {statistics.median(cpu_ratios):.2f} x bare CPU; "
                  f"wall median {statistics.median(walls):.1f} s ({tgt})", flush=True)
    print(f"load average {os.getloadavg()[0]:.1f} at the end")


if __name__ == "__main__":
    main()
