"""Accommodation of failed sensors and boards by the host's observer (issue 7).

Pure pieces the observer (:mod:`latency_model.physics.observer`) is built from: the
status codes every estimate carries, the per-channel health monitor that declares
channels failed and recovered, and the choice of the reconstruction from the
channels that remain.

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
blade's Hall flap channel. A reference "moved" when its count changed in at least
:data:`REFERENCE_CHANGES` frames since the channel's last change. The reference keeps a
quiet, noise-free simulated channel (a shaft board in a steady hover reads exactly
mid-scale for ever) from being taken for a stuck one; a real accelerometer's noise moves
its count every frame. A failed channel recovers after ``fail_after_frames`` consecutive
good samples (present, off the rails, and for a stuck one counted from its first change).
The Hall channel is checked for rails only (its references would be the reconstructed
flap angle, which hub heave does not move).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

VALID, HELD, COASTING, REDUCED, INVALID = range(5)
#: Status names in code order (``STATUS[code]``).
STATUS = ("valid", "held", "coasting", "reduced", "invalid")

#: A reference channel "moved" when its count changed in this many frames [-]: one
#: change can be a count boundary crossed by a signal far below one LSB; three are motion.
REFERENCE_CHANGES = 3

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
    """The :class:`AccommodationSpec` of scenario ``scn`` (its ``[observer]`` keys and the
    Hall channels' scale from ``[sensors]``)."""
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

    Steps 2-4 only with ``reduced_sensors``. ``stations_in`` are the stations the
    observer assumes [in]; ``hinge_in`` the hinge offset it assumes [in].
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


# -- channel health ------------------------------------------------------------------------
class ChannelHealth:
    """Failed/recovered declarations for a set of channels, one frame at a time.

    Parameters
    ----------
    tops : sequence of int
        Full count of each channel (its upper rail; the lower one is 0).
    refs : sequence of sequence of int
        Reference channels of each (see the module docstring); empty: no stuck test.
    fail_after_frames, stuck_frames : int

    Attributes
    ----------
    failed : list of str or None
        The reason each channel is declared failed (``"missing"``, ``"rail"``,
        ``"stuck"``), or None.
    """

    def __init__(self, tops, refs, *, fail_after_frames: int, stuck_frames: int):
        n = len(tops)
        self.n = n
        self.tops = list(tops)
        self.refs = [tuple(r) for r in refs]
        self.fail_after = int(fail_after_frames)
        self.stuck = int(stuck_frames)
        self.prev = [None] * n
        self.last_change = [0] * n
        self.recent = [deque(maxlen=REFERENCE_CHANGES) for _ in range(n)]
        self.bad_run = [0] * n
        self.good_run = [0] * n
        self.moved = [True] * n  # a stuck channel has changed since it was declared
        self.failed: list = [None] * n
        self.failed_mask = 0

    def _moving(self, j: int) -> bool:
        since = self.last_change[j]
        for i in self.refs[j]:
            rc = self.recent[i]
            if len(rc) == REFERENCE_CHANGES and rc[0] > since:
                return True
        return False

    def update(self, k: int, counts) -> tuple[int, list]:
        """Frame ``k`` (consecutive integers) with ``counts[j]`` (None: missing).

        Returns ``(bad_mask, transitions)``: bit j set when channel j's sample is bad in
        this frame (missing, at a rail, or the channel is declared failed), and the
        declarations made, as ``(channel, "failed" | "recovered", reason)``."""
        bad = 0
        events = ()
        tops, failed, prev, last_change = self.tops, self.failed, self.prev, self.last_change
        bad_run, good_run, recent, moved = self.bad_run, self.good_run, self.recent, self.moved
        stuck = self.stuck
        for j in range(self.n):
            c = counts[j]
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
                if p is not None:
                    recent[j].append(k)
                    if reason is not None:
                        moved[j] = True
                prev[j] = c
                last_change[j] = k
            elif reason is None and k - last_change[j] + 1 >= stuck and self.refs[j] and self._moving(j):
                failed[j] = reason = "stuck"
                self.failed_mask |= 1 << j
                moved[j] = False
                good_run[j] = 0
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
