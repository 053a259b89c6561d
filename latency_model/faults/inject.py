"""The injectors: each fault of a :class:`~.schedule.FaultPlan` acting on the built model.

Every injector works the way the hardware fails, through the components' public
attributes, and costs nothing outside its window where it can:

* **sensor faults** (:class:`SensorFaults`): a wrapper around the signal source's
  ``hub_counts`` / ``board_counts`` that changes the A/D counts of the target channels
  for samples taken in the window, and the exact values in ``rec.values`` the same way
  (the observer's ``ideal_adc`` mode reads those), so both modes see the fault;
* **board faults**: SimPy timeouts at the window's edges set ``board.alive``
  (dead, reset) or raise ``board.command_handling_s`` (late); an intermittent board's
  receive callback is wrapped to miss each request with probability ``rate``; a
  corrupting board is a line fault on its databus restricted to its own transmitter;
* **link faults**: :class:`~latency_model.components.links.LineFault` on the link
  (:meth:`~latency_model.components.links.SerialLink.add_fault`);
* **host_overload**: timeouts at the window's edges set ``host.compute_s``;
* the 1/rev faults are the pulse source's (:class:`~latency_model.components.rev_source.RevSource`),
  the rpm faults the rotor-speed schedule's (:func:`~.schedule.rpm_breakpoints`).

Faults of one kind on one target whose windows overlap are applied edge by edge: the
latest edge wins (give one board one fault at a time).
"""

from __future__ import annotations

import math

import numpy as np

from latency_model.components.links import LineFault

#: The 1/rev toggle's high level, as a fraction of the Hall channels' full scale (the value
#: :meth:`latency_model.physics.sensors.SensorModel.hub_values` gives it).
TOGGLE_HIGH = 0.999

#: The kind of :class:`LineFault` each link fault (and ``board_corrupt``) is.
LINE_KIND = {"link_ber": "ber", "link_drop": "drop", "link_insert": "insert", "link_framing": "framing",
             "baud_mismatch": "baud", "board_corrupt": "corrupt"}


def at(env, t_s: float, action) -> None:
    """Call ``action()`` at ``t_s`` (now if past; never for an infinite ``t_s``) [s]."""
    if math.isfinite(t_s):
        env.timeout(max(t_s - env.now, 0.0)).callbacks.append(lambda ev: action())


class _NodeScale:
    """How a node's fault values map to its A/D (per channel): counts and exact-value
    units per unit of the fault's value, mid-scale and top count."""

    __slots__ = ("counts_per_unit", "value_per_unit", "mid", "top")

    def __init__(self, counts_per_unit, value_per_unit, mid: int, top: int):
        self.counts_per_unit = np.asarray(counts_per_unit, dtype=float)
        self.value_per_unit = np.asarray(value_per_unit, dtype=float)
        self.mid = mid
        self.top = top


def node_scales(scn, source) -> list[_NodeScale]:
    """The A/D scale of every node (hub, then the boards in order).

    A board's fault value is in g: ``counts = value / LSB``, with the LSB of the
    channel's axis (``sensors.range_g``, or ``sensors.radial_range_g`` for a radial
    axis, over ``2**(adc_bits - 1)`` counts, as :class:`~latency_model.physics.sensors.BoardSensors`);
    the exact value moves by ``value * g`` [in/s²]. The hub's is in counts; its exact
    value (a Hall channel [rad]) moves by ``value * hall LSB``. A timing-only run's
    random counts have ``source.top`` levels."""
    from latency_model.physics.flap import G_IN_S2
    from latency_model.physics.sensors import AXES

    from latency_model.sources import RandomCounts

    s = scn.sensors
    top = source.top - 1 if isinstance(source, RandomCounts) else (1 << s.adc_bits) - 1
    mid = (top + 1) // 2
    hall_lsb = math.radians(s.hall_range_deg) / mid
    out = [_NodeScale(np.ones(scn.hub.channels), np.full(scn.hub.channels, hall_lsb), mid, top)]
    for b in scn.boards:
        axes = np.tile(np.array(AXES[b.axes]), len(b.stations_in))
        fs_g = np.where(axes == "radial", s.radial_range_g, s.range_g)
        out.append(_NodeScale(mid / fs_g, np.full(axes.size, G_IN_S2), mid, top))
    return out


class _Active:
    """One sensor fault's injector state."""

    __slots__ = ("f", "rng", "frozen")

    def __init__(self, f):
        self.f = f
        self.rng = f.rng()
        self.frozen = None


class SensorFaults:
    """A signal source with the sensor faults applied (the source's other attributes
    pass through).

    For a sample whose start ``t`` is in a fault's window, on the fault's channel (or
    every channel), with ``u`` the counts per unit of the fault's value (``1 / LSB``):

    * ``sensor_stuck``: the counts (and values) of the window's first sample, held;
    * ``sensor_dropout``: 0 counts (the open input at the rail; value ``-mid * LSB``);
    * ``sensor_bias``: ``c + round(value * u)``;
    * ``sensor_drift``: ``c + round(value * (t - start_s) * u)``;
    * ``sensor_noise``: ``c + round(value * n * u)``, ``n ~ N(0, 1)`` from the fault's generator;
    * ``sensor_saturation``: ``c`` clipped to ``mid ± round(value * u)``;

    then clipped to the A/D's ``0 .. top``. The exact value in ``rec.values`` moves by
    the same amount in its own unit (not quantised), so the ``ideal_adc`` observer sees
    the fault too (a stuck or saturated value is not re-clipped to the A/D range).

    Parameters
    ----------
    source : signal source
    faults : sequence of ScheduledFault
        The sensor faults.
    node_names : list of str
        ``hub`` then the boards (a fault's target gives its node).
    scales : list of _NodeScale
        From :func:`node_scales`.
    """

    def __init__(self, source, faults, node_names, scales, toggle_channel=None):
        self.source = source
        self.scales = scales
        self._by_node: dict[int, list[_Active]] = {}
        for f in faults:
            self._by_node.setdefault(node_names.index(f.target), []).append(_Active(f))
        #: The hub channel that reads the 1/rev pickup (the toggle), and the pulse source
        #: whose edges drive it (set once it exists): see :meth:`_toggle`.
        self.toggle_channel = toggle_channel
        self.rev = None

    def __getattr__(self, name):
        if name == "source":  # not set yet (a copy being built): no recursion
            raise AttributeError(name)
        return getattr(self.source, name)

    def hub_counts(self, rec, start_s: float, offsets_s):
        c = self.source.hub_counts(rec, start_s, offsets_s)
        active = self._by_node.get(0)
        if active is not None:
            c = self._apply(0, active, c, rec, start_s)
        if self.rev is not None:
            c = self._toggle(c, rec)
        return c

    def _toggle(self, counts, rec):
        """The hub's 1/rev channel follows the edges the pickup *gave* (1/rev faults).

        The sensor model's toggle changes level at every pass of the pickup (it is
        computed from the azimuth). The channel is wired to the pickup, so a lost edge
        leaves it where it was, a spurious or bounced one toggles it, a late one toggles
        it late: its level is flipped when the edges fired so far and the passes so far
        differ by an odd number."""
        rev = self.rev
        if not (len(rev.fired_s) - len(rev.edges_s)) % 2:
            return counts
        ch, sc = self.toggle_channel, self.scales[0]
        c = list(counts)
        full_scale = sc.mid * float(sc.value_per_unit[ch])  # the Hall channels' full scale [rad]
        to_high = c[ch] < sc.mid
        # The two levels of SensorModel.hub_values: 0.999 of full scale, or -full scale.
        value = TOGGLE_HIGH * full_scale if to_high else -full_scale
        c[ch] = min(int(round(TOGGLE_HIGH * sc.mid)) + sc.mid, sc.top) if to_high else 0
        vals = rec.values[0] if rec is not None else None
        if vals is not None:
            v = np.array(vals, dtype=float)
            v[ch] = value
            rec.values[0] = v
        return c

    def board_counts(self, index: int, rec, start_s: float, offsets_s):
        c = self.source.board_counts(index, rec, start_s, offsets_s)
        active = self._by_node.get(index + 1)
        return c if active is None else self._apply(index + 1, active, c, rec, start_s)

    def _apply(self, node: int, faults, counts, rec, t_s: float):
        on = [a for a in faults if a.f.start_s <= t_s < a.f.end_s]
        if not on:
            return counts
        sc = self.scales[node]
        c = np.array(counts, dtype=np.int64)
        vals = rec.values[node] if rec is not None and hasattr(rec, "values") else None
        v = None if vals is None else np.array(vals, dtype=float)
        for a in on:
            f = a.f
            ch = slice(None) if f.channel is None else [f.channel]
            u, w = sc.counts_per_unit[ch], sc.value_per_unit[ch]
            k = f.kind
            if k == "sensor_stuck":
                if a.frozen is None:
                    a.frozen = (c[ch].copy(), None if v is None else v[ch].copy())
                c[ch] = a.frozen[0]
                if v is not None and a.frozen[1] is not None:
                    v[ch] = a.frozen[1]
            elif k == "sensor_dropout":
                c[ch] = 0
                if v is not None:
                    v[ch] = -sc.mid * w / u
            elif k in ("sensor_bias", "sensor_drift", "sensor_noise"):
                if k == "sensor_bias":
                    x = np.full(len(u), f.value)
                elif k == "sensor_drift":
                    x = np.full(len(u), f.value * (t_s - f.start_s))
                else:
                    x = f.value * a.rng.standard_normal(len(u))
                c[ch] = c[ch] + np.rint(x * u).astype(np.int64)
                if v is not None:
                    v[ch] = v[ch] + x * w
            elif k == "sensor_saturation":
                lim = np.rint(f.value * u).astype(np.int64)
                c[ch] = np.clip(c[ch], sc.mid - lim, sc.mid + lim)
                if v is not None:
                    v[ch] = np.clip(v[ch], -f.value * w, f.value * w)
            else:  # pragma: no cover - the schedule gives only sensor kinds here
                raise ValueError(f"faults[{f.index}].kind = {k!r}: not a sensor fault")
        np.clip(c, 0, sc.top, out=c)
        if v is not None:
            rec.values[node] = v
        return c.tolist()


def _reset(board) -> None:
    """The board reboots: ``board.reset()`` where the board has it; else its sampled
    counts are forgotten (it replies with zeros until the next sample command)."""
    reset = getattr(board, "reset", None)
    if reset is not None:
        reset()
    else:
        board._counts = [0] * board.layout.n_items


def _intermittent(board, f):
    """A receive callback wrapper: each request to ``board`` in the window is missed with
    probability ``f.rate`` (one draw of the fault's generator per request heard)."""
    rng = f.rng()
    name, start, end, rate = board.name, f.start_s, f.end_s, f.rate

    def wrap(cb):
        def on_rx(ev):
            if ev.route.kind == "request" and ev.route.peer == name and start <= ev.env.now < end:
                if rng.random() < rate:
                    return
            cb(ev)
        return on_rx
    return wrap


def install(model, plan) -> None:
    """Inject the board, link and host faults of ``plan`` into ``model`` (built, not yet run).

    (Sensor faults wrap the source before the hub and boards are built, the 1/rev
    faults go to the pulse source, the rpm faults into the speed schedule: the runner
    does those.)"""
    env = model.env
    boards = {b.name: b for b in model.boards}
    for f in plan.of("board_"):
        b = boards[f.target]
        if f.kind in ("board_dead", "board_reset"):
            at(env, f.start_s, lambda b=b: setattr(b, "alive", False))
            if f.kind == "board_dead":
                at(env, f.end_s, lambda b=b: setattr(b, "alive", True))
            else:
                at(env, f.end_s, lambda b=b: (setattr(b, "alive", True), _reset(b)))
        elif f.kind == "board_late":
            def late(b=b, d=f.delay_s):
                b.command_handling_s += d

            def on_time(b=b, d=f.delay_s):
                b.command_handling_s -= d
            at(env, f.start_s, late)
            at(env, f.end_s, on_time)
        elif f.kind == "board_intermittent":
            b.bus.wrap_listener(b.name, _intermittent(b, f))
        elif f.kind == "board_corrupt":
            b.bus.add_fault(LineFault(kind="corrupt", start_s=f.start_s, end_s=f.end_s, p=f.rate, rng=f.rng(),
                                      talker=b.name))
        else:  # pragma: no cover
            raise ValueError(f"faults[{f.index}].kind = {f.kind!r}: not a board fault")
    for f in plan.link:
        link = model.slipring if f.target == "slipring" else model.buses[f.target]
        p = f.value if f.kind == "baud_mismatch" else f.rate
        link.add_fault(LineFault(kind=LINE_KIND[f.kind], start_s=f.start_s, end_s=f.end_s, p=p, rng=f.rng()))
    host = model.host
    for f in plan.of("host_"):
        normal = host.compute_s
        at(env, f.start_s, lambda v=f.value: setattr(host, "compute_s", v))
        at(env, f.end_s, lambda v=normal: setattr(host, "compute_s", v))
