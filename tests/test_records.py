"""The frame columns, their files, the per-byte retention and the progress hook."""

import numpy as np
import pandas as pd
import pytest

import latency_model as lm
from latency_model.records import DEFAULT_KEEP_FRAMES, ColumnTable, Derived
from latency_model.runner import PROGRESS_CHUNK_S


def bits(x) -> np.ndarray:
    """The float64 bit patterns (NaNs compare equal as bits too)."""
    return np.ascontiguousarray(np.asarray(x, dtype=np.float64)).view(np.int64)


@pytest.fixture(scope="module")
def written(paper_path, tmp_path_factory):
    r = lm.run(paper_path, duration_s=0.3, overrides={"sensors.noise_g": 0.01})
    out = tmp_path_factory.mktemp("out")
    r.write(out, plots=False)
    return r, out


@pytest.mark.parametrize("name", ["frames", "traces"])
def test_parquet_holds_the_timeline_bit_for_bit(written, name):
    r, out = written
    mem = getattr(r, name)
    back = pd.read_parquet(out / f"{name}.parquet")
    assert list(back.columns) == list(mem.columns)
    for c in mem.columns:
        if c.endswith("_s"):
            assert np.array_equal(bits(back[c]), bits(mem[c])), c
    pd.testing.assert_frame_equal(back, mem, check_exact=True)


@pytest.mark.parametrize("name", ["frames", "traces"])
def test_csv_round_trips_exactly(written, name):
    r, out = written
    mem = getattr(r, name)
    back = pd.read_csv(out / f"{name}.csv")  # pandas >= 3 parses floats round-trip by default
    for c in mem.columns:
        if mem[c].dtype == np.float64:
            assert np.array_equal(bits(back[c]), bits(mem[c])), c
        else:
            assert np.array_equal(back[c].to_numpy(), mem[c].to_numpy()), c


def byte_timeline(model, frames):
    return sorted((tx.tag.frame, tx.link.name, tx.kind, tx.talker, tuple(bits(tx.byte_starts_s())), tx.data)
                  for link in (model.databus, model.slipring) for tx in link.log if tx.tag.frame in frames)


def test_retained_frames_have_the_per_byte_timeline_of_a_run_that_keeps_everything(paper_path):
    kept = lm.run(paper_path, duration_s=0.2)
    full = lm.run(paper_path, duration_s=0.2, keep_frames="all")
    assert kept.model.retained_frames == sorted(DEFAULT_KEEP_FRAMES)
    assert len(full.model.retained_frames) == len(full.frames)
    assert byte_timeline(kept.model, DEFAULT_KEEP_FRAMES) == byte_timeline(full.model, DEFAULT_KEEP_FRAMES)
    pd.testing.assert_frame_equal(kept.frames, full.frames, check_exact=True)
    # Counts are running counts, not log scans: the same with and without retention.
    assert kept.summary["utilization"] == full.summary["utilization"]
    assert kept.summary["bytes"] == full.summary["bytes"]
    tt = kept.transmissions()
    assert set(tt["frame"]) == set(DEFAULT_KEEP_FRAMES)


def test_a_chosen_set_of_frames_is_kept(paper_path):
    r = lm.run(paper_path, duration_s=0.2, keep_frames={3, 40}, overrides={"flap.enabled": False})
    assert r.model.retained_frames == [3, 40]
    with pytest.raises(ValueError, match="keep_frames"):
        lm.run(paper_path, duration_s=0.01, keep_frames="some")


def test_the_log_does_not_grow_with_the_run(paper_path):
    short = lm.run(paper_path, duration_s=0.2, overrides={"flap.enabled": False}).model
    long = lm.run(paper_path, duration_s=1.0, overrides={"flap.enabled": False}).model
    assert len(long.slipring.log) == len(short.slipring.log) > 0
    assert long.slipring.blocks_sent > 4 * short.slipring.blocks_sent


def test_the_first_overruns_are_kept(paper_path):
    r = lm.run(paper_path, duration_s=0.2, overrides={"uart.baud": 230400, "flap.enabled": False})
    skipped = r.frames.loc[r.frames["skipped"], "frame"].tolist()
    kept = set(r.model.retained_frames)
    late = [f for f in skipped if f > max(DEFAULT_KEEP_FRAMES) + 1][:2]
    assert late and all(f - 1 in kept for f in late)
    assert len(kept) < len(r.frames)


def test_progress_is_called_through_the_run_and_changes_nothing(paper_path):
    calls = []
    a = lm.run(paper_path, duration_s=1.2, progress=lambda t, end: calls.append((t, end)))
    b = lm.run(paper_path, duration_s=1.2)
    t_end = calls[-1][1]
    assert [c[0] for c in calls] == sorted(c[0] for c in calls)
    assert calls[-1][0] == t_end and all(end == t_end for _, end in calls)
    assert len(calls) == int(np.ceil(t_end / PROGRESS_CHUNK_S))
    pd.testing.assert_frame_equal(a.frames, b.frames, check_exact=True)
    pd.testing.assert_frame_equal(a.traces, b.traces, check_exact=True)


def test_a_table_of_rows_is_the_rows_whatever_becomes_of_the_mask():
    """``table[mask]`` takes each column's rows when it is read: the same numbers as ``column[mask]`` at once,
    derived columns too, of the rows asked for when it was indexed."""
    base = np.arange(6, dtype=float)
    t = ColumnTable({"x": base * 2.0, "y_s": Derived(base, 0.25)})
    mask = np.array([True, False, True, True, False, True])
    rows = t[mask]
    mask[:] = False  # the caller's array changes after indexing
    assert len(rows) == 4 and rows.columns == ["x", "y_s"]
    assert rows["x"].tolist() == [0.0, 4.0, 6.0, 10.0]
    assert rows["y_s"].tolist() == [0.25, 2.25, 3.25, 5.25]
    assert rows["x"] is rows["x"]  # taken once
    sub = rows[np.array([False, True, True, False])]
    assert sub["y_s"].tolist() == [2.25, 3.25] and len(sub) == 2
