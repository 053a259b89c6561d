"""The recommended equivalent delay against an independent fit, with real and with ideal sensors.

For each configuration (samples/rev, rpm, blades, baud, record length: none of them the
paper rig's, on which nothing was tuned) the paper scenario is run with the default 12-bit,
skewed sensors and with ideal ones, and the recommended τ ± σ is set against the
independent reference fit of the same held estimate over the same window
(``tests/delay/independent_delay.py``: continuous-time least squares of the held signal
against the truth, with an offset term, written without reference to ``delay/``); then how
far the 12-bit τ lies from the ideal-sensor τ, against the 12-bit 1σ. Then the paper rig on
8, 16 and 30 s records.

    python scripts/delay_real_sensors.py [--quick]

``--quick`` runs the first four configurations only.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

import latency_model as lm

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "delay"))
from independent_delay import fit_pure_delay_reference  # noqa: E402  (a test helper, kept apart from the package)

PAPER = ROOT / "scenarios" / "paper_2011.toml"
IDEAL = {"sensors.ideal_adc": True, "adc.sampling": "simultaneous"}
#: (samples/rev, rpm, blades, baud, record [s]).
CONFIGS = [
    (32, 250.0, 3, 256000, 8.0), (40, 270.0, 3, 256000, 8.0), (48, 320.0, 2, 460800, 8.0),
    (56, 310.0, 3, 460800, 12.0), (96, 330.0, 3, 921600, 8.0), (128, 250.0, 1, 921600, 8.0),
    (80, 340.0, 4, 921600, 8.0), (64, 280.0, 4, 460800, 20.0), (32, 340.0, 1, 230400, 8.0),
    (72, 260.0, 2, 460800, 30.0), (112, 300.0, 3, 921600, 10.0), (44, 290.0, 4, 230400, 16.0),
]


def overrides(spr: int, rpm: float, blades: int, baud: int) -> dict:
    """The scenario overrides of one configuration."""
    return {"clock.samples_per_rev": spr, "rotor.rpm": rpm, "rotor.blades": blades, "uart.baud": baud}


def referee_tau_s(result, window_s) -> float:
    """The independent fit of the run's held estimate over ``window_s`` [s]."""
    m, tr = result.model, result.trace_table
    blade = m.scenario.observer.blade - 1
    ok = ~np.isnan(tr["beta_hat_rad"])

    def truth(t):
        return m.flap.state(np.asarray(t, dtype=float), blade, accel=False)[0]

    tau, _ = fit_pure_delay_reference(tr["estimate_s"][ok], tr["beta_hat_rad"][ok], truth,
                                      window_s=tuple(window_s), tau_max_s=0.03)
    return tau


def row(over: dict, duration_s: float) -> dict:
    """One run's recommended τ ± σ, the referee's τ and the error [s]."""
    r = lm.run(PAPER, overrides=over, duration_s=duration_s)
    d = r.delay
    rec = d.recommended
    ref = referee_tau_s(r, d.window_s)
    return {"method": rec.method, "tau_s": rec.tau_s, "sigma_s": rec.sigma_s, "ref_s": ref,
            "err_s": rec.tau_s - ref, "overruns": r.summary["overruns"]}


def table(configs, extra: dict) -> list[dict]:
    """Print and return the rows of ``configs`` with ``extra`` overrides."""
    print(f"{'spr':>4} {'rpm':>5} {'bl':>2} {'kbaud':>6} {'rec s':>5}  {'method':<16} {'tau +/- sigma [us]':>20} "
          f"{'referee [us]':>12} {'error [us]':>10} {'error/tau':>9} {'error/sigma':>11}")
    rows = []
    for spr, rpm, bl, baud, dur in configs:
        x = row({**overrides(spr, rpm, bl, baud), **extra}, dur)
        rows.append(x)
        print(f"{spr:>4} {rpm:>5.0f} {bl:>2} {baud / 1e3:>6.1f} {dur:>5.0f}  {x['method']:<16} "
              f"{x['tau_s'] * 1e6:>9.1f} +/- {x['sigma_s'] * 1e6:>6.1f} {x['ref_s'] * 1e6:>12.1f} "
              f"{x['err_s'] * 1e6:>+10.1f} {100 * x['err_s'] / x['ref_s']:>+8.2f}% "
              f"{x['err_s'] / x['sigma_s']:>+11.2f}" + (f"  ({x['overruns']} overruns)" if x["overruns"] else ""),
              flush=True)
    e = np.array([x["err_s"] for x in rows])
    z = e / np.array([x["sigma_s"] for x in rows])
    rel = np.abs(e) / np.array([x["ref_s"] for x in rows])
    tol = np.maximum(0.01 * np.array([x["ref_s"] for x in rows]), 50e-6)
    sig_rel = np.array([x["sigma_s"] / x["tau_s"] for x in rows])
    print(f"worst |error| {np.max(np.abs(e)) * 1e6:.1f} us ({100 * rel.max():.2f} % of tau); within "
          f"max(1 %, 50 us): {int(np.sum(np.abs(e) <= tol))}/{e.size}; largest sigma {100 * sig_rel.max():.2f} % "
          f"of tau; RMS of error/sigma {math.sqrt(float(np.mean(z * z))):.2f}; |error| <= sigma: "
          f"{int(np.sum(np.abs(z) <= 1))}/{e.size}")
    return rows


def main() -> None:
    configs = CONFIGS[:4] if "--quick" in sys.argv else CONFIGS
    print("default sensors (12-bit, skewed)")
    real = table(configs, {})
    print("\nideal sensors")
    ideal = table(configs, IDEAL)
    shift = np.array([a["tau_s"] - b["tau_s"] for a, b in zip(real, ideal)])
    z = shift / np.array([a["sigma_s"] for a in real])
    print(f"12-bit tau less ideal-sensor tau: mean {shift.mean() * 1e6:+.1f} us, RMS "
          f"{math.sqrt(float(np.mean(shift ** 2))) * 1e6:.1f} us; RMS of that over the 12-bit sigma "
          f"{math.sqrt(float(np.mean(z * z))):.2f}")
    print("\nthe paper rig, default sensors")
    for dur in (8.0, 16.0, 30.0):
        x = row({}, dur)
        print(f"  {dur:>4.0f} s  {x['method']:<16} tau = {x['tau_s'] * 1e6:.1f} +/- {x['sigma_s'] * 1e6:.1f} us, "
              f"referee {x['ref_s'] * 1e6:.1f} us, error {x['err_s'] * 1e6:+.1f} us", flush=True)


if __name__ == "__main__":
    main()
