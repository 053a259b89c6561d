"""``latency-model loop`` with a design gain past the stability limit: a result, not an error.

The design block (:func:`latency_model.studies.loop.design_stability`) against the closed forms of the
linear loop (the gain margin is g_max / g; the closed loop has a right-half-plane pair exactly past
g_max); the command end to end on the paper rig (short runs, coarse bracket); and the clean errors
of a law that feeds nothing back and of a limit the discrete-event runs do not bracket.
"""

from __future__ import annotations

import json
import math

import pytest

from latency_model.cli import main
from latency_model.control.linear import (
    DataSystem,
    IndividualBladeLaw,
    blade_flap_plant,
    build_loop,
    stable_gain_limit,
)
from latency_model.physics.flap import FlapCoefficients
from latency_model.results.run import run
from latency_model.scenario import resolve
from latency_model.studies import loop as loop_mod
from latency_model.studies.loop import DesPoint, design_stability, loop_study

RSF = "scenarios/paper_2011_rsf.toml"


def _loops():
    p = blade_flap_plant(FlapCoefficients(1.3, 12.0, 3.69), 10 * math.pi)
    law = IndividualBladeLaw(k_beta_dot=1.0)
    return {"ideal": build_loop(plant=p, law=law, data=DataSystem.ideal()),
            "pure_delay": build_loop(plant=p, law=law, data=DataSystem.pure_delay(4.52e-3))}


def test_design_block_absent_below_every_limit_and_exact_past_one():
    loops = _loops()
    limits = {k: stable_gain_limit(lp) for k, lp in loops.items()}
    g_pd = limits["pure_delay"].g_max
    assert math.isinf(limits["ideal"].g_max)  # ideal rate feedback: no gain destabilises it
    # below every limit: no block (loop.json of a stable design is what it was)
    assert design_stability(loops, limits, gain=0.5 * g_pd, g_des=g_pd) is None
    gain, g_des = 3.0 * g_pd, 1.5 * g_pd
    d = design_stability(loops, limits, gain=gain, g_des=g_des)
    assert d["unstable"] is True
    assert d["gain"] == gain and d["g_max_des"] == g_des
    assert d["gain_over_g_max"] == pytest.approx(2.0, rel=1e-12)
    pd = d["models"]["pure_delay"]
    assert pd["stable"] is False
    assert pd["gain_over_g_max"] == pytest.approx(3.0, rel=1e-12)
    # the gain margin is the factor on g to the limit: 1/3 past it, -9.54 dB
    assert pd["gain_margin"] == pytest.approx(1.0 / 3.0, rel=1e-4)
    assert pd["gain_margin_db"] == pytest.approx(20 * math.log10(1.0 / 3.0), abs=1e-3)
    # the blade mode crossed: one complex pair in the right half plane
    rhp = pd["rhp_poles_rad_s"]
    assert len(rhp) == 2 and all(re > 0 for re, _ in rhp)
    assert rhp[0][0] == pytest.approx(rhp[1][0]) and rhp[0][1] == pytest.approx(-rhp[1][1])
    ideal = d["models"]["ideal"]
    assert ideal["stable"] is True and ideal["rhp_poles_rad_s"] == [] and ideal["gain_over_g_max"] == 0.0
    # the discrete-event reference decides "unstable": past a model's limit but below g_des it is not
    d2 = design_stability(loops, limits, gain=1.2 * g_pd, g_des=1.5 * g_pd)
    assert d2["unstable"] is False and d2["models"]["pure_delay"]["stable"] is False


def test_a_law_that_feeds_nothing_back_is_refused_before_any_run(tmp_path, capsys):
    rc = main(["loop", RSF, "--set", "control.k_beta_dot=0", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc != 0
    assert "control.k_beta = 0 and control.k_beta_dot = 0" in err and "Traceback" not in err
    assert not (tmp_path / "o" / "loop.json").exists()


@pytest.mark.parametrize("key", ["control.gain", "control.k_beta_dot"])
def test_a_nan_gain_names_the_key_set(tmp_path, capsys, key):
    rc = main(["loop", RSF, "--set", f"{key}=nan", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc != 0
    assert f"{key} = nan" in err and "Traceback" not in err


def test_an_unbracketed_limit_is_a_clean_error_naming_the_law(monkeypatch):
    scn = resolve(RSF, {}, 5.0)
    open_loop = run(resolve(scn, {"control.enabled": False}))
    runs = [DesPoint(gain=g, pole_rad_s=complex(1.0, 60.0), damping_ratio=-0.02, frequency_hz=9.5,
                     fit_residual=0.0, limit_hits={}) for g in (4.6, 3.7)]
    monkeypatch.setattr(loop_mod, "des_limit", lambda *a, **k: (math.nan, runs))
    with pytest.raises(ValueError, match=r"not bracketed in 2 closed-loop runs.*g = 4\.6: sigma \+1 rad/s.*"
                                         r"control\.k_beta = 0, control\.k_beta_dot = 1"):
        loop_study(scn, rtol=0.2, delay_result=open_loop)


@pytest.mark.slow
def test_loop_past_the_limit_is_a_result(tmp_path, capsys):
    out = tmp_path / "o"
    rc = main(["loop", RSF, "--set", "control.gain=1e4", "--set", "control.identify_s=1.5", "--duration", "5",
               "--rtol", "0.2", "--out", str(out)])
    text = capsys.readouterr().out
    assert rc == 0
    j = json.loads((out / "loop.json").read_text())
    d = j["design"]
    g_des = j["stable_gain_limit"]["des"]
    assert d["unstable"] is True and d["gain"] == 1e4 and d["g_max_des"] == g_des
    assert d["gain_over_g_max"] == pytest.approx(1e4 / g_des, rel=1e-12)
    for k, m in d["models"].items():
        assert m["stable"] is False, k
        assert m["gain_over_g_max"] == pytest.approx(1e4 / j["details"]["models"][k]["g_max"], rel=1e-12)
        assert m["gain_margin_db"] < 0 and len(m["rhp_poles_rad_s"]) >= 2
    assert f"UNSTABLE at the design gain g = 10000: g / g_max(des) = {1e4 / g_des:.4g}" in text
    assert "ideal unstable" in text and "recommended unstable" in text  # the quadratic cost of each model
    assert (out / "loop_root_locus.png").stat().st_size > 0 and (out / "loop_damping.png").stat().st_size > 0
