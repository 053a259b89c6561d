"""The typed result of the delay analysis, and the one model it recommends.

A control designer asks one question: *which number goes into my simulation?* The answer
(:class:`Recommendation`) is

* the **pure delay** ``K e^{−τs}`` when its CIFER cost is at most 50 ("nearly
  indistinguishable", Tischler & Remple), with τ ± σ and K from the **time-domain least-squares
  fit** of the held estimate (:data:`RECOMMENDED_METHOD`, :data:`METHOD_REASON`);
* otherwise the **LOES** ``K e^{−τs}/(Ts + 1)``, if it fits better;
* **no model** when the fitted pure delay is outside physical sense (:func:`physical_sense`).

and it comes in two forms, because they differ by the hold (T/2, a third of the delay on
the paper's rig) and nobody should count it twice:

* ``continuous``: for a continuous-time simulation that sees the *held* estimate between
  updates; the hold is included;
* ``discrete``: for a discrete control law that runs once per new estimate; the hold is
  excluded, leaving the estimate's age at the update plus the observer's and sensors'
  phase.

Why the time-domain fit: it minimises the error of the held signal at every instant, as a
consumer of the estimate sees it, so each frequency counts with the truth's own power
(``f² S_xx``). The frequency-domain phase slope (CIFER practice) weighs its log-spaced points
by the coherence weight ``W_γ``, which saturates as γ² → 1: a point at γ² = 0.97 counts as
much as one at 0.9999, though its phase variance is three hundred times larger. With 12-bit,
skewed sensors the points above the input's top frequency (the truth 20 to 35 dB down, the
sensors' error through the reconstruction comparatively large, phase delays off by ±500 µs)
then weigh as much as the chirp's band, and they lever the slope through the origin by ω²:
over twelve configurations it differed from an independent least-squares fit of the same
held estimate by −13 % to +1.3 %, the time-domain fit by less than 0.1 %
(``scripts/delay_real_sensors.py``). Against the same configurations with ideal sensors the
time-domain τ moves by 83 µs RMS (mean +8 µs), the frequency-domain τ by 135 µs RMS (mean
−90 µs).

Its 1σ is the time-domain fit's statistical 1σ and the grid-phase spread, without the
spread between the record's halves: the halves of a sweep are different frequencies, so that
spread says how the delay varies along the band (up to 10 % of τ with 12-bit sensors), not how
far this record's τ is from the next.

**What the 1σ describes: the 12-bit steps.** With ideal sensors the paper rig's τ is
4568.1, 4566.2 and 4565.9 µs on 8, 16 and 30 s records (a chirp is fitted to its record, so
each covers the same 0.2-10 Hz). With the default 12-bit sensors the A/D steps, through the
ill-conditioned reconstruction (the blade stations' columns of the sensor matrix nearly
parallel) and the observer, are a band-limited error in the estimate: about 2.6e-4 rad RMS
against a flap of 7e-3 rad, the same RMS and autocorrelation all along the sweep, and inside
the signal's own band (its autocorrelation changes sign within a third of a rev: the
observer's passband, where the blade's flap is). Repeating a run with sub-LSB offsets on the
channels (the same signals, other steps) moves τ by 1.2-1.8 % (1σ) on the paper rig, 3.5 %
at 32/rev and 250 rpm, 11 % (184 µs) on a 1-blade rig at 128/rev where τ is 1.7 ms; the mean
over the offsets is the ideal-sensor τ within its standard error. That
error is *in the held estimate*: an independent least-squares fit of the same estimate finds
the same τ to a few µs, so it is not the fit's. And no weighting removes it: a least-squares
fit weighted by the residual's spectrum scatters 5-34 % less on five configurations and 28 %
more on one, and moves τ off the held estimate's least-squares delay by 0.7-3 % (1σ). So τ is
this record's delay, and the 1σ says how far the next record's may be.

The statistical 1σ is therefore computed from the residual's autocovariance
(:func:`~latency_model.delay.fit.score_variance`): δτ's error is a fixed weight (the truth's
rate, largest at the sweep's ends) times the residual, whose autocovariance is pooled over the
whole record. The batch means it replaced (16 blocks) were dominated by the few blocks at the
sweep's ends: on one configuration they ranged 43-112 µs over sub-LSB offsets, and on 30 s
records they gave 36 µs against a measured scatter of 55-68 µs. Over five configurations with
8 offsets each the measured scatter is 0.78-1.21 times this 1σ (RMS 1.04); it is still low on
long records of the paper rig (1.2) and one 1-blade rig at 128/rev (1.4, 10 offsets), where the
steps' error is coherent across the record in a way a single residual does not show
(``scripts/delay_real_sensors.py --offsets N``; docs/delay-accuracy.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from latency_model import drawing
from latency_model.delay.export import EquivalentModel
from latency_model.delay.fit import FrequencyResponse
from latency_model.delay.models import COST_ADEQUATE, ModelFit

#: The fit whose τ ± σ the pure-delay recommendation carries (module docstring).
RECOMMENDED_METHOD = "time_domain"
METHOD_REASON = ("tau from the time-domain least-squares fit of the held estimate (each frequency weighted by "
                 "the truth's own power, as the held signal's error is); the frequency-domain phase slope weighs "
                 "every coherent point alike and scatters with real sensors; the 1 sigma is the sensors' A/D steps "
                 "through the reconstruction, which lie in the signal's own band: no weighting removes them, and "
                 "another record's tau may differ by that much")
#: A pure delay is of physical sense when its gain is within a factor of two of 1 (6 dB)
#: [-]: the estimate measures the flap itself; K = 0.5 or 2 is a broken estimate, not a delay.
K_PHYSICAL = (0.5, 2.0)


def physical_sense(*, K: float, tau_s: float, latency_min_s: float, hold_s: float) -> str | None:
    """Why a fitted pure delay is outside physical sense, or None when it is not.

    Parameters
    ----------
    K : float
        The fitted gain [-]; must lie in :data:`K_PHYSICAL`.
    tau_s : float
        The fitted delay, hold included [s]; an estimate cannot be older than its newest
        data, so τ is at least the shortest measured latency (trigger to availability).
    latency_min_s : float
        The shortest measured latency over the fit window [s].
    hold_s : float
        The hold's share of τ [s]; the discrete form ``τ − hold`` must not be negative.

    Returns
    -------
    str or None
        The reason, one line, or None.

    Examples
    --------
    >>> physical_sense(K=24.85, tau_s=1e-3, latency_min_s=3e-3, hold_s=1.5e-3)
    'K = 24.85 is not within 0.5-2 of 1, tau = 1000.0 us is below the shortest measured latency (3000.0 us)'
    >>> physical_sense(K=1.0, tau_s=4.6e-3, latency_min_s=3e-3, hold_s=1.5e-3) is None
    True
    """
    why = []
    if not K_PHYSICAL[0] <= K <= K_PHYSICAL[1]:
        why.append(f"K = {K:.4g} is not within {K_PHYSICAL[0]:g}-{K_PHYSICAL[1]:g} of 1")
    if not tau_s >= latency_min_s:
        why.append(f"tau = {tau_s * 1e6:.1f} us is below the shortest measured latency ({latency_min_s * 1e6:.1f} us)")
    elif not tau_s - hold_s >= 0.0:
        why.append(f"tau less the hold is negative ({(tau_s - hold_s) * 1e6:.1f} us)")
    return ", ".join(why) or None


@dataclass(frozen=True, kw_only=True)
class Recommendation:
    """The equivalent model to use.

    Attributes
    ----------
    kind : str
        ``"pure_delay"`` or ``"loes"``.
    tau_s, sigma_s : float
        Delay and its 1σ, hold included [s].
    K : float
        Gain [-].
    T_s : float or None
        LOES lag [s].
    band_hz : list of float
        Where the model was fitted and holds (γ² ≥ 0.6) [Hz].
    reason : str
        One line: why this model.
    method : str
        The fit the pure delay's τ ± σ come from (:data:`RECOMMENDED_METHOD`; the LOES is
        fitted to the frequency response, ``"frequency_domain"``).
    hold_s : float
        The hold's share of ``tau_s`` [s].
    breakdown_s : dict
        Where ``tau_s`` comes from [s].
    """

    kind: str
    tau_s: float
    sigma_s: float
    K: float
    T_s: float | None
    band_hz: list
    reason: str
    hold_s: float
    breakdown_s: dict = field(default_factory=dict)
    method: str = RECOMMENDED_METHOD

    @property
    def discrete_tau_s(self) -> float:
        """The delay for a discrete law updated at each new estimate: hold excluded [s]."""
        return self.tau_s - self.hold_s

    def equivalent_models(self, rev_hz: float | None = None) -> dict:
        """Both forms as :class:`~latency_model.delay.export.EquivalentModel`, for export.

        A LOES whose τ is shorter than the hold has no hold-free form with the same T; its
        discrete form is then the pure delay ``τ + T`` less the hold, and its reason says so.

        Parameters
        ----------
        rev_hz : float or None
            Rotor 1/rev [Hz], for the models' 2/rev Padé checks; None when unknown.

        Returns
        -------
        dict of str to EquivalentModel
            ``"continuous"`` (hold included) and ``"discrete"`` (hold excluded).
        """

        common = {"sigma_s": self.sigma_s, "K": self.K, "band_hz": tuple(self.band_hz), "rev_hz": rev_hz}
        cont = EquivalentModel(kind=self.kind, tau_s=self.tau_s, T_s=self.T_s, reason=self.reason,
                               simulation="continuous", **common)
        d_tau = self.discrete_tau_s
        if d_tau >= 0:
            disc = EquivalentModel(kind=self.kind, tau_s=d_tau, T_s=self.T_s, simulation="discrete",
                                   reason=f"{self.reason}; hold ({self.hold_s * 1e6:.1f} us) removed", **common)
        else:
            disc = EquivalentModel(kind="pure_delay", tau_s=max(self.tau_s + (self.T_s or 0.0) - self.hold_s, 0.0),
                                   simulation="discrete", reason=f"the LOES tau is shorter than the hold: pure "
                                   f"delay tau + T less the hold ({self.hold_s * 1e6:.1f} us)", **common)
        return {"continuous": cont, "discrete": disc}

    @classmethod
    def from_row(cls, row: dict) -> "Recommendation | None":
        """The recommendation of a delay-table row (:func:`latency_model.results.delay_row`),
        or None when the row has none (no physics, or no fit)."""
        tau = row.get("recommended_tau_s")
        if tau is None or not math.isfinite(float(tau)):
            return None
        T = row.get("recommended_T_s")
        T = float(T) if T is not None and math.isfinite(float(T)) else None
        band = (float(row.get("recommended_band_lo_hz") or 0.0), float(row.get("recommended_band_hi_hz") or 0.0))
        return cls(kind=str(row.get("recommended_model")), tau_s=float(tau),
                   sigma_s=float(row.get("recommended_sigma_s") or 0.0), K=float(row.get("recommended_K") or 1.0),
                   T_s=T, band_hz=list(band), reason=str(row.get("recommended_reason") or ""),
                   hold_s=float(tau) - float(row["recommended_discrete_tau_s"]),
                   method=RECOMMENDED_METHOD if row.get("recommended_model") != "loes" else "frequency_domain")

    def as_dict(self) -> dict:
        """The pinned ``recommended`` summary entry (plus both simulation forms)."""
        out = {"kind": self.kind, "tau_s": self.tau_s, "sigma_s": self.sigma_s, "band_hz": list(self.band_hz),
               "reason": self.reason, "K": self.K, "method": self.method}
        if self.kind == "loes":
            out["T_s"] = self.T_s
        out["for_simulation"] = {
            "continuous": {"tau_s": self.tau_s, "sigma_s": self.sigma_s, "hold": "included",
                           "use": "a continuous-time simulation that sees the held estimate"},
            "discrete": {"tau_s": self.discrete_tau_s, "sigma_s": self.sigma_s, "hold": "excluded",
                         "use": "a discrete control law updated at each new estimate"}}
        out["breakdown_s"] = dict(self.breakdown_s)
        return out


def recommend(*, tau_s: float, sigma_s: float, K: float, pure: ModelFit, loes: ModelFit, band_hz, hold_s: float,
              decomposition: dict, rev_hz: float) -> Recommendation:
    """Choose the equivalent model by the CIFER cost (see the module docstring).

    Parameters
    ----------
    tau_s, sigma_s : float
        The :data:`RECOMMENDED_METHOD` fit's delay and its 1σ (statistical and grid phase,
        module docstring) [s], hold included: the pure delay's τ ± σ.
    K : float
        That fit's gain [-].
    pure, loes : ModelFit
        The CIFER-cost fits of the pure delay and of the LOES.
    band_hz : (float, float)
        The fit band [Hz].
    hold_s : float
        The hold's share of the delay [s] (``discrete`` form = ``tau_s − hold_s``).
    decomposition : dict
        Must hold ``adc_sample_age_s``, ``transport_s``, ``compute_s``, ``hold_s``,
        ``observer_s``, ``sensor_s`` and ``residual_s`` [s]; copied to ``breakdown_s``.
    rev_hz : float
        Rotor 1/rev [Hz] (not used by the choice itself).

    Returns
    -------
    Recommendation
        The pure delay when its J ≤ :data:`~latency_model.delay.models.COST_ADEQUATE`
        (50), else the LOES when its J is lower, else the pure delay with a reason that
        says neither fits well.
    """
    b = decomposition
    breakdown = {k: b[k] for k in ("adc_sample_age_s", "transport_s", "compute_s", "hold_s", "observer_s",
                                   "sensor_s")}
    breakdown["residual_s"] = b["residual_s"]
    band = [float(band_hz[0]), float(band_hz[1])]
    # What this record's sensors did to τ: the decomposition's sensor term (the measured delay of the
    # estimate at its sample instants less the observer's, run on the truth): with 12-bit steps it
    # differs from record to record by about the 1σ; the other terms do not.
    sensors = (f"; this record's sensor term is {b['sensor_s'] * 1e6:+.1f} us of it (tau less it: "
               f"{(tau_s - b['sensor_s']) * 1e6:.1f} us, the timeline, hold and observer)")
    if pure.cost <= COST_ADEQUATE:
        reason = (f"pure delay: its CIFER cost J = {pure.cost:.3g} <= {COST_ADEQUATE:g} (nearly indistinguishable "
                  f"from the data over {band[0]:.2g}-{band[1]:.3g} Hz); the LOES's J = {loes.cost:.3g}; "
                  f"{METHOD_REASON}{sensors}")
        return Recommendation(kind="pure_delay", tau_s=tau_s, sigma_s=sigma_s, K=K, T_s=None, band_hz=band,
                              reason=reason, hold_s=hold_s, breakdown_s=breakdown)
    if loes.cost < pure.cost:
        reason = (f"LOES: the pure delay's CIFER cost J = {pure.cost:.3g} > {COST_ADEQUATE:g}; the LOES's "
                  f"J = {loes.cost:.3g}" + ("" if loes.identifiable else f" ({loes.note})"))
        sigma = loes.cr.get("tau_s", sigma_s)
        return Recommendation(kind="loes", tau_s=loes.tau_s, sigma_s=float(sigma), K=loes.K, T_s=loes.T_s, band_hz=band,
                              reason=reason, hold_s=hold_s, breakdown_s=breakdown, method="frequency_domain")
    reason = (f"pure delay, though poor: its CIFER cost J = {pure.cost:.3g} > {COST_ADEQUATE:g} and the LOES "
              f"does no better (J = {loes.cost:.3g}); the estimate is not well described by either; {METHOD_REASON}"
              f"{sensors}")
    return Recommendation(kind="pure_delay", tau_s=tau_s, sigma_s=sigma_s, K=K, T_s=None, band_hz=band,
                          reason=reason, hold_s=hold_s, breakdown_s=breakdown)


@dataclass(frozen=True, kw_only=True)
class DelayReport:
    """Everything the delay analysis found, with named fields (no arrays in dicts).

    Attributes
    ----------
    equivalent_delay_s : dict
        ``time_domain``, ``frequency_domain``, ``xcorr`` [s], ``sigma`` (the
        frequency-domain fit's total 1σ), ``sigma_time_domain``, ``sigma_xcorr`` [s],
        ``methods_spread`` [-].
    sigma_components_s : dict
        Per method: ``statistical``, ``grid_phase``, ``record_length``, ``total`` [s].
    fits : dict of DelayFit
    pure_delay, loes : ModelFit
        The CIFER-cost fits.
    relative_rms_error : dict
        Time-domain check of each model against the estimate [-].
    decomposition_s : dict
        Timeline, hold, observer and sensor terms, their sum and the residual against the
        fitted delay, per method under ``by_method`` [s].
    recommended : Recommendation
    latency_after_transient_s : dict
    sample_period_s, grid_step_s : float
        [s].
    window_s : tuple
        The fitted record [s].
    phase_loss_deg : dict
        Phase of the recommended delay at 1/rev, 2/rev and the crossovers [deg].
    pade : dict
        Padé approximants of the recommended delay.
    rev_hz : float
        1/rev [Hz].
    crossover_hz : tuple of float
        [Hz].
    fr : FrequencyResponse
        Estimate / truth.
    band_mask : ndarray of bool
        The fit band's points of ``fr``.
    plant : PlantResponses, dict or None
        Plant responses (:class:`latency_model.delay.plant.PlantResponses`), or
        ``{"error": ...}`` when the run could not identify them.
    """

    equivalent_delay_s: dict
    sigma_components_s: dict
    fits: dict
    pure_delay: ModelFit
    loes: ModelFit
    relative_rms_error: dict
    decomposition_s: dict
    recommended: Recommendation
    latency_after_transient_s: dict
    sample_period_s: float
    window_s: tuple
    grid_step_s: float
    phase_loss_deg: dict
    pade: dict
    rev_hz: float
    crossover_hz: tuple
    fr: FrequencyResponse = field(repr=False)
    band_mask: np.ndarray = field(repr=False)
    plant: object | None = field(default=None, repr=False)

    def plot(self, title: str = ""):
        """The Bode plot of estimate/true with the recommended delay and the LOES (a matplotlib Figure,
        drawn by :func:`latency_model.plots.bode.report_figure`).

        Parameters
        ----------
        title : str
            The figure's title.
        """
        return drawing.draw("delay_report", self, title=title)

    def with_plant(self, plant) -> "DelayReport":
        return replace(self, plant=plant)

    def summary(self) -> dict:
        """The summary's delay entries (plain JSON types)."""
        fd = self.fits["frequency_domain"]
        out = {
            "recommended": self.recommended.as_dict(),
            "equivalent_delay_s": dict(self.equivalent_delay_s),
            "delay_sigma_components_s": {k: dict(v) for k, v in self.sigma_components_s.items()},
            "delay_fit": {"band_hz": list(fd.extra["band_hz"]), "cost_pure_delay": self.pure_delay.cost,
                          "cost_loes": self.loes.cost, "relative_rms_error": dict(self.relative_rms_error),
                          "gain": fd.gain, "window_s": list(self.window_s), "grid_step_s": self.grid_step_s,
                          "grid": "uniform, step T/(4 + 0.618...): incommensurate with the sample period",
                          "frequency_domain_passes": fd.extra.get("passes"), "rev_hz": self.rev_hz},
            "pure_delay_model": self.pure_delay.as_dict(),
            "loes": self.loes.as_dict(),
            "decomposition_s": self.decomposition_s,
            "latency_after_transient_s": dict(self.latency_after_transient_s),
            "sample_period_s": self.sample_period_s,
            "phase_loss_deg": dict(self.phase_loss_deg),
            "pade": self.pade,
        }
        if self.plant is not None:
            out["plant_responses"] = dict(self.plant) if isinstance(self.plant, dict) else self.plant.summary()
        return out
