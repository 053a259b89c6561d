"""Rotor speed schedule: rotor speed, azimuth and the times of the 1/rev pulse.

Pure functions, no SimPy. The speed is piecewise linear in time between breakpoints
``(t_s, rpm)`` and held constant outside them, so the azimuth is piecewise quadratic and
every 1/rev edge has a closed-form time. Blade 1 is at azimuth 0 at t = 0 (ψ = 0 aft,
positive counter-clockwise seen from above, DESIGN.md §3.1); the 1/rev pickup fires
when blade 1 passes ``pulse_azimuth_rad``.
"""

from __future__ import annotations

import math

import numpy as np

TWO_PI = 2.0 * math.pi
RPM_TO_RAD_S = TWO_PI / 60.0


class RotorSpeed:
    """A piecewise-linear rotor speed schedule.

    Parameters
    ----------
    breakpoints : sequence of (t_s, rpm)
        Times [s] (strictly increasing) and rotor speeds [rpm] (>= 0). One point means
        constant speed.
    pulse_azimuth_rad : float
        Azimuth of blade 1 at which the 1/rev pulse fires [rad].

    Examples
    --------
    >>> rs = RotorSpeed([(0.0, 300.0)])
    >>> float(rs.next_edge_at_or_after(0.0)), round(float(rs.next_edge_after(0.0)), 12)
    (0.0, 0.2)
    """

    def __init__(self, breakpoints, pulse_azimuth_rad: float = 0.0):
        pts = [(float(t), float(r)) for t, r in breakpoints]
        if not pts:
            raise ValueError("rpm profile: at least one (t_s, rpm) point is needed")
        ts = np.array([p[0] for p in pts])
        if np.any(np.diff(ts) <= 0):
            raise ValueError("rpm profile: times must increase strictly")
        if any(p[1] < 0 for p in pts):
            raise ValueError("rpm profile: rpm must be >= 0")
        self.t_s = ts
        self.omega_rad_s = np.array([p[1] for p in pts]) * RPM_TO_RAD_S
        self.pulse_azimuth_rad = float(pulse_azimuth_rad)
        # Azimuth at each breakpoint, integrating from psi(0) = 0.
        seg = np.diff(ts)
        area = 0.5 * (self.omega_rad_s[1:] + self.omega_rad_s[:-1]) * seg
        psi_bp = np.concatenate(([0.0], np.cumsum(area)))
        # Shift so that psi(0) = 0 even when the profile starts after or before t = 0.
        self._psi_bp = psi_bp - self._psi_raw(0.0, psi_bp)
        self.constant = len(pts) == 1

    # -- speed and azimuth -------------------------------------------------------
    def _psi_raw(self, t: float, psi_bp) -> float:
        ts, om = self.t_s, self.omega_rad_s
        if t <= ts[0]:
            return psi_bp[0] + om[0] * (t - ts[0])
        i = min(int(np.searchsorted(ts, t, side="right")) - 1, len(ts) - 1)
        dt = t - ts[i]
        if i == len(ts) - 1:
            return psi_bp[i] + om[i] * dt
        a = (om[i + 1] - om[i]) / (ts[i + 1] - ts[i])
        return psi_bp[i] + om[i] * dt + 0.5 * a * dt * dt

    def omega(self, t):
        """Rotor speed Ω(t) [rad/s] (scalar or array)."""
        return np.interp(t, self.t_s, self.omega_rad_s)

    def omega_dot(self, t):
        """Rotor acceleration dΩ/dt [rad/s²] (scalar or array)."""
        if self.constant:
            return np.zeros_like(np.asarray(t, dtype=float))
        slopes = np.diff(self.omega_rad_s) / np.diff(self.t_s)
        i = np.searchsorted(self.t_s, t, side="right") - 1
        inside = (i >= 0) & (i < len(slopes))
        return np.where(inside, slopes[np.clip(i, 0, len(slopes) - 1)], 0.0)

    def psi(self, t):
        """Azimuth of blade 1, ψ(t) [rad], unwrapped (scalar or array)."""
        if self.constant:
            return self.omega_rad_s[0] * np.asarray(t, dtype=float)
        t_arr = np.asarray(t, dtype=float)
        out = np.vectorize(lambda x: self._psi_raw(x, self._psi_bp), otypes=[float])(t_arr)
        return out if out.ndim else float(out)

    # -- 1/rev edges -------------------------------------------------------------
    def _time_of_psi(self, target: float) -> float:
        """First time at which ψ reaches ``target`` [s]; inf if it never does."""
        ts, om, pb = self.t_s, self.omega_rad_s, self._psi_bp
        if target <= pb[0]:
            return ts[0] + (target - pb[0]) / om[0] if om[0] > 0 else -math.inf
        i = int(np.searchsorted(pb, target, side="left")) - 1
        if i >= len(ts) - 1:
            i = len(ts) - 1
            return ts[i] + (target - pb[i]) / om[i] if om[i] > 0 else math.inf
        delta = target - pb[i]
        a = (om[i + 1] - om[i]) / (ts[i + 1] - ts[i])
        disc = om[i] * om[i] + 2.0 * a * delta
        # Stable root of om*tau + a*tau^2/2 = delta.
        denom = om[i] + math.sqrt(max(disc, 0.0))
        return ts[i] + (2.0 * delta / denom if denom > 0 else math.inf)

    def next_edge_at_or_after(self, t: float) -> float:
        """Time of the first 1/rev edge at or after ``t`` [s] (inf if the rotor stops).

        An edge is the pickup being *reached*; a rotor parked on the pickup gives none.
        """
        psi_t = float(self.psi(t))
        k = math.ceil((psi_t - self.pulse_azimuth_rad) / TWO_PI - 1e-12)
        for _ in range(4):
            te = self._time_of_psi(self.pulse_azimuth_rad + k * TWO_PI)
            if te == math.inf:
                return te
            if te >= t - 1e-15:
                return max(te, t)
            k += 1  # reached before t (or parked on it): the next one
        return math.inf  # pragma: no cover - psi is monotone, so the loop ends above

    def next_edge_after(self, t: float) -> float:
        """Time of the first 1/rev edge strictly after ``t`` [s] (inf if none)."""
        te = self.next_edge_at_or_after(t)
        if te <= t:
            psi_t = float(self.psi(t))
            k = round((psi_t - self.pulse_azimuth_rad) / TWO_PI) + 1
            te = self._time_of_psi(self.pulse_azimuth_rad + k * TWO_PI)
        return te

    def rev_period_before(self, t: float) -> float:
        """Duration of the revolution that ends at ``t`` [s] (for a warm-started hub clock)."""
        psi_t = float(self.psi(t))
        start = self._time_of_psi(psi_t - TWO_PI)
        return t - start if math.isfinite(start) else math.inf
