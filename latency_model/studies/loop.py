"""The ``latency-model loop`` study: the discrete-event stability boundary against each
equivalent model's (the keys of ``loop.json`` are pinned there).

1. **Delay fit, open loop.** The scenario runs with ``control.enabled = false`` (its own
   ``[inputs]``, e.g. the paper's chirp) and the delay work recommends an equivalent model
   (``result.delay.recommended``; its ``continuous`` form, hold included, because the law's
   held command drives a continuous plant).
2. **Linear predictions** (:mod:`latency_model.control.linear`, exact delay): the same blade plant,
   law and servo with each data-system model: ``ideal``, ``pure_delay`` and ``loes`` (the
   fits of the delay report), ``paper_1_64_rev`` and ``recommended``. Every model but ``ideal``
   carries the known delay after the estimate as well
   (:func:`~latency_model.control.linear.data_system.delay_after_estimate_s`: the law's compute time,
   and half a control frame with ``control.update = "frame"``): the fits end where the estimate
   reaches the law, the plant sees the command that much later.
   **The exact sampled-data limit** (individual law, ``update = "estimate"``):
   :func:`~latency_model.control.linear.sampled.sampled_data_gain_limit` on one rev of the open-loop
   run's own timeline (its sample instants, latencies, the observer's measured intervals and
   speed) with the observer's discrete filter and the command's hold, ``details.sampled_data``:
   the reference the models' "safe side" is checked against.
3. **Discrete-event boundary.** Closed-loop runs of ``control.identify_s`` with the test input
   a one-cycle burst (unless the scenario gives one); the blade mode's pole comes from the
   free decay that follows (:func:`latency_model.control.des.identify.free_decay`); its real part σ(g)
   crosses zero at the stability limit, found by bracketing around the recommended model's
   prediction and regula falsi (Illinois) on σ, to ``rtol``. The bracket's first two runs are
   independent, and the upper one runs in a forked child beside the lower one (then, beside the
   sequential runs, the linear work that does not need the limit; and the run at half the limit,
   step 4, beside the rest): the same numbers as one process (``LATENCY_MODEL_SERIAL_WRITE=1``, or
   one CPU, runs everything here).
4. **Damping at half the limit**: the discrete-event loop's and every model's, at the *same*
   gain, half the discrete-event limit (so that the two numbers compare the same loop).
5. **Phase margins** at the design gain ``control.gain``, ideal and with the recommended model.
"""

from __future__ import annotations

import json
import math
import pickle
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from latency_model.control.des.attach import actuator_spec
from latency_model.control.des.identify import free_decay, multiblade_decay, sweep_response
from latency_model.control.linear import (
    DataSystem,
    IndividualBladeLaw,
    PitchDisturbance,
    PittPetersSpec,
    TppLaw,
    blade_flap_plant,
    build_loop,
    closed_loop_poles,
    margins,
    multiblade_flap_plant,
    quadratic_cost,
    stable_gain_limit,
)
from latency_model.control.linear.analysis import limit_mode
from latency_model.control.linear.data_system import LOES_MIN_T_S, delay_after_estimate_s
from latency_model.control.linear.sampled import SampledLoop, sampled_data_gain_limit, schedule_from_timeline
from latency_model.fileio import write_text
from latency_model.physics.accommodation import VALID
from latency_model.physics.complementary import GAIN_PRESETS, settling_time_s
from latency_model.physics.flap import FlapCoefficients
from latency_model.physics.inputs import make_signal
from latency_model.progress import step
from latency_model.results import clean_json
from latency_model.results.files import can_fork, fork_child, join_child
from latency_model.results.run import run
from latency_model.runner import Model
from latency_model.scenario import resolve

#: Amplitudes of the default test burst [deg]. Bisection: small, so that the growing oscillation
#: of a run above the limit stays clear of the servo's 300°/s rate limit for the whole run (with
#: 3° it bound, the loop settled into a limit cycle and σ read ≈ 0 far above the limit). Damping
#: at half the limit: larger, against the feedback of the 12-bit sensors' quantisation (1° left
#: it scattered by ±10 %); the mode is well damped there and no limit binds. Every run reports
#: its limit hits.
BISECT_BURST_DEG = 1.0
DAMPING_BURST_DEG = 3.0
#: The burst starts this long after the law engages [s].
BURST_AFTER_ENGAGE_S = 0.2
#: Free decay is fitted from this long after the burst ends [s].
SETTLE_S = 0.05
#: Shortest fit window [s]; longer ones are cut to ``DECAY_WINDOWS / |σ|``.
MIN_WINDOW_S = 0.3
DECAY_WINDOWS = 2.5
#: Exponentials in the matrix-pencil fit [-]: the blade pair, the servo pair, the trim offset, one spare.
FIT_ORDER = 6
#: The same for the tip-path-plane loop's β1c: regressing and advancing pairs, two servo pairs, offset, spare.
FIT_ORDER_TPP = 10


@dataclass(frozen=True, kw_only=True)
class DesPoint:
    """One discrete-event closed-loop run: gain g [-], identified blade pole [rad/s], damping [-]."""

    gain: float
    pole_rad_s: complex
    damping_ratio: float
    frequency_hz: float
    fit_residual: float
    limit_hits: dict

    def as_dict(self) -> dict:
        return {"gain": self.gain, "pole_rad_s": [self.pole_rad_s.real, self.pole_rad_s.imag],
                "damping_ratio": self.damping_ratio, "frequency_hz": self.frequency_hz,
                "fit_residual": self.fit_residual, "limit_hits": dict(self.limit_hits)}


@dataclass(frozen=True, kw_only=True)
class LoopStudy:
    """What ``loop.json`` holds: the pinned figures and how they were found."""

    stable_gain_limit: dict
    phase_margin_deg: dict
    damping_at_half_limit: dict
    recommended_model_error: float
    recommended: dict
    models: dict
    damping_models_at_half_des_limit: dict
    des_runs: list = field(default_factory=list)
    design_gain: float = 1.0
    #: ``control.law`` and the flap mode whose damping crosses zero at the limit.
    law: str = "individual"
    limit_mode: str = "blade"
    #: Tip-path-plane law: regressing and advancing modes at half the discrete-event limit (see loop_study).
    modes: dict | None = None
    #: With ``inflow=True``: :func:`inflow_figures` (the top-level ``inflow`` key of ``loop.json``).
    inflow: dict | None = None
    #: Jitterbug-style quadratic cost at the design gain, per linear model (:func:`quadratic_costs`).
    quadratic_cost: dict | None = None
    #: The known delay after the estimate added to every model but ``ideal`` [s] (module docstring).
    delay_after_estimate_s: float = 0.0
    #: :func:`sampled_data_limit`'s figures (None: not computed for this law or update).
    sampled_data: dict | None = None
    #: :func:`design_stability`'s figures when the design gain is at or past a stability limit (the
    #: top-level ``design`` key of ``loop.json``); None for a design every limit keeps stable.
    design: dict | None = None
    #: The linear loops, {name: :class:`~latency_model.control.linear.Loop`} (for the figures; not in the JSON).
    loops: dict = field(default_factory=dict, repr=False)

    def as_json(self) -> dict:
        extra = {} if self.inflow is None else {"inflow": self.inflow}
        if self.quadratic_cost is not None:
            extra["quadratic_cost"] = self.quadratic_cost
        if self.design is not None:
            extra["design"] = self.design
        return clean_json({
            **extra,
            "stable_gain_limit": self.stable_gain_limit,
            "phase_margin_deg": self.phase_margin_deg,
            "damping_at_half_limit": self.damping_at_half_limit,
            "recommended_model_error": self.recommended_model_error,
            "details": {
                "recommended_model": {**self.recommended, "g_max": self.models["recommended"]["g_max"]},
                "design_gain": self.design_gain,
                "models": self.models,
                "model_error": {k: (v / self.stable_gain_limit["des"] - 1.0
                                    if v is not None and math.isfinite(v) else None)
                                for k, v in {**self.stable_gain_limit,
                                             "recommended": self.models["recommended"]["g_max"]}.items()
                                if k != "des"},
                "damping_at_half_des_limit": self.damping_models_at_half_des_limit,
                "des_runs": [p.as_dict() for p in self.des_runs],
                "law": self.law,
                "limit_mode": self.limit_mode,
                "modes": self.modes,
                "delay_after_estimate_s": self.delay_after_estimate_s,
                "sampled_data": self.sampled_data,
            }})

    def write(self, out_dir) -> Path:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        return write_text(out / "loop.json", json.dumps(self.as_json(), indent=2) + "\n")

    def text(self) -> str:
        g = {**self.stable_gain_limit, "recommended": self.models["recommended"]["g_max"]}
        lines = [f"law {self.law}; the {self.limit_mode} mode goes unstable at the limit",
                 "largest stable loop gain g_max [-]:"]
        for k in ("des", "recommended", "ideal", "pure_delay", "loes", "paper_1_64_rev", "rotated_delay",
                  "multiblade_fit"):
            if k in ("rotated_delay", "multiblade_fit"):
                if k not in self.models:
                    continue
                g[k] = self.models[k]["g_max"]
            v = g.get(k)
            if k != "des" and v is not None and g["des"]:
                lines.append(f"  {k:<15} {v:9.4g}   ({100 * (v / g['des'] - 1):+.1f} % vs discrete-event)")
            else:
                lines.append(f"  {k:<15} {v if v is None else format(v, '9.4g')}")
        pm = self.phase_margin_deg
        if self.design is not None:
            lines.extend(self._design_lines())
        pm_text = {k: "n/a" if v is None else f"{v:.2f}" for k, v in pm.items()}
        lines.append(f"phase margin at g = {self.design_gain:g}: ideal {pm_text['ideal']}, with data system "
                     f"{pm_text['with_data_system']} [deg]"
                     + (" (a loop unstable at that gain: 180 deg + its phase at crossover)"
                        if self.design is not None else ""))
        d = self.damping_at_half_limit
        lines.append(f"{self.limit_mode}-mode damping at g_max(des)/2: des {d['des']:.4f}, recommended "
                     f"{d['recommended']:.4f}")
        lines.append(f"every model but ideal includes {self.delay_after_estimate_s * 1e6:.4g} us after the estimate "
                     "(law compute, and half a control frame when it runs on its own clock)")
        sd = self.sampled_data or {}
        if sd.get("g_max") is not None:
            lines.append(f"exact sampled-data limit {sd['g_max']:.5g}: recommended {sd['recommended_g_max']:.5g} "
                         f"({100 * sd['recommended_error']:+.2f} %, "
                         f"{'safe side' if sd['recommended_error'] <= 0 else 'NOT on the safe side'})")
        qc = self.quadratic_cost or {}
        if qc.get("models"):
            rms = {k: None if v is None else v["rms_flap_deg"] for k, v in qc["models"].items()}
            lines.append(f"RMS flap to a {qc['disturbance']['rms_deg']:g} deg RMS pitch disturbance "
                         f"({qc['disturbance']['corner_hz']:g} Hz corner) at g = {self.design_gain:g} [deg]: "
                         + ", ".join(f"{k} {'unstable' if v is None else format(v, '.4f')}" for k, v in rms.items())
                         + (f"; no feedback {qc['open_loop']['rms_flap_deg']:.4f}" if qc.get("open_loop") else ""))
        if self.modes:
            for n in ("regressing", "advancing"):
                des = self.modes["des"].get(n, {})
                z = des.get("damping_ratio")
                rec = self.modes["recommended"][n]
                lines.append(f"  {n:<11} des {'n/a' if z is None else format(z, '.4f')} "
                             f"({'-' if z is None else format(des['frequency_hz'], '.2f')} Hz), recommended "
                             f"{rec['damping_ratio']:.4f} ({rec['frequency_hz']:.2f} Hz)")
        return "\n".join(lines)

    def _design_lines(self) -> list[str]:
        d = self.design
        head = "UNSTABLE at the design gain" if d["unstable"] else "stable at the design gain (discrete-event)"
        lines = [f"{head} g = {d['gain']:g}: g / g_max(des) = {d['gain_over_g_max']:.4g}"]
        for k, m in d["models"].items():
            lines.append(f"  {k:<15} g / g_max {m['gain_over_g_max']:9.4g}   "
                         + ("stable" if m["stable"] else
                            f"unstable: gain margin {m['gain_margin_db']:+.1f} dB, "
                            f"{len(m['rhp_poles_rad_s'])} closed-loop poles in the right half plane"
                            + (f" (rightmost {m['rhp_poles_rad_s'][-1][0]:.4g} "
                               f"{m['rhp_poles_rad_s'][-1][1]:+.4g}j rad/s)" if m["rhp_poles_rad_s"] else "")))
        return lines


def _plant(scn, inflow=None):
    """The linear flap model of the scenario's law: one blade (``individual``) or the rotor in
    multiblade coordinates (``tpp``, with Pitt–Peters inflow when ``inflow`` is given)."""

    r = scn.rotor
    omega = 2 * math.pi * r.breakpoints()[0][1] / 60.0
    coeffs = FlapCoefficients(r.hinge_offset_in, r.radius_in, r.lock_number, r.gravity)
    if scn.control.law == "tpp":
        return multiblade_flap_plant(coeffs, omega, inflow=inflow)
    return blade_flap_plant(coeffs, omega)


def _law(scn):
    c = scn.control
    if c.law == "tpp":
        return TppLaw(K=c.tpp_matrix())
    return IndividualBladeLaw(k_beta=c.k_beta, k_beta_dot=c.k_beta_dot)


def multiblade_data_systems(report, multiblade: dict, omega_rad_s: float, azimuth: str = "use", *,
                            after_s: float = 0.0) -> dict:
    """The tip-path-plane loop's models: :func:`data_systems` (per-blade fits, *no* rotation), plus
    the 2×2 multiblade models ``K e^{−τs} R(φ)``.

    **The rotation a held law sees.** The law transforms the blades' held estimates with the
    azimuth ψ(t_u) of its update instant and *holds the fixed-frame command* until the next
    update (the swashplate turns it into blade pitch continuously). Its fixed-frame estimate
    therefore lags by the latency plus the hold, as a blade's does (τ, continuous form), but is
    rotated only by Ω × (τ − hold): the azimuth stops advancing during the hold. The open-loop
    run's ``summary.multiblade.equivalent`` re-transforms at every instant (the azimuth keeps
    turning during the hold), so its coupling is Ω × hold larger (2.8° at 64 samples/rev and
    300 rpm). With ``azimuth = "sample"`` (the compensated transform) there is no rotation
    either way.

    * ``rotated_delay``: the per-blade recommended τ (continuous) with φ = Ω(τ − hold)
      (``"use"``) or 0 (``"sample"``);
    * ``multiblade_fit``: the fitted equivalent as ``summary.multiblade`` gives it
      (``equivalent``, or ``equivalent_compensated`` for ``"sample"``);
    * ``recommended``: that fit with its coupling less Ω × hold (``"use"``), as is (``"sample"``).

    ``after_s`` [s] is added to every delay, as in :func:`data_systems`; it adds no rotation (the
    law has transformed with its update's azimuth before it computes, and the swashplate turns the
    held fixed-frame command into blade pitch continuously).
    """

    rev_hz = omega_rad_s / (2 * math.pi)
    out = data_systems(report, rev_hz, after_s=after_s)
    out.pop("recommended")
    tau = report.recommended.equivalent_models(rev_hz)["continuous"].tau_s
    hold = report.recommended.hold_s
    back = math.degrees(omega_rad_s * hold) if azimuth == "use" else 0.0
    out["rotated_delay"] = DataSystem.pure_delay(
        tau, coupling_deg=(math.degrees(omega_rad_s * tau) - back) if azimuth == "use" else 0.0).delayed(after_s)
    eq = (multiblade or {}).get("equivalent_compensated" if azimuth == "sample" else "equivalent")
    if not eq:
        raise ValueError("the open-loop run has no multiblade equivalent (summary.multiblade): the tip-path-plane "
                         "loop needs every blade instrumented and a run long enough to fit it")
    out["multiblade_fit"] = DataSystem.pure_delay(eq["tau_s"], K=eq["gain"],
                                                  coupling_deg=eq["coupling_deg"]).delayed(after_s)
    out["recommended"] = DataSystem.pure_delay(eq["tau_s"], K=eq["gain"],
                                               coupling_deg=eq["coupling_deg"] - back).delayed(after_s)
    return out


#: The exact sampled-data limit uses the first complete rev of the open-loop run starting after
#: this many observer settling times (its filter's start-up transient over) [-].
SAMPLED_AFTER_SETTLING = 2.0


def sampled_data_limit(scn, delay_result, g_model: float) -> dict:
    """The exact sampled-data stability limit of the scenario's individual-blade loop.

    Parameters
    ----------
    scn : latency_model.scenario.Scenario
        ``control.law = "individual"``, ``control.update = "estimate"``.
    delay_result : latency_model.results.run.RunResult
        The open-loop run: one complete rev of its timeline (``traces``: ``t_sample_s``,
        ``estimate_s``, ``dt_s``, ``omega_meas_rad_s``, every estimate VALID) after
        :data:`SAMPLED_AFTER_SETTLING` observer settling times gives the sample instants (those
        of the triggers the hub took: fewer than ``samples_per_rev`` when it overruns), each
        sample's latency, and the filter's intervals and speed.
    g_model : float
        The recommended model's g_max [-] (where the search starts, and what it is compared with).

    Returns
    -------
    dict
        ``g_max`` [-], ``recommended_g_max`` [-], ``recommended_error`` = their ratio − 1 [-]
        (≤ 0: the model is on the safe side), ``intervals_s`` (the rev's distinct sample
        intervals [s]), ``latency_s`` (mean trigger-to-estimate latency [s]), ``compute_s`` [s],
        ``samples`` (estimates in the rev [-]), ``rev_start_s`` [s] and ``method``.
    """
    c, o = scn.control, scn.observer
    tr = delay_result.trace_table  # NumPy columns (no pandas on this path)
    plant = _plant(scn)
    k1, k2 = GAIN_PRESETS.get(o.gains, (o.k1_per_rev, o.k2_per_rev))
    t0 = SAMPLED_AFTER_SETTLING * settling_time_s(k1, k2, plant.omega_rad_s)
    # One rev of estimates: every estimate of rev R (an overrunning hub skips triggers, so there
    # may be fewer than samples_per_rev), the first one on the 1/rev edge, and rev R + 1's first.
    ft = delay_result.frame_table
    rev_of = dict(zip(np.asarray(ft["frame"]).tolist(), np.asarray(ft["rev"]).tolist()))
    k_of = dict(zip(np.asarray(ft["frame"]).tolist(), np.asarray(ft["k_in_rev"]).tolist()))
    tr = tr[np.asarray(tr["t_sample_s"]) > t0]
    frames = np.asarray(tr["frame"])
    revs = np.array([rev_of[f] for f in frames.tolist()])
    ok = np.asarray(tr["status"]) == VALID
    sel = None
    for R in np.unique(revs)[:-1]:
        idx = np.flatnonzero(revs == R)
        nxt = np.flatnonzero(revs == R + 1)
        if not len(nxt) or k_of[int(frames[idx[0]])] != 0 or k_of[int(frames[nxt[0]])] != 0:
            continue
        rows = np.append(idx, nxt[0])
        if ok[rows].all() and (np.diff(rows) == 1).all():
            sel = {k: np.asarray(tr[k])[rows] for k in ("t_sample_s", "estimate_s", "dt_s", "omega_meas_rad_s")}
            break
    if sel is None:
        raise ValueError("the open-loop run has no complete rev of valid estimates after the observer settled")
    n = len(sel["t_sample_s"]) - 1
    sch = schedule_from_timeline(sel["t_sample_s"], sel["estimate_s"], sel["dt_s"], sel["omega_meas_rad_s"],
                                 samples_per_rev=n, compute_s=c.compute_s)
    loop = SampledLoop(plant=plant, law=_law(scn), actuator=actuator_spec(scn), schedule=sch,
                       k1_per_rev=k1, k2_per_rev=k2, discretization=o.discretization)
    lim = sampled_data_gain_limit(loop, g_guess=g_model)
    lat = np.asarray(sch.command_delay_s) - c.compute_s
    return {"g_max": lim.g_max, "recommended_g_max": g_model, "recommended_error": g_model / lim.g_max - 1.0,
            "intervals_s": sorted({round(float(x), 12) for x in sch.intervals_s}), "latency_s": float(lat.mean()),
            "compute_s": c.compute_s, "samples": n, "rev_start_s": float(sel["t_sample_s"][0]),
            "method": "monodromy of one rev: servo and flap exact between events, the rev's real sample "
                      "instants, the observer's discrete filter at its measured intervals, the command "
                      "held from estimate + law compute (ideal sensors, no A/D skew)"}


def data_systems(report, rev_hz: float, *, after_s: float = 0.0) -> dict:
    """The equivalent models of a delay report, as :class:`~latency_model.control.linear.DataSystem`.

    Parameters
    ----------
    report : latency_model.delay.analysis.DelayReport
        The open-loop run's delay report.
    rev_hz : float
        Rotor 1/rev [Hz] (the paper's 1/64 rev model).
    after_s : float
        Known delay after the estimate [s], added to every model but ``ideal``
        (:func:`~latency_model.control.linear.data_system.delay_after_estimate_s`: the law's
        compute time, and half a control frame with ``control.update = "frame"``). The fits end
        where the estimate reaches the law; the plant sees the command this much later.

    Returns
    -------
    dict of str to DataSystem
        ``ideal``, ``pure_delay``, ``loes`` (when fitted), ``paper_1_64_rev``, ``recommended``.
    """

    out = {"ideal": DataSystem.ideal(), "pure_delay": DataSystem.pure_delay(report.pure_delay.tau_s,
                                                                           K=report.pure_delay.K)}
    lo = report.loes
    if lo.T_s is not None and lo.T_s >= LOES_MIN_T_S:
        out["loes"] = DataSystem.loes(tau_s=lo.tau_s, T_s=lo.T_s, K=lo.K)
    elif lo.T_s is not None and lo.T_s >= 0:
        # A lag this short is the pure delay τ + T; as a lag it would put a pole at −1/T (−2e10 rad/s
        # for T = 5e-11 s), where the exact-delay pole search of latency_model.control.linear loses the modes.
        out["loes"] = DataSystem.pure_delay(lo.tau_s + lo.T_s, K=lo.K)
    out["paper_1_64_rev"] = DataSystem.paper_1_64_rev(rev_hz=rev_hz)
    out["recommended"] = DataSystem.from_equivalent(report.recommended.equivalent_models(rev_hz)["continuous"])
    return {k: d.delayed(after_s) for k, d in out.items()}


def _beside(fn, text: str):
    """Start ``fn()`` (a closed-loop run and its identification, ``text`` for the progress) in a
    forked child process, beside what this process does next. Returns ``result(discard=False)``,
    which waits for the child and returns ``fn()``'s value, pickled back (the same numbers: a run
    depends only on its scenario); with ``discard`` (this process failed meanwhile) it only waits
    (and after the value was taken, does nothing).

    A child that fails, or a machine without ``fork`` or a second CPU
    (:func:`latency_model.results.files.can_fork`), is replaced by calling ``fn()`` in
    ``result``, so that an error is raised as it would be without the child.
    """

    if not can_fork():
        return lambda discard=False: None if discard else fn()
    step(text)
    pid, r = fork_child(lambda: pickle.dumps(fn(), protocol=pickle.HIGHEST_PROTOCOL))
    waited = []

    def result(discard: bool = False):
        if waited:  # the child is gone already (a discard after the value was taken)
            return None
        waited.append(pid)
        data = join_child(pid, r)
        if discard:
            return None
        return fn() if data is None else pickle.loads(data)

    return result


def des_point(scn, gain: float, *, burst_hz: float, burst_deg: float = BISECT_BURST_DEG,
              band_hz=None) -> DesPoint:
    """Run the discrete-event closed loop at loop gain ``gain`` and identify the flap mode: the
    blade mode (individual law, from the blade's flap) or, for the tip-path-plane law, the
    fixed-frame mode in ``band_hz`` [Hz] (default 0.2-5 times ``burst_hz``) of the true β1c (or
    β1s, the test axis)."""

    c = scn.control
    ov = {"control.enabled": True, "control.gain": float(gain), "duration_s": c.identify_s}
    for name in ("lateral_cyclic", "longitudinal_cyclic"):
        if getattr(scn.inputs, name).kind != "none":
            ov[f"inputs.{name}"] = {"kind": "none"}
    if c.test_input.kind == "none":
        t0 = c.engage_s + BURST_AFTER_ENGAGE_S
        ov["control.test_input"] = {"kind": "chirp", "amplitude": burst_deg, "f0_hz": burst_hz, "f1_hz": burst_hz,
                                    "duration_s": 1.0 / burst_hz, "start_s": t0}
        w0 = t0 + 1.0 / burst_hz + SETTLE_S
    else:
        ti = c.test_input
        w0 = (ti.start_s + ti.duration_s if ti.kind == "chirp" else c.engage_s) + SETTLE_S
    s = resolve(scn, ov)
    step(f"closed-loop run at gain {gain:.4g}")
    model = Model(s)
    model.run()
    blade = s.observer.blade - 1
    end = s.duration_s
    if end - w0 < MIN_WINDOW_S:
        raise ValueError(f"control.identify_s = {c.identify_s:g} s leaves {end - w0:.3g} s of free decay; "
                         f"it needs at least {MIN_WINDOW_S:g} s")
    band = band_hz or (0.2 * burst_hz, 5.0 * burst_hz)
    if s.control.law == "tpp":
        def decay(a, b):
            return multiblade_decay(model.flap, model.rotor_speed, a, b, order=FIT_ORDER_TPP,
                                    component=s.control.tpp_test_axis)
    else:
        def decay(a, b):
            return free_decay(model.flap, blade, a, b, order=FIT_ORDER)
    fit = decay(w0, end)
    p = fit.dominant(band)
    if p.real < 0:
        win = max(MIN_WINDOW_S, DECAY_WINDOWS / -p.real)
        if w0 + win < end:
            fit = decay(w0, w0 + win)
            p = fit.dominant(band)
    hits = model.controller.limit_hits if model.controller is not None else {}
    return DesPoint(gain=float(gain), pole_rad_s=p, damping_ratio=-p.real / abs(p), frequency_hz=p.imag / (2 * math.pi),
                    fit_residual=fit.residual, limit_hits=dict(hits))


def des_limit(scn, g_guess: float, *, rtol: float = 0.005, burst_hz: float, max_runs: int = 14, band_hz=None,
              on_bracket=None):
    """The discrete-event stability limit: where σ(g) of the flap mode crosses 0 (module docstring).
    ``on_bracket`` (optional, no arguments) is called once the first two runs are in, before the
    sequential ones (the study starts work beside them).

    Returns ``(g_max, runs)``."""
    runs = []

    def sigma(g):
        p = des_point(scn, g, burst_hz=burst_hz, band_hz=band_hz)
        runs.append(p)
        return p.pole_rad_s.real

    lo, hi = 0.95 * g_guess, 1.05 * g_guess
    # the bracket's two runs are independent: the upper one in a child process, beside the lower one
    point_hi = _beside(lambda: des_point(scn, hi, burst_hz=burst_hz, band_hz=band_hz),
                       f"closed-loop run at gain {hi:.4g}")
    try:
        p_lo = des_point(scn, lo, burst_hz=burst_hz, band_hz=band_hz)
    except BaseException:
        point_hi(discard=True)
        raise
    p_hi = point_hi()
    runs += [p_lo, p_hi]
    if on_bracket is not None:
        on_bracket()
    s_lo, s_hi = p_lo.pole_rad_s.real, p_hi.pole_rad_s.real
    while s_lo >= 0 and len(runs) < max_runs:
        hi, s_hi = lo, s_lo
        lo *= 0.8
        s_lo = sigma(lo)
    while s_hi < 0 and len(runs) < max_runs:
        lo, s_lo = hi, s_hi
        hi *= 1.25
        s_hi = sigma(hi)
    if not (s_lo < 0 <= s_hi):
        return math.nan, runs
    side = 0
    while (hi - lo) > rtol * hi and len(runs) < max_runs:
        g = hi - s_hi * (hi - lo) / (s_hi - s_lo)
        s = sigma(g)
        if s < 0:
            lo, s_lo = g, s
            if side == -1:
                s_hi *= 0.5
            side = -1
        else:
            hi, s_hi = g, s
            if side == 1:
                s_lo *= 0.5
            side = 1
    # the zero of the chord through the bracket (σ is smooth in g)
    return float(lo - s_lo * (hi - lo) / (s_hi - s_lo)), runs



def design_stability(loops: dict, limits: dict, *, gain: float, g_des: float) -> dict | None:
    """The design gain against every stability limit, when it is at or past one of them.

    Parameters
    ----------
    loops : dict of str to Loop
        The linear loops of the study, {name: :class:`~latency_model.control.linear.Loop`}.
    limits : dict of str to GainLimit
        Their :func:`~latency_model.control.linear.stable_gain_limit` [-].
    gain : float
        The design loop gain ``control.gain`` [-].
    g_des : float
        The discrete-event loop's stability limit [-] (the reference).

    Returns
    -------
    dict or None
        None when ``gain`` is below every limit (the design is stable by every account). Otherwise
        ``unstable`` (``gain >= g_des``), ``gain`` [-], ``g_max_des`` [-], ``gain_over_g_max`` =
        ``gain / g_des`` [-] (how far past the limit), and ``models``: per linear model ``g_max``
        [-], ``gain_over_g_max`` [-], ``stable``, ``gain_margin`` (factor on g to the limit, < 1
        past it) [-], ``gain_margin_db`` [dB] (negative past it), ``phase_margin_deg`` [deg] and
        ``rhp_poles_rad_s``: the closed-loop poles at ``gain`` with a positive real part,
        ``[re, im]`` [rad/s], rightmost last.
    """

    if gain < g_des and all(gain < lim.g_max for lim in limits.values()):
        return None
    models = {}
    for k, lp in loops.items():
        g_max = limits[k].g_max
        m = margins(lp, gain)
        stable = gain < g_max
        rhp = []
        if not stable:
            p = closed_loop_poles(lp, gain).poles_rad_s
            rhp = [[float(z.real), float(z.imag)] for z in p[p.real > 0]]
        models[k] = {"g_max": g_max, "gain_over_g_max": gain / g_max, "stable": stable,
                     "gain_margin": m.gain_margin, "gain_margin_db": m.gain_margin_db,
                     "phase_margin_deg": m.phase_margin_deg if math.isfinite(m.phase_margin_deg) else None,
                     "rhp_poles_rad_s": rhp}
    return {"unstable": gain >= g_des, "gain": gain, "g_max_des": g_des, "gain_over_g_max": gain / g_des,
            "models": models,
            "note": "the design gain is at or past a stability limit: a result, not an error; the margins of "
                    "an unstable loop are past the limit (gain margin below 1, negative in dB)"}


def _unbracketed(scn, g_guess: float, runs: list) -> ValueError:
    """The error of a discrete-event limit that :func:`des_limit` could not bracket."""

    c = scn.control
    keys = ("control.tpp_k_tilt, control.tpp_k_rate" if c.law == "tpp"
            else f"control.k_beta = {c.k_beta:g}, control.k_beta_dot = {c.k_beta_dot:g}")
    tried = ", ".join(f"g = {p.gain:.4g}: sigma {p.pole_rad_s.real:+.3g} rad/s" for p in runs)
    return ValueError(f"the discrete-event loop's stability limit was not bracketed in {len(runs)} closed-loop runs "
                      f"around the recommended model's g_max = {g_guess:.4g} ({tried}); the law is {keys}, "
                      f"each run control.identify_s = {c.identify_s:g} s")


def inflow_figures(scn, ds: dict, *, g_des: float, mode: str, spec=None) -> dict:
    """The linear closed-loop figures of the tip-path-plane loop with Pitt–Peters dynamic inflow
    (:func:`latency_model.control.linear.multiblade_flap_plant` with ``inflow``), for each data-system
    model in ``ds``, next to the same without inflow: g_max, the phase margin at ``control.gain``,
    and the regressing and advancing modes at ``g_des / 2`` [-, deg, Hz].

    (:func:`loop_study` with ``inflow=True`` adds the discrete-event loop's limit with the flap
    model's inflow on, under ``des``.)
    """

    spec = spec or PittPetersSpec()
    law, act = _law(scn), actuator_spec(scn)
    out = {"model": "Pitt-Peters dynamic inflow, hover, linearised about trim (latency_model.physics.inflow)",
           "spec": {"solidity": spec.solidity, "lift_slope_per_rad": spec.lift_slope_per_rad,
                    "c_t_trim": spec.c_t_trim, "lambda_trim": spec.lambda_trim},
           "gain_for_modes": 0.5 * g_des, "source": "linear models only (no discrete-event inflow)"}
    for key, plant in (("off", _plant(scn)), ("on", _plant(scn, inflow=spec))):
        fig = {}
        for k, d in ds.items():
            lp = build_loop(plant=plant, law=law, data=d, actuator=act)
            lim = stable_gain_limit(lp)
            pm = margins(lp, scn.control.gain).phase_margin_deg
            cl = closed_loop_poles(lp, 0.5 * g_des)
            fig[k] = {"g_max": lim.g_max, "limit_frequency_hz": lim.frequency_hz,
                      "phase_margin_deg": pm if math.isfinite(pm) else None,
                      "modes": {n: {"damping_ratio": cl.mode(n).damping_ratio,
                                    "frequency_hz": cl.mode(n).frequency_hz} for n in ("regressing", "advancing")}}
        out[key] = fig
    return out


def loop_study(scn, *, rtol: float = 0.005, delay_result=None, inflow: bool = False, on_limit=None) -> LoopStudy:
    """Run the whole study for scenario ``scn``: :func:`_loop_study` with one BLAS thread
    (the identification's SVDs are ten times slower with OpenBLAS's threads spinning on a
    busy machine, and the study's results then do not depend on the thread count).

    Parameters
    ----------
    scn : Scenario
        The scenario, with a ``[control]`` section.
    rtol : float
        Relative width of the bisection bracket on the loop gain [-].
    delay_result : RunResult, optional
        The open-loop run whose delay fit the models use (default: run here).
    inflow : bool
        Also the dynamic-inflow comparison.
    on_limit : callable, optional
        Called with the linear loops ({name: Loop}), the discrete-event limit [-] and the flap
        mode as soon as the limit is found (the ``loop`` command's figures start from them while
        the study finishes); the study's ``loops``, ``stable_gain_limit["des"]`` and ``limit_mode``.

    Returns
    -------
    LoopStudy
    """
    with threadpool_limits(limits=1, user_api="blas"):
        return _loop_study(scn, rtol=rtol, delay_result=delay_result, inflow=inflow, on_limit=on_limit)


def _loop_study(scn, *, rtol: float = 0.005, delay_result=None, inflow: bool = False, on_limit=None) -> LoopStudy:
    """Run the whole study for scenario ``scn`` (a :class:`~latency_model.scenario.Scenario`).

    ``control.law = "individual"``: the blade mode against the models of :func:`data_systems`.
    ``"tpp"``: the multiblade plant and the 2 × 4 law; the models of
    :func:`multiblade_data_systems` (the recommended one is the fitted 2×2 multiblade
    equivalent, a delay and a coupling angle); the mode bisected on is the one that goes unstable
    (``details.limit_mode``), and ``details.modes`` holds the regressing and advancing modes at half the
    discrete-event limit, each model's and the discrete-event identification's.
    """

    c = scn.control
    tpp = c.law == "tpp"
    if delay_result is None:
        step("open-loop run (the data system's delay)")
        delay_result = run(resolve(scn, {"control.enabled": False}))
    rep = delay_result.delay
    if rep is None:
        raise ValueError("the open-loop run has no delay report (needs the flap model and a chirp input)")
    plant = _plant(scn)
    rev_hz = plant.omega_rad_s / (2 * math.pi)
    law = _law(scn)
    act = actuator_spec(scn)
    after = delay_after_estimate_s(compute_s=c.compute_s, update=c.update, frame_rate_hz=c.frame_rate_hz)
    if tpp:
        ds = multiblade_data_systems(rep, delay_result.summary.multiblade, plant.omega_rad_s,
                                     c.tpp_azimuth, after_s=after)
    else:
        ds = data_systems(rep, rev_hz, after_s=after)
    loops = {k: build_loop(plant=plant, law=law, data=d, actuator=act) for k, d in ds.items()}
    limits = {k: stable_gain_limit(lp) for k, lp in loops.items()}
    g_rec = limits["recommended"].g_max
    if not math.isfinite(g_rec):
        raise ValueError("the recommended model predicts no stability limit for this law: nothing to bisect")
    f_guess = limits["recommended"].frequency_hz
    mode = limit_mode(loops["recommended"], g_rec)

    def pm(lp):
        v = margins(lp, c.gain).phase_margin_deg
        return v if math.isfinite(v) else None

    def linear_rest():  # what does not depend on the discrete-event limit
        sampled = sampled_data_limit(scn, delay_result, g_rec) if not tpp and c.update == "estimate" else None
        margins_deg = {"ideal": pm(loops["ideal"]), "with_data_system": pm(loops["recommended"])}
        return quadratic_costs(loops, c.gain), margins_deg, sampled

    rest = []

    def start_rest():  # in a child process, beside the bracket's sequential runs
        if not rest:
            rest.append(_beside(linear_rest, "the linear models' margins and costs"))

    try:
        g_des, runs = des_limit(scn, g_rec, rtol=rtol, burst_hz=f_guess, on_bracket=start_rest)
        if not math.isfinite(g_des):
            raise _unbracketed(scn, g_rec, runs)
    except BaseException:
        for r in rest:
            r(discard=True)
        raise
    start_rest()
    if on_limit is not None:
        on_limit(loops, g_des, mode)
    half = 0.5 * g_des
    # the run at half the limit in a child process, beside the linear work below (independent of it)
    point_half = _beside(lambda: des_point(scn, half, burst_hz=limits["recommended"].frequency_hz * 0.85,
                                           burst_deg=DAMPING_BURST_DEG), f"closed-loop run at gain {half:.4g}")
    try:
        poles_half = {k: closed_loop_poles(lp, half) for k, lp in loops.items()}
        zeta_models = {k: cl.mode(mode).damping_ratio for k, cl in poles_half.items()}
        modes = None
        if tpp:
            modes = {"gain": half, "des": {mode: None}}  # the run's mode filled in below, first
            for k, cl in poles_half.items():
                modes[k] = {n: {"damping_ratio": cl.mode(n).damping_ratio, "frequency_hz": cl.mode(n).frequency_hz}
                            for n in ("regressing", "advancing")}
            other = "regressing" if mode == "advancing" else "advancing"
            fo = poles_half["recommended"].mode(other).frequency_hz
            try:
                po = des_point(scn, half, burst_hz=max(fo, 0.5), burst_deg=DAMPING_BURST_DEG,
                               band_hz=(0.25 * fo, 4.0 * fo) if fo > 0.05 else (0.0, 0.2 * rev_hz))
                modes["des"][other] = {"damping_ratio": po.damping_ratio, "frequency_hz": po.frequency_hz}
            except ValueError as err:  # a mode too well damped to oscillate in the window
                modes["des"][other] = {"damping_ratio": None, "frequency_hz": None, "note": str(err)}
        qcost, phase_margins, sampled = rest[0]()
    except BaseException:
        point_half(discard=True)
        rest[0](discard=True)
        raise
    p_half = point_half()
    runs.append(p_half)
    if tpp:
        modes["des"][mode] = {"damping_ratio": p_half.damping_ratio, "frequency_hz": p_half.frequency_hz}

    inflow_fig = None
    if inflow:
        if not tpp:
            inflow_fig = {"note": "the inflow model is a rotor (multiblade) model; individual-blade feedback on "
                                  "some blades has no multiblade loop to add it to: use control.law = 'tpp'"}
        else:
            inflow_fig = inflow_figures(scn, ds, g_des=g_des, mode=mode)
            # the discrete-event loop with the flap model's inflow on (the same data-system fit: the
            # delay does not depend on the aerodynamics), bisected like the one without
            scn_in = resolve(scn, {"flap.inflow": "pitt_peters", "control.enabled": True})
            spec = scn_in.flap.inflow_spec()
            lp_in = build_loop(plant=_plant(scn, inflow=spec), law=law, data=ds["recommended"], actuator=act)
            lim_in = stable_gain_limit(lp_in)
            g_in, runs_in = des_limit(scn_in, lim_in.g_max, rtol=rtol, burst_hz=lim_in.frequency_hz)
            if not math.isfinite(g_in):
                raise _unbracketed(scn_in, lim_in.g_max, runs_in)
            p_in = des_point(scn_in, 0.5 * g_in, burst_hz=lim_in.frequency_hz * 0.85, burst_deg=DAMPING_BURST_DEG)
            z_in = closed_loop_poles(lp_in, 0.5 * g_in).mode(mode).damping_ratio
            inflow_fig["des"] = {"stable_gain_limit": g_in, "recommended_g_max": lim_in.g_max,
                                 "recommended_model_error": lim_in.g_max / g_in - 1.0,
                                 "damping_at_half_limit": {"des": p_in.damping_ratio, "recommended": z_in},
                                 "des_runs": [p.as_dict() for p in runs_in + [p_in]]}
            inflow_fig["source"] = "linear models, and the discrete-event loop with flap.inflow = 'pitt_peters'"

    models = {k: {"g_max": limits[k].g_max, "limit_frequency_hz": limits[k].frequency_hz,
                  "data_system": {"kind": loops[k].data.kind, "tau_s": loops[k].data.tau_s, "K": loops[k].data.K,
                                  "T_s": loops[k].data.T_s, "coupling_deg": loops[k].data.coupling_deg}}
              for k in loops}
    sgl = {"des": g_des, **{k: limits[k].g_max for k in ("ideal", "pure_delay", "loes", "paper_1_64_rev")
                            if k in limits}}
    sgl.setdefault("loes", None)
    if tpp:
        d = ds["recommended"]
        which = "equivalent_compensated" if c.tpp_azimuth == "sample" else "equivalent"
        recommended = {"kind": "multiblade_2x2", "tau_s": d.tau_s, "K": d.K, "T_s": None,
                       "coupling_deg": d.coupling_deg,
                       "reason": f"the open-loop run's fixed-frame 2x2 equivalent of the tip-path-plane estimate "
                                 f"(summary.multiblade.{which}: a delay and a rotation of (beta_1c, beta_1s))"
                                 + (", its coupling less Omega x hold, since the law holds its fixed-frame "
                                    "command" if c.tpp_azimuth == "use" else ""),
                       "form": "continuous (hold included)"}
    else:
        recommended = {"kind": rep.recommended.kind, "tau_s": rep.recommended.tau_s, "K": rep.recommended.K,
                       "T_s": rep.recommended.T_s, "reason": rep.recommended.reason,
                       "form": "continuous (hold included)", "delay_after_estimate_s": after}
    return LoopStudy(
        design=design_stability(loops, limits, gain=c.gain, g_des=g_des),
        delay_after_estimate_s=after, sampled_data=sampled,
        stable_gain_limit=sgl,
        phase_margin_deg=phase_margins,
        damping_at_half_limit={"des": p_half.damping_ratio, "recommended": zeta_models["recommended"]},
        recommended_model_error=g_rec / g_des - 1.0,
        recommended=recommended,
        models=models, damping_models_at_half_des_limit=zeta_models, des_runs=runs, design_gain=c.gain,
        loops=loops, law=c.law, limit_mode=mode, modes=modes, inflow=inflow_fig, quadratic_cost=qcost)


def quadratic_costs(loops: dict, gain: float, disturbance=None) -> dict:
    """The Jitterbug-style quadratic cost (Lincoln & Cervin 2002) of each linear loop at ``gain``:
    the stationary variance of the flap output(s) (β, or β1c and β1s) when every pitch channel
    carries an independent disturbance, white noise through ``ω_d/(s + ω_d)`` (default
    0.5° RMS, 1 Hz corner: :class:`~latency_model.control.linear.PitchDisturbance`, assumed).

    Returns ``{"gain", "disturbance": {rms_deg, corner_hz}, "models": {name: {J_rad2,
    rms_flap_deg, output_variance_rad2}}, "open_loop": {...}}``; an unstable loop has None.
    ``open_loop`` is the same plant at g = 0 (no feedback), the cost feedback is judged against.
    """

    d = PitchDisturbance() if disturbance is None else disturbance

    def one(lp, g):
        q = quadratic_cost(lp, g, d)
        if not math.isfinite(q.value):
            return None
        return {"J_rad2": q.value, "rms_flap_deg": math.degrees(math.sqrt(q.value)),
                "output_variance_rad2": list(q.output_variance_rad2)}

    models = {k: one(lp, gain) for k, lp in loops.items()}
    return {"gain": gain, "disturbance": {"rms_deg": d.rms_deg, "corner_hz": d.corner_hz},
            "method": "frequency (exact delay)", "models": models,
            "open_loop": one(loops["ideal"], 0.0)}


#: Default sweep of :func:`des_frequency_response`: band [Hz], amplitude [deg], length [s].
SWEEP_BAND_HZ = (1.0, 15.0)
SWEEP_DEG = 1.0
SWEEP_S = 3.0
#: Record kept after the sweep, for the response to decay [s].
SWEEP_TAIL_S = 1.5


def des_frequency_response(scn, gain: float, *, band_hz=SWEEP_BAND_HZ, amplitude_deg: float = SWEEP_DEG,
                           sweep_s: float = SWEEP_S, n_points: int = 40):
    """The discrete-event closed loop's frequency response at loop gain ``gain`` [-]: a linear
    chirp over ``band_hz`` [Hz] of ``amplitude_deg`` [deg] and ``sweep_s`` [s] on the test input
    (after the law engages), and :func:`~latency_model.control.des.identify.sweep_response` from it to the
    blade's true flap β (individual law) or the true β1c/β1s of the test axis (tip-path plane),
    [rad/rad]. Compare with :func:`latency_model.control.linear.closed_loop_response` of each model.

    Returns ``(FrequencyResponse, model)``.
    """

    c = scn.control
    t0 = c.engage_s + BURST_AFTER_ENGAGE_S
    ov = {"control.enabled": True, "control.gain": float(gain), "duration_s": t0 + sweep_s + SWEEP_TAIL_S,
          "control.test_input": {"kind": "chirp", "amplitude": amplitude_deg, "f0_hz": band_hz[0],
                                 "f1_hz": band_hz[1], "duration_s": sweep_s, "start_s": t0}}
    for name in ("lateral_cyclic", "longitudinal_cyclic"):
        if getattr(scn.inputs, name).kind != "none":
            ov[f"inputs.{name}"] = {"kind": "none"}
    s = resolve(scn, ov)
    step(f"closed-loop frequency sweep at gain {gain:.4g}")
    model = Model(s)
    model.run()
    flap = model.flap
    h = flap.h
    k = np.arange(int(math.ceil((t0 - 0.1) / h)), min(int(s.duration_s / h), flap.k_done) + 1)
    t = k * h
    u = make_signal(s.control.test_input, math.pi / 180.0).value(t)
    if s.control.law == "tpp":
        psi = np.asarray(model.rotor_speed.psi(t), dtype=float)[:, None] + flap.offsets
        trig = np.cos(psi) if s.control.tpp_test_axis == "1c" else np.sin(psi)
        y = 2.0 / flap.nb * (flap.beta[k] * trig).sum(axis=1)
    else:
        y = flap.beta[k, s.observer.blade - 1]
    return sweep_response(t, u, y, band_hz, n_points=n_points), model
