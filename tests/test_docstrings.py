"""Share of public multi-argument functions whose docstring has a numpydoc ``Parameters`` section.

The measurement reads the source with :mod:`ast` and never imports the package, so it also works on an old
checkout (``python tests/test_docstrings.py --root /path/to/checkout``).

What is counted: every function at module level and every method of a module-level class, when neither the function
nor the class name starts with ``_``, and the function takes two or more named arguments (positional-only, ordinary
and keyword-only; ``self``/``cls`` of a method and ``*args``/``**kwargs`` not counted). It *has* the section when its
docstring holds a line ``Parameters`` followed by a line of dashes, as numpydoc writes it.

Run as a script it prints the share for the pure layers and result types and for the whole package.
"""

from __future__ import annotations

import argparse
import ast
import re
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# The pure layers (0) and the result types (3). Globs are relative to the checkout root; a pattern that matches no
# file is skipped (``clock.py`` does not exist in every tree).
PURE_PATTERNS = (
    "latency_model/wire.py",
    "latency_model/packets.py",
    "latency_model/clock.py",
    "latency_model/closed_form.py",
    "latency_model/steady_state.py",
    "latency_model/limits.py",
    "latency_model/dsp.py",
    "latency_model/records.py",
    "latency_model/rotor_speed.py",
    "latency_model/physics/*.py",
    "latency_model/delay/*.py",
    "latency_model/control/linear/*.py",
    "latency_model/results/*.py",
)
PACKAGE_PATTERNS = ("latency_model/**/*.py",)

# Floor for the pure set; the whole package is printed for information only.
PURE_MIN_SHARE = 0.80

_PARAMETERS_SECTION = re.compile(r"^\s*Parameters\s*\n\s*-{3,}\s*$", re.MULTILINE)


@dataclass(frozen=True, kw_only=True)
class Coverage:
    """Count of documented public multi-argument functions over a set of files."""

    total: int
    documented: int
    missing: tuple[str, ...]

    @property
    def share(self) -> float:
        """Documented over total [-], 1.0 for an empty set."""
        return self.documented / self.total if self.total else 1.0


def _named_arguments(node: ast.FunctionDef | ast.AsyncFunctionDef, *, is_method: bool) -> int:
    args = node.args
    names = [a.arg for a in (*args.posonlyargs, *args.args, *args.kwonlyargs)]
    is_static = any(isinstance(d, ast.Name) and d.id == "staticmethod" for d in node.decorator_list)
    if is_method and not is_static and names and names[0] in ("self", "cls"):
        names = names[1:]
    return len(names)


def _candidates(tree: ast.Module):
    """(qualified name, function node, is_method) of every public function and public-class method."""
    functions = (ast.FunctionDef, ast.AsyncFunctionDef)
    for node in tree.body:
        if isinstance(node, functions) and not node.name.startswith("_"):
            yield node.name, node, False
        elif isinstance(node, ast.ClassDef) and not node.name.startswith("_"):
            for item in node.body:
                if isinstance(item, functions) and not item.name.startswith("_"):
                    yield f"{node.name}.{item.name}", item, True


def has_parameters_section(docstring: str | None) -> bool:
    """Whether a docstring holds a numpydoc ``Parameters`` heading (the word, then a line of dashes)."""
    return bool(docstring) and _PARAMETERS_SECTION.search(docstring) is not None


def files(root: Path, patterns) -> list[Path]:
    """The ``.py`` files under ``root`` matched by glob ``patterns``, sorted and without duplicates."""
    found = {p for pattern in patterns for p in root.glob(pattern) if p.is_file()}
    return sorted(found)


def coverage(root: Path, patterns) -> Coverage:
    """Measure the Parameters-section share over the files under ``root`` that ``patterns`` match."""
    total = documented = 0
    missing = []
    for path in files(root, patterns):
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        for name, node, is_method in _candidates(tree):
            if _named_arguments(node, is_method=is_method) < 2:
                continue
            total += 1
            if has_parameters_section(ast.get_docstring(node)):
                documented += 1
            else:
                missing.append(f"{path.relative_to(root)}:{node.lineno} {name}")
    return Coverage(total=total, documented=documented, missing=tuple(missing))


# --- the measurement's own behaviour --------------------------------------------------------------------------------

_SAMPLE = '''
def one(a):
    """No Parameters needed: one argument."""

def two(a, b):
    """Documented.

    Parameters
    ----------
    a : float
        First [s].
    b : float
        Second [Hz].
    """

def bare(a, *, b):
    """Mentions Parameters but has no dashes under it."""

def _private(a, b):
    pass

class Public:
    def method(self, a, b):
        pass

    @staticmethod
    def static(a, b):
        """
        Parameters
        ----------
        a, b : int
        """

    def single(self, a):
        pass

class _Hidden:
    def method(self, a, b):
        pass
'''


def test_measurement_counts_the_right_functions(tmp_path):
    (tmp_path / "m.py").write_text(_SAMPLE, encoding="utf-8")
    got = coverage(tmp_path, ("*.py",))
    assert got.total == 4
    assert got.documented == 2
    assert [m.split(" ")[1] for m in got.missing] == ["bare", "Public.method"]
    assert got.share == 0.5


def test_pure_layers_and_result_types_have_parameters_sections():
    got = coverage(ROOT, PURE_PATTERNS)
    assert got.total > 0
    package = coverage(ROOT, PACKAGE_PATTERNS)
    print(f"\npure layers and result types: {got.documented}/{got.total} = {got.share:.3f}")
    print(f"whole package: {package.documented}/{package.total} = {package.share:.3f}")
    assert got.share >= PURE_MIN_SHARE, "undocumented:\n" + "\n".join(got.missing)


def main(argv=None) -> None:
    """Print the shares for the pure set and for the whole package (``--missing`` lists the undocumented)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--root", type=Path, default=ROOT, help="checkout to measure (default: this one)")
    parser.add_argument("--missing", action="store_true", help="list the functions without a Parameters section")
    options = parser.parse_args(argv)
    for label, patterns in (("pure layers and result types", PURE_PATTERNS), ("whole package", PACKAGE_PATTERNS)):
        got = coverage(options.root, patterns)
        print(f"{label}: {got.documented}/{got.total} = {got.share:.3f}")
        if options.missing:
            for line in got.missing:
                print(f"    {line}")


if __name__ == "__main__":
    main()
