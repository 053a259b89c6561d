"""Traces and metrics of a physics run: the estimate against the flap model's truth."""

from __future__ import annotations

import math
import warnings

import numpy as np

from latency_model.delay.fit import HeldSignal, incommensurate_step
from latency_model.delay.multiblade import fit_tpp_equivalent, mbc
from latency_model.physics.metrics import correlation, transient_end_s
from latency_model.physics.observer import COASTING, HELD, INVALID, REDUCED, STATUS, VALID
from latency_model.records import ColumnTable
from latency_model.records import column as _col
from latency_model.results.summary import PhysicsSummary

#: Rows of truth asked of the flap model at a time when building the traces.
TRUTH_CHUNK_ROWS = 16384


def traces_table(model, frames):
    """The traces as a ``pandas.DataFrame`` (:func:`trace_columns`).

    Parameters
    ----------
    model : Model
        A finished model with the flap physics.
    frames : ColumnTable
        Its frames table (:func:`latency_model.records.frame_columns`).

    Returns
    -------
    pandas.DataFrame
    """
    return trace_columns(model, frames).to_pandas()


def trace_columns(model, frames) -> ColumnTable:
    """One row per observer update (``frames``: the frames table, :func:`latency_model.records.frame_columns`).

    Columns: ``frame``; ``t_sample_s`` (mean sample instant of the accelerometers the
    observer uses: the instant its values describe); ``estimate_s`` (when the estimate
    became available: it is held from then to the next one); the true ``beta_<i>_rad``
    and ``beta_dot_<i>_rad_s`` of every blade at ``t_sample_s``; ``beta_true_rad``,
    ``beta_dot_true_rad_s``, ``beta_ddot_true_rad_s2`` of the observed blade; the sampled
    accelerometer values ``acc_<board>_<station>in_normal_in_s2`` as the host decoded them;
    ``beta_recon_rad``, ``beta_ddot_recon_rad_s2``; ``beta_hat_rad``, ``beta_dot_hat_rad_s``;
    ``omega_meas_rad_s`` and ``dt_s`` as the host measured them; ``beta_true_at_estimate_rad``
    (the truth when the estimate became available).

    Parameters
    ----------
    model : Model
        A finished model with the flap physics.
    frames : ColumnTable
        Its frames table (:func:`latency_model.records.frame_columns`).

    Returns
    -------
    ColumnTable
        One row per observer update, the columns above (SI units in their names).
    """
    obs = model.observer
    scn = model.scenario
    rec = obs.rec  # views of the observer's buffers (no copy)
    if rec["frame"].size == 0:
        return ColumnTable(rec)
    # Frame k is row k of the frames table (frames are numbered from 0 in order), so the
    # sample instants are picked by position, without an indexed copy of the table.
    rows = rec["frame"]
    cols = [f"adc_{scn.boards[bi].name}_{ch}_s" for bi, ch, _, _ in obs.channels]
    t = np.mean([_col(frames, c).astype(float, copy=False)[rows] for c in cols], axis=0)
    t = _fill_sample_instants(t, frames, cols, rows)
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
        b_all, bd_all, _ = model.flap.all_blades(t[sl], accel=False)
        for i in range(nb):
            out[f"beta_{i + 1}_rad"][sl] = b_all[:, i]
            out[f"beta_dot_{i + 1}_rad_s"][sl] = bd_all[:, i]
        b, bd, bdd = model.flap.state(t[sl], blade)
        out["beta_true_rad"][sl] = b
        out["beta_dot_true_rad_s"][sl] = bd
        out["beta_ddot_true_rad_s2"][sl] = bdd
        te_sl = te[sl]
        avail = np.isfinite(te_sl)
        if avail.all():
            out["beta_true_at_estimate_rad"][sl] = model.flap.state(te_sl, blade, accel=False)[0]
        else:  # an estimate that never became available (its frame dropped by the host) has no truth then
            at_estimate = np.full(te_sl.shape, np.nan)
            if avail.any():
                at_estimate[avail] = model.flap.state(te_sl[avail], blade, accel=False)[0]
            out["beta_true_at_estimate_rad"][sl] = at_estimate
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
    return ColumnTable(cols_out)


def _fill_sample_instants(t, frames, cols, rows):
    """Sample instants of partial frames: the mean over the channels that were sampled,
    or the frame's trigger when none was (the complete frames are left as they are)."""
    bad = ~np.isfinite(t)
    if not bad.any():
        return t
    t = t.copy()
    sub = np.array([_col(frames, c).astype(float, copy=False)[rows[bad]] for c in cols])
    with warnings.catch_warnings():  # a frame none of whose channels was sampled: NaN, then its trigger
        warnings.simplefilter("ignore", RuntimeWarning)
        alt = np.nanmean(np.where(np.isfinite(sub), sub, np.nan), axis=0) if sub.size else np.full(bad.sum(), np.nan)
    trig = _col(frames, "trigger_s").astype(float, copy=False)[rows[bad]]
    t[bad] = np.where(np.isfinite(alt), alt, trig)
    return t


def stale_omega_rows(traces, windows) -> np.ndarray:
    """Rows whose update used an Ω the host later found stale: host time ``t_host_s``
    after the last 1/rev toggle and before the lost-pulse declaration of a window of
    :attr:`~latency_model.physics.observer.KinematicObserver.stale_omega_s`.

    Parameters
    ----------
    traces : ColumnTable
        The traces table (its ``t_host_s`` column [s]).
    windows : sequence of (float, float)
        ``(last toggle, declaration)`` host times of each stale-Ω window [s].

    Returns
    -------
    ndarray of bool
        True for the rows inside a window.
    """
    th = _col(traces, "t_host_s").astype(float, copy=False)
    m = np.zeros(th.size, dtype=bool)
    for t0, t1 in windows:
        m |= (th > t0) & (th < t1)
    return m


def metric_rows(model, traces) -> np.ndarray:
    """The rows the estimate metrics and the delay fit may use (the status rule): VALID
    updates, less those made with a stale Ω before a lost-pulse declaration.

    Parameters
    ----------
    model : Model
        The finished model (its observer's stale-Ω windows).
    traces : ColumnTable
        Its traces table (the ``status`` column).

    Returns
    -------
    ndarray of bool
        True for the rows the metrics use.
    """
    valid = _col(traces, "status") == VALID
    windows = getattr(model.observer, "stale_omega_s", ())
    if windows:
        valid &= ~stale_omega_rows(traces, windows)
    return valid


#: Most accommodation events listed in the summary (the rest are counted).
MAX_SUMMARY_EVENTS = 1000


def events_summary(model) -> dict:
    """``events``: every observer's declarations in time order, as
    ``{"t_s", "frame", "blade", "channel", "event", "reason"}`` (channels failed or
    recovered, 1/rev pulses lost or measured; at most :data:`MAX_SUMMARY_EVENTS`), and
    ``events_left_off`` (how many more)."""
    observers = getattr(model, "observers", None) or {model.observer.blade: model.observer}
    rows = sorted(((t, f, b, ch, what, why) for b, o in observers.items() for t, f, ch, what, why in o.events),
                  key=lambda e: (e[1], e[2]))
    ev = [{"t_s": float(t), "frame": int(f), "blade": int(b), "channel": ch, "event": what, "reason": why}
          for t, f, b, ch, what, why in rows[:MAX_SUMMARY_EVENTS]]
    return {"events": ev, "events_left_off": max(0, len(rows) - MAX_SUMMARY_EVENTS)}


def status_summary(status, estimate_s, end_s: float) -> dict:
    """The ``estimate_status`` entry: ``counts`` (updates) and ``seconds`` (time each
    status was the one the control law held: from an update's availability to the next,
    the last to ``end_s``) per status name of :data:`~latency_model.physics.observer.STATUS`,
    and ``codes`` (name of each code).

    Parameters
    ----------
    status : array of int
        Each update's status code (:data:`~latency_model.physics.observer.STATUS`).
    estimate_s : array of float
        When each estimate became available [s].
    end_s : float
        The end of the run; the last estimate is held to it [s].

    Returns
    -------
    dict
        ``counts`` [-], ``seconds`` [s] per status name, and ``codes``.
    """
    status = np.asarray(status, dtype=np.int64)
    te = np.asarray(estimate_s, dtype=float)
    held = np.diff(np.append(te, max(float(end_s), float(te[-1]) if te.size else 0.0))) if te.size else te
    held = np.where(np.isfinite(held) & (held > 0), held, 0.0)
    counts, seconds = {}, {}
    for code, name in enumerate(STATUS):
        m = status == code
        counts[name] = int(m.sum())
        seconds[name] = float(held[m].sum())
    return {"counts": counts, "seconds": seconds, "codes": list(STATUS)}


def error_peaks(traces, t0_s: float = -math.inf, t1_s: float = math.inf) -> dict:
    """Peak |β̂ − β_true| of the flagged and of the unflagged estimates in a window [rad].

    The estimates whose availability ``estimate_s`` lies in ``[t0_s, t1_s]``: ``unflagged``
    are the VALID ones, ``flagged`` the HELD, COASTING and REDUCED ones (an INVALID
    estimate has no value). ``beta_true_rad`` is the truth at the estimate's sample
    instant, so the peaks are estimation errors, not the transport delay. Returns
    ``{"flagged": {"peak_error_rad", "n"}, "unflagged": {...}, "invalid": n}``; a peak
    with no estimates is None. For the fault table (``latency_model.studies.faults``).

    Parameters
    ----------
    traces : ColumnTable
        The traces table (``estimate_s``, ``status``, ``beta_hat_rad``, ``beta_true_rad``).
    t0_s, t1_s : float
        The window of availability times [s]; the whole run by default.

    Returns
    -------
    dict
        The peaks [rad] and counts [-] above.
    """
    te = _col(traces, "estimate_s").astype(float, copy=False)
    st = _col(traces, "status") if "status" in traces else np.zeros(te.size, dtype=np.int8)
    err = np.abs(_col(traces, "beta_hat_rad").astype(float, copy=False)
                 - _col(traces, "beta_true_rad").astype(float, copy=False))
    win = (te >= t0_s) & (te <= t1_s)

    def peak(m):
        m = m & win & np.isfinite(err)
        return {"peak_error_rad": float(err[m].max()) if m.any() else None, "n": int(m.sum())}

    return {"flagged": peak((st == HELD) | (st == COASTING) | (st == REDUCED)), "unflagged": peak(st == VALID),
            "invalid": int((win & (st == INVALID)).sum())}


def _physics_entries(model, traces) -> dict:
    """The entries of :func:`physics_summary`, by name."""
    obs = model.observer
    scn = model.scenario
    om = float(model.rotor_speed.omega(0.0))
    dt = scn.nominal_frame_period_s
    out = {"observer": obs.analysis(om if om > 0 else 1.0, dt if math.isfinite(dt) else 1e-3)}
    if traces.empty:
        out["reconstruction"] = out["estimate"] = None
        return out
    # The reconstruction divides by the host's Ω²: the updates with an assumed Ω (before
    # two 1/rev toggles, flagged) are left out of its metrics too.
    known = obs.omega_known_from_s
    # Status rule: every metric is over the VALID updates only; the others
    # (held, coasting, reduced-sensor, invalid) are counted in ``excluded_updates``.
    status = _col(traces, "status")
    valid = metric_rows(model, traces)
    all_valid = bool(valid.all())
    out["estimate_status"] = status_summary(status, _col(traces, "estimate_s"), scn.duration_s)
    out["estimate_status"].update(events_summary(model))
    vt = traces if all_valid else traces[valid]
    measured = vt if known is None else vt[_col(vt, "estimate_s") >= known]
    rec = correlation(measured["beta_true_rad"], measured["beta_recon_rad"])
    acc = correlation(measured["beta_ddot_true_rad_s2"], measured["beta_ddot_recon_rad_s2"])
    if not len(vt):
        out["reconstruction"] = out["estimate"] = None
        out["warnings"] = ["no VALID estimate: no metrics (see estimate_status)"]
        return out
    traces = vt
    t = _col(traces, "t_sample_s")
    tr = transient_end_s(t, traces["beta_true_rad"], traces["beta_hat_rad"])
    # Start-up rule: the metrics use the updates after the start-up transient AND from
    # the first one whose Ω the host measured from two 1/rev toggles (before it, Ω was
    # assumed from a 1/N-rev frame interval: flagged). A run too short to see two
    # toggles keeps the transient rule alone, and says so (``startup.omega_assumed``).
    keep = t >= t[0] + tr
    if known is not None:
        keep &= _col(traces, "estimate_s") >= known
    after = traces[keep]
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
        "excluded_updates": {**{name: n for name, n in out["estimate_status"]["counts"].items() if name != "valid"},
                             "stale_omega": int(out["estimate_status"]["counts"]["valid"] - valid.sum())},
    }
    overruns = int(model.hub.overruns)
    out["startup"] = {"omega_known_from_s": known, "omega_assumed": known is None,
                      "assumed_updates": int(sum(o.assumed_updates for o in model.observers.values())
                                             if model.observers else obs.assumed_updates),
                      "metrics_from_s": float(_col(after, "t_sample_s")[0]) if len(after) else None}
    warnings = []
    if known is None:
        warnings.append("the host never saw two 1/rev toggles: its rotor speed is assumed from a 1/N-rev "
                        "frame interval for the whole run (estimate flagged)")
    early = overruns
    if overruns and known is not None:
        # Only the overruns before Ω was measured can have made the assumed Ω wrong.
        fc = model.frames
        skipped = np.array(fc.skipped[:fc.n], dtype=bool)
        early = int((skipped & (np.array(fc.trigger_s[:fc.n]) < known)).sum())
    if early and obs.assumed_updates:
        warnings.append(f"{early} overruns: until the host had seen two 1/rev toggles "
                        f"({obs.assumed_updates} updates) its rotor speed assumed frames 1/N rev apart, which "
                        f"skipped triggers make wrong; those updates are flagged and left out of the metrics")
    if overruns and est["r2"] is not None and est["r2"] < 0.9:
        warnings.append(f"{overruns} overruns corrupt the estimate: r2 = {est['r2']:.3f} after start-up")
    if not all_valid:
        c = out["estimate_status"]["counts"]
        stale = int(c["valid"] - valid.sum())
        warnings.append("estimates flagged: " + ", ".join([f"{n} {name}" for name, n in c.items()
                                                           if name != "valid" and n]
                                                          + ([f"{stale} valid with a stale rotor speed before a "
                                                              f"lost-pulse declaration"] if stale else []))
                        + "; the estimate metrics are over the VALID updates only")
    out["warnings"] = warnings
    return out



def physics_summary(model, traces) -> PhysicsSummary:
    """The physics part of the run summary (:class:`~latency_model.results.summary.PhysicsSummary`).

    **Status rule**: the reconstruction and estimate metrics are over the VALID updates only (HELD,
    COASTING, REDUCED and INVALID ones are counted in ``estimate.excluded_updates`` and named in a warning);
    ``estimate_status`` gives the count and time of every status (:func:`status_summary`).

    Parameters
    ----------
    model : Model
        A finished model with the flap physics.
    traces : ColumnTable
        Its traces table (:func:`trace_columns`).

    Returns
    -------
    PhysicsSummary
    """
    return PhysicsSummary(**_physics_entries(model, traces))

# -- the multiblade estimate ------------------------------------------------------------
#: Grid points per sample period of the multiblade comparison (on an incommensurate grid).
MULTIBLADE_POINTS_PER_SAMPLE = 8


def _blade_rows(model, frames, obs):
    """One observer's rows: frame, mean sample instant, availability, β̂, β̂̇, β_recon."""
    rec = obs.rec
    rows = rec["frame"]
    names = [b.name for b in model.scenario.boards]
    cols = [f"adc_{names[bi]}_{ch}_s" for bi, ch, _, _ in obs.channels]
    t_sample = np.mean([_col(frames, c).astype(float, copy=False)[rows] for c in cols], axis=0)
    t_sample = _fill_sample_instants(t_sample, frames, cols, rows)
    out = {"frame": rows.copy(), "t_sample_s": t_sample, "estimate_s": rec["estimate_s"].copy(),
           "beta_hat_rad": rec["beta_hat_rad"].copy(), "beta_dot_hat_rad_s": rec["beta_dot_hat_rad_s"].copy(),
           "beta_recon_rad": rec["beta_recon_rad"].copy()}
    # The status rule: only VALID updates enter the comparison (the others read as no
    # estimate: NaN, so the held signal has no value while they are held).
    flagged = rec["status"] != VALID
    if flagged.any():
        for k in ("beta_hat_rad", "beta_dot_hat_rad_s", "beta_recon_rad"):
            out[k][flagged] = np.nan
    return out


def _mbc_rates(beta, beta_dot, psis, omega):
    """Rates of β0, β1c, β1s (and βd) from blade values and rates at azimuths ``psis`` (n, N)."""
    nb = beta.shape[1]
    om = omega[:, None]
    out = {"beta0": beta_dot.mean(axis=1),
           "beta1c": 2.0 / nb * (beta_dot * np.cos(psis) - om * beta * np.sin(psis)).sum(axis=1),
           "beta1s": 2.0 / nb * (beta_dot * np.sin(psis) + om * beta * np.cos(psis)).sum(axis=1)}
    if nb % 2 == 0:
        sign = np.where(np.arange(1, nb + 1) % 2 == 0, 1.0, -1.0)
        out["betad"] = (beta_dot * sign).mean(axis=1)
    return out


def multiblade_summary(model, frames) -> dict | None:
    """The ``multiblade`` entry of the summary (two or more instrumented blades), or None.

    The control law's view: at instants ``t`` on a grid incommensurate with the sample
    period, each blade's *held* estimate β̂_i(t) (the latest available at ``t``), then

    * the multiblade transform with the azimuth **at the instant of use**, ψ(t): the
      ``states`` (``beta0``, ``beta1c``, ``beta1s``, ``betad`` for an even number of
      blades), each with ``r2`` and ``rms_error_rad`` against the flap model's true
      multiblade coordinates at ``t`` (and ``rate`` the same for their rates), and
      ``equivalent`` {``tau_s``, ``coupling_deg``}: the fixed-frame 2×2 model
      ``β̂1c + jβ̂1s ≈ K e^{jθ} (β1c + jβ1s)(t − τ)``
      (:func:`latency_model.delay.multiblade.fit_tpp_equivalent`);
    * the **compensated** transform, with each blade's azimuth at the sample instant of
      the estimate it holds: ``equivalent_compensated`` (the rotation ≈ Ωτ is gone).

    ``reconstruction``: the RMS error of the multiblade coordinates of the blades'
    reconstructions (before the filter and the hold), at the frames' sample instants,
    against the truth there, absolute and over the truth's RMS (zero, to rounding, with
    perfect sensors and simultaneous sampling).

    **Status rule.** Only VALID estimates enter the comparison: while a blade holds a
    HELD, COASTING, REDUCED or INVALID estimate, the grid points are left out.

    **Start-up rule.** The comparison starts when every blade's observer has passed its
    start-up transient (:func:`latency_model.physics.metrics.transient_end_s` of its own
    estimate against its blade's truth, from its first estimate), and ends at the last
    instant every blade has an estimate. Multiblade coordinates need every blade: with
    some blades not instrumented the entry says so and has no states.

    Parameters
    ----------
    model : Model
        A finished model with two or more instrumented blades (one observer each).
    frames : ColumnTable
        Its frames table.

    Returns
    -------
    dict or None
        The entry above (delays [s], angles [deg], errors [rad]); None with fewer than two observers.
    """
    obs = model.observers
    if len(obs) < 2:
        return None
    flap, rs = model.flap, model.rotor_speed
    nb = flap.nb
    if sorted(obs) != list(range(1, nb + 1)):
        return {"blades_instrumented": sorted(obs), "note": f"multiblade coordinates need all {nb} blades "
                f"instrumented; only {sorted(obs)} are", "states": None, "equivalent": None,
                "equivalent_compensated": None}

    rows = {b: _blade_rows(model, frames, o) for b, o in obs.items()}
    offsets = 2.0 * math.pi * np.arange(nb) / nb
    t0s, t1s = [], []
    for b, r in rows.items():
        ok = np.isfinite(r["beta_hat_rad"])
        if ok.sum() < 8:
            return {"blades_instrumented": sorted(obs), "note": f"blade {b} has too few estimates",
                    "states": None, "equivalent": None, "equivalent_compensated": None}
        ts, te = r["t_sample_s"][ok], r["estimate_s"][ok]
        truth = flap.state(ts, b - 1, accel=False)[0]
        tr = transient_end_s(ts, truth, r["beta_hat_rad"][ok])
        t0s.append(float(te[0]) + tr)
        t1s.append(float(te[-1]))
    t0, t1 = max(t0s), min(t1s)
    period = float(np.median(np.diff(rows[1]["estimate_s"])))
    step = incommensurate_step(period, MULTIBLADE_POINTS_PER_SAMPLE)
    if not t1 > t0 + 10 * step:
        return {"blades_instrumented": sorted(obs), "note": "the run is too short after the start-up transient",
                "states": None, "equivalent": None, "equivalent_compensated": None}
    t = t0 + step * np.arange(int((t1 - t0) / step))
    held = {b: [HeldSignal(r["estimate_s"], r[k]).at(t) for k in ("beta_hat_rad", "beta_dot_hat_rad_s",
                                                                     "t_sample_s")]
            for b, r in rows.items()}
    bh = np.column_stack([held[b][0] for b in range(1, nb + 1)])
    bdh = np.column_stack([held[b][1] for b in range(1, nb + 1)])
    ts_held = np.column_stack([held[b][2] for b in range(1, nb + 1)])
    ok = np.all(np.isfinite(bh), axis=1) & np.all(np.isfinite(bdh), axis=1)
    t, bh, bdh, ts_held = t[ok], bh[ok], bdh[ok], ts_held[ok]
    psi = np.asarray(rs.psi(t), dtype=float)
    om = np.asarray(rs.omega(t), dtype=float)
    psis = psi[:, None] + offsets
    est, est_rate = mbc(bh, psi), _mbc_rates(bh, bdh, psis, om)
    b_true, bd_true, _ = flap.all_blades(t, accel=False)
    tru, tru_rate = mbc(b_true, psi), _mbc_rates(b_true, bd_true, psis, om)
    states = {}
    for k in est:
        c, cr = correlation(tru[k], est[k]), correlation(tru_rate[k], est_rate[k])
        states[k] = {"r2": c["r2"], "rms_error_rad": c["rms_error"], "relative_rms_error": c["relative_rms_error"],
                     "rate": {"r2": cr["r2"], "rms_error_rad_s": cr["rms_error"]}}

    def truth_z(tq):
        tq = np.asarray(tq, dtype=float)
        b, bd, _ = flap.all_blades(tq, accel=False)
        ps = np.asarray(rs.psi(tq), dtype=float)
        m = mbc(b, ps)
        mr = _mbc_rates(b, bd, ps[:, None] + offsets, np.asarray(rs.omega(tq), dtype=float))
        return m["beta1c"] + 1j * m["beta1s"], mr["beta1c"] + 1j * mr["beta1s"]

    lat = rows[1]["estimate_s"] - rows[1]["t_sample_s"]
    tau0 = float(np.nanmedian(lat)) + 0.5 * period
    z_use = est["beta1c"] + 1j * est["beta1s"]
    # The delays at which the truth is known over the grid: t − τ within the flap model's steps.
    bounds = (float(t[-1]) - (flap.n_steps - 1) * flap.h, float(t[0]))
    eq = fit_tpp_equivalent(t, z_use, truth_z, tau0, tau_bounds_s=bounds)
    psis_c = np.asarray(rs.psi(ts_held.ravel()), dtype=float).reshape(ts_held.shape) + offsets
    comp = mbc(bh, psis_c)
    eq_c = fit_tpp_equivalent(t, comp["beta1c"] + 1j * comp["beta1s"], truth_z, tau0, tau_bounds_s=bounds)
    # Before the filter and the hold: the reconstructions of one frame, at its sample instants.
    # The same start rule as the metrics: from the fitted window on (after the transient and
    # the first update with a measured rotor speed, which β = (Ω²β)/Ω² needs).
    common = set(rows[1]["frame"].tolist())
    for r in rows.values():
        common &= set(r["frame"][np.isfinite(r["beta_recon_rad"]) & (r["t_sample_s"] >= t[0])].tolist())
    frames_c = np.array(sorted(common), dtype=np.int64)
    recon = {}
    if frames_c.size >= 3:
        pick = {b: np.searchsorted(r["frame"], frames_c) for b, r in rows.items()}
        br = np.column_stack([rows[b]["beta_recon_rad"][pick[b]] for b in range(1, nb + 1)])
        tsr = np.column_stack([rows[b]["t_sample_s"][pick[b]] for b in range(1, nb + 1)])
        psr = np.asarray(rs.psi(tsr.ravel()), dtype=float).reshape(tsr.shape) + offsets
        truth_b = np.column_stack([flap.state(tsr[:, i], i, accel=False)[0] for i in range(nb)])
        m_r, m_t = mbc(br, psr), mbc(truth_b, psr)
        for k in m_r:
            size = float(np.sqrt(np.mean(m_t[k] ** 2)))  # RMS of the truth (β0 may be constant)
            err = float(np.sqrt(np.mean((m_r[k] - m_t[k]) ** 2)))
            # A state whose truth is zero to rounding (βd in a symmetric hover) has no
            # meaningful relative error: None, and its absolute error says it all.
            recon[k] = {"relative_rms_error": err / size if size > 1e-12 else None, "rms_error_rad": err}
    diverged = [name for name, e in (("equivalent", eq), ("equivalent_compensated", eq_c)) if e is None]
    return {"blades_instrumented": sorted(obs), "t_start_s": float(t[0]), "t_end_s": float(t[-1]),
            "grid_step_s": step, "states": states, "equivalent": None if eq is None else eq.as_dict(),
            "equivalent_compensated": None if eq_c is None else eq_c.as_dict(), "reconstruction": recon,
            **({"note": f"no {' or '.join(diverged)}: the tip-path-plane fit's delay left the record (the "
                        "estimate is not a delayed tip-path plane)"} if diverged else {}),
            # The pinned per-state keys also at the top level (beta0, beta1c, ...).
            **{k: v for k, v in states.items()}}
