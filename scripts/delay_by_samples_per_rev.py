"""The equivalent delay of the paper's rig at 32, 64 and 128 samples/rev, with its 12-bit
skewed sensors and with ideal ones: each method's tau and 1-sigma, the decomposition's
residual, the recommended model. Writes the rows as JSON to the path given.

    python scripts/delay_by_samples_per_rev.py OUT.json [--timer-4.6MHz]

``--timer-4.6MHz`` uses the earlier reading of the hub's rev-period timer (32 bits at Fcy/8),
which divides 300 rpm exactly, for a comparison with results from before the 16-bit default.
"""
import json
import sys
from pathlib import Path

import latency_model as lm

rows = []
for spr in (32, 64, 128):
    for ideal in (False, True):
        ov = {"clock.samples_per_rev": spr}
        if "--timer-4.6MHz" in sys.argv:
            ov.update({"clock.timer_prescale": 8, "clock.timer_bits": 32})
        if ideal:
            ov.update({"sensors.ideal_adc": True, "adc.sampling": "simultaneous"})
        r = lm.run(str(Path(__file__).resolve().parents[1] / "scenarios" / "paper_2011.toml"), overrides=ov)
        s = r.summary
        ed = s["equivalent_delay_s"]
        row = {"spr": spr, "ideal": ideal, **{k: ed.get(k) for k in ("time_domain", "frequency_domain", "xcorr", "sigma", "sigma_time_domain")},
               "latency": s["latency_s"]["mean"], "T": s["frame_period_s"]}
        if "decomposition_s" in s:
            row["dec_sum"] = s["decomposition_s"]["sum_s"]
            row["dec_res"] = s["decomposition_s"]["residual_s"]
        if s.get("recommended"):
            row["rec"] = s["recommended"]["tau_s"]
            row["rec_sigma"] = s["recommended"]["sigma_s"]
            row["by_method"] = {k: v["residual_s"] for k, v in s["decomposition_s"]["by_method"].items()}
            row["observer_s"] = s["decomposition_s"]["observer_s"]
            row["loes"] = s["loes"]
        rows.append(row)
        print(json.dumps(row, default=str), flush=True)
json.dump(rows, open(sys.argv[1], "w"), default=str, indent=1)
