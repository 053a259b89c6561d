"""Frozen, keyword-only specs of the timing components: what each one is, as data.

A component is built from its spec plus the SimPy objects it talks to (the environment,
its links, the signal source, the frame columns): ``Hub(env, spec, bus=..., ...)``. A spec
holds timing, layout and addresses only, never the scenario: :mod:`latency_model.hardware`
makes every spec of a run, in one place, from the scenario. A test makes one by hand.

Keyword-only, so that two latencies of the same type cannot be swapped by position
(``HubSpec(isr_latency_s=1e-6, relay_latency_s=...)``); frozen, so that a spec shared
by two components cannot be changed under one of them.
"""

from __future__ import annotations

from dataclasses import dataclass

from latency_model.components.adc import Adc
from latency_model.packets import Layout

#: Allowed values of the polling trigger and the board trigger (checked in the specs).
REQUEST_AFTER = ("tx_complete", "fifo_loaded")
BOARD_TRIGGERS = ("simultaneous", "on_command")


POLLING = ("chained", "timed")
RELAYS = ("byte", "packet")


@dataclass(frozen=True, kw_only=True, slots=True)
class PortSpec:
    """One databus port of the hub and the boards on it.

    Attributes
    ----------
    name : str
        The port's (and its link's) name.
    boards : tuple of (name, address, board_index, request_offset_s)
        Its boards in polling order: databus address, index among all boards (the frame
        columns' and the signal source's), and the hub-timed request offset from the
        trigger (None with chained polling) [s].
    """

    name: str
    boards: tuple[tuple[str, int, int, float | None], ...]


@dataclass(frozen=True, kw_only=True, slots=True)
class HubSpec:
    """The hub controller.

    Attributes
    ----------
    layout : Layout
        The hub packet.
    adc : Adc
        The hub's A/D (channels, conversion time, skew).
    boards : tuple of (name, address)
        Every board, in board-index order, with its databus address.
    ports : tuple of PortSpec
        The databus ports, each with its boards in polling order.
    polling : {"chained", "timed"}
        Next request at the previous reply's end-of-packet (paper), or every request at
        its fixed offset from the trigger.
    relay : {"byte", "packet"}
        Byte-by-byte relay (paper, one port) or per-packet store-and-forward in arrival order.
    relay_buffer_bytes : int
        Hub RAM for relayed bytes waiting for the slipring TX FIFO [byte].
    timer_hz : float
        Free-running timer whose low bits go into the packet [Hz].
    isr_latency_s, packet_build_s, relay_latency_s, turnaround_s : float
        Interrupt entry, conversions-done to first packet byte, byte received to byte in
        the slipring TX, the gap a new databus talker leaves [s].
    reply_timeout_byte_times : float
        Wait for an end-of-packet this many databus byte times after a request [-].
    request_after : {"tx_complete", "fifo_loaded"}
        Polling starts at the hub packet's transmit-complete, or when its last byte is
        in the TX FIFO.
    command_bytes : int
        Size of a sample command and of a request [byte].
    eop : bytes
        The end-of-packet sequence that ends a board's reply.
    horizon_s : float
        Triggers at or after this instant are not taken (end of the run) [s].
    """

    layout: Layout
    adc: Adc
    boards: tuple[tuple[str, int], ...]
    timer_hz: float
    isr_latency_s: float
    packet_build_s: float
    relay_latency_s: float
    turnaround_s: float
    reply_timeout_byte_times: float
    request_after: str
    command_bytes: int
    eop: bytes
    horizon_s: float
    ports: tuple[PortSpec, ...] = ()
    polling: str = "chained"
    relay: str = "byte"
    relay_buffer_bytes: int = 256
    #: On-board processing: the boards (indices) whose replies the hub does not relay
    #: (their samples are used on a blade board), and whether the sample command of a
    #: rev's first trigger carries the rev-start flag (opcode ``T``).
    unrelayed: frozenset = frozenset()
    rev_flag: bool = False
    #: ... and the longest on-board compute time, added to the reply watchdog [s].
    compute_allowance_s: float = 0.0
    #: The packet check (``packets.check``; the commands' follows, see
    #: :func:`~latency_model.packets.command_format`) and whether packets and commands
    #: carry the sequence number (``packets.sequence``).
    check: str = "additive"
    sequence: bool = False

    def __post_init__(self):
        if self.request_after not in REQUEST_AFTER:
            raise ValueError(f"request_after = {self.request_after!r}: allowed 'tx_complete', 'fifo_loaded'")
        if self.polling not in POLLING:
            raise ValueError(f"polling = {self.polling!r}: allowed 'chained', 'timed'")
        if self.relay not in RELAYS:
            raise ValueError(f"relay = {self.relay!r}: allowed 'byte', 'packet'")
        if not self.ports:
            # One port, 'databus', with every board in order (the paper's hub).
            object.__setattr__(self, "ports", (PortSpec(name="databus", boards=tuple(
                (name, addr, j, None) for j, (name, addr) in enumerate(self.boards))),))
        if self.relay == "byte" and len(self.ports) > 1:
            raise ValueError("relay = 'byte' with several ports would interleave their bytes: use 'packet'")


@dataclass(frozen=True, kw_only=True, slots=True)
class BoardSpec:
    """One accelerometer board on a databus.

    Attributes
    ----------
    index : int
        Position among the boards (0 = first polled); the signal source's board index.
    name : str
    address : int
        Databus address (1..).
    layout : Layout
        Its reply packet.
    adc : Adc
    board_trigger : {"simultaneous", "on_command"}
        A/D start with the hub's (a shared sync line, the paper's claim) or on receipt
        of the sample command.
    isr_latency_s, command_handling_s, turnaround_s : float
        Interrupt entry, request received to reply loaded, bus turnaround [s].
    """

    index: int
    name: str
    address: int
    layout: Layout
    adc: Adc
    board_trigger: str
    isr_latency_s: float
    command_handling_s: float
    turnaround_s: float
    #: On-board processing: the observer update's time on the board's dsPIC
    #: (``observer_cycles / fcy_hz``) [s], and the layouts of the shaft boards whose
    #: replies it overhears, with their board indices (empty: not a computing board).
    observer_compute_s: float = 0.0
    peers: tuple = ()
    #: The commands' format follows the packet check; with ``sequence`` the board echoes
    #: the sample command's sequence number in its reply.
    check: str = "additive"
    sequence: bool = False
    command_bytes: int = 4

    def __post_init__(self):
        if self.board_trigger not in BOARD_TRIGGERS:
            raise ValueError(f"board_trigger = {self.board_trigger!r}: allowed 'simultaneous', 'on_command'")


@dataclass(frozen=True, kw_only=True, slots=True)
class HostSpec:
    """The fixed-frame host.

    Attributes
    ----------
    hub_layout : Layout
    board_layouts : tuple of Layout
        In polling order: a frame is complete when one packet of each has arrived.
    rx_latency_s, compute_s : float
        Serial-driver latency and observer compute time per frame [s].
    board_order, max_queue_frames, partial_frames
        See the fields.
    """

    hub_layout: Layout
    board_layouts: tuple[Layout, ...]
    rx_latency_s: float
    compute_s: float
    #: Per board layout: (databus port index, rank in that port's polling order); empty:
    #: one port, in layout order (see :class:`~latency_model.components.host.Receiver`).
    board_order: tuple[tuple[int, int], ...] = ()
    #: A frame that would wait behind more than this many for the host is dropped.
    max_queue_frames: int = 2
    #: Partial frames (board items None) go to ``on_frame`` too (an observer that takes them).
    partial_frames: bool = True


@dataclass(frozen=True, kw_only=True, slots=True)
class ClockSpec:
    """The hub's sample clock (see :class:`~latency_model.components.hub_clock.HubClock`).

    Attributes
    ----------
    samples_per_rev : int
    timer_hz : float
        Rev-period capture timer rate [Hz].
    fallback_hz : float
        Free-running trigger rate [Hz].
    lost_pulse_factor : float
        An edge is lost when none arrives within this many periods of the previous [-].
    min_rpm : float
        Rotation at or below this is treated as none [rpm].
    warm_start : tuple (last_edge_s, period_s) or None
        A clock already locked before t = 0: the previous edge and the period it measured [s].
    """

    samples_per_rev: int
    timer_hz: float
    fallback_hz: float
    lost_pulse_factor: float
    min_rpm: float
    warm_start: tuple[float, float] | None = None
