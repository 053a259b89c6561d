"""A run's files with its figures drawn by a :class:`~latency_model.results.files.FigureWorker` forked before the
run: the picklable stand-in of a run that its figures draw from, and the run's files written with it.

The worker loads matplotlib while the run computes (:func:`start_figure_worker`); after the run, this process
sends it :func:`figure_view` of the result and writes the tables while the worker and its fork draw the
figures (:func:`write_run`). The files are those of
:meth:`RunResult.write <latency_model.results.run.RunResult.write>`, in the same order.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from latency_model.drawing import draw, drawer
from latency_model.plots._figure import png_setup, prebuild, write_png
from latency_model.plots.bode import BODE_GRID, plant_grid
from latency_model.plots.delay import has_plant
from latency_model.plots.physics import CORRELATION_GRID, TRANSIENT_GRID, history_grid
from latency_model.plots.timeline import TIMELINE_GRID, pick_frame
from latency_model.progress import step
from latency_model.results.files import FigureWorker


@dataclasses.dataclass(frozen=True)
class FrameTag:
    """The frame a block belongs to (what the timeline reads of a block's tag).

    Attributes
    ----------
    frame : int
        Frame index [-].
    """

    frame: int


@dataclasses.dataclass(frozen=True, kw_only=True)
class BlockView:
    """What the timeline reads of one block on a link (:class:`~latency_model.components.links.Block`).

    Attributes
    ----------
    talker, kind : str
        Who sent it, what it is.
    peer : str or None
        The board it is to or from.
    data : bytes
        The bytes sent.
    tag : FrameTag
        The frame it belongs to.
    first_start_s, last_end_s : float
        Start of its first byte's start bit, end of its last byte's stop bit [s].
    starts_s : ndarray
        Start time of every byte [s] (:meth:`byte_starts_s`).
    """

    talker: str
    kind: str
    peer: str | None
    data: bytes
    tag: FrameTag
    first_start_s: float
    last_end_s: float
    starts_s: np.ndarray

    def byte_starts_s(self) -> np.ndarray:
        """Start time of every byte [s]."""
        return self.starts_s


@dataclasses.dataclass(frozen=True)
class LinkView:
    """What the timeline reads of a link: its name, its byte timing, the blocks of the frame drawn.

    Attributes
    ----------
    name : str
    timing : LinkTiming
        The link's resolved timing (``byte_s`` [s]).
    log : tuple of BlockView
        The blocks of the frame the timeline draws, in the order they were sent.
    """

    name: str
    timing: object
    log: tuple


@dataclasses.dataclass(frozen=True, kw_only=True)
class ModelView:
    """What a run's figures read of its :class:`~latency_model.runner.Model`.

    Attributes
    ----------
    scenario : Scenario
    inputs : object or None
        The control inputs, ``lateral_cyclic`` and ``pitch_rate`` (``value(t_s)`` [rad], [rad/s]); None without
        the flap model.
    rotor_speed : object or None
        ``omega(t_s)`` [rad/s] (None without the flap model).
    slipring, databus : LinkView
    """

    scenario: object
    inputs: object
    rotor_speed: object
    slipring: LinkView
    databus: LinkView


def _link_view(link, frame: int) -> LinkView:
    log = tuple(BlockView(talker=tx.talker, kind=tx.kind, peer=tx.peer, data=bytes(tx.data),
                          tag=FrameTag(int(tx.tag.frame)), first_start_s=tx.first_start_s, last_end_s=tx.last_end_s,
                          starts_s=tx.byte_starts_s())
                for tx in link.log if tx.tag is not None and tx.tag.frame == frame)
    return LinkView(link.name, link.timing, log)


def figure_view(result):
    """A picklable copy of ``result`` for its figures: the tables, summary and delay report themselves, the
    model replaced by a :class:`ModelView` (the scenario, inputs, rotor speed, and the blocks of the frame
    the timeline draws, :func:`~latency_model.plots.timeline.pick_frame`).

    Parameters
    ----------
    result : RunResult
        A run with its model.

    Returns
    -------
    RunResult
        The same result with ``model`` a :class:`ModelView`; every figure of :func:`figure_jobs` draws the
        same from it as from ``result``.
    """
    m = result.model
    f = pick_frame(result)
    model = ModelView(scenario=m.scenario, inputs=getattr(m, "inputs", None),
                      rotor_speed=getattr(m, "rotor_speed", None), slipring=_link_view(m.slipring, f),
                      databus=_link_view(m.databus, f))
    return dataclasses.replace(result, model=model)


#: CPU time of each figure of a run, drawn and written [s], its panels made ahead (:func:`run_figures_setup`):
#: the paper's rig on the project's 2-core machine (minimum of six, loaded); only their ratios matter, to share
#: the figures between two processes.
FIGURE_COST_S = {"timeline": 0.150, "history": 0.178, "correlation": 0.257, "transient": 0.079, "bode": 0.259,
                 "plant": 0.344}


@drawer("figure_png")
def figure_png(result, *, kind: str, path) -> Path:
    """Draw ``result``'s figure of ``kind`` and write it to ``path`` as a PNG.

    Parameters
    ----------
    result : RunResult
        What the figure is drawn from: a run, or its picklable copy (:func:`figure_view`).
    kind : str
        The figure's name (see :meth:`RunResult.plot <latency_model.results.run.RunResult.plot>`).
    path : str or Path
        Where the PNG goes.

    Returns
    -------
    Path
        The file written.
    """
    return write_png(draw(kind, result), path)


def figure_jobs(result, out_dir) -> list[tuple[str, dict]]:
    """The figures :meth:`RunResult.write <latency_model.results.run.RunResult.write>` draws, as
    ``(kind, kwargs)`` jobs for :func:`latency_model.drawing.draw`, one a figure, in the order of its files.

    Parameters
    ----------
    result : RunResult
    out_dir : Path
        Where the figures go.

    Returns
    -------
    list of (str, dict)
        ``figure_png`` jobs: the timeline, then history, correlation and transient (physics runs), then bode
        and plant (with a delay report; plant when it identified the plant); none without a model.
    """
    out = Path(out_dir)
    if result.model is None:
        return []
    kinds = ["timeline"]
    if result.trace_table is not None and not result.trace_table.empty:
        kinds += ["history", "correlation", "transient"]
    if result.delay is not None:
        kinds += ["bode"] + (["plant"] if has_plant(result) else [])
    return [("figure_png", {"kind": k, "path": out / f"{k}.png"}) for k in kinds]


def share(costs) -> list[int]:
    """The indices of the jobs a second process draws so that two finish together: the costliest first, each
    to the process with less to do (:data:`FIGURE_COST_S`).

    Parameters
    ----------
    costs : sequence of float
        Each job's cost [s].

    Returns
    -------
    list of int
        The second process's jobs, in order.
    """
    load, beside = [0.0, 0.0], []
    for i in sorted(range(len(costs)), key=lambda i: -costs[i]):
        k = int(load[1] < load[0])
        load[k] += costs[i]
        if k:
            beside.append(i)
    return sorted(beside)


#: The panels of a run's figures, as the paper's rig draws them (with an accelerometer, both plant responses):
#: what :func:`run_figures_setup` makes ahead. A run whose figures have other panels makes those when drawn.
RUN_GRIDS = (TIMELINE_GRID, history_grid(True), CORRELATION_GRID, TRANSIENT_GRID, BODE_GRID, plant_grid(2))


@drawer("run_figures_setup")
def run_figures_setup(result=None) -> None:
    """What a process that will draw a run's figures does before it has the run: load what writing PNG
    figures loads (:func:`~latency_model.plots._figure.png_setup`), then make the figures' panels and ticks
    ahead (:func:`~latency_model.plots._figure.prebuild` of :data:`RUN_GRIDS`). ``result`` is not used.
    """
    png_setup()
    prebuild(RUN_GRIDS)


def start_figure_worker() -> FigureWorker | None:
    """Fork a :class:`~latency_model.results.files.FigureWorker` that loads what drawing PNG figures loads and
    makes the run figures' panels ahead (:func:`run_figures_setup`); call it before the run whose figures it
    will draw.

    Returns
    -------
    FigureWorker or None
        None where no process is forked (one CPU, no ``fork``, ``LATENCY_MODEL_SERIAL_WRITE``).
    """
    return FigureWorker.start(lambda: draw("run_figures_setup", None))


def write_run(result, out_dir, *, worker: FigureWorker | None = None) -> list[Path]:
    """Write a run's files into ``out_dir``, its figures drawn by ``worker`` while this process writes the tables.

    Parameters
    ----------
    result : RunResult
    out_dir : str or Path
        The directory (created if missing).
    worker : FigureWorker or None
        From :func:`start_figure_worker`, before the run; None: :meth:`RunResult.write
        <latency_model.results.run.RunResult.write>` itself. Used up (closed) either way.

    Returns
    -------
    list of Path
        Every file written, in the order :meth:`RunResult.write <latency_model.results.run.RunResult.write>`
        gives.
    """
    out = Path(out_dir)
    jobs = figure_jobs(result, out) if worker is not None else []
    if not jobs:
        if worker is not None:
            worker.close()
        return result.write(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        worker.submit(figure_view(result), jobs,
                      beside=share([FIGURE_COST_S.get(kw["kind"], 0.3) for _, kw in jobs]))
        step(f"drawing {', '.join(kw['path'].name for _, kw in jobs)}")
        written = result.write(out, plots=False)
        step("finishing the figures drawn beside")
        return written + worker.finish(result)
    finally:
        worker.close()
