"""What a run will cost, estimated before it starts, and the bound beyond which it is refused.

A scenario can be valid key by key and still ask for more than a machine has: a timing
run of 3600 s free-running at 100 kHz is 3.6e8 frames, 3.6e9 events and hundreds of GB.
:func:`estimate` computes what a run will cost *before* it starts (frames, events, flap
steps, memory) and :func:`check_work` refuses a run beyond :data:`MAX_MEMORY_BYTES`,
:data:`MAX_EVENTS` or :data:`MAX_FLAP_STEPS` unless forced, with the estimate in the
message (:class:`~latency_model.errors.ScenarioError`, exit status 2 from the CLI).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from latency_model.errors import ScenarioError
from latency_model.physics.flap import WINDOW_STEPS, archive_stride
from latency_model.scenario import DRAIN_S

# -- bounds ----------------------------------------------------------------------------
#: Largest memory a run may ask for without ``--force`` [byte]: 4 GB, a laptop's share.
MAX_MEMORY_BYTES = 4 * 10**9
#: Most SimPy events a run may ask for without ``--force``: about 15 min of wall time at
#: the ~1e5 events/s measured for the paper's rig (30 s = 9,600 frames in about 1 s).
MAX_EVENTS = 10**8

# -- the model's costs -------------------------------------------------------------------
#: SimPy events per frame: 10 (README, "Time and ordering"; 9 without an observer).
EVENTS_PER_FRAME = 10
#: Peak memory per frame of a timing-only run, whole RunResult included [byte].
#: Measured on a 2-core machine (Python 3.11, numpy 2, paper rig) with
#: ``python benchmarks/bench_memory.py --durations 30 300 --timing-only``:
#: the peak RSS grew 0.088 MiB per simulated second at 320 frames/s, 288 B/frame;
#: rounded up. Scaled by the number of nodes (hub + boards) / 3.
BYTES_PER_FRAME_TIMING = 300
#: Extra peak memory per frame when the physics runs (sensor values, observer estimate,
#: traces table, delay analysis) [byte]. Same benchmark without ``--timing-only``
#: (30, 300, 600 s): 0.231 MiB per simulated second, less the timing share (0.088 MiB/s)
#: and the flap model's archive (4000 steps/s x 10 B = 0.038 MiB/s), is 344 B/frame;
#: rounded up.
BYTES_PER_FRAME_PHYSICS = 400
#: Memory per flap-model step [byte], with the full history (a closed loop): ``FlapModel``
#: holds beta, beta_dot per blade and the pitch attitude, float64, for every step of the
#: run (``physics/flap.py``), and beta_ddot per blade for the latest blocks: 8 + 3 x 8 per
#: blade, rounded up. An open-loop run without inflow keeps a window and archives every
#: m-th step (beta, beta_dot, beta_ddot, pitch attitude; ``physics.flap.archive_stride``):
#: the same bytes over m.
BYTES_PER_FLAP_STEP = 8
BYTES_PER_FLAP_STEP_BLADE = 24
#: Memory of the imports and a short run [byte]: the same benchmarks' intercept at 0 s
#: (65 MiB after the imports, 105 MiB for a run with physics and its analysis), rounded
#: up; a windowed flap model's window (2 x 65536 steps x 8 B per blade) is in it.
BASE_BYTES = 128 * 2**20
#: Most flap-model steps a run may ask for without ``--force``: the steps are computed
#: like events (RK4 in Python, about 1e5 a second), so the same bound.
MAX_FLAP_STEPS = 10**8


@dataclass(frozen=True)
class WorkEstimate:
    """What a run asks for, estimated before it starts.

    Attributes
    ----------
    frames : int
        Sample triggers (each a frame, an overrun or not).
    events : int
        SimPy events (:data:`EVENTS_PER_FRAME` per frame, plus one per 1/rev edge).
    flap_steps : int
        Fixed steps of the flap model (0 for a timing-only run).
    memory_bytes : int
        Peak memory of the whole run, results included [byte].
    what : str
        The run in words (``"a timing run of 3600 s, free-running at 100 kHz"``).
    """

    frames: int
    events: int
    flap_steps: int
    memory_bytes: int
    what: str

    def describe(self) -> str:
        steps = f", {_num(self.flap_steps)} flap steps" if self.flap_steps else ""
        return (f"{self.what} would need about {_bytes(self.memory_bytes)} of memory and "
                f"{_num(self.events)} events ({_num(self.frames)} frames{steps})")

    @property
    def over(self) -> list[str]:
        """The bounds this run is beyond (empty if none)."""
        out = []
        if self.memory_bytes > MAX_MEMORY_BYTES:
            out.append(f"memory > {_bytes(MAX_MEMORY_BYTES)}")
        if self.events > MAX_EVENTS:
            out.append(f"events > {_num(MAX_EVENTS)}")
        if self.flap_steps > MAX_FLAP_STEPS:
            out.append(f"flap steps > {_num(MAX_FLAP_STEPS)}")
        return out


def _num(n: float) -> str:
    return f"{n:,.0f}" if n < 1e6 else f"{n:.2g}".replace("e+0", "e").replace("e+", "e")


def _bytes(n: float) -> str:
    for unit, size in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{n / 1e3:.3g} kB"


def _hz(f: float) -> str:
    return f"{f / 1e3:.3g} kHz" if f >= 1e3 else f"{f:.3g} Hz"


def _trigger_rate(rpm: float, spr: int, min_rpm: float, fallback_hz: float) -> float:
    """Samples per second at a rotor speed: locked to the 1/rev, or free-running."""
    return spr * rpm / 60.0 if rpm >= min_rpm else fallback_hz


#: Points of the trapezoid rule over the run, besides the schedule's breakpoints.
SCHEDULE_POINTS = 4096
#: Relative error the trapezoid sum of :func:`_integrate_schedule` can have against the
#: exact integral at a constant speed: each of its ~4,100 terms is rounded once and added
#: once (about 2 x 4,100 x 1.1e-16 = 9e-13 in all); bounded here with a factor 1,000 to spare.
SCHEDULE_REL_ERROR = 1e-9


def _integrate_schedule(bps, t_end: float, spr: int, min_rpm: float, fallback_hz: float) -> tuple[int, int]:
    """Triggers and revs of ``[0, t_end]`` by the trapezoid rule on the speed schedule.

    Parameters
    ----------
    bps : list of (float, float)
        The schedule's breakpoints, (time [s], speed [rpm]), piecewise linear between them.
    t_end : float
        End of the run, drain included [s].
    spr : int
        Samples per rev [-].
    min_rpm, fallback_hz : float
        Slowest locked speed [rpm] and the free-running trigger rate below it [Hz].

    Returns
    -------
    frames, revs : int
        ``ceil`` of the triggers' integral + 1, and ``ceil`` of the revs' [-].
    """

    def rpm_at(t: float) -> float:
        if t <= bps[0][0]:
            return bps[0][1]
        for (t0, r0), (t1, r1) in zip(bps, bps[1:]):
            if t <= t1:
                return r0 + (r1 - r0) * (t - t0) / (t1 - t0)
        return bps[-1][1]

    n = SCHEDULE_POINTS
    ts = sorted({t_end * i / n for i in range(n + 1)} | {t for t, _ in bps if 0 < t < t_end})
    frames = revs = 0.0
    for a, b in zip(ts, ts[1:]):
        ra, rb = rpm_at(a), rpm_at(b)
        fa = _trigger_rate(ra, spr, min_rpm, fallback_hz)
        fb = _trigger_rate(rb, spr, min_rpm, fallback_hz)
        frames += 0.5 * (fa + fb) * (b - a)
        revs += 0.5 * (ra + rb) / 60.0 * (b - a)
    return math.ceil(frames) + 1, math.ceil(revs)


def _ceil_of(x: float) -> int | None:
    """``ceil`` of any number within :data:`SCHEDULE_REL_ERROR` of ``x``, or None when those
    ceilings differ (``x`` is that close to a whole number)."""
    lo, hi = x * (1 - SCHEDULE_REL_ERROR), x * (1 + SCHEDULE_REL_ERROR)
    a, b = math.ceil(lo), math.ceil(hi)
    return a if a == b else None


def _integrate_constant(bps, t_end: float, spr: int, min_rpm: float, fallback_hz: float) -> tuple[int, int] | None:
    """:func:`_integrate_schedule` in closed form when the speed is constant (every breakpoint
    at one speed), the same numbers; None when the speed is not constant.

    At a constant speed every trapezoid is a rectangle and the sum is ``rate x t_end`` up
    to the rounding of its terms (:data:`SCHEDULE_REL_ERROR`), so its ``ceil`` is that of
    the product wherever the product is not that close to a whole number. Where it is (a
    whole number of samples in the run, as for the paper's rig), the trapezoids' sum is
    replayed exactly (:func:`_rectangle_sum`: the same terms, added in the same order).

    Parameters
    ----------
    bps, t_end, spr, min_rpm, fallback_hz
        As :func:`_integrate_schedule` ([s], [rpm], [-], [rpm], [Hz]).

    Returns
    -------
    (frames, revs) or None
        As :func:`_integrate_schedule` [-].
    """
    rpm = bps[0][1]
    if any(rp != rpm for _, rp in bps):
        return None
    # The sum's own terms: 0.5 * (f + f) is f, and 0.5 * (r + r) / 60 is r / 60, exactly.
    rate, rev_hz = _trigger_rate(rpm, spr, min_rpm, fallback_hz), rpm / 60.0
    frames, revs = _ceil_of(rate * t_end), _ceil_of(rev_hz * t_end)
    if frames is None or revs is None:
        dt = _schedule_steps(bps, t_end)
        if frames is None:
            frames = math.ceil(_rectangle_sum(rate, dt))
        if revs is None:
            revs = math.ceil(_rectangle_sum(rev_hz, dt))
    return frames + 1, revs


def _schedule_steps(bps, t_end: float) -> np.ndarray:
    """The widths of :func:`_integrate_schedule`'s trapezoids, computed as it does [s]."""
    grid = t_end * np.arange(SCHEDULE_POINTS + 1, dtype=float) / SCHEDULE_POINTS
    inside = [t for t, _ in bps if 0 < t < t_end]
    ts = _distinct_sorted(np.concatenate([grid, np.asarray(inside, dtype=float)]) if inside else grid)
    return np.diff(ts)


def _distinct_sorted(x: np.ndarray) -> np.ndarray:
    """The distinct values of finite ``x``, increasing: ``np.unique(x)``, the same array, without loading
    ``numpy.ma`` (which ``np.unique`` does, 20 ms at every start of a command).

    >>> _distinct_sorted(np.array([0.5, 0.0, 0.25, 0.5]))
    array([0.  , 0.25, 0.5 ])
    """
    a = np.sort(x)
    keep = np.empty(a.shape, dtype=bool)
    keep[:1] = True
    keep[1:] = a[1:] != a[:-1]
    return a[keep]


def _rectangle_sum(rate: float, dt: np.ndarray) -> float:
    """``sum(rate * dt)`` added left to right, as :func:`_integrate_schedule`'s loop adds
    (a cumulative sum is sequential; ``np.sum`` is pairwise and is not the same number)."""
    return float(np.cumsum(rate * dt)[-1]) if dt.size else 0.0


def estimate(scn) -> WorkEstimate:
    """Frames, events, flap steps and peak memory of a run of ``scn`` (a validated
    :class:`~latency_model.scenario.Scenario`), without building anything.

    The trigger rate is integrated over the rotor's speed schedule (piecewise linear,
    trapezoids on every breakpoint plus 4096 points, :func:`_integrate_schedule`): locked,
    ``samples_per_rev`` per rev; below ``clock.min_rpm``, free-running at
    ``clock.fallback_hz``. At a constant speed the integral is in closed form
    (:func:`_integrate_constant`), the same numbers. Memory is :data:`BASE_BYTES` plus the
    measured costs per frame and per flap step.
    """
    c, r = scn.clock, scn.rotor
    t_end = scn.duration_s + DRAIN_S
    bps = r.breakpoints()
    counts = _integrate_constant(bps, t_end, c.samples_per_rev, c.min_rpm, c.fallback_hz)
    if counts is None:
        counts = _integrate_schedule(bps, t_end, c.samples_per_rev, c.min_rpm, c.fallback_hz)
    frames, revs = counts
    events = EVENTS_PER_FRAME * frames + revs + 1
    physics = scn.flap.enabled
    steps = math.ceil((t_end + 0.01) / scn.flap.step_s) + scn.flap.lookahead_steps if physics else 0
    nodes = 1 + len(scn.boards)
    per_frame = BYTES_PER_FRAME_TIMING * nodes / 3 + (BYTES_PER_FRAME_PHYSICS if physics else 0)
    per_step = BYTES_PER_FLAP_STEP + BYTES_PER_FLAP_STEP_BLADE * r.blades
    if physics:
        m = archive_stride(scn.flap.step_s)
        # The windowed history (physics/flap.py): open loop, no inflow, a step fine enough
        # for an archive, and more steps than the window holds.
        if not scn.control.enabled and scn.flap.inflow == "none" and m and steps > WINDOW_STEPS:
            per_step = per_step / m
    memory = BASE_BYTES + frames * per_frame + steps * per_step
    # The run's words: its length, and its trigger rate where it is highest.
    rates = [(_trigger_rate(rp, c.samples_per_rev, c.min_rpm, c.fallback_hz), rp) for _, rp in bps]
    top, rp = max(rates)
    how = f"free-running at {_hz(top)}" if rp < c.min_rpm else f"{_hz(top)} of samples at {rp:g} rpm"
    kind = "a run with physics" if physics else "a timing run"
    step = f", flap step {scn.flap.step_s:g} s" if physics else ""
    what = f"{kind} of {scn.duration_s:g} s, {how}{step},"
    return WorkEstimate(int(frames), int(events), int(steps), int(memory), what)


def check_work(scn, *, force: bool = False) -> WorkEstimate:
    """The :func:`estimate` of ``scn``; raises ``ScenarioError`` if it is beyond a bound
    and ``force`` is false. The message gives the estimate and the way out."""
    est = estimate(scn)
    if est.over and not force:
        raise ScenarioError([f"{est.describe()}: beyond the bound ({', '.join(est.over)}). Shorten duration_s, "
                             f"lower the sample rate or coarsen flap.step_s, or give --force to run it anyway"])
    return est


# -- many runs: a sweep or a table ---------------------------------------------------------------
#: Most SimPy events a sweep or a table may ask for in total without ``--force``: ten
#: times a single run's bound, about 3 h of one core at the ~1e5 events/s measured (a
#: sweep shares it among its workers).
MAX_TOTAL_EVENTS = 10 * MAX_EVENTS
#: Most flap-model steps a sweep or a table may ask for in total without ``--force`` (the
#: same reasoning as :data:`MAX_TOTAL_EVENTS`).
MAX_TOTAL_FLAP_STEPS = 10 * MAX_FLAP_STEPS
#: Memory the sweep itself holds per point [byte]: its overrides, id and manifest entry,
#: and its row in the results table (a few hundred bytes each); rounded up.
BYTES_PER_POINT = 4096


def total_over(n_points: int, events: int, flap_steps: int) -> list[str]:
    """The bounds a sweep of ``n_points`` with ``events`` and ``flap_steps`` in all is beyond
    (empty if none): :data:`MAX_TOTAL_EVENTS`, :data:`MAX_TOTAL_FLAP_STEPS`, and the memory
    of its points (``n_points`` x :data:`BYTES_PER_POINT` beyond :data:`MAX_MEMORY_BYTES`)."""
    out = []
    if events > MAX_TOTAL_EVENTS:
        out.append(f"events > {_num(MAX_TOTAL_EVENTS)}")
    if flap_steps > MAX_TOTAL_FLAP_STEPS:
        out.append(f"flap steps > {_num(MAX_TOTAL_FLAP_STEPS)}")
    if n_points * BYTES_PER_POINT + BASE_BYTES > MAX_MEMORY_BYTES:
        out.append(f"memory of the points > {_bytes(MAX_MEMORY_BYTES)}")
    return out


def check_total(n_points: int, per_point: WorkEstimate, *, force: bool = False, what: str = "the sweep") -> None:
    """Refuse ``n_points`` runs of ``per_point``'s work in all beyond the bounds of
    :func:`total_over`, unless ``force``; checked before any point is built or run.

    Parameters
    ----------
    n_points : int
        Points of the sweep or configurations of the table.
    per_point : WorkEstimate
        The work of one point (the base scenario's, or the largest point's).
    force : bool
        Accept it anyway (``--force``).
    what : str
        The study in words, for the message.

    Raises
    ------
    ScenarioError
        With the total estimate and the way out.
    """
    events, steps = n_points * per_point.events, n_points * per_point.flap_steps
    over = total_over(n_points, events, steps)
    if over and not force:
        raise ScenarioError([f"{what}: {n_points:,} points of about {_num(per_point.events)} events"
                             + (f" and {_num(per_point.flap_steps)} flap steps" if per_point.flap_steps else "")
                             + f" each would need {_num(events)} events" + (f", {_num(steps)} flap steps" if steps
                                                                              else "")
                             + f" and {_bytes(n_points * BYTES_PER_POINT + BASE_BYTES)} for its points in all: "
                               f"beyond the bound ({', '.join(over)}). Give fewer points or shorter runs, or "
                               f"--force to run it anyway"])

