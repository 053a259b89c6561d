"""The injectors: how each fault kind acts on the model, one small class per kind.

:data:`INJECTORS` maps every fault kind to its injector (:func:`register`). An injector
acts in up to three stages, each through the components' public hooks only, so that no
component knows a fault kind and nothing outside a component sets its attributes:

1. **speed**, before the build (:func:`speed_profile`): :meth:`Injector.speed` changes
   the rotor-speed breakpoints (``rpm_step``, ``rpm_ramp``). The runner builds the
   :class:`~latency_model.rotor_speed.RotorSpeed` from the changed breakpoints, so the
   flap model, the sensors and the 1/rev edges all follow.
2. **signals**, when the signal source is built (:func:`wrap_source`): a
   :class:`SensorInjector` changes the A/D counts (and exact values) of the samples in
   its window, through one :class:`SensorFaults` wrapper round the source; an injector
   with :attr:`Injector.moves_edges` makes the hub's 1/rev channel follow the edges the
   pickup gives.
3. **install**, on the built model before it runs (:func:`install`):
   :meth:`Injector.install` calls the components' hooks, at the window's edges through
   SimPy timeouts (:func:`at`) where the fault is a change of state: ``Board.power``,
   ``Board.reset``, ``Board.delay_commands``, ``Board.add_rx_filter``,
   ``SerialLink.add_fault``, ``HostReceiver.set_compute_s`` and the
   ``RevSource.add_edge_*`` hooks. Outside its window a fault costs nothing where it can.

Faults of one kind on one target whose windows overlap are applied edge by edge: the
latest edge wins (the scenario refuses overlapping windows of the kinds that set one
state, see :mod:`latency_model.faults.spec`).

A new fault kind is one schema class in :mod:`latency_model.faults.spec` and one
injector class here, registered under the kind (README "Adding a fault kind").
"""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass

import numpy as np

from latency_model.components.links import LineFault
from latency_model.physics.flap import G_IN_S2
from latency_model.physics.sensors import AXES
from latency_model.sources import RandomCounts

#: The 1/rev toggle's high level, as a fraction of the Hall channels' full scale (the value
#: :meth:`latency_model.physics.sensors.SensorModel.hub_values` gives it).
TOGGLE_HIGH = 0.999
#: An rpm step is a linear ramp this long [s]: a rotor cannot change speed in no time, and
#: the rotor-speed schedule needs strictly increasing breakpoints. 1 ms is a third of a
#: sample period at 300 rpm and 64 samples/rev, so the step is complete by the next sample.
RPM_STEP_S = 1.0e-3


def at(env, t_s: float, action) -> None:
    """Call ``action()`` at ``t_s``.

    Parameters
    ----------
    env : simpy.Environment
    t_s : float
        When [s]: now if past; never for an infinite ``t_s`` (a window to the end of the run).
    action : callable
        Called with no argument, from a SimPy timeout's callback.
    """
    if math.isfinite(t_s):
        env.timeout(max(t_s - env.now, 0.0)).callbacks.append(lambda ev: action())


@dataclass(frozen=True, kw_only=True)
class Parts:
    """The built components a fault can act on, by the names fault targets use.

    Attributes
    ----------
    env : simpy.Environment
    boards : dict of str to Board
        Every board by name.
    links : dict of str to SerialLink
        Every hub port's databus by port name, and ``slipring``.
    host : HostReceiver
    rev : RevSource
    source : signal source
        What the hub and boards sample (a :class:`SensorFaults` when a fault acts on the
        signals).
    """

    env: object
    boards: dict
    links: dict
    host: object
    rev: object
    source: object


class Injector:
    """How one fault kind acts on the model; a subclass overrides the stages it uses.

    Attributes
    ----------
    order : int
        Faults are installed in increasing ``order``, then in scenario order. It matters
        only where two faults add to one list of a component: the faults of a link act on
        a block in the order they were added, and a transmitter garbles a character before
        the line and the receiver's clock see it, so a board's transmitter fault (0) goes
        onto its databus before the link's own line faults (1).
    moves_edges : bool
        The fault moves the 1/rev edges the pickup gives: the hub's 1/rev channel then
        follows those edges, not the rotor's azimuth.
    """

    order = 0
    moves_edges = False

    def speed(self, f, breakpoints):
        """The rotor-speed breakpoints with fault ``f`` applied (before the build).

        Parameters
        ----------
        f : ScheduledFault
        breakpoints : list of (t_s, rpm)
            Piecewise-linear rotor speed [s], [rpm].

        Returns
        -------
        list of (t_s, rpm)
            Here ``breakpoints`` itself: the fault does not change the speed.
        """
        return breakpoints

    def install(self, f, parts: Parts) -> None:
        """Act on the built components (here: nothing).

        Parameters
        ----------
        f : ScheduledFault
        parts : Parts
        """


#: Every fault kind's injector, by kind.
INJECTORS: dict[str, Injector] = {}


def register(kind: str):
    """Class decorator: an instance of the class is the injector of ``kind``.

    Parameters
    ----------
    kind : str
        A fault kind (:data:`latency_model.faults.spec.KINDS`).
    """
    def add(cls):
        if kind in INJECTORS:
            raise ValueError(f"kind {kind!r} has an injector already ({type(INJECTORS[kind]).__name__})")
        INJECTORS[kind] = cls()
        return cls
    return add


def injector(kind: str) -> Injector:
    """The injector of ``kind``.

    Raises
    ------
    ValueError
        ``kind`` has none, naming the kinds that have one.
    """
    try:
        return INJECTORS[kind]
    except KeyError:
        raise ValueError(f"kind = {kind!r}: no injector; allowed {', '.join(map(repr, INJECTORS))}") from None


# -- the three stages ------------------------------------------------------------------------
def speed_profile(breakpoints, faults):
    """The rotor-speed breakpoints with every fault's speed stage applied, in order.

    Parameters
    ----------
    breakpoints : list of (t_s, rpm)
        The scenario's rotor speed [s], [rpm].
    faults : sequence of ScheduledFault

    Returns
    -------
    list of (t_s, rpm)
        ``breakpoints`` itself when no fault changes the speed [s], [rpm].
    """
    for f in faults:
        breakpoints = injector(f.kind).speed(f, breakpoints)
    return breakpoints


def wrap_source(source, faults, node_names, scales, rev_channel=None):
    """The signal source with the faults' signal stage.

    Parameters
    ----------
    source : signal source
    faults : sequence of ScheduledFault
        Every fault of the run; the sensor faults act on the counts.
    node_names : list of str
        ``hub`` then the boards (a sensor fault's target gives its node).
    scales : callable
        ``scales()`` -> the A/D scale of every node (:func:`node_scales`), made only when
        a fault needs it.
    rev_channel : int or None
        The hub channel wired to the 1/rev pickup, which follows the pickup's edges when a
        fault moves them; None: leave it (a timing-only run's counts are random).

    Returns
    -------
    signal source
        ``source`` itself when no fault acts on the signals, else a :class:`SensorFaults`.
    """
    sensor = [f for f in faults if isinstance(injector(f.kind), SensorInjector)]
    follow = rev_channel is not None and any(injector(f.kind).moves_edges for f in faults)
    if not sensor and not follow:
        return source
    return SensorFaults(source, sensor, node_names, scales(), toggle_channel=rev_channel if follow else None)


def install(faults, parts: Parts) -> None:
    """Install every fault's injector on the built components (before the run).

    Parameters
    ----------
    faults : sequence of ScheduledFault
        In scenario order; installed by :attr:`Injector.order`, then in that order.
    parts : Parts
    """
    if isinstance(parts.source, SensorFaults):
        parts.source.follow(parts.rev)
    for f in sorted(faults, key=lambda f: injector(f.kind).order):
        injector(f.kind).install(f, parts)


# -- sensors ------------------------------------------------------------------------------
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
    random counts have ``source.top`` levels.

    Parameters
    ----------
    scn : Scenario
        Its ``sensors``, ``hub`` and ``boards`` sections.
    source : signal source
        A :class:`~latency_model.sources.RandomCounts` sets the top count.

    Returns
    -------
    list of _NodeScale
        Per node: counts [count] and exact-value units ([in/s²]; hub: [rad]) per unit of
        a fault's value, mid-scale and top count.
    """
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
    """One sensor fault's state in a :class:`SensorFaults`: the fault, its injector, its
    own generator, and what a stuck channel holds."""

    __slots__ = ("f", "injector", "rng", "frozen")

    def __init__(self, f):
        self.f = f
        self.injector = injector(f.kind)
        self.rng = f.rng()
        self.frozen = None


class SensorInjector(Injector, abc.ABC):
    """A fault of the A/D counts: :meth:`apply` changes one node's sample in its window."""

    @abc.abstractmethod
    def apply(self, a: _Active, c, v, ch, u, w, sc: _NodeScale, t_s: float) -> None:
        """Change the sample of one node taken at ``t_s`` [s], in place.

        Parameters
        ----------
        a : _Active
            The fault (``a.f``), its generator (``a.rng``) and its state.
        c : numpy.ndarray of int64
            Every channel's counts [count].
        v : numpy.ndarray of float or None
            Every channel's exact value (None: not recorded) [the channel's unit].
        ch : slice or list of int
            The fault's channels (every channel: ``slice(None)``).
        u, w : numpy.ndarray
            Per fault channel: counts and exact-value units per unit of the fault's value.
        sc : _NodeScale
            The node's mid-scale and top count.
        t_s : float
            The sample's start, in the window [s].
        """


@register("sensor_stuck")
class HoldCounts(SensorInjector):
    """The counts (and values) of the window's first sample, held."""

    def apply(self, a, c, v, ch, u, w, sc, t_s):
        if a.frozen is None:
            a.frozen = (c[ch].copy(), None if v is None else v[ch].copy())
        c[ch] = a.frozen[0]
        if v is not None and a.frozen[1] is not None:
            v[ch] = a.frozen[1]


@register("sensor_dropout")
class OpenInput(SensorInjector):
    """0 counts: the open input at the rail (value ``-mid * LSB``)."""

    def apply(self, a, c, v, ch, u, w, sc, t_s):
        c[ch] = 0
        if v is not None:
            v[ch] = -sc.mid * w / u


class _Offset(SensorInjector):
    """``c + round(x * u)``, the value ``+ x * w``, for the offset ``x`` of :meth:`offset`."""

    def apply(self, a, c, v, ch, u, w, sc, t_s):
        x = self.offset(a, len(u), t_s)
        c[ch] = c[ch] + np.rint(x * u).astype(np.int64)
        if v is not None:
            v[ch] = v[ch] + x * w

    @abc.abstractmethod
    def offset(self, a: _Active, n: int, t_s: float) -> np.ndarray:
        """The offset of the ``n`` fault channels at ``t_s`` [s], in the fault's unit."""


@register("sensor_bias")
class BiasCounts(_Offset):
    """``value`` added: a bias step."""

    def offset(self, a, n, t_s):
        return np.full(n, a.f.value)


@register("sensor_drift")
class DriftCounts(_Offset):
    """``value * (t - start_s)`` added: a bias growing from the window's start."""

    def offset(self, a, n, t_s):
        return np.full(n, a.f.value * (t_s - a.f.start_s))


@register("sensor_noise")
class NoiseCounts(_Offset):
    """``value * n`` added, ``n ~ N(0, 1)`` from the fault's own generator."""

    def offset(self, a, n, t_s):
        return a.f.value * a.rng.standard_normal(n)


@register("sensor_saturation")
class ClipCounts(SensorInjector):
    """Counts clipped to ``mid ± round(value * u)``: a reduced full scale."""

    def apply(self, a, c, v, ch, u, w, sc, t_s):
        f = a.f
        lim = np.rint(f.value * u).astype(np.int64)
        c[ch] = np.clip(c[ch], sc.mid - lim, sc.mid + lim)
        if v is not None:
            v[ch] = np.clip(v[ch], -f.value * w, f.value * w)


class SensorFaults:
    """A signal source with the sensor faults applied (the source's other attributes
    pass through).

    For a sample whose start ``t`` is in a fault's window, on the fault's channel (or
    every channel), each fault's :meth:`SensorInjector.apply` changes the counts, in
    scenario order; then the counts are clipped to the A/D's ``0 .. top``. The exact value
    in ``rec.values`` moves by the same amount in its own unit (not quantised), so the
    ``ideal_adc`` observer sees the fault too (a stuck or saturated value is not re-clipped
    to the A/D range).

    Parameters
    ----------
    source : signal source
    faults : sequence of ScheduledFault
        The sensor faults (others are left out).
    node_names : list of str
        ``hub`` then the boards (a fault's target gives its node).
    scales : list of _NodeScale
        From :func:`node_scales`.
    toggle_channel : int or None
        The hub channel that reads the 1/rev pickup: it follows the edges the pickup
        gave once :meth:`follow` has the pulse source.
    """

    def __init__(self, source, faults, node_names, scales, toggle_channel=None):
        self.source = source
        self.scales = scales
        self._by_node: dict[int, list[_Active]] = {}
        for f in faults:
            if isinstance(injector(f.kind), SensorInjector):
                self._by_node.setdefault(node_names.index(f.target), []).append(_Active(f))
        self.toggle_channel = toggle_channel
        self.rev = None

    def __getattr__(self, name):
        if name == "source":  # not set yet (a copy being built): no recursion
            raise AttributeError(name)
        return getattr(self.source, name)

    def follow(self, rev) -> None:
        """Make the hub's 1/rev channel follow the edges of ``rev`` (a
        :class:`~latency_model.components.rev_source.RevSource`); nothing without a
        ``toggle_channel``."""
        if self.toggle_channel is not None:
            self.rev = rev

    def hub_counts(self, rec, start_s: float, offsets_s):
        """The hub's counts, with its faults (see the source's ``hub_counts``)."""
        c = self.source.hub_counts(rec, start_s, offsets_s)
        active = self._by_node.get(0)
        if active is not None:
            c = self._apply(0, active, c, rec, start_s)
        if self.rev is not None:
            c = self._toggle(c, rec)
        return c

    def _toggle(self, counts, rec):
        """The hub's 1/rev channel follows the edges the pickup *gave*.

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
        """Board ``index``'s counts, with its faults (see the source's ``board_counts``)."""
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
            ch = slice(None) if a.f.channel is None else [a.f.channel]
            a.injector.apply(a, c, v, ch, sc.counts_per_unit[ch], sc.value_per_unit[ch], sc, t_s)
        np.clip(c, 0, sc.top, out=c)
        if v is not None:
            rec.values[node] = v
        return c.tolist()


# -- boards ---------------------------------------------------------------------------------
@register("board_dead")
class CutPower(Injector):
    """The board without power for the window (``Board.power``)."""

    def install(self, f, parts):
        b = parts.boards[f.target]
        at(parts.env, f.start_s, lambda: b.power(False))
        at(parts.env, f.end_s, lambda: b.power(True))


@register("board_reset")
class Reboot(Injector):
    """The board without power for the window (the reboot), then ``Board.reset``."""

    def install(self, f, parts):
        b = parts.boards[f.target]

        def back():
            b.power(True)
            b.reset()
        at(parts.env, f.start_s, lambda: b.power(False))
        at(parts.env, f.end_s, back)


@register("board_late")
class DelayReplies(Injector):
    """The board's command handling ``delay_s`` longer for the window (``Board.delay_commands``)."""

    def install(self, f, parts):
        b, d = parts.boards[f.target], f.delay_s
        at(parts.env, f.start_s, lambda: b.delay_commands(d))
        at(parts.env, f.end_s, lambda: b.delay_commands(-d))


@register("board_intermittent")
class MissRequests(Injector):
    """Each request to the board in the window missed with probability ``rate``
    (``Board.add_rx_filter``; one draw of the fault's generator per request heard)."""

    def install(self, f, parts):
        b = parts.boards[f.target]
        rng = f.rng()
        name, start, end, rate = b.name, f.start_s, f.end_s, f.rate

        def miss(ev):
            return (ev.route.kind == "request" and ev.route.peer == name and start <= ev.env.now < end
                    and rng.random() < rate)
        b.add_rx_filter(miss)


@register("board_corrupt")
class CorruptTransmitter(Injector):
    """Each byte the board sends in the window XORed with a nonzero random mask with
    probability ``rate``: a line fault of its databus restricted to its transmitter."""

    def install(self, f, parts):
        b = parts.boards[f.target]
        b.bus.add_fault(LineFault(kind="corrupt", start_s=f.start_s, end_s=f.end_s, p=f.rate, rng=f.rng(),
                                  talker=b.name))


# -- links ----------------------------------------------------------------------------------
class _Line(Injector):
    """A :class:`~latency_model.components.links.LineFault` of kind :attr:`line` on the
    target link, with probability ``rate``."""

    order = 1
    line = ""

    def p(self, f) -> float:
        """The line fault's parameter: a probability per bit or byte [-]."""
        return f.rate

    def install(self, f, parts):
        parts.links[f.target].add_fault(LineFault(kind=self.line, start_s=f.start_s, end_s=f.end_s, p=self.p(f),
                                                  rng=f.rng()))


@register("link_ber")
class FlipBits(_Line):
    """Each bit of each character's frame flips with probability ``rate``."""
    line = "ber"


@register("link_drop")
class DropBytes(_Line):
    """Each byte lost with probability ``rate``."""
    line = "drop"


@register("link_insert")
class InsertBytes(_Line):
    """A random byte after each byte with probability ``rate``."""
    line = "insert"


@register("link_framing")
class FlagBytes(_Line):
    """Each byte flagged with a framing error with probability ``rate``."""
    line = "framing"


@register("baud_mismatch")
class ResampleCharacters(_Line):
    """The receiver's clock ``1 + value`` times the sender's baud."""
    line = "baud"

    def p(self, f) -> float:
        """The relative baud error ``value`` [-]."""
        return f.value


# -- the 1/rev pickup -----------------------------------------------------------------------
class _Pickup(Injector):
    """A fault of the 1/rev pickup or its wiring (the ``RevSource`` hooks)."""

    moves_edges = True


@register("rev_lost")
class OpenPickup(_Pickup):
    """The passes in the window give no edge."""

    def install(self, f, parts):
        parts.rev.add_edge_filter(lambda t_s: not f.active(t_s))


@register("rev_spurious")
class NoisePickup(_Pickup):
    """Extra edges at the instants of a Poisson process of ``rate`` [1/s] in the window."""

    def install(self, f, parts):
        rng, mean_s, end_s = f.rng(), 1.0 / f.rate, f.end_s

        def next_s(after_s):
            t = after_s + float(rng.exponential(mean_s))
            return t if t < end_s else math.inf
        parts.rev.add_edge_times(next_s, f.start_s)


@register("rev_doubled")
class BouncePickup(_Pickup):
    """Each edge in the window followed by a second one ``delay_s`` later."""

    def install(self, f, parts):
        bounce = (f.delay_s,)
        parts.rev.add_extra_edges(lambda t_s: bounce if f.active(t_s) else ())


@register("rev_jitter")
class JitterPickup(_Pickup):
    """Each edge in the window ``abs(N(0, value))`` late, from the fault's own generator."""

    def install(self, f, parts):
        rng, sigma_s = f.rng(), f.value

        def delay(t_s):
            return abs(float(rng.normal(0.0, sigma_s))) if f.active(t_s) else 0.0
        parts.rev.add_edge_delay(delay)


# -- the rotor speed ------------------------------------------------------------------------
def _floats(pts) -> list[tuple[float, float]]:
    return [(float(t), float(r)) for t, r in pts]


def _rpm_at(pts, t: float) -> float:
    """The piecewise-linear speed of breakpoints ``pts`` at ``t`` (held outside them) [rpm]."""
    ts = [p[0] for p in pts]
    return float(np.interp(t, ts, [p[1] for p in pts]))


@register("rpm_step")
class StepSpeed(Injector):
    """The speed goes from its value at ``start_s`` to ``value`` over :data:`RPM_STEP_S`,
    stays there to ``end_s``, and (a finite window) returns over another
    :data:`RPM_STEP_S` to what the schedule then is; a profile of its own afterwards
    (``rotor.rpm_profile``) is overridden for the window and resumes after it."""

    def speed(self, f, breakpoints):
        pts = _floats(breakpoints)
        a = f.start_s
        new = [(a, _rpm_at(pts, a)), (a + RPM_STEP_S, f.value)]
        if math.isfinite(f.end_s):
            b = max(f.end_s, a + 2 * RPM_STEP_S)
            new += [(b, f.value), (b + RPM_STEP_S, _rpm_at(pts, b + RPM_STEP_S))]
            tail = [p for p in pts if p[0] > b + RPM_STEP_S]
        else:
            tail = []
        return [p for p in pts if p[0] < a] + new + tail


@register("rpm_ramp")
class RampSpeed(Injector):
    """A linear ramp from the speed at ``start_s`` to ``value`` at
    ``end_s = start_s + duration_s``, then held at ``value``."""

    def speed(self, f, breakpoints):
        pts = _floats(breakpoints)
        a = f.start_s
        return [p for p in pts if p[0] < a] + [(a, _rpm_at(pts, a)), (f.end_s, f.value)]


# -- the host -------------------------------------------------------------------------------
@register("host_overload")
class OverloadHost(Injector):
    """The host's compute time per frame ``value`` for the window (``HostReceiver.set_compute_s``)."""

    def install(self, f, parts):
        host = parts.host
        normal = host.compute_s
        at(parts.env, f.start_s, lambda: host.set_compute_s(f.value))
        at(parts.env, f.end_s, lambda: host.set_compute_s(normal))
