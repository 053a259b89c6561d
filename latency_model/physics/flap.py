"""Rigid flapping blades in the rotating frame, integrated with a fixed step.

The flap equation (DESIGN.md §3.1, re-derived below) for blade ``i`` at azimuth
``ψ_i = ψ(t) + 2π (i-1)/N_b`` (ψ = 0 aft, counter-clockwise from above), hinge offset
``e``, radius ``R``, ``ε = e/R``, Lock number ``γ = ρacR⁴/I_β``, uniform blade:

    β̈ + Ω D β̇ + Ω² ν² β = Ω² Cθ (θ0 + θ1c cos ψ + θ1s sin ψ)
                           + Ω Cθ (p sin ψ + q cos ψ)
                           + ν0² [2Ω (p cos ψ − q sin ψ) + ṗ sin ψ + q̇ cos ψ]
                           − (3 / (2 (R − e))) (a_z + g)

    ν0² = ν² = 1 + 3ε / (2(1−ε)),   D = (γ/8)(1−ε)³(1 + ε/3),   Cθ = (γ/8)(1 − 4ε/3 + ε⁴/3)

Derivation, per unit span mass ``m`` and ``x`` from the hinge (``r = e + x``),
``I_β = m (R−e)³/3``:

* centrifugal stiffness and the body-rate (Coriolis) term both act on ``r``:
  ``∫ m x (e + x) dx / I_β = 1 + 3e / (2 (R − e)) = ν0²``;
* aerodynamic damping: ``½ ρ a c Ω ∫ r x² dx / I_β = (γ/8)(1−ε)³(1 + ε/3) Ω``;
* pitch and body-rate aerodynamic forcing: ``½ ρ a c Ω² ∫ r² x dx / I_β = (γ/8)(1 − 4ε/3 + ε⁴/3) Ω²``
  (expanding ``(1−ε)⁴ + (8/3)ε(1−ε)³ + 2ε²(1−ε)²``);
* hub heave ``a_z`` (up +) and gravity ``g`` load the blade like its weight:
  ``−∫ m x (a_z + g) dx / I_β = −3 (a_z + g) / (2 (R − e))``. This last term is not in
  DESIGN.md; it is what gives the model rotor its droop under gravity (``rotor.gravity``).

The sign check (ε = 0, hover, constant q, no gravity): ``β = β1c cos ψ + β1s sin ψ`` with
``β1c = 16 q / (γ Ω)`` and ``β1s = q/Ω`` solves it (tested).

Integration is classical RK4 with a fixed step ``h``. The state between steps is a cubic
Hermite interpolant of (β, β̇) and of (β̇, β̈), accurate to O(h⁴) like the integrator, and
β̈ at any instant comes from the equation of motion at the interpolated state.

For a constant rotor speed the equation is linear time-invariant, and RK4 is then
exactly a linear recurrence ``x_{k+1} = P x_k + Q1 b(t_k) + Q2 b(t_k + h/2) + Q3 b(t_k + h)``.
A block of steps is run through that recurrence in modal coordinates with
:func:`latency_model.dsp.first_order_recursion` (``scipy.signal.lfilter``'s recursion in
blocked NumPy products: the same RK4 numbers to rounding, without importing
``scipy.signal`` on the run path). Blocks where the speed varies take the explicit RK4 loop.

The model advances *with* the discrete-event clock: a query at time ``t`` integrates up
to the step after ``t``, plus ``lookahead_steps`` more. Every input here is an open-loop
function of time, so looking ahead is exact.

**Closed loop.** Two optional inputs make the pitch of some blades depend on the
flap itself:

* ``pitch_input``, the discrete-event loop: an extra pitch ``θ_c(t)`` [rad] of the
  instrumented blades (the actuator's output, :mod:`latency_model.control.des`), added to
  ``θ0 + θ1c cos ψ + θ1s sin ψ``. It is known only up to an instant the loop states
  (``known_until()``: the present plus the shortest time from a new estimate to its
  command). The model then commits integration steps only up to the present
  (``committed_until()``, the discrete-event clock; ``lookahead_steps`` is ignored), and a
  query between the last committed step and the present takes one *partial* RK4 step from
  that step to the query instant, which is not stored. A query beyond ``known_until()``
  raises: nothing evaluates the flap beyond what the loop has decided.
* ``coupled``, the bypass check (and the place for inflow states): extra states ``x_c``
  integrated *with* the flap in the same RK4 stages, ``ẋ_c = f(t, x_c, β_b, β̇_b)``,
  giving a pitch ``θ_c(x_c)`` of one blade ``b`` (``coupled.blade``), or of several
  (``coupled.blades``: then β, β̇ and θ_c are arrays over them, e.g. the tip-path-plane law
  on every blade). The law then sees the true state at every stage: the continuous loop
  the linear model describes. These blocks take the explicit RK4 loop.

With neither, the model is the open-loop one described above.

**Pitt–Peters dynamic inflow** (optional, ``inflow``; off by default, and then none of
this applies). Three states, the perturbations about trim of the uniform and first-harmonic inflow
``λ(r̄, ψ) = λ0 + r̄ (λ1c cos ψ + λ1s sin ψ)`` (positive down, over ΩR), integrated with every
blade in the same RK4 stages (D. M. Pitt and D. A. Peters, Vertica 5(1), 1981; hover
L-matrix and mass-flow parameter V = 2λ̄ from D. A. Peters and N. HaQuang, JAHS 33(4), 1988;
the derivation and coefficients are :mod:`latency_model.physics.inflow`'s, one source):

    (16/(45π)) λ1c′ + λ̄ λ1c = (σa/4)[I3 θ1c − J1 (β̇1c/Ω + β1s)]       (′ = d/dψ = Ω⁻¹ d/dt)
    (16/(45π)) λ1s′ + λ̄ λ1s = (σa/4)[I3 θ1s − J1 (β̇1s/Ω − β1c)]      (− (σa/4) I3 λ1 on the left too)
    (8/(3π))  λ0′  + 4λ̄ λ0 = (σa/2)[I2 (θ0 − θ0_trim) − I1 λ0 − J0 β̇0/Ω]

with the multiblade sums taken over the blades' own pitch and flap rate at each stage
(:func:`latency_model.physics.inflow.blade_inflow_rates`), and on each blade's flap

    β̈_i += − Ω² [ C_λ0 λ0 + Cθ (λ1c cos ψ_i + λ1s sin ψ_i) ],   C_λ0 = (γ/2) J0

(the linear inflow loads a blade as a pitch −λ1 does). Linear about the trim inflow
λ̄ = √(C_T/2) of the spec (momentum theory); exact for N ≥ 3 blades; the coefficients use the
initial rotor speed. With inflow every block takes the explicit RK4 loop; between steps the
inflow is linear in the stored steps, and a closed-loop partial step holds it at the last
committed step. Not combined with ``coupled`` (the bypass).
"""

from __future__ import annotations

import math

import numpy as np

from latency_model.dsp import BLOCK, first_order_recursion
from latency_model.physics.inflow import blade_inflow_rates, inflow_coefficients
from latency_model.physics.inputs import Zero

#: Steps a windowed model keeps (``history="window"``): about 16 s at the paper rig's
#: 250 µs step, 1 MiB per blade for β and β̇ [-].
WINDOW_STEPS = 1 << 16
#: At most every this many steps is archived when the window moves on (``history="window"``) [-].
ARCHIVE_STEPS = 8
#: The archive's spacing is at most this: with it the archive's quintic Hermite is within
#: 1e-9 of the flap amplitude for content to 25 Hz (5/rev at 300 rpm), of the order of the
#: integrator's own error at the paper rig's step (tested) [s].
ARCHIVE_SPACING_MAX_S = 2.0e-3
#: Short closed-loop blocks' recursion matrices kept per model, one per rotor speed, mode and
#: block length: at most 64 x 64 complex (64 KiB) each, so at most 16 MiB; a speed schedule with
#: more distinct speeds computes the others each time (the same numbers) [-].
RECURSION_CACHE_ENTRIES = 256


def archive_stride(step_s: float) -> int:
    """Steps between archived steps for a flap step ``step_s`` [s]: ``ARCHIVE_STEPS``, fewer
    for a coarse step (the spacing at most :data:`ARCHIVE_SPACING_MAX_S`); below 2 a window
    would save nothing, and the model keeps the full history (0).

    Examples
    --------
    >>> archive_stride(2.5e-4), archive_stride(1e-3), archive_stride(2.5e-3)
    (8, 2, 0)
    """
    m = min(ARCHIVE_STEPS, int(math.floor(ARCHIVE_SPACING_MAX_S / step_s * (1 + 1e-12))))
    return m if m >= 2 else 0

#: Standard gravity [in/s²] (9.80665 m/s² / 0.0254 m/in).
G_IN_S2 = 9.80665 / 0.0254


class FlapCoefficients:
    """Non-dimensional coefficients of the flap equation.

    Parameters
    ----------
    hinge_offset_in : float
        Flap hinge offset from the shaft, e [in] (paper: 1.3 in).
    radius_in : float
        Rotor radius, R [in] (not in the paper: a scenario assumption).
    lock_number : float
        γ [-] (paper: 3.69).
    gravity : bool
        Include the blade weight in the flap equation.
    """

    def __init__(self, hinge_offset_in: float, radius_in: float, lock_number: float, gravity: bool = True):
        if not 0 <= hinge_offset_in < radius_in:
            raise ValueError("need 0 <= hinge_offset_in < radius_in")
        self.e_in = hinge_offset_in
        self.R_in = radius_in
        self.gamma = lock_number
        eps = hinge_offset_in / radius_in
        self.eps = eps
        self.nu0_sq = 1.0 + 1.5 * eps / (1.0 - eps)
        self.nu_sq = self.nu0_sq
        self.D = lock_number / 8.0 * (1.0 - eps) ** 3 * (1.0 + eps / 3.0)
        self.C_theta = lock_number / 8.0 * (1.0 - 4.0 * eps / 3.0 + eps ** 4 / 3.0)
        self.heave_per_in = 1.5 / (radius_in - hinge_offset_in)
        self.g_in_s2 = G_IN_S2 if gravity else 0.0

    def natural_frequency_per_rev(self) -> float:
        """Undamped flap frequency ν [per rev]."""
        return math.sqrt(self.nu_sq)

    def damping_ratio(self) -> float:
        """ζ = D / (2ν) of the free flap motion [-]."""
        return self.D / (2.0 * math.sqrt(self.nu_sq))


def forcing(c: FlapCoefficients, inputs, omega, psi_blade, t):
    """Right-hand side of the flap equation with β = β̇ = 0 (module docstring).

    Parameters
    ----------
    c : FlapCoefficients
    inputs : latency_model.physics.inputs.RotorInputs
        Pitch, shaft rates and hub heave as functions of time.
    omega : float or numpy.ndarray
        Rotor speed Ω [rad/s].
    psi_blade : float or numpy.ndarray
        The blade's azimuth ψ_i [rad] (ψ = 0 aft).
    t : float or numpy.ndarray
        Time [s]. ``omega``, ``psi_blade`` and ``t`` broadcast together.

    Returns
    -------
    numpy.ndarray
        The forcing [rad/s²], of the broadcast shape.
    """
    # Inputs that are identically zero (``Zero``) are left out: each would add exact zeros
    # (and cos ψ, sin ψ are evaluated only for a term that needs them).
    rates = not (isinstance(inputs.roll_rate, Zero) and isinstance(inputs.pitch_rate, Zero))
    lat, lon = not isinstance(inputs.lateral_cyclic, Zero), not isinstance(inputs.longitudinal_cyclic, Zero)
    cos = np.cos(psi_blade) if lat or rates else None
    sin = np.sin(psi_blade) if lon or rates else None
    th = inputs.collective.value(t)
    if lat:
        th = th + inputs.lateral_cyclic.value(t) * cos
    if lon:
        th = th + inputs.longitudinal_cyclic.value(t) * sin
    out = omega * omega * c.C_theta * th
    if rates:
        p, q = inputs.roll_rate.value(t), inputs.pitch_rate.value(t)
        pd, qd = inputs.roll_rate.rate(t), inputs.pitch_rate.rate(t)
        body = 2.0 * omega * (p * cos - q * sin) + pd * sin + qd * cos
        out = out + omega * c.C_theta * (p * sin + q * cos) + c.nu0_sq * body
    out = out - c.heave_per_in * (inputs.hub_heave.value(t) + c.g_in_s2)
    shape = np.broadcast_shapes(np.shape(omega), np.shape(psi_blade), np.shape(t))
    return out if out.shape == shape else np.broadcast_to(out, shape).copy()


def body_term(inputs, omega, psi, t):
    """The paper's Coriolis acceleration per length, ``H = 2Ω(p cos ψ − q sin ψ) + ṗ sin ψ + q̇ cos ψ``.

    Parameters
    ----------
    inputs : latency_model.physics.inputs.RotorInputs
        For the roll rate p and pitch rate q [rad/s] and their rates [rad/s²].
    omega : float or numpy.ndarray
        Rotor speed Ω [rad/s].
    psi : float or numpy.ndarray
        Azimuth ψ [rad].
    t : float or numpy.ndarray
        Time [s] (broadcast with ``omega`` and ``psi``).

    Returns
    -------
    numpy.ndarray
        H [rad/s²].
    """
    cos, sin = np.cos(psi), np.sin(psi)
    p, q = inputs.roll_rate.value(t), inputs.pitch_rate.value(t)
    return 2.0 * omega * (p * cos - q * sin) + inputs.roll_rate.rate(t) * sin + inputs.pitch_rate.rate(t) * cos


def _rk4_linear_maps(a: np.ndarray, h: float):
    """P, Q1, Q2, Q3 with RK4(x, b1, b2, b3) = P x + Q1 b1 + Q2 b2 + Q3 b3 for x' = A x + b."""
    eye = np.eye(2)

    def step(x, b1, b2, b3):
        k1 = a @ x + b1
        k2 = a @ (x + 0.5 * h * k1) + b2
        k3 = a @ (x + 0.5 * h * k2) + b2
        k4 = a @ (x + h * k3) + b3
        return x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)

    z = np.zeros((2, 2))
    P = step(eye, z, z, z)
    Q1 = step(z, eye, z, z)
    Q2 = step(z, z, eye, z)
    Q3 = step(z, z, z, eye)
    return P, Q1, Q2, Q3


def rk4_coupled(rhs, b, bd, z, h: float, n: int):
    """``n`` explicit RK4 steps of ``β̈ = a``, ``ż = c`` with ``(a, c) = rhs(i, β, β̇, z)``.

    Parameters
    ----------
    rhs : callable
        ``rhs(i, beta, beta_dot, z) -> (beta_ddot [rad/s²], z_dot)``; ``i`` indexes the
        half-step grid of the inputs (``2k`` at step ``k``'s start, ``2k + 1`` at its
        middle, ``2k + 2`` at its end).
    b, bd : numpy.ndarray
        β [rad] and β̇ [rad/s] at the first step.
    z : numpy.ndarray
        The extra states at the first step (their own units).
    h : float
        Step [s].
    n : int
        Steps [-].

    Yields
    ------
    (k, beta, beta_dot, z) : tuple
        After each step ``k`` (0-based): β [rad], β̇ [rad/s] and the extra states.
    """
    for k in range(n):
        i = 2 * k
        a1, c1 = rhs(i, b, bd, z)
        x2, v2, z2 = b + 0.5 * h * bd, bd + 0.5 * h * a1, z + 0.5 * h * c1
        a2, c2 = rhs(i + 1, x2, v2, z2)
        x3, v3, z3 = b + 0.5 * h * v2, bd + 0.5 * h * a2, z + 0.5 * h * c2
        a3, c3 = rhs(i + 1, x3, v3, z3)
        x4, v4, z4 = b + h * v3, bd + h * a3, z + h * c3
        a4, c4 = rhs(i + 2, x4, v4, z4)
        b = b + h / 6.0 * (bd + 2 * v2 + 2 * v3 + v4)
        bd = bd + h / 6.0 * (a1 + 2 * a2 + 2 * a3 + a4)
        z = z + h / 6.0 * (c1 + 2 * c2 + 2 * c3 + c4)
        yield k, b, bd, z


class FlapModel:
    """Fixed-step flap dynamics of every blade, queried at any instant.

    Parameters
    ----------
    coeffs : FlapCoefficients
    inputs : RotorInputs
        Pitch [rad], shaft rates [rad/s] and hub heave [in/s²] as functions of time [s].
    rotor_speed : RotorSpeed
        Ω(t) [rad/s] and ψ(t) [rad] (:mod:`latency_model.rotor_speed`).
    n_blades : int
        Blades, equally spaced in azimuth [-].
    step_s : float
        Integration step h [s].
    t_end_s : float
        Last time that will be queried [s].
    lookahead_steps : int
        Steps integrated beyond the latest query [-] (ignored with ``pitch_input``).
    initial_state : (sequence, sequence), optional
        β [rad] and β̇ [rad/s] of every blade at t = 0 (None: the hover equilibrium of
        the inputs at t = 0, at rest).
    pitch_input : object, optional
        The closed-loop pitch of some blades (module docstring): ``blades`` (0-based
        indices), ``theta(t, j)`` [rad] of ``blades[j]`` at the array ``t`` [s],
        ``committed_until()`` and ``known_until()`` [s].
    coupled : object, optional
        States integrated with the flap (module docstring): ``blade`` (0-based), ``x0``
        (n,), ``deriv(t, x, beta, beta_dot) -> (x_dot, theta)`` and ``theta(x)`` [rad]; or
        ``blades`` (tuple, 0-based) instead of ``blade``, with β, β̇ and θ arrays over them
        (``theta(x, t)`` then also takes the instant [s]).
    inflow : latency_model.physics.inflow.PittPetersSpec, optional
        Pitt–Peters dynamic inflow coupled to the flap (module docstring; :meth:`set_inflow`).
    history : {"full", "window"}
        ``"full"`` keeps (β, β̇) and the pitch attitude at every step: :attr:`beta` row
        ``k`` is step ``k``. ``"window"`` (the open-loop runs) bounds the memory: it keeps
        the latest :data:`WINDOW_STEPS` steps (row ``k - _base``), where the sensors read
        during the run, and archives every m-th step's (β, β̇, β̈; :func:`archive_stride`) as
        the window moves on. An instant before the window is then the quintic Hermite
        interpolant of the two archived steps around it (error O((m h)⁶), below 1e-9 of
        the flap amplitude for content to 25 Hz at the paper rig's step; tested), so
        the delay analysis reads the truth anywhere in the run at 1/m of the memory. A
        step too coarse for an archive (``archive_stride`` 0) keeps the full history.
        Within the window the numbers are those of ``"full"``. A closed loop or inflow
        switches the model to ``"full"`` (their studies read every step).
    """

    def __init__(self, coeffs: FlapCoefficients, *, inputs, rotor_speed, n_blades: int, step_s: float,
                 t_end_s: float, lookahead_steps: int = 2048, initial_state=None, pitch_input=None,
                 coupled=None, inflow=None, history: str = "full"):
        if history not in ("full", "window"):
            raise ValueError(f"history = {history!r}: must be 'full' or 'window'")
        self.pitch = self.coupled = self.inflow = None
        self.c = coeffs
        self.inputs = inputs
        self.rs = rotor_speed
        self.nb = n_blades
        self.h = float(step_s)
        self.lookahead = int(lookahead_steps)
        self.n_steps = int(math.ceil(t_end_s / self.h)) + 2
        self._allocate(history)
        # β̈ at the steps is kept only for the latest two integration blocks, where the
        # sensors ask during the run; older steps' β̈ comes from the equation of motion
        # at the stored (β, β̇), which gives the same numbers (see :meth:`_step_accel`).
        # Storing it all would cost a third of the model's memory.
        self._bdd_k0 = 0  # first step in the window
        self._bdd = np.zeros((1, n_blades))  # β̈ at steps _bdd_k0 .. k_done
        self._block_k0 = 0  # first step of the latest block
        self.offsets = 2.0 * math.pi * np.arange(n_blades) / n_blades
        if initial_state is None:
            # Start in hover equilibrium for the inputs at t = 0 (coning and droop), at rest.
            om = float(self.rs.omega(0.0))
            f0 = forcing(coeffs, inputs, om, float(self.rs.psi(0.0)) + self.offsets, 0.0)
            self.beta[0] = f0 / (om * om * coeffs.nu_sq) if om > 0 else 0.0
        else:
            self.beta[0], self.beta_dot[0] = initial_state
        self.k_done = 0
        self._bdd = self._accel(np.array([0.0]), self.beta[:1], self.beta_dot[:1])
        self._lti_cache: dict = {}
        self._toeplitz: dict = {}  # (omega, mode, steps) -> a block's recursion matrix (_recursion)
        self.steps_lti = 0
        self.steps_loop = 0
        if pitch_input is not None or coupled is not None:
            self.close_loop(pitch_input=pitch_input, coupled=coupled)
        if inflow is not None:
            self.set_inflow(inflow)

    # -- storage -------------------------------------------------------------------------
    def _allocate(self, history: str) -> None:
        """The step arrays: every step (``"full"``), or the latest :data:`WINDOW_STEPS`
        steps and an archive of every m-th (``"window"``; the class docstring). Nothing may
        have been integrated yet."""
        self._m = archive_stride(self.h)
        if not self._m:
            history = "full"
        self.history = history
        rows = self.n_steps + 1 if history == "full" else min(self.n_steps + 1, WINDOW_STEPS)
        #: Step of row 0 of :attr:`beta`, :attr:`beta_dot` and :attr:`pitch_att` (0 with
        #: the full history; it moves on as the window does).
        self._base = 0
        # np.zeros, not zeros_like: zeroed pages from the OS are touched (and count in
        # the process's memory) only as the integration reaches them.
        self.beta = np.zeros((rows, self.nb))
        self.beta_dot = np.zeros((rows, self.nb))
        #: Shaft pitch attitude at the steps, the integral of q from t = 0 [rad].
        self.pitch_att = np.zeros(rows)
        self._windowed = rows < self.n_steps + 1
        if self._windowed:
            n_arc = self.n_steps // self._m + 2
            #: The archive: β [rad], β̇ [rad/s], β̈ [rad/s²] (n, N_b) and the pitch
            #: attitude [rad] (n,) at steps 0, m, 2m, ... (m = archive_stride(h)).
            self._arc = (np.zeros((n_arc, self.nb)), np.zeros((n_arc, self.nb)), np.zeros((n_arc, self.nb)),
                         np.zeros(n_arc))
            self._arc_n = 0  # nodes archived so far

    @property
    def keeps_every_step(self) -> bool:
        """Whether :attr:`beta` row ``k`` is step ``k`` for every step of the run (the full
        history, or a window the run fits in)."""
        return not self._windowed

    def _full_history(self, what: str) -> None:
        """Switch a windowed model to the full history (closed loop, inflow: their states
        are indexed by step everywhere), before anything has been integrated."""
        if self.history != "full":
            if self.k_done:
                raise ValueError(f"{what}: the flap model has already integrated")
            b0, v0 = self.beta[0].copy(), self.beta_dot[0].copy()
            self._allocate("full")
            self.beta[0], self.beta_dot[0] = b0, v0

    def _slide(self, k0: int, k1: int) -> None:
        """Windowed history: before steps ``k0 + 1 .. k1`` are written, archive and drop the
        oldest rows so that they fit (the window keeps at least a quarter of its length
        behind ``k0``)."""
        rows = self.beta.shape[0]
        if k1 - self._base < rows:
            return
        m = self._m
        new = m * ((k0 - rows // 4) // m)
        if new <= self._base:
            raise RuntimeError("flap model: an integration block longer than its history window")
        self._archive_through(new)
        keep = self.k_done + 1 - new
        shift = new - self._base
        for a in (self.beta, self.beta_dot, self.pitch_att):
            a[:keep] = a[shift:shift + keep]  # NumPy copies overlapping slices correctly
        self._base = new

    def _archive_through(self, k_last: int) -> None:
        """Archive the steps ``j m <= k_last`` not archived yet (all in the window)."""
        m = self._m
        j = np.arange(self._arc_n, k_last // m + 1)
        if not j.size:
            return
        k = j * m
        r = k - self._base
        b, v = self.beta[r], self.beta_dot[r]
        ab, av, aa, ap = self._arc
        ab[j], av[j] = b, v
        aa[j] = self._accel(k * self.h, b, v)
        ap[j] = self.pitch_att[r]
        self._arc_n = int(j[-1]) + 1

    def _archived_state(self, t: np.ndarray, blade: np.ndarray):
        """β [rad] and β̇ [rad/s] at instants before the window, from the archive: the
        quintic Hermite interpolant of (β, β̇, β̈) at the two archived steps around each
        instant, O(H⁶) with H = m h (β̇ is its derivative, O(H⁵))."""
        H = self._m * self.h
        x = t / H
        j = np.clip(np.floor(x).astype(np.intp), 0, self._arc_n - 2)
        s = x - j
        ab, av, aa, _ = self._arc
        p0, dp = ab[j, blade], ab[j + 1, blade] - ab[j, blade]
        v0, v1 = av[j, blade] * H, av[j + 1, blade] * H
        a0, a1 = aa[j, blade] * (H * H), aa[j + 1, blade] * (H * H)
        # The quintic in powers of s (Horner): p0 + v0 s + a0/2 s² + c3 s³ + c4 s⁴ + c5 s⁵.
        c3 = 10.0 * dp - 6.0 * v0 - 4.0 * v1 - 1.5 * a0 + 0.5 * a1
        c4 = -15.0 * dp + 8.0 * v0 + 7.0 * v1 + 1.5 * a0 - a1
        c5 = 6.0 * dp - 3.0 * (v0 + v1) - 0.5 * (a0 - a1)
        beta = p0 + s * (v0 + s * (0.5 * a0 + s * (c3 + s * (c4 + s * c5))))
        d = v0 + s * (a0 + s * (3.0 * c3 + s * (4.0 * c4 + s * (5.0 * c5))))
        return beta, d / H

    def _archived_pitch_att(self, t: np.ndarray) -> np.ndarray:
        """Pitch attitude [rad] before the window: the archived step's attitude plus the
        same Simpson increments of q (the input) the integration adds step by step, then
        linear within the step, as with the full history (equal to rounding)."""
        h, m = self.h, self._m
        k = np.maximum((t / h).astype(np.intp), 0)
        j = np.minimum(k // m, self._arc_n - 1)
        i = np.arange(m + 1)
        tk = (j * m)[:, None] * h + i[None, :] * h  # steps j m .. j m + m
        q = self.inputs.pitch_rate.value
        inc = h / 6.0 * (np.asarray(q(tk[:, :-1]), dtype=float) + 4.0 * np.asarray(q(tk[:, :-1] + 0.5 * h), dtype=float)
                         + np.asarray(q(tk[:, 1:]), dtype=float))  # (n, m): steps j m + i -> + i + 1
        n_in = k - j * m  # whole steps from the archived one
        pa_k = self._arc[3][j] + np.where(i[None, :m] < n_in[:, None], inc, 0.0).sum(axis=1)
        s = t / h - k
        return pa_k + s * inc[np.arange(k.size), np.minimum(n_in, m - 1)]

    def set_inflow(self, spec) -> None:
        """Couple Pitt–Peters dynamic inflow (``spec``: a
        :class:`latency_model.physics.inflow.PittPetersSpec`) to the flap (module docstring), before
        anything has been integrated."""
        if self.k_done or self.inflow is not None:
            raise ValueError("set_inflow: the flap model has already integrated or already has inflow")
        self._full_history("set_inflow")
        if self.coupled is not None:
            raise ValueError("set_inflow: the bypass (coupled states) does not take inflow states")
        if self.nb < 3:
            raise ValueError(f"set_inflow: the inflow's multiblade loads need 3 or more blades, not {self.nb}")
        om = float(self.rs.omega(0.0))
        if not om > 0:
            raise ValueError("set_inflow: the rotor must turn at t = 0 (the coefficients use its speed)")
        self.inflow = spec
        self._ic = inflow_coefficients(spec, self.c, om)
        self._theta0_trim = float(self.inputs.collective.value(0.0))
        #: Inflow perturbations [λ1c, λ1s, λ0] at the steps [-].
        self.inflow_x = np.zeros((self.n_steps + 1, 3))
        self._lam_done = 0  # last step whose inflow is integrated
        self._bdd = self._accel(np.array([0.0]), self.beta[:1], self.beta_dot[:1])

    def inflow_at(self, t) -> np.ndarray:
        """[λ1c, λ1s, λ0] at instants ``t`` [s] (linear between steps; held after the last one), shape ``t.shape + (3,)``."""
        t = np.asarray(t, dtype=float)
        x = t / self.h
        done = self._lam_done
        k = np.clip(np.floor(x).astype(np.intp), 0, done)
        s = np.where(k < done, np.clip(x - k, 0.0, 1.0), 0.0)[..., None]
        k1 = np.minimum(k + 1, done)
        return (1 - s) * self.inflow_x[k] + s * self.inflow_x[k1]

    def _inflow_load(self, t, psi):
        """``C_λ0 λ0 + Cθ (λ1c cos ψ + λ1s sin ψ)`` at ``t``, ``psi`` (broadcast) [-]."""
        t, psi = np.broadcast_arrays(np.asarray(t, dtype=float), np.asarray(psi, dtype=float))
        lam = self.inflow_at(t)
        ic = self._ic
        return ic.flap_uniform * lam[..., 2] + ic.flap_harmonic * (lam[..., 0] * np.cos(psi) + lam[..., 1] * np.sin(psi))

    def close_loop(self, *, pitch_input=None, coupled=None) -> None:
        """Give the model its closed-loop pitch, before anything has been integrated.

        Parameters
        ----------
        pitch_input : object, optional
            The discrete-event loop's pitch (class docstring).
        coupled : object, optional
            States integrated with the flap (class docstring). Exactly one of the two.
        """
        if (pitch_input is None) == (coupled is None):
            raise ValueError("close_loop: give exactly one of pitch_input and coupled (the loop closes one way)")
        if self.k_done or self.pitch is not None or self.coupled is not None:
            raise ValueError("close_loop: the flap model has already integrated or is already closed")
        self._full_history("close_loop")
        self.pitch, self.coupled = pitch_input, coupled
        if coupled is not None:
            self._cmulti = hasattr(coupled, "blades")
            self._cblades = (np.asarray(coupled.blades, dtype=np.intp) if self._cmulti
                             else np.array([coupled.blade], dtype=np.intp))
            self.coupled_x = np.zeros((self.n_steps + 1, np.size(coupled.x0)))
            self.coupled_x[0] = coupled.x0
            self.coupled_theta = np.zeros((self.n_steps + 1, self._cblades.size))
            self.coupled_theta[0] = self._coupled_theta(self.coupled_x[0], 0.0)
        self._bdd = self._accel(np.array([0.0]), self.beta[:1], self.beta_dot[:1])

    # -- equation of motion ------------------------------------------------------------
    def extra_pitch(self, t, blade) -> np.ndarray:
        """The closed-loop pitch ``θ_c`` of blades ``blade`` at times ``t``.

        Parameters
        ----------
        t : float or numpy.ndarray
            Time [s].
        blade : int or numpy.ndarray of int
            Blade index, 0-based (broadcast with ``t``).

        Returns
        -------
        numpy.ndarray
            θ_c [rad] (0 for blades without feedback, and without a loop).
        """
        t = np.asarray(t, dtype=float)
        blade = np.asarray(blade)
        shape = np.broadcast_shapes(t.shape, blade.shape)
        out = np.zeros(shape)
        if self.pitch is None and self.coupled is None:
            return out
        if t.shape != shape:
            t = np.broadcast_to(t, shape)
        if blade.shape != shape:
            blade = np.broadcast_to(blade, shape)
        if self.pitch is not None:
            thetas = getattr(self.pitch, "thetas", None)
            if thetas is not None and len(self.pitch.blades) > 1:
                # every blade of the loop at once (a tip-path-plane law: one evaluation of its
                # servos for all of them), then each element's blade
                col = np.full(self.nb, -1, dtype=np.intp)
                col[list(self.pitch.blades)] = np.arange(len(self.pitch.blades))
                tt, c = t.ravel(), col[blade.ravel()]
                on = c >= 0
                flat = np.zeros(tt.shape)
                if on.any():
                    flat[on] = thetas(tt[on])[np.arange(int(on.sum())), c[on]]
                return flat.reshape(shape)
            for j, b in enumerate(self.pitch.blades):
                m = blade == b
                if m.any():
                    out[m] = self.pitch.theta(t[m], j)
        else:
            for j, b in enumerate(self._cblades):
                m = blade == b
                if m.any():
                    # between steps, linear in the stored pitch (the steps themselves are exact)
                    tk = t[m] / self.h
                    k = np.clip(tk.astype(np.intp), 0, self.n_steps - 1)
                    s = np.clip(tk - k, 0.0, 1.0)
                    th = self.coupled_theta[:, j]
                    out[m] = (1 - s) * th[k] + s * th[k + 1]
        return out

    def _pitch_grid(self, t: np.ndarray) -> np.ndarray:
        """:meth:`extra_pitch` of every blade at the instants ``t`` (n,), (n, N_b) [rad]: the
        discrete-event loop's pitch a column per blade (its ``thetas(t)`` when it has one, every
        blade's at once), the same numbers as ``extra_pitch(t[:, None], arange(N_b)[None, :])``."""
        out = np.zeros((t.size, self.nb))
        thetas = getattr(self.pitch, "thetas", None)
        if thetas is not None:
            out[:, list(self.pitch.blades)] = thetas(t)
        else:
            for j, b in enumerate(self.pitch.blades):
                out[:, b] = self.pitch.theta(t, j)
        return out

    def _coupled_theta(self, x, t):
        """θ_c of the coupled blades at state ``x`` (and instant ``t`` [s], several blades) [rad]."""
        if self._cmulti:
            return np.asarray(self.coupled.theta(x, t), dtype=float)
        return np.array([self.coupled.theta(x)])

    def _force(self, om, psi, t, blade):
        """:func:`forcing` plus the closed-loop pitch ``Ω² Cθ θ_c`` of ``blade`` (broadcast)."""
        f = forcing(self.c, self.inputs, om, psi, t)
        if self.pitch is None and self.coupled is None:
            if self.inflow is None:
                return f
        else:
            f = f + om * om * self.c.C_theta * self.extra_pitch(t, blade)
        if self.inflow is not None:
            f = f - om * om * self._inflow_load(t, psi)
        return f

    def _accel(self, t, beta, beta_dot):
        """β̈ for times ``t`` (n,) and states (n, N_b)."""
        om = np.asarray(self.rs.omega(t), dtype=float)[:, None]
        psi = np.asarray(self.rs.psi(t), dtype=float)[:, None] + self.offsets
        f = self._force(om, psi, t[:, None], np.arange(self.nb)[None, :])
        return f - om * om * self.c.nu_sq * beta - om * self.c.D * beta_dot

    # -- integration ----------------------------------------------------------------------
    def ensure(self, t_s: float) -> None:
        """Integrate so that the state is known through the step after ``t_s``."""
        k_need = int(t_s / self.h) + 1
        if self.pitch is not None:
            known = self.pitch.known_until()
            if t_s > known:
                raise RuntimeError(f"closed loop: the flap state at t = {t_s!r} s was asked for, but the pitch "
                                   f"command is known only up to {known!r} s (causality)")
            # Commit only steps that end at or before the present; lookahead is never used.
            until = self.pitch.committed_until()
            if until < math.inf:
                k_need = min(k_need, int(until / self.h))
        if k_need <= self.k_done:
            return
        if k_need > self.n_steps:
            raise ValueError(f"t = {t_s} s is beyond the flap model's end ({self.n_steps * self.h} s)")
        k_to = k_need if self.pitch is not None else min(self.n_steps, k_need + self.lookahead)
        if self._windowed:  # blocks of at most a quarter window, so that the window can slide
            chunk = self.beta.shape[0] // 4
            # no further ahead than a quarter window either, so that what was just asked
            # for stays in the window (its numbers those of the full history)
            k_to = min(k_to, max(k_need, self.k_done) + chunk)
            while self.k_done < k_to:
                k1 = min(k_to, self.k_done + chunk)
                self._slide(self.k_done, k1)
                self._integrate(self.k_done, k1)
            return
        self._integrate(self.k_done, k_to)

    def _integrate(self, k0: int, k1: int) -> None:
        h = self.h
        n = k1 - k0
        th = (k0 + 0.5 * np.arange(2 * n + 1)) * h  # step and half-step times
        om = np.asarray(self.rs.omega(th), dtype=float)
        psi = np.asarray(self.rs.psi(th), dtype=float)[:, None] + self.offsets
        f = forcing(self.c, self.inputs, om[:, None], psi, th[:, None])  # (2n+1, N_b)
        if self.pitch is not None:
            f = f + (om * om * self.c.C_theta)[:, None] * self._pitch_grid(th)
        r0 = k0 - self._base  # row of step k0 (0-based steps with the full history)
        if isinstance(self.inputs.pitch_rate, Zero):
            # Simpson over exact zeros is +0 at every step, and so is their sum: the same numbers
            self.pitch_att[r0 + 1:r0 + n + 1] = self.pitch_att[r0] + 0.0
        else:
            qh = self.inputs.pitch_rate.value(th)
            inc = h / 6.0 * (qh[0:-1:2] + 4.0 * qh[1::2] + qh[2::2])  # Simpson over each step
            self.pitch_att[r0 + 1:r0 + n + 1] = self.pitch_att[r0] + np.cumsum(inc)
        if self.inflow is not None:
            self._integrate_inflow(k0, k1, th, om, psi, f)
        elif self.coupled is not None:
            self._integrate_coupled(k0, k1, th, om, f)
        elif om[0] > 0 and np.all(om == om[0]):
            self._integrate_lti(k0, k1, float(om[0]), f)
        else:
            self._integrate_loop(k0, k1, om, f)
        tk = np.arange(k0 + 1, k1 + 1) * h
        b_new, v_new = self.beta[r0 + 1:r0 + n + 1], self.beta_dot[r0 + 1:r0 + n + 1]
        if self.coupled is None and self.inflow is None:
            # β̈ at the steps from the forcing already evaluated there: th[2::2] are the
            # doubles tk, and with no loop or inflow _force is forcing (with the
            # discrete-event loop, forcing plus the same Ω² Cθ θ_c as f above), so this is
            # _accel(tk, ...) term for term, without evaluating the inputs again.
            o = om[2::2][:, None]
            new = f[2::2] - o * o * self.c.nu_sq * b_new - o * self.c.D * v_new
        else:
            new = self._accel(tk, b_new, v_new)
        # Keep the previous block (from its first step) and this one.
        keep_from = self._block_k0
        self._bdd = np.concatenate([self._bdd[keep_from - self._bdd_k0:], new])
        self._bdd_k0 = keep_from
        self._block_k0 = k0
        self.k_done = k1

    def _a_matrix(self, omega: float) -> np.ndarray:
        return np.array([[0.0, 1.0], [-omega * omega * self.c.nu_sq, -omega * self.c.D]])

    def _integrate_lti(self, k0: int, k1: int, omega: float, f: np.ndarray) -> None:
        maps = self._lti_cache.get(omega)
        if maps is None:
            P, Q1, Q2, Q3 = _rk4_linear_maps(self._a_matrix(omega), self.h)
            lam, V = np.linalg.eig(P)
            maps = (lam, V, np.linalg.inv(V), Q1[:, 1], Q2[:, 1], Q3[:, 1])
            self._lti_cache[omega] = maps
        lam, V, Vi, q1, q2, q3 = maps
        f1, f2, f3 = f[0:-1:2], f[1::2], f[2::2]  # b(t_k), b(t_k + h/2), b(t_k + h): (n, N_b)
        # w_k (2, n, N_b), then modal inputs u = V^-1 w.
        w = q1[:, None, None] * f1 + q2[:, None, None] * f2 + q3[:, None, None] * f3
        # u = Vi w with Vi complex and w real, as its real and imaginary parts (the same
        # products and sums as the complex einsum, without casting w to complex)
        u = np.empty(w.shape, dtype=complex)
        u.real = np.einsum("ij,jnb->inb", Vi.real, w)
        u.imag = np.einsum("ij,jnb->inb", Vi.imag, w)
        r0 = k0 - self._base
        x0 = np.stack([self.beta[r0], self.beta_dot[r0]])  # (2, N_b)
        z0 = Vi @ x0
        z = np.empty(u.shape, dtype=complex)
        n = k1 - k0
        for j in range(2):
            z[j] = self._recursion(omega, j, lam[j], u[j], z0[j]) if 1 < n <= BLOCK else \
                first_order_recursion(lam[j], u[j], z0[j])
        # the real part of V z only: Re V Re z − Im V Im z
        x = np.einsum("ij,jnb->inb", V.real, z.real) - np.einsum("ij,jnb->inb", V.imag, z.imag)
        self.beta[r0 + 1:r0 + k1 - k0 + 1] = x[0]
        self.beta_dot[r0 + 1:r0 + k1 - k0 + 1] = x[1]
        self.steps_lti += k1 - k0

    def _recursion(self, omega: float, j: int, lam, u: np.ndarray, z0: np.ndarray) -> np.ndarray:
        """``first_order_recursion(lam, u, z0)`` of a block of ``1 < n <= BLOCK`` steps (one
        block of it: the product with the Toeplitz matrix of ``lam**k``, plus ``lam**(k+1) z0``),
        the same operations on the same arrays, with the matrix kept per speed ``omega``, mode
        ``j`` and length (the closed loop integrates a few steps at a time, and the matrix was
        most of the cost)."""
        n = u.shape[0]
        key = (omega, j, n)
        tg = self._toeplitz.get(key)
        if tg is None:
            dtype = np.result_type(u, np.asarray(lam), np.asarray(z0), float)
            p = lam ** np.arange(n + 1, dtype=float)  # lam^0 .. lam^n
            i = np.arange(n)
            T = np.where(i[:, None] >= i[None, :], p[np.abs(i[:, None] - i[None, :])], 0.0).astype(dtype)
            tg = (T, p[1:, None], dtype)
            if len(self._toeplitz) < RECURSION_CACHE_ENTRIES:
                self._toeplitz[key] = tg
        T, grow, dtype = tg
        resp = np.matmul(T, u.reshape(1, n, -1))
        carry = np.asarray(z0, dtype=dtype).reshape(1, 1, -1)
        return (resp + grow[None, :, :] * carry).reshape(u.shape)

    def _integrate_loop(self, k0: int, k1: int, om: np.ndarray, f: np.ndarray) -> None:
        h, nu2, D = self.h, self.c.nu_sq, self.c.D
        r0 = k0 - self._base
        b, bd = self.beta[r0].copy(), self.beta_dot[r0].copy()

        def acc(i, x, v):
            o = om[i]
            return f[i] - o * o * nu2 * x - o * D * v

        for k in range(k1 - k0):
            i = 2 * k
            a1 = acc(i, b, bd)
            x2, v2 = b + 0.5 * h * bd, bd + 0.5 * h * a1
            a2 = acc(i + 1, x2, v2)
            x3, v3 = b + 0.5 * h * v2, bd + 0.5 * h * a2
            a3 = acc(i + 1, x3, v3)
            x4, v4 = b + h * v3, bd + h * a3
            a4 = acc(i + 2, x4, v4)
            b = b + h / 6.0 * (bd + 2 * v2 + 2 * v3 + v4)
            bd = bd + h / 6.0 * (a1 + 2 * a2 + 2 * a3 + a4)
            self.beta[r0 + k + 1] = b
            self.beta_dot[r0 + k + 1] = bd
        self.steps_loop += k1 - k0

    def _integrate_coupled(self, k0: int, k1: int, th: np.ndarray, om: np.ndarray, f: np.ndarray) -> None:
        """Explicit RK4 of the flap with the coupled states, the law at every stage."""
        h, nu2, D, Ct = self.h, self.c.nu_sq, self.c.D, self.c.C_theta
        cp = self.coupled
        b_i = self._cblades if self._cmulti else int(self._cblades[0])
        b, bd = self.beta[k0].copy(), self.beta_dot[k0].copy()
        x = self.coupled_x[k0].copy()

        def rhs(i, xb, vb, xc):
            o = om[i]
            dxc, theta = cp.deriv(th[i], xc, xb[b_i], vb[b_i])
            a = f[i] - o * o * nu2 * xb - o * D * vb
            a[b_i] += o * o * Ct * theta
            return a, np.asarray(dxc, dtype=float)

        for k, b, bd, x in rk4_coupled(rhs, b, bd, x, h, k1 - k0):
            j = k0 + k + 1
            self.beta[j] = b
            self.beta_dot[j] = bd
            self.coupled_x[j] = x
            self.coupled_theta[j] = self._coupled_theta(x, j * h)
        self.steps_loop += k1 - k0

    def _integrate_inflow(self, k0: int, k1: int, th, om, psi, f) -> None:
        """Explicit RK4 of every blade's flap with the Pitt–Peters inflow states (module docstring)."""
        h, nu2, D = self.h, self.c.nu_sq, self.c.D
        ic, th0 = self._ic, self._theta0_trim
        cos, sin = np.cos(psi), np.sin(psi)
        # the blades' pitch on the grid (the inflow's loads need the pitch, the flap its forcing)
        inp = self.inputs
        pitch = (inp.collective.value(th)[:, None] + inp.lateral_cyclic.value(th)[:, None] * cos
                 + inp.longitudinal_cyclic.value(th)[:, None] * sin)
        if self.pitch is not None:
            pitch = pitch + self.extra_pitch(th[:, None], np.arange(self.nb)[None, :])
        b, bd = self.beta[k0].copy(), self.beta_dot[k0].copy()
        lam = self.inflow_x[k0].copy()
        # The same rates as blade_inflow_rates (tested), split into the part known on the grid
        # (the pitch's) and the flap-rate projections, per stage: M_i β̇ = [β̇1c/Ω + β1s, β̇1s/Ω − β1c, β̇0/Ω].
        nb = self.nb
        zero = np.zeros_like(pitch)
        drive = blade_inflow_rates(ic, np.zeros((pitch.shape[0], 3)), pitch, zero, psi, om[0], th0)
        M = np.stack([2.0 / nb * cos, 2.0 / nb * sin, np.full_like(cos, 1.0 / nb)], axis=1) / om[:, None, None]
        hw = np.array([ic.h_harmonic * ic.rate_harmonic, ic.h_harmonic * ic.rate_harmonic,
                       ic.h_uniform * ic.rate_uniform])
        hd = np.array([ic.h_harmonic * ic.decay_harmonic, ic.h_harmonic * ic.decay_harmonic,
                       ic.h_uniform * ic.decay_uniform])
        lc, ls, l0 = ic.flap_harmonic * cos, ic.flap_harmonic * sin, ic.flap_uniform

        def rhs(i, x, v, l):
            o = om[i]
            a = f[i] - o * o * (nu2 * x + l0 * l[2] + l[0] * lc[i] + l[1] * ls[i]) - o * D * v
            return a, drive[i] - hd * l - hw * (M[i] @ v)

        for k, b, bd, lam in rk4_coupled(rhs, b, bd, lam, h, k1 - k0):
            j = k0 + k + 1
            self.beta[j] = b
            self.beta_dot[j] = bd
            self.inflow_x[j] = lam
        self._lam_done = k1
        self.steps_loop += k1 - k0

    def _partial_step(self, t: np.ndarray, blade: np.ndarray):
        """β, β̇ at instants ``t`` after the last committed step, by one RK4 step from it
        (closed loop: not stored, so the next committed step starts from the same state),
        and the forcing there (what :meth:`state` needs for β̈ at ``t``).

        The step's first stage is β̈ at the committed step, kept from its integration (the
        same numbers: :meth:`_step_accel`); its two middle stages share one forcing, at the
        middle instant; so the forcing is evaluated at the middle and at ``t``, in one call
        (every term of the forcing is element by element: the same numbers as two calls).
        Returns β [rad], β̇ [rad/s], the forcing [rad/s²] and Ω [rad/s] at ``t``."""
        h, nu2, D = self.h, self.c.nu_sq, self.c.D
        kd = self.k_done
        tk = kd * h
        d = t - tk
        x, v = self.beta[kd, blade], self.beta_dot[kd, blade]
        tm = tk + 0.5 * d
        n = t.size
        tt = np.concatenate([tm, t])
        bb = np.concatenate([blade, blade])
        om2 = np.asarray(self.rs.omega(tt), dtype=float)
        f2 = self._force(om2, np.asarray(self.rs.psi(tt), dtype=float) + self.offsets[bb], tt, bb)
        om_m, f_m, om_t, f_t = om2[:n], f2[:n], om2[n:], f2[n:]
        a1 = self._step_accel(np.full(t.shape, kd, dtype=np.intp), blade)
        x2, v2 = x + 0.5 * d * v, v + 0.5 * d * a1
        a2 = f_m - om_m * om_m * nu2 * x2 - om_m * D * v2
        x3, v3 = x + 0.5 * d * v2, v + 0.5 * d * a2
        a3 = f_m - om_m * om_m * nu2 * x3 - om_m * D * v3
        x4, v4 = x + d * v3, v + d * a3
        a4 = f_t - om_t * om_t * nu2 * x4 - om_t * D * v4
        return x + d / 6.0 * (v + 2 * v2 + 2 * v3 + v4), v + d / 6.0 * (a1 + 2 * a2 + 2 * a3 + a4), f_t, om_t

    # -- queries --------------------------------------------------------------------------
    def state(self, t, blade, *, accel: bool = True):
        """The flap state of blades at any instants (between steps too).

        Parameters
        ----------
        t : float or numpy.ndarray
            Time [s].
        blade : int or numpy.ndarray of int
            Blade index, 0-based (broadcast with ``t``).
        accel : bool
            Compute β̈ too. Without it (None): the equation of motion at the instants is
            most of a query's cost, and the delay fits need β and β̇ only.

        Returns
        -------
        (beta, beta_dot, beta_ddot) : tuple of numpy.ndarray
            β [rad], β̇ [rad/s] and β̈ [rad/s²] (None without ``accel``), 1-d.
        """
        t = np.atleast_1d(np.asarray(t, dtype=float))
        b = np.asarray(blade, dtype=np.intp)
        # One blade for every instant: the window's rows are read from its column (the same
        # elements as with the broadcast index, fewer index arrays); the index is broadcast
        # only where each instant's own blade is read (the archive, a partial step, the pitch).
        one = int(b) if b.ndim == 0 else None
        blade = b if b.shape == t.shape else None
        if blade is None and (one is None or self.pitch is not None or self.coupled is not None):
            blade = np.broadcast_to(b, t.shape)
        self.ensure(float(t.max()))
        h = self.h
        x = t / h
        k = np.minimum(x.astype(np.intp), self.k_done - 1)
        base = self._base
        f_late = om = None
        late = None
        if self.pitch is not None:
            late = t > self.k_done * h if self.k_done else np.ones(t.shape, dtype=bool)
            if late.all():  # every instant after the last committed step (a query at the present)
                beta, beta_dot, f_late, om = self._partial_step(t, blade)
                late = None
        if f_late is None:
            if base and (k < base).any():  # instants before the window: from the archive
                old = k < base
                if blade is None:
                    blade = np.broadcast_to(b, t.shape)
                beta, beta_dot = np.empty(t.shape), np.empty(t.shape)
                beta[old], beta_dot[old] = self._archived_state(t[old], blade[old])
                new = ~old
                beta[new], beta_dot[new] = self._window_state(x[new], blade[new], k[new])
            else:
                beta, beta_dot = self._window_state(x, blade if one is None else one, k)
        if late is not None and late.any():  # some instants after the last committed step
            beta[late], beta_dot[late], _, _ = self._partial_step(t[late], blade[late])
        if not accel:
            return beta, beta_dot, None
        if f_late is not None:
            f = f_late  # the forcing and the speed at t, evaluated by the partial step
        else:
            om = np.asarray(self.rs.omega(t), dtype=float)
            psi = np.asarray(self.rs.psi(t), dtype=float) + self.offsets[blade if one is None else one]
            f = self._force(om, psi, t, b if blade is None else blade)  # (without pitch: no blade read)
        beta_ddot = f - om * om * self.c.nu_sq * beta - om * self.c.D * beta_dot
        return beta, beta_dot, beta_ddot

    def _window_state(self, x, blade, k):
        """β, β̇ at instants ``x`` (in steps, ``t / h``) in steps ``k`` (in the window): the
        cubic Hermite interpolants of (β, β̇) and (β̇, β̈) at steps ``k``, ``k + 1``
        (``blade``: an array like ``k``, or one blade's index for all)."""
        h = self.h
        r = k - self._base
        r1 = r + 1
        s = x - k
        s2 = s * s
        s3 = s2 * s
        # The Hermite basis; 2 s³, 3 s², h h10 and h h11 are each formed once, the same doubles
        # (-2 s³ + 3 s² is 3 s² - 2 s³ exactly: IEEE negation and addition commute).
        t2, t3 = 2 * s3, 3 * s2
        h00 = t2 - t3 + 1
        hh10 = h * (s3 - 2 * s2 + s)
        h01 = t3 - t2
        hh11 = h * (s3 - s2)
        b0, b1 = self.beta[r, blade], self.beta[r1, blade]
        v0, v1 = self.beta_dot[r, blade], self.beta_dot[r1, blade]
        a0, a1 = self._step_accel(k, blade), self._step_accel(k + 1, blade)
        beta = h00 * b0 + hh10 * v0 + h01 * b1 + hh11 * v1
        beta_dot = h00 * v0 + hh10 * a0 + h01 * v1 + hh11 * a1
        return beta, beta_dot

    def _step_accel(self, k: np.ndarray, blade) -> np.ndarray:
        """β̈ at steps ``k`` of blades ``blade`` (an array like ``k``, or one index) [rad/s²]: from the window kept, or from
        the equation of motion at the stored step state, element by element the same
        expression :meth:`_accel` evaluates when the steps are integrated (tested to give
        the same numbers)."""
        k0 = self._bdd_k0
        inside = k >= k0
        if inside.all():
            return self._bdd[k - k0, blade]
        blade = np.broadcast_to(blade, k.shape)  # one blade's index for all, or one each
        # A negative step (a query before t = 0) indexes from the end of the step arrays,
        # as a NumPy index does (rows past k_done are zeros). The delay analysis does ask
        # for t < 0 on short runs; the value there is not meaningful.
        k = np.where(k < 0, k + self.n_steps + 1, k)
        inside = k >= k0
        out = np.zeros(k.shape)
        out[inside] = self._bdd[np.minimum(k[inside], self.k_done) - k0, blade[inside]]
        out[k > self.k_done] = 0.0
        rec = ~inside
        km, bm = k[rec], blade[rec]
        t = km * self.h
        om = np.asarray(self.rs.omega(t), dtype=float)
        psi = np.asarray(self.rs.psi(t), dtype=float) + self.offsets[bm]
        f = self._force(om, psi, t, bm)
        rm = km - self._base
        out[rec] = f - om * om * self.c.nu_sq * self.beta[rm, bm] - om * self.c.D * self.beta_dot[rm, bm]
        return out

    @property
    def beta_ddot(self) -> np.ndarray:
        """β̈ at every step integrated so far, (k_done + 1, N_b) [rad/s²] (computed; the
        full history only)."""
        if self._base:
            raise ValueError("beta_ddot: a windowed flap model keeps only its latest steps (history='full')")
        k = np.repeat(np.arange(self.k_done + 1), self.nb)
        b = np.tile(np.arange(self.nb), self.k_done + 1)
        return self._step_accel(k, b).reshape(self.k_done + 1, self.nb)

    def pitch_attitude(self, t_s: float) -> float:
        """Shaft pitch attitude ∫q dt at ``t_s`` [rad] (linear between steps)."""
        self.ensure(t_s)
        k = min(int(t_s / self.h), self.k_done - 1)
        if self._base and k < self._base:  # before the window (a windowed history)
            return float(self._archived_pitch_att(np.array([t_s]))[0])
        s = t_s / self.h - k
        r = k - self._base
        return float((1 - s) * self.pitch_att[r] + s * self.pitch_att[r + 1])

    def ensure_each(self, t_s: np.ndarray) -> None:
        """Integrate as :meth:`ensure` of each of the instants ``t_s`` in order would (the
        integration :meth:`pitch_attitudes` does, without its values).

        Parameters
        ----------
        t_s : numpy.ndarray
            Instants [s], 1-d.
        """
        if t_s.size and int(float(t_s.max()) / self.h) + 1 > self.k_done:
            for x in t_s:  # integrate as one call per instant would
                self.ensure(float(x))

    def pitch_attitudes(self, t_s: np.ndarray) -> np.ndarray:
        """:meth:`pitch_attitude` at each of the instants ``t_s``, in order (the same
        numbers, and the same integration steps, as one call per instant) [rad]."""
        t_s = np.asarray(t_s, dtype=float)
        h = self.h
        self.ensure_each(t_s)
        k = np.minimum((t_s / h).astype(np.intp), self.k_done - 1)
        old = k < self._base  # before the window (a windowed history; never with the full one)
        if self._base and old.any():
            out = np.empty(t_s.shape)
            out[old] = self._archived_pitch_att(t_s[old])
            new = ~old
            s = t_s[new] / h - k[new]
            r = k[new] - self._base
            out[new] = (1 - s) * self.pitch_att[r] + s * self.pitch_att[r + 1]
            return out
        s = t_s / h - k
        r = k - self._base
        return (1 - s) * self.pitch_att[r] + s * self.pitch_att[r + 1]

    def all_blades(self, t, *, accel: bool = True):
        """:meth:`state` of every blade at the instants ``t``.

        Parameters
        ----------
        t : float or numpy.ndarray
            Time [s], n instants.
        accel : bool
            Compute β̈ too.

        Returns
        -------
        (beta, beta_dot, beta_ddot) : tuple of numpy.ndarray
            (n, N_b) arrays: β [rad], β̇ [rad/s], β̈ [rad/s²] (None without ``accel``).
        """
        t = np.atleast_1d(np.asarray(t, dtype=float))
        tt = np.repeat(t, self.nb)
        bl = np.tile(np.arange(self.nb), t.size)
        return tuple(None if x is None else x.reshape(t.size, self.nb) for x in self.state(tt, bl, accel=accel))

    def multiblade(self, t):
        """Multiblade coordinates β0, β1c, β1s [rad] at times ``t``."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        beta = self.all_blades(t, accel=False)[0]
        psi = np.asarray(self.rs.psi(t), dtype=float)[:, None] + self.offsets
        nb = self.nb
        b0 = beta.mean(axis=1)
        b1c = 2.0 / nb * (beta * np.cos(psi)).sum(axis=1)
        b1s = 2.0 / nb * (beta * np.sin(psi)).sum(axis=1)
        return b0, b1c, b1s
