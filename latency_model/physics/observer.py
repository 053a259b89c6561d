"""The kinematic observer of McKillip & Keller (2011, "Rotor State Estimation").

The observer of one blade is a composition of small parts, each with its own module:

* :class:`~latency_model.physics.reconstruction.Reconstruction`: β̈ and Ω²β from the
  out-of-plane accelerometers at the *assumed* sensor positions (least squares on the
  paper's sensor matrix; mode ``no_coriolis``: the blade sensors alone, the paper's
  Figure 15 case);
* :class:`~latency_model.physics.complementary.ComplementaryFilter`: the paper's filter
  in discrete time (Tustin or zero-order hold) at each update's measured sample interval
  and rotor speed. With the paper's gains ``K1 = K2 = Ω`` its damping ratio is 0.5, not
  the critical damping the paper states (:func:`filter_poles`);
* :class:`~latency_model.physics.speed_estimate.RotorSpeedEstimate`: the host's time axis
  from the hub packet's timer, and Ω from the hub's 1/rev toggle channel (assumed from the
  sample intervals before two toggles; lost pulses and a stopped rotor declared);
* :class:`~latency_model.physics.accommodation.Accommodation`: channel health, the
  reconstruction from the channels that remain, HELD / COASTING / INVALID frames;
* :class:`~latency_model.physics.observer_log.ObserverLog`: one row per update
  (:attr:`KinematicObserver.rec`), the samples and the declarations.

**Statuses.** Every update records a ``status`` (:data:`STATUS`): VALID, HELD, COASTING,
REDUCED or INVALID (the rules are in :mod:`latency_model.physics.accommodation`).
Listeners hear every estimate but the INVALID ones.

**Settling after a restart.** A filter restarted from rest within the run (after an
INVALID stretch or a frame gap, or when Ω is measured again) has a start-up transient like
the paper's Figure 18, which is not yet an estimate: its updates are recorded, with their
values, as INVALID for the filter's 2 % settling time (:func:`settling_time_s`, 0.255 s =
1.27 revs with the paper's gains at 300 rpm), and the listeners do not hear them. The
run's own start-up is covered by the start-up rule of the metrics and the delay fit
instead, so that a run without faults has no INVALID update.

**The last resort: the Hall flap angle.** With no accelerometer set that determines the
reconstruction, the hub's Hall flap channel of the blade (hub channel ``2 (blade − 1)``)
is the position input ``β_r`` of the filter, and its acceleration input is **zero**.
The filter is then ``β̂/β = (K1 s + K2 Ω) / (s² + K1 s + K2 Ω)``: unity at DC (the
coning, most of β, is exact) and no lag there; at 1/rev it gives |β̂/β| = √2 at −45°
with the paper's gains (a 25 ms lag at 300 rpm), 1.12 at −27° with the critical ones.
The alternative, the flap equation's dominant term ``β̈ ≈ −ν² Ω² β`` as the acceleration
input, is exact near ω = νΩ but gives ``β̂/β = 1 − ν² Ω / K2`` at DC (−0.18 at 300 rpm
with the paper's gains: the coning with the wrong sign), so it is not used.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from operator import eq, mul, sub

import numpy as np

from latency_model.physics.accommodation import (
    COASTING,
    HELD,
    INVALID,
    REDUCED,
    SILENCE_FRAMES,
    STATUS,
    VALID,
    Accommodation,
    AccommodationSpec,
    accommodation_spec,
)
from latency_model.physics.complementary import (
    GAIN_PRESETS,
    ComplementaryFilter,
    filter_matrices,
    filter_poles,
    settling_time_s,
)
from latency_model.physics.observer_log import COLUMNS, ObserverLog
from latency_model.physics.reconstruction import Reconstruction
from latency_model.physics.speed_estimate import TWO_PI, RotorSpeedEstimate

__all__ = ["STATUS", "VALID", "HELD", "COASTING", "REDUCED", "INVALID", "AccommodationSpec", "accommodation_spec",
           "ObserverSpec", "KinematicObserver", "filter_poles", "filter_matrices", "settling_time_s",
           "GAIN_PRESETS", "QUEUED_UPDATES"]

#: Most updates :meth:`KinematicObserver.queue_frame` and :meth:`~KinematicObserver.queue_silence`
#: hold before they are run [-] (at the paper rig's 320 frames per second, 3.2 s of them).
QUEUED_UPDATES = 1024
#: Queued updates :meth:`KinematicObserver.flush` takes as arrays when at least this many are
#: left, at most the second many at a time [-].
BATCH_MIN, BATCH_MAX = 16, 256


@dataclass(frozen=True, kw_only=True)
class ObserverSpec:
    """What the observer is, as data (made by :func:`latency_model.hardware.observer_spec`).

    Attributes
    ----------
    blade : int
        The blade it estimates (1..).
    mode : {"full", "no_coriolis"}
    k1_per_rev, k2_per_rev : float
        Filter gains ``K1 = k1 Ω``, ``K2 = k2 Ω`` [-].
    discretization : {"tustin", "zoh"}
    assumed_hinge_in : float
        Hinge offset the reconstruction assumes [in].
    assumed_stations_in : tuple of float or None
        Stations it assumes, one per normal channel used (None: the true ones) [in].
    ideal_adc : bool
        Take the exact sampled values instead of the decoded counts (a board whose reply holds
        no sample of the frame, its sample command lost, is then a board without data in it).
    samples_per_rev : int
        N, the hub's samples per rev [-].
    timer_hz : float
        The hub packet's timer rate [Hz].
    timer_bits : int
        Width of the timer field [bit] (0: no timer in the packet).
    n_blades : int
        Blades of the rotor [-] (the 1/rev toggle is hub channel ``2 n_blades``).
    hall_mid : int
        Mid-scale count of the hub's Hall channels (the 1/rev toggle threshold) [count].
    nominal_dt_s : float
        Frame interval assumed before the timer gives one [s].
    min_rpm : float
        With no 1/rev toggle for ``60 / min_rpm`` s the rotor is taken as stopped [rpm].
    accommodation : AccommodationSpec or None
        Statuses, failed-channel rules and the lost-pulse bound (None: the defaults of
        :class:`~latency_model.physics.accommodation.AccommodationSpec`; built from a
        scenario by :func:`~latency_model.physics.accommodation.accommodation_spec`).
    """

    blade: int
    mode: str
    k1_per_rev: float
    k2_per_rev: float
    discretization: str
    assumed_hinge_in: float
    assumed_stations_in: tuple | None
    ideal_adc: bool
    samples_per_rev: int
    timer_hz: float
    timer_bits: int
    n_blades: int
    hall_mid: int
    nominal_dt_s: float
    min_rpm: float
    accommodation: AccommodationSpec | None = None


class KinematicObserver:
    """Reconstruction and complementary filter for one blade, on the host.

    Parameters
    ----------
    spec : ObserverSpec
    sensor_boards : list of (board_index, BoardSensors)
        The boards whose accelerometers it uses (in scenario order).

    Attributes
    ----------
    listeners : list of callable
        Each is called as ``listener(t_avail_s, blade, beta_hat_rad, beta_dot_hat_rad_s)``
        when an estimate is produced (``blade`` 1..), at the instant it is available
        to the control law (a closed loop attaches here): for VALID, REDUCED, HELD and
        COASTING estimates, never for INVALID ones (the law holds its last command).
    reconstruction : Reconstruction
    filter : ComplementaryFilter
    speed : RotorSpeedEstimate
    accommodation : Accommodation
    log : ObserverLog
        The parts (module docstring). While updates are queued (:meth:`queue_frame`, an
        open-loop run) they hold the state of those run so far: :meth:`flush` runs the
        rest (the properties below do it first).
    fast_path : bool
        Take a steady update (below) by the short path (False: by the parts' general
        methods; the two give the same result, bit for bit).

    Notes
    -----
    A *steady* update is the usual one: Ω measured from two 1/rev toggles and no toggle
    in this frame, the interval within the bounds, every board's packet in, every count
    off the rails, no channel failed nor a stuck test that reads a window, the nominal
    reconstruction from the counts, the filter running. :meth:`on_frame` takes it in one
    method, with the parts' floating-point operations in their order; :meth:`flush` takes
    a run of queued steady updates as arrays (the same operations, element by element);
    anything else (or ``fast_path`` False) goes through the parts one by one.
    """

    #: Columns of :attr:`rec`, in the order of the rows kept per update.
    COLUMNS = COLUMNS

    def __init__(self, spec: ObserverSpec, sensor_boards):
        self.spec = spec
        self.blade = spec.blade
        self.listeners: list = []
        acc = spec.accommodation if spec.accommodation is not None else AccommodationSpec()
        self.reconstruction = recon = Reconstruction(
            sensor_boards, mode=spec.mode, hinge_in=spec.assumed_hinge_in,
            assumed_stations_in=spec.assumed_stations_in, ideal_adc=spec.ideal_adc, hall_mid=spec.hall_mid,
            hall_lsb_rad=acc.hall_lsb_rad, blade=spec.blade)
        self.filter = ComplementaryFilter(k1_per_rev=spec.k1_per_rev, k2_per_rev=spec.k2_per_rev,
                                          discretization=spec.discretization)
        self.log = log = ObserverLog(len(recon.channels))
        self.accommodation = Accommodation(acc, recon, hall_top=2 * spec.hall_mid - 1,
                                           nominal_dt_s=spec.nominal_dt_s, events=log.events)
        self.speed = RotorSpeedEstimate(
            samples_per_rev=spec.samples_per_rev, timer_hz=spec.timer_hz, timer_bits=spec.timer_bits,
            toggle_index=2 * spec.n_blades, toggle_threshold=spec.hall_mid, nominal_dt_s=spec.nominal_dt_s,
            min_rpm=spec.min_rpm, lost_pulse_revs=acc.lost_pulse_revs, gap_dt_s=self.accommodation.gap_dt_s,
            events=log.events)
        # Per-update constants and the parts' methods, bound once (the update is on the
        # hot path: one call per part).
        self._hall_idx = 2 * (spec.blade - 1)
        self._count_index = recon.count_index
        self._nominal = recon.nominal
        self._gap_dt_s = self.accommodation.gap_dt_s
        self._speed_update = self.speed.update
        self._check = self.accommodation.check
        self._reconstruct = recon.reconstruct
        self._step = self.filter.step
        self._columns = log.columns
        self._extend_samples = log.extend_samples
        self._toggle_items: dict = {}  # on-board processing: hub items carrying the rev toggle
        self.fast_path = True
        self._ideal = spec.ideal_adc
        h = self.accommodation.health
        # The channels' stuck tests, for the short path as arrays: (channel, its references, whether
        # every reference's span is above 0) of each channel with references.
        self._stuck_tests = [(ch, np.array(ref, dtype=np.intp), all(h.ref_spans[r] > 0 for r in ref))
                             for ch, ref in enumerate(h.refs) if ref]
        self._mids = [mid for mid, _ in recon._scale]  # the reconstruction's (mid count, LSB) per channel
        self._lsbs = [lsb for _, lsb in recon._scale]
        # The estimate's run state: whether the filter has run (a restart is then not the
        # run's start-up), a restart pending, the end of its settling (estimates INVALID
        # until then) [s], and the last estimate (β̂, β̂̇), for HELD.
        self._ran = False
        self._restarted = False
        self._settle_until = -math.inf
        self._queue: list = []  # updates queued by queue_frame / queue_silence, in order
        self._last_out = None
        # While no frame arrives (the host's watchdog, :meth:`on_silence`): whether the
        # outage is declared, and the time the filter has coasted over in it [s] (the next
        # frame's interval, from the hub timer, spans it already).
        self._silent = False
        self._coasted_s = 0.0

    # -- the update -----------------------------------------------------------------------
    def on_frame(self, rec, hub_items, hub_timer, board_items, t_avail: float) -> None:
        """One observer update, run by the host when the compute time has elapsed.

        Parameters
        ----------
        rec : object
            The frame record (``frame``, and ``values``, the exact sampled values by node
            [in/s²], read with ``ideal_adc``).
        hub_items : sequence of int
            The hub packet's counts (Hall flap angles, the 1/rev toggle) [count].
        hub_timer : int or None
            The hub packet's timer [tick].
        board_items : sequence of list or None
            The boards' counts by board index [count]; None for a board whose packet the
            frame lacks (a partial frame).
        t_avail : float
            When the estimate is available to the control law [s].
        """
        if self.fast_path and self._steady_run(((rec, hub_items, hub_timer, board_items, t_avail),), 0):
            return
        self._update(rec, hub_items, hub_timer, board_items, t_avail)

    def _update(self, rec, hub_items, hub_timer, board_items, t_avail: float) -> None:
        """:meth:`on_frame` by the parts' general methods."""
        frame = rec.frame
        if self._ideal:
            values = rec.values
            if any(b is not None and values[bi + 1] is None for bi, b in enumerate(board_items)):
                # A board that replied without sampling in this frame (its sample command lost on
                # the databus) sent its last counts: there are no exact values of this frame to take,
                # so it is a board without data in it.
                board_items = [None if values[bi + 1] is None else b for bi, b in enumerate(board_items)]
        coasted = 0.0
        if self._silent:
            self._silent = False
            coasted, self._coasted_s = self._coasted_s, 0.0
        dt, om = self._speed_update(hub_items, hub_timer, frame, t_avail, self._ran)
        if not (om > 0 and 0 < dt < math.inf):
            self._no_estimate(frame, dt, om, t_avail)
            return
        if dt > self._gap_dt_s and self._ran:
            # No frame for longer than hold + coast frames (the hub clock waiting for a lost
            # 1/rev edge, a silent hub): as if that many frames had had no data. One step of
            # the filter across the gap is no estimate; it restarts from rest and settles.
            self.accommodation.frame_gap()
        # Channel health: the counts of the channels in use, and the blade's Hall flap angle.
        counts = [None if (b := board_items[bi]) is None else b[ch] for bi, ch in self._count_index]
        counts.append(hub_items[self._hall_idx])
        bad, sol, resumed = self._check(counts, frame, t_avail)
        if sol is None:
            self._no_data(frame, dt, om, t_avail, self.reconstruction.samples_of(rec.values, board_items))
            return
        s, bdd, om2b = self._reconstruct(counts, rec.values, board_items, bad, sol, om)
        self._extend_samples(s)
        status = VALID if sol is self._nominal else REDUCED
        if resumed:
            self.filter.reset()  # back from INVALID: restart from rest
            coasted = 0.0
            self._restarted = self._ran
        self._ran = True
        t_host = self.speed.t_host
        if self._restarted:
            # The filter started from rest, and its start-up transient is not an estimate
            # yet: INVALID for the filter's 2 % settling time, 4 / min|Re p| of its poles at
            # the measured Ω (8 / Ω with the paper's gains: 1.27 revs).
            self._restarted = False
            self._settle_until = t_host + self.filter.settling_time_s(om)
        if t_host < self._settle_until:
            status = INVALID
        if self.accommodation.reinit:
            # Re-initialised on the new sensor set's position input, at rest in rate: the
            # estimate continues from β̂ = β_r, β̂̇ = 0 instead of the state the bad channel
            # drove (which a switch alone would carry on, for the filter's settling time).
            self.accommodation.reinit = False
            self.filter.restart_at(om2b)
        b_hat, bd_hat = self._step(om2b, bdd, om, dt - coasted if coasted else dt)
        self._emit(frame, t_host, dt, om, bdd=bdd, om2b=om2b, b_hat=b_hat, bd_hat=bd_hat, t_avail=t_avail,
                   status=status)

    def _emit(self, frame: int, t_host: float, dt: float, om: float, *, bdd: float, om2b: float, b_hat: float,
              bd_hat: float, t_avail: float, status: int) -> None:
        """An update's row, written by index into the log's buffers (:attr:`ObserverLog.columns`), and its
        estimate to the listeners (none while INVALID: the filter is still settling, nothing to hold)."""
        log = self.log
        i = log.n
        if i == log.capacity:
            log.grow()
        c_frame, c_t, c_dt, c_om, c_bdd, c_b, c_bh, c_bdh, c_est, c_status = self._columns
        c_frame[i] = frame
        c_t[i] = t_host
        c_dt[i] = dt
        c_om[i] = om
        c_bdd[i] = bdd
        c_b[i] = om2b / (om * om)
        c_bh[i] = b_hat
        c_bdh[i] = bd_hat
        c_est[i] = t_avail
        c_status[i] = status
        log.n = i + 1
        if status == INVALID:
            self._last_out = None
            return
        self._last_out = (b_hat, bd_hat)
        if self.listeners:
            for listener in self.listeners:
                listener(t_avail, self.blade, b_hat, bd_hat)

    def _steady_state(self):
        """What a run of steady updates holds fixed, ``(last, period, limit, om, top)``: the
        last 1/rev toggle's host time [s], the rev period [s], the lost-pulse bound [s], Ω
        [rad/s] and the channels' shared rail [count]; None when no update can be steady now
        (the short paths' preconditions, :meth:`_steady_run`)."""
        sp, acc, filt = self.speed, self.accommodation, self.filter
        edges = sp.edges
        if (self._silent or not self._ran or self._restarted or not sp.timer_mod or sp.timer_prev is None
                or sp._confirm or not sp._edges_fresh or sp.omega_known_from_s is None or sp.t_start is None
                or acc.gap or acc.reinit or acc.solution is not self._nominal or filt.u_prev is None
                or filt.held_dt or self._ideal or len(edges) < 2):
            return None
        # RotorSpeedEstimate.update: Ω from the last two toggles (none in a steady frame)
        last = edges[-1]
        period = last - edges[-2]
        stale = sp.stale_s
        if period > stale:
            return None
        bound = sp.lost_pulse_revs * period
        om = TWO_PI / period
        h = acc.health
        top = h._top
        if not om > 0 or h.failed_mask or not h.clean_path or top is None or any(h.bad_run):
            return None
        return last, period, bound if bound < stale else stale, om, top

    def _steady_run(self, updates, i: int) -> int:
        """Steady updates (class notes) by the short path, from ``updates[i]`` on, as many in a
        row as are steady: the general path's steps (:meth:`RotorSpeedEstimate.update`,
        :meth:`Accommodation.check`, :meth:`Reconstruction.reconstruct`,
        :meth:`ComplementaryFilter.step` and the row), with what they would find checked first
        and the parts' floating-point operations in their order.

        Parameters
        ----------
        updates : sequence of tuple
            :meth:`on_frame`'s arguments, or :meth:`on_silence`'s (never steady).
        i : int
            The first to take.

        Returns
        -------
        int
            The index of the first update not taken (``i``: none; nothing of that one changed).
            With listeners, at most one is taken, and they hear it.
        """
        steady = self._steady_state()
        if steady is None:
            return i
        last, period, limit, om, top = steady
        sp, acc, filt = self.speed, self.accommodation, self.filter
        h = acc.health
        toggle_i, threshold, toggle_prev = sp.toggle_index, sp.toggle_threshold, sp.toggle_prev
        mod, hz, sp_gap_s, gap_s = sp.timer_mod, sp.timer_hz, sp.gap_dt_s, self._gap_dt_s
        t_host, timer_prev, t_last = sp.t_host, sp.timer_prev, sp._t_last
        count_index, hall_idx = self._count_index, self._hall_idx
        k = acc._k
        h_last, same, prev, last_change, advance = h.last, h.same, h.prev, h.last_change, h.advance
        refs, stuck, spans = h.refs, h.stuck, h.ref_spans
        mids, lsbs = self._mids, self._lsbs
        bdd_row, om2b_row = self._nominal.bdd_row, self._nominal.om2b_row
        extend_samples = self._extend_samples
        rows = []  # (frame, t_host, dt, bdd, om2b, t_avail) of each update taken
        listeners = self.listeners
        end = min(len(updates), i + 1) if listeners else len(updates)
        j = i
        while j < end:
            u = updates[j]
            if len(u) != 5:
                break
            rec, hub_items, hub_timer, board_items, t_avail = u
            if hub_timer is None or None in board_items or (hub_items[toggle_i] >= threshold) != toggle_prev:
                break  # no timer, a board's packet missing, or a toggle edge in this frame
            dt = ((hub_timer - timer_prev) % mod) / hz  # the interval from the timer
            t = t_host + dt
            if t - last > limit or dt > sp_gap_s or not 0 < dt < math.inf or dt > gap_s:
                break  # lost pulses, or a frame gap
            counts = [board_items[bi][ch] for bi, ch in count_index]
            counts.append(hub_items[hall_idx])
            # Accommodation.check by ChannelHealth.update's short loop, declaring nothing: every
            # count off the rails, each frozen channel's stuck test answered by its references'
            # own frozen runs
            if None in counts or min(counts) <= 0 or max(counts) >= top:
                break
            if any(map(eq, counts, prev)):
                tested = True
                for ch, c in enumerate(counts):
                    if c == prev[ch] and k - last_change[ch] + 1 >= stuck and refs[ch]:
                        for r in refs[ch]:
                            if not ((same[r] + 1 if counts[r] == h_last[r] else 1) >= stuck and spans[r] > 0):
                                tested = False  # a stuck test that reads a reference's window
                                break
                        if not tested:
                            break
                if not tested:
                    break
            # -- steady: commit. The channels' runs and windows move on
            advance(k, counts)
            k += 1
            t_host, timer_prev = t, hub_timer
            t_last.append(t)
            # Reconstruction.reconstruct, nominal, from the counts (the Hall count left out by map)
            smp = list(map(mul, map(sub, counts, mids), lsbs))
            bdd, om2b = sum(map(mul, bdd_row, smp)), sum(map(mul, om2b_row, smp))
            extend_samples(smp)
            rows.append((rec.frame, t, dt, bdd, om2b, t_avail))
            j += 1
        if j == i:
            return i
        sp.t_host, sp.timer_prev, sp._period_s = t_host, timer_prev, period
        acc._k = k
        frames, ts, dts, bdds, om2bs, t_avails = zip(*rows)
        b_hats, bd_hats = filt.steps(om2bs, bdds, om, dts)  # ComplementaryFilter.step, one after the other
        settle_until_s, emit = self._settle_until, self._emit
        for frame, t, dt, bdd, om2b, t_avail, b_hat, bd_hat in zip(frames, ts, dts, bdds, om2bs, t_avails, b_hats,
                                                                   bd_hats):
            emit(frame, t, dt, om, bdd=bdd, om2b=om2b, b_hat=b_hat, bd_hat=bd_hat, t_avail=t_avail,
                 status=INVALID if t < settle_until_s else VALID)
        return j

    def _steady_batch(self, updates, i: int) -> int:
        """:meth:`_steady_run` of the updates from ``updates[i]`` on, as arrays: the same
        checks, state and rows, bit for bit, for a long queue (:meth:`flush`; the arrays'
        own cost is worth it from a few tens of updates on). The checks of every update of
        the window are made at once and the run ends at the first that fails; the filter
        steps (:meth:`ComplementaryFilter.steps`) and the reconstruction's sums (Python's
        ``sum``, as the general path's) are the only loops over updates but the reading of
        their counts. Without listeners only."""
        steady = self._steady_state()
        if steady is None:
            return i
        last, period, limit, om, top = steady
        sp, acc, filt, h = self.speed, self.accommodation, self.filter, self.accommodation.health
        toggle_i, threshold, toggle_prev = sp.toggle_index, sp.toggle_threshold, sp.toggle_prev
        count_index, hall_idx = self._count_index, self._hall_idx
        # The window: the updates from i on that are frames with a timer, every board's packet
        # and no toggle edge (the first that is not ends the run in any case).
        win = []
        for u in itertools.islice(updates, i, i + BATCH_MAX):
            if (len(u) != 5 or u[2] is None or None in u[3]
                    or (u[1][toggle_i] >= threshold) != toggle_prev):
                break
            win.append(u)
        if not win:
            return i
        n_win, n_ch = len(win), len(count_index) + 1
        counts = np.empty((n_win, n_ch), dtype=np.int64)
        try:
            counts[:, :-1] = np.array([u[3][bi][ch] for u in win for bi, ch in count_index],
                                      dtype=np.int64).reshape(n_win, n_ch - 1)
            counts[:, -1] = np.array([u[1][hall_idx] for u in win], dtype=np.int64)
        except (TypeError, ValueError, OverflowError):
            return self._steady_run(updates, i)  # a count that is not an int: one by one
        timers = np.array([u[2] for u in win], dtype=np.int64)
        # RotorSpeedEstimate.update: each interval from the timer, the host times one after the other
        dt = ((timers - np.concatenate(([sp.timer_prev], timers[:-1]))) % sp.timer_mod) / sp.timer_hz
        t = np.add.accumulate(np.concatenate(([sp.t_host], dt)))[1:]
        fails = ((t - last > limit) | (dt > sp.gap_dt_s) | ~((0 < dt) & (dt < math.inf)) | (dt > self._gap_dt_s)
                 | (counts.min(axis=1) <= 0) | (counts.max(axis=1) >= top))
        # ChannelHealth: each channel's previous and last count at each update (-1 for None:
        # no count equals it), its run of identical counts with the update's, the last frame
        # its count changed in, each frozen channel's stuck test answered by its references
        k0 = acc._k
        step = np.arange(n_win)[:, None]  # each update's place in the window
        before = np.array([[-1 if c is None else c for c in h.prev]], dtype=np.int64)
        frozen = counts == np.concatenate((before, counts[:-1]))
        before = np.array([[-1 if c is None else c for c in h.last]], dtype=np.int64)
        run_from = np.maximum.accumulate(np.where(counts == np.concatenate((before, counts[:-1])), -1, step), axis=0)
        runs = np.where(run_from >= 0, step - run_from + 1, np.array(h.same)[None, :] + step + 1)
        changed = np.maximum.accumulate(np.where(frozen, np.array(h.last_change)[None, :], k0 + step), axis=0)
        stuck = h.stuck
        k = k0 + step[:, 0]
        for ch, ref, spans_ok in self._stuck_tests:
            tested = frozen[:, ch] & (k - changed[:, ch] + 1 >= stuck)
            if spans_ok:
                fails |= tested & ~(runs[:, ref] >= stuck).all(axis=1)  # a test that reads a reference's window
            else:
                fails |= tested
        n = int(np.argmax(fails)) if fails.any() else n_win
        if not n:
            return i
        # -- steady: commit the first n
        h.same[:] = runs[n - 1].tolist()
        h.last[:] = h.prev[:] = counts[n - 1].tolist()
        h.last_change[:] = changed[n - 1].tolist()
        for w, col in zip(h.window, counts[:n].T.tolist()):
            w.extend(col)
        acc._k = k0 + n
        t_list = t[:n].tolist()
        sp.t_host, sp.timer_prev, sp._period_s = t_list[-1], win[n - 1][2], period
        sp._t_last.extend(t_list)
        # Reconstruction.reconstruct, nominal: each sample (count - mid) * LSB, each input
        # Python's sum of the samples times the solution's row (not the terms added one by
        # one: from Python 3.12 on, sum compensates its rounding)
        smp = np.empty((n, len(self._mids)))
        for c, (mid, lsb) in enumerate(zip(self._mids, self._lsbs)):
            smp[:, c] = (counts[:n, c] - mid) * lsb
        samples = smp.tolist()
        self._extend_samples(smp.ravel().tolist())
        bdd_row, om2b_row = self._nominal.bdd_row, self._nominal.om2b_row
        bdd = np.array([sum(map(mul, bdd_row, r)) for r in samples])
        om2b = np.array([sum(map(mul, om2b_row, r)) for r in samples])
        dt_list = dt[:n].tolist()
        b_hat, bd_hat = filt.steps(om2b.tolist(), bdd.tolist(), om, dt_list)
        # the rows (_emit), into the log's buffers
        log = self.log
        start = log.n
        while start + n > log.capacity:
            log.grow()
        invalid = t[:n] < self._settle_until
        status = np.where(invalid, INVALID, VALID)
        for col, values in zip(self._columns, ([u[0].frame for u in win[:n]], t[:n], dt[:n], np.full(n, om), bdd,
                                               om2b / (om * om), b_hat, bd_hat, [u[4] for u in win[:n]], status)):
            view = np.frombuffer(col, dtype=col.typecode)
            view[start:start + n] = values
            del view
        log.n = start + n
        self._last_out = None if invalid[-1] else (b_hat[-1], bd_hat[-1])
        return i + n

    # -- the updates queued ------------------------------------------------------------------
    def queue_frame(self, rec, hub_items, hub_timer, board_items, t_avail: float) -> None:
        """:meth:`on_frame`, queued: run by :meth:`flush`, after the updates queued before it.

        For a run in which nothing reads the observer while it runs (open loop): the
        updates are the same, in the same order, with the same arguments, so the record
        is the same bit for bit; run together, a few hundred at a time, instead of one
        between each two of the timeline's events, they take less time (the interpreter
        keeps one piece of code hot: 0.05 s less of the paper rig's 30 s run, measured).
        What reads the observer's record or state through its properties (:attr:`rec`,
        :attr:`events`, :attr:`health`, ...) runs the queue first.
        Once :attr:`listeners` are attached, every update runs at once (a listener hears
        each estimate when it is made), after the updates queued before it, which it does
        not hear (they were made before it listened). The queue runs when it holds
        :data:`QUEUED_UPDATES`; :meth:`Model.run <latency_model.runner.Model.run>` runs
        the rest at its end. Arguments as :meth:`on_frame`.
        """
        self._enqueue(self.on_frame, (rec, hub_items, hub_timer, board_items, t_avail))

    def queue_silence(self, t_s: float, period_s: float) -> None:
        """:meth:`on_silence`, queued as :meth:`queue_frame` queues :meth:`on_frame`."""
        self._enqueue(self.on_silence, (t_s, period_s))

    def _enqueue(self, update, args: tuple) -> None:
        """Queue ``update(*args)``, or with listeners run it at once after the queue."""
        if self.listeners:
            self.flush()
            update(*args)
            return
        q = self._queue
        q.append(args)
        if len(q) >= QUEUED_UPDATES:
            self.flush()

    def flush(self) -> None:
        """Run the queued updates (:meth:`queue_frame`, :meth:`queue_silence`), in order,
        unheard: each was queued while no listener was attached."""
        q = self._queue
        if not q:
            return
        self._queue = []
        listeners, self.listeners = self.listeners, []
        try:
            i, n = 0, len(q)
            while i < n:
                if self.fast_path:
                    j = self._steady_batch(q, i) if n - i >= BATCH_MIN else self._steady_run(q, i)
                    if j > i:
                        i = j
                        continue
                args = q[i]
                if len(args) == 5:
                    self._update(*args)
                else:
                    self.on_silence(*args)
                i += 1
        finally:
            self.listeners = listeners

    def on_silence(self, t_s: float, period_s: float) -> None:
        """No frame for :data:`SILENCE_FRAMES` frame intervals, or one more interval: an
        update without data, run by the host's watchdog.

        HELD, then COASTING, then INVALID by the same frame counts as a frame without
        usable data; the first one of an outage declares it (``"slipring", "silent"``).
        The row carries the last frame's index and host time (no frame names it) and the
        watchdog's instant as its availability.

        Parameters
        ----------
        t_s : float
            When the watchdog ran: the update's availability [s].
        period_s : float
            The frame interval it stands for [s] (the nominal period, or the host's last
            frame interval if longer).
        """
        log = self.log
        n = log.n
        if not n:
            return  # no frame yet: nothing to hold, and the run's start-up is no outage
        c_frame, _, _, c_om = log.columns[:4]
        frame = int(c_frame[n - 1])
        om = float(c_om[n - 1])
        if not self._silent:
            self._silent = True
            log.events.append((t_s, frame, "slipring", "silent", f"no frame for {SILENCE_FRAMES} frame periods"))
        if not om > 0:
            self._no_estimate(frame, period_s, om, t_s)
            return
        coasting = self._last_out is not None and self.accommodation.gap >= self.accommodation.hold_frames
        self._no_data(frame, period_s, om, t_s, [math.nan] * log.n_channels, hold_filter=False)
        if self._last_out is None:
            self._coasted_s = 0.0  # INVALID: the filter restarts from rest when data return
        elif coasting:
            self._coasted_s += period_s

    def _no_data(self, frame: int, dt: float, om: float, t_avail: float, samples, hold_filter: bool = True) -> None:
        """A frame with no usable data: HELD, then COASTING, then INVALID (``hold_filter``
        False: a HELD update of the watchdog, whose interval the next frame spans anyway)."""
        self._extend_samples(samples)
        status = self.accommodation.no_data(self._last_out is not None)
        t_host = self.speed.t_host
        nan = math.nan
        if status == INVALID:
            self._last_out = None
            self.filter.held_dt = 0.0
            self.log.append((frame, t_host, dt, om, nan, nan, nan, nan, t_avail, INVALID))
            return
        if status == HELD:
            b_hat, bd_hat = self._last_out
            if hold_filter:
                self.filter.hold(dt)  # the filter is stepped over this interval later
        else:
            b_hat, bd_hat = self._last_out = self.filter.coast(om, dt)
        self.log.append((frame, t_host, dt, om, nan, nan, b_hat, bd_hat, t_avail, status))
        for listener in self.listeners:
            listener(t_avail, self.blade, b_hat, bd_hat)

    def _no_estimate(self, frame: int, dt: float, om: float, t_avail: float) -> None:
        """No rotation measured: no estimate (INVALID), and the filter restarts when it
        turns again."""
        self.filter.reset()
        self.accommodation.no_rotation()
        self._last_out = None
        self._restarted = self._ran
        nan = math.nan
        self._extend_samples([nan] * self.log.n_channels)
        self.log.append((frame, self.speed.t_host, dt, om, nan, nan, nan, nan, t_avail, INVALID))

    # -- on-board processing: the same update on a blade board, delivered by the host --
    def board_update(self, rec, toggle_high: bool, timer: int, board_items) -> tuple[float, float]:
        """One update run on a computing board (on-board processing).

        The row is recorded with no availability time and no listener is called until
        :meth:`deliver`.

        Parameters
        ----------
        rec : object
            The frame record (as :meth:`on_frame`).
        toggle_high : bool
            The rev toggle, from the hub's rev-start flags.
        timer : int
            The board's timer [tick].
        board_items : sequence of list or None
            The samples by board index [count].

        Returns
        -------
        (beta_rad, beta_dot_rad_s) : tuple of float
            The estimate to send (NaN without one: none, or the filter still settling).
        """
        items = self._toggle_items.get(toggle_high)
        if items is None:
            toggle_idx = self.speed.toggle_index
            items = [0] * (toggle_idx + 1)
            items[toggle_idx] = self.spec.hall_mid if toggle_high else 0
            items[self._hall_idx] = None
            self._toggle_items[toggle_high] = items
            self.accommodation.hall_absent()
        listeners, self.listeners = self.listeners, []
        n = len(self.log)
        try:
            self.on_frame(rec, items, timer, board_items, math.nan)
        finally:
            self.listeners = listeners
        est = self.log.last_estimate() if len(self.log) > n else None
        return (math.nan, math.nan) if est is None else est

    def deliver(self, frame: int, beta_rad: float, beta_dot_rad_s: float, t_avail: float) -> None:
        """The host decoded the board's estimate of ``frame``: record it (the fixed-point
        values, as the control law gets them) with its availability, and tell the listeners.

        Parameters
        ----------
        frame : int
            The frame of the estimate (ignored unless it is the last update's).
        beta_rad, beta_dot_rad_s : float
            The decoded estimate [rad], [rad/s] (NaN: none).
        t_avail : float
            When the host has it [s].
        """
        if not self.log.amend_last(frame, beta_rad, beta_dot_rad_s, t_avail):
            return
        sp = self.speed
        ok = sp.omega_known_from_s
        if ok is not None and ok != ok:  # set by the board's update, which had no availability time
            sp.omega_known_from_s = t_avail
        if self.listeners and beta_rad == beta_rad:
            for listener in self.listeners:
                listener(t_avail, self.blade, beta_rad, beta_dot_rad_s)

    # -- what other layers read (the updates still queued run first: every update so far) ---
    @property
    def rec(self):
        """Every update so far, column by column (:attr:`ObserverLog.rec
        <latency_model.physics.observer_log.ObserverLog.rec>`; views valid until the next update)."""
        self.flush()  # the updates still queued
        return self.log.rec

    @property
    def samples(self):
        """Accelerometer values of every update, (updates, channels) [in/s²] (a view)."""
        self.flush()  # the updates still queued
        return self.log.samples

    @property
    def events(self) -> list:
        """Declarations ``(t_s, frame, channel, what, reason)``: channels failed/recovered,
        the 1/rev pulses lost/measured (:attr:`ObserverLog.events
        <latency_model.physics.observer_log.ObserverLog.events>`)."""
        self.flush()  # the updates still queued
        return self.log.events

    @property
    def stale_omega_s(self) -> list:
        """Host-time windows ``(last toggle, declaration)`` [s] whose updates used a stale Ω
        (:attr:`RotorSpeedEstimate.stale_omega_s
        <latency_model.physics.speed_estimate.RotorSpeedEstimate.stale_omega_s>`)."""
        self.flush()  # the updates still queued
        return self.speed.stale_omega_s

    @property
    def omega_known_from_s(self):
        """When the first estimate with Ω measured from two 1/rev toggles was available [s]
        (None until then)."""
        self.flush()  # the updates still queued
        return self.speed.omega_known_from_s

    @property
    def assumed_updates(self) -> int:
        """Updates whose Ω was assumed from the sample intervals [-]."""
        self.flush()  # the updates still queued
        return self.speed.assumed_updates

    @property
    def timer_hz(self) -> float:
        """The hub packet's timer rate [Hz] (a computing board's timer runs at it)."""
        return self.spec.timer_hz

    @property
    def channels(self) -> list:
        """The accelerometer channels used, ``(board index, channel, LSB [in/s²], mid count)``."""
        return self.reconstruction.channels

    @property
    def mode(self) -> str:
        """The reconstruction's mode, ``"full"`` or ``"no_coriolis"``."""
        return self.reconstruction.mode

    @property
    def solution(self):
        """The reconstruction in use (``solution.kind``: ``"nominal"``, ``"subset"``,
        ``"blade_only"``, ``"hall"`` or None)."""
        self.flush()  # the updates still queued
        return self.accommodation.solution

    @property
    def health(self):
        """The channels' failure declarations (``health.failed``; the last entry is the
        blade's Hall flap channel)."""
        self.flush()  # the updates still queued
        return self.accommodation.health

    @property
    def k1(self) -> float:
        """Position gain per rev, ``K1 = k1 Ω`` [-]."""
        return self.filter.k1

    @property
    def k2(self) -> float:
        """Rate gain per rev, ``K2 = k2 Ω`` [-]."""
        return self.filter.k2

    @property
    def method(self) -> str:
        """The filter's discretisation, ``"tustin"`` or ``"zoh"``."""
        return self.filter.method

    def analysis(self, omega_rad_s: float, dt_s: float) -> dict:
        """Poles and damping of the configured gains (continuous and discrete), and the
        critically damped alternative (:meth:`ComplementaryFilter.analysis
        <latency_model.physics.complementary.ComplementaryFilter.analysis>`).

        Parameters
        ----------
        omega_rad_s : float
            Rotor speed Ω [rad/s].
        dt_s : float
            Sample interval [s].

        Returns
        -------
        dict
        """
        return self.filter.analysis(omega_rad_s, dt_s)
