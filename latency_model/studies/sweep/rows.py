"""One tidy row per sweep point: the varied keys, the summary figures and the limit columns
(and, when the scenario closes the loop, the closed-loop columns of
:mod:`latency_model.results.loop`).

Every value is a plain number, string or boolean (None where a run has none), so a row
is a JSON object on disk and a line of ``results.csv``. Units are in the names.
"""

from __future__ import annotations

import copy
import math

from latency_model.results import ROW_KEYS, delay_row
from latency_model.scenario import apply_override
from latency_model.studies.budget.search import budget

#: Timing columns, from the run's summary (see the README, "Outputs").
TIMING_COLUMNS = (
    "frame_period_s", "samples_per_s", "triggers", "frames", "overruns",
    "hub_busy_mean_s", "hub_busy_max_s", "hub_slack_s",
    "cycle_mean_s", "cycle_max_s", "cycle_slack_s",
    "latency_mean_s", "latency_min_s", "latency_max_s", "latency_p99_s", "latency_slack_s",
    "slipring_bitrate_bps", "utilization_databus", "utilization_slipring",
    "baud_actual_databus", "baud_actual_slipring", "bytes_per_frame_slipring", "bytes_per_frame_databus",
    "collisions", "reply_timeouts", "frames_incomplete", "lost_pulses",
)
#: Limit columns: the closed-form steady state every summary has (what ``run`` prints).
LIMIT_COLUMNS = (
    "limits_rpm", "min_baud_bps", "min_baud_ideal_bps", "min_achievable_baud", "min_achievable_brg",
    "min_achievable_brgh", "max_samples_per_rev", "max_rpm", "min_rpm",
    "steady_fits", "steady_binding", "steady_hub_slack_s", "steady_cycle_slack_s", "steady_carry_over_s",
)
#: With ``limits = "des"``: the discrete-event budget of the point (``latency-model budget``).
DES_COLUMNS = (
    "des_min_baud_bps", "des_min_achievable_baud", "des_max_samples_per_rev", "des_max_rpm",
    "des_binding_min_baud", "des_confirmed",
)
#: Delay columns (physics runs), the delay table's less the timing ones above.
DELAY_COLUMNS = tuple(k for k in ROW_KEYS if k not in TIMING_COLUMNS and k != "slack_s")


def timing_row(s: dict) -> dict:
    """The timing and limit columns of a summary."""
    lat, cyc, hub = s["latency_s"], s["cycle_s"], s["hub_busy_s"]
    util, ba, bpf, f = s["utilization"], s["baud_actual"], s["bytes_per_frame"], s["faults"]
    row = {
        "frame_period_s": s["frame_period_s"], "samples_per_s": s["samples_per_s"], "triggers": s["triggers"],
        "frames": s["frames"], "overruns": s["overruns"],
        "hub_busy_mean_s": hub["mean"], "hub_busy_max_s": hub["max"], "hub_slack_s": s["hub_slack_s"],
        "cycle_mean_s": cyc["mean"], "cycle_max_s": cyc["max"], "cycle_slack_s": s["cycle_slack_s"],
        "latency_mean_s": lat["mean"], "latency_min_s": lat["min"], "latency_max_s": lat["max"],
        "latency_p99_s": lat["p99"], "latency_slack_s": s["latency_slack_s"],
        "slipring_bitrate_bps": s["slipring_bitrate_bps"],
        "utilization_databus": util["databus"], "utilization_slipring": util["slipring"],
        "baud_actual_databus": ba["databus"]["actual"], "baud_actual_slipring": ba["slipring"]["actual"],
        "bytes_per_frame_slipring": bpf["slipring"], "bytes_per_frame_databus": bpf["databus"],
        "collisions": f["collisions"], "reply_timeouts": f["reply_timeouts"],
        "frames_incomplete": f["frames_incomplete"], "lost_pulses": f["lost_pulses"],
    }
    lim = s.get("limits") or {}
    ach = lim.get("min_achievable_baud") or {}
    st = lim.get("steady") or {}
    row.update({
        "limits_rpm": lim.get("rpm"), "min_baud_bps": lim.get("min_baud_bps"),
        "min_baud_ideal_bps": lim.get("min_baud_ideal_bps"), "min_achievable_baud": ach.get("baud"),
        "min_achievable_brg": ach.get("brg"), "min_achievable_brgh": ach.get("brgh"),
        "max_samples_per_rev": lim.get("max_samples_per_rev"), "max_rpm": lim.get("max_rpm"),
        "min_rpm": lim.get("min_rpm"), "steady_fits": st.get("fits"), "steady_binding": st.get("binding"),
        "steady_hub_slack_s": st.get("hub_slack_s"), "steady_cycle_slack_s": st.get("cycle_slack_s"),
        "steady_carry_over_s": st.get("carry_over_s"),
    })
    return row


def sweep_row(s: dict) -> dict:
    """Timing, limit and (when the run has a delay fit) delay columns of a summary."""
    row = timing_row(s)
    if s.get("equivalent_delay_s") is not None or s.get("delay_fit"):
        d = delay_row(s)
        row.update({k: d.get(k) for k in DELAY_COLUMNS})
        # closed-loop columns (only with control.enabled: latency_model.results.loop)
        row.update({k: v for k, v in d.items() if k.startswith("loop_")})
        if "error" in d:
            row["delay_error"] = d["error"]
    return row


def des_row(base: dict, overrides: dict) -> dict:
    """The discrete-event budget of one point (min baud, min achievable baud, max samples/rev, max rpm)."""

    b = copy.deepcopy(base)
    for k, v in overrides.items():
        apply_override(b, k, v)
    # parallel=False: a sweep point is one task of a worker, beside the others.
    rep = budget(b, ["min_baud", "min_achievable_baud", "max_samples_per_rev", "max_rpm"], standard=False,
                 parallel=False)
    lim = rep.limits
    return {
        "des_min_baud_bps": lim["min_baud"].value, "des_min_achievable_baud": lim["min_achievable_baud"].value,
        "des_max_samples_per_rev": lim["max_samples_per_rev"].value, "des_max_rpm": lim["max_rpm"].value,
        "des_binding_min_baud": lim["min_baud"].binding.get("constraint"),
        "des_confirmed": all(c.confirmed for c in lim.values() if c.value is not None),
    }


#: Columns that count things: whole numbers >= 0 in every valid row.
COUNT_COLUMNS = ("triggers", "frames", "overruns", "collisions", "reply_timeouts", "frames_incomplete",
                 "lost_pulses")


def _value_problem(key: str, v) -> str | None:
    """Why ``v`` cannot be a value of a row (None if it can): plain JSON values only,
    numbers finite (a row on disk is written with ``allow_nan=False``)."""
    stack = [v]
    while stack:
        x = stack.pop()
        if x is None or isinstance(x, (bool, str)):
            continue
        if isinstance(x, (int, float)):
            if isinstance(x, float) and not math.isfinite(x):
                return f"{key} = {x!r} is not a finite number"
            continue
        if isinstance(x, list):
            stack.extend(x)
        elif isinstance(x, dict):
            stack.extend(x.values())
        else:
            return f"{key} is a {type(x).__name__}, not a JSON value"
    return None


def row_problem(row) -> str | None:
    """Why ``row`` (read back from a sweep's point file) is not a row :func:`sweep_row` or
    :func:`delay_row` could have made, or None if it could be.

    A row is a table of named plain values with finite numbers; a run's row has every
    timing column, and its counts (:data:`COUNT_COLUMNS`) are whole numbers >= 0; a
    point the model could not build is a row with an ``error`` text.

    Parameters
    ----------
    row : object
        The ``row`` entry of a point file, as JSON read it.

    Returns
    -------
    str or None
        The first problem, in words.
    """
    if not isinstance(row, dict):
        return f"the row is {type(row).__name__ if row is not None else 'null'}, not a table"
    for k, v in row.items():
        problem = _value_problem(str(k), v)
        if problem is not None:
            return problem
    if "error" in row:
        return None if isinstance(row["error"], str) else "error is not a text"
    missing = [c for c in TIMING_COLUMNS if c not in row]
    if missing:
        return f"the row has no {missing[0]!r} (and {len(missing) - 1} more columns missing)" if len(missing) > 1 \
            else f"the row has no {missing[0]!r}"
    for c in COUNT_COLUMNS:
        v = row[c]
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            return f"{c} = {v!r}: a count must be a whole number >= 0"
    return None
