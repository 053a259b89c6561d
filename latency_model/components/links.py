"""Serial links: the cable owns its serialisation delay.

A :class:`SerialLink` is a wire with a byte time. A talker hands it a block of bytes and
the instant each byte is ready; the link works out when every byte is on the wire, and
delivers the block to its listeners with **one** SimPy event at the end of the last
byte. A byte-exact timeline needs no event per bit or per byte: byte ``k`` of a block
whose bytes become ready at ``ready_s + k * spacing_s`` starts at

    start_k = max(S0 + k * byte_s,  ready_s + k * spacing_s),   S0 = max(ready_s, talker free)

which is the solution of the UART recurrence ``start_k = max(ready_k, start_{k-1} + byte_s)``
(a transmitter sends the next character as soon as it is ready and the previous one
has left). Per-byte times are computed on demand by :meth:`Transmission.byte_starts_s`.

:class:`HalfDuplexBus` is a link with several talkers (each with its own UART) and no
arbiter: who talks when is the polling protocol's business. The bus only *detects*
two talkers at once, counts it, and corrupts the overlapping bytes so that receivers'
checkbytes fail, as contention on an RS-485 pair would.

Time is a float in seconds (SimPy ``env.now``). Simultaneous events run in SimPy's
order: by time, then priority, then the order they were scheduled.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
from simpy.events import Timeout

from latency_model.wire import BaudSetting, baud_setting, bits_per_byte, byte_time_s

# How :meth:`SerialLink.send` builds a block: an instance without an ``__init__`` call,
# and a Transmission's SimPy part by the public ``Timeout`` constructor.
_new = object.__new__
_timeout_init = Timeout.__init__


@dataclass(frozen=True)
class LinkTiming:
    """Resolved timing of one link.

    Attributes
    ----------
    name : str
        ``databus`` or ``slipring``.
    baud : BaudSetting
        Requested and actual baud [bit/s].
    bits_per_byte : int
        Bits on the wire per character [bit].
    fifo_depth : int
        UART TX FIFO depth [byte].
    data_bits : int
        Data bits per character (8: the paper) [bit]; line faults need the frame's layout.
    parity_bits : int
        0 or 1 [bit]; the rest of ``bits_per_byte`` after the start bit is stop bits.
    """

    name: str
    baud: BaudSetting
    bits_per_byte: int
    fifo_depth: int
    data_bits: int = 8
    parity_bits: int = 0

    @property
    def byte_s(self) -> float:
        """Wire time of one character [s]."""
        return byte_time_s(self.baud.actual_baud, self.bits_per_byte)

    @classmethod
    def from_uart(cls, name: str, uart) -> "LinkTiming":
        """From a :class:`latency_model.scenario.Uart` section."""
        return cls(name, baud_setting(uart.baud, uart.fcy_hz, uart.brg_mode),
                   bits_per_byte(uart.data_bits, uart.parity, uart.stop_bits), uart.fifo_depth,
                   uart.data_bits, 0 if uart.parity == "none" else 1)


class Route:
    """One talker's kind of block on one link: who hears it, made once, used every frame.

    A talker gets its routes from :meth:`SerialLink.route` when it is built and hands one
    to :meth:`SerialLink.send` with every block, so the link looks up neither the
    listeners nor the talker's UART per block.

    Attributes
    ----------
    link : SerialLink
    talker, kind : str
    peer : str or None
        See :class:`Transmission`.
    then : callable or None
        The talker's transmit-complete callback, called after the listeners.
    """

    __slots__ = ("link", "talker", "kind", "peer", "then", "callbacks", "queued", "uart")

    def __init__(self, link, talker: str, kind: str, peer, then, uart):
        self.link = link
        self.talker = talker
        self.kind = kind
        self.peer = peer
        self.then = then
        self.uart = uart
        #: Event callbacks of a block on this route (listeners, then ``then``); None
        #: until first used, and again after a listener attaches.
        self.callbacks: list | None = None
        #: Listeners told when a block on this route is queued (see :meth:`SerialLink.attach`).
        self.queued: list = []

    def __repr__(self) -> str:
        return f"Route({self.link.name}, {self.talker}, {self.kind}, peer={self.peer!r})"


class _Uart:
    """A talker's transmitter on one link: when its last byte leaves."""

    __slots__ = ("free_s",)

    def __init__(self):
        self.free_s = -math.inf


class Block:
    """A block of bytes one talker put on one link, with its byte times.

    A block that something waits for at its last byte (a listener, or the talker's
    transmit-complete) is a :class:`Transmission`, the SimPy event of that last byte; a
    block nobody waits for (a relayed reply, whose only listener is the host, which reads
    it when it is queued) is a plain block, with no event.

    Attributes
    ----------
    link : SerialLink
    talker : str
    data : bytes
        What the talker sent.
    ready_s, spacing_s : float
        Byte ``k`` was ready to send at ``ready_s + k * spacing_s`` [s].
    first_start_s, last_end_s : float
        Start of the first byte's start bit, end of the last byte's stop bit [s].
    tag : object
        Simulation bookkeeping (the frame it belongs to); never on the wire.
    kind : str
        What the block is (``sample_cmd``, ``request``, ``reply``, ``hub_packet``, ``relay``).
    peer : str or None
        The board a block is to or from: the board asked (request), the board whose
        bytes are relayed (relay), the talker (reply).
    route : Route
        Talker, kind, peer and link of the block.
    corrupted : bool
        Another talker overlapped it on a half-duplex bus.
    done : Transmission or None
        The event that fires at ``last_end_s`` (the transmission itself), or None for a
        block nobody waits for.
    """

    # ``_rx`` and ``framing_errors`` (line faults only: left unset on a clean block, so
    # the fast path pays nothing) hold what the receiver got and how many characters its
    # UART flagged (and its driver discarded): see :meth:`SerialLink._apply_faults`.
    # Read them with ``getattr(block, name, default)``.
    # ``_bad`` (collisions only: the overlapped intervals, a list of (start, end) [s]) is
    # left unset on a block nothing overlapped, like ``_rx``.
    #
    # Blocks are made by :meth:`SerialLink.send` only, which sets these attributes itself
    # (no ``__init__`` call per block: a class call with a Python ``__init__`` costs more
    # than the attribute stores).
    __slots__ = ("route", "data", "ready_s", "spacing_s", "first_start_s", "last_end_s",
                 "tag", "corrupted", "_bad", "_rx", "framing_errors")

    @property
    def link(self) -> "SerialLink":
        return self.route.link

    @property
    def talker(self) -> str:
        return self.route.talker

    @property
    def kind(self) -> str:
        return self.route.kind

    @property
    def peer(self):
        return self.route.peer

    @property
    def done(self):
        """No event: nothing waits for this block's last byte."""
        return None

    @property
    def n_bytes(self) -> int:
        return len(self.data)

    @property
    def collisions_s(self) -> list[tuple[float, float]]:
        """The intervals another talker overlapped this block on a half-duplex bus, as
        (start, end) [s]; empty for a block nothing overlapped."""
        return list(getattr(self, "_bad", None) or ())

    def byte_starts_s(self) -> np.ndarray:
        """Start time of every byte [s]."""
        k = np.arange(len(self.data))
        b = self.link.byte_s
        return np.maximum(self.first_start_s + k * b, self.ready_s + k * self.spacing_s)

    def byte_start_s(self, k: int) -> float:
        """Start time of byte ``k`` [s]."""
        b = self.link.byte_s
        return max(self.first_start_s + k * b, self.ready_s + k * self.spacing_s)

    def byte_end_s(self, k: int) -> float:
        """End of byte ``k``'s stop bit, when a receiver has it [s]."""
        return self.byte_start_s(k) + self.link.byte_s

    def received_data(self) -> bytes:
        """The bytes as a listener sees them: overlapped bytes come out garbled, and the
        line faults of the link (:meth:`SerialLink.add_fault`) applied: flipped bits,
        bytes lost or flagged by the UART (absent), random bytes inserted. On a block
        without either, ``data`` itself (the same object)."""
        if not self.corrupted:
            return self.data  # the fast path: one attribute read
        rx = getattr(self, "_rx", None)
        bad = getattr(self, "_bad", None)
        if not bad:
            if rx is None:
                return self.data
            base = self.data
        else:
            starts = self.byte_starts_s()
            ends = starts + self.link.timing.byte_s
            out = bytearray(self.data)
            for lo, hi in bad:
                for k in np.nonzero((starts < hi) & (ends > lo))[0]:
                    out[k] ^= 0xFF
            base = bytes(out)
            if rx is None:
                return base
        src, add, _ = rx
        sent = np.frombuffer(base, dtype=np.uint8)
        return np.where(src >= 0, sent[np.maximum(src, 0)] ^ add, add).astype(np.uint8).tobytes()

    def received_times_s(self) -> np.ndarray:
        """End of each *received* byte's stop bit, when the receiver has it [s] (float64,
        the length of :meth:`received_data`). Valid as soon as the block is queued."""
        rx = getattr(self, "_rx", None) if self.corrupted else None
        if rx is None:
            return self.byte_starts_s() + self.link.byte_s
        return rx[2]

    @property
    def n_received(self) -> int:
        """Bytes the receiver gets (``len(received_data())``, without building it)."""
        rx = getattr(self, "_rx", None) if self.corrupted else None
        return len(self.data) if rx is None else len(rx[0])

    def _desc(self) -> str:
        return self.__repr__()

    def __repr__(self) -> str:
        return (f"{type(self).__name__}({self.link.name}, {self.talker}, {self.kind}, {len(self.data)} B, "
                f"{self.first_start_s * 1e6:.3f}-{self.last_end_s * 1e6:.3f} us)")


class Transmission(Block, Timeout):
    """A :class:`Block` that is also the SimPy event of its last byte.

    The transmission *is* the event that fires at the end of its last byte (its value is
    itself): one object per block, as a Timeout would be, not two. Listeners and the
    talker's transmit-complete callback are its callbacks.
    """

    # Made by :meth:`SerialLink.send`: ``Timeout.__init__`` to the last byte, then the
    # block's attributes. Its stored value is None, not the transmission: a transmission
    # whose value were itself would be a reference cycle, freed only by the cyclic
    # collector (paused during a run), so every block would be kept to the end.
    # :attr:`value` gives itself.
    __slots__ = ()

    @property
    def value(self) -> "Transmission":
        """The event's value: the transmission itself (listeners may use the event directly)."""
        return self

    @property
    def done(self) -> "Transmission":
        """The event of the last byte (the transmission itself)."""
        return self

    __repr__ = Block.__repr__


#: Line-fault kinds a link knows (:meth:`SerialLink.add_fault`).
LINE_FAULTS = ("ber", "drop", "insert", "framing", "baud", "corrupt")


@dataclass(frozen=True, kw_only=True)
class LineFault:
    """A fault on a link's line, as its receivers see it, for the characters that start
    in ``[start_s, end_s)``.

    Attributes
    ----------
    kind : {"ber", "drop", "insert", "framing", "baud", "corrupt"}
        ``ber``: each bit of a character's frame flips with probability ``p``; a flipped
        data bit changes the byte, a flipped start, parity or stop bit is an error the
        receiving UART flags (the driver discards the byte). ``drop``: the byte is lost
        with probability ``p``. ``insert``: a random byte follows it with probability ``p``.
        ``framing``: the byte is flagged with probability ``p``. ``baud``: the receiver's
        clock runs at ``(1 + p)`` times the sender's baud (:func:`resample_characters`).
        ``corrupt``: the byte is XORed with a nonzero random mask with probability ``p``
        (a talker's faulty transmitter: see ``talker``).
    start_s, end_s : float
        The window [s].
    p : float
        Probability per bit or per byte [-], or the relative baud error [-].
    rng : numpy.random.Generator
        The fault's own generator (never the run's).
    talker : str or None
        Only this talker's blocks (a faulty board's transmitter); None: every block.
    """

    kind: str
    start_s: float
    end_s: float
    p: float
    rng: np.random.Generator
    talker: str | None = None

    def __post_init__(self):
        if self.kind not in LINE_FAULTS:
            raise ValueError(f"kind = {self.kind!r}: allowed {', '.join(LINE_FAULTS)}")


def _marks(n: int):
    """Per-byte marks of a block's line faults: XOR mask, flagged, lost, followed by an
    inserted byte, the inserted byte's value."""
    return (np.zeros(n, dtype=np.uint8), np.zeros(n, dtype=bool), np.zeros(n, dtype=bool),
            np.zeros(n, dtype=bool), np.zeros(n, dtype=np.uint8))


def frame_bits(values: np.ndarray, data_bits: int, parity_bits: int, n_bits: int,
               odd: bool = False) -> np.ndarray:
    """The asynchronous frames of ``values`` (uint8), one row of ``n_bits`` line levels
    each, in wire order: start bit 0, data bits LSB first, the parity bit (even unless
    ``odd``), stop bits 1."""
    v = values.astype(np.int64)
    data = (v[:, None] >> np.arange(data_bits)) & 1
    out = np.ones((v.size, n_bits), dtype=np.int8)
    out[:, 0] = 0
    out[:, 1: 1 + data_bits] = data
    if parity_bits:
        out[:, 1 + data_bits] = (data.sum(axis=1) + (1 if odd else 0)) & 1
    return out


def resample_characters(starts_s: np.ndarray, frames: np.ndarray, bit_s: float, rel_baud: float,
                        chars: np.ndarray) -> np.ndarray:
    """The line levels a receiver whose clock runs ``1 + rel_baud`` times the sender's
    baud samples for the characters ``chars`` (indices into ``starts_s``).

    The receiver starts on each character's start edge and samples bit ``k`` at
    ``start + (k + 0.5) * T_rx``, ``T_rx = bit_s / (1 + rel_baud)``. The line at an
    instant is the bit then on the wire: a bit of that character, or of the next one
    when it follows back to back, or idle (1) between characters and after the block.
    Returns the samples (len(chars), n_bits).

    Tolerance: with N bits per character sent back to back, every sample falls in its
    own bit, and the stop-bit sample reads 1, exactly when

        (N - 0.5) / N  <  1 + rel_baud  <=  (N - 0.5) / (N - 1)

    (the last sample, at (N - 0.5) T_rx, must lie in [(N - 1) T_tx, N T_tx)): for the
    paper's N = 10, -5 % < rel_baud <= +5.56 %. Past the lower bound (a slow receiver)
    the stop-bit sample reads the next character's start bit, a framing error; past
    the upper bound (a fast one) it reads the last data (or parity) bit, a framing
    error when that bit is 0. With two stop bits the receiver checks the first, so N
    counts the bits up to it. (A real UART's majority vote of three samples a sixteenth
    of a bit apart narrows this a little; not modelled.)
    """
    n_bits = frames.shape[1]
    rx_bit_s = bit_s / (1.0 + rel_baud)
    t = starts_s[chars][:, None] + (np.arange(n_bits) + 0.5) * rx_bit_s
    j = np.searchsorted(starts_s, t.ravel(), side="right").reshape(t.shape) - 1
    q = np.floor((t - starts_s[j]) / bit_s).astype(np.int64)
    inside = q < n_bits
    return np.where(inside, frames[j, np.minimum(q, n_bits - 1)], 1).astype(np.int8)


class SerialLink:
    """A serial line from one or more talkers to listeners, owning its byte timing.

    Parameters
    ----------
    env : simpy.Environment
    timing : LinkTiming
    retention : callable or None
        ``retention(frame) -> bool``: whether the blocks of ``frame`` are kept in
        :attr:`log` (see :class:`latency_model.records.Retention`). None keeps every block.
    window_end_s : float
        Blocks whose first byte starts before this instant count in
        :attr:`bytes_in_window`, the basis of the link's utilisation over the run [s].

    Attributes
    ----------
    log : list of Transmission
        The *retained* blocks, in the order they were queued: every block of the frames
        the retention policy keeps (a block's frame is ``tx.tag.frame``). The per-byte
        timeline of those frames is exact (:meth:`Transmission.byte_starts_s`); other
        frames keep only their first/last byte times, in the frame columns.
    bytes_sent, blocks_sent, bytes_in_window : int
        Running counts over every block, retained or not [byte], [-], [byte].
    """

    #: A block is held this many frames (of the newest frame seen on the link) before the
    #: retention policy decides on it: long enough to see whether the next trigger was
    #: skipped (an overrun), which makes the running frame worth keeping.
    RETENTION_LAG_FRAMES = 2

    def __init__(self, env, timing: LinkTiming, retention=None, window_end_s: float = math.inf):
        self.env = env
        self.timing = timing
        self.name = timing.name
        self.log: list[Transmission] = []
        self._listeners: list[tuple] = []
        self.byte_s = timing.byte_s
        self._uarts: dict[str, _Uart] = {}
        self._routes: dict[tuple, Route] = {}
        self._retention = retention
        # Blocks held until the policy decides: the newest frame's, then older ones'.
        self._held_frame = -1
        self._held: list[Transmission] = []
        self._older: deque[tuple[int, list]] = deque()
        self._lag = self.RETENTION_LAG_FRAMES
        self.window_end_s = window_end_s
        self.bytes_sent = 0
        self.blocks_sent = 0
        self.bytes_in_window = 0
        #: The instant the run stops [s]: blocks delivered at or after it are not
        #: delivered (see :meth:`attach`). Set by the runner; infinite by default.
        self.horizon_s = math.inf
        #: Line faults (:meth:`add_fault`); None on a clean link (the fast path).
        self._faults: list[LineFault] | None = None
        #: What the line faults did, over the run [byte] (``bit_errors`` [bit],
        #: ``chars_hit``: characters with at least one flipped bit [-]).
        self.fault_counts = {"dropped": 0, "framing": 0, "inserted": 0, "bit_errors": 0, "chars_hit": 0}
        #: Bytes (as received; and those flagged by the UART) of blocks not delivered because
        #: the run stopped first, and those blocks; bytes of corrupted blocks delivered
        #: (collision or line fault) [byte].
        self.late_bytes = 0
        self.late_flagged = 0
        self.late_blocks: list = []
        self.corrupted_bytes = 0
        #: Changes whenever a listener is attached or wrapped or a line fault added: what
        #: delivers a block, and how, may have changed (see :mod:`.replay`).
        self.generation = 0

    def attach(self, name: str, on_receive, hears=None, addressed: bool = False, *,
               when_queued: bool = False) -> None:
        """Register a listener: ``on_receive(event)`` is called at the end of every block
        another talker sends; the event is the :class:`Transmission` (its ``value`` too).
        (Listeners take the SimPy event itself: one call per delivery, no adapter.)

        ``hears``, if given, is the set of talkers whose blocks the listener acts on; the
        others are not delivered to it at all. A board acts only on the hub's commands, so
        it need not be called for another board's reply: it would drop it unread.
        ``addressed`` listeners are not called for blocks addressed to another listener
        (a request whose ``peer`` is another board), which they would also drop.

        ``when_queued`` listeners are called as ``on_receive(block, t_s)`` as soon as a block
        is queued, with the instant ``t_s`` its last-byte event would fire: for listeners
        that act on nothing but the block's own byte times and data, and feed nothing back
        into the timeline (the host, whose parser uses the bytes' arrival times). A block
        only such listeners hear needs no SimPy event. As an event would not be processed
        after the run stops, a block whose ``t_s`` is not before :attr:`horizon_s` is not
        delivered."""
        self._listeners.append((name, on_receive, None if hears is None else frozenset(hears), addressed,
                                when_queued))
        self.generation += 1
        for r in self._routes.values():
            r.callbacks = None

    def wrap_listener(self, name: str, wrap) -> None:
        """Put something between the line and a receiver (a receiver that misses blocks).

        Parameters
        ----------
        name : str
            The listener, as it attached.
        wrap : callable
            ``wrap(cb)`` -> the callback to call instead of ``cb``. Blocks already queued
            keep the callback they had.
        """
        for i, (n, cb, hears, addressed, queued) in enumerate(self._listeners):
            if n == name:
                self._listeners[i] = (n, wrap(cb), hears, addressed, queued)
        self.generation += 1
        for r in self._routes.values():
            r.callbacks = None

    def route(self, talker: str, kind: str, peer=None, then=None) -> Route:
        """The :class:`Route` of ``talker``'s blocks of ``kind`` (to or from ``peer``),
        with ``then(event)`` called at each one's last byte after the listeners."""
        key = (talker, kind, peer, then)
        r = self._routes.get(key)
        if r is None:
            uart = self._uarts.get(talker)
            if uart is None:
                uart = self._uarts[talker] = _Uart()
            r = self._routes[key] = Route(self, talker, kind, peer, then, uart)
        return r

    @property
    def line_faults(self) -> tuple[LineFault, ...]:
        """The line faults added to this link (:meth:`add_fault`), in order; empty on a clean link."""
        return tuple(self._faults or ())

    def add_fault(self, fault: LineFault) -> None:
        """Add a line fault.

        Parameters
        ----------
        fault : LineFault
            Every block queued from now on whose characters start in the fault's window
            (its ``start_s``, ``end_s`` [s]) is received as the fault makes it
            (:meth:`Block.received_data`, :meth:`Block.received_times_s`). The faults of a
            link act on a block in the order they were added. A link with no fault is
            untouched.
        """
        if self._faults is None:
            self._faults = []
        self._faults.append(fault)
        self.generation += 1

    def _apply_faults(self, tx, queued, late: bool):
        """Apply the line faults to block ``tx`` (vectorised over its bytes; nothing is
        done per byte in Python). Returns the ``when_queued`` listeners to tell (none if
        the receiver got no byte at all: a UART that received nothing interrupts nobody;
        only if some of its characters were flagged are the ``when_queued`` listeners told,
        to count them).

        A block the faults change is marked ``corrupted`` (so its listeners read
        :meth:`~Block.received_data`) and carries ``_rx = (src, add, times)``: for each
        received byte, the index of the sent byte it is (-1: inserted), the XOR mask on
        it (an inserted byte's value), and the end of its stop bit [s]. An inserted
        byte ends one byte time after the byte it follows, but not after the next sent
        byte nor the block's last byte (the block is delivered then). Every receiver of
        the line sees the same bytes."""
        data = tx.data
        n = len(data)
        if n == 0:
            return queued
        first, last, talker = tx.first_start_s, tx.last_end_s, tx.route.talker
        hit = [f for f in self._faults if f.start_s < last and first < f.end_s
               and (f.talker is None or f.talker == talker)]
        if not hit:
            return queued
        timing = self.timing
        b = self.byte_s
        nbits = timing.bits_per_byte
        dbits, pbits = timing.data_bits, timing.parity_bits
        counts = self.fault_counts
        starts = None
        marks = None  # (xor, flagged, lost, ins, ins_val), made when a fault first acts
        for f in hit:
            # The bytes that start in the window: all of them (the usual case, no arrays
            # needed), or those the byte times say.
            if f.start_s <= first and last - b < f.end_s:
                k = None
                m = n
            else:
                if starts is None:
                    starts = tx.byte_starts_s()
                k = np.flatnonzero((starts >= f.start_s) & (starts < f.end_s))
                m = k.size
                if not m:
                    continue
            rng, kind = f.rng, f.kind
            if kind == "baud":
                if starts is None:
                    starts = tx.byte_starts_s()
                if marks is None:
                    marks = _marks(n)
                xor, flagged = marks[0], marks[1]
                kk = np.arange(n) if k is None else k
                sent = np.frombuffer(data, dtype=np.uint8)
                frames = frame_bits(sent ^ xor, dbits, pbits, nbits)
                got = resample_characters(starts, frames, b / nbits, f.p, kk)
                dat = got[:, 1: 1 + min(dbits, 8)].astype(np.uint16)
                val = (dat << np.arange(dat.shape[1])).sum(axis=1).astype(np.uint8)
                xor[kk] = val ^ sent[kk]
                bad = got[:, 1 + dbits + pbits] == 0  # the (first) stop bit
                if pbits:
                    bad |= (got[:, 1: 2 + dbits].sum(axis=1) & 1) != 0  # even parity fails
                flagged[kk] |= bad
                continue
            # Independent events at probability p per bit (ber) or per byte (the others):
            # their number is binomial, their places a uniform choice (the same law as a
            # draw per bit or byte, at the cost of one draw when nothing happens).
            trials = m * nbits if kind == "ber" else m
            hits = int(rng.binomial(trials, f.p))
            if not hits:
                continue
            where = np.sort(rng.choice(trials, size=hits, replace=False))
            if marks is None:
                marks = _marks(n)
            xor, flagged, lost, ins, ins_val = marks
            if kind == "ber":
                char, bit = where // nbits, where % nbits
                counts["bit_errors"] += hits
                counts["chars_hit"] += int(np.unique(char).size)
                idx = char if k is None else k[char]
                data_bit = (bit >= 1) & (bit <= min(dbits, 8))
                np.bitwise_xor.at(xor, idx[data_bit], (1 << (bit[data_bit] - 1)).astype(np.uint8))
                # A flipped start bit or first stop bit is a framing error; a second stop bit
                # is not checked by the receiver. With parity, an odd number of flipped data
                # and parity bits in a character is a parity error (flagged like a framing
                # error); an even number passes the parity check with the data changed.
                flagged[idx[(bit == 0) | (bit == 1 + dbits + pbits)]] = True
                if pbits:
                    odd = np.zeros(n, dtype=np.int64)
                    np.add.at(odd, idx[(bit >= 1) & (bit <= dbits + pbits)], 1)
                    flagged[(odd & 1) == 1] = True
                continue
            idx = where if k is None else k[where]
            if kind == "drop":
                lost[idx] = True
            elif kind == "insert":
                ins[idx] = True
                ins_val[idx] = rng.integers(0, 256, size=hits, dtype=np.uint8)
            elif kind == "framing":
                flagged[idx] = True
            else:  # corrupt
                xor[idx] ^= rng.integers(1, 256, size=hits, dtype=np.uint8)
        if marks is None:
            return queued
        xor, flagged, lost, ins, ins_val = marks
        if starts is None:
            starts = tx.byte_starts_s()
        flagged &= ~lost  # a byte the receiver never saw cannot be flagged too
        if not (ins.any() or lost.any() or flagged.any() or xor.any()):
            return queued
        counts["dropped"] += int(lost.sum())
        counts["framing"] += int(flagged.sum())
        counts["inserted"] += int(ins.sum())
        keep = ~(lost | flagged)
        sel = np.empty(2 * n, dtype=bool)
        sel[0::2] = keep
        sel[1::2] = ins
        idx = np.repeat(np.arange(n), 2)[sel]
        is_ins = np.tile(np.array([False, True]), n)[sel]
        src = np.where(is_ins, -1, idx)
        add = np.where(is_ins, ins_val[idx], xor[idx]).astype(np.uint8)
        ends_all = starts + b
        ends = ends_all[idx]
        # An inserted byte: one byte time after the byte it follows, but not after the
        # next one (the line is busy with it) nor after the block's last byte.
        times = np.where(is_ins, np.minimum(ends + b, ends_all[np.minimum(idx + 1, n - 1)]), ends)
        tx._rx = (src, add, times)
        tx.framing_errors = int(flagged.sum())
        tx.corrupted = True
        if not late:
            self.corrupted_bytes += len(src)
        if not len(src):
            # Nothing received: no receive interrupt; the talker's transmit-complete stays.
            cbs = getattr(tx, "callbacks", None)
            if cbs is not None:
                tx.callbacks = cbs[-1:] if tx.route.then is not None else []
            # A stream reader (``when_queued``: the host) is still told of the characters its
            # UART flagged, so that they are counted where its driver discards them; it acts
            # on nothing else and feeds nothing back into the timeline.
            return queued if tx.framing_errors else []
        return queued

    def _late(self, end: float, now: float) -> bool:
        """Whether a block whose last byte ends at ``end``, queued at ``now`` [s], is
        delivered only once the run has stopped (its event, or a ``when_queued``
        delivery, at or after :attr:`horizon_s`)."""
        return now + (end - now) >= self.horizon_s

    def utilization(self, t_end_s: float) -> float:
        """Wire time of the blocks started before :attr:`window_end_s`, over ``t_end_s`` [-]."""
        if t_end_s <= 0:
            return 0.0
        return self.bytes_in_window * self.timing.byte_s / t_end_s

    def retained_frames(self) -> list[int]:
        """Frames whose blocks on this link are in :attr:`log` (sorted)."""
        return sorted({tx.tag.frame for tx in self.log if tx.tag is not None})

    def flush(self) -> None:
        """Decide on the blocks still held for the retention policy (end of the run)."""
        self._older.append((self._held_frame, self._held))
        self._held_frame, self._held = -1, []
        self._decide(None)

    def _hold(self, tx: Transmission, frame: int) -> None:
        """Hold a block of a frame other than the newest one (the newest is held inline)."""
        if frame > self._held_frame:
            older = self._older
            older.append((self._held_frame, self._held))
            self._held_frame, self._held = frame, [tx]
            # :meth:`_decide` on the frames before ``frame - RETENTION_LAG_FRAMES``, inline
            # (once per frame and link): the oldest held frame is the only one, normally.
            before = frame - self._lag
            while older and older[0][0] < before:
                f, txs = older.popleft()
                if txs and self._retention(f):
                    self.log.extend(txs)
        else:  # a late block of an older frame (a reply after a timeout): decide with it
            self._older.append((frame, [tx]))

    def _decide(self, before) -> None:
        """Move the held blocks of frames before ``before`` (all, if None) to :attr:`log`
        if the policy keeps their frame, else let them go."""
        older, keep, log = self._older, self._retention, self.log
        while older:
            f, txs = older[0]
            if before is not None and f >= before:
                return
            older.popleft()
            if txs and keep(f):
                log.extend(txs)

    def _callbacks_of(self, route: Route) -> list:
        """Event callbacks that deliver a block on ``route`` to every other listener that
        acts on it (in the order they attached), then the talker's ``then``."""
        talker, peer = route.talker, route.peer
        names = {n for n, *_ in self._listeners}
        hear = [(cb, queued) for name, cb, hears, addressed, queued in self._listeners
                if name != talker and (hears is None or talker in hears)
                and not (addressed and peer in names and peer != name)]
        cbs = [cb for cb, queued in hear if not queued]
        if route.then is not None:
            cbs.append(route.then)
        route.queued = [cb for cb, queued in hear if queued]
        route.callbacks = cbs
        return cbs

    def transmit(self, talker: str, data: bytes, ready_s: float, spacing_s: float = 0.0,
                 *, tag=None, kind: str = "", peer=None, then=None) -> Block:
        """Send ``data``; byte ``k`` is ready at ``ready_s + k * spacing_s``.

        Returns the :class:`Transmission` (a plain :class:`Block` if only ``when_queued``
        listeners hear it and there is no ``then``); its ``done`` event fires at the end of the last
        byte, when listeners receive the block (in the order they attached), then
        ``then(event)`` if given (the talker's own transmit-complete interrupt). ``ready_s``
        may not lie in the past of the talker's previous block (a UART sends in order).
        ``tag`` is the frame's :class:`~latency_model.records.FrameRecord` (or None).
        Talkers that send every frame use :meth:`send` with a :meth:`route` instead.
        """
        return self.send(self.route(talker, kind, peer, then), data, ready_s, spacing_s, tag)

    def send(self, route: Route, data: bytes, ready_s: float, spacing_s: float = 0.0, tag=None,
             now: float | None = None) -> Block:
        """:meth:`transmit` on a :class:`Route` made by :meth:`route`.

        ``now`` is the current simulated time, ``env.now`` [s], for a caller that has
        already read it (the talkers do: it saves reading the clock again per block);
        None reads it here. Nothing else depends on who reads it.
        """
        if now is None:
            now = self.env.now
        b = self.byte_s
        n = len(data)
        uart = route.uart
        free = uart.free_s
        s0 = ready_s if ready_s > free else free
        last_start = s0 + (n - 1) * b
        if spacing_s > b:
            alt = ready_s + (n - 1) * spacing_s
            if alt > last_start:
                last_start = alt
        end = last_start + b
        cbs = route.callbacks
        if cbs is None:
            cbs = self._callbacks_of(route)
        # The block, built here (see :class:`Block`): a Transmission, the event of its
        # last byte, if anything waits for that; else a plain Block.
        if cbs:
            tx = _new(Transmission)
            _timeout_init(tx, self.env, end - now)
            tx.callbacks.extend(cbs)  # (Timeout.__init__ gave it an empty list)
        else:
            tx = _new(Block)
        tx.route = route
        tx.data = data
        tx.ready_s = ready_s
        tx.spacing_s = spacing_s
        tx.first_start_s = s0
        tx.last_end_s = end
        tx.tag = tag
        tx.corrupted = False
        uart.free_s = end
        self.bytes_sent += n
        self.blocks_sent += 1
        if s0 < self.window_end_s:
            self.bytes_in_window += n
        if tag is None or self._retention is None:
            self.log.append(tx)
        elif tag.frame == self._held_frame:
            self._held.append(tx)
        else:
            self._hold(tx, tag.frame)
        queued = route.queued
        # A block whose last byte is (near) the end of the run: is it delivered at all?
        late = end + 1e-6 >= self.horizon_s and self._late(end, now)
        if self._faults is not None:
            queued = self._apply_faults(tx, queued, late)
        if late:
            self.late_bytes += tx.n_received
            self.late_flagged += getattr(tx, "framing_errors", 0)
            self.late_blocks.append(tx)
        elif queued:
            t_s = now + (end - now)  # when a Timeout to ``end`` fires (SimPy: now + delay)
            for cb in queued:
                cb(tx, t_s)
        return tx


class HalfDuplexBus(SerialLink):
    """A half-duplex multidrop bus: many talkers, one pair of wires, no arbiter.

    A transmission that overlaps another talker's is a *collision*: both are marked
    corrupted, the overlapping bytes are garbled for every listener, and the event is
    counted in :attr:`collision_count` (and listed in :attr:`collisions`).
    """

    #: Collisions listed individually in :attr:`collisions` (all are counted).
    MAX_LISTED_COLLISIONS = 1000

    def __init__(self, env, timing: LinkTiming, retention=None, window_end_s: float = math.inf):
        super().__init__(env, timing, retention, window_end_s)
        self._recent: deque[Transmission] = deque()
        #: The first :attr:`MAX_LISTED_COLLISIONS` collisions: (start of overlap [s],
        #: earlier talker, later talker). A bus that collides every frame would otherwise
        #: grow this list for the whole run.
        self.collisions: list[tuple[float, str, str]] = []
        self.collision_count = 0
        #: End of the latest byte any talker has put on the bus, and who sent it: a new
        #: talker must leave a turnaround after it.
        self.last_end_s = -math.inf
        self.last_talker: str | None = None
        self._last_tx: dict[str, Transmission] = {}
        #: Bytes of blocks delivered intact, counted as they are delivered (the byte
        #: accounting's ``delivered`` on a databus, checked against the other counts).
        self.delivered_bytes = 0
        self.attach("(line)", self._count_delivered)

    def _count_delivered(self, ev) -> None:
        if not ev.corrupted:
            self.delivered_bytes += len(ev.data)

    def send(self, route: Route, data: bytes, ready_s: float, spacing_s: float = 0.0, tag=None,
             now: float | None = None) -> Block:
        """:meth:`SerialLink.send`, then the half-duplex bookkeeping: who talked last and
        until when, and collision detection against the blocks still on the wire.

        (The bus's ``when_queued`` listeners, if any, are told before this bookkeeping;
        they feed nothing back into the timeline, see :meth:`SerialLink.attach`.)"""
        if now is None:
            now = self.env.now
        tx = SerialLink.send(self, route, data, ready_s, spacing_s, tag, now)
        talker = route.talker
        if not tx.corrupted or tx.n_received:
            # A block of which line faults left the receivers nothing is not one they
            # will hear (no receive interrupt): the hub must not wait for it.
            self._last_tx[talker] = tx
        end = tx.last_end_s
        if end > self.last_end_s:
            self.last_end_s = end
            self.last_talker = talker
        # Collision detection, inline (one call per block).
        recent = self._recent
        # A block that ended by now cannot overlap one that is only starting (every
        # databus talker's ready time is >= now).
        while recent and recent[0].last_end_s <= now:
            recent.popleft()
        if recent:
            self._overlaps(tx, recent)
        recent.append(tx)
        return tx

    def last_tx_by(self, talker: str) -> Transmission | None:
        """The latest block ``talker`` has queued that its receivers will hear (at least
        one byte of it reaches them), or None (also after a sample cycle the hub replayed
        in one event, whose blocks are not objects: see :mod:`.replay`)."""
        return self._last_tx.get(talker)

    def _overlaps(self, tx: Transmission, recent) -> None:
        """Mark and count the overlaps of ``tx`` with other talkers' blocks still on the wire."""
        for other in recent:
            if (other.route.talker != tx.route.talker and tx.first_start_s < other.last_end_s
                    and other.first_start_s < tx.last_end_s):
                lo = max(tx.first_start_s, other.first_start_s)
                hi = min(tx.last_end_s, other.last_end_s)
                for t in (tx, other):
                    if not t.corrupted and not any(t is x for x in self.late_blocks):
                        self.corrupted_bytes += t.n_received
                    t.corrupted = True
                    bad = getattr(t, "_bad", None)
                    if bad is None:
                        bad = t._bad = []
                    bad.append((lo, hi))
                self.collision_count += 1
                if len(self.collisions) < self.MAX_LISTED_COLLISIONS:
                    self.collisions.append((lo, other.route.talker, tx.route.talker))
