"""The exported equivalent model where users run it: equivalent_model.m in GNU Octave with its
control package, equivalent_model.py with python-control, each in its own process.

The check is the paper rig's: its 8 s record recommends τ = 4546.6 µs, whose exact phase at
2 Hz is −3.2735°; the Padé models must give it, within the phase error the export reports.
The Octave tests skip only when Octave itself is not installed (``.ci/run`` installs Debian's
``octave`` and ``octave-control``); a missing control package fails them.
"""

import json
import math
import shutil
import subprocess
import sys

import pandas as pd
import pytest
from conftest import PAPER
from table_rows import PAPER_OWN, row

import latency_model as lm
from latency_model.studies.sweep.table import write_table_exports

F_HZ = 2.0
#: The paper rig's exact phase at 2 Hz on an 8 s record [deg]: -360 f tau, tau = 4546.6 us.
PAPER_PHASE_DEG = -3.2735

OCTAVE = shutil.which("octave")
needs_octave = pytest.mark.skipif(OCTAVE is None, reason="GNU Octave is not installed (apt-get install octave "
                                                         "octave-control; .ci/run installs them)")


def octave(directory, script: str) -> list[str]:
    """Run ``script`` in Octave in ``directory`` after ``pkg load control``; its printed lines."""
    p = subprocess.run([OCTAVE, "--no-gui", "--quiet", "--no-window-system", "--eval",
                        f"pkg load control; cd('{directory}'); {script}"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    return p.stdout.split()


@pytest.fixture(scope="module")
def run_export(tmp_path_factory):
    out = tmp_path_factory.mktemp("run8")
    result = lm.run(PAPER, duration_s=8.0)
    result.write(out, plots=False)
    return out, json.loads((out / "equivalent_model.json").read_text())


def test_the_paper_rig_8s_figure(run_export):
    _, data = run_export
    tau = data["models"]["continuous"]["tau_s"]
    assert round(-360.0 * F_HZ * tau, 4) == PAPER_PHASE_DEG


@needs_octave
def test_m_file_runs_in_octave_and_its_pade_models_give_the_exact_phase(run_export):
    out, data = run_export
    script = ("equivalent_model; w = 2*pi*%g; " % F_HZ
              + " ".join(f"[m{n}, p{n}] = bode(continuous_pade{n}_sys, w); printf('%.17g %.17g\\n', m{n}, p{n});"
                         for n in (1, 2, 3))
              + " printf('%.17g %.17g %d %d\\n', continuous_tau_s, continuous_K, exist('continuous_sys'),"
                " exist('discrete_pade3_sys'));")
    got = [float(v) for v in octave(out, script)]
    m = data["models"]["continuous"]
    tau, K = got[6], got[7]
    assert (tau, K) == (m["tau_s"], m["K"])          # the numbers, to the last bit
    assert got[8] == 0 and got[9] == 1                # no exact-delay object in Octave, Padé models defined
    exact_deg = -360.0 * F_HZ * tau
    for i, n in enumerate((1, 2, 3)):
        mag, phase = got[2 * i], got[2 * i + 1]
        assert mag == pytest.approx(abs(K), rel=1e-12)
        # within the phase error the export reports up to 2/rev (10 Hz, above 2 Hz)
        assert abs(phase - exact_deg) <= m["pade"][str(n)]["max_phase_error_deg_to_2rev"] + 1e-12
    assert round(got[5], 4) == PAPER_PHASE_DEG


@needs_octave
def test_table_m_file_runs_in_octave(tmp_path):
    tau_own_s = 4.8067e-3
    rows = [row(230400, 64, 6.9902e-3, overruns=1280), row(256000, 48, 5.2869e-3), row(256000, 64, tau_own_s)]
    write_table_exports(pd.DataFrame(rows), tmp_path, own=PAPER_OWN)
    got = octave(tmp_path, "equivalent_model; v = uart_baud_256000__spr_64_continuous_values; "
                           "[m, p] = bode(uart_baud_256000__spr_64_continuous_pade3_sys, 2*pi*2); "
                           "printf('%s %s %d %s %d %s %.17g\\n', equivalent_model_recommended, v{1, 1}, "
                           "v{1, 2}, v{2, 1}, v{2, 2}, equivalent_model_excluded{1, 1}, p);")
    assert got[:6] == ["uart_baud_256000__spr_64_continuous", "uart.baud", "256000", "clock.samples_per_rev", "64",
                       "uart_baud_230400__spr_64"]
    assert round(float(got[6]), 4) == round(-360.0 * F_HZ * tau_own_s, 4) == -3.4608


def test_py_file_runs_with_python_control(run_export, tmp_path):
    out, data = run_export
    rows = [row(230400, 64, 6.9902e-3, overruns=1280), row(256000, 64, data["models"]["continuous"]["tau_s"])]
    write_table_exports(pd.DataFrame(rows), tmp_path, own=PAPER_OWN)
    code = ("import math, runpy, sys, numpy as np; m = runpy.run_path(sys.argv[1]); s = 2j * math.pi * %r; "
            "print(*[np.degrees(np.angle(m['model'](sys.argv[2], n)(s))) for n in (1, 2, 3)], "
            "'control' in sys.modules)" % F_HZ)
    exact_deg = -360.0 * F_HZ * data["models"]["continuous"]["tau_s"]
    for path, name in ((out / "equivalent_model.py", "continuous"),
                       (tmp_path / "equivalent_model.py", "uart_baud_256000__spr_64")):
        p = subprocess.run([sys.executable, "-c", code, str(path), name], capture_output=True, text=True,
                           check=True, timeout=300)
        *phases, imported = p.stdout.split()
        assert imported == "True"
        for n, phase in zip((1, 2, 3), map(float, phases)):
            assert abs(phase - exact_deg) <= data["models"]["continuous"]["pade"][str(n)][
                "max_phase_error_deg_to_2rev"] + 1e-12
        assert math.isclose(float(phases[2]), exact_deg, rel_tol=1e-9)
        assert round(float(phases[2]), 4) == PAPER_PHASE_DEG
