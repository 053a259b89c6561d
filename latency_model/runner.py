"""Build the components of a scenario, run them, and collect the results.

Data flows one way: scenario -> components -> records -> :class:`RunResult`. The run
owns its ``numpy.random.Generator``, seeded from the scenario, and its own SimPy
environment: nothing is global, so runs can go side by side in one process.
"""

from __future__ import annotations

import gc
import math

import numpy as np
import simpy

from latency_model.closed_form import CycleParams
from latency_model.components.board import Board
from latency_model.components.computing_board import ComputingBoard
from latency_model.components.host import HostReceiver
from latency_model.components.hub import Hub
from latency_model.components.hub_clock import HubClock
from latency_model.components.links import HalfDuplexBus, SerialLink
from latency_model.components.replay import CycleReplay
from latency_model.components.rev_source import RevSource
from latency_model.control.des import attach_controller
from latency_model.faults.inject import Parts, install, node_scales, speed_profile, wrap_source
from latency_model.faults.schedule import schedule
from latency_model.hardware import hardware_from_scenario, observer_spec, sensor_spec
from latency_model.packets import decode_estimate
from latency_model.physics.accommodation import SILENCE_FRAMES
from latency_model.physics.flap import FlapCoefficients, FlapModel
from latency_model.physics.inputs import RotorInputs
from latency_model.physics.observer import KinematicObserver
from latency_model.physics.sensors import SensorModel
from latency_model.records import FrameColumns, FrameRecord, Retention
from latency_model.rotor_speed import RotorSpeed
from latency_model.scenario import DRAIN_S, Scenario, ScenarioError
from latency_model.sources import RandomCounts

#: Simulated time between two calls of a ``progress`` callback [s].
PROGRESS_CHUNK_S = 0.5


class Model:
    """The assembled components of one scenario (built, not yet run).

    Attributes
    ----------
    env : simpy.Environment
    scenario : Scenario
    rng : numpy.random.Generator
    databus : HalfDuplexBus
    slipring : SerialLink
    hub : Hub
    boards : list of Board
        In polling order; a board with on-board processing is a
        :class:`~latency_model.components.computing_board.ComputingBoard`.
    host : HostReceiver
    clock : HubClock
    rev : RevSource
    replay : CycleReplay or None
        The one-event replay of clean cycles the hub uses (its ``replayed`` counts the
        cycles it ran), or None (``replay=False``, a closed-loop run, or a rig it does not
        cover).
    frames : FrameColumns
        The per-frame timeline, one typed column per quantity (the ``frames`` table is
        built from it by :meth:`RunResult.from_model`).
    retention : Retention
        Which frames keep their per-byte detail in ``databus.log`` / ``slipring.log``.
    flap, sensors, observer : FlapModel, SensorModel, KinematicObserver or None
        The physics, when ``flap.enabled`` (else None: timing only, random A/D counts).
    fault_plan : latency_model.faults.schedule.FaultPlan
        The scenario's ``[[faults]]``, scheduled (empty: nothing is injected). Each
        fault's injector acts in its stages (:mod:`latency_model.faults.inject`): on the
        speed breakpoints of ``rotor_speed``, on the signal ``source``, and on the built
        components through their hooks.
    observers : dict of int to KinematicObserver
        One observer per instrumented blade (1..), each at its own blade's azimuth;
        ``observer`` is ``observers[scenario.observer.blade]``. Each has ``listeners``.

    Parameters
    ----------
    scn : Scenario
    source, on_frame : optional
        A signal source and observer callback to use instead of the scenario's physics.
    keep_frames : None, "all" or iterable of int
        Frames whose every block (:class:`~latency_model.components.links.Transmission`,
        with its per-byte times) is kept in the links' logs; the others keep only their
        first and last byte times, in :attr:`frames`. Default: frames 0-7 and the first
        few overruns (see :class:`~latency_model.records.Retention`). Not part of the
        scenario: it changes what is recorded, never the timeline.
    replay : bool
        Run the hub's clean sample cycles in one event each
        (:class:`~latency_model.components.replay.CycleReplay`), default True: a cycle
        that anything could disturb (a fault's window, a collision, a busy link...) still
        takes the full path, and so does every cycle of a closed-loop run. False forces the
        full path for every cycle; the outputs are the same either way.
    """

    def __init__(self, scn: Scenario, source=None, on_frame=None, *, keep_frames=None, replay: bool = True):
        self.scenario = scn
        self.env = env = simpy.Environment()
        self.rng = np.random.default_rng(scn.seed)
        #: The scenario's faults, each with its window and its own generator.
        self.fault_plan = plan = schedule(scn)
        self.rotor_speed = RotorSpeed(speed_profile(scn.rotor.breakpoints(), plan.faults),
                                      math.radians(scn.rotor.pulse_azimuth_deg))
        self.hardware = hw = hardware_from_scenario(scn, self.rotor_speed)
        self.databus_timing = hw.databus
        self.slipring_timing = hw.slipring
        n_nodes = 1 + len(scn.boards)
        self.frames = frames = FrameColumns(["hub"] + [b.name for b in scn.boards], _expected_triggers(scn))
        self.retention = Retention(frames, keep_frames)
        #: One half-duplex bus per hub port (``databus`` is the first, the paper's one).
        self.buses = {lt.name: HalfDuplexBus(env, lt, self.retention, scn.duration_s) for lt in hw.ports}
        self.databus = next(iter(self.buses.values()))
        self.slipring = SerialLink(env, self.slipring_timing, self.retention, scn.duration_s)

        self.hub_layout = hw.hub_layout
        self.board_layouts = hw.board_layouts
        self.hub_adc = hw.hub.adc
        self.board_adcs = [b.adc for b in hw.boards]
        self.flap = self.sensors = self.observer = None
        self.observers: dict = {}
        given = on_frame  # a caller's callback may read the present (env.now)
        if source is None and scn.flap.enabled:
            source, on_frame = self._build_physics(scn)
        if source is None:
            source = RandomCounts(self.rng, scn.hub.channels, [b.channels for b in scn.boards])
        # The faults' signal stage: sensor faults, and the hub's 1/rev channel following
        # the pickup's edges (physics only: a timing run's counts are random).
        raw = source
        source = wrap_source(raw, plan.faults, ["hub"] + [b.name for b in scn.boards], lambda: node_scales(scn, raw),
                             rev_channel=2 * scn.rotor.blades if self.sensors is not None else None)
        self.source = source

        def recorder(k_in_rev, rev, locked, t_s):
            return FrameRecord(frames.append(rev, k_in_rev, locked, t_s), t_s, n_nodes)

        self.hub = Hub(env, hw.hub, buses=list(self.buses.values()), slipring=self.slipring, source=source,
                       recorder=recorder, frames=frames)
        port_of = {name: port.name for port in hw.hub.ports for name, *_ in port.boards}
        # On-board processing: a board with peers is a computing board, running its blade's observer.
        blade_of = {i: b.blade for i, b in enumerate(scn.boards)}
        self.boards = [ComputingBoard(env, spec, bus=self.buses[port_of[spec.name]], source=source, frames=frames,
                                      observer=self.observers.get(blade_of[spec.index])) if spec.peers
                       else Board(env, spec, bus=self.buses[port_of[spec.name]], source=source, frames=frames)
                       for spec in hw.boards]
        if on_frame is not None and any(spec.peers for spec in hw.boards):
            on_frame = self._onboard_callback(hw)
        self.host = HostReceiver(env, hw.host, slipring=self.slipring, frames=frames, on_frame=on_frame)
        period = scn.nominal_frame_period_s
        if self.observers and not any(spec.peers for spec in hw.boards) and 0 < period < math.inf:
            # The host's watchdog: an outage that stops every frame is flagged while it lasts.
            self.host.watch(self._on_silence_callback(), period_s=period, after_frames=SILENCE_FRAMES,
                            end_s=scn.duration_s)
        # The clock must exist before the 1/rev source (an edge at t = 0 interrupts it).
        self.clock = HubClock(env, hw.clock, self.hub.on_trigger)
        self.rev = RevSource(env, self.rotor_speed, self.clock.edge, scn.duration_s)
        # A lost-pulse deadline after the next sure edge is not made (it would only be superseded).
        self.clock.sure_edge_s, self.rev.on_unsure = self.rev.sure_edge_s, self.clock.edges_unsure
        if plan:
            install(plan.faults, Parts(env=env, boards={b.name: b for b in self.boards},
                                       links={**self.buses, "slipring": self.slipring}, host=self.host,
                                       rev=self.rev, source=source))
        # Closed-loop rotor state feedback: the law on the observer's estimates.
        self.controller = None
        if scn.control.enabled:
            attach_controller(self)
        self.replay = None
        # Closed-loop runs take every cycle event by event: a replayed cycle reads its sensors at the
        # trigger, and with the pitch committed only up to the present the flap model would then
        # integrate in other segments than the full path does (the same state to rounding, not bit
        # for bit).
        if replay and not scn.control.enabled:
            clock, rev = self.clock, self.rev

            def unscheduled_s() -> float:
                # The clock's next timeout, and (-inf) an edge's follow-ups still to schedule.
                return clock.next_fire_s() if rev.settled else -math.inf
            observers, own = list(self.observers.values()), self.host.on_frame

            def timeless() -> bool:
                # The model's own callback (or none); an observer's update reads the time only through its listeners.
                return self.host.on_frame is own and not any(o.listeners for o in observers)
            if own is not None and own is given:
                timeless = None  # the caller's callback, which may read the present: never timeless
            cycles = CycleReplay(env=env, hub=self.hub, boards=self.boards, host=self.host,
                                 unscheduled_s=unscheduled_s, pinned=self.retention.pinned, timeless=timeless)
            if cycles.ok:
                self.replay = self.hub.replay = cycles

    def _build_physics(self, scn: Scenario):
        """Flap model, sensors and observer; returns (signal source, observer callback)."""
        inputs = RotorInputs.from_scenario(scn.inputs)
        r = scn.rotor
        try:
            coeffs = FlapCoefficients(r.hinge_offset_in, r.radius_in, r.lock_number, r.gravity)
            self.flap = FlapModel(coeffs, inputs=inputs, rotor_speed=self.rotor_speed, n_blades=r.blades,
                                  step_s=scn.flap.step_s, t_end_s=scn.duration_s + DRAIN_S + 0.01,
                                  lookahead_steps=scn.flap.lookahead_steps,
                                  inflow=scn.flap.inflow_spec(),
                                  # open loop: bounded memory (the closed loop's studies read
                                  # the flap at every step, and keep the full history)
                                  history="full" if scn.control.enabled else "window")
            self.sensors = SensorModel(sensor_spec(scn), flap=self.flap, inputs=inputs,
                                       rotor_speed=self.rotor_speed, rng=self.rng)
            for node, adc in enumerate([self.hub_adc] + self.board_adcs):
                self.sensors.set_offsets(node, adc.offsets_s)
            # An observer for every instrumented blade (one whose boards determine the
            # reconstruction), each on its own blade's boards; ``observer`` is the one of
            # ``observer.blade``, which must be instrumented.
            ob = scn.observer.blade
            self.observers = {}
            for blade in range(1, r.blades + 1):
                used = [(i, self.sensors.boards[i]) for i, b in enumerate(scn.boards) if b.blade == blade]
                if blade != ob and not used:
                    continue
                try:
                    self.observers[blade] = KinematicObserver(observer_spec(scn, blade, self.sensors.hall.mid), used)
                except ValueError:
                    if blade == ob:
                        raise
            self.observer = self.observers[ob]
        except ValueError as err:
            raise ScenarioError([str(err)]) from None
        self.inputs = inputs
        return self.sensors, self._on_frame_callback()

    def _on_frame_callback(self):
        """The host's observer callback: the one observer's update, or every blade's in turn
        (queued in open loop, where nothing reads the estimates while the run goes on:
        :meth:`KinematicObserver.queue_frame`, run by :meth:`run` at its end)."""
        queued = not self.scenario.control.enabled
        if len(self.observers) == 1:
            return self.observer.queue_frame if queued else self.observer.on_frame
        updates = [o.queue_frame if queued else o.on_frame for o in self.observers.values()]

        def on_frame(rec, hub_items, hub_timer, board_items, t_s):
            for update in updates:
                update(rec, hub_items, hub_timer, board_items, t_s)
        return on_frame

    def _on_silence_callback(self):
        """The host watchdog's callback: every blade's observer runs its no-data update
        (queued with the frames' updates, as :meth:`_on_frame_callback` queues them)."""
        queued = not self.scenario.control.enabled
        if len(self.observers) == 1:
            return self.observer.queue_silence if queued else self.observer.on_silence
        updates = [o.queue_silence if queued else o.on_silence for o in self.observers.values()]

        def on_silence(t_s, period_s):
            for update in updates:
                update(t_s, period_s)
        return on_silence

    def _onboard_callback(self, hw):
        """The host's callback with on-board processing: decode each computing board's
        fixed-point estimate and forward it (its observer's record and listeners)."""
        relayed = [b for b in hw.boards if b.index not in hw.hub.unrelayed]
        blade_of = {i: b.blade for i, b in enumerate(self.scenario.boards)}
        sinks = [(k, self.observers[blade_of[b.index]]) for k, b in enumerate(relayed)
                 if b.peers and blade_of[b.index] in self.observers]

        def on_frame(rec, hub_items, hub_timer, board_items, t_s):
            for k, obs in sinks:
                obs.deliver(rec.frame, *decode_estimate(board_items[k]), t_s)
        return on_frame

    def cycle_params(self) -> CycleParams:
        """The closed-form parameters of this model's undisturbed cycle."""
        s, t = self.scenario, self.scenario.timing
        return CycleParams(
            databus_byte_s=self.databus_timing.byte_s, slipring_byte_s=self.slipring_timing.byte_s,
            hub_packet_bytes=self.hub_layout.n_bytes, command_bytes=s.packets.command_bytes,
            reply_bytes=tuple(lay.n_bytes for lay in self.board_layouts),
            hub_adc_busy_s=self.hub_adc.busy_s, isr_latency_s=t.isr_latency_s,
            packet_build_s=t.packet_build_s, command_handling_s=t.command_handling_s,
            turnaround_s=t.bus_turnaround_s, relay_latency_s=t.relay_latency_s,
            fifo_depth=self.slipring_timing.fifo_depth, request_after=t.request_after,
            rx_latency_s=s.host.rx_latency_s, compute_s=s.host.compute_s,
            reply_ports=tuple(next(i for i, port in enumerate(self.hardware.hub.ports)
                                   if b.name in {n for n, *_ in port.boards}) for b in self.hardware.boards),
            relay=self.hardware.hub.relay)

    @property
    def retained_frames(self) -> list[int]:
        """Frames whose blocks are in the links' logs, with per-byte times (sorted)."""
        frames = set(self.slipring.retained_frames())
        for bus in self.buses.values():
            frames |= set(bus.retained_frames())
        return sorted(frames)

    def run(self, progress=None) -> None:
        """Run to the end of the scenario, plus a drain for frames in flight.

        Parameters
        ----------
        progress : callable, optional
            ``progress(t_now_s, t_end_s)``, called every :data:`PROGRESS_CHUNK_S` of
            simulated time and once at the end [s]. The environment then runs in chunks;
            the timeline is the same (a chunk's end is an extra event of its own).

        Notes
        -----
        Python's cyclic garbage collector is paused during the run: the timeline makes
        many small, short-lived objects and no reference cycles (a
        :class:`~latency_model.components.links.Transmission` does not refer to
        itself), so refcounting frees them and collector passes would only cost time.
        """
        t_end = self.scenario.duration_s + DRAIN_S
        # Blocks the host reads when queued are delivered only before the run stops.
        self.slipring.horizon_s = _stop_instant(self.env.now, t_end, None if progress is None else PROGRESS_CHUNK_S)
        for bus in self.buses.values():
            bus.horizon_s = self.slipring.horizon_s
        was_enabled = gc.isenabled()
        gc.disable()
        try:
            if progress is None:
                self.env.run(until=t_end)
            else:
                env = self.env
                t = env.now
                while t < t_end:
                    t = min(t + PROGRESS_CHUNK_S, t_end)
                    if t > env.now:
                        env.run(until=t)
                    progress(float(env.now), t_end)
            for bus in self.buses.values():
                bus.flush()
            self.slipring.flush()
        finally:
            for observer in self.observers.values():
                observer.flush()  # the updates still queued (open loop), also after an error
            if was_enabled:
                gc.enable()


def _expected_triggers(scn: Scenario) -> int:
    """Triggers the run should have at its initial rotor speed (or free-running), plus a
    little: what the frame columns allocate at first."""
    period = scn.nominal_frame_period_s
    if not math.isfinite(period) or period <= 0:
        period = 1.0 / scn.clock.fallback_hz
    return int(math.ceil(scn.duration_s / period * 1.01)) + 16


def _stop_instant(now: float, t_end: float, chunk_s) -> float:
    """The instant ``Model.run`` stops at: SimPy's ``run(until=t)`` from ``now`` stops at
    ``now + (t - now)``, chunk after chunk when ``chunk_s`` is given [s]."""
    if chunk_s is None:
        return now + (t_end - now)
    t = now
    while t < t_end:
        t = min(t + chunk_s, t_end)
        if t > now:
            now = now + (t - now)
    return now



