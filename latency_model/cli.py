"""Command line: ``latency-model run SCENARIO [--set KEY=VALUE]... [--duration S] [--out DIR]``.

Bad input (a scenario that does not validate, a malformed ``--set``) prints one line per
problem naming the key, the value and what is allowed, and exits with status 2. No
traceback.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .scenario import ScenarioError, parse_sets


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="latency-model",
        description="Discrete-event model of a rotor state feedback data system and its estimator delay.")
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")

    run = sub.add_parser("run", help="run one scenario and print its timing summary")
    run.add_argument("scenario", type=Path, help="scenario TOML file (see scenarios/)")
    run.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                     help="override a dotted scenario key, e.g. --set uart.baud=230400 (repeatable)")
    run.add_argument("--duration", type=float, default=None, metavar="SECONDS",
                     help="simulated time [s] (overrides duration_s)")
    run.add_argument("--out", type=Path, default=None, metavar="DIR",
                     help="write summary.json, frames.csv and plots into DIR")
    run.add_argument("--json", action="store_true", help="print the summary as JSON instead of text")

    tab = sub.add_parser("table", help="run a scenario over varied keys and write delay tables")
    tab.add_argument("scenario", type=Path)
    tab.add_argument("--vary", action="append", default=[], metavar="KEY=V1,V2,...",
                     help="a dotted key and its values, e.g. --vary uart.baud=230400,256000 (repeatable: "
                          "every combination runs)")
    tab.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                     help="override a key for every configuration")
    tab.add_argument("--duration", type=float, default=None, metavar="SECONDS")
    tab.add_argument("--out", type=Path, required=True, metavar="DIR",
                     help="write delay_table.csv, .md, .json and .mat into DIR")
    tab.add_argument("--scheduler", default=None, metavar="ADDRESS",
                     help="run on a Dask distributed scheduler (tcp://host:port) instead of a local pool")
    tab.add_argument("--workers", type=int, default=None, help="local process pool size")

    chk = sub.add_parser("check", help="validate a scenario and print it with every default filled in")
    chk.add_argument("scenario", type=Path)
    chk.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE")
    return ap


def _error(lines) -> int:
    for ln in lines:
        print(f"latency-model: error: {ln}", file=sys.stderr)
    return 2


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    from . import runner
    from .results import clean_json, format_summary

    try:
        overrides = parse_sets(args.sets)
        if args.command == "check":
            scn = runner.resolve(args.scenario, overrides)
            print(json.dumps(clean_json(scn.model_dump(mode="json")), indent=2))
            return 0
        if args.command == "table":
            return _table(args, overrides)  # a ScenarioError in any point ends here too
        if args.duration is not None and not args.duration > 0:
            raise ScenarioError([f"--duration = {args.duration!r}: must be > 0 seconds"])
        scn = runner.resolve(args.scenario, overrides, args.duration)
    except ScenarioError as err:
        return _error(err.messages)

    try:
        result = runner.run(scn)
    except ScenarioError as err:  # a combination the model cannot build (e.g. no observer fits)
        return _error(err.messages)
    if args.json:
        print(json.dumps(clean_json({k: v for k, v in result.summary.items() if k != "scenario"}), indent=2))
    else:
        print(format_summary(result.summary))
    if args.out is not None:
        try:
            written = result.write(args.out)
        except OSError as err:
            return _error([f"--out {args.out}: cannot write ({err.strerror})"])
        print(f"wrote {', '.join(str(p) for p in written)}")
    return 0


def _table(args, overrides) -> int:
    from . import sweep
    from .results import format_delay_table
    from .scenario import apply_override, load, read_mapping

    if args.duration is not None and not args.duration > 0:
        raise ScenarioError([f"--duration = {args.duration!r}: must be > 0 seconds"])
    if args.duration is not None:
        overrides["duration_s"] = args.duration
    load(args.scenario, overrides)  # validate the base before anything runs
    # Vary the file's own keys, not its resolved form: derived defaults (the hub's
    # channels follow the blades) must follow the varied keys.
    base = read_mapping(args.scenario)
    for k, v in overrides.items():
        apply_override(base, k, v)
    vary = sweep.parse_vary(args.vary)
    df = sweep.sweep(base, vary, scheduler=args.scheduler, workers=args.workers, progress=sys.stderr.isatty())
    print(format_delay_table(df.to_dict(orient="records")))
    try:
        paths = sweep.write_tables(df, args.out)
    except OSError as err:
        return _error([f"--out {args.out}: cannot write ({err.strerror})"])
    print(f"wrote {', '.join(str(p) for p in paths)}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
