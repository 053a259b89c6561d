"""The fault figures: drawn beside each other in two processes, the same files as in one."""

from pathlib import Path

import pytest

from latency_model.plots.faults import fault_pngs
from latency_model.results.run import run
from latency_model.scenario import resolve

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow  # a run and four figures
def test_fault_figures_drawn_in_two_processes_are_those_drawn_in_one(tmp_path, monkeypatch):
    scn = resolve(ROOT / "scenarios" / "faults_dead_outboard.toml", {"faults.0.start_s": 0.4,
                                                                      "faults.0.duration_s": 0.3}, 1.0)
    result = run(scn)
    (tmp_path / "two").mkdir()
    (tmp_path / "one").mkdir()
    two = fault_pngs(result, tmp_path / "two")
    monkeypatch.setenv("LATENCY_MODEL_SERIAL_WRITE", "1")
    one = fault_pngs(result, tmp_path / "one")
    assert [p.name for p in two] == [p.name for p in one] == ["faults.png", "fault_0.png"]
    for a, b in zip(two, one):
        assert a.read_bytes() == b.read_bytes(), a.name
        assert a.stat().st_size > 10_000
