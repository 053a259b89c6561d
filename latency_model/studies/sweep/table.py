"""Delay tables (``latency-model table``): a grid of varied keys on the sweep engine, one
delay-table row per configuration.

The table is a front end of :mod:`.engine`: its points are a grid, every point keeps the
scenario's own seed (common random numbers, so rows differ by configuration only), and
its rows are the delay table's (:data:`latency_model.results.ROW_KEYS`).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from typing import TYPE_CHECKING

if TYPE_CHECKING:  # annotations only: the import is paid where it is used
    import pandas as pd

from latency_model.results import ROW_KEYS, clean_json
from latency_model.scenario import from_dict
from latency_model.studies.sweep.engine import execute, make_points, progress_bar
from latency_model.studies.sweep.points import grid
from latency_model import fileio
from latency_model.delay.export import write_exports
from latency_model.delay.report import Recommendation


def sweep(base: dict, vary: dict[str, list], *, scheduler: str | None = None, workers: int | None = None,
          progress: bool = False) -> pd.DataFrame:
    """Run every configuration of ``vary`` over the scenario mapping ``base``: the delay table.

    Parameters
    ----------
    base : dict
        The scenario as a mapping (as read from its TOML file).
    vary : dict
        Dotted key -> list of values.
    scheduler : str, optional
        Address of a Dask distributed scheduler (``tcp://host:port``); default a local
        process pool.
    workers : int, optional
        Local pool size; default the number of CPUs.
    progress : bool
        Show a progress bar (tqdm) on stderr.
    """
    import pandas as pd

    varied = grid(vary) if vary else [{}]
    points = make_points(base, varied, seeds="scenario")
    for p in points:  # validate every point before spending time on any
        from_dict(base, p.overrides)
    rows: list = [None] * len(points)
    bar = progress_bar(len(points), 0, progress, unit="run")

    def on_row(p, row):
        rows[p.index] = {**p.varied, **row}
        if bar is not None:
            bar.update(1)

    try:
        execute(base, points, on_row, kind="delay", scheduler=scheduler, workers=workers)
    finally:
        if bar is not None:
            bar.close()
    df = pd.DataFrame(rows)
    cols = list(varied[0]) + [c for c in ROW_KEYS if c in df.columns] + \
        [c for c in df.columns if c not in ROW_KEYS and c not in varied[0]]
    return df[[c for c in cols if c in df.columns]]


def write_tables(df: pd.DataFrame, out_dir) -> list[Path]:
    """Write ``delay_table.csv``, ``.md``, ``.json`` and ``.mat`` (MATLAB, via scipy.io),
    each through :func:`latency_model.fileio.atomic_open`."""
    import pandas as pd

    from scipy.io import savemat


    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / f"delay_table.{ext}" for ext in ("csv", "md", "json", "mat")]
    with fileio.atomic_open(paths[0], newline="") as f:
        df.to_csv(f, index=False, float_format="%.17g")
    fileio.write_text(paths[1], _markdown(df) + "\n")
    fileio.write_text(paths[2], json.dumps(clean_json(df.to_dict(orient="records")), indent=2) + "\n")
    mat = {}
    for c in df.columns:
        name = "".join(ch if ch.isalnum() else "_" for ch in c)[:63]
        col = df[c]
        if pd.api.types.is_bool_dtype(col) or pd.api.types.is_numeric_dtype(col):
            mat[name] = col.to_numpy(dtype=float, na_value=float("nan"))
        else:  # text (pandas 3 keeps it as a string dtype, not object): a MATLAB cell of char
            mat[name] = np.array([("" if v is None or v is pd.NA or (isinstance(v, float) and v != v)
                                   else str(v)) for v in col], dtype=object)
    with fileio.atomic_open(paths[3], "wb") as f:
        savemat(f, {"delay_table": mat, "columns": list(df.columns)})
    return paths + write_table_exports(df, out)


def write_table_exports(df: pd.DataFrame, out_dir) -> list[Path]:
    """The recommended equivalent model of every row, both forms, as one
    ``equivalent_model.{json,py,m}`` (models ``row<i>_continuous`` and ``row<i>_discrete``,
    ``i`` the row's position; the first row's continuous form is marked recommended).
    Nothing is written when no row has a model."""

    models = {}
    for i, row in enumerate(df.to_dict(orient="records")):
        rec = Recommendation.from_row(row)
        if rec is None:
            continue
        rev = row.get("rev_hz")
        rev = float(rev) if rev is not None and math.isfinite(float(rev)) else None
        for form, m in rec.equivalent_models(rev).items():
            models[f"row{i}_{form}"] = m
    if not models:
        return []
    return write_exports(models, Path(out_dir), recommended=next(iter(models)))


def _markdown(df: pd.DataFrame) -> str:
    def fmt(v):
        if v is None or (isinstance(v, float) and not math.isfinite(v)):
            return ""
        if isinstance(v, float):
            return f"{v:.6g}"
        return str(v)

    head = "| " + " | ".join(df.columns) + " |"
    sep = "|" + "|".join("---" for _ in df.columns) + "|"
    body = ["| " + " | ".join(fmt(v) for v in row) + " |" for row in df.itertuples(index=False)]
    return "\n".join([head, sep, *body])
