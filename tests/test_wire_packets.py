"""Pure layer: wire arithmetic and packet layouts, against closed forms and the paper."""

import pytest
from hypothesis import given
from hypothesis import strategies as st

from latency_model import packets as pk
from latency_model.wire import baud_setting, bitrate_bps, bits_per_byte


def test_bits_per_byte_paper_framing():
    assert bits_per_byte(8, "none", 1) == 10  # start + 8 + stop (paper)
    assert bits_per_byte(8, "odd", 2) == 12
    assert bits_per_byte(7, "even", 1) == 10
    with pytest.raises(ValueError, match="parity"):
        bits_per_byte(8, "mark", 1)


def test_dspic_baud_generator_known_values():
    # dsPIC33F FRM section 17: BRGH=1 -> Fcy / (4 (BRG + 1)); 36.8 MHz / 144 = 255,555.6
    s = baud_setting(256000, 36.8e6)
    assert s.actual_baud == pytest.approx(36.8e6 / 144)
    assert s.error == pytest.approx(-0.001736, abs=1e-6)
    assert baud_setting(230400, 36.8e6).actual_baud == pytest.approx(230000.0)
    assert baud_setting(115200, 36.8e6, "brgh0").brg == round(36.8e6 / (16 * 115200) - 1)
    assert baud_setting(123456.0, mode="exact").actual_baud == 123456.0
    with pytest.raises(ValueError, match="mode"):
        baud_setting(9600, mode="fast")


@given(st.floats(1200, 2_000_000))
def test_baud_generator_best_is_no_worse_than_either_mode(baud):
    best = abs(baud_setting(baud).error)
    assert best <= abs(baud_setting(baud, mode="brgh0").error) + 1e-15
    assert best <= abs(baud_setting(baud, mode="brgh1").error) + 1e-15


def test_paper_bitrate_is_208000_not_200800():
    # 65 bytes x 10 bits x 320 samples/s; the paper prints 200.8 kbit/s.
    assert bitrate_bps(65, 10, 64 * 300 / 60) == 208000.0


def test_paper_packet_sizes_are_derived_from_layouts():
    assert pk.hub_layout(8).n_bytes == 23
    assert pk.board_layout("inboard", 1, 6).n_bytes == 21
    assert len(pk.command(pk.OP_REQUEST, 1)) == 4
    assert pk.hub_layout(8).n_bytes + 2 * pk.board_layout("b", 1, 6).n_bytes == 65


@given(st.lists(st.integers(0, 4095), min_size=8, max_size=8), st.integers(0, 2**20))
def test_hub_packet_roundtrip(items, timer):
    lay = pk.hub_layout(8)
    raw = lay.encode(items, timer)
    assert lay.check_ok(raw)
    got, t = lay.decode(raw)
    assert got == items and t == timer % 65536


@given(st.lists(st.integers(0, 65535), min_size=6, max_size=6), st.integers(4, 16), st.integers(1, 255))
def test_any_single_byte_error_in_the_checked_span_is_detected(items, pos, flip):
    lay = pk.board_layout("b", 1, 6)
    raw = bytearray(lay.encode(items))
    pos = min(pos, 16)  # bytes 4..16 are the samples and the checkbyte
    raw[pos] ^= flip
    assert not lay.check_ok(bytes(raw))


def test_out_of_range_items_are_clipped_like_a_saturating_cast():
    lay = pk.board_layout("b", 1, 2, processed=True)
    items, _ = lay.decode(lay.encode([40000, -40000]))
    assert items == [32767, -32768]


def test_commands_parse_and_reject():
    c = pk.command(pk.OP_SAMPLE, pk.BROADCAST, 4)
    assert pk.parse_command(c) == (pk.OP_SAMPLE, 0)
    assert pk.parse_command(c[:-1] + bytes([c[-1] ^ 1])) is None
    assert pk.parse_command(pk.board_layout("b", 1, 6).encode([0] * 6)) is None


# -- the baud generator against brute force ------------------------------------------
FCY = 36.8e6


def brute_force_best(baud: float, fcy: float = FCY):
    """Smallest |actual - requested| over every UxBRG in 0..0xFFFF and both BRGH values."""
    import numpy as np

    brg = np.arange(0, 0x10000, dtype=float)
    best = None
    for brgh, k in ((1, 4), (0, 16)):
        actual = fcy / (k * (brg + 1))
        err = np.abs(actual - baud)
        i = int(np.argmin(err))
        if best is None or err[i] < best[2]:
            best = (i, brgh, float(err[i]), float(actual[i]))
    return best


@given(st.floats(300.0, 9.2e6))
def test_best_brg_setting_is_the_brute_force_best(baud):
    s = baud_setting(baud, FCY)
    brg, brgh, err, actual = brute_force_best(baud)
    assert abs(s.actual_baud - baud) <= err * (1 + 1e-12) + 1e-9


@pytest.mark.parametrize("baud", [36.8e6 / (4 * (n + 0.5 + 1)) for n in (10, 35, 55, 56, 100, 1000)]
                         + [160000.0])
def test_ties_of_the_divisor_pick_the_closer_baud(baud):
    """A divisor of exactly n + 0.5: the two candidates' errors differ, and the closer one wins."""
    s = baud_setting(baud, FCY)
    _, _, err, _ = brute_force_best(baud)
    assert abs(s.actual_baud - baud) == pytest.approx(err, rel=1e-12, abs=1e-9)


def test_160_kbaud_tie_from_the_issue():
    s = baud_setting(160000, FCY)
    assert (s.brg, s.brgh) == (57, 1)
    assert s.error == pytest.approx(-0.0086, abs=5e-5)


@given(st.floats(1000.0, 9.0e6), st.sampled_from(["best", "brgh0", "brgh1"]))
def test_achievable_neighbours_bracket_a_rate(baud, mode):
    from latency_model.wire import achievable_at_or_above, achievable_below, achievable_rates, baud_setting

    fastest = FCY / (16 if mode == "brgh0" else 4)
    if baud > fastest:
        with pytest.raises(ValueError, match="fastest"):
            achievable_at_or_above(baud, FCY, mode)
        return
    up = achievable_at_or_above(baud, FCY, mode)
    assert up.actual_baud >= baud
    # It is a real setting, and the generator gives it back when asked for it.
    assert baud_setting(up.actual_baud, FCY, mode).actual_baud == up.actual_baud
    down = achievable_below(baud, FCY, mode)
    if down is not None:
        assert down.actual_baud < baud
        # Nothing achievable lies strictly between the two.
        inside = achievable_rates(down.actual_baud * (1 + 1e-12), up.actual_baud * (1 - 1e-12), FCY, mode)
        assert inside == []
