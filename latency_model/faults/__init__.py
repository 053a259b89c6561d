"""Fault injection: the ``[[faults]]`` list of a scenario, and its injectors.

:mod:`.spec` holds the scenario models (one per fault kind, validated with the rest of
the scenario), :mod:`.schedule` turns them into frozen, windowed specs, and
:mod:`.inject` wires the injectors into a built :class:`~latency_model.runner.Model`.
The line faults themselves live with the link (:mod:`latency_model.components.links`),
the 1/rev faults with the pulse source (:mod:`latency_model.components.rev_source`).

This package's ``__init__`` imports nothing: :mod:`latency_model.scenario` imports
:mod:`.spec` without pulling in the components.
"""
