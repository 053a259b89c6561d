"""Terminal text: the run's summary and the delay table (computing lives elsewhere)."""

from __future__ import annotations

import math

from latency_model.results.table import delay_row


def format_summary(s: dict) -> str:
    """A readable text summary for the terminal."""
    us = 1e6

    def f(x, scale=us, unit="us", nd=1):
        return "n/a" if x is None else f"{x * scale:.{nd}f} {unit}"

    b = s["baud_actual"]
    cp = s["critical_path"]
    lines = [
        f"scenario        {s['scenario_name']}  (seed {s['seed']}, {s['duration_s']:g} s simulated)",
        f"frame period    {f(s['frame_period_s'], 1e3, 'ms', 4)}   ({s['samples_per_s']:.1f} samples/s)",
        f"frames          {s['frames']} taken, {s['overruns']} overruns (triggers skipped), "
        f"{s['frames_complete']} complete at the host",
        f"bytes/frame     slipring {s['bytes_per_frame']['slipring']}, databus {s['bytes_per_frame']['databus']}"
        f"   -> slipring {s['slipring_bitrate_bps'] / 1e3:.1f} kbit/s",
        f"baud            databus {b['databus']['actual']:.1f} ({b['databus']['error'] * 100:+.2f} %), "
        f"slipring {b['slipring']['actual']:.1f} ({b['slipring']['error'] * 100:+.2f} %)",
        f"hub busy        mean {f(s['hub_busy_s']['mean'])}, max {f(s['hub_busy_s']['max'])}   "
        f"hub slack {f(s['hub_slack_s'])} (negative: overruns)",
        f"cycle           mean {f(s['cycle_s']['mean'])}, max {f(s['cycle_s']['max'])}   "
        f"cycle slack {f(s['cycle_slack_s'])} (last byte at the host)",
        f"latency         mean {f(s['latency_s']['mean'])}, min {f(s['latency_s']['min'])}, "
        f"max {f(s['latency_s']['max'])}, p99 {f(s['latency_s']['p99'])}   "
        f"latency slack {f(s['latency_slack_s'])}",
        f"A/D skew        {f(s['adc_skew_s'], us, 'us', 3)} (largest first-to-last spread on a board)",
        f"utilization     databus {s['utilization']['databus'] * 100:.1f} %, "
        f"slipring {s['utilization']['slipring'] * 100:.1f} %",
        f"critical path   {cp['byte_times'] if cp['byte_times'] is not None else 'n/a'} byte times; "
        f"wire bound {f(cp['wire_bound_cycle_s'])}",
        _format_limits(s["limits"]),
    ]
    if s["overruns"]:
        busy = (s.get("hub_busy_s") or {}).get("max")
        lines.append(f"OVERRUN         {s['overruns']} of {s['triggers']} triggers skipped: the hub's cycle "
                     f"(busy up to {f(busy)}) does not fit the frame ({f(s['frame_period_s'])})"
                     + (f"; {s['timeouts']} reply timeouts" if s.get("timeouts") else ""))
    fl = s["faults"]
    if any(v for k, v in fl.items() if k != "line"):
        lines.append("faults          " + ", ".join(f"{k} {v}" for k, v in fl.items() if v and k != "line"))
    inj = s.get("injected_faults")
    if inj:
        lines.append(f"injected        {len(inj)} fault(s): "
                     + ", ".join(f"{f['kind']} on {f['target']} from {f['start_s']:g} s" for f in inj[:4])
                     + (f" and {len(inj) - 4} more" if len(inj) > 4 else ""))
    b = s.get("bytes") or {}
    if inj or b.get("rejected") or b.get("dropped"):
        lines.append(f"bytes           sent {b.get('sent')}, inserted {b.get('inserted', 0)}, delivered "
                     f"{b.get('delivered')}, rejected {b.get('rejected')}, dropped {b.get('dropped')}, in flight "
                     f"{b.get('in_flight')}: {'balanced' if b.get('balanced') else 'NOT BALANCED'}")
    es = (s.get("estimate_status") or {}).get("counts") or {}
    if any(v for k, v in es.items() if k != "valid"):
        lines.append("estimate status " + ", ".join(f"{k} {v}" for k, v in es.items() if v)
                     + " (updates; see summary.estimate_status)")
    def num(v, spec):
        return "n/a" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, spec)

    if s.get("estimate") and s.get("reconstruction"):
        e, rc = s["estimate"], s["reconstruction"]
        lines.append(f"reconstruction  R2 {num(rc['r2'], '.5f')}, slope {num(rc['slope'], '.4f')}, "
                     f"RMS {num(rc['rms_error_rad'], '.2e')} rad")
        lines.append(f"estimate        R2 {num(e['r2'], '.5f')}, slope {num(e['slope'], '.4f')}, "
                     f"RMS {num(e['rms_error_rad'], '.2e')} rad, start-up transient "
                     f"{num(e['transient_s'] * 1e3 if e['transient_s'] is not None else None, '.0f')} ms")
    if s.get("observer"):
        ob = s["observer"]
        lines.append(f"observer        K1 = {ob['k1_per_rev']:g} Omega, K2 = {ob['k2_per_rev']:g} Omega: damping ratio "
                     f"{ob['damping_ratio']:.3f} (critically damped: K1 = 2 Omega, K2 = Omega)")
    if s.get("recommended"):
        lines.append("")
        lines.extend(format_recommended(s))
        lines.append("")
        # The terminal row leaves out the long text (the reason is printed above it).
        row = {k: v for k, v in delay_row(s).items() if k != "recommended_reason"}
        lines.append(format_delay_table([row]))
    elif "delay_fit" in s and s["delay_fit"] and "error" in s["delay_fit"]:
        err = s["delay_fit"]["error"]
        lines.append(f"delay           {err}" if err.startswith("not identifiable") else f"delay           not fitted: {err}")
        lines.append("                (no equivalent model: nothing to use in a simulation)")
    for w in s.get("warnings") or []:  # start-up and overrun flags
        lines.append(f"WARNING         {w}")
    return "\n".join(lines)


def _format_limits(lim: dict) -> str:
    """The steady-state limits line (the numbers ``latency-model budget`` finds)."""
    def kb(x):
        return "n/a" if x is None else f"{x / 1e3:.1f} kbaud"

    ach = lim["min_achievable_baud"]
    a = "n/a" if ach is None else (f"{ach['baud'] / 1e3:.1f} kbaud" +
                                   (f" (BRG {ach['brg']}, BRGH {ach['brgh']})" if ach["brg"] is not None else ""))
    mr = lim["max_rpm"]
    return (f"limits          at {lim['rpm']:g} rpm: min baud {kb(lim['min_baud_bps'])} "
            f"(ideal firmware {kb(lim['min_baud_ideal_bps'])}), achievable {a}; "
            f"max {lim['max_samples_per_rev']} samples/rev at this baud; rpm {lim['min_rpm']:.1f} "
            f"(clock lock) to {'n/a' if mr is None else f'{mr:.1f}'}")


def format_recommended(s: dict) -> list[str]:
    """The lines that tell a control designer which equivalent model to use, first."""
    us = 1e6
    r = s["recommended"]
    ed = s["equivalent_delay_s"]
    b = r["breakdown_s"]
    sim = r["for_simulation"]
    model = (f"K e^(-tau s): K = {r['K']:.4f}, tau = {r['tau_s'] * us:.1f} +/- {r['sigma_s'] * us:.1f} us"
             if r["kind"] == "pure_delay" else
             f"K e^(-tau s)/(T s + 1): K = {r['K']:.4f}, tau = {r['tau_s'] * us:.1f} +/- {r['sigma_s'] * us:.1f} us, "
             f"T = {r['T_s'] * us:.1f} us")
    lo = s["loes"]
    cr = lo.get("sigma") or lo["cramer_rao"]
    names = {"adc_sample_age_s": "A/D age", "transport_s": "transport", "compute_s": "compute", "hold_s": "hold",
             "observer_s": "observer", "sensor_s": "sensors"}
    parts = " + ".join(f"{names[k]} {b[k] * us:.1f}" for k in names)
    total = sum(b[k] for k in names)
    sig = s.get("delay_sigma_components_s") or {}

    def m(k):
        return f"{ed[k] * us:.1f} +/- {sig[k]['total'] * us:.1f}" if k in sig else f"{ed[k] * us:.1f}"

    return [
        f"EQUIVALENT MODEL for your simulation: {'pure delay' if r['kind'] == 'pure_delay' else 'LOES'}, {model}",
        f"  holds over      {r['band_hz'][0]:.2g}-{r['band_hz'][1]:.3g} Hz (coherence >= 0.6); tau from the "
        f"{r.get('method', 'frequency_domain').replace('_', '-')} fit",
        f"  why             {r['reason']}",
        f"  continuous sim  tau = {sim['continuous']['tau_s'] * us:.1f} us: {sim['continuous']['use']} (hold included)",
        f"  discrete law    tau = {sim['discrete']['tau_s'] * us:.1f} us: {sim['discrete']['use']} "
        f"(hold excluded: do not add it twice)",
        f"  breakdown       {parts} = {total * us:.1f} us (residual {b['residual_s'] * us:+.1f} us)",
        f"  cross-check     time domain {m('time_domain')}, frequency domain {m('frequency_domain')}, "
        f"xcorr {m('xcorr')} us (spread {ed['methods_spread'] * 100:.1f} %)",
        f"  LOES            K {lo['K']:.4f}, tau {lo['tau_s'] * us:.1f} +/- {cr['tau_s'] * us:.1f} us, "
        f"T {lo['T_s'] * us:.1f} +/- {cr['T_s'] * us:.1f} us, cost {lo['cost']:.3g}"
        + ("" if lo["identifiable"] else f" ({lo['note']})"),
    ]


def format_delay_table(rows: list[dict]) -> str:
    """A fixed-width text table of delay rows (times in microseconds)."""
    if not rows:
        return "(no rows)"
    keys = list(rows[0].keys())

    def cell(k, v):
        if v is None or (isinstance(v, float) and not math.isfinite(v)):
            return "-"
        if k.endswith("_s") and isinstance(v, (int, float)):
            return f"{v * 1e6:.1f}"
        if isinstance(v, float):
            return f"{v:.4g}"
        return str(v)

    heads = [k[:-2] + "_us" if k.endswith("_s") else k for k in keys]
    cells = [[cell(k, r.get(k)) for k in keys] for r in rows]
    widths = [max(len(h), *(len(c[i]) for c in cells)) for i, h in enumerate(heads)]
    out = ["delay table (times in us)"]
    for i in range(0, len(keys), 8):
        sl = slice(i, i + 8)
        out.append("  ".join(h.rjust(w) for h, w in zip(heads[sl], widths[sl])))
        for c in cells:
            out.append("  ".join(v.rjust(w) for v, w in zip(c[sl], widths[sl])))
    return "\n".join(out)
