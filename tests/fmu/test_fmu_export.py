"""The exported FMUs, loaded by two independent importers: fmpy (its model-description validation, ``FMU2Slave``
and ``simulate_fmu``) and a C harness (``harness.c``: dlopen and the fmi2 C API, compiled here with gcc).

* equivalent kind against python-control's forced response of ``K/(Ts + 1)`` delayed exactly by τ (step and
  chirp, communication steps shorter and longer than τ): 1e-6 of the amplitude (it is 1e-14);
* sampled kind against the discrete-event model's own held estimate, given the model's truth at communication
  points that include the sample instants, with ideal sensors: 1e-9 rad relative to the amplitude;
* what a plain 1 kHz communication step costs the sampled kind (input interpolation).
"""

from __future__ import annotations

import math
import zipfile

import numpy as np
import pytest
from fmu_drive import compile_harness, compiler, read_description, run_fmpy, run_harness, truth_inputs

from latency_model.cli import main as cli_main
from latency_model.delay.export import EquivalentModel
from latency_model.delay.fit import HeldSignal
from latency_model.delay.multiblade import mbc
from latency_model.fmu import writer
from latency_model.fmu.spec import equivalent_from_model, sampled_spec
from latency_model.fmu.writer import write_fmu
from latency_model.results.run import run

fmpy = pytest.importorskip("fmpy")
pytestmark = pytest.mark.skipif(compiler() is None, reason="no C compiler")

PAPER = "scenarios/paper_2011.toml"
FOUR = "scenarios/four_blades_tpp.toml"
#: Ideal sensors: exact sampled values, all channels held at one instant (the FMU samples each blade once).
IDEAL = {"sensors.ideal_adc": True, "adc.sampling": "simultaneous"}
PURE = EquivalentModel(kind="pure_delay", tau_s=4.4e-3, sigma_s=None, K=0.99, rev_hz=5.0)
LOES = EquivalentModel(kind="loes", tau_s=3.1e-3, T_s=2.0e-3, sigma_s=None, K=0.98, rev_hz=5.0)


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    return tmp_path_factory.mktemp("fmu")


@pytest.fixture(scope="module")
def harness(work):
    return compile_harness(work)


@pytest.fixture(scope="module")
def equivalent_fmus(work):
    return {eq.kind: write_fmu(equivalent_from_model(eq, name=f"test_{eq.kind}"), work) for eq in (PURE, LOES)}


@pytest.fixture(scope="module")
def paper_ideal():
    """A short ideal-sensor run of the paper rig, and its sampled FMU."""
    return run(PAPER, overrides=IDEAL, duration_s=1.2)


@pytest.fixture(scope="module")
def paper_sampled(paper_ideal, work):
    spec = sampled_spec(paper_ideal)
    return spec, write_fmu(spec, work)


def reference(eq: EquivalentModel, t, u, d: float = 1e-4) -> np.ndarray:
    """python-control's forced response of K/(Ts + 1) to the linearly interpolated input, on a uniform grid of
    ``d`` that holds the communication points and their shift by τ, delayed by τ (python-control has no delay:
    the shift is exact on that grid), read at ``t``; the input is taken as its first value before the start."""
    import control

    n = int(round((t[-1] - t[0]) / d))
    grid = t[0] + d * np.arange(n + 1)
    sys_r = control.tf([eq.K], [1.0]) if eq.T_s is None else control.tf([eq.K], [eq.T_s, 1.0])
    y = np.asarray(control.forced_response(sys_r, T=grid, U=np.interp(grid, t, u), X0=0).outputs).ravel()
    shift = int(round(eq.tau_s / d))
    assert abs(shift * d - eq.tau_s) < 1e-15  # the test's grid, not the FMU's
    return np.interp(t, grid, np.concatenate([np.full(shift, y[0]), y[: len(y) - shift]]))


def _signal(kind: str, t):
    if kind == "step":
        return (t >= 0.1).astype(float)
    return 0.02 * np.sin(2 * np.pi * (0.2 * t + 0.5 * 9.8 * t * t))  # chirp 0.2 -> 10 Hz over 1 s


def _eq_inputs(t, u):
    return {"beta_1": u, "beta_dot_1": np.gradient(u, t), "psi": 10 * math.pi * t,
            "omega": np.full_like(t, 10 * math.pi)}


# ------------------------------------------------------------------------------------------- model description
def test_fmpy_validates_both_kinds(equivalent_fmus, paper_sampled):
    from fmpy.validation import validate_fmu

    for f in (*equivalent_fmus.values(), paper_sampled[1]):
        assert validate_fmu(str(f.path)) == []


def test_variables_names_causality_units_and_starts(equivalent_fmus, paper_sampled):
    from fmpy import read_model_description

    md = read_model_description(str(equivalent_fmus["pure_delay"].path))
    v = {x.name: x for x in md.modelVariables}
    assert (v["beta_1"].causality, v["beta_1"].unit, v["beta_1"].start) == ("input", "rad", "0.0")
    assert (v["beta_dot_1"].unit, v["omega"].unit, v["psi"].unit) == ("rad/s", "rad/s", "rad")
    assert (v["beta_hat_1"].causality, v["beta_hat_1"].initial, v["beta_hat_1"].start) == ("output", "calculated",
                                                                                          None)
    assert v["status"].type == "Integer" and v["status"].variability == "discrete"
    assert (v["tau_s"].causality, v["tau_s"].variability, v["tau_s"].unit) == ("parameter", "fixed", "s")
    assert float(v["tau_s"].start) == PURE.tau_s and float(v["T_s"].start) == 0.0
    md = read_model_description(str(paper_sampled[1].path))
    v = {x.name: x for x in md.modelVariables}
    assert v["beta_ddot_1"].unit == "rad/s2" and v["beta_ddot_1"].causality == "input"
    assert float(v["timer_hz"].start) == paper_sampled[0].by_name("timer_hz").start > 0
    assert md.coSimulation.canHandleVariableCommunicationStepSize and md.coSimulation.canInterpolateInputs
    # the second importer's own reading of the XML agrees on the value references
    _, guid, var = read_description(paper_sampled[1].path)
    assert guid == md.guid and var["beta_hat_1"] == ("Real", v["beta_hat_1"].valueReference)


def test_archive_holds_sources_binary_and_resources(paper_sampled):
    names = zipfile.ZipFile(paper_sampled[1].path).namelist()
    mid = paper_sampled[1].model_identifier
    for n in ("modelDescription.xml", f"binaries/linux64/{mid}.so", "sources/latency_fmu.c", "sources/config.h",
              "sources/fmi2Functions.h", "resources/parameters.json", "resources/pattern.csv"):
        assert n in names


def test_same_spec_same_bytes(paper_sampled, tmp_path):
    a = write_fmu(paper_sampled[0], tmp_path / "a").path.read_bytes()
    b = write_fmu(paper_sampled[0], tmp_path / "b").path.read_bytes()
    assert a == b


def test_no_compiler_gives_a_sources_only_fmu(monkeypatch, tmp_path):
    from fmpy.validation import validate_fmu

    monkeypatch.setattr(writer, "find_compiler", lambda: None)
    f = write_fmu(equivalent_from_model(PURE, name="nocc"), tmp_path)
    assert not f.built and "no C compiler" in f.build_message
    assert not any(n.startswith("binaries/") for n in f.listing) and "sources/latency_fmu.c" in f.listing
    assert validate_fmu(str(f.path)) == []


# ------------------------------------------------------------------------------------------------ equivalent
@pytest.mark.parametrize("kind", ["pure_delay", "loes"])
@pytest.mark.parametrize("signal", ["step", "chirp"])
@pytest.mark.parametrize("h", [1e-3, 7.3e-3])
def test_equivalent_matches_python_control(harness, equivalent_fmus, work, kind, signal, h):
    """Steps shorter (1 ms) and longer (7.3 ms) than τ: the delay line interpolates the input history, it is not
    a whole number of steps. A master that sets the inputs at t before reading the outputs there gets the exact
    value for any step; one that reads after the step (fmpy's order) gets it for steps shorter than τ."""
    eq = PURE if kind == "pure_delay" else LOES
    f = equivalent_fmus[kind]
    t = np.round(np.arange(0.0, 1.0, h), 12)
    u = _signal(signal, t)
    ref = reference(eq, t, u)
    modes = (0, 1) if h < eq.tau_s else (1,)
    for mode in modes:
        out, _ = run_harness(harness, f.path, work, t=t, inputs=_eq_inputs(t, u), outputs=["beta_hat_1"], mode=mode)
        assert np.max(np.abs(out["beta_hat_1"] - ref)) <= 1e-6 * np.max(np.abs(u))
        assert np.all(out["status"] == 1)
    fp = run_fmpy(f.path, t=t, inputs=_eq_inputs(t, u), outputs=["beta_hat_1"], mode=modes[0])
    assert np.max(np.abs(fp["beta_hat_1"] - ref)) <= 1e-6 * np.max(np.abs(u))


def test_a_step_longer_than_tau_read_after_the_step_holds_the_last_input(harness, equivalent_fmus, work):
    """Without the next inputs (and no input derivatives), the delayed input past the newest point is that
    point's value: y(t_k+1) = K u(t_k) when h > τ."""
    t = np.round(np.arange(0.0, 0.5, 7.3e-3), 12)
    u = _signal("chirp", t)
    out, _ = run_harness(harness, equivalent_fmus["pure_delay"].path, work, t=t, inputs=_eq_inputs(t, u),
                         outputs=["beta_hat_1"], mode=0)
    assert np.allclose(out["beta_hat_1"][1:], PURE.K * u[:-1], rtol=0, atol=1e-15)


def test_simulate_fmu_gives_the_harness_answer(harness, equivalent_fmus, work):
    t = np.round(np.arange(0.0, 0.5, 1e-3), 12)
    u = _signal("chirp", t)
    ins = _eq_inputs(t, u)
    sig = np.array(list(zip(t, *(ins[k] for k in ins))), dtype=[("time", float)] + [(k, float) for k in ins])
    res = fmpy.simulate_fmu(str(equivalent_fmus["loes"].path), start_time=0.0, stop_time=float(t[-1]),
                            output_interval=1e-3, input=sig, output=["beta_hat_1", "status"], validate=True)
    out, _ = run_harness(harness, equivalent_fmus["loes"].path, work, t=t, inputs=ins, outputs=["beta_hat_1"])
    n = min(len(res), len(t))
    assert np.allclose(res["time"][:n], t[:n], atol=1e-12)
    assert np.max(np.abs(res["beta_hat_1"][:n] - out["beta_hat_1"][:n])) < 1e-12
    assert np.max(np.abs(res["beta_hat_1"][:n] - reference(LOES, t, u)[:n])) <= 1e-6 * np.max(np.abs(u))


def test_tip_path_plane_is_the_fixed_frame_model(harness, work):
    """Every blade instrumented: β1c + jβ1s out = K_tpp e^{jθ} (β1c + jβ1s)(t − τ_tpp), β0 = K β0(t − τ),
    for blade inputs made from a known tip-path plane."""
    tpp = {"tau_s": 4.3e-3, "gain": 0.997, "coupling_deg": 7.6}
    spec = equivalent_from_model(PURE, name="test_four", blades=(1, 2, 3, 4), n_rotor_blades=4, tpp=tpp)
    f = write_fmu(spec, work)
    t = np.round(np.arange(0.0, 0.6, 1e-3), 12)
    om = 10 * math.pi
    psi = om * t
    b0, b1c, b1s = 0.05 + 0.01 * t, 0.02 * np.cos(3 * t), -0.01 + 0.005 * t
    ins = {}
    for i in range(4):
        p = psi + 2 * math.pi * i / 4
        beta = b0 + b1c * np.cos(p) + b1s * np.sin(p)
        ins[f"beta_{i + 1}"], ins[f"beta_dot_{i + 1}"] = beta, np.gradient(beta, t)
    ins["psi"], ins["omega"] = psi, np.full_like(t, om)
    out, _ = run_harness(harness, f.path, work, t=t, inputs=ins, outputs=["beta0_hat", "beta1c_hat", "beta1s_hat",
                                                                         "betad_hat"], mode=1)
    tq = t - tpp["tau_s"]
    zc, zs = np.interp(tq, t, b1c), np.interp(tq, t, b1s)
    th, g = math.radians(tpp["coupling_deg"]), tpp["gain"]
    late = t > 0.01
    assert np.max(np.abs(out["beta1c_hat"] - g * (math.cos(th) * zc - math.sin(th) * zs))[late]) < 1e-12
    assert np.max(np.abs(out["beta1s_hat"] - g * (math.sin(th) * zc + math.cos(th) * zs))[late]) < 1e-12
    assert np.max(np.abs(out["beta0_hat"] - PURE.K * np.interp(t - PURE.tau_s, t, b0))[late]) < 1e-12
    assert np.max(np.abs(out["betad_hat"])) < 1e-12


# -------------------------------------------------------------------------------------------------- sampled
def _sample_points(result, spec, t_end, step=1e-3):
    trig = np.asarray(result.frame_table["trigger_s"])
    trig = trig[trig < t_end]
    grid = np.round(np.arange(0.0, t_end, step), 12)
    return np.unique(np.concatenate([grid, trig, trig + spec.sample_offset_s.max(axis=0)[0]]))


def _held_error(result, spec, t, out) -> float:
    """Largest |FMU − discrete-event held estimate| over the blades, relative to each blade's amplitude."""
    worst = 0.0
    for b in spec.blades:
        rec = result.model.observers[b].rec
        ref = HeldSignal(np.asarray(rec["estimate_s"]), np.asarray(rec["beta_hat_rad"])).at(t)
        amp = np.max(np.abs(result.model.flap.state(t, b - 1, accel=False)[0]))
        ok = np.isfinite(ref)
        assert ok.sum() > 0.9 * len(t)
        worst = max(worst, float(np.max(np.abs(out[f"beta_hat_{b}"][ok] - ref[ok]))) / amp)
    return worst


def test_sampled_equals_the_discrete_event_estimate(harness, paper_ideal, paper_sampled, work):
    spec, f = paper_sampled
    t = _sample_points(paper_ideal, spec, 1.2)
    ins = truth_inputs(paper_ideal.model, t, accel=True)
    out, _ = run_harness(harness, f.path, work, t=t, inputs=ins, outputs=["beta_hat_1", "beta_dot_hat_1"])
    assert _held_error(paper_ideal, spec, t, out) < 1e-9
    assert out["status"][-1] == 1
    fp = run_fmpy(f.path, t=t, inputs=ins, outputs=["beta_hat_1", "beta_dot_hat_1"])
    assert _held_error(paper_ideal, spec, t, fp) < 1e-9
    assert np.max(np.abs(fp["beta_dot_hat_1"] - out["beta_dot_hat_1"])) == 0.0


def test_sampled_follows_a_changing_rotor_speed(harness, tmp_path):
    """300 -> 270 -> 290 rpm, the pulse at 40 deg: the hub clock re-divides each measured rev period, an edge
    before the last sample of a rev restarts it, and a trigger while the hub is still busy is skipped (some here,
    as the rotor speeds up); the host measures the new speed from the 1/rev toggle. Still the discrete-event
    estimate to 1e-9."""
    profile = [[0.0, 300.0], [0.4, 300.0], [0.9, 270.0], [1.6, 290.0]]
    res = run(PAPER, overrides={**IDEAL, "rotor.rpm_profile": profile, "rotor.pulse_azimuth_deg": 40.0},
              duration_s=1.6)
    assert np.asarray(res.frame_table["skipped"]).sum() >= 2
    spec = sampled_spec(res)
    f = write_fmu(spec, tmp_path)  # its own directory: the same model identifier as the module's FMU
    t = _sample_points(res, spec, 1.6)
    out, _ = run_harness(harness, f.path, tmp_path, t=t, inputs=truth_inputs(res.model, t, accel=True),
                         outputs=["beta_hat_1"])
    assert _held_error(res, spec, t, out) < 1e-9


def test_sampled_at_1_khz_costs_only_the_input_interpolation(harness, paper_ideal, paper_sampled, work):
    """A plain 1 kHz step (no communication point at the sample instants): the inputs at each sample are
    interpolated. Linear: within 1e-4 of the amplitude of the discrete-event estimate (3e-5 measured); cubic
    Hermite (the default): five times closer at least (2e-6 measured)."""
    spec, f = paper_sampled
    assert spec.by_name("interpolation").start == 1
    t = np.round(np.arange(0.0, 1.2, 1e-3), 12)
    ins = truth_inputs(paper_ideal.model, t, accel=True)
    err = {}
    for interp in (0, 1):
        out, _ = run_harness(harness, f.path, work, t=t, inputs=ins, outputs=["beta_hat_1"],
                             int_params={"interpolation": interp})
        err[interp] = _held_error(paper_ideal, spec, t, out)
    assert 1e-9 < err[0] < 1e-4
    assert 1e-9 < err[1] < err[0] / 5


def test_sampled_steps_longer_than_the_latency(harness, paper_ideal, paper_sampled, work):
    """10 ms steps, longer than the 2.95 ms latency: an estimate due within a step comes from the inputs
    extrapolated past its start (read after the step) or interpolated to its end (read after setting the inputs):
    within 1e-3 of the amplitude either way (4e-4 measured); variable steps from 0.1 to 8 ms the same."""
    spec, f = paper_sampled
    rng = np.random.default_rng(7)
    for t in (np.round(np.arange(0.0, 1.2, 1e-2), 12), np.cumsum(np.r_[0.0, rng.uniform(1e-4, 8e-3, 280)])):
        t = t[t < 1.2]
        ins = truth_inputs(paper_ideal.model, t, accel=True)
        for mode in (0, 1):
            out, _ = run_harness(harness, f.path, work, t=t, inputs=ins, outputs=["beta_hat_1"], mode=mode)
            assert 1e-9 < _held_error(paper_ideal, spec, t, out) < 1e-3


def test_simulate_fmu_runs_the_sampled_kind(paper_ideal, paper_sampled):
    """fmpy's own simulation loop (inputs from a table at 1 kHz, interpolated by fmpy) on the sampled FMU: the
    discrete-event estimate to the 1 kHz interpolation figure."""
    spec, f = paper_sampled
    t = np.round(np.arange(0.0, 1.2, 1e-3), 12)
    ins = truth_inputs(paper_ideal.model, t, accel=True)
    sig = np.array(list(zip(t, *(ins[k] for k in ins))), dtype=[("time", float)] + [(k, float) for k in ins])
    res = fmpy.simulate_fmu(str(f.path), start_time=0.0, stop_time=float(t[-1]), output_interval=1e-3, input=sig,
                            output=["beta_hat_1", "status"], validate=True)
    n = min(len(res), len(t))
    err = _held_error(paper_ideal, spec, t[:n], {"beta_hat_1": res["beta_hat_1"][:n]})
    assert err < 1e-5 and res["status"][-1] == 1


def test_sensor_noise_is_seeded_and_quantisation_bounded(harness, paper_ideal, paper_sampled, work):
    spec, f = paper_sampled
    t = np.round(np.arange(0.0, 0.6, 1e-3), 12)
    ins = truth_inputs(paper_ideal.model, t, accel=True)
    clean, _ = run_harness(harness, f.path, work, t=t, inputs=ins, outputs=["beta_hat_1"])
    noisy = [run_harness(harness, f.path, work, t=t, inputs=ins, outputs=["beta_hat_1"],
                         params={"noise_beta_ddot_rad_s2": 5.0}, int_params={"seed": s})[0]["beta_hat_1"]
             for s in (1, 1, 2)]
    assert np.array_equal(noisy[0], noisy[1]) and not np.array_equal(noisy[0], noisy[2])
    assert 1e-6 < np.max(np.abs(noisy[0] - clean["beta_hat_1"])) < 0.05
    # a quantised flap angle moves the estimate by about the step at most (the filter passes the position at DC)
    q = 1e-3
    quant = run_harness(harness, f.path, work, t=t, inputs=ins, outputs=["beta_hat_1"],
                        params={"quant_beta_rad": q})[0]["beta_hat_1"]
    assert 1e-6 < np.max(np.abs(quant - clean["beta_hat_1"])) < 2 * q


@pytest.mark.slow
def test_four_blade_sampled_equals_the_discrete_event_estimate(harness, work):
    """Four blades, the multiblade outputs formed with the azimuth at the instant of use, as the host does."""
    res = run(FOUR, overrides=IDEAL, duration_s=1.5)
    spec = sampled_spec(res)
    f = write_fmu(spec, work)
    t = _sample_points(res, spec, 1.5)
    ins = truth_inputs(res.model, t, accel=True)
    names = [f"beta_hat_{b}" for b in spec.blades] + ["beta0_hat", "beta1c_hat", "beta1s_hat", "betad_hat"]
    for out in (run_harness(harness, f.path, work, t=t, inputs=ins, outputs=names)[0],
                run_fmpy(f.path, t=t, inputs=ins, outputs=names)):
        assert _held_error(res, spec, t, out) < 1e-9
        held = np.column_stack([HeldSignal(np.asarray(res.model.observers[b].rec["estimate_s"]),
                                           np.asarray(res.model.observers[b].rec["beta_hat_rad"])).at(t)
                                for b in spec.blades])
        ok = np.all(np.isfinite(held), axis=1)
        ref = mbc(held[ok], ins["psi"][ok])
        for k, v in ref.items():
            assert np.max(np.abs(out[f"{k}_hat"][ok] - v)) < 1e-9 * 0.1
    # the compensated transform: each blade's held estimate with the azimuth of its own sample instant
    out = run_harness(harness, f.path, work, t=t, inputs=ins, outputs=names, int_params={"mbc_azimuth": 1})[0]
    fr = res.frame_table
    cols = []
    for i, b in enumerate(spec.blades):
        rec = res.model.observers[b].rec
        rows = np.asarray(rec["frame"])
        k = np.asarray(fr["k_in_rev"])[rows]
        t_s = np.asarray(fr["trigger_s"])[rows] + spec.sample_offset_s[i][np.maximum(k, 0)]
        psi_s = np.asarray(res.model.rotor_speed.psi(t_s), float) + 2 * np.pi * i / 4
        cols.append((HeldSignal(np.asarray(rec["estimate_s"]), np.asarray(rec["beta_hat_rad"])).at(t),
                     HeldSignal(np.asarray(rec["estimate_s"]), psi_s).at(t)))
    held = np.column_stack([c[0] for c in cols])
    psis = np.column_stack([c[1] for c in cols])
    ok = np.all(np.isfinite(held), axis=1)
    ref = mbc(held[ok], psis[ok])
    for k, v in ref.items():
        assert np.max(np.abs(out[f"{k}_hat"][ok] - v)) < 1e-10


def test_fmi3_gives_the_fmi2_answers(harness, equivalent_fmus, paper_ideal, paper_sampled, work, tmp_path):
    """The same FMUs as FMI 3.0 co-simulation: fmpy validates them, and fmpy (FMU3Slave) and the C harness built
    for FMI 3 step them to the FMI 2.0 outputs, bit for bit."""
    from fmpy.validation import validate_fmu

    exe3 = compile_harness(tmp_path, fmi_version=3)
    t = np.round(np.arange(0.0, 1.2, 1e-3), 12)
    cases = ((equivalent_from_model(LOES, name="test_loes"), equivalent_fmus["loes"],
              _eq_inputs(t, _signal("chirp", t)), ["beta_hat_1", "beta_dot_hat_1"]),
             (paper_sampled[0], paper_sampled[1], truth_inputs(paper_ideal.model, t, accel=True),
              ["beta_hat_1", "beta_dot_hat_1"]))
    for spec, f2, ins, outs in cases:
        f3 = write_fmu(spec, tmp_path, fmi_version=3)
        assert f3.built and f3.path.name.endswith("_fmi3.fmu") and validate_fmu(str(f3.path)) == []
        assert any(n.startswith("binaries/x86_64-linux/") for n in f3.listing)
        ref, _ = run_harness(harness, f2.path, work, t=t, inputs=ins, outputs=outs)
        h3, _ = run_harness(exe3, f3.path, tmp_path, t=t, inputs=ins, outputs=outs)
        p3 = run_fmpy(f3.path, t=t, inputs=ins, outputs=outs)
        for n in [*outs, "status"]:
            assert np.array_equal(h3[n], ref[n]) and np.array_equal(p3[n], ref[n])


@pytest.mark.slow
def test_cli_exports_the_recommended_model(tmp_path):
    from fmpy import read_model_description

    assert cli_main(["-q", "export-fmu", PAPER, "--out", str(tmp_path), "--duration", "12"]) == 0
    path = tmp_path / "paper_2011_equivalent.fmu"
    res = run(PAPER, duration_s=12.0)
    v = {x.name: x for x in read_model_description(str(path)).modelVariables}
    assert float(v["tau_s"].start) == res.delay.recommended.tau_s


def test_cli_refuses_a_run_without_a_delay_fit(tmp_path, capsys):
    assert cli_main(["export-fmu", PAPER, "--out", str(tmp_path), "--duration", "0.3"]) == 2
    err = capsys.readouterr().err
    assert "no delay fit" in err and "--kind sampled" in err and not (tmp_path / "paper_2011_equivalent.fmu").exists()


def test_cli_refuses_a_bad_kind_and_no_flap_model(tmp_path, capsys):
    assert cli_main(["export-fmu", PAPER, "--out", str(tmp_path), "--kind", "linear"]) == 2
    assert "--kind = 'linear'" in capsys.readouterr().err
    assert cli_main(["export-fmu", PAPER, "--out", str(tmp_path), "--set", "flap.enabled=false"]) == 2
    assert "flap.enabled = false" in capsys.readouterr().err
