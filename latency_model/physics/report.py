"""Traces and metrics of a physics run: the estimate against the flap model's truth."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from .metrics import correlation, transient_end_s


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
    df = pd.DataFrame(obs.rec, copy=False)  # shares the observer's buffers
    if df.empty:
        return df
    fr = frames.set_index("frame")
    cols = []
    for bi, ch, _, _ in obs.channels:
        cols.append(f"adc_{scn.boards[bi].name}_{ch}_s")
    df["t_sample_s"] = fr.loc[df["frame"], cols].to_numpy(dtype=float).mean(axis=1)
    blade = scn.observer.blade - 1
    t = df["t_sample_s"].to_numpy()
    b_all, bd_all, _ = model.flap.all_blades(t)
    for i in range(model.flap.nb):
        df[f"beta_{i + 1}_rad"] = b_all[:, i]
        df[f"beta_dot_{i + 1}_rad_s"] = bd_all[:, i]
    b, bd, bdd = model.flap.state(t, blade)
    df["beta_true_rad"] = b
    df["beta_dot_true_rad_s"] = bd
    df["beta_ddot_true_rad_s2"] = bdd
    samples = obs.samples
    for j, (bi, ch, _, _) in enumerate(obs.channels):
        station = float(model.sensors.boards[bi].stations[ch])
        df[f"acc_{scn.boards[bi].name}_{station:g}in_normal_in_s2"] = samples[:, j]
    te = df["estimate_s"].to_numpy()
    df["beta_true_at_estimate_rad"] = model.flap.state(te, blade)[0]
    order = ["frame", "t_sample_s", "estimate_s"]
    return df[order + [c for c in df.columns if c not in order]]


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
