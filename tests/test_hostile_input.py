"""Hostile input never crashes.

Every case is refused with one line naming the key, the value and what is allowed (exit
status 2 from the CLI, no traceback), or, where the input is valid but infeasible, gets
a reported result. Most cases call the loader directly (fast); a handful go through the
command line in a subprocess.
"""

import math
import os
import socket
import stat
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from latency_model import arguments, costs, fileio
from latency_model.arguments import parse_sets
from latency_model.fileio import MAX_FILE_BYTES
from latency_model.scenario import MAX_DEPTH, Scenario, ScenarioError, from_dict, load, read_mapping


def refused(data, overrides=None) -> str:
    """The one message of a refused scenario mapping."""
    with pytest.raises(ScenarioError) as ei:
        from_dict(data, overrides)
    msgs = ei.value.messages
    assert len(msgs) >= 1 and all("\n" not in m for m in msgs)
    return msgs[0]


def refused_file(path) -> str:
    with pytest.raises(ScenarioError) as ei:
        load(path)
    (msg,) = ei.value.messages
    return msg


# -- the file itself -------------------------------------------------------------------
def test_non_utf8_file(tmp_path):
    p = tmp_path / "latin1.toml"
    p.write_bytes('name = "caf\xe9"\n'.encode("latin-1"))
    msg = refused_file(p)
    assert "not UTF-8" in msg and "0xe9" in msg and "line 1" in msg


@pytest.mark.parametrize("text", ["a = " + "[" * 5000 + "]" * 5000,
                                  "a = " + "{b = " * 5000 + "1" + "}" * 5000,
                                  "a = " + "[" * (MAX_DEPTH + 4) + "]" * (MAX_DEPTH + 4)],
                         ids=["arrays-5000", "inline-tables-5000", "arrays-just-too-deep"])
def test_deeply_nested_toml(tmp_path, text):
    p = tmp_path / "deep.toml"
    p.write_text(text)
    msg = refused_file(p)
    assert "nested" in msg and str(MAX_DEPTH) in msg


def test_deeply_nested_mapping_through_the_api():
    d: dict = {}
    node = d
    for _ in range(100_000):  # far past the recursion limit of copy.deepcopy
        node["x"] = {}
        node = node["x"]
    assert "nested more than" in refused(d)
    assert "nested" in refused({}, {"rotor.rpm_profile": [[[[[[[[[[[[[[[[[[0]]]]]]]]]]]]]]]]]]})


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs here")
def test_a_fifo_is_refused_without_reading_it(tmp_path):
    p = tmp_path / "fifo.toml"
    os.mkfifo(p)  # nobody writes: reading it would block forever
    assert "is a FIFO" in refused_file(p)


def test_a_directory_is_refused(tmp_path):
    assert "is a directory" in refused_file(tmp_path)


@pytest.mark.skipif(not os.path.exists("/dev/zero"), reason="no /dev/zero")
def test_dev_zero_is_refused_without_reading_it():
    assert "is a device" in refused_file("/dev/zero")


def test_a_huge_file_is_refused(tmp_path):
    p = tmp_path / "huge.toml"
    p.write_text("# " + "x" * MAX_FILE_BYTES + "\n")
    msg = refused_file(p)
    assert "bytes" in msg and str(MAX_FILE_BYTES) in msg


def test_not_a_table_through_the_api():
    assert "expected a table" in refused([1, 2, 3])


# -- NaN and inf, everywhere ---------------------------------------------------------------
NAN, INF = float("nan"), float("inf")


@pytest.mark.parametrize("data, key", [
    ({"rotor": {"rpm_profile": [[0.0, 300.0], [1.0, NAN]]}}, "rotor.rpm_profile[1][1] = nan"),
    ({"rotor": {"rpm_profile": [[NAN, 300.0]]}}, "rotor.rpm_profile[0][0] = nan"),
    ({"duration_s": INF}, "duration_s = inf"),
    ({"sensors": {"bias_g": NAN}}, "sensors.bias_g = nan"),
    ({"delay": {"crossover_hz": [1.0, NAN]}}, "delay.crossover_hz[1] = nan"),
    ({"inputs": {"lateral_cyclic": {"kind": "sine", "amplitude": -INF, "freq_hz": 5.0}}},
     "inputs.lateral_cyclic.amplitude = -inf"),
    ({"boards": [{"name": "a", "mount": "shaft", "stations_in": [NAN]}]}, "boards[0].stations_in[0] = nan"),
    ({"observer": {"assumed_hinge_in": NAN}}, "observer.assumed_hinge_in = nan"),
], ids=["rpm_profile-rpm", "rpm_profile-t", "duration", "bias", "crossover", "amplitude", "station", "hinge"])
def test_nan_and_inf_are_refused(data, key):
    msg = refused(data)
    assert msg.startswith(key) and "finite" in msg


def test_nan_through_set():
    assert refused({}, parse_sets(["uart.baud=nan"])).startswith("uart.baud = nan")
    assert refused({}, parse_sets(["clock.timer_hz=+inf"])).startswith("clock.timer_hz = inf")


# -- booleans are not numbers, numbers are not booleans ---------------------------------------
@pytest.mark.parametrize("data, key", [
    ({"rotor": {"blades": True}}, "rotor.blades = true"),
    ({"duration_s": True}, "duration_s = true"),
    ({"uart": {"stop_bits": True}}, "uart.stop_bits = true"),
    ({"packets": {"sample_bytes": True}}, "packets.sample_bytes = true"),
    ({"seed": False}, "seed = false"),
], ids=["blades", "duration", "stop_bits", "sample_bytes", "seed"])
def test_booleans_are_not_numbers(data, key):
    msg = refused(data)
    assert msg.startswith(key) and "boolean" in msg


def test_numbers_are_not_booleans():
    assert refused({"timing": {"ideal": 1}}).startswith("timing.ideal = 1: Input should be a valid boolean")
    assert refused({"rotor": {"gravity": "yes"}}).startswith("rotor.gravity = 'yes'")


def test_a_fractional_count_is_refused():
    assert refused({"rotor": {"blades": 3.5}}).startswith("rotor.blades = 3.5")


# -- physical consistency ------------------------------------------------------------------
def test_station_100_in_on_a_12_in_rotor():
    msg = refused({"boards": [{"name": "inboard", "mount": "shaft", "stations_in": [1.1, 1.9]},
                              {"name": "outboard", "mount": "blade", "stations_in": [6.85, 100.0]}]})
    assert msg.startswith("boards[1].stations_in[1] = 100.0") and "radius_in = 12" in msg


def test_a_blade_station_inboard_of_the_hinge():
    msg = refused({}, {"boards.1.stations_in": [1.0, 7.75]})
    assert msg.startswith("boards[1].stations_in[0] = 1.0") and "hinge_offset_in = 1.3" in msg


def test_a_shaft_station_outside_the_rotor():
    msg = refused({}, {"boards.0.stations_in": [1.1, 12.0]})
    assert msg.startswith("boards[0].stations_in[1] = 12.0") and "radius_in = 12" in msg


def test_the_hinge_inside_the_rotor():
    msg = refused({"rotor": {"hinge_offset_in": 12.0}})
    assert msg.startswith("rotor.hinge_offset_in = 12.0") and "radius_in" in msg


def test_assumed_stations_inside_the_rotor_and_one_per_accelerometer():
    assert refused({"observer": {"assumed_stations_in": [1.1, 1.9, 6.85, 70.0]}}) \
        .startswith("observer.assumed_stations_in[3] = 70.0")
    msg = refused({"observer": {"assumed_stations_in": [1.0, 2.0]}})
    assert "observer.assumed_stations_in has 2 entries" in msg and "4 accelerometers" in msg


def test_a_timer_too_slow_to_divide_the_rev():
    msg = refused({"clock": {"timer_hz": 1}})  # was a ZeroDivisionError in the observer
    assert msg.startswith("clock.timer_hz = 1") and "timer_hz >= 320" in msg
    # An explicit free-running rate faster than the timer ticks is refused; the emergent one
    # (the saturated count divided by the samples per rev) always ticks 1023 times a sample.
    msg = refused({"clock": {"timer_hz": 100, "fallback_hz": 140.0}, "rotor": {"rpm": 0}})
    assert "fallback_hz" in msg
    assert from_dict({"clock": {"timer_hz": 100}, "rotor": {"rpm": 0}}).clock.fallback_hz == 100 / 1023


# -- bounds that keep the work and memory finite -----------------------------------------------
@pytest.mark.parametrize("data, key", [
    ({"flap": {"step_s": 1e-12}}, "flap.step_s = 1e-12"),  # tried to allocate terabytes
    ({"clock": {"min_rpm": 1e-300}}, "clock.min_rpm = 1e-300"),  # OverflowError
    ({"timing": {"isr_latency_s": 1e300}}, "timing.isr_latency_s = 1e+300"),  # ValueError in the flap model
    ({"inputs": {"collective": {"kind": "constant", "value": 1e300}}}, "inputs.collective.value = 1e+300"),
    ({"sensors": {"noise_g": 1e300}}, "sensors.noise_g = 1e+300"),
    ({"uart": {"baud": 1}}, "uart.baud = 1"),
], ids=["step", "min_rpm", "latency", "signal", "noise", "baud"])
def test_out_of_range_values_that_used_to_crash_or_overflow(data, key):
    assert refused(data).startswith(key)


def test_long_lists_are_refused():
    msg = refused({"delay": {"crossover_hz": [1.0] * 200_000}})
    assert msg.startswith("delay.crossover_hz = ") and "at most 64" in msg
    msg = refused({"rotor": {"rpm_profile": [[float(i), 300.0] for i in range(10_000)]}})
    assert msg.startswith("rotor.rpm_profile = ") and "at most 7200" in msg


# -- --set -----------------------------------------------------------------------------------
@pytest.mark.parametrize("items, text", [
    (["uart.baud"], "expected KEY=VALUE"),
    (["=5"], "the key is empty"),
    (["seed=1", "seed=2"], "--set seed is given twice (1, then 2)"),
    (["rotor.rpm=" + "[" * 3000 + "]" * 3000], "nested too deeply"),
], ids=["no-equals", "empty-key", "twice", "deep-value"])
def test_malformed_set(items, text):
    with pytest.raises(ScenarioError) as ei:
        parse_sets(items)
    assert text in ei.value.messages[0]


def test_set_through_a_value_and_the_same_value_twice():
    assert "boards.0.name is a value, not a section" in refused({}, parse_sets(["boards.0.name.x=1"]))
    assert "is a value, not a section" in refused({"rotor": {"rpm": 300.0}}, parse_sets(["rotor.rpm.x=1"]))
    assert parse_sets(["seed=1", "seed=1"]) == {"seed": 1}


# -- the work a run asks for --------------------------------------------------------------------
def test_the_paper_rig_is_within_the_bounds_and_its_frames_are_right():
    est = costs.check_work(Scenario())
    assert 9_600 <= est.frames <= 9_700  # 30.05 s at 320 samples/s
    assert est.events < 200_000 and est.memory_bytes < 1e9 and not est.over


def test_a_100_khz_free_run_for_an_hour_is_refused_with_its_estimate():
    scn = from_dict({"duration_s": 3600, "flap": {"enabled": False}, "rotor": {"rpm": 0},
                     "clock": {"fallback_hz": 1e5}})
    with pytest.raises(ScenarioError) as ei:
        costs.check_work(scn)
    (msg,) = ei.value.messages
    assert msg.startswith("a timing run of 3600 s, free-running at 100 kHz, would need about")
    assert " GB of memory" in msg and "3.6e9 events" in msg and "--force" in msg
    assert costs.check_work(scn, force=True).frames > 3.5e8  # forced: the estimate, no refusal


def test_a_fine_flap_step_over_a_long_run_is_refused():
    scn = from_dict({"duration_s": 3600, "flap": {"step_s": 1e-6}})
    with pytest.raises(ScenarioError, match=r"flap step 1e-06 s.*flap steps > 1e8"):
        costs.check_work(scn)


def test_the_estimate_follows_the_rpm_profile():
    # Stopped for 1 s (free-running at 140 Hz), then 300 rpm (320 samples/s) for 1 s.
    scn = from_dict({"duration_s": 2.0, "rotor": {"rpm_profile": [[0.0, 0.0], [0.999, 0.0], [1.0, 300.0]]}})
    assert 140 + 320 < costs.estimate(scn).frames < 140 + 320 + 40


# -- command-line arguments --------------------------------------------------------------------
@pytest.mark.parametrize("value", [NAN, INF, -1.0, 0.0])
def test_check_duration(value):
    with pytest.raises(ScenarioError, match=r"--duration = .*finite number of seconds > 0"):
        arguments.check_duration(value)


def test_duration_and_set_duration_disagree():
    with pytest.raises(ScenarioError, match="disagree"):
        arguments.check_duration(5.0, {"duration_s": 10.0})
    arguments.check_duration(5.0, {"duration_s": 5.0})


@pytest.mark.parametrize("n", [-1, 0, 100_000])
def test_check_workers(n):
    with pytest.raises(ScenarioError, match=rf"--workers = {n}: must be a whole number from 1"):
        arguments.check_workers(n)


@pytest.mark.parametrize("address", ["notaurl", "ftp://host:21", "tcp://host", "tcp://host:99999", ""])
def test_scheduler_address_form(address):
    with pytest.raises(ScenarioError, match="not a scheduler address"):
        arguments.check_scheduler(address)


def closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_closed_scheduler_port():
    with pytest.raises(ScenarioError, match="cannot connect to a scheduler there"):
        arguments.check_scheduler(f"tcp://127.0.0.1:{closed_port()}")


def test_vary_twice_and_vary_with_set():
    with pytest.raises(ScenarioError, match=r"--vary seed is given twice .* e\.g\. --vary seed=1,2,3,4"):
        arguments.check_vary_items(["seed=1,2", "seed=3,4"])
    with pytest.raises(ScenarioError, match="--vary seed and --set seed"):
        arguments.check_vary_items(["seed=1,2"], {"seed": 3})


# -- --out and writing files --------------------------------------------------------------------
def test_out_dir_checks(tmp_path):
    f = tmp_path / "a_file"
    f.write_text("x")
    cases = {"": "give a directory name", "  ": "give a directory name", str(f): "exists and is not a directory",
             str(f / "sub"): "is not a directory"}
    link = tmp_path / "dangling"
    link.symlink_to(tmp_path / "nowhere")
    cases[str(link)] = "symbolic link to nothing"
    for text, why in cases.items():
        with pytest.raises(ScenarioError) as ei:
            fileio.check_out_dir(text)
        assert ei.value.messages[0].startswith(f"--out = {text!r}") and why in ei.value.messages[0]
    assert fileio.check_out_dir(str(tmp_path / "new" / "deeper")) == tmp_path / "new" / "deeper"
    assert not (tmp_path / "new").exists()  # checked, not created


@pytest.mark.skipif(os.geteuid() == 0, reason="root can write anywhere")
def test_out_dir_not_writable(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        with pytest.raises(ScenarioError, match="not writable"):
            fileio.check_out_dir(str(ro / "x"))
    finally:
        ro.chmod(0o700)


def test_a_planted_symlink_is_replaced_not_followed(tmp_path):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    out = tmp_path / "out"
    out.mkdir()
    (out / "summary.json").symlink_to(victim)
    fileio.write_text(out / "summary.json", "{}\n")
    assert victim.read_text() == "precious"
    assert not (out / "summary.json").is_symlink() and (out / "summary.json").read_text() == "{}\n"
    mode = stat.S_IMODE((out / "summary.json").stat().st_mode)
    assert mode == 0o666 & ~_umask()  # what open() would have given, not mkstemp's 0600


def _umask() -> int:
    m = os.umask(0)
    os.umask(m)
    return m


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    p = tmp_path / "frames.csv"
    p.write_text("old")
    with pytest.raises(RuntimeError):
        with fileio.atomic_open(p) as f:
            f.write("half")
            raise RuntimeError("disk full")
    assert p.read_text() == "old" and sorted(x.name for x in tmp_path.iterdir()) == ["frames.csv"]
    fileio.write_bytes(p, b"\x00\x01")
    assert p.read_bytes() == b"\x00\x01"


# -- the command line, end to end -----------------------------------------------------------------
def cli(*args, timeout=60):
    return subprocess.run([sys.executable, "-m", "latency_model", *args], capture_output=True, text=True,
                          timeout=timeout)


def assert_refused(p, *texts):
    assert p.returncode == 2, (p.returncode, p.stderr)
    assert "Traceback" not in p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("latency-model: error: "), p.stderr
    for t in texts:
        assert t in p.stderr


def test_cli_non_utf8_and_fifo(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_bytes(b"name = \"\xff\"\n")
    assert_refused(cli("run", str(bad)), "not UTF-8")
    if hasattr(os, "mkfifo"):
        fifo = tmp_path / "fifo.toml"
        os.mkfifo(fifo)
        assert_refused(cli("run", str(fifo), timeout=30), "is a FIFO")


def test_cli_check_refuses_what_run_would_crash_on(tmp_path, paper_path):
    p = tmp_path / "nan_profile.toml"
    p.write_text(paper_path.read_text().replace("[rotor]\n", "[rotor]\nrpm_profile = [[0.0, nan]]\n", 1))
    assert_refused(cli("check", str(p)), "rotor.rpm_profile[0][1] = nan")
    assert_refused(cli("check", str(paper_path), "--set", "observer.assumed_stations_in=[1,2]"),
                   "observer.assumed_stations_in has 2 entries")


def test_cli_out_is_checked_before_the_run(tmp_path, paper_path):
    f = tmp_path / "a_file"
    f.write_text("x")
    # 3000 s would take minutes: a refusal within the timeout shows nothing ran.
    assert_refused(cli("run", str(paper_path), "--duration", "3000", "--out", str(f), timeout=30),
                   "exists and is not a directory")
    assert_refused(cli("run", str(paper_path), "--out", ""), "give a directory name")


def test_cli_refuses_a_huge_run_and_says_what_it_would_need(paper_path):
    p = cli("run", str(paper_path), "--duration", "3600", "--set", "flap.enabled=false", "--set", "rotor.rpm=0",
            "--set", "clock.fallback_hz=1e5", timeout=30)
    assert_refused(p, "would need about", "GB of memory", "--force")


def test_cli_duration_nan_and_bool_set(paper_path):
    assert_refused(cli("run", str(paper_path), "--duration", "nan"), "--duration = nan")
    assert_refused(cli("run", str(paper_path), "--set", "rotor.blades=true"), "rotor.blades = true")


@pytest.mark.slow
def test_cli_table_arguments(tmp_path, paper_path):
    out = str(tmp_path / "t")
    assert_refused(cli("table", str(paper_path), "--out", out, "--workers", "-1"), "--workers = -1")
    assert_refused(cli("table", str(paper_path), "--out", out, "--vary", "seed=1,2", "--vary", "seed=3,4"),
                   "--vary seed is given twice")
    assert_refused(cli("table", str(paper_path), "--out", out, "--scheduler", "notaurl"), "not a scheduler address")
    assert_refused(cli("table", str(paper_path), "--out", out, "--scheduler", f"tcp://127.0.0.1:{closed_port()}"),
                   "cannot connect")


def test_cli_broken_pipe_exits_quietly(paper_path):
    p = subprocess.Popen([sys.executable, "-m", "latency_model", "check", str(paper_path)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    p.stdout.close()  # the reader has gone before the first byte, as `| head -0` does
    err = p.stderr.read().decode()
    p.stderr.close()
    assert p.wait(timeout=60) == 141
    assert err == ""


# -- property: junk never makes a traceback ------------------------------------------------------
def _keys(model=Scenario, prefix=""):
    """Every dotted key of the schema (sections and lists of sections walked once)."""
    from latency_model.scenario import _models_in

    out = []
    for name, f in model.model_fields.items():
        key = prefix + name
        out.append(key)
        for sub in _models_in(f.annotation):
            if sub.__name__ in ("NoSignal", "ConstantSignal", "SineSignal", "ChirpSignal", "ToggleSignal"):
                out.extend(f"{key}.{k}" for k in ("kind", "value", "amplitude", "freq_hz", "duration_s"))
            elif name == "boards":
                out.extend(f"boards.1.{k}" for k in sub.model_fields)
            else:
                out.extend(_keys(sub, key + "."))
    return sorted(set(out))


KEYS = _keys()
scalars = st.one_of(st.none(), st.booleans(), st.integers(-2**70, 2**70), st.floats(allow_nan=True),
                    st.text(max_size=8), st.sampled_from(["paper", "chirp", "blade", "shaft", "none", "tx_complete"]))
junk = st.recursive(scalars, lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=4), inner,
                                                                                         max_size=3), max_leaves=8)


@pytest.mark.slow
@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.dictionaries(st.sampled_from(KEYS), junk, min_size=1, max_size=4))
def test_junk_values_at_random_keys_give_scenario_errors_only(overrides):
    try:
        scn = from_dict({}, overrides)
    except ScenarioError as err:
        assert err.messages and all(isinstance(m, str) and m and "\n" not in m for m in err.messages)
        return
    # Whatever validates is finite and within the bounds the estimate can price.
    est = costs.estimate(scn)
    assert est.frames >= 1 and math.isfinite(est.memory_bytes)


SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"


@pytest.mark.parametrize("name", sorted(p.name for p in SCENARIOS.glob("*.toml")))
def test_the_shipped_scenarios_still_load(name):
    if name.startswith("sweep_"):  # a sweep file: its scenario and every point
        from latency_model.studies import sweep

        base, points = sweep.prepare(sweep.load_sweep(SCENARIOS / name))
        sweep.validate(base, points)
        return
    costs.check_work(from_dict(read_mapping(SCENARIOS / name)))


@pytest.mark.slow
def test_run_outputs_never_follow_a_planted_symlink(tmp_path):
    """Every file a run writes replaces a symlink planted at its path instead of writing
    through it (summary, tables, exports, figures)."""
    import latency_model as lm

    victim = tmp_path / "victim.txt"
    victim.write_text("keep")
    out = tmp_path / "out"
    out.mkdir()
    names = ["summary.json", "frames.csv", "frames.parquet", "traces.csv", "equivalent_model.py",
             "equivalent_model.m", "equivalent_model.json", "timeline.png", "bode.png"]
    for n in names:
        (out / n).symlink_to(victim)
    r = lm.run(SCENARIOS / "paper_2011.toml", duration_s=3.0)
    r.write(out)
    assert victim.read_text() == "keep"
    for n in names:
        assert not (out / n).is_symlink(), n
