"""Fuzz the host receiver with corrupted slipring byte streams, and measure how often each
packet check accepts a corrupted packet. Run on purpose (it is not a test):

    python benchmarks/bench_receiver_fuzz.py [--streams 100000] [--seed 1]

Part 1, fuzz: ``--streams`` streams per configuration, each the paper's slipring bytes
of 6 frames (hub packet, inboard and outboard replies; random counts), whose first 3
frames get 1 to 8 random operations: a byte XORed with a random nonzero mask, 1-3 bytes
inserted, 1-3 deleted, two adjacent bytes swapped, a chunk of up to 30 bytes moved
elsewhere, a chunk of up to 30 bytes copied elsewhere (a duplicated or replayed packet). The stream is fed in random chunks of 1-40 bytes. Counted: crashes (must be
0), frames with a packet that fails its check (must be 0), frames mixing packets of
different cycles (must be 0 with sequence numbers), frames holding a corrupted packet
the check accepted (undetected errors), streams that are not resynchronised within
one frame of clean data (a clean frame after the first not delivered complete and
exact), frames delivered for a cycle not after the previous delivered frame's (replays
delivered: the receiver went back in time; must be 0 with sequence numbers) and board
packets delivered in a second frame (duplicates delivered; must be 0 with sequence
numbers), frames whose sequence number is not newer than the previous delivered frame's
(a forward distance outside 1..127 modulo 256; sequence numbers only, a corrupted hub
packet the check accepted included), and the receiver's own count of the hub packets it rejected
as not newer is reported too (duplicates and replays rejected).

``--part fuzz`` runs part 1 only, ``--part acceptance`` part 2 only.

Part 2, acceptance per corruption class: ``--streams`` trials per class and check, each
one corruption of one packet of the middle of 3 frames (anywhere in it; then again only
in the bytes after the preamble and before the end-of-packet): two adjacent
bytes swapped (different values), compensating +1/-1 on two bytes, one random byte
(XOR with a nonzero mask), a burst of 2-8 random bytes. Counted: the corrupted packets
the receiver took into a frame.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from latency_model import packets as pk  # noqa: E402
from latency_model.components.host import Receiver  # noqa: E402

N_FRAMES, N_DIRTY = 6, 3
CONFIGS = (("additive", False), ("additive", True), ("crc8", True), ("crc16", True), ("crc16", False))
CLASSES = ("swap", "compensating", "random_byte", "burst")


def layouts(check: str, sequence: bool):
    kw = {"check": check, "sequence": sequence}
    return pk.hub_layout(8, **kw), [pk.board_layout("inboard", 1, 6, **kw), pk.board_layout("outboard", 2, 6, **kw)]


def frame(hub, boards, cycle: int, rng) -> list[bytes]:
    c = rng.integers(0, 4096, 8 + 12).tolist()
    return [hub.encode(c[:8], int(rng.integers(0, 65536)), cycle),
            boards[0].encode(c[8:14], 0, cycle), boards[1].encode(c[14:], 0, cycle)]


def corrupt(head: bytearray, rng) -> None:
    for _ in range(int(rng.integers(1, 9))):
        if not head:
            return
        kind = int(rng.integers(0, 6))
        i = int(rng.integers(0, len(head)))
        if kind == 0:
            head[i] ^= int(rng.integers(1, 256))
        elif kind == 1:
            head[i:i] = rng.integers(0, 256, int(rng.integers(1, 4))).astype(np.uint8).tobytes()
        elif kind == 2:
            del head[i:i + int(rng.integers(1, 4))]
        elif kind == 3 and i + 1 < len(head):
            head[i], head[i + 1] = head[i + 1], head[i]
        elif kind == 4:
            n = int(rng.integers(1, 31))
            chunk = head[i:i + n]
            del head[i:i + n]
            j = int(rng.integers(0, len(head) + 1))
            head[j:j] = chunk
        elif kind == 5:
            chunk = head[i:i + int(rng.integers(1, 31))]
            j = int(rng.integers(0, len(head) + 1))
            head[j:j] = chunk


def fuzz(check: str, sequence: bool, n_streams: int, rng) -> dict:
    hub, boards = layouts(check, sequence)
    ids = {lay.sender_id: lay for lay in [hub] + boards}
    id_at = len(hub.preamble) - 1
    out = dict.fromkeys(("streams", "crashes", "failing_check", "mixed_cycles", "undetected", "not_resynced",
                         "replays_delivered", "duplicates_delivered", "sequence_back", "hub_rejected_duplicate",
                         "hub_rejected_replay"), 0)
    for _ in range(n_streams):
        frames = [frame(hub, boards, c, rng) for c in range(N_FRAMES)]
        sent = {p: c for c, fr in enumerate(frames) for p in fr}
        dirty = bytearray(b"".join(p for fr in frames[:N_DIRTY] for p in fr))
        corrupt(dirty, rng)
        stream = bytes(dirty) + b"".join(p for fr in frames[N_DIRTY:] for p in fr)
        out["streams"] += 1
        rx = Receiver(hub, boards)
        try:
            k = 0
            while k < len(stream):
                n = int(rng.integers(1, 41))
                rx.feed(stream[k:k + n])
                k += n
        except Exception:  # noqa: BLE001 - counting them is the point
            out["crashes"] += 1
            continue
        done = {}
        last_cycle, last_seq = -1, None
        in_a_frame = set()
        for f in rx.delivered:
            if f.sequence is not None:
                # By the numbers the receiver saw (a corrupted hub packet the check
                # accepted included): not newer is a forward distance outside 1..127.
                out["sequence_back"] += last_seq is not None and not 1 <= (f.sequence - last_seq) & 0xFF <= 127
                last_seq = f.sequence
            pkts = [f.hub] + [b for b in f.boards if b is not None]
            out["failing_check"] += not all(ids[p[id_at]].check_ok(p) for p in pkts)
            out["mixed_cycles"] += len({sent[p] for p in pkts if p in sent}) > 1
            out["undetected"] += any(p not in sent for p in pkts)
            if f.hub in sent:
                done[sent[f.hub]] = f
                # Cycles are numbered in sending order: a frame for a cycle not after the
                # last delivered one goes back in time.
                out["replays_delivered"] += sent[f.hub] <= last_cycle
                last_cycle = max(last_cycle, sent[f.hub])
            for p in f.boards:
                if p is not None and p in sent:
                    out["duplicates_delivered"] += p in in_a_frame
                    in_a_frame.add(p)
        out["hub_rejected_duplicate"] += rx.stale_hub["duplicate"]
        out["hub_rejected_replay"] += rx.stale_hub["replay"]
        ok = all(c in done and done[c].complete and (done[c].hub, *done[c].boards) == tuple(frames[c])
                 for c in range(N_DIRTY + 1, N_FRAMES))
        out["not_resynced"] += not ok
    return out


def corrupt_one(raw: bytes, kind: str, rng, lo: int = 0, hi: int | None = None) -> bytes:
    """One corruption of ``kind`` within bytes ``lo:hi`` of a packet (a changed packet)."""
    b = bytearray(raw)
    hi = len(b) if hi is None else hi
    n = hi - lo
    while True:
        if kind == "swap":
            i = lo + int(rng.integers(0, n - 1))
            if b[i] == b[i + 1]:
                continue
            b[i], b[i + 1] = b[i + 1], b[i]
        elif kind == "compensating":
            i, j = (lo + int(v) for v in rng.choice(n, 2, replace=False))
            b[i] = (b[i] + 1) & 0xFF
            b[j] = (b[j] - 1) & 0xFF
        elif kind == "random_byte":
            b[lo + int(rng.integers(0, n))] ^= int(rng.integers(1, 256))
        else:
            length = int(rng.integers(2, 9))
            i = lo + int(rng.integers(0, n - length + 1))
            b[i:i + length] = rng.integers(0, 256, length).astype(np.uint8).tobytes()
        if bytes(b) != raw:
            return bytes(b)
        b = bytearray(raw)


def acceptance(check: str, sequence: bool, n_trials: int, rng, body_only: bool = False) -> dict:
    """Corrupted packets taken into a frame, per class: anywhere in the packet, or (``body_only``)
    only after the preamble and before the end-of-packet (the bytes the additive check covers)."""
    hub, boards = layouts(check, sequence)
    lays = [hub] + boards
    out = {}
    for kind in CLASSES:
        accepted = 0
        for _ in range(n_trials):
            frames = [frame(hub, boards, c, rng) for c in range(3)]
            sent = {p for fr in frames for p in fr}
            j = int(rng.integers(0, 3))
            lo, hi = (len(lays[j].preamble), lays[j].n_bytes - len(lays[j].eop)) if body_only else (0, None)
            frames[1][j] = corrupt_one(frames[1][j], kind, rng, lo, hi)
            rx = Receiver(hub, boards)
            rx.feed(b"".join(p for fr in frames for p in fr))
            pkts = [p for f in rx.delivered for p in (f.hub, *f.boards) if p is not None]
            if rx._frame is not None:  # the open frame's packets were taken too
                pkts += [rx._frame[1], *rx._frame[2].values()]
            accepted += any(p not in sent for p in pkts)
        out[kind] = (accepted, n_trials)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--streams", type=int, default=100_000, help="fuzzed streams per configuration, and "
                    "trials per corruption class and check (default 100000)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--part", choices=("both", "fuzz", "acceptance"), default="both",
                    help="part 1 (fuzz), part 2 (acceptance per corruption class), or both (default)")
    args = ap.parse_args()
    if args.streams < 1:
        ap.error(f"--streams = {args.streams}: allowed 1 or more")
    rng = np.random.default_rng(args.seed)
    if args.part != "acceptance":
        print(f"fuzz: {args.streams} streams per configuration (seed {args.seed})")
        print(f"{'check':9} {'seq':4} {'streams':>8} {'crashes':>8} {'fail chk':>8} {'mixed':>8} "
              f"{'undetect':>8} {'no resync':>9} {'replays':>8} {'dups':>8} {'seq back':>8} {'rej dup':>8} "
              f"{'rej repl':>8} {'s':>6}")
        for check, seq in CONFIGS:
            t0 = time.perf_counter()
            r = fuzz(check, seq, args.streams, rng)
            print(f"{check:9} {'yes' if seq else 'no':4} {r['streams']:8d} {r['crashes']:8d} "
                  f"{r['failing_check']:8d} {r['mixed_cycles']:8d} {r['undetected']:8d} {r['not_resynced']:9d} "
                  f"{r['replays_delivered']:8d} {r['duplicates_delivered']:8d} {r['sequence_back']:8d} "
                  f"{r['hub_rejected_duplicate']:8d} {r['hub_rejected_replay']:8d} {time.perf_counter() - t0:6.1f}",
                  flush=True)
    if args.part == "fuzz":
        return
    # Part 2 draws from its own stream, so that it gives the same figures run alone.
    rng = np.random.default_rng([args.seed, 2])
    for body_only in (False, True):
        where = "after the preamble, before the end-of-packet" if body_only else "anywhere in the packet"
        print(f"\ncorrupted packets accepted, {where}: {args.streams} trials per class and check")
        print(f"{'check':9} {'seq':4} " + " ".join(f"{k:>20}" for k in CLASSES))
        for check, seq in (("additive", False), ("crc8", True), ("crc16", True)):
            r = acceptance(check, seq, args.streams, rng, body_only)
            cells = [f"{a:7d} ({100 * a / n:7.3f} %)" for a, n in (r[k] for k in CLASSES)]
            print(f"{check:9} {'yes' if seq else 'no':4} " + " ".join(f"{c:>20}" for c in cells), flush=True)


if __name__ == "__main__":
    main()
