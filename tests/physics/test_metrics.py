"""The metrics' order statistics: :func:`median` and :func:`percentile` give numpy's numbers bit for bit."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from latency_model.physics.metrics import median, percentile


def _same(a: float, b: float) -> bool:
    """Equal bit for bit: NaN equal to NaN, 0.0 not equal to -0.0."""
    return (math.isnan(a) and math.isnan(b)) or (a == b and math.copysign(1.0, a) == math.copysign(1.0, b))


def _samples():
    rng = np.random.default_rng(20111)
    for n in [*range(1, 24), 64, 1000, 1001, 9599, 9600]:
        for _ in range(40):
            x = rng.standard_normal(n) * 10.0 ** rng.integers(-6, 6)
            if rng.random() < 0.3:
                x = np.round(x, 1)  # ties, and zeros
            if rng.random() < 0.2:
                x = np.where(x == 0, -0.0, x)  # signed zeros: numpy's mean sums from +0.0
            if rng.random() < 0.05:
                x[rng.integers(n)] = np.nan
            yield x
    yield from (np.array(v) for v in ([-0.0], [-0.0, -0.0], [0.0, -0.0, -0.0], [1.0], [np.inf, 1.0],
                                      [-np.inf, 2.0, 3.0]))


def test_median_is_numpys():
    for x in _samples():
        assert _same(median(x), float(np.median(x))), x


@pytest.mark.parametrize("q", [0, 1, 25, 50, 99, 99.9, 100])
def test_percentile_is_numpys(q):
    for x in _samples():
        with np.errstate(invalid="ignore"):  # numpy's lerp warns on infinite values (inf - inf); ours is quiet
            expected = float(np.percentile(x, q))
        assert _same(percentile(x, q), expected), (q, x)


@pytest.mark.parametrize("q", [-0.1, 100.1, float("nan")])
def test_a_percentile_outside_0_to_100_is_refused_as_numpy_refuses_it(q):
    with pytest.raises(ValueError):
        np.percentile([1.0, 2.0], q)
    with pytest.raises(ValueError, match="allowed: 0 to 100"):
        percentile([1.0, 2.0], q)


def test_no_values_is_nan():
    assert math.isnan(median([])) and math.isnan(percentile([], 99))


def test_known_answers():
    assert median([3.0, 1.0, 2.0]) == 2.0 and median([4.0, 1.0, 3.0, 2.0]) == 2.5
    assert percentile([1.0, 2.0, 3.0, 4.0, 5.0], 75) == 4.0  # virtual index 3: the fourth value
    assert percentile([0.0, 10.0], 99) == pytest.approx(9.9, rel=1e-15)


def test_numpy_ma_not_loaded():
    # The point of these two: numpy.median and numpy.percentile import numpy.ma; these do not.
    code = ("import sys; from latency_model.physics.metrics import median, percentile; "
            "median([1.0, 2.0]); percentile([1.0, 2.0, 3.0], 99); print('numpy.ma' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"
