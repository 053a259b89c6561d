"""The typed run summary: its parts hold what ``summary.json`` holds, in the file's order."""

import json

import pytest

import latency_model as lm
from latency_model.results.files import clean_json
from latency_model.results.summary import DelaySummary, PhysicsSummary, RunSummary, TimingSummary


@pytest.fixture(scope="module")
def timing_run():
    return lm.run(lm.Scenario(duration_s=0.2), overrides={"flap.enabled": False})


@pytest.fixture(scope="module")
def physics_run():
    return lm.run("scenarios/paper_2011.toml", duration_s=3.0)


def test_a_timing_run_has_only_its_timing(timing_run):
    s = timing_run.summary
    assert isinstance(s, RunSummary) and isinstance(s.timing, TimingSummary)
    assert s.physics is None and s.delay is None and s.multiblade is None
    assert list(s) == list(s.timing.as_dict()) and list(s)[-1] == "scenario"
    assert "injected_faults" not in s


def test_attributes_and_the_mapping_agree(physics_run):
    s = physics_run.summary
    assert s.timing.overruns == s["overruns"] == 0
    assert s.timing.bytes_per_frame["slipring"] == s["bytes_per_frame"]["slipring"] == 65
    assert s.physics.estimate is s["estimate"] and s.delay.recommended is s["recommended"]
    assert s.delay.recommended["tau_s"] == physics_run.delay.recommended.tau_s
    assert dict(s) == s.as_dict() and len(s) == len(s.as_dict())


def test_the_file_order_is_timing_physics_delay_then_the_scenario(physics_run):
    keys = list(physics_run.summary)
    t, p, d = (list(x.as_dict()) for x in (physics_run.summary.timing, physics_run.summary.physics,
                                            physics_run.summary.delay))
    t.remove("scenario")
    assert keys == t + p + d + ["scenario"]
    assert keys.index("bytes") < keys.index("observer") < keys.index("recommended") < keys.index("pade")


def test_as_dict_is_plain_json(physics_run):
    text = json.dumps(clean_json(physics_run.summary.as_dict()))
    assert list(json.loads(text)) == list(physics_run.summary)


def test_a_summary_is_read_only(physics_run):
    with pytest.raises(TypeError):
        physics_run.summary["overruns"] = 1
    with pytest.raises(AttributeError):
        physics_run.summary.timing.overruns = 1


def test_absent_entries_are_left_out_not_null():
    p = PhysicsSummary(observer={"k1_per_rev": 1.0}, reconstruction=None, estimate=None)
    assert list(p) == ["observer", "reconstruction", "estimate"]
    d = DelaySummary.not_fitted("fewer than 64 estimates: nothing to fit")
    assert d.as_dict() == {"equivalent_delay_s": None, "recommended": None,
                           "delay_fit": {"error": "fewer than 64 estimates: nothing to fit"}}
    assert list(d) == ["equivalent_delay_s", "recommended", "delay_fit"]
