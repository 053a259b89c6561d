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

from latency_model import plots  # noqa: F401  (registers every figure kind with latency_model.drawing)
from latency_model._version import __version__
from latency_model.errors import ScenarioError
from latency_model.results import RunResult, format_recommended, format_summary
from latency_model.results.run import run
from latency_model.runner import Model
from latency_model.scenario import Scenario, from_dict, load

__all__ = ["Model", "RunResult", "Scenario", "ScenarioError", "format_recommended", "format_summary", "from_dict",
           "load", "run", "__version__"]
