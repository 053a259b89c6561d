"""The limits of a scenario, found on the discrete-event model: ``latency-model budget``.

Every limit is a search over discrete-event :mod:`probes <.probe>`: the closed form of
:mod:`.analytic` only brackets it (the bracket is widened until the probes confirm it,
so a closed form that is off costs probes, not answers). Each limit is then confirmed by
a run at the limit and one just beyond it (:class:`Confirmation`), and reported with the
constraint that binds there, the link and the part of the cycle, and the slack left.

What is searched, at a constant rotor speed (:func:`~.analytic.budget_rpm`) with the
clock locked:

* ``min_baud``: the lowest common baud of both links with an ideal clock
  (``uart.brg_mode = "exact"``; per-link baud overrides dropped), to a relative
  :data:`REL_TOL`;
* ``min_achievable_baud``: the lowest rate the scenario's baud generator (``[uart]``
  ``fcy_hz`` and ``brg_mode``) makes at or above ``min_baud``; "just beyond" is the next
  rate it makes below;
* ``standard_bauds``: each of :data:`~latency_model.wire.STANDARD_BAUDS` through the
  generator, probed;
* ``max_samples_per_rev``, ``max_rpm`` (to :data:`REL_TOL`; the slow side is the clock's
  lock limit ``clock.min_rpm``), and ``max_blades`` (1 to 8, with the scenario's bus layout:
  every board of blade 1 repeated on each blade, or the boards as they are: ``blade_boards``).
"""

from __future__ import annotations

import copy
import math
import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field

from latency_model import limits as analytic
from latency_model.bisection import bisect_geometric
from latency_model.clock import sample_grid
from latency_model.progress import silence, step
from latency_model.results.timing import cycle_basis
from latency_model.runner import Model
from latency_model.scenario import ScenarioError, from_dict
from latency_model.studies.budget.probe import PROBE_REVS, Probe, judge, run_probe
from latency_model.wire import STANDARD_BAUDS, achievable_at_or_above, achievable_below, baud_setting

#: Relative precision of the continuous limits (baud, rpm).
REL_TOL = 1e-7
#: "Just beyond" a continuous limit, relative: the confirmation run's distance from it.
BEYOND_REL = 1e-4
#: The longest a confirmation run just beyond a limit goes on to see a slow carry-over
#: turn into an overrun [rev].
MAX_CONFIRM_REVS = 400
#: Half-width of the first bracket around the closed form's limit, relative. The closed
#: form and the discrete-event model agree to well within it on the locked cycle (the
#: tests hold them to 1e-6), so the first pair of probes brackets the limit and the
#: bisection starts 2e-6 wide, not 2e-3 (about 9 probes fewer per continuous limit); a
#: bracket that does not hold is widened 4x at a time, as far as the search range.
FIRST_BRACKET_REL = 1e-6
#: What ``blade_boards`` may be.
BLADE_RULES = ("fixed", "replicate")


@dataclass
class Confirmation:
    """One limit, confirmed: a run at it, one just beyond, and what binds there."""

    name: str
    value: float | int | None
    beyond: float | int | None
    at: Probe | None
    past: Probe | None
    binding: dict = field(default_factory=dict)
    extra: dict = field(default_factory=dict)

    @property
    def confirmed(self) -> bool:
        """The run at the limit fits and the one just beyond does not (or there is no beyond)."""
        at_ok = self.at is not None and self.at.fits
        past_ok = self.past is None or not self.past.fits
        return at_ok and past_ok

    def as_dict(self) -> dict:
        return {"value": self.value, "beyond": self.beyond, "confirmed": self.confirmed,
                "binding": self.binding,
                "slack_s": self.at.hub_slack_s if self.at is not None else None,
                "at": self.at.as_dict() if self.at is not None else None,
                "just_beyond": self.past.as_dict() if self.past is not None else None, **self.extra}


class Budget:
    """Limit searches on one scenario.

    Parameters
    ----------
    base : dict
        The scenario mapping (as read from TOML, ``--set`` applied).
    blade_boards : {"fixed", "replicate"}
        How more blades are instrumented for ``max_blades`` (see the module docstring).
    """

    def __init__(self, base: dict, blade_boards: str = "fixed"):
        if blade_boards not in BLADE_RULES:
            raise ScenarioError([f"--blade-boards = {blade_boards!r}: allowed {list(BLADE_RULES)}"])
        self.base = copy.deepcopy(base)
        self.scenario = from_dict(self.base)
        self.blade_boards = blade_boards
        self.rpm = analytic.budget_rpm(self.scenario)
        # Baud searches vary a common baud: per-link baud overrides go.
        self.base_common = copy.deepcopy(self.base)
        for name in ("databus", "slipring"):
            link = self.base_common.get("links", {}).get(name)
            if isinstance(link, dict):
                link.pop("baud", None)
        self.uart = self.scenario.uart
        self._basis = None
        self._cache: dict = {}
        self.probes = 0

    # -- probes ----------------------------------------------------------------------
    def basis(self) -> analytic.CycleBasis:
        if self._basis is None:
            self._basis = cycle_basis(Model(from_dict(self.base, {"flap.enabled": False})))
        return self._basis

    def probe(self, overrides: dict, *, common: bool = False, revs: int = PROBE_REVS) -> Probe:
        ov = {"rotor.rpm": self.rpm, **overrides}
        key = (common, revs, tuple(sorted((k, repr(v)) for k, v in ov.items())))
        if key not in self._cache:
            self.probes += 1
            step("probe " + ", ".join(f"{k} = {v:g}" if isinstance(v, float) else f"{k} = {v}"
                                      for k, v in overrides.items() if k != "boards") or "probe")
            self._cache[key] = run_probe(self.base_common if common else self.base, ov, revs=revs)
        return self._cache[key]

    def _exact(self, baud: float) -> Probe:
        return self.probe({"uart.baud": float(baud), "uart.brg_mode": "exact"}, common=True)

    def _actual(self, actual_baud: float) -> Probe:
        """A probe at a rate the generator makes (requesting it gives it back exactly)."""
        return self.probe({"uart.baud": float(actual_baud)}, common=True)

    def _beyond(self, overrides: dict, common: bool, first: Probe) -> Probe:
        """The run just beyond a limit: long enough for a slow carry-over to overrun."""
        p = first
        if p.fits or p.overruns or p.drift_per_rev_s <= 0 or not math.isfinite(p.drift_per_rev_s):
            return p
        revs = PROBE_REVS + math.ceil(max(p.hub_slack_s, 0.0) / p.drift_per_rev_s) + 2
        return self.probe(overrides, common=common, revs=min(revs, MAX_CONFIRM_REVS))

    # -- limits ----------------------------------------------------------------------
    def min_baud(self, rel_tol: float = REL_TOL) -> Confirmation:
        """Lowest common baud, ideal clock, to ``rel_tol`` [-] (a confirmed limit with what binds)."""
        guess = analytic.min_baud(self.basis())
        lo, hi = analytic.BAUD_RANGE
        if not math.isfinite(guess):
            return Confirmation("min_baud", None, None, None, None,
                                {"constraint": "latency", "text": "the firmware latencies alone exceed the "
                                 f"sample interval even at {hi:g} baud (closed form)"})
        # Not probed at the top of the range: there the boards' fixed command handling
        # outlasts a reply timeout counted in byte times, and replies time out.
        a, b = _bracket(lambda x: self._exact(x).fits, guess, lo, hi, increasing=True)
        if not self._exact(a).fits:
            return Confirmation("min_baud", None, None, self._exact(a), None,
                                {"constraint": "none_found", "text": f"no baud near the closed form's "
                                 f"{guess:.6g} fits on the discrete-event model"})
        ok, bad = bisect_geometric(lambda x: self._exact(x).fits, a, b, rel_tol=rel_tol)
        past_b = ok * (1 - BEYOND_REL)
        past = self._beyond({"uart.baud": past_b, "uart.brg_mode": "exact", "rotor.rpm": self.rpm}, True,
                            self._exact(past_b))
        at = self._exact(ok)
        return Confirmation("min_baud", ok, past_b, at, past, binding_of(at, past),
                            {"closed_form": guess if math.isfinite(guess) else None,
                             "closed_form_rel_diff": (ok / guess - 1) if math.isfinite(guess) else None})

    def min_achievable_baud(self, min_baud: float | None = None) -> Confirmation:
        """Lowest rate the generator makes at or above the minimum baud."""
        if min_baud is None:
            min_baud = self.min_baud().value
        mode = self.uart.brg_mode
        if min_baud is None:
            return Confirmation("min_achievable_baud", None, None, None, None, {"constraint": "latency"})
        if mode == "exact":
            at = self._exact(min_baud)
            return Confirmation("min_achievable_baud", min_baud, None, at, None, binding_of(at, None),
                                {"brg": None, "brgh": None, "note": "uart.brg_mode = 'exact': an ideal clock"})
        try:
            s = achievable_at_or_above(min_baud, self.uart.fcy_hz, mode)
        except ValueError as err:
            return Confirmation("min_achievable_baud", None, None, None, None,
                                {"constraint": "baud_generator", "text": str(err)})
        # Monotone in the baud, but a probe is the judge: step up while it does not fit.
        at = self._actual(s.actual_baud)
        while not at.fits:
            s = achievable_at_or_above(s.actual_baud * (1 + 1e-12), self.uart.fcy_hz, mode)
            at = self._actual(s.actual_baud)
        below = achievable_below(s.actual_baud, self.uart.fcy_hz, mode)
        past = None
        if below is not None:
            ov = {"uart.baud": float(below.actual_baud)}
            past = self._beyond(ov, True, self._actual(below.actual_baud))
        return Confirmation("min_achievable_baud", s.actual_baud, below.actual_baud if below else None, at, past,
                            binding_of(at, past), {"brg": s.brg, "brgh": s.brgh,
                                                   "requested_for_it": s.actual_baud})

    def standard_bauds(self) -> list[dict]:
        """Each standard rate through the generator, and whether it fits (one probe each)."""
        out = []
        for b in STANDARD_BAUDS:
            try:
                s = baud_setting(b, self.uart.fcy_hz, self.uart.brg_mode)
            except ValueError:
                continue
            p = self.probe({"uart.baud": float(b)}, common=True)
            out.append({"requested": b, "actual": s.actual_baud, "brg": s.brg, "brgh": s.brgh,
                        "error": s.error, "fits": p.fits, "hub_slack_s": p.hub_slack_s,
                        "overruns": p.overruns})
        return out

    def max_samples_per_rev(self) -> Confirmation:
        basis = self.basis()
        guess = analytic.max_samples_per_rev(basis)

        def fits(n):
            return self.probe({"clock.samples_per_rev": int(n)}).fits

        n = max(guess, 1)
        if fits(n):
            while n < analytic.MAX_SAMPLES_PER_REV and fits(n + 1):
                n += 1
        else:
            while n > 1 and not fits(n):
                n -= 1
            if not fits(n):
                return Confirmation("max_samples_per_rev", 0, 1, None, self.probe({"clock.samples_per_rev": 1}),
                                    {"constraint": "hub_busy", "text": "not even 1 sample per rev fits"})
        at = self.probe({"clock.samples_per_rev": n})
        past = None
        if n < analytic.MAX_SAMPLES_PER_REV:
            ov = {"clock.samples_per_rev": n + 1}
            past = self._beyond(ov, False, self.probe(ov))
        return Confirmation("max_samples_per_rev", n, n + 1 if past else None, at, past, binding_of(at, past),
                            {"closed_form": guess})

    def max_rpm(self) -> Confirmation:
        basis = self.basis()
        lock = self.scenario.clock.min_rpm
        guess = analytic.max_rpm(basis, lock)
        lo, hi = lock * (1 + 1e-9), analytic.MAX_RPM

        def fits(r):
            return self.probe({"rotor.rpm": float(r)}).fits

        if not fits(lo):
            return Confirmation("max_rpm", None, None, None, self.probe({"rotor.rpm": lo}),
                                {"constraint": "hub_busy", "text": "the cycle does not fit even at the slowest "
                                 f"speed the clock locks to ({lock:.4g} rpm)"}, {"min_rpm": lock})
        if fits(hi):
            at = self.probe({"rotor.rpm": hi})
            return Confirmation("max_rpm", hi, None, at, None,
                                {"constraint": "schema", "text": f"fits up to the schema's {hi:g} rpm"},
                                {"min_rpm": lock})
        a, b = _bracket(fits, guess if guess else hi, lo, hi, increasing=False)
        ok, _ = bisect_geometric(fits, a, b, rel_tol=REL_TOL)
        past_r = ok * (1 + BEYOND_REL)
        at = self.probe({"rotor.rpm": ok})
        past = self._beyond({"rotor.rpm": past_r}, False, self.probe({"rotor.rpm": past_r}))
        return Confirmation("max_rpm", ok, past_r, at, past, binding_of(at, past),
                            {"closed_form": guess, "min_rpm": lock})

    def blades_overrides(self, n: int) -> dict:
        """Overrides for an ``n``-bladed rotor with the scenario's bus layout."""
        ov: dict = {"rotor.blades": n}
        boards = self.scenario.boards
        if self.blade_boards == "replicate":
            pattern = [b for b in boards if b.blade == 1]
            new = []
            for blade in range(1, n + 1):
                for b in pattern:
                    d = b.model_dump()
                    d["blade"] = blade
                    if blade > 1:
                        d["name"] = f"{b.name}_{blade}"
                    new.append(d)
            ov["boards"] = new
        else:
            ov["boards"] = [{**b.model_dump(), "blade": min(b.blade, n)} for b in boards]
        ov["observer.blade"] = 1
        return ov

    def blades_table(self, max_n: int = 8, rule: str | None = None) -> list[tuple[int, Probe]]:
        """A probe for each number of blades, 1 to ``max_n`` (``rule``: default ``blade_boards``)."""
        keep = self.blade_boards
        self.blade_boards = rule or keep
        try:
            return [(n, self.probe(self.blades_overrides(n))) for n in range(1, max_n + 1)]
        finally:
            self.blade_boards = keep

    def max_blades(self) -> Confirmation:
        rows = self.blades_table()
        fit = [n for n, p in rows if p.fits]
        if not fit:
            return Confirmation("max_blades", 0, 1, None, rows[0][1],
                                {"constraint": "hub_busy", "text": "not even one blade fits"},
                                {"blade_boards": self.blade_boards})
        n = max(fit)
        at = rows[n - 1][1]
        past = rows[n][1] if n < len(rows) else None
        extra = {"blade_boards": self.blade_boards,
                 "by_blades": {rule: [{"blades": k, "fits": p.fits, "hub_slack_s": p.hub_slack_s,
                                       "cycle_slack_s": p.cycle_slack_s, "overruns": p.overruns}
                                      for k, p in self.blades_table(rule=rule)] for rule in BLADE_RULES}}
        binding = binding_of(at, past) if past else {"constraint": "schema",
                                                     "text": f"fits up to the schema's {n} blades"}
        return Confirmation("max_blades", n, n + 1 if past else None, at, past, binding, extra)

    def free_run(self) -> dict:
        """The clock free-running (rotor stopped): does the cycle fit its rate?"""

        c = self.scenario.clock
        dur = 24.0 / c.fallback_hz
        model = Model(from_dict(self.base, {"flap.enabled": False, "rotor.rpm": 0.0, "rotor.rpm_profile": None,
                                            "duration_s": dur}))
        model.run()

        p = judge(model, {"rotor.rpm": 0.0})
        return {"fallback_hz": c.fallback_hz, "fits": p.fits, "overruns": p.overruns,
                "hub_slack_s": p.hub_slack_s}


def binding_of(at: Probe | None, past: Probe | None) -> dict:
    """What binds at a limit: the constraint (from the run just beyond, else the one at it),
    the link and the part of the cycle, from the tightest frame's timeline at the limit."""
    if at is None:
        return {}
    judge_p = past if past is not None and not past.fits else at
    constraint = judge_p.binding
    segs = at.segments
    if constraint == "clock":
        return {"constraint": "clock", "link": None, "part": "the rev has fewer timer ticks than samples",
                "text": "the clock cannot divide the rev period into that many samples"}
    last_db = next((s for s in reversed(segs) if s.link == "databus"), None)
    tail = next((s for s in reversed(segs) if s.link == "slipring"), None)
    if constraint == "hub_busy":
        part = last_db.what if last_db else "hub packet"
        text = (f"hub busy: the hub is free {at.hub_busy_max_s * 1e6:.1f} us after the trigger, at the end of the "
                f"{part.split(' (')[0].removeprefix('databus: ')} on the databus; "
                f"{at.hub_slack_s * 1e6:.2f} us before the next trigger")
        return {"constraint": "hub_busy", "link": "databus" if last_db else "slipring", "part": part, "text": text}
    part = tail.what if tail else "relay"
    text = (f"slipring carry-over: the frame's last relayed byte leaves the slipring "
            f"{(tail.end_s if tail else 0) * 1e6:.1f} us after the trigger; beyond the limit it is still "
            f"going when the next hub packet is ready, and the delay carries from frame to frame"
            + (f" (+{past.drift_per_rev_s * 1e6:.3f} us per rev)" if past is not None and
               math.isfinite(past.drift_per_rev_s) and past.drift_per_rev_s > 0 else "")
            + f"; hub slack {at.hub_slack_s * 1e6:.2f} us at the limit")
    return {"constraint": "slipring_carry_over", "link": "slipring", "part": part, "text": text}


def _bracket(fits, guess: float, lo: float, hi: float, *, increasing: bool) -> tuple[float, float]:
    """A (feasible, infeasible) pair around ``guess``, from :data:`FIRST_BRACKET_REL`
    either side, widened until probes confirm it."""
    step = FIRST_BRACKET_REL
    while True:
        up = min(guess * (1 + step), hi)
        down = max(guess * (1 - step), lo)
        f_up, f_down = fits(up), fits(down)
        if increasing and f_up and not f_down:
            return up, down
        if not increasing and f_down and not f_up:
            return down, up
        if (up >= hi and down <= lo) or step > 10:
            return (hi, lo) if increasing else (lo, hi)
        step *= 4



@dataclass
class BudgetReport:
    """Everything ``latency-model budget`` answers (see :meth:`as_json`)."""

    scenario: str
    rpm: float
    limits: dict
    standard_bauds: list | None
    clock: dict
    free_run: dict | None
    closed_form: dict
    probes: int

    def as_json(self) -> dict:
        """One object: ``min_baud``, ``min_achievable_baud``, ``max_samples_per_rev``, ``max_rpm``,
        ``max_blades`` (numbers, None when not asked for or none), ``binding`` and ``slack_s`` (by limit),
        and the details (``limits`` per limit, ``standard_bauds``, ``clock``, ``free_run``,
        ``closed_form``)."""
        names = ("min_baud", "min_achievable_baud", "max_samples_per_rev", "max_rpm", "max_blades")
        out: dict = {"scenario": self.scenario, "rpm": self.rpm}
        for n in names:
            c = self.limits.get(n)
            out[n] = c.value if c is not None else None
        out["binding"] = {n: self.limits[n].binding for n in names if n in self.limits}
        out["slack_s"] = {n: (self.limits[n].at.hub_slack_s if self.limits[n].at is not None else None)
                          for n in names if n in self.limits}
        a = self.limits.get("min_achievable_baud")
        if a is not None:
            out["min_achievable_brg"] = {"brg": a.extra.get("brg"), "brgh": a.extra.get("brgh")}
        out["min_rpm"] = self.clock.get("min_rpm")
        out["limits"] = {n: c.as_dict() for n, c in self.limits.items()}
        out["standard_bauds"] = self.standard_bauds
        out["clock"] = self.clock
        out["free_run"] = self.free_run
        out["closed_form"] = self.closed_form
        out["probes"] = self.probes
        return out


def clock_report(scn, rpms=None) -> dict:
    """The clock's own limits: timer, saturation, free-running rate, lock limit, and the
    sample-period quantisation at each rpm of ``rpms`` (default a spread around the
    scenario's speed)."""
    c = scn.clock
    rpm0 = analytic.budget_rpm(scn)
    if rpms is None:
        rpms = sorted({round(c.min_rpm * 1.0001, 4), 150.0, 200.0, 250.0, rpm0, 350.0, 400.0, 500.0})
    rows = []
    for rpm in rpms:
        if rpm <= c.min_rpm:
            continue
        ticks, sub, interval, last = sample_grid(rpm, c.samples_per_rev, c.timer_hz)
        nominal = 60.0 / rpm / c.samples_per_rev
        rows.append({"rpm": rpm, "period_ticks": ticks, "sub_ticks": sub, "nominal_s": nominal,
                     "interval_s": interval, "last_interval_s": last,
                     "interval_error": interval / nominal - 1.0 if sub else None})
    return {"fcy_hz": c.fcy_hz, "timer_prescale": c.timer_prescale, "timer_bits": c.timer_bits,
            "timer_hz": c.timer_hz, "tick_s": 1.0 / c.timer_hz, "saturation_ticks": c.saturation_ticks,
            "saturation_s": c.saturation_ticks / c.timer_hz, "free_run_hz": c.fallback_hz,
            "min_rpm": c.min_rpm, "timer_limit_rpm": c.timer_limit_rpm, "samples_per_rev": c.samples_per_rev,
            "quantisation": rows}


#: What ``budget`` can compute, in order.
LIMITS = ("min_baud", "min_achievable_baud", "max_samples_per_rev", "max_rpm", "max_blades")


#: The limits searched beside the baud limits, in a second process (:func:`budget`): their
#: probes vary the samples per rev, the rotor speed and the blades, the baud limits' and the
#: standard rates' vary the baud, so no probe of one group is one of the other's.
SECOND_GROUP = ("max_samples_per_rev", "max_rpm", "max_blades")


def budget(base: dict, which=LIMITS, *, blade_boards: str = "fixed", standard: bool = True,
           parallel: bool | None = None) -> BudgetReport:
    """Find the scenario's limits on the discrete-event model.

    Parameters
    ----------
    base : dict
        Scenario mapping.
    which : iterable of str
        Subset of :data:`LIMITS` (``min_achievable_baud`` implies ``min_baud``).
    blade_boards : {"replicate", "fixed"}
    standard : bool
        Also probe the standard UART rates (with the baud limits).
    parallel : bool, optional
        Search :data:`SECOND_GROUP` (and the free-running check) in a second process while
        this one searches the baud limits and the standard rates. Default: when there are
        both, two or more CPUs, and this process may start one (not a daemon). The report
        is the same either way: a probe is a whole run that owns its generator, each group's
        searches are the same sequence of probes, and ``probes`` counts the distinct ones.
    """
    b = Budget(base, blade_boards)
    which = [w for w in LIMITS if w in set(which)]
    first = [w for w in which if w not in SECOND_GROUP]
    second = [w for w in which if w in SECOND_GROUP]
    if parallel is None:
        parallel = bool(first and second) and (os.cpu_count() or 1) > 1 and not multiprocessing.current_process().daemon
    pending = None
    if parallel and second:
        pool = ProcessPoolExecutor(max_workers=1)
        try:
            pending = pool.submit(_second_group, base, blade_boards, second)
        finally:
            pool.shutdown(wait=False)
    try:
        lim: dict = {}
        if "min_baud" in which or "min_achievable_baud" in which:
            lim["min_baud"] = b.min_baud()
            if "min_achievable_baud" in which:
                lim["min_achievable_baud"] = b.min_achievable_baud(lim["min_baud"].value)
        if pending is None:
            later, keys = _search(b, second), set()
        else:
            # The standard rates come after the second group's limits, as in one process:
            # an error of theirs is raised after any of the second group's.
            std_or_error = _attempt(lambda: b.standard_bauds() if standard and "min_baud" in lim else None)
            later, keys = pending.result()
        lim.update(later.pop("limits"))
        if pending is None:
            std = b.standard_bauds() if standard and "min_baud" in lim else None
        else:
            std = _outcome(std_or_error)
        fr = _outcome(later["free_run"]) if "max_rpm" in which else None
    except BaseException:
        if pending is not None:
            pending.cancel()
        raise
    cf_model = Model(from_dict(base, {"flap.enabled": False}))
    cf = analytic.limits(cycle_basis(cf_model), cf_model.scenario)
    probes = len(set(b._cache) | keys)
    return BudgetReport(b.scenario.name, b.rpm, lim, std, clock_report(b.scenario), fr, cf, probes)


def _attempt(fn):
    """``("ok", fn())``, or ``("error", the exception)``: raised later, in a run's order (:func:`_outcome`)."""
    try:
        return ("ok", fn())
    except Exception as err:  # re-raised by _outcome
        return ("error", err)


def _outcome(attempt):
    kind, value = attempt
    if kind == "error":
        raise value
    return value


def _search(b: Budget, which: list[str]) -> dict:
    """The :data:`SECOND_GROUP` limits of ``which`` on ``b``, in :data:`LIMITS` order, and the
    free-running check (an attempt: its error is raised after the standard rates')."""
    lim = {name: getattr(b, name)() for name in which}
    return {"limits": lim, "free_run": _attempt(b.free_run) if "max_rpm" in which else None}


def _second_group(base: dict, blade_boards: str, which: list[str]) -> tuple[dict, set]:
    """:func:`_search` in a process of its own (:func:`budget`): the results and the keys of the
    probes it ran. Its steps are not shown (the first process's are)."""
    silence()
    b = Budget(base, blade_boards)
    out = _search(b, which)
    return out, set(b._cache)


def format_report(rep: BudgetReport) -> str:
    """The budget as text for the terminal."""
    j = rep.as_json()
    lines = [f"budget          {rep.scenario} at {rep.rpm:g} rpm (locked, constant speed; "
             f"{rep.probes} discrete-event probes)"]

    def lim(name, label, fmt):
        c = rep.limits.get(name)
        if c is None:
            return
        v = "none" if c.value is None else fmt(c.value)
        conf = "confirmed" if c.confirmed else "NOT confirmed"
        slack = "" if c.at is None else f", hub slack {c.at.hub_slack_s * 1e6:.2f} us"
        lines.append(f"{label:<16}{v}   ({conf}: at the limit {_verdict(c.at)}, just beyond "
                     f"{_verdict(c.past)}{slack})")
        if c.binding.get("text"):
            lines.append(f"{'':16}binding: {c.binding['text']}")

    lim("min_baud", "min baud", lambda v: f"{v:.1f} baud (ideal clock)")
    a = rep.limits.get("min_achievable_baud")
    lim("min_achievable_baud", "min achievable",
        lambda v: f"{v:.1f} baud" + (f" (UxBRG = {a.extra['brg']}, BRGH = {a.extra['brgh']})"
                                     if a.extra.get("brg") is not None else ""))
    if rep.standard_bauds:
        fit = [f"{s['requested']}" for s in rep.standard_bauds if s["fits"]]
        no = [f"{s['requested']}" for s in rep.standard_bauds if not s["fits"]]
        lines.append(f"{'standard rates':<16}fit: {', '.join(fit) or 'none'}")
        lines.append(f"{'':16}too slow: {', '.join(no) or 'none'}")
    lim("max_samples_per_rev", "max samples/rev", lambda v: f"{v}")
    lim("max_rpm", "max rpm", lambda v: f"{v:.3f} rpm")
    lim("max_blades", "max blades", lambda v: f"{v} ({rep.limits['max_blades'].extra.get('blade_boards')} boards)")
    c = rep.clock
    lines.append(f"{'clock':<16}{c['timer_bits']}-bit timer at {c['timer_hz']:g} Hz (Fcy/{c['timer_prescale']}): "
                 f"saturates after {c['saturation_s'] * 1e3:.1f} ms; free-runs at {c['free_run_hz']:.2f} Hz; "
                 f"locks above {c['min_rpm']:.2f} rpm")
    if rep.free_run is not None:
        lines.append(f"{'':16}free-running cycle {'fits' if rep.free_run['fits'] else 'OVERRUNS'} "
                     f"(hub slack {rep.free_run['hub_slack_s'] * 1e3:.3f} ms)")
    if "max_rpm" in rep.limits:
        mr = j["max_rpm"]
        lines.append(f"{'rpm range':<16}{c['min_rpm']:.2f} (clock lock) to "
                     f"{'n/a' if mr is None else f'{mr:.3f}'} (data system)")
    q = [r for r in c["quantisation"] if r["sub_ticks"]]
    if q:
        lines.append(f"{'sample period':<16}" + "; ".join(
            f"{r['rpm']:g} rpm: {r['interval_s'] * 1e6:.2f} us ({r['interval_error'] * 100:+.3f} %), last "
            f"{r['last_interval_s'] * 1e6:.1f} us" for r in q))
    return "\n".join(lines)


def _verdict(p: Probe | None) -> str:
    if p is None:
        return "n/a"
    if p.fits:
        return "fits"
    if p.overruns:
        return f"{p.overruns} overruns"
    if p.drift_per_rev_s > 0:
        return f"carry-over grows {p.drift_per_rev_s * 1e6:.3f} us/rev"
    return "does not fit"
