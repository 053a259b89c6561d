"""The hub controller: samples, sends its packet, polls the boards, relays their bytes.

The hub's firmware is interrupt-driven, and so is this model: the timer interrupt, the
UART transmit-complete and receive interrupts and a reply timeout are callbacks on SimPy
events, and they run the sample cycle of McKillip & Keller (2011, "Electronic System
Delays") for every trigger of the hub clock:

1. on the trigger, start the hub's A/D and send the *sample* command on the databus;
2. when the conversions are done, send the hub packet (samples + timer) on the slipring;
3. at the end of that packet (``request_after = "tx_complete"``; or, as a what-if, when
   its last byte is in the TX FIFO), send a *request* for the first board; relay each
   byte of its reply onto the slipring as it arrives; on its end-of-packet sequence
   request the next board;
4. when the last board has answered (or timed out), go idle until the next trigger.

Overrun policy ``skip``: a trigger that finds the cycle still running is not taken. It is
recorded as a skipped frame and counted; the running cycle finishes undisturbed. This
is what firmware that polls a "busy" flag in its timer interrupt does, and it keeps the
databus free of the collisions an aborted cycle would cause.

The relay is computed per block: the bus delivers a board's reply at its last byte,
with the arrival time of every byte, and the hub queues the block on the slipring with
byte ``k`` ready at ``arrival_k + relay_latency_s``. The slipring link then places each
byte exactly as a byte-by-byte relay would (see :mod:`.links`); no byte reaches the
slipring before it has arrived at the hub.
"""

from __future__ import annotations

from ..packets import BROADCAST, OP_REQUEST, OP_SAMPLE, command
from .hub_clock import timer_ticks
from .specs import HubSpec


class Hub:
    """The hub controller and its relay.

    Parameters
    ----------
    env : simpy.Environment
    spec : HubSpec
        Packet layout, A/D, boards polled (with addresses), firmware latencies.
    bus : HalfDuplexBus
        The databus.
    slipring : SerialLink
    source : signal source
        ``hub_counts(rec, start_s, offsets_s)`` gives the sampled counts.
    recorder : callable
        ``recorder(k_in_rev, rev, locked, t_s)`` adds the frame's row to ``frames`` and
        returns its :class:`~latency_model.records.FrameRecord` handle.
    frames : FrameColumns
        The per-frame columns the hub fills in.
    """

    def __init__(self, env, spec: HubSpec, *, bus, slipring, source, recorder, frames):
        self.env = env
        self.spec = spec
        self.layout = spec.layout
        self.adc = spec.adc
        self.bus = bus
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
        self.reply_timeout_s = spec.reply_timeout_byte_times * bus.timing.byte_s
        self.fifo_loaded = spec.request_after == "fifo_loaded"
        self.eop = spec.eop
        self.horizon_s = spec.horizon_s
        self.sample_cmd = command(OP_SAMPLE, BROADCAST, spec.command_bytes)
        self.requests = [command(OP_REQUEST, addr, spec.command_bytes) for _, addr in self.boards]
        self._board_index = {name: j for j, (name, _) in enumerate(self.boards)}
        self._names = [name for name, _ in self.boards]
        self.busy = False
        self.overruns = 0
        self.timeouts = 0
        self._rec = None
        self._i = 0
        self._expect = None
        self._waiting = False
        self._poll_id = 0
        self._deadline_s = 0.0
        self._watchdog_set = False
        bus.attach("hub", self._on_bus_rx)
        # The routes of the hub's blocks, and the frame columns it writes (the columns
        # grow in place, so holding them is safe).
        self._cmd_route = bus.route("hub", "sample_cmd")
        self._packet_route = slipring.route("hub", "hub_packet",
                                            then=None if self.fifo_loaded else self._packet_sent)
        self._request_routes = [bus.route("hub", "request", name, self._request_sent) for name in self._names]
        self._relay_routes = [slipring.route("hub", "relay", name) for name in self._names]
        self._adc_col = frames.adc_start_s[0]
        self._cmd_cols = frames.sample_cmd_s
        self._packet_cols = frames.hub_packet_s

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
        self.busy = True
        self._rec = rec
        start = now + self.isr_latency_s
        self._adc_col[i] = start
        adc, slip = self.adc, self.slipring
        counts = self.source.hub_counts(rec, start, adc.offsets_s)
        cmd = self.bus.send(self._cmd_route, self.sample_cmd, self._bus_ready(now), 0.0, rec)
        c0, c1 = self._cmd_cols
        c0[i] = cmd.first_start_s
        c1[i] = cmd.last_end_s
        data = self.layout.encode(counts, timer_ticks(now, self.timer_hz))
        ready = start + adc.busy_s + self.packet_build_s
        pkt = slip.send(self._packet_route, data, ready, 0.0, rec)
        if self.fifo_loaded:
            # The last byte enters the FIFO when byte n-1-depth moves to the shift register.
            k = pkt.n_bytes - 1 - slip.timing.fifo_depth
            t_next = pkt.byte_start_s(k) if k >= 0 else pkt.ready_s
            env.timeout(max(t_next - now, 0.0)).callbacks.append(self._packet_sent)
        p0, p1 = self._packet_cols
        p0[i] = pkt.first_start_s
        p1[i] = pkt.last_end_s

    def _packet_sent(self, ev) -> None:
        """Transmit-complete of the hub packet (or its last byte in the FIFO): start polling."""
        self._poll(0)

    def _poll(self, i: int) -> None:
        """Request board ``i``'s packet, or end the cycle after the last board."""
        rec = self._rec
        if i >= len(self._names):
            self._expect = None
            self.frames.hub_done_s[rec.frame] = self.env.now
            self.busy = False
            return
        name = self._names[i]
        self._i = i
        self._expect = name
        self._waiting = True
        self._poll_id += 1
        req = self.bus.send(self._request_routes[i], self.requests[i], self._bus_ready(self.env.now), 0.0, rec)
        cols = self.frames.request_s[i]
        cols[0][rec.frame] = req.first_start_s
        cols[1][rec.frame] = req.last_end_s

    def _reply_done(self, ok: bool) -> None:
        self._waiting = False
        if not ok:
            self.timeouts += 1
            self.frames.timeouts[self._rec.frame] += 1
        self._poll(self._i + 1)

    def _on_bus_rx(self, ev) -> None:
        """Receive interrupt: relay a board's block, and see if it ended the awaited reply."""
        tx = ev  # the event is the transmission
        data = tx.received_data() if tx.corrupted else tx.data
        talker = tx.route.talker
        j = self._board_index[talker]
        rec = tx.tag
        # Byte k arrived at the end of its stop bit; boards send back to back, so the
        # arrivals are one databus byte time apart. (The first byte starts at
        # first_start_s: tx.byte_end_s(0), without the call.)
        bus_byte_s = self.bus.byte_s
        relay = self.slipring.send(self._relay_routes[j], data,
                                   tx.first_start_s + bus_byte_s + self.relay_latency_s, bus_byte_s, rec)
        if rec is not None:
            f = rec.frame
            rep = self.frames.reply_s[j]
            if rep[0][f] != rep[0][f]:  # still NaN: the board's first reply in this frame
                rep[0][f] = tx.first_start_s
                rep[1][f] = tx.last_end_s
                rel = self.frames.relay_s[j]
                rel[0][f] = relay.first_start_s
                rel[1][f] = relay.last_end_s
        if not self._waiting or talker != self._expect:
            return
        if data.endswith(self.eop):
            self._reply_done(True)
        elif not self._watchdog_set:
            self._arm_watchdog()

    def _request_sent(self, ev) -> None:
        """Transmit-complete of a request: start the reply timeout.

        The timeout is a SimPy event only when it can matter. The boards heard the
        request just before this callback (they attached first), so if the expected
        board has already queued a reply that ends by the deadline, the timeout is armed
        later only if that reply turns out unusable (see :meth:`_on_bus_rx`). The
        timeline is the same as with an unconditional timeout event."""
        req = ev  # the event is the transmission
        self._deadline_s = req.last_end_s + self.reply_timeout_s
        self._watchdog_set = False
        pending = self.bus.last_tx_by(self._expect)
        if (pending is None or pending.first_start_s < req.last_end_s
                or pending.last_end_s > self._deadline_s):
            self._arm_watchdog()

    def _arm_watchdog(self) -> None:
        self._watchdog_set = True
        env = self.env
        env.timeout(max(self._deadline_s - env.now, 0.0), self._poll_id).callbacks.append(self._watchdog)

    def _watchdog(self, ev) -> None:
        if self._waiting and ev.value == self._poll_id:
            self._reply_done(False)

    def _bus_ready(self, now: float) -> float:
        """Earliest the hub may drive the bus: after its interrupt latency, and a turnaround
        after another talker's last byte [s]. Only a byte already heard counts: the hub
        cannot know of a reply still to come, so after a reply timeout it talks, and a
        late reply collides."""
        ready = now + self.isr_latency_s
        bus = self.bus
        talker = bus.last_talker
        if talker is not None and talker != "hub" and bus.last_end_s <= now:
            after = bus.last_end_s + self.turnaround_s
            if after > ready:  # max(ready, after), without the builtin's argument parsing
                ready = after
        return ready
