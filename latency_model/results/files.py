"""Writing a run's files: JSON without NaN, tables at full float64 precision, in chunks.

Every file goes through :func:`latency_model.fileio.atomic_open`: a temporary file in the
directory replaces the target, so a symbolic link planted there is never followed.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from latency_model.fileio import atomic_open, write_text

#: Rows per CSV chunk and per Parquet row group when writing tables [-].
WRITE_CHUNK_ROWS = 65536


def _write_table(df, out: Path, name: str) -> list[Path]:
    """``<name>.csv`` (17 significant digits: float64 round-trips) and, with pyarrow
    installed, ``<name>.parquet``; both written chunk by chunk (``df``: a
    ``pandas.DataFrame``)."""
    p = out / f"{name}.csv"
    with atomic_open(p, "w", newline="") as f:
        df.to_csv(f, index=False, float_format="%.17g", chunksize=WRITE_CHUNK_ROWS)
    written = [p]
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:  # pragma: no cover - pyarrow is optional
        return written
    p = out / f"{name}.parquet"
    schema = pa.Schema.from_pandas(df.iloc[:0], preserve_index=False)
    with atomic_open(p, "wb") as f, pq.ParquetWriter(f, schema) as w:
        for i in range(0, max(len(df), 1), WRITE_CHUNK_ROWS):
            w.write_table(pa.Table.from_pandas(df.iloc[i:i + WRITE_CHUNK_ROWS], schema=schema,
                                               preserve_index=False))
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
