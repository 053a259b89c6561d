"""The scenario's faults as frozen, windowed specs, grouped by what they act on.

:func:`schedule` turns ``Scenario.faults`` into a :class:`FaultPlan`: one
:class:`ScheduledFault` per entry, with its window ``[start_s, end_s)`` resolved (no
``duration_s``: to the end of the run, ``end_s = inf``), its target resolved (``databus``
is the first hub port) and its own random generator,
``numpy.random.default_rng([seed, 7, index])`` (7: the issue's number, so that no other
stream of the run can coincide with it). A fault draws only from its own generator,
never from the run's: a scenario without faults is bit-identical to one from before
faults existed, and the same seed and faults give the same outputs.

:func:`rpm_breakpoints` is the rotor-speed schedule with the ``rpm_step`` and
``rpm_ramp`` faults applied (pure function of the breakpoints).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from latency_model.faults.spec import resolve_link

#: The stream tag of fault generators: ``default_rng([seed, FAULT_STREAM, index])``.
FAULT_STREAM = 7
#: An rpm step is a linear ramp this long [s]: a rotor cannot change speed in no time, and
#: the rotor-speed schedule needs strictly increasing breakpoints. 1 ms is a third of a
#: sample period at 300 rpm and 64 samples/rev, so the step is complete by the next sample.
RPM_STEP_S = 1.0e-3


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

    def rng(self) -> np.random.Generator:
        """A new generator of this fault's own stream (call once per injector)."""
        return np.random.default_rng(list(self.seed))

    def active(self, t_s: float) -> bool:
        """Whether ``t_s`` is in the window [s]."""
        return self.start_s <= t_s < self.end_s


@dataclass(frozen=True)
class FaultPlan:
    """Every fault of a run, by what it acts on (each tuple in scenario order)."""

    faults: tuple[ScheduledFault, ...] = ()

    def of(self, prefix: str) -> tuple[ScheduledFault, ...]:
        """The faults whose kind starts with ``prefix`` (``"sensor_"``, ``"board_"``, ``"rev_"``, ...)."""
        return tuple(f for f in self.faults if f.kind.startswith(prefix))

    @property
    def link(self) -> tuple[ScheduledFault, ...]:
        return tuple(f for f in self.faults if f.kind.startswith("link_") or f.kind == "baud_mismatch")

    def __bool__(self) -> bool:
        return bool(self.faults)


def schedule(scn) -> FaultPlan:
    """The :class:`FaultPlan` of scenario ``scn`` (empty without ``[[faults]]``)."""
    out = []
    for i, f in enumerate(scn.faults):
        end = math.inf if f.duration_s is None else f.start_s + f.duration_s
        target = resolve_link(scn, f.target) if f.TARGET == "link" else f.target
        out.append(ScheduledFault(index=i, kind=f.kind, target=target, start_s=float(f.start_s), end_s=end,
                                  channel=getattr(f, "channel", None), value=getattr(f, "value", None),
                                  rate=getattr(f, "rate", None), delay_s=getattr(f, "delay_s", None),
                                  seed=(int(scn.seed), FAULT_STREAM, i)))
    return FaultPlan(tuple(out))


def _rpm_at(pts, t: float) -> float:
    """The piecewise-linear speed of breakpoints ``pts`` at ``t`` (held outside them) [rpm]."""
    ts = [p[0] for p in pts]
    return float(np.interp(t, ts, [p[1] for p in pts]))


def rpm_breakpoints(base, faults) -> list[tuple[float, float]]:
    """The rotor-speed breakpoints ``base`` [(t_s, rpm)] with the rotor faults applied in order.

    * ``rpm_step``: the speed goes from its value at ``start_s`` to ``value`` over
      :data:`RPM_STEP_S`, stays there to ``end_s``, and (a finite window) returns over
      another :data:`RPM_STEP_S` to what the schedule then is;
    * ``rpm_ramp``: a linear ramp from the speed at ``start_s`` to ``value`` at
      ``end_s = start_s + duration_s``, then held at ``value``.

    A speed that follows a profile of its own afterwards (``rotor.rpm_profile``) is
    overridden for the window and, for a step with a finite window, resumes after it.
    """
    pts = [(float(t), float(r)) for t, r in base]
    for f in faults:
        a = f.start_s
        if f.kind == "rpm_step":
            b, back = f.end_s, math.isfinite(f.end_s)
            new = [(a, _rpm_at(pts, a)), (a + RPM_STEP_S, f.value)]
            if back:
                b = max(b, a + 2 * RPM_STEP_S)
                new += [(b, f.value), (b + RPM_STEP_S, _rpm_at(pts, b + RPM_STEP_S))]
                tail = [p for p in pts if p[0] > b + RPM_STEP_S]
            else:
                tail = []
        elif f.kind == "rpm_ramp":
            new = [(a, _rpm_at(pts, a)), (f.end_s, f.value)]
            tail = []
        else:
            raise ValueError(f"faults[{f.index}].kind = {f.kind!r}: not a rotor fault; allowed 'rpm_step', 'rpm_ramp'")
        head = [p for p in pts if p[0] < a]
        pts = head + new + tail
    return pts
