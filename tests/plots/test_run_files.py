"""A run's files with its figures drawn by a worker forked before the run: the same files, in the same order."""

import pickle

import pytest

import latency_model as lm
from latency_model.plots import _figure
from latency_model.plots.run_files import (
    FIGURE_COST_S,
    RUN_GRIDS,
    figure_jobs,
    figure_view,
    run_figures_setup,
    share,
    start_figure_worker,
    write_run,
)
from latency_model.results import files

CHIRP = {"kind": "chirp", "amplitude": 2.0, "f0_hz": 0.5, "f1_hz": 10.0, "duration_s": 3.0}


@pytest.fixture(scope="module")
def physics_run(paper_path):
    return lm.run(paper_path, duration_s=3.0, overrides={"inputs.lateral_cyclic": CHIRP})


@pytest.mark.slow
def test_the_view_pickles_small_and_draws_every_figure_byte_for_byte(physics_run, tmp_path):
    """Every figure drawn from the unpickled view is the file drawn from the run itself."""
    view = pickle.loads(pickle.dumps(figure_view(physics_run)))
    assert not hasattr(view.model, "env")  # the model's stand-in, not the model
    jobs_view, jobs_run = figure_jobs(view, tmp_path / "view"), figure_jobs(physics_run, tmp_path / "run")
    assert [kw["kind"] for _, kw in jobs_view] == list(physics_run.PLOTS)
    for d in ("view", "run"):
        (tmp_path / d).mkdir()
    drawn = [[p for job in files._run_jobs(r, jobs) for p in job]
             for r, jobs in ((view, jobs_view), (physics_run, jobs_run))]
    assert [p.rsplit("/", 1)[1] for p in drawn[0]] == [f"{k}.png" for k in physics_run.PLOTS]
    for a, b in zip(*drawn):
        assert open(a, "rb").read() == open(b, "rb").read(), a


@pytest.mark.slow
def test_figures_made_ahead_are_the_run_figures_and_draw_them_byte_for_byte(physics_run, tmp_path):
    """Every grid of :data:`RUN_GRIDS` is taken by one of the run's figures (none is left: they are the
    figures' own grids), and each file is the one drawn without any figure made ahead."""
    _figure._PREBUILT.clear()
    jobs = {d: figure_jobs(physics_run, tmp_path / d) for d in ("fresh", "ahead")}
    for d in jobs:
        (tmp_path / d).mkdir()
    fresh = [p for job in files._run_jobs(physics_run, jobs["fresh"]) for p in job]
    try:
        run_figures_setup()
        assert sum(len(v) for v in _figure._PREBUILT.values()) == len(RUN_GRIDS)
        ahead = [p for job in files._run_jobs(physics_run, jobs["ahead"]) for p in job]
        assert not any(_figure._PREBUILT.values())  # each one taken
    finally:
        _figure._PREBUILT.clear()
    assert len(ahead) == len(RUN_GRIDS)
    for a, b in zip(fresh, ahead):
        assert open(a, "rb").read() == open(b, "rb").read(), b


def test_two_processes_share_the_figures_by_their_cost():
    """The costliest first, each to the process with less to do: the two loads within the smallest job."""
    kinds = list(FIGURE_COST_S)
    beside = share([FIGURE_COST_S[k] for k in kinds])
    loads = [sum(FIGURE_COST_S[k] for i, k in enumerate(kinds) if (i in beside) == side) for side in (False, True)]
    assert abs(loads[0] - loads[1]) <= min(FIGURE_COST_S.values())
    assert share([0.2]) == [] and share([0.2, 0.2]) == [1] and share([]) == []
    assert share([0.1, 0.1, 0.8]) == [0, 1]  # the costly one alone


@pytest.mark.slow
def test_write_run_with_a_worker_writes_what_write_writes(paper_path, physics_run, tmp_path):
    """The worker's files and the tables, in :meth:`RunResult.write`'s order and with its bytes."""
    worker = start_figure_worker() if files.can_fork() else None
    with_worker = write_run(physics_run, tmp_path / "w", worker=worker)
    plain = physics_run.write(tmp_path / "p")
    assert [p.name for p in with_worker] == [p.name for p in plain]
    for a, b in zip(with_worker, plain):
        assert a.read_bytes() == b.read_bytes(), a.name


def test_write_run_without_a_worker_is_write(paper_path, tmp_path):
    timing = lm.run(paper_path, duration_s=0.05, overrides={"flap.enabled": False})
    assert [p.name for p in write_run(timing, tmp_path / "w")] == ["summary.json", "frames.csv", "frames.parquet",
                                                                  "timeline.png"]
    assert [p.name for p in timing.write(tmp_path / "p")] == ["summary.json", "frames.csv", "frames.parquet",
                                                             "timeline.png"]
