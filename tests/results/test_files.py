"""Writing a run's files: the figures in forked children beside the tables (forked at the write, or before the
run: the figure worker), the same files as in order."""

import os
import shlex
import subprocess
import sys
import time
from pathlib import Path

import pytest

from latency_model.drawing import drawer
from latency_model.results import files
from latency_model.results.files import FigureWorker, write_in_parallel

PAPER = Path(__file__).resolve().parents[2] / "scenarios" / "paper_2011.toml"


def _writer(path, text):
    def job():
        path.write_text(text + f" by {os.getpid()}")
        return [path]
    return job


def _fails():
    raise RuntimeError("this figure cannot be drawn")


@pytest.mark.skipif(not files.can_fork(), reason="needs fork and a second CPU")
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


def test_a_failing_foreground_waits_for_its_children(tmp_path, children):
    """When the tables fail, the figures' children still finish (no half-written file, no zombie)."""
    before = children()  # other tests' processes (a pool, a kernel) may live on in this worker
    with pytest.raises(RuntimeError, match="cannot be drawn"):
        write_in_parallel([_writer(tmp_path / "b", "b")], _fails)
    assert (tmp_path / "b").read_text().startswith("b by ")
    assert children() <= before  # every child of the write reaped


_PREPARED = []


@pytest.mark.skipif(not files.can_fork(), reason="needs fork and a second CPU")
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


_LOADED = []


@drawer("test_files_note")
def _note(view, path, fail_in=None):
    """A test 'figure': the view's text, what was loaded and the writing process's id into ``path``; fails in
    every process but ``fail_in``."""
    if fail_in is not None and os.getpid() != fail_in:
        raise RuntimeError("this figure cannot be drawn here")
    Path(path).write_text(f"{view} {_LOADED} by {os.getpid()}")
    return Path(path)


@pytest.mark.skipif(not files.can_fork(), reason="needs fork and a second CPU")
def test_worker_loads_first_then_draws_the_jobs_in_two_processes(tmp_path):
    """Forked before the view exists, the worker draws it from the pickle; its fork the jobs it is given;
    the paths in the jobs' order."""
    worker = FigureWorker.start(lambda: _LOADED.append("loaded"))
    view = {"drawn from": "the view"}
    paths = [tmp_path / n for n in "abc"]
    worker.submit(view, [("test_files_note", {"path": p}) for p in paths], beside=[1])
    assert worker.finish(view) == paths
    worker.close()
    pids = [p.read_text().split(" by ")[1] for p in paths]
    assert all(p.read_text().startswith(f"{view} ['loaded'] by ") for p in paths)  # loaded before drawing
    assert str(os.getpid()) not in pids and pids[0] == pids[2] != pids[1]
    assert _LOADED == []  # in the worker, not here


@pytest.mark.skipif(not files.can_fork(), reason="needs fork and a second CPU")
def test_jobs_the_worker_fails_are_drawn_here_and_raise_here(tmp_path):
    """A job that fails in the worker is drawn again here: its own error if it fails here too, else its file."""
    worker = FigureWorker.start()
    worker.submit("v", [("test_files_note", {"path": tmp_path / "a", "fail_in": os.getpid()})])
    assert worker.finish("here") == [tmp_path / "a"]
    assert (tmp_path / "a").read_text() == f"here [] by {os.getpid()}"
    worker.close()
    worker = FigureWorker.start()  # the fork's half fails: every job drawn here again, in order
    jobs = [("test_files_note", {"path": tmp_path / "c"}), ("test_files_note", {"path": tmp_path / "d",
                                                                                "fail_in": os.getpid()})]
    worker.submit("v", jobs)  # the second half, the second job
    assert worker.finish("here") == [tmp_path / "c", tmp_path / "d"]
    assert {(tmp_path / n).read_text() for n in "cd"} == {f"here [] by {os.getpid()}"}
    worker.close()
    worker = FigureWorker.start()
    worker.submit("v", [("test_files_note", {"path": tmp_path / "b", "fail_in": -1})])
    with pytest.raises(RuntimeError, match="cannot be drawn here"):
        worker.finish("here")
    worker.close()


def test_a_worker_sent_nothing_is_stopped_and_reaped(tmp_path, children):
    """A run that fails before its figures leaves no worker behind, even one still loading."""
    before = children()
    marker = tmp_path / "loaded"
    worker = FigureWorker.start(lambda: (time.sleep(60), marker.write_text("waited for")))
    assert worker.pid in children()
    worker.close()
    assert not marker.exists()  # stopped, not waited for to the end of its minute
    assert children() <= before


class _Unpicklable:
    def __reduce__(self):
        raise ValueError("this view cannot be pickled")


def test_a_view_that_fails_to_pickle_leaves_no_worker_waiting(tmp_path, children):
    """An error while the view is pickled (other than "not picklable", which draws here) is raised, and the
    worker, which was sent nothing, is stopped and reaped, not waited for."""
    before = children()
    marker = tmp_path / "loaded"
    worker = FigureWorker.start(lambda: (time.sleep(60), marker.write_text("waited for")))
    with pytest.raises(ValueError, match="cannot be pickled"):
        worker.submit(_Unpicklable(), [("test_files_note", {"path": tmp_path / "a", "fail_in": None})])
    worker.close()
    assert not marker.exists()  # stopped, not waited for to the end of its minute
    assert children() <= before


def test_run_out_with_stdout_closed_writes_its_files(tmp_path):
    """A program started with its stdout closed (``>&-``: ``sys.stdout`` is None) forks its figure worker,
    writes every file and exits 0."""
    out = tmp_path / "out"
    cmd = (f"{shlex.quote(sys.executable)} -m latency_model run {shlex.quote(str(PAPER))} --duration 0.5 "
           f"--out {shlex.quote(str(out))} >&-")
    p = subprocess.run(["sh", "-c", cmd], capture_output=False, stderr=subprocess.PIPE, text=True)
    assert (p.returncode, p.stderr) == (0, "")
    assert {"summary.json", "frames.parquet", "timeline.png"} <= {f.name for f in out.iterdir()}


def test_no_worker_when_switched_off(monkeypatch):
    monkeypatch.setenv("LATENCY_MODEL_SERIAL_WRITE", "1")
    assert FigureWorker.start() is None


# -- tables by Arrow ------------------------------------------------------------------------------
def test_a_table_of_every_column_kind_reads_back_as_written_without_pandas(tmp_path):
    """Numbers (NaN as null), booleans with and without missing entries, text with a comma,
    a quote and an empty string, a column of None: both files read back value for value, and
    writing them imports no pandas."""
    code = (
        "import sys, numpy as np\n"
        "from pathlib import Path\n"
        "from latency_model.results.files import write_table\n"
        "cols = {'i': np.array([1, -2, 3], dtype=np.int64), 'f': np.array([0.1, np.nan, 1e-300]),\n"
        "        'b': np.array([True, False, True]), 'nb': np.array([True, None, False], dtype=object),\n"
        "        's': np.array(['a,b', None, 'q\"x'], dtype=object), 'e': np.array(['', 'x', None], dtype=object),\n"
        "        'n': np.array([None] * 3, dtype=object)}\n"
        f"write_table(cols, Path({str(tmp_path)!r}), 't')\n"
        "assert 'pandas' not in sys.modules, 'pandas imported'\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    import pandas as pd
    import pyarrow.parquet as pq

    schema = pq.read_schema(tmp_path / "t.parquet")
    assert [str(schema.field(k).type) for k in "i f b nb s e n".split()] == \
        ["int64", "double", "bool", "bool", "string", "string", "null"]
    t = pq.read_table(tmp_path / "t.parquet").to_pydict()
    assert t == {"i": [1, -2, 3], "f": [0.1, None, 1e-300], "b": [True, False, True], "nb": [True, None, False],
                 "s": ["a,b", None, 'q"x'], "e": ["", "x", None], "n": [None] * 3}
    csv = pd.read_csv(tmp_path / "t.csv", keep_default_na=False, na_values={"f": [""]})
    assert csv["f"].tolist()[::2] == [0.1, 1e-300] and csv["i"].tolist() == [1, -2, 3]
    assert csv["s"].tolist() == ["a,b", "", 'q"x'] and csv["b"].tolist() == [True, False, True]
    # A null text is an empty cell, an empty text a quoted one.
    assert (tmp_path / "t.csv").read_text().splitlines()[1:] == [
        '1,0.1,true,true,"a,b","",', "-2,,false,,,\"x\",", '3,1e-300,true,false,"q""x",,']
