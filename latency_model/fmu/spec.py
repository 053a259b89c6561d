"""What an exported FMU is, as data: its variables, its parameters' values and the per-sample pattern.

:func:`equivalent_spec` and :func:`sampled_spec` read a finished run (:class:`~latency_model.results.run.RunResult`)
and return an :class:`FmuSpec`; :mod:`latency_model.fmu.writer` turns one into ``modelDescription.xml``, the C
configuration header and the ``.fmu`` archive. Nothing here runs a model.

**Variables** (FMI 2.0 names, flat convention; value references per type, in this order):

* parameters (``causality="parameter"``, ``variability="fixed"``): the fitted or emergent numbers, with units and
  descriptions (:data:`EQUIVALENT_PARAMETERS`, :data:`SAMPLED_PARAMETERS`);
* inputs (``causality="input"``, continuous, start 0), per instrumented blade ``b``: ``beta_<b>`` [rad],
  ``beta_dot_<b>`` [rad/s] and, for the sampled kind, ``beta_ddot_<b>`` [rad/s2]; then ``psi`` (azimuth of blade 1
  [rad], unwrapped or not) and ``omega`` (rotor speed [rad/s]);
* outputs (``causality="output"``, continuous, calculated): ``beta_hat_<b>`` [rad], ``beta_dot_hat_<b>`` [rad/s];
  with every blade instrumented (three or more) ``beta0_hat``, ``beta1c_hat``, ``beta1s_hat`` and, for an even
  count, ``betad_hat`` [rad]; and the Integer ``status`` (1: every blade holds a valid estimate).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import numpy as np

from latency_model.errors import ScenarioError

#: The FMU kinds.
KINDS = ("equivalent", "sampled")

#: Parameters of the equivalent kind: (C define, FMI name, unit, description).
EQUIVALENT_PARAMETERS = (
    ("VR_P_TAU", "tau_s", "s", "equivalent delay of each blade channel, hold included (continuous form)"),
    ("VR_P_K", "K", "1", "gain of each blade channel"),
    ("VR_P_T", "T_s", "s", "LOES lag T of K exp(-tau s)/(T s + 1); 0: pure delay"),
)
#: Parameters of the equivalent kind's tip-path-plane model (every blade instrumented).
TPP_PARAMETERS = (
    ("VR_P_TPP_TAU", "tpp_tau_s", "s", "delay of the fixed-frame 2x2 model of (beta1c, beta1s)"),
    ("VR_P_TPP_K", "tpp_gain", "1", "gain of the fixed-frame 2x2 model"),
    ("VR_P_TPP_TH", "tpp_coupling_rad", "rad", "coupling angle of the fixed-frame 2x2 model, in the direction "
                                               "of rotation (about Omega tau for azimuth-at-use)"),
)
#: Parameters of the sampled kind: (C define, FMI name, unit, description).
SAMPLED_PARAMETERS = (
    ("VR_P_TIMER_HZ", "timer_hz", "Hz", "rate of the hub's rev-period and sample timer"),
    ("VR_P_K1", "k1_per_rev", "1", "observer gain K1 / Omega"),
    ("VR_P_K2", "k2_per_rev", "1", "observer gain K2 / Omega"),
    ("VR_P_NOMINAL_DT", "nominal_dt_s", "s", "frame interval the host assumes before the timer gives one"),
    ("VR_P_LOST_FACTOR", "lost_pulse_factor", "1", "the hub clock free-runs after this many rev periods "
                                                    "without a 1/rev edge"),
    ("VR_P_MIN_RPM", "min_rpm", "1/min", "slowest rotation the hub clock and the host count as one"),
    ("VR_P_FALLBACK_HZ", "fallback_hz", "Hz", "free-running trigger rate of the hub clock when not locked"),
    ("VR_P_PULSE_PSI", "pulse_azimuth_rad", "rad", "azimuth of blade 1 at the 1/rev pulse"),
    ("VR_P_LOST_REVS", "lost_pulse_revs", "1", "no 1/rev toggle within this many measured periods: no estimate"),
    ("VR_P_NOISE_B", "noise_beta_rad", "rad", "white noise on each reconstructed flap angle (RMS); 0: none"),
    ("VR_P_NOISE_BDD", "noise_beta_ddot_rad_s2", "rad/s2", "white noise on each reconstructed flap "
                                                           "acceleration (RMS); 0: none"),
    ("VR_P_Q_B", "quant_beta_rad", "rad", "quantisation step of the reconstructed flap angle; 0: none"),
    ("VR_P_Q_BDD", "quant_beta_ddot_rad_s2", "rad/s2", "quantisation step of the reconstructed flap "
                                                       "acceleration; 0: none"),
)
#: Integer parameters: (C define, FMI name, kinds, description).
INTEGER_PARAMETERS = (
    ("VI_HERMITE", "interpolation", KINDS, "inputs between communication points: 0 linear, 1 cubic Hermite "
                                           "(the rate inputs as the angles' derivatives; the acceleration's from "
                                           "the input derivatives, else the backward difference)"),
    ("VI_SEED", "seed", ("sampled",), "seed of the sensor noise"),
    ("VI_TIMER_BITS", "timer_bits", ("sampled",), "width of the sample timer in the hub packet [bit]"),
    ("VI_MBC_AZ", "mbc_azimuth", ("sampled",), "multiblade transform: 0 with the azimuth at the instant of use "
                                               "(as the host forms it), 1 with each sample's azimuth"),
    ("VI_START_LOCKED", "start_locked", ("sampled",), "1: the hub clock is locked at the start (the rev "
                                                      "before it at the start speed)"),
)

_UNITS = ("rad", "rad/s", "rad/s2", "s", "Hz", "1/min", "1")


@dataclass(frozen=True, kw_only=True)
class Variable:
    """One FMI scalar variable.

    Attributes
    ----------
    name : str
        FMI name (flat convention).
    vr : int
        Value reference (per type).
    type : {"Real", "Integer"}
    causality : {"parameter", "input", "output"}
    unit : str or None
        Unit name (``rad``, ``rad/s``, ``s``, ...), None for an Integer.
    start : float or int or None
        Start value (None for the calculated outputs).
    description : str
    define : str
        The C macro naming its value reference in ``config.h`` ("" for none).
    """

    name: str
    vr: int
    type: str
    causality: str
    unit: str | None
    start: float | int | None
    description: str
    define: str = ""

    @property
    def variability(self) -> str:
        """``fixed`` for parameters, ``discrete`` for an Integer output, ``continuous`` otherwise [-]."""
        if self.causality == "parameter":
            return "fixed"
        return "discrete" if self.type == "Integer" else "continuous"


@dataclass(frozen=True, kw_only=True)
class FmuSpec:
    """Everything an FMU of the estimator is made from.

    Attributes
    ----------
    kind : {"equivalent", "sampled"}
    model_identifier : str
        A C identifier: the shared library's name and the ``modelIdentifier``.
    model_name : str
    description : str
    blades : tuple of int
        The instrumented blades (rotor numbering, 1..), in input order.
    n_rotor_blades : int
        Blades of the rotor [-].
    has_mbc : bool
        Multiblade outputs (every blade instrumented, three or more).
    samples_per_rev : int
        N [-] (sampled kind; 0 for the equivalent one).
    variables : tuple of Variable
        In modelDescription order.
    sample_offset_s : numpy.ndarray or None
        (blades, N): sample instant after the trigger of each sample of a rev [s] (sampled kind).
    latency_s : numpy.ndarray or None
        (blades, N): trigger to estimate available at the host [s] (sampled kind).
    hub_busy_s : numpy.ndarray or None
        (N,): trigger to the hub free for the next trigger [s] (sampled kind): a trigger while the hub is busy is
        skipped, as the hub does.
    provenance : dict
        Where the numbers came from (scenario, fit, run), written to ``resources/parameters.json``.
    """

    kind: str
    model_identifier: str
    model_name: str
    description: str
    blades: tuple
    n_rotor_blades: int
    has_mbc: bool
    samples_per_rev: int
    variables: tuple
    sample_offset_s: np.ndarray | None = None
    latency_s: np.ndarray | None = None
    hub_busy_s: np.ndarray | None = None
    provenance: dict = field(default_factory=dict)

    def by_name(self, name: str) -> Variable:
        """The variable called ``name`` (KeyError if none)."""
        for v in self.variables:
            if v.name == name:
                return v
        raise KeyError(name)

    @property
    def inputs(self) -> list[Variable]:
        """The input variables, in order."""
        return [v for v in self.variables if v.causality == "input"]

    @property
    def outputs(self) -> list[Variable]:
        """The output variables, in order."""
        return [v for v in self.variables if v.causality == "output"]

    @property
    def parameters(self) -> list[Variable]:
        """The parameters, in order."""
        return [v for v in self.variables if v.causality == "parameter"]


def model_identifier(scenario_name: str, kind: str) -> str:
    """A C identifier for the FMU of ``scenario_name`` of ``kind``: ``paper_2011_equivalent``.

    Parameters
    ----------
    scenario_name : str
        The scenario's name.
    kind : str
        ``"equivalent"`` or ``"sampled"``.

    Returns
    -------
    str
        Letters, digits and ``_``, starting with a letter, at most 64 characters.
    """
    base = re.sub(r"[^A-Za-z0-9_]+", "_", f"{scenario_name}_{kind}").strip("_") or kind
    if not base[0].isalpha():
        base = "fmu_" + base
    return base[:64]


def _variables(*, params: list, int_params: list, blades: tuple, n_rotor: int, sampled: bool, mbc: bool) -> tuple:
    out = []
    vr = 0
    for define, name, unit, start, desc in params:
        out.append(Variable(name=name, vr=vr, type="Real", causality="parameter", unit=unit, start=float(start),
                            description=desc, define=define))
        vr += 1
    in0 = vr
    for b in blades:
        out.append(Variable(name=f"beta_{b}", vr=vr, type="Real", causality="input", unit="rad", start=0.0,
                            description=f"true flap angle of blade {b}", define="VR_IN0" if vr == in0 else ""))
        out.append(Variable(name=f"beta_dot_{b}", vr=vr + 1, type="Real", causality="input", unit="rad/s",
                            start=0.0, description=f"true flap rate of blade {b}"))
        vr += 2
        if sampled:
            out.append(Variable(name=f"beta_ddot_{b}", vr=vr, type="Real", causality="input", unit="rad/s2",
                                start=0.0, description=f"true flap acceleration of blade {b} (the reconstruction's "
                                                       "input)"))
            vr += 1
    out.append(Variable(name="psi", vr=vr, type="Real", causality="input", unit="rad", start=0.0,
                        description="rotor azimuth of blade 1 (psi = 0 aft; the others at +2 pi (i - 1)/N)",
                        define="VR_PSI"))
    out.append(Variable(name="omega", vr=vr + 1, type="Real", causality="input", unit="rad/s", start=0.0,
                        description="rotor speed", define="VR_OMEGA"))
    vr += 2
    out0 = vr
    for b in blades:
        out.append(Variable(name=f"beta_hat_{b}", vr=vr, type="Real", causality="output", unit="rad", start=None,
                            description=f"estimated flap angle of blade {b}, as the control law holds it",
                            define="VR_OUT0" if vr == out0 else ""))
        out.append(Variable(name=f"beta_dot_hat_{b}", vr=vr + 1, type="Real", causality="output", unit="rad/s",
                            start=None, description=f"estimated flap rate of blade {b}"))
        vr += 2
    if mbc:
        names = [("beta0_hat", "VR_OUT_B0", "estimated coning beta0 = (1/N) sum beta_i"),
                 ("beta1c_hat", "VR_OUT_B1C", "estimated longitudinal tilt beta1c = (2/N) sum beta_i cos psi_i"),
                 ("beta1s_hat", "VR_OUT_B1S", "estimated lateral tilt beta1s = (2/N) sum beta_i sin psi_i")]
        if n_rotor % 2 == 0:
            names.append(("betad_hat", "VR_OUT_BD", "estimated differential coning (1/N) sum beta_i (-1)^i"))
        for name, define, desc in names:
            out.append(Variable(name=name, vr=vr, type="Real", causality="output", unit="rad", start=None,
                                description=desc, define=define))
            vr += 1
    out.append(Variable(name="status", vr=0, type="Integer", causality="output", unit=None, start=None,
                        description="1: every blade holds a valid estimate; 0: not yet, or no rotation measured",
                        define="VI_STATUS"))
    for i, (define, name, start, desc) in enumerate(int_params, start=1):
        out.append(Variable(name=name, vr=i, type="Integer", causality="parameter", unit=None, start=int(start),
                            description=desc, define=define))
    return tuple(out)


def _int_params(kind: str, values: dict) -> list:
    return [(define, name, values[name], desc) for define, name, kinds, desc in INTEGER_PARAMETERS if kind in kinds]


def _blades(model) -> tuple:
    obs = getattr(model, "observers", None) or {}
    if not obs:
        raise ScenarioError(["flap.enabled = false: an FMU of the estimator needs the flap model and an observer "
                             "(set flap.enabled = true)"])
    return tuple(sorted(obs))


def _has_mbc(blades: tuple, n_rotor: int) -> bool:
    return n_rotor >= 3 and blades == tuple(range(1, n_rotor + 1))


def equivalent_spec(result, *, identifier: str | None = None) -> FmuSpec:
    """The equivalent FMU of a finished run: its recommended continuous model on each blade channel.

    Parameters
    ----------
    result : RunResult
        A physics run with a delay fit (``result.delay``); with every blade instrumented, its
        ``summary.multiblade["equivalent"]`` gives the tip-path-plane model.
    identifier : str, optional
        The model identifier (default :func:`model_identifier` of the scenario's name).

    Returns
    -------
    FmuSpec

    Raises
    ------
    ScenarioError
        No flap model, or no delay fit (the reason named).
    """
    model = result.model
    scn = model.scenario
    blades = _blades(model)
    if result.delay is None:
        fit = getattr(result.summary.delay, "delay_fit", None)
        why = fit.get("error") if isinstance(fit, dict) else None
        raise ScenarioError([f"{scn.name}: the run has no delay fit, so there is no equivalent model to export"
                             + (f" ({why})" if why else "") + "; try --kind sampled"])
    eq = result.delay.recommended.equivalent_models(result.delay.rev_hz)["continuous"]
    n_rotor = scn.rotor.blades
    tpp = None
    if _has_mbc(blades, n_rotor):
        tpp = (result.summary.multiblade or {}).get("equivalent")
        if not tpp:
            raise ScenarioError([f"{scn.name}: every blade is instrumented but the run has no tip-path-plane "
                                 "equivalent (summary multiblade.equivalent); run it longer"])
    return equivalent_from_model(eq, name=scn.name, blades=blades, n_rotor_blades=n_rotor, tpp=tpp,
                                 identifier=identifier, fitted_blade=scn.observer.blade)


def equivalent_from_model(eq, *, name: str, blades: tuple = (1,), n_rotor_blades: int = 3, tpp: dict | None = None,
                          identifier: str | None = None, fitted_blade: int | None = None) -> FmuSpec:
    """The equivalent FMU of an :class:`~latency_model.delay.export.EquivalentModel`.

    Parameters
    ----------
    eq : EquivalentModel
        The model of each blade channel (its continuous form: hold included).
    name : str
        The scenario's name (the model identifier is ``<name>_equivalent`` unless ``identifier``).
    blades : tuple of int
        The instrumented blades (1..).
    n_rotor_blades : int
        Blades of the rotor [-].
    tpp : dict, optional
        With every blade instrumented: ``{"tau_s", "gain", "coupling_deg"}`` of the fixed-frame 2x2 model.
    identifier : str, optional
        The model identifier.
    fitted_blade : int, optional
        The blade the model was fitted on (for the provenance).

    Returns
    -------
    FmuSpec
    """
    blades = tuple(int(b) for b in blades)
    mbc = _has_mbc(blades, n_rotor_blades)
    if mbc and not tpp:
        raise ScenarioError([f"{name}: every blade is instrumented, so the FMU needs the tip-path-plane model "
                             "(tpp: tau_s, gain, coupling_deg)"])
    params = [(d, n, u, v, desc) for (d, n, u, desc), v in
              zip(EQUIVALENT_PARAMETERS, (eq.tau_s, eq.K, eq.T_s or 0.0))]
    prov = {"scenario": name, "kind": "equivalent", "model": eq.kind, "simulation": eq.simulation,
            "hold": eq.hold, "tau_s": eq.tau_s, "sigma_s": eq.sigma_s, "K": eq.K, "T_s": eq.T_s,
            "band_hz": list(eq.band_hz), "reason": eq.reason, "fitted_blade": fitted_blade}
    if mbc:
        vals = (float(tpp["tau_s"]), float(tpp["gain"]), math.radians(float(tpp["coupling_deg"])))
        params += [(d, n, u, v, desc) for (d, n, u, desc), v in zip(TPP_PARAMETERS, vals)]
        prov["tpp"] = {"tau_s": vals[0], "gain": vals[1], "coupling_deg": float(tpp["coupling_deg"]),
                       "azimuth": "at the instant of use (the host's transform)"}
    variables = _variables(params=params, int_params=_int_params("equivalent", {"interpolation": 0}),
                           blades=blades, n_rotor=n_rotor_blades, sampled=False, mbc=mbc)
    form = "K exp(-tau s)" if eq.T_s is None else "K exp(-tau s)/(T s + 1)"
    return FmuSpec(kind="equivalent", model_identifier=identifier or model_identifier(name, "equivalent"),
                   model_name=f"{name} estimator, equivalent model",
                   description=f"Rotor-state estimator of {name} as its recommended equivalent model {form} "
                               f"(tau = {eq.tau_s * 1e3:.4g} ms, hold {eq.hold}) on each blade channel"
                               + ("; tip-path plane by the fixed-frame 2x2 model" if mbc else ""),
                   blades=blades, n_rotor_blades=n_rotor_blades, has_mbc=mbc, samples_per_rev=0,
                   variables=variables, provenance=prov)


def _frame_col(frames, name):
    return np.asarray(frames[name], dtype=float)


def sample_pattern(model, frames) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each instrumented blade's sample instant and latency for each sample of a rev, from the timeline.

    Parameters
    ----------
    model : Model
        A finished physics run.
    frames : ColumnTable
        Its frames table.

    Returns
    -------
    (offset_s, latency_s, hub_busy_s) : numpy.ndarray of shape (blades, N), (blades, N) and (N,)
        Sample instant (the mean A/D instant of the blade's channels) after the trigger, trigger to estimate
        available, and trigger to the hub free again, per sample index in the rev [s]: the median over the run's
        locked frames with an estimate (the hub's over its locked frames).

    Raises
    ------
    ScenarioError
        When the run has no locked frame with an estimate.
    """
    scn = model.scenario
    n = scn.clock.samples_per_rev
    names = [b.name for b in scn.boards]
    trig = _frame_col(frames, "trigger_s")
    k_in = np.asarray(frames["k_in_rev"])
    locked = np.asarray(frames["locked"], dtype=bool)
    blades = sorted(model.observers)
    off = np.empty((len(blades), n))
    lat = np.empty((len(blades), n))
    for i, b in enumerate(blades):
        obs = model.observers[b]
        rec = obs.rec
        rows = np.asarray(rec["frame"])
        est = np.asarray(rec["estimate_s"], dtype=float)
        cols = [f"adc_{names[bi]}_{ch}_s" for bi, ch, _, _ in obs.channels]
        ts = np.mean([_frame_col(frames, c)[rows] for c in cols], axis=0)
        ok = locked[rows] & np.isfinite(est) & np.isfinite(ts) & (np.asarray(rec["status"]) == 0)
        if not ok.any():
            raise ScenarioError([f"{scn.name}: blade {b} has no locked frame with an estimate, so there is no "
                                 "sample pattern (the hub clock locks to the 1/rev pulse: the rotor must turn; "
                                 f"rotor.rpm = {scn.rotor.rpm:g})"])
        o_all, l_all = ts[ok] - trig[rows][ok], est[ok] - trig[rows][ok]
        k_ok = k_in[rows][ok]
        for k in range(n):
            sel = k_ok == k
            off[i, k] = float(np.median(o_all[sel])) if sel.any() else float(np.median(o_all))
            lat[i, k] = float(np.median(l_all[sel])) if sel.any() else float(np.median(l_all))
    busy_all = _frame_col(frames, "hub_done_s") - trig
    good = locked & np.isfinite(busy_all)
    busy = np.empty(n)
    for k in range(n):
        sel = good & (k_in == k)
        busy[k] = float(np.median(busy_all[sel])) if sel.any() else float(np.median(busy_all[good]))
    return off, lat, busy


def sampled_spec(result, *, identifier: str | None = None) -> FmuSpec:
    """The sampled FMU of a finished run: the data system's clock, timing pattern and observer filter.

    Parameters
    ----------
    result : RunResult
        A physics run (a few revs are enough: the pattern of a rev is read from it).
    identifier : str, optional
        The model identifier (default :func:`model_identifier` of the scenario's name).

    Returns
    -------
    FmuSpec

    Raises
    ------
    ScenarioError
        No flap model; an observer the compiled filter does not reproduce (``zoh``, on-board processing).
    """
    model = result.model
    scn = model.scenario
    blades = _blades(model)
    problems = []
    if scn.observer.discretization != "tustin":
        problems.append(f"observer.discretization = {scn.observer.discretization!r}: the sampled FMU compiles the "
                        "Tustin filter only; allowed 'tustin'")
    if any(getattr(b, "onboard_observer", False) for b in scn.boards):
        problems.append("boards[].onboard_observer = true: the sampled FMU models the host's observer, not a "
                        "board's fixed-point one; export --kind equivalent")
    if problems:
        raise ScenarioError(problems)
    spec0 = model.observers[blades[0]].spec
    clock = model.hardware.clock
    acc = spec0.accommodation
    lost_revs = acc.lost_pulse_revs if acc is not None else scn.observer.lost_pulse_revs
    off, lat, busy = sample_pattern(model, result.frame_table)
    n_rotor = scn.rotor.blades
    mbc = _has_mbc(blades, n_rotor)
    real_vals = {"timer_hz": spec0.timer_hz, "k1_per_rev": spec0.k1_per_rev, "k2_per_rev": spec0.k2_per_rev,
                 "nominal_dt_s": spec0.nominal_dt_s, "lost_pulse_factor": clock.lost_pulse_factor,
                 "min_rpm": clock.min_rpm, "fallback_hz": clock.fallback_hz,
                 "pulse_azimuth_rad": float(model.rotor_speed.pulse_azimuth_rad), "lost_pulse_revs": lost_revs,
                 "noise_beta_rad": 0.0, "noise_beta_ddot_rad_s2": 0.0, "quant_beta_rad": 0.0,
                 "quant_beta_ddot_rad_s2": 0.0}
    params = [(d, n, u, real_vals[n], desc) for d, n, u, desc in SAMPLED_PARAMETERS]
    ints = {"interpolation": 1, "seed": int(scn.seed) & 0x7FFFFFFF, "timer_bits": int(spec0.timer_bits),
            "mbc_azimuth": 0, "start_locked": int(bool(scn.clock.start_locked))}
    variables = _variables(params=params, int_params=_int_params("sampled", ints), blades=blades, n_rotor=n_rotor,
                           sampled=True, mbc=mbc)
    prov = {"scenario": scn.name, "kind": "sampled", "samples_per_rev": scn.clock.samples_per_rev,
            "run_duration_s": scn.duration_s, "observer_mode": scn.observer.mode,
            "pattern": "median over the run's locked frames with a valid estimate, per sample index in the rev",
            "latency_s": {str(b): lat[i].tolist() for i, b in enumerate(blades)},
            "sample_offset_s": {str(b): off[i].tolist() for i, b in enumerate(blades)},
            "hub_busy_s": busy.tolist()}
    return FmuSpec(kind="sampled", model_identifier=identifier or model_identifier(scn.name, "sampled"),
                   model_name=f"{scn.name} estimator, sampled data system",
                   description=f"Rotor-state estimator of {scn.name} as its data system: the hub clock locked to "
                               f"the 1/rev pulse ({scn.clock.samples_per_rev} samples/rev), the timeline's latency "
                               "of each sample, the complementary filter at the measured interval and speed, the "
                               "hold",
                   blades=blades, n_rotor_blades=n_rotor, has_mbc=mbc, samples_per_rev=scn.clock.samples_per_rev,
                   variables=variables, sample_offset_s=off, latency_s=lat, hub_busy_s=busy, provenance=prov)
