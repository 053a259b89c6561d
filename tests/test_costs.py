"""The work estimate: its closed form at a constant speed is the trapezoid loop's number, exactly."""

import math

from hypothesis import given
from hypothesis import strategies as st

from latency_model import costs
from latency_model.scenario import from_dict

MIN_RPM, FALLBACK_HZ = 131.6, 140.5

constant = st.fixed_dictionaries({
    "rpm": st.one_of(st.sampled_from([250.0, 300.0, 320.0, 60.0, 131.6]), st.floats(10.0, 3000.0)),
    "spr": st.one_of(st.sampled_from([16, 32, 48, 64, 96, 128]), st.integers(1, 4096)),
    # whole seconds and their halves give a whole number of samples, where the loop's rounding matters
    "duration_s": st.one_of(st.sampled_from([0.5, 1.0, 0.95, 30.0, 3600.0]), st.floats(0.001, 3600.0)),
    "extra": st.lists(st.floats(0.0, 4000.0), max_size=3),
})


@given(constant)
def test_the_closed_form_at_constant_speed_is_the_loops_value(c):
    t_end = c["duration_s"] + 0.05
    bps = [(0.0, c["rpm"])] + [(t, c["rpm"]) for t in sorted(set(c["extra"])) if t > 0]
    closed = costs._integrate_constant(bps, t_end, c["spr"], MIN_RPM, FALLBACK_HZ)
    assert closed == costs._integrate_schedule(bps, t_end, c["spr"], MIN_RPM, FALLBACK_HZ)


def test_a_whole_number_of_samples_is_the_loops_count_not_the_products():
    # 64 x 5 Hz x 1.05 s = 336 samples: the product is whole, the loop's sum is not quite.
    bps, t_end = [(0.0, 300.0)], 1.05
    loop = costs._integrate_schedule(bps, t_end, 64, MIN_RPM, FALLBACK_HZ)
    assert costs._integrate_constant(bps, t_end, 64, MIN_RPM, FALLBACK_HZ) == loop
    assert costs._ceil_of(64 * 5.0 * t_end) is None  # the case the exact replay is for
    assert loop[0] in (337, 338)


def test_a_varying_speed_keeps_the_loop():
    bps = [(0.0, 200.0), (0.5, 300.0)]
    assert costs._integrate_constant(bps, 1.05, 64, MIN_RPM, FALLBACK_HZ) is None
    scn = from_dict({"duration_s": 1.0, "flap": {"enabled": False},
                     "rotor": {"rpm_profile": [[0.0, 200.0], [0.5, 300.0]]}})
    frames, revs = costs._integrate_schedule(scn.rotor.breakpoints(), 1.05, scn.clock.samples_per_rev,
                                             scn.clock.min_rpm, scn.clock.fallback_hz)
    est = costs.estimate(scn)
    assert est.frames == frames and est.events == costs.EVENTS_PER_FRAME * frames + revs + 1
    # the ramp's mean speed: (200 + 300) / 2 over 0.5 s, then 300 rpm for 0.55 s
    assert revs == math.ceil((250.0 * 0.5 + 300.0 * 0.55) / 60.0)
