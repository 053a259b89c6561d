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

from ..scenario import from_dict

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


@dataclass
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
    from ..components.hub_clock import sample_grid
    from ..runner import Model

    scn = from_dict(base, overrides)
    rpm = float(overrides.get("rotor.rpm", max(r for _, r in scn.rotor.breakpoints())))
    if not rpm > 0:
        raise ValueError("a probe needs a turning rotor (rpm > 0)")
    _, sub, interval, _ = sample_grid(rpm, scn.clock.samples_per_rev, scn.clock.timer_hz)
    ov = {**overrides, **probe_overrides(rpm, interval if sub else 60.0 / rpm, revs)}
    if sub == 0:
        return Probe(False, 0, 0, 0, 0, math.nan, -math.inf, -math.inf, -math.inf, 0.0, 0.0, "clock",
                     [], ov["duration_s"], ov)
    model = Model(from_dict(base, ov))
    model.run()
    return judge(model, ov)


def judge(model, overrides: dict | None = None) -> Probe:
    """Read a run model's frame records into a :class:`Probe`."""
    recs = model.records
    n = len(recs)
    trig = np.fromiter((r.trigger_s for r in recs), float, n)
    skipped = np.fromiter((r.skipped for r in recs), bool, n)
    done = np.fromiter((r.hub_done_s for r in recs), float, n)
    est = np.fromiter((r.estimate_s for r in recs), float, n)
    last = np.fromiter((_last_slip_end(r) for r in recs), float, n)
    wait = np.fromiter((r.hub_packet.first_start_s - r.hub_packet.ready_s if r.hub_packet is not None else 0.0
                        for r in recs), float, n)
    rev = np.fromiter((r.rev for r in recs), np.int64, n)
    k = np.fromiter((r.k_in_rev for r in recs), np.int64, n)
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
    collisions = len(model.databus.collisions)
    fits = overruns == 0 and timeouts == 0 and collisions == 0 and drift <= DRIFT_TOL_S
    # The tightest frame: smallest hub slack among those with a next trigger.
    cand = np.where(has_next)[0]
    i = int(cand[np.argmin((nxt - done)[cand])]) if cand.size else 0
    # A delay that grows from rev to rev, or one that the tightest frame inherited, is the
    # slipring's carry-over; otherwise the hub's own busy time is what is closest.
    binding = "slipring_carry_over" if drift > DRIFT_TOL_S or wait[i] > 0 else "hub_busy"
    return Probe(fits, overruns, timeouts, collisions, int(taken.sum()), float(np.nanmax(busy[taken])),
                 hub_slack, cycle_slack, lat_slack, float(np.max(wait[taken])), drift, binding,
                 segments(model, recs[i]) if n else [], model.scenario.duration_s, dict(overrides or {}))


def _last_slip_end(rec) -> float:
    ends = [t.last_end_s for t in rec.relays]
    if rec.hub_packet is not None:
        ends.append(rec.hub_packet.last_end_s)
    return max(ends) if ends else math.nan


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


def segments(model, rec) -> list[Segment]:
    """The timeline of one frame, piece by piece, from its trigger: who holds the cycle up.

    Consecutive pieces tile the frame from the trigger to its last slipring byte; the hub
    is free at the end of the last databus reply.
    """
    t0 = rec.trigger_s
    out: list[Segment] = []

    def add(what, link, a, b):
        if b > a + 1e-15:
            out.append(Segment(what, link, float(a - t0), float(b - t0)))

    pkt = rec.hub_packet
    if pkt is None:
        return out
    add("hub: interrupt, A/D conversions, packet build", "hub", t0, pkt.ready_s)
    add("slipring busy with the previous frame (carry-over)", "slipring", pkt.ready_s, pkt.first_start_s)
    add(f"slipring: hub packet ({pkt.n_bytes} bytes)", "slipring", pkt.first_start_s, pkt.last_end_s)
    t = pkt.last_end_s if model.scenario.timing.request_after == "tx_complete" else None
    for req in rec.requests:
        rep = next((x for x in rec.replies if x.talker == req.peer and x.first_start_s >= req.last_end_s), None)
        if t is not None:
            add("hub: interrupt latency, bus turnaround", "hub", t, req.first_start_s)
        add(f"databus: request to {req.peer} ({req.n_bytes} bytes)", "databus", req.first_start_s, req.last_end_s)
        if rep is None:
            t = req.last_end_s
            continue
        add(f"board {req.peer}: command handling, turnaround", req.peer, req.last_end_s, rep.first_start_s)
        add(f"databus: reply from {req.peer} ({rep.n_bytes} bytes, relayed as they arrive)", "databus",
            rep.first_start_s, rep.last_end_s)
        t = rep.last_end_s
    end = _last_slip_end(rec)
    if t is not None and math.isfinite(end):
        add("slipring: relay of the last reply's tail", "slipring", t, end)
    return out
