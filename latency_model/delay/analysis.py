"""The delay a control designer needs, from a run: fits, decomposition, equivalents, Padé.

The estimate is the *held* signal the control law sees (each value from its availability
time to the next); the truth is the flap model's β of the observed blade, evaluated
**once** on a grid whose step is incommensurate with the sample period (see
:mod:`latency_model.delay.fit` for why). Everything is fitted after the observer's
start-up transient. :func:`fit_held` is the pure core (a held signal and a truth
callable in, three fits and their uncertainties out); :func:`analyze` applies it to a
run and returns a typed :class:`~latency_model.delay.report.DelayReport`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from latency_model.delay import decompose as dc
from latency_model.delay.fit import (CHUNK_POINTS, FrequencyResponse, HeldSignal, ShiftHeld, fit_frequency_domain_aligned,
                  fit_time_domain_linearized, fit_xcorr_aligned, incommensurate_step, uniform_grid, XCORR_MAX_STEP_S)
from latency_model.delay.models import fit_loes, fit_pure_delay
from latency_model.delay.pade import pade_table
from latency_model.delay.report import DelayReport, recommend
from latency_model.dsp import first_order_recursion
from latency_model.physics.metrics import transient_end_s

#: Grid points per sample period (the step is T/(m + 0.618...)) [-].
POINTS_PER_SAMPLE = 4
METHODS = ("time_domain", "frequency_domain", "xcorr")
#: Shortest stretch of VALID estimates a delay is fitted over, in revs of the rotor [rev]
#: (2 s at 300 rpm: ten periods of the 1/rev, the band's main content).
MIN_VALID_STRETCH_REVS = 10.0


def valid_stretch(status, estimate_s, *, min_s: float) -> tuple[np.ndarray, str | None]:
    """The rows a delay is fitted over, by the status rule.

    Every row VALID: all of them. Otherwise the longest contiguous run of VALID rows (by
    the span of its availability instants), if it spans at least ``min_s``; else no rows
    and the reason, which names the stretches that were not valid.

    Parameters
    ----------
    status : array_like of int, shape (n,)
        Observer status per estimate, codes of
        :data:`latency_model.physics.observer.STATUS` (0 VALID).
    estimate_s : array_like of float, shape (n,)
        Availability instant of each estimate [s].
    min_s : float
        Shortest stretch a fit may use [s] (:data:`MIN_VALID_STRETCH_REVS` revs in the
        run's analysis).

    Returns
    -------
    mask : numpy.ndarray of bool, shape (n,)
        The rows to fit; all False when no stretch is long enough.
    reason : str or None
        None when rows were found, else why not (the longest stretch, and the invalid
        stretches, at most six named).

    Examples
    --------
    >>> m, why = valid_stretch([0, 0, 1, 0, 0, 0], [0.0, 1.0, 2.0, 3.0, 4.0, 5.0], min_s=1.5)
    >>> m.tolist(), why
    ([False, False, False, True, True, True], None)
    >>> valid_stretch([0, 4, 0], [0.0, 1.0, 2.0], min_s=1.5)[1]
    'the longest stretch of valid estimates spans 0 s (0 to 0 s), shorter than the 1.5 s a delay fit needs; not valid: invalid 1 to 1 s'
    """
    st = np.asarray(status)
    te = np.asarray(estimate_s, dtype=float)
    ok = st == 0
    if ok.all():
        return ok, None
    # Runs of VALID rows: starts and ends (exclusive) from the edges of the mask.
    edges = np.diff(np.concatenate(([0], ok.astype(np.int8), [0])))
    starts, ends = np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0]
    span = te[ends - 1] - te[starts] if starts.size else np.zeros(0)
    span = np.where(np.isfinite(span), span, -1.0)
    mask = np.zeros(st.size, dtype=bool)
    if starts.size and span.max() >= min_s:
        k = int(np.argmax(span))
        mask[starts[k]:ends[k]] = True
        return mask, None
    # Not valid: runs of one status, named (at most 6, then how many more).
    from latency_model.physics.observer import STATUS
    bad = np.nonzero(~ok)[0]
    runs, i = [], 0
    while i < bad.size:
        j = i
        while j + 1 < bad.size and bad[j + 1] == bad[j] + 1 and st[bad[j + 1]] == st[bad[i]]:
            j += 1
        runs.append(f"{STATUS[int(st[bad[i]])]} {te[bad[i]]:.4g} to {te[bad[j]]:.4g} s")
        i = j + 1
    more = f" and {len(runs) - 6} more" if len(runs) > 6 else ""
    if starts.size:
        k = int(np.argmax(span))
        longest = f"spans {max(span[k], 0.0):.4g} s ({te[starts[k]]:.4g} to {te[ends[k] - 1]:.4g} s)"
    else:
        longest = "is empty (no valid estimate)"
    return mask, (f"the longest stretch of valid estimates {longest}, shorter than the {min_s:.4g} s a delay "
                  f"fit needs; not valid: " + ", ".join(runs[:6]) + more)


def bridge_held(status, hold_frames: int) -> np.ndarray:
    """Statuses with every short HELD run between VALID estimates counted as VALID.

    A HELD run of at most ``hold_frames`` updates with VALID estimates on both sides is a
    frame or two whose data did not arrive (a packet rejected on a noisy slipring, a reply
    that timed out): the consumer holds the previous estimate that much longer, and the
    next update takes the data system back to normal. Those updates are part of the held
    signal the consumer uses, so a delay fitted across them is the data system's delay
    under those losses (slightly longer than without them), not a different model.
    Longer runs, and runs next to any other status, stay HELD.

    Parameters
    ----------
    status : array_like of int, shape (n,)
        Observer status per estimate (0 VALID, 1 HELD, :data:`latency_model.physics.observer.STATUS`).
    hold_frames : int
        Longest HELD run bridged [frames] (``observer.hold_frames``).

    Returns
    -------
    numpy.ndarray of int
        A copy of ``status`` with the bridged runs set to 0.

    Examples
    --------
    >>> bridge_held([0, 1, 0, 1, 1, 1, 0, 1, 2, 0], 2).tolist()
    [0, 0, 0, 1, 1, 1, 0, 1, 2, 0]
    """
    st = np.array(status, copy=True)
    held = st == 1
    if not held.any():
        return st
    edges = np.diff(np.concatenate(([0], held.astype(np.int8), [0])))
    for a, b in zip(np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0]):
        if b - a <= hold_frames and a > 0 and b < st.size and st[a - 1] == 0 and st[b] == 0:
            st[a:b] = 0
    return st


@dataclass(frozen=True)
class HeldFits:
    """The three fits of a held estimate against its truth, with their uncertainties.

    Attributes
    ----------
    fits : dict of str to DelayFit
        ``time_domain``, ``frequency_domain``, ``xcorr``.
    sigma_s : dict of str to dict
        Per method: ``statistical`` (the method's own 1σ; the cross-correlation takes the
        time-domain one), ``grid_phase`` (spread over two grid phases), ``record_length``
        (half the difference between the two halves of the record) and ``total`` (their
        root sum of squares) [s].
    fr : FrequencyResponse
        Estimate / truth (unshifted).
    mask : ndarray of bool
        The frequency-domain fit's band points.
    alignment : ShiftHeld
        Truth on the grid and the held estimate.
    halves : tuple of (FrequencyResponse, mask, DelayFit)
        The frequency-domain fit of each half of the record (for record-length spreads).
    """

    fits: dict
    sigma_s: dict
    fr: FrequencyResponse
    mask: np.ndarray
    alignment: ShiftHeld
    halves: tuple = ()

    @property
    def band_hz(self) -> list:
        return self.fits["frequency_domain"].extra["band_hz"]


def _grid(window_s, sample_period_s, points_per_sample, grid_phase):
    # Dense enough for the cross-correlation's sub-step interpolation without upsampling
    # (upsampling the box-averaged estimate biases its peak by up to ~0.2 ms).
    m = max(points_per_sample, math.ceil(sample_period_s / XCORR_MAX_STEP_S))
    dt = incommensurate_step(sample_period_s, m)
    return uniform_grid(window_s[0] + grid_phase * dt, window_s[1], dt)


def _decimation(step_s: float, band_hz) -> int:
    """The spectra need no more than ~10 points per cycle of the band's top."""
    f_hi = band_hz[1] if math.isfinite(band_hz[1]) else 0.45 / step_s
    return max(1, int(1.0 / step_s / (10.0 * f_hi)))


def fit_held(estimate: HeldSignal, truth, *, sample_period_s: float, window_s: tuple[float, float],
             band_hz: tuple[float, float], tau_max_s: float, tau_min_s: float = 0.0,
             points_per_sample: int = POINTS_PER_SAMPLE, grid_phase: float = 0.0) -> HeldFits:
    """Fit the equivalent delay of a held estimate three ways, without grid bias.

    The truth is evaluated three times in all: on the grid (for the cross-correlation and
    the frequency-domain fit, which shift the estimate exactly instead), at the grid less
    the cross-correlation's delay (one Gauss-Newton step of the time-domain fit, whose
    linearisation error is of order (ωδ)², δ a few µs: far below a nanosecond), and on a
    grid offset by half a step (the grid-phase check). The halves of the record reuse
    those arrays.

    Parameters
    ----------
    estimate : HeldSignal
        The held estimate.
    truth : callable
        ``truth(t_s) -> (x, x_dot)``: the true signal and its rate at any instants [unit, unit/s].
    sample_period_s : float
        The estimate's (median) update interval T [s]; sets the grid step
        ``T/(points_per_sample + 0.618…)`` and the width of the exact box average.
    window_s : (float, float)
        The record to fit [s]; the grid stops ``tau_max_s`` before its end so the shifted
        estimate stays inside it.
    band_hz : (float, float)
        Frequency range for the frequency-domain fit [Hz].
    tau_max_s, tau_min_s : float
        Delays searched [s].
    points_per_sample : int
        Whole grid points per sample period [-], raised if needed so the step is at most
        :data:`~latency_model.delay.fit.XCORR_MAX_STEP_S`; default :data:`POINTS_PER_SAMPLE`.
    grid_phase : float
        Offset of the grid's first point, in grid steps [-] (the result must not depend on it).

    Returns
    -------
    HeldFits

    Raises
    ------
    ValueError
        When the window holds fewer than 64 grid points, or the truth or the held
        estimate is not finite over it.
    """
    t0, t1 = float(window_s[0]), float(window_s[1]) - tau_max_s
    t = _grid((t0, t1), sample_period_s, points_per_sample, grid_phase)
    if t.size < 64:
        raise ValueError(f"the fit window {window_s} s holds {t.size} grid points: need at least 64")
    x, xd = (np.asarray(v, dtype=float) for v in truth(t))
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(xd))):
        raise ValueError("the truth is not finite over the fit window")
    al = ShiftHeld(estimate, t, x, xd, sample_period_s)
    y = al.y(t)
    if not (np.all(np.isfinite(al.y(t + tau_max_s))) and np.all(np.isfinite(y))):
        raise ValueError("the held estimate does not cover the fit window")
    q = _decimation(al.step_s, band_hz)
    xc = fit_xcorr_aligned(al, tau_min_s, tau_max_s)
    xs, xds = (np.asarray(v, dtype=float) for v in truth(t - xc.tau_s))
    td = fit_time_domain_linearized(y, xs, xds, xc.tau_s)
    fd, fr = fit_frequency_domain_aligned(al, band_hz, tau0_s=xc.tau_s, iterations=4, tol_s=1e-8, decimate=q)
    fits = {"time_domain": td, "frequency_domain": fd, "xcorr": xc}
    band = fd.extra["band_hz"]
    mask = fr.band(band[0], band[1])

    # Grid phase: the time-domain fit on a grid offset by half a step.
    t_b = t + 0.5 * al.step_s
    xb, xdb = (np.asarray(v, dtype=float) for v in truth(t_b - td.tau_s))
    td_b = fit_time_domain_linearized(al.y(t_b), xb, xdb, td.tau_s)
    s_phase = abs(td_b.tau_s - td.tau_s) / math.sqrt(2.0)

    # Record length: each method on each half of the record.
    half = t.size // 2
    halves = {m: [] for m in METHODS}
    half_responses = []
    for sl in (slice(0, half), slice(half, None)):
        part = al.part(sl)
        try:
            halves["time_domain"].append(fit_time_domain_linearized(y[sl], xs[sl], xds[sl], xc.tau_s).tau_s)
            halves["xcorr"].append(fit_xcorr_aligned(part, tau_min_s, tau_max_s).tau_s)
            fd_h, fr_h = fit_frequency_domain_aligned(part, band_hz, tau0_s=fd.tau_s, iterations=1, decimate=q)
        except ValueError:  # a half without enough coherent band
            continue
        halves["frequency_domain"].append(fd_h.tau_s)
        b_h = fd_h.extra["band_hz"]
        half_responses.append((fr_h, fr_h.band(b_h[0], b_h[1]), fd_h))
    sig = {}
    for m in METHODS:
        stat = fits[m].sigma_s if fits[m].sigma_s is not None else fits["time_domain"].sigma_s
        h = halves[m] if len(halves[m]) == 2 else halves["time_domain"]
        s_len = abs(h[0] - h[1]) / 2.0 if len(h) == 2 else 0.0
        sig[m] = {"statistical": float(stat), "grid_phase": float(s_phase), "record_length": float(s_len),
                  "total": float(math.sqrt(stat ** 2 + s_phase ** 2 + s_len ** 2))}
    return HeldFits(fits, sig, fr, mask, al, tuple(half_responses))


def _relative_rms(al: ShiftHeld, K: float, tau_s: float, T_s: float | None) -> float:
    """RMS of (estimate − model response to the truth) over the estimate's std [-]."""
    x, y = al.pair(tau_s)
    xm = K * x
    if T_s:
        dt = al.step_s
        b = [dt / (2 * T_s + dt)] * 2
        a = [1.0, (dt - 2 * T_s) / (2 * T_s + dt)]  # bilinear 1/(Ts+1): no added delay
        # lfilter(b, a, xm, zi=lfilter_zi(b, a) * xm[0]): starts in steady state at xm[0]
        u = b[0] * (xm + np.concatenate(([xm[0]], xm[:-1])))
        xm = first_order_recursion(-a[1], u, xm[0])
    r = (y - y.mean()) - (xm - xm.mean())
    return float(np.sqrt(np.mean(r * r)) / np.std(y))


def analyze(result, crossover_hz=(), points_per_sample: int = POINTS_PER_SAMPLE) -> DelayReport:
    """Fit the equivalent delay of a physics run and describe it for a control designer.

    **Status rule** (issue 7). A record whose estimates are all VALID is fitted whole,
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

    Raises ValueError when the record cannot be fitted (too short, no coherent band, no
    long enough valid stretch).
    """
    model = result.model
    tr = result.trace_table  # ColumnTable: columns are arrays
    s = result.summary
    scn = model.scenario
    blade = scn.observer.blade - 1
    omega = float(model.rotor_speed.omega(0.0))
    rev_hz = omega / (2 * math.pi)
    ok = ~np.isnan(tr["beta_hat_rad"])
    t_samp_all = tr["t_sample_s"]
    status = tr["status"] if "status" in tr else np.zeros(len(tr), dtype=np.int8)
    windows = getattr(model.observer, "stale_omega_s", ())
    if windows:
        from latency_model.physics.observer import INVALID
        from latency_model.results.physics import stale_omega_rows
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
    t_start = t_samp_all[0] + (s["estimate"]["transient_s"] or 0.0) + T
    if stretch_start is not None:
        # The filter restarted at the stretch: its own transient, from its first update.
        ts = t_samp_all[ok]
        b_true = tr["beta_true_rad"][ok]
        t_start = max(t_start, float(ts[0]) + transient_end_s(ts, b_true, yv) + T)
    t_end = min(float(t_av[-1]), scn.duration_s)
    tau_max = 6 * T + 0.01
    band = (0.0, min(0.4 / T, 4 * rev_hz))
    estimate = HeldSignal(t_av, yv)

    def truth(t):
        # In chunks: the flap model's interpolation makes a dozen temporaries per point.
        b, bd = np.empty(t.shape), np.empty(t.shape)
        for a in range(0, t.size, CHUNK_POINTS):
            sl = slice(a, a + CHUNK_POINTS)
            b[sl], bd[sl], _ = model.flap.state(t[sl], blade, accel=False)
        return b, bd

    # The truth is asked for at t − τ: keep t − τ_max at or after the start of the run.
    hf = fit_held(estimate, truth, sample_period_s=T, window_s=(max(t_start, float(t_av[0]) + T, tau_max), t_end),
                  band_hz=band, tau_max_s=tau_max, points_per_sample=points_per_sample)
    fits = hf.fits
    fd, td, xc = fits["frequency_domain"], fits["time_domain"], fits["xcorr"]
    n_ind = fd.extra["n_independent"]
    pd_model = fit_pure_delay(hf.fr, hf.mask, fd.tau_s, n_ind)
    loes0 = fit_loes(hf.fr, hf.mask, fd.tau_s, n_ind)
    halves = [fit_loes(fr_h, m_h, fd_h.tau_s, fd_h.extra["n_independent"], start=loes0)
              for fr_h, m_h, fd_h in hf.halves if m_h.sum() >= 4]
    loes = fit_loes(hf.fr, hf.mask, fd.tau_s, n_ind, halves=halves, start=loes0)
    rel = {"pure_delay": _relative_rms(hf.alignment, pd_model.K, pd_model.tau_s, None),
           "loes": _relative_rms(hf.alignment, loes.K, loes.tau_s, loes.T_s)}

    # Decomposition: timeline terms over the fitted window, observer and sensors per method.
    fr = result.frame_table
    rows = tr["frame"][ok]  # frame k is row k of the frames table
    trig_rows = fr["trigger_s"][rows]
    t_samp = t_samp_all[ok]
    keep = (t_samp >= t_start) & (t_av <= t_end)
    timeline = dc.timeline_terms(t_samp[keep], trig_rows[keep], fr["host_frame_s"][rows][keep], t_av[keep])
    obs = model.observer
    f_l, w_l = dc.lsq_weights(hf.alignment.x, hf.alignment.step_s, 0.5 / T)
    f_f, w_f = dc.fd_weights(hf.fr, hf.mask)
    obs_l = dc.weighted(dc.observer_delay_s(obs, omega, T, f_l), w_l)
    obs_f = dc.weighted(dc.observer_delay_s(obs, omega, T, f_f), w_f)
    sync = tr[ok][keep]
    xk = sync["beta_true_rad"]
    sync_l = dc.synchronous_delay_lsq(xk, sync["beta_dot_true_rad_s"], sync["beta_hat_rad"])
    sync_f = dc.synchronous_delay_fd(xk, sync["beta_hat_rad"], 1.0 / T, hf.band_hz)
    if not math.isfinite(sync_f):
        sync_f = sync_l
    const = sum(timeline.values())
    by_method = {}
    for m, ob, sy in (("time_domain", obs_l, sync_l), ("frequency_domain", obs_f, sync_f), ("xcorr", obs_l, sync_l)):
        total = const + sy
        by_method[m] = {"observer_s": ob, "sensor_s": sy - ob, "sum_s": total, "fitted_s": fits[m].tau_s,
                        "residual_s": fits[m].tau_s - total}
    decomposition = {**timeline, "observer_s": obs_f, "sensor_s": sync_f - obs_f,
                     "sum_s": by_method["frequency_domain"]["sum_s"], "fitted_s": fd.tau_s,
                     "residual_s": by_method["frequency_domain"]["residual_s"], "by_method": by_method,
                     "weighting": {"time_domain": "f^2 S_xx(f) of the truth", "xcorr": "f^2 S_xx(f) of the truth",
                                   "frequency_domain": "W_gamma f^2 on the band points"}}

    lat = (t_av - trig_rows)[keep]
    f_checks = {"1/rev": rev_hz, "2/rev": 2 * rev_hz}
    for fc in crossover_hz:
        f_checks[f"{fc:g} Hz"] = float(fc)
    sig = hf.sigma_s
    taus = [fits[m].tau_s for m in METHODS]
    rec = recommend(fd_tau_s=fd.tau_s, fd_sigma_s=sig["frequency_domain"]["total"], pure=pd_model, loes=loes,
                    band_hz=hf.band_hz, hold_s=timeline["hold_s"], decomposition=decomposition,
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
