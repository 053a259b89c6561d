"""Bode plots from plain data: estimate/true flap against its fitted delay, and the plant
responses against their analytic curves.

Only the points with coherence γ² ≥ 0.6 (CIFER practice, Tischler & Remple) are drawn on
the magnitude and phase panels, and the axis limits come from them: the incoherent
points above the chirp's band are noise and would otherwise stretch the axes. Phases are
unwrapped, so a delay reads as a straight fall, not a saw-tooth.
"""

from __future__ import annotations

import math

import numpy as np

from latency_model.delay.fit import COHERENCE_MIN
from latency_model.drawing import drawer
from latency_model.plots._figure import TITLE_Y, Grid, mark_frequencies, new_subplots, padded_limits

#: Magnitude and phase limits are padded by at least this much [dB], [deg].
MIN_PAD_DB, MIN_PAD_DEG = 0.5, 2.0
#: The Bode figure's size [in] and panels, and the ticks it usually draws (a log x axis: few major, many minor) [-].
BODE_GRID = Grid(width_in=8.5, height_in=10, nrows=4, sharex=True, height_ratios=(2, 2, 1.4, 1), ticks=(3, 17, 9, 1))


def plant_grid(columns: int) -> Grid:
    """The plant figure's size [in] and panels (:func:`plant_figure`).

    Parameters
    ----------
    columns : int
        The responses drawn, one column each [-].

    Returns
    -------
    Grid
    """
    return Grid(width_in=6.5 * columns, height_in=8, nrows=3, ncols=columns, sharex="col", squeeze=False,
                height_ratios=(2, 2, 1), ticks=(3, 21, 11, 1))


def _coherent(fr) -> np.ndarray:
    return (fr.coherence >= COHERENCE_MIN) & (fr.f_hz > 0)


def _unwrapped_deg(H) -> np.ndarray:
    return np.degrees(np.unwrap(np.angle(np.asarray(H))))


def _gapped(ok, values) -> np.ndarray:
    """``values`` (given at the coherent points) back on the whole grid, NaN elsewhere, so a
    line breaks where points were left out instead of bridging the gap."""
    out = np.full(ok.shape, np.nan)
    out[ok] = values
    return out


def _freq_marks(rev_hz, crossover_hz) -> list:
    marks = []
    if rev_hz is not None and rev_hz > 0:
        marks += [(rev_hz, "1/rev", "rev"), (2 * rev_hz, "2/rev", "rev")]
    marks += [(float(fc), f"crossover {fc:g} Hz", "crossover") for fc in crossover_hz]
    return marks


def _x_limits(f_coh, extra) -> tuple[float, float]:
    fs = np.concatenate([np.asarray(f_coh, dtype=float), np.asarray(extra, dtype=float)])
    fs = fs[np.isfinite(fs) & (fs > 0)]
    return float(fs.min()) / 1.15, float(fs.max()) * 1.15


def _set_ylim(ax, *arrays, min_pad: float) -> None:
    lim = padded_limits(*arrays, min_pad=min_pad)
    if lim is not None:
        ax.set_ylim(*lim)


def bode_figure(fr, *, band_hz, tau_s: float, gain: float, loes=None, rev_hz: float | None = None,
                crossover_hz=(), title: str = ""):
    """Bode plot of estimate/true flap with the fitted pure delay (and LOES) overlaid.

    Panels, top to bottom: magnitude [dB], unwrapped phase [deg], phase residual of the
    data against each fitted model [deg], coherence [-]. Points with γ² < 0.6 are left out
    of the first three panels and of their limits. The fit band is shaded; 1/rev, 2/rev and
    the crossover frequencies are marked.

    Parameters
    ----------
    fr : FrequencyResponse
        ``f_hz`` [Hz], complex ``H`` [-] and ``coherence`` γ² [-] of estimate/true.
    band_hz : (float, float)
        Frequency band of the delay fit [Hz].
    tau_s : float
        Fitted pure delay [s].
    gain : float
        Fitted gain K of the pure delay K e^{−τs} [-].
    loes : mapping or None
        The low-order equivalent K e^{−τs}/(Ts + 1): ``K`` [-], ``tau_s`` [s], ``T_s`` [s].
    rev_hz : float or None
        Rotor speed [Hz]; marks 1/rev and 2/rev.
    crossover_hz : sequence of float
        Crossover frequencies to mark [Hz].
    title : str

    Returns
    -------
    matplotlib.figure.Figure
    """
    ok = _coherent(fr)
    f_all = np.asarray(fr.f_hz, dtype=float)
    marks = _freq_marks(rev_hz, crossover_hz)
    x_lo, x_hi = _x_limits(f_all[ok], [*band_hz, *(m[0] for m in marks)])
    f = f_all[ok]
    H = np.asarray(fr.H)[ok]
    fm = np.geomspace(x_lo, x_hi, 400)  # the models, on a smooth grid over the shown range
    w, wm = 2 * math.pi * f, 2 * math.pi * fm
    models = [("pure delay", f"K e^(−τs): K = {gain:.4f}, τ = {tau_s * 1e3:.3f} ms", "--", "C1",
               lambda ww: np.full(ww.shape, 20 * math.log10(abs(gain))),
               lambda ww: np.degrees(-ww * tau_s) + (180.0 if gain < 0 else 0.0),
               lambda ww: gain * np.exp(-1j * ww * tau_s))]
    if loes is not None:
        K, tl, T = loes["K"], loes["tau_s"], loes["T_s"]
        models.append(("LOES", f"K e^(−τs)/(Ts+1): τ = {tl * 1e3:.3f} ms, T = {T * 1e3:.3g} ms", ":", "C2",
                       lambda ww: 20 * np.log10(abs(K) / np.abs(1 + 1j * ww * T)),
                       lambda ww: np.degrees(-ww * tl - np.arctan(ww * T)) + (180.0 if K < 0 else 0.0),
                       lambda ww: K * np.exp(-1j * ww * tl) / (1 + 1j * ww * T)))

    mag = 20 * np.log10(np.abs(H))
    phase = _unwrapped_deg(H)
    if phase.size and models:
        # The data's branch: the one nearest the pure delay at the lowest coherent frequency.
        phase += 360.0 * np.round((models[0][5](w[:1])[0] - phase[0]) / 360.0)

    fig, axs = new_subplots(BODE_GRID)
    axs[0].semilogx(f_all, _gapped(ok, mag), ".-", ms=3, lw=0.8, label=f"estimate / true (γ² ≥ {COHERENCE_MIN:g})")
    axs[1].semilogx(f_all, _gapped(ok, phase), ".-", ms=3, lw=0.8, label="estimate / true")
    mag_m, ph_m = [mag], [phase]
    for name, label, ls, color, m_db, m_deg, m_H in models:
        axs[0].semilogx(fm, m_db(wm), ls, color=color, label=label)
        axs[1].semilogx(fm, m_deg(wm), ls, color=color, label=name)
        res = np.degrees(np.angle(H / m_H(w)))
        axs[2].semilogx(f_all, _gapped(ok, res), ".-" if ls == "--" else ".:", ms=3, lw=0.8, color=color,
                        label=f"data − {name}")
        mag_m.append(m_db(w))
        ph_m.append(m_deg(w))
    _set_ylim(axs[0], *mag_m, min_pad=MIN_PAD_DB)
    _set_ylim(axs[1], *ph_m, min_pad=MIN_PAD_DEG)
    axs[2].axhline(0.0, color="k", lw=0.6)
    _set_ylim(axs[2], *[np.degrees(np.angle(H / m[6](w))) for m in models], 0.0, min_pad=MIN_PAD_DEG)

    axs[3].semilogx(f_all, fr.coherence, ".", ms=2.5, color="0.4", label="all points")
    axs[3].axhline(COHERENCE_MIN, color="k", lw=0.7, ls="--", label=f"γ² = {COHERENCE_MIN:g}")
    axs[3].set_ylim(0, 1.05)
    for i, ax in enumerate(axs):
        ax.axvspan(band_hz[0], band_hz[1], color="tab:blue", alpha=0.08, lw=0, zorder=0,
                   label=f"fit band {band_hz[0]:.2g}–{band_hz[1]:.3g} Hz" if i == 0 else None)
        ax.grid(True, which="both", lw=0.3, alpha=0.5)
    axs[-1].set_xlim(x_lo, x_hi)
    mark_frequencies(axs, marks, (x_lo, x_hi))
    axs[0].set_ylabel("magnitude [dB]")
    axs[1].set_ylabel("phase [deg]")
    axs[2].set_ylabel("phase residual [deg]")
    axs[3].set_ylabel("coherence γ² [-]")
    axs[3].set_xlabel("frequency [Hz]")
    axs[0].legend(fontsize=7.5, loc="lower left")
    axs[1].legend(fontsize=7.5, loc="lower left")
    axs[2].legend(fontsize=7.5, loc="lower left", ncol=2)
    axs[3].legend(fontsize=7.5, loc="lower left", ncol=2)
    axs[0].set_title(title or "estimate / true flap", fontsize=10, y=TITLE_Y)
    return fig


#: What each plant response is, and the paper figure it reproduces.
_PLANT_PANELS = {
    "tpp": ("lateral cyclic θ1c → tip-path plane β1s (cf. paper Figure 11)", "dB re 1 rad/rad"),
    "accel": ("flap β → outboard accelerometer (cf. paper Figure 12)", "dB re 1 in/s² per rad"),
}


def plant_figure(*, tpp=None, accel=None, rev_hz: float | None = None, accel_zero_hz: float | None = None,
                 title: str = ""):
    """Bode plots of the plant responses identified from the chirp, with the analytic ones.

    One column per response given; rows: magnitude [dB], unwrapped phase [deg], coherence
    [-]. Identified points with γ² < 0.6 are left out of the magnitude and phase panels and
    of their limits.

    Parameters
    ----------
    tpp : (FrequencyResponse, ndarray) or None
        Lateral cyclic θ1c [rad] → β1s [rad], identified and analytic (complex, at
        ``fr.f_hz``) (the paper's Figure 11).
    accel : (FrequencyResponse, ndarray) or None
        Flap β [rad] → the outboard accelerometer's normal axis [in/s²] (Figure 12).
    rev_hz : float or None
        Rotor speed [Hz]; marks 1/rev and 2/rev.
    accel_zero_hz : float or None
        The analytic zero of the accelerometer response [Hz]; marked on its column.
    title : str

    Returns
    -------
    matplotlib.figure.Figure
    """
    given = [(k, v) for k, v in (("tpp", tpp), ("accel", accel)) if v is not None]
    if not given:
        raise ValueError("plant_figure: give tpp, accel or both")
    fig, axs = new_subplots(plant_grid(len(given)))
    for j, (key, (fr, H_an)) in enumerate(given):
        col = axs[:, j]
        name, mag_unit = _PLANT_PANELS[key]
        ok = _coherent(fr)
        f_all = np.asarray(fr.f_hz, dtype=float)
        f = f_all[ok]
        H = np.asarray(fr.H)[ok]
        H_an = np.asarray(H_an)
        an_deg = _unwrapped_deg(H_an)
        ph = _unwrapped_deg(H)
        if ph.size:
            # The identified curve's branch: the one nearest the analytic at its first point.
            i0 = int(np.flatnonzero(ok)[0])
            ph += 360.0 * np.round((an_deg[i0] - ph[0]) / 360.0)
        show = (f_all >= f.min()) & (f_all <= f.max()) if f.size else np.ones(f_all.shape, bool)
        col[0].semilogx(f_all, _gapped(ok, 20 * np.log10(np.abs(H))), ".-", ms=2.5, lw=0.8,
                        label=f"identified from the chirp (γ² ≥ {COHERENCE_MIN:g})")
        col[0].semilogx(f_all, 20 * np.log10(np.abs(H_an)), "--", color="C1", label="analytic")
        col[1].semilogx(f_all, _gapped(ok, ph), ".-", ms=2.5, lw=0.8, label="identified")
        col[1].semilogx(f_all, an_deg, "--", color="C1", label="analytic")
        _set_ylim(col[0], 20 * np.log10(np.abs(H)), 20 * np.log10(np.abs(H_an[show])), min_pad=MIN_PAD_DB)
        _set_ylim(col[1], ph, an_deg[show], min_pad=MIN_PAD_DEG)
        col[2].semilogx(f_all, fr.coherence, ".", ms=2.5, color="0.4")
        col[2].axhline(COHERENCE_MIN, color="k", lw=0.7, ls="--")
        col[2].set_ylim(0, 1.05)
        marks = [m for m in _freq_marks(rev_hz, ()) if f_all.min() <= m[0] <= f_all.max()]
        if key == "accel" and accel_zero_hz is not None:
            marks.append((accel_zero_hz, f"analytic zero {accel_zero_hz:.2f} Hz", "crossover"))
        x_lim = _x_limits(f if f.size else f_all, [])
        col[2].set_xlim(*x_lim)
        mark_frequencies(col, marks, x_lim)
        for ax in col:
            ax.grid(True, which="both", lw=0.3, alpha=0.5)
        col[0].set_title(name, fontsize=10, y=TITLE_Y)
        col[0].legend(fontsize=8, loc="lower left")
        col[0].set_ylabel(f"magnitude [{mag_unit}]")
        col[1].set_ylabel("phase [deg]")
        col[2].set_ylabel("coherence γ² [-]")
        col[2].set_xlabel("frequency [Hz]")
    if title:
        fig.suptitle(title, fontsize=10)
    return fig


@drawer("delay_report")
def report_figure(report, title: str = ""):
    """The Bode plot of a delay report: estimate/true with the recommended delay and the LOES.

    Parameters
    ----------
    report : DelayReport
        The delay analysis of a run (:class:`~latency_model.delay.report.DelayReport`).
    title : str
        The figure's title.

    Returns
    -------
    matplotlib.figure.Figure
    """
    lo = report.loes
    return bode_figure(report.fr, band_hz=report.fits["frequency_domain"].extra["band_hz"],
                       tau_s=report.recommended.tau_s, gain=report.pure_delay.K,
                       loes={"K": lo.K, "tau_s": lo.tau_s, "T_s": lo.T_s}, rev_hz=report.rev_hz,
                       crossover_hz=report.crossover_hz, title=title)
