"""Serial wire arithmetic: bits per byte, the dsPIC baud-rate generator, byte times.

Pure functions, no SimPy. Every time is in seconds, every rate in baud (bit/s).

The hardware in McKillip & Keller (2011) is three dsPIC controllers at a 36.8 MHz
instruction clock (Fcy) talking asynchronous serial at "256Kbps". A dsPIC33F UART
derives its bit clock from Fcy through a 16-bit divisor UxBRG:

* BRGH = 0 (16 clocks per bit): ``baud = Fcy / (16 * (UxBRG + 1))``
* BRGH = 1 (4 clocks per bit):  ``baud = Fcy / (4 * (UxBRG + 1))``

(Microchip, *dsPIC33F Family Reference Manual*, Section 17 "UART", Equations 17-1
and 17-2.) So a requested baud is generally not the baud on the wire; the byte time
used everywhere in this package is the one of the *actual* baud.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: dsPIC instruction clock of all three controllers [Hz] (the paper, "Electronic System Delays").
FCY_PAPER_HZ = 36.8e6

#: UxBRG is a 16-bit register (dsPIC33F FRM Section 17).
BRG_MAX = 0xFFFF

#: The baud-generator modes this package knows. ``exact`` is an ideal clock (no quantisation).
BRG_MODES = ("best", "brgh0", "brgh1", "exact")

_PARITY_BITS = {"none": 0, "even": 1, "odd": 1}


def bits_per_byte(data_bits: int = 8, parity: str = "none", stop_bits: int = 1) -> int:
    """Bits on the wire for one asynchronous character.

    Parameters
    ----------
    data_bits : int
        Data bits per character, 5 to 9 [bit].
    parity : {"none", "even", "odd"}
        Parity bit, if any.
    stop_bits : {1, 2}
        Stop bits [bit].

    Returns
    -------
    int
        1 start bit + data bits + parity bit + stop bits. The paper's framing
        (start + 8 + stop) gives 10.

    Examples
    --------
    >>> bits_per_byte()
    10
    >>> bits_per_byte(8, "even", 2)
    12
    """
    if not 5 <= data_bits <= 9:
        raise ValueError(f"data_bits = {data_bits!r}: allowed 5 to 9")
    if parity not in _PARITY_BITS:
        raise ValueError(f"parity = {parity!r}: allowed {sorted(_PARITY_BITS)}")
    if stop_bits not in (1, 2):
        raise ValueError(f"stop_bits = {stop_bits!r}: allowed 1 or 2")
    return 1 + data_bits + _PARITY_BITS[parity] + stop_bits


@dataclass(frozen=True)
class BaudSetting:
    """What a baud-rate generator really produces for a requested baud.

    Attributes
    ----------
    requested_baud : float
        The baud asked for [bit/s].
    actual_baud : float
        The baud on the wire [bit/s].
    brg : int or None
        The UxBRG register value (None for an ideal clock).
    brgh : int or None
        The BRGH bit (0: 16 clocks per bit, 1: 4 clocks per bit; None for an ideal clock).
    """

    requested_baud: float
    actual_baud: float
    brg: int | None
    brgh: int | None

    @property
    def error(self) -> float:
        """Relative baud error, ``actual / requested - 1`` [-]."""
        return self.actual_baud / self.requested_baud - 1.0


#: Clocks per bit of each BRGH setting (dsPIC33F FRM Section 17, Equations 17-1 and 17-2).
CLOCKS_PER_BIT = {0: 16, 1: 4}


def brg_baud(fcy_hz: float, brg: int, brgh: int) -> float:
    """The baud a UxBRG/BRGH setting produces: ``Fcy / (k * (UxBRG + 1))``, k = 16 or 4.

    Parameters
    ----------
    fcy_hz : float
        Instruction clock feeding the generator [Hz], > 0 (the paper's rig: :data:`FCY_PAPER_HZ`).
    brg : int
        UxBRG register value, 0 to :data:`BRG_MAX` [-].
    brgh : {0, 1}
        BRGH bit: 0 for 16 clocks per bit, 1 for 4 (dsPIC33F FRM Section 17, Equations 17-1 and 17-2).

    Returns
    -------
    float
        Baud on the wire [baud].

    Examples
    --------
    >>> round(brg_baud(36.8e6, 35, 1), 1)
    255555.6
    """
    return fcy_hz / (CLOCKS_PER_BIT[brgh] * (brg + 1))


def _brg_candidate(fcy_hz: float, baud: float, brgh: int) -> tuple[int, float]:
    """The UxBRG value of one BRGH setting whose baud is closest to ``baud``, and that baud.

    The real-valued divisor ``Fcy / (k * baud) - 1`` lies between two integers; both are
    tried and the one with the smaller baud error wins. Rounding the divisor instead is
    not the same thing: the baud is proportional to ``1 / (UxBRG + 1)``, so at a divisor
    of exactly n + 0.5 the larger register value is the closer baud (and Python's
    round-half-to-even may pick either). At an exact tie of the errors the larger
    register value (the lower baud) wins, so the choice never depends on float noise in
    the requested baud's last bit.
    """
    x = fcy_hz / (CLOCKS_PER_BIT[brgh] * baud) - 1.0
    lo = min(max(math.floor(x), 0), BRG_MAX)
    best = None
    for brg in (lo, min(lo + 1, BRG_MAX)):
        actual = brg_baud(fcy_hz, brg, brgh)
        err = abs(actual - baud)
        if best is None or err <= best[2]:
            best = (brg, actual, err)
    return best[0], best[1]


def baud_setting(baud: float, fcy_hz: float = FCY_PAPER_HZ, mode: str = "best") -> BaudSetting:
    """Quantise a requested baud through the dsPIC baud-rate generator.

    Parameters
    ----------
    baud : float
        Requested baud [bit/s], > 0.
    fcy_hz : float
        Instruction clock feeding the generator [Hz]; default the paper's 36.8 MHz.
    mode : {"best", "brgh0", "brgh1", "exact"}
        ``brgh0``/``brgh1`` force a BRGH setting, ``best`` takes the setting with the
        smallest baud error over both (what a firmware engineer would pick), ``exact`` is
        an ideal clock.

    Returns
    -------
    BaudSetting

    Notes
    -----
    "Best" is the smallest ``|actual - requested|`` over every UxBRG in 0..0xFFFF and both
    BRGH values (tested against a brute-force search). At equal error the finer divisor
    (BRGH = 1) is preferred, and within one BRGH the lower baud (see :func:`_brg_candidate`).

    Examples
    --------
    The paper's 256 kbaud from 36.8 MHz lands on 255,555.6 baud (-0.17 %):

    >>> s = baud_setting(256000)
    >>> round(s.actual_baud, 1), s.brg, s.brgh
    (255555.6, 35, 1)
    >>> round(baud_setting(230400).actual_baud)
    230000

    At 160 kbaud the divisor is exactly 56.5; UxBRG = 57 (-0.86 %) is closer than 56 (+0.88 %):

    >>> s = baud_setting(160000)
    >>> s.brg, s.brgh, round(s.error * 100, 2)
    (57, 1, -0.86)
    """
    if not baud > 0:
        raise ValueError(f"baud = {baud!r}: must be > 0")
    if mode == "exact":
        return BaudSetting(baud, float(baud), None, None)
    if mode == "brgh0":
        brg, actual = _brg_candidate(fcy_hz, baud, 0)
        return BaudSetting(baud, actual, brg, 0)
    if mode == "brgh1":
        brg, actual = _brg_candidate(fcy_hz, baud, 1)
        return BaudSetting(baud, actual, brg, 1)
    if mode == "best":
        b0, a0 = _brg_candidate(fcy_hz, baud, 0)
        b1, a1 = _brg_candidate(fcy_hz, baud, 1)
        # Ties go to BRGH = 1: finer divisor, same error.
        if abs(a0 - baud) < abs(a1 - baud):
            return BaudSetting(baud, a0, b0, 0)
        return BaudSetting(baud, a1, b1, 1)
    raise ValueError(f"mode = {mode!r}: allowed {list(BRG_MODES)}")


def _modes(mode: str) -> tuple[int, ...]:
    if mode == "best":
        return (1, 0)
    if mode in ("brgh0", "brgh1"):
        return (int(mode[-1]),)
    raise ValueError(f"mode = {mode!r}: the generator makes discrete rates only in "
                     f"{['best', 'brgh0', 'brgh1']}")


def achievable_at_or_above(baud: float, fcy_hz: float = FCY_PAPER_HZ, mode: str = "best") -> BaudSetting:
    """The lowest rate the generator can make that is at or above ``baud``.

    Parameters
    ----------
    baud : float
        Rate the link must reach [baud], > 0 (typically a minimum baud from a timing budget).
    fcy_hz : float
        Instruction clock feeding the generator [Hz]; default the paper's 36.8 MHz.
    mode : {"best", "brgh0", "brgh1", "exact"}
        Which BRGH settings may be used (``best``: either); ``exact`` is an ideal clock.

    Returns
    -------
    BaudSetting
        The setting with the lowest ``actual_baud >= baud``. Its ``requested_baud`` is
        that same actual rate (the rate to request), so that
        ``baud_setting(s.requested_baud, fcy_hz, mode)`` gives the same setting back.
        For ``mode = "exact"`` it is ``baud`` itself.

    Raises
    ------
    ValueError
        When no setting reaches ``baud`` (above ``Fcy / 4`` with BRGH = 1, ``Fcy / 16``
        with BRGH = 0), or for an unknown ``mode``.

    Examples
    --------
    >>> s = achievable_at_or_above(484_900)
    >>> round(s.actual_baud, 1), s.brg, s.brgh
    (511111.1, 17, 1)
    """
    if mode == "exact":
        return BaudSetting(baud, float(baud), None, None)
    best = None
    for brgh in _modes(mode):
        k = CLOCKS_PER_BIT[brgh]
        brg = math.floor(fcy_hz / (k * baud) - 1.0 + 1e-12)
        brg = min(brg, BRG_MAX)
        if brg < 0:
            continue
        while brg >= 0 and brg_baud(fcy_hz, brg, brgh) < baud * (1 - 1e-15):
            brg -= 1  # float guard: never below the requested rate
        if brg < 0:
            continue
        a = brg_baud(fcy_hz, brg, brgh)
        if best is None or a < best.actual_baud:
            best = BaudSetting(a, a, brg, brgh)
    if best is None:
        raise ValueError(f"baud = {baud!r}: above the fastest rate the generator makes "
                         f"({fcy_hz / min(CLOCKS_PER_BIT[b] for b in _modes(mode)):.6g} baud)")
    return best


def achievable_below(baud: float, fcy_hz: float = FCY_PAPER_HZ, mode: str = "best") -> BaudSetting | None:
    """The highest rate the generator can make strictly below ``baud``.

    Parameters
    ----------
    baud : float
        Rate to stay under [baud], > 0.
    fcy_hz : float
        Instruction clock feeding the generator [Hz]; default the paper's 36.8 MHz.
    mode : {"best", "brgh0", "brgh1"}
        Which BRGH settings may be used (``best``: either). ``exact`` raises ValueError:
        an ideal clock has no next rate below.

    Returns
    -------
    BaudSetting or None
        The setting with the highest ``actual_baud < baud`` (``requested_baud`` equal to
        it), or None when even UxBRG = 0xFFFF is at or above ``baud``.

    Examples
    --------
    >>> s = achievable_below(256000)
    >>> round(s.actual_baud, 1), s.brg, s.brgh
    (255555.6, 35, 1)
    >>> round(achievable_below(s.actual_baud).actual_baud)
    248649
    """
    if mode == "exact":
        raise ValueError("mode = 'exact': an ideal clock has no next rate below")
    best = None
    for brgh in _modes(mode):
        k = CLOCKS_PER_BIT[brgh]
        brg = max(math.ceil(fcy_hz / (k * baud) - 1.0 - 1e-12), 0)
        while brg <= BRG_MAX and brg_baud(fcy_hz, brg, brgh) >= baud:
            brg += 1
        if brg > BRG_MAX:
            continue
        a = brg_baud(fcy_hz, brg, brgh)
        if best is None or a > best.actual_baud:
            best = BaudSetting(a, a, brg, brgh)
    return best


def achievable_rates(lo_baud: float, hi_baud: float, fcy_hz: float = FCY_PAPER_HZ,
                     mode: str = "best") -> list[float]:
    """Every rate the generator can make in ``[lo_baud, hi_baud]``.

    Parameters
    ----------
    lo_baud, hi_baud : float
        Closed interval of rates [baud], ``0 < lo_baud <= hi_baud``.
    fcy_hz : float
        Instruction clock feeding the generator [Hz]; default the paper's 36.8 MHz.
    mode : {"best", "brgh0", "brgh1"}
        Which BRGH settings may be used (``best``: the union of both). ``exact`` raises
        ValueError: an ideal clock makes every rate.

    Returns
    -------
    list of float
        The distinct rates, ascending [baud].

    Examples
    --------
    >>> [round(b) for b in achievable_rates(240e3, 270e3)]
    [242105, 248649, 255556, 262857]
    """
    if mode == "exact":
        raise ValueError("mode = 'exact': an ideal clock makes every rate")
    out = set()
    for brgh in _modes(mode):
        k = CLOCKS_PER_BIT[brgh]
        first = max(math.ceil(fcy_hz / (k * hi_baud) - 1.0 - 1e-9), 0)
        last = min(math.floor(fcy_hz / (k * lo_baud) - 1.0 + 1e-9), BRG_MAX)
        for brg in range(first, last + 1):
            a = brg_baud(fcy_hz, brg, brgh)
            if lo_baud <= a <= hi_baud:
                out.add(a)
    return sorted(out)


#: Rates a PC serial port or USB-UART bridge offers by name [bit/s]: the classic
#: multiples of 9600 and 14400, the Windows ``CBR_*`` constants (128000, 256000), and the
#: "round" rates of FTDI-class bridges and RS-485 fieldbuses (250000 DMX512, 500000, 1e6...).
STANDARD_BAUDS = (9600, 14400, 19200, 38400, 57600, 115200, 128000, 230400, 250000, 256000, 460800,
                  500000, 576000, 921600, 1000000, 1152000, 1500000, 2000000, 3000000)


def byte_time_s(actual_baud: float, n_bits: int) -> float:
    """Time one character occupies the wire: ``n_bits / baud``.

    Parameters
    ----------
    actual_baud : float
        Baud on the wire [baud], > 0: the generator's actual rate (:class:`BaudSetting`),
        not the requested one.
    n_bits : int
        Bits per character including start, parity and stop bits [bit] (:func:`bits_per_byte`).

    Returns
    -------
    float
        Byte time [s].

    Examples
    --------
    >>> round(byte_time_s(255_555.6, 10) * 1e6, 3)
    39.13
    """
    return n_bits / actual_baud


def bitrate_bps(bytes_per_frame: int, n_bits: int, frames_per_s: float) -> float:
    """Bit rate a byte stream needs: bytes × bits per byte × frames per second.

    Parameters
    ----------
    bytes_per_frame : int
        Bytes sent per frame [bytes].
    n_bits : int
        Bits on the wire per byte [bit] (:func:`bits_per_byte`; 10 for the paper's 8N1).
    frames_per_s : float
        Frame rate [Hz].

    Returns
    -------
    float
        Required rate [baud]; the link is saturated when the actual baud equals it.

    Examples
    --------
    The paper's 65 bytes a sample, 10 bits a byte, 64 samples/rev at 300 rpm:

    >>> bitrate_bps(65, 10, 64 * 300 / 60)
    208000.0
    """
    return float(bytes_per_frame * n_bits * frames_per_s)
