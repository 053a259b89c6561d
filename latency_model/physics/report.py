"""Traces and metrics of a physics run: the estimate against the flap model's truth."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from .metrics import correlation, transient_end_s


#: Rows of truth asked of the flap model at a time when building the traces.
TRUTH_CHUNK_ROWS = 16384


def traces_table(model, frames: pd.DataFrame) -> pd.DataFrame:
    """One row per observer update.

    Columns: ``frame``; ``t_sample_s`` (mean sample instant of the accelerometers the
    observer uses: the instant its values describe); ``estimate_s`` (when the estimate
    became available: it is held from then to the next one); the true ``beta_<i>_rad``
    and ``beta_dot_<i>_rad_s`` of every blade at ``t_sample_s``; ``beta_true_rad``,
    ``beta_dot_true_rad_s``, ``beta_ddot_true_rad_s2`` of the observed blade; the sampled
    accelerometer values ``acc_<board>_<station>in_normal_in_s2`` as the host decoded them;
    ``beta_recon_rad``, ``beta_ddot_recon_rad_s2``; ``beta_hat_rad``, ``beta_dot_hat_rad_s``;
    ``omega_meas_rad_s`` and ``dt_s`` as the host measured them; ``beta_true_at_estimate_rad``
    (the truth when the estimate became available).
    """
    obs = model.observer
    scn = model.scenario
    rec = obs.rec  # views of the observer's buffers (no copy)
    if rec["frame"].size == 0:
        return pd.DataFrame(rec, copy=False)
    # Frame k is row k of the frames table (frames are numbered from 0 in order), so the
    # sample instants are picked by position, without an indexed copy of the table.
    rows = rec["frame"]
    cols = [f"adc_{scn.boards[bi].name}_{ch}_s" for bi, ch, _, _ in obs.channels]
    t = np.mean([frames[c].to_numpy(dtype=float)[rows] for c in cols], axis=0)
    blade = scn.observer.blade - 1
    nb = model.flap.nb
    n = t.size
    out = {f"beta_{i + 1}_rad": np.empty(n) for i in range(nb)}
    out.update({f"beta_dot_{i + 1}_rad_s": np.empty(n) for i in range(nb)})
    for k in ("beta_true_rad", "beta_dot_true_rad_s", "beta_ddot_true_rad_s2", "beta_true_at_estimate_rad"):
        out[k] = np.empty(n)
    te = rec["estimate_s"]
    # The flap model's queries make a dozen temporaries of their size: ask in chunks.
    for lo in range(0, n, TRUTH_CHUNK_ROWS):
        sl = slice(lo, lo + TRUTH_CHUNK_ROWS)
        b_all, bd_all, _ = model.flap.all_blades(t[sl])
        for i in range(nb):
            out[f"beta_{i + 1}_rad"][sl] = b_all[:, i]
            out[f"beta_dot_{i + 1}_rad_s"][sl] = bd_all[:, i]
        b, bd, bdd = model.flap.state(t[sl], blade)
        out["beta_true_rad"][sl] = b
        out["beta_dot_true_rad_s"][sl] = bd
        out["beta_ddot_true_rad_s2"][sl] = bdd
        out["beta_true_at_estimate_rad"][sl] = model.flap.state(te[sl], blade)[0]
    # The columns in their final order, and one DataFrame over them (no reordering copy).
    cols_out = {"frame": rec["frame"], "t_sample_s": t, "estimate_s": te}
    cols_out.update({k: v for k, v in rec.items() if k not in cols_out})
    for i in range(nb):
        cols_out[f"beta_{i + 1}_rad"] = out[f"beta_{i + 1}_rad"]
        cols_out[f"beta_dot_{i + 1}_rad_s"] = out[f"beta_dot_{i + 1}_rad_s"]
    for k in ("beta_true_rad", "beta_dot_true_rad_s", "beta_ddot_true_rad_s2"):
        cols_out[k] = out[k]
    samples = obs.samples
    for j, (bi, ch, _, _) in enumerate(obs.channels):
        station = float(model.sensors.boards[bi].stations[ch])
        cols_out[f"acc_{scn.boards[bi].name}_{station:g}in_normal_in_s2"] = samples[:, j]
    cols_out["beta_true_at_estimate_rad"] = out["beta_true_at_estimate_rad"]
    return pd.DataFrame(cols_out, copy=False)


def physics_summary(model, traces: pd.DataFrame) -> dict:
    """``reconstruction``, ``estimate`` and ``observer`` entries of the summary."""
    obs = model.observer
    scn = model.scenario
    om = float(model.rotor_speed.omega(0.0))
    dt = scn.nominal_frame_period_s
    out = {"observer": obs.analysis(om if om > 0 else 1.0, dt if math.isfinite(dt) else 1e-3)}
    if traces.empty:
        out["reconstruction"] = out["estimate"] = None
        return out
    rec = correlation(traces["beta_true_rad"], traces["beta_recon_rad"])
    acc = correlation(traces["beta_ddot_true_rad_s2"], traces["beta_ddot_recon_rad_s2"])
    t = traces["t_sample_s"].to_numpy()
    tr = transient_end_s(t, traces["beta_true_rad"], traces["beta_hat_rad"])
    after = traces[t >= t[0] + tr]
    est = correlation(after["beta_true_rad"], after["beta_hat_rad"])
    rate = correlation(after["beta_dot_true_rad_s"], after["beta_dot_hat_rad_s"])
    out["reconstruction"] = {
        "r2": rec["r2"], "slope": rec["slope"], "intercept_rad": rec["intercept"],
        "rms_error_rad": rec["rms_error"], "relative_rms_error": rec["relative_rms_error"],
        "beta_ddot": {"r2": acc["r2"], "slope": acc["slope"], "rms_error_rad_s2": acc["rms_error"],
                      "relative_rms_error": acc["relative_rms_error"]},
    }
    out["estimate"] = {
        "r2": est["r2"], "slope": est["slope"], "intercept_rad": est["intercept"],
        "rms_error_rad": est["rms_error"], "relative_rms_error": est["relative_rms_error"],
        "transient_s": tr,
        "beta_dot": {"r2": rate["r2"], "slope": rate["slope"], "rms_error_rad_s": rate["rms_error"]},
    }
    return out
