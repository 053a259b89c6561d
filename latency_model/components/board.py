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

**Sequence numbers** (``packets.sequence``): the board keeps the sequence number of the
sample command with its samples and sends it in its reply.

A board that runs its blade's observer is a
:class:`~latency_model.components.computing_board.ComputingBoard`.

**Hooks** (how the board fails, for a fault injector or a test): :meth:`Board.power`
(a board without power hears nothing and sends nothing), :meth:`Board.reset` (a reboot:
the board forgets its samples and its sequence number, and does not reply until its
next sample command has given it new ones), :meth:`Board.delay_commands` (a late
board) and :meth:`Board.add_rx_filter` (a receiver that misses blocks).
"""

from __future__ import annotations

from latency_model.components.specs import BoardSpec
from latency_model.packets import OP_REQUEST, OP_SAMPLE, OP_SAMPLE_REV, command_format

#: What a command asks of a board (see :meth:`Board._action`).
_SAMPLE, _REPLY, _SAMPLE_REV = 1, 2, 3


class Board:
    """One accelerometer board.

    Parameters
    ----------
    env : simpy.Environment
    spec : BoardSpec
        Index, name, address, reply layout, A/D, trigger and firmware latencies; no
        ``peers`` (a spec with peers is a computing board's).
    bus : HalfDuplexBus
    source : signal source
        ``board_counts(index, rec, start_s, offsets_s)`` gives the sampled counts.
    frames : FrameColumns
        Where the board writes its A/D start instant.

    Attributes
    ----------
    alive : bool
        Whether the board has power (:meth:`power`).
    command_handling_s : float
        Request received to reply loaded [s] (:meth:`delay_commands` changes it).
    replies : int
        Replies sent.
    """

    #: Whether this class runs an observer (a spec with ``peers`` needs one that does).
    COMPUTES = False

    def __init__(self, env, spec: BoardSpec, *, bus, source, frames):
        if bool(spec.peers) != self.COMPUTES:
            raise ValueError(f"board {spec.name!r}: a spec with peers is a ComputingBoard's, one without a Board's")
        self.env = env
        self.spec = spec
        self.index = spec.index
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
        self._adc_col = frames.adc_start_s[spec.index + 1]
        self._reply_route = bus.route(name, "reply", name)
        self._listen()

    def _listen(self) -> None:
        """Attach to the bus: a board acts on the hub's commands, and only on requests to it."""
        self.bus.attach(self.name, self._on_rx, hears={"hub"}, addressed=True)

    # -- hooks --------------------------------------------------------------------------
    def power(self, on: bool) -> None:
        """Switch the board's power.

        Parameters
        ----------
        on : bool
            False: the board hears nothing and sends nothing (its samples are kept, as
            the counts latched in its RAM; replies already on the wire finish). True: it
            acts on commands again.
        """
        self.alive = on

    def reset(self) -> None:
        """A reboot: forget the sampled counts and the sequence number; no reply until
        the next sample command."""
        self._counts = [0] * self.layout.n_items
        self._seq = 0
        self._muted = True

    def delay_commands(self, dt_s: float) -> None:
        """Add ``dt_s`` to the time the board takes from a request to its reply.

        Parameters
        ----------
        dt_s : float
            Extra command-handling time [s]; negative takes it away again (a late board's
            window ends). Replies already scheduled keep their time.
        """
        self.command_handling_s += dt_s

    def add_rx_filter(self, miss) -> None:
        """Put a filter between the bus and the board's receiver.

        Parameters
        ----------
        miss : callable
            ``miss(block) -> bool``, asked for every block the board would act on (a
            :class:`~latency_model.components.links.Transmission`, at its last byte),
            before the board sees it: True and the board misses the block (a bad
            connector, a receiver that drops out). Filters added later are asked first.
            Blocks already on the wire keep the receiver they had.
        """
        def wrap(on_rx):
            def filtered(ev):
                if not miss(ev):
                    on_rx(ev)
            return filtered
        self.bus.wrap_listener(self.name, wrap)

    # -- the firmware -------------------------------------------------------------------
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

    def _parse(self, data: bytes) -> tuple[int, int]:
        """:meth:`_action` of a command, kept for the next time: the hub sends the same
        few command strings every frame (with sequence numbers, a few hundred)."""
        got = self._action(data)
        if len(self._parsed) < 2048:
            self._parsed[data] = got
        return got

    def _on_rx(self, ev) -> None:
        """Receive interrupt: a command of the hub."""
        tx = ev  # the event is the transmission
        data = tx.received_data() if tx.corrupted else tx.data
        if not self.alive or not data:
            return
        got = self._parsed.get(data) or self._parse(data)
        act = got[0]
        if act == _SAMPLE or act == _SAMPLE_REV:
            self._seq = got[1]
            self._muted = False
            rec = tx.tag
            t0 = self.env.now if self.on_command else rec.trigger_s
            start = t0 + self.isr_latency_s
            self._adc_col[rec.frame] = start
            self._counts = self.source.board_counts(self.index, rec, start, self.adc.offsets_s)
            self._sampled(act == _SAMPLE_REV, t0)
        elif act == _REPLY and not self._muted:
            now = self.env.now
            # The request's last byte has just been heard: leave a turnaround after it.
            ready = now + self.command_handling_s
            after_turnaround = now + self.turnaround_s
            if after_turnaround > ready:  # max(), without the builtin's argument parsing
                ready = after_turnaround
            self.replies += 1
            self._reply(tx.tag, now, ready)

    def _sampled(self, rev_start: bool, t0_s: float) -> None:
        """After the A/D started at the trigger ``t0_s`` [s] (``rev_start``: the command
        carried the rev-start flag). A plain board has nothing more to do."""

    def _reply(self, rec, now: float, ready_s: float) -> None:
        """Send the reply of frame ``rec``, ready at ``ready_s`` [s] (``now``: ``env.now``)."""
        data = (self.layout.encode(self._counts, 0, self._seq) if self.sequence
                else self.layout.encode(self._counts))
        self.bus.send(self._reply_route, data, ready_s, 0.0, rec, now)
