"""The one place a scenario becomes the specs its components are built from.

:func:`hardware_from_scenario` reads the scenario's hardware sections (links, hub,
boards, packets, A/D, timing, clock, host) and returns a :class:`Hardware`: the link
timings, the packet layouts, the A/D converters and one frozen spec per component
(:mod:`latency_model.components.specs`). The runner builds the SimPy components from
these; no component sees the scenario itself.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from latency_model import packets as pk
from latency_model.components.adc import Adc
from latency_model.components.links import LinkTiming
from latency_model.components.specs import BoardSpec, ClockSpec, HostSpec, HubSpec, PortSpec
from latency_model.physics.observer import GAIN_PRESETS, ObserverSpec, accommodation_spec
from latency_model.physics.sensors import SensorSpec


@dataclass(frozen=True, kw_only=True)
class Hardware:
    """Everything the timing components of one scenario are made of.

    Attributes
    ----------
    databus, slipring : LinkTiming
        The first port's databus, and the slipring.
    ports : tuple of LinkTiming
        Every port's databus (named by the port), in port order.
    hub : HubSpec
    boards : tuple of BoardSpec
        In polling order.
    host : HostSpec
    clock : ClockSpec
    """

    databus: LinkTiming
    slipring: LinkTiming
    ports: tuple[LinkTiming, ...]
    hub: HubSpec
    boards: tuple[BoardSpec, ...]
    host: HostSpec
    clock: ClockSpec

    @property
    def hub_layout(self) -> pk.Layout:
        return self.hub.layout

    @property
    def board_layouts(self) -> list[pk.Layout]:
        return [b.layout for b in self.boards]


def hardware_from_scenario(scn, rotor_speed) -> Hardware:
    """The :class:`Hardware` of scenario ``scn``; ``rotor_speed`` (a
    :class:`~latency_model.rotor_speed.RotorSpeed`) gives the warm start of a clock that
    was locked before t = 0."""
    p, t, c = scn.packets, scn.timing, scn.clock
    simult = scn.adc.sampling == "simultaneous"
    chk = {"check": p.check, "sequence": p.sequence}
    hub_layout = pk.hub_layout(scn.hub.channels, preamble_bytes=p.preamble_bytes,
                               sample_bytes=p.sample_bytes, timer_bytes=p.timer_bytes, **chk)
    raw = [pk.board_layout(b.name, i + 1, b.channels, preamble_bytes=p.preamble_bytes,
                           item_bytes=p.sample_bytes, eop_bytes=p.eop_bytes, **chk) for i, b in enumerate(scn.boards)]
    # On-board processing: a computing board replies with the estimate, and overhears the
    # raw replies of its blade's shaft boards, which the hub then does not relay.
    onboard = any(b.onboard_observer for b in scn.boards)
    peers = {i: tuple((j, raw[j]) for j, q in enumerate(scn.boards) if q.blade == b.blade and q.mount == "shaft")
             for i, b in enumerate(scn.boards) if b.onboard_observer}
    unrelayed = frozenset(j for ps in peers.values() for j, _ in ps)
    boards = tuple(
        BoardSpec(index=i, name=b.name, address=i + 1,
                  layout=(pk.estimate_layout(b.name, i + 1, preamble_bytes=p.preamble_bytes,
                                             eop_bytes=p.eop_bytes, **chk) if b.onboard_observer else raw[i]),
                  adc=Adc(b.channels, scn.adc.conversion_s, simult), board_trigger=scn.adc.board_trigger,
                  isr_latency_s=t.isr_latency_s, command_handling_s=t.command_handling_s,
                  turnaround_s=t.bus_turnaround_s,
                  observer_compute_s=(b.observer_cycles / b.fcy_hz if b.onboard_observer else 0.0),
                  peers=peers.get(i, ()), command_bytes=p.command_bytes, **chk)
        for i, b in enumerate(scn.boards))
    ports = tuple(PortSpec(name=port.name, boards=tuple(
        (spec.name, spec.address, spec.index, b.request_offset_s)
        for spec, b in zip(boards, scn.boards) if b.port == port.name)) for port in scn.hub.ports)
    hub = HubSpec(layout=hub_layout, adc=Adc(scn.hub.channels, scn.adc.conversion_s, simult),
                  boards=tuple((b.name, b.address) for b in boards), ports=ports, polling=scn.hub.polling,
                  relay=scn.hub.relay, relay_buffer_bytes=scn.hub.relay_buffer_bytes, timer_hz=c.timer_hz,
                  isr_latency_s=t.isr_latency_s, packet_build_s=t.packet_build_s,
                  relay_latency_s=t.relay_latency_s, turnaround_s=t.bus_turnaround_s,
                  reply_timeout_byte_times=t.reply_timeout_byte_times, request_after=t.request_after,
                  command_bytes=p.command_bytes, eop=pk.EOP[: p.eop_bytes], horizon_s=scn.duration_s,
                  unrelayed=unrelayed, rev_flag=onboard,
                  compute_allowance_s=max((b.observer_cycles / b.fcy_hz for b in scn.boards
                                           if b.onboard_observer), default=0.0), **chk)
    relayed = [b for b in boards if b.index not in unrelayed]
    host = HostSpec(hub_layout=hub_layout, board_layouts=tuple(b.layout for b in relayed),
                    rx_latency_s=scn.host.rx_latency_s, compute_s=scn.host.compute_s,
                    board_order=_arrival_order(ports, relayed, scn.hub.polling),
                    max_queue_frames=scn.host.max_queue_frames,
                    # (on-board processing forwards the boards' estimates, and has no use for a partial frame)
                    partial_frames=not onboard)
    warm = None
    first_edge = rotor_speed.next_edge_at_or_after(0.0)
    if c.start_locked and math.isfinite(first_edge):
        period = rotor_speed.rev_period_before(first_edge)
        if math.isfinite(period) and period <= 60.0 / c.min_rpm:
            warm = (first_edge - period, period)
    clock = ClockSpec(samples_per_rev=c.samples_per_rev, timer_hz=c.timer_hz, fallback_hz=c.fallback_hz,
                      lost_pulse_factor=c.lost_pulse_factor, min_rpm=c.min_rpm, warm_start=warm)
    port_timings = tuple(LinkTiming.from_uart(p.name, scn.port_uart(p.name)) for p in scn.hub.ports)
    return Hardware(databus=port_timings[0], ports=port_timings,
                    slipring=LinkTiming.from_uart("slipring", scn.link("slipring")),
                    hub=hub, boards=boards, host=host, clock=clock)


def _arrival_order(ports, relayed, polling: str) -> tuple[tuple[int, int], ...]:
    """Per relayed board: its port and its rank in the order its port's replies arrive
    (chained polling: the polling order; timed: the order of the request offsets)."""
    where = {}
    for p, port in enumerate(ports):
        names = [(name, off) for name, _, _, off in port.boards if any(b.name == name for b in relayed)]
        if polling == "timed":
            names = sorted(names, key=lambda t: (t[1] if t[1] is not None else 0.0))
        for r, (name, _) in enumerate(names):
            where[name] = (p, r)
    return tuple(where[b.name] for b in relayed)


def sensor_spec(scn) -> SensorSpec:
    """The :class:`~latency_model.physics.sensors.SensorSpec` of scenario ``scn``."""
    r = scn.rotor
    return SensorSpec(sensors=scn.sensors, boards=tuple(scn.boards), hinge_offset_in=r.hinge_offset_in,
                      n_blades=r.blades, gravity=r.gravity, pulse_azimuth_rad=math.radians(r.pulse_azimuth_deg),
                      hub_channels=scn.hub.channels)


def observer_spec(scn, blade: int, hall_mid: int) -> ObserverSpec:
    """The :class:`~latency_model.physics.observer.ObserverSpec` of the observer of
    ``blade`` (1..) in scenario ``scn``; ``hall_mid`` is the Hall channels' mid-scale count.

    ``observer.assumed_stations_in`` (a position-error what-if) is the observed blade's
    (``observer.blade``); the other blades' observers assume the true stations."""
    o, c = scn.observer, scn.clock
    k1, k2 = GAIN_PRESETS.get(o.gains, (o.k1_per_rev, o.k2_per_rev))
    return ObserverSpec(
        blade=blade, mode=o.mode, k1_per_rev=k1, k2_per_rev=k2, discretization=o.discretization,
        assumed_hinge_in=o.assumed_hinge_in if o.assumed_hinge_in is not None else scn.rotor.hinge_offset_in,
        assumed_stations_in=(None if o.assumed_stations_in is None or blade != o.blade
                             else tuple(o.assumed_stations_in)),
        ideal_adc=scn.sensors.ideal_adc, samples_per_rev=c.samples_per_rev, timer_hz=c.timer_hz,
        timer_bits=8 * scn.packets.timer_bytes, n_blades=scn.rotor.blades, hall_mid=hall_mid,
        nominal_dt_s=scn.nominal_frame_period_s, min_rpm=c.min_rpm, accommodation=accommodation_spec(scn))
