"""An accelerometer board on the half-duplex databus.

The board is passive between commands, so it is a set of event callbacks rather than
a process: its work is triggered by bytes the bus delivers. On the *sample* command it
starts its A/D; on a *request* addressed to it, it answers with its packet after its
command-handling time and the bus turnaround (McKillip & Keller 2011, steps 2, 4, 5).

``board_trigger``:

* ``simultaneous`` (the paper's claim): the A/D starts with the hub's, at the trigger
  (as if a hardware sync line were shared), plus the interrupt latency;
* ``on_command``: the A/D starts when the 4-byte sample command has been received, plus
  the interrupt latency, so the board's samples are older by the command's wire time.

**On-board processing** (a board whose spec has ``peers``; README "On-board
processing"). The board runs its blade's observer. It has its own samples; it takes the
shaft board's from that board's reply, which it hears on the shared half-duplex databus
(every node hears every talker); it measures Ω from the rev-start flag of the hub's
sample command (opcode ``T`` on a rev's first trigger: the toggle the host-side observer
reads from the hub's 1/rev channel) and the sample interval from its own timer, latched
when its A/D starts (same rate as the hub's). The update takes ``observer_compute_s``
(dsPIC cycles at its clock) from the last shaft byte heard; its reply, β and β̇ in fixed
point, leaves at the later of that and the usual request handling and turnaround.

**Sequence numbers** (``packets.sequence``): the board keeps the sequence number of the
sample command with its samples and sends it in its reply (a computing board also
takes a shaft board's samples only if they carry its own sequence number).

**Faults** act on the public attributes: ``alive`` (a dead board hears nothing and
sends nothing), ``command_handling_s`` (a late board), and :meth:`Board.reset` (a
reboot: the board forgets its samples and its sequence number, and does not reply
until its next sample command has given it new ones).
"""

from __future__ import annotations

import math

from latency_model.packets import OP_REQUEST, OP_SAMPLE, OP_SAMPLE_REV, command_format, encode_estimate
from latency_model.clock import timer_ticks
from latency_model.components.specs import BoardSpec

#: What a command asks of a board (see :meth:`Board._action`).
_SAMPLE, _REPLY, _SAMPLE_REV = 1, 2, 3


class Board:
    """One accelerometer board.

    Parameters
    ----------
    env : simpy.Environment
    spec : BoardSpec
        Index, name, address, reply layout, A/D, trigger and firmware latencies.
    bus : HalfDuplexBus
    source : signal source
        ``board_counts(index, rec, start_s, offsets_s)`` gives the sampled counts.
    frames : FrameColumns
        Where the board writes its A/D start instant.
    """

    def __init__(self, env, spec: BoardSpec, *, bus, source, frames, observer=None):
        self.env = env
        self.spec = spec
        self.index = index = spec.index
        self.name = name = spec.name
        self.address = spec.address
        self.layout = layout = spec.layout
        self.adc = spec.adc
        self.bus = bus
        self.source = source
        self.on_command = spec.board_trigger == "on_command"
        self.isr_latency_s = spec.isr_latency_s
        self.command_handling_s = spec.command_handling_s
        self.turnaround_s = spec.turnaround_s
        self.frames = frames
        self.alive = True
        self._counts = [0] * layout.n_items
        self._seq = 0
        self._muted = False  # reset: no samples to send until the next sample command
        self.sequence = spec.sequence
        self._commands = command_format(spec.command_bytes, spec.check, spec.sequence)
        self.replies = 0
        self._parsed: dict[bytes, tuple[int, int]] = {}
        self._adc_col = frames.adc_start_s[index + 1]
        self._reply_route = bus.route(name, "reply", name)
        # On-board processing: the observer, the shaft boards it hears, its rev toggle.
        self.observer = observer if spec.peers else None
        self.computing = computing = bool(spec.peers)
        if computing:
            self._peer_layouts = {lay.sender_id: (j, lay) for j, lay in spec.peers}
            self._peer_id_at = len(spec.peers[0][1].preamble) - 1
            self._items = {j: [0] * lay.n_items for j, lay in spec.peers}
            self._peer_heard_s = float("-inf")
            self._toggle = False
            self._timer = 0
            self.compute_s = spec.observer_compute_s
            bus.attach(name, self._on_rx, hears={"hub"} | {lay.name for _, lay in spec.peers})
        else:
            bus.attach(name, self._on_rx, hears={"hub"}, addressed=True)

    def reset(self) -> None:
        """A reboot: forget the sampled counts and the sequence number; no reply until
        the next sample command."""
        self._counts = [0] * self.layout.n_items
        self._seq = 0
        self._muted = True

    def _action(self, data: bytes) -> tuple[int, int]:
        """What a command asks of this board (:data:`_SAMPLE`, :data:`_SAMPLE_REV`,
        :data:`_REPLY` or nothing, 0), and its sequence number."""
        cmd = self._commands.parse(data)
        if cmd is None:
            return 0, 0  # garbled bytes
        op, addr, seq = cmd
        if op == OP_SAMPLE:
            return _SAMPLE, seq
        if op == OP_SAMPLE_REV:
            return _SAMPLE_REV, seq
        if op == OP_REQUEST and addr == self.address:
            return _REPLY, seq
        return 0, seq

    def _on_rx(self, ev) -> None:
        tx = ev  # the event is the transmission
        data = tx.received_data() if tx.corrupted else tx.data
        if not self.alive or not data:
            return
        if self.computing and tx.route.talker != "hub":
            self._peer_reply(data)
            return
        # The hub sends the same few command strings every frame (with sequence numbers,
        # a few hundred): parse each once.
        got = self._parsed.get(data)
        if got is None:
            got = self._action(data)
            if len(self._parsed) < 2048:
                self._parsed[data] = got
        act = got[0]
        if act == _SAMPLE or act == _SAMPLE_REV:
            self._seq = got[1]
            self._muted = False
            rec = tx.tag
            t0 = self.env.now if self.on_command else rec.trigger_s
            start = t0 + self.isr_latency_s
            self._adc_col[rec.frame] = start
            self._counts = self.source.board_counts(self.index, rec, start, self.adc.offsets_s)
            if self.observer is not None:
                if act == _SAMPLE_REV:
                    self._toggle = not self._toggle
                self._timer = timer_ticks(t0, self.observer.timer_hz)
        elif act == _REPLY and not self._muted:
            now = self.env.now
            # The request's last byte has just been heard: leave a turnaround after it.
            ready = now + self.command_handling_s
            after_turnaround = now + self.turnaround_s
            if after_turnaround > ready:  # max(), without the builtin's argument parsing
                ready = after_turnaround
            self.replies += 1
            if not self.computing:
                data = (self.layout.encode(self._counts, 0, self._seq) if self.sequence
                        else self.layout.encode(self._counts))
                self.bus.send(self._reply_route, data, ready, 0.0, tx.tag, now)
                return
            # On-board processing: the update starts when the shaft samples are in.
            done = self._peer_heard_s + self.isr_latency_s + self.compute_s
            if done > ready:
                ready = done
            items = self._items
            items[self.index] = self._counts
            est = ((math.nan, math.nan) if self.observer is None  # timing only: no physics to estimate
                   else self.observer.board_update(tx.tag, self._toggle, self._timer, items))
            self.bus.send(self._reply_route, self.layout.encode(encode_estimate(*est), 0, self._seq), ready, 0.0,
                          tx.tag, now)

    def _peer_reply(self, data: bytes) -> None:
        """A shaft board's reply, heard on the databus: keep its samples if it checks."""
        if len(data) <= self._peer_id_at:
            return
        peer = self._peer_layouts.get(data[self._peer_id_at])
        if peer is None:
            return
        j, lay = peer
        if lay.check_ok(data) and (not self.sequence or lay.sequence_of(data) == self._seq):
            self._items[j] = lay.decode(data)[0]
            self._peer_heard_s = self.env.now
