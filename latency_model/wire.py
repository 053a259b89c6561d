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


def _brg_candidate(fcy_hz: float, baud: float, clocks_per_bit: int) -> tuple[int, float]:
    """Nearest UxBRG value for one clocks-per-bit mode, and the baud it gives."""
    brg = round(fcy_hz / (clocks_per_bit * baud) - 1.0)
    brg = min(max(brg, 0), BRG_MAX)
    return brg, fcy_hz / (clocks_per_bit * (brg + 1))


def baud_setting(baud: float, fcy_hz: float = FCY_PAPER_HZ, mode: str = "best") -> BaudSetting:
    """Quantise a requested baud through the dsPIC baud-rate generator.

    Parameters
    ----------
    baud : float
        Requested baud [bit/s], > 0.
    fcy_hz : float
        Instruction clock feeding the generator [Hz]; default the paper's 36.8 MHz.
    mode : {"best", "brgh0", "brgh1", "exact"}
        ``brgh0``/``brgh1`` force a BRGH setting, ``best`` takes the one with the smaller
        error (what a firmware engineer would pick), ``exact`` is an ideal clock.

    Returns
    -------
    BaudSetting

    Examples
    --------
    The paper's 256 kbaud from 36.8 MHz lands on 255,555.6 baud (-0.17 %):

    >>> s = baud_setting(256000)
    >>> round(s.actual_baud, 1), s.brg, s.brgh
    (255555.6, 35, 1)
    >>> round(baud_setting(230400).actual_baud)
    230000
    """
    if not baud > 0:
        raise ValueError(f"baud = {baud!r}: must be > 0")
    if mode == "exact":
        return BaudSetting(baud, float(baud), None, None)
    if mode == "brgh0":
        brg, actual = _brg_candidate(fcy_hz, baud, 16)
        return BaudSetting(baud, actual, brg, 0)
    if mode == "brgh1":
        brg, actual = _brg_candidate(fcy_hz, baud, 4)
        return BaudSetting(baud, actual, brg, 1)
    if mode == "best":
        b0, a0 = _brg_candidate(fcy_hz, baud, 16)
        b1, a1 = _brg_candidate(fcy_hz, baud, 4)
        # Ties go to BRGH = 1: finer divisor, same error.
        if abs(a0 - baud) < abs(a1 - baud):
            return BaudSetting(baud, a0, b0, 0)
        return BaudSetting(baud, a1, b1, 1)
    raise ValueError(f"mode = {mode!r}: allowed {list(BRG_MODES)}")


def byte_time_s(actual_baud: float, n_bits: int) -> float:
    """Time one character occupies the wire [s]: ``n_bits / baud``."""
    return n_bits / actual_baud


def bitrate_bps(bytes_per_frame: int, n_bits: int, frames_per_s: float) -> float:
    """Bit rate a byte stream needs [bit/s]: bytes × bits per byte × frames per second.

    Examples
    --------
    The paper's 65 bytes a sample, 10 bits a byte, 64 samples/rev at 300 rpm:

    >>> bitrate_bps(65, 10, 64 * 300 / 60)
    208000.0
    """
    return float(bytes_per_frame * n_bits * frames_per_s)
