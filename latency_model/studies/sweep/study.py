"""``latency-model sweep``: a sweep file's points, run on the engine into a tidy table."""

from __future__ import annotations

import itertools
import json
import math
from typing import TYPE_CHECKING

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
    """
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

    try:
        execute(base, todo, on_row, kind="sweep", limits=limits, scheduler=scheduler, workers=workers,
                n_points=n_todo, then_imports=("pandas",), pool=pool)
    finally:
        if bar is not None:
            bar.close()
        df = tidy(points, _StoredRows(store, done))
        paths = store.write_results(df)
    return df, new, paths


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
    table as ``pandas.DataFrame`` of the rows, in a fraction of the memory.
    """
    import pandas as pd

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
    lead = ["point", "point_id", *varied, "seed"]
    order = lead + [c for c in (*TIMING_COLUMNS, *LIMIT_COLUMNS, *DES_COLUMNS, *DELAY_COLUMNS)]
    if not n:
        return pd.DataFrame(columns=lead)
    df = pd.DataFrame(cols)
    cols.clear()
    names = [c for c in order if c in df.columns] + [c for c in df.columns if c not in order]
    return _typed(df[names])


def _typed(df: pd.DataFrame) -> pd.DataFrame:
    """Columns with one type each (a column of numbers and Nones is float, NaN for None),
    so the CSV and Parquet files agree and read back as written."""
    import pandas as pd

    out = df.copy()
    for c in out.columns:
        col = out[c]
        if col.dtype == object:
            vals = [v for v in col if v is not None]
            if vals and all(isinstance(v, bool) for v in vals):
                out[c] = col.astype("boolean")
            elif vals and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals):
                out[c] = pd.to_numeric(col, errors="coerce")
            elif vals and all(isinstance(v, str) for v in vals):
                out[c] = col.astype("string")
            elif vals:  # mixed or structured values (a varied list or table): as JSON text
                out[c] = col.map(lambda v: None if v is None else (v if isinstance(v, str) else json.dumps(v)))
    return out
