"""The delay table's schema: one row per run, its columns and their units."""

from __future__ import annotations

import math

from latency_model.results.loop import loop_columns

#: Delay-table columns, in order; the unit is in the name (``_s`` [s], ``_hz`` [Hz], ``_deg`` [deg],
#: none [-]).
ROW_KEYS = ["frame_period_s", "cycle_max_s", "slack_s", "overruns", "latency_mean_s", "latency_max_s",
            "latency_jitter_s", "tau_time_domain_s", "tau_frequency_domain_s", "tau_xcorr_s", "tau_sigma_s",
            "tau_sigma_time_domain_s",
            "loes_K", "loes_tau_s", "loes_T_s", "cost_pure_delay", "cost_loes", "rel_rms_pure_delay",
            "rel_rms_loes", "phase_loss_1rev_deg", "phase_loss_2rev_deg", "pade_order",
            "recommended_model", "recommended_tau_s", "recommended_sigma_s", "recommended_K", "recommended_T_s",
            "recommended_discrete_tau_s", "recommended_band_lo_hz", "recommended_band_hi_hz", "recommended_reason",
            "rev_hz", "loes_T_identifiable",
            "tpp_tau_s", "tpp_coupling_deg", "tpp_tau_compensated_s", "tpp_coupling_compensated_deg",
            *[f"pade_num_{i}" for i in range(4)], *[f"pade_den_{i}" for i in range(4)]]


def delay_row(s: dict, varied: dict | None = None) -> dict:
    """One delay-table row from a summary: the varied keys, then :data:`ROW_KEYS`.

    Parameters
    ----------
    s : dict
        A run's summary (:func:`latency_model.results.timing.summarize`, with the delay
        entries of a physics run when there are any; without them those cells are None).
    varied : dict or None
        The settings a sweep varied for this run, put first (e.g. ``{"uart.baud": ...}``);
        None: none.

    Returns
    -------
    dict
        ``varied``, then :data:`ROW_KEYS` (times [s], Padé coefficients NaN past the
        chosen order), then the closed-loop columns when the scenario closes the loop,
        and ``error`` when the delay fit failed.
    """
    row = dict(varied or {})
    lat = s["latency_s"]
    ed = s.get("equivalent_delay_s") or {}
    df = s.get("delay_fit") or {}
    lo = s.get("loes") or {}
    pl = s.get("phase_loss_deg") or {}
    rel = df.get("relative_rms_error") or {}
    row.update({
        "frame_period_s": s["frame_period_s"], "cycle_max_s": s["cycle_s"]["max"], "slack_s": s["slack_s"],
        "overruns": s["overruns"], "latency_mean_s": lat["mean"], "latency_max_s": lat["max"],
        "latency_jitter_s": (lat["max"] - lat["min"]) if lat["max"] is not None else None,
        "tau_time_domain_s": ed.get("time_domain"), "tau_frequency_domain_s": ed.get("frequency_domain"),
        "tau_xcorr_s": ed.get("xcorr"), "tau_sigma_s": ed.get("sigma"),
        "tau_sigma_time_domain_s": ed.get("sigma_time_domain"),
        "loes_K": lo.get("K"), "loes_tau_s": lo.get("tau_s"), "loes_T_s": lo.get("T_s"),
        "cost_pure_delay": df.get("cost_pure_delay"), "cost_loes": df.get("cost_loes"),
        "rel_rms_pure_delay": rel.get("pure_delay"), "rel_rms_loes": rel.get("loes"),
        "phase_loss_1rev_deg": pl.get("1/rev"), "phase_loss_2rev_deg": pl.get("2/rev"),
        "pade_order": (s.get("pade") or {}).get("lowest_order_within_1deg_to_2rev"),
    })
    rec = s.get("recommended") or {}
    sim = rec.get("for_simulation") or {}
    row.update({"recommended_model": rec.get("kind", ""), "recommended_tau_s": rec.get("tau_s"),
                "recommended_sigma_s": rec.get("sigma_s"), "recommended_K": rec.get("K"),
                "recommended_T_s": rec.get("T_s"),
                "recommended_discrete_tau_s": (sim.get("discrete") or {}).get("tau_s"),
                "recommended_band_lo_hz": (rec.get("band_hz") or [None, None])[0],
                "recommended_band_hi_hz": (rec.get("band_hz") or [None, None])[1],
                "recommended_reason": rec.get("reason", ""), "rev_hz": df.get("rev_hz"),
                "loes_T_identifiable": lo.get("identifiable")})
    # The multiblade (tip-path-plane) equivalent, with two or more instrumented blades: the
    # 2×2 fixed-frame model's delay and coupling, at the instant of use and compensated.
    mb = s.get("multiblade") or {}
    eq, eqc = mb.get("equivalent") or {}, mb.get("equivalent_compensated") or {}
    row.update({"tpp_tau_s": eq.get("tau_s"), "tpp_coupling_deg": eq.get("coupling_deg"),
                "tpp_tau_compensated_s": eqc.get("tau_s"), "tpp_coupling_compensated_deg": eqc.get("coupling_deg")})
    # Padé coefficients of the chosen order (descending powers of s; NaN past the order).
    pade = s.get("pade") or {}
    n = pade.get("lowest_order_within_1deg_to_2rev")
    coef = (pade.get("orders") or {}).get(n) or (pade.get("orders") or {}).get(str(n)) or {}
    for key in ("num", "den"):
        vals = list(coef.get(key) or [])
        for i in range(4):
            row[f"pade_{key}_{i}"] = vals[i] if i < len(vals) else math.nan
    # Closed-loop columns, only when the scenario closes the loop: the linear
    # prediction with the recommended model (latency_model.results.loop).

    row.update(loop_columns(s))
    if "error" in df:
        row["error"] = df["error"]
    return row
