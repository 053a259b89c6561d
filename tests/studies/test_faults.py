"""`latency-model faults`: the fault scenarios end to end.

Each scenario is run shortened (its fault moved to 2.5 s of a 6 s run), so the suite stays
short; the fault table, the byte accounting and determinism are checked on the outputs.
"""

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

from latency_model import cli

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = sorted((ROOT / "scenarios").glob("faults_*.toml"))
#: The shortened runs: 6 s with the fault at 2.5 s (the chirp follows the duration).
SHORT = ["--duration", "6", "--set", "faults.0.start_s=2.5"]
FRAME_S = 0.2 / 64  # the paper's rig: 300 rpm, 64 samples/rev


def _faults(tmp_path, scenario, *extra):
    out = tmp_path / Path(scenario).stem
    code = cli.main(["faults", str(scenario), *SHORT, "--out", str(out), "-q", *extra])
    assert code == 0
    with open(out / "fault_table.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    summary = json.loads((out / "summary.json").read_text())
    return out, rows, summary


def _num(v):
    return None if v in ("", None) else float(v)


def test_the_four_fault_scenarios_exist():
    names = {p.stem for p in SCENARIOS}
    assert {"faults_dead_outboard", "faults_slipring_ber", "faults_stuck_outboard_accel",
            "faults_lost_rev"} <= names


@pytest.mark.parametrize("scenario", SCENARIOS, ids=[p.stem for p in SCENARIOS])
def test_fault_scenario_runs_and_bytes_balance(tmp_path, scenario):
    out, rows, summary = _faults(tmp_path, scenario, "--no-baseline")
    assert len(rows) == 1
    b = summary["bytes"]
    assert b["balanced"] is True
    assert b["sent"] + b.get("inserted", 0) == b["delivered"] + b["rejected"] + b["dropped"] + b["in_flight"]
    for name, link in b["links"].items():
        assert link["sent"] + link.get("inserted", 0) == (link["delivered"] + link["rejected"] + link["dropped"]
                                                         + link["in_flight"]), name
    assert (out / "fault_table.md").exists() and (out / "faults.png").exists() and (out / "fault_0.png").exists()


def test_silent_outboard_board_is_timed_out_flagged_and_held(tmp_path):
    """The hub times out, frames keep coming, the estimate is flagged and held; the fault
    table and the delay table show the effect."""
    out, rows, summary = _faults(tmp_path, ROOT / "scenarios" / "faults_dead_outboard.toml")
    r = rows[0]
    window_s = float(r["end_s"]) - float(r["start_s"])
    assert window_s == pytest.approx(3.0)
    # Frames keep coming through the fault: the hub clock and the hub packets do not stop.
    assert int(r["frames_in_window"]) >= 0.95 * window_s / FRAME_S
    # The hub times out on the silent board in every frame of the window.
    assert summary["timeouts"] >= 0.95 * window_s / FRAME_S
    # Flagged at once (the first partial frame closes at the next hub packet), and held first.
    assert r["detected"] == "True"
    assert _num(r["time_to_detect_s"]) <= 3 * FRAME_S
    assert r["first_status"] == "held"
    # No unflagged estimate is worse than the healthy run's error allows.
    assert _num(r["peak_error_unflagged_rad"]) is None or _num(r["peak_error_unflagged_rad"]) <= 5 * _num(
        r["tolerance_rad"])
    assert _num(r["time_to_recover_s"]) is not None
    with open(out / "delay_table.csv", newline="") as f:
        table = list(csv.DictReader(f))
    assert [t["run"] for t in table] == ["baseline", "faulted"]


def test_lost_rev_is_detected_within_the_stated_bound(tmp_path):
    _, rows, summary = _faults(tmp_path, ROOT / "scenarios" / "faults_lost_rev.toml", "--no-baseline")
    r = rows[0]
    # The stated bound: lost_pulse_revs measured revs after the last toggle the host saw,
    # plus one frame interval; the hub clock free-runs by then (at about 140.5 Hz, the
    # paper's "about 140 Hz"), so one free-running interval, plus the host's latency.
    bound_s = summary["scenario"]["observer"]["lost_pulse_revs"] * 0.2
    assert r["detected"] == "True"
    assert _num(r["time_to_detect_s"]) <= bound_s + 1 / 140.0 + FRAME_S
    assert _num(r["time_to_recover_s"]) is not None
    # No estimate published as valid is worse than the healthy run allows: not the step
    # across the clock's 0.1 s wait for the lost edge, not the filter's restart transient.
    unflagged = _num(r["peak_error_unflagged_rad"])
    assert unflagged is None or unflagged <= 3 * _num(r["tolerance_rad"])


def test_stuck_accelerometer_is_detected(tmp_path):
    _, rows, summary = _faults(tmp_path, ROOT / "scenarios" / "faults_stuck_outboard_accel.toml", "--no-baseline")
    r = rows[0]
    stuck = summary["scenario"]["observer"]["stuck_frames"]
    assert r["detected"] == "True"
    assert _num(r["time_to_detect_s"]) <= (stuck + 2) * FRAME_S


def test_slipring_ber_with_crc_never_accepts_a_corrupted_packet(tmp_path):
    _, rows, summary = _faults(tmp_path, ROOT / "scenarios" / "faults_slipring_ber.toml", "--no-baseline",
                               "--set", "faults.0.rate=1e-4")
    b = summary["bytes"]["links"]["slipring"]
    assert b["rejected"] > 0  # at 1e-4 some 1,500 packets of 6 s are hit
    # Every frame the observer used was complete and checked: its estimate error is the
    # healthy one (no corrupted sample got through).
    assert _num(rows[0]["peak_error_unflagged_rad"]) <= 5 * _num(rows[0]["tolerance_rad"])


def test_same_seed_and_faults_give_identical_outputs(tmp_path):
    scn = ROOT / "scenarios" / "faults_slipring_ber.toml"
    a, _, _ = _faults(tmp_path / "a", scn, "--no-baseline", "--set", "faults.0.rate=1e-4")
    b, _, _ = _faults(tmp_path / "b", scn, "--no-baseline", "--set", "faults.0.rate=1e-4")
    for name in ("fault_table.csv", "summary.json", "delay_table.csv"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name


def test_faults_without_faults_is_a_one_line_error(tmp_path, capsys):
    code = cli.main(["faults", str(ROOT / "scenarios" / "paper_2011.toml"), "--duration", "1",
                     "--out", str(tmp_path / "x")])
    assert code == 2
    err = capsys.readouterr().err
    assert "no [[faults]]" in err and "Traceback" not in err


def test_the_baseline_in_its_own_process_is_the_baseline_here():
    from latency_model.scenario import resolve
    from latency_model.studies.faults import Baseline, baseline_row

    scn = resolve(ROOT / "scenarios" / "faults_dead_outboard.toml", {"faults.0.start_s": 0.3}, 0.6)
    baseline = Baseline(scn)
    baseline.close()  # (the process ends once the row is made; the row still arrives)
    here = baseline_row(scn)
    there = baseline.row.result(timeout=300)
    assert there["run"] == "baseline" and json.dumps(there, sort_keys=True) == json.dumps(here, sort_keys=True)


def test_the_tables_written_in_the_baseline_process_are_the_tables_written_here(tmp_path):
    """The baseline's process, once its row is made, writes the delay tables (beside the drawer's
    figures): the same files as :func:`write_delay_tables` here, and the row is the one made here."""
    from latency_model.scenario import resolve
    from latency_model.studies.faults import Baseline, baseline_row, write_delay_tables

    scn = resolve(ROOT / "scenarios" / "faults_dead_outboard.toml", {"faults.0.start_s": 0.3}, 0.6)
    baseline = Baseline(scn)
    try:
        there_row = baseline.row.result(timeout=300)
        rows = [there_row, {**there_row, "run": "faulted"}]
        there = baseline.write(write_delay_tables, rows, tmp_path / "there").result(timeout=300)
    finally:
        baseline.close()
    assert json.dumps(there_row, sort_keys=True) == json.dumps(baseline_row(scn), sort_keys=True)
    here = write_delay_tables(rows, tmp_path / "here")
    assert [p.name for p in there] == [p.name for p in here] and "delay_table.csv" in [p.name for p in here]
    for a, b in zip(there, here):
        n = 116 if a.suffix == ".mat" else 0  # (a MAT file's header has the time it was written)
        assert a.parent == tmp_path / "there" and a.read_bytes()[n:] == b.read_bytes()[n:], a.name


def test_the_drawer_loads_pandas_only_for_the_delay_tables():
    """The fault figures read the run's NumPy columns: a drawer loads pandas only when it will
    write the delay tables too (no baseline process to write them)."""
    code = ("import sys\n"
            "from latency_model.plots._figure import png_setup\n"
            "from latency_model.studies.faults import Drawer\n"
            "def loaded():\n"
            "    return 'pandas' in sys.modules\n"
            "for tables in (False, True):\n"
            "    d = Drawer(png_setup, tables=tables)\n"
            "    print(tables, d.draw(loaded).result(timeout=120))\n"
            "    d.close()\n"
            "assert 'pandas' not in sys.modules\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert p.stdout.split() == ["False", "False", "True", "True"]


@pytest.mark.slow
def test_the_figures_drawn_in_the_drawer_are_the_figures_drawn_here(tmp_path):
    """The drawer gets the run pickled without its Model (:func:`portable`), loads matplotlib
    while the run goes on, and draws the same PNG files, byte for byte."""
    from latency_model.plots._figure import png_setup
    from latency_model.plots.faults import fault_pngs
    from latency_model.results.run import run
    from latency_model.scenario import resolve
    from latency_model.studies.faults import Drawer, portable

    scn = resolve(ROOT / "scenarios" / "faults_dead_outboard.toml", {"faults.0.start_s": 0.3}, 0.6)
    for d in ("there", "here"):
        (tmp_path / d).mkdir()
    drawer = Drawer(png_setup)
    result = run(scn)
    there = drawer.draw(fault_pngs, portable(result), tmp_path / "there").result(timeout=300)
    drawer.close()
    here = fault_pngs(result, tmp_path / "here")
    assert [p.name for p in there] == [p.name for p in here] == ["faults.png", "fault_0.png"]
    for a, b in zip(there, here):
        assert a.parent == tmp_path / "there" and a.read_bytes() == b.read_bytes(), a.name


@pytest.mark.slow
@pytest.mark.parametrize("extra", [("--no-baseline",), ()], ids=["no_baseline", "baseline"])
def test_faults_with_serial_writes_writes_the_same_files(tmp_path, monkeypatch, extra):
    """Without a second process (``LATENCY_MODEL_SERIAL_WRITE``: no drawer, the tables written here)
    the files are the same, and so is the list of them; with a baseline, its process wrote the
    delay tables."""
    scn = ROOT / "scenarios" / "faults_dead_outboard.toml"
    a, _, _ = _faults(tmp_path / "a", scn, *extra)
    monkeypatch.setenv("LATENCY_MODEL_SERIAL_WRITE", "1")
    b, _, _ = _faults(tmp_path / "b", scn, *extra)
    names = sorted(p.name for p in a.iterdir())
    assert names == sorted(p.name for p in b.iterdir()) and "fault_0.png" in names
    assert "delay_table.csv" in names and "summary.json" in names
    for name in names:
        if name != "delay_table.mat":  # (its header has the time it was written)
            assert (a / name).read_bytes() == (b / name).read_bytes(), name
    assert (a / "delay_table.mat").read_bytes()[116:] == (b / "delay_table.mat").read_bytes()[116:]
