"""The exported FMUs against what they stand for, through both importers (fmpy's ``FMU2Slave`` and the C harness
``tests/fmu/harness.c``): the figures of docs/guides/simulation-export.md.

* ``sampled`` against the discrete-event model's held estimate (each blade; the multiblade coordinates), the
  inputs being the model's own truth: with ideal sensors (``sensors.ideal_adc``, ``adc.sampling =
  "simultaneous"``) at communication points that include the sample instants; at a plain 1 kHz step (linear and
  Hermite input interpolation); and with the scenario's own sensors at 1 kHz (what the FMU leaves out);
* ``equivalent`` (the scenario's own recommended model, fitted on a run of ``--duration`` s) against
  python-control's forced response of its rational part delayed exactly by τ, step and chirp inputs, at a step
  shorter and one longer than τ.

Errors are relative to the amplitude of the truth (sampled) or of the input (equivalent). Run it on purpose:

    python scripts/fmu_accuracy.py [--duration 10]
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "fmu"))

from fmu_drive import compile_harness, run_fmpy, run_harness, truth_inputs  # noqa: E402

from latency_model.delay.fit import HeldSignal  # noqa: E402
from latency_model.delay.multiblade import mbc  # noqa: E402
from latency_model.fmu.spec import equivalent_spec, sampled_spec  # noqa: E402
from latency_model.fmu.writer import write_fmu  # noqa: E402
from latency_model.results.run import run  # noqa: E402

IDEAL = {"sensors.ideal_adc": True, "adc.sampling": "simultaneous"}
SCENARIOS = ("paper_2011", "four_blades_tpp")


def _errors(res, spec, t, out) -> tuple[float, float]:
    """(largest blade error relative to its amplitude, largest multiblade error [rad] or nan)."""
    worst, held = 0.0, []
    for b in spec.blades:
        rec = res.model.observers[b].rec
        ref = HeldSignal(np.asarray(rec["estimate_s"]), np.asarray(rec["beta_hat_rad"])).at(t)
        held.append(ref)
        amp = np.max(np.abs(res.model.flap.state(t, b - 1, accel=False)[0]))
        ok = np.isfinite(ref)
        worst = max(worst, float(np.max(np.abs(out[f"beta_hat_{b}"][ok] - ref[ok]))) / amp)
    if not spec.has_mbc:
        return worst, math.nan
    h = np.column_stack(held)
    ok = np.all(np.isfinite(h), axis=1)
    psi = np.asarray(res.model.rotor_speed.psi(t), float)
    m = mbc(h[ok], psi[ok])
    return worst, max(float(np.max(np.abs(out[f"{k}_hat"][ok] - v))) for k, v in m.items())


def sampled_figures(name, duration, exe, work):
    for label, ov in (("ideal sensors", IDEAL), ("scenario's sensors", {})):
        res = run(ROOT / "scenarios" / f"{name}.toml", overrides=ov, duration_s=duration)
        spec = sampled_spec(res)
        f = write_fmu(spec, work)
        trig = np.asarray(res.frame_table["trigger_s"])
        trig = trig[trig < duration]
        grid = np.round(np.arange(0.0, duration, 1e-3), 12)
        with_samples = np.unique(np.concatenate([grid, trig, trig + spec.sample_offset_s.max(axis=0)[0]]))
        outs = [v.name for v in spec.outputs if v.type == "Real"]
        cases = [("1 kHz, linear", grid, 0), ("1 kHz, Hermite", grid, 1)]
        if ov:
            cases.insert(0, ("sample instants + 1 kHz", with_samples, 0))
        for case, t, interp in cases:
            ins = truth_inputs(res.model, t, accel=True)
            h, _ = run_harness(exe, f.path, work, t=t, inputs=ins, outputs=outs, int_params={"interpolation": interp})
            p = run_fmpy(f.path, t=t, inputs=ins, outputs=outs, int_params={"interpolation": interp})
            eh, mh = _errors(res, spec, t, h)
            ep, mp = _errors(res, spec, t, p)
            print(f"{name:<16} sampled    {label:<19} {case:<24} harness {eh:9.2e} fmpy {ep:9.2e}"
                  + ("" if math.isnan(mh) else f"  mbc [rad]: harness {mh:9.2e} fmpy {mp:9.2e}"))


def equivalent_figures(name, duration, exe, work):
    import control

    res = run(ROOT / "scenarios" / f"{name}.toml", duration_s=duration)
    spec = equivalent_spec(res)
    f = write_fmu(spec, work)
    tau, K = spec.by_name("tau_s").start, spec.by_name("K").start
    T = spec.by_name("T_s").start
    d = tau / 460  # the reference's grid: tau is 460 of its steps, each communication step a whole number
    for m in (100, 730):
        h = m * d
        t = h * np.arange(int(1.0 / h) + 1)
        for sig in ("step", "chirp"):
            u = (t >= 0.1).astype(float) if sig == "step" else 0.02 * np.sin(2 * np.pi * (0.2 * t + 4.9 * t * t))
            grid = d * np.arange(int(round(t[-1] / d)) + 1)
            sys_r = control.tf([K], [1.0]) if T == 0 else control.tf([K], [T, 1.0])
            y = np.asarray(control.forced_response(sys_r, T=grid, U=np.interp(grid, t, u), X0=0).outputs).ravel()
            ref = np.interp(t, grid, np.concatenate([np.full(460, y[0]), y[:-460]]))
            ins = {}
            for b in spec.blades:
                ins[f"beta_{b}"], ins[f"beta_dot_{b}"] = u, np.gradient(u, t)
            ins["psi"], ins["omega"] = 10 * math.pi * t, np.full_like(t, 10 * math.pi)
            outs = [f"beta_hat_{b}" for b in spec.blades]
            hh, _ = run_harness(exe, f.path, work, t=t, inputs=ins, outputs=outs, mode=1)
            pp = run_fmpy(f.path, t=t, inputs=ins, outputs=outs, mode=1)
            amp = np.max(np.abs(u))
            eh = max(np.max(np.abs(hh[o] - ref)) for o in outs) / amp
            ep = max(np.max(np.abs(pp[o] - ref)) for o in outs) / amp
            print(f"{name:<16} equivalent tau = {tau * 1e3:.4f} ms  step {h * 1e3:.3f} ms {sig:<5}"
                  f"           harness {eh:9.2e} fmpy {ep:9.2e}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0, help="simulated time of each run [s]")
    args = ap.parse_args()
    work = Path(tempfile.mkdtemp(prefix="fmu_accuracy_"))
    exe = compile_harness(work)
    for name in SCENARIOS:
        sampled_figures(name, args.duration, exe, work)
        equivalent_figures(name, max(args.duration, 10.0), exe, work)


if __name__ == "__main__":
    main()
