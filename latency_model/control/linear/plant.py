"""Linear flap models for loop analysis: one blade in the rotating frame, the rotor in
multiblade (fixed-frame) coordinates, with optional Pitt–Peters inflow.

**Individual blade** (DESIGN.md §3.1, pitch forcing only, hover, constant Ω): states
``x = [β, β̇]`` [rad, rad/s], input blade pitch θ [rad],

    β̈ + Ω D β̇ + Ω² ν² β = Ω² Cθ θ.

The body-rate (hub) terms of §3.1 are left out: the loop acts through pitch alone.

**Multiblade, cyclic** (DESIGN.md §6.1): substituting ``β_i = β0 + β1c cos ψ_i + β1s sin ψ_i``
(ψ_i = Ωt + 2π(i−1)/N, ψ = 0 aft, counter-clockwise) and ``θ_i = θ0 + θ1c cos ψ_i + θ1s sin ψ_i``
and projecting on cos ψ_i and sin ψ_i (exact for N ≥ 3):

    β̈1c + ΩD β̇1c + 2Ω β̇1s + Ω²(ν² − 1) β1c + Ω² D β1s = Ω² Cθ (θ1c − λ1c)
    β̈1s + ΩD β̇1s − 2Ω β̇1c + Ω²(ν² − 1) β1s − Ω² D β1c = Ω² Cθ (θ1s − λ1s)
    β̈0  + ΩD β̇0  + Ω² ν² β0                        = Ω² Cθ θ0 − Ω² C_λ0 λ0

states ``[β1c, β1s, β̇1c, β̇1s]`` (then ``[β0, β̇0]`` with ``collective=True``, then the
inflow states of :mod:`latency_model.physics.inflow` when inflow is on). The cyclic block is
the same matrix as :func:`latency_model.delay.plant.multiblade_matrices` (tested). The
inflow terms are zero without inflow; the linear inflow ``λ1c r̄ cos ψ`` loads the blade
exactly like a pitch ``−λ1c`` (both give a lift ``∝ Ω² r² x``), hence the ``θ1c − λ1c``.

In complex form ``z = β1c + iβ1s``, ``w = θ1c + iθ1s`` the cyclic block is the blade
equation with ``s → s − iΩ``: ``z/w = Ω²Cθ / ((s − iΩ)² + ΩD (s − iΩ) + Ω²ν²)``, which is
why a blade mode at ``σ ± iω_b`` appears in the fixed frame at ``σ ± i(ω_b − Ω)``
(regressing) and ``σ ± i(ω_b + Ω)`` (advancing).

**Outputs.** Every model's outputs are the vector a feedback law acts on, with rates per
radian of azimuth (``β' = dβ/dψ = β̇/Ω``), so that gains are non-dimensional [rad/rad]:
``[β, β̇/Ω]`` for one blade and ``[β1c, β1s, β̇1c/Ω, β̇1s/Ω]`` (+ ``[β0, β̇0/Ω]``) for the rotor.

python-control is imported only by :meth:`LinearPlant.statespace`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from latency_model.physics.inflow import inflow_blocks

#: The allowed values of :attr:`LinearPlant.frame`.
FRAMES = ("rotating", "multiblade")


@dataclass(frozen=True, kw_only=True)
class LinearPlant:
    """A linear time-invariant flap model ``ẋ = A x + B θ``, ``y = C x``.

    Parameters
    ----------
    A, B, C : numpy.ndarray
        State, input and output matrices (SI: rad, rad/s, s).
    state_names, input_names, output_names : tuple of str
        Names of the states, inputs (pitch [rad]) and outputs (the law's vector).
    frame : str
        ``"rotating"`` (one blade) or ``"multiblade"`` (fixed-frame rotor).
    omega_rad_s : float
        Rotor speed Ω [rad/s].
    n_flap_states : int
        The first ``n_flap_states`` states are flap angles and rates (the rest is inflow).
    cost_outputs : tuple of int
        Outputs that a quadratic cost weighs by default: β, or (β1c, β1s).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    state_names: tuple
    input_names: tuple
    output_names: tuple
    frame: str
    omega_rad_s: float
    n_flap_states: int
    cost_outputs: tuple

    def __post_init__(self):
        if self.frame not in FRAMES:
            raise ValueError(f"frame={self.frame!r}: must be one of {', '.join(map(repr, FRAMES))}")
        n = self.A.shape[0]
        if self.A.shape != (n, n) or self.B.shape[0] != n or self.C.shape[1] != n:
            raise ValueError(f"inconsistent shapes A{self.A.shape}, B{self.B.shape}, C{self.C.shape}")
        for m in (self.A, self.B, self.C):
            m.setflags(write=False)

    @property
    def n_inputs(self) -> int:
        """Number of pitch inputs [-] (1 for a blade, 2 cyclic, 3 with collective)."""
        return self.B.shape[1]

    def flap_poles(self) -> np.ndarray:
        """Open-loop poles [rad/s], sorted by imaginary part."""
        p = np.linalg.eigvals(self.A)
        return p[np.lexsort((p.real, p.imag))]

    def mode_labels(self) -> list[str]:
        """A name for each eigenvalue of ``A`` (same order as ``np.linalg.eigvals(A)``).

        ``"blade"`` for the rotating-frame model; ``"regressing"`` and ``"advancing"`` for
        the multiblade cyclic flap (the slower and the faster pair); ``"coning"`` for the
        collective pair; ``"inflow"`` for eigenvalues whose eigenvector lies mostly in the
        inflow states.
        """
        lam, V = np.linalg.eig(self.A)
        nf = self.n_flap_states
        # rates per radian of azimuth, so that angles and rates weigh alike
        scale = np.array([1.0 / self.omega_rad_s if n.endswith("_dot") else 1.0 for n in self.state_names])
        w = np.abs(scale[:, None] * V) ** 2
        total = w.sum(axis=0)
        labels = []
        for k in range(lam.size):
            if w[:nf, k].sum() < 0.5 * total[k]:
                labels.append("inflow")
            elif self.frame == "rotating":
                labels.append("blade")
            elif nf == 6 and w[4:6, k].sum() > w[0:4, k].sum():
                labels.append("coning")
            else:
                # fixed-frame cyclic pairs sit at ω_b − Ω and ω_b + Ω (module docstring)
                labels.append("regressing" if abs(lam[k].imag) < self.omega_rad_s else "advancing")
        return labels

    def statespace(self):
        """The model as a ``control.StateSpace`` (outputs: the law's vector), named signals."""
        import control

        return control.ss(self.A, self.B, self.C, np.zeros((self.C.shape[0], self.B.shape[1])),
                          states=list(self.state_names), inputs=list(self.input_names),
                          outputs=list(self.output_names))


def _omega(omega_rad_s) -> float:
    om = float(omega_rad_s)
    if not (math.isfinite(om) and om > 0):
        raise ValueError(f"omega_rad_s={omega_rad_s!r}: must be a finite rotor speed > 0 rad/s")
    return om


def blade_flap_plant(coeffs, omega_rad_s: float) -> LinearPlant:
    """One blade's flap in the rotating frame, pitch in, ``[β, β̇/Ω]`` out.

    Parameters
    ----------
    coeffs : latency_model.physics.flap.FlapCoefficients
        ν², D and Cθ of the flap equation (DESIGN.md §3.1).
    omega_rad_s : float
        Rotor speed Ω [rad/s], > 0 (paper: 300 rpm = 31.416 rad/s).

    Returns
    -------
    LinearPlant
        States ``[β, β̇]`` [rad, rad/s]; input θ [rad]; outputs ``[β, β̇/Ω]`` [rad, rad].

    Examples
    --------
    >>> from latency_model.physics.flap import FlapCoefficients
    >>> c = FlapCoefficients(1.3, 12.0, 3.69)           # the paper's rig, R = 12 in assumed
    >>> p = blade_flap_plant(c, 10 * math.pi)           # 300 rpm
    >>> pole = p.flap_poles()[-1]
    >>> print(f"{pole.real:.3f} {pole.imag / (10 * math.pi):.4f}")  # [rad/s], [per rev]
    -5.322 1.0740
    """
    om = _omega(omega_rad_s)
    A = np.array([[0.0, 1.0], [-om * om * coeffs.nu_sq, -om * coeffs.D]])
    B = np.array([[0.0], [om * om * coeffs.C_theta]])
    C = np.diag([1.0, 1.0 / om])
    return LinearPlant(A=A, B=B, C=C, state_names=("beta", "beta_dot"), input_names=("theta",),
                       output_names=("beta", "beta_dot_per_rev"), frame="rotating", omega_rad_s=om,
                       n_flap_states=2, cost_outputs=(0,))


def multiblade_flap_plant(coeffs, omega_rad_s: float, *, inflow=None, collective: bool = False) -> LinearPlant:
    """The rotor's flap in multiblade coordinates (hover), cyclic pitch in, TPP out.

    Parameters
    ----------
    coeffs : latency_model.physics.flap.FlapCoefficients
        ν², D, Cθ and ε of the flap equation.
    omega_rad_s : float
        Rotor speed Ω [rad/s], > 0.
    inflow : latency_model.physics.inflow.PittPetersSpec or None
        Pitt–Peters dynamic inflow coupled to the flap (None: no inflow dynamics, the
        paper's model).
    collective : bool
        Also model coning β0 with collective θ0 (and the uniform inflow λ0).

    Returns
    -------
    LinearPlant
        States ``[β1c, β1s, β̇1c, β̇1s]`` (+ ``[β0, β̇0]``) (+ ``[λ1c, λ1s]`` (+ ``λ0``));
        inputs ``[θ1c, θ1s]`` (+ ``θ0``) [rad]; outputs ``[β1c, β1s, β̇1c/Ω, β̇1s/Ω]``
        (+ ``[β0, β̇0/Ω]``) [rad].

    Examples
    --------
    >>> from latency_model.physics.flap import FlapCoefficients
    >>> p = multiblade_flap_plant(FlapCoefficients(1.3, 12.0, 3.69), 10 * math.pi)
    >>> for lab, s in sorted(zip(p.mode_labels(), np.linalg.eigvals(p.A)), key=lambda x: x[1].imag):
    ...     if s.imag > 0:
    ...         print(lab, f"{s.imag / (10 * math.pi):.4f}/rev")
    regressing 0.0740/rev
    advancing 2.0740/rev
    """

    om = _omega(omega_rad_s)
    o2, D, Ct, nu2 = om * om, coeffs.D, coeffs.C_theta, coeffs.nu_sq
    nf = 6 if collective else 4
    ni = 0 if inflow is None else (3 if collective else 2)
    n, m = nf + ni, (3 if collective else 2)
    A = np.zeros((n, n))
    B = np.zeros((n, m))
    A[0:2, 2:4] = np.eye(2)
    A[2:4, 0:2] = [[-o2 * (nu2 - 1.0), -o2 * D], [o2 * D, -o2 * (nu2 - 1.0)]]
    A[2:4, 2:4] = [[-om * D, -2.0 * om], [2.0 * om, -om * D]]
    B[2, 0] = B[3, 1] = o2 * Ct
    names = ["beta_1c", "beta_1s", "beta_1c_dot", "beta_1s_dot"]
    inputs = ["theta_1c", "theta_1s"]
    outputs = ["beta_1c", "beta_1s", "beta_1c_dot_per_rev", "beta_1s_dot_per_rev"]
    if collective:
        A[4, 5] = 1.0
        A[5, 4], A[5, 5] = -o2 * nu2, -om * D
        B[5, 2] = o2 * Ct
        names += ["beta_0", "beta_0_dot"]
        inputs += ["theta_0"]
        outputs += ["beta_0", "beta_0_dot_per_rev"]
    if inflow is not None:
        blk = inflow_blocks(inflow, coeffs, om, collective=collective)
        A[nf:, :nf] = blk.flap_to_inflow
        A[nf:, nf:] = blk.inflow_to_inflow
        A[:nf, nf:] = blk.inflow_to_flap
        B[nf:, :] = blk.pitch_to_inflow
        names += list(blk.names)
    C = np.zeros((len(outputs), n))
    C[0, 0] = C[1, 1] = 1.0
    C[2, 2] = C[3, 3] = 1.0 / om
    if collective:
        C[4, 4], C[5, 5] = 1.0, 1.0 / om
    return LinearPlant(A=A, B=B, C=C, state_names=tuple(names), input_names=tuple(inputs),
                       output_names=tuple(outputs), frame="multiblade", omega_rad_s=om,
                       n_flap_states=nf, cost_outputs=(0, 1))


def multiblade_coordinates(beta_blades, psi_rad):
    """Collective and cyclic multiblade coordinates of blade flap angles.

    Blade i (0-based) is at ``ψ + 2π i / N`` (DESIGN.md §6.1).

    Parameters
    ----------
    beta_blades : array_like, shape (n, N) or (N,)
        Flap angle of each blade at ``n`` instants [rad].
    psi_rad : array_like, shape (n,)
        Azimuth of blade 1 at each instant [rad].

    Returns
    -------
    beta_0, beta_1c, beta_1s : numpy.ndarray, shape (n,)
        ``(1/N) Σ β_i``, ``(2/N) Σ β_i cos ψ_i``, ``(2/N) Σ β_i sin ψ_i`` [rad]
        (:func:`latency_model.delay.multiblade.mbc` also gives the differential mode).

    Examples
    --------
    >>> psi = np.array([0.3])
    >>> b = 0.02 * np.cos(psi[:, None] + 2 * np.pi * np.arange(3) / 3)   # a pure β1c = 0.02
    >>> [round(float(v[0]), 12) + 0.0 for v in multiblade_coordinates(b, psi)]
    [0.0, 0.02, 0.0]
    """
    beta = np.atleast_2d(np.asarray(beta_blades, dtype=float))
    nb = beta.shape[1]
    psi = np.asarray(psi_rad, dtype=float).reshape(-1, 1) + 2.0 * np.pi * np.arange(nb) / nb
    return (beta.mean(axis=1), 2.0 / nb * (beta * np.cos(psi)).sum(axis=1),
            2.0 / nb * (beta * np.sin(psi)).sum(axis=1))
