"""The frame-rate study's figure (``latency-model frame-rate``): what the host's frame rate costs
the loop, and what its interface carries.

Three panels against the host frame rate [Hz] (logarithmic): the stable-gain limit relative to
the law run on each estimate [%], with the tolerance band; the phase margin's change at the
design gain [deg], with its band (a point whose loop is unstable at that gain marked); the
interface data rate for one rotor and over a network [kbit/s], with the estimate's RMS error
[deg] on a second axis. The lowest adequate rate is marked on each. Computed in
:mod:`latency_model.studies.frame_rate`; nothing here runs a model.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from latency_model.drawing import drawer
from latency_model.plots._figure import new_figure, write_png


@drawer("frame_rate")
def frame_rate_figure(study):
    """The figure of a :class:`~latency_model.studies.frame_rate.FrameRateStudy`.

    Parameters
    ----------
    study : FrameRateStudy
        The study's result.

    Returns
    -------
    matplotlib.figure.Figure
        Three panels, every axis with its unit.
    """
    pts = study.points
    f = np.array([p.rate_hz for p in pts])
    fig = new_figure(7.5, 9.0)
    a1, a2, a3 = fig.subplots(3, 1, sharex=True)
    ge = np.array([100 * p.g_max_error for p in pts])
    geq = np.array([100 * (p.g_max_equivalent / study.reference["g_max"] - 1) for p in pts])
    a1.semilogx(f, ge, "o-", color="tab:blue", label="exact sampled-data loop")
    a1.semilogx(f, geq, "s--", color="tab:purple", mfc="none", label="discrete host loop, equivalent model")
    tol = 100 * study.gain_tolerance
    a1.axhspan(-tol, tol, color="tab:green", alpha=0.12, label=f"±{tol:g} %")
    chk = study.check or {}
    if chk.get("g_max_des") is not None and math.isfinite(chk["g_max_des"]):
        a1.semilogx([chk["rate_hz"]], [100 * (chk["g_max_des"] / study.reference["g_max"] - 1)], "k^", ms=8,
                    mfc="none", label="discrete-event loop (time domain)")
    a1.axhline(0.0, color="0.4", lw=0.8)
    a1.set_ylabel("g_max vs law on each estimate [%]")
    a1.legend(fontsize=8)
    dpm = np.array([np.nan if p.phase_margin_change_deg is None else p.phase_margin_change_deg for p in pts])
    a2.semilogx(f, dpm, "o-", color="tab:orange")
    bad = np.array([not p.stable_at_design_gain for p in pts])
    if bad.any():
        a2.semilogx(f[bad], dpm[bad], "x", color="tab:red", ms=9, mew=2, label="unstable at the design gain")
    a2.axhspan(-study.phase_tolerance_deg, study.phase_tolerance_deg, color="tab:green", alpha=0.12,
               label=f"±{study.phase_tolerance_deg:g} deg")
    a2.axhline(0.0, color="0.4", lw=0.8)
    a2.set_ylabel(f"phase margin change at g = {study.design_gain:g} [deg]")
    a2.legend(fontsize=8)
    a3.loglog(f, [p.one_rotor_bit_s / 1e3 for p in pts], "o-", color="tab:blue", label="interface, one rotor")
    a3.loglog(f, [p.network_bit_s / 1e3 for p in pts], "s-", color="tab:red", label="over a network (UDP/IPv4)")
    a3.set_ylabel("data rate [kbit/s]")
    a3.set_xlabel("host frame rate [Hz]")
    b = a3.twinx()
    b.semilogx(f, [math.degrees(p.estimate_rms_error_rad) for p in pts], "d:", color="0.3",
               label="estimate RMS error")
    b.set_ylabel("estimate RMS error vs estimator's [deg]")
    h1, l1 = a3.get_legend_handles_labels()
    h2, l2 = b.get_legend_handles_labels()
    # headroom above the curves for the legend (it never covers a point)
    rates = [p.network_bit_s / 1e3 for p in pts] + [p.one_rotor_bit_s / 1e3 for p in pts]
    a3.set_ylim(min(rates) / 1.5, max(rates) * 30.0)
    err = [math.degrees(p.estimate_rms_error_rad) for p in pts]
    if all(math.isfinite(e) for e in err):
        b.set_ylim(0.0, 1.9 * max(err))
    a3.legend(h1 + h2, l1 + l2, fontsize=8, loc="upper left", ncol=2)
    if study.lowest_adequate_hz is not None:
        for a in (a1, a2, a3):
            a.axvline(study.lowest_adequate_hz, color="tab:green", ls="--", lw=1.0)
        a1.set_title(f"{study.scenario}: lowest adequate host frame rate {study.lowest_adequate_hz:g} Hz")
    else:
        a1.set_title(f"{study.scenario}: no rate of the study is adequate")
    for a in (a1, a2, a3):
        a.grid(True, which="both", alpha=0.3)
    return fig


def frame_rate_png(study, out_dir) -> Path:
    """Write ``frame_rate.png`` of ``study`` into ``out_dir`` (an existing directory); returns its path."""
    return write_png(frame_rate_figure(study), Path(out_dir) / "frame_rate.png")
