"""The scenario's faults as frozen, windowed specs, ready for their injectors.

:func:`schedule` turns ``Scenario.faults`` into a :class:`FaultPlan`: one
:class:`ScheduledFault` per entry, with its window ``[start_s, end_s)`` resolved (no
``duration_s``: to the end of the run, ``end_s = inf``), its target resolved (``databus``
is the first hub port) and its own random generator,
``numpy.random.default_rng([seed, FAULT_STREAM, index])``. A fault draws only from its
own generator, never from the run's: a scenario without faults is bit-identical to one
without the key, and the same seed and faults give the same outputs.

What each kind does is its injector's (:data:`latency_model.faults.inject.INJECTORS`);
the runner hands the plan's faults to the three stages of :mod:`latency_model.faults.inject`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from latency_model.faults.spec import resolve_link

#: The stream tag of fault generators: ``default_rng([seed, FAULT_STREAM, index])``. The
#: run's own generator is ``default_rng(seed)``, so no fault's stream is the run's.
FAULT_STREAM = 7


@dataclass(frozen=True, kw_only=True, slots=True)
class ScheduledFault:
    """One fault of the scenario, ready to inject.

    Attributes
    ----------
    index : int
        Its position in ``Scenario.faults`` (the key ``faults[index]`` of messages).
    kind : str
        One of :data:`latency_model.faults.spec.KINDS`.
    target : str
        The board, ``hub``, link (resolved: a port name or ``slipring``), ``rev``,
        ``rotor`` or ``host``.
    start_s, end_s : float
        The window ``[start_s, end_s)`` [s]; ``end_s`` is inf for a fault to the end of the run.
    channel : int or None
        Sensor faults: the channel (None: all).
    value, rate, delay_s : float or None
        The kind's parameters, in the units of :mod:`latency_model.faults.spec`.
    seed : tuple of int
        ``(scenario seed, FAULT_STREAM, index)``: :meth:`rng` makes the generator from it.
    spec : object
        The validated scenario entry (its :mod:`latency_model.faults.spec` model), for a
        kind's fields other than the ones above.
    """

    index: int
    kind: str
    target: str
    start_s: float
    end_s: float
    channel: int | None = None
    value: float | None = None
    rate: float | None = None
    delay_s: float | None = None
    seed: tuple = field(default=())
    spec: object = field(default=None, compare=False)

    def rng(self) -> np.random.Generator:
        """A new generator of this fault's own stream (call once per injector)."""
        return np.random.default_rng(list(self.seed))

    def active(self, t_s: float) -> bool:
        """Whether ``t_s`` is in the window [s]."""
        return self.start_s <= t_s < self.end_s


@dataclass(frozen=True)
class FaultPlan:
    """Every fault of a run, in scenario order (empty: nothing is injected).

    Attributes
    ----------
    faults : tuple of ScheduledFault
    """

    faults: tuple[ScheduledFault, ...] = ()

    def __bool__(self) -> bool:
        return bool(self.faults)


def schedule(scn) -> FaultPlan:
    """The :class:`FaultPlan` of a scenario.

    Parameters
    ----------
    scn : Scenario
        Its ``faults``, ``seed`` and hub ports (to resolve ``databus``).

    Returns
    -------
    FaultPlan
        Empty without ``[[faults]]``.
    """
    out = []
    for i, f in enumerate(scn.faults):
        end = math.inf if f.duration_s is None else f.start_s + f.duration_s
        target = resolve_link(scn, f.target) if f.TARGET == "link" else f.target
        out.append(ScheduledFault(index=i, kind=f.kind, target=target, start_s=float(f.start_s), end_s=end,
                                  channel=getattr(f, "channel", None), value=getattr(f, "value", None),
                                  rate=getattr(f, "rate", None), delay_s=getattr(f, "delay_s", None),
                                  seed=(int(scn.seed), FAULT_STREAM, i), spec=f))
    return FaultPlan(tuple(out))
