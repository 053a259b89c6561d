"""``latency-model export-fmu``: run a scenario and write its estimator as an FMU.

``equivalent`` needs the delay fit, so the scenario runs for its ``duration_s``; ``sampled`` needs the pattern
of a rev and the observer's settings, so a run of :data:`SAMPLED_RUN_S` (or the scenario's duration, if shorter)
is enough.
"""

from __future__ import annotations

from latency_model.errors import ScenarioError
from latency_model.fmu.spec import KINDS, FmuSpec, equivalent_spec, sampled_spec
from latency_model.fmu.writer import FmuFile, write_fmu
from latency_model.results.run import run
from latency_model.scenario import resolve

#: Simulated time of the run a sampled FMU is read from [s]: several revs at any rotor speed the model allows.
SAMPLED_RUN_S = 2.0


def fmu_spec(scenario, *, kind: str, overrides: dict | None = None, duration_s: float | None = None) -> FmuSpec:
    """Run ``scenario`` and describe the FMU of ``kind``.

    Parameters
    ----------
    scenario : Scenario, dict, str or Path
        The scenario (a TOML file).
    kind : {"equivalent", "sampled"}
        The FMU kind.
    overrides : dict, optional
        Dotted keys to set (``--set``).
    duration_s : float, optional
        Simulated time [s]; default the scenario's (``equivalent``) or :data:`SAMPLED_RUN_S` at most
        (``sampled``).

    Returns
    -------
    FmuSpec

    Raises
    ------
    ScenarioError
        A bad kind or scenario, or one the kind cannot export (the reason named).
    """
    if kind not in KINDS:
        raise ScenarioError([f"--kind = {kind!r}: allowed {', '.join(map(repr, KINDS))}"])
    scn = resolve(scenario, overrides or {}, duration_s)
    if not scn.flap.enabled:
        raise ScenarioError(["flap.enabled = false: an FMU of the estimator needs the flap model and its "
                             "observer; set flap.enabled = true"])
    if kind == "sampled" and duration_s is None and scn.duration_s > SAMPLED_RUN_S:
        scn = resolve(scn, {"duration_s": SAMPLED_RUN_S})
    result = run(scn)
    return equivalent_spec(result) if kind == "equivalent" else sampled_spec(result)


def export_fmu(scenario, out_dir, *, kind: str = "equivalent", overrides: dict | None = None,
               duration_s: float | None = None, build: bool = True) -> tuple[FmuSpec, FmuFile]:
    """Run ``scenario`` and write ``<out_dir>/<scenario name>_<kind>.fmu``.

    Parameters
    ----------
    scenario : Scenario, dict, str or Path
        The scenario.
    out_dir : str or path-like
        Directory for the ``.fmu``.
    kind : {"equivalent", "sampled"}
        The FMU kind.
    overrides : dict, optional
        Dotted keys to set.
    duration_s : float, optional
        Simulated time of the run it is read from [s] (see :func:`fmu_spec`).
    build : bool
        Build the binary with the system C compiler (a sources-only FMU without one).

    Returns
    -------
    (FmuSpec, FmuFile)
    """
    spec = fmu_spec(scenario, kind=kind, overrides=overrides, duration_s=duration_s)
    return spec, write_fmu(spec, out_dir, build=build)
