"""Hostile input, by class: physical bounds, total work, paths and outputs, the sweep store, quiet stderr.

Each class has its examples (the inputs that crashed, ran unbounded or were wrongly accepted) and, where the
space is large, a property test over it. ``scripts/hostile_inputs.py`` runs a thousand more through the
command line.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import warnings
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from latency_model import cli, costs, fileio
from latency_model.errors import ScenarioError
from latency_model.scenario import MIN_DURATION_S, MIN_TURNING_RPM, from_dict, resolve
from latency_model.studies import sweep
from latency_model.studies.sweep.rows import row_problem

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "scenarios" / "paper_2011.toml"
TIMING = {"flap": {"enabled": False}}


def refused(overrides, data=None) -> str:
    with pytest.raises(ScenarioError) as e:
        from_dict(dict(data or {}), overrides)
    return "\n".join(e.value.messages)


# -- 1. physically meaningful bounds ---------------------------------------------------------------
@pytest.mark.parametrize("key, value, text", [
    ("rotor.rpm", 1e-300, "allowed 0 (stopped) or 0.01 to 3000 rpm"),
    ("rotor.rpm", 0.005, "allowed 0 (stopped)"),
    ("rotor.rpm_profile", [[0.0, 300.0], [1e-300, 200.0]], "by at least 1e-06 s"),
    ("rotor.rpm_profile", [[0.0, 300.0], [1.0, 1e-300]], "rpm_profile[1][1] = 1e-300"),
    ("boards.1.fcy_hz", 1e-300, "greater than or equal to 100000"),
    ("clock.fcy_hz", 1e-300, "greater than or equal to 100000"),
    ("faults", [{"kind": "rpm_ramp", "target": "rotor", "start_s": 0.1, "duration_s": 1e-300, "value": 200.0}],
     "faults[0].duration_s = 1e-300"),
    ("faults", [{"kind": "rpm_step", "target": "rotor", "start_s": 0.1, "value": 1e-300}],
     "faults[0].value = 1e-300"),
    ("faults", [{"kind": "board_dead", "target": "outboard", "start_s": 0.1, "duration_s": 1e-300}],
     "faults[0].duration_s"),
])
def test_values_that_underflow_the_model_are_refused_with_key_value_and_range(key, value, text):
    msg = refused({key: value, "duration_s": 1.0})
    assert text in msg


def test_the_slowest_turning_rotor_and_a_stopped_one_are_accepted():
    assert from_dict(TIMING, {"rotor.rpm": MIN_TURNING_RPM, "duration_s": 1.0}).rotor.rpm == 0.01
    assert from_dict(TIMING, {"rotor.rpm": 0.0, "duration_s": 1.0}).rotor.rpm == 0.0


@pytest.mark.parametrize("key", ["uart.stop_bits", "links.slipring.stop_bits", "clock.timer_prescale",
                                 "clock.timer_bits", "packets.sample_bytes", "boards.1.axes",
                                 "control.actuator.order", "rotor.blades", "clock.samples_per_rev"])
def test_whole_number_keys_refuse_floats_alike(key):
    value = {"uart.stop_bits": 2.0, "links.slipring.stop_bits": 2.0, "clock.timer_prescale": 256.0,
             "clock.timer_bits": 16.0, "packets.sample_bytes": 2.0, "boards.1.axes": 3.0,
             "control.actuator.order": 2.0, "rotor.blades": 3.0, "clock.samples_per_rev": 64.0}[key]
    msg = refused({key: value})
    shown = key.replace(".1.", "[1].")
    assert shown in msg and repr(value) in msg


@pytest.mark.parametrize("name", ["a\0b", "x\nlatency-model: error: forged", "\x1b[31mred", "bell\x07", "del\x7f"])
@pytest.mark.parametrize("key", ["name", "boards.0.name"])
def test_names_refuse_control_characters(name, key):
    msg = refused({key: name})
    assert "control character" in msg and "\n" not in msg and "\x1b" not in msg


def test_a_port_name_refuses_control_characters():
    assert "control character" in refused({"hub.ports": [{"name": "a\nb"}]})


@pytest.mark.parametrize("duration", [1e-320, 1e-12, 9.99e-4])
def test_a_run_shorter_than_a_millisecond_is_refused(duration):
    msg = refused({"duration_s": duration})
    assert msg == f"duration_s = {duration!r}: Input should be greater than or equal to 0.001"


def test_a_millisecond_is_enough_where_a_frame_is_shorter():
    # 1/64 rev at 3000 rpm is 0.3125 ms
    assert from_dict(TIMING, {"rotor.rpm": 3000.0, "duration_s": MIN_DURATION_S}).duration_s == 1e-3


@settings(max_examples=60, deadline=None)
@given(rpm=st.floats(min_value=140.0, max_value=3000.0), spr=st.sampled_from([1, 4, 8, 16, 64, 128]))
def test_a_run_shorter_than_its_first_frame_is_refused(rpm, spr):
    frame_s = 60.0 / rpm / spr
    if frame_s < MIN_DURATION_S:
        return
    ok = from_dict(TIMING, {"rotor.rpm": rpm, "clock.samples_per_rev": spr, "duration_s": frame_s})
    assert ok.duration_s == frame_s
    msg = refused({"rotor.rpm": rpm, "clock.samples_per_rev": spr, "duration_s": frame_s * 0.999})
    assert msg.startswith(f"duration_s = {frame_s * 0.999:g}: shorter than the first frame period")
    assert f"1/{spr} rev at {rpm:g} rpm" in msg


def test_a_stopped_rotor_needs_one_free_running_frame():
    msg = refused({"rotor.rpm": 0.0, "duration_s": 0.005})
    assert "the free-running 1/clock.fallback_hz = 1/140.518 Hz" in msg and "allowed >= 0.00711652 s" in msg
    assert from_dict(TIMING, {"rotor.rpm": 0.0, "duration_s": 0.0072}).duration_s == 0.0072


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(rpm=st.floats(min_value=0.0, max_value=3000.0), duration=st.floats(min_value=1e-320, max_value=3600.0))
def test_property_what_validates_has_a_frame_and_a_finite_estimate(rpm, duration):
    try:
        scn = from_dict(TIMING, {"rotor.rpm": rpm, "duration_s": duration})
    except ScenarioError as err:
        assert all("\n" not in m for m in err.messages)
        return
    assert rpm == 0 or rpm >= MIN_TURNING_RPM
    assert scn.duration_s >= MIN_DURATION_S
    assert scn.duration_s >= (1 / scn.clock.fallback_hz if rpm <= scn.clock.min_rpm
                              else 60.0 / rpm / scn.clock.samples_per_rev) * (1 - 1e-12)
    est = costs.estimate(scn)
    assert est.frames >= 1 and math.isfinite(est.memory_bytes)


# -- 2. total work bounded before it starts ------------------------------------------------------
def test_a_billion_point_grid_is_refused_before_it_is_built():
    vary = {k: list(range(1000)) for k in ("a", "b", "c")}
    assert sweep.grid_size(vary) == 10**9
    with pytest.raises(ScenarioError, match="1,000,000,000 points"):
        sweep.grid(vary)


def test_the_grid_is_streamed_in_order():
    it = sweep.iter_grid({"a": [1, 2], "b": [3, 4]})
    assert next(it) == {"a": 1, "b": 3}
    assert list(it) == [{"a": 1, "b": 4}, {"a": 2, "b": 3}, {"a": 2, "b": 4}]


def test_the_total_of_many_long_points_is_refused_unless_forced():
    scn = from_dict({}, {"duration_s": 3600.0})
    per = costs.estimate(scn)
    with pytest.raises(ScenarioError) as e:
        costs.check_total(1000, per)
    msg = e.value.messages[0]
    assert "1,000 points" in msg and "events > 1e9" in msg and "--force" in msg
    costs.check_total(1000, per, force=True)  # forced: no error
    costs.check_total(1, costs.estimate(from_dict(TIMING, {"duration_s": 1.0})))


def test_validation_stops_as_soon_as_the_points_add_up_to_too_much():
    base = {"duration_s": 3600.0}
    points = ({"seed": i} for i in range(10_000))
    with pytest.raises(ScenarioError, match="beyond the bound"):
        sweep.validate(base, points, n_points=10_000)


@pytest.mark.parametrize("vary", [{"rotor.rpm": [300.0, math.nan]}, {"rotor.rpm": [math.inf]},
                                  {"uart.baud": [[math.nan]]}])
def test_nan_in_a_grid_is_a_clean_error_before_any_hash(vary):
    with pytest.raises(ScenarioError, match="not a finite number"):
        sweep.make_points({}, sweep.grid(vary))


# -- 3. paths and outputs --------------------------------------------------------------------------
@pytest.mark.parametrize("make, text", [
    (lambda t: t / ("a" * 5000), "the path is too long"),
    (lambda t: t / ("b" * 300) / "x", "a component of 300 bytes"),
    (lambda t: str(t) + "/d" * 2100, "the path is too long"),
])
def test_names_too_long_are_clean_errors(tmp_path, make, text):
    with pytest.raises(ScenarioError, match=text):
        fileio.check_out_dir(make(tmp_path))


def test_a_directory_where_a_file_belongs(tmp_path, capsys):
    (tmp_path / "summary.json").mkdir()
    rc = cli.main(["-q", "run", str(PAPER), "--set", "flap.enabled=false", "--duration", "0.1",
                   "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.startswith(f"latency-model: error: --out {tmp_path}: cannot write {tmp_path}/summary.json (")
    assert "a directory is where this file belongs" in err and err.count("\n") == 1


def test_a_rerun_clears_the_run_before_it_and_only_its_files(tmp_path):
    out = tmp_path / "out"
    assert cli.main(["-q", "run", str(PAPER), "--duration", "0.5", "--out", str(out)]) == 0
    physics = {p.name for p in out.iterdir()}
    assert {"traces.csv", "summary.json", fileio.OUTPUT_MANIFEST} <= physics
    (out / "mine.txt").write_text("keep")
    assert cli.main(["-q", "run", str(PAPER), "--duration", "0.5", "--set", "flap.enabled=false",
                     "--out", str(out)]) == 0
    listed = json.loads((out / fileio.OUTPUT_MANIFEST).read_text())["files"]
    left = {p.name for p in out.iterdir()}
    # The timing run's files, its manifest and the user's file; none of the physics run's.
    assert left == set(listed) | {fileio.OUTPUT_MANIFEST, "mine.txt"}
    assert "traces.csv" not in left and (out / "mine.txt").read_text() == "keep"


@pytest.mark.parametrize("manifest", ["[1]", "null", '{"format": "latency_model.outputs/1", "files": ["../x"]}',
                                      '{"format": "latency_model.outputs/1", "files": ["/etc/passwd"]}', "{not"])
def test_a_tampered_output_manifest_removes_nothing_outside(tmp_path, manifest):
    (tmp_path / "x").write_text("outside")
    out = tmp_path / "out"
    out.mkdir()
    (out / "summary.json").write_text("old")
    (out / fileio.OUTPUT_MANIFEST).write_text(manifest)
    fileio.clear_outputs(out)
    assert (tmp_path / "x").read_text() == "outside" and (out / "summary.json").read_text() == "old"


def test_printed_user_values_are_escaped(capsys):
    assert cli._error(["--out a\nlatency-model: error: forged\x1b[2J"]) == 2
    err = capsys.readouterr().err
    assert err == "latency-model: error: --out a\\nlatency-model: error: forged\\x1b[2J\n"


# -- 4. a sweep store is untrusted input -------------------------------------------------------------
GOOD = {**{c: 0.0 for c in sweep.rows.TIMING_COLUMNS}, **{c: 3 for c in sweep.rows.COUNT_COLUMNS}}


@pytest.mark.parametrize("row, text", [
    ("x", "the row is str"), (None, "the row is null"), ([1, 2], "the row is list"),
    ({**GOOD, "overruns": -5}, "overruns = -5"), ({**GOOD, "frames": 1.5}, "frames = 1.5"),
    ({**GOOD, "frames": True}, "frames = True"), ({**GOOD, "latency_mean_s": math.nan}, "not a finite number"),
    ({"frames": 3}, "the row has no"), ({"error": 3}, "error is not a text"),
])
def test_a_tampered_row_is_refused_with_its_reason(row, text):
    assert text in row_problem(row)


def test_valid_rows_pass():
    assert row_problem(GOOD) is None and row_problem({"error": "no observer fits"}) is None


@settings(max_examples=200, deadline=None)
@given(st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=5),
                    lambda c: st.lists(c, max_size=3) | st.dictionaries(st.text(max_size=5), c, max_size=3),
                    max_leaves=10))
def test_property_a_row_read_back_is_either_refused_or_has_valid_counts(row):
    problem = row_problem(row)
    if problem is None and "error" not in row:
        assert all(isinstance(row[c], int) and not isinstance(row[c], bool) and row[c] >= 0
                   for c in sweep.rows.COUNT_COLUMNS)
    assert problem is None or isinstance(problem, str)


def _store(tmp_path, points=2):
    base = from_dict(TIMING, {"duration_s": 0.2}).model_dump()
    pts = sweep.make_points(base, sweep.grid({"uart.baud": [256000, 460800, 500000][:points]}))
    return base, pts


@pytest.mark.parametrize("tamper", ["string_row", "no_row", "a_list", "negative_overruns", "manifest_list",
                                    "manifest_null"])
def test_a_tampered_store_is_reported_by_name_and_rerun(tmp_path, tamper):
    base, pts = _store(tmp_path)
    warned: list[str] = []
    df, new, _ = sweep.run_sweep(base, pts, tmp_path, workers=1)
    assert new == 2
    victim = tmp_path / "points" / f"{pts[0].id}.json"
    rec = json.loads(victim.read_text())
    if tamper == "string_row":
        rec["row"] = "x"
    elif tamper == "no_row":
        del rec["row"]
    elif tamper == "a_list":
        rec = [1, 2]
    elif tamper == "negative_overruns":
        rec["row"]["overruns"] = -5
    if tamper.startswith("manifest"):
        (tmp_path / "manifest.json").write_text("[1]" if tamper == "manifest_list" else "null")
    else:
        victim.write_text(json.dumps(rec))
    df2, new2, _ = sweep.run_sweep(base, pts, tmp_path, workers=1, warn=warned.append)
    assert len(warned) == 1
    if tamper.startswith("manifest"):
        assert warned[0].startswith(f"{tmp_path / 'manifest.json'}: not a sweep manifest") and new2 == 0
    else:
        assert warned[0].startswith(f"{victim}: ") and warned[0].endswith("the point runs again") and new2 == 1
    assert df2.equals(df)  # the rerun point's row is the original's
    assert (df2["overruns"] >= 0).all()


# -- 9. quiet stderr -----------------------------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("args", [
    ["run", str(PAPER), "--duration", "1.0"],
    ["run", str(ROOT / "scenarios" / "four_blades_tpp.toml"), "--duration", "1.0"],
    ["run", str(PAPER), "--duration", "0.5", "--set", "rotor.rpm=0.0"],
    ["table", str(PAPER), "--vary", "rotor.rpm=0.0,131.0,300.0", "--duration", "0.5", "--workers", "1"],
])
def test_ordinary_runs_are_quiet_with_runtime_warnings_as_errors(tmp_path, args):
    p = subprocess.run([sys.executable, "-W", "error::RuntimeWarning", "-m", "latency_model", "-q", *args,
                        *(["--out", str(tmp_path / "o")] if args[0] == "table" else [])],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert p.stderr == ""


def test_a_warning_is_one_line_of_the_tools_own(capsys):
    with warnings.catch_warnings():
        cli._one_line_warning(RuntimeWarning("invalid value encountered in divide\nsecond line"), RuntimeWarning,
                              "x.py", 1)
    assert capsys.readouterr().err == "latency-model: warning: invalid value encountered in divide (RuntimeWarning)\n"


def test_check_refuses_what_run_would_crash_on_through_the_cli(capsys):
    assert cli.main(["check", str(PAPER), "--set", "rotor.rpm=1e-300"]) == 2
    assert capsys.readouterr().err == ("latency-model: error: rotor.rpm = 1e-300: allowed 0 (stopped) or 0.01 to "
                                       "3000 rpm\n")
    assert resolve(PAPER, {"rotor.rpm": 1.0}).rotor.rpm == 1.0
