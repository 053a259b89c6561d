"""The data behind the budget figures (``latency-model budget --plot DIR``), computed here and drawn by
:mod:`latency_model.plots.budget`.

* :func:`feasibility_grid`: hub slack of the locked cycle's steady state on a baud × samples-per-rev grid (the
  closed form of :mod:`latency_model.steady_state`, which the discrete-event probes confirm at every limit);
* :func:`blades_rows`: discrete-event probes of 1 .. N blades for each bus layout rule;
* :func:`latency_rows`: runs at a few bauds (latency and equivalent delay);
* :func:`budget_figure_data`: all three for one scenario.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from latency_model import limits as analytic
from latency_model.results.timing import cycle_basis
from latency_model.runner import Model
from latency_model.scenario import from_dict
from latency_model.studies.budget.search import BLADE_RULES, Budget
from latency_model.studies.sweep.engine import make_points, run_point


def feasibility_grid(base: dict, bauds, samples_per_rev) -> dict:
    """Hub slack [s] of the steady state on a baud × samples/rev grid (both links at each baud).

    Returns ``{"baud": array, "samples_per_rev": array, "hub_slack_s": (n_spr, n_baud) array,
    "min_baud_bps": per samples/rev (continuous, NaN if none), "rpm": float}``.
    """

    basis = cycle_basis(Model(from_dict(base, {"flap.enabled": False})))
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
    return dataclasses.replace(basis, samples_per_rev=n)


def blades_rows(base: dict, max_blades: int = 8) -> dict:
    """Discrete-event probes for 1 .. ``max_blades`` blades under both layout rules."""

    b = Budget(base)
    return {rule: [{"blades": k, "fits": p.fits, "hub_slack_s": p.hub_slack_s, "cycle_slack_s": p.cycle_slack_s,
                    "overruns": p.overruns} for k, p in b.blades_table(max_blades, rule)] for rule in BLADE_RULES}


#: Bauds of the latency/delay figure written by ``budget --plot`` [bit/s].
PLOT_BAUDS = (242105.3, 255555.6, 306666.7, 460000.0, 920000.0)


def latency_rows(base: dict, bauds=PLOT_BAUDS, duration_s: float = 4.0) -> list[dict]:
    """Runs at each baud for :func:`latency_delay_figure` (with the scenario's physics, if
    any, over ``duration_s`` of simulated time; the chirps are fitted to it)."""

    rows = []
    for p in make_points(base, [{"uart.baud": float(b), "duration_s": duration_s} for b in bauds], seeds="scenario"):
        rows.append({"uart.baud": p.varied["uart.baud"], **run_point(base, p.overrides, "sweep")})
    return rows



@dataclass(frozen=True)
class BudgetFigureData:
    """What the budget figures show, computed (:func:`budget_figure_data`); drawn by
    :func:`latency_model.plots.budget.budget_pngs`.

    Attributes
    ----------
    grid : dict
        The feasibility grid (:func:`feasibility_grid`).
    marks : dict
        Labelled points on it: ``{label: (baud [bit/s], samples per rev [-])}``.
    by_blades : dict
        Slack against blades for each layout rule (:func:`blades_rows`).
    latency : list of dict
        Sweep rows at :data:`PLOT_BAUDS` (:func:`latency_rows`).
    """

    grid: dict
    marks: dict
    by_blades: dict
    latency: list


def budget_figure_data(base: dict, report=None) -> BudgetFigureData:
    """Everything ``budget --plot`` draws, for the scenario mapping ``base``.

    Parameters
    ----------
    base : dict
        The scenario mapping (validated).
    report : BudgetReport, optional
        The search's report (:func:`latency_model.studies.budget.search.budget`): its minimum achievable
        baud is marked, and its blade table reused when it has one.

    Returns
    -------
    BudgetFigureData
    """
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
    return BudgetFigureData(grid=grid, marks=marks, by_blades=by or blades_rows(base), latency=latency_rows(base))
