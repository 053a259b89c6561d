"""The sensors' look-ahead cache: rows evaluated in blocks are the rows of a whole batch."""

import numpy as np
from conftest import SCENARIOS

from latency_model.physics.sensors import AheadCache
from latency_model.runner import Model
from latency_model.scenario import resolve


def _rev_starts(n_revs: int, per_rev: int = 64, dt_s: float = 1 / 3200, last_s: float = 1.5 / 3200,
                t0_s: float = 0.01):
    """Sample starts on a hub grid: ``per_rev - 1`` regular intervals and one longer last
    one per rev [s]."""
    out, t = [], t0_s
    for _ in range(n_revs):
        for k in range(per_rev):
            out.append(t)
            t += last_s if k == per_rev - 1 else dt_s
    return out


def test_blocks_serve_the_rows_of_the_whole_run():
    """The first block holds as many rows as the last run served; the values served are
    those of evaluating each run's instants at once, and ``prepare`` sees every run whole."""
    def evaluate(T):
        return np.sin(40.0 * T) + T * T

    runs, prepared, where = [], [], []

    class Recording(AheadCache):
        def _predict(self, start):
            super()._predict(start)
            runs.append(self._T.copy())

        def sample(self, start):
            out = super().sample(start)
            where.append((len(runs) - 1, self.i - 1))  # the run and row served
            return out

    cache = Recording(evaluate, [0.0, 1e-6, 3e-6], 10.0, prepare=lambda T: prepared.append(T.copy()))
    starts = _rev_starts(6)
    served = [cache.get(s).copy() for s in starts]
    for v, (run, row) in zip(served, where):
        assert np.array_equal(v, evaluate(runs[run])[row])
    # Runs of more than one row were prepared whole, before evaluation.
    assert [len(T) for T in prepared] == [len(T) for T in runs if len(T) > 1]
    # Steady state: each run is evaluated only as far as the rev it serves.
    assert cache.batch > 64
    assert len(cache._samples) == 64 < len(cache._starts)


def test_sensor_rows_do_not_depend_on_the_block():
    """The sensors' hub and board values at a run's instants, evaluated in two blocks, are
    bit for bit those of one evaluation of the whole run."""
    m = Model(resolve(str(SCENARIOS / "paper_2011.toml"), {}, 2.0))
    sens = m.sensors
    sens.flap.ensure(1.5)
    for ahead in sens._ahead:
        T = 0.5 + (1 / 3200) * np.arange(128)[:, None] + ahead.offsets
        whole = ahead.evaluate(T)
        blocks = np.concatenate([ahead.evaluate(T[:64]), ahead.evaluate(T[64:100]), ahead.evaluate(T[100:])])
        assert np.array_equal(whole, blocks)
        assert ahead.to_counts(whole).tolist() == ahead.to_counts(blocks).tolist()


def test_counts_are_python_ints_as_the_sensor_model_says():
    """``SensorModel.int_counts``: every count the hub and the boards are given is a Python
    ``int``, without noise and with it (the packet replay then checks only their range)."""
    from types import SimpleNamespace

    for over in ({}, {"sensors.noise_g": 0.01, "sensors.hall_noise_deg": 0.05}):
        sens = Model(resolve(str(SCENARIOS / "paper_2011.toml"), over, 0.5)).sensors
        assert sens.int_counts is True
        got = []
        for k in range(80):
            rec = SimpleNamespace(values={})
            t = 0.01 + k / 3200
            got += sens.hub_counts(rec, t, ())
            for i in range(len(sens.boards)):
                got += sens.board_counts(i, rec, t, ())
        assert got and {type(c) for c in got} == {int}


def test_counts_lie_in_the_range_the_sensor_model_vouches_for():
    """``SensorModel.count_range``: 0 to the A/D's full count, and every count of the hub
    and the boards in it: a flap far beyond full scale without noise, and noise of the
    size of the range (the boards' rails then reached)."""
    from types import SimpleNamespace

    for over in ({"inputs.lateral_cyclic.amplitude": 40.0, "sensors.range_g": 0.05},
                 {"sensors.noise_g": 2.0, "sensors.hall_noise_deg": 60.0}):
        sens = Model(resolve(str(SCENARIOS / "paper_2011.toml"), over, 0.5)).sensors
        assert sens.count_range(0) == (0, sens.hall.top) == (0, 4095)
        got = {node: [] for node in range(1 + len(sens.boards))}
        for k in range(400):
            rec = SimpleNamespace(values={})
            t = 0.01 + k / 3200
            got[0] += sens.hub_counts(rec, t, ())
            for i in range(len(sens.boards)):
                got[i + 1] += sens.board_counts(i, rec, t, ())
        for node, counts in got.items():
            lo, hi = sens.count_range(node)
            assert lo <= min(counts) and max(counts) <= hi
            if node:
                assert (lo, hi) == (0, sens.boards[node - 1].top)
                assert {lo, hi} <= set(counts) or "sensors.noise_g" not in over  # both rails reached
