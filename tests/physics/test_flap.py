"""The flap model against its own equation: sign check, free response, order, paths."""

import math

import numpy as np
import pytest

from latency_model.dsp import first_order_recursion
from latency_model.physics.flap import FlapCoefficients, FlapModel, forcing
from latency_model.physics.inputs import Chirp, Constant, RotorInputs, Sine, Toggle, Zero
from latency_model.rotor_speed import RotorSpeed

OMEGA = 300 * 2 * math.pi / 60


def inputs(**kw):
    z = Zero()
    return RotorInputs(kw.get("th0", z), kw.get("th1c", z), kw.get("th1s", z), kw.get("p", z), kw.get("q", z),
                       kw.get("az", z))


def test_coefficients_closed_forms():
    c = FlapCoefficients(1.3, 12.0, 3.69)
    eps = 1.3 / 12
    assert c.nu0_sq == pytest.approx(1 + 3 * eps / (2 * (1 - eps)))
    assert c.D == pytest.approx(3.69 / 8 * (1 - eps) ** 3 * (1 + eps / 3))
    # C_theta from the integral it came from: (1-e)^4 + (8/3) e (1-e)^3 + 2 e^2 (1-e)^2
    u = 1 - eps
    assert c.C_theta == pytest.approx(3.69 / 8 * (u ** 4 + 8 / 3 * eps * u ** 3 + 2 * eps ** 2 * u ** 2))
    c0 = FlapCoefficients(0.0, 12.0, 3.69)
    assert (c0.nu0_sq, c0.D, c0.C_theta) == (1.0, 3.69 / 8, 3.69 / 8)


def test_hover_sign_check_constant_pitch_rate():
    """ε = 0, steady hover, constant q: β1c = 16 q / (γ Ω) and β1s = q / Ω."""
    gamma, q = 3.69, math.radians(10.0)
    c = FlapCoefficients(0.0, 12.0, gamma, gravity=False)
    m = FlapModel(c, inputs=inputs(q=Constant(q)), rotor_speed=RotorSpeed([(0, 300.0)]), n_blades=3, step_s=2.5e-4,
                  t_end_s=6.0)
    t = np.linspace(5.0, 5.2, 101)  # long after the transient (time constant ~0.1 s)
    b0, b1c, b1s = m.multiblade(t)
    assert np.allclose(b1c, 16 * q / (gamma * OMEGA), rtol=1e-6)
    assert np.allclose(b1s, q / OMEGA, rtol=1e-6)
    assert np.allclose(b0, 0.0, atol=1e-9)


def test_free_response_has_the_frequency_and_damping_of_its_equation():
    c = FlapCoefficients(1.3, 12.0, 3.69, gravity=False)
    m = FlapModel(c, inputs=inputs(), rotor_speed=RotorSpeed([(0, 300.0)]), n_blades=1, step_s=1e-4, t_end_s=1.0,
                  initial_state=([0.05], [0.0]))
    t = np.linspace(0, 0.9, 9001)
    beta = m.state(t, 0)[0]
    wn = OMEGA * math.sqrt(c.nu_sq)
    zeta = c.D * OMEGA / (2 * wn)
    wd = wn * math.sqrt(1 - zeta ** 2)
    exact = 0.05 * np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta ** 2) * np.sin(wd * t))
    assert np.max(np.abs(beta - exact)) < 1e-9
    assert c.damping_ratio() == pytest.approx(zeta)
    assert c.natural_frequency_per_rev() == pytest.approx(wn / OMEGA)


def test_halving_the_step_shrinks_the_error_by_the_fourth_order():
    c = FlapCoefficients(1.3, 12.0, 3.69)
    inp = inputs(th0=Constant(0.1), th1c=Chirp(math.radians(2), 0.5, 10.0, 2.0))
    rs = RotorSpeed([(0, 300.0)])
    t = np.linspace(0.3, 1.9, 997)  # between steps too
    ref = FlapModel(c, inputs=inp, rotor_speed=rs, n_blades=3, step_s=1e-4 / 8, t_end_s=2.0).all_blades(t)[0]
    errs = [np.max(np.abs(FlapModel(c, inputs=inp, rotor_speed=rs, n_blades=3, step_s=h, t_end_s=2.0).all_blades(t)[0]
                          - ref)) for h in (1e-3, 5e-4)]
    assert 12 < errs[0] / errs[1] < 20  # 2^4 = 16


def test_lti_recurrence_and_explicit_loop_are_the_same_rk4():
    c = FlapCoefficients(1.3, 12.0, 3.69)
    inp = inputs(th1c=Sine(0.02, 3.0), q=Toggle(math.radians(30), 0.25, 0.02))
    rs = RotorSpeed([(0, 300.0)])
    a = FlapModel(c, inputs=inp, rotor_speed=rs, n_blades=3, step_s=5e-4, t_end_s=1.0)
    a.ensure(0.99)
    b = FlapModel(c, inputs=inp, rotor_speed=rs, n_blades=3, step_s=5e-4, t_end_s=1.0)
    b._integrate_loop(0, a.k_done, np.full(2 * a.k_done + 1, OMEGA),
                      forcing(c, inp, OMEGA, OMEGA * (np.arange(2 * a.k_done + 1) * 2.5e-4)[:, None] + b.offsets,
                              (np.arange(2 * a.k_done + 1) * 2.5e-4)[:, None]))
    assert a.steps_lti > 0 and b.steps_loop > 0
    assert np.max(np.abs(a.beta[: a.k_done + 1] - b.beta[: a.k_done + 1])) < 1e-12


def test_varying_speed_uses_the_loop_and_stays_consistent():
    c = FlapCoefficients(1.3, 12.0, 3.69)
    rs = RotorSpeed([(0, 300.0), (1.0, 330.0)])
    m = FlapModel(c, inputs=inputs(th0=Constant(0.1)), rotor_speed=rs, n_blades=3, step_s=5e-4, t_end_s=1.5)
    beta, _, _ = m.state([1.45], 0)
    assert m.steps_loop > 0
    # Quasi-steady coning at the final speed: F / (Ω² ν²).
    om = 330 * 2 * math.pi / 60
    f = forcing(c, m.inputs, om, 0.0, 0.0)
    assert beta[0] == pytest.approx(f / (om ** 2 * c.nu_sq), rel=1e-2)


def test_state_between_steps_matches_the_equation():
    c = FlapCoefficients(1.3, 12.0, 3.69)
    m = FlapModel(c, inputs=inputs(th1c=Sine(0.03, 5.0)), rotor_speed=RotorSpeed([(0, 300.0)]), n_blades=3,
                  step_s=5e-4, t_end_s=1.0)
    t = np.linspace(0.2, 0.21, 101)
    b, bd, bdd = m.state(t, 1)
    # Numerical derivatives of the interpolant agree with the returned rate and acceleration.
    dt = t[1] - t[0]
    assert np.max(np.abs(np.gradient(b, dt)[2:-2] - bd[2:-2])) < 1e-4 * np.max(np.abs(bd))
    assert np.max(np.abs(np.gradient(bd, dt)[2:-2] - bdd[2:-2])) < 2e-3 * np.max(np.abs(bdd))


@pytest.mark.parametrize("h, lookahead", [(2.5e-4, 64), (1e-3, 64), (2.5e-4, 5000)])
@pytest.mark.parametrize("rpm", [[(0, 300.0)], [(0, 280.0), (0.8, 280.0), (1.6, 330.0)]])
def test_windowed_history_matches_the_full_one(monkeypatch, rpm, h, lookahead):
    """history="window" (open-loop runs): a window of the latest steps and an archive of
    every ARCHIVE_STEPS-th. Queried forward in time (as during a run) it gives the full
    history's numbers (to rounding: the window is where those queries land). Afterwards,
    anywhere in the run (as the analysis asks, mostly before the window), β's error
    against a step 8 times finer is the full history's own (the integrator's) plus at most
    1e-9 of its amplitude, β̇'s and β̈'s plus at most 1e-7 of their range. The constant
    speed takes the LTI recursion, the rpm ramp the RK4 loop; the chirp reaches 25 Hz
    (5 times the paper's 1/rev) at the paper rig's step, 250 µs, and at 1 ms (archived every
    2nd step: the spacing stays 2 ms); a lookahead longer than the window is clamped to a
    quarter of it, so the step just asked for is still in the window. A step too coarse
    for an archive keeps the full history."""
    import latency_model.physics.flap as fm

    monkeypatch.setattr(fm, "WINDOW_STEPS", 512)
    c = FlapCoefficients(1.3, 12.0, 3.69)
    inp = inputs(th0=Constant(0.1), th1c=Chirp(0.03, 0.5, 25.0, 3.0), q=Sine(math.radians(20), 3.0))
    rs = RotorSpeed(rpm)
    full = FlapModel(c, inputs=inp, rotor_speed=rs, n_blades=3, step_s=h, t_end_s=3.0, lookahead_steps=lookahead)
    win = FlapModel(c, inputs=inp, rotor_speed=rs, n_blades=3, step_s=h, t_end_s=3.0, lookahead_steps=lookahead,
                    history="window")
    assert win.beta.shape[0] == 512 < full.beta.shape[0]
    for t0 in np.arange(0.0, 2.95, 0.01):
        t = t0 + np.array([0.0, 0.0013, 0.0042])
        for a, b in zip(full.state(t, 1), win.state(t, 1)):
            np.testing.assert_allclose(b, a, rtol=1e-11, atol=1e-14)  # to rounding
        assert win.pitch_attitude(t0) == pytest.approx(full.pitch_attitude(t0), abs=1e-15)
    assert win._base > 0 and win._arc_n > 100  # the window moved on and archived
    t = np.random.default_rng(5).uniform(0.0, 2.95, 3000)
    assert ((t / h).astype(int) < win._base).mean() > 0.8
    ref = FlapModel(c, inputs=inp, rotor_speed=rs, n_blades=3, step_s=h / 8, t_end_s=3.0, lookahead_steps=lookahead)
    for blade in (0, 2):
        r, f, w = ref.state(t, blade), full.state(t, blade), win.state(t, blade)
        err_w, err_f = np.max(np.abs(w[0] - r[0])), np.max(np.abs(f[0] - r[0]))
        assert err_w <= 3.0 * err_f + 1e-9 * np.max(np.abs(r[0]))
        for i in (1, 2):  # beta_dot, beta_ddot: also against the finer step
            err_wi, err_fi = np.max(np.abs(w[i] - r[i])), np.max(np.abs(f[i] - r[i]))
            assert err_wi <= 3.0 * err_fi + 1e-7 * np.max(np.abs(r[i]))
    ts = np.sort(t)
    np.testing.assert_allclose(win.pitch_attitudes(ts), full.pitch_attitudes(ts), rtol=0, atol=1e-14)
    with pytest.raises(ValueError, match="windowed"):
        win.beta_ddot
    coarse = FlapModel(c, inputs=inp, rotor_speed=rs, n_blades=3, step_s=2.5e-3, t_end_s=30.0, lookahead_steps=64,
                       history="window")
    assert coarse.history == "full"  # stride 0
    # the closed loop keeps every step
    closed = FlapModel(c, inputs=inp, rotor_speed=rs, n_blades=3, step_s=h, t_end_s=3.0, lookahead_steps=64,
                       history="window", coupled=_NoPitch())
    assert closed.history == "full"


class _NoPitch:
    """A coupled law with no state and no pitch (the bypass interface, for the history switch)."""

    blade = 0
    x0 = np.zeros(1)

    def deriv(self, t, x, beta, beta_dot):
        return np.zeros(1), 0.0

    def theta(self, x):
        return 0.0


def test_history_must_be_known():
    c = FlapCoefficients(1.3, 12.0, 3.69)
    with pytest.raises(ValueError, match="history = 'ring'"):
        FlapModel(c, inputs=inputs(), rotor_speed=RotorSpeed([(0, 300.0)]), n_blades=1, step_s=1e-4, t_end_s=1.0,
                  history="ring")


def test_identification_at_the_steps_refuses_a_moved_window():
    """loop.identify reads beta by step index: refused once the window has moved on."""
    from latency_model.control.des.identify import free_decay

    c = FlapCoefficients(1.3, 12.0, 3.69)
    rs = RotorSpeed([(0, 300.0)])
    short = FlapModel(c, inputs=inputs(th0=Constant(0.1)), rotor_speed=rs, n_blades=1, step_s=2.5e-4, t_end_s=2.0,
                      lookahead_steps=64, history="window")
    short.ensure(1.9)
    assert short.keeps_every_step  # 8000 steps: the window holds them all
    free_decay(short, 0, 0.5, 1.9, order=2)
    import latency_model.physics.flap as fm

    long_run = FlapModel(c, inputs=inputs(th0=Constant(0.1)), rotor_speed=rs, n_blades=1, step_s=2.5e-4, t_end_s=40.0,
                         lookahead_steps=64, history="window")
    assert not long_run.keeps_every_step and fm.WINDOW_STEPS < long_run.n_steps
    with pytest.raises(ValueError, match="history='full'"):
        free_decay(long_run, 0, 0.5, 1.9, order=2)


def test_short_blocks_recursion_is_first_order_recursions_to_the_bit(monkeypatch):
    """Blocks of 2..64 steps take FlapModel._recursion (a kept Toeplitz matrix): the same numbers as
    latency_model.dsp.first_order_recursion, on random inputs and through a whole integration in short blocks."""
    rng = np.random.default_rng(11)
    c = FlapCoefficients(1.3, 12.0, 3.69)
    kw = dict(inputs=inputs(th0=Constant(0.1), th1c=Chirp(0.03, 0.2, 10.0, 3.0)), rotor_speed=RotorSpeed([(0, 300.0)]),
              n_blades=3, step_s=2.5e-4, t_end_s=0.5, lookahead_steps=5)
    m = FlapModel(c, **kw)
    lam = np.exp(complex(-0.003, 0.4))
    for n in (2, 3, 17, 64):
        u = rng.standard_normal((n, 3)) + 1j * rng.standard_normal((n, 3))
        z0 = rng.standard_normal(3) + 1j * rng.standard_normal(3)
        for _ in range(2):  # computed, then from the kept matrix
            got = m._recursion(OMEGA, 0, lam, u, z0)
            assert np.array_equal(got.view(float), first_order_recursion(lam, u, z0).view(float))
    for t in np.arange(1, 400) * 1.1e-3:  # blocks of a few steps
        m.ensure(float(t))
    monkeypatch.setattr(FlapModel, "_recursion", lambda self, om, j, lam, u, z0: first_order_recursion(lam, u, z0))
    ref = FlapModel(c, **kw)
    for t in np.arange(1, 400) * 1.1e-3:
        ref.ensure(float(t))
    assert m.k_done == ref.k_done and m.steps_lti == ref.steps_lti > 1000
    assert np.array_equal(m.beta, ref.beta) and np.array_equal(m.beta_dot, ref.beta_dot)
