"""The multiblade estimate and the fixed-frame view of a rotating-frame delay.

Multiblade coordinates (DESIGN.md §6.1) of ``N`` blades at azimuths
``ψ_i = ψ + 2π(i−1)/N``:

    β0 = (1/N) Σ β_i,   β1c = (2/N) Σ β_i cos ψ_i,   β1s = (2/N) Σ β_i sin ψ_i,
    βd = (1/N) Σ β_i (−1)^i   (N even)

A control law applies that transform to the blades' *held* estimates. If each blade's
estimate lags its truth by τ, ``β̂_i(t) = β_i(t − τ)``, and the transform uses the azimuth
*at the instant the law uses the estimate*, ``ψ(t)``, then for a slowly varying tip-path
plane, in complex form ``z = β1c + jβ1s``:

    ẑ(t) ≈ e^{+jΩτ} z(t − τ)

(the products of ``e^{±2jψ_i}`` cancel over three or more blades): a delay *plus a
rotation* of the tip-path plane by ``Ωτ`` in the rotor's direction, so β1c and β1s
cross-couple (8° at 300 rpm and 4.5 ms). Using instead the azimuth of each
blade's sample instant (the *compensated* transform) removes the rotation and leaves the
delay. :func:`fit_tpp_equivalent` fits ``ẑ ≈ K e^{jθ} z(t − τ)`` and reports ``τ`` and the
coupling angle ``θ`` [deg] (``Ωτ`` for a pure rotating-frame delay).

The fit treats the complex signal as the held (piecewise-constant) estimate it is, on a
grid incommensurate with the sample period (see :mod:`latency_model.delay.fit`), and solves
for the complex gain in closed form at each delay, with one Gauss-Newton step in τ.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def mbc(beta, psi_rad, n_blades: int | None = None) -> dict:
    """Multiblade coordinates of blade values (module docstring's transform).

    Parameters
    ----------
    beta : array_like, shape (n, N)
        Flap angle of each of the ``N`` blades at ``n`` instants [rad].
    psi_rad : array_like, shape (n,) or (n, N)
        Azimuth of blade 1 [rad] (the others at ``+2π(i−1)/N``), or of each blade
        (e.g. at its own sample instant, the compensated transform).
    n_blades : int or None
        Expected ``N`` [-], checked against ``beta``; None: not checked.

    Returns
    -------
    dict of str to numpy.ndarray
        ``"beta0"``, ``"beta1c"``, ``"beta1s"`` and, for an even number of blades,
        ``"betad"``, each of shape ``(n,)`` [rad].

    Raises
    ------
    ValueError
        When ``beta`` does not have ``n_blades`` columns.

    Examples
    --------
    >>> psi = np.array([0.3])
    >>> nb = 4
    >>> psis = psi[:, None] + 2 * np.pi * np.arange(nb) / nb
    >>> beta = 0.05 + 0.02 * np.cos(psis) - 0.01 * np.sin(psis)
    >>> {k: round(float(v[0]), 12) for k, v in mbc(beta, psi).items()}
    {'beta0': 0.05, 'beta1c': 0.02, 'beta1s': -0.01, 'betad': 0.0}
    """
    beta = np.asarray(beta, dtype=float)
    n, nb = beta.shape
    if n_blades is not None and n_blades != nb:
        raise ValueError(f"beta has {nb} blades, expected {n_blades}")
    psi = np.asarray(psi_rad, dtype=float)
    psis = psi if psi.ndim == 2 else psi[:, None] + 2 * math.pi * np.arange(nb) / nb
    out = {"beta0": beta.mean(axis=1),
           "beta1c": 2.0 / nb * (beta * np.cos(psis)).sum(axis=1),
           "beta1s": 2.0 / nb * (beta * np.sin(psis)).sum(axis=1)}
    if nb % 2 == 0 and nb >= 2:
        sign = np.where(np.arange(1, nb + 1) % 2 == 0, 1.0, -1.0)  # (−1)^i, i = 1..N
        out["betad"] = (beta * sign).mean(axis=1)
    return out


@dataclass(frozen=True)
class TppEquivalent:
    """``ẑ ≈ K e^{j coupling} z(t − τ)`` for the tip-path plane ``z = β1c + jβ1s``.

    Attributes
    ----------
    tau_s : float
        Delay [s].
    coupling_deg : float
        Rotation of the estimated tip-path plane against the true one, in the rotor's
        direction of rotation (the Ωτ of a rotating-frame delay) [deg].
    gain : float
        |K| [-].
    sigma_s : float
        1σ of τ (Gauss-Newton, residual-based) [s].
    relative_rms_error : float
        RMS of ``ẑ − model`` over the RMS of ``ẑ`` [-].
    """

    tau_s: float
    coupling_deg: float
    gain: float
    sigma_s: float
    relative_rms_error: float

    def as_dict(self) -> dict:
        return {"tau_s": self.tau_s, "coupling_deg": self.coupling_deg, "gain": self.gain,
                "sigma_s": self.sigma_s, "relative_rms_error": self.relative_rms_error}


def _complex_step(zh, z, zd, tau0):
    """One Gauss-Newton step of ``zh ≈ G (z − δ ż) + c`` (z, ż at t − τ0), G complex."""
    zc, dc, hc = z - z.mean(), zd - zd.mean(), zh - zh.mean()
    A = np.vstack([zc, dc]).T
    (g, h), *_ = np.linalg.lstsq(A, hc, rcond=None)  # h = −G δ
    delta = float((-(h / g)).real)
    r = hc - A @ np.array([g, h])
    return g, tau0 + delta, r, A


def fit_tpp_equivalent(t_s, z_hat, truth, tau0_s: float, *, iterations: int = 3,
                       tau_bounds_s: tuple[float, float] | None = None) -> TppEquivalent | None:
    """Fit the fixed-frame 2×2 equivalent (a delay and a coupling angle) of a tip-path-plane
    estimate.

    Parameters
    ----------
    t_s : ndarray
        The grid [s] (uniform, incommensurate with the sample period for held estimates).
    z_hat : ndarray of complex
        The estimate ``β̂1c + jβ̂1s`` on the grid [rad].
    truth : callable
        ``truth(t) -> (z, z_dot)``: the true ``β1c + jβ1s`` and its rate at any instants.
    tau0_s : float
        Starting delay (e.g. the per-blade fitted delay) [s].
    iterations : int
        Most Gauss-Newton passes [-], ≥ 1; default 3 (stops earlier on a step below 0.1 ns).
    tau_bounds_s : (float, float), optional
        The delays ``(lo, hi)`` at which ``truth`` can be evaluated over the grid [s] (``t − τ``
        within the truth's record); a pass that leaves them ends the fit without an equivalent.

    Returns
    -------
    TppEquivalent or None
        Delay, coupling angle, gain, 1σ of the delay (NaN when the normal equations are
        singular) and relative RMS error; None when a pass left ``tau_bounds_s`` (the estimate
        is not a delayed tip-path plane there).
    """
    t = np.asarray(t_s, dtype=float)
    zh = np.asarray(z_hat, dtype=complex)
    tau = float(tau0_s)
    for _ in range(max(1, iterations)):
        z, zd = truth(t - tau)
        g, tau_new, r, A = _complex_step(zh, np.asarray(z, complex), np.asarray(zd, complex), tau)
        done = abs(tau_new - tau) < 1e-10
        tau = tau_new
        if done:
            break
        if tau_bounds_s is not None and not tau_bounds_s[0] <= tau <= tau_bounds_s[1]:
            return None
    n = zh.size
    s2 = float(np.vdot(r, r).real) / max(2 * n - 4, 1)
    try:
        cov = np.linalg.inv((A.conj().T @ A)).real * s2
        sigma = math.sqrt(max(cov[1, 1], 0.0)) / abs(g)
    except np.linalg.LinAlgError:
        sigma = math.nan
    rel = float(np.sqrt(np.mean(np.abs(r) ** 2)) / np.sqrt(np.mean(np.abs(zh - zh.mean()) ** 2)))
    return TppEquivalent(tau, math.degrees(float(np.angle(g))), float(abs(g)), sigma, rel)
