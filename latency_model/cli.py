"""Command line: ``latency-model [-q|-v] COMMAND ...`` (``run``, ``table``, ``sweep``, ``budget``, ``loop``,
``frame-rate``, ``faults``, ``check``).

Bad input (a scenario that does not validate, a malformed ``--set``) prints one line per
problem naming the key, the value and what is allowed, and exits with status 2. No
traceback.

``-q``/``--quiet`` keeps only errors and the result itself (the summary, the table, the
resolved scenario): no "wrote ..." lines, no progress bar. ``-v``/``--verbose`` adds the
wall time of each stage on stderr. Both go before or after the command.

The argument parser and the checks of every flag's value are :mod:`latency_model.arguments`; this module runs
the commands. SciPy, pandas, matplotlib, python-control and Dask load only when a command needs them.
"""

from __future__ import annotations

import functools
import gc
import json
import math
import os
import sys
import time
import warnings
from concurrent.futures import wait
from contextlib import contextmanager
from dataclasses import asdict
from importlib.util import find_spec

from threadpoolctl import threadpool_limits
from tqdm import tqdm

from latency_model import arguments, costs, fileio, progress
from latency_model.drawing import draw
from latency_model.errors import ScenarioError
from latency_model.fmu.export import fmu_spec
from latency_model.fmu.spec import KINDS
from latency_model.fmu.writer import write_fmu
from latency_model.plots.budget import budget_pngs
from latency_model.plots.faults import fault_pngs
from latency_model.plots.frame_rate import frame_rate_png
from latency_model.plots.loop import LoopPngsBeside
from latency_model.plots.run_files import start_figure_worker, write_run
from latency_model.results import clean_json, delay_row, format_delay_table, format_summary
from latency_model.results.files import write_in_parallel, write_json
from latency_model.results.run import run as run_scenario
from latency_model.runner import Model
from latency_model.scenario import apply_override, from_dict, load, read_mapping, resolve
from latency_model.studies import sweep
from latency_model.studies.budget.maps import budget_figure_data
from latency_model.studies.budget.search import LIMITS, budget, format_report
from latency_model.studies.faults import (
    Baseline,
    Drawer,
    draw_beside,
    fault_table,
    format_fault_table,
    portable,
    write_delay_tables,
    write_fault_table,
)
from latency_model.studies.frame_rate import check_applies, des_check, frame_rate_study, parse_rates
from latency_model.studies.loop import loop_study
from latency_model.studies.sweep.table import own_configuration

#: The ``run`` progress bar appears only once the simulation has taken this long [s of
#: wall time], so short runs print nothing extra (tqdm's ``delay``).
PROGRESS_DELAY_S = 2.0



class _Out:
    """Where the CLI's lines go: results to stdout always, chatter to stdout unless quiet,
    detail (stage wall times) to stderr when verbose."""

    def __init__(self, quiet: bool, verbose: int, program: bool = False):
        self.quiet, self.verbose = quiet, verbose
        self.program = program  # the process is this command (not a caller of main()): it ends with it
        self._t = time.perf_counter()

    def result(self, text: str) -> None:
        print(text)

    def chatter(self, text: str) -> None:
        if not self.quiet:
            print(text)

    def detail(self, text: str) -> None:
        if self.verbose:
            print(f"latency-model: {text}", file=sys.stderr)

    def stage(self, name: str, wall_s: float | None = None) -> None:
        """Report a stage's wall time: ``wall_s``, or the time since the last stage."""
        now = time.perf_counter()
        self.detail(f"{name:<9} {now - self._t if wall_s is None else wall_s:8.3f} s")
        self._t = now

    def restart(self) -> None:
        self._t = time.perf_counter()


class _StepBar:
    """The reporter of :mod:`latency_model.progress` on a terminal: one line on stderr saying what the
    command is doing now, which step it is and the time so far (tqdm; gone when the command ends)."""

    def __init__(self, command: str):
        self.command = command
        self._tqdm = None

    def __call__(self, text: str, n: int = 1) -> None:
        if self._tqdm is None:
            # Every step shown (mininterval 0): a command has tens to hundreds of them, seconds apart.
            self._tqdm = tqdm(total=None, initial=n, file=sys.stderr, leave=False, dynamic_ncols=True, mininterval=0,
                              desc=f"{self.command}: {text}", bar_format="{desc} [step {n}, {elapsed}]")
        else:
            self._tqdm.set_description_str(f"{self.command}: {text}", refresh=False)
            self._tqdm.update(n)

    def close(self) -> None:
        if self._tqdm is not None:
            self._tqdm.close()
            self._tqdm = None


@contextmanager
def _steps(out, command: str):
    """Show the steps a command's studies and writers report (:mod:`latency_model.progress`) on stderr,
    when it is a terminal and the command is not quiet."""
    if out.quiet or not sys.stderr.isatty():
        yield
        return
    bar = _StepBar(command)
    try:
        with progress.reporting(bar):
            yield
    finally:
        bar.close()


def _error(lines) -> int:
    # Escaped: a value from the user (a path, a key) with a newline or a terminal escape
    # prints as one inert line and cannot forge another "error:" line.
    for ln in lines:
        print(f"latency-model: error: {fileio.shown(ln)}", file=sys.stderr)
    return 2


def _write_outputs(out_dir, command: str, write, flag: str = "--out"):
    """Clear the files the previous command wrote into ``out_dir`` (its manifest's), call
    ``write()`` (which returns the paths it wrote), and record them in a new manifest.
    Returns the paths, or an exit code after a one-line error."""
    try:
        fileio.clear_outputs(out_dir, keep_if="sweep" if command == "sweep" else None)
        written = write()
        fileio.record_outputs(out_dir, written, command)
    except OSError as err:
        return _error([fileio.os_error_message(err, flag, out_dir)])
    return written


def _wrote(paths) -> str:
    return ", ".join(fileio.shown(p) for p in paths)


def _quiet_on_broken_pipe(fn):
    """When the reader of stdout goes away (``latency-model run --json | head``), stop
    quietly with status 141 (128 + SIGPIPE, as a shell reports cat's), no traceback and
    no "Exception ignored" at exit."""
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            rc = fn(*args, **kwargs)
            if sys.stdout is not None:  # None: started with its stdout closed (``>&-``), nothing to flush
                sys.stdout.flush()
            return rc
        except BrokenPipeError:
            try:
                os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            except (OSError, ValueError):
                pass
            return 141

    return wrapper


def _one_line_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """Show a warning as one line of the tool's own (no source line, no file path):
    ``latency-model: warning: <message> (<category>)``."""
    text = str(message).splitlines()[0] if str(message) else category.__name__
    print(f"latency-model: warning: {fileio.shown(text)} ({category.__name__})", file=file or sys.stderr)


def main(argv: list[str] | None = None) -> int:
    """The ``latency-model`` command (see the module docstring); returns the exit status.

    Parameters
    ----------
    argv : list of str, optional
        The arguments after the program's name; default ``sys.argv[1:]``. None is the program itself (the
        console script, ``python -m latency_model``): the process ends with the command, so the objects it
        leaves are frozen out of the garbage collector (:func:`gc.freeze`) rather than walked again by the
        collector's passes at exit (a quarter of a second after a run, measured).

    Returns
    -------
    int
        0 on success, 2 on bad input (one line per problem on stderr), 130 on an
        interrupted sweep, 141 when stdout's reader went away.
    """
    if argv is None:  # the modules and what they built at import stay to the end: out of the collector's passes
        gc.freeze()
    # One BLAS thread: the tool's matrices are small, and on a shared or busy machine
    # OpenBLAS's spinning threads made the loop study's SVDs ten times slower.
    with warnings.catch_warnings(), threadpool_limits(limits=1, user_api="blas"):
        warnings.showwarning = _one_line_warning
        rc = _main(argv)
    if argv is None:
        gc.freeze()
    return rc


@_quiet_on_broken_pipe
def _main(argv: list[str] | None = None) -> int:
    ap = arguments.parser()
    args = ap.parse_args(argv)
    quiet = args.quiet or args.sub_quiet
    verbose = args.verbose + args.sub_verbose
    if quiet and verbose:
        ap.error("-q/--quiet and -v/--verbose cannot be combined")
    out = _Out(quiet, verbose, program=argv is None)
    try:
        overrides = arguments.parse_sets(args.sets)
        if args.command == "check":
            scn = resolve(args.scenario, overrides)
            costs.check_work(scn, force=args.force)  # check says OK only if run would start
            Model(scn)  # and only if the model builds
            out.stage("load")
            return _check(args, scn, out)
        if args.command == "table":
            return _table(args, overrides, out)  # a ScenarioError in any point ends here too
        if args.command == "sweep":
            return _sweep(args, overrides, out)
        if args.command == "budget":
            return _budget(args, overrides, out)
        if args.command == "loop":
            return _loop(args, overrides, out)
        if args.command == "frame-rate":
            return _frame_rate(args, overrides, out)
        if args.command == "faults":
            return _faults(args, overrides, out)
        if args.command == "export-fmu":
            return _export_fmu(args, overrides, out)
        # With --out, a process forked now loads matplotlib on the other CPU while the scenario is read and the
        # run computes, then draws (stopped unread if the scenario is refused).
        worker = start_figure_worker() if args.out is not None else None
        try:
            arguments.check_duration(args.duration, overrides)
            scn = resolve(args.scenario, overrides, args.duration)
            costs.check_work(scn, force=args.force)
            args.out = fileio.check_out_dir(args.out)
        except BaseException:
            if worker is not None:
                worker.close()
            raise
        out.stage("load")
    except ScenarioError as err:
        return _error(err.messages)
    return _run(args, scn, out, worker)


def _check(args, scn, out: _Out) -> int:
    """``check``: the OK line, and with ``--show`` the resolved scenario (TOML, or JSON with ``--json``)."""
    resolved = clean_json(scn.model_dump(mode="json"))
    if args.json and not args.show:
        return _error(["check --json: give --show too (--json chooses how --show prints the scenario)"])
    ok = f"OK: {fileio.shown(scn.name)} ({count_keys(resolved)} keys, {scn.duration_s:g} s)"
    if not args.show:
        out.result(ok)
        return 0
    # The scenario alone on stdout (so that `check --show > resolved.toml` is a scenario file), the OK on stderr.
    out.result(json.dumps(resolved, indent=2) if args.json else fileio.to_toml(resolved).rstrip("\n"))
    print(ok, file=sys.stderr)
    return 0


def count_keys(table) -> int:
    """The keys of a resolved scenario: its leaf values (a number, a string, an array of them), in every table
    and every table of an array of tables; unset (None) keys are not counted.

    >>> count_keys({"name": "x", "rotor": {"rpm": 300.0, "rpm_profile": None}, "boards": [{"a": 1}, {"a": 2}]})
    4
    """
    if isinstance(table, dict):
        return sum(count_keys(v) if isinstance(v, (dict, list)) and _has_tables(v) else v is not None
                   for v in table.values())
    return sum(count_keys(v) for v in table)


def _has_tables(v) -> bool:
    return isinstance(v, dict) or (isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v))


def _run(args, scn, out: _Out, worker=None) -> int:
    """``run`` once its scenario is read: simulate, analyse, print, and with ``--out`` write (``worker``: the
    figure worker forked for it, closed here either way)."""
    try:
        return _run_and_write(args, scn, out, worker)
    finally:
        if worker is not None:
            worker.close()


def _run_and_write(args, scn, out: _Out, worker) -> int:
    bar = not out.quiet and sys.stderr.isatty()
    hook = _SimProgress(bar) if (bar or out.verbose) else None
    t_start = time.perf_counter()
    try:
        result = run_scenario(scn) if hook is None else run_scenario(scn, progress=hook)
    except ScenarioError as err:  # a combination the model cannot build (e.g. no observer fits)
        return _error(err.messages)
    finally:
        if hook is not None:
            hook.close()
    t_end = time.perf_counter()
    if out.program:  # the run's objects live as long as the process: no collector pass walks them again
        gc.freeze()  # (while the files are written, 0.3 s of collections, measured)
    if hook is not None and hook.first is not None:
        # Split by the first and last progress reports: build is before the simulation's
        # first report, analyse after its last.
        out.stage("build", hook.first - t_start)
        out.stage("simulate", hook.last - hook.first)
        out.stage("analyse", t_end - hook.last)
    else:
        out.stage("run", t_end - t_start)  # build + simulate + analyse
    if args.json:
        out.result(json.dumps(clean_json({k: v for k, v in result.summary.items() if k != "scenario"}),
                              indent=2))
    else:
        out.result(format_summary(result.summary))
    if args.out is not None:
        out.restart()
        with _steps(out, "run --out"):
            written = _write_outputs(args.out, "run", lambda: write_run(result, args.out, worker=worker))
        if isinstance(written, int):
            return written
        out.stage("write")
        out.chatter(f"wrote {_wrote(written)}")
    return 0 if result.summary.timing.bytes.get("balanced", True) else 1  # bytes in no bucket: a failed run



class _SimProgress:
    """``progress(t_now_s, t_end_s)`` for :func:`latency_model.runner.run`.

    Draws a tqdm bar on stderr in simulated seconds when ``bar`` (it appears only after
    :data:`PROGRESS_DELAY_S` of wall time), and notes the wall time of the first and last
    report for ``-v``'s stage times.
    """

    def __init__(self, bar: bool, file=None):
        self.bar = bar
        self.file = file
        self.first: float | None = None
        self.last: float | None = None
        self._tqdm = None

    def __call__(self, t_now_s: float, t_end_s: float) -> None:
        self.last = time.perf_counter()
        if self.first is None:
            self.first = self.last
        if not self.bar:
            return
        if self._tqdm is None:
            self._tqdm = tqdm(total=t_end_s, delay=PROGRESS_DELAY_S, file=self.file or sys.stderr,
                              leave=False, unit="s", desc="simulated",
                              bar_format="{desc} {percentage:3.0f}%|{bar}| {n:.1f}/{total:.1f} s "
                                         "[{elapsed}<{remaining}]")
        step = min(t_now_s, t_end_s) - self._tqdm.n
        if step > 0:
            self._tqdm.update(step)

    def close(self) -> None:
        if self._tqdm is not None:
            self._tqdm.close()
            self._tqdm = None


def _check_pool_args(args, overrides) -> int | None:
    """The checks ``table`` and ``sweep`` share: the scheduler (and Dask installed), the
    duration, the workers, ``--vary`` against ``--set``, the output directory. Returns an
    exit code when Dask is missing (else None); other bad input raises ScenarioError."""

    if args.scheduler:
        if find_spec("distributed") is None:
            return _error([f"--scheduler needs Dask distributed, which is not installed: {sweep.DASK_HINT}"])
    arguments.check_duration(args.duration, overrides)
    arguments.check_workers(args.workers)
    arguments.check_vary_items(args.vary, overrides)
    args.out = fileio.check_out_dir(args.out)
    arguments.check_scheduler(args.scheduler)
    return None


def _table(args, overrides, out: _Out) -> int:
    code = _check_pool_args(args, overrides)
    if code is not None:
        return code
    if args.duration is not None:
        overrides["duration_s"] = args.duration
    scn = load(args.scenario, overrides)  # validate the base before anything runs
    # Vary the file's own keys, not its resolved form: derived defaults (the hub's
    # channels follow the blades) must follow the varied keys.
    base = read_mapping(args.scenario)
    for k, v in overrides.items():
        apply_override(base, k, v)
    vary = arguments.parse_vary(args.vary)
    n = sweep.grid_size(vary) if vary else 1
    if n > sweep.MAX_POINTS:
        raise ScenarioError([f"--vary: {n:,} configurations, more than {sweep.MAX_POINTS:,}"])
    costs.check_total(n, costs.estimate(scn), force=args.force, what="the table")
    # Streamed: the grid's points are validated one at a time, never held whole here.
    sweep.validate(base, sweep.iter_grid(vary) if vary else iter([{}]), force=args.force, n_points=n,
                   progress=not out.quiet and sys.stderr.isatty(), what="the table")
    out.stage("load")
    df = sweep.sweep(base, vary, scheduler=args.scheduler, workers=args.workers,
                     progress=not out.quiet and sys.stderr.isatty())
    out.stage("sweep")
    out.result(format_delay_table(df.to_dict(orient="records")))
    def write():
        return sweep.write_tables(df, args.out, own=own_configuration(base, list(vary)))

    paths = _write_outputs(args.out, "table", write)
    if isinstance(paths, int):
        return paths
    out.stage("write")
    out.chatter(f"wrote {_wrote(paths)}")
    return 0


def _sweep(args, overrides, out: _Out) -> int:
    if args.max_points is not None and args.max_points < 1:
        raise ScenarioError([f"--max-points = {args.max_points}: must be a whole number >= 1"])
    code = _check_pool_args(args, overrides)
    if code is not None:
        return code
    spec = sweep.load_sweep(args.sweep_file)
    base, points = sweep.prepare(spec, sets=overrides, vary=arguments.parse_vary(args.vary), duration_s=args.duration,
                                 force=args.force)
    # The workers forked now: their start goes on beside the validation (no point runs before it is done).
    pool = sweep.start_pool(base, n_points=len(points), limits=spec["limits"], scheduler=args.scheduler,
                            workers=args.workers)
    try:
        return _sweep_points(args, out, spec, base, points, pool)
    finally:
        if pool is not None:
            pool.shutdown(cancel=True)  # (already shut down when the points ran)


def _sweep_points(args, out: _Out, spec: dict, base: dict, points, pool) -> int:
    """``sweep`` once its points are made and its pool started: validate, run, write."""
    sweep.validate(base, points, force=args.force, progress=not out.quiet and sys.stderr.isatty())
    out.stage("load")
    meta = {"sweep_file": str(args.sweep_file), "seeds": spec["seeds"], "seed": spec["seed"],
            "limits": spec["limits"]}
    box: dict = {}

    def write():
        n, new, paths = sweep.run_sweep_files(base, points, args.out, limits=spec["limits"],
                                              scheduler=args.scheduler, workers=args.workers,
                                              progress=not out.quiet and sys.stderr.isatty(),
                                              max_points=args.max_points, meta=meta, pool=pool,
                                              warn=lambda text: print(f"latency-model: warning: "
                                                                      f"{fileio.shown(text)}", file=sys.stderr))
        box.update(n=n, new=new)
        return [*paths, args.out / "manifest.json", "points/"]

    try:
        paths = _write_outputs(args.out, "sweep", write)
    except KeyboardInterrupt:
        try:
            fileio.record_outputs(args.out, [args.out / n for n in ("manifest.json", "results.csv",
                                                                    "results.parquet")] + ["points/"], "sweep")
        except OSError:
            pass  # interrupted: the points on disk are what matters; a manifest not written only keeps old files
        print(f"latency-model: interrupted; the finished points are kept in {fileio.shown(args.out)}: run the same "
              f"command again to resume", file=sys.stderr)
        return 130
    if isinstance(paths, int):
        return paths
    paths = paths[:-2]
    n, new = box["n"], box["new"]
    out.stage("sweep")
    left = len(points) - n
    out.result(f"sweep           {len(points)} points: {new} run now, {n} done"
               + (f", {left} to go (run again to resume)" if left else ""))
    out.chatter(f"wrote {_wrote(paths)} (and {n} point files in {fileio.shown(args.out / 'points')})")
    return 0


def _closed_loop_scenario(args, overrides, study: str):
    """The resolved scenario of a closed-loop study (``loop``, ``frame-rate``), refused before any run when it
    has no flap model or its law feeds nothing back (no gain destabilises such a loop: no limit to find)."""
    scn = resolve(args.scenario, overrides, args.duration)
    if not scn.flap.enabled:
        raise ScenarioError([f"flap.enabled = false: {study} needs the flap model"])
    c = scn.control
    if not any(v for row in c.tpp_matrix() for v in row):
        keys = ("control.tpp_k_tilt and control.tpp_k_rate" if c.law == "tpp"
                else "control.k_beta = 0 and control.k_beta_dot = 0")
        raise ScenarioError([f"{keys}: the law feeds nothing back, so there is no stability limit to find"])
    return scn


def _loop(args, overrides, out: _Out) -> int:
    """``loop``: the closed-loop study (:mod:`latency_model.studies.loop`)."""

    arguments.check_duration(args.duration, overrides)
    if not (math.isfinite(args.rtol) and 1e-6 <= args.rtol <= 0.2):
        raise ScenarioError([f"--rtol = {args.rtol!r}: must be a number from 1e-6 to 0.2"])
    args.out = fileio.check_out_dir(args.out)
    scn = _closed_loop_scenario(args, overrides, "the loop study")
    costs.check_work(scn, force=args.force)
    costs.check_work(resolve(scn, {"control.enabled": True, "duration_s": scn.control.identify_s}),
                     force=args.force)
    out.stage("load")
    with LoopPngsBeside(args.out) as pngs:  # a child loads matplotlib meanwhile, then draws the figures
        try:
            with _steps(out, "loop"):
                study = loop_study(scn, rtol=args.rtol, inflow=args.inflow, on_limit=pngs.limit_known)
        except ValueError as err:  # e.g. no stability limit, too short a free decay
            return _error([str(err)])
        out.stage("study")
        if args.json:
            out.result(json.dumps(study.as_json(), indent=2))
        else:
            out.result(study.text())
        with _steps(out, "loop"):
            progress.step("writing loop.json and the figures")
            written = _write_outputs(args.out, "loop", lambda: [study.write(args.out)] + pngs(study))
    if isinstance(written, int):
        return written
    out.chatter(f"wrote {_wrote(written)}")
    return 0


def _frame_rate(args, overrides, out: _Out) -> int:
    """``frame-rate``: the host frame-rate study (:mod:`latency_model.studies.frame_rate`)."""

    arguments.check_duration(args.duration, overrides)
    rates = parse_rates(args.rates)
    if not (math.isfinite(args.gain_tol) and 0 < args.gain_tol < 1):
        raise ScenarioError([f"--gain-tol = {args.gain_tol!r}: must be a fraction above 0 and below 1, e.g. 0.05"])
    if not (math.isfinite(args.pm_tol) and 0 < args.pm_tol < 90):
        raise ScenarioError([f"--pm-tol = {args.pm_tol!r}: must be a number of degrees above 0 and below 90, e.g. 2"])
    if args.check_rate is not None and args.check_rate not in rates:
        raise ScenarioError([f"--check-rate = {args.check_rate!r}: must be one of --rates "
                             f"({', '.join(format(r, 'g') for r in rates)})"])
    args.out = fileio.check_out_dir(args.out)
    scn = _closed_loop_scenario(args, overrides, "the frame-rate study")
    if scn.control.actuator.order == 0:
        raise ScenarioError(["control.actuator.order = 0: the frame-rate study needs a servo of order 1 or 2"])
    costs.check_work(scn, force=args.force)
    out.stage("load")
    try:
        study = frame_rate_study(scn, rates_hz=rates, gain_tolerance=args.gain_tol, phase_tolerance_deg=args.pm_tol,
                                 tpp_transform=args.tpp_transform)
        out.stage("study")
        if not args.no_check and check_applies(scn, study):
            rate = args.check_rate or study.lowest_adequate_hz or rates[-1]
            study = study.with_check(des_check(scn, study, rate))
            out.stage("time-domain check")
    except ValueError as err:  # e.g. no stability limit, a latency over one sample interval
        return _error([str(err)])
    out.result(json.dumps(study.as_json(), indent=2) if args.json else study.text())
    written = _write_outputs(args.out, "frame-rate", lambda: study.write(args.out) + [frame_rate_png(study, args.out)])
    if isinstance(written, int):
        return written
    out.chatter(f"wrote {_wrote(written)}")
    return 0


def _faults(args, overrides, out: _Out) -> int:
    """``faults``: the fault table of a scenario's ``[[faults]]`` (:mod:`latency_model.studies.faults`),
    and the delay table of the run with them against the run without them."""
    arguments.check_duration(args.duration, overrides)
    args.out = fileio.check_out_dir(args.out)
    scn = resolve(args.scenario, overrides, args.duration)
    if not scn.faults:
        raise ScenarioError(["faults: the scenario has no [[faults]] entries: nothing to inject (see the README, "
                             "'Failure modes')"])
    if not scn.flap.enabled:
        raise ScenarioError(["flap.enabled = false: the fault table compares the estimate with the flap "
                             "model's truth"])
    costs.check_work(scn, force=args.force)
    out.stage("load")
    baseline = None if args.no_baseline else Baseline(scn)  # beside the faulted run
    try:
        drawer = (Drawer(functools.partial(draw, "png_setup", None), tables=baseline is None)  # matplotlib meanwhile
                  if draw_beside() else None)
        try:
            return _faults_after(args, scn, out, baseline, drawer)
        finally:
            if drawer is not None:
                drawer.close()
    finally:
        if baseline is not None:
            baseline.close()


def _faults_after(args, scn, out: _Out, baseline, drawer) -> int:
    """``faults`` once the baseline and the drawer are started: the faulted run, the tables and figures."""
    with _steps(out, "faults"):
        progress.step(f"the run with {len(scn.faults)} fault(s)"
                      + ("" if baseline is None else ", the baseline (no faults) beside it"))
        result = run_scenario(scn)
    out.stage("faulted run")
    rows = fault_table(result)
    table_rows = []
    if baseline is not None:
        with _steps(out, "faults"):
            progress.step("waiting for the baseline run (no faults)")
            table_rows.append(baseline.row.result())
        out.stage("baseline run")
    table_rows.append(delay_row(result.summary, {"run": "faulted"}))
    if args.json:
        out.result(json.dumps(clean_json([asdict(r) for r in rows]), indent=2))
    else:
        b = result.summary.timing.bytes
        lines = [f"fault table: {scn.name} ({len(rows)} faults, {scn.duration_s:g} s)", format_fault_table(rows)]
        if b:
            lines.append(f"bytes: sent {b.get('sent')}, inserted {b.get('inserted', 0)}, delivered "
                         f"{b.get('delivered')}, rejected {b.get('rejected')}, dropped {b.get('dropped')}, in flight "
                         f"{b.get('in_flight')}: {'balanced' if b.get('balanced') else 'NOT BALANCED'}")
        for r in table_rows:
            tau = r.get("recommended_tau_s")
            lines.append(f"delay ({r['run']}): " + (f"{r.get('recommended_model')} tau = {tau * 1e6:.1f} us"
                                                    if tau is not None else f"no fit ({r.get('error', '')})"))
        out.result("\n".join(lines))
    def tables():
        written = write_fault_table(rows, args.out)
        written.append(write_json(result.summary.as_dict(), args.out / "summary.json"))
        return written

    def write():
        if drawer is None:  # the figures in a forked child while this process writes the tables: the same files
            return write_in_parallel([lambda: fault_pngs(result, args.out)],
                                     lambda: tables() + write_delay_tables(table_rows, args.out))
        # The figures in the drawer (matplotlib loaded there beside the run), the delay tables beside them in
        # the baseline's process (without a baseline, in the drawer after the figures, pandas loaded there
        # beside the run), the fault table and the summary here: the same files.
        tables_beside = baseline.write if baseline is not None else drawer.draw
        jobs = [(drawer.draw(fault_pngs, portable(result), args.out), fault_pngs, (result, args.out)),
                (tables_beside(write_delay_tables, table_rows, args.out), write_delay_tables,
                 (table_rows, args.out))]
        try:
            written = tables()
        finally:
            wait([fut for fut, _, _ in jobs])  # (their files are whole before an error here is raised)
        drawn = []
        for fut, fn, fn_args in jobs:
            try:
                drawn.append(fut.result())
            except Exception:  # noqa: BLE001 -- done again here, where an error is raised as it would be without it
                drawn.append(fn(*fn_args))
        return written + drawn[1] + drawn[0]

    with _steps(out, "faults"):
        progress.step("writing the fault table, summary and figures")
        written = _write_outputs(args.out, "faults", write)
    if isinstance(written, int):
        return written
    out.stage("write")
    out.chatter(f"wrote {_wrote(written)}")
    return 0 if result.summary.timing.bytes.get("balanced", True) else 1  # bytes in no bucket: a failed run


def _export_fmu(args, overrides, out: _Out) -> int:
    """``export-fmu``: the estimator as an FMI 2.0 co-simulation FMU (:mod:`latency_model.fmu`)."""

    arguments.check_duration(args.duration, overrides)
    args.out = fileio.check_out_dir(args.out)
    if args.kind not in KINDS:
        raise ScenarioError([f"--kind = {args.kind!r}: allowed {', '.join(map(repr, KINDS))}"])
    if args.fmi not in (2, 3):
        raise ScenarioError([f"--fmi = {args.fmi!r}: allowed 2 (FMI 2.0), 3 (FMI 3.0)"])
    scn = resolve(args.scenario, overrides, args.duration)
    costs.check_work(scn, force=args.force)
    out.stage("load")
    spec = fmu_spec(scn, kind=args.kind, duration_s=args.duration)
    out.stage("run")
    box: dict = {}

    def write():
        box["fmu"] = write_fmu(spec, args.out, build=not args.no_build, fmi_version=args.fmi)
        return [box["fmu"].path]

    written = _write_outputs(args.out, "export-fmu", write)
    if isinstance(written, int):
        return written
    f = box["fmu"]
    out.stage("write")
    out.result(f"fmu             {fileio.shown(f.path)} (FMI {args.fmi}.0, {spec.kind}, {len(spec.blades)} blade(s), "
               f"{len(spec.inputs)} inputs, {len(spec.outputs)} outputs, {len(spec.parameters)} parameters)")
    out.result(f"binary          {f.build_message}")
    for name in f.listing:
        out.chatter(f"  {name}")
    return 0


def _budget(args, overrides, out: _Out) -> int:
    base = read_mapping(args.scenario)
    for k, v in overrides.items():
        apply_override(base, k, v)
    from_dict(base)  # validate before any search
    if args.blade_boards not in ("fixed", "replicate"):
        raise ScenarioError([f"--blade-boards = {args.blade_boards!r}: allowed 'fixed', 'replicate'"])
    if args.plot is not None:
        args.plot = fileio.check_out_dir(args.plot, "--plot")
    which = args.only or list(LIMITS)
    if "min_baud" in which:
        which.append("min_achievable_baud")
    out.stage("load")
    with _steps(out, "budget"):
        rep = budget(base, which, blade_boards=args.blade_boards)
    out.stage("search")
    if args.json:
        out.result(json.dumps(clean_json(rep.as_json()), indent=2))
    else:
        out.result(format_report(rep))
    if args.plot is not None:
        with _steps(out, "budget"):
            progress.step("the figures' maps and drawing")
            written = _write_outputs(args.plot, "budget",
                                     lambda: budget_pngs(budget_figure_data(base, rep), args.plot), flag="--plot")
        if isinstance(written, int):
            return written
        out.stage("plot")
        out.chatter(f"wrote {_wrote(written)}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
