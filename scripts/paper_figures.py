"""Print the figures of the paper's four experiments as this model gives them.

    python scripts/paper_figures.py

Runs the four scenarios in ``scenarios/`` (30 s each), and two 3 s variants of the
pitch-rate case: with the paper's idealised sensors (exact reconstruction) and with the
default A/D skew alone.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

import latency_model as lm

ROOT = Path(__file__).resolve().parents[1]
CHIRP_3S = {"kind": "chirp", "amplitude": 2.0, "f0_hz": 0.5, "f1_hz": 10.0, "duration_s": 3.0}


def rel_rms(a, b) -> float:
    a, b = np.asarray(a), np.asarray(b)
    return float(np.sqrt(np.mean((a - b) ** 2)) / np.std(b))


def main() -> None:
    for name in ("paper_2011", "paper_2011_pitch_rate", "paper_2011_position_error", "paper_2011_no_coriolis"):
        s = lm.run(ROOT / "scenarios" / f"{name}.toml").summary
        rc, es, ed, dec = s["reconstruction"], s["estimate"], s["equivalent_delay_s"], s["decomposition_s"]
        print(f"{name}")
        print(f"  reconstruction R2 {rc['r2']:.5f} slope {rc['slope']:.4f} RMS {rc['rms_error_rad']:.3e} rad")
        print(f"  estimate       R2 {es['r2']:.5f} slope {es['slope']:.4f} RMS {es['rms_error_rad']:.3e} rad, "
              f"transient {es['transient_s'] * 1e3:.1f} ms")
        print(f"  delay [us]     time domain {ed['time_domain'] * 1e6:.1f}, frequency domain "
              f"{ed['frequency_domain'] * 1e6:.1f} (1 sigma {ed['sigma'] * 1e6:.1f}), xcorr {ed['xcorr'] * 1e6:.1f}; "
              f"spread {ed['methods_spread'] * 100:.2f} %")
        print(f"  decomposition  sum {dec['sum_s'] * 1e6:.1f} us, residual {dec['residual_s'] * 1e6:.1f} us; "
              f"mean latency {s['latency_s']['mean'] * 1e6:.1f} us")
    pr = ROOT / "scenarios" / "paper_2011_pitch_rate.toml"
    for label, over in (("idealised sensors", {"sensors.ideal_adc": True, "adc.sampling": "simultaneous"}),
                        ("A/D skew alone", {"sensors.ideal_adc": True})):
        tr = lm.run(pr, duration_s=3.0, overrides={**over, "inputs.lateral_cyclic": CHIRP_3S}).traces
        print(f"pitch-rate case, {label}: reconstruction relative RMS error "
              f"beta {rel_rms(tr['beta_recon_rad'], tr['beta_true_rad']):.3g}, "
              f"beta_ddot {rel_rms(tr['beta_ddot_recon_rad_s2'], tr['beta_ddot_true_rad_s2']):.3g}")


if __name__ == "__main__":
    main()
