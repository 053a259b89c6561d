"""Scenario schema, loading, ``--set`` overrides and plain-English validation errors.

A scenario is a TOML file; every key has a unit in its name or docstring and a default
with its source. Unknown keys, wrong types and out-of-range values are errors that
name the key, the value and what is allowed (:class:`ScenarioError`).

Defaults describe the paper's rig (McKillip & Keller 2011). Where the paper is silent
(processing latencies, timer prescaler, rotor radius, ...) the default is an
assumption, marked *assumed* in its description.

Hostile input is refused, never crashed on:

- the file must be a regular file of at most :data:`latency_model.fileio.MAX_FILE_BYTES`, in UTF-8, nested at
  most :data:`MAX_DEPTH` deep (a FIFO, a directory or ``/dev/zero`` is refused before it
  is read, so nothing hangs);
- every number is finite (NaN and inf are refused) and has a stated range: the ranges
  are sanity bounds, wide enough for any what-if, narrow enough that no value makes the
  model divide by zero, overflow, or ask for unbounded memory;
- booleans are not numbers and numbers are not booleans (``blades = true`` and
  ``timing.ideal = 1`` are refused): sections validate in pydantic's strict mode, and a
  boolean given for an integer choice (``stop_bits = true``) is refused too;
- the rig must be physically consistent: accelerometers inside the blade, blade-mounted
  ones outboard of the hinge, a capture timer that can resolve one sample period.

The work a valid scenario asks for (frames, events, memory) is bounded separately,
before a run starts: see :mod:`latency_model.guard`.
"""

# No ``from __future__ import annotations`` here: pydantic would then evaluate every field's annotation from
# its string (compiling each) as the models are defined; evaluated by Python itself, the same fields and
# schemas are built in two thirds of the time (measured), on every start of the program.
import copy
import functools
import math
import tomllib
import typing
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_serializer, model_validator

from latency_model.errors import ScenarioError
from latency_model.faults.spec import MAX_FAULTS, FaultSpec, check_faults
from latency_model.fileio import read_text_bounded
from latency_model.physics.inflow import PittPetersSpec
from latency_model.strict import StrictModel
from latency_model.wire import FCY_PAPER_HZ

#: Deepest nesting of tables and arrays accepted. The schema's deepest key is 4 levels
#: (``boards[1].stations_in[0]``); deeper input is refused before ``tomllib``'s or
#: ``copy.deepcopy``'s recursion can overflow.
MAX_DEPTH = 16
#: How long a run goes on after ``duration_s``, so that the frames in flight can finish [s].
DRAIN_S = 0.05
#: Longest ``rotor.rpm_profile`` [points]: a point every 0.5 s over the longest run.
MAX_PROFILE_POINTS = 7200
#: Bound on a signal's amplitude, value and offset, in its own unit (pitch [deg], rates
#: [deg/s], heave [in/s²]): a sanity bound, far beyond any rotor, so that no input
#: overflows the flap model or the sensors.
MAX_SIGNAL = 1.0e4



#: Slowest turning rotor speed accepted [rpm]: 0 is a stopped rotor; a turning rotor goes at
#: least 0.01 rpm (a rev in 100 min, a rotor turned by hand or on a turning gear for a
#: calibration). Slower speeds are far below what the hub's timer can time (131.6 rpm with
#: the paper's clock, then treated as stopped) and, at 1e-300 rpm, underflow the observer's
#: poles (a division by zero).
MIN_TURNING_RPM = 0.01
#: Fastest rotor speed accepted [rpm]: a 10-rev/s model rotor and more.
MAX_RPM = 3000.0
#: Slowest instruction clock of a board or baud generator [Hz]: 100 kHz. The dsPIC33F runs
#: from 32 kHz on its secondary oscillator, but no UART at the paper's baud rates or
#: observer update can run below 100 kHz; slower clocks underflow the on-board observer's
#: cycle time.
MIN_FCY_HZ = 1.0e5
#: Fastest instruction clock [Hz]: 10 GHz, beyond any microcontroller.
MAX_FCY_HZ = 1.0e10


def _no_control_characters(text: str) -> str:
    """Refuse a name with a control character (a NUL, a newline, a terminal escape): a
    name is printed, written into file contents and compared, and must read as it is."""
    bad = [c for c in text if not c.isprintable()]
    if bad:
        raise ValueError(f"contains the control character {bad[0]!r}; allowed: printable characters only")
    return text


def _rpm_ok(key: str, rpm: float) -> None:
    if 0 < rpm < MIN_TURNING_RPM:
        raise ValueError(f"{key} = {rpm!r}: allowed 0 (stopped) or {MIN_TURNING_RPM:g} to {MAX_RPM:g} rpm")


def _int_choices(ann) -> bool:
    """Whether a field annotation is a choice of whole numbers only (``Literal[1, 2]``, maybe ``| None``)."""
    args = [a for a in typing.get_args(ann) if a is not type(None)]
    if typing.get_origin(ann) is Literal:
        return bool(args) and all(isinstance(a, int) and not isinstance(a, bool) for a in args)
    return bool(args) and any(_int_choices(a) for a in args) and all(
        _int_choices(a) or a is type(None) for a in args)


class _Section(StrictModel):
    """A section of a scenario: strict, finite and closed (:class:`~latency_model.strict.StrictModel`).

    A whole-number choice (``stop_bits``, ``timer_prescale``, ``axes``, ...) refuses a float,
    as an ``int`` key does (``Literal[1, 2]`` would take ``2.0``, since ``2.0 == 2``)."""

    @model_validator(mode="before")
    @classmethod
    def _float_is_not_a_choice(cls, data):
        if isinstance(data, dict):
            for k, v in data.items():
                f = cls.model_fields.get(k) if isinstance(k, str) else None
                if isinstance(v, float) and f is not None and _int_choices(f.annotation):
                    allowed = [a for a in typing.get_args(f.annotation) if a is not None]
                    choices = sorted({c for a in allowed for c in (typing.get_args(a) or (a,))
                                      if isinstance(c, int)})
                    raise ValueError(f"{k} = {v!r}: a float is not allowed here; allowed the whole numbers "
                                     f"{', '.join(map(str, choices))}")
        return data


#: Shortest interval of time a scenario may name apart from 0 [s]: a microsecond, shorter
#: than a bit at the fastest UART; shorter ones underflow the model's arithmetic.
MIN_STEP_S = 1.0e-6

#: Shortest run [s]: a millisecond. Every run has the frame of the trigger at t = 0; a
#: duration of 1e-320 s underflows the sample times (NaN in the A/D counts).
MIN_DURATION_S = 1.0e-3

#: A latency of the firmware or the host [s]: at most 10 ms, longer than any interrupt
#: or observer update on a dsPIC, short enough to stay inside the run's drain.
MAX_LATENCY_S = 0.01

Pos = Annotated[float, Field(gt=0)]
NonNeg = Annotated[float, Field(ge=0)]
Latency = Annotated[float, Field(ge=0, le=MAX_LATENCY_S)]
Signal = Annotated[float, Field(ge=-MAX_SIGNAL, le=MAX_SIGNAL)]


class Rotor(_Section):
    """The rotor and its speed."""

    rpm: float = Field(300.0, ge=0, le=MAX_RPM, description="rotor speed [rpm]: 0 (stopped) or 0.01 to 3000; "
                                                          "paper: 300 rpm nominal")
    rpm_profile: list[Annotated[list[float], Field(min_length=2, max_length=2)]] | None = Field(
        None, max_length=MAX_PROFILE_POINTS,
        description="optional speed schedule [[t_s, rpm], ...], piecewise linear; overrides rpm")
    blades: int = Field(3, ge=1, le=8, description="number of blades; paper: 3")
    pulse_azimuth_deg: float = Field(0.0, ge=0, lt=360, description="blade-1 azimuth of the 1/rev pulse [deg]")
    hinge_offset_in: float = Field(1.3, ge=0, le=600,
                                   description="flap hinge offset from the shaft [in]; paper: 1.3 in")
    radius_in: float = Field(12.0, gt=0, le=600, description="rotor radius [in]; not in the paper: assumed "
                                                             "12 in (sensors reach 7.75 in)")
    lock_number: float = Field(3.69, gt=0, le=20, description="Lock number [-]; paper: 3.69")
    gravity: bool = Field(False, description="blade weight in the flap equation and 1 g in the sensors; the "
                                             "paper's sensor signals have no gravity term")

    @model_validator(mode="after")
    def _profile_ok(self):
        if self.hinge_offset_in >= self.radius_in:
            raise ValueError(f"hinge_offset_in = {self.hinge_offset_in}: must be less than radius_in = "
                             f"{self.radius_in} (the hinge is inside the rotor)")
        if self.rpm_profile is not None:
            if not self.rpm_profile:
                raise ValueError("rpm_profile: give at least one [t_s, rpm] point")
            ts = [p[0] for p in self.rpm_profile]
            for i, (t, rpm) in enumerate(self.rpm_profile):
                if not 0 <= t <= 1e5:
                    raise ValueError(f"rpm_profile[{i}][0] = {t!r}: the time must be within 0 to 1e5 s")
                if not 0 <= rpm <= MAX_RPM:
                    raise ValueError(f"rpm_profile[{i}][1] = {rpm!r}: rpm must be within 0 to {MAX_RPM:g}")
                _rpm_ok(f"rpm_profile[{i}][1]", rpm)
            # Breakpoints closer than a microsecond would make the piecewise-linear speed's
            # slope overflow (and are no schedule a rig could follow).
            for i, (a, b) in enumerate(zip(ts, ts[1:])):
                if not b - a >= MIN_STEP_S:
                    raise ValueError(f"rpm_profile[{i + 1}][0] = {b!r}: times must increase strictly, by at "
                                     f"least {MIN_STEP_S:g} s (previous {a!r})")
        else:
            _rpm_ok("rpm", self.rpm)
        return self

    def breakpoints(self) -> list[tuple[float, float]]:
        return [(float(t), float(r)) for t, r in self.rpm_profile] if self.rpm_profile else [(0.0, self.rpm)]

    @property
    def max_rpm(self) -> float:
        """The fastest speed the rotor reaches [rpm] (piecewise linear: at a breakpoint)."""
        return max(r for _, r in self.breakpoints())


class Clock(_Section):
    """The hub's sample clock, locked to the 1/rev pulse.

    The rev-period timer is a dsPIC33F general-purpose timer: ``timer_bits`` wide, counting
    ``fcy_hz / timer_prescale`` (TCKPS = 1:1, 1:8, 1:64 or 1:256). It is cleared on each
    1/rev edge and stops at its full count when no edge comes. Read that way, the paper's
    two facts about the clock are one fact (the reading, its arithmetic and the
    alternatives are in the budget guide of the documentation, "The hub clock"):

    * a 16-bit timer at 36.8 MHz / 256 = 143.75 kHz holds 0xFFFF ticks = 0.456 s, so it can
      time a rev of any rotor faster than 60 / 0.456 = 131.6 rpm (the paper's 300 rpm is
      28,750 ticks);
    * with no pulse it saturates at 0xFFFF, and 0xFFFF // 64 = 1023 ticks = 7.117 ms is a
      free-running sample rate of 140.5 Hz: the paper's "approximately 140 Hz".

    ``timer_hz``, ``fallback_hz`` and ``min_rpm`` follow from the timer unless given: the
    timer rate is ``fcy_hz / timer_prescale``, the free-running rate is that of the
    saturated count divided by the samples per rev, and a rotation the timer cannot time
    (at or below ``60 * timer_hz / (2**timer_bits - 1)`` rpm) is treated as none. Each can
    be set explicitly (an override of the reading); ``min_rpm`` may only raise the limit.
    """

    samples_per_rev: int = Field(64, ge=1, le=4096, description="samples per revolution; paper: 64")
    fcy_hz: float = Field(FCY_PAPER_HZ, ge=MIN_FCY_HZ, le=1e9,
                          description="hub instruction clock [Hz], 100 kHz to 1 GHz; paper: 36.8 MHz")
    timer_prescale: Literal[1, 8, 64, 256] = Field(
        256, description="rev-period timer prescaler (dsPIC33F TCKPS); assumed 1:256, the reading under which "
                         "the 16-bit timer saturates at the paper's ~140 Hz free-running rate")
    timer_bits: Literal[16, 32] = Field(16, description="rev-period timer width [bit]; paper: a 16-bit timer "
                                                        "(32: a Timer2/3 pair, an alternative reading)")
    timer_hz: float | None = Field(None, gt=0, le=1e9,
                                   description="rev-period timer rate [Hz]; default fcy_hz / timer_prescale "
                                               "(143.75 kHz); set to override the prescaler")
    fallback_hz: float | None = Field(None, gt=0, le=1e5,
                                      description="free-running sample rate with no rotation [Hz]; default "
                                                  "from the saturated timer (140.5 Hz at 64 samples/rev; "
                                                  "paper: about 140 Hz); set to override")
    lost_pulse_factor: float = Field(1.5, gt=1.0, le=100.0,
                                     description="an edge is lost when none comes within this many measured "
                                                 "rev periods of the last one [-]; assumed")
    min_rpm: float | None = Field(None, gt=0, le=3000, description="rotation at or below this is treated as none [rpm]; "
                                                          "default the slowest the timer can time (131.6 rpm)")
    start_locked: bool = Field(True, description="the rotor turned before t = 0, so the hub has measured a rev "
                                                 "period already")

    @model_validator(mode="after")
    def _timer(self):
        # Resolved in place (as Scenario resolves hub.channels); the fields stay plain numbers.
        derived = self.model_fields_set
        if "timer_hz" not in derived or self.timer_hz is None:
            self.__dict__["timer_hz"] = self.fcy_hz / self.timer_prescale
        sat = self.saturation_ticks
        sub = sat // self.samples_per_rev
        if "fallback_hz" not in derived or self.fallback_hz is None:
            if sub == 0:
                raise ValueError(f"samples_per_rev = {self.samples_per_rev}: more than the {sat} ticks of a "
                                 f"saturated {self.timer_bits}-bit timer; set clock.fallback_hz")
            self.__dict__["fallback_hz"] = self.timer_hz / sub
        floor_rpm = self.timer_limit_rpm
        if "min_rpm" not in derived or self.min_rpm is None:
            self.__dict__["min_rpm"] = floor_rpm
        elif self.min_rpm < floor_rpm * (1 - 1e-12):
            raise ValueError(f"min_rpm = {self.min_rpm:g}: below the slowest rotation the {self.timer_bits}-bit "
                             f"timer at {self.timer_hz:g} Hz can time ({floor_rpm:.4g} rpm); allowed >= that")
        return self

    @property
    def saturation_ticks(self) -> int:
        """Full count of the rev-period timer, ``2**timer_bits - 1`` [tick]."""
        return (1 << self.timer_bits) - 1

    @property
    def timer_limit_rpm(self) -> float:
        """Slowest rotor speed the timer can time: a rev of ``saturation_ticks`` reads as none [rpm]."""
        return 60.0 * self.timer_hz / self.saturation_ticks


class Uart(_Section):
    """Serial framing and baud generator; the default for every link."""

    baud: float = Field(256000.0, ge=50, le=20e6, description="requested baud [bit/s]; paper: 256 kbaud")
    data_bits: int = Field(8, ge=5, le=9, description="data bits per character; paper: 8")
    parity: Literal["none", "even", "odd"] = Field("none", description="parity bit per character; paper: none")
    stop_bits: Literal[1, 2] = Field(1, description="stop bits per character [bit]; paper: 1 (8N1, 10 bits a byte)")
    fcy_hz: float = Field(FCY_PAPER_HZ, ge=1e5, le=1e10,
                          description="instruction clock driving the baud generator [Hz]; "
                                                          "paper: 36.8 MHz")
    brg_mode: Literal["best", "brgh0", "brgh1", "exact"] = Field(
        "best", description="baud generator: best of BRGH=0/1, a forced BRGH, or an ideal clock")
    fifo_depth: int = Field(4, ge=1, le=1024, description="UART TX FIFO depth [byte]; dsPIC33F: 4")


class LinkOverride(_Section):
    """Per-link overrides of ``[uart]``; unset keys inherit."""

    baud: float | None = Field(None, ge=50, le=20e6, description="requested baud [bit/s]; default [uart] baud")
    data_bits: int | None = Field(None, ge=5, le=9, description="data bits per character; default [uart] data_bits")
    parity: Literal["none", "even", "odd"] | None = Field(None, description="parity; default [uart] parity")
    stop_bits: Literal[1, 2] | None = Field(None, description="stop bits [bit]; default [uart] stop_bits")
    brg_mode: Literal["best", "brgh0", "brgh1", "exact"] | None = Field(
        None, description="baud generator mode; default [uart] brg_mode")
    fifo_depth: int | None = Field(None, ge=1, le=1024, description="TX FIFO depth [byte]; default [uart] "
                                                                    "fifo_depth")


class Links(_Section):
    """Per-link overrides of ``[uart]``: the databus (the hub's first port) and the slipring."""

    databus: LinkOverride = Field(default_factory=LinkOverride,
                                  description="the half-duplex databus between the hub and the boards")
    slipring: LinkOverride = Field(default_factory=LinkOverride,
                                   description="the full-duplex slipring link from the hub to the host")


_LATENCY_KEYS = ("isr_latency_s", "command_handling_s", "packet_build_s", "bus_turnaround_s",
                 "relay_latency_s")


class Timing(_Section):
    """Processing latencies of the firmware. All assumed: the paper gives none."""

    ideal: bool = Field(False, description="zero every processing latency (here and in [host]); wire times "
                                           "and A/D skew stay")
    isr_latency_s: Latency = Field(1.0e-6, description="interrupt entry to first action [s]; assumed ~37 cycles")
    command_handling_s: Latency = Field(10.0e-6, description="board: command received to reply loaded [s]; assumed")
    packet_build_s: Latency = Field(5.0e-6, description="hub: conversions done to first packet byte [s]; assumed")
    bus_turnaround_s: Latency = Field(5.0e-6, description="databus driver enable/disable gap a new talker "
                                                         "leaves [s]; assumed")
    relay_latency_s: Latency = Field(1.0e-6, description="hub: byte received to byte in slipring TX [s]; assumed")
    reply_timeout_byte_times: float = Field(32.0, gt=0, le=1e6,
                                            description="hub waits this many databus byte times after a request "
                                                        "for the end-of-packet [-]; assumed 1.5 x 21 bytes")
    request_after: Literal["tx_complete", "fifo_loaded"] = Field(
        "tx_complete", description="hub sends the first request when its packet has left the wire (paper) or "
                                   "when the last byte is in the TX FIFO (what-if)")


class Adc(_Section):
    """A/D converters of all boards."""

    conversion_s: Pos = Field(3.0e-6 / 7, le=1e-3,
                              description="per-channel conversion time [s]; paper: ~3 us over 8 channels")
    sampling: Literal["sequential", "simultaneous"] = Field(
        "sequential", description="channels held one after the other (dsPIC, paper) or all at once "
                                  "(simultaneous sample-and-hold: no skew)")
    board_trigger: Literal["simultaneous", "on_command"] = Field(
        "simultaneous", description="boards start their A/D with the hub (paper) or on receipt of the sample "
                                    "command")


class Packets(_Section):
    """Field sizes of the packet layouts [byte]; paper values. The packet check and the
    sequence number are options (the failure-study guide, "Packet check and sequence numbers"); the packet
    sizes follow from them."""

    preamble_bytes: int = Field(4, ge=1, le=8, description="preamble of every packet [byte]; paper: 4")
    sample_bytes: Literal[1, 2, 4] = Field(2, description="bytes per A/D sample [byte]; paper: 2")
    timer_bytes: Literal[0, 1, 2, 4] = Field(2, description="the hub packet's timer value [byte]; paper: 2 "
                                                            "(16-bit timer)")
    eop_bytes: int = Field(4, ge=1, le=8, description="end-of-packet sequence of a board reply [byte]; paper: 4")
    command_bytes: int = Field(4, ge=3, le=16, description="a sample or request command on the databus [byte]; "
                                                           "paper: 4")
    check: Literal["additive", "crc8", "crc16"] = Field(
        "additive", description="packet check: the paper's 8-bit two's-complement sum (1 byte, blind to "
                                "reordered and compensating errors, sender id not covered), CRC-8 (poly 0x07, "
                                "1 byte) or CRC-16-CCITT (2 bytes); a CRC covers the whole preamble; commands "
                                "use CRC-8 with either CRC")
    sequence: bool = Field(False, description="a 1-byte sequence number (trigger count mod 256) in every "
                                              "command, the hub packet and every board reply (1 byte more "
                                              "per packet; in a command it takes a sync byte's place)")

    @model_validator(mode="after")
    def _command_fits(self):
        if self.sequence and self.command_bytes < 4:
            raise ValueError(f"packets.command_bytes = {self.command_bytes}: with packets.sequence = true a "
                             "command needs at least 4 bytes (opcode, address, sequence, check)")
        return self

    @model_serializer(mode="wrap")
    def _dump(self, handler):
        # At their defaults the options are not echoed, so that a scenario without them
        # dumps (summary.scenario) as it did before they existed.
        d = handler(self)
        if isinstance(d, dict):
            if self.check == "additive":
                d.pop("check", None)
            if not self.sequence:
                d.pop("sequence", None)
        return d


class Port(LinkOverride):
    """One of the hub's databus ports: a half-duplex bus with its own UART settings
    (unset keys inherit ``[links.databus]``, then ``[uart]``)."""

    name: str = Field(min_length=1, max_length=32, description="port name, also the link's name in the summary")

    @field_validator("name")
    @classmethod
    def _printable(cls, v: str) -> str:
        return _no_control_characters(v)


class Board(_Section):
    """An accelerometer board on one of the hub's databus ports."""

    name: str = Field(min_length=1, max_length=32, description="board name (printable), used by faults' "
                                                                "targets and in the summary")
    port: str | None = Field(None, max_length=32, description="the hub port (databus) it sits on; default the "
                                                            "first port")

    @field_validator("name", "port")
    @classmethod
    def _printable(cls, v):
        return v if v is None else _no_control_characters(v)
    request_offset_s: float | None = Field(
        None, ge=0, le=1.0, description="hub-timed polling: its request leaves this long after the trigger [s]")
    mount: Literal["shaft", "blade"] = Field(description="on the shaft (no flap) or on the blade, outboard "
                                                         "of the hinge")
    blade: int = Field(1, ge=1, le=8, description="blade the board rotates with")
    stations_in: list[Pos] = Field(min_length=1, max_length=8,
                                   description="radial stations of its accelerometers [in]")
    axes: Literal[1, 2, 3] = Field(3, description="axes per accelerometer; paper: 3")
    onboard_observer: bool = Field(False, description="on-board processing: this (blade-mounted) board "
                                   "runs its blade's observer on its own samples and the shaft board's, "
                                   "overheard on the databus, and replies with beta, beta-dot")
    fcy_hz: float = Field(36.8e6, ge=MIN_FCY_HZ, le=MAX_FCY_HZ, description="instruction clock of the board's "
                          "dsPIC [Hz], 100 kHz to 10 GHz; paper: 36.8 MHz, as uart.fcy_hz")
    observer_cycles: int = Field(2000, ge=0, le=10_000_000, description="instruction cycles of one "
                                 "on-board observer update (assumed; see the what-if guide, 'On-board processing')")

    @property
    def channels(self) -> int:
        return len(self.stations_in) * self.axes

    @model_serializer(mode="wrap")
    def _dump(self, handler):
        # Without on-board processing its two settings are not echoed, so that a host-side
        # scenario's dump (summary.scenario) is what it was before they existed.
        d = handler(self)
        if isinstance(d, dict) and not self.onboard_observer:
            for k in ("onboard_observer", "fcy_hz", "observer_cycles"):
                d.pop(k, None)
        return d


def _paper_boards() -> list[Board]:
    # Stations from the paper's "Processing Approach": 1.1, 1.9, 6.85, 7.75 in.
    return [Board(name="inboard", mount="shaft", stations_in=[1.1, 1.9]),
            Board(name="outboard", mount="blade", stations_in=[6.85, 7.75])]


class Hub(_Section):
    """The hub controller: its A/D, its databus ports, how it polls them and relays replies."""

    channels: int | None = Field(None, ge=1, le=64,
                                 description="hub A/D channels; default 2 x blades + 2 (flap and pitch per "
                                             "blade, 1/rev, shaft pitch; paper: 8)")
    ports: list[Port] | None = Field(
        None, min_length=1, max_length=8,
        description="the databus ports, polled independently and at the same time; default one port "
                    "'databus' ([links.databus]); the paper's hub has two serial ports: one databus, the slipring")
    polling: Literal["chained", "timed"] = Field(
        "chained", description="each port's next request at the previous reply's end-of-packet (paper), or "
                               "every request at its board's request_offset_s after the trigger")
    relay: Literal["auto", "byte", "packet"] = Field(
        "auto", description="byte: each reply byte re-sent as it arrives (paper, one port only); packet: "
                            "store-and-forward of whole replies in arrival order (byte interleaving of "
                            "several ports would break framing); auto: byte with one port, packet with more")
    relay_buffer_bytes: int = Field(
        256, ge=0, le=65536, description="hub RAM for relayed bytes waiting for the slipring TX FIFO [byte]; "
                                         "assumed (the paper gives none); overflow drops bytes, counted")


class Host(_Section):
    """The fixed-frame computer."""

    rx_latency_s: Latency = Field(0.0, description="serial receive to software [s]; assumed 0")
    compute_s: Latency = Field(20.0e-6, description="observer update for one frame [s]; assumed")
    max_queue_frames: int = Field(2, ge=0, le=1000, description="a host that has fallen behind drops a "
                                  "frame that would wait behind more than this many (counted; frame status "
                                  "dropped_stale); assumed")

    @model_serializer(mode="wrap")
    def _dump(self, handler):
        # At its default the bound is not echoed (summary.scenario as before it existed).
        d = handler(self)
        if isinstance(d, dict) and self.max_queue_frames == 2:
            d.pop("max_queue_frames", None)
        return d


class Overrun(_Section):
    """What the hub does with a trigger that comes while its cycle is still running."""

    policy: Literal["skip"] = Field("skip", description="a trigger that finds the hub cycle still running is "
                                                        "skipped (counted, reported)")


# -- physics -------------------------------------------------------------------------
class Flap(_Section):
    """The fixed-step flap model."""

    enabled: bool = Field(True, description="simulate the rotor's flap, the sensors and the observer")
    step_s: float = Field(2.5e-4, ge=1e-6, le=0.01,
                          description="integration step [s] (RK4); at least 1 us (its memory grows as "
                                      "duration_s / step_s: see latency_model.guard)")
    lookahead_steps: int = Field(2048, ge=0, le=10**6,
                                 description="steps integrated ahead of the clock (inputs are open loop)")
    inflow: Literal["none", "pitt_peters"] = Field(
        "none", description="'pitt_peters': uniform and first-harmonic dynamic inflow coupled to the flap "
                            "(hover, linearised about trim; latency_model.physics.flap); 'none': the paper's model")
    inflow_solidity: float = Field(0.08, gt=0, le=1, description="rotor solidity N c/(pi R) [-]; assumed (the "
                                                                  "paper gives no chord)")
    inflow_lift_slope_per_rad: float = Field(5.73, gt=0, le=10, description="blade lift slope a [1/rad]; assumed")
    inflow_c_t_trim: float = Field(0.0067, gt=0, le=0.1,
                                   description="trim thrust coefficient C_T [-] (trim inflow sqrt(C_T/2)); assumed: "
                                               "the hover blade-element/momentum value at 10 deg collective")

    def inflow_spec(self):
        """The :class:`latency_model.control.linear.PittPetersSpec` of these keys, or None with ``inflow = "none"``."""
        if self.inflow == "none":
            return None
        return PittPetersSpec(solidity=self.inflow_solidity, lift_slope_per_rad=self.inflow_lift_slope_per_rad,
                              c_t_trim=self.inflow_c_t_trim)


class _Sig(_Section):
    """A signal of time; ``kind`` selects its form (see :mod:`latency_model.physics.inputs`)."""


#: Units of a signal's value, amplitude and offset: the unit of the input it drives.
_SIG_UNIT = "in the input's unit (pitch [deg], rates [deg/s], heave [in/s^2])"


class NoSignal(_Sig):
    """No input: zero at every instant."""
    kind: Literal["none"] = Field(description="no input")


class ConstantSignal(_Sig):
    """A constant value."""
    kind: Literal["constant"] = Field(description="a constant value")
    value: Signal = Field(description=f"the value, {_SIG_UNIT}")


class SineSignal(_Sig):
    """``offset + amplitude sin(2π freq_hz t + phase_deg)``."""
    kind: Literal["sine"] = Field(description="a sine wave")
    amplitude: Signal = Field(description=f"amplitude, {_SIG_UNIT}")
    freq_hz: float = Field(gt=0, le=1000, description="frequency [Hz]")
    phase_deg: float = Field(0.0, ge=-360, le=360, description="phase at t = 0 [deg]")
    offset: Signal = Field(0.0, description=f"constant added, {_SIG_UNIT}")


class ChirpSignal(_Sig):
    """A frequency sweep from ``f0_hz`` to ``f1_hz`` over ``duration_s``, from ``start_s``; zero outside it."""
    kind: Literal["chirp"] = Field(description="a frequency sweep")
    amplitude: Signal = Field(description=f"amplitude, {_SIG_UNIT}")
    f0_hz: float = Field(gt=0, le=1000, description="start frequency [Hz]")
    f1_hz: float = Field(gt=0, le=1000, description="end frequency [Hz]; paper: about 10 Hz (2/rev)")
    duration_s: float = Field(gt=0, le=1e5, description="length of the sweep [s]; paper: about 30 s")
    start_s: float = Field(0.0, ge=0, le=1e5, description="start of the sweep [s]")
    sweep: Literal["linear", "log"] = Field("linear", description="frequency against time: linear or logarithmic")
    offset: Signal = Field(0.0, description=f"constant added, {_SIG_UNIT}")


class ToggleSignal(_Sig):
    """A square wave of ``±amplitude`` whose sign changes every ``half_period_s``, each change a ramp of
    ``ramp_s`` (the paper's 30 deg/s pitch rate toggling each second)."""
    kind: Literal["toggle"] = Field(description="a square wave with ramped edges")
    amplitude: Signal = Field(description=f"amplitude, {_SIG_UNIT}")
    half_period_s: float = Field(ge=1e-3, le=1e5, description="time between sign changes [s]")
    ramp_s: float = Field(0.02, ge=0, le=1e5, description="duration of each sign change [s]; assumed")
    start_s: float = Field(0.0, ge=0, le=1e5, description="first sign change [s]")

    @model_validator(mode="after")
    def _ramp(self):
        if self.ramp_s >= self.half_period_s:
            raise ValueError(f"ramp_s = {self.ramp_s}: must be less than half_period_s = {self.half_period_s}")
        return self


SignalSpec = Annotated[NoSignal | ConstantSignal | SineSignal | ChirpSignal | ToggleSignal,
                       Field(discriminator="kind")]


def _const(v: float, description: str):
    return Field(default_factory=lambda: ConstantSignal(kind="constant", value=v), description=description)


def _none(description: str):
    return Field(default_factory=lambda: NoSignal(kind="none"), description=description)


class Inputs(_Section):
    """Rotor inputs, each a signal of time. Units: pitch [deg], rates [deg/s], heave [in/s²]."""

    collective: SignalSpec = _const(10.0, "collective pitch θ0 [deg]; not in the paper: 10 deg assumed")
    lateral_cyclic: SignalSpec = _none("lateral cyclic pitch θ1c [deg]; the paper's chirp input")
    longitudinal_cyclic: SignalSpec = _none("longitudinal cyclic pitch θ1s [deg]")
    roll_rate: SignalSpec = _none("shaft roll rate p, right side down positive [deg/s]")
    pitch_rate: SignalSpec = _none("shaft pitch rate q, nose up positive [deg/s]; the paper's 30 deg/s toggle")
    hub_heave: SignalSpec = _none("hub vertical acceleration [in/s^2]")
    fit_chirps_to_duration: bool = Field(
        True, description="when the run (duration_s) ends before a chirp does, shorten the chirp so it "
                          "ends with the run and the delay fit sees the whole sweep; false: refuse such "
                          "a scenario. Never fit a record that covers only part of a sweep")


class Sensors(_Section):
    """Accelerometer and Hall-sensor imperfections, and the A/D."""

    adc_bits: int = Field(12, ge=4, le=16, description="A/D resolution [bit]; dsPIC33F 12-bit mode")
    range_g: float = Field(3.0, gt=0, le=1e4, description="full scale of the normal and chordwise axes [g]; assumed "
                                                 "(an ADXL330-class +/-3 g part)")
    radial_range_g: float = Field(40.0, gt=0, le=1e4, description="full scale of the radial axis [g]; assumed "
                                                          "(centripetal ~20 g at 7.75 in, 300 rpm)")
    bias_g: float = Field(0.0, ge=-1e3, le=1e3, description="bias on every accelerometer channel [g]")
    noise_g: float = Field(0.0, ge=0, le=1e3, description="white noise on every accelerometer sample [g RMS]")
    scale_error: float = Field(0.0, gt=-1, lt=1, description="relative scale error [-]")
    misalignment_deg: float = Field(0.0, ge=-45, le=45, description="normal axis tilted toward radial [deg]")
    hall_range_deg: float = Field(45.0, gt=0, le=360, description="full scale of the hub's Hall channels [deg]")
    hall_noise_deg: float = Field(0.0, ge=0, le=360, description="noise on the Hall flap/pitch channels [deg RMS]")
    ideal_adc: bool = Field(False, description="the observer takes the exact sampled values instead of the "
                                               "packet's counts (a check of the reconstruction algebra)")


class Observer(_Section):
    """The kinematic observer on the host."""

    blade: int = Field(1, ge=1, le=8, description="the blade whose boards it uses")
    mode: Literal["full", "no_coriolis"] = Field(
        "full", description="solve for hub, Coriolis, flap acceleration and centrifugal terms, or neglect "
                            "the hub and Coriolis terms (paper, Figure 15)")
    gains: Literal["paper", "critical", "custom"] = Field(
        "paper", description="K1 = K2 = Ω (paper), K1 = 2Ω, K2 = Ω (critically damped), or k1/k2_per_rev")
    k1_per_rev: float = Field(1.0, gt=0, le=100, description="K1 / Ω when gains = 'custom' [-]")
    k2_per_rev: float = Field(1.0, gt=0, le=100, description="K2 / Ω when gains = 'custom' [-]")
    discretization: Literal["tustin", "zoh"] = Field(
        "tustin", description="discretisation of the complementary filter at the measured sample interval: "
                              "bilinear (Tustin) or zero-order hold (answers one sample later)")
    assumed_stations_in: list[Annotated[float, Field(ge=0, le=600)]] | None = Field(
        None, max_length=64, description="stations the reconstruction assumes, one per accelerometer it uses [in]; "
                          "default the true ones")
    assumed_hinge_in: float | None = Field(None, ge=0, le=600,
                                           description="hinge offset the reconstruction assumes [in]")
    # Accommodation (latency_model.physics.accommodation).
    hold_frames: int = Field(2, ge=0, le=100000, description="frames with no usable data during which the last "
                                                            "estimate is repeated (status 'held') [frame]")
    coast_frames: int = Field(16, ge=0, le=100000, description="then this many more frames propagated from the "
                                                              "filter state (status 'coasting'), then 'invalid' "
                                                              "[frame]")
    reduced_sensors: bool = Field(True, description="switch to a reduced sensor set (remaining accelerometers, "
                                                    "blade rows only, then the hub's Hall flap angle) when a "
                                                    "board or channel is declared failed")
    fail_after_frames: int = Field(3, ge=1, le=100000, description="consecutive frames without a board's packet "
                                                                  "(or a channel at an A/D rail) before it is "
                                                                  "declared failed; as many good frames recover "
                                                                  "it [frame]")
    stuck_frames: int = Field(32, ge=2, le=100000, description="identical counts for this many frames while a "
                                                              "reference channel moves: channel declared stuck "
                                                              "[frame]")
    lost_pulse_revs: float = Field(1.5, gt=1.0, le=100.0, description="no 1/rev toggle within this many measured "
                                                                      "rev periods: estimate 'invalid' (stopped "
                                                                      "rotor / lost pulses) [rev]")


class Delay(_Section):
    """What the delay report evaluates for the control designer."""

    crossover_hz: list[Annotated[float, Field(gt=0, le=1e4)]] = Field(
        default_factory=list, max_length=64,
        description="crossover frequencies at which to report the delay's phase loss [Hz]")


# -- closed loop -----------------------------------------------------------
class ControlActuator(_Section):
    """The swashplate servo between the law and the blade (:class:`latency_model.control.linear.ActuatorSpec`;
    the paper gives none, so every default is an assumption, the same as ``ActuatorSpec``'s)."""

    order: Literal[0, 1, 2] = Field(2, description="0 ideal, 1 first-order lag, 2 second-order servo [-]")
    bandwidth_hz: float = Field(10.0, gt=0, le=1e4, description="-3 dB bandwidth [Hz]; assumed 2/rev at 300 rpm")
    damping_ratio: float = Field(0.7071067811865476, gt=0, le=10,
                                 description="damping of the second-order servo [-]; assumed 1/sqrt(2)")
    rate_limit_deg_s: float = Field(300.0, gt=0, le=1e6, description="largest pitch rate [deg/s]; assumed")
    position_limit_deg: float = Field(10.0, gt=0, le=90, description="largest pitch excursion about trim [deg]; "
                                                                     "assumed")


class Control(_Section):
    """Rotor state feedback on the host: the law acts on the held estimate.

    Individual-blade law on each instrumented blade (the observer's blade):
    ``θ = θ_test − g (K_β β̂ + K_β̇ β̂̇/Ω)`` added to that blade's pitch, through the actuator.
    Tip-path-plane law (``law = "tpp"``): ``[θ1c, θ1s] = θ_test − g K [β̂1c, β̂1s, β̂̇1c/Ω, β̂̇1s/Ω]``,
    ``K = [tpp_k_tilt | tpp_k_rate]``, from the multiblade transform of every blade's held
    estimate; each cyclic channel through its own servo, the blade pitch
    ``θ1c cos ψ_i + θ1s sin ψ_i`` (a swashplate).
    Off by default: every scenario without a ``[control]`` section runs open loop, unchanged.
    """

    enabled: bool = Field(False, description="close the loop (the flap model then never integrates past "
                                             "the present)")
    law: Literal["individual", "tpp"] = Field(
        "individual", description="'individual': each instrumented blade from its own estimate; 'tpp' "
                                  "(tip-path plane): theta_1c, theta_1s from the multiblade estimate of every "
                                  "blade (3 or more blades, all instrumented), through one servo per cyclic "
                                  "channel (the swashplate)")
    k_beta: float = Field(0.0, ge=-100, le=100, description="K_beta, pitch per flap angle [rad/rad]")
    k_beta_dot: float = Field(1.0, ge=-100, le=100,
                              description="K_beta_dot, pitch per flap rate per radian of azimuth, "
                                          "beta_dot/Omega [rad/rad] (= K_beta_dot/Omega [s] per rad/s)")
    gain: float = Field(1.0, ge=0, le=1e4, description="loop-gain multiplier g [-] (what the loop command "
                                                      "bisects on)")
    test_input: SignalSpec = Field(default_factory=lambda: NoSignal(kind="none"),
                                   description="pilot/test pitch added to the command [deg] (signal kinds of "
                                               "[inputs])")
    update: Literal["estimate", "frame"] = Field(
        "estimate", description="'estimate': the law runs at each new estimate; 'frame': on its own clock "
                                "at frame_rate_hz, holding the latest estimate")
    frame_rate_hz: float = Field(100.0, gt=0, le=1e5, description="control frame rate for update = 'frame' "
                                                                  "[Hz] (flight simulations: 50-200 Hz)")
    compute_s: float = Field(10.0e-6, ge=0, le=MAX_LATENCY_S,
                             description="law compute time: estimate (or frame tick) to command [s]; assumed")
    engage_s: float = Field(0.5, ge=0, le=1e5, description="the law's output is zero before this time, so the "
                                                           "observer's start-up transient is not fed back [s]")
    actuator: ControlActuator = Field(default_factory=ControlActuator)
    bypass: bool = Field(False, description="feed the law the flap model's true state continuously (no data "
                                            "system): the check of the linear model")
    identify_s: float = Field(3.0, gt=0, le=600, description="loop command: simulated time of each "
                                                             "closed-loop run [s]")
    tpp_k_tilt: list[Annotated[list[Annotated[float, Field(ge=-100, le=100)]], Field(min_length=2, max_length=2)]] \
        | None = Field(None, min_length=2, max_length=2,
                       description="law = 'tpp': 2 x 2 gains [rad/rad], rows theta_1c, theta_1s, columns "
                                   "beta_1c, beta_1s; default k_beta on the diagonal")
    tpp_k_rate: list[Annotated[list[Annotated[float, Field(ge=-100, le=100)]], Field(min_length=2, max_length=2)]] \
        | None = Field(None, min_length=2, max_length=2,
                       description="law = 'tpp': 2 x 2 gains on the rates per radian of azimuth [rad/rad], rows "
                                   "theta_1c, theta_1s, columns beta_1c_dot/Omega, beta_1s_dot/Omega; default "
                                   "k_beta_dot on the diagonal")
    tpp_test_axis: Literal["1c", "1s"] = Field("1c", description="law = 'tpp': the cyclic channel the test input "
                                                                 "is added to (theta_1c or theta_1s)")
    tpp_azimuth: Literal["use", "sample"] = Field(
        "use", description="law = 'tpp': azimuth of the host's multiblade transform: 'use', the rotor's at the "
                           "instant the law runs; 'sample', each blade's at the sample instant of the estimate "
                           "it holds (the compensated transform)")

    def tpp_matrix(self) -> list[list[float]]:
        """The TPP law's 2 x 4 gain matrix K [rad/rad] (rows θ1c, θ1s; columns β1c, β1s, β̇1c/Ω, β̇1s/Ω)."""
        kt = self.tpp_k_tilt or [[self.k_beta, 0.0], [0.0, self.k_beta]]
        kr = self.tpp_k_rate or [[self.k_beta_dot, 0.0], [0.0, self.k_beta_dot]]
        return [list(kt[0]) + list(kr[0]), list(kt[1]) + list(kr[1])]


class Scenario(_Section):
    """A whole scenario: its name, length and seed, and one table per section (each documented below)."""

    name: str = Field("scenario", max_length=200, description="the scenario's name (printable characters)")
    description: str = Field("", max_length=10_000, description="free text about the scenario")
    duration_s: float = Field(30.0, ge=MIN_DURATION_S, le=3600,
                              description="simulated time [s], 1 ms to 1 h and at least the first frame "
                                          "period; paper: ~30 s")
    seed: int = Field(2011, ge=0, lt=2**63, description="seed of the run's numpy Generator")
    rotor: Rotor = Field(default_factory=Rotor)
    clock: Clock = Field(default_factory=Clock)
    uart: Uart = Field(default_factory=Uart)
    links: Links = Field(default_factory=Links)
    timing: Timing = Field(default_factory=Timing)
    adc: Adc = Field(default_factory=Adc)
    packets: Packets = Field(default_factory=Packets)
    hub: Hub = Field(default_factory=Hub)
    boards: list[Board] = Field(default_factory=_paper_boards, min_length=0, max_length=16)
    host: Host = Field(default_factory=Host)
    overrun: Overrun = Field(default_factory=Overrun)
    flap: Flap = Field(default_factory=Flap)
    inputs: Inputs = Field(default_factory=Inputs)
    sensors: Sensors = Field(default_factory=Sensors)
    observer: Observer = Field(default_factory=Observer)
    delay: Delay = Field(default_factory=Delay)
    control: Control = Field(default_factory=Control)
    faults: list[FaultSpec] = Field(default_factory=list, max_length=MAX_FAULTS,
                                    description="faults to inject: "
                                    "see latency_model.faults.spec")

    @model_serializer(mode="wrap")
    def _dump(self, handler):
        # No faults: the dump (summary.scenario) is what it was before faults existed.
        d = handler(self)
        if isinstance(d, dict) and not self.faults:
            d.pop("faults", None)
        return d

    @field_validator("name")
    @classmethod
    def _printable(cls, v: str) -> str:
        return _no_control_characters(v)

    @model_validator(mode="after")
    def _resolve(self):
        if self.hub.channels is None:
            self.hub.channels = 2 * self.rotor.blades + 2
        names = [b.name for b in self.boards]
        if len(set(names)) != len(names):
            raise ValueError(f"boards: names must be unique, got {names}")
        self._resolve_ports()
        for b in self.boards:
            if b.blade > self.rotor.blades:
                raise ValueError(f"boards: board {b.name!r} is on blade {b.blade} but the rotor has "
                                 f"{self.rotor.blades}")
        if self.observer.blade > self.rotor.blades:
            raise ValueError(f"observer: blade {self.observer.blade} but the rotor has {self.rotor.blades}")
        self._physically_consistent()
        self._at_least_one_frame()
        self._fit_chirps()
        self._control_consistent()
        check_faults(self)
        if self.timing.ideal:
            for k in _LATENCY_KEYS:
                setattr(self.timing, k, 0.0)
            self.host.rx_latency_s = 0.0
            self.host.compute_s = 0.0
        return self

    def _resolve_ports(self) -> None:
        """Default port, every board on a known port, a relay that keeps framing, offsets
        for hub-timed polling."""
        h = self.hub
        if h.ports is None:
            h.ports = [Port(name="databus")]
        ports = [p.name for p in h.ports]
        if len(set(ports)) != len(ports):
            raise ValueError(f"hub.ports: names must be unique, got {ports}")
        if "slipring" in ports:
            raise ValueError("hub.ports: 'slipring' is the name of the link to the host; name the port otherwise")
        for i, b in enumerate(self.boards):
            if b.port is None:
                b.port = ports[0]
            elif b.port not in ports:
                raise ValueError(f"boards[{i}].port = {b.port!r}: not a hub port; allowed {ports}")
            if h.polling == "timed" and b.request_offset_s is None:
                raise ValueError(f"boards[{i}].request_offset_s: required with hub.polling = 'timed' "
                                 f"(board {b.name!r})")
        self._check_onboard()
        if h.relay == "auto":
            h.relay = "byte" if len(ports) == 1 else "packet"
        elif h.relay == "byte" and len(ports) > 1:
            raise ValueError(f"hub.relay = 'byte' with {len(ports)} ports: byte-by-byte relay of several "
                             f"ports would interleave their bytes and break framing; use 'packet'")

    def _check_onboard(self) -> None:
        """On-board processing: each computing board is blade-mounted, hears its blade's
        shaft boards (same port, polled before it, chained polling), and, so that the host
        needs no raw accelerometer samples, every instrumented blade has exactly one."""
        onb = [(i, b) for i, b in enumerate(self.boards) if b.onboard_observer]
        if not onb:
            return
        if self.hub.polling != "chained":
            raise ValueError("boards.onboard_observer: needs hub.polling = 'chained' (the computing board "
                             "must have heard the shaft board's reply before its own request)")
        for i, b in onb:
            if b.mount != "blade":
                raise ValueError(f"boards[{i}].onboard_observer: board {b.name!r} is shaft-mounted; the "
                                 f"observer runs on a blade-mounted board")
            peers = [j for j, p in enumerate(self.boards) if p.blade == b.blade and p.mount == "shaft"]
            if not peers:
                raise ValueError(f"boards[{i}].onboard_observer: blade {b.blade} has no shaft-mounted board "
                                 f"for the observer to hear")
            for j in peers:
                p = self.boards[j]
                if p.port != b.port or j > i:
                    raise ValueError(f"boards[{i}].onboard_observer: shaft board {p.name!r} must sit on "
                                     f"port {b.port!r} and be polled before {b.name!r}")
        blades = {b.blade for b in self.boards}
        for blade in blades:
            n = sum(1 for _, b in onb if b.blade == blade)
            if n != 1:
                raise ValueError(f"boards.onboard_observer: blade {blade} has {n} computing boards; with "
                                 f"on-board processing every instrumented blade needs exactly one")

    def port_uart(self, name: str) -> Uart:
        """The effective serial settings of hub port ``name``: the port's keys, then
        ``[links.databus]``, then ``[uart]``."""
        port = next(p for p in self.hub.ports if p.name == name)
        over = port.model_dump(exclude_none=True)
        over.pop("name")
        return self.link("databus").model_copy(update=over)

    def _physically_consistent(self) -> None:
        """Sensors inside the blade, and a capture timer that resolves a sample period.

        A blade-mounted accelerometer is outboard of the hinge (it rides the flapping
        blade) and inside the radius. A shaft-mounted one need only be inside the radius:
        the paper's inboard board is "on the shaft, inboard of the hinge", yet its 1.9 in
        station is outboard of the 1.3 in hinge offset, so the hinge is not its bound."""
        r, e = self.rotor.radius_in, self.rotor.hinge_offset_in
        for i, b in enumerate(self.boards):
            for j, st in enumerate(b.stations_in):
                key = f"boards[{i}].stations_in[{j}] = {st!r}"
                if b.mount == "blade" and not e < st < r:
                    raise ValueError(f"{key}: board {b.name!r} is on the blade, so its accelerometers must be "
                                     f"outboard of the hinge and inside the blade: hinge_offset_in = {e:g} < "
                                     f"station < radius_in = {r:g} [in]")
                if b.mount == "shaft" and not st < r:
                    raise ValueError(f"{key}: outside the rotor: a station must be less than radius_in = {r:g} "
                                     f"[in]")
        o = self.observer
        for j, st in enumerate(o.assumed_stations_in or []):
            if not st < r:
                raise ValueError(f"observer.assumed_stations_in[{j}] = {st!r}: must be less than radius_in = "
                                 f"{r:g} [in]")
        if o.assumed_hinge_in is not None and not o.assumed_hinge_in < r:
            raise ValueError(f"observer.assumed_hinge_in = {o.assumed_hinge_in!r}: must be less than radius_in "
                             f"= {r:g} [in]")
        if self.flap.enabled and o.assumed_stations_in is not None:
            true = [st for b in self.boards if b.blade == o.blade for st in b.stations_in]
            if len(o.assumed_stations_in) != len(true):
                raise ValueError(f"observer.assumed_stations_in has {len(o.assumed_stations_in)} entries; "
                                 f"the observer uses {len(true)} accelerometers (true stations {true})")
        # The hub divides the captured rev period (in timer ticks) by samples_per_rev in
        # integer arithmetic, and the host times samples by the packet's timer value: a
        # timer too slow to tick once per sample divides to zero.
        c = self.clock
        fastest = max(self.rotor.max_rpm, c.min_rpm)
        ticks = c.timer_hz * 60.0 / fastest / c.samples_per_rev
        if ticks < 1:
            raise ValueError(f"clock.timer_hz = {c.timer_hz:g}: ticks {ticks:.3g} times per sample at "
                             f"{fastest:g} rpm and {c.samples_per_rev} samples/rev; it must tick at least once "
                             f"per sample: timer_hz >= {fastest / 60.0 * c.samples_per_rev:g}")
        if c.timer_hz < c.fallback_hz:
            raise ValueError(f"clock.timer_hz = {c.timer_hz:g}: slower than the free-running rate "
                             f"clock.fallback_hz = {c.fallback_hz:g}; it must tick at least once per sample")

    def _at_least_one_frame(self) -> None:
        """A run covers at least its first frame period: shorter, no sample cycle completes in it.

        The first frame is 1/N rev at the starting speed when the hub starts locked to a speed
        its timer can time, and the free-running period ``1 / clock.fallback_hz`` otherwise."""
        c = self.clock
        rpm = self.rotor.breakpoints()[0][1]
        if c.start_locked and rpm > c.min_rpm:
            frame_s, how = 60.0 / rpm / c.samples_per_rev, (f"1/{c.samples_per_rev} rev at {rpm:g} rpm")
        else:
            frame_s, how = 1.0 / c.fallback_hz, f"the free-running 1/clock.fallback_hz = 1/{c.fallback_hz:g} Hz"
        if self.duration_s < frame_s * (1 - 1e-12):
            raise ValueError(f"duration_s = {self.duration_s:g}: shorter than the first frame period, "
                             f"{frame_s:.6g} s ({how}); allowed >= {frame_s:.6g} s")

    def _control_consistent(self) -> None:
        """A closed loop needs the flap model, and a law it can compute. (Also: flap inflow.)"""
        c = self.control
        if self.flap.inflow != "none":
            if self.rotor.blades < 3:
                raise ValueError(f"flap.inflow = {self.flap.inflow!r}: the inflow's rotor loads need 3 or more "
                                 f"blades; rotor.blades = {self.rotor.blades}")
            if self.rotor.rpm_profile is not None or any(f.kind in ("rpm_step", "rpm_ramp") for f in self.faults):
                raise ValueError(f"flap.inflow = {self.flap.inflow!r}: needs a constant rotor speed (no "
                                 f"rotor.rpm_profile, no rpm_step or rpm_ramp fault)")
            if c.bypass:
                raise ValueError(f"flap.inflow = {self.flap.inflow!r}: not with control.bypass = true (the "
                                 f"bypass integrates the law's states, not the inflow's)")
        if not c.enabled:
            return
        if not self.flap.enabled:
            raise ValueError("control.enabled = true: the closed loop needs the flap model (flap.enabled = true)")
        if c.law == "tpp":
            nb = self.rotor.blades
            inst = sorted({b.blade for b in self.boards})
            if nb < 3 or inst != list(range(1, nb + 1)):
                raise ValueError(f"control.law = 'tpp': tip-path-plane feedback needs multiblade estimates "
                                 f"(beta_1c, beta_1s from every blade): a rotor of 3 or more blades, every blade "
                                 f"instrumented; rotor.blades = {nb}, boards on blades {inst}")
        if c.test_input.kind in ("constant", "sine", "chirp") and (
                abs(getattr(c.test_input, "value", 0.0)) > c.actuator.position_limit_deg
                or abs(getattr(c.test_input, "amplitude", 0.0)) > c.actuator.position_limit_deg):
            raise ValueError(f"control.test_input: larger than the actuator's position limit "
                             f"({c.actuator.position_limit_deg:g} deg)")

    def _fit_chirps(self) -> None:
        """Shorten (or refuse) chirps that end after the run: see ``inputs.fit_chirps_to_duration``."""
        for name in ("collective", "lateral_cyclic", "longitudinal_cyclic", "roll_rate", "pitch_rate", "hub_heave"):
            sig = getattr(self.inputs, name)
            if sig.kind != "chirp" or sig.start_s + sig.duration_s <= self.duration_s * (1 + 1e-12):
                continue
            if not self.inputs.fit_chirps_to_duration:
                raise ValueError(
                    f"inputs.{name}: the chirp ends at {sig.start_s + sig.duration_s:g} s but duration_s = "
                    f"{self.duration_s:g} s; a delay fit of part of a sweep is biased. Lengthen duration_s, "
                    f"shorten the chirp, or set inputs.fit_chirps_to_duration = true to shorten it to the run")
            if sig.start_s >= self.duration_s:
                raise ValueError(f"inputs.{name}: the chirp starts at {sig.start_s:g} s, after the run ends "
                                 f"(duration_s = {self.duration_s:g} s)")
            # The sweep keeps its frequencies and shape; only its rate changes.
            sig.duration_s = self.duration_s - sig.start_s

    # -- derived ---------------------------------------------------------------
    def link(self, name: str) -> Uart:
        """The effective serial settings of link ``databus`` or ``slipring``."""
        over = getattr(self.links, name).model_dump(exclude_none=True)
        return self.uart.model_copy(update=over)

    @property
    def nominal_frame_period_s(self) -> float:
        """1/N rev at the initial rotor speed [s] (inf when the rotor is stopped)."""
        rpm = self.rotor.breakpoints()[0][1]
        return math.inf if rpm == 0 else 60.0 / rpm / self.clock.samples_per_rev


# -- loading -------------------------------------------------------------------
#: The models in the order their validators are built at the first validation: each after the models its
#: fields hold, the Scenario last, so that each schema is built once and taken whole by the model that holds
#: it. Built as each is first used instead, the Scenario's schema builds every section's inside it, and then
#: each section a default makes on its own (a table absent from the file) builds its schema again: 31 ms
#: instead of 23 ms for the paper's file, as the command line meets it (measured). The fault kinds are built
#: inside the Scenario's.
_BUILD_ORDER = (Rotor, Clock, Uart, LinkOverride, Links, Timing, Adc, Packets, Port, Board, Hub, Host, Overrun, Flap,
               NoSignal, ConstantSignal, SineSignal, ChirpSignal, ToggleSignal, Inputs, Sensors, Observer, Delay,
               ControlActuator, Control, Scenario)


@functools.cache
def _build_validators() -> None:
    """Build the validators of :data:`_BUILD_ORDER`, once, in that order."""
    for model in _BUILD_ORDER:
        model.model_rebuild()


def _models_in(ann) -> list:
    """The pydantic model classes inside an annotation (list[X], X | None, unions)."""
    if isinstance(ann, type) and issubclass(ann, BaseModel):
        return [ann]
    out = []
    for a in typing.get_args(ann):
        out.extend(_models_in(a))
    return out


def _walk(loc: tuple) -> tuple[tuple, list[str] | None]:
    """Follow a pydantic error location through the schema.

    Returns the location without discriminator tags (for display), and the field names
    allowed at its end (None if the end is not a section)."""
    clean: list = []
    models = [Scenario]
    for part in loc:
        if isinstance(part, int):
            clean.append(part)
            continue
        tagged = [m for m in models if "kind" in m.model_fields
                  and part in typing.get_args(m.model_fields["kind"].annotation)]
        if tagged:
            models = tagged  # a discriminator tag: pick the union member, do not show it
            continue
        clean.append(part)
        nxt = []
        for m in models:
            f = m.model_fields.get(part)
            if f is not None:
                nxt.extend(_models_in(f.annotation))
        models = nxt
    allowed = sorted({k for m in models for k in m.model_fields}, key=lambda k: (k != "kind", k)) \
        if models else None
    if models and len(models) == 1:
        allowed = list(models[0].model_fields)
    return tuple(clean), allowed


def _fmt_loc(loc: tuple) -> str:
    out = ""
    for p in loc:
        if isinstance(p, int):
            out += f"[{p}]"
        else:
            # A key with control characters (a newline) is quoted, so a message stays one line.
            name = str(p)
            out += ("." if out else "") + (name if name.isprintable() else repr(name))
    return out or "(scenario)"


def _messages(err: ValidationError) -> list[str]:
    lines = []
    for e in err.errors():
        loc = tuple(p for p in e["loc"] if not (isinstance(p, str) and p.startswith("function-")))
        # Drop pydantic's union/tag location parts such as 'tuple[float, float]'.
        loc = tuple(p for p in loc if isinstance(p, int) or "[" not in str(p))
        if e["type"] == "extra_forbidden":
            parent, allowed = _walk(loc[:-1])
            key = _fmt_loc(parent + loc[-1:])
            lines.append(f"{key}: unknown key (allowed here: {', '.join(allowed or [])})")
            continue
        loc, _ = _walk(loc)
        key = _fmt_loc(loc)
        if e["type"] == "union_tag_invalid":
            lines.append(f"{key}.kind = {e['ctx']['tag']!r}: allowed {e['ctx']['expected_tags']}")
            continue
        msg = e["msg"].removeprefix("Value error, ")
        if e["type"] == "value_error" and isinstance(e.get("input"), dict):
            # A section's own rule (a model validator): its message names its keys.
            lines.append(msg if key == "(scenario)" else f"{key}.{msg}")
            continue
        if e["type"] == "missing":
            lines.append(f"{key}: required key is missing")
            continue
        val = e.get("input")
        shown = repr(val) if not isinstance(val, dict) else "{...}"
        if len(shown) > 60:
            shown = shown[:57] + "..."
        lines.append(f"{key} = {shown}: {msg}")
    # One line per problem, no repeats (unions report a member each).
    seen, uniq = set(), []
    for ln in lines:
        if ln not in seen:
            seen.add(ln)
            uniq.append(ln)
    return uniq


def _depth(obj: Any, limit: int) -> int:
    """Nesting depth of dicts and lists in ``obj``, counted without recursion; stops
    counting past ``limit``."""
    deepest, stack = 0, [(obj, 0)]
    while stack:
        node, d = stack.pop()
        if isinstance(node, dict):
            node = list(node.values())
        elif not isinstance(node, (list, tuple)):
            continue
        deepest = max(deepest, d + 1)
        if deepest > limit:
            return deepest
        stack.extend((v, d + 1) for v in node)
    return deepest


def first_non_finite(value) -> float | None:
    """The first NaN or infinite float inside ``value`` (lists and tables walked), else None."""
    stack = [value]
    while stack:
        v = stack.pop()
        if isinstance(v, float) and not math.isfinite(v):
            return v
        if isinstance(v, dict):
            stack.extend(v.values())
        elif isinstance(v, (list, tuple)):
            stack.extend(v)
    return None


def check_depth(obj: Any, where: str) -> None:
    if _depth(obj, MAX_DEPTH) > MAX_DEPTH:
        raise ScenarioError([f"{where}: nested more than {MAX_DEPTH} levels deep (allowed: at most {MAX_DEPTH}; "
                             f"no scenario key is deeper than 4)"])


def _toml_loads(text: str, where: str) -> dict:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ScenarioError([f"{where}: not valid TOML ({err})"]) from None
    except RecursionError:
        raise ScenarioError([f"{where}: nested too deeply to parse (allowed: at most {MAX_DEPTH} levels)"]) \
            from None



def apply_override(data: dict, dotted: str, value: Any) -> None:
    """Set ``data[a][b]...`` for the dotted key ``a.b...``; integer parts index lists."""
    parts = dotted.split(".")
    if not all(parts):
        raise ScenarioError([f"{dotted}: not a dotted key (e.g. uart.baud)"])
    node: Any = data
    for i, p in enumerate(parts[:-1]):
        if isinstance(node, list):
            if not p.isdigit() or int(p) >= len(node):
                raise ScenarioError([f"{dotted}: {'.'.join(parts[:i])} has {len(node)} entries, "
                                     f"index {p!r} is not one of them"])
            node = node[int(p)]
        else:
            if p not in node:
                node[p] = {}
            node = node[p]
        if not isinstance(node, (dict, list)):
            raise ScenarioError([f"{dotted}: {'.'.join(parts[: i + 1])} is a value, not a section"])
    last = parts[-1]
    if isinstance(node, list):
        if not last.isdigit() or int(last) >= len(node):
            raise ScenarioError([f"{dotted}: index {last!r} out of range"])
        node[int(last)] = value
    else:
        node[last] = value


def _defaults_with_boards(data: dict) -> dict:
    """Make a dotted override into ``boards.N`` work when the file relies on the default boards."""
    if "boards" not in data:
        data["boards"] = [b.model_dump() for b in _paper_boards()]
    return data


def from_dict(data: dict, overrides: dict[str, Any] | None = None) -> Scenario:
    """Validate a scenario mapping, after applying dotted ``overrides``.

    Raises
    ------
    ScenarioError
        One message per problem, each naming the key, the value and what is allowed.
    """
    if not isinstance(data, dict):
        raise ScenarioError([f"(scenario): expected a table of keys, got {type(data).__name__}"])
    check_depth(data, "(scenario)")
    for k, v in (overrides or {}).items():
        check_depth(v, k)
    data = copy.deepcopy(data)
    for k, v in (overrides or {}).items():
        if k.startswith("boards."):
            _defaults_with_boards(data)
        apply_override(data, k, v)
    _build_validators()
    try:
        return Scenario.model_validate(data)
    except ValidationError as err:
        raise ScenarioError(_messages(err)) from None



def read_mapping(path: str | Path) -> dict:
    """The TOML file as a mapping, not yet validated (``name`` defaults to the file's stem)."""
    p = Path(path)
    data = _toml_loads(read_text_bounded(p), str(p))
    check_depth(data, str(p))
    data.setdefault("name", p.stem)
    return data


def load(path: str | Path, overrides: dict[str, Any] | None = None) -> Scenario:
    """Load and validate a TOML scenario file (see :func:`from_dict`)."""
    return from_dict(read_mapping(path), overrides)


def resolve(scenario, overrides=None, duration_s=None) -> Scenario:
    """A :class:`Scenario` from a Scenario, a dict or a TOML path, with dotted overrides."""
    ov = dict(overrides or {})
    if duration_s is not None:
        ov["duration_s"] = duration_s
    if isinstance(scenario, Scenario):
        if not ov:
            return scenario
        return from_dict(scenario.model_dump(), ov)
    if isinstance(scenario, dict):
        return from_dict(scenario, ov)
    if isinstance(scenario, (str, Path)):
        return load(scenario, ov)
    raise ScenarioError([f"scenario: expected a Scenario, a dict or a path, got {type(scenario).__name__}"])

