"""Run a thousand and more hostile inputs through every subcommand and count the outcomes.

    python scripts/hostile_inputs.py [--workers 2] [--timeout 60] [--quick] [--show CLASS]

Each input is a command line of ``latency-model`` (``run``, ``table``, ``sweep``, ``budget``, ``loop``,
``faults``, ``check``) with a hostile part: every numeric scenario key set to NaN, ±inf, -1, 0, 1e-300,
±1e300; garbage files (not UTF-8, nested 5,000 deep, a FIFO, a directory, ``/dev/zero``, a huge file);
malformed ``--set``, ``--vary`` and ``--scheduler``; ``--out`` paths too long, under a file, where a file
is a directory; sweep files with NaN, a 10⁹-point grid, too much total work; tampered sweep stores on
resume; control characters in names; hostile ``[[faults]]`` lists.

The inputs run in worker subprocesses (``--workers`` of them, in parallel), each importing the package
once and calling ``latency_model.cli.main`` per input with its output captured and an alarm of
``--timeout`` seconds. Outcomes:

* **clean error**: exit status 2 and every line on stderr a ``latency-model:`` line;
* **correct run**: exit status 0 for an input that is valid (an accepted numeric value whose run then
  gives a finite summary with no warning);
* **traceback**: an exception out of ``main`` (or stderr that is not the tool's own lines);
* **hang**: the alarm went off;
* **wrongly accepted**: exit status 0 for an input that must be refused (NaN, inf, 1e300, a control
  character, a tampered point read back), or a run that printed a raw control character.

Prints the counts per class and per subcommand; exits 1 if any of the last three is not zero.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "scenarios" / "paper_2011.toml"
FAULTS = ROOT / "scenarios" / "faults_slipring_ber.toml"
RSF = ROOT / "scenarios" / "paper_2011_rsf.toml"
#: The hostile numbers every numeric key is given (TOML spellings).
NUMBERS = ("nan", "inf", "-inf", "-1", "0", "1e-300", "1e300", "-1e300")
#: The numbers no key may accept.
NEVER = {"nan", "inf", "-inf", "1e300", "-1e300"}
OUTCOMES = ("clean error", "correct run", "traceback", "hang", "wrongly accepted")


# -- the inputs ------------------------------------------------------------------------------
def numeric_keys() -> list[str]:
    """Every dotted numeric key of the scenario schema (int or float), boards through ``boards.1``."""
    import typing

    from pydantic import BaseModel

    from latency_model.scenario import Scenario

    def numeric(ann) -> bool:
        if ann in (int, float):
            return True
        return any(numeric(a) for a in typing.get_args(ann) if a is not type(None)) and \
            typing.get_origin(ann) is not list

    def models(ann):
        if isinstance(ann, type) and issubclass(ann, BaseModel):
            return [ann]
        return [m for a in typing.get_args(ann) for m in models(a)]

    out = []

    def walk(model, prefix):
        for name, f in model.model_fields.items():
            key = prefix + name
            if name == "boards":
                for sub in models(f.annotation):
                    walk(sub, "boards.1.")
                continue
            if typing.get_origin(f.annotation) is list or name in ("faults", "test_input") or \
                    prefix.startswith("inputs."):
                continue
            subs = models(f.annotation)
            if subs:
                for sub in subs:
                    walk(sub, key + ".")
            elif numeric(f.annotation):
                out.append(key)

    walk(Scenario, "")
    return sorted(set(out))


def cases(tmp: Path, quick: bool) -> list[dict]:
    """The hostile inputs: ``{"id", "command", "argv", "expect"}`` with ``expect`` ``"error"`` (must be
    refused) or ``"either"`` (refused cleanly, or accepted and then run correctly)."""
    out: list[dict] = []

    def add(command, argv, expect="error", follow=None, cid=None):
        argv = [str(a) for a in argv]
        out.append({"id": cid or " ".join(argv)[:160], "command": command, "argv": argv,
                    "expect": expect, "follow": [str(a) for a in follow] if follow else None})

    keys = numeric_keys()
    for k in keys[: 12 if quick else None]:
        for v in NUMBERS:
            follow = ["run", str(PAPER), "--set", f"{k}={v}", "--duration", "0.2", "--json",
                      "--set", "flap.enabled=false"] if v not in NEVER else None
            add("check", ["check", PAPER, "--set", f"{k}={v}"], "error" if v in NEVER else "either", follow)
    # Signals and faults: numbers inside tables.
    sig = ('{{kind="chirp", amplitude={a}, f0_hz={f}, f1_hz=5.0, duration_s={d}}}')
    for a, f, d in [("1.0", "1e-300", "1.0"), ("1.0", "1.0", "1e-300"), ("nan", "1.0", "1.0"), ("1e300", "1.0", "1.0"),
                    ("1.0", "inf", "1.0"), ("1.0", "1.0", "-1")]:
        add("check", ["check", PAPER, "--set", "inputs.collective=" + sig.format(a=a, f=f, d=d)],
            "error" if {a, f, d} & NEVER or d == "-1" else "either")
    fault_kinds = {
        "rpm_ramp": 'target="rotor", value={v}, duration_s={d}', "rpm_step": 'target="rotor", value={v}',
        "link_ber": 'target="slipring", rate={v}', "link_drop": 'target="slipring", rate={v}',
        "board_reset": 'target="outboard", duration_s={d}', "rev_spurious": 'target="rev", rate={v}',
        "rev_doubled": 'target="rev", delay_s={d}', "host_overload": 'target="host", value={v}',
        "sensor_bias": 'target="outboard", value={v}', "baud_mismatch": 'target="slipring", value={v}',
        "board_late": 'target="outboard", delay_s={d}', "rev_jitter": 'target="rev", value={v}'}
    for kind, body in fault_kinds.items():
        for v, d in [("nan", "0.1"), ("1e300", "0.1"), ("0.5", "1e-300"), ("1e-300", "0.1"), ("-1", "0.1"),
                     ("0.5", "inf")]:
            f = f'[{{kind="{kind}", start_s=0.05, {body.format(v=v, d=d)}}}]'
            used = {x for x, slot in ((v, "{v}"), (d, "{d}")) if slot in body}
            # A window or a ramp of 1e-300 s has no length; a delay of 1e-300 s is a delay of 0.
            window = kind in ("rpm_ramp", "board_reset", "rev_doubled")
            never = bool(used & NEVER) or (d == "1e-300" and window) or ("-1" in used and kind not in (
                "sensor_bias", "baud_mismatch"))
            add("check", ["check", PAPER, "--set", f"faults={f}", "--set", "duration_s=0.5"],
                "error" if never else "either",
                None if never else ["run", PAPER, "--set", f"faults={f}", "--duration", "0.3", "--json"])
    for f in ['"x"', "[1]", '[{kind="nope", target="rev", start_s=0.0}]', '[{target="rev", start_s=0.0}]',
              '[{kind="board_dead", target="nobody", start_s=0.0}]', '[{kind="board_dead", target="outboard", '
              'start_s=99.0}]', '[{kind="board_dead", target="outboard", start_s=0.0, extra=1}]']:
        add("check", ["check", PAPER, "--set", f"faults={f}"])
    # Whole-number choices refuse floats; booleans are not numbers.
    for k, v in [("uart.stop_bits", "2.0"), ("rotor.blades", "3.0"), ("clock.timer_prescale", "256.0"),
                 ("packets.sample_bytes", "2.0"), ("boards.1.axes", "3.0"), ("control.actuator.order", "2.0"),
                 ("clock.timer_bits", "16.0"), ("links.slipring.stop_bits", "1.0"), ("uart.stop_bits", "true"),
                 ("timing.ideal", "1"), ("rotor.blades", "true"), ("clock.samples_per_rev", '"64"')]:
        add("check", ["check", PAPER, "--set", f"{k}={v}"])
    # Names: control characters, escapes, forged lines.
    for name in ['"a\\u0000b"', '"x\\nlatency-model: error: forged"', '"\\u001b[31mred"', '"tab\\there"',
                 '"bell\\u0007"', '"del\\u007f"', '"' + "n" * 300 + '"']:
        for key in ("name", "boards.0.name", "hub.ports"):
            value = name if key != "hub.ports" else f"[{{name={name}}}]"
            add("check", ["check", PAPER, "--set", f"{key}={value}"])
            add("run", ["run", PAPER, "--set", f"{key}={value}", "--duration", "0.1"])
    # Durations.
    for d in ["1e-320", "0.0009", "0.003", "nan", "-1", "0", "inf", "1e300", "1e5"]:
        for cmd in ("run", "faults", "loop"):
            extra = ["--out", tmp / f"o_{cmd}"] if cmd != "run" else []
            add(cmd, [cmd, FAULTS if cmd == "faults" else RSF if cmd == "loop" else PAPER, "--duration", d, *extra])
    # Files.
    files = tmp / "files"
    files.mkdir()
    (files / "latin1.toml").write_bytes(b"name = '\xe9'\n")
    (files / "deep.toml").write_text("a = " + "[" * 5000 + "]" * 5000 + "\n")
    (files / "deep_tables.toml").write_text("x = " + "{a = " * 3000 + "1" + "}" * 3000 + "\n")
    (files / "huge.toml").write_bytes(b"#" * (2 << 20))
    (files / "binary.toml").write_bytes(bytes(range(256)))
    (files / "notoml.toml").write_text("this is = = not toml\n")
    (files / "list.toml").write_text("[[x]]\n")
    (files / "unknown.toml").write_text("nosuchkey = 1\n[rotor]\nrpmm = 300.0\n")
    (files / "dir.toml").mkdir()
    if hasattr(os, "mkfifo"):
        os.mkfifo(files / "fifo.toml")
    garbage = sorted(files.iterdir()) + [Path("/dev/zero"), files / "missing.toml"]
    # An empty file is a valid scenario (every default): checked and run, not studied.
    (files / "empty.toml").write_text("")
    add("check", ["check", files / "empty.toml"], "either")
    add("run", ["run", files / "empty.toml", "--duration", "0.2", "--set", "flap.enabled=false"], "either")
    for g in garbage:
        for cmd in ("check", "run", "budget", "table", "loop", "faults"):
            extra = ["--out", tmp / "o_garbage"] if cmd in ("table", "loop", "faults") else []
            add(cmd, [cmd, g, *extra])
        add("sweep", ["sweep", g, "--out", tmp / "o_garbage_sweep"])
    # --set and --vary syntax.
    for s in ["x", "=1", "rotor..rpm=1", "boards.99.name=\"x\"", "rotor.rpm.x=1", ".=1", "rotor.rpm=[" * 50,
              "boards.x.name=\"a\"", "uart=1"]:
        add("check", ["check", PAPER, "--set", s])
    add("check", ["check", PAPER, "--set", "rotor.rpm=300.0", "--set", "rotor.rpm=310.0"])
    for v in ["rotor.rpm=nan", "rotor.rpm=inf,300.0", "rotor.rpm=", "rotor.rpm", "uart.baud=[nan]",
              "rotor.rpm=300.0,300.0", "seed=x," + ",".join(str(i) for i in range(1001))]:
        add("table", ["table", PAPER, "--vary", v, "--out", tmp / "o_table"])
    big = ",".join(str(16 + i) for i in range(1000))
    add("table", ["table", PAPER, "--vary", f"seed={big}", "--vary", f"clock.samples_per_rev={big}",
                  "--vary", f"uart.baud={','.join(str(200000 + i) for i in range(1000))}", "--out", tmp / "o_t"])
    add("table", ["table", PAPER, "--vary", f"seed={big}", "--duration", "3600", "--out", tmp / "o_t"])
    for sch in ["tcp://[::1", "notaurl", "ftp://h:1", "tcp://host", "tcp://h:99999", "", "tcp://127.0.0.1:1",
                "inproc://"]:
        add("table", ["table", PAPER, "--scheduler", sch, "--out", tmp / "o_t"])
        add("sweep", ["sweep", ROOT / "scenarios" / "sweep_baud_spr.toml", "--scheduler", sch, "--out", tmp / "o_s"])
    for w in ["0", "-1", "100000"]:
        add("table", ["table", PAPER, "--workers", w, "--out", tmp / "o_t"])
    # --out paths.
    afile = tmp / "afile"
    afile.write_text("x")
    dirfile = tmp / "dirfile"
    (dirfile / "summary.json").mkdir(parents=True)
    dangling = tmp / "dangling"
    dangling.symlink_to(tmp / "nowhere")
    outs = [tmp / ("a" * 5000), tmp / ("b" * 300) / "x", afile, afile / "sub", dangling, "", " ",
            tmp / ("c" * 256), str(tmp) + "/" + "d/" * 2100]
    for o in outs:
        for cmd, scn in (("run", PAPER), ("table", PAPER), ("faults", FAULTS), ("loop", RSF)):
            add(cmd, [cmd, scn, "--out", o, "--duration", "0.2"])
        add("sweep", ["sweep", ROOT / "scenarios" / "sweep_baud_spr.toml", "--out", o])
        add("budget", ["budget", PAPER, "--plot", o])
    add("run", ["run", PAPER, "--out", dirfile, "--duration", "0.1", "--set", "flap.enabled=false"],
        cid="run --out DIR where summary.json is a directory")
    # Sweep files.
    sweeps = tmp / "sweeps"
    sweeps.mkdir()

    def sweep_file(name, body):
        p = sweeps / f"{name}.toml"
        p.write_text(f'scenario = "{PAPER}"\n' + body)
        return p

    bodies = {
        "nan": '[grid]\n"rotor.rpm" = [300.0, nan]\n',
        "inf_set": '[set]\n"rotor.rpm" = inf\n',
        "billion": "[grid]\n" + "".join(f'"{k}" = [{",".join(str(i) for i in range(1000))}]\n'
                                         for k in ("seed", "clock.samples_per_rev", "uart.baud")),
        "total": '[set]\nduration_s = 3600.0\n[grid]\nseed = [' + big + "]\n",
        "sample_n0": '[sample]\nn = 0\nkeys = { "rotor.rpm" = { low = 280.0, high = 320.0 } }\n',
        "sample_huge": '[sample]\nn = 100000000\nkeys = { "rotor.rpm" = { low = 280.0, high = 320.0 } }\n',
        "sample_nan": '[sample]\nn = 4\nkeys = { "rotor.rpm" = { low = nan, high = 320.0 } }\n',
        "sample_dist": '[sample]\nn = 4\nkeys = { "rotor.rpm" = { low = 1.0, high = 2.0, dist = "cauchy" } }\n',
        "unknown": 'nosuch = 1\n',
        "grid_not_list": '[grid]\n"rotor.rpm" = 300.0\n',
        "grid_empty": '[grid]\n"rotor.rpm" = []\n',
        "zip_lengths": '[zip]\n"rotor.rpm" = [300.0, 310.0]\n"uart.baud" = [256000]\n',
        "seeds_bad": 'seeds = "random"\n',
        "limits_bad": 'limits = 3\n',
        "seed_neg": 'seed = -1\n',
        "twice": '[grid]\n"rotor.rpm" = [300.0]\n[zip]\n"rotor.rpm" = [310.0]\n',
        "bad_point": '[grid]\n"rotor.rpm" = [300.0, 1e-300]\n',
        "dup": '[grid]\n"rotor.rpm" = [300.0, 300.0]\n',
        "set_grid": '[set]\n"rotor.rpm" = 300.0\n[grid]\n"rotor.rpm" = [310.0]\n',
    }
    for name, body in bodies.items():
        add("sweep", ["sweep", sweep_file(name, body), "--out", tmp / f"o_sweep_{name}"])
    add("sweep", ["sweep", sweeps / "missing_scenario.toml", "--out", tmp / "o_sweep_missing"])
    (sweeps / "missing_scenario.toml").write_text('scenario = "nowhere.toml"\n')
    # Tampered stores (made by the parent before the workers start; see tampered_stores).
    for name in TAMPERINGS:
        add("sweep", ["sweep", tmp / "store.toml", "--out", tmp / f"store_{name}", "--workers", "1"],
            expect="resume", cid=f"sweep resume, store tampered: {name}")
    # budget, loop, faults flags.
    for b in ["none", "", "fixed2"]:
        add("budget", ["budget", PAPER, "--blade-boards", b])
    for r in ["nan", "0", "1", "-1", "inf", "1e-9"]:
        add("loop", ["loop", RSF, "--rtol", r, "--out", tmp / "o_loop"])
    add("loop", ["loop", PAPER, "--set", "flap.enabled=false", "--out", tmp / "o_loop"])
    add("faults", ["faults", PAPER, "--out", tmp / "o_faults"], cid="faults on a scenario without [[faults]]")
    add("faults", ["faults", FAULTS, "--set", "flap.enabled=false", "--out", tmp / "o_faults"])
    for flag in ("-q", "-v"):
        add("run", [flag, "run", PAPER, "-q" if flag == "-v" else "-v", "--duration", "0.1"])
    # export-fmu and frame-rate flags, durations, scenarios they cannot take, and their --out paths.
    fo = tmp / "o_fmu"
    for kind in ["", "Equivalent", "both", "sampled\n", "0"]:
        add("export-fmu", ["export-fmu", PAPER, "--out", fo, "--kind", kind])
    for v in ["1", "4", "2.0", "three", ""]:
        add("export-fmu", ["export-fmu", PAPER, "--out", fo, "--fmi", v])
    for d in ["1e-320", "0.0009", "0.003", "nan", "-1", "0", "inf", "1e300"]:
        add("export-fmu", ["export-fmu", PAPER, "--out", fo, "--kind", "sampled", "--duration", d])
        add("frame-rate", ["frame-rate", RSF, "--out", tmp / "o_fr", "--duration", d])
    for bad in [["--set", "flap.enabled=false"], ["--set", "observer.discretization=zoh", "--kind", "sampled"],
                ["--set", "rotor.rpm=0", "--kind", "sampled"], ["--set", "uart.baud=nan"]]:
        add("export-fmu", ["export-fmu", PAPER, "--out", fo, *bad])
    for r in ["", "0", "-50", "nan", "inf", "a,b", "100,,200", "1e12", "100;200", "50,50", ",", "1e-300"]:
        add("frame-rate", ["frame-rate", RSF, "--out", tmp / "o_fr", "--rates", r])
    for flag, v in [("--gain-tol", "0"), ("--gain-tol", "1"), ("--gain-tol", "nan"), ("--gain-tol", "-0.05"),
                    ("--pm-tol", "0"), ("--pm-tol", "90"), ("--pm-tol", "inf"), ("--check-rate", "123"),
                    ("--check-rate", "nan"), ("--tpp-transform", "both")]:
        add("frame-rate", ["frame-rate", RSF, "--out", tmp / "o_fr", flag, v])
    for bad in [["--set", "flap.enabled=false"], ["--set", "control.k_beta=0", "--set", "control.k_beta_dot=0"],
                ["--set", "control.actuator.order=0"]]:
        add("frame-rate", ["frame-rate", RSF, "--out", tmp / "o_fr", *bad])
    for o in outs:
        add("export-fmu", ["export-fmu", PAPER, "--out", o, "--kind", "sampled", "--duration", "0.2"])
        add("frame-rate", ["frame-rate", RSF, "--out", o, "--duration", "0.2"])
    return out


#: Tamperings of a finished sweep store: (file, what is written there).
TAMPERINGS = {
    "string_row": ("point0", "row", "x"), "no_row": ("point0", "drop", None), "a_list": ("point0", "whole", [1, 2]),
    "negative_overruns": ("point0", "overruns", -5), "null_point": ("point0", "whole", None),
    "wrong_id": ("point0", "id", "0000000000000000"), "nan_text": ("point0", "text", '{"id": NaN}'),
    "float_frames": ("point0", "frames", 1.5), "bool_count": ("point0", "overruns", True),
    "nan_latency": ("point0", "text_nan", None), "manifest_list": ("manifest", "whole", [1]),
    "manifest_null": ("manifest", "whole", None), "manifest_text": ("manifest", "text", "garbage"),
    "not_json": ("point0", "text", "{not json"),
}


def tampered_stores(tmp: Path) -> None:
    """A small finished sweep, copied once per tampering and tampered."""
    (tmp / "store.toml").write_text(f'scenario = "{PAPER}"\n[set]\nduration_s = 0.2\n"flap.enabled" = false\n'
                                    '[grid]\n"uart.baud" = [256000, 460800]\n')
    ref = tmp / "store_ref"
    subprocess.run([sys.executable, "-m", "latency_model", "-q", "sweep", str(tmp / "store.toml"), "--out", str(ref),
                    "--workers", "1"], check=True, capture_output=True, timeout=300)
    for name, (which, what, value) in TAMPERINGS.items():
        d = tmp / f"store_{name}"
        shutil.copytree(ref, d)
        target = d / "manifest.json" if which == "manifest" else sorted((d / "points").glob("*.json"))[0]
        rec = json.loads(target.read_text())
        if what == "whole":
            text = json.dumps(value)
        elif what == "text":
            text = value
        elif what == "text_nan":
            rec["row"]["latency_mean_s"] = float("nan")
            text = json.dumps(rec)
        elif what == "drop":
            del rec["row"]
            text = json.dumps(rec)
        elif what in ("row", "id"):
            rec[what] = value
            text = json.dumps(rec)
        else:
            rec["row"][what] = value
            text = json.dumps(rec)
        target.write_text(text)


# -- one input, in a worker --------------------------------------------------------------------
class _Hang(Exception):
    pass


def _alarm(signum, frame):
    raise _Hang()


def _call(argv: list[str], timeout_s: int) -> dict:
    from latency_model.cli import main

    out, err = io.StringIO(), io.StringIO()
    signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(timeout_s)
    t0 = time.perf_counter()
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                rc = main(argv)
            except SystemExit as e:  # argparse
                rc = e.code if isinstance(e.code, int) else 2
        kind = None
    except _Hang:
        rc, kind = None, "hang"
    except BaseException as e:  # noqa: BLE001 - the point is to see it
        rc, kind = None, f"traceback: {type(e).__name__}: {str(e)[:200]}"
    finally:
        signal.alarm(0)
    return {"rc": rc, "exc": kind, "stdout": out.getvalue(), "stderr": err.getvalue(),
            "wall_s": time.perf_counter() - t0}


def _own_lines(stderr: str) -> bool:
    """Every line on stderr is the tool's own (argparse's usage lines count as its own)."""
    for ln in stderr.splitlines():
        if not (ln.startswith("latency-model") or ln.startswith("usage:") or ln.startswith("  ") or not ln.strip()
                or ln.startswith("simulated") or "\r" in ln):
            return False
    return True


def _raw_control(text: str) -> bool:
    return any(not c.isprintable() and c not in "\n\r\t" for c in text)


def _finite(o) -> bool:
    if isinstance(o, float):
        return math.isfinite(o)
    if isinstance(o, dict):
        return all(_finite(v) for v in o.values())
    if isinstance(o, list):
        return all(_finite(v) for v in o)
    return True


def classify(case: dict, timeout_s: int) -> dict:
    import warnings

    warnings.simplefilter("default")
    r = _call(case["argv"], timeout_s)
    res = {"id": case["id"], "command": case["command"], "argv": case["argv"]}
    if r["exc"] == "hang":
        return {**res, "outcome": "hang", "detail": f"no answer in {timeout_s} s"}
    if r["exc"] is not None:
        return {**res, "outcome": "traceback", "detail": r["exc"]}
    if _raw_control(r["stderr"]) or _raw_control(r["stdout"]):
        return {**res, "outcome": "wrongly accepted", "detail": "a raw control character was printed"}
    if not _own_lines(r["stderr"]) or "Warning" in r["stderr"] and "latency-model: warning" not in r["stderr"]:
        return {**res, "outcome": "traceback", "detail": "stderr not the tool's own: " + r["stderr"][-300:]}
    if case["expect"] == "resume":
        warned = "latency-model: warning:" in r["stderr"]
        ok = r["rc"] == 0 and warned or r["rc"] == 2
        return {**res, "outcome": "clean error" if ok else "wrongly accepted",
                "detail": r["stderr"].strip().splitlines()[0] if r["stderr"].strip() else "no warning"}
    if r["rc"] == 2:
        return {**res, "outcome": "clean error", "detail": r["stderr"].strip().splitlines()[-1][:200]
                if r["stderr"].strip() else ""}
    if r["rc"] != 0:
        return {**res, "outcome": "traceback", "detail": f"exit status {r['rc']}"}
    if case["expect"] == "error":
        return {**res, "outcome": "wrongly accepted", "detail": "accepted: " + r["stdout"][:120]}
    if case.get("follow"):
        f = _call(case["follow"], timeout_s)
        if f["exc"] == "hang":
            return {**res, "outcome": "hang", "detail": "its run: no answer"}
        if f["exc"] is not None:
            return {**res, "outcome": "traceback", "detail": "its run: " + f["exc"]}
        if f["rc"] == 2 and _own_lines(f["stderr"]):
            return {**res, "outcome": "clean error", "detail": "run refused: " + f["stderr"].strip()[-160:]}
        if f["rc"] != 0:
            return {**res, "outcome": "traceback", "detail": f"its run: exit status {f['rc']}"}
        if "Warning" in f["stderr"]:
            return {**res, "outcome": "traceback", "detail": "its run warned: " + f["stderr"][-200:]}
        try:
            summary = json.loads(f["stdout"])
        except ValueError:
            return {**res, "outcome": "wrongly accepted", "detail": "its run printed no JSON summary"}
        if not summary.get("frames"):
            return {**res, "outcome": "wrongly accepted", "detail": "its run has no frame"}
    return {**res, "outcome": "correct run", "detail": ""}


def worker(path: str, timeout_s: int) -> None:
    """Run the inputs in ``path`` (JSON lines) and print one JSON line of result each."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    for line in Path(path).read_text().splitlines():
        case = json.loads(line)
        res = classify(case, timeout_s)
        sys.__stdout__.write(json.dumps(res) + "\n")
        sys.__stdout__.flush()


# -- the parent ------------------------------------------------------------------------------------
def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2, help="worker subprocesses in parallel (default 2)")
    ap.add_argument("--timeout", type=int, default=60, help="seconds one input may take before it is a hang")
    ap.add_argument("--quick", action="store_true", help="a small subset (a dozen keys)")
    ap.add_argument("--show", default=None, help="list the inputs of this outcome (e.g. 'traceback')")
    ap.add_argument("--json", default=None, metavar="FILE", help="write every result to FILE")
    ap.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        worker(args.worker, args.timeout)
        return 0
    t0 = time.perf_counter()
    tmp = Path(tempfile.mkdtemp(prefix="hostile_"))
    try:
        tampered_stores(tmp)
        todo = cases(tmp, args.quick)
        # Round-robin, so slow kinds of input spread over the workers.
        chunks = [todo[i::args.workers] for i in range(args.workers)]
        procs = []
        env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
               "MPLBACKEND": "Agg"}
        for i, chunk in enumerate(chunks):
            p = tmp / f"chunk{i}.jsonl"
            p.write_text("".join(json.dumps(c) + "\n" for c in chunk))
            procs.append((subprocess.Popen([sys.executable, __file__, "--worker", str(p), "--timeout",
                                            str(args.timeout)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                           text=True, env=env, cwd=tmp), chunk))
        results = []
        # The whole run is bounded: every input's alarm, plus a margin per worker.
        deadline = time.monotonic() + args.timeout * max(len(c) for c in chunks) + 120
        for proc, chunk in procs:
            try:
                stdout, stderr = proc.communicate(timeout=max(1.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                proc.kill()
                stdout, stderr = proc.communicate()
            got = [json.loads(ln) for ln in stdout.splitlines() if ln.startswith("{")]
            results.extend(got)
            for c in chunk[len(got):]:  # a worker that died or was stopped: its rest are hangs
                results.append({"id": c["id"], "command": c["command"], "argv": c["argv"], "outcome": "hang",
                                "detail": "worker stopped: " + stderr[-200:]})
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    counts = Counter(r["outcome"] for r in results)
    by_cmd: dict = {}
    for r in results:
        by_cmd.setdefault(r["command"], Counter())[r["outcome"]] += 1
    print(f"{len(results)} hostile inputs in {time.perf_counter() - t0:.0f} s ({args.workers} workers)")
    print("  ".join(f"{o}: {counts.get(o, 0)}" for o in OUTCOMES))
    for cmd in sorted(by_cmd):
        print(f"  {cmd:<7} " + "  ".join(f"{o}: {by_cmd[cmd].get(o, 0)}" for o in OUTCOMES))
    bad = [r for r in results if r["outcome"] in ("traceback", "hang", "wrongly accepted")]
    for r in bad if args.show is None else [r for r in results if r["outcome"] == args.show]:
        print(f"- {r['outcome']}: {r['id']}\n    {r['detail']}")
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1))
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
