"""The data system in the loop, as its equivalent linear model.

Every model here is ``x̂(s) = K e^{−τs} / (T s + 1) · R(φ) x(s)`` acting on the law's vector
(the flap angles and per-rev rates), with

- ``"ideal"``: K = 1, τ = 0, no lag, φ = 0 (instantaneous state feedback);
- ``"pure_delay"``: K e^{−τs} (the fitted equivalent delay, hold included for a
  continuous-time loop: :class:`latency_model.delay.export.EquivalentModel`);
- ``"loes"``: K e^{−τs}/(Ts + 1);
- ``"paper_1_64_rev"``: e^{−τs} with τ = 1/64 rev, the paper's "worst-case estimate delay
  of about 1/64 rev" (3.125 ms at 300 rpm).

``R(φ)`` rotates the tip-path-plane pair ``(β1c, β1s)`` (and the pair of rates) by
``φ = coupling_deg``, counter-clockwise: ``β̂1c = cos φ β1c − sin φ β1s``,
``β̂1s = sin φ β1c + cos φ β1s``. That is what a per-blade delay τ becomes in the fixed
frame when the multiblade transform uses the azimuth at the present instant
(DESIGN.md §6.1): with ``β̂_i(t) = β_i(t − τ)`` and ψ_i(t) = ψ_i(t − τ) + Ωτ, the projection
gives exactly ``(β̂1c, β̂1s)(t) = R(Ωτ) (β1c, β1s)(t − τ)`` for N ≥ 3 identical blades
(tested). Using each sample's own azimuth removes the rotation (φ = 0). For one blade in
the rotating frame φ must be 0.

python-control has no pure delay (python-control issue #628 on GitHub), so the delay is kept exact here: loop
functions evaluate ``e^{−jωτ}`` on frequency grids and solve the exact characteristic
equation; Padé approximants (:func:`pade_realization`) are used only where a rational model
is needed, and say so.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from latency_model.delay.pade import pade_coefficients

#: The allowed values of :attr:`DataSystem.kind`.
KINDS = ("ideal", "pure_delay", "loes", "paper_1_64_rev")


#: A fitted LOES lag shorter than this is taken as part of its delay (τ + T, no lag) [s]: the
#: fits return T ≈ 0 (not identifiable) when the pure delay fits as well.
LOES_MIN_T_S = 1.0e-6

@dataclass(frozen=True, kw_only=True)
class DataSystem:
    """An equivalent linear model of the data system: ``K e^{−τs}/(Ts + 1)`` and a rotation.

    Parameters
    ----------
    kind : str
        One of ``KINDS`` (a label; the numbers below define the model).
    tau_s : float, default 0.0
        Delay τ [s], >= 0.
    K : float, default 1.0
        Gain [-], non-zero.
    T_s : float or None, default None
        Lag T [s], > 0, for ``"loes"``; None otherwise.
    coupling_deg : float, default 0.0
        Rotation φ of the (β1c, β1s) pair [deg] (multiblade loops only).

    Examples
    --------
    >>> d = DataSystem.paper_1_64_rev(rev_hz=5.0)
    >>> d.tau_s
    0.003125
    >>> print(f"{np.degrees(np.angle(d.response(5.0)[0])):.2f} deg at 1/rev")
    -5.62 deg at 1/rev
    """

    kind: str
    tau_s: float = 0.0
    K: float = 1.0
    T_s: float | None = None
    coupling_deg: float = 0.0

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"kind={self.kind!r}: must be one of {', '.join(map(repr, KINDS))}")
        tau = float(self.tau_s)
        if not (math.isfinite(tau) and tau >= 0):
            raise ValueError(f"tau_s={self.tau_s!r}: must be a finite delay >= 0 s")
        object.__setattr__(self, "tau_s", tau)
        if not (math.isfinite(float(self.K)) and float(self.K) != 0):
            raise ValueError(f"K={self.K!r}: must be finite and non-zero")
        object.__setattr__(self, "K", float(self.K))
        if (self.kind == "loes") != (self.T_s is not None):
            raise ValueError(f"T_s={self.T_s!r}: kind 'loes' needs a lag T_s > 0 s, the others None")
        if self.T_s is not None:
            if not (math.isfinite(float(self.T_s)) and float(self.T_s) > 0):
                raise ValueError(f"T_s={self.T_s!r}: must be > 0 s")
            object.__setattr__(self, "T_s", float(self.T_s))
        if self.kind == "ideal" and (tau != 0 or self.K != 1.0):
            raise ValueError("kind 'ideal' has tau_s = 0 and K = 1")
        if not math.isfinite(float(self.coupling_deg)):
            raise ValueError(f"coupling_deg={self.coupling_deg!r}: must be finite")
        object.__setattr__(self, "coupling_deg", float(self.coupling_deg))

    # -- constructors --------------------------------------------------------------------
    @classmethod
    def ideal(cls) -> "DataSystem":
        """No data system: the law sees the true state, instantly."""
        return cls(kind="ideal")

    @classmethod
    def pure_delay(cls, tau_s: float, *, K: float = 1.0, coupling_deg: float = 0.0) -> "DataSystem":
        """A pure delay ``K e^{−τs}``, optionally with a tip-path-plane rotation.

        Parameters
        ----------
        tau_s : float
            Delay τ [s], >= 0.
        K : float
            Gain [-], non-zero; default 1.
        coupling_deg : float
            Rotation φ of the (β1c, β1s) pair [deg]; default 0 (multiblade loops only).

        Returns
        -------
        DataSystem
            Kind ``"pure_delay"``.
        """
        return cls(kind="pure_delay", tau_s=tau_s, K=K, coupling_deg=coupling_deg)

    @classmethod
    def loes(cls, *, tau_s: float, T_s: float, K: float = 1.0, coupling_deg: float = 0.0) -> "DataSystem":
        """A low-order equivalent system ``K e^{−τs}/(Ts + 1)``.

        Parameters
        ----------
        tau_s : float
            Delay τ [s], >= 0.
        T_s : float
            Lag T [s], > 0.
        K : float
            Gain [-], non-zero; default 1.
        coupling_deg : float
            Rotation φ of the (β1c, β1s) pair [deg]; default 0.

        Returns
        -------
        DataSystem
            Kind ``"loes"``.
        """
        return cls(kind="loes", tau_s=tau_s, K=K, T_s=T_s, coupling_deg=coupling_deg)

    @classmethod
    def paper_1_64_rev(cls, *, rev_hz: float, coupling_deg: float = 0.0) -> "DataSystem":
        """The paper's "worst-case estimate delay of about 1/64 rev" as a pure delay.

        Parameters
        ----------
        rev_hz : float
            Rotor 1/rev [Hz], > 0 (5 Hz at the paper's 300 rpm: τ = 3.125 ms).
        coupling_deg : float
            Rotation φ of the (β1c, β1s) pair [deg]; default 0.

        Returns
        -------
        DataSystem
            Kind ``"paper_1_64_rev"``, ``tau_s = 1 / (64 rev_hz)``.
        """
        return cls(kind="paper_1_64_rev", tau_s=1.0 / (64.0 * float(rev_hz)), coupling_deg=coupling_deg)

    @classmethod
    def from_equivalent(cls, model, *, coupling_deg: float = 0.0) -> "DataSystem":
        """From a :class:`latency_model.delay.export.EquivalentModel` (the delay analysis's fit).

        Parameters
        ----------
        model : EquivalentModel
            Use a ``simulation="continuous"`` model (hold included) for these
            continuous-time loops; its ``kind``, ``tau_s``, ``T_s`` and ``K`` are taken.
        coupling_deg : float
            Rotation φ of the (β1c, β1s) pair [deg]; default 0.

        Returns
        -------
        DataSystem
            Kind ``"loes"`` or ``"pure_delay"``, as the model's.
        """
        if model.kind == "loes":
            return cls.loes(tau_s=model.tau_s, T_s=model.T_s, K=model.K, coupling_deg=coupling_deg)
        return cls.pure_delay(model.tau_s, K=model.K, coupling_deg=coupling_deg)

    def delayed(self, extra_s: float) -> "DataSystem":
        """The same model with ``extra_s`` more delay (a known delay after the estimate).

        Parameters
        ----------
        extra_s : float
            Delay added to τ [s], >= 0 (:func:`delay_after_estimate_s`).

        Returns
        -------
        DataSystem
            ``self`` for the ideal model (no data system, no delay) or ``extra_s = 0``; otherwise
            the same kind, K, lag and rotation, with τ + ``extra_s``.
        """
        extra = float(extra_s)
        if not (math.isfinite(extra) and extra >= 0):
            raise ValueError(f"extra_s={extra_s!r}: must be a finite delay >= 0 s")
        if self.kind == "ideal" or extra == 0.0:
            return self
        return DataSystem(kind=self.kind, tau_s=self.tau_s + extra, K=self.K, T_s=self.T_s,
                          coupling_deg=self.coupling_deg)

    @classmethod
    def rotated_delay(cls, tau_s: float, *, omega_rad_s: float, K: float = 1.0) -> "DataSystem":
        """A per-blade delay τ seen in the fixed frame with the present azimuth: φ = Ωτ (DESIGN §6.1).

        Parameters
        ----------
        tau_s : float
            Per-blade delay τ [s], >= 0.
        omega_rad_s : float
            Rotor speed Ω [rad/s].
        K : float
            Gain [-]; default 1.

        Returns
        -------
        DataSystem
            A pure delay with ``coupling_deg = degrees(Ωτ)``.

        Examples
        --------
        4.5 ms at 300 rpm turns the tip-path plane by about 8°:

        >>> round(DataSystem.rotated_delay(4.5e-3, omega_rad_s=10 * np.pi).coupling_deg, 2)
        8.1
        """
        return cls.pure_delay(tau_s, K=K, coupling_deg=math.degrees(omega_rad_s * tau_s))

    # -- the model -----------------------------------------------------------------------
    def rational_response(self, s) -> np.ndarray:
        """``K/(Ts + 1)`` (or K) at complex ``s`` [rad/s], without the delay."""
        s = np.asarray(s, dtype=complex)
        return self.K / (1.0 if self.T_s is None else self.T_s * s + 1.0) * np.ones_like(s)

    def response(self, f_hz) -> np.ndarray:
        """Scalar part ``K e^{−jωτ}/(jωT + 1)`` at ``f_hz`` [Hz] (the rotation not included)."""
        s = 2j * math.pi * np.atleast_1d(np.asarray(f_hz, dtype=float))
        return self.rational_response(s) * np.exp(-s * self.tau_s)

    def rotation(self, n_outputs: int) -> np.ndarray:
        """The rotation R(φ) on a law vector of ``n_outputs`` (identity when φ = 0).

        For the multiblade vector ``[β1c, β1s, β1c', β1s' (, β0, β0')]`` both pairs rotate.
        """
        phi = math.radians(self.coupling_deg)
        out = np.eye(n_outputs)
        if phi == 0.0:
            return out
        if n_outputs < 4:
            raise ValueError(f"coupling_deg={self.coupling_deg!r}: a rotation needs the multiblade vector "
                             "(β1c, β1s and rates); for one blade it must be 0")
        r = np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]])
        out[0:2, 0:2] = r
        out[2:4, 2:4] = r
        return out


def pade_realization(tau_s: float, order: int):
    """State-space ``(A, B, C, D)`` of the [n/n] Padé approximant of ``e^{−τs}`` (one channel).

    Built for τ = 1 (poles of order 1 to n) and scaled by 1/τ, so that the realisation stays
    well conditioned for small τ. The Padé phase error is
    :func:`latency_model.delay.pade.pade_phase_error_deg`; at τ = 4.52 ms it is 0.11°, 1.5e-4°
    and 3e-11° to 10 Hz (2/rev) for orders 1, 2 and 4, but 53°, 8.7° and 0.02° to 100 Hz, and
    47° (order 4), 2.6° (6) and 0.03° (8) to 300 Hz: a loop whose crossover is near
    π/(2τ) ≈ 55 Hz needs order 4 or more.

    Parameters
    ----------
    tau_s : float
        Delay τ [s], >= 0; 0 gives an empty state and D = 1.
    order : int
        Padé order n, 1 to 10 [-].

    Returns
    -------
    A, B, C, D : numpy.ndarray
        Shapes (n, n), (n, 1), (1, n), (1, 1); ``A`` and ``B`` in 1/s.

    Examples
    --------
    >>> A, B, C, D = pade_realization(0.004, 1)      # (2 − 0.004 s)/(2 + 0.004 s)
    >>> A, D
    (array([[-500.]]), array([[-1.]]))
    """
    if tau_s == 0:
        return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.ones((1, 1))
    num, den = pade_coefficients(1.0, order)
    A, B, C, D = _controller_canonical(num, den)
    return A / tau_s, B / tau_s, C, D


def _controller_canonical(num, den):
    """``scipy.signal.tf2ss(num, den)`` of a proper SISO transfer function with ``len(num) ==
    len(den) >= 2`` and ``den[0] != 0``: the same controller canonical form, element for element
    (tested), without importing ``scipy.signal`` (about a second on the reference machine)."""
    num = np.asarray(num, dtype=float)
    den = np.asarray(den, dtype=float)
    if num.size != den.size or den.size < 2 or den[0] == 0:
        raise ValueError("_controller_canonical: needs len(num) == len(den) >= 2 and den[0] != 0")
    num, den = num / den[0], den / den[0]
    k = den.size
    A = np.r_[-np.array([den[1:]]), np.eye(k - 2, k - 1)]
    B = np.eye(k - 1, 1)
    C = num[None, 1:] - np.outer(num[:1], den[1:])
    D = np.atleast_2d(num[:1])
    return A, B, C, D


def delay_after_estimate_s(*, compute_s: float, update: str = "estimate", frame_rate_hz: float | None = None) -> float:
    """The known delay between an estimate becoming available and the law's command [s].

    An equivalent model fitted to the held estimate (:mod:`latency_model.delay`) ends where the
    estimate reaches the law; the command that drives the plant comes later by

    - the law's compute time ``compute_s`` (``control.compute_s``; 10 µs on the paper's rig, assumed);
    - with ``update = "frame"``, half a control frame: the law samples the held estimate on its own
      clock, unrelated to the samples', and holds its command for a frame, whose mean delay is
      ``1 / (2 f_frame)`` (the hold of DESIGN.md §4).

    Parameters
    ----------
    compute_s : float
        The law's compute time [s], >= 0.
    update : {"estimate", "frame"}
        When the law runs (``control.update``).
    frame_rate_hz : float or None
        The control frame rate [Hz] (``control.frame_rate_hz``), for ``update = "frame"``.

    Returns
    -------
    float
        The delay to add to an estimate's equivalent model for the loop [s].

    Examples
    --------
    >>> delay_after_estimate_s(compute_s=10e-6)
    1e-05
    >>> round(delay_after_estimate_s(compute_s=10e-6, update="frame", frame_rate_hz=200.0), 9)
    0.00251
    """
    if update == "estimate":
        return float(compute_s)
    if update == "frame":
        if not (frame_rate_hz and frame_rate_hz > 0):
            raise ValueError("update = 'frame' needs frame_rate_hz > 0")
        return float(compute_s) + 0.5 / float(frame_rate_hz)
    raise ValueError(f"update = {update!r}: allowed 'estimate', 'frame'")
