"""``latency-model sweep``: a sweep file's points, run on the engine into a tidy table."""

from __future__ import annotations

import json


from typing import TYPE_CHECKING

if TYPE_CHECKING:  # annotations only: the import is paid where it is used
    import pandas as pd

from latency_model.scenario import ScenarioError, apply_override, from_dict
from latency_model.studies.sweep.engine import Point, Store, execute, make_points, progress_bar
from latency_model.studies.sweep.points import combine
from latency_model.studies.sweep.rows import DELAY_COLUMNS, DES_COLUMNS, LIMIT_COLUMNS, TIMING_COLUMNS
from latency_model.scenario import read_mapping
from latency_model.studies.sweep.points import grid
from latency_model import costs


def prepare(spec: dict, *, sets: dict | None = None, vary: dict[str, list] | None = None,
            duration_s: float | None = None) -> tuple[dict, list[Point]]:
    """The base mapping and the points of a loaded sweep file (:func:`.points.load_sweep`),
    with the command line's ``--set`` (every point), ``--vary`` (one more grid block) and
    ``--duration``. Validates the base; the points are validated by :func:`validate`."""

    base = read_mapping(spec["scenario"])
    for k, v in spec["set"].items():
        apply_override(base, k, v)
    for k, v in (sets or {}).items():
        apply_override(base, k, v)
    if duration_s is not None:
        base["duration_s"] = duration_s
    from_dict(base)
    blocks = list(spec["blocks"])
    if vary:
        blocks.append(grid(vary))
    varied = combine(*blocks)
    set_keys = set(spec["set"]) | set(sets or {})
    clash = sorted(set_keys & set(varied[0]))
    if clash:
        raise ScenarioError([f"sweep: {', '.join(clash)} is both set for every point and varied: give it once"])
    return base, make_points(base, varied, seeds=spec["seeds"], sweep_seed=spec["seed"])


def validate(base: dict, points: list[Point], *, force: bool = False) -> None:
    """Every point validates and is within the work bounds (before any runs)."""

    errors = []
    for p in points:
        try:
            costs.check_work(from_dict(base, p.overrides), force=force)
        except ScenarioError as err:
            errors.extend(f"point {p.index} ({_describe(p.varied)}): {m}" for m in err.messages)
        if len(errors) >= 10:
            break
    if errors:
        raise ScenarioError(errors)


def _describe(varied: dict) -> str:
    return ", ".join(f"{k}={v!r}" for k, v in varied.items()) or "the base scenario"


def run_sweep(base: dict, points: list[Point], out_dir, *, limits: str = "summary", scheduler: str | None = None,
              workers: int | None = None, progress: bool = False, max_points: int | None = None,
              meta: dict | None = None) -> tuple[pd.DataFrame, int, list]:
    """Run the points not yet in ``out_dir`` and write the results tables.

    Returns ``(results, n_new, paths)``: the tidy table of every finished point (in point
    order), how many ran now, and the files written. ``max_points`` stops after that many
    new points (the rest resume on the next run).
    """
    store = Store(out_dir, base, points, meta)
    done = store.open()
    todo = [p for p in points if p.id not in done]
    if max_points is not None:
        todo = todo[:max_points]
    bar = progress_bar(len(points), len(points) - len([p for p in points if p.id not in done]), progress)
    new = 0

    def on_row(p: Point, row: dict) -> None:
        nonlocal new
        store.put(p, row)
        done[p.id] = row
        new += 1
        if bar is not None:
            bar.update(1)

    try:
        execute(base, todo, on_row, kind="sweep", limits=limits, scheduler=scheduler, workers=workers)
    finally:
        if bar is not None:
            bar.close()
        df = tidy(points, done)
        paths = store.write_results(df)
    return df, new, paths


def tidy(points: list[Point], rows: dict[str, dict]) -> pd.DataFrame:
    """One row per finished point, in point order: ``point``, ``point_id``, the varied keys,
    ``seed``, then the timing, limit, discrete-event and delay columns present."""
    import pandas as pd

    recs = []
    for p in points:
        if p.id not in rows:
            continue
        r = rows[p.id]
        recs.append({"point": p.index, "point_id": p.id, **p.varied, "seed": p.overrides.get("seed"), **r})
    varied = list(points[0].varied) if points else []
    lead = ["point", "point_id", *varied, "seed"]
    order = lead + [c for c in (*TIMING_COLUMNS, *LIMIT_COLUMNS, *DES_COLUMNS, *DELAY_COLUMNS)]
    df = pd.DataFrame(recs)
    if df.empty:
        return pd.DataFrame(columns=lead)
    cols = [c for c in order if c in df.columns] + [c for c in df.columns if c not in order]
    return _typed(df[cols])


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
