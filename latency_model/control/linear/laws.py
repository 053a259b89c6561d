"""Feedback laws as data: a gain matrix on the law's vector, a loop-gain multiplier, a pilot input.

Both laws are ``u = u_pilot − g K y`` with y the plant's output vector (rates per radian
of azimuth, ``β' = β̇/Ω``, so K is non-dimensional [rad of pitch per rad]):

- :class:`IndividualBladeLaw`: ``θ = θ_pilot − g (K_β β + K_β̇ β̇/Ω)`` on each blade, in the
  rotating frame;
- :class:`TppLaw`: ``[θ1c, θ1s] = [θ1c, θ1s]_pilot − g K [β1c, β1s, β̇1c/Ω, β̇1s/Ω]`` with K
  2 × 4, in the fixed frame (rotor state feedback practice: e.g. Horn et al., JAHS 2012).

g is the scalar loop-gain multiplier swept for root loci and stability limits; the
analysis functions take it as their ``gain`` argument, and the laws' own ``gain`` field
is the default. :meth:`command` is what a discrete-event control process calls.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def _real(name, v) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) or not math.isfinite(v):
        raise ValueError(f"{name}={v!r}: must be a finite real number")
    return float(v)


@dataclass(frozen=True, kw_only=True)
class IndividualBladeLaw:
    """``θ = θ_pilot − g (K_β β + K_β̇ β̇/Ω)`` for one blade (rotating frame).

    Parameters
    ----------
    k_beta : float, default 0.0
        K_β, pitch per flap angle [rad/rad].
    k_beta_dot : float, default 0.0
        K_β̇, pitch per flap rate per radian of azimuth, β̇/Ω [rad/rad] (K_β̇/Ω [s] per rad/s).
    gain : float, default 1.0
        Loop-gain multiplier g [-].

    Examples
    --------
    >>> law = IndividualBladeLaw(k_beta_dot=1.0)
    >>> law.matrix
    array([[0., 1.]])
    >>> law.command(beta=0.01, beta_dot=0.5, omega_rad_s=10.0, pilot=0.002)   # [rad]
    -0.048
    """

    k_beta: float = 0.0
    k_beta_dot: float = 0.0
    gain: float = 1.0

    def __post_init__(self):
        for n in ("k_beta", "k_beta_dot", "gain"):
            object.__setattr__(self, n, _real(n, getattr(self, n)))

    @property
    def matrix(self) -> np.ndarray:
        """K, 1 × 2, on ``[β, β̇/Ω]`` [rad/rad]."""
        return np.array([[self.k_beta, self.k_beta_dot]])

    def command(self, *, beta: float, beta_dot: float, omega_rad_s: float, pilot: float = 0.0,
                gain: float | None = None) -> float:
        """The blade's pitch command, ``θ_pilot − g (K_β β + K_β̇ β̇/Ω)``.

        Parameters
        ----------
        beta : float
            Flap angle β [rad].
        beta_dot : float
            Flap rate β̇ [rad/s].
        omega_rad_s : float
            Rotor speed Ω [rad/s], non-zero.
        pilot : float
            Pilot pitch input θ_pilot [rad]; default 0.
        gain : float or None
            Loop-gain multiplier g [-]; None: the law's own :attr:`gain`.

        Returns
        -------
        float
            Pitch command θ [rad].
        """
        g = self.gain if gain is None else gain
        return pilot - g * (self.k_beta * beta + self.k_beta_dot * beta_dot / omega_rad_s)


@dataclass(frozen=True, kw_only=True)
class TppLaw:
    """``[θ1c, θ1s] = pilot − g K [β1c, β1s, β̇1c/Ω, β̇1s/Ω]``, K 2 × 4 [rad/rad].

    Parameters
    ----------
    K : array_like, shape (2, 4)
        Gain matrix; rows θ1c, θ1s; columns β1c, β1s, β̇1c/Ω, β̇1s/Ω.
    gain : float, default 1.0
        Loop-gain multiplier g [-].

    Examples
    --------
    >>> law = TppLaw.diagonal(k_tilt=0.0, k_rate=0.5)      # rate damping on each axis
    >>> law.command(beta_1c=0.0, beta_1s=0.0, beta_1c_dot=3.0, beta_1s_dot=0.0, omega_rad_s=30.0)
    (-0.05, 0.0)
    """

    K: tuple
    gain: float = 1.0

    def __post_init__(self):
        K = np.asarray(self.K, dtype=float)
        if K.shape != (2, 4) or not np.all(np.isfinite(K)):
            raise ValueError(f"K={self.K!r}: must be a finite 2 x 4 matrix (rows θ1c, θ1s; "
                             "columns β1c, β1s, β̇1c/Ω, β̇1s/Ω)")
        object.__setattr__(self, "K", tuple(map(tuple, K.tolist())))
        object.__setattr__(self, "gain", _real("gain", self.gain))

    @classmethod
    def diagonal(cls, *, k_tilt: float, k_rate: float, gain: float = 1.0) -> "TppLaw":
        """θ1c from (β1c, β̇1c), θ1s from (β1s, β̇1s), the same gains on both axes.

        Parameters
        ----------
        k_tilt : float
            Pitch per tip-path-plane tilt [rad/rad].
        k_rate : float
            Pitch per tilt rate per radian of azimuth, β̇/Ω [rad/rad].
        gain : float
            Loop-gain multiplier g [-]; default 1.

        Returns
        -------
        TppLaw
            With no cross-axis terms.
        """
        return cls(K=((k_tilt, 0, k_rate, 0), (0, k_tilt, 0, k_rate)), gain=gain)

    @classmethod
    def from_individual(cls, law: IndividualBladeLaw) -> "TppLaw":
        """The same law applied to every blade, seen in the fixed frame (N ≥ 3, hover).

        ``θ_i = −K_β β_i − K_β̇ β̇_i/Ω`` projects (the rate of ``β1c cos ψ + β1s sin ψ``
        carries ``Ω(−β1c sin ψ + β1s cos ψ)``) to
        ``θ1c = −K_β β1c − K_β̇ (β̇1c/Ω + β1s)``, ``θ1s = −K_β β1s − K_β̇ (β̇1s/Ω − β1c)``.
        """
        kb, kr = law.k_beta, law.k_beta_dot
        return cls(K=((kb, kr, kr, 0.0), (-kr, kb, 0.0, kr)), gain=law.gain)

    @property
    def matrix(self) -> np.ndarray:
        """K, 2 × 4 [rad/rad]."""
        return np.array(self.K)

    def command(self, *, beta_1c: float, beta_1s: float, beta_1c_dot: float, beta_1s_dot: float,
                omega_rad_s: float, pilot=(0.0, 0.0), gain: float | None = None) -> tuple[float, float]:
        """Cyclic pitch commands, ``pilot − g K [β1c, β1s, β̇1c/Ω, β̇1s/Ω]``.

        Parameters
        ----------
        beta_1c, beta_1s : float
            Tip-path-plane tilt [rad].
        beta_1c_dot, beta_1s_dot : float
            Its rates [rad/s].
        omega_rad_s : float
            Rotor speed Ω [rad/s], non-zero.
        pilot : (float, float)
            Pilot cyclic input (θ1c, θ1s) [rad]; default none.
        gain : float or None
            Loop-gain multiplier g [-]; None: the law's own :attr:`gain`.

        Returns
        -------
        (float, float)
            (θ1c, θ1s) [rad].
        """
        g = self.gain if gain is None else gain
        y = np.array([beta_1c, beta_1s, beta_1c_dot / omega_rad_s, beta_1s_dot / omega_rad_s])
        u = np.asarray(pilot, dtype=float) - g * (self.matrix @ y)
        return float(u[0]), float(u[1])
