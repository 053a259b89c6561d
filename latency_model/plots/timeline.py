"""The timing diagram of one frame: the simulated Figure 9 scope capture of the paper."""

from __future__ import annotations

import math

import numpy as np

from latency_model.drawing import drawer
from latency_model.plots._figure import TITLE_Y, Grid, new_subplots, write_png

_COLORS = {"hub": "#1f77b4", "host": "#7f7f7f"}
_BOARD_COLORS = ["#d62728", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#bcbd22", "#ff7f0e"]
#: Vertical position of each link's lane [-] (data coordinates of the lane axis).
_LANES = {"slipring": 1.0, "databus": 0.0}
#: Heights of the staggered labels of the vertical marks, top first [-].
_MARK_LEVELS = (1.98, 1.83, 1.68)
#: Marks closer than this fraction of the x-range get labels on different levels [-].
_MARK_MIN_SEP = 0.16
#: The timeline's size [in] and panel, and the ticks it usually draws [-].
TIMELINE_GRID = Grid(width_in=13, height_in=4.8, ticks=(9, 1, 2, 1))


def _talker_color(talker: str, boards: list[str]) -> str:
    if talker in _COLORS:
        return _COLORS[talker]
    i = boards.index(talker) if talker in boards else 0
    return _BOARD_COLORS[i % len(_BOARD_COLORS)]


def _frame_transmissions(model, link, frame: int) -> list:
    """The transmissions of ``frame`` on ``link``, in the order they were made.

    The one place that reads a link's log: every byte time the timeline draws comes from
    the :class:`~latency_model.components.links.Transmission` objects returned here."""
    return [tx for tx in link.log if tx.tag is not None and tx.tag.frame == frame]


def pick_frame(result, frame: int | None = None) -> int:
    """The frame to draw: ``frame`` if given (checked), else the second complete frame.

    Parameters
    ----------
    result : RunResult
    frame : int or None
        Frame index [-], 0 to ``len(result.frames) - 1``.

    Returns
    -------
    int
    """
    fr = result.frame_table  # the NumPy columns: no pandas needed to draw
    frames = np.asarray(fr["frame"])
    if frame is not None:
        if frame not in set(frames.tolist()):
            raise ValueError(f"frame = {frame}: allowed 0 to {len(frames) - 1}")
        return int(frame)
    ok = np.flatnonzero(~np.asarray(fr["skipped"]) & ~np.isnan(fr["host_frame_s"]))
    if ok.size == 0:
        return int(frames[0]) if len(frames) else 0
    return int(frames[ok[min(1, ok.size - 1)]])


def _stagger(xs_frac) -> list[int]:
    """A label level for each mark (x positions as fractions of the x-range, sorted):
    the lowest level no mark within ``_MARK_MIN_SEP`` to its left already uses."""
    levels: list[int] = []
    for i, x in enumerate(xs_frac):
        used = {levels[j] for j in range(i) if x - xs_frac[j] < _MARK_MIN_SEP}
        levels.append(next((k for k in range(len(_MARK_LEVELS)) if k not in used), len(levels) % len(_MARK_LEVELS)))
    return levels


@drawer("timeline")
def timeline_figure(result, frame: int | None = None):
    """The databus and slipring bytes of one frame against time, from its trigger [us].

    Each byte is a bar from its start bit to its stop bit, coloured by who sent it (on the
    slipring, relayed bytes take the colour of the board they came from). The trigger, the
    A/D sample instants, the next trigger, the host's whole-frame time and the estimate's
    availability are marked. The x-range always holds the whole cycle: when the cycle is
    longer than the frame period (an overrun) it runs past the next trigger to the frame's
    last byte. The slack, frame period minus cycle, is shaded: green when the cycle fits,
    red when it is negative.

    Parameters
    ----------
    result : RunResult
        A run with its ``model`` (the link logs).
    frame : int or None
        Frame index [-]; default :func:`pick_frame`.

    Returns
    -------
    matplotlib.figure.Figure
    """
    model = result.model
    scn = model.scenario
    boards = [b.name for b in scn.boards]
    f = pick_frame(result, frame)
    fr = result.frame_table
    k = int(np.flatnonzero(np.asarray(fr["frame"]) == f)[0])
    row = {c: v[k] for c, v in fr.items()}  # frame f's row, column by column
    t0 = float(row["trigger_s"])
    later = np.flatnonzero(np.asarray(fr["trigger_s"]) > t0)
    t_next = float(fr["trigger_s"][later[0]]) if len(later) else t0 + scn.nominal_frame_period_s
    next_skipped = bool(fr["skipped"][later[0]]) if len(later) else False
    period_s = t_next - t0
    txs = {link.name: (link, _frame_transmissions(model, link, f)) for link in (model.slipring, model.databus)}

    # The x-range: the whole frame, up to its last byte or the next trigger, whichever is later.
    ends = [t_next] + [tx.last_end_s for _, lst in txs.values() for tx in lst]
    ends += [float(row[c]) for c in ("host_frame_s", "estimate_s") if np.isfinite(row[c])]
    t_end = max(ends)
    span = t_end - t0
    lo_us, hi_us = -0.03 * span * 1e6, (span + 0.05 * span) * 1e6

    fig, ax = new_subplots(TIMELINE_GRID)
    for name, (link, lst) in txs.items():
        y = _LANES["slipring" if link is model.slipring else "databus"]  # the first port's lane
        b_us = link.timing.byte_s * 1e6
        for tx in lst:
            color = _talker_color(tx.peer if tx.kind == "relay" else tx.talker, boards)
            xs = (tx.byte_starts_s() - t0) * 1e6
            ax.broken_barh([(x, b_us * 0.92) for x in xs], (y - 0.3, 0.6), facecolors=color,
                           edgecolors="none", alpha=0.9)
            label = tx.kind.replace("_", " ") + (f" {tx.peer}" if tx.peer is not None else "")
            below = tx.kind == "reply"  # keep a reply's label clear of its request's
            ax.text(xs[0], y - 0.34 if below else y + 0.34, f"{label} ({len(tx.data)} B)",
                    fontsize=7.5, va="top" if below else "bottom")
    for j, name in enumerate(["hub"] + boards):
        cols = [c for c in fr.columns if c.startswith(f"adc_{name}_") and c.endswith("_s")]
        inst = (np.array([row[c] for c in cols], dtype=float) - t0) * 1e6
        inst = inst[np.isfinite(inst)]
        if inst.size:
            y = -0.62 - 0.1 * j
            ax.plot(inst, np.full(inst.shape, y), "|", color=_talker_color(name, boards), ms=8)
            ax.text(inst.max() + 0.005 * span * 1e6, y, f"A/D {name}", fontsize=7, va="center")

    # Slack: frame period minus cycle, from the cycle's end to the next trigger.
    cycle_s = float(row["cycle_s"])
    if math.isfinite(cycle_s):
        slack_s = period_s - cycle_s
        x_cyc, x_next = cycle_s * 1e6, period_s * 1e6
        color = "tab:green" if slack_s >= 0 else "tab:red"
        ax.axvspan(min(x_cyc, x_next), max(x_cyc, x_next), color=color, alpha=0.15, lw=0, zorder=0)
        ax.annotate("", xy=(x_next, 0.5), xytext=(x_cyc, 0.5),
                    arrowprops={"arrowstyle": "<->", "color": color, "lw": 1.0})
        text = f"slack {slack_s * 1e6:+.1f} us" + (" (overrun)" if slack_s < 0 else "")
        # Left of the span, clear of the vertical marks at its edges.
        ax.text(min(x_cyc, x_next) - 0.005 * span * 1e6, 0.5, text, color=color, fontsize=8, ha="right",
                va="center", fontweight="bold" if slack_s < 0 else "normal",
                bbox={"fc": "w", "ec": "none", "pad": 0.5})

    marks = [(0.0, "trigger"),
             (period_s * 1e6, "next trigger" + (" (skipped: hub busy)" if next_skipped else ""))]
    if np.isfinite(row["host_frame_s"]):
        marks.append(((row["host_frame_s"] - t0) * 1e6, "host has frame"))
    if np.isfinite(row["estimate_s"]):
        marks.append(((row["estimate_s"] - t0) * 1e6, "estimate"))
    marks.sort(key=lambda m: m[0])
    levels = _stagger([(x - lo_us) / (hi_us - lo_us) for x, _ in marks])
    for (x, text), lev in zip(marks, levels):
        ax.axvline(x, color="k", lw=0.8, ls="--")
        right = (x - lo_us) / (hi_us - lo_us) > 0.75  # label on the left of the line near the right edge
        ax.text(x, _MARK_LEVELS[lev], f" {text} " if not right else f"{text} ", fontsize=7.5, va="center",
                ha="right" if right else "left", bbox={"fc": "w", "ec": "none", "pad": 0.5})

    ax.set_yticks([0, 1], [f"{model.databus.name}\n(half duplex)", "slipring\n(hub -> host)"])
    ax.set_ylim(-1.05, 2.08)
    ax.set_xlim(lo_us, hi_us)
    ax.set_xlabel("time from trigger [us]")
    bauds = result.summary.timing.baud_actual
    baud = (bauds.get(model.databus.name) or bauds["databus"])["actual"]
    state = "skipped" if bool(row["skipped"]) else (f"cycle {cycle_s * 1e6:.1f} us" if math.isfinite(cycle_s)
                                                     else "incomplete")
    ax.set_title(f"{scn.name}: frame {f}; {baud:.0f} baud; {state}, frame period {period_s * 1e6:.1f} us "
                 f"(cf. paper Figure 9)", fontsize=10, y=TITLE_Y)
    names = ["hub"] + boards
    from matplotlib.patches import Rectangle

    handles = [Rectangle((0, 0), 1, 1, color=_talker_color(n, boards)) for n in names]
    ax.legend(handles, names, loc="lower right", fontsize=8, ncol=len(names))
    return fig


@drawer("timeline_png")
def timeline_png(result, path, frame: int | None = None):
    """Write :func:`timeline_figure` of ``frame`` to ``path`` (PNG) and return the path."""
    return write_png(timeline_figure(result, frame), path)
