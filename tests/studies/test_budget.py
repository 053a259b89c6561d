"""Budget studies: three slacks, limits on the discrete-event model, and their agreement."""

import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import PAPER
from hypothesis import HealthCheck, Phase, example, given, settings
from hypothesis import strategies as st

import latency_model as lm
from latency_model import limits as analytic
from latency_model.results import clean_json
from latency_model.results.timing import cycle_basis
from latency_model.runner import Model
from latency_model.scenario import from_dict, read_mapping
from latency_model.studies.budget.search import Budget, budget
from latency_model.wire import achievable_below

random_rig = st.fixed_dictionaries({
    "baud": st.floats(150_000, 1_500_000),
    "spr": st.sampled_from([16, 32, 48, 64, 96, 128]),
    "rpm": st.floats(150, 420),
    "n_boards": st.integers(1, 3),
    "stations": st.integers(1, 3),
    "request_after": st.sampled_from(["tx_complete", "fifo_loaded"]),
    "ideal": st.booleans(),
    "brg_mode": st.sampled_from(["best", "exact"]),
})


def rig(p) -> dict:
    # Shaft-board stations inboard of the 1.3 in hinge, blade-board stations outboard of it.
    boards = [{"name": f"b{i}", "mount": "blade" if i else "shaft",
               "stations_in": [(2.0 if i else 0.5) + 0.25 * j for j in range(p["stations"])]}
              for i in range(p["n_boards"])]
    return {"name": "random", "duration_s": 0.3, "seed": 3, "rotor": {"rpm": p["rpm"]},
            "clock": {"samples_per_rev": p["spr"]},
            "uart": {"baud": p["baud"], "brg_mode": p["brg_mode"]},
            "timing": {"ideal": p["ideal"], "request_after": p["request_after"]},
            "flap": {"enabled": False}, "boards": boards}


@settings(max_examples=40, deadline=None)
@given(random_rig)
def test_negative_hub_slack_if_and_only_if_overruns(p):
    s = lm.run(rig(p)).summary
    assert (s["hub_slack_s"] < 0) == (s["overruns"] > 0)
    assert s["slack_s"] == s["hub_slack_s"]
    # The cycle reaches the host after the hub is free; the estimate after that.
    assert s["cycle_slack_s"] <= s["hub_slack_s"]
    assert s["latency_slack_s"] <= s["cycle_slack_s"] + 1e-12


def test_the_issue_case_reads_consistently():
    """128 samples/rev at the achievable 484.2 kbaud: no overrun, and the run says it fits."""
    s = lm.run(PAPER, overrides={"clock.samples_per_rev": 128, "flap.enabled": False, "uart.baud": 484900},
               duration_s=0.5).summary
    assert s["overruns"] == 0 and s["hub_slack_s"] > 0
    assert s["cycle_slack_s"] < 0  # the last byte is late, but nothing waits for it
    lim = s["limits"]
    assert lim["max_samples_per_rev"] >= 128
    assert lim["min_achievable_baud"]["baud"] <= 484210.6


def test_closed_form_critical_path_agrees_with_the_des_min_baud():
    """Paper rig, ideal timing: 74 byte times of 10 bits in 1/64 rev is 236.8 kbaud."""
    base = read_mapping(PAPER)
    base["timing"] = {"ideal": True}
    b = Budget(base).min_baud()
    assert b.confirmed
    closed = 74 * 10 / (0.2 / 64)
    assert b.value == pytest.approx(closed, rel=1e-3)
    assert b.extra["closed_form"] == pytest.approx(b.value, rel=1e-6)


# Each example is a whole budget (tens of discrete-event probes, ~1-5 s): a few examples,
# no shrinking (a failing rig is printed as generated; shrinking one took > 5 min), no
# deadline (the machine is shared).
@pytest.mark.slow
@settings(max_examples=6, deadline=None, phases=[Phase.explicit, Phase.reuse, Phase.generate],
          suppress_health_check=[HealthCheck.too_slow])
@example({"baud": 1361594.9, "spr": 48, "rpm": 182.0, "n_boards": 2, "stations": 3, "request_after": "fifo_loaded",
          "ideal": True, "brg_mode": "best"})  # the rig that failed: blade stations inside the hinge
@given(random_rig)
def test_limits_are_self_consistent_on_the_des(p):
    base = rig(p)
    rep = budget(base, ["min_baud", "min_achievable_baud", "max_samples_per_rev", "max_rpm"], standard=False)
    for name, c in rep.limits.items():
        if c.value is not None:
            assert c.confirmed, name
    # At each limit no overrun; just beyond it, overruns (the probe beyond runs until a
    # slowly growing carry-over has turned into one).
    for name in ("min_achievable_baud", "max_samples_per_rev", "max_rpm"):
        c = rep.limits[name]
        if c.value is not None and c.past is not None:
            assert c.at.overruns == 0 and c.past.overruns > 0, name
    a = rep.limits["min_achievable_baud"]
    if a.value is not None and p["brg_mode"] == "best":
        # The same through the public run, independently of the probes.
        at = lm.run(base, overrides={"uart.baud": a.value, "clock.start_locked": True}, duration_s=1.0).summary
        assert at["overruns"] == 0
        below = achievable_below(a.value)
        bad = lm.run(base, overrides={"uart.baud": below.actual_baud},
                     duration_s=max(1.0, a.past.duration_s)).summary
        assert bad["overruns"] > 0
    n = rep.limits["max_samples_per_rev"].value
    # What run prints is what budget finds.
    lim = lm.run(base, duration_s=0.05).summary["limits"]
    assert lim["max_samples_per_rev"] == n
    mb = rep.limits["min_baud"].value
    if mb is not None:
        assert lim["min_baud_bps"] == pytest.approx(mb, rel=1e-6)
    mr = rep.limits["max_rpm"].value
    if mr is not None:
        assert lim["max_rpm"] == pytest.approx(mr, rel=1e-6)


def test_budget_cli_json_has_the_keys():
    p = subprocess.run([sys.executable, "-m", "latency_model", "budget", str(PAPER), "--json"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    j = json.loads(p.stdout)
    for k in ("min_baud", "min_achievable_baud", "max_samples_per_rev", "max_rpm", "max_blades", "binding",
              "slack_s"):
        assert k in j
    assert 236_800 < j["min_baud"] < 242_106
    assert j["min_achievable_baud"] == pytest.approx(36.8e6 / (4 * 38))
    assert j["max_samples_per_rev"] == 68
    assert j["min_rpm"] == pytest.approx(60 * 143750 / 65535)
    fit = {s["requested"]: s["fits"] for s in j["standard_bauds"]}
    assert fit[256000] and fit[250000] and not fit[230400]


def test_budget_cli_bad_input_is_one_line_and_exit_2():
    p = subprocess.run([sys.executable, "-m", "latency_model", "budget", str(PAPER), "--set", "clock.samples_per_rev=0"],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2
    assert "clock.samples_per_rev" in p.stderr and "Traceback" not in p.stderr


def test_clock_free_run_and_lock_limit_emerge_from_the_timer():
    c = from_dict({}).clock
    assert c.timer_hz == 36.8e6 / 256
    assert c.fallback_hz == pytest.approx(143750 / (65535 // 64))  # 140.5 Hz
    assert c.min_rpm == pytest.approx(131.61, abs=0.01)
    assert from_dict({"clock": {"fallback_hz": 140.0}}).clock.fallback_hz == 140.0
    with pytest.raises(Exception, match="min_rpm"):
        from_dict({"clock": {"min_rpm": 30.0}})
    # A stopped rotor free-runs at the emergent rate.
    r = lm.run({"rotor": {"rpm": 0.0}, "flap": {"enabled": False}, "duration_s": 0.2})
    d = np.diff(r.frames["trigger_s"].to_numpy())
    assert d == pytest.approx(1023 / 143750)
    # Just above the lock limit the clock locks; just below it free-runs.
    for rpm, locked in ((132.0, True), (131.0, False)):
        f = lm.run({"rotor": {"rpm": rpm}, "flap": {"enabled": False}, "duration_s": 1.5}).frames
        assert bool(f["locked"].iloc[-1]) == locked


@pytest.mark.slow
def test_budget_figures_have_units_and_the_cli_writes_them(tmp_path):
    from latency_model.plots.budget import blades_figure, feasibility_figure, latency_delay_figure
    from latency_model.studies.budget.maps import feasibility_grid

    base = read_mapping(PAPER)
    g = feasibility_grid(base, np.geomspace(150e3, 600e3, 12), [32, 64, 96])
    # The steady state's overrun boundary at 64/rev is the closed-form minimum baud.
    assert g["min_baud_bps"][1] == pytest.approx(analytic.min_baud(cycle_basis(
        Model(from_dict(base, {"flap.enabled": False})))), rel=1e-9)
    assert ((g["hub_slack_s"] >= 0) == (g["baud"][None, :] >= g["min_baud_bps"][:, None])).all()
    figs = [feasibility_figure(g, marks={"paper": (255556, 64)}),
            blades_figure({"fixed": [{"blades": 1, "hub_slack_s": 1e-4, "cycle_slack_s": 5e-5, "fits": True}]}),
            latency_delay_figure([{"uart.baud": 256000, "latency_mean_s": 3e-3, "latency_max_s": 3.1e-3,
                                   "tau_frequency_domain_s": 4.5e-3, "tau_sigma_s": 1e-4, "overruns": 0}])]
    for fig in figs:
        for ax in fig.axes:
            if ax.get_label() == "<colorbar>":
                continue
            assert "[" in ax.get_xlabel() and "[" in ax.get_ylabel(), (ax.get_xlabel(), ax.get_ylabel())
    out = tmp_path / "plots"
    p = subprocess.run([sys.executable, "-m", "latency_model", "budget", str(PAPER), "--min-baud", "--set",
                        "flap.enabled=false", "--plot", str(out)], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    for name in ("feasibility.png", "slack_vs_blades.png", "latency_vs_baud.png"):
        assert (out / name).stat().st_size > 10_000


def test_the_report_is_the_same_searched_in_one_process_or_two():
    """The second group of limits in a process of its own: the same limits, probes and count."""
    base = read_mapping(PAPER)
    which = ["min_baud", "max_samples_per_rev", "max_rpm"]
    one = budget(base, which, standard=False, parallel=False)
    two = budget(base, which, standard=False, parallel=True)
    assert json.dumps(clean_json(two.as_json()), sort_keys=True) == json.dumps(clean_json(one.as_json()),
                                                                               sort_keys=True)
    assert two.probes == one.probes > 10
    assert list(two.limits) == ["min_baud", "max_samples_per_rev", "max_rpm"]
