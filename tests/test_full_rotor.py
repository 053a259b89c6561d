"""The full rotor: 1-4 instrumented blades, on one shared databus or on one hub port per
blade, against a closed form written here, independently of the model (and of
``latency_model.closed_form``), to 1 ns; and random layouts (hypothesis) with the bus and
byte-accounting invariants.

Every blade carries two boards, a shaft board and a blade board, each with two 3-axis
accelerometers (the paper's pair). Hub packet: 4 preamble + 2 x (2 N + 2) samples + 2
timer + 1 check bytes; each reply: 4 preamble + 12 samples + 1 check + 4 end-of-packet
= 21 bytes; commands 4 bytes.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import latency_model as lm
from latency_model.runner import Model
from latency_model.scenario import from_dict

BAUD = 1_000_000.0
B = 10.0 / BAUD  # byte time, 8N1, ideal baud clock [s]
ISR, BUILD, HANDLE, TURN, RELAY = 1e-6, 5e-6, 10e-6, 5e-6, 1e-6
CONV = 3.0e-6 / 7
CMD, REPLY = 4, 21


def rotor(n_blades: int, layout: str, duration_s: float = 0.05, **hub) -> dict:
    boards = []
    for k in range(1, n_blades + 1):
        port = "databus" if layout == "one_bus" else f"port{k}"
        boards += [{"name": f"shaft{k}", "mount": "shaft", "blade": k, "stations_in": [1.1, 1.9], "port": port},
                   {"name": f"blade{k}", "mount": "blade", "blade": k, "stations_in": [6.85, 7.75], "port": port}]
    ports = [{"name": "databus"}] if layout == "one_bus" else [{"name": f"port{k}"} for k in range(1, n_blades + 1)]
    return {"duration_s": duration_s, "rotor": {"blades": n_blades}, "flap": {"enabled": False},
            "uart": {"baud": BAUD, "brg_mode": "exact"}, "hub": {"ports": ports, **hub}, "boards": boards,
            "timing": {"isr_latency_s": ISR, "packet_build_s": BUILD, "command_handling_s": HANDLE,
                       "bus_turnaround_s": TURN, "relay_latency_s": RELAY}}


def closed_form(n_blades: int, layout: str) -> dict:
    """Trigger-relative instants of one undisturbed cycle, from the protocol's description."""
    hub_bytes = 4 + 2 * (2 * n_blades + 2) + 2 + 1
    hub_busy = (2 * n_blades + 2) * CONV
    packet_end = ISR + hub_busy + BUILD + hub_bytes * B
    if layout == "one_bus":
        chains = [[n for k in range(1, n_blades + 1) for n in (f"shaft{k}", f"blade{k}")]]
    else:
        chains = [[f"shaft{k}", f"blade{k}"] for k in range(1, n_blades + 1)]
    reply_start, reply_end = {}, {}
    for chain in chains:
        t = packet_end            # every port starts polling at the hub packet's end
        last_reply = None
        for name in chain:
            ready = t + ISR
            if last_reply is not None:
                ready = max(ready, last_reply + TURN)
            req_end = ready + CMD * B
            reply_start[name] = req_end + max(HANDLE, TURN)
            reply_end[name] = reply_start[name] + REPLY * B
            last_reply = t = reply_end[name]
    slip_free = packet_end
    relay_end = {}
    if len(chains) == 1:          # one port: byte by byte, byte k ready one bus byte after it began
        for name in chains[0]:
            ready0 = reply_start[name] + B + RELAY
            start = max(ready0, slip_free)
            slip_free = relay_end[name] = max(start + (REPLY - 1) * B, ready0 + (REPLY - 1) * B) + B
    else:                         # store and forward, in the order the replies complete
        for name in sorted(reply_end, key=lambda n: reply_end[n]):
            start = max(reply_end[name] + RELAY, slip_free)
            slip_free = relay_end[name] = start + REPLY * B
    done = max(reply_end.values())
    return {"packet_end": packet_end, "reply_end": reply_end, "relay_end": relay_end, "cycle": slip_free,
            "hub_done": done, "slip_bytes": hub_bytes + 2 * n_blades * REPLY,
            "bus_bytes": {c[0]: CMD * (1 + len(c)) + REPLY * len(c) for c in chains}}


@pytest.mark.parametrize("layout", ["one_bus", "port_per_blade"])
@pytest.mark.parametrize("n_blades", [1, 2, 3, 4])
def test_cycle_equals_the_closed_form(n_blades, layout):
    res = lm.run(rotor(n_blades, layout))
    f = res.frames
    taken = f[~f["skipped"]]
    assert len(taken) > 5 and taken["host_frame_s"].notna().all()
    cf = closed_form(n_blades, layout)
    trig = taken["trigger_s"].to_numpy()
    ns = 1e-9
    np.testing.assert_allclose(taken["slipring_hub_packet_end_s"] - trig, cf["packet_end"], atol=ns, rtol=0)
    for name, t in cf["reply_end"].items():
        bus = "databus" if layout == "one_bus" else f"port{name[-1]}"
        # The frame columns of a board are named after the first port (the paper's databus).
        np.testing.assert_allclose(taken[f"databus_reply_{name}_end_s"] - trig, t, atol=ns, rtol=0, err_msg=bus)
        np.testing.assert_allclose(taken[f"slipring_relay_{name}_end_s"] - trig, cf["relay_end"][name],
                                   atol=ns, rtol=0)
    np.testing.assert_allclose(taken["cycle_s"], cf["cycle"], atol=ns, rtol=0)
    np.testing.assert_allclose(taken["hub_done_s"] - trig, cf["hub_done"], atol=ns, rtol=0)
    links = res.summary["links"]
    assert links["slipring"]["bytes_per_frame"] == cf["slip_bytes"]
    assert links["slipring"]["dropped_bytes"] == 0
    assert res.summary["faults"]["collisions"] == 0


def test_one_port_per_blade_moves_the_limit_to_the_slipring():
    one, many = closed_form(4, "one_bus"), closed_form(4, "port_per_blade")
    assert many["cycle"] < one["cycle"]
    # With a port per blade the slipring is busy without a gap from the first relayed reply to
    # the end of the frame: it is the binding link.
    first = min(many["reply_end"].values()) + RELAY
    assert many["cycle"] - first == pytest.approx(8 * REPLY * B, abs=1e-9)
    # On one bus the slipring idles between relays: the databus's sequential chain binds.
    assert one["cycle"] - (min(one["reply_end"].values()) - REPLY * B) > 8 * REPLY * B


def test_byte_relay_of_several_ports_is_refused():
    with pytest.raises(lm.ScenarioError, match="break framing"):
        lm.run(rotor(2, "port_per_blade", relay="byte"))


def test_a_slow_slipring_overflows_the_relay_buffer_and_counts_the_drops():
    d = rotor(2, "one_bus", duration_s=0.1, relay_buffer_bytes=8)
    d["links"] = {"slipring": {"baud": BAUD / 4}}
    res = lm.run(d)
    s = res.summary
    dropped = s["links"]["slipring"]["dropped_bytes"]
    assert dropped > 0
    acc = s["bytes"]["host"]
    model_sent = s["bytes"]["slipring_sent"]
    assert acc["received"] + 0 <= model_sent
    assert acc["received"] == acc["in_packets"] + acc["discarded"] + acc["buffered"]
    assert s["faults"]["bad_packets"] + acc["discarded"] > 0


# -- random layouts ---------------------------------------------------------------------
@st.composite
def layouts(draw):
    n_blades = draw(st.integers(1, 4))
    n_ports = draw(st.integers(1, n_blades))
    ports = [{"name": f"p{i}"} for i in range(n_ports)]
    boards = []
    for k in range(1, n_blades + 1):
        for mount in draw(st.sampled_from([("shaft", "blade"), ("blade",), ("shaft",)])):
            st_in = [1.1, 1.9] if mount == "shaft" else [6.85, 7.75]
            boards.append({"name": f"{mount}{k}", "mount": mount, "blade": k, "stations_in": st_in,
                           "axes": draw(st.integers(1, 3)), "port": f"p{draw(st.integers(0, n_ports - 1))}"})
    d = {"duration_s": 0.04, "rotor": {"blades": n_blades, "rpm": draw(st.sampled_from([200.0, 300.0]))},
         "flap": {"enabled": False}, "uart": {"baud": draw(st.sampled_from([460800.0, 1e6, 2e6]))},
         "hub": {"ports": ports}, "boards": boards,
         "timing": {"request_after": draw(st.sampled_from(["tx_complete", "fifo_loaded"]))}}
    return d


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(layouts())
def test_random_layouts_keep_the_bus_and_byte_invariants(d):
    m = Model(from_dict(d), keep_frames="all")
    m.run()
    # Half duplex: on every bus, blocks never overlap (chained polling keeps the bus free).
    for bus in m.buses.values():
        assert bus.collision_count == 0
        blocks = sorted(bus.log, key=lambda t: t.first_start_s)
        for a, b in zip(blocks, blocks[1:]):
            assert b.first_start_s >= a.last_end_s - 1e-15
    # Slipring: one talker, byte after byte; nothing relayed before it arrived.
    slip = sorted(m.slipring.log, key=lambda t: t.first_start_s)
    for a, b in zip(slip, slip[1:]):
        assert b.first_start_s >= a.last_end_s - 1e-15
    # Byte accounting: every byte the host received is in a packet, discarded or buffered,
    # and every byte sent is received or dropped or still on the wire at the end.
    acc = m.host.accounting
    assert acc["received"] == acc["in_packets"] + acc["discarded"] + acc["buffered"]
    assert acc["received"] <= m.slipring.bytes_sent
    assert m.hub.dropped_bytes == 0
    # Every taken frame that completed holds one packet of each board.
    n_taken = int(np.sum(np.asarray(m.frames.skipped[: m.frames.n]) == 0))
    assert m.host.frames_complete <= n_taken
    per_frame = m.hub_layout.n_bytes + sum(lay.n_bytes for lay in m.board_layouts)
    assert acc["in_packets"] == m.host.frames_complete * per_frame + _partial(m, per_frame)
    # Every undisturbed cycle (one that starts on idle links: no overrun, and the slipring
    # drained before the next trigger) is the closed form's (latency_model.closed_form).
    from latency_model.closed_form import cycle_times

    n = m.frames.n
    trig = np.asarray(m.frames.trigger_s[:n])
    host = np.asarray(m.frames.host_frame_s[:n])
    expected = cycle_times(m.cycle_params()).cycle_s
    if m.hub.overruns == 0 and n > 2 and expected < np.min(np.diff(trig)):
        ok = np.isfinite(host)
        np.testing.assert_allclose(host[ok] - trig[ok], expected + m.scenario.host.rx_latency_s, atol=1e-9, rtol=0)


def _partial(m, per_frame):
    """Bytes of good packets of a frame still being assembled at the end of the run."""
    fr = m.host.open_frame
    if fr is None:
        return 0
    return len(fr.hub) + sum(len(pkt) for pkt in fr.boards if pkt is not None)


def test_hub_timed_polling_sends_each_request_at_its_offset():
    d = rotor(2, "one_bus", polling="timed")
    offsets = [0.3e-3 + j * 0.35e-3 for j in range(4)]
    for b, o in zip(d["boards"], offsets):
        b["request_offset_s"] = o
    res = lm.run(d)
    taken = res.frames[~res.frames["skipped"]]
    trig = taken["trigger_s"].to_numpy()
    for b, o in zip(d["boards"], offsets):
        np.testing.assert_allclose(taken[f"databus_request_{b['name']}_start_s"] - trig, o + ISR, atol=1e-9, rtol=0)
        np.testing.assert_allclose(taken[f"databus_reply_{b['name']}_end_s"] - trig,
                                   o + ISR + CMD * B + HANDLE + REPLY * B, atol=1e-9, rtol=0)
    np.testing.assert_allclose(taken["hub_done_s"] - trig, offsets[-1] + ISR + CMD * B + HANDLE + REPLY * B,
                               atol=1e-9, rtol=0)
    assert res.summary["faults"]["collisions"] == 0 and taken["host_frame_s"].notna().all()


def test_hub_timed_polling_with_offsets_too_close_collides():
    d = rotor(2, "one_bus", polling="timed")
    for j, b in enumerate(d["boards"]):
        b["request_offset_s"] = 0.3e-3 + j * 0.1e-3
    res = lm.run(d)
    assert res.summary["faults"]["collisions"] > 0


def test_timed_polling_needs_every_offset():
    with pytest.raises(lm.ScenarioError, match="request_offset_s: required"):
        lm.run(rotor(1, "one_bus", polling="timed"))


# -- the multiblade estimate ----------------------------------------------------------
def four_blades_physics(duration_s=3.0, **over):
    d = rotor(4, "one_bus", duration_s=duration_s)
    d["flap"] = {"enabled": True}
    d["inputs"] = {"lateral_cyclic": {"kind": "chirp", "amplitude": 2.0, "f0_hz": 0.5, "f1_hz": 8.0,
                                      "duration_s": duration_s}}
    return lm.run(d, overrides=over)


@pytest.fixture(scope="module")
def four():
    return four_blades_physics()


def test_an_observer_per_blade_and_the_listener_hook():
    d = rotor(4, "one_bus", duration_s=0.3)
    d["flap"] = {"enabled": True}
    m = Model(from_dict(d))
    assert sorted(m.observers) == [1, 2, 3, 4]
    heard = []
    for o in m.observers.values():
        o.listeners.append(lambda t, blade, b, bd: heard.append((t, blade, b, bd)))
    m.run()
    for blade, o in m.observers.items():
        rec = o.rec
        ok = np.isfinite(rec["beta_hat_rad"])
        mine = [h for h in heard if h[1] == blade]
        assert len(mine) == int(ok.sum()) > 10
        np.testing.assert_array_equal([h[0] for h in mine], rec["estimate_s"][ok])
        np.testing.assert_array_equal([h[2] for h in mine], rec["beta_hat_rad"][ok])
        np.testing.assert_array_equal([h[3] for h in mine], rec["beta_dot_hat_rad_s"][ok])


def test_multiblade_summary_is_pinned_and_shows_the_coupling(four):
    mb = four.summary["multiblade"]
    for k in ("beta0", "beta1c", "beta1s", "betad"):
        assert {"r2", "rms_error_rad"} <= set(mb[k])
    assert {"tau_s", "coupling_deg"} <= set(mb["equivalent"]) and {"tau_s", "coupling_deg"} <= set(
        mb["equivalent_compensated"])
    assert mb["beta1s"]["r2"] > 0.95
    eq, comp = mb["equivalent"], mb["equivalent_compensated"]
    omega = 2 * math.pi * 300.0 / 60.0
    # A rotating-frame delay tau seen through the azimuth at the instant of use: a fixed-frame
    # delay plus a rotation of about Omega tau; the compensated transform removes the rotation.
    assert eq["coupling_deg"] == pytest.approx(math.degrees(omega * eq["tau_s"]), abs=1.5)
    assert abs(comp["coupling_deg"]) < 1.0
    assert comp["tau_s"] == pytest.approx(eq["tau_s"], rel=0.05)
    lat = four.summary["latency_s"]["mean"]
    assert lat < eq["tau_s"] < lat + 3 * four.summary["frame_period_s"]


def test_no_multiblade_entry_with_one_instrumented_blade():
    r = lm.run("scenarios/paper_2011.toml", duration_s=0.5)
    assert "multiblade" not in r.summary


def test_perfect_multiblade_estimate_before_the_hold():
    """With perfect sensors the multiblade reconstruction (before the filter and the hold) is
    the flap model's multiblade coordinates, from the first update with a measured rotor
    speed on (before it, the host has to assume Ω, and those updates are flagged)."""
    r = four_blades_physics(duration_s=1.5, **{"sensors.ideal_adc": True, "adc.sampling": "simultaneous"})
    rec = r.summary["multiblade"]["reconstruction"]
    assert set(rec) == {"beta0", "beta1c", "beta1s", "betad"}
    for k, v in rec.items():
        if v["relative_rms_error"] is None:  # βd: zero in this hover, to rounding
            assert v["rms_error_rad"] < 1e-12, k
        else:
            assert v["relative_rms_error"] <= 1e-9, k


# -- what-ifs and scenarios ---------------------------------------------------------------
def test_min_baud_rises_about_linearly_with_blades_on_one_bus():
    from latency_model.studies.whatif import min_baud, rotor_layout

    bauds = [min_baud(rotor_layout(n, "one_bus"), rel_tol=1e-3) for n in (1, 2, 3)]
    steps = np.diff(bauds)
    assert np.all(steps > 0)
    assert steps[1] == pytest.approx(steps[0], rel=0.1)


@pytest.mark.parametrize("name", ["four_blades_one_bus", "four_blades_two_ports"])
def test_full_rotor_scenarios_fit_their_cycle(name):
    r = lm.run(f"scenarios/{name}.toml", duration_s=0.5, overrides={"flap.enabled": False})
    s = r.summary
    assert s["overruns"] == 0 and s["faults"]["collisions"] == 0
    assert s["links"]["slipring"]["bytes_per_frame"] == 27 + 8 * REPLY
    assert all(v["dropped_bytes"] == 0 for v in s["links"].values())


# -- start-up and overruns --------------------------------------------------------------
def test_overruns_at_startup_are_flagged_not_reported_as_a_good_estimate():
    """4 blades on one bus at 256 kbaud overrun; the host's Omega before two
    1/rev toggles assumed 1/64-rev frames and was a third of the truth. Those updates are
    flagged and left out of the metrics, and the summary and the printout say the overruns
    corrupt the estimate."""
    from latency_model.studies.whatif import rotor_layout

    chirp = {"kind": "chirp", "amplitude": 2.0, "f0_hz": 0.5, "f1_hz": 8.0, "duration_s": 2.0}
    r = lm.run(rotor_layout(4, "one_bus", baud=256000.0, duration_s=2.0, base={"inputs": {"lateral_cyclic": chirp}}))
    s = r.summary
    assert s["overruns"] > 0
    st_ = s["startup"]
    assert st_["assumed_updates"] > 0 and st_["omega_known_from_s"] is not None
    assert st_["metrics_from_s"] >= st_["omega_known_from_s"] - s["frame_period_s"] * 4
    assert any("overruns" in w for w in s["warnings"])
    text = lm.format_summary(s)
    assert "WARNING" in text and "overruns" in text


def test_a_clean_run_has_no_warnings():
    r = lm.run("scenarios/paper_2011.toml", duration_s=1.0)
    assert r.summary["warnings"] == []
    assert r.summary["startup"]["omega_known_from_s"] is not None


def test_the_delay_table_carries_the_multiblade_equivalent():
    from latency_model.results import delay_row

    r = four_blades_physics(duration_s=1.5)
    row = delay_row(r.summary)
    mb = r.summary["multiblade"]
    assert row["tpp_tau_s"] == mb["equivalent"]["tau_s"]
    assert row["tpp_coupling_compensated_deg"] == mb["equivalent_compensated"]["coupling_deg"]
    assert abs(row["tpp_coupling_deg"]) > abs(row["tpp_coupling_compensated_deg"])
