"""The hub's sample clock, locked to the 1/rev pulse as the firmware does it.

On every 1/rev edge the hub reads its rev-period timer (``timer_hz``), which it cleared on
the previous edge, as the rev period in whole ticks, ``floor(period * timer_hz)``, clears
it, and divides the reading by the samples per rev in integer arithmetic:
``sub_ticks = period_ticks // N``. The
first sample of the rev is taken on the edge, and samples 1 .. N-1 at
``edge + k * sub_ticks / timer_hz``; then the clock waits for the next edge
(McKillip & Keller 2011, "Electronic System Delays").

With no edge within ``lost_pulse_factor`` measured periods, or with a measured rotation
at or below ``min_rpm``, the clock free-runs at ``fallback_hz`` (the paper: about 140 Hz
when not rotating). It locks again at the second edge after the pulse returns, when it
has a period to divide.

The timer's width enters through those two numbers (see :class:`latency_model.scenario.Clock`):
a rev-period timer of ``b`` bits saturates at ``2**b - 1`` ticks, so a reading of that
many ticks or more is no rotation (``min_rpm = 60 * timer_hz / (2**b - 1)``), and the
saturated count divided by the samples per rev is the free-running period
(``fallback_hz = timer_hz / ((2**b - 1) // N)``). :func:`latency_model.clock.max_period_ticks`
is the one place the threshold is computed; the clock's integer arithmetic is
:mod:`latency_model.clock`.

An edge that comes before sample N-1 (the rotor sped up) restarts the rev: the pending
samples are dropped and counted in :attr:`short_revs`.

The clock is interrupt-driven, like the firmware: a timer callback on one SimPy timeout
at a time (the next sample, the lost-pulse deadline or the next free-running trigger),
and the input capture :meth:`HubClock.edge`, which supersedes the pending timeout (it
still fires, and is ignored). This is the timeline of a SimPy process that sleeps on
that timeout and is interrupted by the edge, with the same events in the same order,
without a generator to resume at every trigger. Told when the next edge is sure to come
(:attr:`HubClock.sure_edge_s`, the model's 1/rev source without hooks), the clock does not
make a lost-pulse timeout that edge would supersede: it would fire mid-rev and do nothing.
"""

from __future__ import annotations

import math

from latency_model.clock import max_period_ticks, timer_ticks


class HubClock:
    """A clock that calls ``on_trigger(k_in_rev, rev, locked)`` at each sample instant.

    ``k_in_rev`` is the sample's index in its rev (0 on the edge), or -1 when free-running.

    Parameters
    ----------
    env : simpy.Environment
    spec : ClockSpec
        Samples per rev, timer rate, free-running rate, lost-pulse factor, ``min_rpm``
        (rotation at or below it is none: a timer reading of :func:`~latency_model.clock.max_period_ticks` or
        more) and the optional warm start ``(last_edge_s, period_s)`` of a clock already
        locked before t = 0 [s].
    on_trigger : callable

    Notes
    -----
    Create the clock before the :class:`RevSource` that calls :meth:`edge`, so that its
    first timeout is scheduled before the first edge's.
    """

    def __init__(self, env, spec, on_trigger):
        self.env = env
        self.spec = spec
        samples_per_rev, timer_hz, min_rpm = spec.samples_per_rev, spec.timer_hz, spec.min_rpm
        fallback_hz, lost_pulse_factor, warm_start = spec.fallback_hz, spec.lost_pulse_factor, spec.warm_start
        self.n = samples_per_rev
        self.timer_hz = timer_hz
        self.fallback_s = 1.0 / fallback_hz
        self.lost_factor = lost_pulse_factor
        self.max_period_ticks = max_period_ticks(min_rpm, timer_hz)
        self.on_trigger = on_trigger
        self.rev = -1
        self.k = -1
        self.next_k = 0
        self.locked = False
        self.sub_ticks = 0
        self.period_ticks = 0
        self.anchor_s = 0.0
        self.last_edge_s: float | None = None  # when the rev-period timer was last cleared [s]
        self.short_revs = 0
        self.lost_edges = 0
        self.triggers = 0
        self.free_next_s = env.now  # next free-running trigger [s]
        if warm_start is not None:
            edge_s, period_s = float(warm_start[0]), float(warm_start[1])  # not numpy scalars
            self.last_edge_s = edge_s
            ticks = timer_ticks(period_s, timer_hz)
            if ticks < self.max_period_ticks:
                self._lock(edge_s, ticks)
            if self.locked:
                # The first pending sample of that warm rev at or after t = 0.
                nk = math.ceil((env.now - edge_s) / self.sub_period_s - 1e-9)
                self.next_k = min(max(nk, 1), self.n)
        self._pending = None  # the timeout the clock waits on
        #: ``sure_edge_s() -> float``, or None: the instant of the next 1/rev edge that is sure
        #: to reach :meth:`edge` (:meth:`RevSource.sure_edge_s
        #: <latency_model.components.rev_source.RevSource.sure_edge_s>`) [s]. A lost-pulse
        #: deadline after it would only be superseded: its timeout is not made (the edge's
        #: handling makes the next one), unless :meth:`edges_unsure` says so in time.
        self.sure_edge_s = None
        self._unmade_s = None  # the instant of the lost-pulse timeout not made [s]
        self._wait()

    def _lock(self, edge_s: float, period_ticks: int) -> None:
        self.period_ticks = period_ticks
        self.sub_ticks = period_ticks // self.n
        self.anchor_s = edge_s
        self.locked = self.sub_ticks > 0
        self.k = 0
        self.next_k = 1
        self.rev += 1

    @property
    def sub_period_s(self) -> float:
        """The divided period: time between samples when locked [s]."""
        return self.sub_ticks / self.timer_hz

    def edge(self, t_s: float) -> None:
        """The 1/rev input capture: called at the edge. It supersedes the pending timeout.

        Parameters
        ----------
        t_s : float
            The edge's instant, ``env.now`` [s].
        """
        self._pending = None
        self._unmade_s = None
        self._on_edge(t_s)
        self._wait()

    def edges_unsure(self) -> None:
        """The next edge is no longer sure to come (a hook was added to the 1/rev source):
        make the lost-pulse timeout that was left out, to fire at the very instant it would have.

        It is a newer SimPy event than the one it stands for, so an event made in between for
        that very instant now comes before it. The model adds its 1/rev hooks (the faults')
        before the run, when nothing has been left out, so its runs never take this path."""
        fire = self._unmade_s
        if fire is None:
            return
        self._unmade_s = None
        now = self.env.now
        delay = fire - now
        while now + delay < fire:  # the delay SimPy's ``now + delay`` gives ``fire`` with
            delay = math.nextafter(delay, math.inf)
        while now + delay > fire:
            delay = math.nextafter(delay, -math.inf)
        ev = self._pending = self.env.timeout(delay)
        ev.callbacks.append(self._timer)

    def _fire(self) -> None:
        self.triggers += 1
        self.on_trigger(self.k if self.locked else -1, self.rev, self.locked)

    def _on_edge(self, t_s: float) -> None:
        prev, self.last_edge_s = self.last_edge_s, t_s
        if prev is None:
            return  # first edge seen: nothing to divide yet, keep free-running
        ticks = timer_ticks(t_s - prev, self.timer_hz)  # the timer was cleared at the last edge
        if ticks >= self.max_period_ticks:
            self.locked = False
            return
        if self.locked and self.next_k < self.n:
            self.short_revs += 1
        self._lock(t_s, ticks)
        if self.locked:
            self._fire()  # the first sample of a rev is taken on the edge

    def _deadline_s(self) -> float:
        """The clock's next deadline: a sample of the rev, the lost-pulse deadline, or the
        next free-running trigger [s]."""
        if self.locked and self.next_k < self.n:
            return self.anchor_s + self.next_k * self.sub_ticks / self.timer_hz
        if self.locked:
            return self.anchor_s + self.lost_factor * self.period_ticks / self.timer_hz
        return self.free_next_s

    def next_fire_s(self) -> float:
        """The instant the timeout the clock starts next fires, as SimPy schedules it
        (``now + delay``) [s]. Asked from within ``on_trigger``, it is the next trigger's
        instant unless a 1/rev edge comes first (an edge is a SimPy event of its own)."""
        now = self.env.now
        delay = self._deadline_s() - now
        return now + (delay if delay > 0.0 else 0.0)

    def _wait(self) -> None:
        """Start the timeout to the clock's next deadline (:meth:`_deadline_s`)."""
        env = self.env
        delay = self._deadline_s() - env.now
        if self.sure_edge_s is not None and self.locked and self.next_k >= self.n:
            fire = env.now + (delay if delay > 0.0 else 0.0)
            if self.sure_edge_s() < fire:
                # The lost-pulse deadline, after the next edge (whose timeout was made first):
                # this one would only be superseded.
                self._pending = None
                self._unmade_s = fire
                return
        ev = self._pending = env.timeout(delay if delay > 0.0 else 0.0)
        ev.callbacks.append(self._timer)

    def _timer(self, ev) -> None:
        """The timeout ran out with no edge before it."""
        if ev is not self._pending:
            return  # an edge came first, and started a new wait
        if self.locked and self.next_k < self.n:
            k = self.k = self.next_k
            self.next_k = k + 1
            self.triggers += 1  # :meth:`_fire`, inline (locked)
            self.on_trigger(k, self.rev, True)
        elif self.locked:
            self.lost_edges += 1
            self.locked = False
            self.free_next_s = self.env.now
        else:
            # Free-running: an edge that does not lock leaves this schedule alone.
            self.free_next_s += self.fallback_s
            self._fire()
        self._wait()
