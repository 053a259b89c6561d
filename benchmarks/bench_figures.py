"""Benchmark: every figure a user waits for, as ratios to 1,000,000 bare SimPy timeouts measured beside it.

Each figure is one command (a fresh process, timed from outside, as a user runs it) or
one in-process step (the simulation of the paper's 30 s rig), and each run of it is paired
with a run of 10**6 bare SimPy timeouts just before it; the figure is the median of those
per-run ratios. The machine's speed cancels out of each ratio; on a shared, loaded machine
the median of paired ratios is the steady figure (the range is printed beside it).

Rows (``--rows`` picks some; ``tpp_loop`` is long and runs only when named or with ``--all``):

========== =====================================================================================
run        ``latency-model run scenarios/paper_2011.toml`` (the whole process, text to stdout)
run_out    the same with ``--out DIR`` (tables, summaries, figures)
sim        ``Model.run`` of the paper's rig, in process (timing, flap model, sensors, observer)
timing     ``Model.run`` with ``flap.enabled = false`` (the timing model alone), in process
loop       ``latency-model loop scenarios/paper_2011_rsf.toml --out DIR``
tpp_loop   ``latency-model loop scenarios/four_blades_tpp.toml --out DIR``
faults     ``latency-model faults scenarios/faults_dead_outboard.toml --out DIR``
budget     ``latency-model budget scenarios/paper_2011.toml``
sweep_1w   ``latency-model -q sweep scenarios/sweep_baud_spr.toml --workers 1 --out DIR`` (84 points)
sweep_2w   the same with ``--workers 2``; the table's last line is the speed-up, the median of the
           per-repeat ratios of the two wall times (target >= 1.8 x)
========== =====================================================================================

``--root DIR`` benchmarks another checkout of the code (its ``latency_model`` first on the
path, its scenarios), so that before and after come from the same benchmark::

    python benchmarks/bench_figures.py --repeat 3 --json after.json
    python benchmarks/bench_figures.py --root /path/to/old/checkout --json before.json
    python benchmarks/bench_figures.py --table before.json after.json   # the Markdown table only
    python benchmarks/bench_figures.py --compare /path/to/old/checkout  # both, runs alternating

Every command runs with a bytecode cache of the checkout compiled before anything is timed,
as an installed package has (``PYTHONPYCACHEPREFIX``, a temporary directory).

The Markdown table (printed at the end) is the one in ``docs/performance.md`` and the
README: ``--update README.md docs/performance.md`` also writes it into each file, between
the lines ``<!-- bench_figures table -->`` and ``<!-- /bench_figures table -->``, with the
command, the date and the machine's load under it. Run it on purpose (it is not a test).
"""

from __future__ import annotations

import argparse
import atexit
import functools
import gc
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

import simpy

ROOT = Path(__file__).resolve().parents[1]

#: Row name -> (label, target ratio or None, the command's arguments after ``latency-model``,
#: or an in-process snippet printing "wall cpu"). ``{out}`` is a fresh empty directory.
ROWS = {
    "run": ("`run` (whole process)", 1.0, ["run", "scenarios/paper_2011.toml"]),
    "run_out": ("`run --out` (whole process)", 2.0, ["run", "scenarios/paper_2011.toml", "--out", "{out}"]),
    "sim": ("simulation (`Model.run`)", 0.5, "sim"),
    "timing": ("timing alone (`Model.run`, no flap model)", 0.25, "timing"),
    "loop": ("`loop` paper_2011_rsf", 8.0, ["loop", "scenarios/paper_2011_rsf.toml", "--out", "{out}"]),
    "tpp_loop": ("`loop` four_blades_tpp", None, ["loop", "scenarios/four_blades_tpp.toml", "--out", "{out}"]),
    "faults": ("`faults` faults_dead_outboard", 2.5, ["faults", "scenarios/faults_dead_outboard.toml",
                                                       "--out", "{out}"]),
    "budget": ("`budget` paper_2011", 1.5, ["budget", "scenarios/paper_2011.toml"]),
    "sweep_1w": ("`sweep` sweep_baud_spr, 1 worker", None, ["-q", "sweep", "scenarios/sweep_baud_spr.toml",
                                                          "--workers", "1", "--out", "{out}"]),
    "sweep_2w": ("`sweep` sweep_baud_spr, 2 workers", None, ["-q", "sweep", "scenarios/sweep_baud_spr.toml",
                                                           "--workers", "2", "--out", "{out}"]),
}
#: Speed-ups shown under the table: (label, target, the row timed alone, the row timed with more workers).
SPEEDUPS = (("shipped sweep, 2 workers against 1", 1.8, "sweep_1w", "sweep_2w"),)
DEFAULT_ROWS = [k for k in ROWS if k != "tpp_loop"]
MARK_BEGIN, MARK_END = "<!-- bench_figures table -->", "<!-- /bench_figures table -->"

#: The in-process figures: one child process builds the model, then times ``Model.run``.
SNIPPET = """
import sys, time
from latency_model.runner import Model
from latency_model.scenario import resolve
scn = resolve("scenarios/paper_2011.toml", {overrides}, None)
m = Model(scn)
c, t = time.process_time(), time.perf_counter()
m.run()
print(time.perf_counter() - t, time.process_time() - c)
"""


def bare_timeouts(n: int = 1_000_000) -> tuple[float, float]:
    """(wall, CPU) seconds of ``n`` bare SimPy timeouts in this process."""

    def proc(env):
        for _ in range(n):
            yield env.timeout(1e-6)

    env = simpy.Environment()
    env.process(proc(env))
    gc.collect()
    c, t = time.process_time(), time.perf_counter()
    env.run()
    return time.perf_counter() - t, time.process_time() - c


@functools.cache
def pycache(root: Path) -> Path:
    """A bytecode cache of ``root``'s package, compiled once before anything is timed.

    An installed package has its bytecode compiled at install time; an editable checkout run
    under ``PYTHONDONTWRITEBYTECODE=1`` would compile every module at every start (about 0.5 s),
    which is not what a user's run costs."""
    where = Path(tempfile.mkdtemp(prefix="bench_figures_pycache_"))
    atexit.register(shutil.rmtree, where, ignore_errors=True)
    env = dict(os.environ, PYTHONPYCACHEPREFIX=str(where))
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    subprocess.run([sys.executable, "-m", "compileall", "-q", str(root / "latency_model")], check=True, env=env)
    return where


def run_row(name: str, root: Path) -> tuple[float, float]:
    """(wall, CPU) seconds of one run of row ``name`` against the code in ``root``."""
    env = dict(os.environ, PYTHONPATH=str(root), PYTHONHASHSEED="0", PYTHONPYCACHEPREFIX=str(pycache(root)))
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    spec = ROWS[name][2]
    if isinstance(spec, str):
        overrides = {"flap.enabled": False} if spec == "timing" else {}
        p = subprocess.run([sys.executable, "-c", SNIPPET.format(overrides=overrides)], check=True,
                           capture_output=True, text=True, cwd=root, env=env)
        wall, cpu = map(float, p.stdout.split())
        return wall, cpu
    out = Path(tempfile.mkdtemp(prefix="bench_figures_"))
    try:
        cmd = [sys.executable, "-m", "latency_model", *(a.format(out=out) for a in spec)]
        r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t = time.perf_counter()
        p = subprocess.run(cmd, capture_output=True, text=True, cwd=root, env=env)
        wall = time.perf_counter() - t
        r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        if p.returncode not in (0, 1):  # 1: a run whose bytes do not balance, still a finished run
            raise RuntimeError(f"{' '.join(cmd)} failed ({p.returncode}):\n{p.stderr[-2000:]}")
        return wall, r1.ru_utime + r1.ru_stime - r0.ru_utime - r0.ru_stime
    finally:
        shutil.rmtree(out, ignore_errors=True)


def measure(rows: list[str], roots: list[Path], repeat: int) -> list[dict]:
    """Per root, per row: the per-run wall and CPU ratios to the bare timeouts run just before each run.
    With several roots, their runs of a row alternate (each paired with its own bare timeouts), so that
    a drift of the machine's speed over minutes falls on all of them alike."""
    res = [{k: {"wall": [], "cpu": [], "seconds": [], "bare_s": []} for k in rows} for _ in roots]
    for i in range(repeat):
        for k in rows:
            for j, root in enumerate(roots):
                bw, bc = bare_timeouts()
                w, c = run_row(k, root)
                r = res[j][k]
                r["wall"].append(w / bw)
                r["cpu"].append(c / bc)
                r["seconds"].append(w)
                r["bare_s"].append(bw)
                print(f"  [{i + 1}/{repeat}] {k:9s} {root.name:12s} {w:8.2f} s  bare {bw:.2f} s  ratio {w / bw:6.2f}"
                      f"  (CPU {c / bc:6.2f})", file=sys.stderr, flush=True)
    return res


def table(results: list[tuple[str, dict]]) -> str:
    """The Markdown table: one column of median wall ratios (with the range) per result set."""
    names = [k for k in ROWS if any(k in r for _, r in results)]
    head = "| figure | target | " + " | ".join(f"{label} (× bare)" for label, _ in results) + " |"
    lines = [head, "|" + "---|" * (2 + len(results))]
    for k in names:
        label, target, _ = ROWS[k]
        cells = []
        for _, r in results:
            if k not in r:
                cells.append("–")
                continue
            w = r[k]["wall"]
            cpu = statistics.median(r[k]["cpu"])
            cells.append(f"**{statistics.median(w):.2f}** ({min(w):.2f}–{max(w):.2f}; CPU {cpu:.2f}; "
                         f"{statistics.median(r[k]['seconds']):.1f} s)")
        lines.append(f"| {label} | {'≤ ' + format(target, 'g') if target is not None else '–'} | "
                     + " | ".join(cells) + " |")
    for label, target, one, more in SPEEDUPS:
        if not any(one in r and more in r for _, r in results):
            continue
        cells = []
        for _, r in results:
            if one not in r or more not in r:
                cells.append("–")
                continue
            # Per repeat, the ratio of the two wall times (each run's own seconds, not the ratios to bare).
            sp = [a / b for a, b in zip(r[one]["seconds"], r[more]["seconds"])]
            cells.append(f"**{statistics.median(sp):.2f}×** speed-up ({min(sp):.2f}–{max(sp):.2f})")
        lines.append(f"| {label} | ≥ {target:g} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def update(path: Path, text: str) -> None:
    """Replace what lies between the table's two marker lines in ``path`` with ``text``."""
    src = path.read_text()
    if src.count(MARK_BEGIN) != 1 or src.count(MARK_END) != 1:
        raise SystemExit(f"{path}: needs exactly one {MARK_BEGIN!r} line and one {MARK_END!r} line")
    head, rest = src.split(MARK_BEGIN)
    _, tail = rest.split(MARK_END)
    path.write_text(f"{head}{MARK_BEGIN}\n{text}\n{MARK_END}{tail}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--root", type=Path, default=ROOT, help="the checkout to benchmark (default: this one)")
    ap.add_argument("--compare", type=Path, default=None, metavar="DIR",
                    help="another checkout measured in the same run, its runs alternating with --root's")
    ap.add_argument("--repeat", type=int, default=3, help="paired runs per row (the median is the figure)")
    ap.add_argument("--rows", nargs="+", choices=list(ROWS), default=None, help="the rows to run")
    ap.add_argument("--all", action="store_true", help="every row, the four-blade TPP loop too")
    ap.add_argument("--json", type=Path, default=None, help="save the per-run ratios here")
    ap.add_argument("--label", default=None, help="the column's name in the table (default: the JSON's stem)")
    ap.add_argument("--table", type=Path, nargs="+", default=None, metavar="JSON",
                    help="print the Markdown table of saved results side by side and stop")
    ap.add_argument("--update", type=Path, nargs="+", default=(), metavar="FILE",
                    help="also write the table into each FILE between its marker lines")
    args = ap.parse_args()
    if args.table:
        cols = []
        for p in args.table:
            saved = json.loads(p.read_text())
            cols += list(zip(saved["labels"], saved["all"])) if "all" in saved else [(p.stem, saved["rows"])]
        out = table(cols)
        print(out)
        for p in args.update:
            update(p, out + "\n\n<sub>From saved results: `python benchmarks/bench_figures.py --table "
                   + " ".join(q.name for q in args.table) + "`.</sub>")
        return
    rows = list(ROWS) if args.all else (args.rows or DEFAULT_ROWS)
    roots = [p.resolve() for p in ([args.compare] if args.compare else []) + [args.root]]
    print(f"benchmarking {', '.join(map(str, roots))} ({os.cpu_count()} CPUs, load average "
          f"{os.getloadavg()[0]:.2f}), {args.repeat} paired runs per row", file=sys.stderr)
    res = measure(rows, roots, args.repeat)
    label = args.label or ("after" if args.compare else args.json.stem if args.json else "ratio")
    labels = ["before", label] if args.compare else [label]
    if args.json:
        args.json.write_text(json.dumps({"roots": [str(r) for r in roots], "labels": labels, "repeat": args.repeat,
                                         "load": os.getloadavg(), "rows": res[-1], "all": res}, indent=1))
    out = table(list(zip(labels, res)))
    print(out)
    if args.update:
        cmd = " ".join(["python benchmarks/bench_figures.py", *sys.argv[1:]])
        note = (f"<sub>`{cmd}` on {time.strftime('%Y-%m-%d')}, {os.cpu_count()} CPUs, load average "
                f"{os.getloadavg()[0]:.2f} at the end; median of {args.repeat} paired runs per row.</sub>")
        for p in args.update:
            update(p, f"{out}\n\n{note}")


if __name__ == "__main__":
    main()
