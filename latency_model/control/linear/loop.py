"""A feedback loop: actuator → flap plant → data system → law, with its delay kept exact.

Signals (m = 1 for one blade, 2 for the tip-path plane, 3 with collective)::

    u (m) ──► actuator H_a ──► θ ──(+ d)──► plant ──► y ──► K_d/(Ts+1), R(φ) ──► e^{−τs} ──► K_law ──► v
    u = u_pilot − g v

:func:`build_loop` collects every rational element into one state-space model
``G(s) = C (sI − A)⁻¹ B`` from the actuator command u to the law output v *before* the
delay, so that the loop broken at the actuator is

    L(s) = g e^{−τs} G(s)        (negative feedback: u = u_pilot − L u)

and the closed-loop characteristic function is the quasi-polynomial
``χ(s) = det(sI − A + g e^{−τs} B C)`` (the delay is one scalar, common to every channel,
so it commutes with the matrices). The analysis functions
(:mod:`latency_model.control.linear.analysis`) use ``G`` and τ, never a Padé approximant unless
they say so.

Order of the states of ``A``: actuator (channel by channel), plant, data-system lag.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from latency_model.control.linear.actuator import ActuatorSpec
from latency_model.control.linear.data_system import DataSystem, pade_realization
from latency_model.control.linear.laws import IndividualBladeLaw, TppLaw
from latency_model.control.linear.plant import LinearPlant


@dataclass(frozen=True, kw_only=True)
class Loop:
    """The rational part of a loop and its delay (built by :func:`build_loop`).

    Attributes
    ----------
    plant, law, data, actuator
        The elements it was built from.
    A, B, C : numpy.ndarray
        ``G(s) = C (sI − A)⁻¹ B``, actuator command u [rad] to law output v [rad].
    tau_s : float
        The delay τ [s] of the data system.
    B_dist : numpy.ndarray
        Input matrix of a pitch disturbance d [rad] added to the actuator output (m columns).
    C_cost : numpy.ndarray
        The plant outputs a cost weighs (β, or β1c and β1s) [rad].
    C_pitch : numpy.ndarray
        The blade pitch θ at the plant input (actuator output) [rad]; zero rows for an ideal
        actuator, whose θ is u itself.
    n_actuator_states : int
        States of the actuator, the first of ``A`` (all channels) [-]; the names of the
        eigenvalues come from :meth:`open_loop_modes`.
    """

    plant: LinearPlant
    law: object
    data: DataSystem
    actuator: ActuatorSpec
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    tau_s: float
    B_dist: np.ndarray
    C_cost: np.ndarray
    C_pitch: np.ndarray
    n_actuator_states: int

    @property
    def n_channels(self) -> int:
        """m, the number of actuator channels [-]."""
        return self.B.shape[1]

    def open_loop_modes(self) -> tuple[np.ndarray, list[str]]:
        """Eigenvalues of ``A`` [rad/s] and their names (``"actuator"``, ``"data_lag"``, the plant's)."""
        na, npl = self.n_actuator_states, self.plant.A.shape[0]
        poles, labels = [], []
        if na:
            pa = np.linalg.eigvals(self.A[:na, :na])
            poles += list(pa)
            labels += ["actuator"] * pa.size
        pp = np.linalg.eigvals(self.plant.A)
        # mode_labels is in np.linalg.eig order, the same as eigvals
        poles += list(pp)
        labels += self.plant.mode_labels()
        nd = self.A.shape[0] - na - npl
        if nd:
            poles += [-1.0 / self.data.T_s + 0j] * nd
            labels += ["data_lag"] * nd
        return np.array(poles, dtype=complex), labels

    def rational_response(self, w_rad_s) -> np.ndarray:
        """``G(jω)`` [-], shape (n_w, m, m), at ``w_rad_s`` [rad/s] (no delay, no gain)."""
        w = np.atleast_1d(np.asarray(w_rad_s, dtype=float))
        n = self.A.shape[0]
        M = 1j * w[:, None, None] * np.eye(n) - self.A
        X = np.linalg.solve(M, np.broadcast_to(self.B.astype(complex), (w.size,) + self.B.shape))
        return self.C @ X

    def loop_response(self, w_rad_s, gain: float = 1.0) -> np.ndarray:
        """The loop broken at the actuator, ``L(jω) = g e^{−jωτ} G(jω)``, with the delay exact.

        Parameters
        ----------
        w_rad_s : array_like
            Frequencies ω [rad/s].
        gain : float
            Loop-gain multiplier g [-]; default 1.

        Returns
        -------
        numpy.ndarray of complex, shape (n_w, m, m)
            L at each frequency [-].
        """
        w = np.atleast_1d(np.asarray(w_rad_s, dtype=float))
        return gain * np.exp(-1j * w * self.tau_s)[:, None, None] * self.rational_response(w)

    def characteristic(self, s, gain: float) -> tuple[complex, complex]:
        """The closed loop's characteristic quasi-polynomial and its Newton ratio at one point.

        Parameters
        ----------
        s : complex
            Laplace variable [rad/s].
        gain : float
            Loop-gain multiplier g [-].

        Returns
        -------
        chi : complex
            ``χ(s) = det(sI − A + g e^{−τs} B C)``.
        ratio : complex
            ``χ/χ'`` (by ``χ'/χ = tr(M⁻¹ M')``), the Newton step; 0 where ``M`` is singular
            (``s`` is a root to working precision), inf where ``χ'/χ`` is 0.
        """
        n = self.A.shape[0]
        E = gain * np.exp(-s * self.tau_s) * (self.B @ self.C)
        M = s * np.eye(n) - self.A + E
        dM = np.eye(n) - self.tau_s * E
        chi = np.linalg.det(M)
        try:
            tr = np.trace(np.linalg.solve(M, dM))
        except np.linalg.LinAlgError:  # s is a root to working precision
            return chi, 0.0
        return chi, (1.0 / tr if tr != 0 else np.inf)

    def pade_closed_loop(self, gain: float, order: int) -> np.ndarray:
        """State matrix of the closed loop with ``e^{−τs}`` replaced by an [n/n] Padé approximant.

        The delay acts on each of the m law outputs; states ``[loop states, delay states]``.

        Parameters
        ----------
        gain : float
            Loop-gain multiplier g [-].
        order : int
            Padé order n, 1 to 10 [-] (:func:`~latency_model.control.linear.data_system.pade_realization`).

        Returns
        -------
        numpy.ndarray
            Square, ``A.shape[0] + m n`` states [1/s]; its eigenvalues approximate the
            closed-loop poles [rad/s].
        """
        Ad, Bd, Cd, Dd = pade_realization(self.tau_s, order)
        m = self.n_channels
        from scipy.linalg import block_diag

        Ad, Bd, Cd, Dd = (block_diag(*[X] * m) if X.size else np.zeros((X.shape[0] * m, X.shape[1] * m))
                          for X in (Ad, Bd, Cd, Dd))
        A, B, C = self.A, self.B, self.C
        top = np.hstack([A - gain * B @ Dd @ C, -gain * B @ Cd])
        bot = np.hstack([Bd @ C, Ad])
        return np.vstack([top, bot])


def build_loop(*, plant: LinearPlant, law, data: DataSystem | None = None,
               actuator: ActuatorSpec | None = None) -> Loop:
    """Connect an actuator, a plant, a data-system model and a law into a :class:`Loop`.

    Parameters
    ----------
    plant : LinearPlant
        :func:`~latency_model.control.linear.plant.blade_flap_plant` (with an
        :class:`~latency_model.control.linear.laws.IndividualBladeLaw`) or
        :func:`~latency_model.control.linear.plant.multiblade_flap_plant` (with a
        :class:`~latency_model.control.linear.laws.TppLaw`, or any object with a ``matrix`` of
        shape (inputs, outputs)).
    law : IndividualBladeLaw or TppLaw
        Its ``matrix`` is K; its ``gain`` is *not* used here (analysis functions take g).
    data : DataSystem or None
        None for :meth:`DataSystem.ideal`.
    actuator : ActuatorSpec or None
        None for :meth:`ActuatorSpec.ideal`.

    Examples
    --------
    >>> import math
    >>> from latency_model.physics.flap import FlapCoefficients
    >>> from latency_model.control.linear import blade_flap_plant
    >>> p = blade_flap_plant(FlapCoefficients(1.3, 12.0, 3.69), 10 * math.pi)
    >>> loop = build_loop(plant=p, law=IndividualBladeLaw(k_beta_dot=1.0),
    ...                   data=DataSystem.pure_delay(4.52e-3), actuator=ActuatorSpec())
    >>> loop.A.shape, loop.tau_s
    ((4, 4), 0.00452)
    """
    data = DataSystem.ideal() if data is None else data
    actuator = ActuatorSpec.ideal() if actuator is None else actuator
    K = np.asarray(law.matrix, dtype=float)
    m, ny, npl = plant.n_inputs, plant.C.shape[0], plant.A.shape[0]
    if isinstance(law, IndividualBladeLaw) and plant.frame != "rotating":
        raise ValueError("an IndividualBladeLaw needs blade_flap_plant; use TppLaw.from_individual "
                         "for the same law on every blade in the fixed frame")
    if isinstance(law, TppLaw) and plant.frame != "multiblade":
        raise ValueError("a TppLaw needs multiblade_flap_plant")
    if K.shape[0] != m or K.shape[1] > ny:
        raise ValueError(f"law matrix {K.shape} does not fit the plant: {m} inputs "
                         f"({', '.join(plant.input_names)}), outputs {', '.join(plant.output_names)}")
    if K.shape[1] < ny:  # a TPP law on a plant with collective: the law leaves β0 alone
        K = np.hstack([K, np.zeros((m, ny - K.shape[1]))])
    Rm = data.rotation(ny)
    Aa1, Ba1, Ca1 = actuator.matrices()
    na1 = Aa1.shape[0]
    if na1:
        from scipy.linalg import block_diag

        Aa, Ba, Ca = (block_diag(*[X] * m) for X in (Aa1, Ba1, Ca1))
    else:
        Aa, Ba, Ca = np.zeros((0, 0)), np.zeros((0, m)), np.zeros((m, 0))
    na = Aa.shape[0]
    nd = ny if data.T_s is not None else 0
    n = na + npl + nd
    A = np.zeros((n, n))
    B = np.zeros((n, m))
    A[:na, :na] = Aa
    B[:na] = Ba
    if na:
        A[na:na + npl, :na] = plant.B @ Ca  # θ = C_a x_a
    else:
        B[na:na + npl] = plant.B            # θ = u
    A[na:na + npl, na:na + npl] = plant.A
    if nd:
        T = data.T_s
        A[na + npl:, na:na + npl] = data.K / T * plant.C
        A[na + npl:, na + npl:] = -np.eye(nd) / T
        C = K @ Rm @ np.hstack([np.zeros((ny, na + npl)), np.eye(nd)])
    else:
        C = data.K * K @ Rm @ np.hstack([np.zeros((ny, na)), plant.C])
    B_dist = np.zeros((n, m))
    B_dist[na:na + npl] = plant.B
    C_cost = np.hstack([np.zeros((len(plant.cost_outputs), na)), plant.C[list(plant.cost_outputs)],
                        np.zeros((len(plant.cost_outputs), nd))])
    C_pitch = np.hstack([Ca, np.zeros((m, npl + nd))]) if na else np.zeros((0, n))
    return Loop(plant=plant, law=law, data=data, actuator=actuator, A=A, B=B, C=C, tau_s=data.tau_s,
                B_dist=B_dist, C_cost=C_cost, C_pitch=C_pitch, n_actuator_states=na)
