"""``latency-model sweep``: a sweep file's points, run on the engine into a tidy table."""

from __future__ import annotations

import itertools
import json
import math
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # annotations only: the import is paid where it is used
    import pandas as pd

from latency_model import costs
from latency_model.scenario import ScenarioError, apply_override, from_dict, read_mapping
from latency_model.studies.sweep.engine import LocalPool, Point, PointSet, Store, execute, progress_bar
from latency_model.studies.sweep.points import GridBlock, Product, grid_size
from latency_model.studies.sweep.rows import DELAY_COLUMNS, DES_COLUMNS, LIMIT_COLUMNS, TIMING_COLUMNS


def prepare(spec: dict, *, sets: dict | None = None, vary: dict[str, list] | None = None,
            duration_s: float | None = None, force: bool = False) -> tuple[dict, PointSet]:
    """The base mapping and the points of a loaded sweep file (:func:`.points.load_sweep`),
    with the command line's ``--set`` (every point), ``--vary`` (one more grid block) and
    ``--duration``. Validates the base, and refuses a sweep whose total work (its points
    times the base scenario's work, :func:`latency_model.costs.check_total`) is beyond the
    bound unless ``force``, before the points are built; the points are validated by
    :func:`validate`. The points are a :class:`~.engine.PointSet`: made one at a time
    whenever they are read, never held (only their ids are)."""

    base = read_mapping(spec["scenario"])
    for k, v in spec["set"].items():
        apply_override(base, k, v)
    for k, v in (sets or {}).items():
        apply_override(base, k, v)
    if duration_s is not None:
        base["duration_s"] = duration_s
    scn = from_dict(base)
    blocks = list(spec["blocks"])
    n = math.prod(len(b) for b in blocks if b) * (grid_size(vary) if vary else 1)
    costs.check_total(n, costs.estimate(scn), force=force)
    if vary:
        blocks.append(GridBlock(vary, "--vary"))
    varied = Product(*blocks)
    set_keys = set(spec["set"]) | set(sets or {})
    clash = sorted(set_keys & set(varied[0]))
    if clash:
        raise ScenarioError([f"sweep: {', '.join(clash)} is both set for every point and varied: give it once"])
    return base, PointSet(base, varied, seeds=spec["seeds"], sweep_seed=spec["seed"])


def validate(base: dict, points, *, force: bool = False, progress: bool = False, n_points: int | None = None,
             what: str = "the sweep") -> None:
    """Every point validates and is within the work bounds, and so is their total (before
    any runs).

    Parameters
    ----------
    base : dict
        The scenario mapping every point starts from.
    points : iterable of Point or of dict
        The points (their overrides, for a dict); read once, one at a time.
    force : bool
        Accept work beyond the bounds (``--force``).
    progress : bool
        A tqdm bar on stderr while validating.
    n_points : int, optional
        How many points there are (the bar's total; default ``len(points)``).
    what : str
        The study in words, for the total's message.

    Raises
    ------
    ScenarioError
        The first ten problems, each naming its point; or the total beyond the bound,
        as soon as the points validated so far add up to more.
    """
    total = n_points if n_points is not None else len(points)
    bar = progress_bar(total, 0, progress, unit="point", desc="validating")
    errors = []
    events = steps = n = 0
    try:
        for i, p in enumerate(points):
            overrides, label = (p, f"point {i} ({_describe(p)})") if isinstance(p, dict) else \
                (p.overrides, f"point {p.index} ({_describe(p.varied)})")
            try:
                est = costs.check_work(from_dict(base, overrides), force=force)
                events, steps, n = events + est.events, steps + est.flap_steps, n + 1
            except ScenarioError as err:
                errors.extend(f"{label}: {m}" for m in err.messages)
            if len(errors) >= 10:
                break
            if not force and n and costs.total_over(total, events, steps):
                # The points so far already add up to more than the whole sweep may ask for.
                costs.check_total(total, costs.WorkEstimate(0, events // n, steps // n, 0, ""),
                                  what=what)
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    if errors:
        raise ScenarioError(errors)


def _describe(varied: dict) -> str:
    return ", ".join(f"{k}={v!r}" for k, v in varied.items()) or "the base scenario"


def run_sweep(base: dict, points, out_dir, *, limits: str = "summary", scheduler: str | None = None,
              workers: int | None = None, progress: bool = False, max_points: int | None = None,
              meta: dict | None = None, warn=None, pool: LocalPool | None = None) -> tuple[pd.DataFrame, int, list]:
    """Run the points not yet in ``out_dir`` and write the results tables.

    ``points`` (a :class:`~.engine.PointSet` or a list of :class:`~.engine.Point`) is read
    as the work goes; a finished point's row goes to its file when it arrives and is not
    kept here: the tables are made at the end from the files (:func:`tidy`).

    Returns ``(results, n_new, paths)``: the tidy table of every finished point (in point
    order), how many ran now, and the files written. ``max_points`` stops after that many
    new points (the rest resume on the next run). ``warn(text)`` is told of each file of
    the store refused on resume (its point runs again). ``pool``: a local pool started
    earlier for these points (:func:`~.engine.start_pool`), shut down here either way.
    The files are :func:`run_sweep_files`'s.
    """
    df, _, new, paths = _run(base, points, out_dir, frame=True, limits=limits, scheduler=scheduler, workers=workers,
                             progress=progress, max_points=max_points, meta=meta, warn=warn, pool=pool)
    return df, new, paths


def run_sweep_files(base: dict, points, out_dir, *, limits: str = "summary", scheduler: str | None = None,
                    workers: int | None = None, progress: bool = False, max_points: int | None = None,
                    meta: dict | None = None, warn=None, pool: LocalPool | None = None) -> tuple[int, int, list]:
    """:func:`run_sweep` without the table in memory: what ``latency-model sweep`` runs.

    The same points run and the same files are written (the tables by Arrow,
    :func:`latency_model.results.files.write_table`); pandas is not imported (0.3 s).

    Returns
    -------
    (n_done, n_new, paths) : tuple
        How many points are finished (the tables' rows), how many ran now, and the files written.
    """
    _, n, new, paths = _run(base, points, out_dir, frame=False, limits=limits, scheduler=scheduler,
                            workers=workers, progress=progress, max_points=max_points, meta=meta, warn=warn,
                            pool=pool)
    return n, new, paths


def _run(base, points, out_dir, *, frame: bool, limits, scheduler, workers, progress, max_points, meta, warn,
         pool):
    """:func:`run_sweep` (``frame``: and its table) and :func:`run_sweep_files`: ``(table or None,
    rows, n_new, paths)``."""
    store = Store(out_dir, base, points, meta, warn=warn)
    try:
        done = store.open()
    except BaseException:
        if pool is not None:
            pool.shutdown(cancel=True)
        raise
    n_todo = len(points) - len(done)
    todo = (p for p in points if p.id not in done)
    if max_points is not None:
        todo = itertools.islice(todo, max_points)
        n_todo = min(n_todo, max_points)
    bar = progress_bar(len(points), len(done), progress)
    new = 0

    def on_row(p: Point, row: dict) -> None:
        nonlocal new
        store.put(p, row)
        done.add(p.id)
        new += 1
        if bar is not None:
            bar.update(1)

    # What the tables need, loaded in the background while the workers run.
    needs = ("pandas",) if frame else ("pyarrow", "pyarrow.csv", "pyarrow.parquet")
    try:
        execute(base, todo, on_row, kind="sweep", limits=limits, scheduler=scheduler, workers=workers,
                n_points=n_todo, then_imports=needs, pool=pool)
    finally:
        if bar is not None:
            bar.close()
        names, cols, n = _gather(points, _StoredRows(store, done))
        df = _frame(names, cols, n) if frame else None
        paths = store.write_results(_arrays(names, cols, n, consume=True))  # (each list freed once converted)
    return df, n, new, paths


class _StoredRows:
    """The finished points' rows, read from the store's files when asked for (``in``, ``[id]``)."""

    def __init__(self, store: Store, done: set):
        self.store, self.done = store, done

    def __contains__(self, point_id_: str) -> bool:
        return point_id_ in self.done

    def get(self, point_id_: str):
        return self.store.row(point_id_) if point_id_ in self.done else None


#: A key a point's row does not have: NaN in its column, as a table made from rows gives it.
_MISSING = float("nan")


def tidy(points, rows) -> pd.DataFrame:
    """One row per finished point, in point order: ``point``, ``point_id``, the varied keys,
    ``seed``, then the timing, limit, discrete-event and delay columns present.

    ``rows``: the finished points' rows by id (a dict, or anything with ``get``). The table
    is gathered a column at a time (one list per column, not a dict per row): the same
    table as ``pandas.DataFrame`` of the rows, in a fraction of the memory. A key a row
    does not have is missing (NaN, or NA in a column of booleans) in its column.
    """
    return _frame(*_gather(points, rows))


def _gather(points, rows) -> tuple[list[str], dict[str, list], int]:
    """``(names, columns, n)``: the finished points' rows, a list per column (a key a row does
    not have: NaN), the columns' names in the table's order, and how many rows."""
    cols: dict[str, list] = {}
    n = 0
    first = None
    for p in points:
        if first is None:
            first = p
        r = rows.get(p.id)
        if r is None:
            continue
        rec = {"point": p.index, "point_id": p.id, **p.varied, "seed": p.overrides.get("seed"), **r}
        for k, v in rec.items():
            col = cols.get(k)
            if col is None:
                col = cols[k] = [_MISSING] * n
            col.append(v)
        n += 1
        for col in cols.values():
            if len(col) < n:
                col.append(_MISSING)
    varied = list(first.varied) if first is not None else []
    lead = ["point", "point_id", *varied] + ([] if "seed" in varied else ["seed"])  # (a varied seed: once)
    if not n:
        return lead, {}, 0
    order = lead + [c for c in (*TIMING_COLUMNS, *LIMIT_COLUMNS, *DES_COLUMNS, *DELAY_COLUMNS)]
    names = [c for c in order if c in cols] + [c for c in cols if c not in order]
    return names, cols, n


def _frame(names: list[str], cols: dict[str, list], n: int) -> pd.DataFrame:
    """The table of :func:`_gather`'s columns as a DataFrame, typed (:func:`_typed`)."""
    import pandas as pd

    if not n:
        return pd.DataFrame(columns=names)
    return _typed(pd.DataFrame({k: cols[k] for k in names}))


def _missing(v) -> bool:
    """Whether a gathered value is missing: None, or NaN (a key the row does not have)."""
    return v is None or (isinstance(v, float) and v != v)


def _arrays(names: list[str], cols: dict[str, list], n: int, *, consume: bool = False) -> dict[str, np.ndarray]:
    """The columns of :func:`_gather`, one NumPy array each, as :func:`_frame` types them, for
    the files (:func:`latency_model.results.files.write_table`; pandas not needed).

    By its values (None and NaN are missing): integers alone, none missing, as int64 (uint64
    beyond it); numbers as float64, NaN where missing; booleans as bool, or object (True,
    False, None) where some are missing; text as object (str, None); nothing but missing values as None;
    anything else (lists, tables, mixed kinds) as its JSON text. ``consume``: each list is
    taken out of ``cols`` as it is converted (the table is then held once, not twice)."""
    out = {}
    for k in names:
        if not n:
            out[k] = np.full(0, None, dtype=object)
            continue
        col = cols.pop(k) if consume else cols[k]
        vals = [v for v in col if not _missing(v)]
        kinds = {_kind(v) for v in vals}
        if not vals:
            nan = any(v is not None for v in col)  # NaN only, or with None: a float column
            out[k] = np.full(n, np.nan) if nan else np.full(n, None, dtype=object)
        elif kinds == {"bool"}:
            out[k] = (np.array(col, dtype=bool) if len(vals) == n else
                      np.array([None if _missing(v) else bool(v) for v in col], dtype=object))
        elif kinds == {"int"} and len(vals) == n and all(_INT64[0] <= v <= _INT64[1] for v in vals):
            out[k] = np.array(col, dtype=np.int64)
        elif kinds == {"int"} and len(vals) == n and all(0 <= v <= _UINT64_MAX for v in vals):
            out[k] = np.array(col, dtype=np.uint64)  # (as pandas types them)
        elif kinds <= {"int", "float"}:
            out[k] = np.array(col, dtype=float)  # (None as NaN)
        elif kinds == {"str"}:
            out[k] = np.array([None if _missing(v) else v for v in col], dtype=object)
        else:
            out[k] = np.array([None if _missing(v) else v if isinstance(v, str) else json.dumps(v, default=_plain)
                               for v in col], dtype=object)
    return out


def _kind(v) -> str:
    """A value's kind for :func:`_arrays`: "bool", "int", "float", "str" or "other"."""
    if isinstance(v, (bool, np.bool_)):
        return "bool"
    if isinstance(v, (int, np.integer)):
        return "int"
    if isinstance(v, (float, np.floating)):
        return "float"
    return "str" if isinstance(v, str) else "other"


def _plain(o):
    """JSON of a NumPy scalar in a structured value (its Python value)."""
    if isinstance(o, np.generic):
        return o.item()
    raise TypeError(type(o).__name__)


#: The range of an int64 column, and the largest uint64 [-].
_INT64 = (-(2 ** 63), 2 ** 63 - 1)
_UINT64_MAX = 2 ** 64 - 1


def _typed(df: pd.DataFrame) -> pd.DataFrame:
    """Columns with one type each (a column of numbers and Nones is float, NaN for None),
    so the CSV and Parquet files agree and read back as written."""
    import pandas as pd

    out = df.copy()
    for c in out.columns:
        col = out[c]
        if col.dtype == object:
            vals = [v for v in col if not _missing(v)]
            if vals and all(isinstance(v, bool) for v in vals):
                out[c] = col.astype("boolean")
            elif vals and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals):
                out[c] = pd.to_numeric(col, errors="coerce")
            elif vals and all(isinstance(v, str) for v in vals):
                out[c] = col.astype("string")
            elif vals:  # mixed or structured values (a varied list or table): as JSON text
                out[c] = col.map(lambda v: None if _missing(v) else (v if isinstance(v, str) else json.dumps(v)))
    return out
