"""The observer's parts, each alone, against known answers; then their composition.

Boards are hand-made (normal-axis accelerometers only, the paper's geometry unless said):
a shaft board at 1.1 and 1.9 in and a blade board at 6.85 and 7.75 in, hinge 1.3 in.
"""

import cmath
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from latency_model.physics.accommodation import (
    COASTING,
    HALL,
    HELD,
    INVALID,
    REDUCED,
    VALID,
    Accommodation,
    AccommodationSpec,
    Solution,
)
from latency_model.physics.complementary import (
    GAIN_PRESETS,
    ComplementaryFilter,
    filter_matrices,
    filter_poles,
    settling_time_s,
)
from latency_model.physics.observer import KinematicObserver, ObserverSpec
from latency_model.physics.observer_log import COLUMNS, GROW_ROWS, ObserverLog
from latency_model.physics.reconstruction import Reconstruction, reconstruction_matrix
from latency_model.physics.speed_estimate import RotorSpeedEstimate
from latency_model.runner import Model
from latency_model.scenario import resolve

E_IN = 1.3
LSB = 3.0 * 386.0886 / 2048  # +/-3 g over 12 bits [in/s^2]
MID, TOP = 2048, 4095
HALL_LSB = math.radians(45.0) / 2048
SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
OMEGA = 2 * math.pi * 5.0  # 300 rpm [rad/s]
N = 64
DT = 1.0 / (N * 5.0)  # 64 samples/rev at 300 rpm [s]


def board(stations, on_blade):
    n = len(stations)
    return SimpleNamespace(normal_idx=np.arange(n), lsb=np.full(n, LSB), mid=MID, top=TOP,
                           stations=np.asarray(stations, dtype=float), on_blade=on_blade)


PAPER_BOARDS = [(0, board([1.1, 1.9], False)), (1, board([6.85, 7.75], True))]


def recon(boards=PAPER_BOARDS, mode="full", ideal=True, assumed=None):
    return Reconstruction(boards, mode=mode, hinge_in=E_IN, assumed_stations_in=assumed, ideal_adc=ideal,
                          hall_mid=MID, hall_lsb_rad=HALL_LSB)


def sensor_values(boards, a, H, beta, beta_ddot, e_in=E_IN):
    """The paper's sensor matrix: ``a − r H`` on the shaft, ``+ (r − e) β̈ + r Ω² β`` on the blade."""
    out = []
    for _, bs in boards:
        r = bs.stations
        v = a - r * H
        if bs.on_blade:
            v = v + (r - e_in) * beta_ddot + r * OMEGA ** 2 * beta
        out.append(v)
    return out


def frame_inputs(boards, values):
    """(counts, values by node, board items) of one frame, as the host hands them over."""
    items = [(np.rint(v / LSB) + MID).astype(int).tolist() for v in values]
    counts = [items[bi][ch] for bi, bs in boards for ch in bs.normal_idx] + [MID]
    return counts, [np.zeros(8)] + list(values), items


# -- the complementary filter ----------------------------------------------------------------
@pytest.mark.parametrize("gains", list(GAIN_PRESETS.values()))
@pytest.mark.parametrize("omega", [OMEGA, 2 * math.pi * 7.0])
def test_the_continuous_poles_are_the_roots_of_the_characteristic_polynomial(gains, omega):
    """``s² + K1 s + K2 Ω`` with ``K = k Ω``: ``s = Ω (−k1/2 ± j √(k2 − k1²/4))``."""
    k1, k2 = gains
    p = filter_poles(k1, k2, omega)["poles"]
    root = cmath.sqrt(k2 - k1 * k1 / 4)
    expected = sorted([omega * (-k1 / 2 + 1j * root), omega * (-k1 / 2 - 1j * root)], key=lambda z: z.imag)
    np.testing.assert_allclose(p, expected, rtol=1e-7, atol=1e-9 * omega)


@pytest.mark.parametrize("gains", list(GAIN_PRESETS.values()))
@pytest.mark.parametrize("dt", [DT, 4 * DT])
def test_the_discrete_poles_are_the_continuous_ones_mapped_by_the_discretisation(gains, dt):
    """Tustin maps s to ``(1 + s Δt/2) / (1 − s Δt/2)``; the zero-order hold to ``e^{s Δt}``."""
    k1, k2 = gains
    s = np.array(filter_poles(k1, k2, OMEGA)["poles"])
    for method, z in (("tustin", (1 + s * dt / 2) / (1 - s * dt / 2)), ("zoh", np.exp(s * dt))):
        P, _ = filter_matrices(k1 * OMEGA, k2 * OMEGA, OMEGA, dt, method)
        zd = np.linalg.eigvals(np.array(P))
        np.testing.assert_allclose(sorted(zd, key=lambda v: v.imag), sorted(z, key=lambda v: v.imag),
                                   rtol=1e-6, atol=1e-9)


def test_the_paper_gains_give_half_damping_and_the_critical_ones_a_double_pole():
    paper, critical = filter_poles(1.0, 1.0, OMEGA), filter_poles(2.0, 1.0, OMEGA)
    assert paper["damping_ratio"] == pytest.approx(0.5) and paper["natural_frequency_rad_s"] == pytest.approx(OMEGA)
    assert critical["damping_ratio"] == pytest.approx(1.0)
    np.testing.assert_allclose(critical["poles"], [-OMEGA, -OMEGA], rtol=1e-6)
    # 2 % settling, 4 / min|Re p|: 8/Ω with the paper's gains, 4/Ω with the critical ones.
    assert settling_time_s(1.0, 1.0, OMEGA) == pytest.approx(8 / OMEGA)
    assert settling_time_s(2.0, 1.0, OMEGA) == pytest.approx(4 / OMEGA, rel=1e-6)
    assert settling_time_s(1.0, 1.0, 0.0) == 0.0


@pytest.mark.parametrize("method", ["tustin", "zoh"])
def test_constant_consistent_inputs_are_the_fixed_point(method):
    """From rest, β_r Ω² = c and β̈_r = 0 settle to β̂ = c / Ω², β̂̇ = 0: both discretisations
    keep the filter's unity gain at DC."""
    f = ComplementaryFilter(k1_per_rev=1.0, k2_per_rev=1.0, discretization=method)
    beta = 0.04
    for _ in range(40 * N):
        b, bd = f.step(beta * OMEGA ** 2, 0.0, OMEGA, DT)
    assert b == pytest.approx(beta, rel=1e-12) and bd == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("gains, gain, phase_deg", [((1.0, 1.0), math.sqrt(2), -45.0),
                                                     ((2.0, 1.0), math.hypot(1, 0.5), -math.degrees(math.atan(0.5)))])
def test_position_input_alone_has_the_closed_form_response_at_one_per_rev(gains, gain, phase_deg):
    """β̈_r = 0 (the Hall fallback): ``β̂/β = (K1 s + K2 Ω)/(s² + K1 s + K2 Ω)``, at s = jΩ
    ``1 − j`` with the paper's gains, ``1 − j/2`` with the critical ones."""
    f = ComplementaryFilter(k1_per_rev=gains[0], k2_per_rev=gains[1], discretization="tustin")
    t = np.arange(60 * N) * DT
    y = np.array([f.step(OMEGA ** 2 * 0.01 * math.cos(OMEGA * tk), 0.0, OMEGA, DT)[0] for tk in t])
    tail = slice(-8 * N, None)
    X = np.column_stack([np.cos(OMEGA * t[tail]), np.sin(OMEGA * t[tail])])
    A, B = np.linalg.lstsq(X, y[tail], rcond=None)[0]
    assert math.hypot(A, B) / 0.01 == pytest.approx(gain, rel=2e-3)  # Tustin at 64 samples/rev
    assert math.degrees(math.atan2(-B, A)) == pytest.approx(phase_deg, abs=0.5)


def test_a_held_interval_is_spanned_by_the_next_step():
    """hold(Δt) then step(Δt) is one step over 2 Δt from the same state (Tustin's trapezoid
    from the last input used)."""
    a = ComplementaryFilter(k1_per_rev=1.0, k2_per_rev=1.0, discretization="tustin")
    b = ComplementaryFilter(k1_per_rev=1.0, k2_per_rev=1.0, discretization="tustin")
    for f in (a, b):
        for k in range(100):
            f.step(OMEGA ** 2 * 0.01 * math.sin(0.3 * k), -0.1 * math.sin(0.3 * k), OMEGA, DT)
    a.hold(DT)
    out_a = a.step(0.5, 0.2, OMEGA, DT)
    out_b = b.step(0.5, 0.2, OMEGA, 2 * DT)
    assert out_a == out_b and (a.y1, a.y2, a.u_prev, a.held_dt) == (b.y1, b.y2, b.u_prev, 0.0)


@pytest.mark.parametrize("method", ["tustin", "zoh"])
def test_coasting_is_a_step_on_the_last_inputs(method):
    a = ComplementaryFilter(k1_per_rev=2.0, k2_per_rev=1.0, discretization=method)
    b = ComplementaryFilter(k1_per_rev=2.0, k2_per_rev=1.0, discretization=method)
    for f in (a, b):
        for k in range(50):
            f.step(OMEGA ** 2 * 0.02 * math.cos(0.2 * k), 0.3 * math.sin(0.2 * k), OMEGA, DT)
    assert a.coast(OMEGA, DT) == b.step(*b.u_prev, OMEGA, DT)
    assert (a.y1, a.y2) == (b.y1, b.y2)


def test_reset_and_restart_at():
    f = ComplementaryFilter(k1_per_rev=1.0, k2_per_rev=1.0, discretization="tustin")
    f.step(1.0, 2.0, OMEGA, DT)
    f.hold(DT)
    f.restart_at(0.5)
    assert (f.y1, f.y2, f.u_prev, f.held_dt) == (0.5, 0.0, None, DT)
    f.reset()
    assert (f.y1, f.y2, f.u_prev, f.held_dt) == (0.0, 0.0, None, 0.0)
    # From rest with the first input taken as the previous one: one Tustin step of a
    # constant input.
    P, G = filter_matrices(OMEGA, OMEGA, OMEGA, DT, "tustin")
    b, _ = f.step(3.0, 0.0, OMEGA, DT)
    assert b == (G[0][0] * 6.0) / (OMEGA * OMEGA)


def test_an_unknown_discretisation_is_refused():
    with pytest.raises(ValueError, match="discretization = 'euler': allowed 'tustin', 'zoh'"):
        ComplementaryFilter(k1_per_rev=1.0, k2_per_rev=1.0, discretization="euler")
    with pytest.raises(ValueError, match="allowed 'tustin', 'zoh'"):
        filter_matrices(1.0, 1.0, 1.0, 1e-3, "euler")


# -- the reconstruction ------------------------------------------------------------------------
def test_a_synthetic_flap_motion_is_reconstructed_exactly_with_exact_geometry():
    """Hub heave, a body-rate term, β and β̈ all present: the full matrix recovers β̈ and Ω²β."""
    r = recon()
    rng = np.random.default_rng(3)
    for _ in range(20):
        a, H, beta, bdd = rng.normal(0, 30), rng.normal(0, 10), rng.normal(0.05, 0.02), rng.normal(0, 40)
        vals = sensor_values(PAPER_BOARDS, a, H, beta, bdd)
        counts, values, items = frame_inputs(PAPER_BOARDS, vals)
        s, got_bdd, got_om2b = r.reconstruct(counts, values, items, 0, r.nominal, OMEGA)
        assert s == [float(x) for v in vals for x in v]
        assert got_bdd == pytest.approx(bdd, rel=1e-10, abs=1e-9)
        assert got_om2b == pytest.approx(OMEGA ** 2 * beta, rel=1e-10)


def test_counts_are_decoded_and_the_error_stays_within_half_an_lsb_through_the_rows():
    r = recon(ideal=False)
    vals = sensor_values(PAPER_BOARDS, 12.0, 3.0, 0.05, -20.0)
    counts, values, items = frame_inputs(PAPER_BOARDS, vals)
    s, bdd, om2b = r.reconstruct(counts, values, items, 0, r.nominal, OMEGA)
    assert s == [(c - MID) * LSB for c in counts[:-1]]
    bound = LSB / 2 * np.abs(r.Minv).sum(axis=1)
    assert abs(bdd - (-20.0)) <= bound[2] and abs(om2b - OMEGA ** 2 * 0.05) <= bound[3]


def test_no_coriolis_mode_is_off_by_the_hub_and_body_terms_in_closed_form():
    """Blade rows ``[r − e, r]`` alone: a hub acceleration ``a`` adds ``−a/e`` to β̈ and ``a/e``
    to Ω²β, a body-rate term ``H`` adds ``−H`` to Ω²β (``[1] = ([r] − [r − e]) / e``)."""
    r = recon(mode="no_coriolis")
    assert [c[:2] for c in r.channels] == [(1, 0), (1, 1)] and r.M.shape == (2, 2)
    a, H, beta, bdd = 20.0, 5.0, 0.05, -30.0
    counts, values, items = frame_inputs(PAPER_BOARDS, sensor_values(PAPER_BOARDS, a, H, beta, bdd))
    counts = counts[2:]  # the blade channels, then the Hall count
    _, got_bdd, got_om2b = r.reconstruct(counts, values, items, 0, r.nominal, OMEGA)
    assert got_bdd == pytest.approx(bdd - a / E_IN, rel=1e-10)
    assert got_om2b == pytest.approx(OMEGA ** 2 * beta + a / E_IN - H, rel=1e-10)


def test_the_assumed_stations_are_the_ones_solved_with():
    """The paper's 0.1 in error on the outermost sensor: the solution is least squares on
    the assumed rows, not the true ones."""
    assumed = (1.1, 1.9, 6.85, 7.85)
    r = recon(assumed=assumed)
    assert r.stations_in == list(assumed)
    vals = sensor_values(PAPER_BOARDS, 0.0, 0.0, 0.05, -30.0)
    counts, values, items = frame_inputs(PAPER_BOARDS, vals)
    _, bdd, om2b = r.reconstruct(counts, values, items, 0, r.nominal, OMEGA)
    M, _, _ = reconstruction_matrix(assumed, [False, False, True, True], E_IN, "full")
    x = np.linalg.lstsq(M, np.concatenate(vals), rcond=None)[0]
    assert (bdd, om2b) == pytest.approx((x[2], x[3]), rel=1e-9)
    assert om2b / OMEGA ** 2 != pytest.approx(0.05, rel=1e-3)  # the error shows


def test_subset_and_hall_solutions():
    boards = [(0, board([1.1, 1.9], False)), (1, board([5.0, 6.85, 7.75], True))]
    r = recon(boards)
    a, H, beta, bdd = 30.0, 12.0, 0.05, -25.0
    vals = sensor_values(boards, a, H, beta, bdd)
    counts, values, items = frame_inputs(boards, vals)
    sub = r.solution_without(frozenset({4}), True)
    assert sub.kind == "subset" and sub.channels == (0, 1, 2, 3)
    _, got_bdd, got_om2b = r.reconstruct(counts, values, items, 1 << 4, sub, OMEGA)
    assert (got_bdd, got_om2b) == pytest.approx((bdd, OMEGA ** 2 * beta), rel=1e-9)
    # The Hall flap angle: β̈_r = 0 and β_r Ω² from the count.
    counts[-1] = MID + 100
    hall = Solution(HALL)
    _, got_bdd, got_om2b = r.reconstruct(counts, values, items, 0, hall, OMEGA)
    assert got_bdd == 0.0 and got_om2b == OMEGA * OMEGA * (100 * HALL_LSB)


def test_a_missing_board_decodes_as_nan():
    r = recon(ideal=False)
    counts, values, items = frame_inputs(PAPER_BOARDS, sensor_values(PAPER_BOARDS, 0.0, 0.0, 0.05, 1.0))
    items[1] = None
    s = r.samples_of(values, items)
    assert s[:2] == [(c - MID) * LSB for c in counts[:2]] and all(math.isnan(x) for x in s[2:])


def test_the_reconstruction_refuses_what_it_cannot_solve():
    with pytest.raises(ValueError, match="assumed_stations_in has 3 entries; the observer uses 4"):
        recon(assumed=(1.1, 1.9, 6.85))
    with pytest.raises(ValueError, match="do not determine the 4 unknowns"):
        recon([(0, board([1.1, 1.9], False)), (1, board([6.85], True))])
    with pytest.raises(ValueError, match="observer.mode = 'both': allowed 'full', 'no_coriolis'"):
        recon(mode="both")


# -- the rotor-speed estimate ------------------------------------------------------------------
FCY_256_HZ = 36.8e6 / 256  # the hub's Fcy/256 timer [Hz]


def speed(**kw):
    args = dict(samples_per_rev=N, timer_hz=FCY_256_HZ, timer_bits=16, toggle_index=6, toggle_threshold=MID,
                nominal_dt_s=DT, min_rpm=30.0, lost_pulse_revs=1.5, gap_dt_s=19 * DT)
    args.update(kw)
    return RotorSpeedEstimate(**args)


def hub_grid(n_frames, rpm=300.0, toggles=True):
    """The hub's timer values and toggle levels: the rev period in ticks split into N
    intervals by integer division, the remainder on the last one (the hub's grid)."""
    period = round(60.0 / rpm * FCY_256_HZ)  # 28750 ticks at 300 rpm
    step, rem = divmod(period, N)
    ticks, levels, t = [], [], 1000
    for k in range(n_frames):
        ticks.append(t % 65536)
        levels.append(4000 if (not toggles or (k // N) % 2 == 0) else 100)
        t += step + (rem if k % N == N - 1 else 0)
    return ticks, levels, period


def test_the_speed_is_two_pi_over_the_measured_rev_period():
    sp = speed()
    ticks, levels, period = hub_grid(4 * N)
    out = [sp.update([0] * 6 + [lv], tk, k, k * DT, True) for k, (tk, lv) in enumerate(zip(ticks, levels))]
    om = np.array([o[1] for o in out])
    exact = 2 * math.pi * FCY_256_HZ / period
    # Toggles at frames N and 2N: measured from frame 2N on, exactly (to rounding).
    np.testing.assert_allclose(om[2 * N:], exact, rtol=1e-12)
    assert sp.omega_known_from_s == 2 * N * DT
    # Before: N times the first interval, off by the division's remainder (4.9e-4 at
    # 300 rpm with 64 samples/rev), then the last N intervals: one rev of the grid, exact.
    step = period // N
    assert om[1] == pytest.approx(2 * math.pi * FCY_256_HZ / (N * step), rel=1e-12)
    assert om[1] / exact - 1 == pytest.approx((period % N) / (N * step), rel=1e-9)
    assert 4.8e-4 < om[1] / exact - 1 < 5e-4
    np.testing.assert_allclose(om[N:2 * N], exact, rtol=1e-12)
    assert sp.assumed_updates == 2 * N  # every update before frame 2N (the first from the nominal interval)
    assert out[0] == (DT, 2 * math.pi / (N * DT)) and sp.events == []
    # The intervals are the timer's differences, unwrapped across the 16-bit wrap.
    np.testing.assert_allclose([o[0] for o in out[1:]], np.diff(np.unwrap(np.array(ticks, float), period=65536))
                               / FCY_256_HZ, rtol=1e-12)


def test_lost_pulses_are_declared_within_the_bound_and_measured_again():
    sp = speed()
    ticks, levels, period = hub_grid(10 * N)
    levels[3 * N:6 * N] = [levels[3 * N]] * (3 * N)  # no edge from 3N to 6N
    out, t = [], []
    for k, (tk, lv) in enumerate(zip(ticks, levels)):
        out.append(sp.update([0] * 6 + [lv], tk, k, 10.0 + k, True)[1])
        t.append(sp.t_host)
    out = np.array(out)
    lost = int(np.argmax((out == 0) & (np.arange(out.size) > 3 * N)))
    bound = 1.5 * period / FCY_256_HZ
    assert bound < t[lost] - t[3 * N] <= bound + 2 * DT
    assert sp.stale_omega_s == [(t[3 * N], t[lost])]
    # Measured again from two fresh toggles (frames 6N and 7N): never assumed in between.
    assert (out[lost:7 * N] == 0).all() and (out[7 * N:] > 0).all()
    assert [e[1:] for e in sp.events] == [(lost, "rev", "lost", "no 1/rev toggle"),
                                          (7 * N, "rev", "measured", "two fresh toggles")]
    assert sp.events[0][0] == 10.0 + lost


def test_a_frame_gap_leaves_the_period_unknown():
    sp = speed(gap_dt_s=3 * DT)
    ticks, levels, _ = hub_grid(7 * N)
    ticks[4 * N:] = [(tk + 2000) % 65536 for tk in ticks[4 * N:]]  # one interval 2000 ticks longer
    out = [sp.update([0] * 6 + [lv], tk, k, 0.0, True)[1] for k, (tk, lv) in enumerate(zip(ticks, levels))]
    assert out[4 * N] == 0.0 and out[4 * N - 1] > 0
    assert [e[2:4] for e in sp.events] == [("rev", "unknown"), ("rev", "measured")]
    # Before the filter has run, a long interval is no gap.
    sp = speed(gap_dt_s=3 * DT)
    out = [sp.update([0] * 6 + [lv], tk, k, 0.0, False)[1] for k, (tk, lv) in enumerate(zip(ticks, levels))]
    assert all(o > 0 for o in out[1:]) and sp.events == []


def test_no_toggle_for_sixty_over_min_rpm_is_no_rotation_and_no_timer_is_the_nominal_interval():
    sp = speed(min_rpm=60.0, timer_bits=0)
    out = [sp.update([0] * 6 + [4000], None, k, 0.0, False) for k in range(400)]
    assert all(dt == DT for dt, _ in out)
    t = np.cumsum([DT] * 400)
    om = np.array([o[1] for o in out])
    assert (om[t - t[0] < 1.0 - 1e-9] > 0).all() and (om[t - t[0] > 1.0 + 1e-9] == 0).all()


# -- the accommodation -------------------------------------------------------------------------
def accommodation(**kw):
    r = recon()
    return r, Accommodation(AccommodationSpec(**kw), r, hall_top=2 * MID - 1, nominal_dt_s=DT)


def test_frames_without_data_are_held_then_coast_then_are_invalid():
    r, acc = accommodation(hold_frames=2, coast_frames=3, fail_after_frames=100)
    assert acc.no_data_frames == 5 and acc.gap_dt_s == 6 * DT
    good = [MID + 1, MID + 2, MID + 3, MID + 4, MID]
    assert acc.check(good, 0, 0.0) == (0, r.nominal, False)
    statuses = []
    for k in range(1, 9):
        bad, sol, resumed = acc.check([None, None, MID, MID + 1, MID], k, 0.0)
        assert bad == 0b11 and sol is None and not resumed
        statuses.append(acc.no_data(True))
    assert statuses == [HELD, HELD, COASTING, COASTING, COASTING, INVALID, INVALID, INVALID]
    assert acc.no_data(False) == INVALID  # nothing to hold
    bad, sol, resumed = acc.check(good, 9, 0.0)
    assert sol is r.nominal and resumed and acc.gap == 0
    # A long frame interval counts as hold + coast + 1 frames without data.
    acc.frame_gap()
    assert acc.check(good, 10, 0.0)[2] is True


def test_declarations_are_logged_with_labels_and_choose_the_solution():
    r, acc = accommodation(fail_after_frames=2)
    counts = [MID + 1, MID + 2, MID + 3, MID + 4, MID]
    acc.check(counts, 0, 0.1)
    for k in (1, 2):
        c = list(counts)
        c[2] = TOP  # the inner blade accelerometer railed
        c[0] += k  # the references move
        bad, sol, _ = acc.check(c, k, 0.1 * (k + 1))
    assert acc.events == [(0.30000000000000004, 2, "1:0", "failed", "rail")]
    # Two shaft rows and one blade row do not determine β: the Hall flap angle (its count good).
    assert acc.reinit and acc.solution.kind == "hall" and sol is acc.solution and bad == 1 << 2
    assert acc.health.failed[2] == "rail"


def test_a_missing_hall_angle_on_a_computing_board_is_absent_not_failed():
    r, acc = accommodation()
    acc.hall_absent()
    assert acc.health.failed[-1] == "absent" and acc.health.failed_mask == 1 << 4 and acc.events == []


# -- the log -----------------------------------------------------------------------------------
def test_the_log_keeps_rows_across_growth_and_reads_them_as_typed_views():
    log = ObserverLog(2)
    n = GROW_ROWS + 5
    for i in range(n):
        log.append((i, 0.5 * i, 1e-3, 31.4, 1.0, 0.05, 0.04, 0.1, 0.5 * i + 1e-4, VALID if i % 3 else INVALID))
        log.extend_samples([float(i), -float(i)])
    assert len(log) == n and log.capacity >= n
    rec = log.rec
    assert list(rec) == list(COLUMNS)
    assert rec["frame"].dtype == np.int64 and rec["status"].dtype == np.int8 and rec["dt_s"].dtype == np.float64
    np.testing.assert_array_equal(rec["frame"], np.arange(n))
    np.testing.assert_array_equal(rec["t_host_s"], 0.5 * np.arange(n))
    np.testing.assert_array_equal(log.samples, np.column_stack([np.arange(n), -np.arange(n)]))
    del rec
    assert log.last_estimate() == (0.04, 0.1)  # the last row, VALID
    assert log.amend_last(n - 1, 0.03, 0.2, 9.0) and not log.amend_last(n - 2, 0.0, 0.0, 0.0)
    assert (log.rec["beta_hat_rad"][-1], log.rec["estimate_s"][-1]) == (0.03, 9.0)
    log.append((n, 0.0, 0.0, 0.0, 0.0, 0.0, 0.01, 0.02, 0.0, INVALID))
    assert log.last_estimate() is None


def test_an_empty_log_has_empty_columns():
    log = ObserverLog(3)
    assert all(v.size == 0 for v in log.rec.values()) and log.samples.shape == (0, 3)
    assert log.last_estimate() is None and not log.amend_last(0, 0.0, 0.0, 0.0)


# -- the composition -----------------------------------------------------------------------------
def observer_spec(**kw):
    args = dict(blade=1, mode="full", k1_per_rev=2.0, k2_per_rev=1.0, discretization="zoh", assumed_hinge_in=E_IN,
                assumed_stations_in=None, ideal_adc=False, samples_per_rev=N, timer_hz=FCY_256_HZ, timer_bits=16,
                n_blades=3, hall_mid=MID, nominal_dt_s=DT, min_rpm=30.0,
                accommodation=AccommodationSpec(hold_frames=4, coast_frames=7, lost_pulse_revs=2.0))
    args.update(kw)
    return ObserverSpec(**args)


def test_the_observer_builds_its_parts_from_the_spec():
    obs = KinematicObserver(observer_spec(blade=2), [(0, board([1.1, 1.9], False)), (1, board([6.85, 7.75], True))])
    assert (obs.filter.k1, obs.filter.k2, obs.filter.method) == (2.0, 1.0, "zoh") == (obs.k1, obs.k2, obs.method)
    assert obs.reconstruction.mode == obs.mode == "full" and obs.channels == obs.reconstruction.channels
    assert (obs.speed.toggle_index, obs.speed.lost_pulse_revs, obs.speed.timer_hz) == (6, 2.0, FCY_256_HZ)
    assert obs.accommodation.no_data_frames == 11 and obs.speed.gap_dt_s == obs.accommodation.gap_dt_s == 12 * DT
    assert obs.events is obs.log.events is obs.accommodation.events is obs.speed.events
    assert obs.health.tops == [TOP] * 4 + [2 * MID - 1]


def test_an_update_is_the_parts_applied_in_turn():
    """The observer's rows equal the speed estimate, reconstruction and filter driven by hand."""
    spec = observer_spec()
    obs = KinematicObserver(spec, PAPER_BOARDS)
    heard = []
    obs.listeners.append(lambda *a: heard.append(a))
    sp = speed(lost_pulse_revs=2.0, gap_dt_s=12 * DT)
    r = recon(ideal=False)
    f = ComplementaryFilter(k1_per_rev=2.0, k2_per_rev=1.0, discretization="zoh")
    ticks, levels, _ = hub_grid(3 * N)
    rows = []
    for k, (tk, lv) in enumerate(zip(ticks, levels)):
        t = k * DT
        beta, bdd = 0.05 + 0.02 * math.sin(20 * t), -8.0 * math.sin(20 * t)
        counts, values, items = frame_inputs(PAPER_BOARDS, sensor_values(PAPER_BOARDS, 0.0, 0.0, beta, bdd))
        hub = [MID] * 6 + [lv, MID]
        rec = SimpleNamespace(frame=k, values=values)
        obs.on_frame(rec, hub, tk, items, t + 1e-3)
        dt, om = sp.update(hub, tk, k, t + 1e-3, k > 0)
        _, b_dd, om2b = r.reconstruct(counts, values, items, 0, r.nominal, om)
        rows.append((k, sp.t_host, dt, om, b_dd, om2b / (om * om), *f.step(om2b, b_dd, om, dt), t + 1e-3, VALID))
    got = list(zip(*(v.tolist() for v in obs.rec.values())))
    assert got == rows
    assert heard == [(row[8], 1, row[6], row[7]) for row in rows]
    assert obs.samples.shape == (3 * N, 4) and obs.stale_omega_s == [] and obs.solution is obs.reconstruction.nominal


def test_the_status_codes_reach_the_rows():
    """One missing outboard frame: HELD (the last estimate repeated), and the filter steps
    over the held interval with the next data."""
    obs = KinematicObserver(observer_spec(discretization="tustin", k1_per_rev=1.0), PAPER_BOARDS)
    ticks, levels, _ = hub_grid(3 * N)
    for k, (tk, lv) in enumerate(zip(ticks, levels)):
        counts, values, items = frame_inputs(PAPER_BOARDS, sensor_values(PAPER_BOARDS, 0.0, 0.0, 0.05, 0.0))
        if k == 2 * N:
            items[1] = None
        obs.on_frame(SimpleNamespace(frame=k, values=values), [MID] * 6 + [lv, MID], tk, items, 0.0)
    s, b = obs.rec["status"], obs.rec["beta_hat_rad"]
    assert s[2 * N] == HELD and (np.delete(s, 2 * N) == VALID).all()
    assert b[2 * N] == b[2 * N - 1] and math.isnan(obs.samples[2 * N, 2])
    assert REDUCED not in s


def _rows_of(obs):
    """Everything an observer recorded, as bytes and lists (NaN equal to NaN), and the state its
    next update starts from: the channels' runs and windows, the host time axis, the filter."""
    h, sp, f = obs.health, obs.speed, obs.filter
    return ({k: v.tobytes() for k, v in obs.rec.items()}, obs.samples.tobytes(), list(obs.events),
            list(obs.stale_omega_s), obs.omega_known_from_s, obs.assumed_updates, list(h.failed),
            (h.same, h.last, h.prev, h.last_change, [list(w) for w in h.window], obs.accommodation._k),
            (sp.t_host, sp.timer_prev, list(sp._t_last), sp._period_s), (f.y1, f.y2, f.u_prev, f._last[:2]),
            obs._last_out)


@pytest.mark.parametrize("queued", [False, True], ids=["one by one", "queued"])
@pytest.mark.parametrize("method", ["tustin", "zoh"])
def test_the_steady_short_path_gives_the_general_path_s_rows(method, queued):
    """Steady updates by the short path (one by one, or queued and taken as arrays), or all
    by the parts' general methods: the same rows, samples, declarations and filter state,
    bit for bit, through frames the short path must leave to the general one (a quiet shaft
    board whose stuck tests read the windows, a missing board, railed and frozen counts, a
    lost toggle, a frame gap), and most frames take the short path."""
    fast, slow = (KinematicObserver(observer_spec(discretization=method), PAPER_BOARDS) for _ in range(2))
    slow.fast_path = False
    taken = []
    short = "_steady_batch" if queued else "_steady_run"
    steady = getattr(fast, short)

    def counted(updates, i):
        j = steady(updates, i)
        taken.extend([True] * (j - i) or [False])
        return j
    setattr(fast, short, counted)
    ticks, levels, _ = hub_grid(12 * N)
    for k, (tk, lv) in enumerate(zip(ticks, levels)):
        t = k * DT
        if 7 * N <= k < 7 * N + 5 * N // 2:
            lv = levels[7 * N - 1]  # no toggle for 2.5 revs: lost pulses (the bound is 2 revs)
        if 10 * N + N // 2 <= k < 10 * N + N // 2 + 40:
            continue  # no frames: a gap (the timer runs on)
        beta, bdd = 0.05 + 0.02 * math.sin(20 * t), -8.0 * math.sin(20 * t)
        a = 0.0 if k < 2 * N else 30.0 * math.sin(7 * t)  # the shaft board quiet, then moving
        counts, values, items = frame_inputs(PAPER_BOARDS, sensor_values(PAPER_BOARDS, a, 0.0, beta, bdd))
        if k == 3 * N + 5:
            items[1] = None  # a missing outboard packet: HELD
        if 4 * N + 10 <= k < 4 * N + 16:
            items[1][0] = TOP  # railed for 6 frames, from within a rev: declared, then recovers
        if 5 * N <= k < 6 * N:
            items[1][1] = 2222  # frozen for a rev: stuck (the references move)
        hub = [MID + 40] * 6 + [lv, MID]
        for obs in (fast, slow):
            (obs.queue_frame if queued and obs is fast else obs.on_frame)(
                SimpleNamespace(frame=k, values=values), hub, tk, [None if b is None else list(b) for b in items],
                t + 1e-3)
    fast.flush()
    assert _rows_of(fast) == _rows_of(slow)
    assert (fast.filter.y1, fast.filter.y2, fast.filter.u_prev) == (slow.filter.y1, slow.filter.y2, slow.filter.u_prev)
    assert {e[3] for e in fast.events} >= {"failed", "recovered", "lost", "unknown"}
    assert sum(taken) > len(taken) // 2 and not all(taken)


@pytest.mark.parametrize("name, duration_s", [("paper_2011.toml", 2.0), ("faults_stuck_outboard_accel.toml", 4.0),
                                              ("faults_lost_rev.toml", 2.5), ("faults_dead_outboard.toml", 2.5)])
def test_the_steady_short_path_gives_the_general_path_s_rows_in_a_run(name, duration_s):
    """The same through a model's run (the sensor model's counts, faults injected early)."""
    over = {"duration_s": duration_s} if name.startswith("paper") else {"duration_s": duration_s, "faults.0.start_s": 1.0}
    scn = resolve(str(SCENARIOS / name), over, None)
    runs = []
    for fast_path in (True, False):
        model = Model(scn)
        for obs in model.observers.values():
            obs.fast_path = fast_path
        model.run()
        runs.append([_rows_of(obs) for obs in model.observers.values()])
    assert runs[0] == runs[1]


def _immediate(model):
    """``model`` with its host running the observers' updates at once instead of queuing them."""
    obs = list(model.observers.values())
    assert model.host.on_frame != obs[0].on_frame  # (queued by default, in open loop)
    if len(obs) == 1:
        model.host.on_frame = obs[0].on_frame
        if model.host._on_silence is not None:
            model.host._on_silence = obs[0].on_silence
    else:
        model.host.on_frame = lambda *a: [o.on_frame(*a) for o in obs]
        if model.host._on_silence is not None:
            model.host._on_silence = lambda *a: [o.on_silence(*a) for o in obs]
    return model


@pytest.mark.parametrize("name, over", [
    ("paper_2011.toml", {"duration_s": 4.0}),  # more updates than one queue holds
    ("paper_2011.toml", {"duration_s": 2.0, "faults": [{"kind": "link_drop", "target": "slipring", "rate": 1.0,
                                                        "start_s": 1.0, "duration_s": 0.2}]}),  # the watchdog's updates
    ("faults_stuck_outboard_accel.toml", {"duration_s": 2.5, "faults.0.start_s": 1.0}),
    ("four_blades_tpp.toml", {"duration_s": 1.0}),
])
def test_queued_updates_give_the_immediate_ones_rows(name, over):
    """An open-loop run queues its observers' updates (the frames' and the watchdog's, in one
    queue per observer) and runs them later, a queue at a time: the same rows, samples,
    declarations and filter state as running each when the host takes it, bit for bit."""
    scn = resolve(str(SCENARIOS / name), over, None)
    runs = []
    for model in (Model(scn), _immediate(Model(scn))):
        model.run()
        obs = list(model.observers.values())
        assert not any(o._queue for o in obs)
        runs.append([(_rows_of(o), o.filter.y1, o.filter.y2, o.filter.u_prev) for o in obs])
    assert runs[0] == runs[1]
    if "faults" in over:
        assert any(e[3] == "silent" for e in model.observer.events)


def test_a_listener_attached_during_the_run_hears_the_estimates_made_after():
    """A listener attached while the run goes on (here by an event of its own at 1.7 s) hears
    the estimates made from then on, as when each update runs when the host takes it: not
    those the queue still holds from before."""
    scn = resolve(str(SCENARIOS / "paper_2011.toml"), {"duration_s": 2.5}, None)
    heard = []
    for model in (Model(scn), _immediate(Model(scn))):
        got = []

        def attach(ev, model=model, got=got):
            model.observer.listeners.append(lambda t_s, blade, b, bd: got.append((model.env.now, t_s, b, bd)))
        model.env.timeout(1.7).callbacks.append(attach)
        model.run()
        heard.append(got)
    assert heard[0] == heard[1]
    assert len(heard[1]) > 100 and min(t for t, *_ in heard[1]) >= 1.7


def _reading(model, stop_s=None):
    """``progress`` for ``model.run`` that reads the observer at every chunk (and stops the run
    with an error at ``stop_s``): what it read."""
    read = []

    def progress(t_s, t_end_s):
        obs = model.observer
        read.append((t_s, len(obs.rec["frame"]), obs.samples.shape, len(obs.events), obs.assumed_updates,
                     obs.omega_known_from_s, obs.solution.kind, list(obs.health.same)))
        if stop_s is not None and t_s >= stop_s:
            raise KeyboardInterrupt
    return progress, read


def test_what_the_observer_gives_while_the_run_goes_on_is_every_update_so_far():
    """Read during an open-loop run (a ``progress`` callback), or after the run stopped on an
    error, the observer's record and state are those of every update so far, not of those its
    queue has run."""
    scn = resolve(str(SCENARIOS / "paper_2011.toml"), {"duration_s": 2.5}, None)
    runs = []
    for model in (Model(scn), _immediate(Model(scn))):
        progress, read = _reading(model)
        model.run(progress)
        runs.append(read)
    assert runs[0] == runs[1] and runs[1][1][1] > 100
    runs = []
    for model in (Model(scn), _immediate(Model(scn))):
        progress, read = _reading(model, stop_s=1.5)
        with pytest.raises(KeyboardInterrupt):
            model.run(progress)
        runs.append((read, _rows_of(model.observer), model.observer.log.n, model.observer.filter.y1))
    assert runs[0] == runs[1]


def _sum_compensated(iterable, start=0):
    """The builtin ``sum`` of Python 3.12 and later on any Python: floats by Neumaier's
    compensated summation (CPython's ``builtin_sum_impl``; python/cpython#100425)."""
    it = iter(iterable)
    result = start
    for item in it:
        result = result + item
        if type(result) is float:
            break
    else:
        return result
    f, c = result, 0.0
    for x in it:
        t = f + x
        c += (f - t) + x if abs(f) >= abs(x) else (x - t) + f
        f = t
    return f + c if c and math.isfinite(c) else f


def test_queued_updates_sum_as_the_interpreter_does(monkeypatch):
    """The reconstruction's inputs are Python's ``sum`` of the samples times the solution's rows,
    which from Python 3.12 on compensates its rounding: the updates a queue takes as arrays form
    them as the general path does on every interpreter (here with 3.12's ``sum`` on any)."""
    import latency_model.physics.observer as observer_module
    import latency_model.physics.reconstruction as reconstruction_module

    for module in (observer_module, reconstruction_module):
        monkeypatch.setattr(module, "sum", _sum_compensated, raising=False)
    scn = resolve(str(SCENARIOS / "paper_2011.toml"), {"duration_s": 1.0, "sensors.noise_g": 0.05}, None)
    runs = []
    for model in (Model(scn), _immediate(Model(scn))):
        model.run()
        runs.append(_rows_of(model.observer))
    assert runs[0] == runs[1]


def test_a_listener_hears_each_estimate_when_it_is_made():
    """With a listener attached, a queued update runs at once: the listener hears each
    estimate at the host's instant, before the estimate's availability, not at the run's end."""
    model = Model(resolve(str(SCENARIOS / "paper_2011.toml"), {"duration_s": 0.5}, None))
    heard = []
    model.observer.listeners.append(lambda t_s, blade, b, bd: heard.append((model.env.now, t_s)))
    model.run()
    now, t_avail = np.array(heard).T
    assert len(heard) > 100
    assert (now <= t_avail).all() and (t_avail - now).max() < model.scenario.nominal_frame_period_s


def test_with_ideal_adc_a_board_that_replied_without_sampling_is_a_board_without_data():
    """Bit errors on the databus garble some sample commands: a board that missed one replies with
    its last counts, and has no exact values of the frame. With ``ideal_adc`` the observer takes
    such a board as one without data in that frame (its samples NaN), and the run completes."""
    over = {"uart.baud": 460800, "sensors.ideal_adc": True, "rotor.rpm": 250.0, "seed": 919,
            "faults": [{"kind": "link_ber", "target": "databus", "start_s": 0.61, "rate": 0.001}]}
    model = Model(resolve(str(SCENARIOS / "paper_2011.toml"), over, 1.5))
    unsampled = []
    on_frame = model.host.on_frame

    def seen(rec, hub_items, hub_timer, board_items, t_s):
        if any(b is not None and rec.values[bi + 1] is None for bi, b in enumerate(board_items)):
            unsampled.append(rec.frame)
        on_frame(rec, hub_items, hub_timer, board_items, t_s)
    model.host.on_frame = seen
    model.run()
    rows = model.observer.rec
    assert unsampled and len(rows["frame"]) > 390  # (1.5 s of 64 frames per rev at 250 rpm: 400)
    at = np.isin(rows["frame"], unsampled)
    assert np.isnan(model.observer.samples[at]).any(axis=1).all()
    assert np.isfinite(model.observer.samples[~at & (rows["status"] == VALID)]).all()
