"""Writing a run's files: JSON without NaN, tables at full float64 precision (Arrow: CSV and Parquet).

Every file goes through :func:`latency_model.fileio.atomic_open`: a temporary file in the
directory replaces the target, so a symbolic link planted there is never followed.
"""

from __future__ import annotations

import gc
import json
import math
import os
import pickle
import signal
import sys
import threading
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np

from latency_model import drawing
from latency_model.fileio import atomic_open, write_text
from latency_model.progress import silence, step

#: Rows per Parquet row group and per CSV batch when writing tables [-].
WRITE_CHUNK_ROWS = 65536


def _arrow_column(values):
    """One column as an Arrow array, NaN and None as null, built from its buffers:
    ``pyarrow.array`` would import pandas to check the type of its argument (0.3 s).

    A NumPy number or boolean column keeps its memory (no copy); an object column of text
    or of booleans (each entry the one kind, or None) becomes Arrow text or booleans, one of
    None only the null type; any other object column is Arrow's own conversion."""
    import pyarrow as pa

    v = np.ascontiguousarray(values)
    if v.dtype.kind == "O":
        return _arrow_objects(v)
    if v.dtype.kind not in "biuf":  # fixed-width text, dates: Arrow's own conversion
        return pa.array(v, from_pandas=True)
    if v.dtype == bool:  # Arrow's booleans are bits
        return pa.Array.from_buffers(pa.bool_(), len(v), [None, pa.py_buffer(np.packbits(v, bitorder="little"))])
    validity, nulls = None, 0
    if v.dtype.kind == "f":
        missing = np.isnan(v)
        nulls = int(missing.sum())
        if nulls:
            validity = pa.py_buffer(np.packbits(~missing, bitorder="little"))
    return pa.Array.from_buffers(pa.from_numpy_dtype(v.dtype), len(v), [validity, pa.py_buffer(v)], null_count=nulls)


def _arrow_objects(v: np.ndarray):
    """:func:`_arrow_column` of an object column (see there)."""
    import pyarrow as pa

    n = len(v)
    present = np.fromiter((x is not None for x in v), dtype=bool, count=n)
    nulls = n - int(present.sum())
    if nulls == n:
        return pa.nulls(n)
    kinds = {type(x) for x in v[present]}
    validity = pa.py_buffer(np.packbits(present, bitorder="little")) if nulls else None
    if kinds <= {bool, np.bool_}:
        bits = np.packbits(np.fromiter((bool(x) for x in v), dtype=bool, count=n), bitorder="little")
        return pa.Array.from_buffers(pa.bool_(), n, [validity, pa.py_buffer(bits)], null_count=nulls)
    if kinds == {str}:
        data = [x.encode() if x is not None else b"" for x in v]
        offsets = np.zeros(n + 1, dtype=np.int64)
        np.cumsum([len(b) for b in data], out=offsets[1:])
        big = offsets[-1] >= 2 ** 31
        kind, offsets = (pa.large_string(), offsets) if big else (pa.string(), offsets.astype(np.int32))
        return pa.Array.from_buffers(kind, n, [validity, pa.py_buffer(offsets), pa.py_buffer(b"".join(data))],
                                     null_count=nulls)
    return pa.array(v, from_pandas=True)


def _arrow_table(table):
    """The Arrow table of ``table`` (a mapping of column name to column, with ``items()``:
    a :class:`~latency_model.records.ColumnTable`, a ``pandas.DataFrame`` or a dict of
    NumPy arrays), built once from its columns (:func:`_arrow_column`: no copy of a numeric
    column), NaN as null (as ``pandas`` writes an empty CSV cell and a Parquet null)."""
    import pyarrow as pa

    return pa.table({str(k): _arrow_column(v) for k, v in table.items()})


def write_table(table, out: Path, name: str) -> list[Path]:
    """``<name>.csv`` and ``<name>.parquet`` from one Arrow table, pandas not needed.

    ``table``: a mapping of column name to column with ``items()`` (a
    :class:`~latency_model.records.ColumnTable`, a ``pandas.DataFrame``, a dict of NumPy
    arrays; an object column holds text, or booleans, or None, see :func:`_arrow_column`).

    The CSV holds every float64 in its shortest round-trip form (``pandas.read_csv`` reads
    it back bit for bit), NaN and None as an empty cell, booleans as ``true``/``false``;
    the Parquet file holds the columns as they are (float64, int, bool, text), NaN and None
    as null. Both are written by Arrow in batches of :data:`WRITE_CHUNK_ROWS` rows, from the
    same Arrow table.

    Parameters
    ----------
    table : mapping
        The columns, in order.
    out : Path
        The directory.
    name : str
        The files' name, without the suffix.

    Returns
    -------
    list of Path
        The CSV file and the Parquet file.
    """
    import pyarrow.csv as pcsv
    import pyarrow.parquet as pq

    step(f"writing {name}.csv and {name}.parquet")
    at = _arrow_table(table)
    written = []
    p = out / f"{name}.csv"
    with atomic_open(p, "wb") as f:
        pcsv.write_csv(at, f, pcsv.WriteOptions(batch_size=WRITE_CHUNK_ROWS, quoting_style="needed",
                                                  quoting_header="none"))  # names are identifiers
    written.append(p)
    p = out / f"{name}.parquet"
    with atomic_open(p, "wb") as f:
        pq.write_table(at, f, row_group_size=WRITE_CHUNK_ROWS)
    written.append(p)
    return written


def clean_json(o):
    """A copy with non-finite floats as None (JSON has no inf or NaN)."""
    if isinstance(o, Mapping):
        return {k: clean_json(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [clean_json(v) for v in o]
    if isinstance(o, (float, np.floating)):
        return float(o) if math.isfinite(o) else None
    return o


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, float) and not math.isfinite(o):
        return None
    raise TypeError(type(o).__name__)


def write_json(obj, path: Path) -> Path:
    """``obj`` as indented JSON (non-finite floats as null), written atomically.

    Parameters
    ----------
    obj : mapping, list or scalar
        Plain JSON types, NumPy scalars allowed (a :class:`~latency_model.results.summary.RunSummary` as its
        ``as_dict()``).
    path : Path
        The file to write (through :func:`latency_model.fileio.write_text`).

    Returns
    -------
    Path
        ``path``.
    """
    return write_text(path, json.dumps(clean_json(obj), indent=2, default=_json_default) + "\n")


def can_fork() -> bool:
    """Whether work may go to a forked child process beside this one.

    Returns
    -------
    bool
        True with ``os.fork`` (POSIX) and a second CPU, unless ``LATENCY_MODEL_SERIAL_WRITE``
        is set (then everything runs in this process).
    """
    return (hasattr(os, "fork") and (os.cpu_count() or 1) > 1
            and not os.environ.get("LATENCY_MODEL_SERIAL_WRITE"))


def flush_streams() -> None:
    """Flush stdout and stderr before a fork, so that a child does not write their buffers a second time; a
    stream that is absent (``None``, e.g. a program started with its stdout closed) or closed is left alone."""
    for stream in (sys.stdout, sys.stderr):
        if stream is not None:
            try:
                stream.flush()
            except (OSError, ValueError):
                pass


def fork_child(work: Callable[[], bytes]) -> tuple[int, int]:
    """Fork a child process that runs ``work()`` and sends back the bytes it returns, beside this process.

    The child inherits everything this process has (nothing is pickled to it), shows no progress (its
    parent does) and leaves without the parent's exit handlers, with status 0 only when its bytes were
    sent.

    Parameters
    ----------
    work : callable
        Zero-argument, run in the child; returns the bytes to send back.

    Returns
    -------
    (pid, fd) : tuple of int
        The child's process id and the pipe to read its bytes from: give both to :func:`join_child`.
    """
    flush_streams()
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:
        code = 1
        try:
            silence()
            os.close(r)
            data = work()
            with os.fdopen(w, "wb") as f:
                f.write(data)
            code = 0
        finally:
            os._exit(code)
    os.close(w)
    return pid, r


def join_child(pid: int, fd: int) -> bytes | None:
    """Wait for a child of :func:`fork_child` to leave.

    Parameters
    ----------
    pid, fd : int
        What :func:`fork_child` returned.

    Returns
    -------
    bytes or None
        What its ``work()`` returned, None when the child failed.
    """
    data = _read_all(fd)
    _, status = os.waitpid(pid, 0)
    return data if os.WIFEXITED(status) and os.WEXITSTATUS(status) == 0 else None


def write_in_parallel(background: list[Callable[[], list]], foreground: Callable[[], list], *,
                      prepare: Callable[[], object] | None = None) -> list[Path]:
    """Run each of ``background`` in a forked child process while ``foreground()`` runs here.

    Each callable writes files and returns their paths. A child inherits the finished run
    (nothing is pickled), writes its files, sends their paths back through a pipe and exits.
    A child that fails (or a machine without ``fork`` or a second CPU) is replaced by running
    its callable here, after ``foreground``, so that an error is raised as it would be
    without the children. The files are the same either way.

    Parameters
    ----------
    background : list of callable
        Zero-argument callables, each returning the list of paths it wrote (the figures).
    foreground : callable
        Run in this process meanwhile (the tables); returns its paths.
    prepare : callable, optional
        Run here first, before any child is forked: what it loads (matplotlib, its fonts and parsers) is
        then loaded once, for this process and every child.

    Returns
    -------
    list of Path
        ``foreground``'s paths, then each background callable's, in order.
    """
    if prepare is not None:
        prepare()
    children = []
    if background and can_fork():
        for job in background:
            pid, r = fork_child(lambda job=job: json.dumps([str(p) for p in job()]).encode())
            children.append((job, pid, r))
    else:
        children = [(job, None, None) for job in background]
    try:
        written = list(foreground())
    except BaseException:  # no child left behind: let each finish its files (atomic), then raise
        for _, pid, r in children:
            if pid is not None:
                os.close(r)
                os.waitpid(pid, 0)
        raise
    if any(pid is not None for _, pid, _ in children):
        step("finishing the figures drawn beside")
    for job, pid, r in children:
        paths = None
        if pid is not None:
            data = join_child(pid, r)
            if data is not None:
                paths = [Path(p) for p in json.loads(data)]
        written.extend(job() if paths is None else paths)
    return written


def _run_jobs(view, jobs) -> list[list[str]]:
    """Each ``(kind, kwargs)`` of ``jobs`` drawn by :func:`latency_model.drawing.draw` from ``view``: the paths
    each wrote, job by job (a drawing function returns one path or a list)."""
    paths: list[list[str]] = []
    for kind, kwargs in jobs:
        got = drawing.draw(kind, view, **kwargs)
        paths.append([str(p) for p in (got if isinstance(got, (list, tuple)) else [got])])
    return paths


def _write_all(fd: int, data: bytes) -> None:
    """``data`` into the pipe ``fd``, then close it; a reader that left (a failed worker) ends it early."""
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
    except OSError:  # the worker is gone: its jobs are drawn by whoever waits for it
        pass


def _read_all(fd: int) -> bytes:
    """Everything from the pipe ``fd`` up to its end (the writer closed it), then closes it."""
    with os.fdopen(fd, "rb") as f:
        return f.read()


class FigureWorker:
    """A child process forked *before* a long computation, which loads matplotlib meanwhile on the other CPU,
    then draws the figures of the computation's result when it is sent them (:meth:`submit`).

    Loading matplotlib (its modules, fonts and parsers) takes about as long as drawing half a run's figures;
    loaded in the process that computed the run, it comes after the computation and before the first figure. Forked
    before the run, the worker loads it while the run computes; the run's result, or a small picklable stand-in
    of it (what the figures read), is then pickled to it through a pipe (a few MB of NumPy columns, a few ms).
    The worker forks once more so that both CPUs draw, part of the jobs each, while the process that computed the
    run writes its tables. Each job is ``(kind, kwargs)``, drawn by :func:`latency_model.drawing.draw`; the paths
    come back through a second pipe. Any failure of the worker (or a machine without ``fork`` or a second CPU:
    no worker) is replaced by drawing the jobs in the calling process (:meth:`finish`), so that an error is raised
    as it would be without it; the files are the same either way.

    Parameters
    ----------
    pid : int
        The worker's process id.
    send_fd, recv_fd : int
        The write end of the pipe to the worker, the read end of the pipe from it.
    """

    def __init__(self, pid: int, send_fd: int, recv_fd: int):
        self.pid = pid
        self._send_fd: int | None = send_fd
        self._recv_fd: int | None = recv_fd
        self._jobs: list | None = None
        self._sender: threading.Thread | None = None

    @classmethod
    def start(cls, prepare: Callable[[], object] | None = None) -> FigureWorker | None:
        """Fork the worker, which runs ``prepare()`` (e.g. ``drawing.draw("png_setup", None)``) then waits.

        Parameters
        ----------
        prepare : callable, optional
            What the worker loads before it is sent anything.

        Returns
        -------
        FigureWorker or None
            None where :func:`write_in_parallel` would not fork either (no ``fork``, one CPU,
            ``LATENCY_MODEL_SERIAL_WRITE`` set): draw in this process then.
        """
        if not can_fork():
            return None
        flush_streams()
        to_r, to_w = os.pipe()
        from_r, from_w = os.pipe()
        pid = os.fork()
        if pid == 0:  # the worker: leave without the parent's exit handlers, whatever happens
            code = 1
            try:
                silence()
                os.close(to_w)
                os.close(from_r)
                code = cls._serve(prepare, to_r, from_w)
            finally:
                os._exit(code)
        os.close(to_r)
        os.close(from_w)
        return cls(pid, to_w, from_r)

    @staticmethod
    def _serve(prepare, recv_fd: int, send_fd: int) -> int:
        """The worker's side: load, read the pickled ``(view, jobs, beside)``, draw, send the paths."""
        # A short-lived process: what it loads lives to its end, and the figures' reference cycles are freed at
        # its exit, not by collections (8 % of the loading and 3 % of the drawing, measured).
        gc.disable()
        if prepare is not None:
            prepare()
        data = _read_all(recv_fd)
        if not data:  # closed without jobs: the computation failed or wrote no figures
            return 0
        view, jobs, beside = pickle.loads(data)
        here = [i for i in range(len(jobs)) if i not in beside]
        sibling = None
        if beside:  # those jobs on the other CPU, by a fork that inherits what is loaded and the view
            sibling = fork_child(lambda: json.dumps(_run_jobs(view, [jobs[i] for i in beside])).encode())
        try:
            paths = dict(zip(here, _run_jobs(view, [jobs[i] for i in here])))
        finally:  # the fork's files finished (atomic) before the jobs are given back, whatever happened here
            out = join_child(*sibling) if sibling is not None else None
        if sibling is not None:
            if out is None:
                return 1
            paths.update(zip(beside, json.loads(out)))
        os.write(send_fd, json.dumps([p for i in range(len(jobs)) for p in paths[i]]).encode())
        os.close(send_fd)
        return 0

    def submit(self, view, jobs: list, *, beside=None) -> None:
        """Send ``view`` and ``jobs`` (``(kind, kwargs)`` pairs) to the worker, which starts drawing.

        Parameters
        ----------
        view : object
            What every job draws from; pickled (the worker has none of this process's later objects).
        jobs : list of (str, dict)
            Figure kinds and their keywords, in the order of the paths returned by :meth:`finish`.
        beside : iterable of int, optional
            The indices of the jobs the worker's fork draws, on the other CPU (the worker draws the others);
            default the second half.
        """
        self._jobs = list(jobs)
        n = len(self._jobs)
        beside = range((n + 1) // 2, n) if beside is None else beside
        fd, self._send_fd = self._send_fd, None
        try:
            data = pickle.dumps((view, self._jobs, sorted(set(beside))), protocol=pickle.HIGHEST_PROTOCOL)
        except BaseException as exc:  # the worker then reads an empty pipe, draws nothing and leaves
            os.close(fd)
            if isinstance(exc, (pickle.PicklingError, TypeError, AttributeError)):
                return  # not picklable: the jobs are drawn here
            raise
        # Written from a thread: the worker reads only once it has loaded matplotlib, and a pipe holds 64 kB,
        # so that this process writes its tables meanwhile instead of waiting.
        self._sender = threading.Thread(target=_write_all, args=(fd, data), daemon=True)
        self._sender.start()

    def finish(self, result) -> list[Path]:
        """Wait for the worker's paths; any job it did not draw is drawn here from ``result`` (the real one).

        Parameters
        ----------
        result : object
            What the jobs draw from in this process, if the worker failed.

        Returns
        -------
        list of Path
            The paths of every submitted job, in order.
        """
        paths = None
        fd, self._recv_fd = self._recv_fd, None
        if fd is not None:
            data = _read_all(fd)
            _, status = os.waitpid(self.pid, 0)
            self.pid = None
            self._join_sender()
            if data and os.WIFEXITED(status) and os.WEXITSTATUS(status) == 0:
                paths = json.loads(data)
        if paths is None:
            paths = [p for job in _run_jobs(result, self._jobs or []) for p in job]
        return [Path(p) for p in paths]

    def close(self) -> None:
        """Wait for the worker to leave; one that was sent nothing (the run failed, or wrote no figures) is
        stopped first: it has written nothing, and need not finish loading."""
        if self.pid is not None and self._sender is None:
            os.kill(self.pid, signal.SIGKILL)
        for name in ("_send_fd", "_recv_fd"):
            fd = getattr(self, name)
            if fd is not None:
                os.close(fd)
                setattr(self, name, None)
        if self.pid is not None:
            os.waitpid(self.pid, 0)
            self.pid = None
        self._join_sender()

    def _join_sender(self) -> None:
        if self._sender is not None:
            self._sender.join()
            self._sender = None
