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
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field

ROLES = ("preamble", "samples", "values", "timer", "check", "eop")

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
    """A packet layout: an ordered list of fields, and the sender's id.

    The layout compiles itself to a :class:`struct.Struct` once, so encoding and
    decoding a packet is one C call.
    """

    name: str
    sender_id: int
    fields: tuple[Field, ...]
    _c: dict = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        fmt = ">"
        for f in self.fields:
            if f.role in ("preamble", "eop"):
                fmt += f"{f.n_bytes}s"
            elif f.role == "check":
                if f.width_bytes != 1 or f.count != 1:
                    raise ValueError(f"field {f.name!r}: the checkbyte is one byte")
                fmt += "B"
            elif f.role == "values":
                fmt += _SIGNED[f.width_bytes] * f.count
            else:
                fmt += _UNSIGNED[f.width_bytes] * f.count
        st = struct.Struct(fmt)
        if st.size != sum(f.n_bytes for f in self.fields):  # pragma: no cover - guards the builder
            raise AssertionError("layout size mismatch")
        roles = [f.role for f in self.fields]
        if roles.count("check") > 1 or roles.count("timer") > 1:
            raise ValueError(f"layout {self.name!r}: at most one checkbyte and one timer")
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
        start = 0
        for f in self.fields:
            if f.role != "preamble":
                break
            start += f.n_bytes
        stop = None
        off = 0
        for f in self.fields:
            if f.role == "check":
                stop = off
            off += f.n_bytes
        cache["check_span"] = (start, stop)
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
        # What check_ok and decode need, as one tuple each (one lookup per packet).
        lo, hi = start, (stop + 1 if stop is not None else start)
        cache["check"] = (st.size, cache["preamble"], cache["eop"], lo, hi)
        nh = len(head)
        fixed = cache["head"] + cache["tail"]
        timer_at = None
        if cache["timer_mod"]:
            k = fixed.index("timer")
            timer_at = k if k < nh else k + cache["n_items"]
        cache["decode"] = (st, nh, nh + cache["n_items"], timer_at)
        # The paper's layouts are preamble, items, [timer,] checkbyte[, end-of-packet]: the
        # checkbyte covers exactly the items and the timer, so a packet is the preamble,
        # the packed body, and the checkbyte with the rest. Other layouts take the
        # general path.
        standard = (roles[: len(head)] == ["preamble"] * len(head) and cache["n_items"] > 0
                    and tail in (["check"], ["check", "eop"], ["timer", "check"], ["timer", "check", "eop"]))
        if standard:
            body_fmt = ">" + st.format.lstrip(">")[len("".join(
                f"{f.n_bytes}s" for f in self.fields if f.role == "preamble")):]
            body_fmt = body_fmt[: body_fmt.rindex("B") if "check" in tail else None]
            body = struct.Struct(body_fmt)
            ends = [bytes((v,)) + cache["eop"] for v in range(256)]
            pre = b"".join(sync_bytes(f.n_bytes, self.sender_id) for f in self.fields if f.role == "preamble")
            if pre != cache["preamble"] or body.size + len(pre) + 1 + len(cache["eop"]) != st.size:
                standard = False  # pragma: no cover - guards the fast path
            cache["encode"] = (body, pre, ends, cache["timer_mod"], cache["n_items"]) if standard else None
        else:
            cache["encode"] = None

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

    def _fixed(self, roles, timer: int) -> list:
        c = self._c
        out = []
        for r in roles:
            if r == "preamble":
                out.append(c["preamble"])
            elif r == "eop":
                out.append(c["eop"])
            elif r == "check":
                out.append(0)
            else:
                out.append(int(timer) % c["timer_mod"])
        return out

    def clip(self, items) -> list[int]:
        """Items clipped to the field's range (what an A/D or a saturating cast gives)."""
        bits = 8 * self._c["item_width"]
        lo, hi = ((-(1 << (bits - 1)), (1 << (bits - 1)) - 1) if self._c["signed"] else (0, (1 << bits) - 1))
        return [lo if v < lo else hi if v > hi else int(v) for v in items]

    def encode(self, items, timer: int = 0) -> bytes:
        """Encode one packet.

        Parameters
        ----------
        items : sequence of int
            Sample counts (or processed values), in channel order; clipped to the width.
        timer : int
            Timer value, taken modulo the timer field's range [tick].
        """
        fast = self._c["encode"]
        if fast is None:
            return self._encode(items, timer)
        body_st, pre, ends, mod, n_items = fast
        if len(items) != n_items:
            raise ValueError(f"layout {self.name!r}: {len(items)} items given, {n_items} expected")
        try:
            body = body_st.pack(*items, int(timer) % mod) if mod else body_st.pack(*items)
        except struct.error:
            items = self.clip(items)
            body = body_st.pack(*items, int(timer) % mod) if mod else body_st.pack(*items)
        return pre + body + ends[-sum(body) & 0xFF]

    def _encode(self, items, timer: int = 0) -> bytes:
        """:meth:`encode` for any layout."""
        c = self._c
        if len(items) != c["n_items"]:
            raise ValueError(f"layout {self.name!r}: {len(items)} items given, {c['n_items']} expected")
        head, tail = c["head_vals"], c["tail_vals"]
        if c["timer_mod"]:
            if "timer" in c["head"]:
                head = self._fixed(c["head"], timer)
            else:
                tail = list(tail)
                tail[c["tail"].index("timer")] = int(timer) % c["timer_mod"]
        try:
            raw = bytearray(c["struct"].pack(*head, *items, *tail))
        except struct.error:
            raw = bytearray(c["struct"].pack(*head, *self.clip(items), *tail))
        start, stop = c["check_span"]
        if stop is not None:
            raw[stop] = (-sum(memoryview(raw)[start:stop])) & 0xFF
        return bytes(raw)

    def check_ok(self, raw: bytes) -> bool:
        """True if ``raw`` has this layout's size, preamble, checkbyte and end-of-packet."""
        n, pre, eop, lo, hi = self._c["check"]
        return (len(raw) == n and raw.startswith(pre) and (not eop or raw.endswith(eop))
                and not sum(raw[lo:hi]) & 0xFF)

    def decode(self, raw: bytes) -> tuple[list[int], int | None]:
        """Items and timer value of a packet whose :meth:`check_ok` is true."""
        st, a, b, timer_at = self._c["decode"]
        vals = st.unpack(raw)
        return list(vals[a:b]), (None if timer_at is None else vals[timer_at])


def sync_bytes(n: int, sender_id: int) -> bytes:
    """Preamble of ``n`` bytes: sync bytes then the sender's id."""
    if n < 1:
        return b""
    return SYNC[: n - 1] + bytes((sender_id & 0xFF,))


def hub_layout(n_channels: int, *, preamble_bytes: int = 4, sample_bytes: int = 2,
               timer_bytes: int = 2) -> Layout:
    """The hub's slipring packet: preamble, samples, timer, checkbyte (paper: 23 bytes)."""
    fields = [Field("preamble", "preamble", 1, preamble_bytes),
              Field("samples", "samples", sample_bytes, n_channels)]
    if timer_bytes:
        fields.append(Field("timer", "timer", timer_bytes))
    fields.append(Field("check", "check", 1))
    return Layout("hub", 0, tuple(fields))


def board_layout(name: str, sender_id: int, n_items: int, *, preamble_bytes: int = 4,
                 item_bytes: int = 2, eop_bytes: int = 4, processed: bool = False) -> Layout:
    """A board's reply: preamble, samples (or processed values), checkbyte, end-of-packet
    (paper: 21 bytes)."""
    return Layout(name, sender_id, (
        Field("preamble", "preamble", 1, preamble_bytes),
        Field("values" if processed else "samples", "values" if processed else "samples",
              item_bytes, n_items),
        Field("check", "check", 1),
        Field("eop", "eop", 1, eop_bytes),
    ))


def command(opcode: int, address: int, n_bytes: int = 4) -> bytes:
    """A databus command: sync padding, opcode, address, checkbyte (paper: 4 bytes)."""
    if n_bytes < 3:
        raise ValueError(f"command_bytes = {n_bytes}: allowed 3 or more")
    body = bytes((COMMAND_SYNC,) * (n_bytes - 3) + (opcode, address))
    return body + bytes((checkbyte(body[-2:]),))


def parse_command(raw: bytes) -> tuple[int, int] | None:
    """(opcode, address) of a well-formed command, or None."""
    if len(raw) < 3 or sum(raw[-3:]) & 0xFF or raw[:-3].lstrip(_COMMAND_PAD):
        return None
    return raw[-3], raw[-2]


#: Fixed-point scaling of the on-board estimates (signed 16-bit, two's complement):
#: β in units of 2^-14 rad (range ±2 rad = ±114.6°, resolution 6.1e-5 rad = 0.0035°),
#: β̇ in units of 2^-10 rad/s (range ±32 rad/s, about 10 × the flap rate of a 0.1 rad
#: flap at 5 Hz; resolution 9.8e-4 rad/s). The most negative code means "no estimate".
BETA_LSB_RAD = 2.0 ** -14
BETA_DOT_LSB_RAD_S = 2.0 ** -10
NO_ESTIMATE = -(1 << 15)


def estimate_layout(name: str, sender_id: int, *, preamble_bytes: int = 4, eop_bytes: int = 4) -> Layout:
    """A computing board's reply (on-board processing): preamble, β and β̇ as signed
    16-bit fixed point (:data:`BETA_LSB_RAD`, :data:`BETA_DOT_LSB_RAD_S`), checkbyte,
    end-of-packet (4 + 2 × 2 + 1 + 4 = 13 bytes with the paper's field sizes)."""
    return board_layout(name, sender_id, 2, preamble_bytes=preamble_bytes, item_bytes=2,
                        eop_bytes=eop_bytes, processed=True)


def encode_estimate(beta_rad: float, beta_dot_rad_s: float) -> list[int]:
    """The two fixed-point items of an estimate, rounded and saturated to int16 (NaN: no estimate)."""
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
