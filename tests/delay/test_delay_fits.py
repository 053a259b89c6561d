"""Delay identification: injected delays recovered, the paper rig's delay, tables, sweeps."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from conftest import SCENARIOS

import latency_model as lm
from latency_model.delay.fit import (
    HeldSignal,
    ShiftHeld,
    fit_frequency_domain,
    fit_time_domain,
    fit_xcorr,
    frequency_response,
    held,
    uniform_grid,
)
from latency_model.delay.pade import delay_transfer_function, pade_table
from latency_model.physics.inputs import Chirp

DELAYS = [10e-6, 250e-6, 1e-3, 4.5e-3, 12e-3, 20e-3]
RATES = [320.0, 1000.0, 2000.0]
BANDS = [(0.2, 10.0), (1.0, 15.0)]


def record(fs, band, tau, noise=0.0, seed=0, T=12.0):
    chirp = Chirp(1.0, band[0], band[1], T)
    t = np.arange(0.05, T, 1.0 / fs)
    y = chirp.value(t - tau)
    if noise:
        y = y + noise * np.random.default_rng(seed).standard_normal(t.size)
    return chirp.value, t, y


@pytest.mark.parametrize("band", BANDS, ids=["0.2-10Hz", "1-15Hz"])
@pytest.mark.parametrize("fs", RATES, ids=lambda f: f"{f:g}Hz")
@pytest.mark.parametrize("tau", DELAYS, ids=lambda v: f"{v * 1e6:g}us")
def test_injected_delay_is_recovered_within_half_a_microsecond(tau, fs, band):
    x_fn, t, y = record(fs, band, tau)
    td = fit_time_domain(x_fn, t, y, 0.03)
    xc = fit_xcorr(x_fn, t, y, 0.03)
    fd, _ = fit_frequency_domain(x_fn, t, y, band)
    for fit in (td, xc, fd):
        assert abs(fit.tau_s - tau) < 0.5e-6, (fit.method, fit.tau_s, tau)
        assert fit.gain == pytest.approx(1.0, abs=1e-3)


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("fs,band,noise", [(320.0, (0.2, 10.0), 0.05), (1000.0, (1.0, 15.0), 0.2),
                                           (2000.0, (0.2, 10.0), 0.1)])
def test_injected_delay_with_noise_lands_within_three_sigma(fs, band, noise, seed):
    tau = DELAYS[seed % len(DELAYS)]
    x_fn, t, y = record(fs, band, tau, noise, seed)
    fd, _ = fit_frequency_domain(x_fn, t, y, band)
    td = fit_time_domain(x_fn, t, y, 0.03)
    xc = fit_xcorr(x_fn, t, y, 0.03)
    assert abs(fd.tau_s - tau) <= 3 * fd.sigma_s
    assert abs(td.tau_s - tau) <= 3 * td.sigma_s
    assert abs(xc.tau_s - tau) <= 3 * td.sigma_s  # the correlation peak has the LS fit's spread


def test_sample_and_hold_adds_half_a_sample():
    fs, tau = 320.0, 1e-3
    chirp = Chirp(1.0, 0.2, 10.0, 12.0)
    tk = np.arange(0.0, 12.0, 1 / fs)
    t_g = uniform_grid(0.5, 11.9, 1 / fs / 8)
    y = held(tk + tau, chirp.value(tk), t_g)
    fd, _ = fit_frequency_domain(chirp.value, t_g, y, (0.2, 10.0))
    assert fd.tau_s == pytest.approx(tau + 0.5 / fs, rel=0.01)


@pytest.fixture(scope="module")
def paper():
    return lm.run(SCENARIOS / "paper_2011.toml")


def test_paper_rig_delay(paper):
    s = paper.summary
    ed = s["equivalent_delay_s"]
    taus = [ed["time_domain"], ed["frequency_domain"], ed["xcorr"]]
    # With the 12-bit, skewed sensors the methods weight the reconstruction's phase error
    # differently; the decomposition accounts for it, method by method. How far apart they
    # land depends on where the samples fall on the 12-bit steps, not on the physics: on the
    # paper's 449-tick grid 3.3 % (frequency domain 150 us below the others), at 299 and
    # 301 rpm 1.6 % and 0.7 %, with a timer that divides the rev evenly 2.0 %, with a 16-bit
    # A/D 0.5 % on either grid. So the bound is the fits' own stated uncertainty: the methods
    # agree within 2 sigma of the frequency-domain fit (sigma ~ 115-140 us here).
    assert max(taus) - min(taus) < 2 * ed["sigma"]
    assert (max(taus) - min(taus)) / np.mean(taus) < 0.05
    dec = s["decomposition_s"]
    for m, d in dec["by_method"].items():
        assert abs(d["residual_s"]) < 0.01 * d["fitted_s"], m
    parts = ("adc_sample_age_s", "transport_s", "compute_s", "hold_s", "observer_s", "sensor_s")
    assert dec["sum_s"] == pytest.approx(sum(dec[k] for k in parts))
    lat = s["latency_s"]["mean"]
    T = s["frame_period_s"]
    for tau in taus:
        assert lat < tau < lat + T
    for k in ("time_domain", "frequency_domain", "xcorr", "sigma"):
        assert k in ed
    for k in ("band_hz", "cost_pure_delay", "cost_loes", "relative_rms_error"):
        assert k in s["delay_fit"]
    assert s["delay_fit"]["cost_loes"] <= s["delay_fit"]["cost_pure_delay"] + 1e-9
    assert s["delay_fit"]["relative_rms_error"]["pure_delay"] < 0.1


def test_pitch_to_tpp_matches_the_analytic_response(paper):
    p = paper.summary["plant_responses"]["pitch_to_tpp"]
    assert p["n_points"] > 50
    assert p["max_mag_error_db"] <= 1.0 and p["max_phase_error_deg"] <= 5.0
    acc = paper.summary["plant_responses"]["flap_to_accel"]
    assert acc["analytic_zero_hz"] == pytest.approx(5.0 * math.sqrt(7.75 / 6.45))


def test_control_designer_outputs(paper):
    s = paper.summary
    tau = s["recommended"]["tau_s"]
    assert s["phase_loss_deg"]["1/rev"] == pytest.approx(360 * 5.0 * tau)
    pade = s["pade"]
    n = pade["lowest_order_within_1deg_to_2rev"]
    assert n == 1 and pade["orders"][1]["max_phase_error_deg"] <= 1.0  # 4.5 ms is short against 2/rev
    tf = delay_transfer_function(tau, 3)
    w = 2 * math.pi * 5.0
    assert math.degrees(np.angle(tf(1j * w))) == pytest.approx(-math.degrees(w * tau), abs=0.01)


def test_pade_orders_rank_by_error():
    t = pade_table(20e-3, 10.0)
    errs = [t["orders"][n]["max_phase_error_deg"] for n in (1, 2, 3)]
    assert errs[0] > errs[1] > errs[2]
    assert t["lowest_order_within_1deg_to_2rev"] == next(n for n, e in zip((1, 2, 3), errs) if e <= 1.0)


CHIRP4 = '{kind = "chirp", amplitude = 2.0, f0_hz = 0.5, f1_hz = 10.0, duration_s = 4.0}'


def test_table_cli_writes_every_format(tmp_path):
    out = tmp_path / "tab"
    p = subprocess.run([sys.executable, "-m", "latency_model", "table", str(SCENARIOS / "paper_2011.toml"),
                        "--vary", "uart.baud=230400,256000", "--duration", "4", "--set",
                        f"inputs.lateral_cyclic={CHIRP4}", "--workers", "2", "--out", str(out)],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    rows = json.loads((out / "delay_table.json").read_text())
    assert [r["uart.baud"] for r in rows] == [230400, 256000]
    assert rows[0]["overruns"] > 0 and rows[1]["overruns"] == 0
    for r in rows:
        assert r["tau_frequency_domain_s"] > r["latency_mean_s"]
    from scipy.io import loadmat
    m = loadmat(out / "delay_table.mat")
    assert "tau_frequency_domain_s" in m["delay_table"].dtype.names
    assert (out / "delay_table.md").read_text().startswith("| uart.baud |")
    assert (out / "delay_table.csv").read_text().splitlines()[0].startswith("uart.baud,")
    # The recommended model of every row, both forms, ready to paste.
    exported = json.loads((out / "equivalent_model.json").read_text())
    # 230.4 kbaud overruns: offered no model (tests/studies/test_table.py checks the rules)
    assert set(exported["models"]) == {"uart_baud_256000_continuous", "uart_baud_256000_discrete"}
    assert exported["models"]["uart_baud_256000_continuous"]["tau_s"] == rows[1]["recommended_tau_s"]
    assert (out / "equivalent_model.m").exists() and (out / "equivalent_model.py").exists()
    bad = subprocess.run([sys.executable, "-m", "latency_model", "table", str(SCENARIOS / "paper_2011.toml"),
                          "--vary", "uart.baud=-1", "--out", str(out)], capture_output=True, text=True)
    assert bad.returncode == 2 and "uart.baud = -1" in bad.stderr and "Traceback" not in bad.stderr


@pytest.mark.slow
def test_sweep_on_a_real_dask_cluster_matches_the_local_pool():
    from distributed import LocalCluster

    from latency_model.scenario import read_mapping
    from latency_model.studies.sweep import sweep

    base = read_mapping(SCENARIOS / "paper_2011.toml")
    base["duration_s"] = 3.0
    base["inputs"]["lateral_cyclic"].update({"f0_hz": 0.5, "duration_s": 3.0})
    vary = {"clock.samples_per_rev": [32, 64]}
    local = sweep(base, vary, workers=2)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        remote = sweep(base, vary, scheduler=cluster.scheduler_address)
    assert local.equals(remote)
    assert list(local["clock.samples_per_rev"]) == [32, 64]


def _ar1(rng, n, rho):
    """Unit-variance AR(1) noise with lag-one correlation ``rho``."""
    e = rng.standard_normal(n) * math.sqrt(1 - rho * rho)
    out = np.empty(n)
    out[0] = rng.standard_normal()
    for k in range(1, n):
        out[k] = rho * out[k - 1] + e[k]
    return out


def test_score_variance_of_white_and_of_ar1_noise_is_the_closed_form():
    """White: σ² Σ g². AR(1) with ρ and a slowly varying g: σ² Σ g² (1 + ρ)/(1 − ρ) to within the
    weight's own change over a correlation time, less the lag window's taper (a few %); both
    from one record each."""
    from latency_model.delay.fit import score_variance

    rng = np.random.default_rng(3)
    n = 100000
    g = np.sin(np.linspace(0.0, 6.0, n)) ** 2  # slow against the noise's correlation
    white = rng.standard_normal(n)
    assert score_variance(g, white, 50) / (np.var(white) * np.sum(g * g)) == pytest.approx(1.0, abs=0.05)
    rho = 0.9
    r = _ar1(rng, n, rho)
    expect = np.sum(g * g) * (1 + rho) / (1 - rho)  # unit variance
    assert score_variance(g, r, 200) / (np.var(r) * expect) == pytest.approx(1.0, abs=0.1)


def test_time_domain_sigma_from_the_residual_autocovariance_matches_the_scatter():
    """An injected delay in correlated noise whose weight sits at the record's ends (a chirp
    whose rate is largest there): over 60 records the scatter of τ is the RMS 1σ within 20 %,
    and the 1σ varies from record to record less than half as much as the batch means'."""
    from latency_model.delay.fit import fit_time_domain_linearized

    fs, T, tau = 320.0, 8.0, 4.5e-3
    t = np.arange(0.0, T, 1.0 / fs)
    def x_fn(u):  # large at the ends, as the flap's rate is
        e = 1.0 + 4.0 * ((u - T / 2) / (T / 2)) ** 4
        return e * np.sin(2 * math.pi * (3.0 * u + 0.1 * u * u))

    taus, sigmas, batch = [], [], []
    for seed in range(60):
        rng = np.random.default_rng(seed)
        y = x_fn(t - tau) + 0.05 * _ar1(rng, t.size, 0.9)
        d = 1e-7
        xs, xd = x_fn(t - tau), (x_fn(t - tau + d) - x_fn(t - tau - d)) / (2 * d)
        fit = fit_time_domain_linearized(y, xs, xd, tau, block_points=t.size // 16, max_lag_points=200)
        taus.append(fit.tau_s)
        sigmas.append(fit.sigma_s)
        batch.append(fit.extra["sigma_batch_s"])
        assert fit.extra["sigma_hac_s"] == fit.sigma_s and "sigma_batch_s" in fit.extra
    sig = float(np.sqrt(np.mean(np.square(sigmas))))
    assert np.std(taus, ddof=1) / sig == pytest.approx(1.0, abs=0.2)
    assert np.std(sigmas) / np.mean(sigmas) < 0.5 * np.std(batch) / np.mean(batch)


def test_shift_held_keeps_shifts_that_are_the_numbers_evaluated_afresh():
    """The shifts a ShiftHeld keeps (τ = 0, the last other τ, a part's slice of them) are bit for bit the
    estimate evaluated again at the same instants, and read-only."""
    rng = np.random.default_rng(7)
    t_avail = np.cumsum(rng.uniform(2.9e-3, 3.3e-3, 3000))
    est = HeldSignal(t_avail, np.sin(2 * np.pi * 3.0 * t_avail) + 1e-3 * rng.standard_normal(t_avail.size))
    t = uniform_grid(t_avail[10], t_avail[-10] - 0.02, 3.125e-3 / 4.618)
    x = np.sin(2 * np.pi * 3.0 * t)
    al = ShiftHeld(est, t, x, x, 3.125e-3)
    fresh = {tau: est.box(t + tau, 3.125e-3) for tau in (0.0, 4.6e-3, 4.47e-3)}
    for tau in (0.0, 4.6e-3, 4.6e-3, 4.47e-3, 0.0):
        y = al.pair(tau)[1]
        assert np.array_equal(y, fresh[tau]) and not y.flags.writeable
    assert al.shifted(4.47e-3) is al.shifted(4.47e-3) and al.shifted(0.0) is al.shifted(0.0)
    assert sorted(al._shifted) == [0.0, 4.47e-3]  # τ = 0 and the last other τ only
    half = t.size // 2
    for sl in (slice(0, half), slice(half, None)):
        part = al.part(sl)
        for tau in (0.0, 4.47e-3, 4.5e-3):  # two of them from the whole's, one its own
            assert np.array_equal(part.pair(tau)[1], est.box(t[sl] + tau, 3.125e-3))
    with pytest.raises(ValueError, match="read-only"):
        al.shifted(0.0)[0] = 1.0


def test_the_frequency_response_kept_for_the_same_input_is_the_same_numbers():
    """``same_x``: the input's centred copy and transforms kept between calls with the same ``x`` array give
    the numbers computed afresh, bit for bit, and a new ``x`` is not mistaken for the kept one."""
    rng = np.random.default_rng(3)
    x = rng.normal(size=3000)
    x2 = rng.normal(size=3000)
    kept = {}
    for xi, y in ((x, rng.normal(size=3000)), (x, rng.normal(size=3000)), (x2, rng.normal(size=3000))):
        a = frequency_response(xi, y, 200.0, same_x=kept)
        b = frequency_response(xi, y, 200.0)
        for name in ("f_hz", "H", "coherence", "n_averages", "gxx"):
            assert np.array_equal(getattr(a, name), getattr(b, name), equal_nan=True), name
    assert kept["x"] is x2
