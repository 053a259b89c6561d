"""The notebooks are executed: a broken notebook, or one whose figures do not show, is a failing test."""

import importlib.util
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

_spec = importlib.util.spec_from_file_location(
    "executed_notebooks", Path(__file__).resolve().parents[1] / "docs" / "_hooks" / "notebooks.py")
executed_notebooks = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(executed_notebooks)

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))
#: Figures each notebook displays inline (image/png outputs); notebooks not listed need none.
FIGURES = {"01_sample_cycle.ipynb": 2, "02_paper_reproduction.ipynb": 6, "03_delay_table.ipynb": 2,
           "04_full_rotor.ipynb": 3,
           "05_budget_studies.ipynb": 2,
           "06_faults.ipynb": 4,
           "07_closed_loop.ipynb": 5,
           "08_simulation_export.ipynb": 2}


def _outputs(nb):
    return [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]


def n_figures(nb) -> int:
    """How many inline PNG images the executed notebook shows."""
    return sum("image/png" in o.get("data", {}) for o in _outputs(nb))


def test_an_executed_copy_is_keyed_to_the_sources():
    nb_path = NOTEBOOKS[0]
    key = executed_notebooks.source_key(nb_path)
    assert len(key) == 64 and key == executed_notebooks.source_key(nb_path)
    edited = executed_notebooks.ROOT / "build" / "key_test" / nb_path.name  # inside the checkout, as keyed
    edited.parent.mkdir(parents=True, exist_ok=True)
    try:
        edited.write_bytes(nb_path.read_bytes() + b" ")
        assert executed_notebooks.source_key(edited) != key
    finally:
        edited.unlink()


def test_every_figure_notebook_is_listed():
    assert set(FIGURES) <= {p.name for p in NOTEBOOKS}


def test_figure_count_sees_no_figure_in_a_text_only_notebook():
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_code_cell("from matplotlib.figure import Figure\nFigure()")]
    NotebookClient(nb, timeout=120, kernel_name="python3").execute()
    assert n_figures(nb) == 0  # without %matplotlib inline a Figure shows as text, not as an image


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_runs(path):
    # executed here, or the copy the documentation build executed from the same sources
    nb = executed_notebooks.executed(path)
    errors = [o for o in _outputs(nb) if o.get("output_type") == "error"]
    assert not errors
    assert n_figures(nb) == FIGURES.get(path.name, 0), f"{path.name}: {n_figures(nb)} figures shown"
