"""The exact sampled-data stability limit of the individual-blade loop.

The equivalent models of :mod:`.data_system` replace the data system by a delay. This module
keeps every piece of it instead, and so is the reference those models are checked against:

- the loop's linear part (servo and blade flap, :func:`~latency_model.control.linear.loop.build_loop`
  with the ideal data system), integrated exactly (matrix exponentials) between events;
- the real sample instants of one rev: the hub clock divides the measured rev by the samples per
  rev in integer timer ticks, so a rev has ``N − 1`` equal intervals and a longer last one that
  ends on the next 1/rev edge (:class:`SampleSchedule`, taken from a run's timeline);
- the observer's discrete complementary filter (:func:`latency_model.physics.complementary.filter_matrices`,
  Tustin or ZOH) stepped at each sample with the interval and rotor speed the host measured, fed
  the exact ``Ω²β`` and ``β̈`` at the sample instant (ideal sensors: the reconstruction is exact);
- the law on the filter's estimate, its command held from ``t_k + d_k`` (``d_k``: the sample's
  latency to the estimate plus the law's compute time) until the next command.

The timeline repeats every rev, so the loop is a periodic linear system; its monodromy matrix
(the map of the state just before one rev's first sample to the same instant a rev later) has a
spectral radius below 1 exactly when the loop is stable. :func:`sampled_data_gain_limit` finds
where it crosses 1.

Left out, all small on the paper's rig: the channels' A/D skew (samples at the trigger, the
skew is a few microseconds), the 12-bit quantisation (nonlinear), and the tip-path-plane law
(its fixed-frame law on rotating-frame estimates would need the blades' azimuths in the map).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from latency_model.control.linear.actuator import ActuatorSpec
from latency_model.control.linear.data_system import DataSystem
from latency_model.control.linear.laws import IndividualBladeLaw
from latency_model.control.linear.loop import build_loop
from latency_model.physics.complementary import filter_matrices


@dataclass(frozen=True, kw_only=True)
class SampleSchedule:
    """One rev of the loop's timeline (it repeats every rev).

    Parameters
    ----------
    sample_s : tuple of float
        The rev's sample instants from its first one, ``t_0 = 0 < t_1 < … < t_{N−1}`` [s].
    period_s : float
        The rev: the next rev's first sample is at ``period_s`` [s], above ``t_{N−1}``.
    command_delay_s : tuple of float
        For each sample, its trigger to the law's command [s] (latency to the estimate plus the
        law's compute time); each below the interval to the next sample.
    filter_dt_s : tuple of float
        The interval the observer's filter steps at each sample (the host's measured one) [s].
    filter_omega_rad_s : float
        The rotor speed the observer measures [rad/s] (its filter matrices and ``β̂ = y1/Ω²``).
    """

    sample_s: tuple
    period_s: float
    command_delay_s: tuple
    filter_dt_s: tuple
    filter_omega_rad_s: float

    def __post_init__(self):
        t = np.asarray(self.sample_s, dtype=float)
        n = t.size
        if n < 1 or t[0] != 0.0 or np.any(np.diff(t) <= 0) or not self.period_s > t[-1]:
            raise ValueError("sample_s must start at 0 and increase, and period_s must end after the last sample")
        if len(self.command_delay_s) != n or len(self.filter_dt_s) != n:
            raise ValueError(f"command_delay_s and filter_dt_s need one value per sample ({n})")
        gaps = np.diff(np.append(t, self.period_s))
        d = np.asarray(self.command_delay_s, dtype=float)
        if np.any(d < 0) or np.any(d >= gaps):
            raise ValueError("each command must come after its sample and before the next sample (a "
                             "latency over one interval is not modelled)")
        for name in ("sample_s", "command_delay_s", "filter_dt_s"):
            object.__setattr__(self, name, tuple(float(x) for x in getattr(self, name)))

    @property
    def intervals_s(self) -> np.ndarray:
        """``t_{k+1} − t_k`` for each sample, the last one to the next rev's first [s]."""
        return np.diff(np.append(np.asarray(self.sample_s), self.period_s))


def schedule_from_timeline(t_sample_s, t_estimate_s, filter_dt_s, omega_meas_rad_s, *, samples_per_rev: int,
                           compute_s: float) -> SampleSchedule:
    """One rev of a run's timeline as a :class:`SampleSchedule`.

    Parameters
    ----------
    t_sample_s, t_estimate_s : array_like of float
        Consecutive samples' instants and their estimates' availability [s], starting on a rev's
        first sample, at least ``samples_per_rev + 1`` of them (the next rev's first closes the rev).
    filter_dt_s : array_like of float
        The interval the observer's filter stepped at each of them [s].
    omega_meas_rad_s : array_like of float
        The rotor speed the observer used at each [rad/s] (its mean over the rev is taken).
    samples_per_rev : int
        Samples in one rev [-].
    compute_s : float
        The law's compute time after the estimate [s].

    Returns
    -------
    SampleSchedule
    """
    n = int(samples_per_rev)
    t = np.asarray(t_sample_s, dtype=float)[: n + 1]
    te = np.asarray(t_estimate_s, dtype=float)[:n]
    if t.size < n + 1:
        raise ValueError(f"a rev needs {n + 1} consecutive samples, got {t.size}")
    return SampleSchedule(sample_s=tuple(t[:n] - t[0]), period_s=float(t[n] - t[0]),
                          command_delay_s=tuple(te - t[:n] + compute_s),
                          filter_dt_s=tuple(np.asarray(filter_dt_s, dtype=float)[:n]),
                          filter_omega_rad_s=float(np.mean(np.asarray(omega_meas_rad_s, dtype=float)[:n])))


@dataclass(frozen=True, kw_only=True)
class SampledLimit:
    """The exact sampled-data stability limit.

    Attributes
    ----------
    g_max : float
        The largest stable loop gain [-] (inf when no gain up to ``g_search_max`` destabilises it).
    spectral_radius_at_half : float
        The monodromy matrix's spectral radius at ``g_max / 2`` [-] (per rev).
    """

    g_max: float
    spectral_radius_at_half: float


class SampledLoop:
    """The individual-blade loop with its real sampling, filter and hold (module docstring).

    Parameters
    ----------
    plant : LinearPlant
        :func:`~latency_model.control.linear.plant.blade_flap_plant`.
    law : IndividualBladeLaw
    actuator : ActuatorSpec or None
        None: ideal.
    schedule : SampleSchedule
    k1_per_rev, k2_per_rev : float
        The observer's gains ``K1 = k1 Ω``, ``K2 = k2 Ω`` [-].
    discretization : {"tustin", "zoh"}
    """

    def __init__(self, *, plant, law, actuator: ActuatorSpec | None, schedule: SampleSchedule,
                 k1_per_rev: float, k2_per_rev: float, discretization: str):
        from scipy.linalg import expm

        if not isinstance(law, IndividualBladeLaw) or plant.frame != "rotating":
            raise ValueError("the sampled-data loop is the individual-blade one (blade_flap_plant, IndividualBladeLaw)")
        lp = build_loop(plant=plant, law=law, data=DataSystem.ideal(), actuator=actuator)
        A, B = lp.A, lp.B
        n = A.shape[0]
        na = lp.n_actuator_states
        self.n = n
        om = plant.omega_rad_s
        # The filter's inputs at a sample: Ω²β and β̈ (the β̇ row of the loop's dynamics; the
        # servo leaves no direct path from the command to β̈).
        Cu = np.zeros((2, n))
        Cu[0, na] = om * om
        Cu[1] = A[na + 1]
        if abs(B[na + 1, 0]) > 0:
            raise ValueError("β̈ depends on the command directly (ideal servo): give the loop a servo")
        self._Cu = Cu
        omf = schedule.filter_omega_rad_s
        # The law on the estimate: [β̂, β̂̇/Ω] = [y1, y2] / Ω² (at the filter's Ω).
        self._Ky = np.asarray(law.matrix, dtype=float)[0] / (omf * omf)
        N = n + 5  # x, filter state y (2), its last inputs (2), the held command
        self.N = N
        aug = np.zeros((n + 1, n + 1))
        aug[:n, :n] = A
        aug[:n, n:] = B

        def flow(dt):
            """x, uc over dt with uc held."""
            e = expm(aug * dt)
            F = np.eye(N)
            F[:n, :n] = e[:n, :n]
            F[:n, N - 1] = e[:n, n]
            return F

        tustin = discretization == "tustin"
        self._maps = []
        for k, (gap, d, dtf) in enumerate(zip(schedule.intervals_s, schedule.command_delay_s, schedule.filter_dt_s)):
            (P, G) = (np.asarray(m) for m in filter_matrices(k1_per_rev * omf, k2_per_rev * omf, omf, dtf,
                                                             discretization))
            S = np.eye(N)
            iy, iu = slice(n, n + 2), slice(n + 2, n + 4)
            S[iy, iy] = P
            S[iy, iu] = G
            if tustin:
                S[iy, :n] = G @ Cu
            S[iu, iu] = 0.0
            S[iu, :n] = Cu
            self._maps.append((flow(d) @ S, flow(gap - d)))
        self.schedule = schedule

    def monodromy(self, gain: float) -> np.ndarray:
        """The map of the state just before a rev's first sample to the same instant a rev later.

        Parameters
        ----------
        gain : float
            Loop gain g [-]: the command is ``−g K [β̂, β̂̇/Ω]``.

        Returns
        -------
        numpy.ndarray
            (n + 5) × (n + 5): the loop's states, the filter's two, its last two inputs, the
            held command.
        """
        n, N = self.n, self.N
        L = np.eye(N)
        L[N - 1, :] = 0.0
        L[N - 1, n:n + 2] = -float(gain) * self._Ky
        M = np.eye(N)
        for before, after in self._maps:
            M = after @ L @ before @ M
        return M

    def spectral_radius(self, gain: float) -> float:
        """Largest modulus of the monodromy matrix's eigenvalues at ``gain`` [-] (below 1: stable)."""
        return float(np.max(np.abs(np.linalg.eigvals(self.monodromy(gain)))))


def sampled_data_gain_limit(loop: SampledLoop, *, g_guess: float = 1.0, rtol: float = 1e-7,
                            g_search_max: float = 1e4) -> SampledLimit:
    """The largest loop gain for which the sampled-data loop is stable.

    Parameters
    ----------
    loop : SampledLoop
    g_guess : float
        Where to start looking [-] (e.g. an equivalent model's g_max).
    rtol : float
        Relative width of the final bracket [-].
    g_search_max : float
        Give up (inf) beyond this gain [-].

    Returns
    -------
    SampledLimit
    """
    if loop.spectral_radius(0.0) >= 1.0:
        raise ValueError("the loop is unstable at zero gain")
    lo, hi = 0.0, float(g_guess)
    while loop.spectral_radius(hi) < 1.0:
        lo, hi = hi, 2.0 * hi
        if hi > g_search_max:
            return SampledLimit(g_max=math.inf, spectral_radius_at_half=math.nan)
    # The loop must be stable all the way up to the limit, not only at a bracket's ends.
    for g in np.linspace(0.0, lo, 9)[1:-1]:
        if loop.spectral_radius(g) >= 1.0:
            raise ValueError(f"the loop is unstable at g = {g:g}, below a stable gain: no single limit")
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if loop.spectral_radius(mid) < 1.0 else (lo, mid)
    g = 0.5 * (lo + hi)
    return SampledLimit(g_max=g, spectral_radius_at_half=loop.spectral_radius(0.5 * g))
