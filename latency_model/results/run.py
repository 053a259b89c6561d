"""What a run returns: :class:`RunResult`, the frames, traces, summary and delay report."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from latency_model import drawing
from latency_model.delay.export import write_exports
from latency_model.progress import step
from latency_model.records import ColumnTable, frame_columns
from latency_model.results.delay import analyze, plant_responses
from latency_model.results.files import write_in_parallel, write_json, write_table
from latency_model.results.physics import multiblade_summary, physics_summary, trace_columns
from latency_model.results.summary import DelaySummary, RunSummary
from latency_model.results.timing import summarize
from latency_model.runner import Model
from latency_model.scenario import resolve


def delay_analysis(result, scn):
    """The run's :class:`~latency_model.delay.report.DelayReport`, or the reason there is none.

    Parameters
    ----------
    result : RunResult
        A finished physics run (its traces, and the summary's estimate transient).
    scn : Scenario
        Its scenario (the crossover frequencies of ``[delay]``).

    Returns
    -------
    report : DelayReport or None
        The analysis with the plant identification, or None.
    why : str or None
        Why there is no report (too few estimates, a record that cannot be fitted), else None.
    """

    tr = result.trace_table
    if tr is None or int((~np.isnan(tr["beta_hat_rad"])).sum()) < 64:
        return None, "fewer than 64 estimates: nothing to fit"
    try:
        report = analyze(result, scn.delay.crossover_hz)
    except ValueError as err:
        return None, str(err)
    try:
        plant = plant_responses(result)
    except ValueError as err:  # pragma: no cover - a run with no chirp content
        plant = {"error": str(err)}
    return report.with_plant(plant), None


@dataclass
class RunResult:
    """What a run returns.

    Attributes
    ----------
    frame_table : ColumnTable
        One row per trigger, row ``k`` frame ``k`` (see
        :func:`latency_model.records.frame_columns`); :attr:`frames` is its DataFrame.
    summary : RunSummary
        The typed summary (:class:`~latency_model.results.summary.RunSummary`); ``summary.as_dict()`` is
        ``summary.json``, and it reads as that mapping too (``summary["overruns"]``).
    model : Model or None
        The components, for timing diagrams and invariant checks (not pickled to workers).
    trace_table : ColumnTable or None
        One row per observer update (physics runs; see
        :func:`latency_model.results.physics.trace_columns`); :attr:`traces` is its DataFrame.
    delay : DelayReport or None
        The delay analysis (:class:`~latency_model.delay.report.DelayReport`), physics runs only.

    The tables are NumPy columns; :attr:`frames` and :attr:`traces` build the
    ``pandas.DataFrame`` over the same memory on first use (the run and its analysis do
    not import pandas).
    """

    frame_table: ColumnTable
    summary: RunSummary
    model: object = field(default=None, repr=False)
    trace_table: ColumnTable | None = None
    delay: object | None = field(default=None, repr=False)
    _frames_df: object = field(default=None, init=False, repr=False, compare=False)
    _traces_df: object = field(default=None, init=False, repr=False, compare=False)

    @property
    def frames(self):
        """The frames table as a ``pandas.DataFrame`` (built once, sharing memory)."""
        if self._frames_df is None:
            self._frames_df = self.frame_table.to_pandas()
        return self._frames_df

    @property
    def traces(self):
        """The traces as a ``pandas.DataFrame`` (built once, sharing memory), or None
        without physics."""
        if self.trace_table is None:
            return None
        if self._traces_df is None:
            self._traces_df = self.trace_table.to_pandas()
        return self._traces_df

    @classmethod
    def from_model(cls, model) -> "RunResult":
        """Collect a finished :class:`~latency_model.runner.Model` into its result.

        The analysis runs with the BLAS thread pool limited to one thread: its vectors
        (10⁴–10⁶ points) gain nothing from threads, and on a busy machine, or with sweep
        workers side by side, OpenBLAS's spinning threads made a dot product of 44,000
        points take 1 ms instead of 8 µs (measured on this project's 2-core machine).
        """

        with threadpool_limits(limits=1, user_api="blas"):
            return cls._from_model(model)

    @classmethod
    def _from_model(cls, model) -> "RunResult":
        offsets = [model.hub_adc.offsets_s] + [a.offsets_s for a in model.board_adcs]
        frames = frame_columns(model.frames, offsets)
        timing = summarize(model, frames)
        if model.observer is None:
            return cls(frames, RunSummary(timing=timing), model, None)
        traces = trace_columns(model, frames)
        physics = physics_summary(model, traces)
        # The multiblade estimate, when two or more blades are instrumented.
        multiblade = multiblade_summary(model, frames)
        partial = RunSummary(timing=timing, physics=physics, multiblade=multiblade)
        result = cls(frames, partial, model, traces)
        result.delay, why = delay_analysis(result, model.scenario)
        delay = DelaySummary.not_fitted(why) if result.delay is None else DelaySummary.of_report(result.delay.summary())
        result.summary = RunSummary(timing=timing, physics=physics, multiblade=multiblade, delay=delay)
        return result

    #: The figures :meth:`plot` draws, and the :mod:`latency_model.plots` function of each.
    PLOTS = ("timeline", "history", "correlation", "transient", "bode", "plant")

    def plot(self, kind: str = "timeline", **kwargs):
        """A figure of this run (a ``matplotlib.figure.Figure``; computing stays here,
        drawing in :mod:`latency_model.plots`).

        Parameters
        ----------
        kind : str
            One of :data:`PLOTS`: ``"timeline"`` (the simulated Figure 9; ``frame=`` picks
            the frame), ``"history"``, ``"correlation"``, ``"transient"`` (physics runs),
            ``"bode"``, ``"plant"`` (runs with a delay report).
        """

        if kind not in self.PLOTS:
            raise ValueError(f"kind = {kind!r}: allowed {', '.join(map(repr, self.PLOTS))}")
        if kind in ("history", "correlation", "transient") and self.traces is None:
            raise ValueError(f"kind = {kind!r}: this run has no physics (flap.enabled = false)")
        if kind in ("bode", "plant") and self.delay is None:
            raise ValueError(f"kind = {kind!r}: this run has no delay report")
        return drawing.draw(kind, self, **kwargs)

    def transmissions(self):
        """Every *retained* block on every link: link, talker, kind, frame, start, end,
        bytes, corrupted.

        Only the frames the model kept per-byte detail for are listed
        (``model.retained_frames``; see :class:`latency_model.runner.Model`'s
        ``keep_frames``); the first and last byte of every block of every frame are in
        :attr:`frames`."""
        rows = []
        for link in (*self.model.buses.values(), self.model.slipring):
            for tx in link.log:
                rows.append((link.name, tx.talker, tx.kind, getattr(tx.tag, "frame", -1),
                             tx.first_start_s, tx.last_end_s, len(tx.data), tx.corrupted))
        import pandas as pd

        return pd.DataFrame(rows, columns=["link", "talker", "kind", "frame", "start_s", "end_s",
                                           "n_bytes", "corrupted"])

    def write(self, out_dir, *, plots: bool = True) -> list[Path]:
        """Write ``summary.json``, ``frames.csv``/``.parquet``, ``traces.csv``/``.parquet``
        (physics runs), the equivalent model (``equivalent_model.{json,py,m}``) and the
        plots into ``out_dir``.

        Times are written as full float64: the CSVs in each value's shortest round-trip
        form (read them back exactly with ``pandas.read_csv``, which parses round-trip by
        default from pandas 3), the Parquet files as float64 columns. Both are written by
        Arrow from one Arrow table over the NumPy columns (pandas is not needed), in
        batches of rows.

        Parameters
        ----------
        out_dir : str or Path
            The directory (created if missing).
        plots : bool
            Also write the figures (PNG).

        Returns
        -------
        list of Path
            Every file written, in order.
        """
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)

        def files():
            step("writing summary.json")
            written = [write_json(self.summary.as_dict(), out / "summary.json")]
            for name, table in (("frames", self.frame_table), ("traces", self.trace_table)):
                if table is not None:
                    written.extend(write_table(table, out, name))
            if self.delay is not None:
                step("writing the equivalent model")
                models = self.delay.recommended.equivalent_models(self.delay.rev_hz)
                written.extend(write_exports(models, out, recommended="continuous"))
            return written

        def timing_and_physics_figures():
            step("drawing timeline.png")
            written = [drawing.draw("timeline_png", self, path=out / "timeline.png")]
            if self.trace_table is not None and not self.trace_table.empty:
                step("drawing history.png, correlation.png, transient.png")
                written.extend(drawing.draw("physics_pngs", self, out_dir=out))
            return written

        def delay_figures():
            step("drawing bode.png, plant.png")
            return drawing.draw("delay_pngs", self, out_dir=out)

        figures = []
        if plots and self.model is not None:
            figures.append(timing_and_physics_figures)
            if self.delay is not None:
                figures.append(delay_figures)
        if len(figures) < 2:
            return files() + [p for fig in figures for p in fig()]
        # The delay figures (the costliest) in a child process, the tables and the other figures here;
        # matplotlib loaded once, before the child is forked.
        return write_in_parallel(figures[1:], lambda: files() + figures[0](),
                                 prepare=lambda: drawing.draw("png_setup", self))



def run(scenario, *, overrides=None, duration_s=None, progress=None, keep_frames=None) -> RunResult:
    """Run a scenario and return its :class:`RunResult`.

    Parameters
    ----------
    scenario : Scenario, dict, str or Path
        The scenario, or a TOML file.
    overrides : dict, optional
        Dotted keys to set (``{"uart.baud": 230400}``), validated like the file.
    duration_s : float, optional
        Override of ``duration_s`` [s].
    progress : callable, optional
        ``progress(t_now_s, t_end_s)`` called about every 0.5 s of simulated time
        (see :meth:`Model.run`) [s].
    keep_frames : None, "all" or iterable of int, optional
        Frames whose per-byte detail is kept (see :class:`Model`).

    Examples
    --------
    >>> import latency_model as lm
    >>> r = lm.run(lm.Scenario(), duration_s=0.05)     # the paper's rig, timing only
    >>> r.summary["bytes_per_frame"]["slipring"], r.summary["overruns"]
    (65, 0)
    >>> r = lm.run(lm.Scenario(), overrides={"uart.baud": 230400}, duration_s=0.05)
    >>> r.summary["overruns"] > 0                      # 230.4 kbaud does not fit 1/64 rev
    True
    """
    scn = resolve(scenario, overrides, duration_s)
    model = Model(scn, keep_frames=keep_frames)
    model.run(progress)
    return RunResult.from_model(model)
