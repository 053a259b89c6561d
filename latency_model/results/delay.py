"""The delay analysis of a finished run: the run's held estimate and truth handed to the pure fits.

:func:`analyze` reads what the fits need from a finished :class:`~latency_model.runner.Model` (the scenario,
the rotor speed, the observer, the flap model's truth, the traces and frames tables) and returns a typed
:class:`~latency_model.delay.report.DelayReport`; the fitting itself is :func:`latency_model.delay.analysis.fit_held`.
:func:`plant_responses` identifies the plant's responses from the same run (:mod:`latency_model.delay.plant`).
"""

from __future__ import annotations

import math

import numpy as np

from latency_model.delay import decompose as dc
from latency_model.delay.analysis import (
    METHODS,
    MIN_VALID_STRETCH_REVS,
    POINTS_PER_SAMPLE,
    SIGMA_LAG_REVS,
    bridge_held,
    excitation_note,
    fit_held,
    relative_rms,
    valid_stretch,
)
from latency_model.delay.fit import CHUNK_POINTS, HeldSignal
from latency_model.delay.models import fit_loes, fit_pure_delay
from latency_model.delay.pade import pade_table
from latency_model.delay.plant import (
    PlantCurve,
    PlantResponses,
    accel_response,
    compare_response,
    record_response,
    tpp_response,
)
from latency_model.delay.report import RECOMMENDED_METHOD, DelayReport, physical_sense, recommend
from latency_model.physics.metrics import transient_end_s
from latency_model.physics.observer import INVALID
from latency_model.results.physics import stale_omega_rows


def analyze(result, crossover_hz=(), points_per_sample: int = POINTS_PER_SAMPLE) -> DelayReport:
    """Fit the equivalent delay of a physics run and describe it for a control designer.

    **Status rule**. A record whose estimates are all VALID is fitted whole,
    after the start-up transient. Otherwise the fit uses only the longest contiguous
    stretch of VALID estimates (:func:`valid_stretch`; the updates made with an Ω the
    host later found stale, between the last 1/rev toggle and a lost-pulse declaration,
    count as not valid), after a transient measured on
    that stretch when it does not start the record (the filter restarts from rest after
    an invalid stretch), and refuses when that stretch spans less than
    :data:`MIN_VALID_STRETCH_REVS` revs, with a reason naming the stretches that were
    not valid (HELD, COASTING and REDUCED estimates are not a model of the nominal
    system's delay). Short HELD runs between VALID estimates (at most
    ``observer.hold_frames``: a lost packet) are part of the record (:func:`bridge_held`).

    Parameters
    ----------
    result : RunResult
        A finished physics run (its model, traces and frames tables, and summary).
    crossover_hz : sequence of float
        Extra frequencies at which the phase loss of the recommended delay is reported [Hz]
        (the 1/rev and 2/rev always are).
    points_per_sample : int
        Grid points per sample period of the fits' common grid [-] (the step is
        T/(m + 0.618...), incommensurate with the sample period).

    Returns
    -------
    DelayReport
        The three fits with their 1σ, the equivalent models, the decomposition and the recommendation.

    Raises
    ------
    ValueError
        When the record cannot be fitted (too short, no coherent band, no long enough valid stretch).
    """
    model = result.model
    tr = result.trace_table  # ColumnTable: columns are arrays
    scn = model.scenario
    blade = scn.observer.blade - 1
    omega = float(model.rotor_speed.omega(0.0))
    rev_hz = omega / (2 * math.pi)
    ok = ~np.isnan(tr["beta_hat_rad"])
    t_samp_all = tr["t_sample_s"]
    status = tr["status"] if "status" in tr else np.zeros(len(tr), dtype=np.int8)
    windows = getattr(model.observer, "stale_omega_s", ())
    if windows:
        # Updates with an Ω later found stale (before a lost-pulse declaration): not valid.
        status = np.where(stale_omega_rows(tr, windows) & (status == 0), INVALID, status)
    status = bridge_held(status, scn.observer.hold_frames)
    stretch_start = None
    if not (status == 0).all():
        rev_s = 1.0 / rev_hz if rev_hz > 0 else math.inf
        mask, why = valid_stretch(status, tr["estimate_s"], min_s=MIN_VALID_STRETCH_REVS * rev_s)
        if why is not None:
            raise ValueError(why)
        ok = ok & mask
        first = int(np.argmax(mask))
        if first > 0:
            stretch_start = first
    t_av = tr["estimate_s"][ok]
    yv = tr["beta_hat_rad"][ok]
    T = float(np.median(np.diff(t_samp_all)))
    # One start for every fit: the observer's slowest mode down by SETTLE_DECAY from its start
    # from rest, a sample period later (the grid must not see the first update's hold).
    settle = dc.settle_time_s(model.observer, omega, T)
    t_start = t_samp_all[0] + settle + T
    if stretch_start is not None:
        # The filter restarted at the stretch: settled from its first update, or later if the
        # measured transient there is longer.
        ts = t_samp_all[ok]
        b_true = tr["beta_true_rad"][ok]
        t_start = max(t_start, float(ts[0]) + max(settle, transient_end_s(ts, b_true, yv)) + T)
    t_end = min(float(t_av[-1]), scn.duration_s)
    tau_max = 6 * T + 0.01
    band = (0.0, min(0.4 / T, 4 * rev_hz))
    estimate = HeldSignal(t_av, yv)
    window = (max(t_start, float(t_av[0]) + T, tau_max), t_end)
    if rev_hz > 0 and not window[1] - window[0] >= MIN_VALID_STRETCH_REVS / rev_hz:
        raise ValueError(f"the record after the observer has settled ({window[0]:.4g} to {window[1]:.4g} s) is "
                         f"shorter than the {MIN_VALID_STRETCH_REVS / rev_hz:.3g} s a delay fit needs")
    # No excitation, no model: the truth must carry power inside the band a control designer
    # needs (0.2/rev to 2/rev: the paper's sweep ends at 2/rev), above the sensors' resolution.
    need = (0.2 * rev_hz, min(2 * rev_hz, 0.4 / T))
    t_chk = np.arange(window[0], window[1], T)
    why = excitation_note(t_chk, model.flap.state(t_chk, blade, accel=False)[0], need)
    if why is not None:
        raise ValueError(why)

    def truth(t):
        # In chunks: the flap model's interpolation makes a dozen temporaries per point.
        b, bd = np.empty(t.shape), np.empty(t.shape)
        for a in range(0, t.size, CHUNK_POINTS):
            sl = slice(a, a + CHUNK_POINTS)
            b[sl], bd[sl], _ = model.flap.state(t[sl], blade, accel=False)
        return b, bd

    # The truth is asked for at t − τ: keep t − τ_max at or after the start of the run.
    try:
        hf = fit_held(estimate, truth, sample_period_s=T, window_s=window, band_hz=band, tau_max_s=tau_max,
                      points_per_sample=points_per_sample,
                      sigma_lag_s=SIGMA_LAG_REVS / rev_hz if rev_hz > 0 else None)
    except ValueError as err:
        if "frequency points with coherence" in str(err):
            raise ValueError(f"not identifiable: no coherent excitation in {need[0]:.3g}-{need[1]:.3g} Hz ({err})")
        raise
    fits = hf.fits
    fd, td, xc = fits["frequency_domain"], fits["time_domain"], fits["xcorr"]
    n_ind = fd.extra["n_independent"]
    pd_model = fit_pure_delay(hf.fr, hf.mask, fd.tau_s, n_ind)
    loes0 = fit_loes(hf.fr, hf.mask, fd.tau_s, n_ind)
    halves = [fit_loes(fr_h, m_h, fd_h.tau_s, fd_h.extra["n_independent"], start=loes0)
              for fr_h, m_h, fd_h in hf.halves if m_h.sum() >= 4]
    loes = fit_loes(hf.fr, hf.mask, fd.tau_s, n_ind, halves=halves, start=loes0)
    rel = {"pure_delay": relative_rms(hf.alignment, pd_model.K, pd_model.tau_s, None),
           "loes": relative_rms(hf.alignment, loes.K, loes.tau_s, loes.T_s)}

    # Decomposition: timeline terms over the fitted window, observer and sensors per method.
    fr = result.frame_table
    rows = tr["frame"][ok]  # frame k is row k of the frames table
    trig_rows = fr["trigger_s"][rows]
    t_samp = t_samp_all[ok]
    keep = (t_samp >= t_start) & (t_av <= t_end)
    timeline = dc.timeline_terms(t_samp[keep], trig_rows[keep], fr["host_frame_s"][rows][keep], t_av[keep])
    obs = model.observer
    f_f, w_f = dc.fd_weights(hf.fr, hf.mask)
    # The least-squares methods' observer term: the filter run on the exact truth at the
    # update instants, fitted like the estimate (second order in the phase, which the
    # f² S_xx-weighted mean of the analytic delay misses at low sample rates).
    upd = ~np.isnan(tr["beta_hat_rad"])
    t_upd = t_samp_all[upd]
    # The truth at the sample instants is the traces' (the flap model asked at the same instants).
    b_obs = dc.observer_on_truth(obs, omega, t_upd, tr["beta_true_rad"][upd], tr["beta_ddot_true_rad_s2"][upd])
    # The rows fitted (ok & keep) among the updates.
    in_upd = np.flatnonzero(ok)[keep]
    pos = np.searchsorted(np.flatnonzero(upd), in_upd)
    obs_f = dc.weighted(dc.observer_delay_s(obs, omega, T, f_f), w_f)
    sync = tr[ok][keep]
    xk = sync["beta_true_rad"]
    sync_l = dc.synchronous_delay_lsq(xk, sync["beta_dot_true_rad_s"], sync["beta_hat_rad"])
    obs_l = dc.synchronous_delay_lsq(xk, sync["beta_dot_true_rad_s"], b_obs[pos])
    sync_f = dc.synchronous_delay_fd(xk, sync["beta_hat_rad"], 1.0 / T, hf.band_hz)
    if not math.isfinite(sync_f):
        sync_f = sync_l
    const = sum(timeline.values())
    by_method = {}
    for m, ob, sy in (("time_domain", obs_l, sync_l), ("frequency_domain", obs_f, sync_f), ("xcorr", obs_l, sync_l)):
        total = const + sy
        by_method[m] = {"observer_s": ob, "sensor_s": sy - ob, "sum_s": total, "fitted_s": fits[m].tau_s,
                        "residual_s": fits[m].tau_s - total}
    # The headline decomposition is that of the recommended fit, with its weighting.
    head = by_method[RECOMMENDED_METHOD]
    decomposition = {**timeline, "observer_s": head["observer_s"], "sensor_s": head["sensor_s"],
                     "sum_s": head["sum_s"], "fitted_s": head["fitted_s"], "method": RECOMMENDED_METHOD,
                     "residual_s": head["residual_s"], "by_method": by_method,
                     "weighting": {"time_domain": "f^2 S_xx(f) of the truth (observer: its filter run on the truth)",
                                   "xcorr": "f^2 S_xx(f) of the truth (observer: its filter run on the truth)",
                                   "frequency_domain": "W_gamma f^2 on the band points"}}

    lat = (t_av - trig_rows)[keep]
    f_checks = {"1/rev": rev_hz, "2/rev": 2 * rev_hz}
    for fc in crossover_hz:
        f_checks[f"{fc:g} Hz"] = float(fc)
    sig = hf.sigma_s
    taus = [fits[m].tau_s for m in METHODS]
    best = fits[RECOMMENDED_METHOD]
    nonsense = physical_sense(K=best.gain, tau_s=best.tau_s, latency_min_s=float(np.min(lat)),
                              hold_s=timeline["hold_s"])
    if nonsense is not None:
        raise ValueError(f"not identifiable: the fitted pure delay is outside physical sense ({nonsense})")
    # Its 1σ: the statistical (the residual's autocovariance) and grid-phase terms. The halves' spread is left out:
    # for a sweep the halves are different frequencies, so it measures how τ varies along the
    # band, not how far this record's τ is from another's (module docstring of delay.report).
    s_rec = math.hypot(sig[RECOMMENDED_METHOD]["statistical"], sig[RECOMMENDED_METHOD]["grid_phase"])
    rec = recommend(tau_s=best.tau_s, sigma_s=s_rec, K=best.gain, pure=pd_model,
                    loes=loes, band_hz=hf.band_hz, hold_s=timeline["hold_s"], decomposition=decomposition,
                    rev_hz=rev_hz)
    return DelayReport(
        equivalent_delay_s={"time_domain": td.tau_s, "frequency_domain": fd.tau_s, "xcorr": xc.tau_s,
                            "sigma": sig["frequency_domain"]["total"], "sigma_time_domain": sig["time_domain"]["total"],
                            "sigma_xcorr": sig["xcorr"]["total"],
                            "methods_spread": (max(taus) - min(taus)) / float(np.mean(taus))},
        sigma_components_s=sig,
        fits=fits,
        pure_delay=pd_model,
        loes=loes,
        relative_rms_error=rel,
        decomposition_s=decomposition,
        recommended=rec,
        latency_after_transient_s={"mean": float(np.mean(lat)), "max": float(np.max(lat)),
                                   "jitter": float(np.max(lat) - np.min(lat))},
        sample_period_s=T,
        window_s=(float(hf.alignment.t[0]), float(hf.alignment.t[-1])),
        grid_step_s=hf.alignment.step_s,
        phase_loss_deg={k: 360.0 * v * rec.tau_s for k, v in f_checks.items()},
        pade=pade_table(rec.tau_s, 2 * rev_hz),
        rev_hz=rev_hz,
        crossover_hz=tuple(float(c) for c in crossover_hz),
        fr=hf.fr,
        band_mask=hf.mask,
    )


def plant_responses(result, dt_s: float = 2e-3) -> PlantResponses:
    """Identify both plant responses from a chirp run and compare them with the analytic ones.

    Pitch → tip-path plane: the lateral-cyclic input and β1s of the flap model, resampled
    on a uniform grid of ``dt_s``, over the chirp's band (the top 5 % left out of the
    comparison: reached only at the end of the record). Flap → accelerometer: the true β
    and the outboard accelerometer of a blade board on the observed blade, at the sample
    instants, from 0.5 Hz to 3/rev.

    Parameters
    ----------
    result : RunResult
        A finished physics run with a chirp on ``inputs.lateral_cyclic`` (another input
        kind is analysed over 0.1 to 10 Hz).
    dt_s : float
        Grid step of the pitch → tip-path-plane record [s]; default 2 ms (250 Hz, ample
        for a sweep to 10 Hz; the band is capped at 0.4/``dt_s``).

    Returns
    -------
    PlantResponses
        Errors against the analytic responses in dB and deg, and the curves.
    """
    m = result.model
    scn = m.scenario
    omega = float(m.rotor_speed.omega(0.0))
    lat = scn.inputs.lateral_cyclic
    f_lo, f_hi = (lat.f0_hz, lat.f1_hz) if lat.kind == "chirp" else (0.1, 10.0)
    t = np.arange(0.0, scn.duration_s, dt_s)
    x = m.inputs.lateral_cyclic.value(t)
    b1s = np.empty(t.shape)
    for a in range(0, t.size, CHUNK_POINTS):  # bounded temporaries on long records
        b1s[a:a + CHUNK_POINTS] = m.flap.multiblade(t[a:a + CHUNK_POINTS])[2]
    fr_tpp = record_response(x, b1s, 1.0 / dt_s, (max(f_lo, 0.05), min(f_hi, 0.4 / dt_s)))
    H_tpp = tpp_response(m.flap.c, omega, fr_tpp.f_hz)
    # The top of the sweep is reached only at the end of the record: leave its last 5 %.
    tpp = compare_response(fr_tpp, H_tpp, (f_lo, f_lo + 0.95 * (f_hi - f_lo)))
    pitch_to_tpp = {**tpp, "input": "lateral cyclic θ1c [rad]", "output": "β1s [rad]"}
    flap_to_accel = accel = None
    tr = result.trace_table
    acc_cols = [c for c in tr.columns if c.startswith("acc_") and c.endswith("_normal_in_s2")]
    blade_boards = [b for b in scn.boards if b.mount == "blade" and b.blade == scn.observer.blade]
    if acc_cols and blade_boards:
        r_out = max(blade_boards[-1].stations_in)
        col = next((c for c in acc_cols if f"_{r_out:g}in_" in c), acc_cols[-1])
        ok = ~np.isnan(tr["beta_hat_rad"])
        ts = tr["t_sample_s"][ok]
        fs = 1.0 / float(np.median(np.diff(ts)))
        fr_acc = record_response(tr["beta_true_rad"][ok], tr[col][ok], fs, (0.5, 0.4 * fs))
        H_acc = accel_response(r_out, scn.rotor.hinge_offset_in, omega, fr_acc.f_hz)
        acc = compare_response(fr_acc, H_acc, (0.5, min(0.4 * fs, 3 * omega / (2 * math.pi))))
        zero = omega / (2 * math.pi) * math.sqrt(r_out / (r_out - scn.rotor.hinge_offset_in))
        flap_to_accel = {**acc, "station_in": r_out, "analytic_zero_hz": zero,
                         "input": "β [rad]", "output": f"{col} [in/s²]"}
        accel = PlantCurve(fr_acc, H_acc)
    return PlantResponses(pitch_to_tpp, PlantCurve(fr_tpp, H_tpp), flap_to_accel, accel)

