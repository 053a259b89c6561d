"""The timing summary of a run: per-frame statistics, link use, the closed form's limits.

Three timing figures, three names (DESIGN.md §6.2): *hub busy* (trigger → the hub is free
for the next trigger; negative slack there is what makes an overrun), *cycle* (trigger →
the frame's last byte at the host) and *latency* (trigger → the estimate is available).
"""

from __future__ import annotations

import math

import numpy as np

from latency_model.closed_form import critical_path_byte_times, cycle_times
from latency_model.components.host import DROPPED_STALE
from latency_model.limits import CycleBasis
from latency_model.limits import limits as steady_limits
from latency_model.records import column as _col
from latency_model.results.summary import TimingSummary


def _stats(x, keys=("mean", "min", "max", "p99")) -> dict:
    x = np.asarray(x, dtype=float)
    x = x[~np.isnan(x)]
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


def three_slacks(frames) -> dict:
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
    trig = _col(frames, "trigger_s").astype(float, copy=False)
    nxt = np.append(trig[1:], np.nan)
    taken = ~_col(frames, "skipped").astype(bool, copy=False)
    out = {}
    for key, col in (("hub", "hub_done_s"), ("cycle", "host_frame_s"), ("latency", "estimate_s")):
        v = (nxt - _col(frames, col).astype(float, copy=False))[taken]
        v = v[np.isfinite(v)]
        out[key] = float(v.min()) if v.size else None
    return out


def cycle_basis(model) -> CycleBasis:
    """The closed-form basis of a built model's cycle (:class:`~latency_model.limits.CycleBasis`).

    Parameters
    ----------
    model : Model
        A built (not necessarily run) model.

    Returns
    -------
    CycleBasis
        Its cycle parameters and bits per byte, at the scenario's budget speed.
    """
    return CycleBasis.for_scenario(model.scenario, model.cycle_params(), bits_databus=model.databus_timing.bits_per_byte,
                                   bits_slipring=model.slipring_timing.bits_per_byte)


def summarize(model, frames) -> TimingSummary:
    """The run's summary (plain JSON types). See the README for every key.

    Parameters
    ----------
    model : Model
        The finished run (links, hub, host, clock and the scenario it was built from).
    frames : ColumnTable or pandas.DataFrame
        Its frames table (:func:`latency_model.records.frame_columns`, or its DataFrame).

    Returns
    -------
    dict
        Counts [-], times [s], rates [Hz] and [baud], byte counts [bytes] and the
        closed-form ``limits`` (:func:`latency_model.limits.limits`); the scenario itself
        under ``scenario``. Statistics over no frame are None.
    """
    scn = model.scenario
    taken = ~_col(frames, "skipped").astype(bool, copy=False)
    trig = _col(frames, "trigger_s")
    if trig.size >= 2:
        frame_period = float(np.median(np.diff(trig)))
        frame_period_min = float(np.min(np.diff(trig)))
    else:
        frame_period = frame_period_min = scn.nominal_frame_period_s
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
    edges = np.flatnonzero((_col(frames, "k_in_rev") == 0) & _col(frames, "locked").astype(bool, copy=False))
    if edges.size >= 2 and trig[edges[-1]] > trig[edges[0]]:
        samples_per_s = float(edges[-1] - edges[0]) / float(trig[edges[-1]] - trig[edges[0]])
    elif trig.size >= 2 and trig[-1] > trig[0]:
        samples_per_s = (trig.size - 1) / float(trig[-1] - trig[0])
    else:
        samples_per_s = 1.0 / frame_period if frame_period > 0 and math.isfinite(frame_period) else 0.0
    trig_taken = trig[taken]
    cycle = _stats(_col(frames, "cycle_s")[taken], ("mean", "max"))
    latency = _stats(_col(frames, "latency_s")[taken])
    hub_busy = _stats(_col(frames, "hub_done_s")[taken] - trig_taken, ("mean", "max"))
    slacks = three_slacks(frames)
    cp = model.cycle_params()
    closed = cycle_times(cp)

    limits = steady_limits(cycle_basis(model), scn)
    cp_ideal = type(cp)(**ideal_params(cp))
    ideal = cycle_times(cp_ideal)
    adcs = [model.hub_adc] + list(model.board_adcs)
    names = ["hub"] + [b.name for b in scn.boards]
    board_age = {}
    for j, name in enumerate(names):
        col = f"adc_{name}_0_s"
        board_age[name] = _stats(_col(frames, col)[taken] - trig_taken, ("mean", "max"))["mean"]

    def baud(lt):
        return {"requested": lt.baud.requested_baud, "actual": lt.baud.actual_baud,
                "error": lt.baud.error, "brg": lt.baud.brg, "brgh": lt.baud.brgh,
                "bits_per_byte": lt.bits_per_byte, "byte_s": lt.byte_s}

    same_baud = model.databus_timing.byte_s == model.slipring_timing.byte_s
    return TimingSummary(
        scenario_name=scn.name,
        seed=scn.seed,
        duration_s=scn.duration_s,
        frame_period_s=frame_period,
        frame_period_min_s=frame_period_min,
        samples_per_s=samples_per_s,
        triggers=int(len(frames)),
        frames=int(taken.sum()),
        frames_complete=int((~np.isnan(_col(frames, "host_frame_s")[taken])).sum()),
        frames_dropped=int((_col(frames, "host_status")[taken] == DROPPED_STALE).sum()),
        overruns=int(_col(frames, "skipped").sum()),
        timeouts=int(model.hub.timeouts),
        bytes_per_frame={"slipring": slip_bytes, "databus": bus_bytes},
        slipring_bitrate_bps=slip_bytes * sr_bits * samples_per_s,
        hub_busy_s=hub_busy,
        hub_slack_s=slacks["hub"],
        cycle_s=cycle,
        cycle_slack_s=slacks["cycle"],
        latency_s=latency,
        latency_slack_s=slacks["latency"],
        slack_s=slacks["hub"],
        adc_skew_s=max(a.skew_s for a in adcs),
        adc_start_after_trigger_s=board_age,
        utilization={"databus": _link_utilization(model.databus, scn.duration_s),
                     "slipring": _link_utilization(model.slipring, scn.duration_s)},
        baud_actual={"databus": baud(model.databus_timing), "slipring": baud(model.slipring_timing)},
        critical_path={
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
        limits=limits,
        links=links,
        faults={
            **({"line": {name: dict(link.fault_counts) for name, link in
                         [*model.buses.items(), ("slipring", model.slipring)] if link.line_faults}}
               if model.fault_plan else {}),
            "collisions": int(sum(bus.collision_count for bus in model.buses.values())),
            "reply_timeouts": int(model.hub.timeouts),
            "frames_incomplete": int(model.host.frames_incomplete),
            "bad_packets": int(model.host.bad_packets),
            "short_revs": int(model.clock.short_revs),
            "lost_pulses": int(model.clock.lost_edges),
        },
        bytes={**byte_accounting(model),
                  # The links' raw send counts and the host's own accounting, beside the balance.
                  "slipring_sent": model.slipring.bytes_sent, "databus_sent": model.databus.bytes_sent,
                  "host": model.host.accounting},
        scenario=scn.model_dump(mode="json"),
        injected_faults=injected_faults(model) if model.fault_plan else None,
    )


#: The byte counts of :func:`byte_accounting`, in the order of the balance.
BYTE_KEYS = ("sent", "inserted", "delivered", "rejected", "dropped", "in_flight")


def _entry(sent: int, inserted: int, delivered: int, rejected: dict, dropped: dict, in_flight: int) -> dict:
    rej = {k: int(v) for k, v in sorted(rejected.items())}
    drp = {k: int(v) for k, v in sorted(dropped.items())}
    e = {"sent": int(sent), "inserted": int(inserted), "delivered": int(delivered), "rejected": sum(rej.values()),
         "dropped": sum(drp.values()), "in_flight": int(in_flight)}
    e["balanced"] = e["sent"] + e["inserted"] == e["delivered"] + e["rejected"] + e["dropped"] + e["in_flight"]
    e["rejected_by_reason"] = rej
    e["dropped_by_reason"] = drp
    return e


def _host_rejected(acc: dict) -> dict:
    """The host's rejected bytes by reason: its ``rejected`` mapping, or (a host that only
    counts them) its ``discarded`` bytes under that name."""
    rej = acc.get("rejected")
    if isinstance(rej, dict):
        return dict(rej)
    return {"discarded": int(acc.get("discarded", 0))}


def byte_accounting(model) -> dict:
    """Where every byte went, per link and in total [bytes].

    For each link, ``sent + inserted == delivered + rejected + dropped + in_flight``
    (``balanced``), with the reasons in ``rejected_by_reason`` and ``dropped_by_reason``:

    * **sent**: bytes the talkers handed to the link; on the slipring that includes the
      relayed bytes the hub dropped on a full relay buffer (``dropped: relay_buffer``);
    * **inserted**: bytes a line fault added (``link_insert``);
    * **dropped**: bytes no receiver got: ``line`` (``link_drop``), ``relay_buffer``;
    * **rejected**: bytes a receiver got and threw away: ``framing`` (the receiving UART
      flagged them: BER on a start, parity or stop bit, ``link_framing``, baud mismatch;
      the driver discards them), and on the slipring the host parser's reasons
      (:attr:`HostReceiver.accounting`); on a databus, ``corrupted``: every received byte
      of a block a collision or a line fault changed (the board's command parser or,
      relayed, the host's packet check rejects it);
    * **delivered**: on the slipring, bytes in packets that passed the host's check; on
      a databus, the bytes of blocks received intact, counted by the bus as it delivers
      each block (:attr:`HalfDuplexBus.delivered_bytes`), so the balance checks the
      other counts;
    * **in_flight**: bytes the host holds in its buffer at the end, and blocks whose
      last byte would arrive only after the run stopped (their flagged characters too).

    The totals sum the links. A databus's line faults and collisions happen before the
    hub relays the bytes, so a corrupted reply is counted on its databus (rejected:
    ``corrupted``) and again, as relayed bytes, on the slipring.
    """
    links = {}
    for name, bus in model.buses.items():
        fc = bus.fault_counts
        dropped = {"line": fc["dropped"]}
        framing = fc["framing"] - bus.late_flagged
        late = bus.late_bytes + bus.late_flagged
        rejected = {"corrupted": bus.corrupted_bytes, "framing": framing}
        delivered = bus.delivered_bytes  # counted at each delivery: the balance is a real check
        links[name] = _entry(bus.bytes_sent, fc["inserted"], delivered, rejected, dropped, late)
    slip, hub, acc = model.slipring, model.hub, model.host.accounting
    fc = slip.fault_counts
    rejected = _host_rejected(acc)
    if "framing" not in rejected:
        # A host that does not count the characters its UART flagged: the link's count.
        rejected["framing"] = fc["framing"] - slip.late_flagged
    links["slipring"] = _entry(slip.bytes_sent + hub.dropped_bytes, fc["inserted"], acc["in_packets"], rejected,
                               {"line": fc["dropped"], "relay_buffer": hub.dropped_bytes},
                               acc["buffered"] + slip.late_bytes + slip.late_flagged)
    rej: dict = {}
    drp: dict = {}
    for e in links.values():
        for k, v in e["rejected_by_reason"].items():
            rej[k] = rej.get(k, 0) + v
        for k, v in e["dropped_by_reason"].items():
            drp[k] = drp.get(k, 0) + v
    total = _entry(*(sum(e[k] for e in links.values()) for k in ("sent", "inserted", "delivered")), rej, drp,
                   sum(e["in_flight"] for e in links.values()))
    total["balanced"] = total["balanced"] and all(e["balanced"] for e in links.values())
    return {**total, "links": links}


def injected_faults(model) -> list[dict]:
    """The scenario's faults as injected: index, kind, target (resolved), window [s], and
    what the line faults of each link did (per link, :attr:`SerialLink.fault_counts`)."""
    out = []
    for f in model.fault_plan.faults:
        out.append({"index": f.index, "kind": f.kind, "target": f.target, "start_s": f.start_s,
                    "end_s": f.end_s if math.isfinite(f.end_s) else None})
    return out


def link_entries(model, t_end_s: float) -> dict:
    """One entry per link: each hub port's databus by its port name, and ``slipring``.

    Parameters
    ----------
    model : Model
        The finished run.
    t_end_s : float
        End of the run [s]: utilisation counts the blocks that started before it.

    Returns
    -------
    dict of str to dict
        Per link: ``utilization`` [-] (wire time over the run), ``bytes_per_frame`` (of
        one undisturbed frame: on a port, the sample command, a request per board and the
        replies; on the slipring, the hub packet and every relayed reply) [bytes], and
        ``dropped_bytes`` (relayed bytes the hub dropped on a full buffer; a databus has
        no buffer to overflow) [bytes].
    """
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
    """CycleParams fields with every processing latency zeroed (the wire-bound cycle) [s]."""
    return {**cp.__dict__, "isr_latency_s": 0.0, "packet_build_s": 0.0, "command_handling_s": 0.0,
            "turnaround_s": 0.0, "relay_latency_s": 0.0, "rx_latency_s": 0.0, "compute_s": 0.0}
