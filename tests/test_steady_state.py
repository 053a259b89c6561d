"""The locked clock's steady state: the short path (no carry-over) is the recursion's numbers, bit for bit."""

import dataclasses

from hypothesis import given
from hypothesis import strategies as st

from latency_model.steady_state import locked_regime, periodic_regime


@given(st.integers(1, 4096), st.floats(1e-4, 5e-3), st.floats(0.0, 1.0), st.floats(0.5, 1.3), st.floats(0.0, 0.2),
       st.floats(0.8, 1.0))
def test_locked_regime_is_periodic_regime_of_its_intervals(n, interval, longer, cycle, ready, hub):
    last = interval * (1.0 + longer)
    c = interval * cycle
    args = (c, c * hub, c * ready)
    fast = locked_regime(*args, interval_s=interval, last_interval_s=last, samples_per_rev=n)
    assert dataclasses.astuple(fast) == dataclasses.astuple(periodic_regime(*args, [interval] * (n - 1) + [last]))


def test_a_carry_over_takes_the_recursion():
    # C - r > T: each frame's hub packet waits for the slipring, absorbed by the long last interval
    s = locked_regime(1.1e-3, 0.9e-3, 0.05e-3, interval_s=1e-3, last_interval_s=2e-3, samples_per_rev=4)
    assert s == periodic_regime(1.1e-3, 0.9e-3, 0.05e-3, [1e-3] * 3 + [2e-3])
    assert s.carry_over_s > 0 and s.binding == "slipring_carry_over"
