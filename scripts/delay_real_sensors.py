"""The recommended equivalent delay against an independent fit, with real and with ideal sensors.

For each configuration (samples/rev, rpm, blades, baud, record length: none of them the
paper rig's, on which nothing was tuned) the paper scenario is run with the default 12-bit,
skewed sensors and with ideal ones, and the recommended τ ± σ is set against the
independent reference fit of the same held estimate over the same window
(``tests/delay/independent_delay.py``: continuous-time least squares of the held signal
against the truth, with an offset term, written without reference to ``delay/``); then how
far the 12-bit τ lies from the ideal-sensor τ, against the 12-bit 1σ. Then the paper rig on
8, 16 and 30 s records, with the independent fit's own values and the ideal-sensor τ.

Each row shows the recommended 1σ (``sigma``: the time-domain fit's residual-autocovariance
1σ and the grid-phase term) and, for comparison, the batch-means 1σ it replaced (``batch``,
the same τ): the τ itself is unchanged.

``--offsets N`` adds a Monte Carlo of the 12-bit steps: each run repeated with N sub-LSB
offsets on every accelerometer channel (``sensors.bias_g = k/N LSB``: the same signals,
another set of quantisation steps; the fit's offset term absorbs the offset itself), giving
the scatter of τ over the quantisation that the 1σ must describe.

    python scripts/delay_real_sensors.py [--quick] [--offsets N]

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


LSB_G = 6.0 / 4096  #: one count of the default 12-bit, +/-3 g normal axis [g]


def row(over: dict, duration_s: float) -> dict:
    """One run's recommended τ ± σ, the batch-means 1σ it replaced, the referee's τ and the error [s]."""
    r = lm.run(PAPER, overrides=over, duration_s=duration_s)
    d = r.delay
    rec = d.recommended
    ref = referee_tau_s(r, d.window_s)
    sig = d.sigma_components_s[rec.method]
    batch = math.hypot(d.fits[rec.method].extra.get("sigma_batch_s", float("nan")), sig["grid_phase"])
    return {"method": rec.method, "tau_s": rec.tau_s, "sigma_s": rec.sigma_s, "batch_s": batch, "ref_s": ref,
            "err_s": rec.tau_s - ref, "overruns": r.summary["overruns"], "sensor_s": rec.breakdown_s["sensor_s"]}


def offsets_scatter(over: dict, duration_s: float, n: int) -> tuple[float, float, float, float]:
    """Mean and standard deviation of τ over ``n`` sub-LSB channel offsets, the RMS 1σ, and the
    standard deviation of τ less its sensor term [s]."""
    taus, sigs, bare = [], [], []
    for k in range(n):
        rec = lm.run(PAPER, overrides={**over, "sensors.bias_g": k / n * LSB_G}, duration_s=duration_s).delay.recommended
        taus.append(rec.tau_s)
        sigs.append(rec.sigma_s)
        bare.append(rec.tau_s - rec.breakdown_s["sensor_s"])
    return (float(np.mean(taus)), float(np.std(taus, ddof=1)), math.sqrt(float(np.mean(np.square(sigs)))),
            float(np.std(bare, ddof=1)))


def table(configs, extra: dict) -> list[dict]:
    """Print and return the rows of ``configs`` with ``extra`` overrides."""
    print(f"{'spr':>4} {'rpm':>5} {'bl':>2} {'kbaud':>6} {'rec s':>5}  {'method':<12} {'tau +/- sigma [us]':>20} "
          f"{'sigma/tau':>9} {'batch [us]':>10} {'referee [us]':>12} {'error [us]':>10} {'error/tau':>9} "
          f"{'error/sigma':>11}")
    rows = []
    for spr, rpm, bl, baud, dur in configs:
        x = row({**overrides(spr, rpm, bl, baud), **extra}, dur)
        rows.append(x)
        print(f"{spr:>4} {rpm:>5.0f} {bl:>2} {baud / 1e3:>6.1f} {dur:>5.0f}  {x['method']:<12} "
              f"{x['tau_s'] * 1e6:>9.1f} +/- {x['sigma_s'] * 1e6:>6.1f} {100 * x['sigma_s'] / x['tau_s']:>8.2f}% "
              f"{x['batch_s'] * 1e6:>10.1f} {x['ref_s'] * 1e6:>12.1f} "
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
    n_off = int(sys.argv[sys.argv.index("--offsets") + 1]) if "--offsets" in sys.argv else 0
    print("default sensors (12-bit, skewed)")
    real = table(configs, {})
    print("\nideal sensors")
    ideal = table(configs, IDEAL)
    shift = np.array([a["tau_s"] - b["tau_s"] for a, b in zip(real, ideal)])
    z = shift / np.array([a["sigma_s"] for a in real])
    zb = shift / np.array([a["batch_s"] for a in real])
    print(f"12-bit tau less ideal-sensor tau: mean {shift.mean() * 1e6:+.1f} us, RMS "
          f"{math.sqrt(float(np.mean(shift ** 2))) * 1e6:.1f} us; RMS of that over the 12-bit sigma "
          f"{math.sqrt(float(np.mean(z * z))):.2f} (over the batch-means sigma {math.sqrt(float(np.mean(zb * zb))):.2f})")
    print("\nthe paper rig, default sensors (ideal: the same record with ideal sensors)")
    paper = {}
    for dur in (8.0, 16.0, 30.0):
        x = row({}, dur)
        ideal = lm.run(PAPER, overrides=IDEAL, duration_s=dur).delay.recommended.tau_s
        paper[dur] = x
        print(f"  {dur:>4.0f} s  {x['method']:<12} tau = {x['tau_s'] * 1e6:.1f} +/- {x['sigma_s'] * 1e6:.1f} us "
              f"(batch {x['batch_s'] * 1e6:.1f}), referee {x['ref_s'] * 1e6:.1f} us, error {x['err_s'] * 1e6:+.1f} us; "
              f"ideal sensors {ideal * 1e6:.1f} us; sensor term {x['sensor_s'] * 1e6:+.1f} us, tau less it "
              f"{(x['tau_s'] - x['sensor_s']) * 1e6:.1f} us", flush=True)
    taus = [x["tau_s"] for x in paper.values()]
    refs = [x["ref_s"] for x in paper.values()]
    print(f"  spread of tau {100 * (max(taus) - min(taus)) / np.mean(taus):.2f} %, of the referee "
          f"{100 * (max(refs) - min(refs)) / np.mean(refs):.2f} %; largest difference over its combined sigma "
          + f"{max(abs(a['tau_s'] - b['tau_s']) / math.hypot(a['sigma_s'], b['sigma_s']) for a in paper.values() for b in paper.values()):.2f}")
    if n_off:
        print(f"\nscatter of tau over {n_off} sub-LSB channel offsets (default sensors)")
        cases = [({}, d, f"paper rig {d:.0f} s") for d in (8.0, 16.0, 30.0)]
        cases += [(overrides(*c[:4]), c[4], f"{c[0]}/rev {c[1]:.0f} rpm {c[2]} bl {c[3] / 1e3:.1f} kbaud {c[4]:.0f} s")
                  for c in (configs[0], configs[-1])]
        for over, dur, name in cases:
            m, sd, rs, sb = offsets_scatter(over, dur, n_off)
            print(f"  {name:<40} mean {m * 1e6:.1f} us, std {sd * 1e6:.1f} us ({100 * sd / m:.2f} %), "
                  f"RMS sigma {rs * 1e6:.1f} us, std/sigma {sd / rs:.2f}; tau less the sensor term: std "
                  f"{sb * 1e6:.1f} us", flush=True)


if __name__ == "__main__":
    main()
