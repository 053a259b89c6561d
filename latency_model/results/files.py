"""Writing a run's files: JSON without NaN, tables at full float64 precision (Arrow: CSV and Parquet).

Every file goes through :func:`latency_model.fileio.atomic_open`: a temporary file in the
directory replaces the target, so a symbolic link planted there is never followed.
"""

from __future__ import annotations

import json
import math
import os
import sys
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np

from latency_model.fileio import atomic_open, write_text
from latency_model.progress import silence, step

#: Rows per Parquet row group and per CSV batch when writing tables [-].
WRITE_CHUNK_ROWS = 65536


def _arrow_column(values):
    """One NumPy column as an Arrow array over the same memory (NaN as null), built from its
    buffers: ``pyarrow.array`` would import pandas to check the type of its argument (0.3 s)."""
    import pyarrow as pa

    v = np.ascontiguousarray(values)
    if v.dtype.kind not in "biuf":  # text, objects: Arrow's own conversion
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


def _arrow_table(table):
    """The Arrow table of ``table`` (a :class:`~latency_model.records.ColumnTable` or a
    ``pandas.DataFrame``), built once from its NumPy columns (no copy of a numeric column),
    NaN as null (as ``pandas`` writes an empty CSV cell and a Parquet null)."""
    import pyarrow as pa

    return pa.table({str(k): _arrow_column(v) for k, v in table.items()})


def _write_table(table, out: Path, name: str) -> list[Path]:
    """``<name>.csv`` and ``<name>.parquet`` from one Arrow table (``table``: a
    :class:`~latency_model.records.ColumnTable` or a ``pandas.DataFrame``; pandas is not needed).

    The CSV holds every float64 in its shortest round-trip form (``pandas.read_csv`` reads
    it back bit for bit), NaN as an empty cell, booleans as ``true``/``false``; the Parquet
    file holds the columns as they are (float64, int, bool), NaN as null. Both are written
    by Arrow in batches of :data:`WRITE_CHUNK_ROWS` rows, from the same Arrow table."""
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


def _can_fork() -> bool:
    """A second CPU and ``os.fork`` (POSIX), and not switched off by ``LATENCY_MODEL_SERIAL_WRITE``."""
    return (hasattr(os, "fork") and (os.cpu_count() or 1) > 1
            and not os.environ.get("LATENCY_MODEL_SERIAL_WRITE"))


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
    if background and _can_fork():
        sys.stdout.flush()
        sys.stderr.flush()
        for job in background:
            r, w = os.pipe()
            pid = os.fork()
            if pid == 0:  # the child: write, report the paths, leave without the parent's exit handlers
                code = 1
                try:
                    silence()  # the parent shows the progress
                    os.close(r)
                    paths = [str(p) for p in job()]
                    os.write(w, json.dumps(paths).encode())
                    code = 0
                finally:
                    os._exit(code)
            os.close(w)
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
            with os.fdopen(r, "rb") as f:
                data = f.read()
            _, status = os.waitpid(pid, 0)
            if os.WIFEXITED(status) and os.WEXITSTATUS(status) == 0:
                paths = [Path(p) for p in json.loads(data)]
        written.extend(job() if paths is None else paths)
    return written
