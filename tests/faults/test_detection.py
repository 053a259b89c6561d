"""Faults flagged while they happen: a total slipring outage within SILENCE_FRAMES frame
periods (the host's watchdog), and spurious or doubled 1/rev edges from the rev period's
consistency, so that no estimate they corrupt is VALID."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from latency_model.physics.accommodation import COASTING, HELD, INVALID, SILENCE_FRAMES, VALID, AccommodationSpec
from latency_model.physics.speed_estimate import REV_TOLERANCE, TWO_PI, RotorSpeedEstimate
from latency_model.results.run import RunResult
from latency_model.runner import Model
from latency_model.scenario import Scenario
from latency_model.studies.faults import fault_table

SCN = Path(__file__).resolve().parents[2] / "scenarios"
T0_S, DUR_S = 3.0, 2.0  # the fault window [s]


def paper_run(fault: dict, duration_s: float = 8.0) -> Model:
    """The paper rig with the flap model and observer (faults_lost_rev.toml's rig), one fault."""
    d = tomllib.loads((SCN / "faults_lost_rev.toml").read_text())
    d["duration_s"] = duration_s
    d["inputs"]["lateral_cyclic"]["duration_s"] = duration_s
    d["faults"] = [{"start_s": T0_S, "duration_s": DUR_S, **fault}]
    m = Model(Scenario.model_validate(d))
    m.run()
    return m


def events(m, what):
    return [e for e in m.observer.events if e[3] == what]


# -- a total slipring outage: the host's watchdog -------------------------------------------
@pytest.fixture(scope="module", params=[{"kind": "link_drop", "target": "slipring", "rate": 1.0},
                                        {"kind": "baud_mismatch", "target": "slipring", "value": -0.06}],
                ids=["link_drop", "baud_mismatch"])
def outage(request):
    # A receiver 6 % slow reads every back-to-back character's stop bit in the next start
    # bit (past the -5 % bound): no packet checks, no frame.
    return paper_run(request.param)


def test_a_total_outage_is_flagged_within_silence_frames_periods(outage):
    m = outage
    period = m.scenario.nominal_frame_period_s
    rec = m.observer.rec
    te, st = np.asarray(rec["estimate_s"]), np.asarray(rec["status"])
    after = np.nonzero((te >= T0_S) & (st != VALID))[0]
    first = after[0]
    latency = te[first] - T0_S
    # The bound: the last frame the host had is at or before the fault's start.
    assert 0 < latency <= SILENCE_FRAMES * period
    # The watchdog declared the outage at that instant, and nothing else did before it.
    silent = events(m, "silent")
    assert [(e[0], e[2]) for e in silent] == [(te[first], "slipring")]
    # Then, one update per frame period, HELD, COASTING and INVALID by the existing counts.
    acc = AccommodationSpec()
    n_hold, n_coast = acc.hold_frames, acc.coast_frames
    run = st[first:first + n_hold + n_coast + 3]
    assert run.tolist() == [HELD] * n_hold + [COASTING] * n_coast + [INVALID] * 3
    assert np.diff(te[first:first + n_hold + n_coast + 3]) == pytest.approx(period, rel=1e-9)
    # No VALID estimate inside the outage, and the run is VALID before it.
    inside = (te > te[first]) & (te < T0_S + DUR_S)
    assert not (st[inside] == VALID).any()
    before = (te > 1.0) & (te < T0_S)
    assert (st[before] == VALID).all()


def test_the_outage_row_of_the_fault_table_says_so(outage):
    row, = fault_table(RunResult.from_model(outage))
    assert row.detected and row.first_status == "held"
    assert row.time_to_detect_s <= SILENCE_FRAMES * outage.scenario.nominal_frame_period_s
    assert row.peak_error_unflagged_rad is None  # no VALID estimate from the fault to recovery


# -- spurious and doubled 1/rev edges -----------------------------------------------------
@pytest.mark.parametrize("fault", [{"kind": "rev_spurious", "target": "rev", "rate": 2.0},
                                   {"kind": "rev_doubled", "target": "rev", "delay_s": 0.02}],
                         ids=["spurious", "doubled"])
def test_inconsistent_edges_leave_no_corrupted_valid_estimate(fault):
    m = paper_run(fault)
    row, = fault_table(RunResult.from_model(m))
    assert events(m, "inconsistent"), "the inconsistent edge is declared"
    assert row.detected and row.first_status == "invalid"
    # Every VALID estimate from the fault to its recovery is within the healthy tolerance
    # (3x the healthy run's RMS error); without the check they were off by 16 to 61 mrad.
    assert row.peak_error_unflagged_rad is not None and row.peak_error_unflagged_rad <= row.tolerance_rad
    assert row.peak_error_flagged_rad > 5 * row.tolerance_rad  # the flagged ones were corrupted


# -- the rev period's consistency, one update at a time -----------------------------------
N = 64
DT = 1.0 / (5.0 * N)  # 300 rpm, 64 samples a rev [s]


def speed():
    return RotorSpeedEstimate(samples_per_rev=N, timer_hz=1.0, timer_bits=0, toggle_index=0, toggle_threshold=1,
                              nominal_dt_s=DT, min_rpm=30.0, lost_pulse_revs=1.5, gap_dt_s=19 * DT)


def feed(sp, flips, n_frames):
    """Updates 0..n_frames-1 with the toggle flipping at the frames in ``flips``: Ω per update."""
    high, out = False, []
    for k in range(n_frames):
        if k in flips:
            high = not high
        out.append(sp.update([int(high)], None, k, k * DT, True)[1])
    return out


def test_a_spurious_edge_stops_the_speed_until_three_consistent_edges():
    sp = speed()
    spurious = 3 * N + 20
    flips = {N * r for r in range(1, 8)} | {spurious}
    om = feed(sp, flips, 8 * N + 1)
    om_rev = TWO_PI * 5.0
    assert om[2 * N] == pytest.approx(om_rev)  # measured from the first two edges
    assert om[spurious - 1] == pytest.approx(om_rev)
    # From the spurious edge: none. Its edge and the one after (at 4N) disagree with the
    # next (5N), so Ω waits for 4N, 5N, 6N.
    assert om[spurious:6 * N] == [0.0] * (6 * N - spurious)
    assert om[6 * N] == pytest.approx(om_rev)
    assert [(e[1], e[2], e[3]) for e in sp.events] == [(spurious, "rev", "inconsistent"),
                                                       (6 * N, "rev", "measured")]
    assert sp.inconsistent_edges == 1


def test_an_interval_within_the_tolerance_is_a_rev():
    # A rev 16 % short (a speed change within the 25 % tolerance) is accepted as measured.
    sp = speed()
    short = 54
    flips = {N, 2 * N, 2 * N + short, 3 * N + short}
    om = feed(sp, flips, 3 * N + short + 1)
    assert REV_TOLERANCE == 0.25
    assert om[2 * N + short] == pytest.approx(TWO_PI / (short * DT))
    assert sp.events == [] and sp.inconsistent_edges == 0
    assert not math.isnan(om[-1])
