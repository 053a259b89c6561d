"""Fault injection: the ``[[faults]]`` list of a scenario, and its injectors.

:mod:`.spec` holds the scenario models (one per fault kind, validated with the rest of
the scenario), :mod:`.schedule` turns them into frozen, windowed specs, and
:mod:`.inject` holds the registry of injectors (kind -> injector), which act on the model
through the components' public hooks: the rotor-speed breakpoints before the build, the
signal source, and the built components (links, boards, host, the 1/rev pickup).

This package's ``__init__`` imports nothing: :mod:`latency_model.scenario` imports
:mod:`.spec` without pulling in the components.
"""
