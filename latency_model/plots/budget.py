"""Budget figures (``latency-model budget --plot DIR``), each a :class:`~matplotlib.figure.Figure`.

* :func:`feasibility_figure`: baud × samples per rev, coloured by the hub slack of the
  locked cycle's steady state (the closed form of :mod:`latency_model.steady_state`,
  which the discrete-event probes confirm at every limit), with the overrun boundary
  (hub slack 0) and the rates the dsPIC baud generator can make;
* :func:`blades_figure`: hub and cycle slack against the number of blades, for each bus
  layout rule (``fixed`` boards, ``replicate`` blade 1's boards on every blade), from
  discrete-event probes;
* :func:`latency_delay_figure`: latency (trigger to estimate) and the fitted equivalent
  delay against baud, from sweep rows.

The data are computed in :mod:`latency_model.studies.budget.maps`; nothing here runs a model. No pyplot, no
backend chosen: :func:`budget_pngs` writes the files headless.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from latency_model.plots._figure import new_figure, write_png
from latency_model.wire import STANDARD_BAUDS, achievable_rates

US = 1e6



def feasibility_figure(grid: dict, *, marks: dict | None = None):
    """The feasibility map of :func:`feasibility_grid`.

    ``marks``: optional points to label, ``{label: (baud, samples_per_rev)}`` (e.g. the
    scenario's own setting and the discrete-event minimum achievable baud).
    """

    b, n, s = grid["baud"], grid["samples_per_rev"], grid["hub_slack_s"] * US
    fig = new_figure(8.0, 5.0)
    ax = fig.add_subplot(1, 1, 1)
    # Colours span +-1 sample interval at the middle of the samples/rev range; beyond it
    # (a carry-over that grows for ever reaches seconds) they are clipped.
    lim = 60.0 / grid["rpm"] / float(np.median(n)) * US
    from matplotlib.colors import TwoSlopeNorm

    norm = TwoSlopeNorm(vcenter=0.0, vmin=-lim, vmax=lim)
    mesh = ax.pcolormesh(b / 1e3, n, np.clip(s, -lim, lim), cmap="RdBu", norm=norm, shading="nearest")
    fig.colorbar(mesh, ax=ax, extend="both", label="hub slack of the steady state [µs] (< 0: overruns)")
    ok = np.isfinite(grid["min_baud_bps"])
    ax.plot(grid["min_baud_bps"][ok] / 1e3, n[ok], "k-", lw=1.6, label="overrun boundary (minimum baud)")
    if grid.get("brg_mode") != "exact":
        rates = achievable_rates(b.min(), b.max(), grid["fcy_hz"], grid["brg_mode"])
        if len(rates) <= 400:
            ax.vlines(np.array(rates) / 1e3, 0, 1, transform=ax.get_xaxis_transform(), colors="0.2", lw=0.3,
                      alpha=0.35, label=f"rates the baud generator makes ({len(rates)})")
    std = [x for x in STANDARD_BAUDS if b.min() <= x <= b.max()]
    ax.plot(np.array(std) / 1e3, np.full(len(std), n.max()), "v", color="k", ms=5, clip_on=False,
            label="standard UART rates")
    # Marks are often a few per cent apart in baud (the scenario and the minimum achievable
    # baud): each label gets its own row in the infeasible (upper-left) region, in a box, with
    # a leader line to its point, so no two labels overlap whatever the points are.
    for i, (label, (bx, nx)) in enumerate(sorted((marks or {}).items(), key=lambda m: m[1])):
        ax.plot(bx / 1e3, nx, "o", mfc="none", mec="k", ms=9)
        ax.annotate(label, (bx / 1e3, nx), xytext=(-14, 34 + 22 * i), textcoords="offset points", fontsize=8,
                    ha="right", va="bottom", bbox={"boxstyle": "round,pad=0.25", "fc": "white", "ec": "0.4"},
                    arrowprops={"arrowstyle": "-", "color": "k", "lw": 0.8, "shrinkB": 5})
    ax.set_xscale("log")
    ax.set_xlim(b.min() / 1e3, b.max() / 1e3)
    ax.set_xlabel("baud (both links) [kbit/s]")
    ax.set_ylabel("samples per rev [-]")
    ax.set_title(f"Feasibility at {grid['rpm']:g} rpm: hub slack, locked clock, steady state")
    # Below the axes: inside, the legend would cover part of the map.
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=3, fontsize=8, frameon=False)
    return fig


def blades_figure(by_blades: dict):
    """Hub and cycle slack against the number of blades, one line per bus layout rule.

    ``by_blades``: ``{rule: [{"blades", "hub_slack_s", "cycle_slack_s", "fits"}, ...]}``
    (the ``max_blades`` limit's ``by_blades``, or :func:`blades_rows`)."""
    fig = new_figure(7.0, 4.2)
    ax = fig.add_subplot(1, 1, 1)
    styles = {"fixed": "o-", "replicate": "s--"}
    for rule, rows in by_blades.items():
        nb = [r["blades"] for r in rows]
        hub = [r["hub_slack_s"] * US if r["hub_slack_s"] is not None and math.isfinite(r["hub_slack_s"])
               else np.nan for r in rows]
        cyc = [r["cycle_slack_s"] * US if r["cycle_slack_s"] is not None and math.isfinite(r["cycle_slack_s"])
               else np.nan for r in rows]
        line, = ax.plot(nb, hub, styles.get(rule, "o-"), label=f"hub slack, {rule} boards")
        ax.plot(nb, cyc, styles.get(rule, "o-"), color=line.get_color(), alpha=0.45, lw=1,
                label=f"cycle slack, {rule} boards")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel("number of blades [-]")
    ax.set_ylabel("smallest slack before the next trigger [µs]")
    ax.set_title("Slack against blades (hub slack < 0: overruns)")
    ax.legend(fontsize=8)
    return fig



def latency_delay_figure(rows):
    """Latency and equivalent delay against baud from sweep (or delay-table) rows: a
    DataFrame or records with ``uart.baud``, ``latency_mean_s``, ``latency_max_s`` and,
    where the runs had physics, ``tau_frequency_domain_s`` and ``tau_sigma_s``."""
    import pandas as pd

    df = pd.DataFrame(rows).sort_values("uart.baud")
    x = df["uart.baud"].to_numpy(dtype=float) / 1e3
    fig = new_figure(7.0, 4.2)
    ax = fig.add_subplot(1, 1, 1)
    ax.plot(x, df["latency_mean_s"].to_numpy(dtype=float) * 1e3, "o-", label="latency, mean (trigger to estimate)")
    ax.plot(x, df["latency_max_s"].to_numpy(dtype=float) * 1e3, "^:", label="latency, max")
    if "tau_frequency_domain_s" in df and df["tau_frequency_domain_s"].notna().any():
        tau = df["tau_frequency_domain_s"].to_numpy(dtype=float) * 1e3
        sig = df["tau_sigma_s"].to_numpy(dtype=float) * 1e3 if "tau_sigma_s" in df else None
        ax.errorbar(x, tau, yerr=sig, fmt="s-", capsize=3, label="equivalent pure delay (frequency domain, 1σ)")
    if "overruns" in df:
        over = df["overruns"].to_numpy() > 0
        if over.any():
            ax.plot(x[over], df["latency_mean_s"].to_numpy(dtype=float)[over] * 1e3, "x", color="r", ms=9,
                    label="overruns at this baud")
    ax.set_xscale("log")
    ax.set_xlabel("baud (both links) [kbit/s]")
    ax.set_ylabel("delay [ms]")
    ax.set_title("Latency and equivalent delay against baud")
    ax.legend(fontsize=8)
    return fig


def budget_pngs(data, out_dir) -> list[Path]:
    """Write ``feasibility.png``, ``slack_vs_blades.png`` and ``latency_vs_baud.png`` into ``out_dir``.

    Parameters
    ----------
    data : BudgetFigureData
        What to draw (:func:`latency_model.studies.budget.maps.budget_figure_data`).
    out_dir : str or Path
        The directory (created if missing).

    Returns
    -------
    list of Path
        The three files written.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return [write_png(feasibility_figure(data.grid, marks=data.marks), out / "feasibility.png"),
            write_png(blades_figure(data.by_blades), out / "slack_vs_blades.png"),
            write_png(latency_delay_figure(data.latency), out / "latency_vs_baud.png")]
