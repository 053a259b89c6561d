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
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # annotations only: the import is paid where it is used
    import pandas as pd

from latency_model import fileio
from latency_model.delay.export import Configuration, configuration_names, write_exports
from latency_model.delay.report import Recommendation
from latency_model.results import ROW_KEYS, clean_json
from latency_model.scenario import from_dict
from latency_model.studies.sweep.engine import execute, make_points, progress_bar
from latency_model.studies.sweep.points import grid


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
        execute(base, points, on_row, kind="delay", scheduler=scheduler, workers=workers, then_imports=("pandas",))
    finally:
        if bar is not None:
            bar.close()
    df = pd.DataFrame(rows)
    cols = list(varied[0]) + [c for c in ROW_KEYS if c in df.columns] + \
        [c for c in df.columns if c not in ROW_KEYS and c not in varied[0]]
    return df[[c for c in cols if c in df.columns]]


def write_tables(df: pd.DataFrame, out_dir, *, own: dict | None = None, own_label: str | None = None) -> list[Path]:
    """Write ``delay_table.csv``, ``.md``, ``.json`` and ``.mat`` (MATLAB, via scipy.io),
    each through :func:`latency_model.fileio.atomic_open`, and the equivalent models
    (:func:`write_table_exports`, which ``own`` and ``own_label`` are passed to).

    Returns
    -------
    list of pathlib.Path
        Every file written, in order.
    """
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
    return paths + write_table_exports(df, out, own=own, own_label=own_label)


#: Why a configuration is offered no model: it overruns (the data system does not keep up with
#: its trigger, so the estimate is not that configuration's), or it has no fitted model.
_OVERRUN = "overruns: {n} triggers skipped (slack {slack})"
_NOT_FITTED = "not fitted: {why}"
#: The rule that chooses the recommended configuration, written into every export; ``{own}``
#: names the preferred configuration (:func:`write_table_exports`).
RECOMMENDATION_RULE = ("among the configurations with a fitted model and no overrun, {own} if it is one of them, "
                       "else the one with the smallest recommended tau (continuous form, hold included; the "
                       "first in table order on a tie)")
#: The same rule with no preferred configuration.
RECOMMENDATION_RULE_NO_OWN = ("among the configurations with a fitted model and no overrun, the one with the "
                              "smallest recommended tau (continuous form, hold included; the first in table "
                              "order on a tie)")


def _walk(node, dotted: str):
    for part in dotted.split("."):
        if isinstance(node, list) and part.isdigit() and int(part) < len(node):
            node = node[int(part)]
        elif isinstance(node, dict) and part in node:
            node = node[part]
        else:
            raise KeyError(dotted)
    return node


def own_configuration(base: dict, keys) -> dict | None:
    """The scenario's own values of the varied ``keys``: the configuration it describes.

    Parameters
    ----------
    base : dict
        The scenario mapping the table varies (as read from its TOML file, with ``--set``).
    keys : iterable of str
        The varied dotted keys.

    Returns
    -------
    dict or None
        Dotted key -> value: the file's own value where it sets the key, else the resolved
        scenario's (its default); None when a key has no value to compare (e.g. a list
        entry the scenario does not have).
    """
    resolved = None
    out = {}
    for k in keys:
        try:
            out[k] = _walk(base, k)
        except KeyError:
            if resolved is None:
                resolved = from_dict(base).model_dump()
            try:
                out[k] = _walk(resolved, k)
            except KeyError:
                return None
    return out


def _exclusion(row: dict, rec) -> str:
    """Why the row is offered no model ("" when it is offered)."""
    n = row.get("overruns")
    if n is not None and isinstance(n, (int, float, np.integer, np.floating)) and math.isfinite(n) and n > 0:
        slack = row.get("slack_s")
        slack = (f"{float(slack) * 1e6:.1f} us" if isinstance(slack, (int, float, np.floating))
                 and math.isfinite(slack) else "unknown")
        return _OVERRUN.format(n=int(n), slack=slack)
    err = row.get("error")
    if isinstance(err, str) and err:
        return _NOT_FITTED.format(why=" ".join(err.split()))
    if rec is None:
        return _NOT_FITTED.format(why="no recommended model (no delay fit in this run)")
    return ""


def _same(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(a[k] == b[k] for k in a)


def write_table_exports(df: pd.DataFrame, out_dir, *, own: dict | None = None,
                        own_label: str | None = None) -> list[Path]:
    """The recommended equivalent model of every configuration, both forms, as one
    ``equivalent_model.{json,py,m}``.

    Each configuration (row) is named by its varied settings
    (:func:`latency_model.delay.export.configuration_names`: ``uart_baud_256000__spr_64``), its
    models ``<name>_continuous`` and ``<name>_discrete``. A row that overruns, or has no fitted
    model, is offered none: the files list it with the reason. The recommended configuration
    is chosen by :data:`RECOMMENDATION_RULE` (:data:`RECOMMENDATION_RULE_NO_OWN` without
    ``own``), written into the files.

    Parameters
    ----------
    df : pandas.DataFrame
        The delay table: the varied keys first, then :data:`latency_model.results.ROW_KEYS`
        (the layout of :func:`latency_model.results.delay_row`); the varied keys are the
        columns before ``frame_period_s``.
    out_dir : str or path-like
        Directory, created if missing.
    own : dict or None
        The preferred configuration's settings (:func:`own_configuration`: the scenario's own;
        ``{"run": "baseline"}`` for the fault study); None: none preferred.
    own_label : str or None
        How the rule names ``own``; default "the scenario's own configuration (key = value, ...)".

    Returns
    -------
    list of pathlib.Path
        The three files; empty (nothing written) when no configuration is offered a model.
    """
    records = df.to_dict(orient="records")
    cols = list(df.columns)
    keys = cols[:cols.index(ROW_KEYS[0])] if ROW_KEYS[0] in cols else []
    values = [{k: row[k] for k in keys} for row in records]
    names = configuration_names(values)
    models, configurations, fits = {}, {}, {}
    for i, (row, name, vals) in enumerate(zip(records, names, values)):
        rec = Recommendation.from_row(row)
        why = _exclusion(row, rec)
        forms = {}
        if not why:
            rev = row.get("rev_hz")
            rev = float(rev) if rev is not None and math.isfinite(float(rev)) else None
            for form, m in rec.equivalent_models(rev).items():
                models[f"{name}_{form}"] = m
                forms[form] = f"{name}_{form}"
            fits[name] = rec.tau_s
        configurations[name] = Configuration(values=vals, row=i, models=forms, excluded=why)
    if not models:
        return []
    preferred = [n for n in fits if own is not None and _same(configurations[n].values, own)]
    chosen = preferred[0] if preferred else min(fits, key=fits.__getitem__)
    if own_label is None:
        own_label = ("the scenario's own configuration"
                     + (" (" + ", ".join(f"{k} = {v}" for k, v in own.items()) + ")" if own else ""))
    rule = RECOMMENDATION_RULE_NO_OWN if own is None else RECOMMENDATION_RULE.format(own=own_label)
    return write_exports(models, Path(out_dir), recommended=configurations[chosen].models["continuous"],
                         configurations=configurations, rule=rule)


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
