"""One discrete-event run of the locked cycle, judged: does it fit for ever, and by how much?

A probe runs the timing model (no physics: the flap model is open loop and does not
move a byte) at a constant rotor speed with the clock locked from t = 0, for
:data:`PROBE_REVS` revs, and reads the frame records:

* **overruns**: triggers skipped because the hub was still busy;
* **hub slack** of a frame: next trigger minus the instant the hub was free
  (``hub_done_s``); negative exactly when the next trigger was an overrun;
* **cycle slack**: next trigger minus the frame's last slipring byte; **latency slack**:
  next trigger minus the estimate being available;
* **carry-over**: how long a hub packet waited for the slipring after it was ready
  (the previous frame's relayed bytes still going);
* **drift**: how much the hub's busy time grew from one rev to the next, sample by
  sample. A locked cycle at constant speed is periodic from its second rev on when it
  settles (see :mod:`.steady`); one that still grows carries a delay from rev to rev
  and overruns later, however long it takes.

A probe *fits* when it has no overrun, no reply timeout and no collision, and does not
drift. The margins say which constraint is closest: ``binding``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from latency_model.clock import sample_grid
from latency_model.runner import Model
from latency_model.scenario import from_dict

#: Revs a probe runs: rev 0 starts idle, revs 1.. are periodic when the cycle settles;
#: the last two are compared for drift.
PROBE_REVS = 4
#: Rev-to-rev change of the hub's busy time below which a run counts as periodic [s].
DRIFT_TOL_S = 1e-10


@dataclass(frozen=True)
class Segment:
    """A piece of one frame's timeline, from its trigger [s]."""

    what: str
    link: str
    start_s: float
    end_s: float

    @property
    def duration_s(self) -> float:
        return self.end_s - self.start_s


@dataclass(kw_only=True)
class Probe:
    """The verdict of one discrete-event run.

    Attributes
    ----------
    fits : bool
    overruns, timeouts, collisions, frames : int
    hub_busy_max_s : float
        Longest trigger-to-hub-free time [s].
    hub_slack_s, cycle_slack_s, latency_slack_s : float
        Smallest slack of each kind over the frames that have a next trigger [s].
    carry_over_max_s : float
        Longest wait of a hub packet for the slipring [s].
    drift_per_rev_s : float
        Largest growth of a sample's hub-busy time from the second-last to the last rev [s].
    binding : str
        ``"hub_busy"``, ``"slipring_carry_over"``, or ``"clock"`` (the clock did not lock).
    segments : list of Segment
        The timeline of the tightest frame (smallest hub slack).
    duration_s : float
        Simulated time [s].
    overrides : dict
        What the probe set on the scenario.
    """

    fits: bool
    overruns: int
    timeouts: int
    collisions: int
    frames: int
    hub_busy_max_s: float
    hub_slack_s: float
    cycle_slack_s: float
    latency_slack_s: float
    carry_over_max_s: float
    drift_per_rev_s: float
    binding: str
    segments: list = field(default_factory=list)
    duration_s: float = 0.0
    overrides: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        """Plain JSON types (the segments as lists)."""
        d = {k: getattr(self, k) for k in ("fits", "overruns", "timeouts", "collisions", "frames",
                                            "hub_busy_max_s", "hub_slack_s", "cycle_slack_s", "latency_slack_s",
                                            "carry_over_max_s", "drift_per_rev_s", "binding", "duration_s")}
        d["overrides"] = dict(self.overrides)
        d["segments"] = [{"what": s.what, "link": s.link, "start_s": s.start_s, "end_s": s.end_s}
                         for s in self.segments]
        return d


def probe_overrides(rpm: float, interval_s: float, revs: int = PROBE_REVS) -> dict:
    """Overrides that make a scenario a probe: timing only, locked, constant ``rpm``, ``revs`` revs.

    The run ends half an interval after the edge that starts rev ``revs``, so the last
    rev's last frame has its next trigger in the record.
    """
    return {"flap.enabled": False, "clock.start_locked": True, "rotor.rpm": float(rpm),
            "rotor.rpm_profile": None, "duration_s": revs * 60.0 / rpm + 0.5 * interval_s}


def run_probe(base: dict, overrides: dict, *, revs: int = PROBE_REVS) -> Probe:
    """Run the scenario mapping ``base`` with ``overrides`` as a probe and judge it.

    ``overrides`` may set anything but must leave the rotor speed to ``rotor.rpm`` (set
    here from the overrides or the base, constant). Raises ScenarioError on a scenario
    that does not validate.
    """

    scn = from_dict(base, overrides)
    rpm = float(overrides.get("rotor.rpm", max(r for _, r in scn.rotor.breakpoints())))
    if not rpm > 0:
        raise ValueError("a probe needs a turning rotor (rpm > 0)")
    _, sub, interval, _ = sample_grid(rpm, scn.clock.samples_per_rev, scn.clock.timer_hz)
    ov = {**overrides, **probe_overrides(rpm, interval if sub else 60.0 / rpm, revs)}
    if sub == 0:
        return Probe(fits=False, overruns=0, timeouts=0, collisions=0, frames=0, hub_busy_max_s=math.nan,
                     hub_slack_s=-math.inf, cycle_slack_s=-math.inf, latency_slack_s=-math.inf, carry_over_max_s=0.0,
                     drift_per_rev_s=0.0, binding="clock", segments=[], duration_s=ov["duration_s"], overrides=ov)
    model = Model(from_dict(base, ov))
    model.run()
    return judge(model, ov)


def judge(model, overrides: dict | None = None) -> Probe:
    """Read a run model's frame columns (:class:`~latency_model.records.FrameColumns`) into a :class:`Probe`."""
    cols = model.frames
    c = cols.column
    n = cols.n
    trig = c(cols.trigger_s)
    skipped = c(cols.skipped).astype(bool)
    done = c(cols.hub_done_s)
    est = c(cols.estimate_s)
    last = _last_slip_end(cols)
    # The hub packet is ready a fixed time after the hub's A/D start (A/D busy + build).
    ready = c(cols.adc_start_s[0]) + model.hub_adc.busy_s + model.scenario.timing.packet_build_s
    wait = np.nan_to_num(c(cols.hub_packet_s[0]) - ready, nan=0.0)
    rev = c(cols.rev)
    k = c(cols.k_in_rev)
    nxt = np.append(trig[1:], np.nan)
    taken = ~skipped
    has_next = taken & np.isfinite(nxt)
    busy = done - trig
    hub_slack = _nanmin(nxt - done, has_next)
    cycle_slack = _nanmin(nxt - last, has_next)
    lat_slack = _nanmin(nxt - est, has_next)
    drift = _drift(rev, k, busy, taken, model.scenario.clock.samples_per_rev)
    overruns = int(skipped.sum())
    timeouts = int(model.hub.timeouts)
    collisions = int(model.databus.collision_count)
    fits = overruns == 0 and timeouts == 0 and collisions == 0 and drift <= DRIFT_TOL_S
    # The tightest frame: smallest hub slack among those with a next trigger.
    cand = np.where(has_next)[0]
    i = int(cand[np.argmin((nxt - done)[cand])]) if cand.size else 0
    # A delay that grows from rev to rev, or one that the tightest frame inherited, is the
    # slipring's carry-over; otherwise the hub's own busy time is what is closest.
    binding = "slipring_carry_over" if drift > DRIFT_TOL_S or (n and wait[i] > 0) else "hub_busy"
    busy_max = float(np.nanmax(busy[taken])) if taken.any() and np.isfinite(busy[taken]).any() else math.nan
    return Probe(fits=fits, overruns=overruns, timeouts=timeouts, collisions=collisions, frames=int(taken.sum()),
                 hub_busy_max_s=busy_max, hub_slack_s=hub_slack, cycle_slack_s=cycle_slack, latency_slack_s=lat_slack,
                 carry_over_max_s=float(np.max(wait[taken])) if taken.any() else 0.0, drift_per_rev_s=drift,
                 binding=binding, segments=segments(model, i) if n else [], duration_s=model.scenario.duration_s,
                 overrides=dict(overrides or {}))


def _last_slip_end(cols) -> np.ndarray:
    """Per frame, the end of its last slipring byte (hub packet or relayed reply) [s]."""
    ends = [cols.column(cols.hub_packet_s[1])] + [cols.column(p[1]) for p in cols.relay_s]
    with np.errstate(invalid="ignore"):
        return np.fmax.reduce(ends) if len(ends) > 1 else ends[0].copy()


def _nanmin(x, mask) -> float:
    v = x[mask]
    v = v[np.isfinite(v)]
    return float(v.min()) if v.size else math.inf


def _drift(rev, k, busy, taken, n: int) -> float:
    """Largest rev-to-rev growth of hub busy, sample by sample, over the last two full revs."""
    full = [r for r in np.unique(rev[k >= 0]) if np.sum((rev == r) & (k >= 0)) == n]
    if len(full) < 2:
        return 0.0
    a, b = full[-2], full[-1]
    ba = np.full(n, np.nan)
    bb = np.full(n, np.nan)
    ma = (rev == a) & (k >= 0)
    mb = (rev == b) & (k >= 0)
    ba[k[ma]] = np.where(taken[ma], busy[ma], np.inf)
    bb[k[mb]] = np.where(taken[mb], busy[mb], np.inf)
    if np.any(np.isinf(ba)) or np.any(np.isinf(bb)):
        return math.inf if np.sum(np.isinf(bb)) > np.sum(np.isinf(ba)) else 0.0
    return float(np.max(bb - ba))


def segments(model, i: int) -> list[Segment]:
    """The timeline of frame ``i``, piece by piece, from its trigger: who holds the cycle up.

    Read from the frame columns (first and last byte of every block). Consecutive pieces
    tile the frame from the trigger to its last slipring byte; the hub is free at the end
    of the last databus reply.
    """
    cols = model.frames

    def at(buf) -> float:
        return float(buf[i])

    t0 = at(cols.trigger_s)
    out: list[Segment] = []

    def add(what, link, a, b):
        if math.isfinite(a) and math.isfinite(b) and b > a + 1e-15:
            out.append(Segment(what, link, float(a - t0), float(b - t0)))

    p0, p1 = at(cols.hub_packet_s[0]), at(cols.hub_packet_s[1])
    if not math.isfinite(p0):
        return out
    ready = at(cols.adc_start_s[0]) + model.hub_adc.busy_s + model.scenario.timing.packet_build_s
    n_pkt = model.hub_layout.n_bytes
    add("hub: interrupt, A/D conversions, packet build", "hub", t0, ready)
    add("slipring busy with the previous frame (carry-over)", "slipring", ready, p0)
    add(f"slipring: hub packet ({n_pkt} bytes)", "slipring", p0, p1)
    t = p1 if model.scenario.timing.request_after == "tx_complete" else None
    n_cmd = model.scenario.packets.command_bytes
    for j, name in enumerate(cols.board_names):
        q0, q1 = at(cols.request_s[j][0]), at(cols.request_s[j][1])
        r0, r1 = at(cols.reply_s[j][0]), at(cols.reply_s[j][1])
        if not math.isfinite(q0):
            continue
        if t is not None:
            add("hub: interrupt latency, bus turnaround", "hub", t, q0)
        add(f"databus: request to {name} ({n_cmd} bytes)", "databus", q0, q1)
        if not math.isfinite(r0):
            t = q1
            continue
        add(f"board {name}: command handling, turnaround", name, q1, r0)
        add(f"databus: reply from {name} ({model.board_layouts[j].n_bytes} bytes, relayed as they arrive)",
            "databus", r0, r1)
        t = r1
    end = float(_last_slip_end(cols)[i])
    if t is not None and math.isfinite(end):
        add("slipring: relay of the last reply's tail", "slipring", t, end)
    return out
