"""Sweep throughput, its speed-up with workers, the driver's memory at scale, and budget speed.

Run on purpose (tests never time anything)::

    python benchmarks/bench_sweep.py [--repeat 3] [--points 1000] [--duration 0.5] [--tree DIR]
    python benchmarks/bench_sweep.py --memory 100000 --run 2000     # the driver's memory at 1e5 points

Every sweep is the command a user runs, ``latency-model -q sweep FILE --out TMP --workers W``,
in a fresh process:

* ``shipped``: ``scenarios/sweep_baud_spr.toml`` (84 points of 1 s, timing only), 1 and 2
  workers (target >= 1.8 x with 2);
* ``lhs``: a timing-only sweep of the paper's rig, ``--points`` Latin-hypercube samples of
  baud (240-1000 kbaud) and rotor speed (250-350 rpm), ``--duration`` s per point, 1 and 2
  workers (target >= 1.85 x with 2 at 1,000 points);
* ``--memory N``: the same sweep with ``N`` points (a 10^5-point sweep runs for hours), run
  for ``--run`` of them, then the rows of the others put in its store as copies of the run
  ones (each under its own point's id), and the sweep run again: it validates all ``N``
  points, reads all ``N`` rows back and writes the ``N``-row ``results.parquet`` and
  ``results.csv``. The figure is the driver's peak RSS over both runs (``ru_maxrss``
  of the sweep's own process; its pool workers are apart), target < 500 MB;
* ``budget``: ``latency-model budget scenarios/paper_2011.toml --min-baud`` end to end
  (target < 3 s).

Runs with 1 and 2 workers alternate, ``--repeat`` pairs; the speed-up is the median of the
pairs' ratios. On a shared machine every wall time moves with the others' load; the CPU
seconds (the sweep's process and its workers) are printed beside them. The scheduler may
give one session's processes one share of the machine together (Linux autogroups), and
then a second worker gets no more CPU than the first had alone when the machine is full:
the load average at each run is printed; read speed-ups from an idle machine.

``--tree DIR`` runs another checkout's ``latency_model`` (the before-numbers of a change).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "scenarios" / "paper_2011.toml"
SHIPPED = ROOT / "scenarios" / "sweep_baud_spr.toml"

#: Runs the CLI in this process (``sys.argv[1:]``) and prints its own peak RSS [KiB] on stderr,
#: its CPU and its workers', and its own CPU before, during and after the points run (the
#: sweep's call of the engine's ``execute``): what it does before and after is serial.
DRIVER = """
import resource, sys, time
from latency_model.studies.sweep import study
from latency_model.cli import main
marks = []
execute = study.execute
def timed(*a, **k):
    marks.append(time.process_time())
    try:
        return execute(*a, **k)
    finally:
        marks.append(time.process_time())
study.execute = timed
code = main(sys.argv[1:])
me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
cpu = me.ru_utime + me.ru_stime
t0, t1 = (marks[0], marks[-1]) if marks else (cpu, cpu)  # the process's CPU [s] when its points start, end
print(f"MAXRSS_KIB {me.ru_maxrss} CPU_SELF {cpu} CPU_WORKERS {kids.ru_utime + kids.ru_stime} "
      f"CPU_PRE {t0} CPU_DURING {t1 - t0} CPU_POST {cpu - t1}", file=sys.stderr)
sys.exit(code)
"""


def _env(tree: Path) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    env.pop("PYTHONDONTWRITEBYTECODE", None)  # a user's Python keeps its compiled modules
    return env


def lhs_file(d: Path, n: int, duration_s: float) -> Path:
    """A sweep file: ``n`` Latin-hypercube samples of baud and rotor speed, timing only."""
    p = d / f"lhs_{n}.toml"
    p.write_text(f'scenario = "{PAPER}"\nseed = 1\n[set]\nduration_s = {duration_s!r}\n"flap.enabled" = false\n'
                 f'[sample]\nmethod = "lhs"\nn = {n}\nkeys = {{ "uart.baud" = {{ low = 240e3, high = 1e6 }}, '
                 f'"rotor.rpm" = {{ low = 250.0, high = 350.0 }} }}\n')
    return p


def sweep_cli(tree: Path, sweep: Path, out: Path, workers: int, *extra: str) -> tuple[float, float, int]:
    """(wall [s], CPU of the process and its workers [s], the driver's peak RSS [KiB]) of one sweep;
    the driver's own CPU and its workers' [s] in :data:`LAST_CPU`."""
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    p = subprocess.run([sys.executable, "-c", DRIVER, "-q", "sweep", str(sweep), "--out", str(out), "--workers",
                        str(workers), *extra], capture_output=True, text=True, env=_env(tree), cwd=tree)
    wall = time.perf_counter() - t
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if p.returncode != 0:
        raise SystemExit(f"sweep failed ({p.returncode}):\n{p.stderr[-3000:]}")
    tail = p.stderr.rsplit("MAXRSS_KIB", 1)[1].split()
    rss = int(tail[0])
    LAST_CPU[:] = [float(tail[i]) for i in (2, 4, 6, 8, 10)]
    return wall, r1.ru_utime + r1.ru_stime - r0.ru_utime - r0.ru_stime, rss


#: The driver's own CPU, its workers', and the driver's before, while and after its points run, of
#: the last :func:`sweep_cli` [s].
LAST_CPU: list = [0.0] * 5


def critical_path_s(cpu: list) -> float:
    """The wall time a sweep of 2 workers takes on two idle cores, from its CPU seconds
    (:data:`LAST_CPU`): the driver's serial work before and after its points, and between
    them the two workers' CPU with whatever the driver does meanwhile, shared by the two
    cores (no less than half the workers' or the driver's own) [s]."""
    _, workers, pre, during, post = cpu
    return pre + max(workers / 2, during, (workers + during) / 2) + post


def speedup(label: str, tree: Path, sweep: Path, repeat: int) -> None:
    """Paired runs with 1 and 2 workers: the wall speed-up, and the one the CPU seconds give
    for two idle cores (1 worker's CPU over the 2 workers' critical path, :func:`critical_path_s`)."""
    ratios, cpu_ratios = [], []
    for _ in range(repeat):
        walls, cpus = {}, {}
        for w in (1, 2):
            with tempfile.TemporaryDirectory() as d:
                load = os.getloadavg()[0]
                wall, cpu, _ = sweep_cli(tree, sweep, Path(d) / "out", w)
            walls[w], cpus[w] = wall, list(LAST_CPU)
            print(f"  {label:8s} {w} worker(s): {wall:7.2f} s wall, {cpu:7.2f} s CPU (driver {LAST_CPU[0]:.2f} s: "
                  f"{LAST_CPU[2]:.2f} before the points, {LAST_CPU[3]:.2f} while they run, {LAST_CPU[4]:.2f} after; "
                  f"workers {LAST_CPU[1]:.2f} s; load average {load:.1f})", flush=True)
        ratios.append(walls[1] / walls[2])
        cpu_ratios.append(sum(cpus[1][:2]) / critical_path_s(cpus[2]))
    print(f"{label:8s} speed-up with 2 workers: wall median {statistics.median(ratios):.2f} x "
          f"[pairs {', '.join(f'{r:.2f}' for r in ratios)}]; on two idle cores from the CPU seconds "
          f"{statistics.median(cpu_ratios):.2f} x [pairs {', '.join(f'{r:.2f}' for r in cpu_ratios)}]", flush=True)


def memory(tree: Path, n: int, n_run: int, duration_s: float) -> None:
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        f, out = lhs_file(d, n, duration_s), d / "out"
        wall1, _, rss1 = sweep_cli(tree, f, out, 2, "--max-points", str(n_run))
        man = json.loads((out / "manifest.json").read_text())
        done = sorted((out / "points").glob("*.json"))
        recs = [json.loads(p.read_text()) for p in done]
        have = {p.stem for p in done}
        k = 0
        for entry in man["points"]:
            if entry["id"] in have:
                continue
            rec = dict(recs[k % len(recs)], id=entry["id"], index=entry["index"], overrides=entry["overrides"])
            (out / "points" / f"{entry['id']}.json").write_text(json.dumps(rec))
            k += 1
        del man, recs
        wall2, _, rss2 = sweep_cli(tree, f, out, 2)
        rows = sum(1 for _ in open(out / "results.csv")) - 1
        size = (out / "results.parquet").stat().st_size
        shutil.rmtree(out)
    print(f"memory   {n:,} points x {duration_s:g} s: ran {n_run:,} ({wall1:.0f} s), then {rows:,} rows into "
          f"results ({wall2:.0f} s, Parquet {size / 1e6:.1f} MB); driver peak RSS {rss1 / 1024:.0f} MiB running, "
          f"{rss2 / 1024:.0f} MiB validating all and writing the tables (target < 500 MB)", flush=True)


def budget(tree: Path) -> None:
    t = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "latency_model", "budget", str(PAPER), "--min-baud", "--json"],
                       capture_output=True, text=True, env=_env(tree), cwd=tree)
    cli = time.perf_counter() - t
    assert p.returncode == 0, p.stderr
    print(f"budget --min-baud (paper rig): {cli:.2f} s end to end (target < 3 s)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--points", type=int, default=1000)
    ap.add_argument("--duration", type=float, default=0.5)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--only", nargs="*", choices=["shipped", "lhs", "budget"], default=["shipped", "lhs", "budget"])
    ap.add_argument("--memory", type=int, default=0, help="points of the memory figure (0: skip it)")
    ap.add_argument("--run", type=int, default=2000, help="points the memory figure runs")
    ap.add_argument("--tree", type=Path, default=ROOT)
    a = ap.parse_args()
    tree = a.tree.resolve()
    print(f"tree {tree}; {os.cpu_count()} CPUs; load average {os.getloadavg()[0]:.1f} at the start", flush=True)
    if a.memory:
        memory(tree, a.memory, a.run, a.duration)
        return
    with tempfile.TemporaryDirectory() as d:
        if "shipped" in a.only:
            speedup("shipped", tree, SHIPPED, a.repeat)
        if "lhs" in a.only:
            speedup(f"lhs{a.points}", tree, lhs_file(Path(d), a.points, a.duration), a.repeat)
    if "budget" in a.only:
        budget(tree)


if __name__ == "__main__":
    main()
