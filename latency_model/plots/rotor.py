"""Figures of the full rotor: the byte timeline of several ports relaying onto
one slipring, the multiblade estimate against truth, and the what-if curves.

Drawing only: the numbers come from a run (:class:`latency_model.RunResult`) or from
:mod:`latency_model.studies.whatif`.
"""

from __future__ import annotations

import numpy as np

from latency_model.plots._figure import new_figure

_KIND_COLOURS = {"sample_cmd": "0.6", "request": "tab:orange", "reply": "tab:blue", "hub_packet": "tab:green",
                 "relay": "tab:purple"}


def port_timeline(result, frame: int = 2):
    """The blocks of one frame on every link, one row per link (ports, then the slipring):
    who talks when, to the microsecond. ``frame`` must be a retained frame."""
    tx = result.transmissions()
    tx = tx[tx["frame"] == frame]
    if tx.empty:
        raise ValueError(f"frame {frame} has no retained blocks; run with keep_frames including it")
    links = list(dict.fromkeys(tx["link"]))
    links = [n for n in links if n != "slipring"] + ["slipring"]
    t0 = float(result.frames["trigger_s"].iloc[frame])
    fig = new_figure(9.0, 0.7 + 0.55 * len(links))
    ax = fig.add_subplot(1, 1, 1)
    for row, link in enumerate(links):
        sub = tx[tx["link"] == link]
        for _, b in sub.iterrows():
            x0, x1 = (b["start_s"] - t0) * 1e3, (b["end_s"] - t0) * 1e3
            ax.broken_barh([(x0, x1 - x0)], (row - 0.35, 0.7), color=_KIND_COLOURS.get(b["kind"], "k"),
                           edgecolor="k", linewidth=0.4)
            if b["kind"] in ("reply", "relay") and x1 - x0 > 0.05:
                ax.text(0.5 * (x0 + x1), row, str(b["talker"] if b["kind"] == "reply" else ""), ha="center",
                        va="center", fontsize=6)
    ax.set_yticks(range(len(links)), links)
    ax.set_xlabel("time after the trigger [ms]")
    period = float(result.summary.timing.frame_period_s) * 1e3
    ax.axvline(period, color="r", linestyle="--", linewidth=0.8)
    ax.text(period, len(links) - 0.5, " next trigger", color="r", fontsize=7, va="bottom")
    handles = [ax.bar(0, 0, color=c, label=k) for k, c in _KIND_COLOURS.items()]
    # Below the axes (constrained layout makes room): above them it covered the title.
    fig.legend(handles=handles, loc="outside lower center", fontsize=7, ncols=5, frameon=False)
    ax.set_title(f"frame {frame}: every port polled at once, replies relayed onto one slipring", fontsize=9)
    return fig


def multiblade_vs_truth(t_s, estimate: dict, truth: dict, compensated: dict | None = None,
                        states=("beta1c", "beta1s"), window_s: tuple | None = None):
    """The multiblade estimate (held, transform at the instant of use; and compensated)
    against the flap model's multiblade coordinates [deg]."""
    t = np.asarray(t_s)
    sel = slice(None) if window_s is None else (t >= window_s[0]) & (t <= window_s[1])
    fig = new_figure(9.0, 2.2 * len(states))
    for i, k in enumerate(states):
        ax = fig.add_subplot(len(states), 1, i + 1)
        ax.plot(t[sel], np.degrees(truth[k][sel]), "k", lw=1.2, label="flap model")
        ax.plot(t[sel], np.degrees(estimate[k][sel]), color="tab:red", lw=0.9,
                label="estimate, azimuth at use")
        if compensated is not None:
            ax.plot(t[sel], np.degrees(compensated[k][sel]), color="tab:blue", lw=0.9, ls="--",
                    label="estimate, compensated")
        ax.set_ylabel(f"{k} [deg]")
        if i == 0:  # above the axes: inside, it covered the curves
            fig.legend(*ax.get_legend_handles_labels(), loc="outside upper center", fontsize=7, ncols=3,
                       frameon=False)
    ax.set_xlabel("time [s]")
    return fig


def whatif_curves(table):
    """Minimum baud and the β1c/β1s equivalent delay against the number of blades, one
    line per layout. ``table`` is a DataFrame with ``layout``, ``blades``,
    ``min_baud_bps``, ``tau_ms``, ``coupling_deg``."""
    fig = new_figure(9.0, 3.0)
    ax1, ax2 = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    for layout, sub in table.groupby("layout"):
        ax1.plot(sub["blades"], sub["min_baud_bps"] / 1e3, "o-", label=layout)
        ax2.plot(sub["blades"], sub["tau_ms"], "o-", label=f"{layout}: delay")
    ax1.set_xlabel("instrumented blades [-]")
    ax1.set_ylabel("minimum baud [kbit/s]")
    ax1.legend(fontsize=7)
    ax2.set_xlabel("instrumented blades [-]")
    ax2.set_ylabel("β1c/β1s equivalent delay [ms]")
    ax2.legend(fontsize=7)
    return fig
