"""The 1/rev source and the hub clock, as timelines."""

import math

import pytest
import simpy

from latency_model.components.hub_clock import HubClock
from latency_model.components.rev_source import RevSource
from latency_model.components.specs import ClockSpec
from latency_model.rotor_speed import RotorSpeed


def clock_log(breakpoints, t_end, n=64, timer_hz=4.6e6, warm=True, **kw):
    rs = RotorSpeed(breakpoints)
    env = simpy.Environment()
    log = []
    warm_start = None
    first = rs.next_edge_at_or_after(0.0)
    if warm and math.isfinite(first):
        p = rs.rev_period_before(first)
        warm_start = (first - p, p)
    spec = ClockSpec(samples_per_rev=n, timer_hz=timer_hz, fallback_hz=kw.get("fallback_hz", 140.0),
                     lost_pulse_factor=kw.get("lost", 1.5), min_rpm=kw.get("min_rpm", 30.0), warm_start=warm_start)
    clk = HubClock(env, spec, lambda k, rev, locked: log.append((env.now, k, rev, locked)))
    RevSource(env, rs, clk.edge, t_end)
    env.run(until=t_end)
    return log, clk


def test_constant_speed_edges():
    rs = RotorSpeed([(0.0, 300.0)])
    assert rs.next_edge_at_or_after(0.0) == 0.0
    assert rs.next_edge_after(0.0) == pytest.approx(0.2)
    assert rs.rev_period_before(0.0) == pytest.approx(0.2)


def test_ramp_edges_land_on_whole_revolutions():
    rs = RotorSpeed([(0.0, 300.0), (1.0, 360.0)])
    t = 0.0
    for k in range(1, 6):
        t = rs.next_edge_after(t)
        assert rs.psi(t) == pytest.approx(2 * math.pi * k, abs=1e-9)
    assert rs.omega(0.5) == pytest.approx(330 * 2 * math.pi / 60)


def test_locked_clock_timeline_at_300_rpm():
    log, clk = clock_log([(0.0, 300.0)], 0.4)
    times = [t for t, *_ in log]
    # 920,000 ticks per rev at 4.6 MHz divide evenly by 64: 3.125 ms exactly.
    assert len(times) == 128
    assert all(abs(b - a - 3.125e-3) < 1e-12 for a, b in zip(times, times[1:]))
    assert [k for _, k, _, _ in log[:3]] == [0, 1, 2]
    assert log[64][1] == 0 and log[64][0] == pytest.approx(0.2)


def test_integer_division_of_the_period_quantises_the_sample_interval():
    rpm = 287.0
    log, clk = clock_log([(0.0, rpm)], 2.0)
    period_ticks = math.floor(60 / rpm * 4.6e6)
    sub_s = (period_ticks // 64) / 4.6e6
    rev1 = [t for t, k, rev, _ in log if rev == 2]
    gaps = [b - a for a, b in zip(rev1, rev1[1:])]
    assert all(g == pytest.approx(sub_s, abs=1e-12) for g in gaps)
    # The last sample of a rev is followed by a longer gap up to the edge.
    edge_gap = 60 / rpm - 63 * sub_s
    assert edge_gap >= sub_s
    assert clk.sub_ticks == period_ticks // 64


def test_no_rotation_free_runs_at_fallback_rate():
    log, clk = clock_log([(0.0, 0.0)], 0.503)
    times = [t for t, *_ in log]
    assert all(not locked for *_, locked in log)
    assert len(times) == 71  # 0 .. 0.5 s at 140 Hz
    assert times[1] - times[0] == pytest.approx(1 / 140)


def test_spin_up_without_warm_start_locks_on_the_second_edge():
    log, clk = clock_log([(0.0, 300.0)], 0.45, warm=False)
    free = [t for t, k, rev, locked in log if not locked]
    locked = [t for t, k, rev, lk in log if lk]
    assert free[0] == 0.0 and max(free) < 0.2
    assert locked[0] == pytest.approx(0.2)


def test_lost_pulse_falls_back_then_relocks():
    # Rotor stops dead at 0.5 s (no more edges), restarts at 1.0 s.
    log, clk = clock_log([(0.0, 300.0), (0.5, 300.0), (0.5001, 0.0), (1.0, 0.0), (1.0001, 300.0)], 2.0)
    assert clk.lost_edges == 1
    free = [t for t, k, rev, locked in log if not locked]
    assert free and free[1] - free[0] == pytest.approx(1 / 140)
    assert log[-1][3]  # locked again by the end


def test_next_fire_s_is_where_the_clock_next_wakes():
    # Asked from within each trigger, next_fire_s is the instant of the clock's next
    # timeout: the next trigger, unless an edge comes first (then the edge's trigger).
    rs = RotorSpeed([(0.0, 300.0), (0.3, 420.0)])
    env = simpy.Environment()
    asked, fired = [], []
    spec = ClockSpec(samples_per_rev=16, timer_hz=4.6e6, fallback_hz=140.0, lost_pulse_factor=1.5,
                     min_rpm=30.0, warm_start=(-0.2, 0.2))

    def on_trigger(k, rev, locked):
        fired.append(env.now)
        asked.append(clk.next_fire_s())
    clk = HubClock(env, spec, on_trigger)
    rev = RevSource(env, rs, clk.edge, 0.6)
    env.run(until=0.6)
    assert len(fired) > 40
    edges = set(rev.edges_s)
    for t_ask, t_next in zip(asked, fired[1:]):
        if t_next in edges:
            assert t_next <= t_ask  # an edge came first
        else:
            assert t_next == t_ask  # bit for bit


def test_the_rev_source_is_unsettled_only_while_an_edge_has_follow_ups_to_schedule():
    # A doubled edge: the second is scheduled only after the first is handed on, so the
    # first's handler sees the source unsettled; a plain edge, or the second, settled.
    rs = RotorSpeed([(0.0, 300.0)])
    env = simpy.Environment()
    seen = []
    rev = RevSource(env, rs, lambda t: seen.append((t, rev.settled)), 0.5)
    env.run(until=0.1)
    rev.add_extra_edges(lambda t: (1e-3,))
    env.run(until=0.5)
    assert seen[0] == (0.0, True)
    later = seen[1:]
    assert [s for _, s in later] == [False, True] * (len(later) // 2) and len(later) == 4
    assert rev.settled


def _wired_clock(rs, t_end, *, wired, hook_at=None, keep=None):
    """A clock on a rev source, with the lost-pulse shortcut wired as the model does (or not);
    ``keep`` added as an edge filter at ``hook_at`` (mid-run). Returns the trigger log, the
    clock and the number of timeouts made."""
    env = simpy.Environment()
    made = []
    timeout = env.timeout
    env.timeout = lambda delay, value=None: made.append(delay) or timeout(delay, value)
    log = []
    p = rs.rev_period_before(0.0)
    spec = ClockSpec(samples_per_rev=64, timer_hz=4.6e6, fallback_hz=140.0, lost_pulse_factor=1.5, min_rpm=30.0,
                     warm_start=(-p, p))
    clk = HubClock(env, spec, lambda k, rev, locked: log.append((env.now, k, rev, locked)))
    rev = RevSource(env, rs, clk.edge, t_end)
    if wired:
        clk.sure_edge_s, rev.on_unsure = rev.sure_edge_s, clk.edges_unsure
    if hook_at is not None:
        env.run(until=hook_at)
        rev.add_edge_filter(keep)
    env.run(until=t_end)
    return log, clk, len(made)


@pytest.mark.parametrize("profile", [[(0.0, 300.0)], [(0.0, 300.0), (0.5, 360.0), (0.9, 200.0)]])
def test_a_lost_pulse_deadline_the_next_edge_supersedes_is_not_made_and_nothing_else_changes(profile):
    rs = RotorSpeed(profile)
    plain, c0, n0 = _wired_clock(rs, 1.5, wired=False)
    wired, c1, n1 = _wired_clock(rs, 1.5, wired=True)
    assert wired == plain  # every trigger, bit for bit
    assert (c1.lost_edges, c1.short_revs, c1.triggers) == (c0.lost_edges, c0.short_revs, c0.triggers)
    assert n1 < n0  # the superseded timeouts were not made


@pytest.mark.parametrize("hook_at", [0.59, 0.5999, 0.61])
def test_a_hook_added_while_a_deadline_is_left_out_makes_it_at_its_own_instant(hook_at):
    # Edges stop from 0.55 s on: the hub clock's lost-pulse deadline after the last edge (0.4 s,
    # 0.4 + 1.5 x 0.2 = 0.7 s) fires, and the clock free-runs, whether it was made at once or
    # only when the filter came (after the rev's last sample, before the edge it drops).
    rs = RotorSpeed([(0.0, 300.0)])
    keep = lambda t: t < 0.55  # noqa: E731
    plain, c0, _ = _wired_clock(rs, 1.2, wired=False, hook_at=hook_at, keep=keep)
    wired, c1, _ = _wired_clock(rs, 1.2, wired=True, hook_at=hook_at, keep=keep)
    assert c0.lost_edges == 1 and wired == plain
    assert any(k == -1 for _, k, _, _ in wired)  # free-running after the lost pulse
