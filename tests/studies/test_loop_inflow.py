"""Closed-loop figures with Pitt-Peters dynamic inflow on and off (linear models)."""

from __future__ import annotations

import pytest

from latency_model.control.linear import DataSystem, PittPetersSpec
from latency_model.scenario import resolve
from latency_model.studies.loop import inflow_figures

TPP = "scenarios/four_blades_tpp.toml"
# Each test finds the stable gain limits of four linear loops (two data systems, inflow on and off).
pytestmark = pytest.mark.slow

DS = {"ideal": DataSystem.ideal(), "recommended": DataSystem.pure_delay(4.22e-3, coupling_deg=4.9)}


def test_vanishing_solidity_leaves_the_loop_as_without_inflow():
    f = inflow_figures(resolve(TPP, {}), DS, g_des=1.85, mode="advancing", spec=PittPetersSpec(solidity=1e-7))
    for k in DS:
        assert f["on"][k]["g_max"] == pytest.approx(f["off"][k]["g_max"], rel=1e-5)
        for n in ("regressing", "advancing"):
            assert f["on"][k]["modes"][n]["damping_ratio"] == pytest.approx(f["off"][k]["modes"][n]["damping_ratio"],
                                                                            rel=1e-4)


def test_inflow_lag_changes_the_low_frequency_tpp_response_the_law_acts_on():
    f = inflow_figures(resolve(TPP, {}), DS, g_des=1.85, mode="advancing")
    on, off = f["on"]["recommended"], f["off"]["recommended"]
    # the inflow unloads the regressing (low-frequency) tilt: less damped, and the loop takes more gain
    assert on["modes"]["regressing"]["damping_ratio"] < off["modes"]["regressing"]["damping_ratio"] - 0.05
    assert on["g_max"] > 1.05 * off["g_max"]
    assert f["source"].startswith("linear")  # inflow_figures alone: the linear models
