"""On-board processing: the observer on the blade board.

The blade board hears the shaft board's reply on the shared databus, takes the shaft
accelerometers from it, measures Ω from the hub's rev-start flag, runs the observer
(``observer_cycles`` dsPIC cycles at ``fcy_hz``) and replies with β, β̇ as 16-bit fixed
point: 4 preamble + 2 × 2 + 1 check + 4 end-of-packet = 13 bytes. The hub relays only
that reply. The closed form below is written here, from that description.
"""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path

import numpy as np
import pytest

import latency_model as lm
from latency_model import packets as pk
from latency_model.runner import Model
from latency_model.scenario import ScenarioError, from_dict
from latency_model.studies.whatif import min_baud

ROOT = Path(__file__).resolve().parents[2]
ONBOARD = ROOT / "scenarios" / "onboard_processing.toml"

BAUD = 1_000_000.0
B = 10.0 / BAUD
ISR, BUILD, HANDLE, TURN, RELAY = 1e-6, 5e-6, 10e-6, 5e-6, 1e-6
CONV = 3.0e-6 / 7
CMD, REPLY, EST = 4, 21, 13


def one_blade(onboard: bool, cycles: int = 2000, fcy: float = 36.8e6, duration_s: float = 0.05) -> dict:
    blade = {"name": "blade1", "mount": "blade", "blade": 1, "stations_in": [6.85, 7.75]}
    if onboard:
        blade.update(onboard_observer=True, observer_cycles=cycles, fcy_hz=fcy)
    return {"duration_s": duration_s, "rotor": {"blades": 1}, "flap": {"enabled": False},
            "uart": {"baud": BAUD, "brg_mode": "exact"},
            "boards": [{"name": "shaft1", "mount": "shaft", "blade": 1, "stations_in": [1.1, 1.9]}, blade],
            "timing": {"isr_latency_s": ISR, "packet_build_s": BUILD, "command_handling_s": HANDLE,
                       "bus_turnaround_s": TURN, "relay_latency_s": RELAY}}


def closed_form(compute_s: float) -> dict:
    """Trigger-relative instants of the on-board cycle (one bus, byte relay)."""
    hub_bytes = 4 + 2 * 4 + 2 + 1
    packet_end = ISR + 4 * CONV + BUILD + hub_bytes * B
    shaft_start = packet_end + ISR + CMD * B + max(HANDLE, TURN)
    shaft_end = shaft_start + REPLY * B
    req_end = max(shaft_end + ISR, shaft_end + TURN) + CMD * B
    blade_start = max(req_end + max(HANDLE, TURN), shaft_end + ISR + compute_s)
    blade_end = blade_start + EST * B
    ready0 = blade_start + B + RELAY
    start = max(ready0, packet_end)
    relay_end = max(start + (EST - 1) * B, ready0 + (EST - 1) * B) + B
    return {"packet_end": packet_end, "shaft_end": shaft_end, "blade_end": blade_end, "relay_end": relay_end,
            "slip_bytes": hub_bytes + EST, "bus_bytes": 3 * CMD + REPLY + EST}


def test_estimate_packet_layout_and_fixed_point():
    lay = pk.estimate_layout("blade1", 2)
    assert lay.n_bytes == 13
    raw = lay.encode(pk.encode_estimate(0.1, -2.5))
    assert lay.check_ok(raw)
    b, bd = pk.decode_estimate(lay.decode(raw)[0])
    assert abs(b - 0.1) <= pk.BETA_LSB_RAD / 2 and abs(bd + 2.5) <= pk.BETA_DOT_LSB_RAD_S / 2
    assert pk.encode_estimate(5.0, -100.0) == [32767, -32767]  # saturates, never the no-estimate code
    assert all(np.isnan(pk.decode_estimate(pk.encode_estimate(float("nan"), 0.0))))


@pytest.mark.parametrize("cycles", [0, 2000, 20000])
def test_cycle_equals_the_closed_form(cycles):
    fcy = 36.8e6
    res = lm.run(one_blade(True, cycles, fcy))
    f = res.frames
    taken = f[~f["skipped"]]
    assert len(taken) > 5 and taken["host_frame_s"].notna().all()
    cf = closed_form(cycles / fcy)
    trig = taken["trigger_s"].to_numpy()
    ns = 1e-9
    np.testing.assert_allclose(taken["slipring_hub_packet_end_s"] - trig, cf["packet_end"], atol=ns, rtol=0)
    np.testing.assert_allclose(taken["databus_reply_shaft1_end_s"] - trig, cf["shaft_end"], atol=ns, rtol=0)
    np.testing.assert_allclose(taken["databus_reply_blade1_end_s"] - trig, cf["blade_end"], atol=ns, rtol=0)
    np.testing.assert_allclose(taken["slipring_relay_blade1_end_s"] - trig, cf["relay_end"], atol=ns, rtol=0)
    assert taken["slipring_relay_shaft1_end_s"].isna().all()  # heard by the blade board, not relayed
    np.testing.assert_allclose(taken["cycle_s"], cf["relay_end"], atol=ns, rtol=0)
    links = res.summary["links"]
    assert links["slipring"]["bytes_per_frame"] == cf["slip_bytes"]
    assert links["databus"]["bytes_per_frame"] == cf["bus_bytes"]
    assert res.summary["faults"]["collisions"] == 0


def test_bytes_per_frame_drop():
    host = lm.run(one_blade(False)).summary["links"]
    onb = lm.run(one_blade(True)).summary["links"]
    # slipring: 15 + 21 + 21 = 57 -> 15 + 13 = 28; databus: 3 x 4 + 2 x 21 = 54 -> 12 + 21 + 13 = 46.
    assert (host["slipring"]["bytes_per_frame"], onb["slipring"]["bytes_per_frame"]) == (57, 28)
    assert (host["databus"]["bytes_per_frame"], onb["databus"]["bytes_per_frame"]) == (54, 46)


def _paper(onboard: bool, **over) -> dict:
    d = tomllib.loads(ONBOARD.read_text())
    d["boards"][1]["onboard_observer"] = onboard
    d.update(over)
    return d


def test_ideal_estimate_matches_the_host_side_observer_to_the_fixed_point_resolution():
    runs = {}
    for onboard in (False, True):
        d = _paper(onboard, duration_s=1.0)
        d["sensors"] = {**d.get("sensors", {}), "ideal_adc": True}
        d["adc"] = {**d["adc"], "sampling": "simultaneous"}
        m = Model(from_dict(d))
        got = []
        m.observer.listeners.append(lambda t, blade, b, bd: got.append((t, b, bd)))
        m.run()
        runs[onboard] = ({k: v.copy() for k, v in m.observer.rec.items()}, got)
    (h, hl), (o, ol) = runs[False], runs[True]
    assert np.array_equal(h["frame"], o["frame"]) and len(ol) == len(hl) > 300
    np.testing.assert_array_equal(h["omega_meas_rad_s"], o["omega_meas_rad_s"])
    np.testing.assert_array_equal(h["dt_s"], o["dt_s"])
    ok = ~np.isnan(h["beta_hat_rad"])
    assert np.max(np.abs(h["beta_hat_rad"][ok] - o["beta_hat_rad"][ok])) <= pk.BETA_LSB_RAD / 2 * (1 + 1e-9)
    assert np.max(np.abs(h["beta_dot_hat_rad_s"][ok] - o["beta_dot_hat_rad_s"][ok])) <= \
        pk.BETA_DOT_LSB_RAD_S / 2 * (1 + 1e-9)
    # The listeners get the decoded values, at the host's availability instant, earlier on board.
    np.testing.assert_array_equal([x[1] for x in ol], o["beta_hat_rad"][ok])
    assert np.all(o["estimate_s"][ok] < h["estimate_s"][ok])


def test_min_baud_drops():
    host = min_baud(_paper(False), rel_tol=1e-3)
    onb = min_baud(_paper(True), rel_tol=1e-3)
    assert 230_400 < host < 256_000
    # The cycle is sequential: hub packet, request, shaft reply (still on the bus), request,
    # estimate reply (+1 relayed byte): 23 + 4 + 21 + 4 + 13 + 1 = 66 byte times for 74, with
    # the 54 us of compute hidden behind the second request: about -11 %.
    assert 0.85 * host < onb < 0.92 * host


def test_scenario_runs_and_is_checked():
    r = lm.run(ONBOARD, duration_s=1.0)
    s = r.summary
    assert s["overruns"] == 0 and s["links"]["slipring"]["bytes_per_frame"] == 23 + 13
    d = _paper(True)
    d["boards"][0], d["boards"][1] = d["boards"][1], d["boards"][0]  # computing board polled first
    with pytest.raises((ScenarioError, ValueError)):
        from_dict(d)
    d = _paper(True)
    d["boards"][0]["onboard_observer"] = True  # shaft-mounted
    with pytest.raises((ScenarioError, ValueError)):
        from_dict(copy.deepcopy(d))


@pytest.mark.parametrize("layout", ["one_bus", "port_per_blade"])
def test_several_blades_on_board(layout):
    from latency_model.studies.whatif import rotor_layout
    d = rotor_layout(2, layout, baud=10e6, duration_s=0.05)
    d["uart"]["brg_mode"] = "exact"
    d["flap"] = {"enabled": False}
    for b in d["boards"]:
        b["onboard_observer"] = b["mount"] == "blade"
    s = lm.run(d).summary
    # The hub's reply watchdog allows the compute time (54 us > 32 byte times at 10 Mbaud).
    assert s["overruns"] == 0 and s["faults"]["collisions"] == 0
    # hub packet 4 + 2 x 6 + 2 + 1 = 19, plus 13 per blade; each port: commands and replies.
    assert s["links"]["slipring"]["bytes_per_frame"] == 19 + 2 * 13
    per_port = 4 + 2 * 4 + 21 + 13
    if layout == "one_bus":
        assert s["links"]["databus"]["bytes_per_frame"] == 4 + 4 * 4 + 2 * (21 + 13)
    else:
        assert s["links"]["port1"]["bytes_per_frame"] == per_port


@pytest.mark.parametrize("fault", [
    {"kind": "host_overload", "target": "host", "value": 0.004, "start_s": 0.5, "duration_s": 1.0},
    {"kind": "board_corrupt", "target": "outboard", "rate": 0.01, "start_s": 0.5, "duration_s": 1.0},
])
def test_faults_that_cost_estimates_leave_them_without_a_truth_at_availability(fault):
    """An on-board estimate the host never published has no availability instant: its truth at
    availability is NaN, the run's results are still made, and the bytes still balance."""
    r = lm.run(ONBOARD, overrides={"faults": [fault]}, duration_s=2.5)
    tr = r.trace_table
    lost = ~np.isfinite(tr["estimate_s"])
    assert lost.any()
    assert np.isnan(tr["beta_true_at_estimate_rad"][lost]).all()
    assert np.isfinite(tr["beta_true_at_estimate_rad"][~lost]).all()
    assert r.summary["bytes"]["balanced"]
