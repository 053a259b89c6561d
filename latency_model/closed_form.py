"""Closed-form timeline of one undisturbed sample cycle.

Pure functions, no SimPy. The simulation never uses these: tests and reports do, to
check the discrete-event timeline against the sum of its parts, and to show the
critical path of the cycle. The cycle is *sequential* (McKillip & Keller 2011,
"Electronic System Delays"): the hub packet on the slipring, then a request and a reply
on the databus per board, each reply relayed byte by byte. So the wire time on the
critical path is

    n_hub * B_s + sum_i (n_cmd + n_reply_i) * B_d + (one relayed byte) * B_s

(74 byte times for the paper's rig: 23 + 4 + 21 + 4 + 21 + 1), not the 65 bytes the
slipring carries, and that is why the rig needs more than the 208 kbit/s its byte
count suggests.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, kw_only=True)
class CycleParams:
    """Everything the cycle's timing depends on (all times in seconds).

    Attributes
    ----------
    databus_byte_s, slipring_byte_s : float
        Character times of the two links [s].
    hub_packet_bytes, command_bytes : int
        Hub packet size, and size of each databus command [bytes] (23 and 4 in the paper).
    reply_bytes : tuple of int
        Reply size of each board in polling order [byte].
    hub_adc_busy_s : float
        Hub A/D start to last conversion done [s].
    isr_latency_s, packet_build_s, command_handling_s, turnaround_s, relay_latency_s : float
        Firmware times [s]: trigger to interrupt service, hub packet build, a board's
        command handling, the bus turnaround between talkers, and the hub's relay of a
        received byte.
    fifo_depth : int
        Transmit FIFO of the hub's slipring UART [bytes] (dsPIC33F: 4).
    request_after : {"tx_complete", "fifo_loaded"}
        When the hub starts polling: after its packet's last byte has left the slipring,
        or as soon as the rest of the packet fits in the FIFO.
    rx_latency_s, compute_s : float
        Host latencies [s].
    reply_ports : tuple of int or None
        The hub port of each reply (same order as ``reply_bytes``); None: one port. Every
        port runs at ``databus_byte_s``. With more than one port the ports are polled at
        the same time and the replies stored and forwarded whole onto the slipring, in
        the order they complete (the hub's ``packet`` relay).
    relay : {"byte", "packet"}
        The hub's relay policy (``packet`` is the one for several ports).
    """

    databus_byte_s: float
    slipring_byte_s: float
    hub_packet_bytes: int
    command_bytes: int
    reply_bytes: tuple[int, ...]
    hub_adc_busy_s: float
    isr_latency_s: float = 0.0
    packet_build_s: float = 0.0
    command_handling_s: float = 0.0
    turnaround_s: float = 0.0
    relay_latency_s: float = 0.0
    fifo_depth: int = 4
    request_after: str = "tx_complete"
    rx_latency_s: float = 0.0
    compute_s: float = 0.0
    reply_ports: tuple[int, ...] | None = None
    relay: str = "byte"


@dataclass(frozen=True)
class CycleTimes:
    """Closed-form event times of one cycle, from its trigger [s].

    Attributes
    ----------
    hub_packet_end_s : float
        Last byte of the hub packet has left the slipring [s].
    request_starts_s, reply_ends_s : tuple of float
        Start of each board's request and end of its reply on the databus, in polling
        order [s].
    cycle_s : float
        Last relayed byte has left the slipring: the cycle ``C`` [s].
    hub_done_s : float
        The hub is free again (last reply received): hub busy ``H`` [s].
    latency_s : float
        ``cycle_s`` plus the host's receive latency and compute time [s].
    """

    hub_packet_end_s: float
    request_starts_s: tuple[float, ...]
    reply_ends_s: tuple[float, ...]
    cycle_s: float
    hub_done_s: float
    latency_s: float


def cycle_times(p: CycleParams) -> CycleTimes:
    """Event times of one cycle that starts on an idle system (all links free).

    Parameters
    ----------
    p : CycleParams
        The cycle's sizes, byte times and latencies; ``p.relay`` picks the byte relay
        (one port, replies relayed byte by byte) or the store-and-forward of several ports.

    Returns
    -------
    CycleTimes
        Times from the trigger [s].

    Raises
    ------
    ValueError
        For a ``relay`` other than ``"byte"`` or ``"packet"``.
    """
    if p.relay == "packet":
        return _cycle_times_ports(p)
    if p.relay != "byte":
        raise ValueError(f"relay = {p.relay!r}: allowed 'byte', 'packet'")
    bd, bs = p.databus_byte_s, p.slipring_byte_s
    t_adc = p.isr_latency_s
    pkt_ready = t_adc + p.hub_adc_busy_s + p.packet_build_s
    pkt_end = pkt_ready + p.hub_packet_bytes * bs
    cmd_end = p.isr_latency_s + p.command_bytes * bd
    if p.request_after == "fifo_loaded":
        k = p.hub_packet_bytes - 1 - p.fifo_depth
        now = pkt_ready + k * bs if k >= 0 else pkt_ready
    else:
        now = pkt_end
    slip_free = pkt_end
    bus_free_hub = cmd_end
    last_board_end = None
    req_starts, reply_ends = [], []
    for n_reply in p.reply_bytes:
        ready = now + p.isr_latency_s
        if last_board_end is not None:
            ready = max(ready, last_board_end + p.turnaround_s)
        req_start = max(ready, bus_free_hub)
        req_end = req_start + p.command_bytes * bd
        bus_free_hub = req_end
        reply_start = max(req_end + p.command_handling_s, req_end + p.turnaround_s)
        reply_end = reply_start + n_reply * bd
        ready0 = reply_start + bd + p.relay_latency_s
        s0 = max(ready0, slip_free)
        slip_free = max(s0 + (n_reply - 1) * bs, ready0 + (n_reply - 1) * bd) + bs
        req_starts.append(req_start)
        reply_ends.append(reply_end)
        last_board_end = reply_end
        now = reply_end
    cycle = slip_free
    return CycleTimes(pkt_end, tuple(req_starts), tuple(reply_ends), cycle, now,
                      cycle + p.rx_latency_s + p.compute_s)


def _cycle_times_ports(p: CycleParams) -> CycleTimes:
    """Several ports polled at once (chained on each), replies stored and forwarded whole."""
    bd, bs = p.databus_byte_s, p.slipring_byte_s
    pkt_ready = p.isr_latency_s + p.hub_adc_busy_s + p.packet_build_s
    pkt_end = pkt_ready + p.hub_packet_bytes * bs
    if p.request_after == "fifo_loaded":
        k = p.hub_packet_bytes - 1 - p.fifo_depth
        start = pkt_ready + k * bs if k >= 0 else pkt_ready
    else:
        start = pkt_end
    cmd_end = p.isr_latency_s + p.command_bytes * bd
    n = len(p.reply_bytes)
    req_starts, reply_ends = [0.0] * n, [0.0] * n
    done = start
    ports = p.reply_ports if p.reply_ports is not None else (0,) * n
    for port in dict.fromkeys(ports):
        now, last_board_end, bus_free_hub = start, None, cmd_end
        for j in (j for j in range(n) if ports[j] == port):
            ready = now + p.isr_latency_s
            if last_board_end is not None:
                ready = max(ready, last_board_end + p.turnaround_s)
            req_start = max(ready, bus_free_hub)
            req_end = req_start + p.command_bytes * bd
            bus_free_hub = req_end
            reply_end = max(req_end + p.command_handling_s, req_end + p.turnaround_s) + p.reply_bytes[j] * bd
            req_starts[j], reply_ends[j] = req_start, reply_end
            last_board_end = now = reply_end
        done = max(done, now)
    slip_free = pkt_end
    for j in sorted(range(n), key=lambda j: reply_ends[j]):
        s0 = max(reply_ends[j] + p.relay_latency_s, slip_free)
        slip_free = s0 + p.reply_bytes[j] * bs
    return CycleTimes(pkt_end, tuple(req_starts), tuple(reply_ends), slip_free, done,
                      slip_free + p.rx_latency_s + p.compute_s)


def critical_path_byte_times(hub_packet_bytes: int, command_bytes: int, reply_bytes) -> int:
    """Character times on the critical path of a byte-relay cycle when both links share one baud.

    Parameters
    ----------
    hub_packet_bytes : int
        Hub packet size [bytes] (23 in the paper).
    command_bytes : int
        Size of each request on the databus [bytes] (4 in the paper).
    reply_bytes : sequence of int
        Reply size of each board in polling order [bytes] (21 per board in the paper).

    Returns
    -------
    int
        The hub packet, each request and reply, and the one relayed byte that follows
        the last reply onto the slipring [-]; multiply by the byte time for the wire time.

    Examples
    --------
    The paper's rig (see the module docstring):

    >>> critical_path_byte_times(23, 4, (21, 21))
    74
    """
    return hub_packet_bytes + sum(command_bytes + r for r in reply_bytes) + (1 if reply_bytes else 0)


def min_baud_bps(p: CycleParams, n_bits: int, window_s: float) -> float:
    """Smallest common baud (ideal baud generator) for which the cycle fits ``window_s``.

    Solves ``cycle_s(baud) = window_s`` by bisection (geometric midpoints, relative
    precision 1e-12) on the closed form, over 1 baud to 1 Gbaud; both links get the baud.

    Parameters
    ----------
    p : CycleParams
        The cycle; its two byte times are replaced, everything else kept.
    n_bits : int
        Bits per character on both links [bit] (:func:`latency_model.wire.bits_per_byte`).
    window_s : float
        Time the cycle must fit, trigger to the last relayed byte [s] (typically the
        sample interval).

    Returns
    -------
    float
        The baud [baud], upper end of the final bracket; ``inf`` when the latencies
        alone (no wire time) exceed the window.

    Examples
    --------
    The paper's 74 byte times of 10 bits in one 64/rev sample at 300 rpm (1/320 s),
    with no processing latencies:

    >>> p = CycleParams(databus_byte_s=0.0, slipring_byte_s=0.0, hub_packet_bytes=23,
    ...                 command_bytes=4, reply_bytes=(21, 21), hub_adc_busy_s=0.0)
    >>> round(min_baud_bps(p, 10, 1 / 320))
    236800
    """
    def cycle(baud: float) -> float:
        b = n_bits / baud
        return cycle_times(CycleParams(**{**p.__dict__, "databus_byte_s": b, "slipring_byte_s": b})).cycle_s

    lo, hi = 1.0, 1e9
    if cycle(hi) > window_s:
        return float("inf")
    for _ in range(200):
        mid = (lo * hi) ** 0.5
        if cycle(mid) > window_s:
            lo = mid
        else:
            hi = mid
        if hi / lo < 1 + 1e-12:
            break
    return hi
