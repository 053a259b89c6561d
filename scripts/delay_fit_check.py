"""Check the delay fitters on injected delays: accuracy without noise, and how their 1σ
compares with the spread of the estimates over repeated noisy records.

    python scripts/delay_fit_check.py [--trials 30]
"""

from __future__ import annotations

import argparse

import numpy as np

from latency_model.delay.fit import fit_frequency_domain, fit_time_domain, fit_xcorr
from latency_model.physics.inputs import Chirp


def record(fs, band, tau, noise, rng, T=12.0):
    chirp = Chirp(1.0, band[0], band[1], T)
    t = np.arange(0.05, T, 1.0 / fs)
    y = chirp.value(t - tau)
    if noise:
        y = y + noise * rng.standard_normal(t.size)
    return chirp.value, t, y


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--trials", type=int, default=30)
    args = ap.parse_args()
    worst = {"time_domain": 0.0, "xcorr": 0.0, "frequency_domain": 0.0}
    for fs in (320.0, 1000.0, 2000.0):
        for band in ((0.2, 10.0), (1.0, 15.0)):
            for tau in (10e-6, 250e-6, 1e-3, 4.5e-3, 12e-3, 20e-3):
                x_fn, t, y = record(fs, band, tau, 0.0, None)
                fits = [fit_time_domain(x_fn, t, y, 0.03), fit_xcorr(x_fn, t, y, 0.03),
                        fit_frequency_domain(x_fn, t, y, band)[0]]
                for f in fits:
                    worst[f.method] = max(worst[f.method], abs(f.tau_s - tau))
    print("no noise, 6 delays x 3 rates x 2 bands: worst error [us]",
          {k: f"{v * 1e6:.4f}" for k, v in worst.items()})
    rng = np.random.default_rng(0)
    tau = 4.5e-3
    for fs, band, noise in ((320.0, (0.2, 10.0), 0.05), (1000.0, (1.0, 15.0), 0.2), (2000.0, (0.2, 10.0), 0.1)):
        e = {"time_domain": [], "frequency_domain": [], "xcorr": []}
        s = {"time_domain": [], "frequency_domain": []}
        for _ in range(args.trials):
            x_fn, t, y = record(fs, band, tau, noise, rng)
            fd, _ = fit_frequency_domain(x_fn, t, y, band)
            td = fit_time_domain(x_fn, t, y, 0.03)
            xc = fit_xcorr(x_fn, t, y, 0.03)
            for f in (fd, td, xc):
                e[f.method].append(f.tau_s - tau)
            s["frequency_domain"].append(fd.sigma_s)
            s["time_domain"].append(td.sigma_s)
        line = [f"fs {fs:g} Hz, band {band} Hz, noise {noise}:"]
        for m in ("frequency_domain", "time_domain", "xcorr"):
            sd = np.std(e[m]) * 1e6
            if m in s:
                sig = np.mean(s[m]) * 1e6
                worst_ratio = np.max(np.abs(e[m]) / np.array(s[m]))
                line.append(f"{m} spread {sd:.1f} us, mean 1 sigma {sig:.1f} us, worst |error|/sigma {worst_ratio:.2f};")
            else:
                line.append(f"{m} spread {sd:.1f} us")
        print(" ".join(line))


if __name__ == "__main__":
    main()
