"""The linear, analytic layer of the closed loop: plants, data-system models, loop analysis.

Each test checks a number against an answer known independently of the code under test: a
closed-form root, a hand-computed margin, a time-domain simulation, a published inflow
formula, or another method of computing the same thing.
"""

import math
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from latency_model.control.linear import (
    ActuatorSpec,
    DataSystem,
    IndividualBladeLaw,
    PitchDisturbance,
    PittPetersSpec,
    TppLaw,
    blade_flap_plant,
    build_loop,
    closed_loop_poles,
    closed_loop_response,
    encirclements,
    hover_inflow_bemt,
    margins,
    multiblade_coordinates,
    multiblade_flap_plant,
    quadratic_cost,
    stable_gain_limit,
    uniform_inflow_rate,
)
from latency_model.control.linear.plant import LinearPlant
from latency_model.delay.plant import multiblade_matrices
from latency_model.physics.flap import FlapCoefficients

OMEGA = 10 * math.pi  # 300 rpm [rad/s]
COEFFS = FlapCoefficients(1.3, 12.0, 3.69)  # the paper's rig, R = 12 in assumed
TAU_RIG = 4.52e-3  # the emergent equivalent delay of the paper's rig, hold included [s]


def by_imag(z):
    z = np.asarray(z)
    return z[np.lexsort((np.round(z.real, 6), np.round(z.imag, 6)))]


def blade_loop(law, data=None, actuator=None):
    return build_loop(plant=blade_flap_plant(COEFFS, OMEGA), law=law, data=data, actuator=actuator)


def integrator_loop(tau_s):
    """L(s) = g e^{−τs}/s: phase margin 90° − gτ, g_max = π/(2τ)."""
    plant = LinearPlant(A=np.zeros((1, 1)), B=np.ones((1, 1)), C=np.ones((1, 1)), state_names=("x",),
                        input_names=("u",), output_names=("x",), frame="rotating", omega_rad_s=OMEGA,
                        n_flap_states=1, cost_outputs=(0,))
    return build_loop(plant=plant, law=SimpleNamespace(matrix=np.array([[1.0]])), data=DataSystem.pure_delay(tau_s))


# --------------------------------------------------------------------------- import

def test_importing_the_package_does_not_load_python_control():
    code = ("import sys, latency_model.control.linear as c\n"
            "c.blade_flap_plant(__import__('latency_model.physics.flap', fromlist=['x']).FlapCoefficients(1.3, 12, 3.69), 31.4)\n"
            "print('control' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"


def test_statespace_returns_python_control_objects_with_the_same_poles():
    p = multiblade_flap_plant(COEFFS, OMEGA, inflow=PittPetersSpec())
    ss = p.statespace()
    assert list(ss.input_labels) == ["theta_1c", "theta_1s"]
    np.testing.assert_allclose(by_imag(ss.poles()), by_imag(np.linalg.eigvals(p.A)), rtol=1e-9)


# --------------------------------------------------------------------------- plants

@pytest.mark.parametrize("k_beta, k_beta_dot, g", [(0.0, 1.0, 1.0), (0.5, 0.3, 2.0), (-0.2, 0.0, 1.5),
                                                   (0.3, 2.0, 7.0)])
def test_individual_blade_ideal_loop_poles_are_the_analytic_roots(k_beta, k_beta_dot, g):
    # θ = −g(K_β β + K_β̇ β̇/Ω) in β̈ + ΩDβ̇ + Ω²ν²β = Ω²Cθθ:
    # s² + Ω(D + g Cθ K_β̇) s + Ω²(ν² + g Cθ K_β) = 0
    c = COEFFS
    roots = np.roots([1.0, OMEGA * (c.D + g * c.C_theta * k_beta_dot), OMEGA ** 2 * (c.nu_sq + g * c.C_theta * k_beta)])
    cl = closed_loop_poles(blade_loop(IndividualBladeLaw(k_beta=k_beta, k_beta_dot=k_beta_dot)), g)
    np.testing.assert_allclose(np.sort_complex(cl.poles_rad_s), np.sort_complex(roots), rtol=1e-9)
    top = roots[np.argmax(roots.imag)] if np.any(roots.imag != 0) else roots[np.argmax(roots.real)]
    assert cl.mode("blade").pole_rad_s == pytest.approx(top, rel=1e-9)


def test_multiblade_model_is_the_delay_packages_and_its_modes_are_the_blade_mode_shifted_by_omega():
    p = multiblade_flap_plant(COEFFS, OMEGA)
    A, B = multiblade_matrices(COEFFS, OMEGA)
    np.testing.assert_array_equal(p.A, A)
    np.testing.assert_array_equal(p.B, B)
    pb = blade_flap_plant(COEFFS, OMEGA).flap_poles()
    expected = np.concatenate([pb + 1j * OMEGA, pb - 1j * OMEGA])
    np.testing.assert_allclose(by_imag(p.flap_poles()), by_imag(expected), rtol=1e-12)
    labels = dict(zip(np.round(np.linalg.eigvals(p.A).imag, 6), p.mode_labels()))
    assert labels[round(float(pb[1].imag) - OMEGA, 6)] == "regressing"
    assert labels[round(float(pb[1].imag) + OMEGA, 6)] == "advancing"


def test_rotating_frame_blades_projected_to_multiblade_coordinates_follow_the_multiblade_model():
    nb = 3
    off = 2 * math.pi * np.arange(nb) / nb
    pb = blade_flap_plant(COEFFS, OMEGA)
    pm = multiblade_flap_plant(COEFFS, OMEGA)

    def cyclic(t):  # smooth, from rest, through the regressing and advancing frequencies
        ramp = 1.0 - math.exp(-3.0 * t)
        return 0.02 * ramp * math.sin(2 * math.pi * 1.3 * t), 0.01 * ramp * math.cos(2 * math.pi * 7.1 * t)

    def rot(t, x):
        th1c, th1s = cyclic(t)
        psi = OMEGA * t + off
        th = th1c * np.cos(psi) + th1s * np.sin(psi)
        X = x.reshape(2, nb)
        return (pb.A @ X + pb.B @ th[None, :]).ravel()

    def mbc(t, x):
        return pm.A @ x + pm.B @ np.array(cyclic(t))

    t = np.linspace(0.0, 3.0, 601)
    kw = dict(t_eval=t, rtol=1e-11, atol=1e-14, method="DOP853")
    xr = solve_ivp(rot, (0, 3), np.zeros(2 * nb), **kw).y
    xm = solve_ivp(mbc, (0, 3), np.zeros(4), **kw).y
    _, b1c, b1s = multiblade_coordinates(xr[:nb].T, OMEGA * t)
    assert np.max(np.abs(xm[0])) > 5e-3  # the test has something to compare
    np.testing.assert_allclose(b1c, xm[0], atol=1e-9)
    np.testing.assert_allclose(b1s, xm[1], atol=1e-9)


def test_a_per_blade_delay_is_a_delay_plus_a_rotation_by_omega_tau_in_the_fixed_frame():
    # a slowly varying disc seen by blades whose values are τ old, projected with today's azimuth
    nb, tau = 3, TAU_RIG
    t = np.linspace(0.1, 0.5, 50)
    b1c_f = lambda t: 0.01 + 0.003 * t  # noqa: E731
    b1s_f = lambda t: -0.004 + 0.002 * t * t  # noqa: E731
    psi_old = OMEGA * (t - tau)
    old = (b1c_f(t - tau)[:, None] * np.cos(psi_old[:, None] + 2 * np.pi * np.arange(nb) / nb)
           + b1s_f(t - tau)[:, None] * np.sin(psi_old[:, None] + 2 * np.pi * np.arange(nb) / nb))
    _, h1c, h1s = multiblade_coordinates(old, OMEGA * t)
    R = DataSystem.rotated_delay(tau, omega_rad_s=OMEGA).rotation(4)[:2, :2]
    expect = R @ np.vstack([b1c_f(t - tau), b1s_f(t - tau)])
    np.testing.assert_allclose(np.vstack([h1c, h1s]), expect, atol=1e-15)


def test_individual_feedback_on_every_blade_with_a_delay_is_the_rotated_delay_tpp_loop():
    # exact: the rotating-frame quasi-polynomial at s − iΩ is the complex multiblade one
    law = IndividualBladeLaw(k_beta=0.2, k_beta_dot=1.0)
    blade = closed_loop_poles(blade_loop(law, DataSystem.pure_delay(TAU_RIG)), 3.0).mode("blade").pole_rad_s
    tpp = build_loop(plant=multiblade_flap_plant(COEFFS, OMEGA), law=TppLaw.from_individual(law),
                     data=DataSystem.rotated_delay(TAU_RIG, omega_rad_s=OMEGA))
    cl = closed_loop_poles(tpp, 3.0)
    upper = lambda s: complex(s.real, abs(s.imag))  # noqa: E731 (a mode is reported with Im ≥ 0)
    assert cl.mode("regressing").pole_rad_s == pytest.approx(upper(blade - 1j * OMEGA), rel=1e-9)
    assert cl.mode("advancing").pole_rad_s == pytest.approx(upper(blade + 1j * OMEGA), rel=1e-9)
    # and the stability limits are the same
    g_blade = stable_gain_limit(blade_loop(law, DataSystem.pure_delay(TAU_RIG))).g_max
    assert stable_gain_limit(tpp).g_max == pytest.approx(g_blade, rel=1e-7)


# --------------------------------------------------------------------------- time domain

def _prony_pole(x, dt):
    """The dominant pole of a sampled free response, from a 2nd-order linear prediction."""
    X = np.column_stack([x[1:-1], x[:-2]])
    a = np.linalg.lstsq(X, x[2:], rcond=None)[0]
    z = np.roots([1.0, -a[0], -a[1]])
    return np.log(z[np.argmax(z.imag)]) / dt


def test_a_time_domain_simulation_of_the_ideal_loop_has_the_damping_of_its_poles():
    law = IndividualBladeLaw(k_beta=0.1, k_beta_dot=0.4)
    g = 1.5
    loop = blade_loop(law)
    mode = closed_loop_poles(loop, g).mode("blade")
    Acl = loop.A - g * loop.B @ loop.C
    t = np.linspace(0.0, 1.0, 4001)
    x = solve_ivp(lambda t, x: Acl @ x, (0, 1), [0.01, 0.0], t_eval=t, rtol=1e-12, atol=1e-15).y[0]
    # log decrement between successive maxima of the free response (grid-limited, so loose)
    k = np.nonzero((x[1:-1] > x[:-2]) & (x[1:-1] > x[2:]))[0] + 1
    delta = np.log(x[k][0] / x[k][1])
    zeta = delta / math.sqrt(4 * math.pi ** 2 + delta ** 2)
    assert zeta == pytest.approx(mode.damping_ratio, rel=2e-3)
    # and the pole of a linear prediction fitted to the samples, exact for one mode
    s = _prony_pole(x, t[1] - t[0])
    assert -s.real / abs(s) == pytest.approx(mode.damping_ratio, rel=1e-6)
    assert s.imag == pytest.approx(mode.pole_rad_s.imag, rel=1e-6)


def test_a_time_domain_simulation_with_the_exact_delay_has_the_damping_of_the_exact_poles():
    # fixed-step RK4 of ẋ = A x − g B C x(t − τ), the delayed state from a cubic Hermite history
    law = IndividualBladeLaw(k_beta=0.2, k_beta_dot=0.3)
    g = 2.0
    loop = blade_loop(law, DataSystem.pure_delay(TAU_RIG), ActuatorSpec(order=1, bandwidth_hz=20.0))
    cl = closed_loop_poles(loop, g)
    mode = cl.mode("blade")
    assert cl.poles_rad_s[-1] == pytest.approx(mode.pole_rad_s, rel=1e-12)  # the slowest mode
    A, BC = loop.A, g * loop.B @ loop.C
    nd = 64
    h = TAU_RIG / nd
    n = int(0.6 / h)
    X = np.zeros((n + 1, A.shape[0]))
    F = np.zeros_like(X)
    X[0] = [0.0, 0.01, 0.0]
    hist = lambda k: (X[k], F[k]) if k >= 0 else (X[0], np.zeros(3))  # noqa: E731 (at rest before 0)

    def delayed(k, frac):  # x(t_k + frac h − τ)
        (x0, f0), (x1, f1) = hist(k - nd), hist(k - nd + 1)
        s = frac
        return ((2 * s ** 3 - 3 * s ** 2 + 1) * x0 + h * (s ** 3 - 2 * s ** 2 + s) * f0
                + (-2 * s ** 3 + 3 * s ** 2) * x1 + h * (s ** 3 - s ** 2) * f1)

    for k in range(n):
        x = X[k]
        F[k] = A @ x - BC @ delayed(k, 0.0)
        k1 = F[k]
        k2 = A @ (x + 0.5 * h * k1) - BC @ delayed(k, 0.5)
        k3 = A @ (x + 0.5 * h * k2) - BC @ delayed(k, 0.5)
        k4 = A @ (x + h * k3) - BC @ delayed(k, 1.0)
        X[k + 1] = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    beta = X[int(0.2 / h)::4, 1]  # after the fast modes have died out
    s = _prony_pole(beta, 4 * h)
    assert -s.real / abs(s) == pytest.approx(mode.damping_ratio, rel=1e-4)
    assert s.imag == pytest.approx(mode.pole_rad_s.imag, rel=1e-4)


# --------------------------------------------------------------------------- margins and limits

@pytest.mark.parametrize("tau_s", [1e-3, 3.125e-3, 4.52e-3])
@pytest.mark.parametrize("g", [10.0, 60.0, 150.0])
def test_margins_of_an_integrator_with_a_delay_are_the_hand_calculation(tau_s, g):
    loop = integrator_loop(tau_s)
    m = margins(loop, g)
    if g * tau_s >= math.pi / 2:
        assert m.gain_margin < 1
        return
    assert m.gain_crossover_hz == pytest.approx(g / (2 * math.pi), rel=1e-10)
    assert m.phase_margin_deg == pytest.approx(90.0 - math.degrees(g * tau_s), rel=1e-9)
    assert m.delay_margin_s == pytest.approx((math.pi / 2 - g * tau_s) / g, rel=1e-9)
    assert m.gain_margin == pytest.approx(math.pi / (2 * tau_s * g), rel=1e-9)
    assert m.phase_crossover_hz == pytest.approx(1 / (4 * tau_s), rel=1e-9)
    assert stable_gain_limit(loop).g_max == pytest.approx(math.pi / (2 * tau_s), rel=1e-9)


def test_margins_without_a_delay_match_python_control():
    import control

    loop = blade_loop(IndividualBladeLaw(k_beta=0.3, k_beta_dot=1.0), actuator=ActuatorSpec())
    g = 2.0
    L = control.ss(loop.A, g * loop.B, loop.C, 0)
    gm, pm, wpc, wgc = control.margin(L)
    m = margins(loop, g)
    assert m.gain_margin == pytest.approx(gm, rel=1e-6)
    assert m.phase_margin_deg == pytest.approx(pm, rel=1e-6)
    assert m.phase_crossover_hz == pytest.approx(wpc / (2 * math.pi), rel=1e-6)
    assert m.gain_crossover_hz == pytest.approx(wgc / (2 * math.pi), rel=1e-6)


def test_the_stable_gain_limit_falls_with_the_delay_and_both_criteria_agree():
    law = IndividualBladeLaw(k_beta_dot=1.0)
    act = ActuatorSpec()
    taus = [0.0, 1e-3, 3.125e-3, TAU_RIG, 8e-3]
    gmax = [stable_gain_limit(blade_loop(law, DataSystem.pure_delay(t), act)).g_max for t in taus]
    assert all(a > b for a, b in zip(gmax, gmax[1:]))
    loop = blade_loop(law, DataSystem.pure_delay(TAU_RIG), act)
    lim = stable_gain_limit(loop)
    assert stable_gain_limit(loop, method="nyquist", rtol=1e-7).g_max == pytest.approx(lim.g_max, rel=1e-5)
    # the pole criterion: the exact poles cross the axis at g_max, at the crossing frequency
    assert closed_loop_poles(loop, 0.99 * lim.g_max).stable
    assert not closed_loop_poles(loop, 1.01 * lim.g_max).stable
    assert encirclements(loop, 1.01 * lim.g_max) == 2
    top = closed_loop_poles(loop, lim.g_max).poles_rad_s[-1]
    assert abs(top.real) < 1e-6 * abs(top)
    assert abs(top.imag) / (2 * math.pi) == pytest.approx(lim.frequency_hz, rel=1e-6)


def test_ideal_rate_feedback_has_no_gain_limit_and_a_delay_gives_one():
    law = IndividualBladeLaw(k_beta_dot=1.0)
    assert stable_gain_limit(blade_loop(law)).g_max == math.inf
    lim = stable_gain_limit(blade_loop(law, DataSystem.pure_delay(TAU_RIG))).g_max
    # at high frequency L ≈ g Cθ Ω e^{−sτ}/s: the integrator's π/(2τ), within the flap's correction
    assert lim == pytest.approx(math.pi / (2 * TAU_RIG) / (COEFFS.C_theta * OMEGA), rel=0.05)


def test_loes_lag_and_rotation_enter_the_loop():
    law = IndividualBladeLaw(k_beta_dot=1.0)
    pure = stable_gain_limit(blade_loop(law, DataSystem.pure_delay(3e-3))).g_max
    loes = stable_gain_limit(blade_loop(law, DataSystem.loes(tau_s=3e-3, T_s=1.5e-3))).g_max
    assert loes < pure
    tpp = TppLaw.diagonal(k_tilt=0.0, k_rate=1.0)
    plant = multiblade_flap_plant(COEFFS, OMEGA)
    g0 = stable_gain_limit(build_loop(plant=plant, law=tpp, data=DataSystem.pure_delay(TAU_RIG))).g_max
    g8 = stable_gain_limit(build_loop(plant=plant, law=tpp,
                                      data=DataSystem.rotated_delay(TAU_RIG, omega_rad_s=OMEGA))).g_max
    assert g0 != pytest.approx(g8, rel=1e-3)
    with pytest.raises(ValueError, match="coupling_deg"):
        blade_loop(law, DataSystem.pure_delay(1e-3, coupling_deg=5.0))


# --------------------------------------------------------------------------- Padé

def test_exact_poles_do_not_depend_on_the_pade_seed_and_pade_poles_converge_to_them():
    loop = blade_loop(IndividualBladeLaw(k_beta_dot=1.0), DataSystem.pure_delay(TAU_RIG), ActuatorSpec())
    g = 15.0
    exact = {n: closed_loop_poles(loop, g, pade_order=n).mode("blade").pole_rad_s for n in (4, 6, 8)}
    assert exact[4] == pytest.approx(exact[8], rel=1e-10)
    assert exact[6] == pytest.approx(exact[8], rel=1e-10)
    chi, _ = loop.characteristic(exact[8], g)
    chi_scale = abs(np.linalg.det(exact[8] * np.eye(loop.A.shape[0]) - loop.A))
    assert abs(chi) < 1e-10 * chi_scale
    errs = [abs(closed_loop_poles(loop, g, method="pade", pade_order=n).mode("blade").pole_rad_s - exact[8])
            for n in (1, 2, 3, 4)]
    assert all(a > b for a, b in zip(errs, errs[1:]))
    assert errs[-1] < 1e-6 * abs(exact[8])


# --------------------------------------------------------------------------- inflow

@pytest.mark.parametrize("c_t", [0.002, 0.0067, 0.012])
@pytest.mark.parametrize("lam0", [0.01, 0.2])
def test_uniform_inflow_settles_to_momentum_theory(c_t, lam0):
    sol = solve_ivp(lambda t, y: uniform_inflow_rate(y, c_t, OMEGA), (0, 5.0), [lam0], rtol=1e-10, atol=1e-13)
    assert sol.y[0, -1] == pytest.approx(math.sqrt(c_t / 2), rel=1e-8)
    assert PittPetersSpec(c_t_trim=c_t).lambda_trim == pytest.approx(math.sqrt(c_t / 2), rel=1e-15)


def test_bemt_hover_inflow_is_the_textbook_closed_form():
    s = PittPetersSpec()
    sa = s.solidity * s.lift_slope_per_rad
    for th in np.radians([2.0, 6.0, 10.0, 14.0]):
        assert hover_inflow_bemt(s, th) == pytest.approx(sa / 16 * (math.sqrt(1 + 64 * th / (3 * sa)) - 1), rel=1e-12)


def test_linear_inflow_model_reproduces_the_closed_form_thrust_inflow_slope_at_trim():
    # quasi-steady limit of the coupled flap–inflow model: dλ0/dθ0 at DC = d/dθ0 of the closed form
    th_bar = math.radians(8.0)
    base = PittPetersSpec()
    lam_bar = hover_inflow_bemt(base, th_bar, COEFFS.eps)
    spec = PittPetersSpec(solidity=base.solidity, lift_slope_per_rad=base.lift_slope_per_rad,
                          c_t_trim=2 * lam_bar ** 2)
    p = multiblade_flap_plant(COEFFS, OMEGA, inflow=spec, collective=True)
    k = p.state_names.index("lambda_0")
    dc = -np.linalg.solve(p.A, p.B)[k, p.input_names.index("theta_0")]
    h = 1e-6
    slope = (hover_inflow_bemt(base, th_bar + h, COEFFS.eps) - hover_inflow_bemt(base, th_bar - h, COEFFS.eps)) / (2 * h)
    assert dc == pytest.approx(slope, rel=1e-7)


def test_with_a_centre_hinge_steady_cyclic_leaves_no_harmonic_inflow():
    # ν = 1 (e = 0) in hover: the disc follows the swashplate, the hub moment and so λ1 vanish
    c0 = FlapCoefficients(0.0, 12.0, 3.69)
    p = multiblade_flap_plant(c0, OMEGA, inflow=PittPetersSpec())
    x = -np.linalg.solve(p.A, p.B @ np.array([0.02, -0.01]))
    lam = x[[p.state_names.index("lambda_1c"), p.state_names.index("lambda_1s")]]
    np.testing.assert_allclose(lam, 0.0, atol=1e-15)
    np.testing.assert_allclose(x[:2], [0.01, 0.02], rtol=1e-12)  # β1c = −θ1s, β1s = θ1c: a 90° lag
    # with the rig's hinge offset there is a moment, and the inflow lags and reduces the tilt
    pr = multiblade_flap_plant(COEFFS, OMEGA, inflow=PittPetersSpec())
    xr = -np.linalg.solve(pr.A, pr.B @ np.array([0.02, 0.0]))
    x_no = -np.linalg.solve(multiblade_flap_plant(COEFFS, OMEGA).A, multiblade_flap_plant(COEFFS, OMEGA).B @ [0.02, 0])
    assert np.hypot(*xr[:2]) < np.hypot(*x_no[:2])
    assert set(pr.mode_labels()) == {"regressing", "advancing", "inflow"}


# --------------------------------------------------------------------------- cost and responses

@pytest.mark.parametrize("data", [DataSystem.ideal(), DataSystem.pure_delay(TAU_RIG)])
def test_quadratic_cost_by_frequency_integral_matches_the_lyapunov_solution(data):
    loop = blade_loop(IndividualBladeLaw(k_beta=0.2, k_beta_dot=1.0), data, ActuatorSpec())
    d = PitchDisturbance(rms_deg=0.5, corner_hz=2.0)
    f = quadratic_cost(loop, 3.0, d, control_weight=0.1)
    ly = quadratic_cost(loop, 3.0, d, control_weight=0.1, method="lyapunov")
    assert f.value == pytest.approx(ly.value, rel=1e-6)
    assert f.output_variance_rad2[0] == pytest.approx(ly.output_variance_rad2[0], rel=1e-6)
    assert f.command_variance_rad2[0] == pytest.approx(ly.command_variance_rad2[0], rel=1e-6)


def test_quadratic_cost_open_loop_is_the_analytic_variance_and_unstable_is_inf():
    # g = 0, ideal actuator: var β = (1/π)∫ |Ω²Cθ/(Ω²ν² − ω² + jωΩD)|² S_d dω, checked by Lyapunov by hand
    from scipy.linalg import solve_continuous_lyapunov

    loop = blade_loop(IndividualBladeLaw(k_beta_dot=1.0), DataSystem.pure_delay(TAU_RIG))
    d = PitchDisturbance()
    wd, s2 = 2 * math.pi * d.corner_hz, math.radians(d.rms_deg) ** 2
    p = blade_flap_plant(COEFFS, OMEGA)
    A = np.block([[p.A, p.B], [np.zeros((1, 2)), -wd * np.ones((1, 1))]])
    Bn = np.array([[0.0], [0.0], [wd]])
    P = solve_continuous_lyapunov(A, -(2 * s2 / wd) * Bn @ Bn.T)
    assert P[2, 2] == pytest.approx(s2, rel=1e-12)  # the disturbance has the stated RMS
    assert quadratic_cost(loop, 0.0, d).value == pytest.approx(P[0, 0], rel=1e-6)
    g_max = stable_gain_limit(loop).g_max
    assert quadratic_cost(loop, 1.05 * g_max).value == math.inf


def test_closed_loop_response_is_the_sensitivity_times_the_plant():
    law = IndividualBladeLaw(k_beta_dot=0.5)
    loop = blade_loop(law, DataSystem.pure_delay(TAU_RIG))
    f = np.array([0.5, 5.0, 12.0])
    s = 2j * math.pi * f
    c = COEFFS
    P = OMEGA ** 2 * c.C_theta / (s ** 2 + OMEGA * c.D * s + OMEGA ** 2 * c.nu_sq)
    g = 4.0
    L = g * np.exp(-s * TAU_RIG) * law.k_beta_dot * s / OMEGA * P
    np.testing.assert_allclose(closed_loop_response(loop, g, f)[:, 0, 0], P / (1 + L), rtol=1e-12)


# --------------------------------------------------------------------------- data as data

def test_specs_refuse_bad_values_and_name_the_field():
    with pytest.raises(ValueError, match="kind"):
        DataSystem(kind="delay")
    with pytest.raises(ValueError, match="T_s"):
        DataSystem(kind="loes", tau_s=1e-3)
    with pytest.raises(ValueError, match="order"):
        ActuatorSpec(order=3)
    with pytest.raises(ValueError, match="K="):
        TppLaw(K=[[1, 0, 0], [0, 1, 0]])
    with pytest.raises(ValueError, match="method"):
        stable_gain_limit(blade_loop(IndividualBladeLaw(k_beta_dot=1.0)), method="bode")
    with pytest.raises(TypeError):
        DataSystem("pure_delay", 1e-3)  # keyword-only
    with pytest.raises(ValueError, match="IndividualBladeLaw"):
        build_loop(plant=multiblade_flap_plant(COEFFS, OMEGA), law=IndividualBladeLaw(k_beta=1.0))


def test_the_law_commands_are_the_matrices():
    law = IndividualBladeLaw(k_beta=0.3, k_beta_dot=0.7, gain=2.0)
    y = np.array([0.01, 0.4 / OMEGA])
    assert law.command(beta=0.01, beta_dot=0.4, omega_rad_s=OMEGA, pilot=0.001) == pytest.approx(
        0.001 - 2.0 * float((law.matrix @ y)[0]), rel=1e-15)
    tpp = TppLaw.from_individual(law)
    u = tpp.command(beta_1c=0.01, beta_1s=-0.02, beta_1c_dot=0.3, beta_1s_dot=0.1, omega_rad_s=OMEGA)
    yy = np.array([0.01, -0.02, 0.3 / OMEGA, 0.1 / OMEGA])
    np.testing.assert_allclose(u, -2.0 * tpp.matrix @ yy, rtol=1e-15)
    assert DataSystem.from_equivalent(SimpleNamespace(kind="loes", tau_s=3e-3, T_s=1e-3, K=1.0)).kind == "loes"


def test_a_lead_crossover_counts_by_the_lag_it_can_take():
    # ideal rate feedback: |L| > 1 between two crossovers around the flap mode, ∠L = ±31° there;
    # the margin is the lag to −1 at either (211° or 149°), and a delay removes ω_c τ of it
    law = IndividualBladeLaw(k_beta_dot=1.0)
    m0 = margins(blade_loop(law), 1.0)
    m1 = margins(blade_loop(law, DataSystem.pure_delay(TAU_RIG)), 1.0)
    assert 90 < m0.phase_margin_deg < 180
    assert m0.delay_margin_s == pytest.approx(math.radians(m0.phase_margin_deg) / (2 * math.pi * m0.gain_crossover_hz))
    lost = m0.phase_margin_deg - m1.phase_margin_deg
    assert lost == pytest.approx(360 * m1.gain_crossover_hz * TAU_RIG, rel=1e-9)
    assert m1.delay_margin_s == pytest.approx(m0.delay_margin_s - TAU_RIG, rel=1e-9)


def test_figures_per_data_system_are_the_analysis_functions_and_json_ready():
    from latency_model.control.linear import compare_data_systems

    law = IndividualBladeLaw(k_beta_dot=1.0)
    figs = compare_data_systems(plant=blade_flap_plant(COEFFS, OMEGA), law=law,
                                data_systems={"ideal": DataSystem.ideal(), "rig": DataSystem.pure_delay(TAU_RIG)})
    assert figs["ideal"].as_dict()["stable_gain_limit"] is None
    rig = figs["rig"]
    loop = blade_loop(law, DataSystem.pure_delay(TAU_RIG))
    assert rig.stable_gain_limit == stable_gain_limit(loop).g_max
    assert rig.damping_at_half_limit == closed_loop_poles(loop, rig.stable_gain_limit / 2).mode("blade").damping_ratio


def test_pade_realization_is_scipy_tf2ss_element_for_element():
    from scipy.signal import tf2ss

    from latency_model.control.linear.data_system import pade_realization
    from latency_model.delay.pade import pade_coefficients

    for tau in (4.52e-3, 0.02):
        for n in range(1, 11):
            A, B, C, D = tf2ss(*pade_coefficients(1.0, n))
            got = pade_realization(tau, n)
            for x, y in zip((A / tau, B / tau, C, D), got):
                assert x.shape == y.shape and np.array_equal(x, y)


@pytest.mark.parametrize("tpp", [False, True])
def test_root_locus_continuation_gives_at_every_gain_distinct_roots_of_the_full_search(tpp):
    from latency_model.control.linear import root_locus
    from latency_model.control.linear.analysis import _roots

    c = FlapCoefficients(1.3, 12.0, 3.69, gravity=False)
    om = 10 * math.pi
    if tpp:
        plant = multiblade_flap_plant(c, om)
        law = TppLaw(K=np.array([[0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]))
        data = DataSystem.pure_delay(4.5e-3, coupling_deg=40.0)
    else:
        plant, law, data = blade_flap_plant(c, om), IndividualBladeLaw(k_beta_dot=1.0), DataSystem.pure_delay(4.5e-3)
    lp = build_loop(plant=plant, law=law, data=data, actuator=ActuatorSpec(order=2, bandwidth_hz=10.0))
    gains = np.linspace(0.0, 6.0, 40)[1:]
    loc = root_locus(lp, gains)
    for g, row in zip(gains, loc.poles_rad_s):
        full = _roots(lp, float(g), "exact", 8)
        # each tracked pole is one of the roots every Padé seed gives, and no two modes share one
        assert all(np.min(np.abs(full - p)) <= 1e-9 * max(abs(p), 1.0) for p in row)
        d = np.abs(row[:, None] - row[None, :]) + np.diag(np.full(row.size, np.inf))
        assert d.min() > 1e-6
