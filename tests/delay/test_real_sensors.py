"""The recommended delay with the default 12-bit, skewed sensors, against an independent fit.

The referee is ``tests/delay/independent_delay.py`` (continuous-time least squares of the held estimate against
the truth, with an offset term, written without reference to ``delay/``), fitted to the same held estimate
over the report's own window. The configurations here are not the paper rig's and not those of
``scripts/delay_real_sensors.py``: nothing in the analysis was tuned on them.
"""

import math

import numpy as np
import pytest
from conftest import PAPER
from independent_delay import fit_pure_delay_reference

import latency_model as lm
from latency_model.delay import decompose as dc
from latency_model.delay.report import physical_sense
from latency_model.results.text import format_summary

IDEAL = {"sensors.ideal_adc": True, "adc.sampling": "simultaneous"}
#: (samples/rev, rpm, blades, baud): held out.
HELD_OUT = [(36, 265.0, 2, 460800), (88, 335.0, 3, 921600), (60, 295.0, 4, 460800)]


def _overrides(spr, rpm, blades, baud):
    return {"clock.samples_per_rev": spr, "rotor.rpm": rpm, "rotor.blades": blades, "uart.baud": baud}


def _referee(result, window_s):
    m, tr = result.model, result.trace_table
    blade = m.scenario.observer.blade - 1
    ok = ~np.isnan(tr["beta_hat_rad"])

    def truth(t):
        return m.flap.state(np.asarray(t, dtype=float), blade, accel=False)[0]

    return fit_pure_delay_reference(tr["estimate_s"][ok], tr["beta_hat_rad"][ok], truth, window_s=tuple(window_s),
                                    tau_max_s=0.03)[0]


@pytest.fixture(scope="module")
def held_out():
    out = []
    for cfg in HELD_OUT:
        r = lm.run(PAPER, overrides=_overrides(*cfg), duration_s=8.0)
        assert r.summary["overruns"] == 0, cfg
        out.append((cfg, r.delay, _referee(r, r.delay.window_s)))
    return out


@pytest.mark.slow
def test_recommended_tau_is_within_tolerance_of_the_independent_fit(held_out):
    for cfg, d, ref in held_out:
        rec = d.recommended
        err = rec.tau_s - ref
        assert rec.method == "time_domain", cfg
        assert abs(err) <= max(0.01 * ref, 50e-6), (cfg, rec.tau_s, ref)
        # The 1σ covers the error against the referee.
        assert abs(err) <= rec.sigma_s, (cfg, err, rec.sigma_s)


@pytest.mark.slow
def test_every_fit_starts_after_the_observer_has_settled(held_out):
    for cfg, d, _ in held_out:
        spr, rpm = cfg[0], cfg[1]
        omega = 2 * math.pi * rpm / 60
        settle = dc.settle_time_s(d_obs(), omega, d.sample_period_s)
        # The window starts at the first update + the settling time + a sample period (first
        # update at most a sample period and the latency after t = 0).
        assert d.window_s[0] >= settle + d.sample_period_s, (cfg, d.window_s, settle)
        assert d.window_s[0] <= settle + 3 * d.sample_period_s + 0.01, (cfg, d.window_s, settle)


def d_obs():
    """The default observer's gains and discretisation (the paper's K1 = K2 = Ω, Tustin)."""
    class Obs:
        k1, k2, method = 1.0, 1.0, "tustin"
    return Obs


@pytest.mark.parametrize("over", [{}, {"clock.samples_per_rev": 96, "rotor.rpm": 330.0, "uart.baud": 921600},
                                  {"clock.samples_per_rev": 48, "rotor.rpm": 320.0, "uart.baud": 460800},
                                  {"clock.samples_per_rev": 40, "rotor.rpm": 270.0},
                                  {"clock.samples_per_rev": 32}])
def test_ideal_sensors_leave_no_sensor_term(over):
    s = lm.run(PAPER, overrides={**IDEAL, **over}, duration_s=8.0).summary
    dec = s["decomposition_s"]
    assert dec["method"] == s["recommended"]["method"] == "time_domain"
    assert abs(dec["sensor_s"]) < 3e-6, dec
    assert abs(dec["by_method"]["time_domain"]["sensor_s"]) < 3e-6, dec


def test_settling_time_of_the_paper_gains():
    """K1 = K2 = Ω: s² + Ωs + Ω², envelope e^{−Ωt/2}; down by 1e-4 after 2 ln(1e4)/Ω."""
    om = 10 * math.pi
    for dt in (1 / 1280, 1 / 320, 1 / 160):
        t = dc.settle_time_s(d_obs(), om, dt)
        assert t == pytest.approx(2 * math.log(1e4) / om, rel=0.01), dt
    assert dc.settle_time_s(d_obs(), om, 1 / 320, decay=1e-2) == pytest.approx(2 * math.log(1e2) / om, rel=0.01)


def _no_model(summary):
    assert summary["recommended"] is None
    assert summary["equivalent_delay_s"] is None
    err = summary["delay_fit"]["error"]
    assert err.startswith("not identifiable: no excitation in "), err
    assert "needs an input that sweeps that band" in err and "chirp" in err
    text = format_summary(summary.as_dict() if hasattr(summary, "as_dict") else summary)
    assert "EQUIVALENT MODEL" not in text and "delay table" not in text
    assert "delay           not identifiable: no excitation in " in text
    return err


def test_no_inputs_no_model(tmp_path):
    p = tmp_path / "minimal.toml"
    p.write_text('name = "minimal"\nduration_s = 8.0\n')
    err = _no_model(lm.run(p).summary)
    assert "RMS there is" in err


def test_a_constant_input_is_a_tone_not_a_sweep(tmp_path):
    """A constant lateral cyclic flaps the blade at 1/rev: power at one frequency, not over the band."""
    p = tmp_path / "const.toml"
    p.write_text('name = "const"\nduration_s = 8.0\n[inputs]\nlateral_cyclic = { kind = "constant", value = 2.0 }\n')
    err = _no_model(lm.run(p).summary)
    assert "a tone rather than a sweep" in err


def test_a_model_outside_physical_sense_is_refused():
    assert physical_sense(K=1.0, tau_s=4.6e-3, latency_min_s=2.95e-3, hold_s=1.56e-3) is None
    why = physical_sense(K=24.85, tau_s=4.6e-3, latency_min_s=2.95e-3, hold_s=1.56e-3)
    assert why.startswith("K = 24.85 is not within")
    why = physical_sense(K=1.0, tau_s=1.0e-3, latency_min_s=2.95e-3, hold_s=1.56e-3)
    assert "below the shortest measured latency" in why
    assert physical_sense(K=0.4, tau_s=1.0e-3, latency_min_s=2.95e-3, hold_s=1.56e-3).count(",") == 1


#: One count of the default 12-bit, ±3 g normal axis [g]: a sub-LSB offset on every channel keeps
#: the signals and changes which 12-bit steps they meet.
LSB_G = 6.0 / 4096


@pytest.mark.slow
def test_the_sigma_is_the_scatter_over_the_12_bit_steps():
    """A held-out configuration run with 6 sub-LSB channel offsets: τ scatters by about the 1σ
    (ratio 0.5-2: what 6 draws can tell), around the ideal-sensor τ (within 3 standard errors:
    the steps are zero-mean), each τ within tolerance of the referee; τ less the record's sensor
    term does not scatter (within 1 %)."""
    spr, rpm, bl, baud = HELD_OUT[2]
    over = _overrides(spr, rpm, bl, baud)
    ideal = lm.run(PAPER, overrides={**over, **IDEAL}, duration_s=8.0).delay.recommended.tau_s
    taus, sigmas, bare = [], [], []
    for k in range(6):
        r = lm.run(PAPER, overrides={**over, "sensors.bias_g": k / 6 * LSB_G}, duration_s=8.0)
        rec = r.delay.recommended
        ref = _referee(r, r.delay.window_s)
        assert abs(rec.tau_s - ref) <= max(0.01 * ref, 50e-6), (k, rec.tau_s, ref)
        taus.append(rec.tau_s)
        sigmas.append(rec.sigma_s)
        bare.append(rec.tau_s - rec.breakdown_s["sensor_s"])
    sd, rms_sigma = np.std(taus, ddof=1), math.sqrt(np.mean(np.square(sigmas)))
    assert 0.5 <= sd / rms_sigma <= 2.0, (sd, rms_sigma)
    assert abs(np.mean(taus) - ideal) <= 3 * sd / math.sqrt(len(taus)), (np.mean(taus), ideal, sd)
    assert (max(bare) - min(bare)) / np.mean(bare) < 0.01, bare


@pytest.mark.slow
def test_the_paper_rig_on_8_16_and_30_s_records():
    """With ideal sensors the three records agree within 0.1 %: the truth does not depend on the
    record's length (a chirp is fitted to its record). With the default sensors each recommended τ
    is within max(1 %, 50 µs) of the referee and the records differ by no more than 3 combined 1σ
    (each record meets other 12-bit steps), and τ less the sensor term agrees within 0.5 %."""
    ideal, rows = [], []
    for dur in (8.0, 16.0, 30.0):
        ideal.append(lm.run(PAPER, overrides=IDEAL, duration_s=dur).delay.recommended.tau_s)
        r = lm.run(PAPER, duration_s=dur)
        rec = r.delay.recommended
        ref = _referee(r, r.delay.window_s)
        assert abs(rec.tau_s - ref) <= max(0.01 * ref, 50e-6), (dur, rec.tau_s, ref)
        assert rec.method == "time_domain" and "A/D steps" in rec.reason
        rows.append((rec.tau_s, rec.sigma_s, rec.tau_s - rec.breakdown_s["sensor_s"]))
    assert (max(ideal) - min(ideal)) / np.mean(ideal) < 1e-3, ideal
    for i in range(3):
        for j in range(i):
            (a, sa, _), (b, sb, _) = rows[i], rows[j]
            assert abs(a - b) <= 3 * math.hypot(sa, sb), rows
    bare = [x[2] for x in rows]
    assert (max(bare) - min(bare)) / np.mean(bare) < 5e-3, bare
