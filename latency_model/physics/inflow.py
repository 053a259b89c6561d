r"""Pitt–Peters dynamic inflow in hover, linearised about trim and coupled to the flap.

Sources: D. M. Pitt and D. A. Peters, "Theoretical prediction of dynamic-inflow
derivatives", Vertica 5(1), 1981; D. A. Peters and N. HaQuang, "Dynamic inflow for practical
applications", JAHS 33(4), 1988 (the mass-flow parameter V of the perturbation equations).
Blade-element loads: the flap equation of DESIGN.md §3.1 (Lock number γ, ε = e/R), extended
below, with the same integrals as :mod:`latency_model.physics.flap` (derived here, not taken
from a source).

**Inflow field.** ``λ(r̄, ψ) = λ0 + r̄ (λ1c cos ψ + λ1s sin ψ)`` (positive down through the
disc, normalised by ΩR; r̄ = r/R; ψ = 0 aft, counter-clockwise).

**Pitt–Peters**, time in azimuth (′ = d/dψ = Ω⁻¹ d/dt):

    M {λ0, λ1c, λ1s}′ + L⁻¹ {λ0, λ1c, λ1s} = {C_T, C_Mc, C_Ms}

``M = diag(8/(3π), 16/(45π), 16/(45π))`` (apparent mass of the actuator disc, Pitt & Peters
1981). In hover (wake skew χ = 0, μ = 0) ``L = diag(1/(2V_T), 2/V, 2/V)``; for the
steady uniform inflow ``V_T = λ0``, and for perturbations about the trim inflow λ̄ the mass-flow
parameter is ``V = 2λ̄`` (Peters & HaQuang 1988), so that

    (8/(3π)) λ0′  + 4λ̄ λ0  = δC_T       (d(2λ0²)/dλ0 = 4λ̄: momentum theory, linearised)
    (16/(45π)) λ1′ +  λ̄ λ1  = δC_M1      (1 = 1c, 1s)

Time constants, in seconds: ``τ0 = 8/(3π) / (4λ̄ Ω) = 2/(3π λ̄ Ω)`` and
``τ1 = 16/(45π) / (λ̄ Ω)`` (about 0.11 s and 0.065 s for the defaults at 300 rpm). The steady
uniform equation ``2 λ0 |λ0| = C_T`` is the momentum-theory hover inflow ``λ = √(C_T/2)``,
its quasi-steady limit (tested).

**Loads** (blade element, lift slope a, solidity σ = N c/(πR), U_T = Ωr, U_P = ΩR λ + (r − e) β̇,
lift per span ``½ρac(U_T² θ − U_T U_P)``). The moment coefficients are written as the first
moments of the loading on the cos ψ and sin ψ axes, ``C_Mc = Σ_i ∫ L_i r cos ψ_i dr /
(ρπR²(ΩR)²R)`` (and sin): with these signs more lift at an azimuth gives more downwash there,
which is what the hover Pitt–Peters matrix says (local momentum theory gives the same
``λ1 = C_M1/λ̄``). Summing the N blades (N ≥ 3) with ``β_i = β0 + β1c cos ψ_i + β1s sin ψ_i``:

    δC_T  = (σa/2) [ I2 θ0 − I1 λ0 − J0 β̇0/Ω ]
    δC_Mc = (σa/4) [ I3 (θ1c − λ1c) − J1 (β̇1c/Ω + β1s) ]
    δC_Ms = (σa/4) [ I3 (θ1s − λ1s) − J1 (β̇1s/Ω − β1c) ]

    I1 = (1 − ε²)/2,  I2 = (1 − ε³)/3,  I3 = (1 − ε⁴)/4,
    J0 = 1/3 − ε/2 + ε³/6,  J1 = (1 − ε⁴)/4 − ε (1 − ε³)/3

(the ``β1s``, ``−β1c`` terms: a blade's flap rate ``β̇_i`` projects on cos ψ_i as
``(β̇1c + Ωβ1s)/2``). At ε = 0: ``δC_T = (σa/2)(θ0/3 − λ0/2 − β̇0/(3Ω))``, the textbook form.

**Back on the flap**: ``−½ρacΩ ∫ r (ΩRλ)(r − e) dr / I_β`` gives, per blade,
``−Ω² C_λ0 λ0 − Ω² Cθ r̄-weighted (λ1c cos ψ + λ1s sin ψ)`` with ``C_λ0 = (γ/2) J0`` and the
flap equation's own Cθ for the linear part, i.e. ``θ1c → θ1c − λ1c`` in the cyclic equations
(:mod:`latency_model.control.linear.plant`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: Apparent-mass terms of the Pitt–Peters model, uniform and first harmonic (Pitt & Peters 1981) [-].
M_UNIFORM = 8.0 / (3.0 * math.pi)
M_HARMONIC = 16.0 / (45.0 * math.pi)


@dataclass(frozen=True, kw_only=True)
class PittPetersSpec:
    """Rotor aerodynamics for the inflow model (hover, linearised about trim).

    Parameters
    ----------
    solidity : float, default 0.08
        σ = N c / (π R) [-]. Assumed: the paper gives no chord; 3 blades of 1 in chord on the
        assumed 12 in radius give 0.0796.
    lift_slope_per_rad : float, default 5.73
        Blade section lift slope a [1/rad]. Assumed: 0.91 × 2π, a common figure for a
        low-Reynolds-number model blade.
    c_t_trim : float, default 0.0067
        Trim thrust coefficient C_T = T / (ρπR²(ΩR)²) [-]. Assumed: the blade-element/momentum
        hover value (:func:`hover_inflow_bemt`) at the scenarios' assumed 10° collective
        with the defaults above (ε = 0), rounded.

    Examples
    --------
    >>> s = PittPetersSpec()
    >>> print(f"{s.lambda_trim:.4f} {s.time_constants_s(10 * math.pi)[0]:.3f} s")
    0.0579 0.117 s
    """

    solidity: float = 0.08
    lift_slope_per_rad: float = 5.73
    c_t_trim: float = 0.0067

    def __post_init__(self):
        for name in ("solidity", "lift_slope_per_rad", "c_t_trim"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name}={v!r}: must be a finite number > 0")
            object.__setattr__(self, name, float(v))

    @property
    def lambda_trim(self) -> float:
        """Trim (hover, momentum theory) inflow λ̄ = √(C_T/2) [-]."""
        return math.sqrt(self.c_t_trim / 2.0)

    def time_constants_s(self, omega_rad_s: float) -> tuple[float, float]:
        """(τ0, τ1): the uniform and first-harmonic inflow time constants [s] at Ω [rad/s]."""
        lam = self.lambda_trim
        return M_UNIFORM / (4.0 * lam * omega_rad_s), M_HARMONIC / (lam * omega_rad_s)


def _integrals(eps: float) -> dict:
    e = float(eps)
    return {"I1": (1 - e ** 2) / 2, "I2": (1 - e ** 3) / 3, "I3": (1 - e ** 4) / 4,
            "J0": 1 / 3 - e / 2 + e ** 3 / 6, "J1": (1 - e ** 4) / 4 - e * (1 - e ** 3) / 3}


@dataclass(frozen=True, kw_only=True)
class InflowBlocks:
    """The inflow rows and columns of the multiblade state matrix (module docstring).

    ``names`` orders the inflow states; the blocks are in SI (rad, rad/s, s) against the
    flap states ``[β1c, β1s, β̇1c, β̇1s (, β0, β̇0)]`` and the pitch inputs.
    """

    names: tuple
    inflow_to_inflow: np.ndarray
    flap_to_inflow: np.ndarray
    inflow_to_flap: np.ndarray
    pitch_to_inflow: np.ndarray


def inflow_blocks(spec: PittPetersSpec, coeffs, omega_rad_s: float, *, collective: bool = False) -> InflowBlocks:
    """Blocks of ``ẋ = A x + B θ`` for the inflow states ``[λ1c, λ1s (, λ0)]``.

    Parameters
    ----------
    spec : PittPetersSpec
    coeffs : latency_model.physics.flap.FlapCoefficients
        For ε, γ and Cθ.
    omega_rad_s : float
        Ω [rad/s].
    collective : bool
        Include β0, θ0 and the uniform inflow λ0.

    Returns
    -------
    InflowBlocks
        In SI: the inflow rows per second [1/s] against the inflow [-], the flap states
        [rad, rad/s] and the pitch [rad]; the flap rows [rad/s²] against the inflow.

    Examples
    --------
    >>> from latency_model.physics.flap import FlapCoefficients
    >>> b = inflow_blocks(PittPetersSpec(), FlapCoefficients(1.3, 12.0, 3.69), 10 * math.pi)
    >>> b.names, b.inflow_to_inflow.shape
    (('lambda_1c', 'lambda_1s'), (2, 2))
    """
    om = float(omega_rad_s)
    k = _integrals(coeffs.eps)
    sa = spec.solidity * spec.lift_slope_per_rad
    lam = spec.lambda_trim
    nf, ni, m = (6, 3, 3) if collective else (4, 2, 2)
    F = np.zeros((ni, nf))
    L = np.zeros((ni, ni))
    G = np.zeros((nf, ni))
    P = np.zeros((ni, m))
    h = om / M_HARMONIC  # d/dt = Ω d/dψ
    q = sa / 4.0
    # λ1c: M1 λ1c' + λ̄ λ1c = (σa/4)[I3 (θ1c − λ1c) − J1 (β̇1c/Ω + β1s)]
    L[0, 0] = L[1, 1] = -h * (lam + q * k["I3"])
    P[0, 0] = P[1, 1] = h * q * k["I3"]
    F[0, 2], F[0, 1] = -h * q * k["J1"] / om, -h * q * k["J1"]
    F[1, 3], F[1, 0] = -h * q * k["J1"] / om, +h * q * k["J1"]
    # back on the cyclic flap: Ω² Cθ (θ1 − λ1)
    G[2, 0] = G[3, 1] = -om * om * coeffs.C_theta
    names = ("lambda_1c", "lambda_1s")
    if collective:
        u = om / M_UNIFORM
        half = sa / 2.0
        L[2, 2] = -u * (4.0 * lam + half * k["I1"])
        P[2, 2] = u * half * k["I2"]
        F[2, 5] = -u * half * k["J0"] / om
        G[5, 2] = -om * om * coeffs.gamma / 2.0 * k["J0"]
        names += ("lambda_0",)
    return InflowBlocks(names=names, inflow_to_inflow=L, flap_to_inflow=F, inflow_to_flap=G,
                        pitch_to_inflow=P)


def thrust_coefficient_bemt(spec: PittPetersSpec, theta0_rad: float, lambda0: float, eps: float = 0.0) -> float:
    """Blade-element hover thrust ``C_T = (σa/2)(I2 θ0 − I1 λ0)``, untwisted blade from the hinge.

    Parameters
    ----------
    spec : PittPetersSpec
        Solidity σ and lift slope a.
    theta0_rad : float
        Collective θ0 [rad].
    lambda0 : float
        Uniform inflow λ0, over ΩR [-].
    eps : float
        Hinge offset over radius, ε = e/R [-].

    Returns
    -------
    float
        C_T [-].
    """
    k = _integrals(eps)
    return spec.solidity * spec.lift_slope_per_rad / 2.0 * (k["I2"] * theta0_rad - k["I1"] * lambda0)


def hover_inflow_bemt(spec: PittPetersSpec, theta0_rad: float, eps: float = 0.0) -> float:
    """Uniform hover inflow from blade-element thrust and momentum theory, in closed form [-].

    Solves ``2λ² = (σa/2)(I2 θ0 − I1 λ)``; at ε = 0 this is the textbook
    ``λ = (σa/16)(√(1 + 64θ0/(3σa)) − 1)`` (e.g. W. Johnson, *Helicopter Theory*, 1980, ch. 2;
    J. G. Leishman, *Principles of Helicopter Aerodynamics*, 2006, ch. 3).

    Parameters
    ----------
    spec : PittPetersSpec
        Solidity σ and lift slope a.
    theta0_rad : float
        Collective θ0 [rad].
    eps : float
        Hinge offset over radius, ε = e/R [-].

    Returns
    -------
    float
        λ, over ΩR [-].

    Examples
    --------
    >>> print(f"{hover_inflow_bemt(PittPetersSpec(), math.radians(10)):.4f}")
    0.0579
    """
    k = _integrals(eps)
    half = spec.solidity * spec.lift_slope_per_rad / 2.0
    b, c = half * k["I1"], half * k["I2"] * theta0_rad
    return (-b + math.sqrt(b * b + 8.0 * c)) / 4.0


def uniform_inflow_rate(lambda0, c_t, omega_rad_s: float):
    """dλ0/dt [1/s] of the nonlinear uniform Pitt–Peters equation in hover.

    ``(8/(3π)) λ0′ + 2 V_T λ0 = C_T`` with ``V_T = |λ0|`` (no climb, no forward speed); its
    steady state is ``λ0 = √(C_T/2)``.

    Parameters
    ----------
    lambda0 : float or numpy.ndarray
        Uniform inflow λ0, over ΩR [-].
    c_t : float or numpy.ndarray
        Thrust coefficient C_T [-].
    omega_rad_s : float
        Rotor speed Ω [rad/s].

    Returns
    -------
    numpy.ndarray
        dλ0/dt [1/s].

    Examples
    --------
    >>> abs(float(uniform_inflow_rate(math.sqrt(0.005 / 2), 0.005, 30.0))) < 1e-12
    True
    """
    lam = np.asarray(lambda0, dtype=float)
    return omega_rad_s / M_UNIFORM * (np.asarray(c_t, dtype=float) - 2.0 * np.abs(lam) * lam)


@dataclass(frozen=True, kw_only=True)
class InflowCoefficients:
    """The coefficients of the Pitt–Peters perturbation equations (module docstring) for the
    time-domain flap model, in SI, per second: ``dλ/dt = A_λ λ + (pitch and flap-rate terms)``.

    Built by :func:`inflow_coefficients`; the same numbers as :func:`inflow_blocks` (tested).
    """

    h_harmonic: float   # Ω / M1 [1/s]
    h_uniform: float    # Ω / M0 [1/s]
    decay_harmonic: float  # λ̄ + (σa/4) I3 [-]
    decay_uniform: float   # 4λ̄ + (σa/2) I1 [-]
    pitch_harmonic: float  # (σa/4) I3 [-]
    pitch_uniform: float   # (σa/2) I2 [-]
    rate_harmonic: float   # (σa/4) J1 [-]
    rate_uniform: float    # (σa/2) J0 [-]
    flap_uniform: float    # C_λ0 = (γ/2) J0 [-]: λ0 on each blade's flap, per Ω²
    flap_harmonic: float   # Cθ [-]: λ1 on each blade's flap, per Ω²


def inflow_coefficients(spec: PittPetersSpec, coeffs, omega_rad_s: float) -> InflowCoefficients:
    """The coefficients of the perturbation equations for the time-domain flap model.

    Parameters
    ----------
    spec : PittPetersSpec
    coeffs : latency_model.physics.flap.FlapCoefficients
        For ε, γ and Cθ.
    omega_rad_s : float
        Rotor speed Ω [rad/s].

    Returns
    -------
    InflowCoefficients
    """
    om = float(omega_rad_s)
    k = _integrals(coeffs.eps)
    sa = spec.solidity * spec.lift_slope_per_rad
    lam = spec.lambda_trim
    return InflowCoefficients(
        h_harmonic=om / M_HARMONIC, h_uniform=om / M_UNIFORM,
        decay_harmonic=lam + sa / 4.0 * k["I3"], decay_uniform=4.0 * lam + sa / 2.0 * k["I1"],
        pitch_harmonic=sa / 4.0 * k["I3"], pitch_uniform=sa / 2.0 * k["I2"],
        rate_harmonic=sa / 4.0 * k["J1"], rate_uniform=sa / 2.0 * k["J0"],
        flap_uniform=coeffs.gamma / 2.0 * k["J0"], flap_harmonic=coeffs.C_theta)


def blade_inflow_rates(ic: InflowCoefficients, lam, theta, beta_dot, psi, omega_rad_s: float, theta0_trim: float):
    """``d[λ1c, λ1s, λ0]/dt`` from the blades' own pitch and flap rate.

    The perturbation equations of the module docstring with the blade sums written out:
    ``(2/N) Σ θ_i cos ψ_i = θ1c``, ``(2/N) Σ β̇_i cos ψ_i = β̇1c + Ωβ1s`` (and sin:
    ``β̇1s − Ωβ1c``), ``(1/N) Σ β̇_i = β̇0``.

    Parameters
    ----------
    ic : InflowCoefficients
    lam : numpy.ndarray
        ``[λ1c, λ1s, λ0]`` on the last axis [-].
    theta : numpy.ndarray
        The blades' pitch θ_i [rad], the N >= 3 blades on the last axis.
    beta_dot : numpy.ndarray
        Their flap rates β̇_i [rad/s].
    psi : numpy.ndarray
        Their azimuths ψ_i [rad].
    omega_rad_s : float
        Rotor speed Ω [rad/s].
    theta0_trim : float
        The trim collective [rad]: the collective enters as ``θ0 − theta0_trim``.

    Returns
    -------
    numpy.ndarray
        ``d[λ1c, λ1s, λ0]/dt`` [1/s] on the last axis.
    """
    n = theta.shape[-1]
    c, s = np.cos(psi), np.sin(psi)
    om = float(omega_rad_s)
    th1c, th1s = 2.0 / n * (theta * c).sum(-1), 2.0 / n * (theta * s).sum(-1)
    w1c, w1s = 2.0 / n * (beta_dot * c).sum(-1) / om, 2.0 / n * (beta_dot * s).sum(-1) / om
    th0, w0 = theta.mean(-1) - theta0_trim, beta_dot.mean(-1) / om
    l1c, l1s, l0 = lam[..., 0], lam[..., 1], lam[..., 2]
    return np.stack([ic.h_harmonic * (-ic.decay_harmonic * l1c + ic.pitch_harmonic * th1c - ic.rate_harmonic * w1c),
                     ic.h_harmonic * (-ic.decay_harmonic * l1s + ic.pitch_harmonic * th1s - ic.rate_harmonic * w1s),
                     ic.h_uniform * (-ic.decay_uniform * l0 + ic.pitch_uniform * th0 - ic.rate_uniform * w0)],
                    axis=-1)
