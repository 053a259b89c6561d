"""Command line: ``latency-model [-q|-v] COMMAND ...`` (``run``, ``table``, ``sweep``, ``budget``, ``loop``,
``faults``, ``check``).

Bad input (a scenario that does not validate, a malformed ``--set``) prints one line per
problem naming the key, the value and what is allowed, and exits with status 2. No
traceback.

``-q``/``--quiet`` keeps only errors and the result itself (the summary, the table, the
resolved scenario): no "wrote ..." lines, no progress bar. ``-v``/``--verbose`` adds the
wall time of each stage on stderr. Both go before or after the command.

This module imports only the standard library at module level: ``--help`` and
``--version`` answer without loading the model (pydantic, SimPy, NumPy, SciPy, pandas),
which each command loads when it runs.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from latency_model._version import __version__

#: The ``run`` progress bar appears only once the simulation has taken this long [s of
#: wall time], so short runs print nothing extra (tqdm's ``delay``).
PROGRESS_DELAY_S = 2.0


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="latency-model",
        description="Discrete-event model of a rotor state feedback data system and its estimator delay.")
    ap.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    _add_output_flags(ap, "")
    # The same flags after the command: dest names of their own, so an absent flag there
    # does not reset one given before the command (main() merges the two).
    common = argparse.ArgumentParser(add_help=False)
    _add_output_flags(common, "sub_")
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")

    run = sub.add_parser("run", parents=[common], help="run one scenario and print its timing summary")
    run.add_argument("scenario", type=Path, help="scenario TOML file (see scenarios/)")
    run.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                     help="override a dotted scenario key, e.g. --set uart.baud=230400 (repeatable)")
    run.add_argument("--duration", type=float, default=None, metavar="SECONDS",
                     help="simulated time [s] (overrides duration_s)")
    run.add_argument("--out", default=None, metavar="DIR",
                     help="write summary.json, frames.csv and plots into DIR")
    _add_force_flag(run)
    run.add_argument("--json", action="store_true", help="print the summary as JSON instead of text")

    tab = sub.add_parser("table", parents=[common],
                         help="run a scenario over varied keys and write delay tables")
    tab.add_argument("scenario", type=Path)
    tab.add_argument("--vary", action="append", default=[], metavar="KEY=V1,V2,...",
                     help="a dotted key and its values, e.g. --vary uart.baud=230400,256000 (repeatable: "
                          "every combination runs)")
    tab.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                     help="override a key for every configuration")
    tab.add_argument("--duration", type=float, default=None, metavar="SECONDS")
    tab.add_argument("--out", required=True, metavar="DIR",
                     help="write delay_table.csv, .md, .json and .mat into DIR")
    _add_force_flag(tab)
    tab.add_argument("--scheduler", default=None, metavar="ADDRESS",
                     help="run on a Dask distributed scheduler (tcp://host:port) instead of a local pool "
                          "(needs pip install 'latency_model[dask]')")
    tab.add_argument("--workers", type=int, default=None, help="local process pool size")

    swp = sub.add_parser("sweep", parents=[common],
                         help="run a sweep file's points (grids, zipped lists, random or Latin-hypercube samples) "
                              "into results.csv and results.parquet; resumes an interrupted sweep")
    swp.add_argument("sweep_file", type=Path, metavar="SWEEP", help="sweep file (TOML; see README, 'Sweeps')")
    swp.add_argument("--out", required=True, metavar="DIR",
                     help="write manifest.json, points/, results.csv and results.parquet into DIR (run again with "
                          "the same DIR to resume)")
    swp.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                     help="override a key for every point")
    swp.add_argument("--vary", action="append", default=[], metavar="KEY=V1,V2,...",
                     help="one more grid key (combined with the file's points)")
    swp.add_argument("--duration", type=float, default=None, metavar="SECONDS")
    swp.add_argument("--scheduler", default=None, metavar="ADDRESS",
                     help="run on a Dask distributed scheduler (tcp://host:port) instead of a local pool")
    swp.add_argument("--workers", type=int, default=None, help="local process pool size (default: the CPUs)")
    swp.add_argument("--max-points", type=int, default=None, metavar="N",
                     help="stop after N new points (run again to go on)")
    _add_force_flag(swp)

    bud = sub.add_parser("budget", parents=[common],
                         help="find the limits: minimum baud, samples/rev, rpm and blades, and what binds")
    bud.add_argument("scenario", type=Path)
    bud.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE")
    bud.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    bud.add_argument("--plot", default=None, metavar="DIR",
                     help="write the budget figures into DIR: feasibility.png (baud x samples/rev, hub slack), "
                          "slack_vs_blades.png, latency_vs_baud.png")
    for flag, name in (("--min-baud", "min_baud"), ("--max-spr", "max_samples_per_rev"),
                       ("--max-rpm", "max_rpm"), ("--max-blades", "max_blades")):
        bud.add_argument(flag, dest="only", action="append_const", const=name,
                         help=f"compute {name} (repeatable; default all)")
    bud.add_argument("--blade-boards", default="fixed", metavar="RULE",
                     help="more blades: 'fixed' boards (hub channels grow) or 'replicate' blade 1's boards")

    # -- loop (issue 8): the closed loop, discrete-event against the equivalent models --
    lop = sub.add_parser("loop", parents=[common],
                         help="close the rotor-state-feedback loop: discrete-event stability limit, damping and "
                              "margins against each equivalent model; writes loop.json")
    lop.add_argument("scenario", type=Path, help="scenario TOML file with a [control] section")
    lop.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE")
    lop.add_argument("--duration", type=float, default=None, metavar="SECONDS",
                     help="simulated time of the open-loop delay-fit run [s] (overrides duration_s)")
    lop.add_argument("--out", required=True, metavar="DIR", help="write loop.json into DIR")
    lop.add_argument("--rtol", type=float, default=0.005,
                     help="relative width of the bisection bracket on the loop gain [-] (default 0.005)")
    lop.add_argument("--json", action="store_true", help="print loop.json instead of text")
    lop.add_argument("--inflow", action="store_true",
                     help="also report the tip-path-plane loop's figures with Pitt-Peters dynamic inflow on and "
                          "off (linear models; loop.json key 'inflow')")
    _add_force_flag(lop)

    # -- faults (issue 7): the scenario's [[faults]], against the same run without them --
    flt = sub.add_parser("faults", parents=[common],
                         help="run a scenario's [[faults]] and the same scenario without them; write the fault "
                              "table (detection, frames lost, estimate error flagged and not, recovery)")
    flt.add_argument("scenario", type=Path, help="scenario TOML file with a [[faults]] list")
    flt.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE")
    flt.add_argument("--duration", type=float, default=None, metavar="SECONDS",
                     help="simulated time [s] (overrides duration_s)")
    flt.add_argument("--out", required=True, metavar="DIR",
                     help="write fault_table.{csv,md}, delay_table.{csv,md,json,mat} (baseline and faulted) and "
                          "summary.json (the faulted run) into DIR")
    flt.add_argument("--no-baseline", action="store_true",
                     help="skip the run without faults (the delay table then has the faulted row only)")
    flt.add_argument("--json", action="store_true", help="print the fault table as JSON instead of text")
    _add_force_flag(flt)

    chk = sub.add_parser("check", parents=[common],
                         help="validate a scenario and print it with every default filled in")
    chk.add_argument("scenario", type=Path)
    chk.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE")
    _add_force_flag(chk)
    return ap


def _add_force_flag(p: argparse.ArgumentParser) -> None:
    p.add_argument("--force", action="store_true",
                   help="run even when the estimated work is beyond the bound (4 GB of memory, 1e8 events; "
                        "see latency_model.guard)")


def _add_output_flags(ap: argparse.ArgumentParser, prefix: str) -> None:
    ap.add_argument("-q", "--quiet", dest=prefix + "quiet", action="store_true",
                    help="print only errors and the result (no 'wrote ...' lines, no progress bar)")
    ap.add_argument("-v", "--verbose", dest=prefix + "verbose", action="count", default=0,
                    help="also print the wall time of each stage on stderr")


class _Out:
    """Where the CLI's lines go: results to stdout always, chatter to stdout unless quiet,
    detail (stage wall times) to stderr when verbose."""

    def __init__(self, quiet: bool, verbose: int):
        self.quiet, self.verbose = quiet, verbose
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


def _error(lines) -> int:
    for ln in lines:
        print(f"latency-model: error: {ln}", file=sys.stderr)
    return 2


def _quiet_on_broken_pipe(fn):
    """When the reader of stdout goes away (``latency-model run --json | head``), stop
    quietly with status 141 (128 + SIGPIPE, as a shell reports cat's), no traceback and
    no "Exception ignored" at exit."""
    import functools

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            rc = fn(*args, **kwargs)
            sys.stdout.flush()
            return rc
        except BrokenPipeError:
            import os

            try:
                os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            except (OSError, ValueError):
                pass
            return 141

    return wrapper


@_quiet_on_broken_pipe
def main(argv: list[str] | None = None) -> int:
    ap = _parser()
    args = ap.parse_args(argv)
    quiet = args.quiet or args.sub_quiet
    verbose = args.verbose + args.sub_verbose
    if quiet and verbose:
        ap.error("-q/--quiet and -v/--verbose cannot be combined")
    out = _Out(quiet, verbose)
    t0 = time.perf_counter()
    from latency_model import guard, runner
    from latency_model.results import clean_json
    from latency_model.scenario import ScenarioError, parse_sets

    out.stage("import", time.perf_counter() - t0)
    try:
        overrides = parse_sets(args.sets)
        if args.command == "check":
            import json

            scn = runner.resolve(args.scenario, overrides)
            guard.check_work(scn, force=args.force)  # check says OK only if run would start
            runner.Model(scn)  # and only if the model builds
            out.stage("load")
            out.result(json.dumps(clean_json(scn.model_dump(mode="json")), indent=2))
            return 0
        if args.command == "table":
            return _table(args, overrides, out)  # a ScenarioError in any point ends here too
        if args.command == "sweep":
            return _sweep(args, overrides, out)
        if args.command == "budget":
            return _budget(args, overrides, out)
        if args.command == "loop":
            return _loop(args, overrides, out)
        if args.command == "faults":
            return _faults(args, overrides, out)
        guard.check_duration(args.duration, overrides)
        scn = runner.resolve(args.scenario, overrides, args.duration)
        guard.check_work(scn, force=args.force)
        args.out = guard.check_out_dir(args.out)
        out.stage("load")
    except ScenarioError as err:
        return _error(err.messages)
    return _run(args, scn, out)


def _run(args, scn, out: _Out) -> int:
    from latency_model import runner
    from latency_model.results import clean_json, format_summary
    from latency_model.scenario import ScenarioError

    bar = not out.quiet and sys.stderr.isatty()
    hook = _SimProgress(bar) if (bar or out.verbose) and _accepts_progress(runner.run) else None
    t_start = time.perf_counter()
    try:
        result = runner.run(scn) if hook is None else runner.run(scn, progress=hook)
    except ScenarioError as err:  # a combination the model cannot build (e.g. no observer fits)
        return _error(err.messages)
    finally:
        if hook is not None:
            hook.close()
    t_end = time.perf_counter()
    if hook is not None and hook.first is not None:
        # Split by the first and last progress reports: build is before the simulation's
        # first report, analyse after its last.
        out.stage("build", hook.first - t_start)
        out.stage("simulate", hook.last - hook.first)
        out.stage("analyse", t_end - hook.last)
    else:
        out.stage("run", t_end - t_start)  # build + simulate + analyse
    if args.json:
        import json

        out.result(json.dumps(clean_json({k: v for k, v in result.summary.items() if k != "scenario"}),
                              indent=2))
    else:
        out.result(format_summary(result.summary))
    if args.out is not None:
        out.restart()
        try:
            written = result.write(args.out)
        except OSError as err:
            return _error([f"--out {args.out}: cannot write ({err.strerror})"])
        out.stage("write")
        out.chatter(f"wrote {', '.join(str(p) for p in written)}")
    return 0


def _accepts_progress(fn) -> bool:
    """Whether ``runner.run`` takes ``progress=`` (``progress(t_now_s, t_end_s)``)."""
    import inspect

    try:
        return "progress" in inspect.signature(fn).parameters
    except (TypeError, ValueError):
        return False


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
            from tqdm import tqdm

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
    from latency_model import guard
    from latency_model.studies import sweep

    if args.scheduler:
        from importlib.util import find_spec

        if find_spec("distributed") is None:
            return _error([f"--scheduler needs Dask distributed, which is not installed: {sweep.DASK_HINT}"])
    guard.check_duration(args.duration, overrides)
    guard.check_workers(args.workers)
    guard.check_vary_items(args.vary, overrides)
    args.out = guard.check_out_dir(args.out)
    guard.check_scheduler(args.scheduler)
    return None


def _table(args, overrides, out: _Out) -> int:
    from latency_model import guard
    from latency_model.studies import sweep
    from latency_model.results import format_delay_table
    from latency_model.scenario import apply_override, from_dict, load, read_mapping

    code = _check_pool_args(args, overrides)
    if code is not None:
        return code
    if args.duration is not None:
        overrides["duration_s"] = args.duration
    load(args.scenario, overrides)  # validate the base before anything runs
    # Vary the file's own keys, not its resolved form: derived defaults (the hub's
    # channels follow the blades) must follow the varied keys.
    base = read_mapping(args.scenario)
    for k, v in overrides.items():
        apply_override(base, k, v)
    vary = sweep.parse_vary(args.vary)
    for point in sweep.grid(vary) if vary else [{}]:
        guard.check_work(from_dict(base, point), force=args.force)
    out.stage("load")
    df = sweep.sweep(base, vary, scheduler=args.scheduler, workers=args.workers,
                     progress=not out.quiet and sys.stderr.isatty())
    out.stage("sweep")
    out.result(format_delay_table(df.to_dict(orient="records")))
    try:
        paths = sweep.write_tables(df, args.out)
    except OSError as err:
        return _error([f"--out {args.out}: cannot write ({err.strerror})"])
    out.stage("write")
    out.chatter(f"wrote {', '.join(str(p) for p in paths)}")
    return 0


def _sweep(args, overrides, out: _Out) -> int:
    from latency_model.studies import sweep
    from latency_model.scenario import ScenarioError

    if args.max_points is not None and args.max_points < 1:
        raise ScenarioError([f"--max-points = {args.max_points}: must be a whole number >= 1"])
    code = _check_pool_args(args, overrides)
    if code is not None:
        return code
    spec = sweep.load_sweep(args.sweep_file)
    base, points = sweep.prepare(spec, sets=overrides, vary=sweep.parse_vary(args.vary), duration_s=args.duration)
    sweep.validate(base, points, force=args.force)
    out.stage("load")
    meta = {"sweep_file": str(args.sweep_file), "seeds": spec["seeds"], "seed": spec["seed"],
            "limits": spec["limits"]}
    try:
        df, new, paths = sweep.run_sweep(base, points, args.out, limits=spec["limits"], scheduler=args.scheduler,
                                         workers=args.workers, progress=not out.quiet and sys.stderr.isatty(),
                                         max_points=args.max_points, meta=meta)
    except KeyboardInterrupt:
        print(f"latency-model: interrupted; the finished points are kept in {args.out}: run the same command "
              f"again to resume", file=sys.stderr)
        return 130
    except OSError as err:
        return _error([f"--out {args.out}: cannot write ({err.strerror})"])
    out.stage("sweep")
    left = len(points) - len(df)
    out.result(f"sweep           {len(points)} points: {new} run now, {len(df)} done"
               + (f", {left} to go (run again to resume)" if left else ""))
    out.chatter(f"wrote {', '.join(str(p) for p in paths)} (and {len(df)} point files in {args.out / 'points'})")
    return 0


def _loop(args, overrides, out: _Out) -> int:
    """``loop``: the closed-loop study (:mod:`latency_model.studies.loop`)."""
    import json
    import math

    from latency_model import guard, runner
    from latency_model.studies.loop import loop_study
    from latency_model.scenario import ScenarioError

    guard.check_duration(args.duration, overrides)
    if not (math.isfinite(args.rtol) and 1e-6 <= args.rtol <= 0.2):
        raise ScenarioError([f"--rtol = {args.rtol!r}: must be a number from 1e-6 to 0.2"])
    args.out = guard.check_out_dir(args.out)
    scn = runner.resolve(args.scenario, overrides, args.duration)
    if not scn.flap.enabled:
        raise ScenarioError(["flap.enabled = false: the loop study needs the flap model"])
    guard.check_work(scn, force=args.force)
    guard.check_work(runner.resolve(scn, {"control.enabled": True, "duration_s": scn.control.identify_s}),
                     force=args.force)
    out.stage("load")
    try:
        study = loop_study(scn, rtol=args.rtol, inflow=args.inflow)
    except ValueError as err:  # e.g. no stability limit, too short a free decay
        return _error([str(err)])
    out.stage("study")
    if args.json:
        out.result(json.dumps(study.as_json(), indent=2))
    else:
        out.result(study.text())
    try:
        written = [study.write(args.out)] + study.write_figures(args.out)
    except OSError as err:
        return _error([f"--out {args.out}: cannot write ({err.strerror})"])
    out.chatter(f"wrote {', '.join(str(p) for p in written)}")
    return 0


def _faults(args, overrides, out: _Out) -> int:
    """``faults``: the fault table of a scenario's ``[[faults]]`` (:mod:`latency_model.studies.faults`),
    and the delay table of the run with them against the run without them."""
    import json
    from dataclasses import asdict

    import pandas as pd

    from latency_model import guard, runner
    from latency_model.studies.faults import fault_table, format_fault_table, write_fault_table
    from latency_model.results import clean_json, delay_row
    from latency_model.results.files import write_json
    from latency_model.scenario import ScenarioError

    guard.check_duration(args.duration, overrides)
    args.out = guard.check_out_dir(args.out)
    scn = runner.resolve(args.scenario, overrides, args.duration)
    if not scn.faults:
        raise ScenarioError(["faults: the scenario has no [[faults]] entries: nothing to inject (see the README, "
                             "'Failure modes')"])
    if not scn.flap.enabled:
        raise ScenarioError(["flap.enabled = false: the fault table compares the estimate with the flap "
                             "model's truth"])
    guard.check_work(scn, force=args.force)
    out.stage("load")
    result = runner.run(scn)
    out.stage("faulted run")
    rows = fault_table(result)
    table_rows = []
    if not args.no_baseline:
        base = runner.run(runner.resolve(scn, {"faults": []}))
        out.stage("baseline run")
        table_rows.append(delay_row(base.summary, {"run": "baseline"}))
    table_rows.append(delay_row(result.summary, {"run": "faulted"}))
    if args.json:
        out.result(json.dumps(clean_json([asdict(r) for r in rows]), indent=2))
    else:
        b = result.summary.get("bytes") or {}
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
    try:
        written = write_fault_table(rows, args.out)
        written.append(write_json(result.summary, args.out / "summary.json"))
        from latency_model.studies.sweep import write_tables

        written.extend(write_tables(pd.DataFrame(table_rows), args.out))
        from latency_model.plots.faults import fault_pngs

        written.extend(fault_pngs(result, args.out))
    except OSError as err:
        return _error([f"--out {args.out}: cannot write ({err.strerror})"])
    out.stage("write")
    out.chatter(f"wrote {', '.join(str(p) for p in written)}")
    return 0


def _budget(args, overrides, out: _Out) -> int:
    import json

    from latency_model.studies.budget.search import LIMITS, budget, format_report
    from latency_model.results import clean_json
    from latency_model.scenario import ScenarioError, apply_override, from_dict, read_mapping

    base = read_mapping(args.scenario)
    for k, v in overrides.items():
        apply_override(base, k, v)
    from_dict(base)  # validate before any search
    if args.blade_boards not in ("fixed", "replicate"):
        raise ScenarioError([f"--blade-boards = {args.blade_boards!r}: allowed 'fixed', 'replicate'"])
    if args.plot is not None:
        from latency_model import guard

        args.plot = guard.check_out_dir(args.plot, "--plot")
    which = args.only or list(LIMITS)
    if "min_baud" in which:
        which.append("min_achievable_baud")
    out.stage("load")
    rep = budget(base, which, blade_boards=args.blade_boards)
    out.stage("search")
    if args.json:
        out.result(json.dumps(clean_json(rep.as_json()), indent=2))
    else:
        out.result(format_report(rep))
    if args.plot is not None:
        from latency_model.plots.budget import budget_pngs

        try:
            written = budget_pngs(base, rep, args.plot)
        except OSError as err:
            return _error([f"--plot {args.plot}: cannot write ({err.strerror})"])
        out.stage("plot")
        out.chatter(f"wrote {', '.join(str(p) for p in written)}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
