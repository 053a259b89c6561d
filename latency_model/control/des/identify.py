"""Closed-loop poles from a time response of the flap model (free decay after a burst).

**Matrix pencil** (Hua & Sarkar, IEEE Trans. ASSP 38(5), 1990): for a uniformly sampled
``y_k = Σ_i a_i z_i^k``, the Hankel matrix of the samples has rank M; the pencil of its two
shifted sub-matrices (after a rank-M SVD truncation) has eigenvalues ``z_i``, and the poles are
``s_i = ln(z_i)/Δt`` [rad/s]. Noise-free and linear (the bypass loop), it returns the poles to
working precision; on the discrete-event loop it is a low-order fit of what is, strictly, a
sampled and jittered system: the least-damped oscillatory mode dominates the late free decay
and is what it reports.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, kw_only=True)
class IdentifiedModes:
    """Poles and amplitudes of a fitted sum of exponentials.

    Attributes
    ----------
    poles_rad_s : numpy.ndarray
        s_i [rad/s].
    amplitudes : numpy.ndarray
        a_i at the window's start [unit of y].
    window_s : tuple of float
        The fitted window [s].
    residual : float
        RMS of the fit's residual over RMS of the data [-].
    """

    poles_rad_s: np.ndarray
    amplitudes: np.ndarray
    window_s: tuple
    residual: float

    def dominant(self, band_hz=(1.0, 100.0)) -> complex:
        """The oscillatory pole (Im > 0) in ``band_hz`` [Hz] carrying the most energy in the window."""
        p, a = self.poles_rad_s, self.amplitudes
        T = self.window_s[1] - self.window_s[0]
        f = p.imag / (2 * math.pi)
        sel = np.nonzero((f >= band_hz[0]) & (f <= band_hz[1]))[0]
        if sel.size == 0:
            raise ValueError(f"no oscillatory mode between {band_hz[0]:g} and {band_hz[1]:g} Hz in the response")

        def energy(i):
            r = 2 * p[i].real * T
            g = T if abs(r) < 1e-12 else (math.expm1(r) / (2 * p[i].real))
            return abs(a[i]) ** 2 * g

        return complex(p[max(sel, key=energy)])


def matrix_pencil(t_s, y, order: int, *, pencil: int | None = None) -> IdentifiedModes:
    """Fit ``y(t) = Σ a_i e^{s_i (t − t_0)}`` with ``order`` terms (matrix pencil).

    Parameters
    ----------
    t_s : array_like
        Uniform sample instants [s].
    y : array_like
        Samples (real).
    order : int
        M, the number of exponentials (a real mode counts 1, an oscillatory one 2, a constant 1).
    pencil : int, optional
        Pencil parameter L (default N/3).

    Examples
    --------
    >>> t = np.arange(400) * 1e-3
    >>> y = 0.3 + np.exp(-2.0 * t) * np.cos(60.0 * t)
    >>> m = matrix_pencil(t, y, 3)
    >>> s = m.dominant()
    >>> print(f"{s.real:.6f} {s.imag:.6f}")
    -2.000000 60.000000
    """
    t = np.asarray(t_s, dtype=float)
    y = np.asarray(y, dtype=float)
    n = y.size
    dt = (t[-1] - t[0]) / (n - 1)
    L = pencil or n // 3
    if not order < L < n - order:
        raise ValueError(f"matrix_pencil: {n} samples are too few for order {order}")
    H = np.lib.stride_tricks.sliding_window_view(y, L + 1)  # (n - L, L + 1)
    _, _, Vh = np.linalg.svd(H, full_matrices=False)
    V = Vh[:order].conj().T  # (L + 1, M)
    V1, V2 = V[:-1], V[1:]
    z = np.linalg.eigvals(np.linalg.pinv(V1) @ V2)
    s = np.log(z.astype(complex)) / dt
    Z = z[None, :] ** np.arange(n)[:, None]
    a, *_ = np.linalg.lstsq(Z, y.astype(complex), rcond=None)
    res = float(np.sqrt(np.mean(np.abs(Z @ a - y) ** 2)) / max(np.sqrt(np.mean(y * y)), 1e-300))
    return IdentifiedModes(poles_rad_s=s, amplitudes=a, window_s=(float(t[0]), float(t[-1])), residual=res)


def free_decay(flap, blade: int, t0_s: float, t1_s: float, *, order: int, decimate: int = 4) -> IdentifiedModes:
    """:func:`matrix_pencil` of blade ``blade``'s (0-based) flap angle at the flap model's steps
    between ``t0_s`` and ``t1_s`` [s], every ``decimate``-th step."""
    _need_full_history(flap)
    h = flap.h
    k0, k1 = int(math.ceil(t0_s / h)), min(int(t1_s / h), flap.k_done)
    k = np.arange(k0, k1 + 1, decimate)
    return matrix_pencil(k * h, flap.beta[k, blade], order)


def _need_full_history(flap) -> None:
    """The step arrays are indexed by step only with the full history (closed-loop runs)."""
    if not getattr(flap, "keeps_every_step", True):
        raise ValueError("the flap model keeps a window of its steps (an open-loop run): "
                         "identification at the steps needs history='full' (control.enabled)")


def multiblade_decay(flap, rotor_speed, t0_s: float, t1_s: float, *, order: int, decimate: int = 4,
                     component: str = "1c") -> IdentifiedModes:
    """:func:`matrix_pencil` of the true tip-path-plane tilt β1c (``component="1c"``) or β1s
    (``"1s"``) [rad], the multiblade transform of every blade's flap at the flap model's steps
    between ``t0_s`` and ``t1_s`` [s] (every ``decimate``-th step). Its poles are the
    fixed-frame modes: regressing and advancing flap, the servos' (N >= 3 blades)."""
    _need_full_history(flap)
    h = flap.h
    k0, k1 = int(math.ceil(t0_s / h)), min(int(t1_s / h), flap.k_done)
    k = np.arange(k0, k1 + 1, decimate)
    psi = np.asarray(rotor_speed.psi(k * h), dtype=float)[:, None] + flap.offsets
    trig = np.cos(psi) if component == "1c" else np.sin(psi)
    y = 2.0 / flap.nb * (flap.beta[k] * trig).sum(axis=1)
    return matrix_pencil(k * h, y, order)


@dataclass(frozen=True, kw_only=True)
class FrequencyResponse:
    """A closed-loop frequency response identified from a sweep.

    Attributes
    ----------
    f_hz : numpy.ndarray
        Frequencies [Hz] (the sweep's band).
    response : numpy.ndarray
        ``Y(f)/U(f)`` [rad/rad], complex.
    """

    f_hz: np.ndarray
    response: np.ndarray


def sweep_response(t_s, u, y, band_hz, *, n_points: int = 200) -> FrequencyResponse:
    """Frequency response from a sweep ``u`` (e.g. a chirp on the test input) to ``y``, both
    uniformly sampled at ``t_s`` [s]: the ratio of their Fourier transforms over the whole
    record (mean removed, no window: a sweep is not stationary, and the record includes its
    decay), at ``n_points`` log-spaced frequencies in ``band_hz`` [Hz] (each the average of the
    bins within ±half a log step, weighted by |U|²: the H1 estimate ``Σ Y U* / Σ |U|²``).
    The record must start at rest and end after the response has decayed (an LTI loop is then
    identified exactly, up to the leakage of the sweep's own ends).

    Examples
    --------
    >>> t = np.arange(20000) * 5e-4
    >>> u = np.sin(2 * np.pi * (0.5 + 0.45 * t) * t)           # 0.5 -> 9.5 Hz over 10 s
    >>> a = 30.0                                                # y = a/(s + a) u, exactly sampled
    >>> from scipy.signal import lsim
    >>> y = lsim(([a], [1.0, a]), u, t)[1]
    >>> fr = sweep_response(t, u, y, (1.0, 8.0), n_points=5)
    >>> err = np.abs(fr.response / (a / (2j * np.pi * fr.f_hz + a)) - 1)   # leakage: the record ends mid-sweep
    >>> bool(err.max() < 0.05)
    True
    """
    t = np.asarray(t_s, dtype=float)
    u = np.asarray(u, dtype=float) - np.mean(u)
    y = np.asarray(y, dtype=float) - np.mean(y)
    dt = (t[-1] - t[0]) / (t.size - 1)
    U, Y = np.fft.rfft(u), np.fft.rfft(y)
    fb = np.fft.rfftfreq(t.size, dt)
    f = np.geomspace(band_hz[0], band_hz[1], n_points)
    r = (band_hz[1] / band_hz[0]) ** (0.5 / max(n_points - 1, 1))
    H = np.empty(f.size, dtype=complex)
    for i, fi in enumerate(f):
        sel = (fb >= fi / r) & (fb <= fi * r)
        if not sel.any():
            sel = np.array([np.argmin(np.abs(fb - fi))])
        H[i] = np.sum(Y[sel] * np.conj(U[sel])) / np.sum(np.abs(U[sel]) ** 2)
    return FrequencyResponse(f_hz=f, response=H)
