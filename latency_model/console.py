"""The ``latency-model`` program: its entry point (:func:`main`), the ``run`` and ``check`` commands, and what
every command shares (where its lines go, the progress bars, the one-line errors and warnings, the output
manifest).

The other commands (``table``, ``sweep``, ``budget``, ``loop``, ``frame-rate``, ``faults``, ``export-fmu``) are
:mod:`latency_model.cli`, imported by name from :data:`COMMANDS` only when one of them is given: ``run``, the
command a user waits for most, does not load the studies, the FMU writer, the sweep's process pool and their
figures (a twentieth of a second of CPU at its start, measured). The command line itself (every command and flag) is
:mod:`latency_model.arguments`; the module docstring of :mod:`latency_model.cli` describes it.
"""

from __future__ import annotations

import functools
import gc
import importlib
import json
import os
import sys
import time
import warnings
from contextlib import contextmanager

from threadpoolctl import threadpool_limits
from tqdm import tqdm

from latency_model import arguments, costs, fileio, progress
from latency_model.errors import ScenarioError
from latency_model.plots.run_files import start_figure_worker, write_run
from latency_model.results import clean_json, format_summary
from latency_model.results.run import run as run_scenario
from latency_model.runner import Model
from latency_model.scenario import resolve

#: The commands of :data:`COMMANDS_MODULE`: the command's name -> its function there, called as
#: ``function(args, overrides, out)`` (returns the exit status; a ScenarioError is one line per problem).
COMMANDS = {"table": "_table", "sweep": "_sweep", "budget": "_budget", "loop": "_loop",
            "frame-rate": "_frame_rate", "faults": "_faults", "export-fmu": "_export_fmu"}
#: The module of the commands other than ``run`` and ``check``, imported when one of them runs.
COMMANDS_MODULE = "latency_model.cli"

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
        if args.command in COMMANDS:  # a ScenarioError in any point of these ends here too
            command = getattr(importlib.import_module(COMMANDS_MODULE), COMMANDS[args.command])
            return command(args, overrides, out)
        arguments.check_duration(args.duration, overrides)
        scn = resolve(args.scenario, overrides, args.duration)
        costs.check_work(scn, force=args.force)
        args.out = fileio.check_out_dir(args.out)
        out.stage("load")
    except ScenarioError as err:
        return _error(err.messages)
    return _run(args, scn, out)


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


def _run(args, scn, out: _Out) -> int:
    # With --out, a process forked now loads matplotlib on the other CPU while the run computes, then draws.
    worker = start_figure_worker() if args.out is not None else None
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
