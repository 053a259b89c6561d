"""Accommodation of failed sensors and boards by the host's observer.

The pieces the observer (:mod:`latency_model.physics.observer`) is built from: the
status codes every estimate carries, the per-channel health monitor that declares
channels failed and recovered, the choice of the reconstruction from the channels that
remain, and :class:`Accommodation`, which applies them frame by frame.

**Statuses** (``STATUS`` names in code order):

``VALID`` (0)
    The nominal reconstruction, every channel it uses good in this frame.
``HELD`` (1)
    No usable data in this frame: the last estimate repeated, for up to ``hold_frames``
    consecutive frames.
``COASTING`` (2)
    Still no usable data: the filter propagated with its last inputs, for up to
    ``coast_frames`` more frames.
``REDUCED`` (3)
    Estimated from a reduced sensor set (some channel declared failed), see
    :func:`choose_solution`.
``INVALID`` (4)
    No estimate (NaN): no usable data for longer than hold + coast, no rotor speed
    (stopped rotor, lost 1/rev pulses), or nothing to hold yet.

**Channel health** (:class:`ChannelHealth`). Each frame a channel's sample is *bad* when
its board's packet is missing (``None``) or its count sits at an A/D rail (0 or full
count: saturated or an open input). A channel with ``fail_after_frames`` consecutive bad
samples is declared failed (reason ``missing`` or ``rail``); one whose count has been
identical for ``stuck_frames`` consecutive frames while a *reference* channel kept
moving is declared ``stuck``. The references are the channels that must move when it
does (the paper's matrix, DESIGN.md §3.2): a shaft-mounted accelerometer sees
``a − rH``, so its references are the other shaft-mounted ones; a blade-mounted one sees
``a − rH + (r − e)β̈ + rΩ²β``, so its references are every other accelerometer and the
blade's Hall flap channel. A reference "moved" when its counts over those same
``stuck_frames`` frames span at least :data:`REFERENCE_SPAN_COUNTS` counts (largest minus
smallest) *smoothly*: at most :data:`REFERENCE_REVERSAL_FRACTION` of its count changes
turn back (the Hall flap channel must span :data:`HALL_REFERENCE_SPAN_COUNTS`). The reference keeps a quiet, noise-free
simulated channel (a shaft board in a steady hover reads exactly mid-scale for ever) from
being taken for a stuck one; a real accelerometer's noise moves its count every frame.

What tells a frozen A/D from a quiet healthy one without noise is the size of the
references' motion, not its count of changes. When an excitation stops, the flap settles
and every channel drifts by a fraction of an LSB: a reference whose signal sits near a
count boundary changes back and forth between two adjacent counts, which a rule counting
changes would take for motion, while the tested channel, as quiet, stays on one count: a
false ``stuck`` about 1.1 s after a chirp ends. A span of
:data:`REFERENCE_SPAN_COUNTS` is motion the tested channel would have had to follow by
more than an LSB: the blade channels at 6.85 and 7.75 in read nearly proportional signals
(ratio 0.88 to 1.13 on the paper's rig), and at 1/rev, where the flap's acceleration
cancels most of its centrifugal term (``(r − e)β̈ + rΩ²β ≈ eΩ²β``), one Hall count
(0.022°) is 0.87 accelerometer LSB. Noise on a reference is not motion either: a noisy Hall
channel (``sensors.hall_noise_deg``) spans several counts over any window while a noise-free
accelerometer on a settled blade stays on one count; but white noise turns back at two of
its changes in three, while the rotor's motion, a few per rev sampled 32 to 128 times a rev,
turns twice a cycle. The paper describes no fault detection; with its
sensors' noise (a real part's few LSB) no healthy channel is ever identical for
``stuck_frames`` frames. The window is the last ``stuck_frames`` frames, not everything
since the channel's last change, so a quiet channel is not declared stuck by a reference
that drifts a few counts over minutes.

A failed channel recovers after ``fail_after_frames`` consecutive
good samples (present, off the rails, and for a stuck one counted from its first change).
The Hall channel is checked for rails only (its references would be the reconstructed
flap angle, which hub heave does not move).

**Frames without usable data** (:class:`Accommodation`). A frame in which a channel of the
reconstruction in use has no good sample (a board's packet missing before it is declared
failed) has no usable data: the last estimate is HELD for ``hold_frames``, the filter
COASTS on its last inputs for ``coast_frames`` more, then the estimate is INVALID and the
filter restarts from rest when usable data return. A frame interval longer than
``hold_frames + coast_frames + 1`` nominal intervals (the hub clock waiting 1.5 revs for a
lost 1/rev edge) counts as that many frames without data. A channel in use declared
``stuck`` or ``rail`` has fed the filter bad samples that looked like data: the filter is
re-initialised on the new set's position input.

**No frames at all** (a slipring outage, a baud mismatch that stops every frame, a silent
hub). The host's watchdog runs the same no-data path while no frame arrives: once no frame
has been had for :data:`SILENCE_FRAMES` frame intervals (the nominal period, or the last
interval the host saw if longer: a hub that skips triggers), and at each interval after
that, the update is a frame without usable data (HELD, COASTING, then INVALID), and the
first one declares the outage (``"slipring", "silent"``). So an outage that starts at
``t0`` is flagged by ``t0 + SILENCE_FRAMES`` frame intervals, instead of when frames
return. Its rows carry the last frame's index and host time.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

VALID, HELD, COASTING, REDUCED, INVALID = range(5)
#: Status names in code order (``STATUS[code]``).
STATUS = ("valid", "held", "coasting", "reduced", "invalid")

#: No frame had for this many frame intervals: the host's watchdog runs the no-data
#: path [frame]. Three: one lost hub packet (a 2-period gap) or a skipped trigger is not
#: an outage, and a healthy interval is within 3 % of the nominal one.
SILENCE_FRAMES = 3

#: A reference channel "moved" when its counts over the tested channel's last
#: ``stuck_frames`` frames span at least this many counts [count]: a signal far below one
#: LSB that sits on a count boundary toggles between two adjacent counts (span 1) for as
#: long as it is quiet; four counts are motion (module docstring).
REFERENCE_SPAN_COUNTS = 4

#: Failure reasons of a channel.
REASONS = ("missing", "rail", "stuck", "absent")  # absent: a computing board has no Hall angle


@dataclass(frozen=True, kw_only=True)
class AccommodationSpec:
    """The observer's accommodation rules (scenario section ``[observer]``).

    Attributes
    ----------
    hold_frames : int
        Frames with no usable data during which the last estimate is repeated (HELD) [frame].
    coast_frames : int
        Further frames the filter is propagated with its last inputs (COASTING) [frame].
    reduced_sensors : bool
        Switch to a reduced sensor set when a channel is declared failed.
    fail_after_frames : int
        Consecutive bad samples (missing packet, A/D rail) before a channel is declared
        failed, and good samples before it recovers [frame].
    stuck_frames : int
        Identical counts over this many frames (a reference moving): stuck [frame].
    lost_pulse_revs : float
        No 1/rev toggle within this many measured rev periods: INVALID [rev].
    hall_lsb_rad : float
        One count of the hub's Hall channels [rad] (the last-resort flap-angle input).
    """

    hold_frames: int = 2
    coast_frames: int = 16
    reduced_sensors: bool = True
    fail_after_frames: int = 3
    stuck_frames: int = 32
    lost_pulse_revs: float = 1.5
    # The default Sensors: 45 deg full scale over 2048 counts (12-bit, offset binary).
    hall_lsb_rad: float = math.radians(45.0) / 2048


def accommodation_spec(scn) -> AccommodationSpec:
    """The :class:`AccommodationSpec` of scenario ``scn``.

    Parameters
    ----------
    scn : latency_model.scenario.Scenario
        Its ``[observer]`` keys, and the Hall channels' scale from ``[sensors]``
        (``hall_range_deg`` [deg] over ``2^(adc_bits - 1)`` counts).

    Returns
    -------
    AccommodationSpec
    """
    o, s = scn.observer, scn.sensors
    return AccommodationSpec(hold_frames=o.hold_frames, coast_frames=o.coast_frames,
                             reduced_sensors=o.reduced_sensors, fail_after_frames=o.fail_after_frames,
                             stuck_frames=o.stuck_frames, lost_pulse_revs=o.lost_pulse_revs,
                             hall_lsb_rad=math.radians(s.hall_range_deg) / (1 << (s.adc_bits - 1)))


# -- the reconstruction from what remains ------------------------------------------------
NOMINAL, SUBSET, BLADE_ONLY, HALL = "nominal", "subset", "blade_only", "hall"


@dataclass(frozen=True)
class Solution:
    """How β̈ and Ω²β are reconstructed from the channels that remain.

    ``kind`` is ``"nominal"`` (every channel, VALID), ``"subset"`` (least squares on the
    remaining rows of the full matrix), ``"blade_only"`` (the blade-mounted rows alone,
    the paper's no-Coriolis form), ``"hall"`` (the hub's Hall flap angle) or None
    (nothing determines the unknowns). ``channels`` are indices into the observer's
    channel list, and ``bdd_row``, ``om2b_row`` the rows of the pseudo-inverse applied to
    their samples."""

    kind: str | None
    channels: tuple = ()
    bdd_row: tuple = ()
    om2b_row: tuple = ()
    need_mask: int = 0  # bit j: channel j must be good in the frame


def _rows(M: np.ndarray, cols: tuple[int, int]):
    pinv = np.linalg.pinv(M)
    return tuple(float(x) for x in pinv[cols[0]]), tuple(float(x) for x in pinv[cols[1]])


def _determined(M: np.ndarray, need: int) -> bool:
    return M.shape[0] >= need and np.linalg.matrix_rank(M) >= need


def choose_solution(stations_in, on_blade, hinge_in: float, mode: str, failed: frozenset,
                    reduced_sensors: bool = True, hall_ok: bool = True) -> Solution:
    """The reconstruction from the channels not in ``failed``, in order of preference.

    1. ``failed`` empty: the nominal solution (every channel).
    2. Mode ``full``: least squares on the remaining rows ``[1, r, on·(r − e), on·r]`` if
       they still determine the four unknowns.
    3. The remaining blade-mounted rows ``[r − e, r]`` alone (the paper's no-Coriolis form,
       which takes hub acceleration and body-rate terms as zero) if they determine
       ``{β̈, Ω²β}``.
    4. The hub's Hall flap angle of the blade (``hall_ok``: its channel off the rails).
    5. None.

    Steps 2-4 only with ``reduced_sensors``.

    Parameters
    ----------
    stations_in : sequence of float
        The stations the observer assumes, one per channel [in].
    on_blade : sequence of bool
        Whether each channel is blade-mounted.
    hinge_in : float
        The hinge offset the observer assumes [in].
    mode : {"full", "no_coriolis"}
    failed : frozenset of int
        Channels (indices into ``stations_in``) declared failed.
    reduced_sensors : bool
        Allow steps 2-4.
    hall_ok : bool
        The Hall flap channel is usable (step 4).

    Returns
    -------
    Solution
        ``kind`` None when nothing determines the unknowns.
    """
    r = np.asarray(stations_in, dtype=float)
    ob = np.asarray(on_blade, dtype=bool)
    n = r.size
    if mode == "full":
        full_cols = [j for j in range(n)]
    elif mode == "no_coriolis":
        full_cols = [j for j in range(n) if ob[j]]
    else:
        raise ValueError(f"observer.mode = {mode!r}: allowed 'full', 'no_coriolis'")
    keep = [j for j in full_cols if j not in failed]

    def mask(idx):
        m = 0
        for j in idx:
            m |= 1 << j
        return m

    def full_matrix(idx):
        rr, oo = r[idx], ob[idx]
        return np.column_stack([np.ones_like(rr), rr, np.where(oo, rr - hinge_in, 0.0), np.where(oo, rr, 0.0)])

    def blade_matrix(idx):
        rr = r[idx]
        return np.column_stack([rr - hinge_in, rr])

    if not any(j in failed for j in full_cols):
        M = full_matrix(keep) if mode == "full" else blade_matrix(keep)
        cols = (2, 3) if mode == "full" else (0, 1)
        b, o = _rows(M, cols)
        return Solution(NOMINAL, tuple(keep), b, o, mask(keep))
    if not reduced_sensors:
        return Solution(None)
    if mode == "full" and keep and _determined(full_matrix(keep), 4):
        b, o = _rows(full_matrix(keep), (2, 3))
        return Solution(SUBSET, tuple(keep), b, o, mask(keep))
    blade = [j for j in keep if ob[j]]
    if blade and _determined(blade_matrix(blade), 2):
        b, o = _rows(blade_matrix(blade), (0, 1))
        return Solution(BLADE_ONLY, tuple(blade), b, o, mask(blade))
    if hall_ok:
        return Solution(HALL)
    return Solution(None)


#: ... and at most this fraction of its count changes reverse the direction of the one before
#: [-]: the rotor's motion is smooth at the sample rate (the flap's content is a few per rev,
#: sampled 32-128 times a rev, so it turns twice a cycle: under 1 change in 8), white noise is not
#: (two changes in three reverse).
REFERENCE_REVERSAL_FRACTION = 1.0 / 3.0
#: The span the Hall flap channel must cover to count as a reference's motion [count]. A blade
#: accelerometer responds to flap at frequency ω by ``(rΩ² − (r − e)ω²)β``, which nearly
#: vanishes at ω = Ω√(r/(r − e)) (1.10/rev at 7.75 in, 1.11/rev at 6.85 in), next to the flap
#: mode's own 1.07/rev, where a settling blade rings: there one Hall count (0.022°) is only
#: 0.21 LSB of the 7.75 in accelerometer. Sixteen counts are 3.3 of its LSB, motion it must follow.
HALL_REFERENCE_SPAN_COUNTS = 16


def _moved(window, min_span: int = REFERENCE_SPAN_COUNTS) -> bool:
    """Whether a reference's counts over the window are motion (module docstring).

    Parameters
    ----------
    window : iterable of int or None
        The reference's counts, oldest first [count] (None: a bad sample, skipped).
    min_span : int
        The span that is motion [count] (:data:`REFERENCE_SPAN_COUNTS`, or
        :data:`HALL_REFERENCE_SPAN_COUNTS` for the Hall flap channel).

    Returns
    -------
    bool
        They span at least ``min_span``, and at most :data:`REFERENCE_REVERSAL_FRACTION` of
        their changes (between consecutive good samples) reverse the direction of the one before.
    """
    if window and None not in window and max(window) - min(window) < min_span:
        return False  # the span alone decides (the usual case of a quiet reference)
    lo = hi = prev = None
    changes = reversals = 0
    last_sign = 0
    for x in window:
        if x is None:
            prev = None
            continue
        if lo is None:
            lo = hi = x
        elif x < lo:
            lo = x
        elif x > hi:
            hi = x
        if prev is not None and x != prev:
            sign = 1 if x > prev else -1
            changes += 1
            if last_sign and sign != last_sign:
                reversals += 1
            last_sign = sign
        prev = x
    if lo is None or hi - lo < min_span:
        return False
    return reversals <= REFERENCE_REVERSAL_FRACTION * changes


# -- channel health ------------------------------------------------------------------------
class ChannelHealth:
    """Failed/recovered declarations for a set of channels, one frame at a time.

    Parameters
    ----------
    tops : sequence of int
        Full count of each channel (its upper rail; the lower one is 0) [count].
    refs : sequence of sequence of int
        Reference channels of each (see the module docstring); empty: no stuck test.
    fail_after_frames : int
        Consecutive bad samples before a channel is declared failed, and good ones before
        it recovers [frame].
    stuck_frames : int
        Identical counts over this many frames (a reference moving): stuck [frame].
    ref_spans : sequence of int, optional
        The span each channel must cover, as a reference, to count as motion [count]; default
        :data:`REFERENCE_SPAN_COUNTS` for every channel.

    Attributes
    ----------
    failed : list of str or None
        The reason each channel is declared failed (``"missing"``, ``"rail"``,
        ``"stuck"``), or None.
    """

    def __init__(self, tops, refs, *, fail_after_frames: int, stuck_frames: int, ref_spans=None):
        n = len(tops)
        self.ref_spans = [REFERENCE_SPAN_COUNTS] * n if ref_spans is None else [int(x) for x in ref_spans]
        self.n = n
        self.tops = list(tops)
        self.refs = [tuple(r) for r in refs]
        self.fail_after = int(fail_after_frames)
        self.stuck = int(stuck_frames)
        self.prev = [None] * n
        self.last_change = [0] * n
        # Each channel's counts over the last stuck_frames frames (None: a bad sample), the
        # window of the reference test.
        self.window = [deque(maxlen=self.stuck) for _ in range(n)]
        # The last count put in each window, and how many of the latest ones are that same
        # good count [frame]: a window of stuck_frames identical counts spans nothing, and
        # is no motion as a reference (the answer of _moved, without reading the window).
        self.last = [None] * n
        self.same = [0] * n
        self.bad_run = [0] * n
        self.good_run = [0] * n
        self.moved = [True] * n  # a stuck channel has changed since it was declared
        self.failed: list = [None] * n
        self.failed_mask = 0
        #: Take a frame whose every sample is good while no channel is declared failed by
        #: the short loop (False: by the general one; the two give the same result).
        self.clean_path = True
        # The channels' one upper rail, if they share it (the short loop's check at once).
        self._top = self.tops[0] if self.tops and all(t == self.tops[0] for t in self.tops) else None

    def update(self, k: int, counts) -> tuple[int, list]:
        """One frame's samples.

        Parameters
        ----------
        k : int
            The frame's number (consecutive integers).
        counts : sequence of int or None
            Each channel's count [count] (None: missing).

        Returns
        -------
        bad_mask : int
            Bit j set when channel j's sample is bad in this frame (missing, at a rail,
            or the channel is declared failed).
        transitions : sequence of tuple
            The declarations made, as ``(channel, "failed" | "recovered", reason)``.
        """
        bad = 0
        events = ()
        tops, failed, prev, last_change = self.tops, self.failed, self.prev, self.last_change
        bad_run, good_run, window, moved = self.bad_run, self.good_run, self.window, self.moved
        stuck, refs = self.stuck, self.refs
        last, same = self.last, self.same
        top = self._top
        if self.clean_path and not self.failed_mask and None not in counts and (
                min(counts) > 0 and max(counts) < top if top is not None
                else all(0 < c < t for c, t in zip(counts, tops))):
            # Every sample good (one rail for all channels checked at once, else each
            # channel's), no channel failed: the two loops below in one (advance), the stuck tests
            # after it (a test reads every reference's window of this frame, and changes
            # nothing another reads).
            self.advance(k, counts)
            bad_run[:] = [0] * len(bad_run)
            # A channel whose count did not change in this frame (its last change before it)
            # and has been identical for stuck_frames is tested.
            for j in range(len(counts)):
                if last_change[j] != k and k - last_change[j] + 1 >= stuck and refs[j] and self._stuck(j):
                    bad |= 1 << j
                    events = [*events, (j, "failed", "stuck")]
            return bad, events
        for j, c in enumerate(counts):
            # The reference windows first, so a channel's test sees every reference's count
            # of this frame, whatever its index.
            if c is None or c <= 0 or c >= tops[j]:
                c = None
                same[j] = 0
            elif c == last[j]:
                same[j] += 1
            else:
                same[j] = 1
            last[j] = c
            window[j].append(c)
        for j, c in enumerate(counts):
            if c is None or c <= 0 or c >= tops[j]:
                bad |= 1 << j
                good_run[j] = 0
                bad_run[j] += 1
                last_change[j] = k  # no evidence of a frozen count across a gap
                prev[j] = None
                if failed[j] is None and bad_run[j] >= self.fail_after:
                    failed[j] = "missing" if c is None else "rail"
                    self.failed_mask |= 1 << j
                    events = [*events, (j, "failed", failed[j])]
                continue
            bad_run[j] = 0
            p = prev[j]
            reason = failed[j]
            if c != p:
                if p is not None and reason is not None:
                    moved[j] = True
                prev[j] = c
                last_change[j] = k
            elif reason is None and k - last_change[j] + 1 >= stuck and refs[j] and self._stuck(j):
                reason = "stuck"
                events = [*events, (j, "failed", "stuck")]
            if reason is not None:
                if moved[j]:
                    good_run[j] += 1
                    if good_run[j] >= self.fail_after:
                        events = [*events, (j, "recovered", reason)]
                        failed[j] = None
                        self.failed_mask &= ~(1 << j)
                        good_run[j] = 0
                        continue
                bad |= 1 << j
        return bad, events

    def advance(self, k: int, counts) -> None:
        """The channels' runs and windows moved on by frame ``k``, every sample of which is good
        (no channel failed, none missing or at a rail): :meth:`update`'s short loop, without its
        stuck tests and with the bad runs left as they are.

        Parameters
        ----------
        k : int
            The frame's number (consecutive integers).
        counts : sequence of int
            Each channel's count [count].
        """
        last, same, prev, last_change, window = self.last, self.same, self.prev, self.last_change, self.window
        for j, c in enumerate(counts):
            if c == last[j]:
                same[j] += 1
            else:
                same[j] = 1
                last[j] = c
            window[j].append(c)
            if c != prev[j]:
                prev[j] = c
                last_change[j] = k

    def _stuck(self, j: int) -> bool:
        """Channel ``j``, identical for stuck_frames good samples, is declared stuck if a
        reference spanned its span over the same frames (its window); True if it was."""
        same, stuck, spans, window = self.same, self.stuck, self.ref_spans, self.window
        for i in self.refs[j]:
            if same[i] >= stuck and spans[i] > 0:
                continue  # a window of identical good counts: no motion
            if _moved(window[i], spans[i]):
                self.failed[j] = "stuck"
                self.failed_mask |= 1 << j
                self.moved[j] = False
                self.good_run[j] = 0
                return True
        return False


# -- the rules applied, frame by frame --------------------------------------------------------
class Accommodation:
    """Channel health, the reconstruction in use and the no-data statuses of one observer.

    Parameters
    ----------
    spec : AccommodationSpec
    reconstruction : latency_model.physics.reconstruction.Reconstruction
        The channels (``channels``, ``tops``, ``on_blade``, ``labels``), the nominal
        solution and :meth:`~latency_model.physics.reconstruction.Reconstruction.solution_without`.
    hall_top : int
        Full count of the blade's Hall flap channel [count].
    nominal_dt_s : float
        The nominal frame interval [s] (the gap rule of the module docstring).
    events : list, optional
        Where the declarations ``(t_s, frame, channel label, what, reason)`` go (the
        observer's log); a new list if not given.

    Attributes
    ----------
    health : ChannelHealth
        The channels' failure declarations; the last channel is the Hall flap angle.
    solution : Solution
        The reconstruction in use.
    gap : int
        Consecutive frames without usable data [frame].
    no_data_frames : int
        ``hold_frames + coast_frames``: after that many frames without usable data the
        estimate is INVALID [frame].
    gap_dt_s : float
        A frame interval longer than this counts as ``no_data_frames + 1`` frames without
        data [s].
    reinit : bool
        A channel in use was declared stuck or railed: the filter is to be re-initialised.
    """

    def __init__(self, spec: AccommodationSpec, reconstruction, *, hall_top: int, nominal_dt_s: float,
                 events: list | None = None):
        self.spec = spec
        self.hold_frames = spec.hold_frames
        self.no_data_frames = spec.hold_frames + spec.coast_frames
        self.gap_dt_s = (spec.hold_frames + spec.coast_frames + 1) * nominal_dt_s
        self._recon = reconstruction
        nc = len(reconstruction.channels)
        self._nc = nc
        on_blade = reconstruction.on_blade
        # References of the stuck test (module docstring); the Hall channel (index nc) is
        # checked for rails only.
        shaft = [j for j in range(nc) if not on_blade[j]]
        refs = [[i for i in range(nc + 1) if i != j] if on_blade[j] else [i for i in shaft if i != j]
                for j in range(nc)] + [[]]
        self.health = ChannelHealth(list(reconstruction.tops) + [hall_top], refs,
                                    fail_after_frames=spec.fail_after_frames, stuck_frames=spec.stuck_frames,
                                    ref_spans=[REFERENCE_SPAN_COUNTS] * nc + [HALL_REFERENCE_SPAN_COUNTS])
        self._health_update = self.health.update
        self._nominal = reconstruction.nominal
        self.solution = self._nominal
        self._solutions: dict = {}
        self._labels = list(reconstruction.labels) + ["hall"]
        self.events = [] if events is None else events
        self._k = 0  # frames checked (the health monitor's clock)
        self.gap = 0
        self.reinit = False

    def check(self, counts, frame: int, t_avail: float) -> tuple:
        """One frame's counts: declarations, the solution, whether the data are usable.

        Parameters
        ----------
        counts : list of int or None
            Each channel's count, then the Hall flap count [count] (None: missing).
        frame : int
            The frame's index (for the declarations).
        t_avail : float
            When the update's estimate is available [s] (for the declarations).

        Returns
        -------
        bad : int
            Bit j set when channel j's sample is bad in this frame.
        solution : Solution or None
            The reconstruction to apply, None when the frame has no usable data (then
            :meth:`no_data` gives its status).
        resumed : bool
            Usable data again after more than :attr:`no_data_frames` frames without: the
            filter restarts from rest.
        """
        bad, events = self._health_update(self._k, counts)
        self._k += 1
        if events:
            self._declare(events, frame, t_avail)
        sol = self.solution
        if sol.kind is None or bad & sol.need_mask or (sol.kind == HALL and bad >> self._nc & 1):
            return bad, None, False
        resumed = self.gap > self.no_data_frames
        self.gap = 0
        return bad, sol, resumed

    def no_data(self, has_estimate: bool) -> int:
        """The status of a frame without usable data: HELD, then COASTING, then INVALID.

        Parameters
        ----------
        has_estimate : bool
            Whether there is a last estimate to hold (none before the first, or after an
            INVALID one).

        Returns
        -------
        int
            HELD, COASTING or INVALID (:data:`STATUS`).
        """
        self.gap += 1
        gap = self.gap
        if not has_estimate or gap > self.no_data_frames:
            return INVALID
        return HELD if gap <= self.hold_frames else COASTING

    def frame_gap(self) -> None:
        """A frame interval longer than :attr:`gap_dt_s`: as many frames without data as
        make the estimate INVALID (the filter restarts when data return)."""
        self.gap = self.no_data_frames + 1

    def no_rotation(self) -> None:
        """An update without a rotor speed: no estimate, and no frames without data counted."""
        self.gap = 0

    def hall_absent(self) -> None:
        """The blade has no Hall flap angle (a computing board): absent from the start,
        not a failure to report."""
        h = self.health
        h.failed[self._nc] = "absent"
        h.failed_mask |= 1 << self._nc

    def _declare(self, events, frame: int, t_avail: float) -> None:
        """Channels declared failed or recovered: record them and re-choose the solution."""
        nc = self._nc
        for j, what, reason in events:
            self.events.append((t_avail, frame, self._labels[j], what, reason))
            if what == "failed" and reason in ("stuck", "rail") and j < nc:
                # The channel's bad samples went into the filter until now (a frozen or
                # railed count looks like data): its state is not to be trusted.
                self.reinit = True
        failed = frozenset(j for j in range(nc) if self.health.failed[j] is not None)
        hall_ok = self.health.failed[nc] is None
        if not failed:
            self.solution = self._nominal
            return
        key = (failed, hall_ok)
        sol = self._solutions.get(key)
        if sol is None:
            sol = self._recon.solution_without(failed, hall_ok, self.spec.reduced_sensors)
            self._solutions[key] = sol
        self.solution = sol
