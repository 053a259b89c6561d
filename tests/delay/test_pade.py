"""One Padé implementation (latency_model.delay.pade): python-control's numbers, in the summary and in
every export, and a run that writes them without importing python-control."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from conftest import PAPER

from latency_model.delay.pade import MAX_ORDER, pade_coefficients, pade_phase_error_deg, pade_table

TAUS = np.geomspace(1e-7, 1e2, 61)


@pytest.mark.parametrize("order", range(1, MAX_ORDER + 1))
def test_equals_python_control_within_1e12(order):
    import control

    for tau in TAUS:
        num, den = pade_coefficients(float(tau), order)
        cnum, cden = control.pade(float(tau), order)
        assert len(num) == len(cnum) == len(den) == len(cden) == order + 1
        np.testing.assert_allclose(num, cnum, rtol=1e-12, atol=0)
        np.testing.assert_allclose(den, cden, rtol=1e-12, atol=0)
    assert pade_coefficients(0.0, order) == ([1.0], [1.0])


@pytest.mark.parametrize("tau_s, order, field", [
    (-1e-3, 1, "tau_s"), (math.nan, 1, "tau_s"), (math.inf, 1, "tau_s"), (True, 1, "tau_s"),
    (1e-3, 0, "order"), (1e-3, MAX_ORDER + 1, "order"), (1e-3, 1.0, "order"), (1e-3, True, "order")])
def test_bad_arguments_are_refused(tau_s, order, field):
    with pytest.raises(ValueError) as e:
        pade_coefficients(tau_s, order)
    assert str(e.value).startswith(f"{field} = ")


def test_phase_error_below_180_deg_is_the_wrapped_error_bit_for_bit():
    """Unwrapping changes nothing while the error stays below half a turn (the summary's case)."""
    for tau in (1e-4, 4.5e-3, 2e-2):
        for n in (1, 2, 3):
            num, den = pade_coefficients(tau, n)
            s = 2j * math.pi * np.linspace(10.0 / 200, 10.0, 200)
            wrapped = np.degrees(np.angle(np.polyval(num, s) / np.polyval(den, s) * np.exp(s * tau)))
            assert pade_phase_error_deg(tau, n, 10.0) == float(np.max(np.abs(wrapped)))


def test_phase_error_past_half_a_turn_is_unwrapped():
    tau, f = 4.6e-3, 1000.0
    x = 2 * math.pi * f * tau
    # order 1: the exact ωτ less the approximant's 2 atan(ωτ/2), far past 180 deg
    assert pade_phase_error_deg(tau, 1, f) == pytest.approx(math.degrees(x - 2 * math.atan(x / 2)), rel=1e-9)
    assert pade_phase_error_deg(1.0, 1, 1e4) == pytest.approx(math.degrees(2 * math.pi * 1e4 - 2 * math.atan(
        math.pi * 1e4)), rel=1e-9)


def test_summary_table_and_export_carry_the_same_numbers():
    from latency_model.delay.export import EquivalentModel, export_data

    tau, rev = 4.8067e-3, 5.0
    table = pade_table(tau, 2 * rev)
    data = export_data({"continuous": EquivalentModel(kind="pure_delay", tau_s=tau, sigma_s=None, rev_hz=rev)},
                       "continuous")
    exported = data["models"]["continuous"]
    for n in (1, 2, 3):
        assert exported["pade"][str(n)]["num"] == table["orders"][n]["num"]
        assert exported["pade"][str(n)]["den"] == table["orders"][n]["den"]
        assert exported["pade"][str(n)]["max_phase_error_deg_to_2rev"] == table["orders"][n]["max_phase_error_deg"]
    assert exported["lowest_pade_order_within_tol_to_2rev"] == table["lowest_order_within_1deg_to_2rev"] == 1


def test_run_out_writes_the_same_pade_without_importing_python_control(tmp_path):
    out = tmp_path / "out"
    code = ("import sys; from latency_model.cli import main; "
            f"rc = main(['run', {str(PAPER)!r}, '--duration', '3', '--out', {str(out)!r}, '-q']); "
            "print(rc, 'control' in sys.modules)")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert p.stdout.splitlines()[-1] == "0 False"
    summary = json.loads((out / "summary.json").read_text())
    exported = json.loads((out / "equivalent_model.json").read_text())["models"]["continuous"]
    assert exported["tau_s"] == summary["recommended"]["tau_s"]
    for n, p in summary["pade"]["orders"].items():
        assert exported["pade"][n]["num"] == p["num"] and exported["pade"][n]["den"] == p["den"]
        assert exported["pade"][n]["max_phase_error_deg_to_2rev"] == p["max_phase_error_deg"]
