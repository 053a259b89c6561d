"""The command line's arguments: the parser, and the parsing and checks of every value given on it.

* :func:`parser` builds the ``latency-model`` argument parser (every command and flag; the CLI reference is
  generated from it);
* :func:`parse_sets` and :func:`parse_vary` read ``--set KEY=VALUE`` and ``--vary KEY=V1,V2,...`` (values as
  TOML reads them);
* :func:`check_duration`, :func:`check_workers`, :func:`check_scheduler`, :func:`check_vary_items` check the
  values that are not scenario keys.

Every problem raises :class:`~latency_model.errors.ScenarioError` (one line per problem, naming the flag, the
value and what is allowed; exit status 2 from the CLI).
"""

from __future__ import annotations

import argparse
import math
import socket
import tomllib
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

from latency_model._version import __version__
from latency_model.errors import ScenarioError
from latency_model.scenario import MAX_DEPTH, check_depth, first_non_finite


# -- the parser ------------------------------------------------------------------------------------
def parser() -> argparse.ArgumentParser:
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
    swp.add_argument("sweep_file", type=Path, metavar="SWEEP", help="sweep file (TOML; see the documentation's sweeps guide)")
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

    # -- loop: the closed loop, discrete-event against the equivalent models --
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

    # -- frame-rate: the host frame rate a simulation needs, and its interface's data rate --
    frm = sub.add_parser("frame-rate", parents=[common],
                         help="close the scenario's law with the estimator model run at each host frame rate: "
                              "stable-gain limit, phase margin, estimate error and interface data rate against the "
                              "law on each estimate; writes frame_rate.json, frame_rate.csv and frame_rate.png")
    frm.add_argument("scenario", type=Path, help="scenario TOML file with a [control] section")
    frm.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE")
    frm.add_argument("--duration", type=float, default=None, metavar="SECONDS",
                     help="simulated time of the open-loop run [s] (overrides duration_s)")
    frm.add_argument("--rates", default="50,100,200,400,1000,2000", metavar="HZ,HZ,...",
                     help="host frame rates [Hz] (default 50,100,200,400,1000,2000)")
    frm.add_argument("--out", required=True, metavar="DIR", help="write frame_rate.json, .csv and .png into DIR")
    frm.add_argument("--gain-tol", type=float, default=0.05, metavar="FRACTION",
                     help="adequate: stable-gain limit within this fraction of the law on each estimate's [-] "
                          "(default 0.05)")
    frm.add_argument("--pm-tol", type=float, default=2.0, metavar="DEG",
                     help="adequate: phase margin at the design gain within this many degrees [deg] (default 2)")
    frm.add_argument("--check-rate", type=float, default=None, metavar="HZ",
                     help="the rate of the time-domain check (the discrete-event loop bisected at that frame rate; "
                          "default the lowest adequate rate, or the highest rate)")
    frm.add_argument("--no-check", action="store_true",
                     help="skip the time-domain check (a handful of closed-loop runs)")
    frm.add_argument("--tpp-transform", choices=("estimator", "host"), default="estimator",
                     help="tip-path-plane law: the host reads the estimator's multiblade output ('estimator', "
                          "default) or transforms each blade's held estimate at its own frames ('host', what the "
                          "discrete-event frame mode does; the time-domain check needs it)")
    frm.add_argument("--json", action="store_true", help="print frame_rate.json instead of the table")
    _add_force_flag(frm)

    # -- faults: the scenario's [[faults]], against the same run without them --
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

    # -- export-fmu: the estimator as an FMI 2.0 (or 3.0) co-simulation FMU --
    fmu = sub.add_parser("export-fmu", parents=[common],
                         help="write the estimator as an FMI 2.0 (or 3.0) co-simulation FMU (equivalent model or the "
                              "sampled data system), built with the system C compiler")
    fmu.add_argument("scenario", type=Path, help="scenario TOML file (with the flap model)")
    fmu.add_argument("--out", required=True, metavar="DIR", help="write <scenario>_<kind>.fmu into DIR")
    fmu.add_argument("--kind", default="equivalent", metavar="KIND",
                     help="'equivalent' (the recommended delay model, default) or 'sampled' (the data system: "
                          "hub clock, per-sample latency, observer filter, hold)")
    fmu.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE")
    fmu.add_argument("--duration", type=float, default=None, metavar="SECONDS",
                     help="simulated time of the run the FMU is read from [s] (default: the scenario's for "
                          "'equivalent', 2 s at most for 'sampled')")
    fmu.add_argument("--fmi", type=int, default=2, metavar="VERSION",
                     help="FMI version: 2 (2.0, default) or 3 (3.0, written as <scenario>_<kind>_fmi3.fmu)")
    fmu.add_argument("--no-build", action="store_true", help="write a sources-only FMU (no binary)")
    _add_force_flag(fmu)

    chk = sub.add_parser("check", parents=[common],
                         help="validate a scenario and build its model: one line 'OK: <scenario> (<n> keys, "
                              "<duration> s)', or the problem")
    chk.add_argument("scenario", type=Path)
    chk.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE")
    chk.add_argument("--show", action="store_true",
                     help="also print the resolved scenario, every default filled in (TOML; JSON with --json)")
    chk.add_argument("--json", action="store_true", help="with --show: print the scenario as JSON instead of TOML")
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



# -- --set and --vary --------------------------------------------------------------------------------
def parse_value(text: str) -> Any:
    """A ``--set`` value as TOML would read it (number, bool, string, array), else a string."""
    try:
        value = tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text
    except RecursionError:
        raise ScenarioError([f"{text[:40]!r}...: nested too deeply (allowed: at most {MAX_DEPTH} levels)"]) \
            from None
    check_depth(value, repr(text[:40]))
    return value


def parse_sets(items: list[str]) -> dict[str, Any]:
    """``KEY=VALUE`` strings to a dict of dotted keys.

    A key given twice with different values is an error (neither is silently dropped);
    the same value twice is accepted."""
    out: dict[str, Any] = {}
    for it in items:
        if "=" not in it:
            raise ScenarioError([f"--set {it!r}: expected KEY=VALUE, e.g. uart.baud=230400"])
        k, v = it.split("=", 1)
        k = k.strip()
        if not k:
            raise ScenarioError([f"--set {it!r}: the key is empty; expected KEY=VALUE, e.g. uart.baud=230400"])
        try:
            value = parse_value(v.strip())
        except ScenarioError as err:
            raise ScenarioError([f"--set {k}: {m}" for m in err.messages]) from None
        if k in out and out[k] != value:
            raise ScenarioError([f"--set {k} is given twice ({out[k]!r}, then {value!r}): give each key once"])
        out[k] = value
    return out



def parse_vary(items: list[str]) -> dict[str, list]:
    """``KEY=V1,V2,...`` strings to ``{key: [values]}`` (values read as TOML)."""
    out: dict[str, list] = {}
    for it in items:
        if "=" not in it:
            raise ScenarioError([f"--vary {it!r}: expected KEY=V1,V2,... e.g. uart.baud=230400,256000"])
        k, v = it.split("=", 1)
        vals = [parse_value(x.strip()) for x in _split_top(v)]
        if not vals or any(x == "" for x in vals):
            raise ScenarioError([f"--vary {it!r}: give at least one value"])
        bad = first_non_finite(vals)
        if bad is not None:
            raise ScenarioError([f"--vary {k.strip()}={v}: the value {bad!r} is not a finite number (NaN and "
                                 f"inf are refused)"])
        out[k.strip()] = vals
    return out


def _split_top(text: str) -> list[str]:
    """Split on commas that are not inside brackets (so arrays can be values)."""
    parts, depth, cur = [], 0, ""
    for ch in text:
        if ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        if ch == "," and depth == 0:
            parts.append(cur)
            cur = ""
        else:
            cur += ch
    parts.append(cur)
    return [p for p in parts if p.strip()]



# -- the other values ---------------------------------------------------------------------------------
def _error(msg: str) -> ScenarioError:
    return ScenarioError([msg])


def check_duration(value: float | None, overrides=None, flag: str = "--duration") -> None:
    """A ``--duration`` must be a finite number of seconds > 0 (NaN and inf refused), and
    must not contradict a ``--set duration_s=...`` (one of them would silently lose)."""
    if value is None:
        return
    if not (math.isfinite(value) and value > 0):
        raise _error(f"{flag} = {value!r}: must be a finite number of seconds > 0")
    if overrides and "duration_s" in overrides and overrides["duration_s"] != value:
        raise _error(f"{flag} = {value:g} and --set duration_s={overrides['duration_s']!r} disagree: give one")


#: Most local worker processes ``--workers`` may ask for.
MAX_WORKERS = 256


def check_workers(value: int | None) -> None:
    if value is not None and not 1 <= value <= MAX_WORKERS:
        raise _error(f"--workers = {value}: must be a whole number from 1 to {MAX_WORKERS}")


#: Dask distributed's address schemes (``distributed.comm``); ``host:port`` means tcp.
SCHEDULER_SCHEMES = ("tcp", "tls", "ws", "wss", "inproc", "ucx")


def check_scheduler(address: str | None, *, connect_timeout_s: float = 5.0) -> None:
    """A ``--scheduler`` address must be ``SCHEME://HOST:PORT`` (or ``HOST:PORT``) with a
    scheme Dask knows, and for the TCP-based schemes a scheduler must answer there: a
    closed port is refused in a second, with the reason, instead of a timeout traceback."""
    if address is None:
        return
    text = address.strip()
    allowed = (f"allowed: SCHEME://HOST:PORT with SCHEME one of {', '.join(SCHEDULER_SCHEMES)}, "
               f"e.g. tcp://10.0.0.5:8786")
    try:
        parts = urlsplit(text if "://" in text else f"tcp://{text}")
        port = parts.port
    except ValueError as err:  # an unclosed IPv6 bracket, a port out of range
        raise _error(f"--scheduler = {address!r}: not a scheduler address ({err}; {allowed})") from None
    if parts.scheme not in SCHEDULER_SCHEMES or not parts.hostname or (parts.scheme != "inproc" and port is None):
        raise _error(f"--scheduler = {address!r}: not a scheduler address ({allowed})")
    if parts.scheme in ("tcp", "tls", "ws", "wss"):
        try:
            with socket.create_connection((parts.hostname, port), timeout=connect_timeout_s):
                pass
        except OSError as err:
            reason = err.strerror or str(err) or type(err).__name__
            raise _error(f"--scheduler = {address!r}: cannot connect to a scheduler there ({reason})") from None


def check_vary_items(items: list[str], set_keys=()) -> None:
    """Each ``--vary`` key once, and not also given by ``--set``: a second ``--vary`` of
    the same key would silently replace the first, and a ``--set`` of a varied key would
    silently lose to it."""
    seen: dict[str, str] = {}
    for it in items:
        if "=" not in it:
            continue  # sweep.parse_vary reports it
        k = it.split("=", 1)[0].strip()
        if k in seen:
            vals = ",".join(x.split("=", 1)[1] for x in (seen[k], it))
            raise _error(f"--vary {k} is given twice ({seen[k]!r} and {it!r}): give one --vary per key with "
                         f"all its values, e.g. --vary {k}={vals}")
        if k in set_keys:
            raise _error(f"--vary {k} and --set {k} both set {k}: give it once")
        seen[k] = it

