"""No keyword is silently dropped, and no signature is a long row of positions.

Modelled on python-control's ``kwargs_test.py``: every function of the package that takes ``**kwargs`` is
listed in :data:`KWARG_CHECKS` with a check that an unknown keyword raises ``TypeError``; a new ``**kwargs``
without a check fails :func:`test_every_var_keyword_function_is_checked`. A function or constructor with more
than 8 parameters takes at most 4 of them by position (SimPy's ``Timeout(env, delay, value)`` is the model),
and a dataclass with more than 8 fields is keyword-only.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import latency_model as lm
from latency_model import cli, drawing
from latency_model.results.timing import cycle_basis
from latency_model.runner import Model
from latency_model.scenario import Scenario

PACKAGE = Path(__file__).resolve().parents[1] / "latency_model"
#: The most parameters a signature may take by position when it has more than :data:`MAX_PARAMETERS`.
MAX_POSITIONAL = 4
MAX_PARAMETERS = 8


def _sources() -> dict[str, str]:
    return {".".join(p.relative_to(PACKAGE.parent).with_suffix("").parts).removesuffix(".__init__"): p.read_text()
            for p in sorted(PACKAGE.rglob("*.py"))}


def _walk(sources: dict[str, str] | None = None):
    for mod, text in (sources or _sources()).items():
        tree = ast.parse(text)
        stack = [(tree, "")]
        while stack:
            node, prefix = stack.pop()
            for child in ast.iter_child_nodes(node):
                if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                    name = f"{prefix}{child.name}"
                    yield mod, name, child
                    stack.append((child, name + "."))


def var_keyword_functions(sources: dict[str, str] | None = None) -> set[str]:
    return {f"{mod}:{name}" for mod, name, node in _walk(sources)
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.args.kwarg is not None}


@pytest.fixture(scope="module")
def physics_run():
    return lm.run("scenarios/paper_2011.toml", duration_s=3.0)


def check_plot(physics_run):
    for kind in ("timeline", "history", "bode", "plant"):
        with pytest.raises(TypeError, match="no_such_option"):
            physics_run.plot(kind, no_such_option=1)


def check_draw(physics_run):
    with pytest.raises(TypeError, match="no_such_option"):
        drawing.draw("delay_report", physics_run.delay, no_such_option=1)
    with pytest.raises(ValueError, match="no_such_kind"):
        drawing.draw("no_such_kind", physics_run)


def check_cycle_basis_fits(physics_run):
    basis = cycle_basis(Model(Scenario(duration_s=0.05)))
    assert basis.fits(baud=256000.0) and not basis.fits(baud=230400.0)
    with pytest.raises(TypeError, match="no_such_option"):
        basis.fits(no_such_option=1)


def check_cli_wrapper(physics_run):
    with pytest.raises(TypeError, match="no_such_option"):
        cli.main(["--version"], no_such_option=1)


#: Every ``**kwargs`` function, and the check that it refuses an unknown keyword.
KWARG_CHECKS = {
    "latency_model.results.run:RunResult.plot": check_plot,
    "latency_model.drawing:draw": check_draw,
    "latency_model.limits:CycleBasis.fits": check_cycle_basis_fits,
    "latency_model.cli:_quiet_on_broken_pipe.wrapper": check_cli_wrapper,
}


def test_every_var_keyword_function_is_checked():
    assert var_keyword_functions() == set(KWARG_CHECKS)


@pytest.mark.parametrize("name", sorted(KWARG_CHECKS))
def test_unknown_keywords_raise(name, physics_run):
    KWARG_CHECKS[name](physics_run)


def long_positional_signatures(sources: dict[str, str] | None = None) -> list[str]:
    out = []
    for mod, name, node in _walk(sources):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            a = node.args
            pos = [x.arg for x in a.posonlyargs + a.args if x.arg not in ("self", "cls")]
            if len(pos) + len(a.kwonlyargs) > MAX_PARAMETERS and len(pos) > MAX_POSITIONAL:
                out.append(f"{mod}:{name} ({len(pos)} positional)")
        elif isinstance(node, ast.ClassDef):
            for d in node.decorator_list:
                fn = d.func if isinstance(d, ast.Call) else d
                if getattr(fn, "id", None) != "dataclass":
                    continue
                kw_only = isinstance(d, ast.Call) and any(
                    k.arg == "kw_only" and getattr(k.value, "value", False) for k in d.keywords)
                fields = [s for s in node.body if isinstance(s, ast.AnnAssign)]
                if len(fields) > MAX_PARAMETERS and not kw_only:
                    out.append(f"{mod}:{name} (dataclass of {len(fields)} fields, not kw_only)")
    return out


def test_no_long_positional_signature():
    assert long_positional_signatures() == []


def test_the_walk_finds_what_it_looks_for():
    """The checks can fail: planted signatures are found."""
    planted = {"m": "from dataclasses import dataclass\n"
                    "def f(a, b, c, d, e, g, h, i, j):\n    pass\n"
                    "def ok(env, a, b, c, *, d, e, g, h, i):\n    pass\n"
                    "class C:\n    def m(self, **kw):\n        pass\n"
                    "@dataclass(frozen=True)\nclass D:\n" + "".join(f"    x{i}: int\n" for i in range(9))}
    assert long_positional_signatures(planted) == ["m:f (9 positional)", "m:D (dataclass of 9 fields, not kw_only)"]
    assert var_keyword_functions(planted) == {"m:C.m"}
