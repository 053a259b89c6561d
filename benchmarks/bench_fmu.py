"""Benchmark: the exported FMUs' speed, seconds of wall time per simulated second, at a 1 kHz communication step.

For the paper rig (one instrumented blade, ``paper_2011_rsf.toml``) and the four-blade rig
(``four_blades_tpp.toml``), each kind of FMU is exported (the equivalent one from a run of ``--fit-duration`` s,
the sampled one from 2 s), then stepped over ``--duration`` s at 1 kHz by

* the C harness (``tests/fmu/harness.c``: dlopen and the fmi2 C API; the time of its stepping loop alone, the
  best of ``--repeat``): the FMU's own cost, what a compiled master pays;
* fmpy's ``FMU2Slave`` (one ``setReal``, ``doStep``, ``getReal`` per step from Python): what a Python master pays,
  almost all of it fmpy's ctypes calls.

The inputs are the discrete-event model's truth (each blade's flap angle, rate and acceleration, the azimuth and
the speed). Targets: under 1/1000 of real time for one blade and 1/200 for four (the harness figures). Run it on
purpose (it is not a test):

    python benchmarks/bench_fmu.py [--duration 30] [--repeat 5] [--fit-duration 30]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "fmu"))

from fmu_drive import compile_harness, run_fmpy, run_harness, truth_inputs  # noqa: E402

from latency_model.fmu.spec import equivalent_spec, sampled_spec  # noqa: E402
from latency_model.fmu.writer import write_fmu  # noqa: E402
from latency_model.results.run import run  # noqa: E402

RIGS = (("one blade", ROOT / "scenarios" / "paper_2011_rsf.toml", 1e-3),
        ("four blades", ROOT / "scenarios" / "four_blades_tpp.toml", 5e-3))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=30.0, help="simulated time stepped [s]")
    ap.add_argument("--repeat", type=int, default=5, help="harness runs; the best is reported")
    ap.add_argument("--fit-duration", type=float, default=30.0, help="run the equivalent model is fitted on [s]")
    args = ap.parse_args()
    work = Path(tempfile.mkdtemp(prefix="bench_fmu_"))
    exe = compile_harness(work)
    t = np.round(np.arange(0.0, args.duration, 1e-3), 12)
    print(f"{'rig':<12} {'kind':<11} {'harness s/s':>12} {'fmpy s/s':>10} {'target':>8}")
    for label, scn, target in RIGS:
        fit = run(scn, duration_s=args.fit_duration)
        short = run(scn, duration_s=2.0)
        # the inputs: the fitted run's truth over the stepped span (a longer span reuses its last seconds' truth
        # pattern: the flap model is evaluated at t modulo the run)
        tq = np.minimum(t, fit.model.scenario.duration_s - 1e-3)
        for kind, spec in (("equivalent", equivalent_spec(fit)), ("sampled", sampled_spec(short))):
            f = write_fmu(spec, work)
            ins = truth_inputs(fit.model, tq, accel=kind == "sampled")
            outs = [v.name for v in spec.outputs if v.type == "Real"]
            walls = [run_harness(exe, f.path, work, t=t, inputs=ins, outputs=outs, repeat=1)[1]
                     for _ in range(args.repeat)]
            tic = time.perf_counter()
            run_fmpy(f.path, t=t, inputs=ins, outputs=outs)
            py = time.perf_counter() - tic
            per = min(walls) / args.duration
            print(f"{label:<12} {kind:<11} {per:12.2e} {py / args.duration:10.2e} {target:8.0e}"
                  f"  {'ok' if per < target else 'SLOW'}")


if __name__ == "__main__":
    main()
