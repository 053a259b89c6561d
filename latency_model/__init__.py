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

Importing the package is cheap: the names below load their modules (pydantic, SimPy,
NumPy, SciPy, pandas) on first use (PEP 562), so ``latency-model --help`` does not pay
for them. matplotlib, python-control and Dask load only for a plot, a transfer-function
export or a scheduler.
"""

from latency_model._version import __version__

# public name -> submodule that defines it
_LAZY = {
    "Model": "runner",
    "run": "runner",
    "RunResult": "results",
    "format_summary": "results",
    "format_recommended": "results",
    "Scenario": "scenario",
    "ScenarioError": "scenario",
    "from_dict": "scenario",
    "load": "scenario",
}

__all__ = ["Model", "RunResult", "Scenario", "ScenarioError", "format_recommended", "format_summary", "from_dict",
           "load", "run", "__version__"]


def __getattr__(name: str):
    try:
        module = _LAZY[name]
    except KeyError:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None
    from importlib import import_module

    value = getattr(import_module(f".{module}", __name__), name)
    globals()[name] = value  # later lookups skip this function
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
