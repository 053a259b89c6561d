"""Benchmark: start-up wall time of ``import latency_model`` and ``latency-model --help``.

Each is a fresh interpreter (a subprocess), timed from outside; the best of ``--repeat``
runs is printed beside the median, with a bare ``python -c pass`` for the interpreter's own
start-up, and the slowest imports ``-X importtime`` reports for ``import latency_model``.
Target: under 0.5 s each.

Each is timed twice: as this shell runs it, and with a bytecode cache (a private
``PYTHONPYCACHEPREFIX``, warmed by the untimed first run, ``PYTHONDONTWRITEBYTECODE``
unset), as an installed package runs. An editable checkout in an environment with
``PYTHONDONTWRITEBYTECODE=1`` has no ``__pycache__`` and compiles every module of the
package at every start (half a second for ``latency-model run``, measured). Run it on
purpose (it is not a test):

    python benchmarks/bench_startup.py [--repeat 7]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time

TARGET_S = 0.5

CASES = {
    "python -c pass": [sys.executable, "-c", "pass"],
    "import latency_model": [sys.executable, "-c", "import latency_model"],
    "latency-model --help": [sys.executable, "-m", "latency_model", "--help"],
    "latency-model --version": [sys.executable, "-m", "latency_model", "--version"],
}


def wall_times(cmd: list[str], repeat: int, env: dict | None = None) -> list[float]:
    """Wall time of ``repeat`` runs of ``cmd`` [s] (after one untimed warm-up run) in ``env``."""
    subprocess.run(cmd, check=True, capture_output=True, env=env)
    out = []
    for _ in range(repeat):
        t = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True, env=env)
        out.append(time.perf_counter() - t)
    return out


def cached_env(prefix: str) -> dict:
    """This environment with a bytecode cache under ``prefix`` (written on first use, then read)."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env["PYTHONPYCACHEPREFIX"] = prefix
    return env


def slowest_imports(n: int = 8) -> list[tuple[int, str]]:
    """The ``n`` largest cumulative import times [us] of ``import latency_model``."""
    p = subprocess.run([sys.executable, "-X", "importtime", "-c", "import latency_model"], check=True,
                       capture_output=True, text=True)
    rows = []
    for ln in p.stderr.splitlines():
        if ln.startswith("import time:") and "|" in ln and "cumulative" not in ln:
            _, cum, name = ln[len("import time:"):].split("|")
            rows.append((int(cum), name.rstrip()))
    return sorted(rows, reverse=True)[:n]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()
    bytecode = "no bytecode written" if os.environ.get("PYTHONDONTWRITEBYTECODE") else "as this shell runs it"
    with tempfile.TemporaryDirectory(prefix="bench_startup_pyc_") as prefix:
        for label, env in ((bytecode, None), ("with a bytecode cache", cached_env(prefix))):
            print(f"{label:26s} {'best':>8s} {'median':>8s}   (target < {TARGET_S} s, best of {args.repeat})")
            for name, cmd in CASES.items():
                t = wall_times(cmd, args.repeat, env)
                flag = "" if name.startswith("python") or min(t) < TARGET_S else "  MISSES TARGET"
                print(f"  {name:24s} {min(t):7.3f}s {statistics.median(t):7.3f}s{flag}")
    print("\nslowest imports of `import latency_model` (cumulative, -X importtime):")
    for cum_us, name in slowest_imports():
        print(f"  {cum_us / 1e3:8.1f} ms  {name}")


if __name__ == "__main__":
    main()
