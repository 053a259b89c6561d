"""The fixed-frame host: parses the slipring byte stream into frames, runs the observer.

The receiver is a stream parser, not a peek at the simulation: it finds preambles,
checks sizes, packet checks and end-of-packet sequences, and drops what does not check.
:class:`Receiver` is that parser and frame assembler on its own (bytes in, frames out,
no SimPy); :class:`HostReceiver` is the host on the slipring: the same receiver, plus the
host's timing and the observer.

**Resynchronisation.** A candidate packet starts at every sync sequence (the preamble
less its sender-id byte). One that fails is given up one byte at a time: the search
for the next preamble starts at its second byte, so a real packet that a broken one
overlaps is still found.

**Every byte received is accounted for** (:attr:`Receiver.accounting`): in a packet
taken into a frame (``in_packets``), rejected with a reason (:data:`REASONS`), or still
buffered. A rejected byte takes the reason of the candidate packet it belonged to:

* ``bad_check``: a candidate of its sender's size whose check fails;
* ``bad_size``: a candidate that is not its sender's size: its end-of-packet sequence is
  not where the layout puts it, or another preamble starts inside it (bytes lost or
  inserted);
* ``unknown_sender``: a sync sequence followed by no known sender id;
* ``stale_sequence``: with sequence numbers, a good hub packet that is not newer than the
  last cycle the receiver opened a frame for (a duplicate or a replay: see *Time*), a good
  board packet of an older cycle than the open frame, or a second one of the same board
  and cycle;
* ``other_cycle``: a good board packet that cannot belong to the open frame: a later
  sequence number, or (without) a board out of polling order or a second packet from
  one board; it closes the open frame;
* ``no_frame``: a good board packet with no open frame (its hub packet was lost);
* ``framing``: bytes the UART flagged with a framing error (the driver discards them);
* ``noise``: bytes outside any candidate packet.

**Frames.** A frame opens at a hub packet and is *closed* (delivered) when (a) every
board's packet of that cycle has arrived (complete), or (b) the next cycle's hub packet
or evidence that the cycle is over (a board's packet of a later cycle, or out of polling
order) has arrived (partial: the missing boards' items are None). The receiver never
puts a packet of another cycle into a frame: with sequence numbers it compares them;
without, it takes only boards in polling order (per databus port) after the hub
packet, each once. (Without sequence numbers, losing the later boards of cycle N, the
hub packet of N+1 *and* the earlier boards of N+1 cannot be told from a frame N whose
later boards arrived: only ``packets.sequence`` rules that out.) A frame with no hub
packet is never delivered. The host writes a status code per frame in
``FrameColumns.host_status``: :data:`HOST_STATUS`.

**Time** (with sequence numbers). The receiver never goes back in time. A sequence
number ``s`` is *newer* than the last cycle's ``L`` when its forward distance
``(s - L) mod 256`` is in 1..127. A hub packet that is not newer is rejected
(``stale_sequence``) and counted: a *duplicate* at distance 0, a *replay* at 128..255
(:attr:`Receiver.stale_hub`). A board packet joins only the open frame of its own cycle,
once. So no frame is delivered for a cycle older than, or the same as, one already
delivered, and no board packet is in two frames. One exception bounds the cost of a
long outage: after 128 or more lost cycles the hub's count has wrapped, and genuinely
new packets look old. The receiver measures the shortest time per cycle between the hub
packets it accepts (arrival interval over a forward distance of 1 or 2); a hub packet
that arrives more than :data:`NEWER_MAX` such cycle times after the last accepted one is
accepted whatever its number (re-anchoring). Nothing is accepted that way while hub packets keep
arriving: a replay would have to come after 127 cycle times without one.

A frame is complete at the arrival of the last byte of its last packet; the host
software has it ``rx_latency_s`` later. The observer's update then takes ``compute_s``
on a host that does one frame at a time (frames queue if it is still busy, and a frame
that would wait behind more than ``max_queue_frames`` others is dropped: status
``dropped_stale``), and the estimate is available at the end of it.

The host works from the bytes' own arrival times, never from the clock, and nothing it
does feeds back into the timeline, so it reads each block as soon as the hub queues it
(a ``when_queued`` listener of the slipring: the relayed replies need no SimPy event),
and runs the observer with the instant its estimate is available, which is then
recorded. Those instants are the ones events would have fired at, and, as events
would, nothing at or after the end of the run is delivered (:attr:`SerialLink.horizon_s`).
A closed loop that fed the estimate back would need an event at that instant instead.

**Watchdog** (:meth:`HostReceiver.watch`). With no frames at all (a slipring outage, a
baud mismatch that stops every frame, a silent hub) nothing is parsed, so nothing above
runs: the host's timer does. It is one SimPy timeout at a time, due ``after_frames`` frame
intervals after the host had its last frame (the interval: the nominal frame period, or the
last one the host saw if longer); when it falls due and a frame has come since, it is
re-armed from that frame (so in a healthy run it wakes about once per ``after_frames``
intervals, and never finds the host silent); when none has, the watchdog's callback runs,
then once per interval until a frame arrives. Nothing is flagged from ``end_s`` on (the run's duration: the hub
triggers no frame after it, so none is due).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from latency_model.components.specs import HostSpec

#: Why the receiver rejected bytes (the keys of ``accounting["rejected"]``).
REASONS = ("bad_check", "bad_size", "unknown_sender", "stale_sequence", "other_cycle", "no_frame",
           "framing", "noise")
#: ``FrameColumns.host_status`` codes, by name in code order: nothing delivered (no hub
#: packet, or the frame still open at the end of the run), complete, partial, dropped
#: because the host had fallen behind.
HOST_STATUS = ("none", "complete", "partial", "dropped_stale")
NONE, COMPLETE, PARTIAL, DROPPED_STALE = range(4)
#: Half the 8-bit sequence space: ``s`` is newer than ``L`` when ``(s - L) mod 256`` is
#: in ``1 .. NEWER_MAX``; a hub packet more than this many measured cycle times after the
#: last accepted one re-anchors the receiver (the count may have wrapped meanwhile).
NEWER_MAX = 127


@dataclass(frozen=True, slots=True)
class ReceivedFrame:
    """A frame as :class:`Receiver` delivered it.

    Attributes
    ----------
    tag : object
        The ``tag`` given with the bytes of its hub packet.
    complete : bool
        Every board's packet is in it.
    hub : bytes
        The hub packet.
    boards : tuple of (bytes or None)
        Each board's packet, in the order of the board layouts; None if missing.
    sequence : int or None
        The hub packet's sequence number (None without).
    t_s : float
        Arrival of the last byte of the packet that closed it [s] (standalone: its
        position in the stream, counted from 1, unless times were given).
    """

    tag: object
    complete: bool
    hub: bytes
    boards: tuple
    sequence: int | None
    t_s: float


class Receiver:
    """Packet parser and frame assembler of a byte stream (no SimPy).

    Parameters
    ----------
    hub_layout : Layout
    board_layouts : sequence of Layout
        In the order :attr:`ReceivedFrame.boards` (and the host's ``board_items``) uses.
    board_order : sequence of (port, rank), optional
        Per board layout: its databus port (0..) and its place in that port's polling
        order; default every board on one port, in the given order. Used only without
        sequence numbers.

    Examples
    --------
    >>> from latency_model import packets as pk
    >>> hub, b1 = pk.hub_layout(2, check="crc16"), pk.board_layout("b1", 1, 1, check="crc16")
    >>> rx = Receiver(hub, [b1])
    >>> rx.feed(b"\\x00junk" + hub.encode([1, 2], 7) + b1.encode([5]))
    >>> [(f.complete, b1.decode(f.boards[0])[0]) for f in rx.delivered]
    [(True, [5])]
    >>> rx.accounting["rejected"]["noise"]
    5
    """

    def __init__(self, hub_layout, board_layouts, *, board_order=()):
        board_layouts = tuple(board_layouts)
        self.hub_layout = hub_layout
        self.layouts = {hub_layout.sender_id: hub_layout}
        self.layouts.update({lay.sender_id: lay for lay in board_layouts})
        if len(self.layouts) != 1 + len(board_layouts):
            raise ValueError("every packet layout needs its own sender id")
        self.hub_id = hub_layout.sender_id
        self.board_ids = [lay.sender_id for lay in board_layouts]
        self._n_boards = len(board_layouts)
        pre = hub_layout.preamble
        self._sync = pre[:-1]
        self._id_at = len(pre) - 1  # offset of the sender id in a packet
        if any(len(lay.preamble) != len(pre) or lay.preamble[:-1] != self._sync for lay in board_layouts):
            raise ValueError("all packet layouts must share one preamble")
        seqs = {lay.sequence_at for lay in self.layouts.values()}
        if len(seqs) != 1:
            raise ValueError("either every packet layout has a sequence number or none has")
        self._seq_at = seqs.pop()
        self.sequence = self._seq_at is not None
        order = tuple(board_order) or tuple((0, k) for k in range(len(board_layouts)))
        if len(order) != len(board_layouts):
            raise ValueError(f"board_order has {len(order)} entries for {len(board_layouts)} boards")
        # Without sequence numbers, board ``sid`` may join the open frame only if no board
        # of its port at or after its rank has: a bit per board, and per board the mask of
        # those that must not be in yet.
        bit = {sid: 1 << k for k, sid in enumerate(self.board_ids)}
        self._bits = {sid: (sum(bit[t] for t, (q, r) in zip(self.board_ids, order) if q == p and r >= rank),
                            bit[sid]) for sid, (p, rank) in zip(self.board_ids, order)}
        self._buf = bytearray()
        # The open frame: [tag, hub packet, {board id: packet}, sequence, bits of its boards].
        self._frame = None
        self._fail_reason = "noise"  # the candidate the next bytes of the buffer belonged to
        self._fail_left = 0          # ... for this many bytes
        self.rejected = dict.fromkeys(REASONS, 0)
        self.bytes_received = 0
        self.bytes_in_packets = 0
        self.bad_packets = 0
        self.frames_complete = 0
        self.frames_incomplete = 0
        #: Good hub packets rejected as not newer than the last cycle (sequence numbers
        #: only): ``duplicate`` (the same number), ``replay`` (an older one) [packet].
        self.stale_hub = {"duplicate": 0, "replay": 0}
        self._last_seq = None     # sequence number of the last cycle a frame was opened for
        self._last_hub_s = 0.0    # arrival of that hub packet [s]
        self._cycle_s = math.inf  # shortest arrival interval per cycle between accepted hub packets [s]
        #: Standalone use: the frames delivered, in order (:class:`HostReceiver` keeps none).
        self.delivered: list[ReceivedFrame] = []

    @property
    def bytes_discarded(self) -> int:
        """Bytes rejected, for every reason [byte]."""
        return sum(self.rejected.values())

    @property
    def open_frame(self) -> ReceivedFrame | None:
        """The frame being assembled, not yet delivered, or None.

        Returns
        -------
        ReceivedFrame or None
            Its hub packet, the boards' packets so far (None: not in yet) and sequence
            number; ``complete`` is False and ``t_s`` NaN (it has not closed).
        """
        fr = self._frame
        if fr is None:
            return None
        return ReceivedFrame(fr[0], False, fr[1], tuple(fr[2].get(i) for i in self.board_ids), fr[3], math.nan)

    @property
    def accounting(self) -> dict:
        """Bytes received, and where they went [byte]: ``received == in_packets +
        discarded + buffered``, ``discarded`` the sum of ``rejected`` by reason."""
        return {"received": self.bytes_received, "in_packets": self.bytes_in_packets,
                "discarded": self.bytes_discarded, "rejected": dict(self.rejected),
                "buffered": len(self._buf)}

    # -- standalone entry point --------------------------------------------------------
    def feed(self, data: bytes, end_s=None, tag=None) -> None:
        """Parse a chunk of received bytes.

        Parameters
        ----------
        data : bytes
        end_s : callable or sequence of float, optional
            Arrival of byte ``k`` of the chunk (``end_s(k)`` or ``end_s[k]``) [s]; default
            its position in the whole stream, counted from 1.
        tag : object
            Given back as :attr:`ReceivedFrame.tag` of a frame whose hub packet ends in
            this chunk.
        """
        data = bytes(data)
        if end_s is None:
            base = self.bytes_received
            end_of = lambda k: float(base + k + 1)  # noqa: E731
        elif callable(end_s):
            end_of = end_s
        else:
            end_of = end_s.__getitem__
        self.bytes_received += len(data)
        if data:
            self._parse(data, tag, end_of, end_of(len(data) - 1))

    # -- parsing -----------------------------------------------------------------------
    def _parse(self, data: bytes, tag, end_of, last_end_s: float) -> None:
        buf = self._buf
        n = len(data)
        buf += data
        base = len(buf) - n  # buffer offset of the chunk's first byte
        sync = self._sync
        ls = len(sync)
        layouts = self.layouts
        while True:
            pos = buf.find(sync) if ls else 0
            if pos < 0:
                keep = ls - 1 if ls > 1 else 0  # a preamble may straddle chunks
                drop = len(buf) - keep if len(buf) > keep else 0
                self._reject(drop)
                base -= drop
                return
            if pos:
                self._reject(pos)
                base -= pos
            if len(buf) <= ls:
                return
            lay = layouts.get(buf[ls])
            if lay is None:
                self._fail("unknown_sender", ls + 1)
                self._reject(1)
                base -= 1
                continue
            size = lay.n_bytes
            if len(buf) < size:
                return
            raw = bytes(buf[:size])
            if not lay.check_ok(raw):
                self.bad_packets += 1
                wrong_size = not lay.eop_ok(raw) or (ls > 1 and self._preamble_inside(buf, size))
                self._fail("bad_size" if wrong_size else "bad_check", size)
                self._reject(1)
                base -= 1
                continue
            del buf[:size]
            self._fail_left = 0
            last = size - 1 - base  # index in this chunk of the packet's last byte
            base -= size
            self._packet(lay, raw, tag, end_of(last) if 0 <= last < n else last_end_s)

    def _preamble_inside(self, buf, size: int) -> bool:
        """Another preamble (sync and a known sender id) starts inside the candidate."""
        sync, ls, layouts = self._sync, len(self._sync), self.layouts
        p = buf.find(sync, 1, size)
        while p >= 0:
            if p + ls < len(buf) and buf[p + ls] in layouts:
                return True
            p = buf.find(sync, p + 1, size)
        return False

    def _fail(self, reason: str, span: int) -> None:
        self._fail_reason = reason
        self._fail_left = span

    def _reject(self, k: int) -> None:
        """Drop the first ``k`` buffered bytes, each counted under its reason."""
        if k <= 0:
            return
        del self._buf[:k]
        take = k if k < self._fail_left else self._fail_left
        if take:
            self.rejected[self._fail_reason] += take
            self._fail_left -= take
        if k > take:
            self.rejected["noise"] += k - take

    # -- frames ------------------------------------------------------------------------
    def take_packets(self, tag, packets) -> None:
        """Take packets known to be whole and good, each a chunk of its own: what
        :meth:`feed` does with them, without parsing (no resynchronisation is needed).

        Only with nothing buffered (the caller checks), for packets that
        :meth:`Layout.check_ok <latency_model.packets.Layout.check_ok>` accepts.

        Parameters
        ----------
        tag : object
            Given back as :attr:`ReceivedFrame.tag` of a frame a hub packet opens.
        packets : sequence of (Layout, bytes, float)
            Each packet's layout, bytes and the arrival of its last byte [s], in arrival order.
        """
        for lay, raw, t_s in packets:
            self.bytes_received += len(raw)
            self._packet(lay, raw, tag, t_s)

    def _packet(self, lay, raw: bytes, tag, t_s: float) -> None:
        """A packet that passed its check: into a frame, or rejected at frame level."""
        sid = lay.sender_id
        fr = self._frame
        if sid == self.hub_id:
            at = self._seq_at
            seq = None
            if at is not None:
                seq = raw[at]
                if self._last_seq is not None and not self._newer(seq, len(raw), t_s):
                    return
                self._last_seq = seq
                self._last_hub_s = t_s
            if fr is not None:
                self._close(fr, t_s, False)
            self.bytes_in_packets += len(raw)
            fr = self._frame = [tag, raw, {}, seq, 0]
            if not self._n_boards:
                self._close(fr, t_s, True)
            return
        if fr is None:
            self.rejected["no_frame"] += len(raw)
            return
        boards = fr[2]
        if fr[3] is None:
            blocked, bit = self._bits[sid]
            if fr[4] & blocked:  # out of polling order, or a second packet: another cycle
                self._close(fr, t_s, False)
                self.rejected["other_cycle"] += len(raw)
                return
            fr[4] |= bit
        else:
            s, fs = raw[self._seq_at], fr[3]
            if s != fs or sid in boards:
                if not 1 <= (s - fs) & 0xFF <= NEWER_MAX:  # a repeat, or not a later cycle
                    self.rejected["stale_sequence"] += len(raw)
                    return
                self._close(fr, t_s, False)  # a later cycle's board: this one is over
                self.rejected["other_cycle"] += len(raw)
                return
        boards[sid] = raw
        self.bytes_in_packets += len(raw)
        if len(boards) == self._n_boards:
            self._close(fr, t_s, True)

    def _newer(self, seq: int, n_bytes: int, t_s: float) -> bool:
        """Whether a good hub packet numbered ``seq`` (``n_bytes`` long, arrived at ``t_s``
        [s]) opens a frame: its forward distance from the last cycle's number is in
        1..:data:`NEWER_MAX` (the cycle time is measured from it), or it comes more than
        :data:`NEWER_MAX` measured cycle times after the last accepted hub packet. If not, it
        is counted (:attr:`stale_hub`) and its bytes rejected as ``stale_sequence``."""
        d = (seq - self._last_seq) & 0xFF
        dt = t_s - self._last_hub_s
        if 1 <= d <= NEWER_MAX:
            # The cycle time from the next cycle or the one after (an overrun skips one),
            # not from a long gap: a hub packet the check wrongly accepted, numbered far
            # ahead, must not shrink it.
            if d <= 2 and dt > 0 and dt / d < self._cycle_s:
                self._cycle_s = dt / d
            return True
        if dt > NEWER_MAX * self._cycle_s:
            return True  # re-anchored: the 8-bit count may have wrapped since
        self.stale_hub["duplicate" if d == 0 else "replay"] += 1
        self.rejected["stale_sequence"] += n_bytes
        return False

    def _close(self, fr, t_s: float, complete: bool) -> None:
        """Close the open frame, count it, and hand it on (:meth:`_deliver`)."""
        self._frame = None
        if complete:
            self.frames_complete += 1
        else:
            self.frames_incomplete += 1
        self._deliver(fr, t_s, complete)

    def _deliver(self, fr, t_s: float, complete: bool) -> None:
        """Standalone: append the closed frame to :attr:`delivered`."""
        boards = fr[2]
        self.delivered.append(ReceivedFrame(fr[0], complete, fr[1], tuple(boards.get(i) for i in self.board_ids),
                                         fr[3], t_s))


class HostReceiver(Receiver):
    """The :class:`Receiver` on the host end of the slipring, with the host's timing.

    Parameters
    ----------
    env : simpy.Environment
    spec : HostSpec
        Hub and board packet layouts (boards in polling order), serial-driver latency,
        observer compute time, queue bound.
    slipring : SerialLink
    frames : FrameColumns
        Where the host writes when it had each frame, its status and when its estimate
        was available.
    on_frame : callable or None
        ``on_frame(rec, hub_items, hub_timer, board_items, t_s)`` runs the observer when
        the compute time has elapsed; ``t_s`` is when the estimate is available;
        ``board_items[i]`` is None for a board missing from a partial frame.

    Attributes
    ----------
    compute_s : float
        Observer compute time per frame [s] (:meth:`set_compute_s` changes it).
    max_queue_frames : int
        A frame that would wait behind more than this many is dropped.
    frames_dropped_stale : int
    """

    def __init__(self, env, spec: HostSpec, *, slipring, frames, on_frame=None):
        super().__init__(spec.hub_layout, spec.board_layouts, board_order=spec.board_order)
        self.env = env
        self.spec = spec
        self.rx_latency_s = spec.rx_latency_s
        self.compute_s = spec.compute_s
        self.max_queue_frames = spec.max_queue_frames
        self.partial_frames = spec.partial_frames
        self.on_frame = on_frame
        self.frames = frames
        self.frames_dropped_stale = 0
        self._host_free_s = float("-inf")
        self._queue: deque = deque()  # finish times of the frames taken and not yet done [s]
        self._layout_list = [self.layouts[i] for i in self.board_ids]
        self._link = slipring
        self._t_rx_s = 0.0  # when the block being parsed would have been delivered [s]
        self._known = None  # (tag, decoded items) of the frame take_packets completes
        # The watchdog (watch): its callback, and when the host had its last two frames [s]
        # (None until the first).
        self._on_silence = None
        self._last_have_s = self._prev_have_s = None
        slipring.attach("host", self._on_rx, when_queued=True)

    def set_compute_s(self, compute_s: float) -> None:
        """Change the observer's compute time per frame (an overloaded host, or its end).

        Parameters
        ----------
        compute_s : float
            Compute time per frame [s], >= 0: for the frames the host takes from now on
            (a frame is taken when its last packet is queued on the slipring).
        """
        self.compute_s = compute_s

    def watch(self, on_silence, *, period_s: float, after_frames: int, end_s: float = math.inf) -> None:
        """Run ``on_silence(t_s, interval_s)`` while no frame arrives.

        The frame interval is the nominal period, or the host's last frame interval if
        longer (a hub whose cycle skips triggers sends a frame every few periods). Armed
        at the second frame the host runs the observer on (one interval seen). Once no frame has been had for
        ``after_frames`` intervals, ``on_silence`` runs at that instant and once per
        interval after it, until a frame is had again.

        Parameters
        ----------
        on_silence : callable
            ``on_silence(t_s, interval_s)``: the watchdog's instant [s] and the frame
            interval one call stands for [s].
        period_s : float
            The nominal frame period [s], > 0.
        after_frames : int
            No frame for this many frame intervals is an outage [frame], >= 1.
        end_s : float
            No frame is due from this instant on (the run's last trigger is before it): the
            watchdog stops [s].
        """
        self._on_silence = on_silence
        self._silence_period_s = period_s
        self._silence_frames = after_frames
        self._silence_end_s = end_s

    def _watchdog(self):
        """The host's timer: one timeout at a time (see *Watchdog*). Started as a process (its
        first step when the process starts), it then runs as the timeouts' callbacks
        (:meth:`_watch_step`, :meth:`_watch_silent`): the loop of a process that sleeps on each
        of them, with the same timeouts made at the same steps, without a generator to resume
        at every one."""
        self._watch_step()
        yield from ()

    def _watch_step(self, ev=None) -> None:
        """The watchdog's loop from its top: sleep to the instant of silence after the last
        frame, or, already there, the silence."""
        env = self.env
        last = self._last_have_s
        interval = last - self._prev_have_s
        if interval < self._silence_period_s:
            interval = self._silence_period_s
        due = last + self._silence_frames * interval
        if due >= self._silence_end_s:
            return
        if due > env.now:
            env.timeout(due - env.now).callbacks.append(self._watch_step)
            return
        self._watch_last = (last, interval)
        self._watch_silent()

    def _watch_silent(self, ev=None) -> None:
        """While no frame has come since the last one seen: ``on_silence`` once per interval."""
        last, interval = self._watch_last
        if not self._last_have_s == last:
            self._watch_step()  # a frame came: back to the top
            return
        env = self.env
        if env.now >= self._silence_end_s:
            return
        self._on_silence(env.now, interval)
        env.timeout(interval).callbacks.append(self._watch_silent)

    def take_packets(self, tag, packets, t_rx_s=(), decoded=None) -> None:
        """:meth:`Receiver.take_packets` on the host, packet ``k`` delivered at
        ``t_rx_s[k]`` (the instant :meth:`_on_rx` is given with its block) [s].

        ``decoded``, if given, is what :meth:`Layout.decode
        <latency_model.packets.Layout.decode>` gives for the packets of the frame they
        complete: ``(hub_items, hub_timer, board_items)``, the boards' in the order of the
        board layouts; the observer is then given them and nothing is decoded (the
        packets' bytes are then read for nothing but their length and sequence number).
        """
        self._known = None if decoded is None else (tag, decoded)
        try:
            if not self.sequence and self._frame is None and self._whole_frame(tag, packets, t_rx_s):
                return
            for (lay, raw, t_s), t_rx in zip(packets, t_rx_s):
                self._t_rx_s = t_rx
                self.bytes_received += len(raw)
                self._packet(lay, raw, tag, t_s)
        finally:
            self._known = None

    def take_whole(self, tag, n_bytes: int, t_s: float, t_rx_s: float, decoded) -> bool:
        """A whole frame given by its size alone: what :meth:`take_packets` does with a hub
        packet then every board's packet in an order the receiver takes, whose bytes it
        would read for nothing but their length (no sequence numbers, and the items known).

        Parameters
        ----------
        tag : object
            As :meth:`take_packets`.
        n_bytes : int
            The frame's packets' bytes, all together [byte].
        t_s : float
            Arrival of the last byte of its last packet [s].
        t_rx_s : float
            When that packet is delivered (as :meth:`take_packets`' last ``t_rx_s``) [s].
        decoded : tuple or None
            ``(hub_items, hub_timer, board_items)`` as :meth:`take_packets` takes them;
            None only for a host without an observer (``on_frame`` None).

        Returns
        -------
        bool
            Whether it took the frame; False (nothing done) with sequence numbers, a frame
            open, or an observer and no items: then give the packets to :meth:`take_packets`.
        """
        if self.sequence or self._frame is not None or (decoded is None and self.on_frame is not None):
            return False
        self.bytes_received += n_bytes
        self.bytes_in_packets += n_bytes
        self._t_rx_s = t_rx_s
        self.frames_complete += 1  # :meth:`_close` of the complete frame
        # :meth:`_deliver` reads the packets only to decode them, which the known items spare.
        self._deliver((tag, None, None, None, 0), t_s, True, decoded)
        return True

    def _whole_frame(self, tag, packets, t_rx_s) -> bool:
        """Without sequence numbers and with no frame open: a hub packet then every board's
        packet in an order the receiver takes is one complete frame, taken here as
        :meth:`_packet` would take them one by one. False (nothing done) for anything else."""
        if len(packets) != self._n_boards + 1 or not self._n_boards or packets[0][0].sender_id != self.hub_id:
            return False
        bits = 0
        boards = {}
        table = self._bits
        n = len(packets[0][1])
        for lay, raw, _ in packets[1:]:
            got = table.get(lay.sender_id)
            if got is None or bits & got[0]:
                return False
            bits |= got[1]
            boards[lay.sender_id] = raw
            n += len(raw)
        self.bytes_received += n
        self.bytes_in_packets += n
        self._t_rx_s = t_rx_s[-1]
        self._close([tag, packets[0][1], boards, None, bits], packets[-1][2], True)
        return True

    def _on_rx(self, tx, t_rx_s: float) -> None:
        self._t_rx_s = t_rx_s
        sent = tx.data
        data = tx.received_data() if tx.corrupted else sent
        n = len(data)
        self.bytes_received += n
        if data is sent:
            if not self._buf and n > self._id_at:
                # Fast path: the chunk is exactly one good packet (the normal case).
                lay = self.layouts.get(data[self._id_at])
                if lay is not None and lay.check_ok(data):
                    self._packet(lay, data, tx.tag, tx.last_end_s)
                    return
            self._parse(data, tx.tag, tx.byte_end_s, tx.last_end_s)
            return
        # A block a line fault changed: bytes lost, inserted or flagged on the way.
        framing = getattr(tx, "framing_errors", 0)
        if framing:
            self.bytes_received += framing
            self.rejected["framing"] += framing
        if not n:
            return
        times = getattr(tx, "received_times_s", None)
        last = tx.last_end_s
        if times is not None:
            arr = times()
            end_of = lambda k: float(arr[k])  # noqa: E731
        else:
            k_max, byte_end = len(sent) - 1, tx.byte_end_s
            end_of = lambda k: min(byte_end(k if k < k_max else k_max), last)  # noqa: E731
        self._parse(data, tx.tag, end_of, end_of(n - 1))

    def _deliver(self, fr, t_s: float, complete: bool, decoded=None) -> None:
        """A closed frame on the host: its queue, the frame's columns, the observer
        (``decoded``: the complete frame's items, as :meth:`take_whole` takes them)."""
        rec = fr[0]
        i = rec.frame
        cols = self.frames
        have = t_s + self.rx_latency_s
        q = self._queue
        if have >= self._host_free_s:
            start = have
            if q:
                q.clear()
        else:
            while q and q[0] <= have:
                q.popleft()
            if len(q) > self.max_queue_frames:
                # The host has fallen behind: a frame this late is not worth computing.
                self.frames_dropped_stale += 1
                cols.host_status[i] = DROPPED_STALE
                if complete:
                    cols.host_frame_s[i] = have
                return
            start = self._host_free_s
        done = start + self.compute_s
        self._host_free_s = done
        q.append(done)
        if complete:
            cols.host_status[i] = COMPLETE
            cols.host_frame_s[i] = have
        else:
            cols.host_status[i] = PARTIAL
        if self.on_frame is None:
            # No observer to run: the compute slot is only a time.
            if complete:
                cols.estimate_s[i] = done
            return
        if not complete and not self.partial_frames:
            return
        # The instant a timeout from the block's delivery to ``done`` would fire
        # (SimPy: now + delay), and, as for an event, nothing once the run has stopped.
        t_rx = self._t_rx_s
        t_est = t_rx + (done - t_rx)
        if t_est < self._link.horizon_s:
            if complete:
                cols.estimate_s[i] = t_est
            if decoded is None:
                known = self._known
                if complete and known is not None and known[0] is rec:
                    decoded = known[1]
            if decoded is not None:
                hub_items, timer, items = decoded
            else:
                hub_items, timer = self.hub_layout.decode(fr[1])
                boards = fr[2]
                items = [lay.decode(boards[sid])[0] if sid in boards else None
                         for sid, lay in zip(self.board_ids, self._layout_list)]
            self.on_frame(rec, hub_items, timer, items, t_est)
            if self._on_silence is not None:
                if self._prev_have_s is None and self._last_have_s is not None:
                    self.env.process(self._watchdog())  # from the second frame: one interval seen
                self._prev_have_s, self._last_have_s = self._last_have_s, have
