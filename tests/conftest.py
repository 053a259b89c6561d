import os
from pathlib import Path

# One BLAS thread in the test process and in the CLI, sweep and notebook processes it starts
# (inherited): serial or under xdist (`-n 2`) the tests share two cores with those processes, and
# OpenBLAS's spinning threads made the block matrix products of latency_model.dsp and the loop
# eigenvalues 10-80 times slower side by side (the package's analysis limits itself the same way,
# results/run.py). Set before numpy is first imported, so it holds in this process too.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import pytest  # noqa: E402
from hypothesis import settings  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"
PAPER = SCENARIOS / "paper_2011.toml"

# Derandomised and without an example database: every run, serial or under xdist, draws the same
# examples, and no worker reads what another wrote.
settings.register_profile("default", deadline=None, max_examples=40, derandomize=True, database=None)
settings.register_profile("ci", deadline=None, max_examples=60, derandomize=True, database=None)
settings.load_profile("ci" if os.environ.get("CI") else "default")

#: Parametrised cases over ~5 s of a test whose other cases are quick, by test and case id: a marker
#: on the function would take the quick cases out of the quick loop too.
SLOW_CASES = {
    # the varying-speed history: 1.6 s of flap at the 250 us step, window of 64 and 5000 steps
    "tests/physics/test_flap.py::test_windowed_history_matches_the_full_one": {"rpm1-0.00025-64", "rpm1-0.00025-5000"},
}


def pytest_collection_modifyitems(config, items):
    """Mark the :data:`SLOW_CASES` slow; a listed case that is not collected while two or more
    cases of its test are (a renamed parameter) is a usage error, not a quick case gone slow."""
    collected = {}
    for item in items:
        test, _, case = item.nodeid.partition("[")
        if test in SLOW_CASES:
            collected.setdefault(test, set()).add(case.removesuffix("]"))
            if case.removesuffix("]") in SLOW_CASES[test]:
                item.add_marker(pytest.mark.slow)
    for test, cases in collected.items():
        missing = SLOW_CASES[test] - cases
        if missing and len(cases) >= 2:
            raise pytest.UsageError(f"tests/conftest.py SLOW_CASES: {test} has no case {sorted(missing)}")


@pytest.fixture(scope="session")
def paper_path():
    return PAPER


def _children() -> set[int]:
    """This process's child processes, zombies included (Linux: /proc/self/task/*/children)."""
    out = set()
    for f in Path("/proc/self/task").glob("*/children"):
        out |= {int(p) for p in f.read_text().split()}
    return out


@pytest.fixture
def children():
    """A function giving this process's child processes (zombies included); skips where /proc does not list
    them or no child is forked (one CPU, no ``fork``)."""
    from latency_model.results.files import can_fork

    if not can_fork() or not Path("/proc/self/task").exists():
        pytest.skip("needs fork, a second CPU and /proc")
    return _children
