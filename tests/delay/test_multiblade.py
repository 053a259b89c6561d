"""The fixed-frame view of a rotating-frame delay: a delay plus a coupling of Ωτ."""

import math
from pathlib import Path

import numpy as np
import pytest

import latency_model as lm
from latency_model.delay.fit import HeldSignal, incommensurate_step, uniform_grid
from latency_model.delay.multiblade import fit_tpp_equivalent, mbc

OMEGA = 2 * math.pi * 5.0  # 300 rpm [rad/s]
SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"


def tpp(t):
    """A slowly varying tip-path plane: a chirp-like wobble, z = β1c + jβ1s [rad]."""
    a = 0.02 * np.sin(2 * math.pi * (0.3 * t + 0.04 * t * t)) + 0.01j * np.cos(2 * math.pi * 0.7 * t)
    da = (0.02 * np.cos(2 * math.pi * (0.3 * t + 0.04 * t * t)) * 2 * math.pi * (0.3 + 0.08 * t)
          - 0.01j * np.sin(2 * math.pi * 0.7 * t) * 2 * math.pi * 0.7)
    return a, da


def blades(t, nb):
    """Every blade's β from the tip-path plane and a coning, at azimuths Ωt + 2π(i−1)/N."""
    z, _ = tpp(t)
    psi = OMEGA * t[:, None] + 2 * math.pi * np.arange(nb) / nb
    return 0.05 + z.real[:, None] * np.cos(psi) + z.imag[:, None] * np.sin(psi), psi


@pytest.mark.parametrize("nb", [3, 4, 5])
def test_mbc_recovers_the_tip_path_plane(nb):
    t = np.linspace(0, 2, 500)
    beta, psi = blades(t, nb)
    c = mbc(beta, psi[:, 0])
    z, _ = tpp(t)
    assert np.allclose(c["beta0"], 0.05) and np.allclose(c["beta1c"], z.real) and np.allclose(c["beta1s"], z.imag)
    assert ("betad" in c) == (nb % 2 == 0)


@pytest.mark.parametrize("tau", [1e-3, 4.5e-3])
@pytest.mark.parametrize("nb", [3, 4])
def test_delay_at_the_instant_of_use_couples_by_omega_tau(nb, tau):
    """Each blade's estimate: its truth sampled at t_k, available (and held) from t_k + τ.
    Its equivalent delay is τ + T/2 (the hold); transformed with the azimuth at the
    instant of use, the tip-path plane also turns by Ω(τ + T/2); transformed with the
    azimuth of each sample instant (compensated), it does not."""
    T = 1 / 320
    tk = np.arange(0.0, 20.0, T)
    beta_k, psi_k = blades(tk, nb)
    t = uniform_grid(1.0, 19.0, incommensurate_step(T, 8))
    held = np.stack([HeldSignal(tk + tau, beta_k[:, i]).box(t, T) for i in range(nb)], axis=1)
    c = mbc(held, OMEGA * t)  # azimuth at the instant of use
    fit = fit_tpp_equivalent(t, c["beta1c"] + 1j * c["beta1s"], tpp, tau + T / 2)
    assert fit.tau_s == pytest.approx(tau + T / 2, abs=2e-6)
    assert fit.coupling_deg == pytest.approx(math.degrees(OMEGA * (tau + T / 2)), abs=0.05)
    # Compensated: the transform at each sample's azimuth, then held.
    ck = mbc(beta_k, psi_k[:, 0])
    zc = HeldSignal(tk + tau, ck["beta1c"]).box(t, T) + 1j * HeldSignal(tk + tau, ck["beta1s"]).box(t, T)
    fit2 = fit_tpp_equivalent(t, zc, tpp, tau + T / 2)
    assert fit2.tau_s == pytest.approx(tau + T / 2, abs=2e-6)
    assert abs(fit2.coupling_deg) < 0.05


def test_a_fit_whose_delay_leaves_the_record_gives_no_equivalent():
    """An estimate that is no delayed tip-path plane (noise) can drive the Gauss-Newton delay far
    off; where that leaves the delays the truth is known at over the grid, there is no equivalent
    (None), not a query of the truth outside its record. Within wide bounds the same fit runs on."""
    t = uniform_grid(1.0, 3.0, 1e-3)
    z = np.random.default_rng(3).standard_normal(t.size) * (1 + 1j) * 0.02
    asked = []

    def truth(tq):
        asked.append((tq.min(), tq.max()))
        return tpp(tq)
    free = fit_tpp_equivalent(t, z, truth, 4e-3, iterations=20)
    lo, hi = -1e-3, 0.02
    assert not lo <= free.tau_s <= hi  # the delay runs off
    asked.clear()
    assert fit_tpp_equivalent(t, z, truth, 4e-3, iterations=20, tau_bounds_s=(lo, hi)) is None
    assert all(a >= t[0] - hi and b <= t[-1] - lo for a, b in asked)


def test_a_four_blade_run_whose_tip_path_plane_fit_diverges_has_no_equivalent_and_says_why():
    """An overrunning four-blade rig whose estimate carries no tip-path plane: the summary has
    no multiblade equivalent and a note, instead of an error past the flap model's end."""
    over = {"uart.baud": 256000, "observer.gains": "critical", "sensors.ideal_adc": True, "sensors.noise_g": 0.05,
            "observer.hold_frames": 5, "seed": 79}
    mb = lm.run(SCENARIOS / "four_blades_tpp.toml", overrides=over, duration_s=3.7).summary.multiblade
    assert mb["equivalent"] is None and "left the record" in mb["note"]
