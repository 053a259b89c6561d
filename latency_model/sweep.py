"""Delay tables: run a scenario over a grid of varied keys, one row per configuration.

Points run in parallel on a local process pool by default, or on a Dask distributed
cluster when a scheduler address is given. Each point is a whole, independent run: it
builds its scenario from the base mapping and its overrides, owns its generator (seeded
from the scenario), and returns a plain row, so results do not depend on where or in
which order the points ran.
"""

from __future__ import annotations

import itertools
import json
import math
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd

from .results import ROW_KEYS, clean_json, delay_row
from .scenario import ScenarioError, from_dict, parse_value


def parse_vary(items: list[str]) -> dict[str, list]:
    """``KEY=V1,V2,...`` strings to ``{key: [values]}`` (values read as TOML)."""
    out: dict[str, list] = {}
    for it in items:
        if "=" not in it:
            raise ScenarioError([f"--vary {it!r}: expected KEY=V1,V2,... e.g. uart.baud=230400,256000"])
        k, v = it.split("=", 1)
        vals = [parse_value(x.strip()) for x in _split_top(v)]
        if not vals or any(x == "" for x in vals):
            raise ScenarioError([f"--vary {it!r}: give at least one value"])
        out[k.strip()] = vals
    return out


def _split_top(text: str) -> list[str]:
    """Split on commas that are not inside brackets (so arrays can be values)."""
    parts, depth, cur = [], 0, ""
    for ch in text:
        if ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        if ch == "," and depth == 0:
            parts.append(cur)
            cur = ""
        else:
            cur += ch
    parts.append(cur)
    return [p for p in parts if p.strip()]


def grid(vary: dict[str, list]) -> list[dict]:
    """Every combination of the varied values (the first key varies slowest)."""
    keys = list(vary)
    return [dict(zip(keys, combo)) for combo in itertools.product(*(vary[k] for k in keys))]


def run_point(base: dict, overrides: dict) -> dict:
    """Run one configuration and return its delay-table row (a top-level function, so a
    process pool or a Dask worker can run it)."""
    from .runner import run

    try:
        result = run(from_dict(base, overrides))
    except ScenarioError as err:
        return {**overrides, "error": "; ".join(err.messages)}
    return delay_row(result.summary, overrides)


def sweep(base: dict, vary: dict[str, list], *, scheduler: str | None = None, workers: int | None = None,
          progress: bool = False) -> pd.DataFrame:
    """Run every configuration of ``vary`` over the scenario mapping ``base``.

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
    points = grid(vary) if vary else [{}]
    for p in points:  # validate every point before spending time on any
        from_dict(base, p)
    if scheduler:
        Client, as_completed = _distributed()
        with Client(scheduler, timeout="20s") as client:
            futs = client.map(run_point, [base] * len(points), points, pure=False)
            index = {f.key: i for i, f in enumerate(futs)}
            rows: list = [None] * len(points)
            for fut in _progress(as_completed(futs), len(points), progress):
                rows[index[fut.key]] = fut.result()
    elif len(points) == 1 or workers == 1:
        rows = [run_point(base, p) for p in _progress(points, len(points), progress)]
    else:
        n = workers or min(len(points), os.cpu_count() or 1)
        with ProcessPoolExecutor(max_workers=n) as pool:
            rows = list(_progress(pool.map(run_point, [base] * len(points), points), len(points), progress))
    df = pd.DataFrame(rows)
    cols = list(points[0].keys()) + [c for c in ROW_KEYS if c in df.columns] + \
        [c for c in df.columns if c not in ROW_KEYS and c not in points[0]]
    return df[[c for c in cols if c in df.columns]]


#: What to install for ``scheduler=`` (Dask is an optional extra, not a dependency).
DASK_HINT = "pip install 'latency_model[dask]'"


def _distributed():
    """``distributed.Client`` and ``as_completed``, or an ImportError that says what to install."""
    try:
        from distributed import Client, as_completed
    except ImportError as err:
        raise ImportError(f"a Dask scheduler needs Dask distributed, which is not installed: {DASK_HINT}") \
            from err
    return Client, as_completed


def _progress(it, total: int, show: bool):
    if not show:
        return it
    from tqdm import tqdm

    return tqdm(it, total=total, unit="run")


def write_tables(df: pd.DataFrame, out_dir) -> list[Path]:
    """Write ``delay_table.csv``, ``.md``, ``.json`` and ``.mat`` (MATLAB, via scipy.io)."""
    from scipy.io import savemat

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / f"delay_table.{ext}" for ext in ("csv", "md", "json", "mat")]
    df.to_csv(paths[0], index=False, float_format="%.17g")
    paths[1].write_text(_markdown(df) + "\n")
    paths[2].write_text(json.dumps(clean_json(df.to_dict(orient="records")), indent=2) + "\n")
    mat = {}
    for c in df.columns:
        name = "".join(ch if ch.isalnum() else "_" for ch in c)[:63]
        col = df[c]
        if pd.api.types.is_bool_dtype(col) or pd.api.types.is_numeric_dtype(col):
            mat[name] = col.to_numpy(dtype=float, na_value=float("nan"))
        else:  # text (pandas 3 keeps it as a string dtype, not object): a MATLAB cell of char
            mat[name] = np.array([("" if v is None or v is pd.NA or (isinstance(v, float) and v != v)
                                   else str(v)) for v in col], dtype=object)
    savemat(paths[3], {"delay_table": mat, "columns": list(df.columns)})
    return paths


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
