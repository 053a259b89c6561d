"""The fixed-frame host: parses the slipring byte stream into frames, runs the observer.

The receiver is a stream parser, not a peek at the simulation: it finds preambles,
checks sizes, checkbytes and end-of-packet sequences, and drops what does not check.
Every byte received is accounted for: in a good packet, discarded, or still buffered
(:attr:`HostReceiver.accounting`).

A frame is the hub packet followed by one packet from every board. It is complete at
the arrival of the last byte of its last packet; the host software has it
``rx_latency_s`` later. The observer's update then takes ``compute_s`` on a host that
does one frame at a time (frames queue if it is still busy), and the estimate is
available at the end of it.

The host works from the bytes' own arrival times, never from the clock, and nothing it
does feeds back into the timeline, so it reads each block as soon as the hub queues it
(a ``when_queued`` listener of the slipring: the relayed replies need no SimPy event),
and runs the observer with the instant its estimate is available, which is then
recorded. Those instants are the ones events would have fired at, and, as events
would, nothing at or after the end of the run is delivered (:attr:`SerialLink.horizon_s`).
A closed loop that fed the estimate back would need an event at that instant instead.
"""

from __future__ import annotations

from .specs import HostSpec


class HostReceiver:
    """Parser and frame assembler on the host end of the slipring.

    Parameters
    ----------
    env : simpy.Environment
    spec : HostSpec
        Hub and board packet layouts (boards in polling order), serial-driver latency
        and observer compute time.
    slipring : SerialLink
    frames : FrameColumns
        Where the host writes when it had each frame and when its estimate was available.
    on_frame : callable or None
        ``on_frame(rec, hub_items, hub_timer, board_items, t_s)`` runs the observer when
        the compute time has elapsed; ``t_s`` is when the estimate is available.
    """

    def __init__(self, env, spec: HostSpec, *, slipring, frames, on_frame=None):
        self.env = env
        self.spec = spec
        hub_layout, board_layouts = spec.hub_layout, spec.board_layouts
        self.rx_latency_s = spec.rx_latency_s
        self.compute_s = spec.compute_s
        self.on_frame = on_frame
        self.frames = frames
        self.layouts = {hub_layout.sender_id: hub_layout}
        self.layouts.update({lay.sender_id: lay for lay in board_layouts})
        self.hub_id = hub_layout.sender_id
        self.board_ids = [lay.sender_id for lay in board_layouts]
        pre = hub_layout.preamble
        self._sync = pre[:-1]
        self._id_at = len(pre) - 1  # offset of the sender id in a packet
        if any(lay.preamble[:-1] != self._sync for lay in board_layouts):
            raise ValueError("all packet layouts must share one preamble length")
        self._buf = bytearray()
        self._frame = None  # [rec, hub_items, {board_id: items}]
        self._host_free_s = float("-inf")
        self.bytes_received = 0
        self.bytes_in_packets = 0
        self.bytes_discarded = 0
        self.bad_packets = 0
        self.frames_complete = 0
        self.frames_incomplete = 0
        self._link = slipring
        self._t_rx_s = 0.0  # when the block being parsed would have been delivered [s]
        slipring.attach("host", self._on_rx, when_queued=True)

    @property
    def accounting(self) -> dict:
        """Bytes received, and where they went [byte]."""
        return {"received": self.bytes_received, "in_packets": self.bytes_in_packets,
                "discarded": self.bytes_discarded, "buffered": len(self._buf)}

    # -- parsing ---------------------------------------------------------------------
    def _on_rx(self, tx, t_rx_s: float) -> None:
        self._t_rx_s = t_rx_s
        data = tx.data
        n = len(data)
        self.bytes_received += n
        buf = self._buf
        if not buf and n > self._id_at:
            # Fast path: the chunk is exactly one good packet (the normal case).
            lay = self.layouts.get(data[self._id_at])
            if lay is not None and lay.check_ok(data):
                self.bytes_in_packets += n
                self._packet(lay, data, tx.tag, tx.last_end_s)
                return
        buf += data
        base = len(buf) - n  # buffer offset of the chunk's first byte
        sync = self._sync
        ls = len(sync)
        while True:
            pos = buf.find(sync) if ls else 0
            if pos < 0:
                keep = ls - 1 if ls > 1 else 0  # a preamble may straddle chunks
                drop = len(buf) - keep if len(buf) > keep else 0
                self._discard(drop)
                base -= drop
                return
            if pos:
                self._discard(pos)
                base -= pos
            if len(buf) <= ls:
                return
            lay = self.layouts.get(buf[ls])
            if lay is None:
                self._discard(1)
                base -= 1
                continue
            size = lay.n_bytes
            if len(buf) < size:
                return
            raw = bytes(buf[:size])
            if not lay.check_ok(raw):
                self.bad_packets += 1
                self._discard(1)
                base -= 1
                continue
            del buf[:size]
            self.bytes_in_packets += size
            last = size - 1 - base  # index in this chunk of the packet's last byte
            base -= size
            t_s = tx.byte_end_s(last) if 0 <= last < n else tx.last_end_s
            self._packet(lay, raw, tx.tag, t_s)

    def _discard(self, k: int) -> None:
        if k > 0:
            del self._buf[:k]
            self.bytes_discarded += k

    def _packet(self, lay, raw: bytes, tag, t_s: float) -> None:
        # Without an observer nothing reads the values: the checks above are the receiver's work.
        items, timer = lay.decode(raw) if self.on_frame is not None else (None, None)
        sid = lay.sender_id
        if sid == self.hub_id:
            if self._frame is not None:
                self.frames_incomplete += 1
            self._frame = [tag, items, {}, timer]
            if not self.board_ids:
                self._complete(t_s)
            return
        fr = self._frame
        if fr is None:
            return
        fr[2][sid] = items
        if len(fr[2]) == len(self.board_ids):
            self._complete(t_s)

    def _complete(self, t_s: float) -> None:
        rec, hub_items, boards, timer = self._frame
        self._frame = None
        self.frames_complete += 1
        have = t_s + self.rx_latency_s
        self.frames.host_frame_s[rec.frame] = have
        start = have if have > self._host_free_s else self._host_free_s
        done = start + self.compute_s
        self._host_free_s = done
        if self.on_frame is None:
            # No observer to run: the compute slot is only a time.
            self.frames.estimate_s[rec.frame] = done
            return
        # The instant a timeout from the block's delivery to ``done`` would fire
        # (SimPy: now + delay), and, as for an event, nothing once the run has stopped.
        t_rx = self._t_rx_s
        t_est = t_rx + (done - t_rx)
        if t_est < self._link.horizon_s:
            self.frames.estimate_s[rec.frame] = t_est
            self.on_frame(rec, hub_items, timer, [boards[i] for i in self.board_ids], t_est)
