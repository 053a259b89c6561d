"""Writing a run's files: the figures in forked children beside the tables, the same files as in order."""

import os
from pathlib import Path

import pytest

from latency_model.results import files
from latency_model.results.files import write_in_parallel


def _writer(path, text):
    def job():
        path.write_text(text + f" by {os.getpid()}")
        return [path]
    return job


def _fails():
    raise RuntimeError("this figure cannot be drawn")


@pytest.mark.skipif(not files._can_fork(), reason="needs fork and a second CPU")
def test_background_jobs_run_in_children_and_return_their_paths_in_order(tmp_path):
    a, b, c = (tmp_path / n for n in ("a", "b", "c"))
    written = write_in_parallel([_writer(b, "b"), _writer(c, "c")], _writer(a, "a"))
    assert written == [a, b, c]
    pids = {p.read_text().split(" by ")[1] for p in written}
    assert str(os.getpid()) in pids and len(pids) == 3  # each background job in its own process


def test_a_failing_child_job_raises_here(tmp_path):
    """The child's failure is not lost: the job runs again here and raises its own error."""
    with pytest.raises(RuntimeError, match="cannot be drawn"):
        write_in_parallel([_fails], _writer(tmp_path / "a", "a"))
    assert (tmp_path / "a").exists()  # the foreground finished first


def test_serial_when_switched_off(tmp_path, monkeypatch):
    monkeypatch.setenv("LATENCY_MODEL_SERIAL_WRITE", "1")
    written = write_in_parallel([_writer(tmp_path / "b", "b")], _writer(tmp_path / "a", "a"))
    assert {p.read_text().split(" by ")[1] for p in written} == {str(os.getpid())}


def _children() -> set[int]:
    """This process's child processes, zombies included (Linux: /proc/self/task/*/children)."""
    out = set()
    for f in Path("/proc/self/task").glob("*/children"):
        out |= {int(p) for p in f.read_text().split()}
    return out


@pytest.mark.skipif(not files._can_fork() or not Path("/proc/self/task").exists(),
                    reason="needs fork, a second CPU and /proc")
def test_a_failing_foreground_waits_for_its_children(tmp_path):
    """When the tables fail, the figures' children still finish (no half-written file, no zombie)."""
    before = _children()  # other tests' processes (a pool, a kernel) may live on in this worker
    with pytest.raises(RuntimeError, match="cannot be drawn"):
        write_in_parallel([_writer(tmp_path / "b", "b")], _fails)
    assert (tmp_path / "b").read_text().startswith("b by ")
    assert _children() <= before  # every child of the write reaped


_PREPARED = []


@pytest.mark.skipif(not files._can_fork(), reason="needs fork and a second CPU")
def test_prepare_runs_once_here_before_the_children_are_forked(tmp_path):
    """What ``prepare`` loads is there in every child: it ran once, in this process, before any fork."""
    def prepare():
        _PREPARED.append(os.getpid())

    def child_sees_it():
        p = tmp_path / "b"
        p.write_text(f"{_PREPARED} in {os.getpid()}")
        return [p]

    write_in_parallel([child_sees_it], _writer(tmp_path / "a", "a"), prepare=prepare)
    text = (tmp_path / "b").read_text()
    assert _PREPARED == [os.getpid()]
    assert text.startswith(f"[{os.getpid()}] in ") and not text.endswith(f" {os.getpid()}")
