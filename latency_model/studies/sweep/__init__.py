"""Sweeps: many runs of one scenario over varied keys, on one engine.

* :mod:`.points`: point sets (grid, zipped lists, random and Latin-hypercube samples),
  each point's id and seed, and the sweep file;
* :mod:`.engine`: running points on a local process pool or a Dask cluster, and the
  on-disk store that lets an interrupted sweep resume;
* :mod:`.rows`: one tidy row per point (varied keys, summary figures, limit columns);
* :mod:`.study`: ``latency-model sweep`` (a sweep file into ``results.csv`` /
  ``results.parquet``);
* :mod:`.table`: ``latency-model table`` (a grid into the delay table), a front end of
  the same engine.
"""

from latency_model.studies.sweep.engine import (
    DASK_HINT,
    Point,
    Store,
    execute,
    make_points,
    run_point,
    start_pool,
)
from latency_model.studies.sweep.points import (
    MAX_POINTS,
    combine,
    derived_seed,
    grid,
    grid_size,
    iter_grid,
    load_sweep,
    point_id,
    sampled,
    zipped,
)
from latency_model.studies.sweep.study import prepare, run_sweep, run_sweep_files, tidy, validate
from latency_model.studies.sweep.table import sweep, write_tables

__all__ = ["DASK_HINT", "MAX_POINTS", "Point", "Store", "combine", "derived_seed", "execute", "grid", "grid_size",
           "iter_grid", "load_sweep", "make_points",
           "point_id", "prepare", "run_point", "run_sweep", "run_sweep_files", "sampled", "start_pool", "sweep", "tidy",
           "validate",
           "write_tables", "zipped"]
