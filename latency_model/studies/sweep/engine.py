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
* ``results.csv`` (17 significant digits) and ``results.parquet``: every row, written at
  the end, and again by each resumed run.

Run again with the same ``--out`` and the same sweep, and the points whose files are
there are read back, not run. A different sweep into the same directory is refused.
Every file goes through :func:`latency_model.fileio.atomic_open`: a symbolic link planted
where a file goes is replaced, never followed.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import threading
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from latency_model import fileio
from latency_model.results import clean_json, delay_row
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
    out = []
    for i, v in enumerate(varied_points):
        for k, x in v.items():
            bad = first_non_finite(x)
            if bad is not None:
                raise ScenarioError([f"point {i} ({k} = {x!r}): {bad!r} is not a finite number (NaN and inf are "
                                     f"refused)"])
        ov = dict(v)
        if seeds == "derived" and "seed" not in ov:
            ov["seed"] = derived_seed(sweep_seed, v)
        elif seeds not in ("derived", "scenario"):
            raise ScenarioError([f"seeds = {seeds!r}: allowed 'derived', 'scenario'"])
        out.append(Point(i, ov, dict(v), point_id(base, ov)))
    ids = [p.id for p in out]
    if len(set(ids)) != len(ids):
        raise ScenarioError(["sweep: two points are the same configuration (a value repeated in a list?)"])
    return out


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


def execute(base: dict, points: list[Point], on_row, *, kind: str = "sweep", limits: str = "summary",
            scheduler: str | None = None, workers: int | None = None) -> None:
    """Run ``points`` and call ``on_row(point, row)`` as each finishes (in completion order).

    Local: in this process for one point or ``workers=1``, else a process pool of
    ``workers`` (default the CPUs). ``scheduler``: a Dask distributed scheduler's address.
    An interrupt (Ctrl-C) cancels what has not started; rows already handed to ``on_row``
    stay handed.
    """
    if not points:
        return
    if scheduler:
        _execute_dask(base, points, on_row, kind, limits, scheduler)
    elif len(points) == 1 or workers == 1:
        for p in points:
            on_row(p, run_point(base, p.overrides, kind, limits))
    else:
        n = workers or min(len(points), os.cpu_count() or 1)
        pool = ProcessPoolExecutor(max_workers=n)
        try:
            # At most a few points in flight per worker: an interrupt then loses little,
            # and a long sweep does not queue every point's arguments at once.
            todo = iter(points)
            running: dict = {}
            for p in todo:
                running[pool.submit(run_point, base, p.overrides, kind, limits)] = p
                if len(running) >= 4 * n:
                    break
            while running:
                done, _ = wait(running, return_when=FIRST_COMPLETED)
                for fut in done:
                    p = running.pop(fut)
                    on_row(p, fut.result())
                    nxt = next(todo, None)
                    if nxt is not None:
                        running[pool.submit(run_point, base, nxt.overrides, kind, limits)] = nxt
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        pool.shutdown()


def _execute_dask(base, points, on_row, kind, limits, scheduler) -> None:
    try:
        from distributed import Client, as_completed
    except ImportError as err:
        raise ScenarioError([f"--scheduler needs Dask distributed, which is not installed: {DASK_HINT}"]) from err
    client = _connect(Client, scheduler)
    with client:
        futs = [client.submit(run_point, base, p.overrides, kind, limits, pure=False) for p in points]
        index = {f.key: p for f, p in zip(futs, points)}
        try:
            for fut in as_completed(futs):
                on_row(index[fut.key], fut.result())
        except BaseException:
            client.cancel(futs)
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

    def __init__(self, out_dir, base: dict, points: list[Point], meta: dict | None = None, warn=None):
        self.dir = Path(out_dir)
        self.points = points
        #: ``warn(text)`` is told of each file of the store that is read and refused (a
        #: tampered manifest, a point file that is not a valid row: the point runs again).
        self.warn = warn or (lambda text: None)
        self.manifest = {"format": STORE_FORMAT, "fingerprint": _fingerprint(base, points),
                         **(meta or {}), "base": base,
                         "points": [{"index": p.index, "id": p.id, "varied": p.varied, "overrides": p.overrides}
                                    for p in points]}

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
        with fileio.atomic_open(man) as f:
            json.dump(self.manifest, f, indent=1)
        done = {}
        ids = {p.id for p in self.points}
        for path in sorted(self.points_dir.glob("*.json")):
            if path.is_symlink() or path.stem not in ids:
                continue
            problem = None
            try:
                rec = json.loads(fileio.read_text_bounded(path, MAX_STORE_FILE_BYTES))
            except ScenarioError as err:
                problem = err.messages[0]
            except ValueError as err:
                problem = f"not JSON ({err})"
            else:
                problem = _record_problem(rec, path.stem)
            if problem is None:
                done[path.stem] = rec["row"]
            else:
                self.warn(f"{path}: {problem}; the point runs again")
        return done

    def put(self, point: Point, row: dict) -> None:
        """Keep one finished point's row (atomically)."""

        rec = {"id": point.id, "index": point.index, "overrides": point.overrides, "row": clean_json(row)}
        with fileio.atomic_open(self.points_dir / f"{point.id}.json") as f:
            json.dump(rec, f, allow_nan=False)

    def write_results(self, df) -> list[Path]:
        """``results.csv`` (17 significant digits) and ``results.parquet``."""

        paths = [self.dir / "results.csv", self.dir / "results.parquet"]
        with fileio.atomic_open(paths[0], newline="") as f:
            df.to_csv(f, index=False, float_format="%.17g")
        with fileio.atomic_open(paths[1], "wb") as f:
            df.to_parquet(f, index=False)
        return paths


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


def _fingerprint(base: dict, points: list[Point]) -> str:
    text = canonical({"format": STORE_FORMAT, "base": base, "points": [p.id for p in points]})
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def progress_bar(total: int, initial: int, show: bool, unit: str = "point", desc: str | None = None):
    """A tqdm bar on stderr (None when not shown)."""
    if not show:
        return None
    return tqdm(total=total, initial=initial, unit=unit, file=sys.stderr, dynamic_ncols=True, desc=desc)
