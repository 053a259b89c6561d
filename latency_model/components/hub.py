"""The hub controller: samples, sends its packet, polls its ports' boards, relays their bytes.

The hub's firmware is interrupt-driven, and so is this model: the timer interrupt, the
UART transmit-complete and receive interrupts and a reply timeout are callbacks on SimPy
events, and they run the sample cycle of McKillip & Keller (2011, "Electronic System
Delays") for every trigger of the hub clock:

1. on the trigger, start the hub's A/D and send the *sample* command on every databus
   port;
2. when the conversions are done, send the hub packet (samples + timer) on the slipring;
3. at the end of that packet (``request_after = "tx_complete"``; or, as a what-if, when
   its last byte is in the TX FIFO), every port starts polling its boards, independently
   and at the same time. Polling ``chained`` (the paper): request the port's first board;
   on the end-of-packet of its reply request the next. Polling ``timed``: every request
   leaves at its board's fixed offset from the trigger, whatever the replies do;
4. when every port's last board has answered (or timed out), go idle until the next
   trigger.

Overrun policy ``skip``: a trigger that finds the cycle still running is not taken. It is
recorded as a skipped frame and counted; the running cycle finishes undisturbed. This
is what firmware that polls a "busy" flag in its timer interrupt does, and it keeps the
databus free of the collisions an aborted cycle would cause.

**Relay policy.** ``byte`` (the paper, one port): each byte of a reply is re-sent on the
slipring as it arrives. The bus delivers a board's reply at its last byte, with the
arrival time of every byte, and the hub queues the block on the slipring with byte ``k``
ready at ``arrival_k + relay_latency_s``; the slipring link then places each byte
exactly as a byte-by-byte relay would (see :mod:`.links`). ``packet`` (several ports):
store-and-forward: a reply is queued whole on the slipring when its last byte has
arrived, ``relay_latency_s`` later, in the order the replies complete. Interleaving
bytes of two ports would break the host's framing.

**Sequence numbers** (``packets.sequence``): the hub packet and every command of a cycle
carry the trigger count modulo 256 (the frame index's low byte), and every board's reply
the one of the sample command whose samples it sends, so that the host never mixes
cycles. The commands' check follows the packet check (:func:`~latency_model.packets.command_format`).

**Finite buffers.** Bytes waiting for the slipring sit in the hub's relay buffer
(``relay_buffer_bytes`` of RAM) and the UART's TX FIFO (``fifo_depth``); a byte leaves
them when its start bit goes out. A relayed byte that arrives to a full buffer is
dropped (byte relay) and a reply that does not fit is dropped whole (packet relay:
the buffer holds the replies waiting for the slipring plus the one just completed).
Drops are counted in :attr:`Hub.dropped_bytes`; the host sees broken packets and
discards them. The check costs nothing while the slipring keeps up (a relayed block
that starts when its first byte is ready, on a slipring no slower than the bus, never
waits in the buffer).
"""

from __future__ import annotations

from collections import deque

from latency_model.clock import timer_ticks
from latency_model.components.specs import HubSpec
from latency_model.packets import BROADCAST, OP_REQUEST, OP_SAMPLE, OP_SAMPLE_REV, command_format


class _Port:
    """One databus port of the hub: its bus, its boards, its polling state."""

    def __init__(self, hub, port_spec, bus):
        self.hub = hub
        self.name = port_spec.name
        self.bus = bus
        self.boards = list(port_spec.boards)  # (name, address, global board index, request offset)
        self.index = {name: j for name, _, j, _ in self.boards}
        self.names = [name for name, *_ in self.boards]
        fmt = hub.command_format
        self.addresses = [addr for _, addr, _, _ in self.boards]
        # Without sequence numbers a board's request is the same bytes every cycle.
        self.requests = [fmt.encode(OP_REQUEST, addr) for addr in self.addresses]
        # With on-board processing the watchdog also allows the boards' compute time.
        self.reply_timeout_s = hub.spec.reply_timeout_byte_times * bus.timing.byte_s + hub.spec.compute_allowance_s
        self.i = 0
        self.expect = None
        self.waiting = False
        self.poll_id = 0
        self.deadline_s = 0.0
        self.watchdog_set = False
        self.outstanding: set[str] = set()  # timed polling: boards asked and not yet answered
        self.to_send = 0                    # timed polling: requests not yet sent this cycle
        bus.attach("hub", self._on_bus_rx)
        self.cmd_route = bus.route("hub", "sample_cmd")
        self.request_routes = [bus.route("hub", "request", name, self._request_sent) for name in self.names]
        self.request_cols = [hub.frames.request_s[j] for _, _, j, _ in self.boards]
        self.bus_byte_s = bus.byte_s

    # -- chained polling (the paper) --------------------------------------------------
    def poll(self, i: int, now: float | None = None) -> None:
        """Request board ``i``'s packet, or end the port's cycle after its last board
        (``now``: ``env.now`` if the caller has read it [s])."""
        hub = self.hub
        rec = hub._rec
        if now is None:
            now = hub.env.now
        if i >= len(self.names):
            self.expect = None
            hub._port_done(now)
            return
        name = self.names[i]
        self.i = i
        self.expect = name
        self.waiting = True
        self.poll_id += 1
        bus = self.bus
        data = self.requests[i] if not hub.sequence else hub._command(OP_REQUEST, self.addresses[i], rec.frame)
        req = bus.send(self.request_routes[i], data, hub._bus_ready(bus, now), 0.0, rec, now)
        cols = self.request_cols[i]
        cols[0][rec.frame] = req.first_start_s
        cols[1][rec.frame] = req.last_end_s

    def _send_request(self, i: int, rec) -> None:
        hub = self.hub
        data = self.requests[i] if not hub.sequence else hub._command(OP_REQUEST, self.addresses[i], rec.frame)
        req = self.bus.send(self.request_routes[i], data, hub._bus_ready(self.bus, hub.env.now), 0.0, rec)
        cols = self.request_cols[i]
        cols[0][rec.frame] = req.first_start_s
        cols[1][rec.frame] = req.last_end_s

    def _reply_done(self, ok: bool, now: float | None = None) -> None:
        self.waiting = False
        if not ok:
            self.hub._timeout()
        self.poll(self.i + 1, now)

    def _request_sent(self, ev) -> None:
        """Transmit-complete of a request: start the reply timeout.

        Chained polling: the timeout is a SimPy event only when it can matter. The boards
        heard the request just before this callback (they attached first), so if the
        expected board has already queued a reply that ends by the deadline, the timeout
        is armed later only if that reply turns out unusable (see :meth:`_on_bus_rx`). The
        timeline is the same as with an unconditional timeout event. Timed polling: one
        timeout per request, for the board it asked."""
        req = ev  # the event is the transmission
        if self.hub.timed:
            env = self.hub.env
            env.timeout(self.reply_timeout_s, (req.route.peer, req.tag)).callbacks.append(self._timed_watchdog)
            return
        self.deadline_s = req.last_end_s + self.reply_timeout_s
        self.watchdog_set = False
        pending = self.bus.last_tx_by(self.expect)
        if (pending is None or pending.first_start_s < req.last_end_s
                or pending.last_end_s > self.deadline_s):
            self._arm_watchdog()

    def _arm_watchdog(self) -> None:
        self.watchdog_set = True
        env = self.hub.env
        env.timeout(max(self.deadline_s - env.now, 0.0), self.poll_id).callbacks.append(self._watchdog)

    def _watchdog(self, ev) -> None:
        if self.waiting and ev.value == self.poll_id:
            self._reply_done(False)

    # -- hub-timed polling -----------------------------------------------------------
    def start_timed(self, rec) -> None:
        """At the trigger: schedule every request at its offset from the trigger."""
        env = self.hub.env
        self.outstanding = set()
        self.to_send = len(self.boards)
        if not self.boards:
            self.hub._port_done()
            return
        for i, (_, _, _, offset_s) in enumerate(self.boards):
            t = rec.trigger_s + offset_s
            env.timeout(max(t - env.now, 0.0), (i, rec)).callbacks.append(self._timed_request)

    def _timed_request(self, ev) -> None:
        i, rec = ev.value
        self.to_send -= 1
        self.outstanding.add(self.names[i])
        self._send_request(i, rec)

    def _timed_watchdog(self, ev) -> None:
        name, rec = ev.value
        if rec is self.hub._rec and name in self.outstanding:
            self.hub._timeout()
            self._timed_answered(name)

    def _timed_answered(self, name: str) -> None:
        self.outstanding.discard(name)
        if not self.outstanding and self.to_send == 0:
            self.hub._port_done()

    # -- receive interrupt -----------------------------------------------------------
    def _on_bus_rx(self, ev) -> None:
        """Receive interrupt: relay a board's block, and see if it ended an awaited reply."""
        tx = ev  # the event is the transmission
        data = tx.received_data() if tx.corrupted else tx.data
        talker = tx.route.talker
        j = self.index[talker]
        hub = self.hub
        now = hub.env.now
        if j in hub.unrelayed:
            hub._reply_heard(j, tx)  # on-board processing: a blade board uses it, the host does not
        else:
            hub._relay(j, tx, data, self.bus_byte_s, now)
        if hub.timed:
            if talker in self.outstanding and tx.tag is hub._rec and data.endswith(hub.eop):
                self._timed_answered(talker)
            return
        if not self.waiting or talker != self.expect:
            return
        if data.endswith(hub.eop):
            self.waiting = False  # :meth:`_reply_done` of a good reply, inline
            self.poll(self.i + 1, now)
        elif not self.watchdog_set:
            self._arm_watchdog()


class Hub:
    """The hub controller and its relay.

    Parameters
    ----------
    env : simpy.Environment
    spec : HubSpec
        Packet layout, A/D, ports with their boards (and addresses), polling and relay
        policies, buffer size, firmware latencies.
    buses : sequence of HalfDuplexBus
        One databus per port, in the order of ``spec.ports``.
    slipring : SerialLink
    source : signal source
        ``hub_counts(rec, start_s, offsets_s)`` gives the sampled counts.
    recorder : callable
        ``recorder(k_in_rev, rev, locked, t_s)`` adds the frame's row to ``frames`` and
        returns its :class:`~latency_model.records.FrameRecord` handle.
    frames : FrameColumns
        The per-frame columns the hub fills in (the sample command's are the first port's).

    Attributes
    ----------
    overruns, timeouts, dropped_bytes : int
        Skipped triggers, reply timeouts, relayed bytes dropped on a full buffer.
    max_backlog_bytes : int
        Most bytes seen waiting in the relay buffer and TX FIFO (0 until a block had to wait).
    """

    def __init__(self, env, spec: HubSpec, *, buses, slipring, source, recorder, frames):
        self.env = env
        self.spec = spec
        self.layout = spec.layout
        self.adc = spec.adc
        self.buses = list(buses)
        if len(self.buses) != len(spec.ports):
            raise ValueError(f"{len(self.buses)} buses for {len(spec.ports)} ports")
        self.bus = self.buses[0]
        self.slipring = slipring
        self.boards = list(spec.boards)
        self.source = source
        self.recorder = recorder
        self.frames = frames
        self.timer_hz = spec.timer_hz
        self.isr_latency_s = spec.isr_latency_s
        self.packet_build_s = spec.packet_build_s
        self.relay_latency_s = spec.relay_latency_s
        self.turnaround_s = spec.turnaround_s
        self.fifo_loaded = spec.request_after == "fifo_loaded"
        self.timed = spec.polling == "timed"
        self.byte_relay = spec.relay == "byte"
        self.capacity_bytes = spec.relay_buffer_bytes + slipring.timing.fifo_depth
        self.eop = spec.eop
        self.horizon_s = spec.horizon_s
        #: Sequence numbers (``packets.sequence``): the trigger count modulo 256 in the hub
        #: packet and every command of the cycle.
        self.sequence = spec.sequence
        self.command_format = fmt = command_format(spec.command_bytes, spec.check, spec.sequence)
        self._commands: dict = {}
        self.sample_cmd = fmt.encode(OP_SAMPLE, BROADCAST)
        # On-board processing: the first trigger of a rev sends the rev-start flag.
        self.rev_cmd = fmt.encode(OP_SAMPLE_REV, BROADCAST) if spec.rev_flag else None
        self.unrelayed = spec.unrelayed
        self.busy = False
        #: ``replay(rec, now) -> bool``: runs a clean cycle in one event and says so
        #: (:class:`~latency_model.components.replay.CycleReplay`), or None: every cycle
        #: takes the full path.
        self.replay = None
        self.overruns = 0
        self.timeouts = 0
        self.dropped_bytes = 0
        self.max_backlog_bytes = 0
        self._rec = None
        self._active = 0
        self._recent: list = []  # the hub's latest slipring blocks (some may hold unsent bytes)
        self.ports = [_Port(self, ps, bus) for ps, bus in zip(spec.ports, self.buses)]
        # The routes of the hub's blocks, and the frame columns it writes (the columns
        # grow in place, so holding them is safe).
        self._packet_route = slipring.route("hub", "hub_packet",
                                            then=None if self.fifo_loaded else self._packet_sent)
        self._relay_routes = [slipring.route("hub", "relay", name) for name, _ in self.boards]
        self._slip_uart = self._packet_route.uart
        self._slip_byte_s = slipring.byte_s
        self._one_port = self.ports[0] if len(self.ports) == 1 else None
        self._adc_col = frames.adc_start_s[0]
        self._cmd_cols = frames.sample_cmd_s
        self._packet_cols = frames.hub_packet_s
        self._reply_cols = frames.reply_s
        self._relay_cols = frames.relay_s
        #: The A/D's conversion time, start to last result [s] (``adc.busy_s``, a property).
        self._adc_busy_s = self.adc.busy_s

    # -- interrupts: the hub firmware is interrupt-driven, and so is this model ---------
    def on_trigger(self, k_in_rev: int, rev: int, locked: bool) -> None:
        """Timer interrupt of the hub clock: start a sample cycle, or skip the trigger."""
        env = self.env
        now = env.now
        if now >= self.horizon_s:
            return
        rec = self.recorder(k_in_rev, rev, locked, now)
        i = rec.frame
        if self.busy:
            self.frames.skipped[i] = 1
            self.overruns += 1
            return
        if self.replay is not None and self.replay(rec, now):
            return
        self.busy = True
        self._rec = rec
        self._active = len(self.ports)
        start = now + self.isr_latency_s
        self._adc_col[i] = start
        adc, slip = self.adc, self.slipring
        counts = self.source.hub_counts(rec, start, adc.offsets_s)
        port = self._one_port or self.ports[0]
        sample_cmd = self.sample_cmd if self.rev_cmd is None or k_in_rev else self.rev_cmd
        if self.sequence:
            sample_cmd = self._command(OP_SAMPLE if self.rev_cmd is None or k_in_rev else OP_SAMPLE_REV,
                                       BROADCAST, i)
        cmd = port.bus.send(port.cmd_route, sample_cmd, self._bus_ready(port.bus, now), 0.0, rec, now)
        c0, c1 = self._cmd_cols
        c0[i] = cmd.first_start_s
        c1[i] = cmd.last_end_s
        if self._one_port is None:
            for port in self.ports[1:]:
                port.bus.send(port.cmd_route, sample_cmd, self._bus_ready(port.bus, now), 0.0, rec, now)
        data = (self.layout.encode(counts, timer_ticks(now, self.timer_hz), i & 0xFF) if self.sequence
                else self.layout.encode(counts, timer_ticks(now, self.timer_hz)))
        ready = start + self._adc_busy_s + self.packet_build_s
        idle = self._slip_uart.free_s <= ready
        pkt = slip.send(self._packet_route, data, ready, 0.0, rec, now)
        if idle:
            self._recent = [pkt]  # the UART was idle: every earlier block has left
        else:
            self._note_slip(pkt)
        if self.timed:
            for port in self.ports:
                port.start_timed(rec)
        elif self.fifo_loaded:
            # The last byte enters the FIFO when byte n-1-depth moves to the shift register.
            k = pkt.n_bytes - 1 - slip.timing.fifo_depth
            t_next = pkt.byte_start_s(k) if k >= 0 else pkt.ready_s
            env.timeout(max(t_next - now, 0.0)).callbacks.append(self._packet_sent)
        p0, p1 = self._packet_cols
        p0[i] = pkt.first_start_s
        p1[i] = pkt.last_end_s

    def _packet_sent(self, ev) -> None:
        """Transmit-complete of the hub packet (or its last byte in the FIFO): start polling
        every port (chained polling; timed polling ignores it)."""
        if self.timed:
            return
        if self._one_port is not None:
            self._one_port.poll(0)
            return
        for port in self.ports:
            port.poll(0)

    def _port_done(self, now: float | None = None) -> None:
        """A port's cycle is over (``now``: ``env.now`` if the caller has read it [s])."""
        self._active -= 1
        if self._active <= 0:
            self.frames.hub_done_s[self._rec.frame] = self.env.now if now is None else now
            self.busy = False

    def _timeout(self) -> None:
        self.timeouts += 1
        self.frames.timeouts[self._rec.frame] += 1

    # -- the relay ---------------------------------------------------------------------
    def _reply_heard(self, j: int, tx) -> None:
        """Board ``j``'s reply, heard and not relayed (on-board processing): its databus times only."""
        rec = tx.tag
        if rec is not None:
            f = rec.frame
            rep = self.frames.reply_s[j]
            if rep[0][f] != rep[0][f]:
                rep[0][f] = tx.first_start_s
                rep[1][f] = tx.last_end_s

    def _relay(self, j: int, tx, data: bytes, bus_byte_s: float, now: float) -> None:
        """Relay board ``j``'s block ``tx`` (its bytes as received, ``data``) onto the
        slipring, at ``now`` (``env.now``) [s]."""
        rec = tx.tag
        if self.byte_relay:
            # Byte k arrived at the end of its stop bit; boards send back to back, so the
            # arrivals are one databus byte time apart.
            ready, spacing = tx.first_start_s + bus_byte_s + self.relay_latency_s, bus_byte_s
        else:
            ready, spacing = now + self.relay_latency_s, 0.0
        route = self._relay_routes[j]
        if self._slip_uart.free_s <= ready and (self._slip_byte_s <= spacing if spacing
                                                else len(data) <= self.capacity_bytes):
            # The slipring is free and keeps up: no byte waits in the buffer.
            first = last = self.slipring.send(route, data, ready, spacing, rec, now)
            self._recent = [first]  # the UART was idle: every earlier block has left
        else:
            first, last = self._relay_buffered(route, data, ready, spacing, rec)
        if rec is not None and first is not None:
            f = rec.frame
            rep = self._reply_cols[j]
            if rep[0][f] != rep[0][f]:  # still NaN: the board's first reply in this frame
                rep[0][f] = tx.first_start_s
                rep[1][f] = tx.last_end_s
                rel = self._relay_cols[j]
                rel[0][f] = first.first_start_s
                rel[1][f] = last.last_end_s

    #: The hub's latest slipring blocks kept for the buffer check: enough to cover any
    #: backlog the buffer can hold (blocks are at least a few bytes), trimmed in bulk.
    RECENT_BLOCKS = 512

    def _note_slip(self, block) -> None:
        recent = self._recent
        recent.append(block)
        if len(recent) > 2 * self.RECENT_BLOCKS:
            del recent[: -self.RECENT_BLOCKS]

    def _waiting_starts(self, t_s: float) -> list[float]:
        """Start instants of the hub's slipring bytes still waiting at ``t_s`` (sorted)."""
        out = []
        for blk in reversed(self._recent):
            if blk.last_end_s <= t_s:
                break  # blocks leave one UART in order: the older ones are gone too
            if blk.last_end_s - self.slipring.byte_s > t_s:
                out.extend(float(s) for s in blk.byte_starts_s() if s > t_s)
        return sorted(out)

    def _relay_buffered(self, route, data: bytes, ready: float, spacing: float, rec):
        """A relay that may wait in the buffer: drop what does not fit, send the rest as
        runs of consecutive bytes. Returns the first and last block sent (or None, None)."""
        slip, cap = self.slipring, self.capacity_bytes
        b = slip.byte_s
        waiting = deque(self._waiting_starts(ready))
        free = self._slip_uart.free_s
        n = len(data)
        if spacing == 0.0:
            # Store-and-forward: the whole reply fits, or it is dropped.
            if len(waiting) + n > cap:
                self.dropped_bytes += n
                return None, None
            self.max_backlog_bytes = max(self.max_backlog_bytes, len(waiting) + n)
            blk = slip.send(route, data, ready, 0.0, rec)
            self._note_slip(blk)
            return blk, blk
        keep = []
        for k in range(n):
            t = ready + k * spacing
            while waiting and waiting[0] <= t:
                waiting.popleft()
            if len(waiting) >= cap:
                keep.append(False)
                continue
            start = t if t > free else free
            free = start + b
            waiting.append(start)
            keep.append(True)
            if len(waiting) > self.max_backlog_bytes:
                self.max_backlog_bytes = len(waiting)
        self.dropped_bytes += keep.count(False)
        first = last = None
        k = 0
        while k < n:
            if not keep[k]:
                k += 1
                continue
            m = k
            while m < n and keep[m]:
                m += 1
            blk = slip.send(route, data[k:m], ready + k * spacing, spacing, rec)
            self._note_slip(blk)
            first = first or blk
            last = blk
            k = m
        return first, last

    def _command(self, opcode: int, address: int, frame: int) -> bytes:
        """A command of the cycle of trigger ``frame`` (with sequence numbers), made once."""
        key = (opcode, address, frame & 0xFF)
        data = self._commands.get(key)
        if data is None:
            data = self._commands[key] = self.command_format.encode(opcode, address, frame & 0xFF)
        return data

    def _bus_ready(self, bus, now: float) -> float:
        """Earliest the hub may drive ``bus``: after its interrupt latency, and a turnaround
        after another talker's last byte [s]. Only a byte already heard counts: the hub
        cannot know of a reply still to come, so after a reply timeout it talks, and a
        late reply collides."""
        ready = now + self.isr_latency_s
        talker = bus.last_talker
        if talker is not None and talker != "hub" and bus.last_end_s <= now:
            after = bus.last_end_s + self.turnaround_s
            if after > ready:  # max(ready, after), without the builtin's argument parsing
                ready = after
        return ready
