"""The documentation's generated references cover what they document.

The scenario, command-line and ``summary.json`` references are generated at build time by the MkDocs hook
``docs/_hooks/reference.py``. These tests read the Markdown it generates and hold it against an independent
account of the same thing: the scenario schema as pydantic's JSON schema describes it, the flags as argparse
prints them in ``--help``, and the keys of a real run's ``summary.json``. A key, a flag or a summary entry
added to the code and missing from the reference fails here (the strict build fails on broken links).
"""

from __future__ import annotations

import contextlib
import importlib.util
import io
import re
from pathlib import Path

import pytest

import latency_model as lm
from latency_model.arguments import parser
from latency_model.faults.spec import FAULT_MODELS
from latency_model.scenario import Scenario

ROOT = Path(__file__).resolve().parents[1]


def _hook():
    spec = importlib.util.spec_from_file_location("docs_reference_hook", ROOT / "docs" / "_hooks" / "reference.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


REF = _hook()


def _sections(markdown: str) -> dict[str, dict[str, list[str]]]:
    """``{heading: {key: [cells]}}`` of the generated tables (``##`` and ``###`` headings)."""
    out: dict[str, dict[str, list[str]]] = {}
    heading = None
    for line in markdown.splitlines():
        m = re.match(r"^#{2,3} (.+)$", line)
        if m:
            heading = m.group(1).strip()
            out.setdefault(heading, {})
            continue
        m = re.match(r"^\| `([^`]+)`[^|]* \|(.*)\|$", line)
        if m and heading is not None:
            out[heading][m.group(1)] = [c.strip() for c in re.split(r"(?<!\\)\|", m.group(2))]
    return out


# -- the scenario reference against pydantic's JSON schema ------------------------------------------------
def _schema_tables(schema: dict, node: dict, path: str, out: dict[str, set[str]]) -> None:
    """Walk the JSON schema: every object's properties, by the table path a TOML file writes them under
    (``rotor``, ``links.databus``, ``[[boards]]``, ``[[hub.ports]]``); signals and faults are collected apart."""
    defs = schema.get("$defs", {})

    def deref(n):
        while "$ref" in n:
            n = defs[n["$ref"].split("/")[-1]]
        return n

    node = deref(node)
    props = node.get("properties", {})
    out.setdefault(path, set()).update(props)
    for key, sub in props.items():
        sub = deref(sub)
        options = [deref(o) for o in sub.get("anyOf", []) if o.get("type") != "null"] or [sub]
        for opt in options:
            sub_path = f"{path}.{key}" if path else key
            if "oneOf" in opt or "discriminator" in opt:
                continue  # a signal: its kinds are checked against the Signals section
            if opt.get("type") == "object" and "properties" in opt:
                _schema_tables(schema, opt, sub_path, out)
            elif opt.get("type") == "array" and "items" in opt:
                item = deref(opt["items"])
                if "oneOf" in item or "discriminator" in item:
                    continue  # the fault kinds
                if item.get("type") == "object" and "properties" in item:
                    _schema_tables(schema, item, f"[{sub_path}]", out)


def _heading(path: str) -> str:
    return "Top level" if path == "" else (f"[{path}]" if not path.startswith("[") else f"[{path}]")


@pytest.fixture(scope="module")
def scenario_doc():
    return _sections(REF.scenario_reference())


def test_the_scenario_reference_has_every_key_of_the_schema(scenario_doc):
    tables: dict[str, set[str]] = {}
    _schema_tables(Scenario.model_json_schema(), Scenario.model_json_schema(), "", tables)
    assert {"rotor", "links.databus", "[hub.ports]", "[boards]", "control.actuator"} <= set(tables)
    missing = [f"{path or '(top)'}: {key}" for path, keys in tables.items() for key in sorted(keys)
               if key not in scenario_doc.get(_heading(path), {})]
    assert not missing, missing
    n_keys = sum(len(k) for k in tables.values())
    assert n_keys > 150  # the walk itself reached the whole schema


def test_the_scenario_reference_has_every_signal_and_fault_kind_and_their_fields(scenario_doc):
    schema = Scenario.model_json_schema()
    kinds = {d["properties"]["kind"]["const"]: set(d["properties"]) for d in schema["$defs"].values()
             if "kind" in d.get("properties", {}) and "const" in d["properties"]["kind"]}
    fault_kinds = {m.model_json_schema()["properties"]["kind"]["const"] for m in FAULT_MODELS}
    assert len(fault_kinds) >= 20 and {"none", "constant", "sine", "chirp", "toggle"} <= set(kinds)
    missing = [f"{kind}.{key}" for kind, keys in kinds.items() for key in sorted(keys)
               if key not in scenario_doc.get(f'kind = "{kind}"', {})]
    assert not missing, missing


def test_every_scenario_key_has_a_description_a_default_and_a_unit_where_its_name_says_one(scenario_doc):
    units = {"_deg_s": "deg/s", "_s": "s", "_hz": "Hz", "_in": "in", "_deg": "deg", "_bps": "bit/s"}  # longest first
    problems = []
    for heading, rows in scenario_doc.items():
        for key, (typ, unit, default, allowed, description) in rows.items():
            if description in ("", "—"):
                problems.append(f"{heading} {key}: no description")
            if not default:
                problems.append(f"{heading} {key}: no default")
            suffix = next((x for x in units if key.endswith(x)), None)
            if suffix is not None and not unit.startswith(units[suffix]):
                problems.append(f"{heading} {key}: unit {unit!r}, its name says {units[suffix]}")
    assert not problems, problems


def test_the_scenario_reference_states_the_defaults_and_ranges_the_schema_enforces(scenario_doc):
    typ, unit, default, allowed, _ = scenario_doc["[uart]"]["baud"]
    assert (typ, unit, default) == ("float", "bit/s", "`256000`") and allowed == ">= 50; <= 2e+07"
    assert scenario_doc["[rotor]"]["blades"][2:4] == ["`3`", ">= 1; <= 8"]
    with pytest.raises(lm.ScenarioError, match="rotor.blades"):
        lm.from_dict({"rotor": {"blades": 9}})  # the range the reference states is the one enforced
    assert scenario_doc["[[boards]]"]["mount"][2:4] == ["required", '"shaft", "blade"']


def test_a_unit_is_read_from_the_description_before_the_name():
    assert REF.unit_of("k_beta_dot", "per flap rate [rad/rad] (= K/Omega [s] per rad/s)") == "rad/rad"
    assert REF.unit_of("baud", "requested baud; default [uart] baud") == "-"  # a section name is no unit
    assert REF.unit_of("engage_s", "before this time") == "s"


# -- the command-line reference against argparse's own help -------------------------------------------------
def _help(*argv: str) -> str:
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf), pytest.raises(SystemExit):
        parser().parse_args([*argv, "--help"])
    return buf.getvalue()


def test_the_cli_reference_has_every_command_and_flag_of_the_help():
    doc = REF.cli_reference()
    top = _help()
    listing = top[top.index("  COMMAND\n"):top.index("options:")]
    commands = re.findall(r"^ {4}([a-z][a-z-]*) ", listing, flags=re.M)
    assert {"run", "table", "sweep", "budget", "loop", "faults", "check"} <= set(commands)
    parts = re.split(r"^## latency-model ?", doc, flags=re.M)
    by_command = {p.split("\n", 1)[0].strip(): p for p in parts[1:]}
    assert set(by_command) == {"", *commands}
    missing = []
    for command in ["", *commands]:
        text = _help(*([command] if command else []))
        option_lines = re.findall(r"^ {2}(-.*?)(?: {2,}|$)", text, flags=re.M)  # the flags column of the help
        flags = {f for ln in option_lines for f in re.findall(r"(?<![\w-])(--?[a-zA-Z][\w-]*)", ln)}
        flags -= {"-h", "--help"}
        rows = "\n".join(ln for ln in by_command[command].splitlines() if ln.startswith("| `"))
        missing += [f"{command or '(top)'} {f}" for f in sorted(flags) if f"`{f}`" not in rows]
    assert not missing, missing


# -- the summary.json reference against a real run's keys ---------------------------------------------------
def test_the_summary_reference_has_every_key_of_a_runs_summary_json():
    doc = REF.summary_reference()
    first_cells = re.findall(r"^\| (`[^|]+`) \|", doc, flags=re.M)
    documented = {k for cell in first_cells for k in re.findall(r"`([^`]+)`", cell)}
    timing = lm.run("scenarios/paper_2011.toml", duration_s=0.05, overrides={"flap.enabled": False})
    physics = lm.run("scenarios/paper_2011.toml", duration_s=2.5)
    keys = set(timing.summary.as_dict()) | set(physics.summary.as_dict())
    assert "recommended" in keys and "estimate" in keys and "overruns" in keys
    assert not keys - documented, sorted(keys - documented)
    assert "| `scenario_name` | str | - | — |" not in doc  # every entry says what it is


def test_the_layers_table_is_the_layer_tests_own():
    spec = importlib.util.spec_from_file_location("layers_for_docs", ROOT / "tests" / "test_layers.py")
    layers = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(layers)
    table = REF.layers_table()
    rows = [ln for ln in table.splitlines() if re.match(r"^\| \d", ln)]
    assert len(rows) == len(layers.LAYERS)
    for row, (name, prefixes) in zip(rows, layers.LAYERS):
        assert name in row and all(f"`{p}`" in row for p in prefixes if p)


def test_every_marker_of_a_page_has_a_generator():
    markers = {m for p in (ROOT / "docs").rglob("*.md") for m in REF.MARKER.findall(p.read_text())}
    assert markers == set(REF.GENERATORS)
