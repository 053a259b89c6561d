"""Per-frame records of the timeline, and their table.

A :class:`FrameRecord` is made for every trigger the hub clock fires within the run.
Components fill it in as the frame moves: sample instants, every transmission on each
link, when the host had the frame, when the estimate was available.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

NAN = math.nan


class FrameRecord:
    """What happened to one sample: written by the components, read into a table."""

    __slots__ = ("frame", "rev", "k_in_rev", "locked", "trigger_s", "skipped", "adc_start_s",
                 "sample_cmd", "hub_packet", "requests", "replies", "relays", "timeouts",
                 "hub_done_s", "host_frame_s", "estimate_s", "values")

    def __init__(self, frame: int, rev: int, k_in_rev: int, locked: bool, trigger_s: float, n_nodes: int):
        self.frame = frame
        self.rev = rev
        self.k_in_rev = k_in_rev
        self.locked = locked
        self.trigger_s = trigger_s
        self.skipped = False
        self.adc_start_s = [NAN] * n_nodes
        self.sample_cmd = None
        self.hub_packet = None
        self.requests: list = []
        self.replies: list = []
        self.relays: list = []
        self.timeouts = 0
        self.hub_done_s = NAN
        self.host_frame_s = NAN
        self.estimate_s = NAN
        #: Exact sampled values per node before the A/D (physics runs only).
        self.values: list = [None] * n_nodes


def _times(txs, attr):
    return np.array([getattr(t, attr) if t is not None else NAN for t in txs], dtype=float)


def frames_table(records: list[FrameRecord], node_names: list[str], adc_offsets_s: list[tuple],
                 board_names: list[str]) -> pd.DataFrame:
    """The per-frame DataFrame.

    Columns (times in seconds of simulated time):

    * ``frame, rev, k_in_rev, locked, skipped, overrun``;
    * ``trigger_s``;
    * ``adc_<node>_<ch>_s``: sample instant of every channel of every node;
    * ``databus_sample_cmd_{start,end}_s``, ``databus_request_<board>_{start,end}_s``,
      ``databus_reply_<board>_{start,end}_s``;
    * ``slipring_hub_packet_{start,end}_s``, ``slipring_relay_<board>_{start,end}_s``;
    * ``timeouts``, ``hub_done_s``, ``host_frame_s`` (host had the whole frame),
      ``estimate_s`` (estimate available);
    * ``cycle_s`` (trigger to last slipring byte of the frame), ``latency_s``
      (trigger to estimate available).
    """
    n = len(records)
    cols: dict[str, np.ndarray] = {
        "frame": np.array([r.frame for r in records], dtype=np.int64),
        "rev": np.array([r.rev for r in records], dtype=np.int64),
        "k_in_rev": np.array([r.k_in_rev for r in records], dtype=np.int64),
        "locked": np.array([r.locked for r in records], dtype=bool),
        "skipped": np.array([r.skipped for r in records], dtype=bool),
        "trigger_s": np.array([r.trigger_s for r in records], dtype=float),
    }
    starts = np.array([r.adc_start_s for r in records], dtype=float).reshape(n, len(node_names))
    for j, (node, offs) in enumerate(zip(node_names, adc_offsets_s)):
        for c, off in enumerate(offs):
            cols[f"adc_{node}_{c}_s"] = starts[:, j] + off
    for kind in ("start", "end"):
        attr = "first_start_s" if kind == "start" else "last_end_s"
        cols[f"databus_sample_cmd_{kind}_s"] = _times([r.sample_cmd for r in records], attr)
        cols[f"slipring_hub_packet_{kind}_s"] = _times([r.hub_packet for r in records], attr)
    for i, b in enumerate(board_names):
        req, rep, rel = [], [], []
        for r in records:
            req.append(r.requests[i] if i < len(r.requests) else None)
            j = next((j for j, t in enumerate(r.replies) if t.talker == b), None)
            rep.append(r.replies[j] if j is not None else None)
            rel.append(r.relays[j] if j is not None else None)
        for kind, attr in (("start", "first_start_s"), ("end", "last_end_s")):
            cols[f"databus_request_{b}_{kind}_s"] = _times(req, attr)
            cols[f"databus_reply_{b}_{kind}_s"] = _times(rep, attr)
            cols[f"slipring_relay_{b}_{kind}_s"] = _times(rel, attr)
    cols["timeouts"] = np.array([r.timeouts for r in records], dtype=np.int64)
    cols["hub_done_s"] = np.array([r.hub_done_s for r in records], dtype=float)
    cols["host_frame_s"] = np.array([r.host_frame_s for r in records], dtype=float)
    cols["estimate_s"] = np.array([r.estimate_s for r in records], dtype=float)
    df = pd.DataFrame(cols)
    last_slip = df[[c for c in df.columns if c.startswith("slipring_") and c.endswith("_end_s")]].max(axis=1)
    df["cycle_s"] = np.where(df["host_frame_s"].notna(), last_slip - df["trigger_s"], NAN)
    df["latency_s"] = df["estimate_s"] - df["trigger_s"]
    df["overrun"] = df["skipped"]
    return df

