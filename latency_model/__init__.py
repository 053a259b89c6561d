"""latency_model: a discrete-event model of a rotor state feedback data system.

The end-to-end delay of the rotor-state estimate emerges from a byte-exact SimPy
timeline of the hardware of McKillip & Keller (2011) and is then fitted to a pure delay.

>>> import latency_model as lm
>>> result = lm.run("scenarios/paper_2011.toml")          # doctest: +SKIP
>>> print(lm.format_summary(result.summary))              # doctest: +SKIP
"""

from .results import RunResult, format_summary
from .runner import Model, run
from .scenario import Scenario, ScenarioError, from_dict, load

__all__ = ["Model", "RunResult", "Scenario", "ScenarioError", "format_summary", "from_dict", "load", "run"]
__version__ = "0.1.0"
