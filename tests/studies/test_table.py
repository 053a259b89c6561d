"""Table and fault exports (studies.sweep.table.write_table_exports): each model named by its
configuration, rows that overrun or were not fitted offered no model, the recommended one
chosen by the stated rule, and model() taking a configuration's name."""

import csv
import importlib.util
import json
import re

import pandas as pd
import pytest
from conftest import PAPER, SCENARIOS
from table_rows import HOLD_S, PAPER_OWN, row

from latency_model import cli
from latency_model.delay.export import MAX_CONFIGURATION_CHARS, MAX_NAME_CHARS, configuration_names
from latency_model.scenario import read_mapping
from latency_model.studies.sweep.table import RECOMMENDATION_RULE_NO_OWN, own_configuration, write_table_exports


def load(path):
    spec = importlib.util.spec_from_file_location(f"em_{abs(hash(str(path)))}", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture
def table(tmp_path):
    rows = [row(230400, 48, 5.6087e-3), row(230400, 64, 6.9902e-3, overruns=1280),
            row(256000, 48, 5.2869e-3), row(256000, 64, 4.8067e-3), row(460800, 64, None, fitted=False),
            row(921600, 64, 4.2e-3, fitted=False, error="not fitted: t = 10.2 s is beyond\nthe record")]
    paths = write_table_exports(pd.DataFrame(rows), tmp_path, own=PAPER_OWN)
    return rows, paths, json.loads(paths[0].read_text())


def test_configuration_names():
    assert configuration_names([{"uart.baud": 256000, "clock.samples_per_rev": 64}, {"uart.baud": 230400.0},
                                {"rotor.rpm": -2.5e-5}, {"observer.gains": "critical"}, {"sensors.ideal_adc": True},
                                {"rotor.rpm": 297.5, "rotor.blades": 4}, {}]) == [
        "uart_baud_256000__spr_64", "uart_baud_230400", "rpm_m2p5em05", "observer_gains_critical",
        "sensors_ideal_adc_true", "rpm_297p5__blades_4", "scenario"]


def test_configuration_names_are_unique_safe_and_short():
    configs = [{"uart.baud": b, "clock.samples_per_rev": s, "rotor.rpm": r}
               for b in (230400, 921600) for s in (32, 128) for r in (250.0, 337.5)]
    configs += [{"rotor.rpm": 300}, {"rotor.rpm": 300.0}, {"rotor.rpm": 300}]   # equal names, and a repeat
    names = configuration_names(configs)
    assert len(set(names)) == len(names)
    for n in names:
        assert re.fullmatch(r"[a-z][a-z0-9_]*", n) and len(n) <= MAX_CONFIGURATION_CHARS
        assert len(n + "_continuous_pade3_max_phase_error_deg") <= 63   # MATLAB's namelengthmax
    assert MAX_CONFIGURATION_CHARS + len("_continuous") == MAX_NAME_CHARS
    # too long for a name with its suffixes: cut, with a hash of the settings
    assert re.fullmatch(r"uart_baud_230400__[0-9a-f]{6}", names[0])
    assert names[-3:] != ["rpm_300"] * 3 and all(re.fullmatch(r"rpm_300__[0-9a-f]{6}", n) for n in names[-3:])
    assert configuration_names(configs) == names   # the same settings, the same names


def test_rows_that_overrun_or_were_not_fitted_are_offered_no_model(table):
    _, _, data = table
    confs = data["configurations"]
    assert list(confs) == ["uart_baud_230400__spr_48", "uart_baud_230400__spr_64", "uart_baud_256000__spr_48",
                           "uart_baud_256000__spr_64", "uart_baud_460800__spr_64", "uart_baud_921600__spr_64"]
    assert [c["row"] for c in confs.values()] == list(range(6))
    assert {n for n, c in confs.items() if c["offered"]} == {"uart_baud_230400__spr_48", "uart_baud_256000__spr_48",
                                                              "uart_baud_256000__spr_64"}
    assert confs["uart_baud_230400__spr_64"]["excluded"] == "overruns: 1280 triggers skipped (slack -85.9 us)"
    assert confs["uart_baud_460800__spr_64"]["excluded"] == ("not fitted: no recommended model (no delay fit "
                                                             "in this run)")
    assert confs["uart_baud_921600__spr_64"]["excluded"] == ("not fitted: not fitted: t = 10.2 s is beyond the "
                                                             "record")
    assert confs["uart_baud_256000__spr_64"]["values"] == PAPER_OWN
    assert set(data["models"]) == {f"{c}_{form}" for c, v in confs.items() if v["offered"]
                                   for form in ("continuous", "discrete")}
    for name, m in data["models"].items():
        c = confs[m["configuration"]]
        assert c["models"][m["simulation"]] == name and m["configuration_values"] == c["values"]


def test_the_scenario_own_configuration_is_recommended_by_the_stated_rule(table):
    rows, paths, data = table
    assert data["recommended"] == "uart_baud_256000__spr_64_continuous"
    assert data["recommended_configuration"] == "uart_baud_256000__spr_64"
    assert data["recommendation_rule"] == (
        "among the configurations with a fitted model and no overrun, the scenario's own configuration "
        "(uart.baud = 256000, clock.samples_per_rev = 64) if it is one of them, else the one with the smallest "
        "recommended tau (continuous form, hold included; the first in table order on a tie)")
    assert data["models"]["uart_baud_256000__spr_64_continuous"]["tau_s"] == rows[3]["recommended_tau_s"]
    assert data["models"]["uart_baud_256000__spr_64_discrete"]["tau_s"] == pytest.approx(4.8067e-3 - HOLD_S)
    mod = load(paths[1])
    assert mod.RECOMMENDATION_RULE == data["recommendation_rule"]
    assert f"equivalent_model_rule = '{data['recommendation_rule'].replace(chr(39), chr(39) * 2)}';" in \
        paths[2].read_text()


@pytest.mark.parametrize("own, expected", [
    (None, "uart_baud_256000__spr_64"),                                          # no preference: smallest tau
    ({"uart.baud": 230400, "clock.samples_per_rev": 64}, "uart_baud_256000__spr_64"),   # own overruns
    ({"uart.baud": 256000, "clock.samples_per_rev": 48}, "uart_baud_256000__spr_48"),   # own, not smallest
])
def test_without_its_own_configuration_the_smallest_tau_is_recommended(tmp_path, own, expected):
    rows = [row(230400, 48, 5.6087e-3), row(230400, 64, 4.0e-3, overruns=3), row(256000, 48, 5.2869e-3),
            row(256000, 64, 4.8067e-3)]
    data = json.loads(write_table_exports(pd.DataFrame(rows), tmp_path, own=own)[0].read_text())
    assert data["recommended_configuration"] == expected
    if own is None:
        assert data["recommendation_rule"] == RECOMMENDATION_RULE_NO_OWN


def test_a_tie_goes_to_the_first_row(tmp_path):
    rows = [row(256000, 48, 5e-3), row(256000, 64, 5e-3)]
    data = json.loads(write_table_exports(pd.DataFrame(rows), tmp_path)[0].read_text())
    assert data["recommended_configuration"] == "uart_baud_256000__spr_48"


def test_nothing_is_written_when_no_configuration_is_offered(tmp_path):
    rows = [row(230400, 64, 6.9e-3, overruns=1280), row(460800, 64, None, fitted=False)]
    assert write_table_exports(pd.DataFrame(rows), tmp_path, own=PAPER_OWN) == []
    assert list(tmp_path.iterdir()) == []


def test_model_takes_the_configuration_name(table):
    _, paths, data = table
    mod = load(paths[1])
    rec = mod.uart_baud_256000__spr_64_continuous_pade3
    assert mod.model("uart_baud_256000__spr_64") is rec
    assert mod.model("uart_baud_256000__spr_64", simulation="continuous") is rec
    assert mod.model("uart_baud_256000__spr_64", 1, simulation="discrete") is mod.uart_baud_256000__spr_64_discrete_pade1
    # the forms a model name took before: the model's own name, the recommended one, a simulation, a row
    assert mod.model("uart_baud_256000__spr_64_continuous") is rec and mod.model() is rec
    assert mod.model("continuous") is rec and mod.model(simulation="discrete") is mod.model("discrete")
    assert mod.model("discrete") is mod.uart_baud_256000__spr_64_discrete_pade3
    assert mod.model("row2_continuous", 2) is mod.uart_baud_256000__spr_48_continuous_pade2
    assert mod.CONFIGURATIONS["uart_baud_230400__spr_64"] == {"uart.baud": 230400, "clock.samples_per_rev": 64}
    assert mod.UART_BAUD_256000__SPR_64_CONTINUOUS_VALUES == PAPER_OWN
    assert mod.RECOMMENDED_CONFIGURATION == "uart_baud_256000__spr_64"
    f = [0.5, 2.0, 10.0]
    assert list(mod.exact_response("uart_baud_256000__spr_64", f)) == list(
        mod.exact_response("uart_baud_256000__spr_64_continuous", f))
    with pytest.raises(ValueError, match=r"offered no model \(overruns: 1280 triggers skipped"):
        mod.model("uart_baud_230400__spr_64")
    with pytest.raises(ValueError, match="name="):
        mod.model("uart_baud_256000__spr_64_continuous", simulation="discrete")
    with pytest.raises(ValueError, match="name="):
        mod.model("row1_continuous")   # an excluded row has no model
    with pytest.raises(ValueError, match="pade_order"):
        mod.model("uart_baud_256000__spr_64", 4)


_M_CELL = re.compile(r"^(\w+)_values = \{(.*)\};", re.M)


def test_matlab_file_carries_the_settings_and_the_exclusions(table):
    _, paths, data = table
    text = paths[2].read_text()
    cells = dict(_M_CELL.findall(text))
    assert cells["uart_baud_256000__spr_64_continuous"] == "'uart.baud', 256000; 'clock.samples_per_rev', 64"
    assert set(cells) == set(data["models"])
    assert "equivalent_model_recommended = 'uart_baud_256000__spr_64_continuous';" in text
    assert "equivalent_model_recommended_configuration = 'uart_baud_256000__spr_64';" in text
    assert ("equivalent_model_excluded = {'uart_baud_230400__spr_64', 'overruns: 1280 triggers skipped "
            "(slack -85.9 us)'; ") in text
    for name in data["models"]:
        assert f"{name}_configuration = '{data['models'][name]['configuration']}';" in text


def test_own_configuration_reads_the_file_then_the_defaults():
    base = read_mapping(PAPER)
    assert own_configuration(base, ["uart.baud", "clock.samples_per_rev"]) == PAPER_OWN
    assert "isr_latency_s" not in base["timing"]   # not in the file: the resolved scenario's default
    assert own_configuration(base, ["observer.gains", "timing.isr_latency_s"]) == {
        "observer.gains": "paper", "timing.isr_latency_s": 1e-6}
    assert own_configuration(base, ["boards.1.stations_in.0"]) == {"boards.1.stations_in.0": 6.85}
    assert own_configuration(base, ["boards.7.mount"]) is None
    assert own_configuration(base, []) == {}


def test_the_shipped_table_exports_named_models(tmp_path):
    """``latency-model table`` on the paper's rig: 230.4 kbaud at 64/rev overruns and is offered no
    model; the rig's own 256 kbaud, 64/rev is recommended, and model() takes its name."""
    out = tmp_path / "t"
    code = cli.main(["table", str(PAPER), "--vary", "uart.baud=230400,256000", "--vary",
                     "clock.samples_per_rev=48,64", "--duration", "8", "--workers", "2", "--out", str(out), "-q"])
    assert code == 0
    rows = json.loads((out / "delay_table.json").read_text())
    data = json.loads((out / "equivalent_model.json").read_text())
    confs = data["configurations"]
    assert list(confs) == ["uart_baud_230400__spr_48", "uart_baud_230400__spr_64", "uart_baud_256000__spr_48",
                           "uart_baud_256000__spr_64"]
    for (name, c), r in zip(confs.items(), rows):
        assert c["values"] == {"uart.baud": r["uart.baud"], "clock.samples_per_rev": r["clock.samples_per_rev"]}
        assert c["offered"] == (r["overruns"] == 0)
        if c["offered"]:
            assert data["models"][f"{name}_continuous"]["tau_s"] == r["recommended_tau_s"]
    assert rows[1]["overruns"] > 0 and confs["uart_baud_230400__spr_64"]["excluded"].startswith("overruns: ")
    assert data["recommended"] == "uart_baud_256000__spr_64_continuous"
    mod = load(out / "equivalent_model.py")
    assert mod.model("uart_baud_256000__spr_64") is mod.uart_baud_256000__spr_64_continuous_pade3


def test_fault_exports_name_the_runs_and_recommend_the_baseline(tmp_path):
    out = tmp_path / "f"
    code = cli.main(["faults", str(SCENARIOS / "faults_dead_outboard.toml"), "--duration", "6", "--set",
                     "faults.0.start_s=2.5", "--out", str(out), "-q"])
    assert code == 0
    with open(out / "delay_table.csv", newline="") as f:
        table = list(csv.DictReader(f))
    data = json.loads((out / "equivalent_model.json").read_text())
    assert [t["run"] for t in table] == ["baseline", "faulted"]
    assert list(data["configurations"]) == ["run_baseline", "run_faulted"]
    assert data["configurations"]["run_baseline"]["values"] == {"run": "baseline"}
    assert data["recommended"] == "run_baseline_continuous"
    assert data["recommendation_rule"].startswith("among the configurations with a fitted model and no overrun, "
                                                  "the baseline run (the scenario without its [[faults]])")
    for c, t in zip(data["configurations"].values(), table):
        if c["offered"]:
            assert data["models"][c["models"]["continuous"]]["tau_s"] == float(t["recommended_tau_s"])


def test_bad_configurations_are_refused(tmp_path):
    from latency_model.delay.export import Configuration, EquivalentModel, write_exports

    m = EquivalentModel(kind="pure_delay", tau_s=4.8e-3, sigma_s=None, simulation="continuous")
    ok = Configuration(values={"uart.baud": 256000}, row=0, models={"continuous": "a_continuous"})
    models = {"a_continuous": m}
    cases = [
        (dict(configurations={"a": ok}, rule=""), "rule"),
        (dict(configurations={"a": ok, "b": ok}, rule="r"), "no other configuration"),
        (dict(configurations={"A": ok}, rule="r"), "configurations key"),
        (dict(configurations={"a": Configuration(values={}, row=0, excluded="overruns: 3")}, rule="r"),
         "belong to no configuration"),
        (dict(configurations={"a": Configuration(values={}, row=0, models={"discrete": "a_continuous"})},
              rule="r"), "simulation 'discrete'"),
    ]
    for kwargs, message in cases:
        with pytest.raises(ValueError, match=re.escape(message)):
            write_exports(models, tmp_path, recommended="a_continuous", **kwargs)
    for kwargs, field in [(dict(values={}, row=0, models={}, excluded=""), "models"),
                          (dict(values={}, row=0, models={"continuous": "x"}, excluded="overruns"), "models"),
                          (dict(values={}, row=-1, models={}, excluded="x"), "row"),
                          (dict(values={"k": float("nan")}, row=0, models={}, excluded="x"), "values['k']"),
                          (dict(values={}, row=0, models={"hybrid": "x"}), "models"),
                          (dict(values={}, row=0, models={}, excluded="two\nlines"), "excluded")]:
        with pytest.raises(ValueError) as e:
            Configuration(**kwargs)
        assert str(e.value).startswith(field)
    assert list(tmp_path.iterdir()) == []
