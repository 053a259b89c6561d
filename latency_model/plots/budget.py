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

No pyplot, no backend chosen: :func:`budget_pngs` writes the files headless.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.colors import TwoSlopeNorm

from latency_model.plots._figure import new_figure, write_png

US = 1e6


def feasibility_grid(base: dict, bauds, samples_per_rev) -> dict:
    """Hub slack [s] of the steady state on a baud × samples/rev grid (both links at each baud).

    Returns ``{"baud": array, "samples_per_rev": array, "hub_slack_s": (n_spr, n_baud) array,
    "min_baud_bps": per samples/rev (continuous, NaN if none), "rpm": float}``.
    """
    from latency_model import limits as analytic
    from latency_model.runner import Model
    from latency_model.scenario import from_dict

    basis = analytic.CycleBasis.from_model(Model(from_dict(base, {"flap.enabled": False})))
    bauds = np.asarray(bauds, dtype=float)
    spr = np.asarray(samples_per_rev, dtype=int)
    slack = np.full((spr.size, bauds.size), np.nan)
    for i, n in enumerate(spr):
        for j, b in enumerate(bauds):
            st = basis.state(baud=float(b), samples_per_rev=int(n))
            if st is not None:
                # A carry-over that grows from rev to rev overruns sooner or later, whatever
                # the slack of the first revs: shown as an overrun.
                slack[i, j] = st.hub_slack_s if st.fits or st.hub_slack_s < 0 else -abs(st.hub_slack_s)
    mins = []
    for n in spr:
        one = _with_spr(basis, int(n))
        mb = analytic.min_baud(one)
        mins.append(mb if math.isfinite(mb) else math.nan)
    return {"baud": bauds, "samples_per_rev": spr, "hub_slack_s": slack, "min_baud_bps": np.array(mins),
            "rpm": basis.rpm, "fcy_hz": from_dict(base).uart.fcy_hz, "brg_mode": from_dict(base).uart.brg_mode}


def _with_spr(basis, n: int):
    import dataclasses

    return dataclasses.replace(basis, samples_per_rev=n)


def feasibility_figure(grid: dict, *, marks: dict | None = None):
    """The feasibility map of :func:`feasibility_grid`.

    ``marks``: optional points to label, ``{label: (baud, samples_per_rev)}`` (e.g. the
    scenario's own setting and the discrete-event minimum achievable baud).
    """
    from latency_model.wire import STANDARD_BAUDS, achievable_rates

    b, n, s = grid["baud"], grid["samples_per_rev"], grid["hub_slack_s"] * US
    fig = new_figure(8.0, 5.0)
    ax = fig.add_subplot(1, 1, 1)
    # Colours span +-1 sample interval at the middle of the samples/rev range; beyond it
    # (a carry-over that grows for ever reaches seconds) they are clipped.
    lim = 60.0 / grid["rpm"] / float(np.median(n)) * US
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
    for label, (bx, nx) in (marks or {}).items():
        ax.plot(bx / 1e3, nx, "o", mfc="none", mec="k", ms=9)
        ax.annotate(label, (bx / 1e3, nx), xytext=(6, 6), textcoords="offset points", fontsize=8)
    ax.set_xscale("log")
    ax.set_xlabel("baud (both links) [kbit/s]")
    ax.set_ylabel("samples per rev [-]")
    ax.set_title(f"Feasibility at {grid['rpm']:g} rpm: hub slack, locked clock, steady state")
    ax.legend(loc="lower right", fontsize=8)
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


def blades_rows(base: dict, max_blades: int = 8) -> dict:
    """Discrete-event probes for 1 .. ``max_blades`` blades under both layout rules."""
    from latency_model.studies.budget.search import BLADE_RULES, Budget

    b = Budget(base)
    return {rule: [{"blades": k, "fits": p.fits, "hub_slack_s": p.hub_slack_s, "cycle_slack_s": p.cycle_slack_s,
                    "overruns": p.overruns} for k, p in b.blades_table(max_blades, rule)] for rule in BLADE_RULES}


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


#: Bauds of the latency/delay figure written by ``budget --plot`` [bit/s].
PLOT_BAUDS = (242105.3, 255555.6, 306666.7, 460000.0, 920000.0)


def latency_rows(base: dict, bauds=PLOT_BAUDS, duration_s: float = 4.0) -> list[dict]:
    """Runs at each baud for :func:`latency_delay_figure` (with the scenario's physics, if
    any, over ``duration_s`` of simulated time; the chirps are fitted to it)."""
    from latency_model.studies.sweep.engine import make_points, run_point

    rows = []
    for p in make_points(base, [{"uart.baud": float(b), "duration_s": duration_s} for b in bauds], seeds="scenario"):
        rows.append({"uart.baud": p.varied["uart.baud"], **run_point(base, p.overrides, "sweep")})
    return rows


def budget_pngs(base: dict, report, out_dir) -> list[Path]:
    """Write ``feasibility.png``, ``slack_vs_blades.png`` and ``latency_vs_baud.png``."""
    from latency_model.scenario import from_dict

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    scn = from_dict(base)
    n0 = scn.clock.samples_per_rev
    spr = sorted({*range(8, 4 * n0 + 1, max(1, n0 // 16)), n0})
    b0 = scn.uart.baud
    grid = feasibility_grid(base, np.geomspace(b0 / 8, b0 * 4, 160), spr)
    marks = {f"scenario ({b0 / 1e3:g} k, {n0}/rev)": (b0, n0)}
    a = report.limits.get("min_achievable_baud") if report is not None else None
    if a is not None and a.value is not None:
        marks[f"min achievable {a.value / 1e3:.1f} k (DES)"] = (a.value, n0)
    mb = report.limits.get("max_blades") if report is not None else None
    by = mb.extra.get("by_blades") if mb is not None else None
    paths = [write_png(feasibility_figure(grid, marks=marks), out / "feasibility.png"),
             write_png(blades_figure(by or blades_rows(base)), out / "slack_vs_blades.png"),
             write_png(latency_delay_figure(latency_rows(base)), out / "latency_vs_baud.png")]
    return paths
