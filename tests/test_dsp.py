"""latency_model.dsp against the scipy.signal calls it stands in for (the run path does
not import scipy.signal; these tests do)."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy import signal

from latency_model.dsp import correlate_full, decimate_fir, first_order_recursion, hann_periodic


@settings(max_examples=60, deadline=None)
@given(n=st.integers(1, 700), block=st.integers(1, 90), r=st.floats(0.0, 1.0), ang=st.floats(-3.1, 3.1),
       seed=st.integers(0, 2**31 - 1), tail=st.integers(1, 3))
def test_first_order_recursion_is_lfilter(n, block, r, ang, seed, tail):
    rng = np.random.default_rng(seed)
    lam = r * np.exp(1j * ang)
    u = rng.standard_normal((n, tail)) + 1j * rng.standard_normal((n, tail))
    z0 = rng.standard_normal(tail) + 1j * rng.standard_normal(tail)
    ref = signal.lfilter([1.0], [1.0, -lam], u, axis=0, zi=(lam * z0)[None, :])[0]
    got = first_order_recursion(lam, u, z0, block=block)
    scale = max(1.0, np.max(np.abs(ref)))
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12 * scale * np.sqrt(n))


def test_first_order_recursion_real_and_loop():
    # a plain loop, the definition
    lam, u, z = 0.97, np.sin(np.arange(300) / 7.0), -0.25
    ref = []
    for v in u:
        z = lam * z + v
        ref.append(z)
    got = first_order_recursion(lam, u, -0.25)
    assert got.dtype == float
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-13)


@pytest.mark.parametrize("n", [16, 17, 256, 1001])
def test_hann_periodic_is_scipy(n):
    np.testing.assert_allclose(hann_periodic(n), signal.windows.hann(n, sym=False), rtol=0, atol=1e-15)


@pytest.mark.parametrize("q", [2, 3, 4, 8, 13])
@pytest.mark.parametrize("n", [50, 401, 4096, 4099])
def test_decimate_fir_is_scipy(q, n):
    rng = np.random.default_rng(q * 1000 + n)
    x = np.cumsum(rng.standard_normal(n)) + np.sin(np.arange(n) / 9.0)
    ref = signal.decimate(x, q, ftype="fir", zero_phase=True)
    got = decimate_fir(x, q)
    assert got.shape == ref.shape
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12 * np.max(np.abs(x)))


@pytest.mark.parametrize("n", [1, 2, 7, 100, 1023])
def test_correlate_full_is_scipy(n):
    rng = np.random.default_rng(n)
    a, b = rng.standard_normal(n), rng.standard_normal(n)
    ref = signal.correlate(a, b, mode="full", method="direct")
    np.testing.assert_allclose(correlate_full(a, b), ref, rtol=0, atol=1e-11 * n)
    assert np.array_equal(signal.correlation_lags(n, n, mode="full"), np.arange(-(n - 1), n))
