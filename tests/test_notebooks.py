"""The notebooks are executed: a broken notebook, or one whose figures do not show, is a failing test."""

from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))
#: Figures each notebook displays inline (image/png outputs); notebooks not listed need none.
FIGURES = {"01_sample_cycle.ipynb": 2, "02_paper_reproduction.ipynb": 6, "03_delay_table.ipynb": 2,
           "04_full_rotor.ipynb": 3,
           "05_budget_studies.ipynb": 2,
           "06_faults.ipynb": 4,
           "07_closed_loop.ipynb": 5}


def _outputs(nb):
    return [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]


def n_figures(nb) -> int:
    """How many inline PNG images the executed notebook shows."""
    return sum("image/png" in o.get("data", {}) for o in _outputs(nb))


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
    nb = nbformat.read(path, as_version=4)
    NotebookClient(nb, timeout=600, kernel_name="python3",
                   resources={"metadata": {"path": str(path.parent)}}).execute()
    errors = [o for o in _outputs(nb) if o.get("output_type") == "error"]
    assert not errors
    assert n_figures(nb) == FIGURES.get(path.name, 0), f"{path.name}: {n_figures(nb)} figures shown"
