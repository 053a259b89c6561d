"""The swashplate servo in the discrete-event loop: exact between command updates.

The linear part is :class:`latency_model.control.linear.ActuatorSpec` (order 0, 1 or 2,
``H_a(s)`` in its docstring). The command ``u`` is held between updates, so on each
interval the servo is an LTI system with a constant input and its state has the closed
form ``x(t) = x_ss + V e^{Λ(t − t_i)} V⁻¹ (x_i − x_ss)`` (``A = V Λ V⁻¹``,
``x_ss = −A⁻¹ B u``): the pitch is known exactly at any instant, in sim time, with no
integration step of its own, and it is continuous across updates (order ≥ 1).

Limits (the linear analysis ignores them; :attr:`ServoTrack.limit_hits` counts when they
bind, so a stability run can say that they did not):

* position: the output pitch is clipped to ``±position_limit_deg`` about trim;
* rate (order 2): the pitch rate state is clipped to ``±rate_limit_deg_s`` at each update.
  Between updates the rate is that of the linear servo; the clip at updates is a
  simplification, documented here, not a model of a saturating servo amplifier. Order 1
  and 0 have no rate state and no rate limit.
"""

from __future__ import annotations

import math
from bisect import bisect_right

import numpy as np


class ServoTrack:
    """The servo's pitch as a function of time, from a growing list of held commands.

    Parameters
    ----------
    spec : latency_model.control.linear.ActuatorSpec
        Order, bandwidth [Hz], damping [-], rate [deg/s] and position [deg] limits.

    Commands must be added in time order (:meth:`command`); :meth:`theta` answers at any
    instant (before the first command the pitch is 0, the servo at rest at trim).
    """

    def __init__(self, spec):
        self.spec = spec
        self.order = spec.order
        self.pos_lim = math.radians(spec.position_limit_deg)
        self.rate_lim = math.radians(spec.rate_limit_deg_s)
        A, B, C = spec.matrices()
        self.A, self.B, self.C = A, B, C
        if self.order:
            lam, V = np.linalg.eig(A)
            if self.order == 2 and abs(lam[0] - lam[1]) < 1e-9 * abs(lam[0]):
                raise ValueError("actuator damping_ratio = 1 exactly has a repeated pole; use 0.999 or 1.001")
            self.lam, self.V, self.Vi = lam, V, np.linalg.inv(V)
            self.CV = (C @ V).ravel()
        self.t: list[float] = []
        self.u: list[float] = []
        self.z: list[np.ndarray] = []  # modal coefficients V^-1 (x_i - x_ss) per segment
        # the same as arrays, grown by doubling (theta is called at every sample and RK4 stage)
        self._n = 0
        self._ta = np.empty(64)
        self._ua = np.empty(64)
        self._za = np.empty((64, max(self.order, 1)), dtype=complex)
        self.x = np.zeros(self.order)
        self.limit_hits = {"rate": 0, "position": 0}

    def _state_at(self, i: int, t: float) -> np.ndarray:
        u = self.u[i]
        xss = np.zeros(self.order)
        xss[0] = u
        return xss + (self.V @ (np.exp(self.lam * (t - self.t[i])) * self.z[i])).real

    def command(self, t_s: float, u_rad: float) -> None:
        """Hold command ``u_rad`` [rad] from ``t_s`` [s] on (not before the last one)."""
        if self.t and t_s < self.t[-1]:
            raise ValueError(f"servo command at {t_s!r} s is before the previous one ({self.t[-1]!r} s)")
        if self.order:
            x = self._state_at(len(self.t) - 1, t_s) if self.t else self.x
            if self.order == 2 and abs(x[1]) > self.rate_lim:
                x = np.array([x[0], math.copysign(self.rate_lim, x[1])])
                self.limit_hits["rate"] += 1
            xss = np.zeros(self.order)
            xss[0] = u_rad
            self.z.append(self.Vi @ (x - xss))
        self.t.append(float(t_s))
        self.u.append(float(u_rad))
        n = self._n
        if n == self._ta.size:
            self._ta = np.concatenate([self._ta, np.empty(n)])
            self._ua = np.concatenate([self._ua, np.empty(n)])
            self._za = np.concatenate([self._za, np.empty_like(self._za)])
        self._ta[n], self._ua[n] = self.t[-1], self.u[-1]
        if self.order:
            self._za[n] = self.z[-1]
        self._n = n + 1

    def theta(self, t_s) -> np.ndarray:
        """Pitch [rad] at the instants ``t_s`` [s] (array), position-limited."""
        t = np.asarray(t_s, dtype=float)
        n = self._n
        if n and self.order and t.size and t.min() >= self._ta[n - 1]:
            # every instant in the last segment (the flap model asks at the present): the
            # same expression as below, without finding each instant's segment
            t_last = self._ta[n - 1]
            e = np.exp(self.lam[None, :] * (t.ravel() - t_last)[:, None])
            out = (self._ua[n - 1] + (e * self._za[n - 1] * self.CV[None, :]).sum(axis=1).real).reshape(t.shape)
            return self._limit(out)
        out = np.zeros(t.shape)
        if not self.t:
            return out
        ts = self._ta[:self._n]
        idx = np.searchsorted(ts, t, side="right") - 1
        on = idx >= 0
        if self.order == 0:
            out[on] = self._ua[idx[on]]
        else:
            i = idx[on]
            u = self._ua[i]
            Z = self._za[i]  # (n, order)
            e = np.exp(self.lam[None, :] * (t[on] - ts[i])[:, None])
            out[on] = u + (e * Z * self.CV[None, :]).sum(axis=1).real
        return self._limit(out)

    def _limit(self, out: np.ndarray) -> np.ndarray:
        """``out`` [rad] clipped to the position limit, counting the instants clipped."""
        over = np.abs(out) > self.pos_lim
        if over.any():
            self.limit_hits["position"] += int(over.sum())
            out = np.clip(out, -self.pos_lim, self.pos_lim)
        return out

    def command_at(self, t_s: float) -> float:
        """The held command in force at ``t_s`` [rad] (0 before the first)."""
        i = bisect_right(self.t, t_s) - 1
        return self.u[i] if i >= 0 else 0.0
