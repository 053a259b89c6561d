"""Closed-loop columns of a delay-table or sweep row: what the data system
costs the scenario's feedback law, predicted by the linear loop with the run's recommended
equivalent model.

Computed only when the run's scenario has ``control.enabled = true`` (every other table is
unchanged), from the run's summary alone (its ``scenario``, ``recommended`` and, for the
tip-path-plane law, ``multiblade`` entries): no discrete-event bisection, so a sweep point
costs about a second more. The discrete-event limit (``latency-model loop``) agrees with these
predictions within 0–3.3 % on the paper's rig and 2–3 % on the four-blade TPP rig (README);
it is a prediction, not a measurement, and the column ``loop_source`` says so.

Columns (:data:`LOOP_COLUMNS`):

* ``loop_g_max_ideal``, ``loop_g_max``: the largest stable loop gain g [-], without a data
  system and with the recommended model; ``loop_g_max_fraction`` = their ratio [-];
* ``loop_phase_margin_ideal_deg``, ``loop_phase_margin_deg``: phase margins at the design
  gain ``control.gain`` [deg]; ``loop_phase_margin_lost_deg``, their difference [deg];
* ``loop_damping_at_half_limit``: damping ratio [-] of the mode that goes unstable
  (``loop_limit_mode``), with the recommended model, at half its g_max;
* ``loop_model``: the data-system model used (``pure_delay``, ``loes``, ``multiblade_2x2``);
  ``loop_source``: ``"linear, recommended model"``.

The recommended model carries the known delay after the estimate as well (the law's compute
time, and half a control frame with ``control.update = "frame"``:
:func:`~latency_model.control.linear.data_system.delay_after_estimate_s`), as the loop study's do.
"""

from __future__ import annotations

import math

from latency_model.control.linear import (
    ActuatorSpec,
    DataSystem,
    IndividualBladeLaw,
    TppLaw,
    blade_flap_plant,
    build_loop,
    closed_loop_poles,
    margins,
    multiblade_flap_plant,
    stable_gain_limit,
)
from latency_model.control.linear.analysis import limit_mode
from latency_model.control.linear.data_system import LOES_MIN_T_S, delay_after_estimate_s
from latency_model.physics.flap import FlapCoefficients

#: The closed-loop columns, in order (appended to a row only with ``control.enabled``).
LOOP_COLUMNS = ("loop_g_max_ideal", "loop_g_max", "loop_g_max_fraction", "loop_phase_margin_ideal_deg",
                "loop_phase_margin_deg", "loop_phase_margin_lost_deg", "loop_damping_at_half_limit",
                "loop_limit_mode", "loop_model", "loop_source")


def _finite(v):
    return float(v) if v is not None and math.isfinite(v) else None


def loop_columns(s: dict) -> dict:
    """The :data:`LOOP_COLUMNS` of a run's summary ``s``; ``{}`` when its scenario has no
    enabled ``[control]`` section, and ``None`` values (with ``loop_error``) when the run has no
    recommended model to predict with."""
    scn = s.get("scenario") or {}
    c = scn.get("control") or {}
    if not c.get("enabled"):
        return {}
    out = dict.fromkeys(LOOP_COLUMNS)
    out["loop_source"] = "linear, recommended model"
    try:
        loops = _loops(s, scn, c)
    except (ValueError, KeyError, TypeError) as err:
        out["loop_error"] = str(err)
        return out

    ideal, rec, kind = loops
    gi, gr = stable_gain_limit(ideal).g_max, stable_gain_limit(rec).g_max
    pmi = _finite(margins(ideal, c["gain"]).phase_margin_deg)
    pmr = _finite(margins(rec, c["gain"]).phase_margin_deg)
    out.update({"loop_g_max_ideal": _finite(gi), "loop_g_max": _finite(gr),
                "loop_g_max_fraction": _finite(gr / gi) if math.isfinite(gi) else None,
                "loop_phase_margin_ideal_deg": pmi, "loop_phase_margin_deg": pmr,
                "loop_phase_margin_lost_deg": (pmi - pmr) if pmi is not None and pmr is not None else None,
                "loop_model": kind})
    if math.isfinite(gr):
        mode = limit_mode(rec, gr)
        out["loop_limit_mode"] = mode
        out["loop_damping_at_half_limit"] = closed_loop_poles(rec, 0.5 * gr).mode(mode).damping_ratio
    return out


def _loops(s, scn, c):
    """(ideal loop, recommended loop, model kind) from the summary's scenario and fits."""

    r = scn["rotor"]
    rpm = r["rpm_profile"][0][1] if r.get("rpm_profile") else r["rpm"]
    omega = 2 * math.pi * rpm / 60.0
    coeffs = FlapCoefficients(r["hinge_offset_in"], r["radius_in"], r["lock_number"], r["gravity"])
    a = c["actuator"]
    act = ActuatorSpec(order=a["order"], bandwidth_hz=a["bandwidth_hz"], damping_ratio=a["damping_ratio"],
                       rate_limit_deg_s=a["rate_limit_deg_s"], position_limit_deg=a["position_limit_deg"])
    rec = s.get("recommended")
    if not rec:
        raise ValueError("the run has no recommended equivalent model (no delay fit)")
    if c["law"] == "tpp":
        kt = c.get("tpp_k_tilt") or [[c["k_beta"], 0.0], [0.0, c["k_beta"]]]
        kr = c.get("tpp_k_rate") or [[c["k_beta_dot"], 0.0], [0.0, c["k_beta_dot"]]]
        law = TppLaw(K=[list(kt[0]) + list(kr[0]), list(kt[1]) + list(kr[1])])
        plant = multiblade_flap_plant(coeffs, omega)
        sample = c.get("tpp_azimuth") == "sample"
        eq = (s.get("multiblade") or {}).get("equivalent_compensated" if sample else "equivalent")
        if not eq:
            raise ValueError("the run has no multiblade equivalent (summary.multiblade)")
        hold = rec["tau_s"] - rec["for_simulation"]["discrete"]["tau_s"]
        back = 0.0 if sample else math.degrees(omega * hold)  # see loop.report.multiblade_data_systems
        data = DataSystem.pure_delay(eq["tau_s"], K=eq["gain"], coupling_deg=eq["coupling_deg"] - back)
        kind = "multiblade_2x2"
    else:
        law = IndividualBladeLaw(k_beta=c["k_beta"], k_beta_dot=c["k_beta_dot"])
        plant = blade_flap_plant(coeffs, omega)
        T = rec.get("T_s")
        if rec["kind"] == "loes" and T is not None and T >= LOES_MIN_T_S:
            data = DataSystem.loes(tau_s=rec["tau_s"], T_s=T, K=rec["K"])
        else:
            data = DataSystem.pure_delay(rec["tau_s"] + (T or 0.0), K=rec["K"])
        kind = rec["kind"]
    data = data.delayed(delay_after_estimate_s(compute_s=c["compute_s"], update=c["update"],
                                               frame_rate_hz=c["frame_rate_hz"]))
    return (build_loop(plant=plant, law=law, actuator=act), build_loop(plant=plant, law=law, data=data, actuator=act),
            kind)
