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

Before each pair the machine's own two-process speed-up is measured (:func:`capacity`: two
identical pure-Python loops one after the other, then side by side) and printed beside the
sweep's: on a virtual machine whose two CPUs share one core's time it is well under 2, and no
sweep can do better than it.

``--tree DIR`` runs another checkout's ``latency_model`` (the before-numbers of a change).
``--pool1`` adds to each pair a run of 1 worker on a pool of one (the code path of 2 workers;
``--workers 1`` runs its points in the process), and prints the speed-ups against it too. Each
speed-up is followed by its serial part F and its points' work W (CPU seconds): with 2 workers,
T1 / T2 = (F + W) / (F + W / 2), so 1.8 x needs F <= W / 8.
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
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "scenarios" / "paper_2011.toml"
SHIPPED = ROOT / "scenarios" / "sweep_baud_spr.toml"

#: Runs the CLI in this process as the console script does (``main()``, its arguments from
#: ``sys.argv``, so with its :func:`gc.freeze`) and prints its own peak RSS [KiB] on stderr,
#: its CPU and its workers', and its own CPU before, during and after the points run (the
#: sweep's call of the engine's ``execute``): what it does before and after is serial.
DRIVER = """
import os, resource, sys, time
from latency_model.studies.sweep import engine, study
from latency_model.cli import main
marks = []
execute = study.execute
POOL1 = os.environ.get("BENCH_SWEEP_POOL1") == "1"
def timed(*a, **k):
    marks.append(time.process_time())
    if POOL1 and k.get("workers") == 1:  # the 2 workers' code path with one worker
        pool = engine.LocalPool(a[0], kind=k.get("kind", "sweep"), limits=k["limits"], workers=1)
        k.update(workers=None, pool=pool)
    try:
        return execute(*a, **k)
    finally:
        marks.append(time.process_time())
study.execute = timed
sys.argv[0] = "latency-model"
code = main()
me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
cpu = me.ru_utime + me.ru_stime
t0, t1 = (marks[0], marks[-1]) if marks else (cpu, cpu)  # the process's CPU [s] when its points start, end
print(f"MAXRSS_KIB {me.ru_maxrss} CPU_SELF {cpu} CPU_WORKERS {kids.ru_utime + kids.ru_stime} "
      f"CPU_PRE {t0} CPU_DURING {t1 - t0} CPU_POST {cpu - t1}", file=sys.stderr)
sys.exit(code)
"""


def _env(tree: Path, pool1: bool = False) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree), "BENCH_SWEEP_POOL1": "1" if pool1 else "0"}
    env.pop("PYTHONDONTWRITEBYTECODE", None)  # a user's Python keeps its compiled modules
    return env


def lhs_file(d: Path, n: int, duration_s: float) -> Path:
    """A sweep file: ``n`` Latin-hypercube samples of baud and rotor speed, timing only."""
    p = d / f"lhs_{n}.toml"
    p.write_text(f'scenario = "{PAPER}"\nseed = 1\n[set]\nduration_s = {duration_s!r}\n"flap.enabled" = false\n'
                 f'[sample]\nmethod = "lhs"\nn = {n}\nkeys = {{ "uart.baud" = {{ low = 240e3, high = 1e6 }}, '
                 f'"rotor.rpm" = {{ low = 250.0, high = 350.0 }} }}\n')
    return p


def sweep_cli(tree: Path, sweep: Path, out: Path, workers: int, *extra: str,
              pool1: bool = False) -> tuple[float, float, int]:
    """(wall [s], CPU of the process and its workers [s], the driver's peak RSS [KiB]) of one sweep;
    the driver's own CPU and its workers' [s] in :data:`LAST_CPU`. ``pool1``: with ``workers=1``,
    its points on a pool of one worker (the code path of 2 workers), not in the process."""
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    p = subprocess.run([sys.executable, "-c", DRIVER, "-q", "sweep", str(sweep), "--out", str(out), "--workers",
                        str(workers), *extra], capture_output=True, text=True, env=_env(tree, pool1), cwd=tree)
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


def critical_path_s(cpu: list, workers: int = 2) -> float:
    """The wall time a sweep takes on two idle cores, from its CPU seconds (:data:`LAST_CPU`):
    the driver's serial work before and after its points, and between them its ``workers``
    workers' CPU with whatever the driver does meanwhile, shared by the two cores (no less
    than one worker's share or the driver's own) [s]. A sweep run in the process (1 worker,
    no pool) is all serial: its CPU seconds."""
    _, w_cpu, pre, during, post = cpu
    if not w_cpu:
        return pre + during + post
    return pre + max(w_cpu / workers, during, (w_cpu + during) / 2) + post


def _spin(n: int) -> float:
    """CPU seconds of ``n`` steps of a pure-Python loop (no memory traffic, no I/O)."""
    t = time.process_time()
    s = 0
    for i in range(n):
        s += i * i
    return time.process_time() - t


def capacity(pool, n: int = 3_000_000) -> float:
    """The machine's own two-process speed-up now: two identical pure-Python loops (``n`` steps,
    about 0.2 s each) one after the other, then side by side in the two processes of ``pool``;
    the ratio of the wall times [-]. 2 on two idle cores; on a shared virtual machine whose two
    CPUs compete for one core's time, less: no sweep's speed-up can be more than this."""
    t = time.perf_counter()
    pool.submit(_spin, n).result()
    pool.submit(_spin, n).result()
    one_by_one = time.perf_counter() - t
    t = time.perf_counter()
    list(pool.map(_spin, [n, n]))
    return one_by_one / (time.perf_counter() - t)


def speedup(label: str, tree: Path, sweep: Path, repeat: int, pool1: bool = False) -> None:
    """Paired runs with 1 and 2 workers: the wall speed-up, and the one the CPU seconds give
    for two idle cores (1 worker's critical path over the 2 workers', :func:`critical_path_s`);
    then the serial part F and the points' work W of 1 worker in the process (F the driver's CPU
    before and after its points, W while they run; 1.8 x needs F <= W / 8) and the 2 workers'
    split. ``pool1``: each pair also runs 1 worker on a pool of one (the code path of 2 workers),
    and the speed-ups against it are printed too."""
    runs = [("1", 1, False), ("2", 2, False)] + ([("1p", 1, True)] if pool1 else [])
    walls: dict = {k: [] for k, _, _ in runs}
    cpus: dict = {k: [] for k, _, _ in runs}
    caps: list = []
    with ProcessPoolExecutor(2) as pool:
        list(pool.map(int, [1, 2]))  # (both processes started)
        for _ in range(repeat):
            caps.append(capacity(pool))
            print(f"  {label:8s} the machine's two-process speed-up before this pair: {caps[-1]:.2f} x", flush=True)
            _pair(label, tree, sweep, runs, walls, cpus)
    _report(label, walls, cpus, caps, pool1)


def _pair(label, tree, sweep, runs, walls, cpus) -> None:
    """One run of each of ``runs``, their wall and CPU seconds added to ``walls`` and ``cpus``."""
    for key, w, p1 in runs:
        with tempfile.TemporaryDirectory() as d:
            load = os.getloadavg()[0]
            wall, cpu, _ = sweep_cli(tree, sweep, Path(d) / "out", w, pool1=p1)
        walls[key].append(wall)
        cpus[key].append(list(LAST_CPU))
        what = f"{w} worker(s)" + (" (a pool of 1)" if p1 else "")
        print(f"  {label:8s} {what:13s}: {wall:7.2f} s wall, {cpu:7.2f} s CPU (driver {LAST_CPU[0]:.2f} s: "
              f"{LAST_CPU[2]:.2f} before the points, {LAST_CPU[3]:.2f} while they run, {LAST_CPU[4]:.2f} after; "
              f"workers {LAST_CPU[1]:.2f} s; load average {load:.1f})", flush=True)


def _report(label, walls, cpus, caps, pool1) -> None:
    """The speed-ups of :func:`speedup`'s pairs, the machine's beside them, and F/W."""

    def ratios(one: str) -> str:
        wall = [a / b for a, b in zip(walls[one], walls["2"])]
        cp = [critical_path_s(a, 1) / critical_path_s(b, 2) for a, b in zip(cpus[one], cpus["2"])]
        shown = [", ".join(f"{r:.2f}" for r in x) for x in (wall, cp)]
        return (f"wall median {statistics.median(wall):.2f} x [pairs {shown[0]}]; on two idle cores from the CPU "
                f"seconds {statistics.median(cp):.2f} x [pairs {shown[1]}]")

    print(f"{label:8s} speed-up with 2 workers: {ratios('1')}", flush=True)
    wall = [a / b for a, b in zip(walls["1"], walls["2"])]
    print(f"{label:8s} the machine's own two-process speed-up before each pair: median {statistics.median(caps):.2f} x "
          f"[{', '.join(f'{c:.2f}' for c in caps)}]; the sweep's speed-up over it, per pair: "
          f"{', '.join(f'{w / c:.2f}' for w, c in zip(wall, caps))}", flush=True)
    if pool1:
        print(f"{label:8s} the same against 1 worker on a pool of one: {ratios('1p')}", flush=True)

    def med(key: str, i: int) -> float:
        return statistics.median(c[i] for c in cpus[key])

    f1, w1 = med("1", 2) + med("1", 4), med("1", 3)
    print(f"{label:8s} F/W (CPU medians): 1 worker F = {f1:.2f} s ({med('1', 2):.2f} before the points, "
          f"{med('1', 4):.2f} after), W = {w1:.2f} s (1.8 x needs F <= W / 8 = {w1 / 8:.2f} s); 2 workers "
          f"{med('2', 2):.2f} s before, {med('2', 4):.2f} after, workers {med('2', 1):.2f} s with the driver's "
          f"{med('2', 3):.2f} s beside them", flush=True)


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
    ap.add_argument("--pool1", action="store_true",
                    help="also run 1 worker on a pool of one (the 2 workers' code path) in each pair")
    a = ap.parse_args()
    tree = a.tree.resolve()
    print(f"tree {tree}; {os.cpu_count()} CPUs; load average {os.getloadavg()[0]:.1f} at the start", flush=True)
    if a.memory:
        memory(tree, a.memory, a.run, a.duration)
        return
    with tempfile.TemporaryDirectory() as d:
        if "shipped" in a.only:
            speedup("shipped", tree, SHIPPED, a.repeat, a.pool1)
        if "lhs" in a.only:
            speedup(f"lhs{a.points}", tree, lhs_file(Path(d), a.points, a.duration), a.repeat, a.pool1)
    if "budget" in a.only:
        budget(tree)


if __name__ == "__main__":
    main()
