"""Scenario validation and the command line, as a user meets them."""

import json
import subprocess
import sys
import tomllib

import pytest

import latency_model as lm
from latency_model import scenario as sc
from latency_model.arguments import parse_sets
from latency_model.faults.spec import FAULT_MODELS
from latency_model.scenario import Scenario, ScenarioError, from_dict


def errors_of(data, overrides=None):
    with pytest.raises(ScenarioError) as ei:
        from_dict(data, overrides)
    return ei.value.messages


def test_defaults_are_the_paper_rig():
    s = Scenario()
    assert (s.rotor.rpm, s.rotor.blades, s.clock.samples_per_rev, s.uart.baud) == (300, 3, 64, 256000)
    assert s.hub.channels == 8 and [b.channels for b in s.boards] == [6, 6]
    assert [b.stations_in for b in s.boards] == [[1.1, 1.9], [6.85, 7.75]]


def test_unknown_key_names_the_key_and_the_allowed_ones():
    (msg,) = errors_of({"uart": {"baud_rate": 9600}})
    assert msg.startswith("uart.baud_rate: unknown key")
    assert "baud" in msg and "stop_bits" in msg


def test_wrong_type_and_range_name_key_value_and_rule():
    msgs = errors_of({"rotor": {"blades": "three", "rpm": -1}, "clock": {"samples_per_rev": 0}})
    assert any(m.startswith("rotor.blades = 'three'") and "integer" in m for m in msgs)
    assert any(m.startswith("rotor.rpm = -1") and "greater than or equal to 0" in m for m in msgs)
    assert any(m.startswith("clock.samples_per_rev = 0") for m in msgs)
    (msg,) = errors_of({"uart": {"parity": "mark"}})
    assert "uart.parity = 'mark'" in msg and "'none'" in msg and "'even'" in msg


def test_cross_field_errors():
    (msg,) = errors_of({"rotor": {"blades": 2}, "boards": [
        {"name": "x", "mount": "blade", "blade": 3, "stations_in": [5.0]}]})
    assert "blade 3" in msg and "2" in msg


def test_overrides_validate_like_the_file():
    s = from_dict({}, parse_sets(["uart.baud=230400", "timing.ideal=true", "boards.1.stations_in=[6.95, 7.85]"]))
    assert s.uart.baud == 230400 and s.timing.ideal and s.timing.isr_latency_s == 0.0
    assert s.boards[1].stations_in == [6.95, 7.85]
    assert errors_of({}, parse_sets(["uart.baud=fast"]))[0].startswith("uart.baud = 'fast'")
    with pytest.raises(ScenarioError, match="KEY=VALUE"):
        parse_sets(["uart.baud"])
    with pytest.raises(ScenarioError, match="index"):
        from_dict({}, parse_sets(["boards.5.axes=1"]))


def test_link_override_inherits_the_rest():
    s = from_dict({"links": {"slipring": {"baud": 512000}}})
    assert s.link("slipring").baud == 512000 and s.link("slipring").data_bits == 8
    assert s.link("databus").baud == 256000


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "latency_model", *args], capture_output=True, text=True)


def test_cli_bad_input_exits_2_with_one_line_per_problem_and_no_traceback(paper_path):
    p = run_cli("run", str(paper_path), "--set", "uart.baud=-5", "--set", "clock.nope=1")
    assert p.returncode == 2
    assert "Traceback" not in p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 2
    assert "uart.baud = -5" in p.stderr and "clock.nope: unknown key" in p.stderr
    p = run_cli("run", "no_such_file.toml")
    assert p.returncode == 2 and "cannot read" in p.stderr and "Traceback" not in p.stderr
    p = run_cli("run", str(paper_path), "--duration", "-1")
    assert p.returncode == 2 and "--duration" in p.stderr


@pytest.mark.slow
def test_cli_run_writes_outputs(paper_path, tmp_path):
    p = run_cli("run", str(paper_path), "--duration", "0.1", "--set", "uart.baud=230400", "--out", str(tmp_path))
    assert p.returncode == 0, p.stderr
    assert "OVERRUN" in p.stdout
    s = json.loads((tmp_path / "summary.json").read_text())
    for key in ("frame_period_s", "frames", "overruns", "bytes_per_frame", "slipring_bitrate_bps", "cycle_s",
                "slack_s", "latency_s", "adc_skew_s", "utilization", "baud_actual", "scenario"):
        assert key in s
    assert s["overruns"] > 0
    assert s["scenario"]["uart"]["baud"] == 230400 and s["scenario"]["clock"]["timer_hz"] == 36.8e6 / 256
    assert (tmp_path / "timeline.png").stat().st_size > 10_000
    head = (tmp_path / "frames.csv").read_text().splitlines()[0].split(",")
    for col in ("trigger_s", "adc_hub_0_s", "adc_outboard_5_s", "databus_reply_inboard_start_s",
                "slipring_relay_outboard_end_s", "host_frame_s", "estimate_s", "latency_s", "overrun"):
        assert col in head


def test_check_shows_the_resolved_scenario(paper_path):
    p = run_cli("check", str(paper_path), "--set", "rotor.blades=4", "--show", "--json")
    assert p.returncode == 0
    s = json.loads(p.stdout)
    assert s["hub"]["channels"] == 10  # 2 x 4 blades + 1/rev + shaft pitch
    p = run_cli("check", str(paper_path), "--set", "rotor.blades=4", "--show")
    assert p.returncode == 0 and tomllib.loads(p.stdout)["hub"]["channels"] == 10


def test_run_accepts_scenario_objects_dicts_and_paths(paper_path):
    a = lm.run(paper_path, duration_s=0.02).summary["frames"]
    b = lm.run(lm.load(paper_path), duration_s=0.02).summary["frames"]
    c = lm.run({"duration_s": 0.02}).summary["frames"]
    assert a == b == c == 7


def test_cli_reports_a_model_that_cannot_be_built_as_bad_input(paper_path):
    """A scenario can validate key by key and still not make a model (here: an observer
    given 2 assumed stations for its 4 accelerometers): exit 2, one line, no traceback."""
    p = run_cli("run", str(paper_path), "--duration", "0.1", "--set", "observer.assumed_stations_in=[1,2]")
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert "observer.assumed_stations_in has 2 entries" in p.stderr


def test_a_stopped_rotor_runs_and_says_what_it_cannot_fit(paper_path):
    p = run_cli("run", str(paper_path), "--duration", "0.5", "--set", "rotor.rpm=0")
    assert p.returncode == 0, p.stderr
    # free-running at the rate that emerges from the saturated timer: 143750 / (65535 // 64)
    assert "(140.5 samples/s)" in p.stdout
    assert "not fitted" in p.stdout


def test_every_section_is_built_after_the_sections_it_holds():
    """The first validation builds the scenario's validators in ``_BUILD_ORDER`` (each schema once, taken whole
    by the model that holds it): every section of the schema is in it, after every section its fields hold."""
    order = list(sc._BUILD_ORDER)
    assert order[-1] is Scenario and len(set(order)) == len(order)
    seen, todo = set(), [Scenario]
    while todo:
        m = todo.pop()
        if m in seen:
            continue
        seen.add(m)
        for f in m.model_fields.values():
            for held in sc._models_in(f.annotation):
                if held in FAULT_MODELS:  # built inside the Scenario's schema
                    continue
                assert held in order, f"{m.__name__}.{held.__name__} is not in _BUILD_ORDER"
                assert order.index(held) < order.index(m), f"{held.__name__} must come before {m.__name__}"
                todo.append(held)
    assert seen - set(FAULT_MODELS) == set(order)
