"""Budget limits from the closed form: the steady state of :mod:`latency_model.steady_state` over baud, N and rpm.

Pure arithmetic on a built (not run) :class:`~latency_model.runner.Model`'s cycle
parameters. ``latency-model run`` prints these limits; ``latency-model budget`` finds the
same limits on the discrete-event model, bracketing its searches with these (tests hold
them to agree).

Conventions (the same in ``budget``):

* the rotor turns at a constant speed: ``rotor.rpm``, or the highest speed of an
  ``rpm_profile`` (the worst case);
* a *common* baud is varied: both links get it (per-link baud overrides are dropped);
  the minimum baud is continuous (an ideal clock), the minimum *achievable* baud is the
  lowest rate the ``[uart]`` generator makes at or above it;
* the clock is locked, with the scenario's timer: the sample intervals are those of
  :func:`~latency_model.clock.sample_grid`.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

from latency_model.bisection import bisect_geometric, bisect_integer
from latency_model.clock import sample_grid
from latency_model.closed_form import CycleParams, cycle_times
from latency_model.steady_state import SteadyState, locked_regime
from latency_model.wire import achievable_at_or_above

#: Search range of the common baud [bit/s] (the schema allows up to 20 Mbaud).
BAUD_RANGE = (100.0, 20e6)
#: Largest samples per rev the schema allows.
MAX_SAMPLES_PER_REV = 4096
#: Fastest rotor speed the schema allows [rpm].
MAX_RPM = 3000.0
#: Relative precision of the continuous limits.
REL_TOL = 1e-9


def budget_rpm(scn) -> float:
    """The constant rotor speed the budget is for: the highest of the schedule (the worst case).

    Parameters
    ----------
    scn : Scenario
        The scenario; its ``rotor.breakpoints()`` give the speed schedule.

    Returns
    -------
    float
        Rotor speed [rpm].
    """
    return max(r for _, r in scn.rotor.breakpoints())


@dataclass(frozen=True)
class CycleBasis:
    """What the steady state depends on besides the baud, the samples per rev and the rpm.

    Attributes
    ----------
    params : CycleParams
        The scenario's cycle at its own baud.
    bits_databus, bits_slipring : int
        Bits per character of each link.
    timer_hz : float
        Rev-period timer rate [Hz].
    rpm : float
        Constant rotor speed the limits are for [rpm] (:func:`budget_rpm`).
    samples_per_rev : int
        Samples per rev of the scenario's clock [-].
    """

    params: CycleParams
    bits_databus: int
    bits_slipring: int
    timer_hz: float
    rpm: float
    samples_per_rev: int

    @classmethod
    def for_scenario(cls, scn, params: CycleParams, *, bits_databus: int, bits_slipring: int) -> "CycleBasis":
        """The basis of a scenario's cycle at its budget speed (:func:`budget_rpm`).

        Parameters
        ----------
        scn : Scenario
            The validated scenario (its clock and rotor speed).
        params : CycleParams
            The cycle's closed-form parameters (``Model.cycle_params()``).
        bits_databus, bits_slipring : int
            Bits per byte on each link [bit].

        Returns
        -------
        CycleBasis
        """
        return cls(params, bits_databus, bits_slipring, scn.clock.timer_hz, budget_rpm(scn), scn.clock.samples_per_rev)

    def ideal(self) -> "CycleBasis":
        """The same with every processing latency zeroed (``timing.ideal``)."""
        p = dataclasses.replace(self.params, isr_latency_s=0.0, packet_build_s=0.0, command_handling_s=0.0,
                                turnaround_s=0.0, relay_latency_s=0.0, rx_latency_s=0.0, compute_s=0.0)
        return dataclasses.replace(self, params=p)

    def at(self, baud: float | None = None) -> CycleParams:
        """Cycle parameters with both links at the actual rate ``baud`` (None: as is)."""
        if baud is None:
            return self.params
        return dataclasses.replace(self.params, databus_byte_s=self.bits_databus / baud,
                                   slipring_byte_s=self.bits_slipring / baud)

    def state(self, *, baud: float | None = None, samples_per_rev: int | None = None,
              rpm: float | None = None) -> SteadyState | None:
        """The periodic regime of the locked cycle, with any of baud, samples per rev and rpm changed.

        Parameters
        ----------
        baud : float or None
            Actual rate of both links [baud]; None keeps the scenario's byte times.
        samples_per_rev : int or None
            Samples per rev [-]; None keeps :attr:`samples_per_rev`.
        rpm : float or None
            Constant rotor speed [rpm]; None keeps :attr:`rpm`.

        Returns
        -------
        SteadyState or None
            None when the rpm is not positive or the clock cannot lock (fewer timer
            ticks per rev than samples).
        """
        n = self.samples_per_rev if samples_per_rev is None else samples_per_rev
        rpm = self.rpm if rpm is None else rpm
        if not rpm > 0:
            return None
        _, sub, interval, last = sample_grid(rpm, n, self.timer_hz)
        if sub == 0:
            return None
        p = self.at(baud)
        ct = cycle_times(p)
        ready = p.isr_latency_s + p.hub_adc_busy_s + p.packet_build_s
        return locked_regime(ct.cycle_s, ct.hub_done_s, ready, interval_s=interval, last_interval_s=last,
                             samples_per_rev=n)

    def fits(self, **kw) -> bool:
        s = self.state(**kw)
        return s is not None and s.fits


#: Limits kept per process, by what they depend on (a sweep's points share them: every
#: point of one samples-per-rev and speed has the same minimum baud, whatever its baud).
CACHE_SIZE = 4096


def min_baud(basis: CycleBasis) -> float:
    """Lowest common baud (ideal clock) at which the cycle fits for ever.

    It does not depend on the scenario's own baud (every probe sets both links'), so it is
    computed once per rest of the basis and kept (:data:`CACHE_SIZE`).

    Parameters
    ----------
    basis : CycleBasis
        The scenario's cycle, clock and speed.

    Returns
    -------
    float
        Minimum baud [baud], to relative precision :data:`REL_TOL`, within
        :data:`BAUD_RANGE` (its lower end when that already fits); ``inf`` when even the
        upper end does not fit.
    """
    return _min_baud(dataclasses.replace(basis, params=dataclasses.replace(basis.params, databus_byte_s=0.0,
                                                                           slipring_byte_s=0.0)))


@functools.lru_cache(maxsize=CACHE_SIZE)
def _min_baud(basis: CycleBasis) -> float:
    lo, hi = BAUD_RANGE
    if not basis.fits(baud=hi):
        return math.inf
    if basis.fits(baud=lo):
        return lo
    return bisect_geometric(lambda b: basis.fits(baud=b), hi, lo, rel_tol=REL_TOL)[0]


def max_samples_per_rev(basis: CycleBasis, baud: float | None = None) -> int:
    """Most samples per rev that fit for ever.

    Parameters
    ----------
    basis : CycleBasis
        The scenario's cycle, clock and speed.
    baud : float or None
        Actual rate of both links [baud]; None: the scenario's own byte times.

    Returns
    -------
    int
        Samples per rev [-], 1 to :data:`MAX_SAMPLES_PER_REV`; 0 when not even one fits.

    Notes
    -----
    It does not depend on the basis's own samples per rev: computed once per rest of the
    basis and ``baud``, and kept (:data:`CACHE_SIZE`).
    """
    return _max_samples_per_rev(dataclasses.replace(basis, samples_per_rev=1), baud)


@functools.lru_cache(maxsize=CACHE_SIZE)
def _max_samples_per_rev(basis: CycleBasis, baud: float | None) -> int:
    return bisect_integer(lambda n: basis.fits(baud=baud, samples_per_rev=n), 1, MAX_SAMPLES_PER_REV)


def max_rpm(basis: CycleBasis, min_rpm: float) -> float | None:
    """Fastest constant rotor speed at which the cycle fits for ever.

    Parameters
    ----------
    basis : CycleBasis
        The scenario's cycle, clock and samples per rev.
    min_rpm : float
        Slowest speed the clock locks to [rpm] (``clock.min_rpm``); the search starts
        just above it.

    Returns
    -------
    float or None
        Rotor speed [rpm], to relative precision :data:`REL_TOL`; :data:`MAX_RPM` when
        that fits; None when nothing above ``min_rpm`` fits.

    Notes
    -----
    It does not depend on the basis's own speed: computed once per rest of the basis and
    ``min_rpm``, and kept (:data:`CACHE_SIZE`).
    """
    return _max_rpm(dataclasses.replace(basis, rpm=1.0), min_rpm)


@functools.lru_cache(maxsize=CACHE_SIZE)
def _max_rpm(basis: CycleBasis, min_rpm: float) -> float | None:
    lo = min_rpm * (1 + 1e-9)
    if not basis.fits(rpm=lo):
        return None
    if basis.fits(rpm=MAX_RPM):
        return MAX_RPM
    return bisect_geometric(lambda r: basis.fits(rpm=r), lo, MAX_RPM, rel_tol=REL_TOL)[0]


def limits(basis: CycleBasis, scn) -> dict:
    """The ``limits`` block of a run's summary (plain JSON types).

    Keys: ``rpm`` (the speed they are for), ``min_baud_bps`` (continuous),
    ``min_baud_ideal_bps`` (the same with ideal firmware), ``min_achievable_baud``
    {``baud``, ``brg``, ``brgh``}, ``max_samples_per_rev``, ``max_rpm``, ``min_rpm``
    (the slowest the clock locks to), ``steady`` (the periodic regime at the scenario's
    own settings: ``fits``, ``binding``, ``hub_slack_s``, ``cycle_slack_s``,
    ``carry_over_s``, ``growth_per_rev_s``).

    Parameters
    ----------
    basis : CycleBasis
        The scenario's cycle (:meth:`CycleBasis.for_scenario`).
    scn : Scenario
        The scenario (its baud generator and the clock's slowest locked speed).

    Returns
    -------
    dict
        The limits, plain JSON types ([bit/s], [rpm], [-]; None where there is none).
    """
    mb = min_baud(basis)
    ach = None
    if math.isfinite(mb):
        try:
            a = achievable_at_or_above(mb, scn.uart.fcy_hz, scn.uart.brg_mode)
            ach = {"baud": a.actual_baud, "brg": a.brg, "brgh": a.brgh}
        except ValueError:
            ach = None
    st = basis.state()
    return {
        "rpm": basis.rpm,
        "min_baud_bps": mb if math.isfinite(mb) else None,
        "min_baud_ideal_bps": _finite(min_baud(basis.ideal())),
        "min_achievable_baud": ach,
        "max_samples_per_rev": max_samples_per_rev(basis),
        "max_rpm": max_rpm(basis, scn.clock.min_rpm),
        "min_rpm": scn.clock.min_rpm,
        "steady": dataclasses.asdict(st) if st is not None else None,
    }


def _finite(x: float) -> float | None:
    return x if math.isfinite(x) else None
