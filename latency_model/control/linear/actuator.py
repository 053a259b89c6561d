"""The swashplate servo between the control law and the blades.

Linear part: the commanded pitch passes through ``H_a(s)`` per channel, one of

- order 0: ``H_a = 1`` (ideal actuator);
- order 1: ``H_a = ω_a / (s + ω_a)``, ``ω_a = 2π f_bw`` (−3 dB at ``f_bw``);
- order 2: ``H_a = ω_a² / (s² + 2ζω_a s + ω_a²)`` (−3 dB at ``f_bw`` exactly when ζ = 1/√2).

Nonlinear part, for the discrete-event loop only (the linear analysis ignores it): the
servo's pitch rate is clipped to ``rate_limit_deg_s`` and its position to
``±position_limit_deg`` about the trim. Typical figures for a small electric servo on a model
rotor's swashplate; the paper gives none, so every default here is an assumption.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: The allowed values of :attr:`ActuatorSpec.order`.
ORDERS = (0, 1, 2)


@dataclass(frozen=True, kw_only=True)
class ActuatorSpec:
    """A swashplate servo: bandwidth, damping, rate and position limits.

    Parameters
    ----------
    order : int, default 2
        0 (ideal), 1 (first-order lag) or 2 (second-order) [-].
    bandwidth_hz : float, default 10.0
        −3 dB bandwidth f_bw [Hz] (assumed: 2/rev at 300 rpm).
    damping_ratio : float, default 1/√2
        ζ of the second-order model [-] (assumed; 1/√2 makes ``bandwidth_hz`` the −3 dB point).
    rate_limit_deg_s : float, default 300.0
        Largest blade-pitch rate [deg/s] (assumed), for the discrete-event loop.
    position_limit_deg : float, default 10.0
        Largest pitch excursion about trim [deg] (assumed), for the discrete-event loop.

    Examples
    --------
    >>> a = ActuatorSpec()
    >>> print(f"{abs(a.response(10.0)[0]):.4f}")          # −3 dB at the bandwidth
    0.7071
    >>> ActuatorSpec(order=0).response([1.0, 50.0])
    array([1.+0.j, 1.+0.j])
    """

    order: int = 2
    bandwidth_hz: float = 10.0
    damping_ratio: float = 1.0 / math.sqrt(2.0)
    rate_limit_deg_s: float = 300.0
    position_limit_deg: float = 10.0

    def __post_init__(self):
        if self.order not in ORDERS or isinstance(self.order, bool):
            raise ValueError(f"order={self.order!r}: must be one of {ORDERS}")
        for name in ("bandwidth_hz", "damping_ratio", "rate_limit_deg_s", "position_limit_deg"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name}={v!r}: must be a finite number > 0")
            object.__setattr__(self, name, float(v))

    @classmethod
    def ideal(cls) -> "ActuatorSpec":
        """``H_a = 1``: the command is the blade pitch."""
        return cls(order=0)

    @property
    def omega_rad_s(self) -> float:
        """ω_a = 2π f_bw [rad/s]."""
        return 2.0 * math.pi * self.bandwidth_hz

    def matrices(self):
        """``(A, B, C)`` of one channel, state ``[θ]`` or ``[θ, θ̇]`` [rad, rad/s]; empty for order 0."""
        w, z = self.omega_rad_s, self.damping_ratio
        if self.order == 0:
            return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0))
        if self.order == 1:
            return np.array([[-w]]), np.array([[w]]), np.array([[1.0]])
        return (np.array([[0.0, 1.0], [-w * w, -2.0 * z * w]]), np.array([[0.0], [w * w]]),
                np.array([[1.0, 0.0]]))

    def response(self, f_hz) -> np.ndarray:
        """``H_a(j2πf)`` [-] at ``f_hz`` [Hz]."""
        s = 2j * math.pi * np.atleast_1d(np.asarray(f_hz, dtype=float))
        w, z = self.omega_rad_s, self.damping_ratio
        if self.order == 0:
            return np.ones_like(s)
        if self.order == 1:
            return w / (s + w)
        return w * w / (s * s + 2 * z * w * s + w * w)

    def statespace(self):
        """One channel as a ``control.StateSpace`` (a static gain of 1 for order 0)."""
        import control

        if self.order == 0:
            return control.ss([], [], [], [[1.0]])
        return control.ss(*self.matrices(), [[0.0]])
