"""Packet layouts as data, and their encoding on the wire.

Pure functions, no SimPy. A layout is a list of fields, each with a role and a byte
count; the packet sizes of the paper are *derived* from the layouts, never typed in:

* hub packet (slipring):   4 preamble + 8 × 2 sample bytes + 2 timer bytes + 1 checkbyte = 23
* board reply (databus):   4 preamble + 6 × 2 sample bytes + 1 checkbyte + 4 end-of-packet = 21
* commands (databus):      4 bytes (sample command, and one request per board)

(McKillip & Keller 2011, "Electronic System Delays".)

The paper gives the sizes, not the byte values. The values used here are assumptions,
chosen so that a receiver can find and check packets in a byte stream:

* preamble: sync bytes ``A5 5A C3 ...`` ending in the sender's id (0 = hub, 1.. = boards);
* checkbyte: 8-bit two's-complement sum of the bytes between preamble and checkbyte, so
  that those bytes plus the checkbyte sum to 0 modulo 256;
* end-of-packet: ``E0 E1 E2 E3``;
* commands: ``C5``-padded sync, an opcode (``S`` sample, ``R`` request), the address of
  the board asked (0 for all), and a checkbyte.

Samples are unsigned big-endian counts; processed values (the on-board processing
what-if) are signed big-endian integers.

**Packet check** (``packets.check``; README "A receiver that cannot be fooled"):

* ``additive`` (the paper's checkbyte, above): blind to reordered bytes and to
  compensating errors, and it does not cover the sender id;
* ``crc8``: CRC-8, polynomial 0x07, init 0x00, no reflection, no final XOR (the
  catalogue's CRC-8/SMBUS, check value 0xF4), one byte;
* ``crc16``: CRC-16-CCITT, polynomial 0x1021, init 0xFFFF, no reflection, no final XOR
  (CRC-16/CCITT-FALSE, check value 0x29B1; ``binascii.crc_hqx``), two bytes, big-endian.

A CRC covers everything before it: the whole preamble (so the sender id, and an
all-zero body never checks), the sequence number, the items and the timer.

**Sequence number** (``packets.sequence``): one byte after the preamble of the hub packet
and of every board reply, and before the check of every command: the trigger count
modulo 256 of the cycle; a board echoes the one of the sample command whose samples it
sends.

Commands keep ``command_bytes``: the sequence number takes the place of one sync byte,
and their check is the additive one with ``check = "additive"`` and CRC-8 otherwise (a
2-byte CRC would change the command's size; on 3 or 4 bytes CRC-8 detects every error of
up to 3 bits and every burst of up to 8, Koopman & Chakravarty 2004).
"""

from __future__ import annotations

import math
import struct
from binascii import crc_hqx as _crc_hqx
from dataclasses import dataclass, field

ROLES = ("preamble", "sequence", "samples", "values", "timer", "check", "eop")
#: Packet checks (``packets.check``), and the bytes of their check field.
CHECKS = ("additive", "crc8", "crc16")
CHECK_BYTES = {"additive": 1, "crc8": 1, "crc16": 2}

SYNC = bytes((0xA5, 0x5A, 0xC3, 0x3C, 0x96, 0x69, 0xF0, 0x0F))
EOP = bytes((0xE0, 0xE1, 0xE2, 0xE3, 0xE4, 0xE5, 0xE6, 0xE7))
COMMAND_SYNC = 0xC5
OP_SAMPLE = 0x53  # 'S'
OP_REQUEST = 0x52  # 'R'
#: Sample command of the first trigger of a rev (on-board processing: the rev-start flag
#: from which a computing board measures the rotor speed).
OP_SAMPLE_REV = 0x54  # 'T'
BROADCAST = 0x00
_COMMAND_PAD = bytes((COMMAND_SYNC,))

_UNSIGNED = {1: "B", 2: "H", 4: "I"}
_SIGNED = {1: "b", 2: "h", 4: "i"}


def checkbyte(payload: bytes) -> int:
    """8-bit two's-complement sum: ``(payload + checkbyte)`` sums to 0 modulo 256."""
    return (-sum(payload)) & 0xFF


def _crc8_table(poly: int) -> bytes:
    out = []
    for b in range(256):
        c = b
        for _ in range(8):
            c = ((c << 1) ^ poly) & 0xFF if c & 0x80 else (c << 1) & 0xFF
        out.append(c)
    return bytes(out)


#: CRC-8 polynomial x^8 + x^2 + x + 1 (0x07; ITU-T I.432.1 HEC, CRC-8/SMBUS).
CRC8_POLY = 0x07
_CRC8 = _crc8_table(CRC8_POLY)


def crc8(data, crc: int = 0) -> int:
    """CRC-8, polynomial 0x07, MSB first, no reflection, no final XOR.

    Parameters
    ----------
    data : bytes-like or iterable of int
        Bytes to cover, each 0 to 255.
    crc : int
        Register to start from, 0 to 255 [-]; the default 0 is CRC-8/SMBUS. Passing the
        CRC of a prefix continues over ``data`` as if the two had been one message.

    Returns
    -------
    int
        The register after ``data``, 0 to 255. Over a message with its CRC appended it is 0.

    Examples
    --------
    The catalogue's check value:

    >>> hex(crc8(b"123456789"))
    '0xf4'
    """
    t = _CRC8
    for b in data:
        crc = t[crc ^ b]
    return crc


def crc16(data, crc: int = 0xFFFF) -> int:
    """CRC-16-CCITT, polynomial 0x1021, MSB first, no reflection, no final XOR (:func:`binascii.crc_hqx`).

    Parameters
    ----------
    data : bytes-like
        Bytes to cover.
    crc : int
        Register to start from, 0 to 0xFFFF [-]; the default 0xFFFF is CRC-16/CCITT-FALSE.

    Returns
    -------
    int
        The register after ``data``, 0 to 0xFFFF. Over a message with its CRC appended
        big-endian it is 0.

    Examples
    --------
    The catalogue's check value:

    >>> hex(crc16(b"123456789"))
    '0x29b1'
    """
    return _crc_hqx(data, crc)


@dataclass(frozen=True)
class Field:
    """One field of a packet.

    Attributes
    ----------
    name : str
        Field name, for tables and docs.
    role : str
        One of :data:`ROLES`.
    width_bytes : int
        Bytes per item [byte].
    count : int
        Items in the field (channels for ``samples``).
    """

    name: str
    role: str
    width_bytes: int
    count: int = 1

    def __post_init__(self) -> None:
        if self.role not in ROLES:
            raise ValueError(f"field {self.name!r}: role = {self.role!r}: allowed {list(ROLES)}")
        if self.role in ("samples", "values", "timer") and self.width_bytes not in _UNSIGNED:
            raise ValueError(
                f"field {self.name!r}: width_bytes = {self.width_bytes}: allowed {sorted(_UNSIGNED)}"
            )
        if self.width_bytes < 1 or self.count < 0:
            raise ValueError(f"field {self.name!r}: width and count must be positive")

    @property
    def n_bytes(self) -> int:
        """Bytes the field occupies [byte]."""
        return self.width_bytes * self.count


@dataclass(frozen=True)
class Layout:
    """A packet layout: an ordered list of fields, the sender's id and the packet check.

    The layout compiles itself to a :class:`struct.Struct` once, so encoding and
    decoding a packet is one C call.

    Parameters
    ----------
    name : str
    sender_id : int
        The last preamble byte (0 = hub, 1.. = boards).
    fields : tuple of Field
    check : {"additive", "crc8", "crc16"}
        The check field's algorithm (see :data:`CHECKS`); its width must be
        ``CHECK_BYTES[check]``.
    """

    name: str
    sender_id: int
    fields: tuple[Field, ...]
    check: str = "additive"
    _c: dict = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.check not in CHECKS:
            raise ValueError(f"layout {self.name!r}: check = {self.check!r}: allowed {list(CHECKS)}")
        fmt = ">"
        for f in self.fields:
            if f.role in ("preamble", "eop"):
                fmt += f"{f.n_bytes}s"
            elif f.role == "check":
                if f.width_bytes != CHECK_BYTES[self.check] or f.count != 1:
                    raise ValueError(f"field {f.name!r}: the {self.check} check is {CHECK_BYTES[self.check]} "
                                     f"byte(s), one field")
                fmt += "B" if f.width_bytes == 1 else "H"
            elif f.role == "sequence":
                if f.width_bytes != 1 or f.count != 1:
                    raise ValueError(f"field {f.name!r}: the sequence number is one byte")
                fmt += "B"
            elif f.role == "values":
                fmt += _SIGNED[f.width_bytes] * f.count
            else:
                fmt += _UNSIGNED[f.width_bytes] * f.count
        st = struct.Struct(fmt)
        if st.size != sum(f.n_bytes for f in self.fields):  # pragma: no cover - guards the builder
            raise AssertionError("layout size mismatch")
        roles = [f.role for f in self.fields]
        if roles.count("check") > 1 or roles.count("timer") > 1 or roles.count("sequence") > 1:
            raise ValueError(f"layout {self.name!r}: at most one check field, one timer and one sequence number")
        items = [f for f in self.fields if f.role in ("samples", "values")]
        idx = [i for i, f in enumerate(self.fields) if f.role in ("samples", "values")]
        if idx and idx != list(range(idx[0], idx[-1] + 1)):
            raise ValueError(f"layout {self.name!r}: sample/value fields must be contiguous")
        if len({(f.role, f.width_bytes) for f in items}) > 1:
            raise ValueError(f"layout {self.name!r}: all items must share one role and width")
        # Everything encode/decode needs, computed once.
        pre_f = self._field("preamble")
        eop_f = self._field("eop")
        timer_f = self._field("timer")
        cache = {
            "struct": st,
            "preamble": sync_bytes(pre_f.n_bytes, self.sender_id) if pre_f else b"",
            "eop": EOP[: eop_f.n_bytes] if eop_f else b"",
            "n_items": sum(f.count for f in items),
            "item_width": items[0].width_bytes if items else 2,
            "signed": bool(items) and items[0].role == "values",
            "timer_mod": (1 << (8 * timer_f.width_bytes)) if timer_f else 0,
            "n_bytes": st.size,
        }
        start = 0  # bytes of the leading preamble fields
        for f in self.fields:
            if f.role != "preamble":
                break
            start += f.n_bytes
        stop = None  # offset of the check field
        off = 0
        offsets = {}
        for f in self.fields:
            offsets.setdefault(f.role, off)
            if f.role == "check":
                stop = off
            off += f.n_bytes
        cache["seq_at"] = offsets.get("sequence")
        # The additive check covers the bytes between preamble and check (the paper's
        # checkbyte: the sender id is not covered); a CRC covers everything before it,
        # the preamble with the sender id included.
        cache["check_span"] = (start if self.check == "additive" else 0, stop)
        # Positional layout of pack() arguments: what goes before and after the items.
        head, tail, seen_items = [], [], False
        for f in self.fields:
            if f.role in ("samples", "values"):
                seen_items = True
                continue
            (tail if seen_items else head).append(f.role)
        cache["head"], cache["tail"] = tuple(head), tuple(tail)
        object.__setattr__(self, "_c", cache)
        cache["head_vals"] = tuple(self._fixed(cache["head"], 0))
        cache["tail_vals"] = tuple(self._fixed(cache["tail"], 0))
        # What check_ok and decode need, as one tuple each (one lookup per packet). A CRC
        # over the leading preamble is a constant: check_ok starts from the register
        # after it (the preamble itself is compared first).
        hi = stop + CHECK_BYTES[self.check] if stop is not None else start
        if self.check == "additive":
            crc = None
        else:
            lead = cache["preamble"] if start else b""
            if self.check == "crc8":
                init8 = crc8(lead)
                crc = lambda d, _i=init8: crc8(d, _i)  # noqa: E731
            else:
                init16 = crc16(lead)
                crc = lambda d, _i=init16: _crc_hqx(d, _i)  # noqa: E731
        cache["check"] = (st.size, cache["preamble"], cache["eop"], start, hi, crc)
        nh = len(head)
        fixed = cache["head"] + cache["tail"]
        timer_at = None
        if cache["timer_mod"]:
            k = fixed.index("timer")
            timer_at = k if k < nh else k + cache["n_items"]
        cache["decode"] = (st, nh, nh + cache["n_items"], timer_at)
        # The paper's layouts are preamble, [sequence,] items, [timer,] check[,
        # end-of-packet]: the check covers the preamble (CRC) or not (additive) and then
        # exactly the body (sequence, items, timer), so a packet is the preamble, the
        # packed body, and the check with the rest. Other layouts take the general path.
        nseq = 1 if head[len(head) - 1:] == ["sequence"] else 0
        standard = (head[: len(head) - nseq] == ["preamble"] * (len(head) - nseq) and len(head) > nseq
                    and cache["n_items"] > 0
                    and tail in (["check"], ["check", "eop"], ["timer", "check"], ["timer", "check", "eop"]))
        cache["encode"] = None
        if standard:
            body_fmt = ">" + ("B" if nseq else "") + "".join(
                (_SIGNED if f.role == "values" else _UNSIGNED)[f.width_bytes] * f.count
                for f in self.fields if f.role in ("samples", "values", "timer"))
            body = struct.Struct(body_fmt)
            pre = b"".join(sync_bytes(f.n_bytes, self.sender_id) for f in self.fields if f.role == "preamble")
            width = CHECK_BYTES[self.check]
            if pre == cache["preamble"] and body.size + len(pre) + width + len(cache["eop"]) == st.size:
                kind = CHECKS.index(self.check)
                ends = [bytes((v,)) + cache["eop"] for v in range(256)] if width == 1 else cache["eop"]
                init = (0, crc8(pre), crc16(pre))[kind]
                cache["encode"] = (body, pre, ends, cache["timer_mod"], cache["n_items"], nseq, kind, init)

    @property
    def n_bytes(self) -> int:
        """Packet size [byte]."""
        return self._c["n_bytes"]

    def _field(self, role: str) -> Field | None:
        return next((f for f in self.fields if f.role == role), None)

    @property
    def preamble(self) -> bytes:
        return self._c["preamble"]

    @property
    def eop(self) -> bytes:
        return self._c["eop"]

    @property
    def n_items(self) -> int:
        """Number of sample or value items."""
        return self._c["n_items"]

    @property
    def sequence_at(self) -> int | None:
        """Byte offset of the sequence number in a packet, or None without one."""
        return self._c["seq_at"]

    def _fixed(self, roles, timer: int, sequence: int = 0) -> list:
        c = self._c
        out = []
        for r in roles:
            if r == "preamble":
                out.append(c["preamble"])
            elif r == "eop":
                out.append(c["eop"])
            elif r == "check":
                out.append(0)
            elif r == "sequence":
                out.append(int(sequence) & 0xFF)
            else:
                out.append(int(timer) % c["timer_mod"])
        return out

    @property
    def item_range(self) -> tuple[int, int]:
        """The lowest and highest item an item field holds [count]: an ``int`` in this
        range comes out of :meth:`decode` as :meth:`encode` was given it."""
        bits = 8 * self._c["item_width"]
        return (-(1 << (bits - 1)), (1 << (bits - 1)) - 1) if self._c["signed"] else (0, (1 << bits) - 1)

    @property
    def timer_modulus(self) -> int:
        """The timer field's range: :meth:`decode` gives the timer modulo this [tick]; 0
        without a timer field (:meth:`decode` gives None)."""
        return self._c["timer_mod"]

    def clip(self, items) -> list[int]:
        """Items clipped to the field's range (what an A/D or a saturating cast gives)."""
        lo, hi = self.item_range
        return [lo if v < lo else hi if v > hi else int(v) for v in items]

    def encode(self, items, timer: int = 0, sequence: int = 0) -> bytes:
        """Encode one packet.

        Parameters
        ----------
        items : sequence of int
            Sample counts (or processed values), in channel order; clipped to the width.
        timer : int
            Timer value, taken modulo the timer field's range [tick].
        sequence : int
            Sequence number, taken modulo 256 (ignored by a layout without one).

        Returns
        -------
        bytes
            The packet, :attr:`n_bytes` long, check field filled in.

        Raises
        ------
        ValueError
            When ``len(items)`` is not :attr:`n_items`.
        """
        fast = self._c["encode"]
        if fast is None:
            return self.encode_reference(items, timer, sequence)
        body_st, pre, ends, mod, n_items, nseq, kind, init = fast
        if len(items) != n_items:
            raise ValueError(f"layout {self.name!r}: {len(items)} items given, {n_items} expected")
        if nseq:
            items = [int(sequence) & 0xFF, *items]
        try:
            body = body_st.pack(*items, int(timer) % mod) if mod else body_st.pack(*items)
        except struct.error:
            items = ([items[0]] + self.clip(items[1:])) if nseq else self.clip(items)
            body = body_st.pack(*items, int(timer) % mod) if mod else body_st.pack(*items)
        if not kind:
            return pre + body + ends[-sum(body) & 0xFF]
        if kind == 1:
            return pre + body + ends[crc8(body, init)]
        return pre + body + _crc_hqx(body, init).to_bytes(2, "big") + ends

    def encode_reference(self, items, timer: int = 0, sequence: int = 0) -> bytes:
        """:meth:`encode` for any layout, from the field table (the reference the compiled fast path is tested
        against; same parameters and result)."""
        c = self._c
        if len(items) != c["n_items"]:
            raise ValueError(f"layout {self.name!r}: {len(items)} items given, {c['n_items']} expected")
        head, tail = c["head_vals"], c["tail_vals"]
        if c["timer_mod"] or c["seq_at"] is not None:
            head = self._fixed(c["head"], timer, sequence)
            tail = self._fixed(c["tail"], timer, sequence)
        try:
            raw = bytearray(c["struct"].pack(*head, *items, *tail))
        except struct.error:
            raw = bytearray(c["struct"].pack(*head, *self.clip(items), *tail))
        start, stop = c["check_span"]
        if stop is not None:
            span = memoryview(raw)[start:stop]
            if self.check == "additive":
                raw[stop] = (-sum(span)) & 0xFF
            elif self.check == "crc8":
                raw[stop] = crc8(span)
            else:
                raw[stop:stop + 2] = crc16(span).to_bytes(2, "big")
            span.release()
        return bytes(raw)

    def check_ok(self, raw: bytes) -> bool:
        """True if ``raw`` has this layout's size, preamble, check and end-of-packet."""
        n, pre, eop, lo, hi, crc = self._c["check"]
        if crc is None:
            return (len(raw) == n and raw.startswith(pre) and (not eop or raw.endswith(eop))
                    and not sum(raw[lo:hi]) & 0xFF)
        # A CRC with its value appended (big-endian, no final XOR) leaves a zero register.
        return len(raw) == n and raw.startswith(pre) and (not eop or raw.endswith(eop)) and not crc(raw[lo:hi])

    def eop_ok(self, raw) -> bool:
        """True if the end-of-packet sequence is where the layout puts it (a packet of
        ``n_bytes`` that fails :meth:`check_ok` with a good end-of-packet has a bad check;
        otherwise its size is wrong: bytes lost or inserted)."""
        eop = self._c["eop"]
        return not eop or raw[self._c["n_bytes"] - len(eop): self._c["n_bytes"]] == eop

    def decode(self, raw: bytes) -> tuple[list[int], int | None]:
        """Items and timer value of a packet whose :meth:`check_ok` is true."""
        st, a, b, timer_at = self._c["decode"]
        vals = st.unpack(raw)
        return list(vals[a:b]), (None if timer_at is None else vals[timer_at])

    def sequence_of(self, raw) -> int | None:
        """The sequence number of a packet, or None for a layout without one."""
        at = self._c["seq_at"]
        return None if at is None else raw[at]


def sync_bytes(n: int, sender_id: int) -> bytes:
    """Preamble of ``n`` bytes: the first ``n - 1`` bytes of :data:`SYNC`, then the sender's id.

    Parameters
    ----------
    n : int
        Preamble length [bytes], 1 to 9 (the sync sequence is 8 bytes); below 1 gives ``b""``.
    sender_id : int
        Sender's id, taken modulo 256 (0 = hub, 1.. = boards).

    Returns
    -------
    bytes

    Examples
    --------
    >>> sync_bytes(4, 2).hex(" ")
    'a5 5a c3 02'
    """
    if n < 1:
        return b""
    return SYNC[: n - 1] + bytes((sender_id & 0xFF,))


def hub_layout(n_channels: int, *, preamble_bytes: int = 4, sample_bytes: int = 2,
               timer_bytes: int = 2, check: str = "additive", sequence: bool = False) -> Layout:
    """The hub's slipring packet: preamble, [sequence,] samples, timer, check.

    Parameters
    ----------
    n_channels : int
        Sample channels in the packet [-] (8 on the paper's hub).
    preamble_bytes : int
        Preamble length, sync bytes and sender id [bytes]; default 4 (the paper).
    sample_bytes : {1, 2, 4}
        Bytes per sample count [bytes]; default 2 (the paper).
    timer_bytes : {0, 1, 2, 4}
        Bytes of the hub's timer value [bytes], 0 for no timer field; default 2 (the paper).
    check : {"additive", "crc8", "crc16"}
        Packet check (see the module docstring); default the paper's additive checkbyte.
    sequence : bool
        Carry a one-byte sequence number after the preamble.

    Returns
    -------
    Layout
        Sender id 0.

    Examples
    --------
    The paper's 4 + 8 × 2 + 2 + 1 = 23 bytes, and with a sequence number and CRC-16:

    >>> hub_layout(8).n_bytes, hub_layout(8, check="crc16", sequence=True).n_bytes
    (23, 25)
    """
    fields = [Field("preamble", "preamble", 1, preamble_bytes)]
    if sequence:
        fields.append(Field("sequence", "sequence", 1))
    fields.append(Field("samples", "samples", sample_bytes, n_channels))
    if timer_bytes:
        fields.append(Field("timer", "timer", timer_bytes))
    fields.append(Field("check", "check", _check_width(check)))
    return Layout("hub", 0, tuple(fields), check)


def _check_width(check: str) -> int:
    if check not in CHECK_BYTES:
        raise ValueError(f"check = {check!r}: allowed {list(CHECKS)}")
    return CHECK_BYTES[check]


def board_layout(name: str, sender_id: int, n_items: int, *, preamble_bytes: int = 4,
                 item_bytes: int = 2, eop_bytes: int = 4, processed: bool = False,
                 check: str = "additive", sequence: bool = False) -> Layout:
    """A board's reply: preamble, [sequence,] samples (or processed values), check, end-of-packet.

    Parameters
    ----------
    name : str
        Layout name, for tables and messages.
    sender_id : int
        Board id, the last preamble byte (1.. for boards).
    n_items : int
        Samples (or processed values) in the reply [-] (6 on the paper's boards).
    preamble_bytes : int
        Preamble length [bytes]; default 4 (the paper).
    item_bytes : {1, 2, 4}
        Bytes per item [bytes]; default 2 (the paper).
    eop_bytes : int
        End-of-packet length [bytes], 0 to 8; default 4 (the paper).
    processed : bool
        Items are signed processed values (on-board processing) instead of unsigned counts.
    check : {"additive", "crc8", "crc16"}
        Packet check; default the paper's additive checkbyte.
    sequence : bool
        Carry a one-byte sequence number after the preamble.

    Returns
    -------
    Layout

    Examples
    --------
    The paper's 4 + 6 × 2 + 1 + 4 = 21 bytes:

    >>> board_layout("board 1", 1, 6).n_bytes
    21
    """
    role = "values" if processed else "samples"
    fields = [Field("preamble", "preamble", 1, preamble_bytes)]
    if sequence:
        fields.append(Field("sequence", "sequence", 1))
    fields += [Field(role, role, item_bytes, n_items), Field("check", "check", _check_width(check)),
               Field("eop", "eop", 1, eop_bytes)]
    return Layout(name, sender_id, tuple(fields), check)


def command(opcode: int, address: int, n_bytes: int = 4) -> bytes:
    """A databus command with the additive check and no sequence number: sync padding, opcode, address, checkbyte.

    Parameters
    ----------
    opcode : int
        :data:`OP_SAMPLE`, :data:`OP_SAMPLE_REV` or :data:`OP_REQUEST`, 0 to 255.
    address : int
        Board asked, 1..; :data:`BROADCAST` (0) for all.
    n_bytes : int
        Command size [bytes], 3 or more; default 4 (the paper). Bytes beyond three are
        :data:`COMMAND_SYNC` padding.

    Returns
    -------
    bytes
        ``n_bytes`` long; the checkbyte covers opcode and address only.

    Examples
    --------
    >>> command(OP_SAMPLE, BROADCAST).hex(" ")
    'c5 53 00 ad'
    """
    if n_bytes < 3:
        raise ValueError(f"command_bytes = {n_bytes}: allowed 3 or more")
    body = bytes((COMMAND_SYNC,) * (n_bytes - 3) + (opcode, address))
    return body + bytes((checkbyte(body[-2:]),))


def parse_command(raw: bytes) -> tuple[int, int] | None:
    """(opcode, address) of a well-formed command, or None."""
    if len(raw) < 3 or sum(raw[-3:]) & 0xFF or raw[:-3].lstrip(_COMMAND_PAD):
        return None
    return raw[-3], raw[-2]


@dataclass(frozen=True)
class CommandFormat:
    """The databus commands' layout: ``n_bytes`` of sync padding, opcode, address,
    [sequence,] check.

    Attributes
    ----------
    n_bytes : int
        Size of every command [byte] (``packets.command_bytes``).
    check : {"additive", "crc8"}
        Additive: the paper's checkbyte over opcode, address [and sequence]; CRC-8 over
        every byte before it.
    sequence : bool
        The sample command carries the sequence number (in place of a sync byte).
    """

    n_bytes: int = 4
    check: str = "additive"
    sequence: bool = False

    def __post_init__(self) -> None:
        if self.check not in ("additive", "crc8"):
            raise ValueError(f"command check = {self.check!r}: allowed 'additive', 'crc8'")
        need = 4 if self.sequence else 3
        if self.n_bytes < need:
            raise ValueError(f"command_bytes = {self.n_bytes}: allowed {need} or more"
                             + (" with a sequence number" if self.sequence else ""))

    def encode(self, opcode: int, address: int, sequence: int | None = None) -> bytes:
        """Encode one command in this format.

        Parameters
        ----------
        opcode : int
            :data:`OP_SAMPLE`, :data:`OP_SAMPLE_REV` or :data:`OP_REQUEST`, 0 to 255.
        address : int
            Board asked, 1..; :data:`BROADCAST` (0) for all.
        sequence : int or None
            Sequence number, taken modulo 256, when the format carries one (None counts
            as 0); ignored otherwise.

        Returns
        -------
        bytes
            :attr:`n_bytes` long.

        Examples
        --------
        >>> CommandFormat(check="crc8", sequence=True).encode(OP_SAMPLE, BROADCAST, 300).hex(" ")
        '53 00 2c 5d'
        """
        if self.check == "additive" and not self.sequence:
            return command(opcode, address, self.n_bytes)
        tail = (opcode, address) + (((sequence or 0) & 0xFF,) if self.sequence else ())
        body = bytes((COMMAND_SYNC,) * (self.n_bytes - 1 - len(tail)) + tail)
        if self.check == "additive":
            return body + bytes((checkbyte(tail),))
        return body + bytes((crc8(body),))

    def parse(self, raw: bytes) -> tuple[int, int, int] | None:
        """(opcode, address, sequence) of a well-formed command (sequence 0 without one),
        or None. A command without a sequence number is refused by a format with one,
        and the other way round, unless it checks both ways."""
        if len(raw) != self.n_bytes:
            return None
        k = 4 if self.sequence else 3
        if raw[:-k].lstrip(_COMMAND_PAD):
            return None
        if self.check == "additive":
            if sum(raw[-k:]) & 0xFF:
                return None
        elif crc8(raw):
            return None
        return raw[-k], raw[-k + 1], (raw[-2] if self.sequence else 0)


def command_format(n_bytes: int, check: str = "additive", sequence: bool = False) -> CommandFormat:
    """The :class:`CommandFormat` that goes with packets checked by ``check``.

    Parameters
    ----------
    n_bytes : int
        Command size [bytes] (``packets.command_bytes``; the paper's 4).
    check : {"additive", "crc8", "crc16"}
        The packets' check: commands get the additive check with the additive check and
        CRC-8 with either CRC (a 2-byte CRC would change the command's size; see the
        module docstring).
    sequence : bool
        The sample command carries the sequence number.

    Returns
    -------
    CommandFormat
    """
    if check not in CHECKS:
        raise ValueError(f"check = {check!r}: allowed {list(CHECKS)}")
    return CommandFormat(n_bytes, "additive" if check == "additive" else "crc8", sequence)


#: Fixed-point scaling of the on-board estimates (signed 16-bit, two's complement):
#: β in units of 2^-14 rad (range ±2 rad = ±114.6°, resolution 6.1e-5 rad = 0.0035°),
#: β̇ in units of 2^-10 rad/s (range ±32 rad/s, about 10 × the flap rate of a 0.1 rad
#: flap at 5 Hz; resolution 9.8e-4 rad/s). The most negative code means "no estimate".
BETA_LSB_RAD = 2.0 ** -14
BETA_DOT_LSB_RAD_S = 2.0 ** -10
NO_ESTIMATE = -(1 << 15)


def estimate_layout(name: str, sender_id: int, *, preamble_bytes: int = 4, eop_bytes: int = 4,
                    check: str = "additive", sequence: bool = False) -> Layout:
    """A computing board's reply (on-board processing): preamble, [sequence,] β and β̇, check, end-of-packet.

    β and β̇ are signed 16-bit fixed point (:data:`BETA_LSB_RAD`, :data:`BETA_DOT_LSB_RAD_S`;
    :func:`encode_estimate`).

    Parameters
    ----------
    name : str
        Layout name.
    sender_id : int
        Board id, 1..
    preamble_bytes : int
        Preamble length [bytes]; default 4, as the paper's board replies.
    eop_bytes : int
        End-of-packet length [bytes]; default 4, as the paper's board replies.
    check : {"additive", "crc8", "crc16"}
        Packet check.
    sequence : bool
        Carry a one-byte sequence number after the preamble.

    Returns
    -------
    Layout

    Examples
    --------
    4 + 2 × 2 + 1 + 4 bytes with the paper's field sizes:

    >>> estimate_layout("board 1", 1).n_bytes
    13
    """
    return board_layout(name, sender_id, 2, preamble_bytes=preamble_bytes, item_bytes=2,
                        eop_bytes=eop_bytes, processed=True, check=check, sequence=sequence)


def encode_estimate(beta_rad: float, beta_dot_rad_s: float) -> list[int]:
    """The two fixed-point items of an estimate, rounded to the nearest code and saturated.

    Parameters
    ----------
    beta_rad : float
        Flap angle β [rad]; codes span ±2 rad.
    beta_dot_rad_s : float
        Flap rate β̇ [rad/s]; codes span ±32 rad/s.

    Returns
    -------
    list of int
        ``[β code, β̇ code]``, each in -32767..32767; ``[NO_ESTIMATE, NO_ESTIMATE]`` when
        either input is NaN.

    Examples
    --------
    >>> encode_estimate(0.1, 1.0), encode_estimate(5.0, 0.0)
    ([1638, 1024], [32767, 0])
    """
    if not (beta_rad == beta_rad and beta_dot_rad_s == beta_dot_rad_s):
        return [NO_ESTIMATE, NO_ESTIMATE]
    lo, hi = NO_ESTIMATE + 1, (1 << 15) - 1
    out = []
    for v, lsb in ((beta_rad, BETA_LSB_RAD), (beta_dot_rad_s, BETA_DOT_LSB_RAD_S)):
        q = round(v / lsb)
        out.append(lo if q < lo else hi if q > hi else int(q))
    return out


def decode_estimate(items) -> tuple[float, float]:
    """(β [rad], β̇ [rad/s]) of two fixed-point items; NaN for "no estimate"."""
    b, bd = items
    if b == NO_ESTIMATE or bd == NO_ESTIMATE:
        return math.nan, math.nan
    return b * BETA_LSB_RAD, bd * BETA_DOT_LSB_RAD_S
