"""The ``[[faults]]`` list of a scenario: one pydantic model per fault kind.

Each entry has a ``kind`` (the discriminator), a ``target``, a ``start_s`` and an
optional ``duration_s`` (default: to the end of the run), and the fields of its kind
and only those (extra keys are refused, with the allowed ones named). Numbers are
finite and booleans are not numbers, as everywhere in a scenario
(:class:`latency_model.strict.StrictModel`, the base of the scenario's sections too).

Whether a target exists is a property of the whole scenario (its boards, ports and
channels): :func:`check_faults` checks it, called by ``Scenario``'s validator, with
one-line errors that name the key (``faults[2].target``), the value and what is allowed.
"""

from __future__ import annotations

import math
import typing
from typing import Annotated, Literal

from pydantic import BaseModel, BeforeValidator, Field, field_validator

from latency_model.strict import StrictModel

#: Longest window start or duration [s]: the longest run (``duration_s`` <= 3600) and more.
MAX_TIME_S = 1.0e5
#: Shortest fault window or ramp [s]: a nanosecond, shorter than a bit at the fastest UART
#: (50 ns at 20 Mbaud) and long enough that ``start_s + duration_s`` is later than
#: ``start_s`` at every allowed start (1e-300 s would add nothing, and a ramp of no length
#: has no slope).
MIN_WINDOW_S = 1.0e-9
#: Slowest turning rotor speed a speed fault may set [rpm] (0 stops the rotor), as
#: ``rotor.rpm`` (:data:`latency_model.scenario.MIN_TURNING_RPM`).
MIN_TURNING_RPM = 0.01
#: Bound on a sensor fault's value, in its own unit ([g], [g/s], [g RMS], hub: [count]):
#: far beyond any accelerometer's full scale, so nothing overflows.
MAX_SENSOR_VALUE = 1.0e4
#: Most faults in one scenario (a sanity bound on the schedule's size).
MAX_FAULTS = 256


class _Fault(StrictModel):
    """Fields every fault has. Strict, finite, closed (:class:`~latency_model.strict.StrictModel`)."""

    target: str = Field(min_length=1, max_length=64, description="what fails: a board name, 'hub', a link "
                        "name ('slipring', 'databus' or a port name), 'rev', 'rotor' or 'host'")
    start_s: float = Field(ge=0, le=MAX_TIME_S, description="start of the fault's window [s]")
    duration_s: float | None = Field(None, ge=MIN_WINDOW_S, le=MAX_TIME_S,
                                     description="length of the window [s], 1 ns to 1e5 s; default to the end "
                                                 "of the run")

    #: Which targets the kind takes: "sensor" (a board or 'hub'), "board", "link", "rev",
    #: "rotor", "host".
    TARGET: typing.ClassVar[str] = ""
    #: The state of its target the kind sets at its window's edges (None: none): two faults
    #: that set one state of one target must not overlap, or the end of one would undo the
    #: other while it still runs (:func:`check_faults`).
    STATE: typing.ClassVar[str | None] = None


Channel = Field(None, ge=0, le=63, description="channel index on the target (its A/D items in packet "
                                               "order); default every channel")
Rate = Annotated[float, Field(ge=0, le=1)]


class SensorStuck(_Fault):
    """Counts frozen at their value at ``start_s`` (the first sample of the window)."""
    TARGET = "sensor"
    kind: Literal["sensor_stuck"]
    channel: int | None = Channel


class SensorDropout(_Fault):
    """Counts read 0: the A/D input open, pulled to the rail."""
    TARGET = "sensor"
    kind: Literal["sensor_dropout"]
    channel: int | None = Channel


class SensorBias(_Fault):
    """A step bias of ``value`` [g] (hub: [count])."""
    TARGET = "sensor"
    kind: Literal["sensor_bias"]
    channel: int | None = Channel
    value: float = Field(ge=-MAX_SENSOR_VALUE, le=MAX_SENSOR_VALUE, description="bias [g] (hub: [count])")


class SensorDrift(_Fault):
    """A bias growing at ``value`` [g/s] (hub: [count/s]) from ``start_s``."""
    TARGET = "sensor"
    kind: Literal["sensor_drift"]
    channel: int | None = Channel
    value: float = Field(ge=-MAX_SENSOR_VALUE, le=MAX_SENSOR_VALUE, description="drift rate [g/s] (hub: [count/s])")


class SensorNoise(_Fault):
    """Added white noise of ``value`` [g RMS] (hub: [count RMS]), from the fault's own generator."""
    TARGET = "sensor"
    kind: Literal["sensor_noise"]
    channel: int | None = Channel
    value: float = Field(ge=0, le=MAX_SENSOR_VALUE, description="noise [g RMS] (hub: [count RMS])")


class SensorSaturation(_Fault):
    """Readings clipped to ``±value`` [g] (hub: ``±value`` counts about mid-scale): a reduced full scale."""
    TARGET = "sensor"
    kind: Literal["sensor_saturation"]
    channel: int | None = Channel
    value: float = Field(gt=0, le=MAX_SENSOR_VALUE, description="reduced full scale [g] (hub: [count])")


class BoardDead(_Fault):
    """The board is silent for the window (without power: ``Board.power(False)``)."""
    TARGET = "board"
    STATE = "alive"
    kind: Literal["board_dead"]


class BoardIntermittent(_Fault):
    """Each request in the window goes unanswered with probability ``rate``."""
    TARGET = "board"
    kind: Literal["board_intermittent"]
    rate: Rate = Field(description="probability that a request gets no reply [-]")


class BoardLate(_Fault):
    """Replies leave ``delay_s`` later (the board's command handling ``delay_s`` longer for the window)."""
    TARGET = "board"
    STATE = "command_handling_s"
    kind: Literal["board_late"]
    delay_s: float = Field(ge=0, le=1.0, description="extra reply delay [s]")


class BoardReset(_Fault):
    """The board reboots: dead for ``duration_s`` (required: the reboot time), then ``Board.reset()``."""
    TARGET = "board"
    STATE = "alive"
    kind: Literal["board_reset"]
    duration_s: float = Field(ge=MIN_WINDOW_S, le=MAX_TIME_S, description="reboot time [s], 1 ns to 1e5 s")


class BoardCorrupt(_Fault):
    """Each byte of the board's replies is XORed with a nonzero random mask with probability ``rate``."""
    TARGET = "board"
    kind: Literal["board_corrupt"]
    rate: Rate = Field(description="probability per reply byte [-]")


class LinkBer(_Fault):
    """Each bit of each character flips with probability ``rate`` (bit error rate)."""
    TARGET = "link"
    kind: Literal["link_ber"]
    rate: float = Field(ge=0, le=0.5, description="bit error rate [-]")


class LinkDrop(_Fault):
    """Each byte is lost with probability ``rate``."""
    TARGET = "link"
    kind: Literal["link_drop"]
    rate: Rate = Field(description="probability per byte [-]")


class LinkInsert(_Fault):
    """After each byte, a random byte is inserted with probability ``rate``."""
    TARGET = "link"
    kind: Literal["link_insert"]
    rate: Rate = Field(description="probability per byte [-]")


class LinkFraming(_Fault):
    """Each byte is received with a framing error (discarded by the driver) with probability ``rate``."""
    TARGET = "link"
    kind: Literal["link_framing"]
    rate: Rate = Field(description="probability per byte [-]")


class BaudMismatch(_Fault):
    """The receiver's baud is ``(1 + value)`` times the sender's: it resamples every character."""
    TARGET = "link"
    kind: Literal["baud_mismatch"]
    value: float = Field(gt=-0.5, lt=0.5, description="receiver baud / sender baud - 1 [-]")


class RevLost(_Fault):
    """No 1/rev edges in the window."""
    TARGET = "rev"
    kind: Literal["rev_lost"]


class RevSpurious(_Fault):
    """Extra 1/rev edges at random instants, a Poisson process of ``rate`` [1/s]."""
    TARGET = "rev"
    kind: Literal["rev_spurious"]
    rate: float = Field(gt=0, le=1e4, description="mean rate of spurious edges [1/s]")


class RevDoubled(_Fault):
    """Each edge is followed by a second one ``delay_s`` later (contact bounce)."""
    TARGET = "rev"
    kind: Literal["rev_doubled"]
    delay_s: float = Field(ge=MIN_WINDOW_S, le=1.0, description="delay of the second edge [s], 1 ns to 1 s")


class RevJitter(_Fault):
    """Each edge is delayed by ``abs(N(0, value))`` [s]."""
    TARGET = "rev"
    kind: Literal["rev_jitter"]
    value: float = Field(ge=0, le=1.0, description="RMS of the delay's normal variate [s]")


def _turning_rpm(v: float) -> float:
    if 0 < v < MIN_TURNING_RPM:
        raise ValueError(f"allowed 0 (stopped) or {MIN_TURNING_RPM:g} to 3000 rpm")
    return v


class RpmStep(_Fault):
    """The rotor speed steps to ``value`` [rpm] at ``start_s`` (back at the end of the window if ``duration_s``)."""
    TARGET = "rotor"
    kind: Literal["rpm_step"]
    value: float = Field(ge=0, le=3000, description="rotor speed after the step [rpm]: 0 or 0.01 to 3000")

    @field_validator("value")
    @classmethod
    def _turning(cls, v: float) -> float:
        return _turning_rpm(v)


class RpmRamp(_Fault):
    """A linear ramp of the rotor speed to ``value`` [rpm] over ``duration_s`` (required), then held."""
    TARGET = "rotor"
    kind: Literal["rpm_ramp"]
    value: float = Field(ge=0, le=3000, description="rotor speed at the end of the ramp [rpm]: 0 or 0.01 to 3000")

    @field_validator("value")
    @classmethod
    def _turning(cls, v: float) -> float:
        return _turning_rpm(v)
    duration_s: float = Field(ge=MIN_WINDOW_S, le=MAX_TIME_S, description="ramp time [s], 1 ns to 1e5 s")


class HostOverload(_Fault):
    """The host's compute time per frame is ``value`` [s] during the window."""
    TARGET = "host"
    STATE = "compute_s"
    kind: Literal["host_overload"]
    value: float = Field(ge=0, le=1.0, description="compute time per frame [s]")


FAULT_MODELS = (SensorStuck, SensorDropout, SensorBias, SensorDrift, SensorNoise, SensorSaturation,
                BoardDead, BoardIntermittent, BoardLate, BoardReset, BoardCorrupt,
                LinkBer, LinkDrop, LinkInsert, LinkFraming, BaudMismatch,
                RevLost, RevSpurious, RevDoubled, RevJitter, RpmStep, RpmRamp, HostOverload)
#: Every fault kind, in the order of the documentation's table (the failure-study guide).
KINDS = tuple(typing.get_args(m.model_fields["kind"].annotation)[0] for m in FAULT_MODELS)


def _has_a_kind(v):
    """Refuse, in one line, a fault that is not a table or has no known ``kind`` (before
    the union tries its members)."""
    allowed = ", ".join(repr(k) for k in KINDS)
    if not isinstance(v, dict):
        if isinstance(v, BaseModel):
            return v
        raise ValueError(f"expected a table with a kind (one of {allowed})")
    if "kind" not in v:
        raise ValueError(f"kind: required key is missing; allowed {allowed}")
    if v["kind"] not in KINDS:
        shown = repr(v["kind"])
        raise ValueError(f"kind = {shown if len(shown) <= 40 else shown[:37] + '...'}: allowed {allowed}")
    return v


FaultSpec = Annotated[typing.Union[FAULT_MODELS], Field(discriminator="kind"), BeforeValidator(_has_a_kind)]


def link_names(scn) -> list[str]:
    """The link names a fault may target: every hub port, ``databus`` (the first port, when
    no port has that name) and ``slipring``."""
    ports = [p.name for p in scn.hub.ports]
    return ports + ([] if "databus" in ports else ["databus"]) + ["slipring"]


def resolve_link(scn, name: str) -> str:
    """The link a target names: ``databus`` is the first port when no port has that name."""
    ports = [p.name for p in scn.hub.ports]
    if name == "databus" and "databus" not in ports:
        return ports[0]
    return name


def _q(names) -> str:
    return ", ".join(repr(n) for n in names) if names else "(none)"


def check_faults(scn) -> None:
    """Check every fault's target, channel and window against the scenario ``scn``.

    Raises
    ------
    ValueError
        The first problem, one line naming the key (``faults[2].target``), the value and
        what is allowed.
    """
    boards = [b.name for b in scn.boards]
    allowed = {"sensor": boards + ["hub"], "board": boards, "link": link_names(scn),
               "rev": ["rev"], "rotor": ["rotor"], "host": ["host"]}
    what = {"sensor": "a board or 'hub'", "board": "a board", "link": "a link", "rev": "the 1/rev pickup",
            "rotor": "the rotor", "host": "the host"}
    if len(scn.faults) > MAX_FAULTS:
        raise ValueError(f"faults: {len(scn.faults)} entries; allowed at most {MAX_FAULTS}")
    for i, f in enumerate(scn.faults):
        key = f"faults[{i}]"
        ok = allowed[f.TARGET]
        if f.target not in ok:
            raise ValueError(f"{key}.target = {f.target!r}: kind {f.kind!r} needs {what[f.TARGET]}; "
                             f"allowed {_q(ok)}")
        if f.start_s >= scn.duration_s:
            raise ValueError(f"{key}.start_s = {f.start_s!r}: the window must start before the run ends "
                             f"(duration_s = {scn.duration_s:g} s)")
        ch = getattr(f, "channel", None)
        if ch is not None:
            n = scn.hub.channels if f.target == "hub" else next(b.channels for b in scn.boards
                                                                  if b.name == f.target)
            if ch >= n:
                raise ValueError(f"{key}.channel = {ch}: {f.target!r} has {n} channels; allowed 0 to {n - 1}")
    _check_overlaps(scn)


def _check_overlaps(scn) -> None:
    """Refuse two faults that set the same state of one target (``STATE``) in overlapping windows."""
    seen: dict = {}
    for i, f in enumerate(scn.faults):
        attr = f.STATE
        if attr is None:
            continue
        start = float(f.start_s)
        end = math.inf if f.duration_s is None else start + float(f.duration_s)
        for j, (s0, e0) in seen.get((f.target, attr), []):
            if start < e0 and s0 < end:
                raise ValueError(f"faults[{i}]: {f.kind!r} on {f.target!r} from {start:g} s overlaps faults[{j}] "
                                 f"({scn.faults[j].kind!r}, {s0:g} to {e0:g} s): both set its {attr}; allowed: "
                                 f"windows that do not overlap")
        seen.setdefault((f.target, attr), []).append((i, (start, end)))
