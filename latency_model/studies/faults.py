"""The fault table: what each injected fault did to the estimate, and how the system coped.

One row per entry of the scenario's ``[[faults]]`` list, computed from a finished run's
frames and traces (computing here; text and files in :func:`format_fault_table` and
:func:`write_fault_table`):

``time_to_detect_s``
    From the fault's start to the first estimate at or after it whose status is not
    ``valid`` (``held``, ``coasting``, ``reduced`` or ``invalid``): when a consumer of
    the estimate is told. None if no estimate was flagged before the fault's *effect
    window* closed (see below): the fault went undetected, and ``peak_error_unflagged_rad``
    says what that cost.
``frames_lost``
    Triggers in the effect window whose frame did not reach the host complete: skipped
    triggers (overruns), frames the host never saw (``host_status`` 0), partial frames (2)
    and frames it dropped behind (3).
``peak_error_flagged_rad`` / ``peak_error_unflagged_rad``
    Largest ``|β̂ − β|`` over the estimates in the effect window whose status is flagged /
    ``valid``, with β the flap model's truth at the estimate's sample instant (the
    observer's own error, without the transport delay, as the paper's Figure 17 compares
    them). An ``invalid`` estimate carries no value (NaN) and does not count.
``time_to_recover_s``
    From the fault's end to the first estimate after which one whole rev of estimates is
    ``valid`` and within ``tolerance_rad`` of the truth. None if the fault lasts to the
    end of the run, or the estimate never recovers.

The *effect window* of a fault runs from its start to its recovery (or, without one, to
the start of the next fault or the end of the run), so that a fault's consequences after
its end (a filter re-converging, a board re-syncing) are its own. Estimates of the run's
own start-up (before ``summary.startup.metrics_from_s``: the filter's start-up transient
and the updates with an assumed Ω) belong to no fault's window.

``tolerance_rad`` is ``max(3 × the RMS error of the valid estimates outside every effect
window, 0.05 × the RMS of the truth)``, so recovery means "as good as the healthy run",
not a fixed number of radians.
"""

from __future__ import annotations

import csv
import math
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np

from latency_model.fileio import atomic_open, write_text
from latency_model.physics.observer import STATUS
from latency_model.progress import silence
from latency_model.records import column
from latency_model.results import delay_row
from latency_model.results.files import can_fork
from latency_model.results.run import RunResult, run
from latency_model.scenario import resolve
from latency_model.studies.sweep.table import write_tables

#: Codes of the estimate status (``latency_model.physics.observer.STATUS`` gives the names).
VALID = 0
INVALID = 4

#: ``host_status`` of a frame that reached the host complete.
HOST_COMPLETE = 1


@dataclass(frozen=True, kw_only=True)
class FaultRow:
    """One row of the fault table (see the module docstring for each figure's rule).

    Attributes
    ----------
    index : int
        Position in the scenario's ``[[faults]]`` list.
    kind, target : str
    start_s, end_s : float
        The fault's window [s] (``end_s`` is the end of the run if it has no duration).
    detected : bool
    time_to_detect_s : float or None
    first_status : str
        The status of the first flagged estimate ("" if none).
    frames_in_window, frames_lost : int
    peak_error_flagged_rad, peak_error_unflagged_rad : float or None
    time_to_recover_s : float or None
    tolerance_rad : float or None
    """

    index: int
    kind: str
    target: str
    start_s: float
    end_s: float
    detected: bool
    time_to_detect_s: float | None
    first_status: str
    frames_in_window: int
    frames_lost: int
    peak_error_flagged_rad: float | None
    peak_error_unflagged_rad: float | None
    time_to_recover_s: float | None
    tolerance_rad: float | None


#: Columns of the fault table, in order (the fields of :class:`FaultRow`).
COLUMNS = tuple(f.name for f in fields(FaultRow))


def _peak(err: np.ndarray, sel: np.ndarray) -> float | None:
    v = err[sel]
    v = v[np.isfinite(v)]
    return float(v.max()) if v.size else None


def _floats(table, name: str) -> np.ndarray:
    """Column ``name`` as float64 (as ``DataFrame[name].to_numpy(dtype=float)`` gives it)."""
    return np.asarray(column(table, name), dtype=float)


def fault_table(result) -> list[FaultRow]:
    """The fault table of a finished run with physics (see the module docstring).

    Parameters
    ----------
    result : RunResult
        A run of a scenario with a ``[[faults]]`` list and the flap model enabled.

    Returns
    -------
    list of FaultRow
        One per fault, in the scenario's order (empty without faults).
    """
    scn = result.model.scenario if result.model is not None else None
    faults = list(getattr(scn, "faults", None) or [])
    if not faults:
        return []
    tr = result.trace_table  # (the NumPy columns: the table needs no pandas)
    if tr is None or tr.empty:
        raise ValueError("the fault table needs the flap model and the observer (flap.enabled = true)")
    names = tuple(STATUS)
    t_est = _floats(tr, "estimate_s")
    status = column(tr, "status") if "status" in tr.columns else np.zeros(len(tr), dtype=np.int8)
    err = np.abs(_floats(tr, "beta_hat_rad") - _floats(tr, "beta_true_rad"))
    start_up = (result.summary.physics.startup or {}).get("metrics_from_s")
    if start_up is not None:
        # The run's own start-up transient is no fault's doing (and is not flagged).
        early = _floats(tr, "t_sample_s") < float(start_up)
        t_est = np.where(early, -np.inf, t_est)
    truth = _floats(tr, "beta_true_rad")
    fr = result.frame_table
    trig = _floats(fr, "trigger_s")
    host = column(fr, "host_status") if "host_status" in fr.columns else np.full(len(fr), HOST_COMPLETE)
    skipped = column(fr, "skipped").astype(bool) if "skipped" in fr.columns else np.zeros(len(fr), bool)
    lost = skipped | (host != HOST_COMPLETE)
    rev_s = 60.0 / scn.rotor.rpm if scn.rotor.rpm > 0 else 0.2
    t_run = float(scn.duration_s)
    windows = []
    for f in faults:
        start = float(f.start_s)
        dur = getattr(f, "duration_s", None)
        end = t_run if dur is None else min(start + float(dur), t_run)
        windows.append((start, end))
    starts = sorted(s for s, _ in windows)

    # The healthy error: valid estimates before the first fault (after a start-up of
    # 1 rev) and well after the last one ends; used for the recovery tolerance.
    t0 = t_est[np.isfinite(t_est)][0] if np.isfinite(t_est).any() else 0.0
    healthy = (status == VALID) & np.isfinite(err) & (t_est >= t0 + 2 * rev_s)
    for s, e in windows:
        healthy &= ~((t_est >= s) & (t_est < e + 10 * rev_s))
    base_rms = float(np.sqrt(np.mean(err[healthy] ** 2))) if healthy.any() else math.nan
    truth_rms = float(np.sqrt(np.nanmean(truth ** 2))) if truth.size else math.nan
    cands = [x for x in (3.0 * base_rms, 0.05 * truth_rms) if math.isfinite(x)]
    tol = max(cands) if cands else None

    rows = []
    for i, (f, (start, end)) in enumerate(zip(faults, windows)):
        later = [s for s in starts if s > start]
        horizon = min(later) if later else t_run
        recover_at = None
        if end < t_run and tol is not None:
            ok = (status == VALID) & np.isfinite(err) & (err <= tol)
            after = np.nonzero((t_est >= end) & (t_est < horizon))[0]
            # Indices whose next rev of estimates is all ok: a running count over the
            # "not ok" flags, compared over a window of one rev.
            if after.size:
                bad = np.cumsum(~ok[after[0]:])
                te = t_est[after[0]:]
                j_end = np.searchsorted(te, te + rev_s, side="left")
                for k in range(after.size):
                    j = j_end[k]
                    if j >= te.size:
                        break  # not a whole rev of record left
                    n_bad = bad[j - 1] - (bad[k - 1] if k else 0)
                    if n_bad == 0:
                        recover_at = float(te[k])
                        break
        w_end = recover_at if recover_at is not None else horizon
        in_w = (t_est >= start) & (t_est < max(w_end, end))
        flagged = in_w & (status != VALID)
        idx = np.nonzero(flagged)[0]
        detected = idx.size > 0
        first = int(idx[0]) if detected else None
        in_f = (trig >= start) & (trig < max(w_end, end))
        rows.append(FaultRow(
            index=i, kind=str(f.kind), target=str(f.target), start_s=start, end_s=end,
            detected=bool(detected),
            time_to_detect_s=(float(t_est[first] - start) if detected else None),
            first_status=(names[int(status[first])] if detected else ""),
            frames_in_window=int(in_f.sum()), frames_lost=int((lost & in_f).sum()),
            peak_error_flagged_rad=_peak(err, flagged),
            peak_error_unflagged_rad=_peak(err, in_w & (status == VALID)),
            time_to_recover_s=(None if recover_at is None else float(recover_at - end)),
            tolerance_rad=tol))
    return rows


def _fmt(v, unit: str = "") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if unit == "ms":
            return f"{v * 1e3:.2f}"
        if unit == "mrad":
            return f"{v * 1e3:.2f}"
        return f"{v:g}"
    return str(v)


def format_fault_table(rows: list[FaultRow]) -> str:
    """The fault table as Markdown (times in ms, errors in mrad)."""
    head = ("| # | kind | target | start [s] | end [s] | detect [ms] | first flag | frames lost / in window "
            "| peak err flagged [mrad] | peak err unflagged [mrad] | recover [ms] |")
    lines = [head, "|" + "---|" * 11]
    for r in rows:
        lines.append(f"| {r.index} | {r.kind} | {r.target} | {r.start_s:g} | {r.end_s:g} | "
                     f"{_fmt(r.time_to_detect_s, 'ms')} | {r.first_status or '—'} | "
                     f"{r.frames_lost} / {r.frames_in_window} | {_fmt(r.peak_error_flagged_rad, 'mrad')} | "
                     f"{_fmt(r.peak_error_unflagged_rad, 'mrad')} | {_fmt(r.time_to_recover_s, 'ms')} |")
    if rows and rows[0].tolerance_rad is not None:
        lines.append("")
        lines.append(f"Recovery: one rev of valid estimates within {rows[0].tolerance_rad * 1e3:.2f} mrad of the "
                     f"truth (3 x the healthy RMS error, or 5 % of the truth's RMS).")
    return "\n".join(lines)


def write_fault_table(rows: list[FaultRow], out_dir) -> list:
    """``fault_table.csv`` (SI units, full precision) and ``fault_table.md`` in ``out_dir``."""


    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    p = out / "fault_table.csv"
    with atomic_open(p, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(COLUMNS)
        for r in rows:
            d = asdict(r)
            w.writerow(["" if d[c] is None else (repr(d[c]) if isinstance(d[c], float) else d[c])
                        for c in COLUMNS])
    md = write_text(out / "fault_table.md", format_fault_table(rows) + "\n")
    return [p, md]


#: Whose model the delay table of ``faults`` prefers: the healthy system's (the baseline run).
BASELINE_OWN = {"run": "baseline"}
BASELINE_LABEL = "the baseline run (the scenario without its [[faults]])"


def write_delay_tables(rows: list[dict], out_dir) -> list[Path]:
    """The delay table of the fault study's runs (:func:`latency_model.studies.sweep.table.write_tables`
    of their rows, the baseline's model preferred: a control law is designed with the healthy
    system's).

    Parameters
    ----------
    rows : list of dict
        :func:`latency_model.results.delay_row` of each run, with its ``run`` ("baseline", "faulted").
    out_dir : str or path-like
        The study's directory.

    Returns
    -------
    list of pathlib.Path
        Every file written, in order.
    """
    import pandas as pd

    return write_tables(pd.DataFrame(rows), out_dir, own=BASELINE_OWN, own_label=BASELINE_LABEL)


def baseline_row(scn) -> dict:
    """The delay table's row of ``scn`` without its ``[[faults]]`` (the healthy run).

    Parameters
    ----------
    scn : Scenario
        The scenario with faults.

    Returns
    -------
    dict
        :func:`latency_model.results.delay_row` of the run without faults, ``run = "baseline"``.
    """
    return delay_row(run(resolve(scn, {"faults": []})).summary, {"run": "baseline"})


class _Beside:
    """A process of its own, started with its first job, that runs the jobs given to it in
    order (a pool of one worker).

    Parameters
    ----------
    first : callable
        The first job, a module-level function (pickled by name), with ``args``.
    *args
        Its arguments.
    initializer : callable, optional
        Run in the process before its first job.
    """

    #: Whether :meth:`close` drops the jobs not started.
    cancel_on_close = False

    def __init__(self, first, *args, initializer=None):
        self._pool = ProcessPoolExecutor(max_workers=1, initializer=initializer)
        self._first = self._pool.submit(first, *args)

    def submit(self, fn, *args) -> Future:
        """``fn(*args)`` in the process, after the jobs given before it.

        Parameters
        ----------
        fn : callable
            A module-level function (pickled by name): writes files, returns their paths.
        *args
            Its arguments, pickled to the process (a run as :func:`portable` makes it).

        Returns
        -------
        concurrent.futures.Future
            Its ``result()`` is ``fn``'s.
        """
        return self._pool.submit(fn, *args)

    def close(self) -> None:
        """End the process once its jobs are done (the jobs not started are dropped where
        :attr:`cancel_on_close`)."""
        self._pool.shutdown(wait=False, cancel_futures=self.cancel_on_close)


class Baseline(_Beside):
    """The healthy run (:func:`baseline_row`) in a process of its own, started now, beside the
    faulted run (the two are independent: on two cores the study takes the longer of the two,
    not their sum; a run owns its generator, so the row is the one this process would make);
    the process then stays for more work (:meth:`write`): the delay tables, written there while
    another process draws the figures. :meth:`close` lets it end once its jobs are done.

    What the tables load (pandas, scipy.io) is loaded when they are written, not before: loaded
    while the runs go on, it would be a third process's work on two cores (measured slower).

    Parameters
    ----------
    scn : Scenario
        The scenario with faults.

    Attributes
    ----------
    row : concurrent.futures.Future
        Its ``result()`` is the baseline's delay-table row.
    """

    def __init__(self, scn):
        super().__init__(baseline_row, scn)
        self.row = self._first

    #: The delay tables' job (or any other), after the row: :meth:`_Beside.submit`.
    write = _Beside.submit


@dataclass(frozen=True)
class ScenarioOf:
    """What the fault figures read of a run's :class:`~latency_model.runner.Model`: its scenario.

    Attributes
    ----------
    scenario : Scenario
        The run's scenario (its ``[[faults]]``, duration and name).
    """

    scenario: object


def portable(result) -> RunResult:
    """The run as its figures read it, without its :class:`~latency_model.runner.Model` (which
    is not pickled): the frames and traces (the same arrays), the summary and the scenario.

    Parameters
    ----------
    result : RunResult
        A finished run.

    Returns
    -------
    RunResult
        Its ``frame_table``, ``trace_table`` and ``summary``; ``model`` a :class:`ScenarioOf`;
        no delay report.
    """
    return RunResult(frame_table=result.frame_table, summary=result.summary, model=ScenarioOf(result.model.scenario),
                     trace_table=result.trace_table)


def draw_beside() -> bool:
    """Whether the figures can be drawn in another process (:class:`Drawer`): ``os.fork``, a
    second CPU, and not switched off by ``LATENCY_MODEL_SERIAL_WRITE`` (as for
    :func:`latency_model.results.files.write_in_parallel`)."""
    return can_fork()


def _prepare_drawing(prepare, tables: bool) -> None:
    """A drawer's start: what its jobs load (``prepare``), and with ``tables`` pandas (the delay
    tables are written from a DataFrame; the figures read the run's NumPy columns)."""
    prepare()
    if tables:
        import pandas  # noqa: F401  (loaded now, beside the run, not when the job comes)


class Drawer(_Beside):
    """A process forked now that loads what drawing needs while this process runs, then draws
    what it is given: the loading (matplotlib and its fonts, about a second of CPU) goes on
    beside the run, on a second core, not after it.

    Parameters
    ----------
    prepare : callable
        Zero-argument, run in the new process at once (the figures' set-up,
        :func:`latency_model.plots._figure.png_setup`).
    tables : bool
        The delay tables will be written there too: pandas is loaded after ``prepare``.
    """

    cancel_on_close = True  # (a drawing not started when the command ends is not wanted)

    def __init__(self, prepare, *, tables: bool = False):
        super().__init__(_prepare_drawing, prepare, tables, initializer=silence)

    #: A drawing job, after the loading and the jobs given before: :meth:`_Beside.submit`.
    draw = _Beside.submit
