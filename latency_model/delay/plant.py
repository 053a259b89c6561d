"""Plant frequency responses from the chirp, against the analytic ones of the model's own
equations: pitch → tip-path plane (the paper's Figure 11) and flap → blade accelerometer
(Figure 12)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from latency_model.delay.fit import FrequencyResponse

#: Half-width of the frequency smoothing of the whole-record spectra [bins].
SMOOTH_BINS = 5


def record_response(x, y, fs_hz: float, f_range_hz, smooth_bins: int = SMOOTH_BINS) -> FrequencyResponse:
    """Frequency response from the whole record: ``G_xy / G_xx`` of the record's DFTs,
    each smoothed over ``2 * smooth_bins + 1`` neighbouring bins (a Daniell estimate).

    A chirp spends only a few cycles at its lowest frequencies, at the very start of the
    record, and the flap modes are lightly damped: windows shorter than the record (and
    tapered to zero at its start) leak there. The whole record from rest, smoothed in
    frequency instead of averaged over windows, does not; its coherence comes from the
    smoothed spectra, so it is meaningful (2 k + 1 bins averaged).

    Parameters
    ----------
    x, y : array_like, shape (n,)
        Input and output from rest on one uniform grid; their first values are removed.
    fs_hz : float
        Sample rate [Hz].
    f_range_hz : (float, float)
        Frequencies kept [Hz], inclusive.
    smooth_bins : int
        Half-width ``k`` of the frequency smoothing [bins]; default :data:`SMOOTH_BINS`.

    Returns
    -------
    FrequencyResponse
        H (unit of ``y`` over unit of ``x``) and γ² on the DFT bins in ``f_range_hz``;
        ``n_averages`` is ``2 k + 1``, ``windows_s`` the record length.
    """
    x = np.asarray(x, dtype=float) - x[0]
    y = np.asarray(y, dtype=float) - y[0]
    X = np.fft.rfft(x)
    Y = np.fft.rfft(y)
    f = np.fft.rfftfreq(x.size, 1.0 / fs_hz)
    ker = np.ones(2 * smooth_bins + 1)
    gxy = np.convolve(np.conj(X) * Y, ker, "same")
    gxx = np.convolve(np.abs(X) ** 2, ker, "same")
    gyy = np.convolve(np.abs(Y) ** 2, ker, "same")
    sel = (f >= f_range_hz[0]) & (f <= f_range_hz[1])
    H = gxy[sel] / gxx[sel]
    coh = np.abs(gxy[sel]) ** 2 / np.maximum(gxx[sel] * gyy[sel], 1e-300)
    n = np.full(int(sel.sum()), float(2 * smooth_bins + 1))
    return FrequencyResponse(f[sel], H, np.clip(coh, 0, 1), n, [x.size / fs_hz])


def multiblade_matrices(c, omega: float):
    """Hover multiblade flap dynamics, state ``[β1c, β1s, β̇1c, β̇1s]``, inputs ``[θ1c, θ1s]``.

    From the rotating-frame equation with ``β = β0 + β1c cos ψ + β1s sin ψ`` (collecting the
    cos ψ and sin ψ terms; exact for three or more blades):

        β̈1c + ΩD β̇1c + 2Ω β̇1s + Ω²(ν² − 1) β1c + Ω² D β1s = Ω² Cθ θ1c
        β̈1s + ΩD β̇1s − 2Ω β̇1c + Ω²(ν² − 1) β1s − Ω² D β1c = Ω² Cθ θ1s

    Parameters
    ----------
    c : FlapCoefficients
        ``nu_sq`` (ν² [-]), ``D`` (flap damping [-]) and ``C_theta`` (pitch forcing [-]).
    omega : float
        Rotor speed Ω [rad/s].

    Returns
    -------
    A : numpy.ndarray, shape (4, 4)
        State matrix [1/s, 1/s²].
    B : numpy.ndarray, shape (4, 2)
        Input matrix [1/s²].
    """
    o2, nu = omega * omega, c.nu_sq - 1.0
    A = np.array([[0, 0, 1, 0], [0, 0, 0, 1],
                  [-o2 * nu, -o2 * c.D, -omega * c.D, -2 * omega],
                  [o2 * c.D, -o2 * nu, 2 * omega, -omega * c.D]], dtype=float)
    B = np.array([[0, 0], [0, 0], [o2 * c.C_theta, 0], [0, o2 * c.C_theta]], dtype=float)
    return A, B


def tpp_response(c, omega: float, f_hz, output: int = 1, inp: int = 0):
    """Analytic response of a tip-path-plane coordinate to a cyclic pitch input, in hover.

    Parameters
    ----------
    c : FlapCoefficients
        Flap coefficients (:func:`multiblade_matrices`).
    omega : float
        Rotor speed Ω [rad/s].
    f_hz : array_like
        Frequencies [Hz].
    output : {0, 1}
        0 for β1c, 1 for β1s; default β1s.
    inp : {0, 1}
        0 for θ1c, 1 for θ1s; default θ1c (the paper's Figure 11 pairs lateral cyclic with β1s).

    Returns
    -------
    numpy.ndarray of complex
        Response at each frequency [rad/rad].
    """
    A, B = multiblade_matrices(c, omega)
    s = 2j * math.pi * np.atleast_1d(np.asarray(f_hz, dtype=float))
    # One stacked solve: LAPACK's solver run on each frequency's (sI - A) in turn, as one call per frequency was.
    return np.linalg.solve(s[:, None, None] * np.eye(4) - A, B[:, inp])[:, output]


def accel_response(r_in: float, e_in: float, omega: float, f_hz):
    """Analytic response of a blade accelerometer's normal axis to flap, in hover: ``(r − e) s² + r Ω²``.

    Its zero is at ``Ω sqrt(r / (r − e))``.

    Parameters
    ----------
    r_in : float
        Accelerometer station from the shaft [in].
    e_in : float
        Flap hinge offset [in] (paper: 1.3 in).
    omega : float
        Rotor speed Ω [rad/s].
    f_hz : array_like
        Frequencies [Hz].

    Returns
    -------
    numpy.ndarray of complex
        Response at each frequency [in/s² per rad].

    Examples
    --------
    Zero at the analytic zero:

    >>> r, e, om = 20.0, 1.3, 10 * np.pi
    >>> f0 = om / (2 * np.pi) * np.sqrt(r / (r - e))
    >>> round(float(abs(accel_response(r, e, om, f0)[0])), 6)
    0.0
    """
    s = 2j * math.pi * np.atleast_1d(np.asarray(f_hz, dtype=float))
    return (r_in - e_in) * s * s + r_in * omega * omega


def compare_response(fr, H_an, band):
    """The largest magnitude and phase errors of an identified response against the analytic one in a band.

    Parameters
    ----------
    fr : FrequencyResponse
        The identified response.
    H_an : ndarray of complex
        The analytic response at ``fr.f_hz`` [same unit as ``fr.H``].
    band : tuple of float
        ``(f_lo, f_hi)``, where to compare [Hz].

    Returns
    -------
    dict
        ``band_hz`` (the coherent points' range [Hz]), ``max_mag_error_db`` [dB], ``max_phase_error_deg`` [deg] and
        ``n_points`` [-]; None values when no point of ``fr`` is in the band.
    """
    m = fr.band(*band)
    if m.sum() == 0:
        return {"band_hz": None, "max_mag_error_db": None, "max_phase_error_deg": None, "n_points": 0}
    dmag = 20 * np.log10(np.abs(fr.H[m]) / np.abs(H_an[m]))
    dph = np.degrees(np.angle(fr.H[m] / H_an[m]))
    return {"band_hz": [float(fr.f_hz[m].min()), float(fr.f_hz[m].max())],
            "max_mag_error_db": float(np.max(np.abs(dmag))), "max_phase_error_deg": float(np.max(np.abs(dph))),
            "n_points": int(m.sum())}


@dataclass(frozen=True)
class PlantCurve:
    """One identified plant response and the model's analytic one at its frequencies.

    Attributes
    ----------
    identified : FrequencyResponse
        From the chirp run.
    analytic_H : numpy.ndarray
        The analytic response at ``identified.f_hz`` (complex, the identified one's unit).
    """

    identified: FrequencyResponse
    analytic_H: np.ndarray


@dataclass(frozen=True)
class PlantResponses:
    """The plant identification of a chirp run (:func:`latency_model.results.delay.plant_responses`).

    Attributes
    ----------
    pitch_to_tpp : dict
        Lateral cyclic → β1s against the analytic response: ``band_hz``,
        ``max_mag_error_db``, ``max_phase_error_deg``, ``n_points``, ``input``, ``output``.
    tpp : PlantCurve
        Its curves.
    flap_to_accel : dict or None
        β → the outboard blade accelerometer, the same keys plus ``station_in`` and
        ``analytic_zero_hz`` (None without a blade board on the observed blade).
    accel : PlantCurve or None
        Its curves.
    """

    pitch_to_tpp: dict
    tpp: PlantCurve
    flap_to_accel: dict | None = None
    accel: PlantCurve | None = None

    def summary(self) -> dict:
        """The summary's ``plant_responses`` entry (plain JSON types)."""
        out = {"pitch_to_tpp": dict(self.pitch_to_tpp)}
        if self.flap_to_accel is not None:
            out["flap_to_accel"] = dict(self.flap_to_accel)
        return out


