"""The timing summary of a run: per-frame statistics, link use, the closed form's limits.

Three timing figures, three names (DESIGN.md §6.2): *hub busy* (trigger → the hub is free
for the next trigger; negative slack there is what makes an overrun), *cycle* (trigger →
the frame's last byte at the host) and *latency* (trigger → the estimate is available).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from ..closed_form import critical_path_byte_times, cycle_times


def _stats(x: pd.Series, keys=("mean", "min", "max", "p99")) -> dict:
    x = x.dropna().to_numpy(dtype=float)
    if x.size == 0:
        return {k: None for k in keys}
    out = {}
    for k in keys:
        if k == "p99":
            out[k] = float(np.percentile(x, 99))
        else:
            out[k] = float(getattr(np, k)(x))
    return out


def _link_utilization(link, t_end_s: float) -> float:
    """Wire time of the blocks that started within the run, over the run [-] (running
    counts of the link: every block, retained or not)."""
    return link.utilization(t_end_s)


def three_slacks(frames: pd.DataFrame) -> dict:
    """The smallest slack of each timing figure, over the frames that have a next trigger [s].

    For a taken frame k and the next trigger k+1 (taken or skipped) of the run:

    * ``hub``: trigger k+1 minus the instant the hub was free of frame k (``hub_done_s``).
      Negative exactly when trigger k+1 was an overrun: the hub skips a trigger that
      finds it busy (a hub free at the very instant of the trigger is a tie, 0).
    * ``cycle``: trigger k+1 minus frame k's last byte at the host (``host_frame_s``). It
      can be negative without an overrun: the next hub packet is not ready until the
      hub's A/D and packet build are done.
    * ``latency``: trigger k+1 minus frame k's estimate being available (``estimate_s``).

    None when no frame has a next trigger.
    """
    trig = frames["trigger_s"].to_numpy(dtype=float)
    nxt = np.append(trig[1:], np.nan)
    taken = ~frames["skipped"].to_numpy(dtype=bool)
    out = {}
    for key, col in (("hub", "hub_done_s"), ("cycle", "host_frame_s"), ("latency", "estimate_s")):
        v = (nxt - frames[col].to_numpy(dtype=float))[taken]
        v = v[np.isfinite(v)]
        out[key] = float(v.min()) if v.size else None
    return out


def summarize(model, frames: pd.DataFrame) -> dict:
    """The run's summary (plain JSON types). See the README for every key."""
    scn = model.scenario
    taken = frames[~frames["skipped"]]
    trig = frames["trigger_s"].to_numpy()
    if trig.size >= 2:
        frame_period = float(np.median(np.diff(trig)))
        frame_period_min = float(np.min(np.diff(trig)))
    else:
        frame_period = frame_period_min = scn.nominal_frame_period_s
    n_boards = len(model.board_layouts)
    unrelayed = model.hardware.hub.unrelayed  # on-board processing: replies the hub does not relay
    slip_bytes = model.hub_layout.n_bytes + sum(b.layout.n_bytes for b in model.hardware.boards
                                                if b.index not in unrelayed)
    links = link_entries(model, scn.duration_s)
    bus_bytes = sum(v["bytes_per_frame"] for k, v in links.items() if k != "slipring")
    sr_bits = model.slipring_timing.bits_per_byte
    # The mean trigger rate: with an integer-divided rev the intervals are not all equal
    # (the last of each rev takes the remainder), so 1/median would overstate it. Over
    # whole revs (first to last locked 1/rev sample) when there are two: a run that ends
    # inside a rev would leave out that rev's long last interval and overstate it too.
    edges = np.flatnonzero((frames["k_in_rev"].to_numpy() == 0) & frames["locked"].to_numpy(dtype=bool))
    if edges.size >= 2 and trig[edges[-1]] > trig[edges[0]]:
        samples_per_s = float(edges[-1] - edges[0]) / float(trig[edges[-1]] - trig[edges[0]])
    elif trig.size >= 2 and trig[-1] > trig[0]:
        samples_per_s = (trig.size - 1) / float(trig[-1] - trig[0])
    else:
        samples_per_s = 1.0 / frame_period if frame_period > 0 and math.isfinite(frame_period) else 0.0
    cycle = _stats(taken["cycle_s"], ("mean", "max"))
    latency = _stats(taken["latency_s"])
    hub_busy = _stats(taken["hub_done_s"] - taken["trigger_s"], ("mean", "max"))
    slacks = three_slacks(frames)
    cp = model.cycle_params()
    closed = cycle_times(cp)
    from ..budget.analytic import limits as steady_limits

    limits = steady_limits(model)
    cp_ideal = type(cp)(**ideal_params(cp))
    ideal = cycle_times(cp_ideal)
    adcs = [model.hub_adc] + list(model.board_adcs)
    names = ["hub"] + [b.name for b in scn.boards]
    board_age = {}
    for j, name in enumerate(names):
        col = f"adc_{name}_0_s"
        board_age[name] = _stats(taken[col] - taken["trigger_s"], ("mean", "max"))["mean"]

    def baud(lt):
        return {"requested": lt.baud.requested_baud, "actual": lt.baud.actual_baud,
                "error": lt.baud.error, "brg": lt.baud.brg, "brgh": lt.baud.brgh,
                "bits_per_byte": lt.bits_per_byte, "byte_s": lt.byte_s}

    same_baud = model.databus_timing.byte_s == model.slipring_timing.byte_s
    return {
        "scenario_name": scn.name,
        "seed": scn.seed,
        "duration_s": scn.duration_s,
        "frame_period_s": frame_period,
        "frame_period_min_s": frame_period_min,
        "samples_per_s": samples_per_s,
        "triggers": int(len(frames)),
        "frames": int(len(taken)),
        "frames_complete": int(taken["host_frame_s"].notna().sum()),
        "overruns": int(frames["skipped"].sum()),
        "bytes_per_frame": {"slipring": slip_bytes, "databus": bus_bytes},
        "slipring_bitrate_bps": slip_bytes * sr_bits * samples_per_s,
        "hub_busy_s": hub_busy,
        "hub_slack_s": slacks["hub"],
        "cycle_s": cycle,
        "cycle_slack_s": slacks["cycle"],
        "latency_s": latency,
        "latency_slack_s": slacks["latency"],
        "slack_s": slacks["hub"],
        "adc_skew_s": max(a.skew_s for a in adcs),
        "adc_start_after_trigger_s": board_age,
        "utilization": {"databus": _link_utilization(model.databus, scn.duration_s),
                        "slipring": _link_utilization(model.slipring, scn.duration_s)},
        "baud_actual": {"databus": baud(model.databus_timing), "slipring": baud(model.slipring_timing)},
        "critical_path": {
            "byte_times": critical_path_byte_times(model.hub_layout.n_bytes, scn.packets.command_bytes,
                                                   [lay.n_bytes for lay in model.board_layouts])
            if same_baud else None,
            "closed_form_cycle_s": closed.cycle_s,
            "wire_bound_cycle_s": ideal.cycle_s,
            # The same numbers as ``limits`` (and as ``latency-model budget``).
            "min_baud_bps": limits["min_baud_bps"],
            "min_baud_ideal_bps": limits["min_baud_ideal_bps"],
            "max_samples_per_rev": limits["max_samples_per_rev"],
        },
        "limits": limits,
        "links": links,
        "faults": {
            "collisions": int(sum(bus.collision_count for bus in model.buses.values())),
            "reply_timeouts": int(model.hub.timeouts),
            "frames_incomplete": int(model.host.frames_incomplete),
            "bad_packets": int(model.host.bad_packets),
            "short_revs": int(model.clock.short_revs),
            "lost_pulses": int(model.clock.lost_edges),
        },
        "bytes": {"slipring_sent": model.slipring.bytes_sent, "databus_sent": model.databus.bytes_sent,
                  "host": model.host.accounting},
        "scenario": scn.model_dump(mode="json"),
    }


def link_entries(model, t_end_s: float) -> dict:
    """One entry per link, each hub port's databus by its port name and ``slipring``:
    ``utilization`` [-] (wire time over the run), ``bytes_per_frame`` (of one undisturbed
    frame: on a port, the sample command, a request per board and the replies; on the
    slipring, the hub packet and every relayed reply) [byte], and ``dropped_bytes`` (relayed bytes
    the hub dropped on a full buffer; a databus has no buffer to overflow) [byte]."""
    hw = model.hardware
    cmd = hw.hub.command_bytes
    layouts = {b.name: b.layout for b in hw.boards}
    out = {}
    for port in hw.hub.ports:
        out[port.name] = {
            "utilization": _link_utilization(model.buses[port.name], t_end_s),
            "bytes_per_frame": int(cmd * (1 + len(port.boards)) + sum(layouts[n].n_bytes for n, *_ in port.boards)),
            "dropped_bytes": 0}
    out["slipring"] = {
        "utilization": _link_utilization(model.slipring, t_end_s),
        "bytes_per_frame": int(hw.hub.layout.n_bytes + sum(b.layout.n_bytes for b in hw.boards
                                                           if b.index not in hw.hub.unrelayed)),
        "dropped_bytes": int(model.hub.dropped_bytes)}
    return out


def ideal_params(cp) -> dict:
    """CycleParams fields with every processing latency zeroed."""
    return {**cp.__dict__, "isr_latency_s": 0.0, "packet_build_s": 0.0, "command_handling_s": 0.0,
            "turnaround_s": 0.0, "relay_latency_s": 0.0, "rx_latency_s": 0.0, "compute_s": 0.0}
