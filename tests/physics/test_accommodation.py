"""Observer accommodation: statuses, failed channels, reduced sets, lost pulses,
and the metrics and delay-fit rules over records with non-valid stretches.

The observer is driven directly with hand-made frames (the paper's geometry, or a board
with an extra station), as the host would deliver them: a missing board is ``None`` in
``board_items``; counts are the A/D's; the hub items carry the Hall flap angle (channel
``2 (blade - 1)``) and the 1/rev toggle (channel ``2 N_b``).
"""

import math
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
from conftest import PAPER
from hypothesis import given
from hypothesis import strategies as st

import latency_model as lm
from latency_model.delay.analysis import MIN_VALID_STRETCH_REVS, valid_stretch
from latency_model.physics.accommodation import (
    SILENCE_FRAMES,
    AccommodationSpec,
    ChannelHealth,
    accommodation_spec,
    choose_solution,
)
from latency_model.physics.observer import (
    COASTING,
    HELD,
    INVALID,
    REDUCED,
    STATUS,
    VALID,
    KinematicObserver,
    ObserverSpec,
    settling_time_s,
)
from latency_model.results.delay import analyze
from latency_model.results.physics import error_peaks, status_summary
from latency_model.scenario import ScenarioError, from_dict

E_IN = 1.3
G = 386.0886
LSB = 3.0 * G / 2048  # +/-3 g over 12 bits [in/s^2]
MID, TOP = 2048, 4095
HALL_LSB = math.radians(45.0) / 2048
TIMER_HZ = 32000.0  # 100 ticks per frame at 320 frames/s
N = 64
OMEGA = 2 * math.pi * 5.0
DT = 1.0 / 320.0
#: Updates a filter restarted from rest stays INVALID: its 2 % settling time in frames
#: (8 / Omega = 0.255 s with the paper's gains, 81.5 frames).
SETTLE = math.ceil(settling_time_s(1.0, 1.0, OMEGA) / DT)


def board(stations, on_blade):
    """A board with normal-axis accelerometers only (what the observer reads)."""
    n = len(stations)
    return SimpleNamespace(normal_idx=np.arange(n), lsb=np.full(n, LSB), mid=MID, top=TOP,
                           stations=np.asarray(stations, dtype=float), on_blade=on_blade)


PAPER_BOARDS = [(0, board([1.1, 1.9], False)), (1, board([6.85, 7.75], True))]


def observer(boards=PAPER_BOARDS, ideal=True, mode="full", **acc):
    spec = ObserverSpec(blade=1, mode=mode, k1_per_rev=1.0, k2_per_rev=1.0, discretization="tustin",
                        assumed_hinge_in=E_IN, assumed_stations_in=None, ideal_adc=ideal, samples_per_rev=N,
                        timer_hz=TIMER_HZ, timer_bits=16, n_blades=3, hall_mid=2048, nominal_dt_s=DT,
                        min_rpm=30.0, accommodation=AccommodationSpec(**acc))
    return KinematicObserver(spec, boards)


class Rig:
    """Frames of a blade flapping as ``beta(t)``, with hub heave ``a(t)`` and body term ``H(t)``."""

    def __init__(self, obs, boards=PAPER_BOARDS, beta=None, a=None, H=None):
        self.obs, self.boards = obs, boards
        w = 2 * math.pi * 3.1
        self.beta = beta or (lambda t: (0.05 + 0.02 * math.sin(w * t), -0.02 * w * w * math.sin(w * t)))
        self.a = a or (lambda t: 0.0)
        self.H = H or (lambda t: 0.0)
        self.k = 0
        self.heard = []
        obs.listeners.append(lambda t, b, x, xd: self.heard.append(t))

    def values(self, t):
        b, bdd = self.beta(t)
        out = []
        for _, bs in self.boards:
            r = bs.stations
            v = self.a(t) - r * self.H(t)
            if bs.on_blade:
                v = v + (r - E_IN) * bdd + r * OMEGA ** 2 * b
            out.append(v)
        return b, out

    def frame(self, *, missing=(), toggle=None, counts=None):
        """Deliver frame k; ``missing`` board indices, ``toggle`` level (default: even revs
        high), ``counts`` {(board, channel): count} overrides."""
        k = self.k
        t = k * DT
        b, vals = self.values(t)
        hub = [MID] * 8
        hub[0] = int(round(b / HALL_LSB)) + MID
        high = (k // N) % 2 == 0 if toggle is None else toggle
        hub[6] = 4000 if high else 100
        items = []
        for (bi, _), v in zip(self.boards, vals):
            c = (np.rint(v / LSB) + MID).astype(int).tolist()
            for (bj, ch), cv in (counts or {}).items():
                if bj == bi:
                    c[ch] = cv
            items.append(None if bi in missing else c)
        rec = SimpleNamespace(frame=k, values=[np.zeros(8)] + vals)
        self.obs.on_frame(rec, hub, (k * 100) % 65536, items, t + 0.001)
        self.k += 1

    def run(self, n, **kw):
        for _ in range(n):
            self.frame(**kw)

    def truth(self, k):
        return self.beta(k * DT)[0]


def status(obs):
    return obs.rec["status"].copy()  # a copy: the views are valid until the next update


# -- statuses -------------------------------------------------------------------------------
def test_all_data_present_is_valid_and_heard():
    obs = observer()
    rig = Rig(obs)
    rig.run(400)
    assert obs.rec["status"].dtype == np.int8
    assert (status(obs) == VALID).all() and obs.events == []
    assert len(rig.heard) == 400
    assert STATUS == ("valid", "held", "coasting", "reduced", "invalid")
    # The reconstruction is exact with perfect sensors once Ω is measured from two toggles.
    late = obs.rec["frame"] >= 2 * N + 1
    truth = np.array([rig.truth(k) for k in obs.rec["frame"][late]])
    np.testing.assert_allclose(obs.rec["beta_recon_rad"][late], truth, rtol=1e-12)


def test_a_missing_board_is_held_then_coasts_then_is_invalid_then_recovers():
    obs = observer(reduced_sensors=False, hold_frames=2, coast_frames=16, fail_after_frames=3)
    rig = Rig(obs)
    rig.run(200)
    last = obs.rec["beta_hat_rad"][-1], obs.rec["beta_dot_hat_rad_s"][-1]
    rig.run(100, missing={1})
    rig.run(150)
    s = status(obs)
    assert (s[:200] == VALID).all()
    assert (s[200:202] == HELD).all()
    assert (s[202:218] == COASTING).all()
    assert (s[218:302] == INVALID).all()  # failed from frame 202; recovered after 3 good frames
    # Restarted from rest at frame 302: INVALID (with values) for the filter's settling time.
    assert (s[302:302 + SETTLE] == INVALID).all() and (s[302 + SETTLE:] == VALID).all()
    assert np.isfinite(obs.rec["beta_hat_rad"][302:302 + SETTLE]).all()
    # HELD repeats the last estimate exactly; COASTING moves; INVALID has no value.
    np.testing.assert_array_equal(obs.rec["beta_hat_rad"][200:202], last[0])
    np.testing.assert_array_equal(obs.rec["beta_dot_hat_rad_s"][200:202], last[1])
    assert np.all(np.diff(obs.rec["beta_hat_rad"][201:218]) != 0)
    assert np.isnan(obs.rec["beta_hat_rad"][218:302]).all()
    # Listeners hear every estimate but the INVALID ones.
    assert len(rig.heard) == int((s != INVALID).sum())
    ev = [(f, ch, what, why) for _, f, ch, what, why in obs.events]
    assert ev == [(202, "1:0", "failed", "missing"), (202, "1:1", "failed", "missing"),
                  (302, "1:0", "recovered", "missing"), (302, "1:1", "recovered", "missing")]


def test_coasting_propagates_the_filter_with_its_last_inputs():
    """With constant inputs the filter's fixed point is the input: coasting from a
    converged state stays there (the last inputs are the converged ones)."""
    obs = observer(reduced_sensors=False, hold_frames=0, coast_frames=5)
    rig = Rig(obs, beta=lambda t: (0.04, 0.0))
    rig.run(2000)
    rig.run(5, missing={1})
    s = status(obs)
    assert (s[-5:] == COASTING).all()
    np.testing.assert_allclose(obs.rec["beta_hat_rad"][-5:], 0.04, rtol=1e-9)


def test_a_silent_outboard_board_falls_back_to_the_hall_flap_angle():
    """The inboard board alone cannot determine β: after the hold, the hub's Hall flap
    channel is the position input (REDUCED); with a steady β it converges to it, to the
    Hall channel's quantisation."""
    obs = observer(hold_frames=2, fail_after_frames=3)
    rig = Rig(obs, beta=lambda t: (0.04, 0.0))
    rig.run(200)
    rig.run(1000, missing={1})
    s = status(obs)
    assert (s[200:202] == HELD).all() and (s[202:] == REDUCED).all()
    assert obs.solution.kind == "hall"
    hall_beta = (round(0.04 / HALL_LSB)) * HALL_LSB
    assert obs.rec["beta_hat_rad"][-1] == pytest.approx(hall_beta, abs=1e-9)
    assert abs(hall_beta - 0.04) <= HALL_LSB / 2


def test_hall_fallback_has_the_documented_response_at_one_per_rev():
    """Zero acceleration input: β̂/β = (K1 s + K2 Ω)/(s² + K1 s + K2 Ω), at 1/rev with the
    paper's gains 1 - j: gain √2, phase -45 deg."""
    amp = 0.01
    obs = observer(hold_frames=0, fail_after_frames=1)
    rig = Rig(obs, beta=lambda t: (amp * math.cos(OMEGA * t), -amp * OMEGA ** 2 * math.cos(OMEGA * t)))
    rig.run(40 * N, missing={1})
    tail = slice(-8 * N, None)
    t = obs.rec["t_host_s"][tail]
    y = obs.rec["beta_hat_rad"][tail]
    # The Hall angle is sampled at the frame's instant: fit y = A cos + B sin over whole revs.
    X = np.column_stack([np.cos(OMEGA * t), np.sin(OMEGA * t)])
    A, B = np.linalg.lstsq(X, y, rcond=None)[0]
    gain, phase = math.hypot(A, B) / amp, math.degrees(math.atan2(-B, A))
    assert gain == pytest.approx(math.sqrt(2), rel=0.02)  # Tustin at 64 samples/rev: ~0.1 %
    assert phase == pytest.approx(-45.0, abs=1.0)


def test_failed_shaft_board_leaves_the_exact_no_coriolis_form():
    """Inboard board gone: the blade rows alone (paper's no-Coriolis form) give β exactly
    when there is no hub or body-rate term."""
    obs = observer()
    rig = Rig(obs)
    rig.run(2 * N + 4)
    rig.run(200, missing={0})
    s = status(obs)
    assert (s[-197:] == REDUCED).all() and obs.solution.kind == "blade_only"
    f = obs.rec["frame"][-197:]
    np.testing.assert_allclose(obs.rec["beta_recon_rad"][-197:], [rig.truth(k) for k in f], rtol=1e-12)


def test_the_remaining_accelerometers_still_give_beta_exactly_when_rank_allows():
    """A blade board with three stations: one channel at a rail leaves four rows of rank 4;
    least squares on them is exact even with hub heave and a body-rate term."""
    boards = [(0, board([1.1, 1.9], False)), (1, board([5.0, 6.85, 7.75], True))]
    obs = observer(boards)
    rig = Rig(obs, boards, a=lambda t: 30.0 * math.sin(7.0 * t), H=lambda t: 12.0 * math.cos(11.0 * t))
    rig.run(2 * N + 4)
    rig.run(300, counts={(1, 2): 0})
    s = status(obs)
    assert obs.solution.kind == "subset" and obs.solution.channels == (0, 1, 2, 3)
    assert (s[-298:] == REDUCED).all()
    f = obs.rec["frame"][-298:]
    np.testing.assert_allclose(obs.rec["beta_recon_rad"][-298:], [rig.truth(k) for k in f], rtol=1e-11)
    assert ("1:2", "failed", "rail") in [e[2:] for e in obs.events]


def test_a_stuck_channel_is_declared_after_stuck_frames_while_its_references_move():
    obs = observer(stuck_frames=32)
    rig = Rig(obs)
    rig.run(100)
    frozen = int(np.rint(rig.values(100 * DT)[1][1][1] / LSB) + MID)
    rig.run(200, counts={(1, 1): frozen})
    ev = [e for e in obs.events if e[2] == "1:1"]
    # The count has been identical since frame 100 (it changed there): stuck at frame 131.
    assert ev[0][1:] == (131, "1:1", "failed", "stuck")
    s = status(obs)
    assert (s[:131] == VALID).all() and (s[131:] == REDUCED).all()
    assert obs.solution.kind == "hall"


def test_a_quiet_channel_is_not_stuck():
    """A shaft board in a steady hover reads mid-scale for ever: its references (the other
    shaft channel) do not move, so it is never declared stuck, and neither is a blade
    board in a hover without flapping."""
    obs = observer()
    Rig(obs).run(1000)  # blade moves, shaft constant
    assert obs.events == [] and (status(obs) == VALID).all()
    obs = observer()
    Rig(obs, beta=lambda t: (0.04, 0.0)).run(1000)  # nothing moves
    assert obs.events == [] and (status(obs) == VALID).all()


def test_a_reference_on_a_count_boundary_or_noisy_is_not_motion():
    """What the stuck test takes for a reference's motion (physics/accommodation.py): a span of
    REFERENCE_SPAN_COUNTS counts that turns back at most REFERENCE_REVERSAL_FRACTION of its
    changes. A quiet signal toggling across one boundary and white noise are not motion; a
    smooth 1/rev flap of a few counts is."""
    from latency_model.physics.accommodation import REFERENCE_SPAN_COUNTS, _moved

    assert REFERENCE_SPAN_COUNTS == 4
    assert not _moved([2744, 2745, 2745, 2744, 2745, 2744] * 6)            # a boundary, span 1
    k = np.arange(32)
    smooth = np.rint(2048 + 2.0 * np.sin(2 * np.pi * k / 64 - np.pi / 2)).astype(int).tolist()  # half a rev, span 4
    assert _moved(smooth) and _moved(smooth[:10] + [None] + smooth[11:])
    assert not _moved([2048, 2049, 2050, 2050])                           # span 2
    noise = np.rint(2048 + 5.0 * np.random.default_rng(1).standard_normal(32)).astype(int).tolist()
    assert max(noise) - min(noise) >= 16 and not _moved(noise)             # wide, but noise
    assert _moved(np.arange(2048, 2080).tolist(), 16) and not _moved(np.arange(2048, 2060).tolist(), 16)
    assert not _moved([None] * 32)


def test_a_quiet_channel_next_to_a_reference_dithering_on_a_boundary_is_not_stuck():
    """A settled blade after an excitation (the false alarm 1.1 s after a chirp ended): the
    7.75 in channel constant, the 6.85 in one toggling between two counts for ever, the Hall
    flap channel drifting by under 16 counts: never stuck; the same channel with the 6.85 in
    one moving four counts smoothly is declared stuck after stuck_frames."""
    tops = [4095] * 5
    refs = [[1], [0], [0, 1, 3, 4], [0, 1, 2, 4], []]
    h = ChannelHealth(tops, refs, fail_after_frames=3, stuck_frames=32,
                      ref_spans=[4, 4, 4, 4, 16])
    for k in range(400):
        bad, ev = h.update(k, [2048, 2048, 2744 + (k // 7) % 2, 2836, 2200 + (k // 40) % 10])
        assert bad == 0 and ev == ()
    h = ChannelHealth(tops, refs, fail_after_frames=3, stuck_frames=32, ref_spans=[4, 4, 4, 4, 16])
    got = []
    for k in range(100):
        moving = 2744 + int(round(4 * math.sin(2 * math.pi * k / 64)))
        got += [(k, e) for e in h.update(k, [2048, 2048, moving, 2836, 2200])[1]]
    assert got == [(31, (3, "failed", "stuck"))]


class _NoRuns(list):
    """A ``ChannelHealth.same`` that always reads 0: every reference window is read by ``_moved``."""

    def __getitem__(self, i):
        return 0


#: One channel's counts: runs of a constant count (quiet, or frozen), steps between two
#: counts (a boundary), ramps (motion) and bad samples (missing, at a rail).
_RUN = st.tuples(st.sampled_from(["const", "const", "toggle", "ramp", "ramp", "bad"]), st.integers(1, 80),
                 st.integers(0, 4095), st.sampled_from([None, 0, 4095]))


def _channel(runs) -> list:
    out = []
    for kind, n, c, bad in runs:
        for k in range(n):
            out.append(c if kind == "const" else c ^ (k // 3 & 1) if kind == "toggle"
                       else min(4094, max(1, c + 3 * k)) if kind == "ramp" else bad)
    return out


@given(st.lists(st.lists(_RUN, min_size=1, max_size=8), min_size=5, max_size=5),
       st.integers(0, 40), st.integers(1, 5), st.sampled_from([(4095,) * 5, (4095, 4095, 2047, 4095, 1023)]))
def test_the_identical_window_shortcut_gives_the_window_test_s_answers(channels, stuck, fail_after, tops):
    """ChannelHealth skips reading a reference's window when its last ``stuck_frames``
    counts are one good count (no span, so no motion), and takes a frame of good samples
    with no channel failed by a short loop (the channels sharing one rail, or each with its
    own): the declarations and bad masks are those of reading every window with the
    general loop, on sequences with quiet, frozen, toggling, moving and bad channels."""
    cols = [_channel(runs) for runs in channels]
    n = min(map(len, cols))
    tops = list(tops)  # one rail for all, or each channel's own (the short loop's two checks)
    refs = [[1], [0], [0, 1, 3, 4], [0, 1, 2, 4], []]
    kw = dict(fail_after_frames=fail_after, stuck_frames=stuck, ref_spans=[4, 4, 4, 4, 16])
    fast, slow = ChannelHealth(tops, refs, **kw), ChannelHealth(tops, refs, **kw)
    slow.same = _NoRuns(slow.same)
    slow.clean_path = False
    for k in range(n):
        counts = [c[k] for c in cols]
        assert fast.update(k, counts) == slow.update(k, counts)
    assert fast.failed == slow.failed


def test_a_reference_that_stopped_moving_inside_the_window_still_counts():
    """The shaft channel 0 changes every frame, then is identical from frame 50; its
    reference, channel 1, ramps 3 counts a frame until frame 52, then holds: at frame 81
    (32 identical frames) the window of channel 1 still holds the ramp's last steps
    (frames 50-52, span 6): stuck."""
    h = ChannelHealth([4095] * 5, [[1], [0], [0, 1, 3, 4], [0, 1, 2, 4], []], fail_after_frames=3,
                      stuck_frames=32, ref_spans=[4, 4, 4, 4, 16])
    got, bad = [], []
    for k in range(120):
        counts = [2000 + k % 2 if k < 50 else 2100, 1000 + 3 * min(k, 52), 2500 + k % 7, 2600 + k % 5, 2200 + k % 9]
        mask, ev = h.update(k, counts)
        got += [(k, e) for e in ev]
        bad.append(mask)
    assert got == [(81, (0, "failed", "stuck"))]
    assert bad == [0] * 81 + [1] * 39  # the failed channel's samples are bad from then on


def test_reduced_sensors_false_holds_and_invalidates_instead():
    obs = observer(reduced_sensors=False, hold_frames=1, coast_frames=1)
    rig = Rig(obs)
    rig.run(100)
    rig.run(10, missing={0})
    assert status(obs)[100:].tolist() == [HELD, COASTING] + [INVALID] * 8


def test_a_partial_first_frame_has_nothing_to_hold():
    obs = observer()
    rig = Rig(obs)
    rig.run(2, missing={1})
    rig.run(3)
    assert status(obs).tolist() == [INVALID, INVALID, VALID, VALID, VALID]


# -- lost 1/rev pulses ------------------------------------------------------------------------
def test_lost_pulses_make_the_estimate_invalid_within_the_stated_bound_and_it_restarts():
    revs = 1.5
    obs = observer(lost_pulse_revs=revs)
    rig = Rig(obs)
    rig.run(10 * N)
    rig.run(400, toggle=True)  # the last edge at frame 10 N (rev 10 is high), then none: lost pulses
    s = status(obs)
    t = obs.rec["t_host_s"].copy()
    last_edge = t[10 * N]
    first_bad = int(np.argmax(s == INVALID))
    assert (s[:first_bad] == VALID).all() and (s[first_bad:] == INVALID).all()
    # The bound: lost_pulse_revs measured periods after the last edge, plus at most one frame.
    assert revs * N * DT < t[first_bad] - last_edge <= revs * N * DT + DT + 1e-12
    assert first_bad == 10 * N + int(revs * N) + 1
    # Toggles again: Ω is measured from two fresh toggles, then the filter starts from rest.
    start = rig.k
    for _ in range(3 * N):
        rig.frame(toggle=((rig.k - start) // N) % 2 == 1)
    s = status(obs)
    back = int(np.argmax(s[start:] == VALID)) + start
    # Toggles at start (high to low) and start + N: Ω from the second fresh one, then the
    # filter restarted from rest settles for SETTLE frames.
    assert back == start + N + SETTLE
    assert (s[start:back] == INVALID).all() and (s[back:] == VALID).all()
    assert obs.rec["omega_meas_rad_s"][back] == pytest.approx(OMEGA, rel=1e-12)
    what = [(e[2], e[3]) for e in obs.events]
    assert what == [("rev", "lost"), ("rev", "measured")]


def test_before_two_toggles_omega_is_assumed_and_flagged():
    obs = observer()
    rig = Rig(obs)
    rig.run(N + 5)
    assert obs.assumed_updates > 0 and (status(obs) == VALID).all()
    assert obs.omega_known_from_s is None  # one toggle so far (frame 64)


# -- channel health, pure -----------------------------------------------------------------------
@given(fail_after=st.integers(1, 6), gap=st.integers(0, 12), back=st.integers(0, 12))
def test_missing_channel_is_declared_after_fail_after_frames_and_recovers_after_as_many(fail_after, gap, back):
    h = ChannelHealth([TOP, TOP], [[1], [0]], fail_after_frames=fail_after, stuck_frames=1000)
    k = 0
    seq = [(c, c + 1) for c in range(100, 110)] + [(None, 5)] * gap + [(200 + i, 300 + i) for i in range(back)]
    events = []
    for counts in seq:
        _, ev = h.update(k, counts)
        events += [(k, *e) for e in ev]
        k += 1
    expect = []
    if gap >= fail_after:
        expect.append((10 + fail_after - 1, 0, "failed", "missing"))
        if back >= fail_after:
            expect.append((10 + gap + fail_after - 1, 0, "recovered", "missing"))
    assert events == expect


def test_rails_are_bad_samples():
    h = ChannelHealth([TOP], [[]], fail_after_frames=2, stuck_frames=1000)
    assert h.update(0, [TOP])[0] == 1 and h.failed == [None]
    assert h.update(1, [0]) == (1, [(0, "failed", "rail")])
    assert h.update(2, [5])[0] == 1  # still failed: one good sample of two
    assert h.update(3, [6]) == (0, [(0, "recovered", "rail")])


def test_choose_solution_order_of_preference():
    r, ob = [1.1, 1.9, 6.85, 7.75], [False, False, True, True]
    assert choose_solution(r, ob, E_IN, "full", frozenset()).kind == "nominal"
    assert choose_solution(r, ob, E_IN, "full", frozenset({0})).kind == "blade_only"
    assert choose_solution(r, ob, E_IN, "full", frozenset({3})).kind == "hall"
    assert choose_solution(r, ob, E_IN, "full", frozenset({3}), hall_ok=False).kind is None
    assert choose_solution(r, ob, E_IN, "full", frozenset({0}), reduced_sensors=False).kind is None
    # no_coriolis: the shaft channels are not in the set, so their failure changes nothing.
    assert choose_solution(r, ob, E_IN, "no_coriolis", frozenset({0})).kind == "nominal"


# -- scenario keys ------------------------------------------------------------------------------
def test_scenario_keys_validate_and_build_the_spec():
    scn = from_dict({"observer": {"hold_frames": 5, "coast_frames": 0, "reduced_sensors": False,
                                  "fail_after_frames": 1, "stuck_frames": 8, "lost_pulse_revs": 2.0},
                     "sensors": {"hall_range_deg": 90.0}})
    a = accommodation_spec(scn)
    assert (a.hold_frames, a.coast_frames, a.reduced_sensors, a.fail_after_frames, a.stuck_frames,
            a.lost_pulse_revs) == (5, 0, False, 1, 8, 2.0)
    assert a.hall_lsb_rad == pytest.approx(math.radians(90.0) / 2048)
    assert accommodation_spec(from_dict({})) == AccommodationSpec()
    for bad in ({"hold_frames": -1}, {"fail_after_frames": 0}, {"lost_pulse_revs": 1.0},
                {"stuck_frames": True}, {"coast_frames": 1.5}):
        with pytest.raises(ScenarioError, match=next(iter(bad))):
            from_dict({"observer": bad})


# -- summary, metrics and the delay-fit rule ------------------------------------------------------
def test_status_summary_counts_and_seconds():
    s = status_summary([0, 0, 1, 4, 3], [0.0, 1.0, 2.0, 2.5, 4.0], 5.0)
    assert s["counts"] == {"valid": 2, "held": 1, "coasting": 0, "reduced": 1, "invalid": 1}
    assert s["seconds"] == {"valid": 2.0, "held": 0.5, "coasting": 0.0, "reduced": 1.0, "invalid": 1.5}


def test_error_peaks_of_flagged_and_unflagged_estimates():
    tr = pd.DataFrame({"estimate_s": [0.0, 1.0, 2.0, 3.0, 4.0], "status": np.array([0, 1, 3, 0, 4], np.int8),
                       "beta_hat_rad": [0.1, 0.5, 0.2, 0.3, np.nan], "beta_true_rad": [0.1, 0.1, 0.1, 0.1, 0.1]})
    p = error_peaks(tr)
    assert p["unflagged"] == {"peak_error_rad": pytest.approx(0.2), "n": 2}
    assert p["flagged"] == {"peak_error_rad": pytest.approx(0.4), "n": 2}
    assert p["invalid"] == 1
    assert error_peaks(tr, 1.5, 2.5)["unflagged"] == {"peak_error_rad": None, "n": 0}


def test_valid_stretch_rule():
    te = np.arange(10.0)
    m, why = valid_stretch(np.zeros(10, np.int8), te, min_s=100.0)
    assert m.all() and why is None  # all valid: the whole record, whatever its length
    stat = np.array([0, 0, 0, 1, 1, 0, 0, 0, 0, 4])
    m, why = valid_stretch(stat, te, min_s=3.0)
    assert why is None and np.nonzero(m)[0].tolist() == [5, 6, 7, 8]
    m, why = valid_stretch(stat, te, min_s=3.5)
    assert not m.any()
    assert why == ("the longest stretch of valid estimates spans 3 s (5 to 8 s), shorter than the 3.5 s a delay "
                   "fit needs; not valid: held 3 to 4 s, invalid 9 to 9 s")


@pytest.fixture(scope="module")
def paper_run():
    return lm.run(PAPER, duration_s=8.0)


def test_a_default_run_is_all_valid(paper_run):
    tr, s = paper_run.traces, paper_run.summary
    assert tr["status"].dtype == np.int8 and (tr["status"] == VALID).all()
    assert s["estimate_status"]["counts"]["valid"] == len(tr)
    assert s["estimate_status"]["events"] == [] and s["estimate_status"]["events_left_off"] == 0
    assert s["estimate"]["excluded_updates"] == {"held": 0, "coasting": 0, "reduced": 0, "invalid": 0,
                                                 "stale_omega": 0}
    assert s["estimate_status"]["seconds"]["valid"] == pytest.approx(8.0 - tr["estimate_s"].iloc[0])


def _with_invalid(result, t0, t1):
    """The run's result with the estimates available in [t0, t1) marked INVALID (NaN)."""
    tr = result.traces.copy()
    m = (tr["estimate_s"] >= t0) & (tr["estimate_s"] < t1)
    tr.loc[m, "status"] = np.int8(INVALID)
    tr.loc[m, ["beta_hat_rad", "beta_dot_hat_rad_s"]] = np.nan
    from latency_model.records import ColumnTable

    table = ColumnTable({c: tr[c].to_numpy() for c in tr.columns})
    return SimpleNamespace(model=result.model, trace_table=table, summary=result.summary,
                           frame_table=result.frame_table)


def test_a_delay_fit_uses_the_longest_valid_stretch(paper_run):
    base = analyze(paper_run)
    rep = analyze(_with_invalid(paper_run, 0.0, 3.0))
    lo, hi = rep.window_s
    assert lo > 3.0 and hi == pytest.approx(base.window_s[1], abs=1e-3)  # the grid starts elsewhere
    # The same system: the fitted delay agrees with the whole record's to its uncertainty.
    tau, tau0 = rep.equivalent_delay_s["frequency_domain"], base.equivalent_delay_s["frequency_domain"]
    assert abs(tau - tau0) < 3 * max(rep.equivalent_delay_s["sigma"], base.equivalent_delay_s["sigma"]) + 2e-4


def test_a_delay_fit_is_refused_when_no_valid_stretch_is_long_enough(paper_run):
    rev_s = 0.2
    assert MIN_VALID_STRETCH_REVS * rev_s == pytest.approx(2.0)
    with pytest.raises(ValueError, match=r"the longest stretch of valid estimates spans .* shorter than the 2 s "
                                         r"a delay fit needs; not valid: invalid 1\.[0-9]+ to 7 s"):
        analyze(_with_invalid(paper_run, 1.0, 7.0))


def test_a_stopped_rotor_is_flagged_within_the_bound_in_the_model():
    """300 rpm to rest in 20 ms at 2 s (the last 1/rev edge at 2.0 s): the hub's clock
    sends one more rev of frames and waits; the host's watchdog flags the silence within
    SILENCE_FRAMES frame periods (HELD, COASTING, then INVALID by the frame counts), the
    lost pulse is declared ``lost_pulse_revs`` revs after the edge (plus a frame and the
    transport), nothing VALID after, and the VALID estimates stay near the truth (a rule
    without the lost-pulse bound would publish errors of 1.45 rad as VALID)."""
    r = lm.run(PAPER, duration_s=3.0,
               overrides={"rotor.rpm_profile": [[0.0, 300.0], [2.0, 300.0], [2.02, 0.0], [3.0, 0.0]]})
    tr = r.traces
    s, te = tr["status"].to_numpy(), tr["estimate_s"].to_numpy()
    flagged = int(np.argmax(s != VALID))
    assert 0 < te[flagged] - te[flagged - 1] <= SILENCE_FRAMES * r.model.scenario.nominal_frame_period_s
    first = int(np.argmax(s == INVALID))
    acc = AccommodationSpec()
    assert s[flagged:first].tolist() == [HELD] * acc.hold_frames + [COASTING] * acc.coast_frames
    assert (s[first:] == INVALID).all() and not (s[:first] == INVALID).any()
    err = np.abs(tr["beta_hat_rad"] - tr["beta_true_rad"]).to_numpy()
    assert np.nanmax(err[s == VALID]) < 0.12
    ev = r.summary["estimate_status"]["events"]
    silent = [e for e in ev if e["event"] == "silent"]
    assert len(silent) == 1 and silent[0]["channel"] == "slipring" and silent[0]["t_s"] == pytest.approx(te[flagged])
    lost = [e for e in ev if e["event"] == "lost"]
    assert len(lost) == 1 and lost[0]["channel"] == "rev" and 0.3 < lost[0]["t_s"] - 2.0 <= 0.3 + 2 / 320 + 0.005
    c = r.summary["estimate_status"]["counts"]
    assert sum(c.values()) == len(tr) and c["invalid"] == len(tr) - first
    # The metrics leave out the updates made with the Ω the host later found stale
    # (after the last toggle, before the declaration): what remains tracks the truth.
    (t0, t1), = r.model.observer.stale_omega_s
    th = tr["t_host_s"].to_numpy()
    n_stale = int(((th > t0) & (th < t1) & (s == VALID)).sum())
    assert r.summary["estimate"]["excluded_updates"]["stale_omega"] == n_stale > 0
    assert r.summary["estimate"]["r2"] > 0.99


def test_the_scenario_keys_reach_the_observer():
    """The scenario's ``[observer]`` accommodation keys and the Hall scale of ``[sensors]``
    reach the built observer's spec and its parts."""
    r = lm.run(PAPER, duration_s=0.05, overrides={"observer.hold_frames": 7, "observer.lost_pulse_revs": 3.0,
                                                  "sensors.hall_range_deg": 90.0})
    obs = r.model.observer
    a = obs.accommodation.spec
    assert obs.spec.accommodation is a
    assert (a.hold_frames, a.lost_pulse_revs) == (7, 3.0)
    assert a.hall_lsb_rad == pytest.approx(math.radians(90.0) / 2048)
    assert obs.speed.lost_pulse_revs == 3.0 and obs.accommodation.no_data_frames == 7 + a.coast_frames
    assert obs.reconstruction.hall_lsb_rad == a.hall_lsb_rad


@pytest.fixture(scope="module")
def silent_outboard(request):
    """The paper's rig whose outboard packets stop reaching the observer at 4 s, delivered
    as the host delivers a partial frame (``None`` for the missing board)."""
    from latency_model import runner

    orig = runner.Model._on_frame_callback

    def partial(self):
        f = orig(self)

        def on_frame(rec, hub_items, hub_timer, board_items, t_s):
            if t_s >= 4.0:
                board_items = [board_items[0], None]
            f(rec, hub_items, hub_timer, board_items, t_s)
        return on_frame

    mp = pytest.MonkeyPatch()
    mp.setattr(runner.Model, "_on_frame_callback", partial)
    try:
        yield lm.run(PAPER, duration_s=7.0)
    finally:
        mp.undo()


def test_a_silent_outboard_board_is_held_then_reduced_through_the_whole_run(silent_outboard):
    r = silent_outboard
    tr, s = r.traces, r.summary
    st, te = tr["status"].to_numpy(), tr["estimate_s"].to_numpy()
    k = int(np.argmax(te >= 4.0))
    assert (st[:k] == VALID).all()
    assert st[k:].tolist() == [HELD, HELD] + [REDUCED] * (len(st) - k - 2)
    c = s["estimate_status"]["counts"]
    assert (c["valid"], c["held"], c["reduced"]) == (k, 2, len(st) - k - 2)
    assert s["estimate"]["excluded_updates"]["reduced"] == len(st) - k - 2
    assert any("flagged" in w for w in s["warnings"])
    # Detected at the third missing frame: both outboard normal axes, named and timed.
    ev = s["estimate_status"]["events"]
    assert [(e["channel"], e["event"], e["reason"]) for e in ev] == [("1:2", "failed", "missing"),
                                                                     ("1:5", "failed", "missing")]
    assert ev[0]["t_s"] == te[k + 2] and ev[0]["frame"] == tr["frame"].iloc[k + 2]
    # The delay is fitted over the VALID stretch (0 to 4 s) only.
    assert r.delay is not None and r.delay.window_s[1] < 4.0
    # Errors while flagged and not flagged, for the fault table.
    p = error_peaks(tr)
    assert p["flagged"]["n"] == len(st) - k and p["unflagged"]["n"] == k
    late = error_peaks(tr, 1.0)  # after the start-up transient
    # The Hall fallback (chirp up to 10 Hz, its 1/rev gain and lag) stays within 0.03 rad;
    # the nominal estimate after its transient within 0.01 rad.
    assert 0 < late["unflagged"]["peak_error_rad"] < 0.01 < late["flagged"]["peak_error_rad"] < 0.03


def reference_statuses(missing, hold, coast, fail_after):
    """The hold/coast/invalid rule, written out as a specification (reduced_sensors off,
    the missing board in the set in use)."""
    out, failed, bad_run, good_run, gap, have_last = [], False, 0, 0, 0, False
    ran, settle_until, settling = False, -1, []
    for k, m in enumerate(missing):
        if m:
            bad_run, good_run = bad_run + 1, 0
            failed = failed or bad_run >= fail_after
        else:
            bad_run = 0
            if failed:
                good_run += 1
                if good_run >= fail_after:
                    failed, good_run = False, 0
        if not m and not failed:
            if gap > hold + coast and ran:
                settle_until = k + SETTLE  # restarted from rest: settles, INVALID with values
            gap, ran = 0, True
            if k < settle_until:
                out.append(INVALID)
                settling.append(k)
                have_last = False
            else:
                out.append(VALID)
                have_last = True
            continue
        gap += 1
        if not have_last or gap > hold + coast:
            out.append(INVALID)
            have_last = False
        else:
            out.append(HELD if gap <= hold else COASTING)
    return out, settling


@given(runs=st.lists(st.tuples(st.booleans(), st.integers(1, 12)), min_size=1, max_size=14),
       hold=st.integers(0, 4), coast=st.integers(0, 6), fail_after=st.integers(1, 5))
def test_statuses_follow_the_hold_coast_invalid_rule(runs, hold, coast, fail_after):
    missing = [m for m, n in runs for _ in range(n)]
    obs = observer(reduced_sensors=False, hold_frames=hold, coast_frames=coast, fail_after_frames=fail_after)
    rig = Rig(obs)
    for m in missing:
        rig.frame(missing={1} if m else ())
    s = status(obs)
    ref, settling = reference_statuses(missing, hold, coast, fail_after)
    assert s.tolist() == ref
    assert len(rig.heard) == int((s != INVALID).sum())
    no_value = (s == INVALID)
    no_value[settling] = False
    assert np.isnan(obs.rec["beta_hat_rad"][no_value]).all()
    assert np.isfinite(obs.rec["beta_hat_rad"][s != INVALID]).all()
    assert np.isfinite(obs.rec["beta_hat_rad"][settling]).all()


def test_a_held_frame_does_not_lose_the_filter_an_interval():
    """After a frame held for a missing packet, the next update steps the filter over both
    intervals (the held one and its own): the estimate stays with the uninterrupted one.
    Stepping over one interval only would leave the filter a frame behind the host."""
    ref = observer(reduced_sensors=False, hold_frames=2)
    Rig(ref).run(400)
    obs = observer(reduced_sensors=False, hold_frames=2)
    rig = Rig(obs)
    rig.run(200)
    rig.run(1, missing={1})
    rig.run(199)
    s = status(obs)
    assert s[200] == HELD and (s[201:] == VALID).all()
    b_ref, b = ref.rec["beta_hat_rad"][205:], obs.rec["beta_hat_rad"][205:]
    amp = np.abs(b_ref).max()
    # Within 1e-4 of the flap amplitude five frames on (measured 1.9e-5: the held frame's
    # input is missing, its interval is not), and converging; stepping over one interval
    # only leaves 1.1e-2 here.
    assert np.abs(b - b_ref).max() <= 1e-4 * amp
    assert np.abs(b - b_ref)[-50:].max() <= 1e-6 * amp


def _moved_by_definition(window, min_span):
    """The motion test as its docstring states it, sample by sample (no shortcut)."""
    from latency_model.physics.accommodation import REFERENCE_REVERSAL_FRACTION

    good = [x for x in window]
    vals = [x for x in good if x is not None]
    if not vals or max(vals) - min(vals) < min_span:
        return False
    changes = reversals = 0
    prev = None
    last = 0
    for x in good:
        if x is None:
            prev = None
            continue
        if prev is not None and x != prev:
            sign = 1 if x > prev else -1
            changes += 1
            reversals += bool(last and sign != last)
            last = sign
        prev = x
    return reversals <= REFERENCE_REVERSAL_FRACTION * changes


@given(st.lists(st.one_of(st.none(), st.integers(2040, 2060)), max_size=40), st.sampled_from([4, 16]))
def test_the_motion_test_is_its_definition(window, span):
    from collections import deque

    from latency_model.physics.accommodation import _moved

    assert _moved(deque(window, maxlen=40), span) == _moved(window, span) == _moved_by_definition(window, span)
