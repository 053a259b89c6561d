"""The hub clock: its integer arithmetic (:mod:`latency_model.clock`) against closed forms,
and :class:`~latency_model.components.hub_clock.HubClock` as whole timelines.

The timelines use a 1 MHz timer (1 tick = 1 us), 4 samples per rev and scripted 1/rev
edges 10 ms apart (6000 rpm: 10,000 ticks, divided into 2,500-tick samples), so every
expected instant is a short sum. ``min_rpm = 4000`` makes a 15,000-tick reading no
rotation: a rev with its edge lost (20,000 ticks) does not lock the clock.
"""

from __future__ import annotations

import math

import pytest
import simpy

from latency_model.clock import TICK_TOLERANCE, max_period_ticks, sample_grid, timer_ticks
from latency_model.components.hub_clock import HubClock
from latency_model.components.specs import ClockSpec

TIMER_HZ = 1e6
N = 4
PERIOD = 0.01       # rev period [s]
SUB = 2500 / TIMER_HZ  # divided period [s]
FREE = 0.004        # free-running period [s] (fallback_hz = 250)
LOST = 1.5          # lost-pulse factor [rev]


def approx_log(log):
    return [tuple(pytest.approx(x, abs=1e-12) if isinstance(x, float) else x for x in row) for row in log]


# -- the arithmetic ---------------------------------------------------------------------
@pytest.mark.parametrize("t_s, timer_hz, ticks", [
    (0.0, 1e6, 0), (0.0025, 1e6, 2500), (0.0024999999, 1e6, 2499), (0.1, 143750.0, 14375),
    (14374.9999995 / 143750.0, 143750.0, 14375),  # a hair below a whole tick counts it
    (14374.99 / 143750.0, 143750.0, 14374),
])
def test_timer_ticks_floor_with_a_millionth_of_a_tick(t_s, timer_hz, ticks):
    assert timer_ticks(t_s, timer_hz) == ticks == math.floor(t_s * timer_hz + TICK_TOLERANCE)


@pytest.mark.parametrize("bits", [8, 12, 16])
def test_max_period_ticks_of_a_saturating_timer_is_its_full_count(bits):
    full = (1 << bits) - 1
    assert max_period_ticks(60 * 143750.0 / full, 143750.0) == full
    assert max_period_ticks(4000.0, TIMER_HZ) == 15000


@pytest.mark.parametrize("rpm, n, timer_hz, period_ticks, sub_ticks", [
    (300.0, 64, 143750.0, 28750, 449),     # 0.2 s exactly; 64 x 449 = 28736, remainder 14
    (420.0, 40, 143750.0, 20535, 513),     # 20535.71 ticks; 40 x 513 = 20520, remainder 15
    (287.0, 64, 4.6e6, 961672, 15026),     # 961672.47 ticks; 64 x 15026 = 961664, remainder 8
    (6000.0, 4, 1e6, 10000, 2500),         # divides evenly
])
def test_sample_grid_divides_the_floored_period_in_integers(rpm, n, timer_hz, period_ticks, sub_ticks):
    got = sample_grid(rpm, n, timer_hz)
    assert got[:2] == (period_ticks, sub_ticks)
    assert got[2] == sub_ticks / timer_hz
    # The last interval takes the remainder ticks and the fraction of a tick not counted.
    assert got[3] == pytest.approx((period_ticks - (n - 1) * sub_ticks) / timer_hz
                                   + (60.0 / rpm - period_ticks / timer_hz), abs=1e-15)


# -- the clock's timeline -----------------------------------------------------------------
def clock_timeline(edges_s, t_end_s, warm_start=(-PERIOD, PERIOD)):
    """The clock on scripted edges: the log of (who, what, env.now), and the clock."""
    env = simpy.Environment()
    log = []
    spec = ClockSpec(samples_per_rev=N, timer_hz=TIMER_HZ, fallback_hz=1 / FREE, lost_pulse_factor=LOST,
                     min_rpm=4000.0, warm_start=warm_start)
    clk = HubClock(env, spec, lambda k, rev, locked: log.append(("clock", (k, rev, locked), env.now)))

    def pickup():
        for t in edges_s:
            yield env.timeout(t - env.now)
            log.append(("rev", "edge", env.now))
            clk.edge(env.now)

    env.process(pickup())
    env.run(until=t_end_s)
    return log, clk


def rev_samples(edge_s, rev, sub_s=SUB, n=N):
    return [("clock", (k, rev, True), edge_s + k * sub_s) for k in range(n)]


def test_a_locked_clock_takes_n_samples_a_rev_from_the_divided_period():
    # The second rev is 10,001 ticks: 10001 // 4 = 2500, the same interval; its last
    # interval takes the remainder.
    e1, e2 = 0.0, 0.010001
    log, clk = clock_timeline([e1, e2, e2 + 0.010001], 0.024)
    assert log == approx_log([("rev", "edge", e1), *rev_samples(e1, 1),
                              ("rev", "edge", e2), *rev_samples(e2, 2),
                              ("rev", "edge", e2 + 0.010001), *rev_samples(e2 + 0.010001, 3)[:2]])
    assert (clk.triggers, clk.short_revs, clk.lost_edges, clk.period_ticks) == (10, 0, 0, 10001)


def test_a_short_rev_drops_its_pending_samples_and_restarts_on_the_edge():
    # The rotor speeds up: the edge at 6 ms comes before sample 3 (7.5 ms); the new rev
    # divides 6,000 ticks into 1,500-tick samples.
    log, clk = clock_timeline([0.0, 0.006, 0.012], 0.0155)
    fast = 1500 / TIMER_HZ
    assert log == approx_log([("rev", "edge", 0.0), *rev_samples(0.0, 1)[:3],
                              ("rev", "edge", 0.006), *rev_samples(0.006, 2, fast),
                              ("rev", "edge", 0.012), *rev_samples(0.012, 3, fast)[:3]])
    assert (clk.short_revs, clk.sub_ticks) == (1, 1500)


def test_a_lost_pulse_free_runs_from_the_deadline_then_relocks_at_the_second_edge_back():
    # Edges at 0 and 10 ms, then none at 20 and 30 ms: the deadline is 1.5 revs after the
    # last edge (25 ms); free-running every 4 ms from there. The edge at 40 ms reads
    # 30,000 ticks (no rotation): still free; the one at 50 ms reads 10,000 and locks.
    log, clk = clock_timeline([0.0, 0.01, 0.04, 0.05], 0.054)
    deadline = 0.01 + LOST * PERIOD
    free = [("clock", (-1, 2, False), deadline + j * FREE) for j in range(7)]  # 25 .. 49 ms
    assert log == approx_log([("rev", "edge", 0.0), *rev_samples(0.0, 1),
                              ("rev", "edge", 0.01), *rev_samples(0.01, 2),
                              *free[:4], ("rev", "edge", 0.04), *free[4:],
                              ("rev", "edge", 0.05), *rev_samples(0.05, 3)[:2]])
    assert (clk.lost_edges, clk.short_revs, clk.locked) == (1, 0, True)


def test_a_cold_clock_free_runs_until_two_edges_give_a_period():
    log, clk = clock_timeline([0.005, 0.015], 0.02, warm_start=None)
    assert log == approx_log([("clock", (-1, -1, False), 0.0), ("clock", (-1, -1, False), FREE),
                              ("rev", "edge", 0.005), ("clock", (-1, -1, False), 2 * FREE),
                              ("clock", (-1, -1, False), 3 * FREE), ("rev", "edge", 0.015),
                              *rev_samples(0.015, 0)[:2]])
