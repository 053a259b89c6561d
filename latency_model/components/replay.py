"""The clean sample cycle in one event: the full path's arithmetic, without its events.

A sample cycle of the hub (:mod:`.hub`) on an undisturbed rig is a fixed chain: the
sample command and the hub packet at the trigger, then, board after board, a request, the
board's reply and its relay onto the slipring, each block's times computed by
:meth:`SerialLink.send <latency_model.components.links.SerialLink.send>` at the event of
the one before. When nothing outside the cycle can act on it while it runs, that chain
depends only on the state at the trigger, so :class:`CycleReplay` computes it there, with
the very same floating-point operations in the same order (every event instant as SimPy
forms it, ``now + (end - now)``), writes the same frame columns and link, board and hub
state, and leaves **one** SimPy event, at the instant the full path's last reply would
fire: there the host takes the frame (and runs the observer) and the hub goes idle. The
outputs are bit-identical to the full path's; only the per-block objects of frames that
are not retained and the intermediate events are not made.

A cycle is replayed only if it is *clean*; anything else runs the full path:

* the rig: one databus port, chained polling, requests after the hub packet's
  transmit-complete, no rev-start flag, every board a plain
  :class:`~latency_model.components.board.Board` relayed to the host, the host hearing
  exactly the hub and the boards (no listener added or wrapped since: checked at every
  trigger through :attr:`SerialLink.generation`);
* the frame: not one the retention policy keeps whatever happens (its blocks would be
  logged), the databus silent at the trigger, the hub's slipring transmitter idle, the
  host with no frame open and nothing buffered, every board powered;
* the cycle itself: no line fault's window overlapping it, no collision, every reply
  heard by its deadline (no reply timeout is armed), every relay without a wait in the
  hub's buffer, nothing delivered at or after the end of the run; with sequence numbers,
  every board takes the cycle's commands (as it does unless a fault garbles them);
* the outside: no SimPy event is due before or at the cycle's last instant (``env.peek()``,
  which covers the 1/rev edges, fault windows, the host's watchdog, a controller, the end
  of a ``run(until=...)`` chunk), nor any event still to be scheduled from within the
  trigger's own callbacks (the hub clock's next timeout; a faulty pickup's extra edges).
  Events that fall in a cycle would otherwise interleave with its steps; with none, the
  order of all remaining events is the full path's too.

Every cycle is checked and computed from the components' state at its trigger; the
replay keeps nothing between cycles but constants of the rig.
"""

from __future__ import annotations

from latency_model.clock import timer_ticks
from latency_model.components.board import _REPLY, _SAMPLE, Board
from latency_model.components.links import Block
from latency_model.packets import BROADCAST, OP_REQUEST, OP_SAMPLE

_new = object.__new__


class CycleReplay:
    """One-event replay of the hub's clean sample cycles.

    Parameters
    ----------
    env : simpy.Environment
    hub : Hub
    boards : sequence of Board
        Every board of the rig.
    host : HostReceiver
    unscheduled_s : callable
        ``unscheduled_s()``, asked from within the trigger: the earliest instant an event
        may fire that is not scheduled yet but will be before the trigger's callbacks
        return [s]: the hub clock's next timeout (:meth:`HubClock.next_fire_s
        <latency_model.components.hub_clock.HubClock.next_fire_s>`), or -inf while the
        1/rev source has edges to schedule after this one (``RevSource.settled``).
    pinned : callable
        ``pinned(frame) -> bool``: whether the retention policy keeps ``frame``'s blocks
        whatever happens (:meth:`Retention.pinned <latency_model.records.Retention.pinned>`);
        such a frame runs the full path.
    timeless : callable, optional
        ``timeless() -> bool``: whether what the host calls when it takes a frame reads
        nothing of the present (``env.now``): an observer with no listeners, or none.
        Then a replayed cycle's frame is taken at its trigger, without an event (see
        :meth:`__call__`). Default: never.

    Attributes
    ----------
    ok : bool
        Whether the rig allows the replay at all (see the module docstring); when False,
        :meth:`__call__` always declines.
    replayed : int
        Cycles replayed [-].
    """

    def __init__(self, *, env, hub, boards, host, unscheduled_s, pinned, timeless=None):
        self.env = env
        self.hub = hub
        self.host = host
        self.unscheduled_s = unscheduled_s
        self.pinned = pinned
        self.timeless = timeless if timeless is not None else (lambda: False)
        self.replayed = 0
        self._gen = None
        self._listeners_seen = False
        self.ok = self._rig_ok(boards)

    def _rig_ok(self, boards) -> bool:
        """The static conditions (the rig's policies), and the per-board constants."""
        hub, host = self.hub, self.host
        if (len(hub.ports) != 1 or hub.timed or hub.fifo_loaded or hub.unrelayed or hub.rev_cmd is not None
                or hub.sequence != host.sequence):
            return False
        port = hub.ports[0]
        self.port, self.bus, self.slip = port, port.bus, hub.slipring
        by_name = {b.name: b for b in boards}
        try:
            order = [by_name[name] for name in port.names]
        except KeyError:
            return False
        if not order or any(type(b) is not Board or b.bus is not self.bus for b in order):
            return False
        if len(order) != len(boards) or host._n_boards != len(order):
            return False
        if host.layouts.get(host.hub_id) is not hub.layout:
            return False
        # The host takes the boards in polling order, each once (without sequence numbers,
        # its order check passes; with, a board's packet of the open frame's cycle always does).
        bits = 0
        for b in order:
            lay = b.layout
            # every reply ends with the end-of-packet sequence the hub waits for
            ends_eop = lay.fields[-1].role == "eop" and lay.eop.endswith(hub.eop)
            if host.layouts.get(lay.sender_id) is not lay or (hub.eop and not ends_eop):
                return False
            blocked, bit = host._bits[lay.sender_id]
            if bits & blocked and not hub.sequence:
                return False
            bits |= bit
        # What each board makes of the hub's commands: the sample command samples, its
        # own request asks for its reply (with sequence numbers: checked every cycle).
        for j, b in enumerate(order):
            if not hub.sequence and (b._action(hub.sample_cmd)[0] != _SAMPLE
                                     or b._action(port.requests[j])[0] != _REPLY):
                return False
        self.order = order
        self._seq = [b._action(hub.sample_cmd)[1] for b in order]
        self._layouts = [b.layout for b in order]
        self._slots = [port.index[b.name] for b in order]  # global board index
        self._names = ("hub", *(b.name for b in order))
        self._on_command = any(b.on_command for b in order)
        # Per-block constants of the arithmetic: ``(n - 1) * byte_s`` is the same double
        # whether computed here or in :meth:`SerialLink.send`.
        bb, bs = self.bus.byte_s, self.slip.byte_s
        self._byte_s = (bb, bs)
        self._cmd_k = (len(hub.sample_cmd) - 1) * bb
        self._pkt_k = (hub.layout.n_bytes - 1) * bs
        # Per board: the arithmetic's constants, and where its times go.
        self._steps = [(brd, (len(port.requests[k]) - 1) * bb, (brd.layout.n_bytes - 1) * bb,
                        (brd.layout.n_bytes - 1) * bs, brd.layout.n_bytes, brd._reply_route.uart, brd.turnaround_s)
                       for k, brd in enumerate(order)]
        self._commit = [(brd, brd._reply_route.uart, port.request_cols[k], hub._reply_cols[j], hub._relay_cols[j])
                        for k, (brd, j) in enumerate(zip(order, self._slots))]
        self._n_boards = len(order)
        # The components' fixed parts the cycle writes (made once, at their construction).
        self._hub_uart, self._slip_uart = port.cmd_route.uart, hub._slip_uart
        self._cmd_cols, self._packet_cols = hub._cmd_cols, hub._packet_cols
        self._last_route = hub._relay_routes[self._slots[-1]]
        # The hub's firmware latencies and policies (fixed for the run: no hook changes them).
        self._hub_k = (hub.isr_latency_s, hub.turnaround_s, hub._adc_busy_s, hub.packet_build_s,
                       port.reply_timeout_s, hub.relay_latency_s, hub.byte_relay, hub.capacity_bytes)
        self._bus_lens = [len(hub.sample_cmd)]
        for k, brd in enumerate(order):
            self._bus_lens += (len(port.requests[k]), brd.layout.n_bytes)
        self._slip_lens = [hub.layout.n_bytes] + [brd.layout.n_bytes for brd in order]
        self._bus_bytes, self._slip_bytes = sum(self._bus_lens), sum(self._slip_lens)
        self._bus_blocks, self._slip_blocks = len(self._bus_lens), len(self._slip_lens)
        # Stand-ins for the packets of a host that reads only their lengths (see __call__).
        self._blank = [bytes(lay.n_bytes) for lay in (hub.layout, *self._layouts)]
        # What the packets' decoding would give back of their counts (see __call__).
        self._ranges = [lay.item_range for lay in (hub.layout, *self._layouts)]
        # Whether each node's source vouches that its counts are Python ints (``int_counts``,
        # as the sensor model's are): then only their range is checked.
        self._ints = [getattr(src, "int_counts", False) is True for src in (hub.source, *(b.source for b in order))]
        # Whether every count of every node is sure to be such an int, without a look: each
        # node's source vouches for ints within a range (``count_range``, as the sensor
        # model's A/D does) that its field holds.
        sure = True
        for k, (src, node, lay) in enumerate(zip((hub.source, *(b.source for b in order)),
                                                 (0, *(b.index + 1 for b in order)), (hub.layout, *self._layouts))):
            count_range = getattr(src, "count_range", None) if self._ints[k] else None
            if count_range is None or not lay.n_items:
                sure = False
                break
            lo, hi = count_range(node)
            sure = sure and self._ranges[k][0] <= lo <= hi <= self._ranges[k][1]
        self._sure = sure
        self._timer_mod = hub.layout.timer_modulus
        k_of = {b.layout.sender_id: k for k, b in enumerate(order)}
        self._host_order = [k_of[sid] for sid in host.board_ids]
        if self._host_order == list(range(len(order))):
            self._host_order = None  # the host's board order is the polling order
        return True

    def _listeners_ok(self) -> bool:
        """The listeners are the rig's own (none added or wrapped): each route delivers to
        exactly the components the cycle's arithmetic assumes."""
        bus, slip, hub, host, port = self.bus, self.slip, self.hub, self.host, self.port
        gen = (bus.generation, slip.generation)
        if gen == self._gen:
            return self._listeners_seen
        count = bus._count_delivered
        rx = [b._on_rx for b in self.order]
        ok = (bus._callbacks_of(port.cmd_route) == [count, *rx] and not port.cmd_route.queued
              and all(bus._callbacks_of(r) == [count, rx[j], port._request_sent] and not r.queued
                      for j, r in enumerate(port.request_routes))
              and all(bus._callbacks_of(b._reply_route) == [count, port._on_bus_rx] and not b._reply_route.queued
                      for b in self.order)
              and slip._callbacks_of(hub._packet_route) == [hub._packet_sent]
              and hub._packet_route.queued == [host._on_rx]
              and all(slip._callbacks_of(hub._relay_routes[j]) == [] and hub._relay_routes[j].queued == [host._on_rx]
                      for j in self._slots))
        self._gen, self._listeners_seen = gen, ok
        return ok

    def __call__(self, rec, now: float) -> bool:
        """Run frame ``rec``'s cycle, triggered at ``now`` (``env.now``) [s], if it is
        clean; return whether it did (False: nothing was changed, run the full path).

        Notes
        -----
        Without sequence numbers the host reads of a packet nothing but its length, and
        the items its observer is given (if it has one, ``on_frame``): counts that are
        ``int`` within their field's range come out of :meth:`Layout.decode
        <latency_model.packets.Layout.decode>` as they went into :meth:`Layout.encode
        <latency_model.packets.Layout.encode>`, so they are given as they are, and the
        packets are not encoded (the signal source is still asked for every count, in
        order). Other counts, or sequence numbers, take the bytes.
        """
        host, bus, slip = self.host, self.bus, self.slip
        i = rec.frame
        b, bs = self._byte_s
        if (host._frame is not None or host._buf or bus.last_end_s > now or self.pinned(i)
                or (bus.generation, slip.generation) != self._gen and not self._listeners_ok()
                or not self._listeners_seen or bus.byte_s != b or slip.byte_s != bs):
            return False
        order = self.order
        for brd in order:
            if not brd.alive:
                return False
        hub, port = self.hub, self.port
        sequence = hub.sequence
        if sequence:
            # The cycle's commands carry its number; each board must take them as the
            # plain cycle does (its parse is cached: the same few hundred strings recur).
            cmd_data = hub._command(OP_SAMPLE, BROADCAST, i)
            seqs = []
            for brd, addr in zip(order, port.addresses):
                act, seq = brd._parsed.get(cmd_data) or brd._parse(cmd_data)
                req = hub._command(OP_REQUEST, addr, i)
                if act != _SAMPLE or (brd._parsed.get(req) or brd._parse(req))[0] != _REPLY:
                    return False
                seqs.append(seq)
        else:
            seqs = self._seq
        isr, turnaround, adc_busy_s, build_s, reply_timeout_s, relay_latency_s, byte_relay, capacity = self._hub_k
        start = now + isr
        # -- the trigger: the sample command on the databus (Hub._bus_ready, SerialLink.send)
        last_end, last_talker = bus.last_end_s, bus.last_talker
        ready = start
        if last_talker is not None and last_talker != "hub" and last_end <= now:
            after = last_end + turnaround
            if after > ready:
                ready = after
        hub_uart = self._hub_uart
        free = hub_uart.free_s
        cmd_s0 = ready if ready > free else free
        free = cmd_end = cmd_s0 + self._cmd_k + b
        if cmd_end > last_end:
            last_end = cmd_end
        # -- the hub packet on the slipring; its transmit-complete starts the polling
        slip_uart = self._slip_uart
        p_ready = start + adc_busy_s + build_s
        if slip_uart.free_s > p_ready:
            return False  # the packet waits: the hub's slipring blocks are then tracked one by one
        slip_free = pkt_end = p_ready + self._pkt_k + bs
        t = now + (pkt_end - now)  # the instant of the event being handled
        # -- board after board: request, reply, relay (7 instants per board in ``vals``)
        vals = []
        board = False  # whether the last talker is a board (not the hub)
        for brd, req_k, rep_k, rep_ks, n_rep, uart, b_turn in self._steps:
            ready = t + isr
            if board and last_end <= t:
                after = last_end + turnaround
                if after > ready:
                    ready = after
            r_s0 = ready if ready > free else free
            if board and r_s0 < last_end:
                return False  # the request would overlap the last reply: a collision
            free = r_end = r_s0 + req_k + b
            t_req = t + (r_end - t)
            # the board hears its request: it replies after its command handling and a turnaround
            ready = t_req + brd.command_handling_s
            after = t_req + b_turn
            if after > ready:
                ready = after
            bfree = uart.free_s
            y_s0 = ready if ready > bfree else bfree
            y_end = y_s0 + rep_k + b
            # the request's transmit-complete arms no watchdog: the reply is queued, starts
            # after the request and ends by the deadline
            if y_s0 < r_end or y_end > r_end + reply_timeout_s:
                return False
            last_end = y_end  # (later than every earlier block's end)
            board = True
            t_rep = t_req + (y_end - t_req)
            # the hub hears the reply and relays it
            if byte_relay:
                rl_ready = y_s0 + b + relay_latency_s
                if slip_free > rl_ready or bs > b:
                    return False
                last_start = rl_ready + rep_ks
                if b > bs:
                    alt = rl_ready + rep_k
                    if alt > last_start:
                        last_start = alt
            else:
                rl_ready = t_rep + relay_latency_s
                if slip_free > rl_ready or n_rep > capacity:
                    return False
                last_start = rl_ready + rep_ks
            slip_free = rl_end = last_start + bs
            vals.append((r_s0, r_end, y_s0, y_end, rl_ready, rl_end, t_rep + (rl_end - t_rep)))
            t = t_rep
        t_done = t
        # -- the outside: nothing due in the cycle, nothing delivered past the run's end
        if (t_done < last_end or not self.env.peek() > t_done or not self.unscheduled_s() > t_done
                or slip_free + 1e-6 >= slip.horizon_s or last_end + 1e-6 >= bus.horizon_s):
            return False
        # A line fault whose window overlaps none of a link's blocks leaves them alone.
        if bus._faults is not None and _hit(bus._faults, cmd_s0, last_end):
            return False
        if slip._faults is not None and _hit(slip._faults, p_ready, slip_free):
            return False
        wait_s = t_done - now
        if now + wait_s != t_done:
            return False  # the one event could not fire at the full path's instant
        # -- clean: commit, in the full path's order of calls into the signal source
        self.replayed += 1
        hub.busy = True
        hub._rec = rec
        hub._active = 1
        hub._adc_col[i] = start
        counts = hub.source.hub_counts(rec, start, hub.adc.offsets_s)
        c0, c1 = self._cmd_cols
        c0[i] = cmd_s0
        c1[i] = cmd_end
        c0, c1 = self._packet_cols
        c0[i] = p_ready
        c1[i] = pkt_end
        t_cmd = now + (cmd_end - now) if self._on_command else None
        trigger_s = rec.trigger_s
        for brd, seq in zip(order, seqs):
            b_start = (t_cmd if brd.on_command else trigger_s) + brd.isr_latency_s
            brd._adc_col[i] = b_start
            brd._seq = seq
            brd._muted = False
            brd._counts = brd.source.board_counts(brd.index, rec, b_start, brd.adc.offsets_s)
        decoded = None
        if not sequence and host.on_frame is not None:
            decoded = self._decoded(counts, now)
        for (brd, uart, rq, rep, rel), (r_s0, r_end, y_s0, y_end, rl_ready, rl_end, _) in zip(self._commit, vals):
            brd.replies += 1
            uart.free_s = y_end
            rq[0][i] = r_s0
            rq[1][i] = r_end
            rep[0][i] = y_s0
            rep[1][i] = y_end
            rel[0][i] = rl_ready
            rel[1][i] = rl_end
        if sequence or (decoded is None and host.on_frame is not None):
            # The host reads the bytes: the packets, encoded, with their arrival instants.
            ticks = timer_ticks(now, hub.timer_hz)
            raw = hub.layout.encode(counts, ticks, i & 0xFF) if sequence else hub.layout.encode(counts, ticks)
            packets = [(hub.layout, raw, pkt_end)]
            for brd, v in zip(order, vals):
                raw = brd.layout.encode(brd._counts, 0, brd._seq) if sequence else brd.layout.encode(brd._counts)
                packets.append((brd.layout, raw, v[5]))
        else:
            packets = None  # the host reads only their lengths (see take_packets)
            raw = self._blank[-1]
        # the databus: its counts, and who talked last until when
        hub_uart.free_s = free
        n = self._bus_bytes
        bus.bytes_sent += n
        bus.delivered_bytes += n
        bus.blocks_sent += self._bus_blocks
        w = bus.window_end_s
        if y_s0 < w:  # the blocks start in order: all of them in the window
            bus.bytes_in_window += n
        else:
            starts = [cmd_s0]
            for v in vals:
                starts += (v[0], v[2])
            bus.bytes_in_window += sum(m for m, s in zip(self._bus_lens, starts) if s < w)
        bus.last_end_s, bus.last_talker = last_end, brd.name
        bus._recent.clear()  # every block of the cycle has ended by its last instant
        last_tx = bus._last_tx
        if last_tx:
            for name in self._names:
                last_tx.pop(name, None)
        # the slipring: the hub packet and the relays, the last one kept for the buffer check
        slip_uart.free_s = slip_free
        n = self._slip_bytes
        slip.bytes_sent += n
        slip.blocks_sent += self._slip_blocks
        w = slip.window_end_s
        if rl_ready < w:
            slip.bytes_in_window += n
        else:
            starts = [p_ready] + [v[4] for v in vals]
            slip.bytes_in_window += sum(m for m, s in zip(self._slip_lens, starts) if s < w)
        blk = _new(Block)
        blk.route = self._last_route
        blk.data = raw
        blk.ready_s = blk.first_start_s = rl_ready
        blk.spacing_s = b if byte_relay else 0.0
        blk.last_end_s = rl_end
        blk.tag = rec
        blk.corrupted = False
        hub._recent = [blk]
        # the polling state the last reply leaves
        n = self._n_boards
        port.i = n
        port.expect = None
        port.waiting = False
        port.watchdog_set = False
        port.poll_id += n
        port.deadline_s = r_end + reply_timeout_s
        cycle = (rec, now, pkt_end, vals, packets, decoded, t_done)
        if self.timeless() and not (host._on_silence is not None and host._prev_have_s is None):
            # Nothing can tell the frame taken now from the frame taken at the cycle's last
            # instant: no event comes before that (checked above), and nothing the host calls
            # reads the present, nor starts its watchdog (a process, from the frame that is
            # its second).
            self._take(cycle)
        else:
            self.env.timeout(wait_s, cycle).callbacks.append(self._done)
        return True

    def _decoded(self, counts, now: float):
        """What :meth:`Layout.decode <latency_model.packets.Layout.decode>` would give for
        the cycle's packets, ``(hub_items, hub_timer, board_items)``, without encoding them,
        or None if some count is not one a packet field gives back unchanged."""
        if self._sure:
            board_counts = [list(brd._counts) for brd in self.order]
        else:
            ranges, ints = self._ranges, self._ints
            lo, hi = ranges[0]
            if not _exact(counts, lo, hi, ints[0]):
                return None
            board_counts = []
            for k, brd in enumerate(self.order, 1):
                c = brd._counts
                lo, hi = ranges[k]
                if not _exact(c, lo, hi, ints[k]):
                    return None
                board_counts.append(list(c))
        mod = self._timer_mod
        if self._host_order is not None:
            board_counts = [board_counts[k] for k in self._host_order]
        return list(counts), timer_ticks(now, self.hub.timer_hz) % mod if mod else None, board_counts

    def _done(self, ev) -> None:
        """The cycle's last instant: the host takes the frame, the hub goes idle (:meth:`_take`)."""
        self._take(ev.value)

    def _take(self, cycle) -> None:
        """What the cycle's last instant does: the host takes the frame, the hub goes idle."""
        rec, now, pkt_end, vals, packets, decoded, t_done = cycle
        hub, host = self.hub, self.host
        last = vals[-1]
        if packets is not None or not host.take_whole(rec, self._slip_bytes, last[5], last[6], decoded):
            if packets is None:
                packets = [(hub.layout, self._blank[0], pkt_end)]
                packets += [(lay, raw, v[5]) for lay, raw, v in zip(self._layouts, self._blank[1:], vals)]
            host.take_packets(rec, packets, [now + (pkt_end - now)] + [v[6] for v in vals], decoded)
        hub._active = 0
        hub.frames.hub_done_s[rec.frame] = t_done
        hub.busy = False


def _hit(faults, first_s: float, last_s: float) -> bool:
    """Whether a line fault's window overlaps ``[first_s, last_s]``, the span of a
    cycle's blocks on one link [s] (:meth:`SerialLink._apply_faults` leaves a block it
    does not overlap untouched, and draws nothing for it)."""
    for f in faults:
        if f.start_s < last_s and first_s < f.end_s:
            return True
    return False


def _exact(counts, lo: int, hi: int, ints: bool = False) -> bool:
    """Whether every count is an ``int`` in ``[lo, hi]`` [count]: what a packet field holds
    and gives back unchanged (``ints``: the source vouches that they are ``int``; only
    the range is checked)."""
    if not counts:
        return False
    if not ints and set(map(type, counts)) != _INT:
        return False
    return min(counts) >= lo and max(counts) <= hi


_INT = {int}
