"""The delay a control designer needs, from a run: fits, decomposition, equivalents, Padé.

The estimate is the *held* signal the control law sees (each value from its availability
time to the next); the truth is the flap model's β of the observed blade, evaluated
**once** on a grid whose step is incommensurate with the sample period (see
:mod:`latency_model.delay.fit` for why). Everything is fitted after the observer's
start-up transient. :func:`fit_held` is the pure core (a held signal and a truth
callable in, three fits and their uncertainties out); :func:`latency_model.results.delay.analyze`
applies it to a finished run and returns a typed :class:`~latency_model.delay.report.DelayReport`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from latency_model.delay.fit import (
    INPUT_DYNAMIC_RANGE_DB,
    XCORR_MAX_STEP_S,
    FrequencyResponse,
    HeldSignal,
    ShiftHeld,
    fit_frequency_domain_aligned,
    fit_time_domain_linearized,
    fit_xcorr_aligned,
    incommensurate_step,
    uniform_grid,
)
from latency_model.dsp import first_order_recursion
from latency_model.physics.observer import STATUS

#: Grid points per sample period (the step is T/(m + 0.618...)) [-].
POINTS_PER_SAMPLE = 4
METHODS = ("time_domain", "frequency_domain", "xcorr")
#: Consecutive blocks of the record for the time-domain fit's batch-means 1σ
#: (:func:`~latency_model.delay.fit.fit_time_domain_linearized`), kept for comparison in the
#: fit's ``extra["sigma_batch_s"]``; the 1σ used is the residual-autocovariance one
#: (:data:`SIGMA_LAG_REVS`) [-].
SIGMA_BLOCKS = 16
#: Largest lag of the residual's autocovariance in the time-domain fit's 1σ
#: (:func:`~latency_model.delay.fit.score_variance`), in revs of the rotor [rev]: the 12-bit
#: steps reach the estimate through the observer, whose correlation dies out within about a
#: rev (its bandwidth is the 1/rev); the 1σ changes by under 2 % from 2.5 to 20 revs on the
#: paper's rig.
SIGMA_LAG_REVS = 10.0
#: Shortest stretch of VALID estimates a delay is fitted over, in revs of the rotor [rev]
#: (2 s at 300 rpm: ten periods of the 1/rev, the band's main content).
MIN_VALID_STRETCH_REVS = 10.0


#: The least RMS of the truth inside the band a delay fit needs [rad]: ten times (20 dB above)
#: the flap angle the default 12-bit, 3 g accelerometers resolve (one LSB, 1.5e-3 g, over
#: Ω²r at the paper's outboard station and 300 rpm: about 1e-4 rad).
EXCITATION_MIN_RAD = 1e-3
#: The least share of the band (in log frequency) over which the truth's power must be
#: within :data:`~latency_model.delay.fit.INPUT_DYNAMIC_RANGE_DB` of its peak there [-]:
#: a tone (a constant cyclic pitch is a 1/rev flap on the blade) fixes the phase at one
#: frequency, not a delay over a band.
EXCITATION_MIN_COVERAGE = 0.5


def excitation_note(t_s, truth, band_hz) -> str | None:
    """Why the truth does not excite ``band_hz`` over the fit window, or None when it does.

    The truth's periodogram (mean and linear trend removed, so that a slow settling of the
    coning is not counted) is summed over the band; its RMS there must reach
    :data:`EXCITATION_MIN_RAD`. Without that the estimate's response is the sensors' and the
    observer's error, not a delayed copy of anything, and a fit returns numbers without
    meaning (a gain of 25, a negative delay). And the power must be spread over the band:
    within :data:`~latency_model.delay.fit.INPUT_DYNAMIC_RANGE_DB` of its in-band peak (Hann
    periodogram, whose leakage falls fast) over at least :data:`EXCITATION_MIN_COVERAGE` of
    the band in log frequency.

    Parameters
    ----------
    t_s : numpy.ndarray, shape (n,)
        Uniform instants over the fit window [s], n ≥ 16.
    truth : numpy.ndarray, shape (n,)
        The true flap angle at them [rad].
    band_hz : (float, float)
        The band a delay fit needs [Hz].

    Returns
    -------
    str or None
        ``"not identifiable: no excitation in <band>..."`` with the input it would need, or None.

    Examples
    --------
    >>> t = np.arange(0.0, 8.0, 1 / 320)
    >>> excitation_note(t, 0.05 + 1e-6 * t, (1.0, 10.0))[:44]
    'not identifiable: no excitation in 1-10 Hz ('
    >>> excitation_note(t, 0.03 * np.sin(2 * np.pi * 3.0 * t), (1.0, 10.0))[44:100]
    'the true flap is within 40 dB of its peak over only 5 % '
    >>> sweep = 0.03 * np.sin(2 * np.pi * (0.5 * t + 0.7 * t * t))
    >>> excitation_note(t, sweep, (1.0, 10.0)) is None
    True
    """
    t = np.asarray(t_s, dtype=float)
    x = np.asarray(truth, dtype=float)
    lo, hi = float(band_hz[0]), float(band_hz[1])
    if t.size >= 16:
        A = np.column_stack([np.ones(t.size), t - t.mean()])
        r = x - A @ np.linalg.lstsq(A, x, rcond=None)[0]
        X = np.fft.rfft(r)
        f = np.fft.rfftfreq(t.size, float(t[1] - t[0]))
        p = np.abs(X) ** 2 * 2.0 / (t.size * t.size)  # the mean square per bin (one-sided)
        inband = (f >= lo) & (f <= hi) & (f > 0)
        rms = float(np.sqrt(np.sum(p[inband])))
        ph = np.abs(np.fft.rfft(r * np.hanning(t.size)))[inband] ** 2
        fb = f[inband]
        excited = ph >= ph.max() * 10 ** (-INPUT_DYNAMIC_RANGE_DB / 10) if ph.size else np.zeros(0, dtype=bool)
        coverage = float(np.sum(excited / fb) / np.sum(1.0 / fb)) if fb.size else 0.0
    else:
        rms, coverage = 0.0, 0.0
    if rms >= EXCITATION_MIN_RAD and coverage >= EXCITATION_MIN_COVERAGE:
        return None
    if rms >= EXCITATION_MIN_RAD:
        return (f"not identifiable: no excitation in {lo:.3g}-{hi:.3g} Hz (the true flap is within "
                f"{INPUT_DYNAMIC_RANGE_DB:g} dB of its peak over only {100 * coverage:.0f} % of the band in log "
                f"frequency, a tone rather than a sweep; a delay fit needs {100 * EXCITATION_MIN_COVERAGE:.0f} %); it "
                f"needs an input that sweeps that band, e.g. inputs.lateral_cyclic = {{kind = \"chirp\", amplitude = "
                f"2.0, f0_hz = {min(0.2, lo):.2g}, f1_hz = {hi:.3g}}} (deg)")
    return (f"not identifiable: no excitation in {lo:.3g}-{hi:.3g} Hz (the true flap's RMS there is {rms:.2g} rad "
            f"over the fit window, below the {EXCITATION_MIN_RAD:g} rad a delay fit needs); it needs an input that "
            f"sweeps that band, e.g. inputs.lateral_cyclic = {{kind = \"chirp\", amplitude = 2.0, f0_hz = "
            f"{min(0.2, lo):.2g}, f1_hz = {hi:.3g}}} (deg)")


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
             points_per_sample: int = POINTS_PER_SAMPLE, grid_phase: float = 0.0,
             sigma_lag_s: float | None = None) -> HeldFits:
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
    sigma_lag_s : float or None
        Largest lag of the residual's autocovariance in the time-domain fit's statistical 1σ
        [s] (:data:`SIGMA_LAG_REVS` revs in the run's analysis); None: a tenth of the window.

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
    y = al.shifted(0.0)  # the estimate on the grid (kept: the cross-correlation and the halves use it too)
    if not (np.all(np.isfinite(al.y(t + tau_max_s))) and np.all(np.isfinite(y))):
        raise ValueError("the held estimate does not cover the fit window")
    q = _decimation(al.step_s, band_hz)
    xc = fit_xcorr_aligned(al, tau_min_s, tau_max_s)
    xs, xds = (np.asarray(v, dtype=float) for v in truth(t - xc.tau_s))
    lag_s = sigma_lag_s if sigma_lag_s is not None else 0.1 * (t[-1] - t[0])
    td = fit_time_domain_linearized(y, xs, xds, xc.tau_s, block_points=max(t.size // SIGMA_BLOCKS, 1),
                                    max_lag_points=max(1, int(round(lag_s / al.step_s))))
    fd, fr = fit_frequency_domain_aligned(al, band_hz, tau0_s=xc.tau_s, iterations=4, tol_s=1e-8, decimate=q)
    fits = {"time_domain": td, "frequency_domain": fd, "xcorr": xc}
    band = fd.extra["band_hz"]
    mask = fr.band(band[0], band[1])

    # Grid phase: the time-domain fit on a grid offset by half a step.
    t_b = t + 0.5 * al.step_s
    xb, xdb = (np.asarray(v, dtype=float) for v in truth(t_b - td.tau_s))
    td_b = fit_time_domain_linearized(al.y(t_b), xb, xdb, td.tau_s)
    s_phase = abs(td_b.tau_s - td.tau_s) / math.sqrt(2.0)

    # Record length: each method on each half of the record. The halves' frequency-domain fits start at the
    # whole record's delay: the estimate shifted by it once, for both (and for the pure-delay model's residual).
    al.shifted(fd.tau_s)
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


def relative_rms(al: ShiftHeld, K: float, tau_s: float, T_s: float | None) -> float:
    """RMS of (estimate − model response to the truth) over the estimate's std [-].

    Parameters
    ----------
    al : ShiftHeld
        The held estimate aligned with the truth on the fit's grid.
    K : float
        The model's gain [-].
    tau_s : float
        The model's delay [s].
    T_s : float or None
        The LOES lag [s]; None or 0 for a pure delay.

    Returns
    -------
    float
        RMS of the residual over the standard deviation of the estimate [-] (0: the model explains it all).
    """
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


