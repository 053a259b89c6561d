"""Start-up and output flags of the command line: ``--version``, ``-q``, ``-v``, lazy imports.

The package imports its own modules at the top; only SciPy, pandas, matplotlib, python-control, pyarrow and
Dask load when something needs them, and importing the package, asking for ``--help`` or running a timing
run must not load them. The wall times themselves are measured by ``benchmarks/bench_startup.py``, not
asserted here.
"""

import io
import json
import subprocess
import sys
from importlib.metadata import version

import pytest

import latency_model as lm
from latency_model import cli, runner
from latency_model.results.run import run
from latency_model.scenario import resolve

#: Top-level packages that ``import latency_model`` and ``latency-model --help`` must not load.
HEAVY = ("matplotlib", "control", "dask", "distributed", "scipy", "pandas", "pyarrow")

TIMING_ONLY = ("--set", "flap.enabled=false", "--duration", "0.05")


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "latency_model", *args], capture_output=True, text=True)


def loaded_after(code: str) -> set[str]:
    """The top-level packages in ``sys.modules`` after running ``code`` in a fresh interpreter."""
    probe = (f"import sys, json\n{code}\n"
             "print(json.dumps(sorted({m.split('.')[0] for m in sys.modules})))")
    p = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    return set(json.loads(p.stdout.splitlines()[-1]))


def test_version_is_the_installed_distributions():
    p = run_cli("--version")
    assert p.returncode == 0
    assert p.stdout.strip() == f"latency-model {lm.__version__}"
    assert lm.__version__ == version("latency_model")


def test_import_loads_none_of_the_heavy_libraries():
    assert not loaded_after("import latency_model") & set(HEAVY)
    assert "scipy.signal" not in loaded_after("import latency_model")


def test_help_loads_none_of_the_heavy_libraries():
    code = ("from latency_model.cli import main\n"
            "try:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
            "try:\n    main(['run', '--help'])\nexcept SystemExit:\n    pass")
    assert not loaded_after(code) & set(HEAVY)


def test_a_timing_run_loads_none_of_the_heavy_libraries():
    code = "import latency_model as lm\nlm.run(lm.Scenario(duration_s=0.05))"
    assert not loaded_after(code) & set(HEAVY)


def test_a_physics_run_loads_no_plotting_control_dask_or_pandas():
    code = ("import latency_model as lm\n"
            "r = lm.run('scenarios/paper_2011.toml', duration_s=3.0)\nassert r.delay is not None")
    assert not loaded_after(code) & {"matplotlib", "control", "dask", "distributed", "pandas", "scipy", "pyarrow"}


def test_public_names_are_the_layers_own():
    assert set(lm.__all__) <= set(dir(lm))
    assert lm.Model is runner.Model and lm.run is run
    with pytest.raises(AttributeError, match="no_such_name"):
        lm.no_such_name  # noqa: B018


@pytest.mark.parametrize("where", ["before", "after"])
def test_quiet_keeps_the_result_and_drops_the_chatter(paper_path, tmp_path, where):
    args = ["run", str(paper_path), *TIMING_ONLY, "--out", str(tmp_path)]
    loud = run_cli(*args)
    assert loud.returncode == 0, loud.stderr
    assert "wrote " in loud.stdout
    quiet = run_cli("-q", *args) if where == "before" else run_cli(*args, "--quiet")
    assert quiet.returncode == 0, quiet.stderr
    assert "wrote" not in quiet.stdout and quiet.stderr == ""
    assert quiet.stdout.startswith("scenario        paper_2011")
    assert quiet.stdout == loud.stdout.replace(loud.stdout.splitlines()[-1] + "\n", "")
    assert (tmp_path / "summary.json").exists()


def test_quiet_table_prints_the_table_only(paper_path, tmp_path):
    p = run_cli("table", str(paper_path), *TIMING_ONLY, "--vary", "uart.baud=230400,256000", "--workers", "1",
                "--out", str(tmp_path), "-q")
    assert p.returncode == 0, p.stderr
    assert p.stdout.startswith("delay table") and "uart.baud" in p.stdout.splitlines()[1]
    assert "wrote" not in p.stdout and p.stderr == ""


def test_verbose_reports_stage_wall_times_on_stderr(paper_path, tmp_path):
    p = run_cli("run", str(paper_path), *TIMING_ONLY, "--out", str(tmp_path), "-v")
    assert p.returncode == 0, p.stderr
    stages = [ln.split()[1] for ln in p.stderr.splitlines() if ln.startswith("latency-model: ")]
    assert stages[0] == "load" and stages[-1] == "write"
    assert "run" in stages or stages[1:4] == ["build", "simulate", "analyse"]
    assert "latency-model:" not in p.stdout
    p = run_cli("-v", "check", str(paper_path))
    assert p.returncode == 0 and p.stdout.startswith("OK: paper_2011 (")
    assert "load" in p.stderr


def test_bad_flags_still_error(paper_path):
    p = run_cli("run", str(paper_path), "--no-such-option")
    assert p.returncode == 2 and "unrecognized arguments: --no-such-option" in p.stderr
    p = run_cli("-q", "run", str(paper_path), "-v")
    assert p.returncode == 2 and "cannot be combined" in p.stderr


def test_scheduler_without_dask_is_one_error_line(paper_path, tmp_path):
    code = ("import sys\nsys.modules['distributed'] = None  # as if Dask were not installed\n"
            "from latency_model.cli import main\n"
            f"sys.exit(main(['table', {str(paper_path)!r}, '--scheduler', 'tcp://127.0.0.1:1', "
            f"'--out', {str(tmp_path)!r}]))")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert p.returncode == 2
    (line,) = p.stderr.splitlines()
    assert "--scheduler" in line and "latency_model[dask]" in line


def test_verbose_splits_the_run_at_its_progress_reports(paper_path, capsys):
    """``run(scenario, progress=f)`` calls ``f(t_now_s, t_end_s)`` every 0.5 s of simulated time;
    ``-v`` splits its stage times at the first and last call."""
    calls = []
    run(resolve(paper_path, {"flap.enabled": False}, 1.2), progress=lambda t, t_end: calls.append((t, t_end)))
    assert [t for t, _ in calls] == pytest.approx([0.5, 1.0, 1.25]) and {e for _, e in calls} == {1.25}
    assert cli.main(["-v", "run", str(paper_path), "--set", "flap.enabled=false", "--duration", "1.2"]) == 0
    err = capsys.readouterr().err
    assert all(f"latency-model: {s}" in err for s in ("build", "simulate", "analyse"))


def test_progress_bar_draws_simulated_seconds(monkeypatch):
    monkeypatch.setattr(cli, "PROGRESS_DELAY_S", 0.0)
    buf = io.StringIO()
    hook = cli._SimProgress(bar=True, file=buf)
    for t in (0.0, 5.0, 10.0):
        hook(t, 10.0)
    hook.close()
    assert "simulated" in buf.getvalue() and "/10.0 s" in buf.getvalue()  # tqdm throttles redraws
    assert hook.first <= hook.last
    quiet_buf = io.StringIO()
    silent = cli._SimProgress(bar=False, file=quiet_buf)
    silent(1.0, 2.0)
    silent.close()
    assert silent.first is not None and quiet_buf.getvalue() == ""


# -- check --------------------------------------------------------------------------------------------
def test_check_prints_one_ok_line_with_the_keys_and_the_duration(paper_path):
    p = run_cli("check", str(paper_path), "--set", "duration_s=2.5")
    assert p.returncode == 0 and p.stderr == ""
    resolved = resolve(paper_path, {"duration_s": 2.5}).model_dump(mode="json")
    assert p.stdout == f"OK: paper_2011 ({cli.count_keys(resolved)} keys, 2.5 s)\n"


def test_count_keys_counts_every_set_leaf_of_every_table_and_array_of_tables():
    scn = {"name": "x", "seed": 1, "rotor": {"rpm": 300.0, "rpm_profile": None, "blades": 3},
           "boards": [{"name": "a", "stations_in": [1.1, 1.9]}, {"name": "b", "stations_in": [6.85]}],
           "faults": [], "delay": {"crossover_hz": []}}
    assert cli.count_keys(scn) == 2 + 2 + 4 + 1 + 1  # an empty array is a value; None is not


def test_check_show_prints_toml_that_loads_back_to_the_same_scenario(paper_path, tmp_path):
    p = run_cli("check", str(paper_path), "--show", "--set", "uart.baud=230400")
    assert p.returncode == 0 and p.stderr.startswith("OK: paper_2011 (")
    assert "OK:" not in p.stdout  # stdout is a scenario file
    (tmp_path / "resolved.toml").write_text(p.stdout)
    expected = resolve(paper_path, {"uart.baud": 230400}).model_dump(mode="json")
    assert resolve(tmp_path / "resolved.toml").model_dump(mode="json") == expected


def test_check_show_json_is_the_resolved_scenario(paper_path):
    p = run_cli("check", str(paper_path), "--show", "--json")
    assert p.returncode == 0
    assert json.loads(p.stdout) == json.loads(json.dumps(resolve(paper_path).model_dump(mode="json")))


def test_check_json_without_show_is_one_error_line(paper_path):
    p = run_cli("check", str(paper_path), "--json")
    assert p.returncode == 2 and p.stdout == ""
    assert p.stderr.count("\n") == 1 and "give --show too" in p.stderr


def test_check_of_a_bad_scenario_is_not_ok(paper_path):
    p = run_cli("check", str(paper_path), "--set", "rotor.blades=0")
    assert p.returncode == 2 and "OK" not in p.stdout and "rotor.blades" in p.stderr


def test_run_out_loads_no_python_control(paper_path, tmp_path):
    """Writing a run's files (tables, equivalent model, figures) needs no python-control."""
    code = (f"from latency_model.cli import main\n"
            f"assert main(['-q', 'run', {str(paper_path)!r}, '--duration', '3', '--out', {str(tmp_path)!r}]) == 0")
    assert "control" not in loaded_after(code)
    assert (tmp_path / "bode.png").exists() and (tmp_path / "equivalent_model.py").exists()


class _Terminal(io.StringIO):
    """A stderr that says it is a terminal."""

    def isatty(self) -> bool:
        return True


@pytest.mark.parametrize("quiet", [False, True])
def test_budget_shows_its_probes_on_a_terminal_unless_quiet(paper_path, monkeypatch, capsys, quiet):
    err = _Terminal()
    monkeypatch.setattr(sys, "stderr", err)
    assert cli.main([*(["-q"] if quiet else []), "budget", str(paper_path), "--max-rpm"]) == 0
    shown = err.getvalue()
    if quiet:
        assert shown == ""
    else:
        assert "budget: probe rotor.rpm = " in shown and "[step " in shown


def test_no_progress_when_stderr_is_not_a_terminal(paper_path, monkeypatch):
    err = io.StringIO()
    monkeypatch.setattr(sys, "stderr", err)
    assert cli.main(["budget", str(paper_path), "--max-rpm"]) == 0
    assert err.getvalue() == ""


def test_run_out_says_what_it_writes(paper_path, tmp_path, monkeypatch):
    err = _Terminal()
    monkeypatch.setattr(sys, "stderr", err)
    assert cli.main(["run", str(paper_path), "--duration", "3", "--out", str(tmp_path)]) == 0
    shown = err.getvalue()
    for what in ("writing frames.csv and frames.parquet", "drawing timeline.png"):
        assert f"run --out: {what}" in shown
