"""The kinematic observer of McKillip & Keller (2011, "Rotor State Estimation").

**Reconstruction.** The out-of-plane accelerometer samples ``s`` solve
``s = M {a_hub, a_Coriolis/length, β̈, Ω²β}`` with rows ``[1, r, 0, 0]`` (shaft board)
and ``[1, r, r − e, r]`` (blade board), built from the *assumed* sensor stations, which
may differ from the true ones (the paper's 0.1 in error on the outermost sensor). With
more than four sensors the solution is least squares. Mode ``no_coriolis`` neglects the
hub and Coriolis terms and solves the blade sensors for ``{β̈, Ω²β}`` alone (the paper's
Figure 15 case).

**Complementary filter**, continuous form as printed, state ``y = {βΩ², β̇Ω}``:

    ẏ = [[0, Ω], [0, 0]] y + {0, Ω} β̈_r + {K1, K2} (β_r Ω² − y1)

Its error dynamics have the characteristic polynomial ``s² + K1 s + K2 Ω``. The paper
says ``K1 = K2 = Ω`` makes it critically damped; the polynomial is then
``s² + Ω s + Ω²``: natural frequency Ω, damping ratio **0.5**, not 1. A truly critically
damped choice with the same natural frequency is ``K1 = 2Ω, K2 = Ω``
(``observer.gains = "critical"``). :func:`filter_poles` reports what the gains give.

**Discrete time.** The filter runs at the actual sample interval, taken from the hub
packet's timer, with the rotor speed the host measures from the hub's 1/rev toggle
channel (before two toggles have been seen, from the last N sample intervals, which
span one rev of the hub's grid, and before N intervals from N times the last one: in that
first rev the speed is off by the remainder of the hub's integer division of the rev
period, ``(period_ticks mod N) / period_ticks``, 4.9e-4 at 300 rpm and 64 samples/rev
with the Fcy/256 timer). ``tustin`` (the
default) is the bilinear discretisation, which keeps the filter's phase to second order in
``ω Δt``; ``zoh`` holds the inputs over the interval and so answers one sample later.

**Statuses and accommodation** (issue 7; the rules are in
:mod:`latency_model.physics.accommodation`). Every update records a ``status``
(:data:`STATUS`): VALID, HELD, COASTING, REDUCED or INVALID. Channels declared failed
(missing board, A/D rail, stuck count) are left out and the reconstruction re-solved from
what remains (:func:`~latency_model.physics.accommodation.choose_solution`); a frame in
which a channel of the set in use has no good sample (a board's packet missing before it
is declared failed) has no usable data: the last estimate is HELD for ``hold_frames``,
the filter COASTS on its last inputs for ``coast_frames`` more, then the estimate is
INVALID (NaN) and the filter restarts from rest when usable data return. Listeners hear
every estimate but the INVALID ones.

**Settling after a restart.** A frame interval longer than ``hold_frames + coast_frames
+ 1`` nominal intervals (the hub clock waiting 1.5 revs for a lost 1/rev edge) counts as
that many frames without data: the filter restarts. A filter restarted from rest within
the run (after an INVALID stretch or such a gap, or when Ω is measured again) has a start-up transient like the paper's
Figure 18, which is not yet an estimate: its updates are recorded, with their values, as
INVALID for the filter's 2 % settling time (:func:`settling_time_s`, 0.255 s = 1.27 revs
with the paper's gains at 300 rpm), and the listeners do not hear them. The run's own
start-up is covered by the start-up rule of the metrics and the delay fit instead (so a
run without faults is unchanged).

**The last resort: the Hall flap angle.** With no accelerometer set that determines the
reconstruction, the hub's Hall flap channel of the blade (hub channel ``2 (blade − 1)``)
is the position input ``β_r`` of the filter, and its acceleration input is **zero**.
The filter is then ``β̂/β = (K1 s + K2 Ω) / (s² + K1 s + K2 Ω)``: unity at DC (the
coning, most of β, is exact) and no lag there; at 1/rev it gives |β̂/β| = √2 at −45°
with the paper's gains (a 25 ms lag at 300 rpm), 1.12 at −27° with the critical ones.
The alternative, the flap equation's dominant term ``β̈ ≈ −ν² Ω² β`` as the acceleration
input, is exact near ω = νΩ but gives ``β̂/β = 1 − ν² Ω / K2`` at DC (−0.18 at 300 rpm
with the paper's gains: the coning with the wrong sign), so it is not used.

**Lost 1/rev pulses / stopped rotor.** Once Ω has been measured from two toggles, no
toggle for ``lost_pulse_revs`` measured rev periods (or for ``60 / min_rpm`` s, whichever
is shorter) makes the estimate INVALID from that update on: the bound is
``lost_pulse_revs × period`` plus at most one frame interval. The filter restarts from
rest once Ω is measured again, from two fresh toggles; a rev period longer than
``60 / min_rpm`` is no rotation. Before the first two toggles Ω is assumed as above.
"""

from __future__ import annotations

import math
from array import array
from collections import deque
from dataclasses import dataclass
from operator import mul

import numpy as np

from latency_model.physics.accommodation import (COASTING, HALL, HELD, INVALID, NOMINAL, REDUCED, STATUS, VALID, AccommodationSpec,
                            ChannelHealth, Solution, accommodation_spec, choose_solution)

__all__ = ["STATUS", "VALID", "HELD", "COASTING", "REDUCED", "INVALID", "AccommodationSpec", "accommodation_spec",
           "ObserverSpec", "KinematicObserver", "filter_poles", "filter_matrices", "GAIN_PRESETS"]


def filter_poles(k1_per_rev: float, k2_per_rev: float, omega_rad_s: float) -> dict:
    """Poles and damping of the printed filter with ``K1 = k1 Ω``, ``K2 = k2 Ω``.

    Returns ``{"poles": [complex, complex] rad/s, "natural_frequency_rad_s", "damping_ratio"}``.

    Examples
    --------
    >>> round(filter_poles(1.0, 1.0, 31.4159)["damping_ratio"], 6)   # the paper's gains
    0.5
    >>> round(filter_poles(2.0, 1.0, 31.4159)["damping_ratio"], 6)   # critically damped
    1.0
    """
    K1, K2 = k1_per_rev * omega_rad_s, k2_per_rev * omega_rad_s
    roots = np.roots([1.0, K1, K2 * omega_rad_s])
    wn = math.sqrt(K2 * omega_rad_s)
    return {"poles": [complex(r) for r in sorted(roots, key=lambda z: z.imag)],
            "natural_frequency_rad_s": wn, "damping_ratio": K1 / (2.0 * wn)}


def settling_time_s(k1_per_rev: float, k2_per_rev: float, omega_rad_s: float) -> float:
    """2 % settling time of the filter from rest: ``4 / min |Re p|`` over its poles [s].

    Examples
    --------
    >>> round(settling_time_s(1.0, 1.0, 10 * 3.141592653589793), 4)   # the paper's gains at 300 rpm: 8 / Ω
    0.2546
    """
    if not omega_rad_s > 0:
        return 0.0
    slow = min(-complex(p).real for p in filter_poles(k1_per_rev, k2_per_rev, omega_rad_s)["poles"])
    return 4.0 / slow if slow > 0 else math.inf


GAIN_PRESETS = {"paper": (1.0, 1.0), "critical": (2.0, 1.0)}

#: 2π [rad/rev] (the same double as ``2.0 * math.pi``).
TWO_PI = 2.0 * math.pi


def _view(buf: array) -> np.ndarray:
    dtype = {"q": np.int64, "b": np.int8}.get(buf.typecode, np.float64)
    return np.frombuffer(buf, dtype=dtype) if len(buf) else np.zeros(0, dtype)


def _tustin(K1: float, K2: float, om: float, dt: float):
    """Φ, G with ``y_k = Φ y_{k-1} + G (u_k + u_{k-1})`` (bilinear), as nested tuples."""
    h = 0.5 * dt
    # A = [[-K1, om], [-K2, 0]], B = [[K1, 0], [K2, om]]
    # L = (I - h A)^-1 with I - hA = [[1 + h K1, -h om], [h K2, 1]]
    a, b, c, d = 1.0 + h * K1, -h * om, h * K2, 1.0
    det = a * d - b * c
    li = ((d / det, -b / det), (-c / det, a / det))
    # I + h A = [[1 - h K1, h om], [-h K2, 1]]
    ip = ((1.0 - h * K1, h * om), (-h * K2, 1.0))
    hb = ((h * K1, 0.0), (h * K2, h * om))

    def mul(x, y):
        return ((x[0][0] * y[0][0] + x[0][1] * y[1][0], x[0][0] * y[0][1] + x[0][1] * y[1][1]),
                (x[1][0] * y[0][0] + x[1][1] * y[1][0], x[1][0] * y[0][1] + x[1][1] * y[1][1]))

    return mul(li, ip), mul(li, hb)


def filter_matrices(K1: float, K2: float, om: float, dt: float, method: str):
    """Discrete filter matrices (Φ, G) for ``method`` ``"tustin"`` (``y_k = Φ y_{k-1} +
    G (u_k + u_{k-1})``) or ``"zoh"`` (``y_k = Φ y_{k-1} + G u_{k-1}``)."""
    if method == "tustin":
        return _tustin(K1, K2, om, dt)
    if method == "zoh":
        return _zoh(K1, K2, om, dt)
    raise ValueError(f"discretization = {method!r}: allowed 'tustin', 'zoh'")


def _zoh(K1: float, K2: float, om: float, dt: float):
    A = np.array([[-K1, om], [-K2, 0.0]])
    B = np.array([[K1, 0.0], [K2, om]])
    aug = np.zeros((4, 4))
    aug[:2, :2] = A * dt
    aug[:2, 2:] = B * dt
    from scipy.linalg import expm  # only for "zoh" (the default is Tustin's): 0.2 s to import

    e = expm(aug)
    return tuple(map(tuple, e[:2, :2])), tuple(map(tuple, e[:2, 2:]))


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
        Take the exact sampled values instead of the decoded counts.
    samples_per_rev : int
    timer_hz : float
        The hub packet's timer rate [Hz].
    timer_bits : int
        Width of the timer field [bit] (0: no timer in the packet).
    n_blades : int
    hall_mid : int
        Mid-scale count of the hub's Hall channels (the 1/rev toggle threshold).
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
    events : list of tuple
        Declarations ``(t_s, frame, channel, what, reason)``: channels failed/recovered,
        the 1/rev pulses lost/measured (see :mod:`latency_model.physics.accommodation`).
    health : ChannelHealth
        The channels' failure declarations (``health.failed``; the last entry is the
        blade's Hall flap channel).
    solution : Solution
        The reconstruction in use (``solution.kind``: ``"nominal"``, ``"subset"``,
        ``"blade_only"``, ``"hall"`` or None).
    """

    def __init__(self, spec: ObserverSpec, sensor_boards):
        o = spec
        self.spec = spec
        self.blade = spec.blade
        self.listeners: list = []
        self.mode = o.mode
        self.ideal_adc = o.ideal_adc
        self.k1, self.k2 = o.k1_per_rev, o.k2_per_rev
        self.method = o.discretization
        self.n = o.samples_per_rev
        self.timer_hz = o.timer_hz
        self.timer_mod = 1 << o.timer_bits if o.timer_bits else 0
        self.toggle_idx = 2 * o.n_blades
        self.hall_mid = o.hall_mid
        self.nominal_dt = o.nominal_dt_s
        e = o.assumed_hinge_in
        # The normal channels used, with their assumed stations.
        chans, rows, stations_true = [], [], []
        for bi, bs in sensor_boards:
            for ch in bs.normal_idx:
                chans.append((bi, int(ch), float(bs.lsb[ch]), bs.mid))
                stations_true.append(float(bs.stations[ch]))
                rows.append(bs.on_blade)
        if o.assumed_stations_in is not None:
            if len(o.assumed_stations_in) != len(stations_true):
                raise ValueError(f"observer.assumed_stations_in has {len(o.assumed_stations_in)} entries; "
                                 f"the observer uses {len(stations_true)} accelerometers "
                                 f"(true stations {stations_true})")
            stations = [float(x) for x in o.assumed_stations_in]
        else:
            stations = stations_true
        self.channels = chans
        self.stations_in = stations
        on_blade = np.array(rows)
        r = np.array(stations)
        if self.mode == "full":
            M = np.column_stack([np.ones_like(r), r, np.where(on_blade, r - e, 0.0), np.where(on_blade, r, 0.0)])
            need = 4
        elif self.mode == "no_coriolis":
            sel = np.nonzero(on_blade)[0]
            M = np.column_stack([r[sel] - e, r[sel]])
            self.channels = [chans[i] for i in sel]
            self.stations_in = [stations[i] for i in sel]
            on_blade = on_blade[sel]
            need = 2
        else:
            raise ValueError(f"observer.mode = {self.mode!r}: allowed 'full', 'no_coriolis'")
        if M.shape[0] < need or np.linalg.matrix_rank(M) < need:
            raise ValueError(f"observer.mode = {self.mode!r}: the accelerometers on blade {o.blade} "
                             f"(shaft-mounted and blade-mounted) do not determine the {need} unknowns")
        self.M = M
        self.Minv = np.linalg.pinv(M)
        self._i_bdd, self._i_om2b = (2, 3) if self.mode == "full" else (0, 1)
        self._bdd_row = tuple(float(x) for x in self.Minv[self._i_bdd])
        self._om2b_row = tuple(float(x) for x in self.Minv[self._i_om2b])
        # Filter state and host clocks.
        self.y1 = self.y2 = 0.0
        self.u_prev = None
        self.t_host = None
        self.timer_prev = None
        self.toggle_prev = None
        self.edges: list[float] = []
        self.t_start = None
        # Host times of the last N + 1 updates: N sample intervals are one rev of the hub's
        # grid, whatever the remainder of its integer division went to the last interval.
        self._t_last = deque(maxlen=o.samples_per_rev + 1)
        #: When the first estimate with Ω measured from two 1/rev toggles was available
        #: (None until then) [s]; updates before it had an assumed Ω (``assumed_updates``).
        self.omega_known_from_s = None
        self.assumed_updates = 0
        #: With no 1/rev toggle for this long the host takes the rotor as stopped [s].
        self.stale_s = 60.0 / o.min_rpm
        self._tustin = self.method == "tustin"
        self._cache: dict = {}
        self._exact: dict = {}
        # One row per update, in typed buffers (array.array: cheap appends, no Python
        # object per update; numpy views without a copy at the end).
        self._cols = [array("q")] + [array("d") for _ in self.COLUMNS[1:-1]] + [array("b")]
        self._samples = array("d")
        self._appends = tuple(c.append for c in self._cols)  # bound once: one call per cell
        self._toggle_items: dict = {}  # on-board processing: hub items carrying the rev toggle
        # Accommodation (issue 7): channel health, the reconstruction in use, statuses.
        acc = o.accommodation if o.accommodation is not None else AccommodationSpec()
        self.accommodation = acc
        #: A frame interval longer than this counts as a gap of hold + coast + 1 frames [s].
        self._gap_dt_s = (acc.hold_frames + acc.coast_frames + 1) * self.nominal_dt
        self._no_data_frames = acc.hold_frames + acc.coast_frames  # then INVALID [frame]
        self._lost_pulse_revs = acc.lost_pulse_revs
        # Per channel used: (board index, channel, A/D mid count, LSB [in/s²]).
        self._decode = [(bi, ch, mid, lsb) for bi, ch, lsb, mid in self.channels]
        self.hinge_in = e
        self.on_blade = [bool(x) for x in on_blade]
        tops = {bi: bs.top for bi, bs in sensor_boards}
        self._tops = [tops[bi] for bi, _, _, _ in self.channels]
        nc = len(self.channels)
        self.hall_idx = 2 * (o.blade - 1)
        self._hall_top = 2 * o.hall_mid - 1
        # References of the stuck test (accommodation module docstring); the Hall channel
        # (index nc) is checked for rails only.
        shaft = [j for j in range(nc) if not self.on_blade[j]]
        refs = [[i for i in range(nc + 1) if i != j] if self.on_blade[j] else [i for i in shaft if i != j]
                for j in range(nc)] + [[]]
        self.health = ChannelHealth(self._tops + [self._hall_top], refs,
                                    fail_after_frames=acc.fail_after_frames, stuck_frames=acc.stuck_frames)
        self._nominal = Solution(NOMINAL, tuple(range(nc)), self._bdd_row, self._om2b_row, (1 << nc) - 1)
        self.solution = self._nominal
        self._solutions: dict = {}
        self._k = 0  # frames seen with a rotor speed (the health monitor's clock)
        self._gap = 0  # consecutive frames without usable data
        # A restart within the run (after an INVALID stretch): the filter settles from rest
        # and its estimates stay INVALID until host time ``_settle_until`` [s].
        self._restarted = False
        self._settle_until = -math.inf
        self._ran = False  # the filter has run (a restart is then not the run's start-up)
        self._reinit = False  # a channel in use was found stuck or railed: re-initialise
        #: Sample intervals the filter has not been stepped over, because their frames
        #: were HELD [s]: the next step spans them, so the filter's time stays the host's.
        self._held_dt = 0.0
        self._last_out = None  # (β̂, β̂̇) of the last estimate, for HELD
        self._edges_fresh = True  # False after lost pulses: Ω needs two new toggles
        #: Declarations, in order: ``(t_s, frame, channel, "failed" | "recovered", reason)``,
        #: ``channel`` a label ``"<board index>:<channel>"``, ``"hall"`` or ``"rev"``
        #: (``"lost"`` / ``"measured"``: the 1/rev pulses), ``t_s`` the update's availability.
        self.events: list = []
        self._labels = [f"{bi}:{ch}" for bi, ch, _, _ in self.channels] + ["hall"]
        #: Host-time windows ``(last toggle, declaration)`` [s] of each lost-pulse
        #: declaration: the updates in them used an Ω that was stale, which the host could
        #: only know afterwards (the metrics and delay fits leave them out).
        self.stale_omega_s: list = []

    def _matrices(self, K1, K2, om, dt):
        # In front of the cache by rounded (Ω, Δt), one by the exact pair: it answers
        # what the rounded one would (its entries stay), without rounding every update.
        m = self._exact.get((om, dt))
        if m is not None:
            return m
        key = (round(om, 9), round(dt, 12))
        m = self._cache.get(key)
        if m is None:
            m = filter_matrices(K1, K2, om, dt, self.method)
            if len(self._cache) < 4096:
                self._cache[key] = m
        if len(self._exact) < 4096:
            self._exact[(om, dt)] = m
        return m

    def on_frame(self, rec, hub_items, hub_timer, board_items, t_avail: float) -> None:
        """One observer update, run by the host when the compute time has elapsed.

        ``board_items[i]`` is None for a board whose packet the frame lacks (a partial
        frame)."""
        # Host time axis from the hub timer (unwrapped), and the sample interval.
        if self.timer_mod and hub_timer is not None:
            if self.timer_prev is None:
                dt = self.nominal_dt
                self.t_host = hub_timer / self.timer_hz
            else:
                dt = ((hub_timer - self.timer_prev) % self.timer_mod) / self.timer_hz
                self.t_host += dt
            self.timer_prev = hub_timer
        else:
            dt = self.nominal_dt
            self.t_host = (self.t_host or 0.0) + dt
        self._t_last.append(self.t_host)
        om = self._omega(hub_items, dt, rec, t_avail)
        if not (om > 0 and 0 < dt < math.inf):
            self._no_estimate(rec, dt, om, t_avail)
            return
        if dt > self._gap_dt_s and self._ran:
            # No frame for longer than hold + coast frames (the hub clock waiting for a lost
            # 1/rev edge, a silent hub): as if that many frames had had no data. One step of
            # the filter across the gap is no estimate; it restarts from rest and settles.
            self._gap = self._no_data_frames + 1
        # Channel health: the counts of the channels in use, and the blade's Hall flap angle.
        counts = [None if (b := board_items[bi]) is None else b[ch] for bi, ch, _, _ in self._decode]
        counts.append(hub_items[self.hall_idx])
        bad, events = self.health.update(self._k, counts)
        self._k += 1
        if events:
            self._declare(events, rec, t_avail)
        sol = self.solution
        if sol.kind is None or bad & sol.need_mask or (sol.kind == HALL and bad >> len(self.channels) & 1):
            self._no_data(rec, dt, om, t_avail, counts, board_items)
            return
        # Accelerometer samples in physical units, as the host decodes them.
        if bad:
            s = [math.nan if board_items[bi] is None else
                 (float(rec.values[bi + 1][ch]) if self.ideal_adc else (board_items[bi][ch] - mid) * lsb)
                 for bi, ch, mid, lsb in self._decode]
        elif self.ideal_adc:
            s = [float(rec.values[bi + 1][ch]) for bi, ch, _, _ in self._decode]
        else:
            # The counts of the channels (the Hall count, last, is left out by zip).
            s = [(c - mid) * lsb for c, (_, _, mid, lsb) in zip(counts, self._decode)]
        self._samples.extend(s)
        if sol is self._nominal:
            status = VALID
            bdd = sum(map(mul, self._bdd_row, s))
            om2b = sum(map(mul, self._om2b_row, s))
        else:
            status = REDUCED
            if sol.kind == HALL:
                bdd = 0.0  # the acceleration input of the last resort (module docstring)
                om2b = om * om * ((counts[-1] - self.hall_mid) * self.accommodation.hall_lsb_rad)
            else:
                sub = [s[j] for j in sol.channels]
                bdd = sum(map(mul, sol.bdd_row, sub))
                om2b = sum(map(mul, sol.om2b_row, sub))
        if self._gap > self._no_data_frames:
            self.y1 = self.y2 = 0.0  # back from INVALID: restart from rest
            self.u_prev = None
            self._restarted = self._ran
            self._held_dt = 0.0
        self._gap = 0
        self._ran = True
        if self._restarted:
            # Back from INVALID: the filter starts from rest, and its start-up transient is
            # not an estimate yet: INVALID for the filter's 2 % settling time, 4 / min|Re p|
            # of its poles at the measured Ω (8 / Ω with the paper's gains: 1.27 revs).
            self._restarted = False
            self._settle_until = self.t_host + settling_time_s(self.k1, self.k2, om)
        if self.t_host < self._settle_until:
            status = INVALID
        if self._reinit:
            # Re-initialised on the new sensor set's position input, at rest in rate: the
            # estimate continues from β̂ = β_r, β̂̇ = 0 instead of the state the bad channel
            # drove (which a switch alone would carry on, for the filter's settling time).
            self._reinit = False
            self.y1, self.y2 = om2b, 0.0
            self.u_prev = None
        # Complementary filter, inputs u = (β_r Ω², β̈_r).
        u1, u2 = om2b, bdd
        if self.u_prev is None or dt <= 0:
            # First sample: start from rest, as the paper's Figure 18 start-up transient does.
            self.u_prev = (u1, u2)
        step = dt
        if self._held_dt:
            # The frames held since the last step: one step spans them (Tustin: the
            # trapezoid from the last input used to this one), so no interval is lost.
            step += self._held_dt
            self._held_dt = 0.0
        m = self._exact.get((om, step))  # the front of _matrices, inline (nearly every update)
        if m is None:
            m = self._matrices(self.k1 * om, self.k2 * om, om, step)
        ((p00, p01), (p10, p11)), ((g00, g01), (g10, g11)) = m
        p1, p2 = self.u_prev
        if self._tustin:
            w1, w2 = u1 + p1, u2 + p2
        else:
            w1, w2 = p1, p2
        x1, x2 = self.y1, self.y2
        y1 = p00 * x1 + p01 * x2 + g00 * w1 + g01 * w2
        y2 = p10 * x1 + p11 * x2 + g10 * w1 + g11 * w2
        self.y1, self.y2 = y1, y2
        self.u_prev = (u1, u2)
        om2 = om * om
        a_frame, a_t, a_dt, a_om, a_bdd, a_b, a_bh, a_bdh, a_est, a_status = self._appends
        a_frame(rec.frame)
        a_t(self.t_host)
        a_dt(dt)
        a_om(om)
        a_bdd(bdd)
        a_b(om2b / om2)
        b_hat, bd_hat = y1 / om2, y2 / om
        a_bh(b_hat)
        a_bdh(bd_hat)
        a_est(t_avail)
        a_status(status)
        if status == INVALID:
            self._last_out = None  # nothing to hold: the filter is still settling
            return
        self._last_out = (b_hat, bd_hat)
        if self.listeners:
            for listener in self.listeners:
                listener(t_avail, self.blade, b_hat, bd_hat)

    def _omega(self, hub_items, dt: float, rec, t_avail: float) -> float:
        """The rotor speed the host measures from the 1/rev toggle channel [rad/s] (0: none)."""
        high = hub_items[self.toggle_idx] >= self.hall_mid
        t_host = self.t_host
        prev = self.toggle_prev
        edges = self.edges
        if prev is not None and high != prev:
            edges.append(t_host)
        self.toggle_prev = high
        if self.t_start is None:
            self.t_start = t_host
        if len(edges) >= 2:
            last = edges[-1]
            period = last - edges[-2]
            stale = self.stale_s
            if period > stale:
                return 0.0  # slower than the slowest rotation the hub can time: none
            bound = self._lost_pulse_revs * period
            if t_host - last > (bound if bound < stale else stale):
                # Lost pulses or a stopped rotor: INVALID from here until two fresh toggles.
                self.stale_omega_s.append((last, t_host))
                del edges[:]
                self._edges_fresh = False
                self.events.append((t_avail, rec.frame, "rev", "lost", "no 1/rev toggle"))
                return 0.0
            if self._ran and dt > self._gap_dt_s:
                # A gap in the frames (no frame for longer than hold + coast frames, but not past the
                # lost-pulse bound, which is checked first): the host
                # saw no toggle in it because it saw nothing, not because pulses were lost. The
                # toggles it missed leave the period unknown: Ω is measured again, from two
                # fresh toggles (and the filter restarts, see on_frame).
                if edges or self._edges_fresh:
                    self.events.append((t_avail, rec.frame, "rev", "unknown", "frame gap"))
                del edges[:]
                self._edges_fresh = False
                return 0.0
            if not self._edges_fresh:
                self._edges_fresh = True
                self.events.append((t_avail, rec.frame, "rev", "measured", "two fresh toggles"))
            if self.omega_known_from_s is None:
                self.omega_known_from_s = t_avail
            return TWO_PI / period
        if not self._edges_fresh:
            return 0.0  # after lost pulses Ω is measured again, never assumed
        last_edge = edges[-1] if edges else self.t_start
        if self.t_host - last_edge > self.stale_s:
            return 0.0  # no 1/rev toggle for too long: the rotor is not turning
        if len(self._t_last) > self.n and self._t_last[-1] > self._t_last[0]:
            # Before two toggles: the last N intervals. (N x one interval would be off by the
            # division's remainder: -0.05 % on 449-tick intervals at 300 rpm, +3 % on the
            # longer last one.)
            self.assumed_updates += 1  # still not measured from the 1/rev: flagged as assumed
            return 2.0 * math.pi / (self._t_last[-1] - self._t_last[0])
        if 0 < dt < math.inf:
            # Before two 1/rev toggles the data do not give Ω: assume the frames are 1/N rev
            # apart (wrong if triggers were skipped). Such updates are flagged (counted, and
            # before :attr:`omega_known_from_s`).
            self.assumed_updates += 1
            return 2.0 * math.pi / (self.n * dt)
        return 0.0

    def _declare(self, events, rec, t_avail: float) -> None:
        """Channels declared failed or recovered: record them and re-choose the solution."""
        nc = len(self.channels)
        for j, what, reason in events:
            self.events.append((t_avail, rec.frame, self._labels[j], what, reason))
            if what == "failed" and reason in ("stuck", "rail") and j < nc:
                # The channel's bad samples went into the filter until now (a frozen or
                # railed count looks like data): its state is not to be trusted.
                self._reinit = True
        failed = frozenset(j for j in range(nc) if self.health.failed[j] is not None)
        hall_ok = self.health.failed[nc] is None
        if not failed:
            self.solution = self._nominal
            return
        key = (failed, hall_ok)
        sol = self._solutions.get(key)
        if sol is None:
            sol = choose_solution(self.stations_in, self.on_blade, self.hinge_in, "full" if self.mode == "full"
                                  else "no_coriolis", failed, self.accommodation.reduced_sensors, hall_ok)
            self._solutions[key] = sol
        self.solution = sol

    def _no_data(self, rec, dt, om, t_avail, counts, board_items) -> None:
        """A frame with no usable data: HELD, then COASTING, then INVALID."""
        acc = self.accommodation
        self._gap += 1
        gap = self._gap
        chans = self.channels
        self._samples.extend([math.nan if board_items[bi] is None else
                              (float(rec.values[bi + 1][ch]) if self.ideal_adc else (board_items[bi][ch] - mid) * lsb)
                              for bi, ch, lsb, mid in chans])
        nan = math.nan
        if self._last_out is None or gap > acc.hold_frames + acc.coast_frames:
            self._last_out = None
            self._held_dt = 0.0
            self._append((rec.frame, self.t_host, dt, om, nan, nan, nan, nan, t_avail, INVALID))
            return
        if gap <= acc.hold_frames:
            status = HELD
            b_hat, bd_hat = self._last_out
            self._held_dt += dt  # the filter is stepped over this interval later
        else:
            status = COASTING
            K1, K2 = self.k1 * om, self.k2 * om
            step, self._held_dt = dt + self._held_dt, 0.0
            P, G = self._matrices(K1, K2, om, step)
            p1, p2 = self.u_prev
            w1, w2 = (2.0 * p1, 2.0 * p2) if self.method == "tustin" else (p1, p2)
            y1 = P[0][0] * self.y1 + P[0][1] * self.y2 + G[0][0] * w1 + G[0][1] * w2
            y2 = P[1][0] * self.y1 + P[1][1] * self.y2 + G[1][0] * w1 + G[1][1] * w2
            self.y1, self.y2 = y1, y2
            b_hat, bd_hat = y1 / (om * om), y2 / om
            self._last_out = (b_hat, bd_hat)
        self._append((rec.frame, self.t_host, dt, om, nan, nan, b_hat, bd_hat, t_avail, status))
        for listener in self.listeners:
            listener(t_avail, self.blade, b_hat, bd_hat)

    # -- on-board processing: the same update on a blade board, delivered by the host --
    def board_update(self, rec, toggle_high: bool, timer: int, board_items) -> tuple[float, float]:
        """One update run on a computing board (on-board processing): the rev toggle from
        the hub's rev-start flags, the board's timer, and the samples by board index.
        Returns (β, β̇) (NaN without an estimate); the row is recorded with no availability
        time and no listener is called until :meth:`deliver`."""
        items = self._toggle_items.get(toggle_high)
        if items is None:
            items = [0] * (self.toggle_idx + 1)
            items[self.toggle_idx] = self.hall_mid if toggle_high else 0
            items[self.hall_idx] = None
            self._toggle_items[toggle_high] = items
            # A board has no Hall flap angle: absent from the start, not a failure to report.
            h, nc = self.health, len(self.channels)
            h.failed[nc] = "absent"
            h.failed_mask |= 1 << nc
        listeners, self.listeners = self.listeners, []
        n = len(self._cols[0])
        try:
            self.on_frame(rec, items, timer, board_items, math.nan)
        finally:
            self.listeners = listeners
        if len(self._cols[0]) == n or self._cols[9][-1] == INVALID:
            return math.nan, math.nan  # no estimate to send (none, or the filter still settling)
        return self._cols[6][-1], self._cols[7][-1]

    def deliver(self, frame: int, beta_rad: float, beta_dot_rad_s: float, t_avail: float) -> None:
        """The host decoded the board's estimate of ``frame``: record it (the fixed-point
        values, as the control law gets them) with its availability, and tell the listeners."""
        cols = self._cols
        if not cols[0] or cols[0][-1] != frame:
            return
        cols[6][-1], cols[7][-1], cols[8][-1] = beta_rad, beta_dot_rad_s, t_avail
        ok = self.omega_known_from_s
        if ok is not None and ok != ok:  # set by the board's update, which had no availability time
            self.omega_known_from_s = t_avail
        if self.listeners and beta_rad == beta_rad:
            for listener in self.listeners:
                listener(t_avail, self.blade, beta_rad, beta_dot_rad_s)

    def _no_estimate(self, rec, dt, om, t_avail) -> None:
        """No rotation measured: no estimate (INVALID), and the filter restarts when it
        turns again."""
        self.y1 = self.y2 = 0.0
        self.u_prev = None
        self._last_out = None
        self._gap = 0
        self._held_dt = 0.0
        self._restarted = self._ran
        self._samples.extend([math.nan] * len(self.channels))
        nan = math.nan
        self._append((rec.frame, self.t_host, dt, om, nan, nan, nan, nan, t_avail, INVALID))

    def _append(self, row) -> None:
        for col, v in zip(self._cols, row):
            col.append(v)

    #: Columns of :attr:`rec`, in the order of the rows kept per update.
    COLUMNS = ("frame", "t_host_s", "dt_s", "omega_meas_rad_s", "beta_ddot_recon_rad_s2", "beta_recon_rad",
               "beta_hat_rad", "beta_dot_hat_rad_s", "estimate_s", "status")

    @property
    def rec(self) -> dict[str, np.ndarray]:
        """Every update so far, column by column (see :attr:`COLUMNS`): numpy arrays
        (int64 ``frame``, int8 ``status`` (codes of :data:`STATUS`), float64 the rest)
        that are views of the buffers, valid until the next update."""
        return {k: _view(c) for k, c in zip(self.COLUMNS, self._cols)}

    @property
    def samples(self) -> np.ndarray:
        """Accelerometer values of every update, (updates, channels) [in/s²] (NaN
        without an estimate): a view, valid until the next update."""
        return _view(self._samples).reshape(-1, len(self.channels))

    def analysis(self, omega_rad_s: float, dt_s: float) -> dict:
        """Poles and damping of the configured gains (continuous and discrete), and the
        critically damped alternative."""
        cont = filter_poles(self.k1, self.k2, omega_rad_s)
        P, _ = filter_matrices(self.k1 * omega_rad_s, self.k2 * omega_rad_s, omega_rad_s, dt_s, self.method)
        zd = np.linalg.eigvals(np.array(P))
        return {
            "k1_per_rev": self.k1, "k2_per_rev": self.k2,
            "poles": [[p.real, p.imag] for p in cont["poles"]],
            "natural_frequency_rad_s": cont["natural_frequency_rad_s"],
            "damping_ratio": cont["damping_ratio"],
            "discrete_poles": [[complex(z).real, complex(z).imag] for z in zd],
            "discretization": self.method,
            "critically_damped_gains": {"k1_per_rev": 2.0, "k2_per_rev": 1.0,
                                        "damping_ratio": filter_poles(2.0, 1.0, omega_rad_s)["damping_ratio"]},
        }

