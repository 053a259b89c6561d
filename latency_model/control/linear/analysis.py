"""Loop analysis with the delay kept exact: poles, margins, the largest stable gain, a cost.

All functions take a :class:`~latency_model.control.linear.loop.Loop` and a loop-gain multiplier g
(``L(s) = g e^{−τs} G(s)``, the loop broken at the actuator).

**Closed-loop poles** with a delay are the roots of the quasi-polynomial
``χ(s) = det(sI − A + g e^{−τs} B C)``. :func:`closed_loop_poles` (``method="exact"``)
seeds Newton's method with the poles of a Padé model of order ``pade_order`` (8 by default)
and iterates on the exact χ (``s ← s − χ/χ'``, ``χ'/χ = tr(M⁻¹ M')`` by Jacobi's formula),
so the poles it returns solve the exact equation to ~1e-12 relative, whatever the Padé
error; the Padé order only has to put each seed in the right basin (tested: the
refined poles do not change from order 4 to 12, while the Padé poles themselves converge
towards them as the order rises). ``method="pade"`` returns the Padé model's poles.
Modes are named by continuation in g from the open-loop modes (``"blade"``, or
``"regressing"``/``"advancing"``, ``"actuator"``, ``"inflow"``, ``"data_lag"``).

**Margins** (:func:`margins`) are read from the exact ``L(jω)`` on a dense frequency grid
(logarithmic, plus points around every open-loop mode, plus a linear grid with steps of
0.02/τ) and each crossing is refined with ``scipy.optimize.brentq``. For m > 1 channels the
margins are those of a common perturbation ``k e^{−jφ} I`` of every actuator channel at once
(a common gain, phase or delay: what a data-system delay is), read from the characteristic
loci, the eigenvalues of ``L(jω)``, since ``det(I + k e^{−jφ} L) = Π (1 + k e^{−jφ} λ_i)``.

**The largest stable gain** (:func:`stable_gain_limit`): the open loop is stable (flap,
actuator and delay are), so as g rises from 0 the loop first becomes unstable when a
characteristic locus passes through −1/g: ``g_max = min 1/|λ_i(jω)|`` over the frequencies
where a locus crosses the negative real axis. ``method="nyquist"`` instead bisects on the
number of encirclements of the origin by ``det(I + L(jω))`` (the Nyquist criterion, exact
delay); the two agree (tested).

**Quadratic cost** (:func:`quadratic_cost`), Jitterbug-style (Lincoln & Cervin, 2002): the
stationary variance of the flap outputs (β, or β1c and β1s), plus ``control_weight`` times
that of the actuator command, when each pitch channel carries an independent disturbance
``d = ω_d/(s + ω_d) n`` of RMS σ_d (white n): two-sided spectrum
``S_d(ω) = 2σ_d² ω_d / (ω² + ω_d²)``. ``method="frequency"`` integrates
``(1/π)∫₀^∞ |T(jω)|² S_d(ω) dω`` with the exact delay (trapezoidal rule on the grid of
:func:`frequency_grid` with ``COST_LOG_POINTS`` logarithmic points); ``method="lyapunov"``
solves the Lyapunov equation of a Padé model (order 6 by default: the companion-form
realisation of order 8 and above is too ill-conditioned for it). The two agree to 1e-6 on
the rig (tested).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from latency_model.control.linear.data_system import pade_realization
from latency_model.control.linear.loop import Loop

#: Padé order of the seeds of the exact closed-loop poles [-].
PADE_SEED_ORDER = 8
#: Gain steps of the continuation that names the closed-loop modes [-].
CONTINUATION_STEPS = 40
#: Points of the logarithmic part of the frequency grid [-].
LOG_POINTS = 4000
#: Points of the logarithmic grid of the cost integral (trapezoidal; 1e-7 relative on the rig) [-].
COST_LOG_POINTS = 40000
#: Step of the linear part of the grid, times 1/τ [-]: resolves the delay's phase (1.1° a step).
DELAY_STEP = 0.02
#: Padé order of the Lyapunov cost [-]: 4 and 6 agree with the exact integral to 1e-7 on the rig;
#: from 8 the companion-form realisation loses accuracy in the command variance (1e-3).
LYAPUNOV_PADE_ORDER = 6
#: Allowed values of the ``method`` arguments.
POLE_METHODS = ("exact", "pade")
LIMIT_METHODS = ("crossing", "nyquist")
COST_METHODS = ("frequency", "lyapunov")


# --------------------------------------------------------------------------- results

@dataclass(frozen=True, kw_only=True)
class Mode:
    """One closed-loop mode: its pole (Im ≥ 0), damping ratio and frequencies.

    Attributes
    ----------
    name : str
        ``"blade"``, ``"regressing"``, ``"advancing"``, ``"coning"``, ``"actuator"``,
        ``"inflow"`` or ``"data_lag"``.
    pole_rad_s : complex
        s [rad/s]; for a mode that has split into two real poles, the slower one.
    damping_ratio : float
        ζ = −Re s / |s| [-] (1 for a real pole, < 0 when unstable).
    frequency_hz : float
        Damped frequency Im s / 2π [Hz].
    natural_frequency_hz : float
        |s| / 2π [Hz].
    """

    name: str
    pole_rad_s: complex
    damping_ratio: float
    frequency_hz: float
    natural_frequency_hz: float

    @classmethod
    def of(cls, name: str, s: complex) -> "Mode":
        """The mode of a pole, taken in the upper half-plane.

        Parameters
        ----------
        name : str
            The mode's name.
        s : complex
            A pole [rad/s], either of a conjugate pair.

        Returns
        -------
        Mode

        Examples
        --------
        >>> m = Mode.of("blade", complex(-3.0, -4.0))
        >>> m.pole_rad_s, m.damping_ratio, round(m.natural_frequency_hz * 2 * math.pi, 12)
        ((-3+4j), 0.6, 5.0)
        """
        s = complex(s.real, abs(s.imag))
        r = abs(s)
        return cls(name=name, pole_rad_s=s, damping_ratio=(-s.real / r if r > 0 else 1.0),
                   frequency_hz=s.imag / (2 * math.pi), natural_frequency_hz=r / (2 * math.pi))


@dataclass(frozen=True, kw_only=True)
class ClosedLoopPoles:
    """Closed-loop poles at one gain.

    Attributes
    ----------
    gain : float
        Loop-gain multiplier g [-].
    poles_rad_s : numpy.ndarray
        Every pole found [rad/s] (the delay's own far-left poles included), sorted by real part,
        rightmost last.
    modes : tuple of Mode
        The named modes (each continued from an open-loop mode).
    method : str
        ``"exact"`` (roots of the exact quasi-polynomial) or ``"pade"``.
    pade_order : int
        Padé order of the seeds (``"exact"``) or of the model (``"pade"``).
    """

    gain: float
    poles_rad_s: np.ndarray
    modes: tuple
    method: str
    pade_order: int

    def mode(self, name: str) -> Mode:
        """The least-damped mode of that name (``"blade"``, ``"regressing"``, ...)."""
        ms = [m for m in self.modes if m.name == name]
        if not ms:
            raise ValueError(f"name={name!r}: modes here are {sorted({m.name for m in self.modes})}")
        return max(ms, key=lambda m: (m.pole_rad_s.real, m.pole_rad_s.imag))

    @property
    def stable(self) -> bool:
        """All poles found have Re s < 0."""
        return bool(np.all(self.poles_rad_s.real < 0))


@dataclass(frozen=True, kw_only=True)
class RootLocus:
    """Named closed-loop poles against gain: ``poles_rad_s[k, j]`` is mode ``labels[j]`` at ``gains[k]``."""

    gains: np.ndarray
    poles_rad_s: np.ndarray
    labels: tuple


@dataclass(frozen=True, kw_only=True)
class Margins:
    """Stability margins of the loop broken at the actuator (exact delay).

    Attributes
    ----------
    gain : float
        The loop gain g they are for [-].
    gain_margin : float
        Factor on g to the stability limit [-] (inf when no locus crosses the negative axis).
    gain_margin_db : float
        The same in dB [dB].
    phase_margin_deg : float
        For a stable loop, the smallest extra phase *lag* at a gain crossover that puts a locus
        on −1, ``min (180° + ∠L) mod 360°`` in [0°, 360°) (a crossover with phase lead, where
        MATLAB and python-control would print a negative margin, counts by the lag it can
        take); for an unstable loop, ``180° + ∠L`` wrapped to (−180°, 180°], smallest in
        magnitude. inf without a gain crossover [deg].
    delay_margin_s : float
        Smallest extra delay that destabilises the loop [s]; 0 when unstable, inf without a
        gain crossover.
    gain_crossover_hz, phase_crossover_hz : float or None
        Where the phase margin and the gain margin are read [Hz].
    """

    gain: float
    gain_margin: float
    gain_margin_db: float
    phase_margin_deg: float
    delay_margin_s: float
    gain_crossover_hz: float | None
    phase_crossover_hz: float | None


@dataclass(frozen=True, kw_only=True)
class GainLimit:
    """The largest stable loop gain g_max [-], the frequency where it goes unstable [Hz], and how."""

    g_max: float
    frequency_hz: float | None
    method: str


@dataclass(frozen=True, kw_only=True)
class PitchDisturbance:
    """A pitch disturbance on every channel: white noise through ``ω_d/(s + ω_d)``.

    Parameters
    ----------
    rms_deg : float, default 0.5
        RMS of d [deg] (assumed).
    corner_hz : float, default 1.0
        Corner f_d = ω_d/2π [Hz] (assumed: gust-like, well below 1/rev).
    """

    rms_deg: float = 0.5
    corner_hz: float = 1.0

    def spectrum(self, w_rad_s) -> np.ndarray:
        """Two-sided power spectral density ``2σ_d²ω_d/(ω² + ω_d²)`` [rad² s/rad]."""
        s2, wd = math.radians(self.rms_deg) ** 2, 2 * math.pi * self.corner_hz
        w = np.asarray(w_rad_s, dtype=float)
        return 2 * s2 * wd / (w * w + wd * wd)


@dataclass(frozen=True, kw_only=True)
class QuadraticCost:
    """``J = Σ var(z) + control_weight · Σ var(u)`` [rad²], per output, and how it was computed."""

    value: float
    output_variance_rad2: tuple
    command_variance_rad2: tuple
    method: str


# --------------------------------------------------------------------------- grids

def _reference_frequencies(loop: Loop) -> np.ndarray:
    p = np.linalg.eigvals(loop.A)
    return p


def frequency_grid(loop: Loop, gain: float = 1.0, log_points: int = LOG_POINTS) -> np.ndarray:
    """The frequency grid the margin, limit and cost functions search.

    From 1e-4 to 1e4 times the largest open-loop |pole| (logarithmic), extended until
    ``|g G(jω)| < 0.1``; dense around each open-loop mode; with a delay, a linear grid of steps
    0.02/τ up to 400/τ. Sorted, unique, starting at 0 (or above it, with a pole at s = 0).

    Parameters
    ----------
    loop : Loop
        The loop; its open-loop poles, Ω and τ place the points.
    gain : float
        Loop-gain multiplier g [-] the upper end is extended for; default 1.
    log_points : int
        Points of the logarithmic part [-]; default :data:`LOG_POINTS` (the cost uses
        :data:`COST_LOG_POINTS`).

    Returns
    -------
    numpy.ndarray
        Frequencies ω [rad/s], increasing.
    """
    p = _reference_frequencies(loop)
    w_ref = max(float(np.max(np.abs(p))) if p.size else 1.0, loop.plant.omega_rad_s)
    w_hi = 1e4 * w_ref
    if loop.tau_s > 0:
        w_hi = max(w_hi, 400.0 / loop.tau_s)
    while gain * np.max(np.abs(loop.rational_response([w_hi]))) > 0.1 and w_hi < 1e12:
        w_hi *= 4.0
    marginal = p.size and np.min(np.abs(p)) <= 1e-12 * w_ref  # a pole at s = 0: leave ω = 0 out
    parts = [np.array([] if marginal else [0.0]), np.logspace(math.log10(w_ref) - 4, math.log10(w_hi), log_points)]
    for s in p:
        width = max(abs(s.real), 1e-3 * abs(s), 1e-6)
        parts.append(abs(s.imag) + width * np.linspace(-20, 20, 401))
    if loop.tau_s > 0:
        parts.append(np.arange(0.0, min(w_hi, 400.0 / loop.tau_s), DELAY_STEP / loop.tau_s))
    w = np.concatenate(parts)
    return np.unique(w[((w > 0) if marginal else (w >= 0)) & (w <= w_hi)])


def _loci(L: np.ndarray) -> np.ndarray:
    """Characteristic loci: eigenvalues of L (n_w, m, m), ordered continuously in frequency."""
    n, m = L.shape[0], L.shape[1]
    if m == 1:
        return L[:, 0, :]
    lam = np.linalg.eigvals(L)
    perms = list(itertools.permutations(range(m)))
    out = np.empty_like(lam)
    out[0] = lam[0]
    for k in range(1, n):
        prev = out[k - 1]
        best = min(perms, key=lambda p: float(np.sum(np.abs(lam[k, list(p)] - prev))))
        out[k] = lam[k, list(best)]
    return out


def _locus_at(loop: Loop, w: float, gain: float, near: complex) -> complex:
    L = loop.loop_response([w], gain)[0]
    if L.shape == (1, 1):  # one channel: the locus is L (what eigvals returns for it, exactly)
        return complex(L[0, 0])
    lam = np.linalg.eigvals(L)
    return complex(lam[np.argmin(np.abs(lam - near))])


def _crossings(loop: Loop, gain: float, w: np.ndarray, lam: np.ndarray, kind: str, *, largest: bool = False):
    """Refined frequencies [rad/s] and locus values where each locus crosses the negative real
    axis (``kind="phase"``) or the unit circle (``kind="gain"``).

    ``largest`` (phase crossings, for :func:`stable_gain_limit`): only the crossings that may be
    the one of largest |λ|: a crossing whose grid neighbours are both below half the smaller
    neighbour of another (one with both neighbours on the negative side) is left out (on a grid
    this dense |λ| hardly changes within a step): the delay's many crossings at high frequency,
    where |λ| is small."""
    from scipy.optimize import brentq

    cand = []
    for j in range(lam.shape[1]):
        x = lam[:, j]
        f = x.imag if kind == "phase" else np.abs(x) - 1.0
        sg = np.sign(f)
        # a sign change, or landing exactly on zero (counted once, from the side it comes from)
        idx = np.nonzero((sg[:-1] * sg[1:] < 0) | ((sg[1:] == 0) & (sg[:-1] != 0)))[0]
        for k in idx:
            if kind == "phase" and not (x[k].real < 0 or x[k + 1].real < 0):
                continue
            cand.append((j, k))
    if largest and cand:
        hi = [max(abs(lam[k, j]), abs(lam[k + 1, j])) for j, k in cand]
        # the floor: from crossings surely on the negative axis (both neighbours there)
        sure = [min(abs(lam[k, j]), abs(lam[k + 1, j])) for j, k in cand
                if lam[k, j].real < 0 and lam[k + 1, j].real < 0]
        if sure:
            cand = [c for c, h in zip(cand, hi) if h >= 0.5 * max(sure)]
    out = []
    for j, k in cand:
        x = lam[:, j]
        a, b = w[k], w[k + 1]

        def fun(om, a=a, b=b, xa=x[k], xb=x[k + 1]):
            t = (om - a) / (b - a)
            v = _locus_at(loop, om, gain, (1 - t) * xa + t * xb)
            return v.imag if kind == "phase" else abs(v) - 1.0

        try:
            om = brentq(fun, a, b, xtol=1e-13 * max(b, 1.0), rtol=1e-14)
        except ValueError:
            om = 0.5 * (a + b)
        t = (om - a) / (b - a)
        v = _locus_at(loop, om, gain, (1 - t) * x[k] + t * x[k + 1])
        if kind == "phase" and v.real >= 0:
            continue
        out.append((om, v))
    return out


# --------------------------------------------------------------------------- margins and limits

def margins(loop: Loop, gain: float = 1.0) -> Margins:
    """Gain, phase and delay margins of the loop broken at the actuator, exact delay.

    Parameters
    ----------
    loop : Loop
        The loop (:func:`~latency_model.control.linear.loop.build_loop`).
    gain : float
        Loop-gain multiplier g [-].

    Returns
    -------
    Margins

    Examples
    --------
    >>> import math
    >>> from latency_model.physics.flap import FlapCoefficients
    >>> from latency_model.control.linear import (blade_flap_plant, build_loop, IndividualBladeLaw,
    ...                                    DataSystem, ActuatorSpec)
    >>> p = blade_flap_plant(FlapCoefficients(1.3, 12.0, 3.69), 10 * math.pi)
    >>> law = IndividualBladeLaw(k_beta_dot=1.0)
    >>> m = margins(build_loop(plant=p, law=law, data=DataSystem.pure_delay(4.52e-3)), 5.0)
    >>> print(f"PM {m.phase_margin_deg:.1f} deg, GM {m.gain_margin:.2f}, DM {1e3 * m.delay_margin_s:.2f} ms")
    PM 80.1 deg, GM 5.66, DM 18.31 ms
    """
    w = frequency_grid(loop, gain)
    lam = _loci(loop.loop_response(w, gain))
    pc = _crossings(loop, gain, w, lam, "phase")
    gc = _crossings(loop, gain, w, lam, "gain")
    if pc:
        om, v = max(pc, key=lambda c: abs(c[1]))
        gm, f_pc = 1.0 / abs(v), om / (2 * math.pi)
    else:
        gm, f_pc = math.inf, None
    if gc:
        if gm > 1:  # stable: the smallest extra phase *lag* to reach −1 (what a delay takes away)
            pms = [(math.degrees((np.angle(v) + math.pi) % (2 * math.pi)), om) for om, v in gc]
            pm, om_c = min(pms, key=lambda x: x[0])
            dm = min(((np.angle(v) + math.pi) % (2 * math.pi)) / om for om, v in gc if om > 0)
        else:  # unstable: the usual 180° + ∠L in (−180°, 180°], smallest in magnitude
            pms = [(math.degrees(math.remainder(np.angle(v) + math.pi, 2 * math.pi)), om) for om, v in gc]
            pm, om_c = min(pms, key=lambda x: abs(x[0]))
            dm = 0.0
        f_gc = om_c / (2 * math.pi)
    else:
        pm, dm, f_gc = math.inf, math.inf, None
    return Margins(gain=float(gain), gain_margin=float(gm),
                   gain_margin_db=(20 * math.log10(gm) if math.isfinite(gm) else math.inf),
                   phase_margin_deg=float(pm), delay_margin_s=float(dm), gain_crossover_hz=f_gc,
                   phase_crossover_hz=f_pc)


def encirclements(loop: Loop, gain: float) -> int:
    """Clockwise encirclements of the origin by ``det(I + L(jω))``, ω from −∞ to ∞ (exact delay).

    The open loop is stable, so this is the number of closed-loop poles in the right half-plane.

    Parameters
    ----------
    loop : Loop
        A loop whose open loop is strictly stable.
    gain : float
        Loop-gain multiplier g [-].

    Returns
    -------
    int
        Encirclements [-], ≥ 0 for a strictly stable open loop; 0 means a stable closed loop.

    Raises
    ------
    ValueError
        When the open loop has a pole on the imaginary axis or to its right.
    """
    w = frequency_grid(loop, gain)
    if w[0] != 0.0 or np.max(np.linalg.eigvals(loop.A).real) >= 0:
        raise ValueError("encirclements needs a strictly stable open loop (no pole on the imaginary axis)")
    F = np.linalg.det(np.eye(loop.n_channels) + loop.loop_response(w, gain))
    ph = np.unwrap(np.angle(F))
    return int(round(-(ph[-1] - ph[0]) / math.pi))


def stable_gain_limit(loop: Loop, *, method: str = "crossing", rtol: float = 1e-6) -> GainLimit:
    """The largest loop gain g_max for which the closed loop is stable (exact delay).

    Parameters
    ----------
    loop : Loop
        Its open loop must be stable (it is for flap, actuator and data-system models); poles on
        the imaginary axis are accepted if a small gain stabilises them (e.g. an integrator).
    method : str
        ``"crossing"`` (``min 1/|λ_i|`` where a characteristic locus crosses the negative real
        axis, refined by brentq) or ``"nyquist"`` (bisection on :func:`encirclements`, to ``rtol``).
    rtol : float
        Relative width of the final bracket of ``"nyquist"`` [-]; default 1e-6.

    Returns
    -------
    GainLimit
        ``g_max`` is inf when no gain destabilises the loop (e.g. ideal rate feedback).

    Examples
    --------
    >>> import math
    >>> from latency_model.physics.flap import FlapCoefficients
    >>> from latency_model.control.linear import blade_flap_plant, build_loop, IndividualBladeLaw, DataSystem
    >>> p = blade_flap_plant(FlapCoefficients(1.3, 12.0, 3.69), 10 * math.pi)
    >>> law = IndividualBladeLaw(k_beta_dot=1.0)
    >>> for d in (DataSystem.ideal(), DataSystem.paper_1_64_rev(rev_hz=5.0), DataSystem.pure_delay(4.52e-3)):
    ...     print(d.kind, f"{stable_gain_limit(build_loop(plant=p, law=law, data=d)).g_max:.2f}")
    ideal inf
    paper_1_64_rev 40.91
    pure_delay 28.32
    """
    if np.max(np.linalg.eigvals(loop.A).real) > 0:
        raise ValueError("the open loop is unstable: g_max needs a stable open loop")
    if method == "crossing":
        w = frequency_grid(loop, 1.0)
        lam = _loci(loop.loop_response(w, 1.0))
        pc = _crossings(loop, 1.0, w, lam, "phase", largest=True)
        if not pc:
            return GainLimit(g_max=math.inf, frequency_hz=None, method=method)
        om, v = max(pc, key=lambda c: abs(c[1]))
        return GainLimit(g_max=1.0 / abs(v), frequency_hz=om / (2 * math.pi), method=method)
    elif method == "nyquist":
        lo, hi = 0.0, 1.0
        while encirclements(loop, hi) == 0:
            lo, hi = hi, 2.0 * hi
            if hi > 1e8:
                return GainLimit(g_max=math.inf, frequency_hz=None, method=method)
        while hi - lo > rtol * hi:
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if encirclements(loop, mid) == 0 else (lo, mid)
        return GainLimit(g_max=0.5 * (lo + hi), frequency_hz=None, method=method)
    else:
        raise ValueError(f"method={method!r}: must be one of {', '.join(map(repr, LIMIT_METHODS))}")


# --------------------------------------------------------------------------- poles

def _newton_ratio(loop: Loop, s: complex, gain: float, BC: np.ndarray, eye: np.ndarray) -> complex:
    """χ/χ' at ``s``: :meth:`Loop.characteristic`'s Newton ratio (the same operations), without χ."""
    E = gain * np.exp(-s * loop.tau_s) * BC
    M = s * eye - loop.A + E
    dM = eye - loop.tau_s * E
    try:
        tr = np.trace(np.linalg.solve(M, dM))
    except np.linalg.LinAlgError:  # s is a root to working precision
        return 0.0
    return 1.0 / tr if tr != 0 else np.inf


def _newton(loop: Loop, s0: complex, gain: float, iters: int = 60):
    s = complex(s0)
    BC = loop.B @ loop.C
    eye = np.eye(loop.A.shape[0])
    for _ in range(iters):
        r = _newton_ratio(loop, s, gain, BC, eye)
        if not np.isfinite(r):
            return None
        s -= r
        if abs(r) <= 1e-13 * max(abs(s), 1.0):
            return s
    return None


def _snap_real(s: complex) -> complex:
    """A root with a negligible imaginary part, as a real one (as :func:`_roots` returns it)."""
    return complex(s.real, 0.0) if abs(s.imag) < 1e-9 * max(abs(s), 1.0) else s


def _follow(loop: Loop, cur: np.ndarray, gain: float):
    """The named modes at ``gain`` by Newton from their poles ``cur`` at the previous gain of a
    continuation, or None where that is not safe (a root not found, two modes on one root, or
    a mode that moved further than half the distance to another mode's previous pole): the
    caller then finds every root and assigns them (:func:`root_locus`)."""
    nxt = np.empty_like(cur)
    for i, s0 in enumerate(cur):
        s = _newton(loop, s0, gain)
        if s is None:
            return None
        nxt[i] = _snap_real(s)
    d = np.abs(cur[:, None] - cur[None, :])
    np.fill_diagonal(d, np.inf)
    if np.any(np.abs(nxt - cur) > 0.5 * d.min(axis=1)):
        return None
    tol = 1e-7 * np.maximum(np.abs(nxt), 1.0)
    dn = np.abs(nxt[:, None] - nxt[None, :])
    np.fill_diagonal(dn, np.inf)
    if np.any(dn <= tol[:, None]):
        return None
    return nxt


def _roots(loop: Loop, gain: float, method: str, order: int) -> np.ndarray:
    if loop.tau_s == 0 or gain == 0:
        return np.linalg.eigvals(loop.A - gain * loop.B @ loop.C)
    seeds = np.linalg.eigvals(loop.pade_closed_loop(gain, order))
    if method == "pade":
        return seeds
    elif method != "exact":
        raise ValueError(f"method={method!r}: must be one of {', '.join(map(repr, POLE_METHODS))}")
    out = []
    for s0 in seeds:
        s = _newton(loop, s0, gain)
        if s is None:
            continue
        s = _snap_real(s)
        if all(abs(s - t) > 1e-7 * max(abs(s), 1.0) for t in out):
            out.append(s)
    return np.array(out, dtype=complex)


def root_locus(loop: Loop, gains, *, method: str = "exact", pade_order: int = PADE_SEED_ORDER) -> RootLocus:
    """Named closed-loop poles along increasing ``gains`` (from 0), by continuation.

    At the first gain every root is found (:func:`closed_loop_poles`'s method) and each named
    mode moves to the nearest one (an assignment that keeps modes apart); the open-loop modes at
    g = 0 give the names. At each next gain (``"exact"``, with a delay) each mode is Newton's
    root of the exact χ from its pole at the previous gain, the same root to ~1e-13 as from
    the Padé seeds in a few steps instead of every seed's; where that is not safe (a root not
    found, two modes on one root, a mode that jumped further than half the distance to
    another) every root is found and assigned, as at the first gain.

    Parameters
    ----------
    loop : Loop
        The loop.
    gains : array_like
        Loop-gain multipliers g [-], increasing from near 0 in steps small enough for the
        continuation (:data:`CONTINUATION_STEPS` to a gain is what :func:`closed_loop_poles` takes).
    method : {"exact", "pade"}
        As :func:`closed_loop_poles`.
    pade_order : int
        Padé order of the seeds or model [-]; default :data:`PADE_SEED_ORDER`.

    Returns
    -------
    RootLocus
        One row of poles [rad/s] per gain, one column per open-loop mode. A mode keeps its
        last pole at a gain where fewer roots than modes were found.
    """
    from scipy.optimize import linear_sum_assignment

    gains = np.asarray(gains, dtype=float)
    p0, labels = loop.open_loop_modes()
    cur = p0.copy()
    rows = []
    follow = method == "exact" and loop.tau_s != 0
    for k, g in enumerate(gains):
        if follow and k and g > 0:
            # the modes from their poles at the previous gain (a few Newton steps each); every
            # root, from the Padé seeds, only where that is not safe (:func:`_follow`)
            nxt = _follow(loop, cur, float(g))
            if nxt is not None:
                cur = nxt
                rows.append(cur.copy())
                continue
        r = _roots(loop, float(g), method, pade_order)
        if r.size >= cur.size:
            cost = np.abs(cur[:, None] - r[None, :])
            i, j = linear_sum_assignment(cost)
            nxt = cur.copy()
            nxt[i] = r[j]
            cur = nxt
        rows.append(cur.copy())
    return RootLocus(gains=gains, poles_rad_s=np.array(rows), labels=tuple(labels))


def closed_loop_poles(loop: Loop, gain: float, *, method: str = "exact", pade_order: int = PADE_SEED_ORDER,
                      steps: int = CONTINUATION_STEPS) -> ClosedLoopPoles:
    """Closed-loop poles and named modes at loop gain g.

    Parameters
    ----------
    loop : Loop
        The loop.
    gain : float
        g [-], >= 0.
    method : str
        ``"exact"``: roots of the exact characteristic quasi-polynomial, Newton from Padé seeds
        (module docstring); ``"pade"``: poles of the Padé model of order ``pade_order``.
        Without a delay both are the eigenvalues of ``A − gBC``.
    pade_order : int
        Order of the Padé seeds or model [-].
    steps : int
        Continuation steps from g = 0 that name the modes [-].

    Returns
    -------
    ClosedLoopPoles
        Every distinct pole found [rad/s] and the named modes.

    Examples
    --------
    >>> import math
    >>> from latency_model.physics.flap import FlapCoefficients
    >>> from latency_model.control.linear import blade_flap_plant, build_loop, IndividualBladeLaw, DataSystem
    >>> p = blade_flap_plant(FlapCoefficients(1.3, 12.0, 3.69), 10 * math.pi)
    >>> loop = build_loop(plant=p, law=IndividualBladeLaw(k_beta_dot=0.2), data=DataSystem.pure_delay(4.52e-3))
    >>> m = closed_loop_poles(loop, 1.0).mode("blade")
    >>> print(f"zeta {m.damping_ratio:.4f} at {m.frequency_hz:.3f} Hz")
    zeta 0.1928 at 5.366 Hz
    """
    gain = float(gain)
    loc = root_locus(loop, np.linspace(0.0, gain, max(int(steps), 1) + 1)[1:], method=method,
                     pade_order=pade_order)
    tracked = loc.poles_rad_s[-1]
    allp = _roots(loop, gain, method, pade_order)
    allp = np.concatenate([allp, tracked])
    uniq = []
    for s in allp:
        if all(abs(s - t) > 1e-7 * max(abs(s), 1.0) for t in uniq):
            uniq.append(s)
    uniq = np.array(sorted(uniq, key=lambda s: (s.real, s.imag)))
    modes = tuple(Mode.of(n, s) for n, s in zip(loc.labels, tracked) if s.imag >= 0 or
                  not np.any(np.abs(tracked - np.conj(s)) < 1e-9 * max(abs(s), 1.0)))
    return ClosedLoopPoles(gain=gain, poles_rad_s=uniq, modes=modes, method=method, pade_order=pade_order)


# --------------------------------------------------------------------------- responses and cost

def _closed_loop_maps(loop: Loop, w: np.ndarray, gain: float):
    """Phi B, Phi B_dist and (I + L)^-1 at jω: the pieces of every closed-loop response."""
    n = loop.A.shape[0]
    M = 1j * w[:, None, None] * np.eye(n) - loop.A
    rhs = np.concatenate([loop.B, loop.B_dist], axis=1).astype(complex)
    X = np.linalg.solve(M, np.broadcast_to(rhs, (w.size,) + rhs.shape))
    m = loop.n_channels
    PhiB, PhiBd = X[:, :, :m], X[:, :, m:]
    L = gain * np.exp(-1j * w * loop.tau_s)[:, None, None] * (loop.C @ PhiB)
    S = np.linalg.inv(np.eye(m) + L)
    return PhiB, PhiBd, S


def closed_loop_response(loop: Loop, gain: float, f_hz) -> np.ndarray:
    """Closed-loop response from the pilot/test input (added to the command) to the cost outputs, exact delay.

    This is what a chirp on the test input of the discrete-event loop identifies.

    Parameters
    ----------
    loop : Loop
        The loop.
    gain : float
        Loop-gain multiplier g [-].
    f_hz : array_like
        Frequencies [Hz].

    Returns
    -------
    numpy.ndarray of complex, shape (n_f, n_z, m)
        From each of the m command channels to each cost output (β, or β1c and β1s)
        [rad/rad].
    """
    w = 2 * math.pi * np.atleast_1d(np.asarray(f_hz, dtype=float))
    PhiB, _, S = _closed_loop_maps(loop, w, gain)
    return loop.C_cost @ PhiB @ S


def quadratic_cost(loop: Loop, gain: float, disturbance: PitchDisturbance | None = None, *,
                   control_weight: float = 0.0, method: str = "frequency",
                   pade_order: int = LYAPUNOV_PADE_ORDER) -> QuadraticCost:
    """Stationary quadratic cost of the flap response to a pitch disturbance (module docstring).

    Parameters
    ----------
    loop : Loop
        The loop.
    gain : float
        g [-].
    disturbance : PitchDisturbance or None
        None for the defaults (0.5° RMS, 1 Hz corner).
    control_weight : float
        Weight on the variance of the actuator command [-].
    method : str
        ``"frequency"`` (exact delay) or ``"lyapunov"`` (Padé of ``pade_order``).
    pade_order : int
        Padé order of the ``"lyapunov"`` model [-]; default :data:`LYAPUNOV_PADE_ORDER` (6).

    Returns
    -------
    QuadraticCost
        inf everywhere when the closed loop is unstable.

    Examples
    --------
    >>> import math
    >>> from latency_model.physics.flap import FlapCoefficients
    >>> from latency_model.control.linear import blade_flap_plant, build_loop, IndividualBladeLaw
    >>> p = blade_flap_plant(FlapCoefficients(1.3, 12.0, 3.69), 10 * math.pi)
    >>> loop = build_loop(plant=p, law=IndividualBladeLaw(k_beta_dot=1.0))
    >>> j0, j1 = (quadratic_cost(loop, g).value for g in (0.0, 1.0))
    >>> print(f"RMS flap {math.degrees(math.sqrt(j0)):.3f} -> {math.degrees(math.sqrt(j1)):.3f} deg")
    RMS flap 0.201 -> 0.175 deg
    """
    d = PitchDisturbance() if disturbance is None else disturbance
    m, nz = loop.n_channels, loop.C_cost.shape[0]
    if encirclements(loop, gain) != 0:
        inf = (math.inf,) * nz
        return QuadraticCost(value=math.inf, output_variance_rad2=inf, command_variance_rad2=(math.inf,) * m,
                             method=method)
    if method == "frequency":
        w = frequency_grid(loop, gain, COST_LOG_POINTS)
        PhiB, PhiBd, S = _closed_loop_maps(loop, w, gain)
        # u = −S g e^{−jωτ} C Φ B_d d ;  x = Φ B u + Φ B_d d
        e = gain * np.exp(-1j * w * loop.tau_s)[:, None, None]
        Tu = -S @ (e * (loop.C @ PhiBd))
        Tx = PhiB @ Tu + PhiBd
        Tz = loop.C_cost @ Tx
        Sd = d.spectrum(w)
        vz = tuple(float(np.trapezoid(np.sum(np.abs(Tz[:, k, :]) ** 2, axis=1) * Sd, w) / math.pi)
                   for k in range(nz))
        vu = tuple(float(np.trapezoid(np.sum(np.abs(Tu[:, k, :]) ** 2, axis=1) * Sd, w) / math.pi)
                   for k in range(m))
    elif method == "lyapunov":
        from scipy.linalg import solve_continuous_lyapunov

        Acl = loop.pade_closed_loop(gain, pade_order) if loop.tau_s > 0 else loop.A - gain * loop.B @ loop.C
        n, ncl = loop.A.shape[0], Acl.shape[0]
        wd = 2 * math.pi * d.corner_hz
        Aaug = np.zeros((ncl + m, ncl + m))
        Aaug[:ncl, :ncl] = Acl
        Aaug[:n, ncl:] = loop.B_dist
        Aaug[ncl:, ncl:] = -wd * np.eye(m)
        Bn = np.zeros((ncl + m, m))
        Bn[ncl:] = wd * np.eye(m)
        W = 2 * math.radians(d.rms_deg) ** 2 / wd  # white-noise intensity: var(d) = W ω_d / 2
        P = solve_continuous_lyapunov(Aaug, -W * Bn @ Bn.T)
        Cz = np.hstack([loop.C_cost, np.zeros((nz, ncl - n + m))])
        # u = −g (Padé output): read it from the closed-loop matrix's input coupling
        Cu = _command_map(loop, gain, pade_order, ncl, m)
        vz = tuple(float(v) for v in np.diag(Cz @ P @ Cz.T))
        vu = tuple(float(v) for v in np.diag(Cu @ P @ Cu.T))
    else:
        raise ValueError(f"method={method!r}: must be one of {', '.join(map(repr, COST_METHODS))}")
    return QuadraticCost(value=float(sum(vz) + control_weight * sum(vu)), output_variance_rad2=vz,
                         command_variance_rad2=vu, method=method)


def _command_map(loop: Loop, gain: float, order: int, ncl: int, m: int) -> np.ndarray:
    """Row map from the augmented Padé state to the command u = −g (C_d ξ + D_d C x)."""
    from scipy.linalg import block_diag


    n = loop.A.shape[0]
    out = np.zeros((m, ncl + m))
    if loop.tau_s == 0:
        out[:, :n] = -gain * loop.C
        return out
    _, _, Cd, Dd = pade_realization(loop.tau_s, order)
    Cd, Dd = block_diag(*[Cd] * m), block_diag(*[Dd] * m)
    out[:, :n] = -gain * Dd @ loop.C
    out[:, n:ncl] = -gain * Cd
    return out


def limit_mode(lp, g_max: float) -> str:
    """The flap mode that goes unstable at ``g_max``: ``"blade"``, or the least-damped of
    ``"regressing"`` and ``"advancing"`` just below the limit.

    Parameters
    ----------
    lp : Loop
        The closed loop (:func:`~latency_model.control.linear.loop.build_loop`).
    g_max : float
        Its largest stable loop gain [-].

    Returns
    -------
    str
        ``"blade"`` for a rotating-frame plant, else ``"regressing"`` or ``"advancing"``.
    """
    if lp.plant.frame == "rotating":
        return "blade"
    cl = closed_loop_poles(lp, 0.999 * g_max)
    return min(("regressing", "advancing"), key=lambda n: cl.mode(n).damping_ratio)

