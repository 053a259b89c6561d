"""The delay a control designer takes away: unbiased, explained, recommended, exported.

Known answers: a pure sample-and-hold of the flap model's truth has the exact equivalent
delay age + T/2, whatever the grid; with ideal sensors the fitted delay is the timeline's
terms plus T/2 plus the observer's own phase delay, as each method weights it.
"""

import importlib.util
import json
import math
import re
import subprocess
import sys

import numpy as np
import pytest
from conftest import PAPER

import latency_model as lm
from latency_model.delay import decompose as dc
from latency_model.delay.analysis import fit_held
from latency_model.delay.fit import HeldSignal, normalized_xcorr
from latency_model.delay.pade import pade_coefficients
from latency_model.runner import Model
from latency_model.scenario import resolve

CHIRP12 = {"kind": "chirp", "amplitude": 2.0, "f0_hz": 0.3, "f1_hz": 10.0, "duration_s": 12.0}
AGE_S = 1.3e-3


@pytest.fixture(scope="module")
def sample_and_hold():
    """Every (rpm, samples/rev, grid phase, method): (error, reported 1σ) [s]."""
    out = {}
    for rpm in (300.0, 200.0):
        scn = resolve(PAPER, {"inputs.lateral_cyclic": CHIRP12, "rotor.rpm_profile": [[0.0, rpm]]}, 12.0)
        model = Model(scn)  # only its flap model is used: the truth

        def truth(t):
            b, bd, _ = model.flap.state(t, 0)
            return b, bd

        for spr in (32, 64, 128):
            T = 60.0 / (rpm * spr)
            tk = np.arange(0.05, 12.0, T)
            est = HeldSignal(tk + AGE_S, truth(tk)[0])
            for j in range(8):  # grid phases: the window starts j T/8 later
                hf = fit_held(est, truth, sample_period_s=T, window_s=(1.0 + j * T / 8, 11.9),
                              band_hz=(0.0, min(0.4 / T, 20.0)), tau_max_s=6 * T + 0.01)
                for m, f in hf.fits.items():
                    out[(rpm, spr, j, m)] = (f.tau_s - (AGE_S + T / 2), hf.sigma_s[m]["total"])
    return out


def test_sample_and_hold_of_the_truth_recovers_age_plus_half_a_sample(sample_and_hold):
    worst = max(sample_and_hold.items(), key=lambda kv: abs(kv[1][0]))
    assert len(sample_and_hold) == 2 * 3 * 8 * 3
    assert abs(worst[1][0]) < 2e-6, worst


def test_sample_and_hold_sigma_covers_the_error(sample_and_hold):
    covered = [abs(e) <= s for e, s in sample_and_hold.values()]
    assert np.mean(covered) >= 0.95


def test_grid_locked_to_the_samples_would_be_biased():
    """The reason for the incommensurate grid: the old grid (T/8 from a sample instant)
    sees a quantised hold; ours does not (the same held signal, the same truth)."""
    from latency_model.delay.fit import ShiftTruth, fit_time_domain_aligned, uniform_grid

    T = 1 / 320
    tk = np.arange(0.0, 12.0, T)
    from latency_model.physics.inputs import Chirp

    x_fn = Chirp(1.0, 0.3, 10.0, 12.0).value
    est = HeldSignal(tk + AGE_S, x_fn(tk))
    errs = []
    for j in range(8):
        t = uniform_grid(1.0 + tk[0] + AGE_S + j * T / 64, 11.0, T / 8)  # locked to the samples
        fit = fit_time_domain_aligned(ShiftTruth(x_fn, t, est.at(t)), 0.0, 0.01)
        errs.append(fit.tau_s - (AGE_S + T / 2))
    assert max(abs(e) for e in errs) > 50e-6  # the bias the issue reports (up to T/16)


@pytest.fixture(scope="module")
def ideal_rig():
    out = {}
    for spr in (32, 64, 128):
        r = lm.run(PAPER, overrides={"sensors.ideal_adc": True, "adc.sampling": "simultaneous",
                                     "clock.samples_per_rev": spr})
        # The hold of the estimate's own update intervals, sum(D^2) / (2 sum(D)): the hub's
        # integer division gives N - 1 equal intervals and a longer last one per rev (and at
        # 128/rev every other trigger overruns), so it is a little more than half the median.
        d = np.diff(r.frames.loc[~r.frames["skipped"], "trigger_s"].to_numpy())
        out[spr] = {**r.summary, "hold_of_the_update_intervals_s": float(np.sum(d * d) / (2 * np.sum(d)))}
    return out


@pytest.mark.parametrize("spr", [32, 64, 128])
def test_ideal_sensors_methods_agree_and_the_decomposition_adds_up(ideal_rig, spr):
    s = ideal_rig[spr]
    ed = s["equivalent_delay_s"]
    taus = [ed["time_domain"], ed["frequency_domain"], ed["xcorr"]]
    assert (max(taus) - min(taus)) / np.mean(taus) < 0.005
    dec = s["decomposition_s"]
    for m, d in dec["by_method"].items():
        assert abs(d["sum_s"] - d["fitted_s"]) < 0.01 * d["fitted_s"], (m, d)
        # Ideal sensors leave little between the samples and the observer's analytic response
        # (what is left: the host's measured rotor speed and interval in the filter).
        assert abs(d["sensor_s"]) < 0.005 * d["fitted_s"], (m, d)
    assert dec["hold_s"] == pytest.approx(s["hold_of_the_update_intervals_s"], rel=1e-3)
    assert dec["hold_s"] == pytest.approx(s["sample_period_s"] / 2, rel=4e-3)  # every other trigger at 128
    # The observer term grows with the sample period, as its discrete filter says.
    assert dec["observer_s"] > 0


def test_observer_term_grows_at_lower_sample_rates(ideal_rig):
    obs = [ideal_rig[spr]["decomposition_s"]["observer_s"] for spr in (128, 64, 32)]
    assert obs[0] < obs[1] < obs[2]
    assert 150e-6 < obs[2] < 300e-6  # 200-240 us at 32 samples/rev (the measurement)


def test_recommended_model_is_pinned_and_names_its_simulation(ideal_rig):
    r = ideal_rig[64]["recommended"]
    for k in ("kind", "tau_s", "sigma_s", "band_hz", "reason"):
        assert k in r
    assert r["kind"] in ("pure_delay", "loes")
    assert r["reason"] and "\n" not in r["reason"]
    sim = r["for_simulation"]
    hold = ideal_rig[64]["decomposition_s"]["hold_s"]
    assert sim["continuous"]["tau_s"] == r["tau_s"]
    assert sim["discrete"]["tau_s"] == pytest.approx(r["tau_s"] - hold)
    assert r["band_hz"][0] < 5.0 < 10.0 < r["band_hz"][1]


def test_observer_response_matches_a_simulated_filter():
    """The decomposition's observer transfer function against the filter run in time."""
    from latency_model.physics.observer import filter_matrices

    class Obs:
        k1, k2, method = 1.0, 1.0, "tustin"

    om, dt, f = 10 * math.pi, 1 / 320, 7.0
    P, G = (np.array(a) for a in filter_matrices(om, om, om, dt, "tustin"))
    k = np.arange(4000)
    w = 2 * math.pi * f
    beta = np.sin(w * k * dt)
    u = np.vstack([om ** 2 * beta, -w * w * beta]).T
    y = np.zeros(2)
    out = []
    for i in range(1, k.size):
        y = P @ y + G @ (u[i] + u[i - 1])
        out.append(y[0] / om ** 2)
    out = np.array(out[-1000:])
    t = k[-1000:] * dt
    # amplitude and phase of the steady-state response by least squares
    A = np.vstack([np.sin(w * t), np.cos(w * t)]).T
    (a, b), *_ = np.linalg.lstsq(A, out, rcond=None)
    h = dc.observer_response(Obs, om, dt, f)[0]
    # |h| sin(wt + phi) = Re(h) sin(wt) + Im(h) cos(wt)
    assert abs(complex(a, b) - h) < 1e-6


def test_fft_cross_correlation_equals_the_lag_by_lag_one():
    rng = np.random.default_rng(3)
    x = np.cumsum(rng.standard_normal(3000))
    y = np.roll(x, 11) + 0.05 * rng.standard_normal(3000) + 2.0
    ks, r = normalized_xcorr(x, y, 30, -4)
    for k, rv in zip(ks, r):
        a, b = (y[k:], x[:x.size - k]) if k >= 0 else (y[:k], x[-k:])
        assert rv == pytest.approx(np.corrcoef(a, b)[0, 1], abs=1e-12)


@pytest.mark.parametrize("order", [1, 2, 3])
def test_closed_form_pade_equals_python_control(order):
    import control

    num, den = pade_coefficients(4.6e-3, order)
    cn, cd = control.pade(4.6e-3, order)
    assert np.allclose(num, cn, rtol=1e-12) and np.allclose(den, cd, rtol=1e-12)


@pytest.fixture(scope="module")
def records():
    return {d: lm.run(PAPER, duration_s=d).summary for d in (10.0, 30.0)}


def test_loes_is_repeatable_or_flagged(records):
    a, b = records[10.0]["loes"], records[30.0]["loes"]
    for k in ("K", "tau_s", "T_s"):
        agree = abs(a[k] - b[k]) <= max(a["sigma"][k], b["sigma"][k])
        assert agree or (not a["identifiable"] and not b["identifiable"]), (k, a, b)
    for lo in (a, b):
        assert set(lo["cramer_rao"]) == {"K", "tau_s", "T_s"}
        assert set(lo["insensitivity"]) == {"K", "tau_s", "T_s"}
        if not lo["identifiable"]:
            assert "not identifiable" in lo["note"]


def test_short_runs_fit_the_whole_sweep(records):
    """--duration 10 shortens the 30 s chirp to the run instead of fitting part of it."""
    s = records[10.0]
    assert s["scenario"]["inputs"]["lateral_cyclic"]["duration_s"] == 10.0
    assert s["delay_fit"]["band_hz"][1] > 10.0


def test_a_chirp_longer_than_the_run_is_refused_when_asked():
    p = subprocess.run([sys.executable, "-m", "latency_model", "run", str(PAPER), "--duration", "5",
                        "--set", "inputs.fit_chirps_to_duration=false"], capture_output=True, text=True)
    assert p.returncode == 2
    assert "inputs.lateral_cyclic" in p.stderr and "Traceback" not in p.stderr


def test_exports_load_and_agree(tmp_path):
    r = lm.run(PAPER, duration_s=10.0)
    r.write(tmp_path, plots=False)
    spec = importlib.util.spec_from_file_location("equivalent_model", tmp_path / "equivalent_model.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    rec = r.delay.recommended
    f = np.linspace(0.1, 2 * r.delay.rev_hz, 200)
    s = 2j * math.pi * f
    exact = rec.K * np.exp(-s * rec.tau_s) / ((rec.T_s or 0.0) * s + 1.0)
    tf = mod.model("continuous", pade_order=3)
    err = np.degrees(np.angle(tf(s) / exact))
    assert np.max(np.abs(err)) < 0.1
    data = json.loads((tmp_path / "equivalent_model.json").read_text())
    assert data["recommended"] == "continuous"
    text = (tmp_path / "equivalent_model.m").read_text()
    m_tau = float(re.search(r"^continuous_tau_s = ([^;]+);", text, re.M).group(1))
    assert m_tau == data["models"]["continuous"]["tau_s"] == rec.tau_s
    disc = float(re.search(r"^discrete_tau_s = ([^;]+);", text, re.M).group(1))
    assert disc == data["models"]["discrete"]["tau_s"] == pytest.approx(rec.tau_s - rec.hold_s)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["recommended"]["tau_s"] == rec.tau_s


def test_printout_leads_with_the_recommended_model():
    p = subprocess.run([sys.executable, "-m", "latency_model", "run", str(PAPER), "--duration", "6"],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    out = p.stdout
    i = out.index("EQUIVALENT MODEL for your simulation")
    assert i < out.index("cross-check") < out.index("delay table")
    assert "hold included" in out and "hold excluded" in out


@pytest.mark.parametrize("method", ["tustin", "zoh"])
def test_the_observer_on_the_truth_is_its_filter_stepped_update_by_update(method):
    """:func:`observer_on_truth` (the filter's steady steps after the first) gives the numbers of
    the filter's ``step`` at every instant, bit for bit, also where two instants coincide (a
    zero interval restarts the step's input)."""
    from latency_model.physics.complementary import ComplementaryFilter

    class Obs:
        k1, k2 = 1.0, 1.3

    Obs.method = method
    rng = np.random.default_rng(7)
    t = np.cumsum(rng.uniform(1e-4, 5e-3, 2000))
    om, beta, bdd = 31.4, rng.normal(size=t.size), rng.normal(size=t.size)
    for times in (t, np.concatenate([t[:5], t[4:5], t[6:]])):
        f = ComplementaryFilter(k1_per_rev=Obs.k1, k2_per_rev=Obs.k2, discretization=method)
        dt = np.diff(times, prepend=times[0])
        ref = [f.step(x, y, om, h)[0] for x, y, h in zip((om ** 2 * beta).tolist(), bdd.tolist(), dt.tolist())]
        assert dc.observer_on_truth(Obs, om, times, beta, bdd).tolist() == ref
