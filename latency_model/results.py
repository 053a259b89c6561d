"""The result of a run: per-frame table, summary, and the files they are written to."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from .closed_form import critical_path_byte_times, cycle_times
from .records import frames_table


def _stats(x: pd.Series, keys=("mean", "min", "max", "p99")) -> dict:
    x = x.dropna().to_numpy(dtype=float)
    if x.size == 0:
        return {k: None for k in keys}
    out = {}
    for k in keys:
        if k == "p99":
            out[k] = float(np.percentile(x, 99))
        else:
            out[k] = float(getattr(np, k)(x))
    return out


def _link_utilization(log, t_end_s: float) -> float:
    if t_end_s <= 0:
        return 0.0
    busy = 0.0
    for tx in log:
        if tx.first_start_s >= t_end_s:
            continue
        b = tx.link.timing.byte_s
        busy += len(tx.data) * b
    return busy / t_end_s


def three_slacks(frames: pd.DataFrame) -> dict:
    """The smallest slack of each timing figure, over the frames that have a next trigger [s].

    For a taken frame k and the next trigger k+1 (taken or skipped) of the run:

    * ``hub``: trigger k+1 minus the instant the hub was free of frame k (``hub_done_s``).
      Negative exactly when trigger k+1 was an overrun: the hub skips a trigger that
      finds it busy (a hub free at the very instant of the trigger is a tie, 0).
    * ``cycle``: trigger k+1 minus frame k's last byte at the host (``host_frame_s``). It
      can be negative without an overrun: the next hub packet is not ready until the
      hub's A/D and packet build are done.
    * ``latency``: trigger k+1 minus frame k's estimate being available (``estimate_s``).

    None when no frame has a next trigger.
    """
    trig = frames["trigger_s"].to_numpy(dtype=float)
    nxt = np.append(trig[1:], np.nan)
    taken = ~frames["skipped"].to_numpy(dtype=bool)
    out = {}
    for key, col in (("hub", "hub_done_s"), ("cycle", "host_frame_s"), ("latency", "estimate_s")):
        v = (nxt - frames[col].to_numpy(dtype=float))[taken]
        v = v[np.isfinite(v)]
        out[key] = float(v.min()) if v.size else None
    return out


def summarize(model, frames: pd.DataFrame) -> dict:
    """The run's summary (plain JSON types). See the README for every key."""
    scn = model.scenario
    taken = frames[~frames["skipped"]]
    trig = frames["trigger_s"].to_numpy()
    if trig.size >= 2:
        frame_period = float(np.median(np.diff(trig)))
        frame_period_min = float(np.min(np.diff(trig)))
    else:
        frame_period = frame_period_min = scn.nominal_frame_period_s
    n_boards = len(model.board_layouts)
    slip_bytes = model.hub_layout.n_bytes + sum(lay.n_bytes for lay in model.board_layouts)
    bus_bytes = scn.packets.command_bytes * (1 + n_boards) + sum(lay.n_bytes for lay in model.board_layouts)
    sr_bits = model.slipring_timing.bits_per_byte
    samples_per_s = 1.0 / frame_period if frame_period > 0 and math.isfinite(frame_period) else 0.0
    cycle = _stats(taken["cycle_s"], ("mean", "max"))
    latency = _stats(taken["latency_s"])
    hub_busy = _stats(taken["hub_done_s"] - taken["trigger_s"], ("mean", "max"))
    slacks = three_slacks(frames)
    cp = model.cycle_params()
    closed = cycle_times(cp)
    from .budget.analytic import limits as steady_limits

    limits = steady_limits(model)
    cp_ideal = type(cp)(**ideal_params(cp))
    ideal = cycle_times(cp_ideal)
    adcs = [model.hub_adc] + list(model.board_adcs)
    names = ["hub"] + [b.name for b in scn.boards]
    board_age = {}
    for j, name in enumerate(names):
        col = f"adc_{name}_0_s"
        board_age[name] = _stats(taken[col] - taken["trigger_s"], ("mean", "max"))["mean"]

    def baud(lt):
        return {"requested": lt.baud.requested_baud, "actual": lt.baud.actual_baud,
                "error": lt.baud.error, "brg": lt.baud.brg, "brgh": lt.baud.brgh,
                "bits_per_byte": lt.bits_per_byte, "byte_s": lt.byte_s}

    same_baud = model.databus_timing.byte_s == model.slipring_timing.byte_s
    return {
        "scenario_name": scn.name,
        "seed": scn.seed,
        "duration_s": scn.duration_s,
        "frame_period_s": frame_period,
        "frame_period_min_s": frame_period_min,
        "samples_per_s": samples_per_s,
        "triggers": int(len(frames)),
        "frames": int(len(taken)),
        "frames_complete": int(taken["host_frame_s"].notna().sum()),
        "overruns": int(frames["skipped"].sum()),
        "bytes_per_frame": {"slipring": slip_bytes, "databus": bus_bytes},
        "slipring_bitrate_bps": slip_bytes * sr_bits * samples_per_s,
        "hub_busy_s": hub_busy,
        "hub_slack_s": slacks["hub"],
        "cycle_s": cycle,
        "cycle_slack_s": slacks["cycle"],
        "latency_s": latency,
        "latency_slack_s": slacks["latency"],
        "slack_s": slacks["hub"],
        "adc_skew_s": max(a.skew_s for a in adcs),
        "adc_start_after_trigger_s": board_age,
        "utilization": {"databus": _link_utilization(model.databus.log, scn.duration_s),
                        "slipring": _link_utilization(model.slipring.log, scn.duration_s)},
        "baud_actual": {"databus": baud(model.databus_timing), "slipring": baud(model.slipring_timing)},
        "critical_path": {
            "byte_times": critical_path_byte_times(model.hub_layout.n_bytes, scn.packets.command_bytes,
                                                   [lay.n_bytes for lay in model.board_layouts])
            if same_baud else None,
            "closed_form_cycle_s": closed.cycle_s,
            "wire_bound_cycle_s": ideal.cycle_s,
            # The same numbers as ``limits`` (and as ``latency-model budget``).
            "min_baud_bps": limits["min_baud_bps"],
            "min_baud_ideal_bps": limits["min_baud_ideal_bps"],
            "max_samples_per_rev": limits["max_samples_per_rev"],
        },
        "limits": limits,
        "faults": {
            "collisions": len(model.databus.collisions),
            "reply_timeouts": int(model.hub.timeouts),
            "frames_incomplete": int(model.host.frames_incomplete),
            "bad_packets": int(model.host.bad_packets),
            "short_revs": int(model.clock.short_revs),
            "lost_pulses": int(model.clock.lost_edges),
        },
        "bytes": {"slipring_sent": model.slipring.bytes_sent, "databus_sent": model.databus.bytes_sent,
                  "host": model.host.accounting},
        "scenario": scn.model_dump(mode="json"),
    }


def delay_analysis(result, scn):
    """The run's :class:`~latency_model.delay.report.DelayReport`, or the reason there is none."""
    from .delay.analysis import analyze
    from .delay.plant import plant_responses

    if result.traces is None or result.traces["beta_hat_rad"].notna().sum() < 64:
        return None, "fewer than 64 estimates: nothing to fit"
    try:
        report = analyze(result, scn.delay.crossover_hz)
    except ValueError as err:
        return None, str(err)
    try:
        plant = plant_responses(result)
    except ValueError as err:  # pragma: no cover - a run with no chirp content
        plant = {"error": str(err)}
    return report.with_plant(plant), None


def ideal_params(cp) -> dict:
    """CycleParams fields with every processing latency zeroed."""
    return {**cp.__dict__, "isr_latency_s": 0.0, "packet_build_s": 0.0, "command_handling_s": 0.0,
            "turnaround_s": 0.0, "relay_latency_s": 0.0, "rx_latency_s": 0.0, "compute_s": 0.0}


@dataclass
class RunResult:
    """What a run returns.

    Attributes
    ----------
    frames : pandas.DataFrame
        One row per trigger (see :func:`latency_model.records.frames_table`).
    summary : dict
        Plain-JSON summary (``summary.json``).
    model : Model or None
        The components, for timing diagrams and invariant checks (not pickled to workers).
    """

    frames: pd.DataFrame
    summary: dict
    model: object = field(default=None, repr=False)
    traces: pd.DataFrame | None = None
    #: The delay analysis (:class:`~latency_model.delay.report.DelayReport`), physics runs only.
    delay: object | None = field(default=None, repr=False)

    @classmethod
    def from_model(cls, model) -> "RunResult":
        scn = model.scenario
        names = ["hub"] + [b.name for b in scn.boards]
        offsets = [model.hub_adc.offsets_s] + [a.offsets_s for a in model.board_adcs]
        frames = frames_table(model.records, names, offsets, [b.name for b in scn.boards])
        summary = summarize(model, frames)
        traces = None
        if model.observer is not None:
            from .physics.report import physics_summary, traces_table
            traces = traces_table(model, frames)
            summary.update(physics_summary(model, traces))
            result = cls(frames, summary, model, traces)
            result.delay, why = delay_analysis(result, model.scenario)
            if result.delay is not None:
                summary.update(result.delay.summary())
            else:
                summary.update({"equivalent_delay_s": None, "recommended": None, "delay_fit": {"error": why}})
            summary["scenario"] = summary.pop("scenario")
            return result
        return cls(frames, summary, model, traces)

    def transmissions(self) -> pd.DataFrame:
        """Every block on every link: link, talker, kind, frame, start, end, bytes, corrupted."""
        rows = []
        for link in (self.model.databus, self.model.slipring):
            for tx in link.log:
                rows.append((link.name, tx.talker, tx.kind, getattr(tx.tag, "frame", -1),
                             tx.first_start_s, tx.last_end_s, len(tx.data), tx.corrupted))
        return pd.DataFrame(rows, columns=["link", "talker", "kind", "frame", "start_s", "end_s",
                                           "n_bytes", "corrupted"])

    def write(self, out_dir, *, plots: bool = True) -> list[Path]:
        """Write ``summary.json``, ``frames.csv`` and ``timeline.png`` into ``out_dir``."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        written = []
        p = out / "summary.json"
        p.write_text(json.dumps(clean_json(self.summary), indent=2, default=_json_default) + "\n")
        written.append(p)
        p = out / "frames.csv"
        self.frames.to_csv(p, index=False, float_format="%.9g")
        written.append(p)
        if self.traces is not None:
            p = out / "traces.csv"
            self.traces.to_csv(p, index=False, float_format="%.10g")
            written.append(p)
        if plots and self.model is not None:
            from .plots import delay_pngs, physics_pngs, timeline_png
            written.append(timeline_png(self, out / "timeline.png"))
            if self.traces is not None and not self.traces.empty:
                written.extend(physics_pngs(self, out))
            if self.delay is not None:
                written.extend(delay_pngs(self, out))
        return written


def clean_json(o):
    """A copy with non-finite floats as None (JSON has no inf or NaN)."""
    if isinstance(o, dict):
        return {k: clean_json(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [clean_json(v) for v in o]
    if isinstance(o, (float, np.floating)):
        return float(o) if math.isfinite(o) else None
    return o


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, float) and not math.isfinite(o):
        return None
    raise TypeError(type(o).__name__)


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
        lines.append(f"OVERRUN         {s['overruns']} of {s['triggers']} triggers skipped: the cycle "
                     f"(max {f(s['cycle_s']['max'])}) does not fit the frame ({f(s['frame_period_s'])})")
    fl = s["faults"]
    if any(fl.values()):
        lines.append("faults          " + ", ".join(f"{k} {v}" for k, v in fl.items() if v))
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
    if s.get("equivalent_delay_s"):
        lines.append("")
        lines.append(format_delay_table([delay_row(s)]))
    elif "delay_fit" in s and s["delay_fit"] and "error" in s["delay_fit"]:
        lines.append(f"delay           not fitted: {s['delay_fit']['error']}")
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


#: Delay-table columns, in order, with their units.
ROW_KEYS = ["frame_period_s", "cycle_max_s", "slack_s", "overruns", "latency_mean_s", "latency_max_s",
            "latency_jitter_s", "tau_time_domain_s", "tau_frequency_domain_s", "tau_xcorr_s", "tau_sigma_s",
            "tau_sigma_time_domain_s",
            "loes_K", "loes_tau_s", "loes_T_s", "cost_pure_delay", "cost_loes", "rel_rms_pure_delay",
            "rel_rms_loes", "phase_loss_1rev_deg", "phase_loss_2rev_deg", "pade_order"]


def delay_row(s: dict, varied: dict | None = None) -> dict:
    """One delay-table row from a summary: the varied keys, then :data:`ROW_KEYS`."""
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
    if "error" in df:
        row["error"] = df["error"]
    return row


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
