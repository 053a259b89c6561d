"""The few filters the run path needs, in NumPy, checked against ``scipy.signal``.

``scipy.signal`` is the library for these, and the tests compare every function here
with it (``tests/test_dsp.py``). The run path does not import it: importing
``scipy.signal`` alone takes about 0.7 s and 25 MiB on the 2-core reference machine
(it pulls in ``scipy.stats`` and ``scipy.interpolate``), more than the whole delay
analysis of the paper's 30 s run. Each function below is what the named
``scipy.signal`` call computes, written with NumPy's own building blocks (``np.sinc``,
``np.hamming``, ``np.hanning``, ``np.convolve``), and agrees with it to rounding.

* :func:`first_order_recursion`: ``z[i] = λ z[i−1] + u[i]``, as ``lfilter([1], [1, −λ], u,
  zi=[λ z₋₁])``, in blocks (a small lower-triangular Toeplitz product per block and a
  carry between blocks), stable for ``|λ| ≤ 1``.
* :func:`hann_periodic`: ``scipy.signal.windows.hann(n, sym=False)``.
* :func:`decimate_fir`: ``scipy.signal.decimate(x, q, ftype="fir", zero_phase=True)``.
* :func:`correlate_full`: ``scipy.signal.correlate(a, b, mode="full", method="fft")``.
* :func:`next_fast_len`: ``scipy.fft.next_fast_len(n, real=True)``, the FFT sizes the
  analysis uses with ``numpy.fft`` (the same pocketfft as ``scipy.fft``; importing
  ``scipy.fft`` costs 0.25 s).
"""

from __future__ import annotations

import functools

import numpy as np

#: Steps per block of :func:`first_order_recursion` (a BLOCK × BLOCK product per block).
BLOCK = 64


def first_order_recursion(lam, u, z_init, block: int = BLOCK) -> np.ndarray:
    """``z[i] = lam · z[i−1] + u[i]`` along the first axis of ``u``, from ``z[−1] = z_init``.

    What ``scipy.signal.lfilter([1.0], [1.0, -lam], u, axis=0, zi=[lam * z_init])[0]``
    computes. Within each block of ``block`` steps the response to the block's inputs is
    one product with the lower-triangular Toeplitz matrix of ``lam**k`` (only non-negative
    powers, so it is stable for ``|lam| <= 1``); the state carried into a block adds
    ``lam**(k+1)`` times it, and the carries are the same recursion over the blocks' ends
    with the pole ``lam**block`` (recursively), so time and memory are linear in ``n``.

    Parameters
    ----------
    lam : complex or float
        The pole of the recursion [-].
    u : array_like, shape (n, ...)
        Inputs, recursed along axis 0.
    z_init : array_like, shape (...)
        The state before the first input, ``z[−1]``.
    block : int
        Steps per block [-], ≥ 1; default :data:`BLOCK`. The result does not depend on
        it beyond rounding; it trades the ``block²`` product against Python-level steps.

    Returns
    -------
    numpy.ndarray
        ``z``, shape of ``u`` (complex if ``lam``, ``u`` or ``z_init`` is).

    Examples
    --------
    >>> z = first_order_recursion(0.5, np.ones(4), 0.0)
    >>> z.tolist()
    [1.0, 1.5, 1.75, 1.875]
    """
    u = np.asarray(u)
    n = u.shape[0]
    dtype = np.result_type(u, np.asarray(lam), np.asarray(z_init), float)
    tail = u.shape[1:]
    out = np.empty(u.shape, dtype=dtype)
    if n == 0:
        return out
    L = min(int(block), n)
    if L == 1:  # blocks of one step: the recursion itself
        z = np.broadcast_to(np.asarray(z_init, dtype=dtype), tail).copy()
        for k in range(n):
            z = lam * z + u[k]
            out[k] = z
        return out
    p, T = _toeplitz(lam, L, dtype)
    n_full = (n // L) * L
    flat = u.reshape(n, -1)
    resp = np.empty((n, flat.shape[1]), dtype=dtype)
    if n_full:
        blocks = flat[:n_full].reshape(n // L, L, -1)
        resp[:n_full] = np.matmul(T, blocks).reshape(n_full, -1)
    if n_full < n:
        r = n - n_full
        resp[n_full:] = T[:r, :r] @ flat[n_full:]
    z0 = np.broadcast_to(np.asarray(z_init, dtype=dtype), tail).reshape(-1)
    # The state carried into block b (the end of block b − 1), C_b = λ^L C_{b−1} + e_{b−1}
    # with e_j the zero-state response at the end of block j and C_0 = z0: the same
    # recursion one level up, with the pole λ^L (so the cost stays linear in n).
    nblk = -(-n // L)
    carry = np.empty((nblk, z0.size), dtype=dtype)
    carry[0] = z0
    if nblk > 1:
        carry[1:] = first_order_recursion(p[L], resp[L - 1:n_full:L][:nblk - 1], z0, block)
    flat_out = out.reshape(n, -1)
    grow = p[1:, None]
    for_full = resp[:n_full].reshape(n // L, L, -1) + grow[None, :, :] * carry[:n // L, None, :]
    flat_out[:n_full] = for_full.reshape(n_full, -1)
    if n_full < n:
        r = n - n_full
        flat_out[n_full:] = resp[n_full:] + grow[:r] * carry[-1]
    return out


#: Poles (with block length and type) whose Toeplitz matrices :func:`_toeplitz` keeps: at most
#: 64 × 64 complex (64 KiB) each [-].
TOEPLITZ_ENTRIES = 16


def _toeplitz(lam, L: int, dtype) -> tuple:
    """``(p, T)`` of :func:`first_order_recursion`'s blocks of ``L`` steps: the powers
    ``lam**0 .. lam**L`` and the ``L × L`` lower-triangular Toeplitz matrix of ``lam**k`` as
    ``dtype``, kept for the last few poles (a run recurses with the same few poles, and
    making the matrix was a fifth of the function's cost). The arrays are shared: read-only."""
    lam_arr = np.asarray(lam)
    return _toeplitz_of(lam_arr.dtype.str, lam_arr.tobytes(), L, np.dtype(dtype).str)  # the pole bit for bit


@functools.lru_cache(maxsize=TOEPLITZ_ENTRIES)
def _toeplitz_of(lam_dtype: str, lam_bytes: bytes, L: int, dtype: str) -> tuple:
    lam = np.frombuffer(lam_bytes, dtype=lam_dtype)[0]
    p = lam ** np.arange(L + 1, dtype=float)  # lam^0 .. lam^L
    i = np.arange(L)
    T = np.where(i[:, None] >= i[None, :], p[np.abs(i[:, None] - i[None, :])], 0.0).astype(dtype)
    p.flags.writeable = T.flags.writeable = False
    return p, T


def hann_periodic(n: int) -> np.ndarray:
    """The periodic Hann window of ``n`` points, ``scipy.signal.windows.hann(n, sym=False)``:
    ``0.5 − 0.5 cos(2π k / n)``, the symmetric window of ``n + 1`` points without its last
    (``np.hanning``)."""
    return np.hanning(n + 1)[:-1]


def decimate_fir(x, q: int) -> np.ndarray:
    """Low-pass and keep every ``q``-th sample, with no delay:
    ``scipy.signal.decimate(x, q, ftype="fir", zero_phase=True)``.

    The filter is ``scipy.signal.firwin(20 q + 1, 1/q, window="hamming")``, a windowed sinc
    normalised to unit DC gain (``np.sinc``, ``np.hamming``); ``decimate`` then applies it
    with ``resample_poly(x, 1, q, window=h)``: the full convolution with zero padding, its
    group delay of ``10 q`` samples removed, every ``q``-th sample from the first.

    Parameters
    ----------
    x : array_like, shape (n,)
        Uniformly sampled signal, in any unit (the output has the same).
    q : int
        Decimation factor [-], ≥ 1 (1 or less returns a copy of ``x``).

    Returns
    -------
    numpy.ndarray, shape (ceil(n / q),)
        The filtered signal at every ``q``-th sample, aligned with ``x[::q]`` (no delay).
    """
    x = np.asarray(x, dtype=float)
    q = int(q)
    if q <= 1:
        return x.copy()
    half = 10 * q
    m = np.arange(2 * half + 1) - half
    h = np.sinc(m / q) / q * np.hamming(2 * half + 1)
    h /= h.sum()
    full = np.convolve(x, h)  # length n + 2 half
    n_out = -(-x.size // q)
    return full[half:half + x.size:q][:n_out].copy()


def next_fast_len(n: int) -> int:
    """The smallest ``m >= n`` whose prime factors are 2, 3 and 5 (a fast real FFT size),
    as ``scipy.fft.next_fast_len(n, real=True)`` gives it.

    Examples
    --------
    >>> [next_fast_len(n) for n in (1, 7, 11, 97, 1001)]
    [1, 8, 12, 100, 1024]
    """
    n = max(int(n), 1)
    best = 1 << (n - 1).bit_length()  # a power of two is a candidate
    p5 = 1
    while p5 < best:
        p35 = p5
        while p35 < best:
            q = -(-n // p35)  # ceil(n / p35): the power of two must reach it
            best = min(best, p35 * (1 << (q - 1).bit_length()))
            p35 *= 3
        p5 *= 5
    return best


def correlate_full(a, b) -> np.ndarray:
    """Full cross-correlation by FFT, ``scipy.signal.correlate(a, b, mode="full", method="fft")``.

    Parameters
    ----------
    a, b : array_like, shape (n,)
        Real signals of equal length ``n`` (same sample step).

    Returns
    -------
    numpy.ndarray, shape (2 n - 1,)
        ``c[k + n − 1] = Σ_m a[m + k] b[m]`` for lags ``k = −(n−1) … n−1`` [samples]; the
        peak is at ``k = +d`` when ``a`` lags ``b`` by ``d`` samples.

    Examples
    --------
    >>> c = correlate_full([0.0, 0.0, 1.0, 0.0], [0.0, 1.0, 0.0, 0.0])
    >>> int(np.argmax(c)) - 3
    1
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    n = a.size
    m = next_fast_len(2 * n - 1)
    c = np.fft.irfft(np.fft.rfft(a, m) * np.conj(np.fft.rfft(b, m)), m)
    # c[k] for k >= 0 at the start, negative lags wrapped to the end
    return np.concatenate([c[m - (n - 1):], c[:n]])
