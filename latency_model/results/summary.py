"""The typed summary of a run: what ``summary.json`` holds, as fields with units.

A :class:`RunSummary` has three parts, one per kind of work that makes them: :class:`TimingSummary` (every
run: the timeline's statistics, link use, limits, faults and byte accounting), :class:`PhysicsSummary` (a run
with the flap model: the observer, the estimate against the truth) and :class:`DelaySummary` (the delay
analysis); plus the multiblade estimate and the resolved scenario. Read them as attributes
(``summary.timing.overruns``, ``summary.delay.recommended``).

:meth:`RunSummary.as_dict` is ``summary.json``: the same keys, in the same order, the parts flattened into
one mapping. A summary is also a read-only mapping of that dict, so ``summary["overruns"]`` reads what
``summary.json`` says (code and notebooks written against the file keep working).

Nested entries whose keys depend on the rig (one per link, per board, per status) stay plain JSON mappings;
their units are in their keys (``_s``, ``_bps``, ``_rad``) and in the documentation's outputs reference.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields
from functools import cached_property


class _Part(Mapping):
    """A part of the summary: its fields, and the read-only mapping of :meth:`as_dict`."""

    #: Fields left out of :meth:`as_dict` when they are None (absent from ``summary.json``, not null).
    _OMIT_IF_NONE: tuple = ()

    def as_dict(self) -> dict:
        """The part's ``summary.json`` entries (plain JSON types, in the file's order)."""
        return dict(self._flat)

    @cached_property
    def _flat(self) -> dict:
        out = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if v is None and f.name in self._OMIT_IF_NONE:
                continue
            if isinstance(v, _Part):
                out.update(v._flat)
            else:
                out[f.name] = v
        return out

    def __getitem__(self, key: str):
        return self._flat[key]

    def __iter__(self):
        return iter(self._flat)

    def __len__(self) -> int:
        return len(self._flat)


@dataclass(frozen=True, kw_only=True, eq=False)
class TimingSummary(_Part):
    """The timing of every run, from the frames table and the components' counters.

    Attributes
    ----------
    scenario_name : str
        The scenario's ``name``.
    seed : int
        The run's generator seed [-].
    duration_s : float
        Simulated time [s].
    frame_period_s, frame_period_min_s : float
        Median and smallest interval between triggers [s].
    samples_per_s : float
        Mean trigger rate over whole revs [1/s].
    triggers, frames, frames_complete, frames_dropped, overruns, timeouts : int
        Triggers, frames taken, frames complete at the host (those it then dropped included), frames the
        host dropped uncomputed because it had fallen behind (``host_status`` ``dropped_stale``, complete
        or partial), triggers skipped (the hub still busy), reply timeouts [-].
    bytes_per_frame : dict
        Bytes a frame puts on the slipring and on the databuses [byte].
    slipring_bitrate_bps : float
        Slipring bytes × bits per byte × samples per second [bit/s].
    hub_busy_s, cycle_s, latency_s : dict
        Statistics (mean, max; latency also min and p99) of trigger → hub free, → last byte at the host,
        → estimate available [s].
    hub_slack_s, cycle_slack_s, latency_slack_s, slack_s : float or None
        The smallest slack of each figure before the next trigger [s] (``slack_s`` is the hub slack).
    adc_skew_s : float
        Largest spread of a controller's sequential A/D conversions [s].
    adc_start_after_trigger_s : dict
        Mean age of each controller's first conversion at its trigger [s].
    utilization, baud_actual, critical_path, limits, links, faults, bytes : dict
        Link use [-], the baud settings, the closed form's cycle and limits, per-link counts, fault
        counts, the byte accounting.
    scenario : dict
        The resolved scenario (every default filled in).
    injected_faults : list or None
        The fault plan's windows (runs with ``[[faults]]`` only).
    """

    scenario_name: str
    seed: int
    duration_s: float
    frame_period_s: float
    frame_period_min_s: float
    samples_per_s: float
    triggers: int
    frames: int
    frames_complete: int
    frames_dropped: int
    overruns: int
    timeouts: int
    bytes_per_frame: dict
    slipring_bitrate_bps: float
    hub_busy_s: dict
    hub_slack_s: float | None
    cycle_s: dict
    cycle_slack_s: float | None
    latency_s: dict
    latency_slack_s: float | None
    slack_s: float | None
    adc_skew_s: float
    adc_start_after_trigger_s: dict
    utilization: dict
    baud_actual: dict
    critical_path: dict
    limits: dict
    links: dict
    faults: dict
    bytes: dict
    scenario: dict
    injected_faults: list | None = None

    _OMIT_IF_NONE = ("injected_faults",)


@dataclass(frozen=True, kw_only=True, eq=False)
class PhysicsSummary(_Part):
    """The estimate of a run with the flap model, against the flap model's truth.

    Attributes
    ----------
    observer : dict
        The observer's gains, poles and discretisation (:meth:`KinematicObserver.analysis`).
    estimate_status : dict or None
        Count and time of each estimate status, and the status events (absent with no traces).
    reconstruction, estimate : dict or None
        Correlation of the reconstruction and of the estimate with the truth over the VALID updates
        (``r2`` [-], ``slope`` [-], ``rms_error_rad`` [rad], ...); None when there is none.
    startup : dict or None
        When the host's rotor speed became known, and from when the metrics count [s].
    warnings : list of str or None
        What the reader should know about this run's estimate.
    """

    observer: dict
    estimate_status: dict | None = None
    reconstruction: dict | None = None
    estimate: dict | None = None
    startup: dict | None = None
    warnings: list | None = None

    _OMIT_IF_NONE = ("estimate_status", "startup", "warnings")


@dataclass(frozen=True, kw_only=True, eq=False)
class DelaySummary(_Part):
    """The delay analysis' entries (:meth:`latency_model.delay.report.DelayReport.summary`), or why there is
    none.

    Attributes
    ----------
    recommended : dict or None
        The one model a control designer takes away (kind, ``tau_s`` [s], ``sigma_s`` [s], ``K`` [-], ...).
    equivalent_delay_s : dict or None
        The three fits' delays and their 1σ [s].
    delay_fit : dict
        The fit's band [Hz], costs and window [s]; ``{"error": reason}`` when there is no fit.
    delay_sigma_components_s, pure_delay_model, loes, decomposition_s, latency_after_transient_s,
    phase_loss_deg, pade, plant_responses : dict or None
        The fits' details (absent when there is no fit; ``plant_responses`` when identified).
    sample_period_s : float or None
        The observer's sample period [s].
    """

    recommended: dict | None
    equivalent_delay_s: dict | None
    delay_sigma_components_s: dict | None = None
    delay_fit: dict | None = None
    pure_delay_model: dict | None = None
    loes: dict | None = None
    decomposition_s: dict | None = None
    latency_after_transient_s: dict | None = None
    sample_period_s: float | None = None
    phase_loss_deg: dict | None = None
    pade: dict | None = None
    plant_responses: dict | None = None

    _OMIT_IF_NONE = ("delay_sigma_components_s", "pure_delay_model", "loes", "decomposition_s",
                     "latency_after_transient_s", "sample_period_s", "phase_loss_deg", "pade", "plant_responses")

    @classmethod
    def of_report(cls, entries: dict) -> "DelaySummary":
        """From a delay report's summary entries (:meth:`DelayReport.summary`)."""
        return cls(**entries)

    @classmethod
    def not_fitted(cls, why: str) -> "DelaySummary":
        """No delay model: ``why`` is the reason (``delay_fit.error``)."""
        return cls(recommended=None, equivalent_delay_s=None, delay_fit={"error": why})

    # ``equivalent_delay_s`` and ``recommended`` come first in the file when there is no fit.
    @cached_property
    def _flat(self) -> dict:
        if self.delay_fit is not None and set(self.delay_fit) == {"error"} and self.recommended is None:
            return {"equivalent_delay_s": None, "recommended": None, "delay_fit": dict(self.delay_fit)}
        return _Part._flat.func(self)


@dataclass(frozen=True, kw_only=True, eq=False)
class RunSummary(_Part):
    """The summary of a run (``summary.json``, :meth:`as_dict`).

    Attributes
    ----------
    timing : TimingSummary
        Every run's timing.
    physics : PhysicsSummary or None
        The estimate (runs with the flap model).
    multiblade : dict or None
        The multiblade estimate (two or more instrumented blades).
    delay : DelaySummary or None
        The delay analysis (runs with the flap model).
    """

    timing: TimingSummary
    physics: PhysicsSummary | None = None
    multiblade: dict | None = None
    delay: DelaySummary | None = None

    @cached_property
    def _flat(self) -> dict:
        out = self.timing.as_dict()
        if self.physics is None:
            return out
        # With the physics, the scenario goes last (after the delay entries).
        scenario = out.pop("scenario")
        out.update(self.physics._flat)
        if self.multiblade is not None:
            out["multiblade"] = self.multiblade
        if self.delay is not None:
            out.update(self.delay._flat)
        out["scenario"] = scenario
        return out

    def __repr__(self) -> str:
        t = self.timing
        return (f"RunSummary({t.scenario_name!r}, {t.duration_s:g} s, {t.frames} frames, {t.overruns} overruns, "
                f"physics={self.physics is not None}, delay={self.delay is not None})")
