"""latency_model.dsp against the scipy.signal calls it stands in for (the run path does
not import scipy.signal; these tests do)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import signal

from latency_model import dsp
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


@settings(max_examples=80, deadline=None)
@given(m=st.integers(0, 300), n=st.integers(0, 400), seed=st.integers(0, 2**31 - 1), ties=st.booleans())
def test_right_index_is_searchsorted(m, n, seed, ties):
    """The merge lookup of the delay fits gives searchsorted's integers, ties included."""
    from latency_model.delay.fit import right_index

    rng = np.random.default_rng(seed)
    knots = np.sort(rng.uniform(0.0, 1.0, m))
    u = np.sort(rng.uniform(-0.1, 1.1, n))
    if ties and m and n:
        u[rng.integers(0, n, max(1, n // 5))] = knots[rng.integers(0, m, max(1, n // 5))]
        knots = np.sort(np.concatenate([knots, knots[: m // 3]]))  # repeated knots
        u = np.sort(u)
    assert np.array_equal(right_index(knots, u), np.searchsorted(knots, u, side="right"))


@pytest.mark.parametrize("T_s", [None, 0.0, 1.6e-3, 0.02])
def test_model_fit_jacobian_is_the_residuals_derivative(T_s):
    """The analytic Jacobian of the CIFER residuals against central differences."""
    from latency_model.delay.fit import loes_response, pure_delay_response
    from latency_model.delay.models import _jacobian, _residuals

    rng = np.random.default_rng(1)
    f = np.geomspace(0.2, 15.0, 60)
    W = rng.uniform(0.2, 1.0, f.size)
    H = 0.98 * np.exp(-2j * np.pi * f * 4.4e-3) * (1 + 0.02 * rng.standard_normal(f.size))
    p = np.array([1.01, 4.1e-3] + ([] if T_s is None else [T_s]))

    def r(q):
        model = pure_delay_response(f, q[0], q[1]) if T_s is None else loes_response(f, *q)
        return _residuals(H, W, model)

    J = _jacobian(f, W, p[0], None if T_s is None else p[2])
    for i in range(p.size):
        e = np.zeros(p.size)
        e[i] = 1e-6 * max(abs(p[i]), 1e-3)
        num = (r(p + e) - r(p - e)) / (2 * e[i])
        np.testing.assert_allclose(J[:, i], num, rtol=1e-5, atol=1e-6 * np.max(np.abs(num)) + 1e-12)


def test_next_fast_len_is_scipys():
    from scipy import fft as sfft

    from latency_model.dsp import next_fast_len

    for n in list(range(1, 3000)) + [10007, 65537, 999983, 2**20 + 1]:
        assert next_fast_len(n) == sfft.next_fast_len(n, real=True), n


def test_first_order_recursion_is_linear_in_time_and_memory():
    """A million complex steps (a long fit record, a long first flap block): the carries
    between blocks recurse, so memory stays a few times the input's."""
    import tracemalloc

    rng = np.random.default_rng(3)
    n = 1_000_000
    lam = 0.9995 * np.exp(0.01j)
    u = rng.standard_normal(n) + 1j * rng.standard_normal(n)
    ref = signal.lfilter([1.0], [1.0, -lam], u, zi=[lam * 0.3])[0]
    tracemalloc.start()
    got = first_order_recursion(lam, u, 0.3)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 6 * u.nbytes
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-10 * np.max(np.abs(ref)))


def test_the_kept_toeplitz_matrices_are_those_of_the_pole_bit_for_bit():
    """Poles one bit apart get their own matrices (a cache keyed by value would give the neighbour's), and
    the kept arrays cannot be written to."""
    lam = 0.9 + 0.3j
    near = complex(np.nextafter(lam.real, 1.0), lam.imag)
    u = np.ones(64)
    for pole in (lam, near, lam):
        z = first_order_recursion(pole, u, 0.0)
        ref = np.empty(64, dtype=complex)
        acc = 0.0
        for k in range(64):  # the block's response from its Toeplitz row: sum of pole**j, j <= k
            acc = acc + pole ** k if k else 1.0 + 0j
            ref[k] = acc
        np.testing.assert_allclose(z, ref, rtol=1e-13)
    p, T = dsp._toeplitz(near, 64, complex)
    assert p[1] == near and not T.flags.writeable and not p.flags.writeable
    assert dsp._toeplitz(lam, 64, complex)[0][1] == lam
