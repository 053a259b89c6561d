"""The sweep engine: run points on a local process pool or a Dask cluster, keep every
finished point on disk, and resume.

One engine for ``latency-model sweep`` and ``latency-model table``: a list of points in,
one row per point out, in point order. A point is a whole, independent run: it builds its
scenario from the base mapping and its overrides, owns its generator (seeded from the
scenario), and returns a plain row, so a row does not depend on where, when or in which
order its point ran: the local pool and a Dask cluster give identical rows.

**On disk** (:class:`Store`, a sweep's ``--out DIR``):

* ``manifest.json``: the sweep (its base scenario mapping, and every point's index, id
  and overrides), and a fingerprint of both;
* ``points/<id>.json``: one file per finished point, written atomically when its row
  arrives (a file is there whole or not at all, whatever stops the sweep);
* ``results.csv`` (every float in its shortest round-trip form) and ``results.parquet``:
  every row, written at the end (by Arrow), and again by each resumed run.

Run again with the same ``--out`` and the same sweep, and the points whose files are
there are read back, not run. A different sweep into the same directory is refused.
Every file goes through :func:`latency_model.fileio.atomic_open`: a symbolic link planted
where a file goes is replaced, never followed.
"""

from __future__ import annotations

import hashlib
import importlib
import itertools
import json
import os
import sys
import threading
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from latency_model import fileio
from latency_model.results import clean_json, delay_row
from latency_model.results.files import write_table
from latency_model.results.run import run
from latency_model.scenario import ScenarioError, first_non_finite, from_dict
from latency_model.studies.sweep.points import canonical, derived_seed, point_id
from latency_model.studies.sweep.rows import des_row, row_problem, sweep_row

#: What to install for ``scheduler=`` (Dask is an optional extra, not a dependency).
DASK_HINT = "pip install 'latency_model[dask]'"
#: How long to wait for a Dask scheduler to answer [s].
CONNECT_TIMEOUT_S = 20
#: The store's format, in its manifest.
STORE_FORMAT = "latency_model.studies.sweep/1"
#: Row kinds: the sweep's tidy row, or the delay table's row.
ROW_KINDS = ("sweep", "delay")


@dataclass(frozen=True)
class Point:
    """One point of a sweep: its position, the overrides it runs with (seed included) and its id."""

    index: int
    overrides: dict
    varied: dict
    id: str


def make_points(base: dict, varied_points: list[dict], *, seeds: str = "derived", sweep_seed: int = 0) -> list[Point]:
    """Points from varied overrides: the seed policy applied (see :mod:`.points`), ids computed."""
    return list(PointSet(base, varied_points, seeds=seeds, sweep_seed=sweep_seed))


class PointSet:
    """A sweep's points, made one at a time from a sequence of varied overrides.

    The same points as :func:`make_points`, in the same order, without holding them: a
    point's overrides, seed and id are made again whenever it is read. On creation every
    point is made once, to check its values (finite numbers) and that no two are the same
    configuration; only their ids are kept (16 bytes each).

    Parameters
    ----------
    base : dict
        The scenario mapping every point starts from.
    varied : sequence of dict
        ``len(varied)`` and ``varied[i]`` (a :class:`~.points.Block`, or a list).
    seeds : {"derived", "scenario"}
        The seed policy (:mod:`.points`).
    sweep_seed : int
        The sweep's seed [-].
    """

    def __init__(self, base: dict, varied, *, seeds: str = "derived", sweep_seed: int = 0):
        if seeds not in ("derived", "scenario"):
            raise ScenarioError([f"seeds = {seeds!r}: allowed 'derived', 'scenario'"])
        self.base, self.varied, self.seeds, self.sweep_seed = base, varied, seeds, sweep_seed
        self._base_json = canonical(base)
        n = len(varied)
        ids = np.empty(n, dtype="S16")
        seen: set = set()
        for i, v in enumerate(varied):
            ov = self._overrides(i, v)
            pid = self._id(ov)
            if pid in seen:
                raise ScenarioError(["sweep: two points are the same configuration (a value repeated in a list?)"])
            seen.add(pid)
            ids[i] = pid.encode()
        self._ids = ids

    def _overrides(self, i: int, v: dict) -> dict:
        for k, x in v.items():
            bad = first_non_finite(x)
            if bad is not None:
                raise ScenarioError([f"point {i} ({k} = {x!r}): {bad!r} is not a finite number (NaN and inf are "
                                     f"refused)"])
        ov = dict(v)
        if self.seeds == "derived" and "seed" not in ov:
            ov["seed"] = derived_seed(self.sweep_seed, v)
        return ov

    def _id(self, overrides: dict) -> str:
        # point_id(base, overrides), with the base's canonical JSON made once: the same text.
        text = '{"base":' + self._base_json + ',"format":1,"point":' + canonical(overrides) + "}"
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def __len__(self) -> int:
        return len(self._ids)

    def __getitem__(self, i: int) -> Point:
        v = self.varied[i]
        return Point(i, self._overrides(i, v), dict(v), self._ids[i].decode())

    def __iter__(self):
        for i, v in enumerate(self.varied):
            yield Point(i, self._overrides(i, v), dict(v), self._ids[i].decode())

    def ids(self):
        """The points' ids, in order (str)."""
        return (x.decode() for x in self._ids)


def run_point(base: dict, overrides: dict, kind: str = "delay", limits: str = "summary") -> dict:
    """Run one configuration and return its row (a top-level function, so a process pool
    or a Dask worker can run it). A configuration the model cannot build is a row with
    an ``error``, not an exception."""

    try:
        result = run(from_dict(base, overrides))
    except ScenarioError as err:
        return {"error": "; ".join(err.messages)}
    if kind == "delay":
        return delay_row(result.summary, {})
    row = sweep_row(result.summary)
    if limits == "des":
        try:
            row.update(des_row(base, overrides))
        except ScenarioError as err:
            row["des_error"] = "; ".join(err.messages)
    return row


#: Most points in one task sent to a worker. Tasks are a share of what is left per worker
#: (:func:`chunks`): large while much is left (less sending and pickling per point), one
#: point at the end (the workers finish together).
MAX_CHUNK = 32
#: Tasks per worker the driver keeps in flight: an interrupt then loses little, and a long
#: sweep does not queue every point's arguments at once.
IN_FLIGHT = 2


def chunks(points, total: int, workers: int):
    """``points`` in consecutive lists, each about a quarter of what is left per worker (1
    to :data:`MAX_CHUNK` points).

    Parameters
    ----------
    points : iterable of Point
        Read once, in order.
    total : int
        How many there are [-].
    workers : int
        Workers sharing them [-].

    Yields
    ------
    list of Point

    Examples
    --------
    >>> [len(c) for c in chunks(range(40), 40, 2)]
    [5, 4, 3, 3, 3, 2, 2, 2, 2, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1]
    """
    it = iter(points)
    left = total
    while True:
        size = max(1, min(MAX_CHUNK, left // (4 * max(1, workers))))
        chunk = list(itertools.islice(it, size))
        if not chunk:
            return
        left -= len(chunk)
        yield chunk


#: What a pool worker runs with: the base mapping, the row kind and the limits mode, given
#: once when the worker starts (:func:`_init_worker`), not with every task.
_WORKER: dict = {}


def _init_worker(base: dict, kind: str, limits: str) -> None:
    """A pool worker's start: keep the sweep's base and settings for its tasks (the run
    path is imported once, with this module)."""
    _WORKER.update(base=base, kind=kind, limits=limits)


def _run_chunk(overrides: list[dict]) -> list[dict]:
    """The rows of consecutive points in a pool worker (:func:`_init_worker` gave the rest)."""
    return run_points(_WORKER["base"], overrides, _WORKER["kind"], _WORKER["limits"])


def run_points(base: dict, overrides: list[dict], kind: str = "delay", limits: str = "summary") -> list[dict]:
    """:func:`run_point` of each of ``overrides``, in order (one task of a pool or a cluster)."""
    return [run_point(base, ov, kind, limits) for ov in overrides]


class LocalPool:
    """A sweep's local process pool, its workers forked when it is made: made before the
    driver's own work that precedes the points (validating them, opening the store), their
    start goes on beside that work instead of after it. No point runs before
    :func:`execute` is given the pool.

    Parameters
    ----------
    base : dict
        The scenario mapping every point starts from (each worker keeps it).
    kind : {"sweep", "delay"}
        The row kind.
    limits : str
        The limits mode of a sweep's rows.
    workers : int
        Worker processes [-].
    """

    def __init__(self, base: dict, *, kind: str, limits: str, workers: int):
        self.base, self.kind, self.limits, self.workers = base, kind, limits, workers
        self.executor = ProcessPoolExecutor(max_workers=workers, initializer=_init_worker,
                                            initargs=(base, kind, limits))
        self.executor.submit(int)  # (the workers are forked at the first task: now)

    def shutdown(self, cancel: bool = False) -> None:
        """Stop the workers once their tasks are done (``cancel``: drop the tasks not started)."""
        self.executor.shutdown(wait=not cancel, cancel_futures=cancel)


def start_pool(base: dict, *, n_points: int, kind: str = "sweep", limits: str = "summary",
               scheduler: str | None = None, workers: int | None = None) -> LocalPool | None:
    """The :class:`LocalPool` :func:`execute` would make for ``n_points`` points, started now;
    None where it would make none (a Dask scheduler, one point, ``workers=1``).

    Parameters
    ----------
    base : dict
        The scenario mapping every point starts from.
    n_points : int
        How many points there are [-] (the pool has at most one worker per point).
    kind, limits, scheduler, workers
        As for :func:`execute`.

    Returns
    -------
    LocalPool or None
    """
    if scheduler or n_points <= 1 or workers == 1:
        return None
    return LocalPool(base, kind=kind, limits=limits, workers=workers or min(n_points, os.cpu_count() or 1))


def execute(base: dict, points, on_row, *, kind: str = "sweep", limits: str = "summary",
            scheduler: str | None = None, workers: int | None = None, n_points: int | None = None,
            then_imports: tuple[str, ...] = (), pool: LocalPool | None = None) -> None:
    """Run ``points`` and call ``on_row(point, row)`` as each finishes (in completion order).

    Local: in this process for one point or ``workers=1``, else a process pool of
    ``workers`` (default the CPUs), sent the base once per worker and the points in
    chunks (:func:`chunks`). ``scheduler``: a Dask distributed scheduler's address.
    ``points`` is read once, as the work goes (``n_points``: how many, default
    ``len(points)``). An interrupt (Ctrl-C) cancels what has not started; rows already
    handed to ``on_row`` stay handed.

    ``then_imports``: modules the caller needs once the points are done (``"pandas"``, for
    its table), imported in a thread of this process while the workers run (after they
    started, so that no worker is forked in the middle of an import), not after them.

    ``pool``: a :class:`LocalPool` started earlier (:func:`start_pool`, with this ``base``,
    ``kind`` and ``limits``), used instead of a new one; it is shut down here either way.
    """
    total = len(points) if n_points is None else n_points
    if pool is not None and (pool.base is not base or (pool.kind, pool.limits) != (kind, limits)):
        pool.shutdown(cancel=True)
        raise ValueError("execute: the pool was started for another sweep (its base, kind or limits)")
    if not total or scheduler or total == 1 or workers == 1:
        if pool is not None:
            pool.shutdown(cancel=True)
    if not total:
        return
    if scheduler:
        _execute_dask(base, points, total, on_row, kind, limits, scheduler, then_imports)
    elif total == 1 or workers == 1:
        for p in points:
            on_row(p, run_point(base, p.overrides, kind, limits))
    else:
        if pool is None:
            pool = LocalPool(base, kind=kind, limits=limits, workers=workers or min(total, os.cpu_count() or 1))
        n, pool = pool.workers, pool.executor
        try:
            todo = chunks(points, total, n)
            running: dict = {}

            def submit() -> bool:
                chunk = next(todo, None)
                if chunk is None:
                    return False
                running[pool.submit(_run_chunk, [p.overrides for p in chunk])] = chunk
                return True

            while len(running) < IN_FLIGHT * n and submit():
                pass
            import_in_background(then_imports)
            while running:
                done, _ = wait(running, return_when=FIRST_COMPLETED)
                for fut in done:
                    chunk = running.pop(fut)
                    submit()  # the next task first: the workers are not kept waiting for the store
                    for p, row in zip(chunk, fut.result()):
                        on_row(p, row)
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        pool.shutdown()


def import_in_background(names) -> threading.Thread | None:
    """Import the modules ``names`` in a daemon thread (None when there are none).

    For a process that waits (a sweep's driver while its workers run): the CPU an import
    takes is then spent beside the workers, not after them. A module imported in the
    thread is whole before another thread can use it (Python's import locks); an import
    that fails here is left to fail again, with its message, where the module is used.

    Parameters
    ----------
    names : iterable of str
        Module names (``"pandas"``).

    Returns
    -------
    threading.Thread or None
    """
    names = [n for n in names if n not in sys.modules]
    if not names:
        return None

    def target():
        for name in names:
            try:
                importlib.import_module(name)
            except Exception:  # noqa: BLE001 -- imported again, and reported, where it is used
                pass

    th = threading.Thread(target=target, name="latency-model-imports", daemon=True)
    th.start()
    return th


def _execute_dask(base, points, total, on_row, kind, limits, scheduler, then_imports=()) -> None:
    try:
        from distributed import Client, as_completed
    except ImportError as err:
        raise ScenarioError([f"--scheduler needs Dask distributed, which is not installed: {DASK_HINT}"]) from err
    client = _connect(Client, scheduler)
    import_in_background(then_imports)
    with client:
        # The base once to every worker; the points in chunks, a few per worker in flight.
        (base_f,) = client.scatter([base], broadcast=True)
        n = max(1, len(client.scheduler_info().get("workers", {})))
        todo = chunks(points, total, n)
        index: dict = {}

        def submit(queue) -> None:
            chunk = next(todo, None)
            if chunk is not None:
                fut = client.submit(run_points, base_f, [p.overrides for p in chunk], kind, limits, pure=False)
                index[fut.key] = (fut, chunk)
                queue.add(fut)

        queue = as_completed()
        for _ in range(IN_FLIGHT * n):
            submit(queue)
        try:
            for fut in queue:
                _, chunk = index.pop(fut.key)
                submit(queue)
                for p, row in zip(chunk, fut.result()):
                    on_row(p, row)
        except BaseException:
            client.cancel([f for f, _ in index.values()])
            raise


def _connect(Client, scheduler: str):
    """A Client of the scheduler, or a one-line ScenarioError.

    ``Client(address, timeout=...)`` raises on a refused or timed-out connection, but a
    server that accepts and then says nothing (not a Dask scheduler) holds it for ever;
    so it is made in a daemon thread, and given up on after :data:`CONNECT_TIMEOUT_S`
    and a few seconds more."""

    box: dict = {}

    def target():
        try:
            box["client"] = Client(scheduler, timeout=f"{CONNECT_TIMEOUT_S}s")
        except BaseException as err:  # handed to the caller below
            box["error"] = err

    th = threading.Thread(target=target, name="latency-model-dask-connect", daemon=True)
    th.start()
    th.join(CONNECT_TIMEOUT_S + 5)
    if th.is_alive():
        raise ScenarioError([f"--scheduler = {scheduler!r}: no Dask scheduler answered there within "
                             f"{CONNECT_TIMEOUT_S + 5:g} s"])
    err = box.get("error")
    if err is not None:
        reason = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise ScenarioError([f"--scheduler = {scheduler!r}: cannot connect to a Dask scheduler there "
                             f"({reason})"]) from None
    return box["client"]


class Store:
    """A sweep's directory: manifest, one file per finished point, the results tables.

    Parameters
    ----------
    out_dir : path
        Created if missing (its parent checked by :func:`latency_model.fileio.check_out_dir`).
    base : dict
        The scenario mapping every point starts from.
    points : list of Point
    meta : dict
        Anything else the manifest should say (the sweep file, the seed policy).
    """

    def __init__(self, out_dir, base: dict, points, meta: dict | None = None, warn=None):
        self.dir = Path(out_dir)
        #: The points (a :class:`PointSet` or a list of :class:`Point`), read one at a time.
        self.points = points
        #: ``warn(text)`` is told of each file of the store that is read and refused (a
        #: tampered manifest, a point file that is not a valid row: the point runs again).
        self.warn = warn or (lambda text: None)
        self.base = base
        #: The manifest less its points (they are written one at a time, :meth:`open`).
        self.manifest = {"format": STORE_FORMAT, "fingerprint": _fingerprint(base, _ids(points)),
                         **(meta or {}), "base": base}

    @property
    def points_dir(self) -> Path:
        return self.dir / "points"

    def open(self) -> dict[str, dict]:
        """Create the directory (or check it holds this sweep); returns the rows already
        there, by point id."""

        self.dir.mkdir(parents=True, exist_ok=True)
        man = self.dir / "manifest.json"
        if man.is_symlink() or self.points_dir.is_symlink():
            raise ScenarioError([f"--out {self.dir}: {man.name if man.is_symlink() else 'points'} is a symbolic "
                                 f"link; a sweep writes only its own files there"])
        if man.exists():
            try:
                old = json.loads(fileio.read_text_bounded(man, MAX_STORE_FILE_BYTES))
            except (ScenarioError, ValueError):
                old = None
            if not isinstance(old, dict) or not isinstance(old.get("fingerprint"), str):
                # Unreadable or tampered: it says nothing about which sweep is here. The
                # point files are still checked one by one (a file's name is its point's
                # hash, and its contents are validated), so it is rewritten.
                self.warn(f"{man}: not a sweep manifest (a {type(old).__name__ if old is not None else 'null'}); "
                          f"written again")
                old = {"fingerprint": self.manifest["fingerprint"]}
            if old.get("fingerprint") != self.manifest["fingerprint"]:
                raise ScenarioError([f"--out {self.dir}: holds a different sweep (its manifest.json does not match "
                                     f"this one's base scenario and points): give a new --out, or empty it"])
        self.points_dir.mkdir(exist_ok=True)
        self._write_manifest(man)
        done = set()
        ids = set(_ids(self.points))
        for path in sorted(self.points_dir.glob("*.json")):
            if path.is_symlink() or path.stem not in ids:
                continue
            row, problem = self._read(path)
            if problem is None:
                done.add(path.stem)
            else:
                self.warn(f"{path}: {problem}; the point runs again")
        return done

    def _write_manifest(self, path: Path) -> None:
        """The manifest, its points one line each (the whole list is never held)."""
        head = json.dumps(self.manifest, indent=1)
        with fileio.atomic_open(path) as f:
            f.write(head[:-2] + ',\n "points": [')
            for i, p in enumerate(self.points):
                f.write(("\n  " if i == 0 else ",\n  ") + json.dumps(
                    {"index": p.index, "id": p.id, "varied": p.varied, "overrides": p.overrides}))
            f.write("\n ]\n}")

    def _read(self, path: Path) -> tuple[dict | None, str | None]:
        """A point file's row, or why it is not a finished point's record."""
        try:
            rec = json.loads(fileio.read_text_bounded(path, MAX_STORE_FILE_BYTES))
        except ScenarioError as err:
            return None, err.messages[0]
        except ValueError as err:
            return None, f"not JSON ({err})"
        problem = _record_problem(rec, path.stem)
        return (rec["row"], None) if problem is None else (None, problem)

    def row(self, point_id_: str) -> dict | None:
        """A finished point's row, read back from its file (None if it is not there, or not valid)."""
        path = self.points_dir / f"{point_id_}.json"
        if path.is_symlink() or not path.is_file():
            return None
        return self._read(path)[0]

    def put(self, point: Point, row: dict) -> None:
        """Keep one finished point's row (atomically)."""

        rec = {"id": point.id, "index": point.index, "overrides": point.overrides, "row": clean_json(row)}
        text = json.dumps(rec, allow_nan=False)  # (json.dump's text, by the C encoder in one piece)
        with fileio.atomic_open(self.points_dir / f"{point.id}.json") as f:
            f.write(text)

    def write_results(self, table) -> list[Path]:
        """``results.csv`` (every float in its shortest round-trip form) and ``results.parquet``,
        from ``table`` (a mapping of column name to NumPy array, as
        :func:`latency_model.results.files.write_table` takes it)."""

        return write_table(table, self.dir, "results")


#: Largest file of a sweep's store read back [byte]: a point file is a few kB; a manifest
#: holds every point (about 200 B each, at most a million points).
MAX_STORE_FILE_BYTES = 1 << 28


def _record_problem(rec, point_id_: str) -> str | None:
    """Why a point file's contents are not a finished point's record (None if they are)."""
    if not isinstance(rec, dict):
        return f"a {type(rec).__name__ if rec is not None else 'null'}, not a point record"
    if rec.get("id") != point_id_:
        return f"its id {shown_id(rec.get('id'))} is not its name's"
    if "row" not in rec:
        return "it has no row"
    return row_problem(rec["row"])


def shown_id(v) -> str:
    text = repr(v)
    return text if len(text) <= 40 else text[:37] + "..."


def _ids(points):
    """The ids of points, in order (a :class:`PointSet`'s without making its points)."""
    return points.ids() if isinstance(points, PointSet) else (p.id for p in points)


def _fingerprint(base: dict, ids) -> str:
    """The hash of ``canonical({"format", "base", "points": [ids]})``, its text made and hashed a
    piece at a time (the keys in canonical order: base, format, points)."""
    h = hashlib.sha256()
    h.update(('{"base":' + canonical(base) + ',"format":' + canonical(STORE_FORMAT) + ',"points":[').encode())
    for i, pid in enumerate(ids):
        h.update(((',"' if i else '"') + pid + '"').encode())
    h.update(b"]}")
    return h.hexdigest()[:16]


def progress_bar(total: int, initial: int, show: bool, unit: str = "point", desc: str | None = None):
    """A tqdm bar on stderr (None when not shown)."""
    if not show:
        return None
    return tqdm(total=total, initial=initial, unit=unit, file=sys.stderr, dynamic_ncols=True, desc=desc)
