"""The generated parts of the documentation, made from the code at build time (a MkDocs hook).

A page asks for a generated part with a marker on a line of its own, ``<!-- generated: NAME -->``;
:func:`on_page_markdown` replaces it with :data:`GENERATORS` [NAME]'s Markdown:

* ``scenario``: every section and key of the scenario schema (:class:`latency_model.scenario.Scenario`, the
  fault kinds of :mod:`latency_model.faults.spec`) with its type, unit, default, allowed range and
  description;
* ``cli``: every command and flag of :func:`latency_model.arguments.parser`;
* ``summary``: every top-level key of ``summary.json``, from the typed summary
  (:mod:`latency_model.results.summary`) and its numpydoc ``Attributes``;
* ``layers``: the package's layers, from ``LAYERS`` in ``tests/test_layers.py``.

Nothing here is written by hand about a key, a flag or a layer: a key added to the schema appears in the
reference at the next build (``tests/test_docs.py`` checks that every key and flag does).
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import json
import math
import re
import sys
import typing
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:  # the build runs from the repository; make the package importable
    sys.path.insert(0, str(ROOT))

MARKER = re.compile(r"^<!-- generated: ([a-z_]+) -->$", re.M)


# -- scenario ------------------------------------------------------------------------------------------
#: Units implied by a key's suffix, when its description names none in brackets.
SUFFIX_UNITS = (("_bps", "bit/s"), ("_hz", "Hz"), ("_s", "s"), ("_in", "in"), ("_deg", "deg"), ("_rad", "rad"),
                ("_rpm", "rpm"), ("_g", "g"), ("_bytes", "byte"), ("_frames", "frame"), ("_revs", "rev"),
                ("_deg_s", "deg/s"), ("_per_rad", "1/rad"))
#: Keys with no unit (names, choices, switches, counts): their unit column says "-".
_UNIT = re.compile(r"\[([^\[\]]+)\]")


def _sections() -> set[str]:
    from latency_model.scenario import Scenario

    return set(Scenario.model_fields) | {"links.databus", "links.slipring", "control.actuator", "uart"}


def unit_of(key: str, description: str) -> str:
    """The unit of a key: the first ``[...]`` of its description that is not a section's name, else its
    name's suffix, else ``-``."""
    sections = _sections()
    for m in _UNIT.finditer(description or ""):
        text = m.group(1).strip()
        if text and text not in sections and not text.startswith("["):
            return text
    for suffix, unit in sorted(SUFFIX_UNITS, key=lambda su: -len(su[0])):
        if key.endswith(suffix):
            return unit
    return "-"


def _is_model(t) -> bool:
    from pydantic import BaseModel

    return isinstance(t, type) and issubclass(t, BaseModel)


def _strip_annotated(t):
    while typing.get_origin(t) is typing.Annotated:
        t = typing.get_args(t)[0]
    return t


def _constraints(meta) -> list[str]:
    """Bounds from pydantic/annotated-types metadata, as ``>= 0``, ``< 360``, ``1 to 8 items``."""
    out = []
    lo = hi = None
    for m in meta:
        for attr, op in (("ge", ">="), ("gt", ">"), ("le", "<="), ("lt", "<")):
            v = getattr(m, attr, None)
            if v is not None and type(m).__name__.lower() == attr.capitalize().lower():
                out.append(f"{op} {_num(v)}")
        if type(m).__name__ == "MinLen":
            lo = m.min_length
        if type(m).__name__ == "MaxLen":
            hi = m.max_length
        if type(m).__name__ == "Len":
            lo, hi = m.min_length, m.max_length
    if lo is not None or hi is not None:
        out.append(f"{lo if lo is not None else 0} to {hi if hi is not None else 'any'} long")
    return out


def _num(v) -> str:
    if isinstance(v, int) and not isinstance(v, bool) and abs(v) >= 1e12:
        return f"{v:.4g}"
    if isinstance(v, float):
        if v.is_integer() and abs(v) < 1e16:
            return f"{int(v)}" if abs(v) < 1e6 else f"{v:g}"
        return repr(v)
    return str(v)


def describe_type(ann) -> tuple[str, list[str]]:
    """``(type, allowed)`` of an annotation: ``("float", [">= 0", "<= 3000"])``, ``("string", ['"a"', '"b"'])``."""
    meta = []
    while typing.get_origin(ann) is typing.Annotated:
        args = typing.get_args(ann)
        ann, meta = args[0], meta + [m for m in args[1:]]
        meta = [x for m in meta for x in (getattr(m, "metadata", None) or [m])]
    allowed = _constraints(meta)
    origin, args = typing.get_origin(ann), typing.get_args(ann)
    if origin is typing.Literal:
        kinds = {type(a) for a in args}
        name = "string" if kinds == {str} else "integer" if kinds <= {int} else "value"
        return name, [", ".join(json.dumps(a) for a in args)] + allowed
    if origin in (typing.Union, getattr(__import__("types"), "UnionType", None)):
        parts = [a for a in args if a is not type(None)]
        if parts and all(_is_model(_strip_annotated(p)) for p in parts) and len(parts) > 1:
            return "signal (table)", allowed
        names, allowed_inner = [], []
        for p in parts:
            n, a = describe_type(p)
            names.append(n)
            allowed_inner += a
        t = " or ".join(names)
        if len(parts) < len(args):
            t += " (optional)"
        return t, allowed_inner + allowed
    if origin is list:
        n, a = describe_type(args[0]) if args else ("value", [])
        inner = [x if x.startswith("each") else f"each {x}" for x in a]
        return f"array of {n}", allowed + inner
    if _is_model(ann):
        return "table", allowed
    return {bool: "boolean", int: "integer", float: "float", str: "string"}.get(ann, getattr(ann, "__name__",
                                                                                          str(ann))), allowed


def _toml(v) -> str:
    if v is None:
        return "unset"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return _num(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {_toml(x)}" for k, x in v.items()) + "}"
    return str(v)


def _default(field) -> str:
    from pydantic_core import PydanticUndefined

    if field.default_factory is not None:
        v = field.default_factory()
    elif field.default is PydanticUndefined:
        return "required"
    else:
        v = field.default
    if _is_model(type(v)):
        return _toml(v.model_dump(mode="json"))
    if isinstance(v, list) and v and _is_model(type(v[0])):
        return f"{len(v)} tables (below)"
    return _toml(v)


def _cell(text: str) -> str:
    return (text or "").replace("|", "\\|").replace("\n", " ")


def rst_to_md(text: str) -> str:
    """A docstring's reStructuredText roles and literals as Markdown: ``x`` and :class:`~a.b` to `x`, `b`."""
    text = re.sub(r":(?:class|func|meth|mod|data|attr):`~?([^`]+)`",
                  lambda m: "`" + (m.group(1).rsplit(".", 1)[-1] if "~" in m.group(0) else m.group(1)) + "`", text)
    return re.sub(r"``([^`]+)``", r"`\1`", text)


def _first_line(doc: str | None) -> str:
    return rst_to_md(" ".join((doc or "").strip().split("\n\n")[0].split()))


def _rows(model, prefix: str) -> tuple[list[str], list[tuple[str, object, str]]]:
    """The table rows of one section, and the sub-sections it holds ``(title, model, key)``."""
    rows, subs = [], []
    for key, f in model.model_fields.items():
        ann = f.annotation
        t, allowed = describe_type(f.rebuild_annotation() if hasattr(f, "rebuild_annotation") else ann)
        inner = _strip_annotated(ann)
        origin, args = typing.get_origin(inner), [a for a in typing.get_args(inner) if a is not type(None)]
        target = None
        if _is_model(inner):
            target = (f"[{prefix}{key}]", inner, key)
        elif origin is list and args and _is_model(_strip_annotated(args[0])):
            target = (f"[[{prefix}{key}]]", _strip_annotated(args[0]), key)
        elif origin in (typing.Union, getattr(__import__("types"), "UnionType", None)) and args \
                and _is_model(_strip_annotated(args[0])) and len(args) == 1:
            target = (f"[{prefix}{key}]", _strip_annotated(args[0]), key)
        elif origin in (typing.Union, getattr(__import__("types"), "UnionType", None)) and args and \
                typing.get_origin(_strip_annotated(args[0])) is list:
            el = [a for a in typing.get_args(_strip_annotated(args[0]))]
            if el and _is_model(_strip_annotated(el[0])):
                target = (f"[[{prefix}{key}]]", _strip_annotated(el[0]), key)
        desc = f.description or (_first_line(target[1].__doc__) if target else "")
        if not desc and key == "kind":
            desc = _first_line(model.__doc__)  # a fault kind's discriminator: the kind's own docstring
        if key == "faults":
            t, desc = "array of tables: [[[faults]]](#faults)", f.description or ""
        elif t == "signal (table)":
            t = "[signal](#signals)"
        elif target is not None:
            t = f"{'array of tables' if target[0].startswith('[[') else 'table'}: [{target[0]}](#{anchor(target[0])})"
        default = "see below" if target is not None or key == "faults" else _default(f)
        default = default if default in ("see below", "required") else f"`{_cell(default)}`"
        rows.append(f"| `{key}` | {_cell(t)} | {_cell(unit_of(key, f.description or ''))} | "
                    f"{default} | {_cell('; '.join(allowed)) or '—'} | {_cell(rst_to_md(desc)) or '—'} |")
        if target is not None and key != "faults":
            subs.append(target)
    return rows, subs


def anchor(title: str) -> str:
    """The anchor MkDocs' toc makes of a heading ``title`` (lower case, punctuation dropped, spaces to -)."""
    s = re.sub(r"[^\w\- ]", "", title.lower()).strip()
    return re.sub(r"[\s]+", "-", s)


HEAD = "| key | type | unit | default | allowed | description |\n|---|---|---|---|---|---|"


def scenario_reference() -> str:
    """The scenario reference: one table per section, the signals and every fault kind."""
    from latency_model.faults.spec import FAULT_MODELS
    from latency_model.scenario import ChirpSignal, ConstantSignal, NoSignal, Scenario, SineSignal, ToggleSignal

    out = []
    top, subs = _rows(Scenario, "")
    out += ["## Top level", "", _first_line(Scenario.__doc__), "", HEAD, *top, ""]
    queue = list(subs)
    seen = set()
    while queue:
        title, model, key = queue.pop(0)
        if title in seen:
            continue
        seen.add(title)
        prefix = title.strip("[]") + "."
        rows, more = _rows(model, prefix)
        out += [f"## {title}", "", rst_to_md(" ".join((model.__doc__ or "").split())) or "—", "", HEAD, *rows, ""]
        queue = more + queue
    out += ["## Signals", "",
            "Every key of `[inputs]`, and `control.test_input`, is a signal of time: an inline table whose `kind` "
            "selects one of the forms below, e.g. `lateral_cyclic = {kind = \"chirp\", amplitude = 2.0, "
            "f0_hz = 0.2, f1_hz = 10.0, duration_s = 30.0}`.", ""]
    for m in (NoSignal, ConstantSignal, SineSignal, ChirpSignal, ToggleSignal):
        kind = typing.get_args(m.model_fields["kind"].annotation)[0]
        rows, _ = _rows(m, "")
        out += [f"### kind = \"{kind}\"", "", " ".join((m.__doc__ or "").split()), "", HEAD, *rows, ""]
    out += ["## [[faults]]", "",
            "A list of faults to inject, each a `[[faults]]` table with a `kind`, a `target`, a `start_s` and an "
            "optional `duration_s`, plus the fields of its kind and only those (the guide "
            "[A failure study](../guides/failure-study.md) explains each kind's effect).", ""]
    for m in FAULT_MODELS:
        kind = typing.get_args(m.model_fields["kind"].annotation)[0]
        rows, _ = _rows(m, "")
        out += [f"### kind = \"{kind}\"", "", " ".join((m.__doc__ or "").split()) + f" Targets: {m.TARGET}.", "",
                HEAD, *rows, ""]
    return "\n".join(out)


# -- command line --------------------------------------------------------------------------------------
def _subcommands(ap: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for a in ap._actions:
        if isinstance(a, argparse._SubParsersAction):
            return dict(a.choices)
    return {}


def _help_of(ap: argparse.ArgumentParser) -> dict[str, str]:
    for a in ap._actions:
        if isinstance(a, argparse._SubParsersAction):
            return {c.dest: c.help or "" for c in a._choices_actions}
    return {}


def _action_row(a: argparse.Action) -> str:
    names = ", ".join(f"`{o}`" for o in a.option_strings) or f"`{a.metavar or a.dest.upper()}`"
    if a.option_strings and a.nargs != 0 and not isinstance(a, (argparse._StoreTrueAction,
                                                                  argparse._CountAction,
                                                                  argparse._AppendConstAction,
                                                                  argparse._VersionAction)):
        names += f" `{a.metavar or a.dest.upper()}`"
    default = a.default
    if default in (None, False, [], argparse.SUPPRESS) or isinstance(a, argparse._VersionAction):
        default_s = "—"
    else:
        default_s = f"`{default}`"
    extra = []
    if a.required and a.option_strings:
        extra.append("required")
    if isinstance(a, (argparse._AppendAction, argparse._AppendConstAction)):
        extra.append("repeatable")
    if a.type is not None and getattr(a.type, "__name__", "") in ("int", "float"):
        extra.append(a.type.__name__)
    helptext = (a.help or "").replace("%(prog)s", "latency-model")
    return f"| {names} | {_cell(helptext) or '—'} | {default_s} | {', '.join(extra) or '—'} |"


def cli_reference() -> str:
    """Every command and flag of the ``latency-model`` parser."""
    from latency_model.arguments import parser

    ap = parser()
    ap.prog = "latency-model"
    head = "| argument | meaning | default | notes |\n|---|---|---|---|"
    out = ["## latency-model", "", ap.description or "", "", "```", ap.format_usage().strip(), "```", "",
           "Options before the command:", "", head]
    out += [_action_row(a) for a in ap._actions
            if a.option_strings and not isinstance(a, argparse._SubParsersAction)]
    out.append("")
    helps = _help_of(ap)
    for name, sub in _subcommands(ap).items():
        sub.prog = f"latency-model {name}"
        out += [f"## latency-model {name}", "", (helps.get(name) or "").capitalize(), "", "```",
                sub.format_usage().strip().removeprefix("usage: "), "```", "", head]
        out += [_action_row(a) for a in sub._actions]
        out.append("")
    return "\n".join(out)


# -- summary.json --------------------------------------------------------------------------------------
def _attributes(doc: str) -> dict[str, tuple[tuple[str, ...], str, str]]:
    """``{name: (names, type, description)}`` from a numpydoc ``Attributes`` section, where ``names`` are all
    the names of its ``a, b : type`` line (they share one description)."""
    out: dict[str, tuple[tuple[str, ...], str, str]] = {}
    m = re.search(r"Attributes\n\s*-+\n(.*)", doc or "", re.S)
    if not m:
        return out
    names, typ, lines = (), "", []
    text = re.sub(r"(^\s{4}\S[^\n]*,)\n\s{4}(?=\S)", r"\1 ", m.group(1), flags=re.M)  # a names line that wraps

    def flush():
        for n in names:
            out[n] = (names, typ, rst_to_md(" ".join(lines)))

    for line in text.splitlines():
        if not line.strip():
            continue
        if re.match(r"^\s{4}\S", line) and not re.match(r"^\s{8}", line):
            flush()
            names_part, _, typ = line.strip().partition(" : ")
            names, lines = tuple(n.strip() for n in names_part.split(",")), []
        else:
            lines.append(line.strip())
    flush()
    return out


def summary_reference() -> str:
    """Every top-level ``summary.json`` key, with its type, unit and meaning, from the typed summary: one row
    per numpydoc ``Attributes`` entry (keys that share an entry share a row), in the file's order."""
    from latency_model.results.summary import DelaySummary, PhysicsSummary, RunSummary, TimingSummary

    out = []
    parts = ((TimingSummary, "every run"), (PhysicsSummary, "runs with the flap model (`flap.enabled = true`)"),
             (RunSummary, "two or more instrumented blades"),
             (DelaySummary, "runs with the flap model: the delay analysis"))
    for cls, when in parts:
        attrs = _attributes(cls.__doc__)
        rows, done = [], set()
        for f in dataclasses.fields(cls):
            if (cls is RunSummary and f.name != "multiblade") or f.name in done:
                continue
            names, typ, desc = attrs.get(f.name, ((f.name,), "", ""))
            names = [n for n in names if n in {g.name for g in dataclasses.fields(cls)}] or [f.name]
            done.update(names)
            omitted = [n for n in names if n in getattr(cls, "_OMIT_IF_NONE", ())]
            if omitted:
                desc += (" Absent from the file when there is none." if len(omitted) == len(names) else
                         f" Absent from the file when there is none: {', '.join(f'`{n}`' for n in omitted)}.")
            keys = ", ".join(f"`{n}`" for n in names)
            # A mapping's entries carry their own units in their names (`tau_s`, `band_hz`, ...).
            unit = "in its keys" if typ.startswith(("dict", "list")) else unit_of(names[0], desc)
            rows.append(f"| {keys} | {_cell(typ) or '—'} | {_cell(unit)} | {_cell(desc) or '—'} |")
        out += [f"### {cls.__name__}: {when}", "", _first_line(cls.__doc__), "",
                "| key | type | unit | meaning |", "|---|---|---|---|", *rows, ""]
    return "\n".join(out)


# -- layers --------------------------------------------------------------------------------------------
def _layers_module():
    spec = importlib.util.spec_from_file_location("_docs_test_layers", ROOT / "tests" / "test_layers.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def layers_table() -> str:
    """The package's layers, bottom first, and what each may import (``tests/test_layers.py`` ``LAYERS``)."""
    mod = _layers_module()
    rows = ["| layer | modules and folders | may import |", "|---|---|---|"]
    for i, (name, prefixes) in enumerate(mod.LAYERS):
        mods = ", ".join(f"`{p}`" if p else "the package facade (`latency_model/__init__.py`)" for p in prefixes)
        rows.append(f"| {i} {name} | {mods} | layers {'0' if i == 0 else f'0–{i}'} |")
    lazy = ", ".join(mod.LAZY_ALLOWED)
    return "\n".join(rows) + f"\n\nImported lazily (inside a function) and nowhere else: {lazy}."


GENERATORS = {"scenario": scenario_reference, "cli": cli_reference, "summary": summary_reference,
              "layers": layers_table}


def on_page_markdown(markdown: str, page=None, config=None, files=None, **kwargs) -> str:
    """MkDocs hook: replace each ``<!-- generated: NAME -->`` line with its generated Markdown."""
    return MARKER.sub(lambda m: GENERATORS[m.group(1)](), markdown)
