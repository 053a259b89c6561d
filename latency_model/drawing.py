"""Where a result finds the function that draws it.

Computing and drawing live in different layers: a result type (:class:`~latency_model.results.run.RunResult`,
:class:`~latency_model.delay.report.DelayReport`) sits below :mod:`latency_model.plots` and never imports it.
The plots layer registers one drawing function per figure kind here (:func:`drawer`); a result's ``plot``
method asks for its kind by name (:func:`draw`). Importing :mod:`latency_model` (the package) imports the
plots, so every kind is registered before any result exists.

A drawing function takes the result first and only the keywords it names: an unknown keyword is a
``TypeError`` from Python itself, never silently dropped.
"""

from __future__ import annotations

from typing import Callable

_DRAWERS: dict[str, Callable] = {}


def drawer(kind: str) -> Callable[[Callable], Callable]:
    """Register the decorated function as the one that draws figures of ``kind``.

    Parameters
    ----------
    kind : str
        The figure's name, e.g. ``"timeline"``, ``"delay_report"``, ``"physics_pngs"``; one function a kind.

    Returns
    -------
    callable
        A decorator that registers its function and returns it unchanged.
    """
    def register(fn: Callable) -> Callable:
        if _DRAWERS.get(kind, fn) is not fn:
            raise ValueError(f"drawer {kind!r}: already registered by {_DRAWERS[kind].__module__}")
        _DRAWERS[kind] = fn
        return fn
    return register


def draw(kind: str, result, /, **kwargs):
    """Draw ``result`` as a figure of ``kind`` with the registered function (its return value).

    Parameters
    ----------
    kind : str
        A registered kind (:func:`kinds`).
    result : object
        What to draw (a run's result, a delay report, ...).
    **kwargs
        The drawing function's own keywords; an unknown one raises ``TypeError``.

    Raises
    ------
    ValueError
        When no function draws ``kind``.
    """
    try:
        fn = _DRAWERS[kind]
    except KeyError:
        raise ValueError(f"kind = {kind!r}: no figure of that kind (registered: {', '.join(kinds()) or 'none'}; "
                         f"import latency_model to register the plots)") from None
    return fn(result, **kwargs)


def kinds() -> list[str]:
    """The registered figure kinds, sorted."""
    return sorted(_DRAWERS)
