"""The notebooks, executed once for both the tests and the site.

``tests/test_notebooks.py`` and the documentation build both need every notebook executed; run one
after the other (as CI does) they would execute each twice. Each executed copy is kept under
``build/notebooks/`` with a key: the SHA-256 of the notebook, of every source file of the package and
of every shipped scenario. A copy whose key matches is used as it is; any other is executed anew
(nbclient; a cell that raises fails the test or the build, and nothing is kept). ``docs/notebooks``
is a link to that folder, filled before MkDocs collects its files.
"""

from __future__ import annotations

import hashlib
import os
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
NOTEBOOKS = ROOT / "notebooks"
CACHE = ROOT / "build" / "notebooks"
#: Where the key is kept in an executed copy's metadata.
KEY = "latency_model_source_key"


def source_key(notebook: Path) -> str:
    """SHA-256 of the notebook, the package's sources and the shipped scenarios (hex)."""
    h = hashlib.sha256()
    files = [notebook, *sorted((ROOT / "latency_model").rglob("*.py")), *sorted((ROOT / "scenarios").glob("*"))]
    for f in files:
        h.update(str(f.relative_to(ROOT)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def executed(notebook: Path, *, timeout_s: float = 900.0):
    """The notebook executed (an ``nbformat`` node): the cached copy when its key matches, else run now.

    Parameters
    ----------
    notebook : Path
        A notebook under ``notebooks/``.
    timeout_s : float
        Longest any one cell may run [s].
    """
    import nbformat
    from nbclient import NotebookClient

    key = source_key(notebook)
    cached = CACHE / notebook.name
    if cached.exists():
        nb = nbformat.read(cached, as_version=4)
        if nb.metadata.get(KEY) == key:
            return nb
    nb = nbformat.read(notebook, as_version=4)
    NotebookClient(nb, timeout=timeout_s, kernel_name="python3",
                   resources={"metadata": {"path": str(notebook.parent)}}).execute()
    nb.metadata[KEY] = key
    CACHE.mkdir(parents=True, exist_ok=True)
    tmp = cached.with_suffix(f".{os.getpid()}.tmp")
    nbformat.write(nb, tmp)
    tmp.replace(cached)
    return nb


def on_pre_build(config, **kwargs) -> None:
    """Execute (or reuse) every notebook before MkDocs collects the files, two at a time (each in its
    own kernel process; the threads only wait on them)."""
    with ThreadPoolExecutor(max_workers=min(2, os.cpu_count() or 1)) as pool:
        list(pool.map(executed, sorted(NOTEBOOKS.glob("*.ipynb"))))
