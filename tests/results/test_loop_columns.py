"""Closed-loop columns of the delay table and sweeps: present only when the
scenario closes the loop, and the linear analysis of the recommended model."""

from __future__ import annotations

import math

import pytest

import latency_model as lm
from latency_model.control.des import actuator_spec
from latency_model.control.linear import (
    DataSystem,
    IndividualBladeLaw,
    TppLaw,
    blade_flap_plant,
    build_loop,
    margins,
    multiblade_flap_plant,
    stable_gain_limit,
)
from latency_model.physics.flap import FlapCoefficients
from latency_model.results import ROW_KEYS, delay_row
from latency_model.results.loop import LOOP_COLUMNS
from latency_model.studies.sweep.rows import sweep_row

RSF = "scenarios/paper_2011_rsf.toml"
COEFFS = FlapCoefficients(1.3, 12.0, 3.69)
OMEGA = 10 * math.pi


def test_no_loop_columns_without_control():
    r = lm.run(RSF, duration_s=2.0)
    assert not any(k.startswith("loop_") for k in delay_row(r.summary))
    assert not any(k.startswith("loop_") for k in sweep_row(r.summary))
    assert not any(k.startswith("loop_") for k in ROW_KEYS)


@pytest.mark.slow
def test_individual_law_columns_are_the_linear_loop_with_the_recommended_model():
    r = lm.run(RSF, duration_s=3.0, overrides={"control.enabled": True})
    row = delay_row(r.summary)
    assert set(LOOP_COLUMNS) <= set(row)
    assert sweep_row(r.summary)["loop_g_max"] == row["loop_g_max"]
    rec = r.delay.recommended
    assert rec.kind == "pure_delay"
    law = IndividualBladeLaw(k_beta=0.0, k_beta_dot=1.0)
    act = actuator_spec(r.model.scenario)
    # The recommended model and the law's compute time after the estimate (control.compute_s).
    tau = rec.tau_s + r.model.scenario.control.compute_s
    lp = build_loop(plant=blade_flap_plant(COEFFS, OMEGA), law=law, data=DataSystem.pure_delay(tau, K=rec.K),
                    actuator=act)
    li = build_loop(plant=blade_flap_plant(COEFFS, OMEGA), law=law, actuator=act)
    assert row["loop_g_max"] == pytest.approx(stable_gain_limit(lp).g_max, rel=1e-12)
    assert row["loop_g_max_fraction"] == pytest.approx(row["loop_g_max"] / stable_gain_limit(li).g_max, rel=1e-12)
    pm_i, pm = margins(li, 2.0).phase_margin_deg, margins(lp, 2.0).phase_margin_deg
    assert row["loop_phase_margin_lost_deg"] == pytest.approx(pm_i - pm, rel=1e-12)
    assert 8.0 < row["loop_phase_margin_lost_deg"] < 17.0  # the README's range on the paper's rig
    assert row["loop_limit_mode"] == "blade" and 0.05 < row["loop_damping_at_half_limit"] < 0.2
    assert row["loop_source"] == "linear, recommended model"


@pytest.mark.slow
def test_tpp_columns_use_the_recommended_multiblade_model():
    from latency_model.studies.loop import multiblade_data_systems

    r = lm.run("scenarios/four_blades_tpp.toml", duration_s=4.0, overrides={"control.enabled": True})
    row = delay_row(r.summary)
    ds = multiblade_data_systems(r.delay, r.summary["multiblade"], OMEGA, "use",
                                 after_s=r.model.scenario.control.compute_s)
    lp = build_loop(plant=multiblade_flap_plant(COEFFS, OMEGA), law=TppLaw.diagonal(k_tilt=0.0, k_rate=1.0),
                    data=ds["recommended"], actuator=actuator_spec(r.model.scenario))
    assert row["loop_model"] == "multiblade_2x2" and row["loop_limit_mode"] == "advancing"
    assert row["loop_g_max"] == pytest.approx(stable_gain_limit(lp).g_max, rel=1e-9)
