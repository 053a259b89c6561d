"""Plots: the timing diagram of one frame (the simulated Figure 9 scope capture).

matplotlib with the Agg backend: files only, no screen needed.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

_COLORS = {"hub": "#1f77b4", "host": "#7f7f7f"}
_BOARD_COLORS = ["#d62728", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#bcbd22", "#ff7f0e"]


def _talker_color(talker: str, boards: list[str]) -> str:
    if talker in _COLORS:
        return _COLORS[talker]
    i = boards.index(talker) if talker in boards else 0
    return _BOARD_COLORS[i % len(_BOARD_COLORS)]


def pick_frame(result, frame: int | None = None) -> int:
    """The frame to draw: the one asked for, else the first taken frame after the first."""
    df = result.frames
    if frame is not None:
        if frame not in set(df["frame"]):
            raise ValueError(f"frame = {frame}: allowed 0 to {len(df) - 1}")
        return int(frame)
    ok = df[~df["skipped"] & df["host_frame_s"].notna()]
    if ok.empty:
        return int(df["frame"].iloc[0]) if len(df) else 0
    return int(ok["frame"].iloc[min(1, len(ok) - 1)])


def timeline_figure(result, frame: int | None = None):
    """A matplotlib Figure: databus and slipring bytes of one frame against time.

    Each byte is a bar from its start bit to its stop bit, coloured by who sent it
    (on the slipring, relayed bytes take the colour of the board they came from). The
    hub's trigger, the A/D sample instants, the host's whole-frame time and the
    estimate's availability are marked. Time runs from the trigger, in microseconds.
    """
    model = result.model
    scn = model.scenario
    boards = [b.name for b in scn.boards]
    f = pick_frame(result, frame)
    row = result.frames.set_index("frame").loc[f]
    t0 = float(row["trigger_s"])
    nxt = result.frames["trigger_s"]
    nxt = nxt[nxt > t0]
    t_next = float(nxt.iloc[0]) if len(nxt) else t0 + scn.nominal_frame_period_s
    lo, hi = t0 - 0.02 * (t_next - t0), t_next + 0.06 * (t_next - t0)

    fig, ax = plt.subplots(figsize=(13, 4.2))
    lanes = {"slipring": 1.0, "databus": 0.0}
    for link in (model.slipring, model.databus):
        y = lanes[link.name]
        for tx in link.log:
            if tx.last_end_s < lo or tx.first_start_s > hi:
                continue
            color = _talker_color(tx.peer if tx.kind == "relay" else tx.talker, boards)
            starts = tx.byte_starts_s()
            b = link.timing.byte_s
            xs = (starts - t0) * 1e6
            ax.broken_barh([(x, b * 1e6 * 0.92) for x in xs], (y - 0.3, 0.6), facecolors=color,
                           edgecolors="none", alpha=0.35 if tx.tag is None or tx.tag.frame != f else 0.9)
            if tx.tag is not None and tx.tag.frame == f:
                label = tx.kind.replace("_", " ")
                if tx.peer is not None:
                    label += f" {tx.peer}"
                below = tx.kind == "reply"  # keep a reply's label clear of its request's
                ax.text(xs[0], y - 0.34 if below else y + 0.34, f"{label} ({len(tx.data)} B)",
                        fontsize=7.5, va="top" if below else "bottom")
    for j, name in enumerate(["hub"] + boards):
        col = [c for c in result.frames.columns if c.startswith(f"adc_{name}_") and c.endswith("_s")]
        inst = (row[col].to_numpy(dtype=float) - t0) * 1e6
        ax.plot(inst, np.full(inst.shape, -0.62 - 0.1 * j), "|", color=_talker_color(name, boards), ms=8)
        ax.text(inst.max() + 15, -0.62 - 0.1 * j, f"A/D {name}", fontsize=7, va="center")
    marks = [(0.0, "trigger"), ((t_next - t0) * 1e6, "next trigger")]
    if np.isfinite(row["host_frame_s"]):
        marks.append(((row["host_frame_s"] - t0) * 1e6, "host has frame"))
    if np.isfinite(row["estimate_s"]):
        marks.append(((row["estimate_s"] - t0) * 1e6, "estimate"))
    for x, text in marks:
        ax.axvline(x, color="k", lw=0.8, ls="--")
        ax.text(x, 1.72, text, rotation=90, fontsize=7.5, va="top", ha="right")
    ax.set_yticks([0, 1], ["databus\n(half duplex)", "slipring\n(hub -> host)"])
    ax.set_ylim(-1.05, 1.8)
    ax.set_xlim((lo - t0) * 1e6, (hi - t0) * 1e6)
    ax.set_xlabel("time from trigger [us]")
    s = result.summary
    ax.set_title(f"{scn.name}: frame {f}; {s['baud_actual']['databus']['actual']:.0f} baud; "
                 f"cycle {row['cycle_s'] * 1e6:.1f} us of {(t_next - t0) * 1e6:.1f} us", fontsize=10)
    handles = [plt.Rectangle((0, 0), 1, 1, color=_talker_color(n, boards)) for n in ["hub"] + boards]
    ax.legend(handles, ["hub"] + boards, loc="lower right", fontsize=8, ncol=len(boards) + 1)
    fig.tight_layout()
    return fig


def timeline_png(result, path, frame: int | None = None) -> Path:
    """Write :func:`timeline_figure` to ``path``."""
    fig = timeline_figure(result, frame)
    p = Path(path)
    fig.savefig(p, dpi=120)
    plt.close(fig)
    return p


def _deg(x):
    return np.degrees(np.asarray(x, dtype=float))


def history_figure(result):
    """Time histories like the paper's Figures 10 and 13: the pitch input (and shaft pitch
    rate), the blade's flap response, and the outermost accelerometer's normal axis."""
    tr = result.traces
    m = result.model
    t = tr["t_sample_s"].to_numpy()
    fig, axs = plt.subplots(3, 1, figsize=(11, 7.5), sharex=True)
    axs[0].plot(t, _deg(m.inputs.lateral_cyclic.value(t)), lw=0.6, label="lateral cyclic θ1c")
    axs[0].set_ylabel("pitch input [deg]")
    q = _deg(m.inputs.pitch_rate.value(t))
    if np.any(q != 0):
        ax2 = axs[0].twinx()
        ax2.plot(t, q, color="C3", lw=0.8, label="shaft pitch rate")
        ax2.set_ylabel("pitch rate [deg/s]", color="C3")
    axs[0].legend(loc="upper left", fontsize=8)
    axs[1].plot(t, _deg(tr["beta_true_rad"]), lw=0.6, label="flap β (flap model)")
    axs[1].plot(t, _deg(tr["beta_hat_rad"]), lw=0.6, alpha=0.7, label="estimate β̂ (at its sample instant)")
    axs[1].set_ylabel("flap [deg]")
    axs[1].legend(loc="upper left", fontsize=8)
    acc = [c for c in tr.columns if c.startswith("acc_") and c.endswith("_normal_in_s2")]
    if acc:
        from .physics.flap import G_IN_S2
        axs[2].plot(t, tr[acc[-1]] / G_IN_S2, lw=0.5)
        axs[2].set_ylabel(f"{acc[-1][4:].replace('_normal_in_s2', '')}\nnormal accel [g]")
    axs[2].set_xlabel("time [s]")
    axs[0].set_title(f"{m.scenario.name}: time histories (cf. paper Figures 10 and 13)", fontsize=10)
    fig.tight_layout()
    return fig


def correlation_figure(result):
    """Cross-plots like the paper's Figures 14-17: reconstruction and estimate against the
    flap model, each at its own sample instant."""
    tr = result.traces
    s = result.summary
    t = tr["t_sample_s"].to_numpy()
    after = tr[t >= t[0] + (s["estimate"]["transient_s"] or 0.0)]
    panels = [
        (tr["beta_true_rad"], tr["beta_recon_rad"], "reconstructed β [deg]", True, s["reconstruction"]),
        (after["beta_true_rad"], after["beta_hat_rad"], "estimated β̂ [deg]", True, s["estimate"]),
        (after["beta_dot_true_rad_s"], after["beta_dot_hat_rad_s"], "estimated β̂̇ [deg/s]", True,
         s["estimate"]["beta_dot"]),
        (tr["beta_ddot_true_rad_s2"], tr["beta_ddot_recon_rad_s2"], "reconstructed β̈ [deg/s²]", True,
         s["reconstruction"]["beta_ddot"]),
    ]
    fig, axs = plt.subplots(2, 2, figsize=(10, 9))
    for ax, (x, y, label, deg, met) in zip(axs.ravel(), panels):
        xs, ys = (_deg(x), _deg(y)) if deg else (x, y)
        ax.plot(xs, ys, ".", ms=1.5, alpha=0.5)
        lo, hi = np.nanmin(xs), np.nanmax(xs)
        ax.plot([lo, hi], [lo, hi], "k-", lw=0.8)
        ax.set_xlabel(label.replace("reconstructed", "actual").replace("estimated", "actual")
                      .replace("β̂̇", "β̇").replace("β̂", "β"))
        ax.set_ylabel(label)
        if met and met.get("r2") is not None:
            ax.text(0.03, 0.95, f"slope {met['slope']:.4f}\nR² {met['r2']:.5f}", transform=ax.transAxes,
                    va="top", fontsize=8, bbox={"fc": "w", "ec": "0.8"})
    fig.suptitle(f"{result.model.scenario.name}: correlation (cf. paper Figures 14-17)", fontsize=10)
    fig.tight_layout()
    return fig


def transient_figure(result, span_s: float = 0.6):
    """The start-up transient of the estimate (the paper's Figure 18)."""
    tr = result.traces
    t = tr["t_sample_s"].to_numpy()
    sel = t <= t[0] + span_s
    fig, ax = plt.subplots(figsize=(9, 4))
    ax.plot(t[sel], _deg(tr["beta_true_rad"][sel]), lw=1.0, label="flap model β")
    ax.step(tr["estimate_s"][sel], _deg(tr["beta_hat_rad"][sel]), where="post", lw=0.9,
            label="held estimate β̂ (from its availability)")
    tr_s = result.summary["estimate"]["transient_s"]
    ax.axvline(t[0] + tr_s, color="k", ls="--", lw=0.8)
    ax.text(t[0] + tr_s, ax.get_ylim()[1], f" transient {tr_s * 1e3:.0f} ms", va="top", fontsize=8)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("flap [deg]")
    ax.legend(fontsize=8)
    ax.set_title(f"{result.model.scenario.name}: start-up transient (cf. paper Figure 18)", fontsize=10)
    fig.tight_layout()
    return fig


def physics_pngs(result, out_dir) -> list[Path]:
    """Write ``history.png``, ``correlation.png`` and ``transient.png``."""
    out = Path(out_dir)
    written = []
    for name, make in (("history.png", history_figure), ("correlation.png", correlation_figure),
                       ("transient.png", transient_figure)):
        fig = make(result)
        p = out / name
        fig.savefig(p, dpi=110)
        plt.close(fig)
        written.append(p)
    return written


def delay_pngs(result, out_dir) -> list[Path]:
    """Write ``bode.png`` (estimate/true with the fitted delay, coherence) and ``plant.png``
    (pitch → TPP and flap → accelerometer against their analytic responses)."""
    from .delay.fit import loes_response, pure_delay_response
    from .delay.plant import plant_figure

    rep = result.delay
    out = Path(out_dir)
    written = []
    fr, b = rep.fr, rep.fits["frequency_domain"].extra["band_hz"]
    m = (fr.coherence > 0) & (fr.f_hz <= 2 * b[1])
    f = fr.f_hz[m]
    K, tau = rep.pure_delay.K, rep.recommended.tau_s
    lo = rep.loes
    fig, axs = plt.subplots(3, 1, figsize=(8, 8), sharex=True, gridspec_kw={"height_ratios": [2, 2, 1]})
    axs[0].semilogx(f, fr.magnitude_db[m], label="estimate / true (simulated)")
    axs[0].semilogx(f, 20 * np.log10(np.abs(pure_delay_response(f, K, tau))), "--", label="pure delay")
    axs[0].semilogx(f, 20 * np.log10(np.abs(loes_response(f, lo.K, lo.tau_s, lo.T_s))), ":", label="LOES")
    axs[0].set_ylabel("magnitude [dB]")
    axs[0].legend(fontsize=8)
    axs[1].semilogx(f, np.degrees(np.angle(fr.H[m])), label="simulated")
    axs[1].semilogx(f, np.degrees(np.angle(pure_delay_response(f, K, tau))), "--", label=f"pure delay {tau * 1e3:.3f} ms")
    axs[1].set_ylabel("phase [deg]")
    axs[1].legend(fontsize=8)
    axs[2].semilogx(f, fr.coherence[m])
    axs[2].set_ylabel("coherence [-]")
    axs[2].set_xlabel("frequency [Hz]")
    fig.tight_layout()
    p = out / "bode.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    written.append(p)
    if rep.plant and rep.plant.get("_arrays"):
        fig = plant_figure(rep.plant, result.model.scenario.name)
        p = out / "plant.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        written.append(p)
    return written
