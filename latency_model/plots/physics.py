"""The physics figures of the paper: time histories (Figures 10 and 13), correlation
cross-plots (Figures 14-17) and the observer's start-up transient (Figure 18)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from latency_model.drawing import drawer
from latency_model.physics.flap import G_IN_S2
from latency_model.plots._figure import TITLE_Y, Grid, new_subplots, write_png

#: The correlation figure's and the transient's size [in] and panels, and the ticks they usually draw [-].
CORRELATION_GRID = Grid(width_in=10, height_in=9.5, nrows=2, ncols=2, ticks=(7, 1, 11, 1))
TRANSIENT_GRID = Grid(width_in=9, height_in=4, ticks=(9, 1, 11, 1))


def history_grid(accelerometer: bool) -> Grid:
    """The time histories' size [in] and panels (:func:`history_figure`).

    Parameters
    ----------
    accelerometer : bool
        Whether the traces have an accelerometer: a third panel, and a taller figure.

    Returns
    -------
    Grid
    """
    return Grid(width_in=11, height_in=7.5 if accelerometer else 5.5, nrows=3 if accelerometer else 2, sharex=True,
                ticks=(9, 1, 7, 1))


def _deg(x):
    return np.degrees(np.asarray(x, dtype=float))


def _has_pitch_rate(model, t) -> bool:
    return bool(np.any(model.inputs.pitch_rate.value(t) != 0))


@drawer("history")
def history_figure(result):
    """Time histories: the pitch input (and the shaft pitch rate when there is one), the
    observed blade's flap and its estimate, and the outermost accelerometer's normal axis.

    Without a shaft pitch rate this is the paper's Figure 10 (the chirp on lateral cyclic);
    with one, its Figure 13 (chirp plus the toggling pitch rate).

    Parameters
    ----------
    result : RunResult
        A physics run (``result.traces`` not empty).

    Returns
    -------
    matplotlib.figure.Figure
        Panels: pitch input [deg] (and pitch rate [deg/s]), flap [deg], acceleration [g]
        (when the traces have an accelerometer), against time [s].
    """
    tr = result.trace_table  # the NumPy columns: no pandas needed to draw
    m = result.model
    t = np.asarray(tr["t_sample_s"])
    acc = [c for c in tr.columns if c.startswith("acc_") and c.endswith("_normal_in_s2")]
    fig, axs = new_subplots(history_grid(bool(acc)))
    axs[0].plot(t, _deg(m.inputs.lateral_cyclic.value(t)), lw=0.6, label="lateral cyclic θ1c")
    axs[0].set_ylabel("pitch input [deg]")
    pitch_rate = _has_pitch_rate(m, t)
    if pitch_rate:
        ax2 = axs[0].twinx()
        ax2.plot(t, _deg(m.inputs.pitch_rate.value(t)), color="C3", lw=0.8, label="shaft pitch rate")
        ax2.set_ylabel("shaft pitch rate [deg/s]", color="C3")
        ax2.legend(loc="upper right", fontsize=8)
    axs[0].legend(loc="upper left", fontsize=8)
    axs[1].plot(t, _deg(tr["beta_true_rad"]), lw=0.6, label="flap β (flap model)")
    axs[1].plot(t, _deg(tr["beta_hat_rad"]), lw=0.6, alpha=0.7, label="estimate β̂ (at its sample instant)")
    axs[1].set_ylabel("flap [deg]")
    axs[1].legend(loc="upper left", fontsize=8)
    if acc:
        axs[2].plot(t, tr[acc[-1]] / G_IN_S2, lw=0.5)
        axs[2].set_ylabel(f"{acc[-1][4:].replace('_normal_in_s2', '')}\nnormal acceleration [g]")
    axs[-1].set_xlabel("time [s]")
    which = "Figure 13: chirp plus shaft pitch rate" if pitch_rate else "Figure 10: chirp on lateral cyclic"
    axs[0].set_title(f"{m.scenario.name}: time histories (cf. paper {which})", fontsize=10, y=TITLE_Y)
    return fig


def _reconstruction_title(scn) -> str:
    """Which of the paper's reconstruction cross-plots a scenario's observer reproduces."""
    obs = scn.observer
    if obs.mode == "no_coriolis":
        return "Figure 15: reconstruction neglecting Coriolis and hub terms"
    if obs.assumed_stations_in is not None or obs.assumed_hinge_in is not None:
        return "Figure 14: reconstruction with assumed sensor positions"
    return "exact reconstruction (paper text before Figure 14; no figure)"


def _estimate_title(scn, figure: str, what: str) -> str:
    """The paper's Figures 16 and 17 use the correct model: say so when this run does not."""
    obs = scn.observer
    exact = obs.mode == "full" and obs.assumed_stations_in is None and obs.assumed_hinge_in is None
    return f"{figure}: {what}" if exact else f"{what} (paper {figure} uses the correct model)"


@drawer("correlation")
def correlation_figure(result):
    """Cross-plots of the reconstruction and the estimate against the flap model, each at
    its own sample instant, with the identity line, slope and R².

    Panels (titled with the paper figure each reproduces): reconstructed β (the paper's
    Figure 14 with a sensor-position error, Figure 15 neglecting the Coriolis terms; exact,
    and not a figure of the paper, with the correct model); estimated β̂ (Figure 16) and
    β̂̇ (Figure 17) after the observer's start-up transient; reconstructed β̈ (no figure).

    Parameters
    ----------
    result : RunResult
        A physics run.

    Returns
    -------
    matplotlib.figure.Figure
        Four panels, angles in [deg], rates in [deg/s], accelerations in [deg/s²].
    """
    tr = result.trace_table
    s = result.summary
    est = s.physics.estimate
    scn = result.model.scenario
    t = np.asarray(tr["t_sample_s"])
    after = tr[t >= t[0] + (est["transient_s"] or 0.0)]
    # Mathtext, not combining characters: a hat over a dot renders as one glyph in no font.
    panels = [
        (tr["beta_true_rad"], tr["beta_recon_rad"], r"flap $\beta$", r"reconstructed $\beta$", "deg",
         s["reconstruction"], _reconstruction_title(scn)),
        (after["beta_true_rad"], after["beta_hat_rad"], r"flap $\beta$", r"estimate $\hat{\beta}$", "deg",
         est, _estimate_title(scn, "Figure 16", "flap estimate")),
        (after["beta_dot_true_rad_s"], after["beta_dot_hat_rad_s"], r"flap rate $\dot{\beta}$",
         r"estimate $\dot{\hat{\beta}}$", "deg/s", est["beta_dot"],
         _estimate_title(scn, "Figure 17", "flap-rate estimate")),
        (tr["beta_ddot_true_rad_s2"], tr["beta_ddot_recon_rad_s2"], r"flap acceleration $\ddot{\beta}$",
         r"reconstructed $\ddot{\beta}$", "deg/s²", s["reconstruction"]["beta_ddot"],
         "reconstructed flap acceleration (no paper figure)"),
    ]
    fig, axs = new_subplots(CORRELATION_GRID)
    for ax, (x, y, xname, yname, unit, met, title) in zip(axs.ravel(), panels):
        xs, ys = _deg(x), _deg(y)
        ax.plot(xs, ys, ".", ms=1.5, alpha=0.5)
        lo, hi = np.nanmin(xs), np.nanmax(xs)
        ax.plot([lo, hi], [lo, hi], "k-", lw=0.8, label="identity")
        ax.set_xlabel(f"actual {xname} (flap model) [{unit}]")
        ax.set_ylabel(f"{yname} [{unit}]")
        ax.set_title(title, fontsize=9, y=TITLE_Y)
        ax.locator_params(axis="x", nbins=6)
        if met and met.get("r2") is not None:
            ax.text(0.03, 0.95, f"slope {met['slope']:.4f}\nR² {met['r2']:.5f}", transform=ax.transAxes,
                    va="top", fontsize=8, bbox={"fc": "w", "ec": "0.8"})
    fig.suptitle(f"{scn.name}: correlation with the flap model", fontsize=10)
    return fig


@drawer("transient")
def transient_figure(result, span_s: float = 0.6):
    """The start-up transient of the estimate: the paper's Figure 18.

    Parameters
    ----------
    result : RunResult
        A physics run.
    span_s : float
        Length of record drawn from the first sample [s].

    Returns
    -------
    matplotlib.figure.Figure
        Flap [deg] and the held estimate against time [s], the transient's end marked.
    """
    tr = result.trace_table
    t = np.asarray(tr["t_sample_s"])
    sel = t <= t[0] + span_s
    fig, ax = new_subplots(TRANSIENT_GRID)
    ax.plot(t[sel], _deg(tr["beta_true_rad"][sel]), lw=1.0, label="flap model β")
    ax.step(tr["estimate_s"][sel], _deg(tr["beta_hat_rad"][sel]), where="post", lw=0.9,
            label="held estimate β̂ (from its availability)")
    tr_s = result.summary.physics.estimate["transient_s"]
    if tr_s is not None:
        ax.axvline(t[0] + tr_s, color="k", ls="--", lw=0.8, label=f"end of transient ({tr_s * 1e3:.0f} ms)")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("flap [deg]")
    ax.legend(fontsize=8, loc="lower right")
    ax.set_title(f"{result.model.scenario.name}: start-up transient (cf. paper Figure 18)", fontsize=10, y=TITLE_Y)
    return fig


@drawer("physics_pngs")
def physics_pngs(result, out_dir) -> list[Path]:
    """Write ``history.png``, ``correlation.png`` and ``transient.png`` into ``out_dir``
    and return their paths."""
    out = Path(out_dir)
    return [write_png(make(result), out / name)
            for name, make in (("history.png", history_figure), ("correlation.png", correlation_figure),
                               ("transient.png", transient_figure))]
