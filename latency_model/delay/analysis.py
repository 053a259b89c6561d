"""The delay a control designer needs, from a run: fits, decomposition, equivalents, Padé.

The estimate is the *held* signal the control law sees (each value from its availability
time to the next); the truth is the flap model's β of the observed blade. Everything is
fitted after the observer's start-up transient.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import signal

from .fit import (coherence_weight, fit_frequency_domain, fit_models, fit_time_domain, fit_xcorr, held,
                  loes_response, pure_delay_response, uniform_grid)

#: The dense grid is this many points per sample period [-].
GRID_PER_SAMPLE = 8
#: Phase error a Padé approximant may have up to 2/rev to be "good enough" [deg].
PADE_TOL_DEG = 1.0


def observer_delay_s(obs, omega_rad_s: float, dt_s: float, f_hz) -> np.ndarray:
    """Phase delay of the discrete observer at the blade-signal frequencies ``f_hz`` [s].

    The estimate β̂_k against β at the sample instants, with consistent inputs
    (β_r = β, β̈_r = β̈), for the configured gains and discretisation."""
    from ..physics.observer import filter_matrices

    K1, K2 = obs.k1 * omega_rad_s, obs.k2 * omega_rad_s
    P, G = filter_matrices(K1, K2, omega_rad_s, dt_s, obs.method)
    P, G = np.array(P), np.array(G)
    out = []
    for f in np.atleast_1d(f_hz):
        w = 2 * math.pi * f
        z = np.exp(1j * w * dt_s)
        u = np.array([omega_rad_s ** 2, -w * w])  # (Ω² β, β̈) for β = e^{jωt}
        drive = (1 + 1 / z) if obs.method == "tustin" else (1 / z)
        y = np.linalg.solve(np.eye(2) - P / z, G @ u * drive)
        h = y[0] / omega_rad_s ** 2
        out.append(-np.angle(h) / w)
    return np.array(out)


def pade_table(tau_s: float, f_max_hz: float, orders=(1, 2, 3)) -> dict:
    """Padé approximants of e^{−τs} (python-control ``pade``) and their phase error up to ``f_max_hz``."""
    import control

    if not tau_s >= 0:
        return {"orders": {}, "lowest_order_within_1deg_to_2rev": None,
                "note": f"the fitted delay is negative ({tau_s:.3g} s): no Padé approximant of a delay"}
    f = np.linspace(f_max_hz / 200, f_max_hz, 200)
    w = 2 * math.pi * f
    out = {}
    best = None
    for n in orders:
        num, den = control.pade(tau_s, n)
        tf = control.TransferFunction(num, den)
        resp = tf(1j * w)
        err = np.degrees(np.angle(resp * np.exp(1j * w * tau_s)))
        e = float(np.max(np.abs(err)))
        out[n] = {"num": [float(v) for v in num], "den": [float(v) for v in den], "max_phase_error_deg": e}
        if best is None and e <= PADE_TOL_DEG:
            best = n
    return {"orders": out, "lowest_order_within_1deg_to_2rev": best}


def delay_transfer_function(tau_s: float, order: int = 3):
    """The delay as a python-control ``TransferFunction`` (Padé approximant of ``order``)."""
    import control

    num, den = control.pade(tau_s, order)
    return control.TransferFunction(num, den)


def analyze(result, crossover_hz=(), grid_per_sample: int = GRID_PER_SAMPLE) -> dict:
    """Fit the equivalent delay of a physics run and describe it for a control designer.

    Returns a dict with ``equivalent_delay_s``, ``delay_fit``, ``decomposition_s``,
    ``phase_loss_deg``, ``pade``, ``loes``, and (not JSON) ``_arrays`` for plots.
    """
    model = result.model
    tr = result.traces
    s = result.summary
    scn = model.scenario
    blade = scn.observer.blade - 1
    ok = tr["beta_hat_rad"].notna().to_numpy()
    t_samp = tr["t_sample_s"].to_numpy()
    t_av = tr["estimate_s"].to_numpy()[ok]
    yv = tr["beta_hat_rad"].to_numpy()[ok]
    T = float(np.median(np.diff(tr["t_sample_s"].to_numpy())))
    t_start = t_samp[0] + (s["estimate"]["transient_s"] or 0.0) + T
    t_end = min(float(t_av[-1]), scn.duration_s)
    dt = T / grid_per_sample
    t_g = uniform_grid(max(t_start, float(t_av[0])), t_end, dt)
    y_g = held(t_av, yv, t_g)

    def x_fn(t):
        return model.flap.state(t, blade)[0]

    tau_max = 6 * T + 0.01
    td = fit_time_domain(x_fn, t_g, y_g, tau_max)
    xc = fit_xcorr(x_fn, t_g, y_g, tau_max)
    omega = float(model.rotor_speed.omega(0.0))
    rev_hz = omega / (2 * math.pi)
    fd, fr = fit_frequency_domain(x_fn, t_g, y_g, (0.0, min(0.4 / T, 4 * rev_hz)))
    band = fd.extra["band_hz"]
    mask = fr.band(band[0], band[1])
    models = fit_models(fr, mask, fd.tau_s)
    taus = [td.tau_s, fd.tau_s, xc.tau_s]
    spread = (max(taus) - min(taus)) / float(np.mean(taus))

    # Equivalent-model check, in the time domain.
    ref = y_g - np.mean(y_g)
    pd = models["pure_delay"]
    y_pd = fd.gain * x_fn(t_g - fd.tau_s)
    y_pd = y_pd - np.mean(y_pd)
    lo = models["loes"]
    xd = lo["K"] * x_fn(t_g - lo["tau_s"])
    Tl = max(lo["T_s"], 1e-9)
    b = [dt / (2 * Tl + dt)] * 2
    a = [1.0, (dt - 2 * Tl) / (2 * Tl + dt)]  # bilinear 1/(Ts+1): no added delay
    y_lo = signal.lfilter(b, a, xd, zi=signal.lfilter_zi(b, a) * xd[0])[0]
    y_lo = y_lo - np.mean(y_lo)
    rel = {"pure_delay": float(np.sqrt(np.mean((ref - y_pd) ** 2)) / np.std(ref)),
           "loes": float(np.sqrt(np.mean((ref - y_lo) ** 2)) / np.std(ref))}

    # Decomposition.
    fr_frames = result.frames.set_index("frame").loc[tr["frame"][ok]]
    trig = fr_frames["trigger_s"].to_numpy()
    host = fr_frames["host_frame_s"].to_numpy()
    keep = t_samp[ok] >= t_start
    adc = float(np.mean((trig - t_samp[ok])[keep]))
    transport = float(np.mean((host - trig)[keep]))
    compute = float(np.mean((t_av - host)[keep]))
    hold = 0.5 * float(np.mean(np.diff(t_av[keep])))
    fb = fr.f_hz[mask]
    W = coherence_weight(fr.coherence[mask])
    tau_obs = float(np.average(observer_delay_s(model.observer, omega, T, fb), weights=W))
    parts = {"adc_sample_age_s": adc, "transport_s": transport, "compute_s": compute, "hold_s": hold,
             "observer_s": tau_obs}
    total = sum(parts.values())

    lat = (t_av - trig)[keep]
    f_checks = {"1/rev": rev_hz, "2/rev": 2 * rev_hz}
    for fc in crossover_hz:
        f_checks[f"{fc:g} Hz"] = float(fc)
    phase_loss = {k: 360.0 * v * fd.tau_s for k, v in f_checks.items()}
    return {
        "equivalent_delay_s": {"time_domain": td.tau_s, "frequency_domain": fd.tau_s, "xcorr": xc.tau_s,
                               "sigma": fd.sigma_s, "sigma_time_domain": td.sigma_s,
                               "methods_spread": spread},
        "delay_fit": {"band_hz": band, "cost_pure_delay": pd["cost"], "cost_loes": lo["cost"],
                      "relative_rms_error": rel, "gain": fd.gain,
                      "window_s": [float(t_g[0]), float(t_g[-1])], "grid_step_s": dt},
        "loes": lo,
        "decomposition_s": {**parts, "sum_s": total, "fitted_s": fd.tau_s, "residual_s": fd.tau_s - total},
        "latency_after_transient_s": {"mean": float(np.mean(lat)), "max": float(np.max(lat)),
                                      "jitter": float(np.max(lat) - np.min(lat))},
        "sample_period_s": T,
        "phase_loss_deg": phase_loss,
        "pade": pade_table(fd.tau_s, 2 * rev_hz),
        "_arrays": {"fr": fr, "mask": mask, "tau": fd.tau_s, "gain": fd.gain},
    }


def bode_figure(analysis: dict, title: str = ""):
    """Bode plot of estimate/true with the fitted delay (and LOES) overlaid, coherence below."""
    import matplotlib.pyplot as plt

    fr = analysis["_arrays"]["fr"]
    b = analysis["delay_fit"]["band_hz"]
    m = (fr.coherence > 0) & (fr.f_hz <= 2 * b[1])
    f = fr.f_hz[m]
    tau, K = analysis["_arrays"]["tau"], analysis["_arrays"]["gain"]
    lo = analysis["loes"]
    fig, axs = plt.subplots(3, 1, figsize=(8, 8), sharex=True, gridspec_kw={"height_ratios": [2, 2, 1]})
    axs[0].semilogx(f, fr.magnitude_db[m], label="estimate / true (simulated)")
    axs[0].semilogx(f, 20 * np.log10(np.abs(pure_delay_response(f, K, tau))), "--", label="pure delay")
    axs[0].semilogx(f, 20 * np.log10(np.abs(loes_response(f, lo["K"], lo["tau_s"], lo["T_s"]))), ":",
                    label="K e^{-τs}/(Ts+1)")
    axs[0].set_ylabel("magnitude [dB]")
    axs[0].legend(fontsize=8)
    axs[1].semilogx(f, np.degrees(np.angle(fr.H[m])), label="simulated")
    axs[1].semilogx(f, np.degrees(np.angle(pure_delay_response(f, K, tau))), "--",
                    label=f"pure delay τ = {tau * 1e3:.3f} ms")
    axs[1].set_ylabel("phase [deg]")
    axs[1].legend(fontsize=8)
    axs[2].semilogx(f, fr.coherence[m])
    axs[2].axhline(0.6, color="k", lw=0.7, ls="--")
    for ax in axs:
        ax.axvspan(b[0], b[1], color="0.9", zorder=-1)
    axs[2].set_ylabel("coherence γ²")
    axs[2].set_xlabel("frequency [Hz]")
    axs[0].set_title(title or "estimate / true flap", fontsize=10)
    fig.tight_layout()
    return fig
