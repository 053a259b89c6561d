"""The observer's complementary filter, continuous and discrete (McKillip & Keller 2011).

Continuous form as printed in the paper, state ``y = {βΩ², β̇Ω}``, inputs the
reconstructed ``β_r Ω²`` and ``β̈_r``:

    ẏ = [[0, Ω], [0, 0]] y + {0, Ω} β̈_r + {K1, K2} (β_r Ω² − y1)

Its error dynamics have the characteristic polynomial ``s² + K1 s + K2 Ω``. The paper
says ``K1 = K2 = Ω`` makes it critically damped; the polynomial is then
``s² + Ω s + Ω²``: natural frequency Ω, damping ratio **0.5**, not 1. A truly critically
damped choice with the same natural frequency is ``K1 = 2Ω, K2 = Ω``
(:data:`GAIN_PRESETS` ``"critical"``). :func:`filter_poles` reports what the gains give.

**Discrete time.** The filter runs at each update's measured sample interval and rotor
speed. ``tustin`` (the default) is the bilinear discretisation, which keeps the filter's
phase to second order in ``ω Δt``; ``zoh`` holds the inputs over the interval and so
answers one sample later.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["GAIN_PRESETS", "ComplementaryFilter", "filter_matrices", "filter_poles", "settling_time_s"]

#: Gains ``(k1, k2)`` per rev, ``K1 = k1 Ω``, ``K2 = k2 Ω`` [-]: the paper's (damping ratio
#: 0.5) and the critically damped pair with the same natural frequency.
GAIN_PRESETS = {"paper": (1.0, 1.0), "critical": (2.0, 1.0)}

#: Entries kept in each cache of discrete matrices [-]: the rev's few distinct sample
#: intervals at a few rotor speeds, with room for a speed profile.
CACHE_ENTRIES = 4096


def filter_poles(k1_per_rev: float, k2_per_rev: float, omega_rad_s: float) -> dict:
    """Poles and damping of the printed filter with ``K1 = k1 Ω``, ``K2 = k2 Ω``.

    Parameters
    ----------
    k1_per_rev, k2_per_rev : float
        Gains per rev [-].
    omega_rad_s : float
        Rotor speed Ω [rad/s].

    Returns
    -------
    dict
        ``"poles"``: the two roots of ``s² + K1 s + K2 Ω``, imaginary part ascending
        [rad/s]; ``"natural_frequency_rad_s"``: ``√(K2 Ω)`` [rad/s];
        ``"damping_ratio"``: ``K1 / (2 √(K2 Ω))`` [-].

    Examples
    --------
    >>> round(filter_poles(1.0, 1.0, 31.4159)["damping_ratio"], 6)   # the paper's gains
    0.5
    >>> round(filter_poles(2.0, 1.0, 31.4159)["damping_ratio"], 6)   # critically damped
    1.0
    """
    K1, K2 = k1_per_rev * omega_rad_s, k2_per_rev * omega_rad_s
    roots = np.roots([1.0, K1, K2 * omega_rad_s])
    wn = math.sqrt(K2 * omega_rad_s)
    return {"poles": [complex(r) for r in sorted(roots, key=lambda z: z.imag)],
            "natural_frequency_rad_s": wn, "damping_ratio": K1 / (2.0 * wn)}


def settling_time_s(k1_per_rev: float, k2_per_rev: float, omega_rad_s: float) -> float:
    """2 % settling time of the filter from rest, ``4 / min |Re p|`` over its poles.

    Parameters
    ----------
    k1_per_rev, k2_per_rev : float
        Gains per rev [-].
    omega_rad_s : float
        Rotor speed Ω [rad/s] (not above 0: no rotation, 0 s).

    Returns
    -------
    float
        Settling time [s] (inf for a pole on the imaginary axis).

    Examples
    --------
    >>> round(settling_time_s(1.0, 1.0, 10 * 3.141592653589793), 4)   # the paper's gains at 300 rpm: 8 / Ω
    0.2546
    """
    if not omega_rad_s > 0:
        return 0.0
    slow = min(-complex(p).real for p in filter_poles(k1_per_rev, k2_per_rev, omega_rad_s)["poles"])
    return 4.0 / slow if slow > 0 else math.inf


def _tustin(K1: float, K2: float, om: float, dt: float):
    """Φ, G with ``y_k = Φ y_{k-1} + G (u_k + u_{k-1})`` (bilinear), as nested tuples."""
    h = 0.5 * dt
    # A = [[-K1, om], [-K2, 0]], B = [[K1, 0], [K2, om]]
    # L = (I - h A)^-1 with I - hA = [[1 + h K1, -h om], [h K2, 1]]
    a, b, c, d = 1.0 + h * K1, -h * om, h * K2, 1.0
    det = a * d - b * c
    li = ((d / det, -b / det), (-c / det, a / det))
    # I + h A = [[1 - h K1, h om], [-h K2, 1]]
    ip = ((1.0 - h * K1, h * om), (-h * K2, 1.0))
    hb = ((h * K1, 0.0), (h * K2, h * om))

    def mul(x, y):
        return ((x[0][0] * y[0][0] + x[0][1] * y[1][0], x[0][0] * y[0][1] + x[0][1] * y[1][1]),
                (x[1][0] * y[0][0] + x[1][1] * y[1][0], x[1][0] * y[0][1] + x[1][1] * y[1][1]))

    return mul(li, ip), mul(li, hb)


def _zoh(K1: float, K2: float, om: float, dt: float):
    """Φ, G with ``y_k = Φ y_{k-1} + G u_{k-1}`` (inputs held over the interval)."""
    A = np.array([[-K1, om], [-K2, 0.0]])
    B = np.array([[K1, 0.0], [K2, om]])
    aug = np.zeros((4, 4))
    aug[:2, :2] = A * dt
    aug[:2, 2:] = B * dt
    from scipy.linalg import expm  # only for "zoh" (the default is Tustin's): 0.2 s to import

    e = expm(aug)
    return tuple(map(tuple, e[:2, :2])), tuple(map(tuple, e[:2, 2:]))


def filter_matrices(K1: float, K2: float, om: float, dt: float, method: str):
    """Discrete matrices of the filter (module docstring) over one interval.

    The error dynamics ``A = [[-K1, Ω], [-K2, 0]]`` with input matrix
    ``B = [[K1, 0], [K2, Ω]]`` on ``u = {β_r Ω², β̈_r}``.

    Parameters
    ----------
    K1 : float
        Position gain [rad/s].
    K2 : float
        Rate gain [rad/s].
    om : float
        Rotor speed Ω [rad/s].
    dt : float
        Interval [s].
    method : {"tustin", "zoh"}
        ``"tustin"``: ``y_k = Φ y_{k-1} + G (u_k + u_{k-1})``; ``"zoh"``:
        ``y_k = Φ y_{k-1} + G u_{k-1}``.

    Returns
    -------
    (Φ, G) : two 2 × 2 nested tuples of float
        Φ [-], G [s] (Tustin: half the interval's input weight per sample).
    """
    if method == "tustin":
        return _tustin(K1, K2, om, dt)
    if method == "zoh":
        return _zoh(K1, K2, om, dt)
    raise ValueError(f"discretization = {method!r}: allowed 'tustin', 'zoh'")


class ComplementaryFilter:
    """The discrete complementary filter of one blade, stepped at measured intervals.

    The state is ``y1 = β̂ Ω²`` [rad/s²] and ``y2 = β̂̇ Ω`` [rad/s²]; the estimate is
    ``β̂ = y1 / Ω²``, ``β̂̇ = y2 / Ω`` at the update's Ω.

    Parameters
    ----------
    k1_per_rev, k2_per_rev : float
        Gains ``K1 = k1 Ω``, ``K2 = k2 Ω`` [-].
    discretization : {"tustin", "zoh"}

    Attributes
    ----------
    y1, y2 : float
        The state [rad/s²] (0 at rest).
    u_prev : tuple of float or None
        The last inputs ``(β_r Ω², β̈_r)`` [rad/s²] (None: the next step starts from rest).
    held_dt : float
        Intervals the filter has not been stepped over, because their frames were HELD
        [s]: the next step spans them, so the filter's time stays the host's.
    """

    def __init__(self, *, k1_per_rev: float, k2_per_rev: float, discretization: str):
        if discretization not in ("tustin", "zoh"):
            raise ValueError(f"discretization = {discretization!r}: allowed 'tustin', 'zoh'")
        self.k1, self.k2 = k1_per_rev, k2_per_rev
        self.method = discretization
        self._tustin = discretization == "tustin"
        self.y1 = self.y2 = 0.0
        self.u_prev = None
        self.held_dt = 0.0
        # Matrices by rounded (Ω, Δt), and in front of it by the exact pair: the front
        # answers what the rounded one would (its entries stay), without rounding every step.
        self._cache: dict = {}
        self._exact: dict = {}
        # What step() reads: the same matrices flattened, by the exact (Ω, Δt), and the
        # last pair used (within a rev Ω stays and most intervals are equal).
        self._flat: dict = {}
        self._last = (math.nan, math.nan, None)

    def matrices(self, om: float, dt: float):
        """(Φ, G) of :func:`filter_matrices` at rotor speed ``om`` [rad/s] over ``dt`` [s], cached.

        Parameters
        ----------
        om : float
            Rotor speed Ω [rad/s].
        dt : float
            Interval [s].

        Returns
        -------
        (Φ, G) : two 2 × 2 nested tuples of float
        """
        m = self._exact.get((om, dt))
        if m is not None:
            return m
        key = (round(om, 9), round(dt, 12))
        m = self._cache.get(key)
        if m is None:
            m = filter_matrices(self.k1 * om, self.k2 * om, om, dt, self.method)
            if len(self._cache) < CACHE_ENTRIES:
                self._cache[key] = m
        if len(self._exact) < CACHE_ENTRIES:
            self._exact[(om, dt)] = m
        return m

    def reset(self) -> None:
        """Back to rest: the next step starts the filter from rest (the paper's Figure 18
        start-up transient)."""
        self.y1 = self.y2 = 0.0
        self.u_prev = None
        self.held_dt = 0.0

    def restart_at(self, om2b: float) -> None:
        """Re-initialise on the position input ``om2b`` = β_r Ω² [rad/s²], at rest in rate:
        the estimate continues from β̂ = β_r, β̂̇ = 0."""
        self.y1, self.y2 = om2b, 0.0
        self.u_prev = None

    def hold(self, dt: float) -> None:
        """A HELD frame: the filter is not stepped now; its interval ``dt`` [s] is added to
        the next step."""
        self.held_dt += dt

    def step(self, om2b: float, bdd: float, om: float, dt: float) -> tuple[float, float]:
        """One step with the inputs of this update.

        Parameters
        ----------
        om2b : float
            Reconstructed β_r Ω² [rad/s²].
        bdd : float
            Reconstructed β̈_r [rad/s²].
        om : float
            Measured rotor speed Ω [rad/s], above 0.
        dt : float
            Measured sample interval [s], above 0 (the HELD intervals are added to it).

        Returns
        -------
        (beta_hat_rad, beta_dot_hat_rad_s) : tuple of float
            The estimate β̂ [rad] and β̂̇ [rad/s].
        """
        if self.u_prev is None or dt <= 0:
            # First sample: start from rest, as the paper's Figure 18 start-up transient does.
            self.u_prev = (om2b, bdd)
        step = dt
        if self.held_dt:
            # The frames held since the last step: one step spans them (Tustin: the
            # trapezoid from the last input used to this one), so no interval is lost.
            step += self.held_dt
            self.held_dt = 0.0
        last_om, last_dt, m = self._last
        if om != last_om or step != last_dt:
            m = self._flat.get((om, step))
            if m is None:
                ((a, b), (c, d)), ((e, f), (g, h)) = self.matrices(om, step)
                m = (a, b, c, d, e, f, g, h)
                if len(self._flat) < CACHE_ENTRIES:
                    self._flat[(om, step)] = m
            self._last = (om, step, m)
        p00, p01, p10, p11, g00, g01, g10, g11 = m
        p1, p2 = self.u_prev
        if self._tustin:
            w1, w2 = om2b + p1, bdd + p2
        else:
            w1, w2 = p1, p2
        x1, x2 = self.y1, self.y2
        y1 = p00 * x1 + p01 * x2 + g00 * w1 + g01 * w2
        y2 = p10 * x1 + p11 * x2 + g10 * w1 + g11 * w2
        self.y1, self.y2 = y1, y2
        self.u_prev = (om2b, bdd)
        return y1 / (om * om), y2 / om

    def steps(self, om2b, bdd, om: float, dt) -> tuple[list, list]:
        """:meth:`step` after step, over a run of updates at one rotor speed, with no HELD
        interval to add (the observer's steady updates): the same numbers.

        Parameters
        ----------
        om2b, bdd : sequence of float
            Each update's reconstructed β_r Ω² and β̈_r [rad/s²].
        om : float
            Measured rotor speed Ω [rad/s], above 0.
        dt : sequence of float
            Each update's measured sample interval [s], above 0.

        Returns
        -------
        (beta_hat_rad, beta_dot_hat_rad_s) : two lists of float
            Each update's estimate β̂ [rad] and β̂̇ [rad/s].
        """
        if self.u_prev is None or self.held_dt:
            raise ValueError("steps: the filter has no last input, or a held interval to add (use step)")
        p1, p2 = self.u_prev
        y1, y2, flat, tustin = self.y1, self.y2, self._flat, self._tustin
        last_om, last_dt, m = self._last
        om_sq = om * om
        b_hat, bd_hat = [], []
        for u1, u2, h in zip(om2b, bdd, dt):
            if om != last_om or h != last_dt:
                m = flat.get((om, h))
                if m is None:
                    ((a, b), (c, d)), ((e, f), (g, g11)) = self.matrices(om, h)
                    m = (a, b, c, d, e, f, g, g11)
                    if len(flat) < CACHE_ENTRIES:
                        flat[(om, h)] = m
                last_om, last_dt = om, h
            p00, p01, p10, p11, g00, g01, g10, g11 = m
            if tustin:
                w1, w2 = u1 + p1, u2 + p2
            else:
                w1, w2 = p1, p2
            y1, y2 = p00 * y1 + p01 * y2 + g00 * w1 + g01 * w2, p10 * y1 + p11 * y2 + g10 * w1 + g11 * w2
            p1, p2 = u1, u2
            b_hat.append(y1 / om_sq)
            bd_hat.append(y2 / om)
        self.y1, self.y2, self.u_prev, self._last = y1, y2, (p1, p2), (last_om, last_dt, m)
        return b_hat, bd_hat

    def coast(self, om: float, dt: float) -> tuple[float, float]:
        """One step on the last inputs (a COASTING frame, no new data).

        Parameters
        ----------
        om : float
            Measured rotor speed Ω [rad/s], above 0.
        dt : float
            Sample interval [s] (the HELD intervals are added to it).

        Returns
        -------
        (beta_hat_rad, beta_dot_hat_rad_s) : tuple of float
            The estimate β̂ [rad] and β̂̇ [rad/s].
        """
        step, self.held_dt = dt + self.held_dt, 0.0
        P, G = self.matrices(om, step)
        p1, p2 = self.u_prev
        w1, w2 = (2.0 * p1, 2.0 * p2) if self._tustin else (p1, p2)
        y1 = P[0][0] * self.y1 + P[0][1] * self.y2 + G[0][0] * w1 + G[0][1] * w2
        y2 = P[1][0] * self.y1 + P[1][1] * self.y2 + G[1][0] * w1 + G[1][1] * w2
        self.y1, self.y2 = y1, y2
        return y1 / (om * om), y2 / om

    def settling_time_s(self, omega_rad_s: float) -> float:
        """:func:`settling_time_s` of these gains at Ω = ``omega_rad_s`` [rad/s] [s]."""
        return settling_time_s(self.k1, self.k2, omega_rad_s)

    def analysis(self, omega_rad_s: float, dt_s: float) -> dict:
        """Poles and damping of the gains (continuous and discrete), and the critically
        damped alternative.

        Parameters
        ----------
        omega_rad_s : float
            Rotor speed Ω [rad/s].
        dt_s : float
            Sample interval of the discrete poles [s].

        Returns
        -------
        dict
            ``k1_per_rev``, ``k2_per_rev`` [-]; ``poles`` and ``discrete_poles`` as
            ``[real, imag]`` pairs ([rad/s], and [-] in the z-plane);
            ``natural_frequency_rad_s``; ``damping_ratio`` [-]; ``discretization``;
            ``critically_damped_gains``.
        """
        cont = filter_poles(self.k1, self.k2, omega_rad_s)
        P, _ = filter_matrices(self.k1 * omega_rad_s, self.k2 * omega_rad_s, omega_rad_s, dt_s, self.method)
        zd = np.linalg.eigvals(np.array(P))
        return {
            "k1_per_rev": self.k1, "k2_per_rev": self.k2,
            "poles": [[p.real, p.imag] for p in cont["poles"]],
            "natural_frequency_rad_s": cont["natural_frequency_rad_s"],
            "damping_ratio": cont["damping_ratio"],
            "discrete_poles": [[complex(z).real, complex(z).imag] for z in zd],
            "discretization": self.method,
            "critically_damped_gains": {"k1_per_rev": 2.0, "k2_per_rev": 1.0,
                                        "damping_ratio": filter_poles(2.0, 1.0, omega_rad_s)["damping_ratio"]},
        }
