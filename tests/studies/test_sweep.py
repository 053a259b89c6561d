"""Sweeps: point sets, seeds, the sweep file, resume, symlink-safe files, and Dask."""

import signal
import socket
import subprocess
import sys
import time

import pandas as pd
import pytest
from conftest import PAPER

from latency_model.scenario import ScenarioError
from latency_model.studies import sweep

TIMING = '\n[set]\nduration_s = 0.3\n"flap.enabled" = false\n'


def sweep_file(tmp_path, body: str, name: str = "s.toml"):
    p = tmp_path / name
    p.write_text(f'scenario = "{PAPER}"\nseed = 5\n' + TIMING + body)
    return p


def cli(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "latency_model", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout)


# -- point sets and seeds ---------------------------------------------------------------------
def test_grid_zip_and_samples():
    assert sweep.zipped({"a": [1, 2], "b": [3, 4]}) == [{"a": 1, "b": 3}, {"a": 2, "b": 4}]
    with pytest.raises(ScenarioError, match="one length"):
        sweep.zipped({"a": [1, 2], "b": [3]})
    ranges = {"x": {"low": 0.0, "high": 1.0}, "n": {"low": 1, "high": 4, "dist": "integer"},
              "c": {"values": ["p", "q"]}, "g": {"low": 1e3, "high": 1e6, "dist": "loguniform"}}
    lhs = sweep.sampled(ranges, 8, "lhs", seed=3)
    assert lhs == sweep.sampled(ranges, 8, "lhs", seed=3) != sweep.sampled(ranges, 8, "lhs", seed=4)
    # Latin hypercube: one sample in each eighth of every range.
    assert sorted(int(p["x"] * 8) for p in lhs) == list(range(8))
    assert {p["n"] for p in lhs} == {1, 2, 3, 4} and {p["c"] for p in lhs} == {"p", "q"}
    assert all(1e3 <= p["g"] <= 1e6 for p in lhs)
    rnd = sweep.sampled(ranges, 50, "random", seed=3)
    assert len(rnd) == 50 and all(0 <= p["x"] < 1 for p in rnd)
    assert len(sweep.combine(sweep.grid({"a": [1, 2]}), lhs)) == 16
    with pytest.raises(ScenarioError, match="varied in two blocks"):
        sweep.combine([{"a": 1}], [{"a": 2}])
    with pytest.raises(ScenarioError, match="dist"):
        sweep.sampled({"x": {"low": 0, "high": 1, "dist": "normal"}}, 2)


def test_point_seeds_depend_on_the_point_only():
    base = {"name": "s"}
    pts = sweep.make_points(base, sweep.grid({"uart.baud": [230400, 256000]}), seeds="derived", sweep_seed=1)
    rev = sweep.make_points(base, sweep.grid({"uart.baud": [256000, 230400]}), seeds="derived", sweep_seed=1)
    assert pts[0].overrides["seed"] == rev[1].overrides["seed"] != pts[1].overrides["seed"]
    assert pts[0].id == rev[1].id
    assert pts[0].overrides["seed"] == sweep.derived_seed(1, {"uart.baud": 230400})
    assert sweep.make_points(base, [{"uart.baud": 1}], sweep_seed=2)[0].overrides["seed"] != pts[0].overrides["seed"]
    same = sweep.make_points(base, [{"uart.baud": 1}, {"uart.baud": 2}], seeds="scenario")
    assert all("seed" not in p.overrides for p in same)
    # A varied seed is kept.
    assert sweep.make_points(base, [{"seed": 9}])[0].overrides == {"seed": 9}


def test_sweep_file_errors_name_the_key(tmp_path):
    for body, msg in (('[gird]\n"uart.baud" = [1]\n', "unknown key 'gird'"),
                      ('seeds = "random"\n', "seeds = 'random'"),
                      ('[grid]\n"uart.baud" = 5\n', "grid.uart.baud = 5"),
                      ('[sample]\nn = 0\nkeys = {"rotor.rpm" = {low = 1, high = 2}}\n', "sample.n = 0")):
        p = tmp_path / "bad.toml"
        p.write_text(f'scenario = "{PAPER}"\n' + body)
        with pytest.raises(ScenarioError, match=msg.replace("(", r"\(").replace(".", r"\.")):
            sweep.load_sweep(p)


# -- the command ------------------------------------------------------------------------------
@pytest.mark.slow
def test_cli_sweep_rows_columns_and_bad_input(tmp_path):
    f = sweep_file(tmp_path, '[grid]\n"uart.baud" = [230400, 256000]\n[zip]\n"rotor.rpm" = [280.0, 300.0]\n'
                             '"clock.samples_per_rev" = [64, 60]\n')
    out = tmp_path / "out"
    p = cli("sweep", f, "--out", out, "--workers", "2")
    assert p.returncode == 0, p.stderr
    assert "4 points: 4 run now" in p.stdout
    df = pd.read_parquet(out / "results.parquet")
    csv = pd.read_csv(out / "results.csv")
    assert list(df["uart.baud"]) == [230400, 230400, 256000, 256000]
    assert list(df["rotor.rpm"]) == [280.0, 300.0, 280.0, 300.0]
    for col in ("seed", "hub_slack_s", "cycle_slack_s", "latency_slack_s", "min_baud_bps", "min_achievable_baud",
                "max_samples_per_rev", "max_rpm", "overruns"):
        assert col in df.columns and col in csv.columns, col
    # 17 significant digits: the CSV reads back to the same floats.
    assert csv["hub_slack_s"].tolist() == df["hub_slack_s"].tolist()
    assert ((df["hub_slack_s"] < 0) == (df["overruns"] > 0)).all()
    # --vary twice for one key, or of a key the file varies: refused, one line, exit 2.
    for extra, msg in ((["--vary", "seed=1", "--vary", "seed=2"], "--vary seed is given twice"),
                       (["--vary", "uart.baud=1e6"], "varied in two blocks"),
                       (["--set", "rotor.rpm=250"], "both set for every point and varied"),
                       (["--max-points", "0"], "--max-points = 0"),
                       (["--scheduler", "notaurl"], "not a scheduler address")):
        p = cli("sweep", f, "--out", tmp_path / "o2", *extra)
        assert p.returncode == 2 and msg in p.stderr and "Traceback" not in p.stderr, (extra, p.stderr)


def test_sweep_files_never_follow_a_planted_symlink(tmp_path):
    f = sweep_file(tmp_path, '[grid]\n"uart.baud" = [256000]\n')
    out = tmp_path / "out"
    out.mkdir()
    victim = tmp_path / "victim"
    victim.write_text("keep")
    (out / "results.csv").symlink_to(victim)
    p = cli("sweep", f, "--out", out)
    assert p.returncode == 0, p.stderr
    assert victim.read_text() == "keep" and not (out / "results.csv").is_symlink()


@pytest.mark.slow
def test_a_different_sweep_into_the_same_directory_is_refused(tmp_path):
    out = tmp_path / "out"
    assert cli("sweep", sweep_file(tmp_path, '[grid]\n"uart.baud" = [256000]\n'), "--out", out).returncode == 0
    p = cli("sweep", sweep_file(tmp_path, '[grid]\n"uart.baud" = [512000]\n', "t.toml"), "--out", out)
    assert p.returncode == 2 and "holds a different sweep" in p.stderr


# -- resume -------------------------------------------------------------------------------------
RESUME = '[grid]\n"uart.baud" = [230400, 256000, 460800]\n"clock.samples_per_rev" = [32, 64]\n'


@pytest.mark.slow
def test_resume_after_a_point_limit_equals_an_uninterrupted_sweep(tmp_path):
    f = sweep_file(tmp_path, RESUME)
    full, part = tmp_path / "full", tmp_path / "part"
    assert cli("sweep", f, "--out", full, "--workers", "1").returncode == 0
    p = cli("sweep", f, "--out", part, "--max-points", "3", "--workers", "2")
    assert p.returncode == 0 and "3 done, 3 to go" in p.stdout
    assert len(pd.read_parquet(part / "results.parquet")) == 3  # partial results kept
    before = {q.name: q.stat().st_mtime_ns for q in (part / "points").iterdir()}
    p = cli("sweep", f, "--out", part, "--workers", "2")
    assert p.returncode == 0 and "3 run now, 6 done" in p.stdout
    # The finished points were not redone.
    assert all((part / "points" / n).stat().st_mtime_ns == t for n, t in before.items())
    pd.testing.assert_frame_equal(pd.read_parquet(part / "results.parquet"), pd.read_parquet(full / "results.parquet"))
    assert (part / "results.csv").read_text() == (full / "results.csv").read_text()


@pytest.mark.slow
def test_resume_after_an_interrupt(tmp_path):
    f = sweep_file(tmp_path, '[grid]\n"uart.baud" = [230400, 256000, 300000, 400000, 460800, 500000, 600000, 700000]\n'
                             '"clock.samples_per_rev" = [32, 64]\n'.replace("duration_s = 0.3", ""))
    f.write_text(f.read_text().replace("duration_s = 0.3", "duration_s = 2.0"))
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "latency_model", "sweep", str(f), "--out", str(out), "--workers",
                             "1"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    t0 = time.time()
    while time.time() - t0 < 120 and proc.poll() is None:
        if (out / "points").is_dir() and len(list((out / "points").glob("*.json"))) >= 2:
            proc.send_signal(signal.SIGINT)
            break
        time.sleep(0.05)
    _, err = proc.communicate(timeout=120)
    if proc.returncode != 0:  # interrupted (it may have finished first on a fast machine)
        assert proc.returncode == 130 and "resume" in err, err
    n_kept = len(list((out / "points").glob("*.json")))
    assert n_kept >= 2
    p = cli("sweep", f, "--out", out, "--workers", "2")
    assert p.returncode == 0 and f"{16 - n_kept} run now, 16 done" in p.stdout
    ref = tmp_path / "ref"
    assert cli("sweep", f, "--out", ref, "--workers", "2").returncode == 0
    pd.testing.assert_frame_equal(pd.read_parquet(out / "results.parquet"), pd.read_parquet(ref / "results.parquet"))


# -- Dask -------------------------------------------------------------------------------------
@pytest.mark.slow
def test_a_20_point_sweep_on_a_real_dask_cluster_matches_the_local_pool(tmp_path):
    from distributed import LocalCluster

    f = sweep_file(tmp_path, '[grid]\n"uart.baud" = [230400, 256000, 300000, 460800, 921600]\n'
                             '[sample]\nmethod = "random"\nn = 4\nkeys = {"rotor.rpm" = {low = 250, high = 350}}\n')
    local, remote = tmp_path / "local", tmp_path / "remote"
    assert cli("sweep", f, "--out", local, "--workers", "2").returncode == 0
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        p = cli("sweep", f, "--out", remote, "--scheduler", cluster.scheduler_address)
    assert p.returncode == 0, p.stderr
    a, b = pd.read_parquet(local / "results.parquet"), pd.read_parquet(remote / "results.parquet")
    assert len(a) == 20
    pd.testing.assert_frame_equal(a, b)


@pytest.mark.slow
def test_a_port_that_is_no_dask_scheduler_is_one_error_line(monkeypatch):
    from latency_model.studies.sweep import engine

    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen()
    monkeypatch.setattr(engine, "CONNECT_TIMEOUT_S", 1)  # a server that accepts and says nothing
    try:
        pts = engine.make_points({}, [{}])
        with pytest.raises(ScenarioError) as ei:
            engine.execute({}, pts, lambda p, r: None, scheduler=f"tcp://127.0.0.1:{srv.getsockname()[1]}")
    finally:
        srv.close()
    (msg,) = ei.value.messages
    assert "no Dask scheduler answered there" in msg and "\n" not in msg


# -- at scale: lazy points, chunked workers, the same table ---------------------------------------
def test_lazy_points_are_the_listed_points():
    from latency_model.studies.sweep import points as P
    from latency_model.studies.sweep.engine import PointSet, _fingerprint

    base = {"name": "s", "duration_s": 0.3}
    ranges = {"rotor.rpm": {"low": 250, "high": 350}, "c": {"values": [[1], {"a": 2}]}}
    vary = {"uart.baud": [230400, 256000, 1e6], "clock.samples_per_rev": [16, 64]}
    listed = sweep.combine(sweep.grid(vary), sweep.zipped({"x": [1, 2]}), sweep.sampled(ranges, 5, "lhs", seed=3))
    lazy = P.Product(P.GridBlock(vary), P.ListBlock(sweep.zipped({"x": [1, 2]})), P.SampleBlock(ranges, 5, "lhs", 3))
    assert len(lazy) == len(listed) == 60 and list(lazy) == listed and lazy[37] == listed[37]
    for seeds in ("derived", "scenario"):
        ps = PointSet(base, lazy, seeds=seeds, sweep_seed=7)
        old = sweep.make_points(base, listed, seeds=seeds, sweep_seed=7)
        assert list(ps) == old and ps[59] == old[59]
        assert all(p.id == sweep.point_id(base, p.overrides) for p in ps)
        # the store's fingerprint, hashed a piece at a time, is the canonical JSON's hash
        text = sweep.points.canonical({"format": sweep.engine.STORE_FORMAT, "base": base, "points": [p.id for p in old]})
        assert _fingerprint(base, ps.ids()) == __import__("hashlib").sha256(text.encode()).hexdigest()[:16]
    with pytest.raises(ScenarioError, match="same configuration"):
        PointSet(base, P.ListBlock([{"a": 1}, {"a": 1}]))


def test_tidy_by_columns_is_the_table_of_the_rows():
    base = {"n": 1}
    pts = sweep.make_points(base, [{"a": i} for i in range(6)])
    rows = {pts[0].id: {"triggers": 3, "hub_slack_s": 1e-5, "steady_fits": True, "x": [1, 2]},
            pts[1].id: {"error": "no model"},
            pts[3].id: {"triggers": 4, "hub_slack_s": None, "steady_fits": None, "x": "s"},
            pts[5].id: {"triggers": 5, "hub_slack_s": -2e-6, "steady_fits": False}}
    recs = [{"point": p.index, "point_id": p.id, **p.varied, "seed": p.overrides["seed"], **rows[p.id]}
            for p in pts if p.id in rows]
    ref = sweep.study._typed(pd.DataFrame(recs)[["point", "point_id", "a", "seed", "triggers", "hub_slack_s",
                                                 "steady_fits", "x", "error"]])
    got = sweep.tidy(pts, rows)
    assert got.equals(ref) and list(got.dtypes) == list(ref.dtypes)
    assert list(got["triggers"].isna()) == [False, True, False, False]


def _plain_values(col):
    """A column's values with every missing one (None, NaN, NA) as None."""
    return [None if v is None or v is pd.NA or (isinstance(v, float) and v != v) else v for v in col]


def test_the_files_hold_the_table_of_the_rows(tmp_path):
    """The results files (by Arrow, without pandas) read back to the values of :func:`tidy`'s
    table: numbers, booleans with a missing entry, text, structured values as JSON, a key
    some rows lack."""
    from latency_model.results.files import write_table
    from latency_model.studies.sweep.study import _arrays, _gather

    base = {"n": 1}
    pts = sweep.make_points(base, [{"a": i} for i in range(5)])
    rows = {pts[0].id: {"triggers": 3, "hub_slack_s": 1e-5, "steady_fits": True, "x": [1, 2], "kind": "a"},
            pts[1].id: {"error": "no model"},
            pts[3].id: {"triggers": 4, "hub_slack_s": None, "steady_fits": None, "x": "s", "kind": "b"},
            pts[4].id: {"triggers": 5, "hub_slack_s": -2e-6, "steady_fits": False, "x": {"k": 1}, "kind": "c"}}
    df = sweep.tidy(pts, rows)
    write_table(_arrays(*_gather(pts, rows)), tmp_path, "results")
    back = pd.read_parquet(tmp_path / "results.parquet")
    csv = pd.read_csv(tmp_path / "results.csv")
    assert list(back.columns) == list(csv.columns) == list(df.columns)
    for c in df.columns:
        assert _plain_values(back[c]) == _plain_values(df[c]), c
    assert _plain_values(df["x"]) == ["[1, 2]", None, "s", '{"k": 1}']
    assert _plain_values(df["steady_fits"]) == [True, None, None, False]  # the error row has none
    assert back["triggers"].dtype == float and back["point"].dtype == "int64"
    big = {pts[0].id: {"n": 2 ** 63 + 1}, pts[1].id: {"n": 2 ** 64 - 1}}  # past int64: uint64, as pandas has it
    write_table(_arrays(*_gather(pts, big)), tmp_path, "big")
    assert pd.read_parquet(tmp_path / "big.parquet")["n"].tolist() == sweep.tidy(pts, big)["n"].tolist() == \
        [2 ** 63 + 1, 2 ** 64 - 1]
    assert csv["hub_slack_s"].tolist()[::3] == df["hub_slack_s"].tolist()[::3]  # floats bit for bit


def test_a_sweep_of_seeds_has_one_seed_column(tmp_path):
    """Varying the seed: the seed is a varied key and the seed column at once, so it is one
    column, and the files hold the table."""
    f = sweep_file(tmp_path, '[grid]\nseed = [1, 2, 3]\n')
    out = tmp_path / "out"
    p = cli("-q", "sweep", f, "--workers", "1", "--duration", "0.05", "--out", out)
    assert p.returncode == 0, p.stderr
    back = pd.read_parquet(out / "results.parquet")
    assert list(back.columns[:3]) == ["point", "point_id", "seed"] and list(back.columns).count("seed") == 1
    assert back["seed"].tolist() == [1, 2, 3]
    spec = sweep.load_sweep(f)
    base, points = sweep.prepare(spec, duration_s=0.05)
    df, _, _ = sweep.run_sweep(base, points, tmp_path / "api", workers=1, limits=spec["limits"])
    pd.testing.assert_frame_equal(back, df)


def test_the_sweep_command_writes_its_tables_without_pandas(tmp_path):
    """``latency-model sweep`` writes the results by Arrow (pandas, 0.3 s, never imported),
    and they read back to the table :func:`run_sweep` returns for the same points."""
    f = sweep_file(tmp_path, '[grid]\n"uart.baud" = [256000, 460800]\n')
    out = tmp_path / "out"
    code = ("import sys\nfrom latency_model import cli\n"
            f"rc = cli.main(['-q', 'sweep', {str(f)!r}, '--workers', '1', '--duration', '0.05', '--out', {str(out)!r}])\n"
            "assert rc == 0, rc\nassert 'pandas' not in sys.modules, 'pandas imported'\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    spec = sweep.load_sweep(f)
    base, points = sweep.prepare(spec, duration_s=0.05)
    df, new, _ = sweep.run_sweep(base, points, tmp_path / "api", workers=1, limits=spec["limits"])
    back = pd.read_parquet(out / "results.parquet")
    assert new == 2 and len(back) == 2
    pd.testing.assert_frame_equal(back, df)
    pd.testing.assert_frame_equal(pd.read_csv(out / "results.csv"), pd.read_csv(tmp_path / "api" / "results.csv"))


def test_chunks_cover_the_points_in_order_and_end_small():
    from latency_model.studies.sweep.engine import MAX_CHUNK, chunks

    for n, w in ((1, 2), (84, 2), (1000, 2), (1000, 7)):
        cs = list(chunks(iter(range(n)), n, w))
        assert [x for c in cs for x in c] == list(range(n))
        assert max(map(len, cs)) <= MAX_CHUNK and len(cs[-1]) == 1


@pytest.mark.slow
def test_one_and_two_workers_give_identical_tables(tmp_path):
    spec = sweep.load_sweep(sweep_file(tmp_path, '[grid]\n"uart.baud" = [230400, 256000, 460800]\n'
                                                 '[sample]\nmethod = "lhs"\nn = 4\n'
                                                 'keys = {"rotor.rpm" = {low = 250, high = 350}}\n'))
    base, points = sweep.prepare(spec, duration_s=0.1)
    one, n1, _ = sweep.run_sweep(base, points, tmp_path / "one", workers=1)
    two, n2, _ = sweep.run_sweep(base, points, tmp_path / "two", workers=2)
    assert n1 == n2 == 12 and list(one["point"]) == list(range(12))
    pd.testing.assert_frame_equal(one, two)
    assert (tmp_path / "one" / "results.csv").read_text() == (tmp_path / "two" / "results.csv").read_text()


def test_modules_imported_in_the_background_are_whole_and_a_missing_one_is_left_alone():
    import sys

    from latency_model.studies.sweep.engine import import_in_background

    sys.modules.pop("colorsys", None)
    th = import_in_background(["colorsys", "no_such_module_of_latency_model"])
    th.join(timeout=60)
    assert not th.is_alive()
    assert sys.modules["colorsys"].hls_to_rgb(0.0, 0.5, 1.0) == (1.0, 0.0, 0.0)
    assert "no_such_module_of_latency_model" not in sys.modules
    assert import_in_background(["colorsys"]) is None  # already there: no thread


@pytest.mark.parametrize("n, d, seed", [(1, 1, 0), (7, 2, 1), (100, 3, 2011), (1000, 2, 1)])
def test_latin_hypercube_is_scipys_draw_for_draw(n, d, seed):
    import numpy as np
    from scipy.stats import qmc

    from latency_model.studies.sweep.points import latin_hypercube

    ours = latin_hypercube(n, d, np.random.default_rng(seed))
    theirs = qmc.LatinHypercube(d=d, rng=np.random.default_rng(seed)).random(n)
    assert ours.shape == (n, d) and ours.tobytes() == theirs.tobytes()
    # One sample in each of the n slices of every axis.
    assert all(sorted((ours[:, j] * n).astype(int).tolist()) == list(range(n)) for j in range(d))


# -- a pool started before the validation ------------------------------------------------------
def test_a_pool_started_early_runs_the_rows_of_one_started_late(tmp_path):
    spec = sweep.load_sweep(sweep_file(tmp_path, '[grid]\n"uart.baud" = [230400, 256000, 460800]\n'
                                                 '"clock.samples_per_rev" = [32, 64]\n'))
    base, points = sweep.prepare(spec, duration_s=0.05)
    assert sweep.start_pool(base, n_points=len(points), workers=1) is None
    assert sweep.start_pool(base, n_points=1) is None
    assert sweep.start_pool(base, n_points=len(points), scheduler="tcp://127.0.0.1:1") is None
    rows = {}
    pool = sweep.start_pool(base, n_points=len(points), workers=2)
    assert pool is not None and pool.workers == 2
    sweep.validate(base, points)
    sweep.execute(base, points, lambda p, r: rows.setdefault(p.id, r), pool=pool)
    here = {}
    sweep.execute(base, points, lambda p, r: here.setdefault(p.id, r), workers=1)
    assert len(rows) == len(points) == 6 and rows == here
    other = sweep.start_pool(dict(base), n_points=len(points), workers=2)
    with pytest.raises(ValueError, match="another sweep"):
        sweep.execute(base, points, lambda p, r: None, pool=other)


def test_a_point_that_does_not_validate_runs_nothing_with_the_pool_started(tmp_path):
    f = sweep_file(tmp_path, '[grid]\n"uart.baud" = [230400, 256000, -5]\n')
    out = tmp_path / "out"
    p = cli("sweep", f, "--out", out, "--workers", "2")
    assert p.returncode == 2 and "point 2" in p.stderr and "uart.baud" in p.stderr and "Traceback" not in p.stderr
    assert not out.exists()
