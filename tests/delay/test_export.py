"""Exports of the equivalent model (latency_model.delay.export)."""

import doctest
import importlib.util
import json
import math
import re
import subprocess
import sys

import numpy as np
import pytest

from latency_model.delay import export
from latency_model.delay.export import EquivalentModel, pade_phase_error_deg, transfer_function, write_exports
from latency_model.delay.pade import pade_coefficients

REV_HZ = 5.0
F_2REV = 2 * REV_HZ
TAU_C, T_C = 4.6e-3, 1.5e-3     # continuous (hold included): LOES
TAU_D = 2.1e-3                  # discrete (hold excluded): pure delay


def continuous():
    return EquivalentModel(kind="loes", tau_s=TAU_C, sigma_s=1.0e-4, T_s=T_C, band_hz=(0.5, 20.0),
                           reason="LOES: CIFER cost 3.1 against 41 for the pure delay", simulation="continuous",
                           rev_hz=REV_HZ)


def discrete():
    return EquivalentModel(kind="pure_delay", tau_s=np.float64(TAU_D), sigma_s=None, K=0.98, band_hz=(0.5, 20.0),
                           reason="hold excluded; it's 50% of the delay", simulation="discrete", rev_hz=REV_HZ)


@pytest.fixture
def exported(tmp_path):
    models = {"continuous": continuous(), "discrete": discrete()}
    paths = write_exports(models, tmp_path / "out", recommended="continuous")
    return models, paths


def load_module(path):
    spec = importlib.util.spec_from_file_location("equivalent_model_under_test", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def exact(m, f):
    w = 2 * np.pi * f
    lag = 1.0 if m.T_s is None else 1j * w * m.T_s + 1.0
    return m.K * np.exp(-1j * w * m.tau_s) / lag


def test_writes_three_files(exported):
    _, paths = exported
    assert [p.name for p in paths] == ["equivalent_model.json", "equivalent_model.py", "equivalent_model.m"]
    assert all(p.is_file() for p in paths)
    assert not [p for p in paths[0].parent.iterdir() if p.name.endswith(".tmp")]


def test_python_module_matches_exact_response(exported):
    models, paths = exported
    mod = load_module(paths[1])
    data = json.loads(paths[0].read_text())
    f = np.linspace(0.0, F_2REV, 401)
    s = 2j * np.pi * f
    passing = {}
    for name, m in models.items():
        assert np.allclose(mod.exact_response(name, f), exact(m, f), rtol=1e-13, atol=0)
        for n in (1, 2, 3):
            tf = getattr(mod, f"{name}_pade{n}")
            assert tf is mod.model(name, n)
            h = tf(s)
            err = np.degrees(np.abs(np.angle(h / exact(m, f))))
            assert np.allclose(np.abs(h), abs(m.K) / np.abs(1j * 2 * np.pi * f * (m.T_s or 0.0) + 1), rtol=1e-9)
            reported = data["models"][name]["pade"][str(n)]["max_phase_error_deg_to_2rev"]
            assert reported == getattr(mod, f"{name.upper()}_PADE{n}_MAX_PHASE_ERROR_DEG")
            assert reported == pytest.approx(err.max(), rel=1e-3, abs=1e-9)
            passing[name, n] = err.max() <= 0.1
            if reported > 0.1:
                assert err.max() > 0.1          # reported as failing, and it does fail
            else:
                assert err.max() <= 0.1
        assert passing[name, 3]
    # the chosen numbers make order 1 miss 0.1 deg for the LOES (0.114 deg at 10 Hz), so both branches run
    assert not passing["continuous", 1] and passing["continuous", 2]
    assert mod.model() is mod.continuous_pade3
    assert mod.RECOMMENDED == "continuous"


def test_python_module_constants_equal_json(exported):
    _, paths = exported
    mod = load_module(paths[1])
    data = json.loads(paths[0].read_text())
    for name, d in data["models"].items():
        P = name.upper()
        for key in ("kind", "simulation", "tau_s", "sigma_s", "K", "T_s", "rev_hz", "reason"):
            assert getattr(mod, f"{P}_{key.upper()}") == d[key], (name, key)
        assert list(getattr(mod, f"{P}_BAND_HZ")) == d["band_hz"]
        for n, p in d["pade"].items():
            assert getattr(mod, f"{P}_PADE{n}_NUM") == p["num"]
            assert getattr(mod, f"{P}_PADE{n}_DEN") == p["den"]
    with pytest.raises(ValueError, match="pade_order"):
        mod.model("continuous", 4)
    with pytest.raises(ValueError, match="name"):
        mod.model("hold_twice")


def test_python_module_needs_no_latency_model(exported, tmp_path):
    _, paths = exported
    src = paths[1].read_text()
    assert not re.search(r"^\s*(import|from)\s+latency_model", src, re.M)
    code = (f"import importlib.util, sys; s = importlib.util.spec_from_file_location('m', {str(paths[1])!r}); "
            "m = importlib.util.module_from_spec(s); s.loader.exec_module(m); "
            "print(sorted(k for k in sys.modules if k.startswith('latency_model')))")
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


_M_ASSIGN = re.compile(r"^(\w+) = (\[[^\]']*\]|[-+0-9.eE]+);", re.M)
_M_NUMBER = re.compile(r"[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?")


def test_matlab_numbers_equal_json(exported):
    _, paths = exported
    data = json.loads(paths[0].read_text())
    text = paths[2].read_text()
    assigned = {}
    for var, rhs in _M_ASSIGN.findall(text):
        assigned[var] = [float(x) for x in _M_NUMBER.findall(rhs)] if rhs.startswith("[") else float(rhs)
    expected = {}
    for name, d in data["models"].items():
        for key in ("tau_s", "sigma_s", "K", "T_s", "rev_hz"):
            expected[f"{name}_{key}"] = [] if d[key] is None else d[key]
        expected[f"{name}_band_hz"] = d["band_hz"]
        for n, p in d["pade"].items():
            expected[f"{name}_pade{n}_num"] = p["num"]
            expected[f"{name}_pade{n}_den"] = p["den"]
            err = p["max_phase_error_deg_to_2rev"]
            expected[f"{name}_pade{n}_max_phase_error_deg"] = [] if err is None else err
    assert assigned == expected   # exact float equality, and no other numeric assignment
    # every model: the exact delay, and the Transport Delay value
    assert "continuous_sys = tf(continuous_K, [continuous_T_s 1], 'InputDelay', continuous_tau_s);" in text
    assert "discrete_sys = tf(discrete_K, 1, 'InputDelay', discrete_tau_s);" in text
    for name in data["models"]:
        assert f"{name}_transport_delay_s = {name}_tau_s;" in text
    assert "discrete_reason = 'hold excluded; it''s 50% of the delay';" in text


def test_without_rev_hz_the_phase_errors_are_unknown(tmp_path):
    m = EquivalentModel(kind="loes", tau_s=TAU_C, sigma_s=None, T_s=T_C, simulation="discrete")
    paths = write_exports({"discrete": m}, tmp_path, recommended="discrete")
    d = json.loads(paths[0].read_text())["models"]["discrete"]
    assert d["rev_hz"] is None and d["lowest_pade_order_within_tol_to_2rev"] is None
    assert all(p["max_phase_error_deg_to_2rev"] is None for p in d["pade"].values())
    mod = load_module(paths[1])
    assert mod.DISCRETE_PADE1_MAX_PHASE_ERROR_DEG is None and mod.DISCRETE_SIGMA_S is None
    assert mod.model() is mod.discrete_pade3        # no "continuous" model: the recommended one
    text = paths[2].read_text()
    assert "discrete_pade1_max_phase_error_deg = [];" in text and "discrete_rev_hz = [];" in text


def test_json_content(exported):
    models, paths = exported
    data = json.loads(paths[0].read_text())
    assert data["recommended"] == "continuous"
    assert [n for n, d in data["models"].items() if d["recommended"]] == ["continuous"]
    c, d = data["models"]["continuous"], data["models"]["discrete"]
    assert (c["hold"], d["hold"]) == ("included", "excluded")
    assert c["tau_s"] == TAU_C and c["T_s"] == T_C and d["T_s"] is None and d["sigma_s"] is None
    assert d["tau_s"] == TAU_D and type(models["discrete"].tau_s) is float
    assert c["check_frequency_hz"] == F_2REV
    assert c["lowest_pade_order_within_tol_to_2rev"] == 1   # 0.114 deg <= 1 deg
    assert sorted(c["pade"]) == ["1", "2", "3"]


def test_pade_closed_forms():
    for tau in (TAU_C, TAU_D, 0.0123):
        # (−s + 2/τ)/(s + 2/τ); (s² − 6s/τ + 12/τ²)/(s² + 6s/τ + 12/τ²)
        num, den = pade_coefficients(tau, 1)
        assert np.allclose(num, [-1, 2 / tau], rtol=1e-15) and np.allclose(den, [1, 2 / tau], rtol=1e-15)
        num, den = pade_coefficients(tau, 2)
        assert np.allclose(num, [1, -6 / tau, 12 / tau**2], rtol=1e-15)
        assert np.allclose(den, [1, 6 / tau, 12 / tau**2], rtol=1e-15)


def test_exported_pade_is_the_one_implementation(exported):
    """The export writes pade_coefficients' numbers, bit for bit, and its phase errors."""
    models, paths = exported
    data = json.loads(paths[0].read_text())
    for name, m in models.items():
        for n, p in data["models"][name]["pade"].items():
            assert (p["num"], p["den"]) == pade_coefficients(m.tau_s, int(n))
            assert p["max_phase_error_deg_to_2rev"] == pade_phase_error_deg(m.tau_s, int(n), F_2REV)


def test_pade_phase_error_grows_with_frequency_and_falls_with_order():
    f = [2.0, 5.0, 10.0, 20.0, 50.0]
    table = np.array([[pade_phase_error_deg(TAU_C, n, fm) for fm in f] for n in (1, 2, 3)])
    assert np.all(np.diff(table, axis=1) > 0)
    assert np.all(np.diff(table, axis=0) < 0)
    # order 1 closed form at the band edge: ωτ − 2 atan(ωτ/2)
    x = 2 * math.pi * 10.0 * TAU_C
    assert table[0, 2] == pytest.approx(math.degrees(x - 2 * math.atan(x / 2)), rel=1e-9)
    assert pade_phase_error_deg(TAU_C, 2, 0.0) == 0.0
    assert pade_phase_error_deg(0.0, 3, 100.0) == 0.0
    # no phase wrapping: far beyond the approximant's band the error keeps growing past 180 deg
    big = pade_phase_error_deg(TAU_C, 1, 1000.0)
    assert big == pytest.approx(math.degrees(2 * math.pi * 1000 * TAU_C - 2 * math.atan(math.pi * 1000 * TAU_C)),
                                rel=1e-9)
    assert big > 1000


def test_transfer_function_default_order():
    c = continuous()
    f = np.linspace(0.0, F_2REV, 101)
    tf = transfer_function(c)
    assert len(tf.den[0][0]) == 3           # order 1 (<= 1 deg) times the lag
    h = tf(2j * np.pi * f)
    assert np.max(np.abs(np.degrees(np.angle(h / exact(c, f))))) <= 1.0
    fast = EquivalentModel(kind="pure_delay", tau_s=0.05, sigma_s=None, rev_hz=20.0)
    assert len(transfer_function(fast).den[0][0]) == 4   # none within 1 deg: order 3
    assert len(transfer_function(fast, pade_order=2).den[0][0]) == 3
    with pytest.raises(ValueError, match="rev_hz"):
        transfer_function(EquivalentModel(kind="pure_delay", tau_s=0.01, sigma_s=None))
    with pytest.raises(ValueError, match="order"):
        transfer_function(c, pade_order=0)
    with pytest.raises(ValueError, match="order"):
        transfer_function(c, pade_order=11)


@pytest.mark.parametrize("kwargs, field", [
    (dict(kind="foo"), "kind"),
    (dict(tau_s=float("nan")), "tau_s"),
    (dict(tau_s=-1e-3), "tau_s"),
    (dict(tau_s=float("inf")), "tau_s"),
    (dict(kind="loes", T_s=None), "T_s"),
    (dict(kind="loes", T_s=0.0), "T_s"),
    (dict(kind="pure_delay", T_s=1e-3), "T_s"),
    (dict(sigma_s=float("nan")), "sigma_s"),
    (dict(K=0.0), "K"),
    (dict(band_hz=(5.0, 1.0)), "band_hz"),
    (dict(simulation="hybrid"), "simulation"),
    (dict(rev_hz=-5.0), "rev_hz"),
    (dict(reason="two\nlines"), "reason"),
])
def test_bad_model_raises_naming_field(kwargs, field):
    base = dict(kind="pure_delay", tau_s=TAU_D, sigma_s=None)
    base.update(kwargs)
    with pytest.raises(ValueError) as e:
        EquivalentModel(**base)
    assert str(e.value).startswith(field)
    if field == "kind":
        assert "'pure_delay'" in str(e.value) and "'loes'" in str(e.value)


def test_model_is_frozen_and_keyword_only():
    m = continuous()
    with pytest.raises(AttributeError):
        m.tau_s = 1.0
    with pytest.raises(TypeError):
        EquivalentModel("loes", 1e-3, None)


def test_bad_export_arguments(tmp_path):
    with pytest.raises(ValueError, match="recommended"):
        write_exports({"continuous": continuous()}, tmp_path, recommended="discrete")
    with pytest.raises(ValueError, match="simulation"):
        write_exports({"discrete": continuous()}, tmp_path, recommended="discrete")
    with pytest.raises(ValueError, match="key"):
        write_exports({"Bad name": continuous()}, tmp_path, recommended="Bad name")
    assert list(tmp_path.iterdir()) == []


def test_planted_symlink_is_not_followed(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    victim = tmp_path / "victim.txt"
    victim.write_text("keep me")
    (out / "equivalent_model.json").symlink_to(victim)
    paths = write_exports({"continuous": continuous()}, out, recommended="continuous")
    assert victim.read_text() == "keep me"
    assert not paths[0].is_symlink()
    assert json.loads(paths[0].read_text())["recommended"] == "continuous"


def test_importing_export_does_not_import_control():
    code = "import sys, latency_model.delay.export; print('control' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_docstring_examples():
    res = doctest.testmod(export, raise_on_error=False)
    assert res.attempted >= 2 and res.failed == 0


def test_matlab_exact_delay_is_guarded_and_numbers_come_first(exported):
    """Octave's tf has no 'InputDelay': every exact-delay line sits in a MATLAB-only block, and
    every number is assigned before the first tf call, so it is defined whatever the toolbox."""
    _, paths = exported
    lines = paths[2].read_text().splitlines()
    first_tf = next(i for i, line in enumerate(lines) if "tf(" in line and not line.startswith("%"))
    numbers = [i for i, line in enumerate(lines) if _M_ASSIGN.match(line + "\n")]
    assert numbers and max(numbers) < first_tf
    guard = lines.index("if exist('OCTAVE_VERSION', 'builtin') == 0")
    end = lines.index("end", guard)
    delayed = [i for i, line in enumerate(lines) if "'InputDelay'" in line and not line.startswith("%")]
    assert len(delayed) == 2 and all(guard < i < end for i in delayed)
    assert all(f"{name}_pade{n}_sys = " in "\n".join(lines[:guard]) for name in ("continuous", "discrete")
               for n in (1, 2, 3))
