"""The failure-mode figure: the estimate against the truth around each injected fault,
with the estimate's status and the host's frames (computing stays in
:mod:`latency_model.studies.faults`; this module only draws)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from latency_model.physics.observer import STATUS
from latency_model.plots._figure import new_figure, padded_limits, png_setup, write_png
from latency_model.records import column
from latency_model.results.files import write_in_parallel

#: Colours of the estimate statuses (valid, held, coasting, reduced sensor set, invalid).
STATUS_COLOURS = ("none", "#f4d35e", "#ee964b", "#8ecae6", "#d62828")


def fault_figure(result, *, fault: int | None = None, margin_s: float = 0.5):
    """The estimate, its error and its status around one fault (or the whole run).

    Parameters
    ----------
    result : RunResult
        A physics run of a scenario with ``[[faults]]``.
    fault : int, optional
        Index of the fault to centre on; default the whole record.
    margin_s : float
        Time shown before the fault's start and after its end [s].

    Returns
    -------
    matplotlib.figure.Figure
        Panels against time [s]: flap β and estimate β̂ [deg] with the flagged stretches
        shaded by status; the estimate error |β̂ − β| [deg] (log scale); the host's frame
        status per trigger (complete, partial, none, dropped).
    """
    tr = result.trace_table  # (its NumPy columns: drawing it needs no pandas)
    if tr is None or tr.empty:
        raise ValueError("the fault figure needs a physics run (flap.enabled = true)")
    scn = result.model.scenario
    faults = list(getattr(scn, "faults", None) or [])
    t = np.asarray(column(tr, "estimate_s"), dtype=float)
    status = np.asarray(column(tr, "status")) if "status" in tr.columns else np.zeros(len(tr), dtype=np.int8)
    lo, hi = float(np.nanmin(t)), float(np.nanmax(t))
    if fault is not None:
        if not 0 <= fault < len(faults):
            raise ValueError(f"fault = {fault!r}: the scenario has {len(faults)} faults (0..{len(faults) - 1})")
        f = faults[fault]
        start = float(f.start_s)
        end = float(scn.duration_s) if f.duration_s is None else start + float(f.duration_s)
        lo, hi = max(lo, start - margin_s), min(hi, end + margin_s)
    sel = (t >= lo) & (t <= hi)
    ts = t[sel]
    beta = np.degrees(np.asarray(column(tr, "beta_true_rad"), dtype=float)[sel])
    bhat = np.degrees(np.asarray(column(tr, "beta_hat_rad"), dtype=float)[sel])
    st = status[sel]
    names = tuple(STATUS)
    fig = new_figure(11, 7.5)
    axs = fig.subplots(3, 1, sharex=True, gridspec_kw={"height_ratios": [3, 2, 1.2]})
    axs[0].plot(ts, beta, lw=0.7, color="k", label="flap β (flap model)")
    axs[0].plot(ts, bhat, lw=0.7, color="C0", alpha=0.8, label="estimate β̂ (held from its availability)",
                drawstyle="steps-post")
    # Shade each run of one flagged status.
    shaded = set()
    if ts.size:
        change = np.nonzero(np.diff(st.astype(int)))[0] + 1
        bounds = np.concatenate([[0], change, [ts.size]])
        for a, b in zip(bounds[:-1], bounds[1:]):
            code = int(st[a])
            if code == 0:
                continue
            t_end = ts[b] if b < ts.size else ts[-1]
            lab = names[code] if code not in shaded else None
            shaded.add(code)
            for ax in axs[:2]:
                ax.axvspan(ts[a], t_end, color=STATUS_COLOURS[code], alpha=0.45, lw=0,
                           label=lab if ax is axs[0] else None)
    for i, f in enumerate(faults):
        start = float(f.start_s)
        if lo <= start <= hi:
            axs[0].axvline(start, color="C3", ls="--", lw=0.9)
            axs[0].annotate(f"fault {i}: {f.kind} ({f.target})", (start, 1.0), xycoords=("data", "axes fraction"),
                            xytext=(3, -12), textcoords="offset points", fontsize=8, color="C3")
    lim = padded_limits(beta, bhat[np.isfinite(bhat)] if np.isfinite(bhat).any() else beta, min_pad=0.1)
    if lim is not None:
        axs[0].set_ylim(*lim)
    axs[0].set_ylabel("flap [deg]")
    # Above the axes (constrained layout makes room): inside, it covered the estimate's excursions.
    fig.legend(*axs[0].get_legend_handles_labels(), loc="outside upper center", fontsize=8, ncols=5, frameon=False)
    err = np.abs(bhat - beta)
    axs[1].semilogy(ts, np.where(err > 0, err, np.nan), lw=0.6, color="C0")
    axs[1].set_ylabel("|β̂ − β| [deg]")
    fr = result.frame_table
    trig = np.asarray(column(fr, "trigger_s"), dtype=float)
    fsel = (trig >= lo) & (trig <= hi)
    if "host_status" in fr.columns:
        hs = np.asarray(column(fr, "host_status"))[fsel]
        skipped = np.asarray(column(fr, "skipped"))[fsel].astype(bool)
        code = np.where(skipped, 4, hs)
        labels = ("none", "complete", "partial", "dropped (stale)", "skipped")
        axs[2].plot(trig[fsel], code, ".", ms=2, color="C2")
        axs[2].set_yticks(range(5), labels, fontsize=7)
    axs[2].set_ylabel("host frame")
    axs[2].set_xlabel("time [s]")
    axs[0].set_title(f"{scn.name}: estimate status around the faults")
    return fig


def fault_pngs(result, out) -> list:
    """``faults.png`` (the whole run) and ``fault_<i>.png`` (each fault) in ``out``.

    The per-fault figures are drawn in a forked child while this process draws the whole
    run's (:func:`latency_model.results.files.write_in_parallel`: the same files, in the
    same order, without a second CPU or ``fork``); matplotlib is loaded once, before the child is forked."""

    out = Path(out)
    n = len(getattr(result.model.scenario, "faults", None) or [])

    def whole() -> list:
        return [write_png(fault_figure(result), out / "faults.png")]

    def each() -> list:
        return [write_png(fault_figure(result, fault=i), out / f"fault_{i}.png") for i in range(n)]

    return write_in_parallel([each], whole, prepare=png_setup) if n else whole()
