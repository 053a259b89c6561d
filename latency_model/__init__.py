"""latency_model: a discrete-event model of a rotor state feedback data system.

The end-to-end delay of the rotor-state estimate emerges from a byte-exact SimPy
timeline of the hardware of McKillip & Keller (2011) and is then fitted to a pure delay.

The defaults of :class:`Scenario` are the paper's rig (timing only; the scenario files
in ``scenarios/`` add the flap physics and the paper's inputs). A 0.05 s run:

>>> import latency_model as lm
>>> result = lm.run(lm.Scenario(duration_s=0.05))
>>> result.summary["bytes_per_frame"]["slipring"]
65
>>> print(lm.format_summary(result.summary))  # doctest: +ELLIPSIS
scenario ...

The package imports its layers at the top (``python tests/test_layers.py`` shows them), the plots included, so
that every result finds its figures; matplotlib, SciPy, pandas, python-control and Dask load only for a
figure, a fit that needs them, a table or a scheduler.
"""

import os

# One OpenBLAS thread, unless the environment chose a number: set before NumPy loads OpenBLAS (below), which
# otherwise starts a thread per core that spins for a while at start-up (0.04-0.05 s of CPU per process on a
# 2-core machine, and the wall time of a busy one). The tool's matrices and vectors are small: its commands
# and its analysis run BLAS on one thread anyway (threadpoolctl), where threads made a 44,000-point dot
# product take 1 ms instead of 8 us.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from latency_model import plots  # noqa: E402,F401  (registers every figure kind with latency_model.drawing)
from latency_model._version import __version__  # noqa: E402
from latency_model.errors import ScenarioError  # noqa: E402
from latency_model.results import RunResult, format_recommended, format_summary  # noqa: E402
from latency_model.results.run import run  # noqa: E402
from latency_model.runner import Model  # noqa: E402
from latency_model.scenario import Scenario, from_dict, load  # noqa: E402

__all__ = ["Model", "RunResult", "Scenario", "ScenarioError", "format_recommended", "format_summary", "from_dict",
           "load", "run", "__version__"]
