"""The loop study's runs beside each other (:func:`latency_model.studies.loop._beside`): a forked
child's value is the local call's, a failing child is replaced by the local call (its error raised
here), and the bracket of :func:`~latency_model.studies.loop.des_limit` is the serial one, run for run."""

from __future__ import annotations

import os

import numpy as np
import pytest

from latency_model.studies import loop as loop_mod
from latency_model.studies.loop import DesPoint, _beside, des_limit


def _value():
    rng = np.random.default_rng(7)
    return {"x": rng.standard_normal(5), "pid": os.getpid()}


def test_the_childs_value_is_the_local_one_pickled_back():
    got = _beside(_value, "test")()
    want = _value()
    assert np.array_equal(got["x"], want["x"])
    if loop_mod.can_fork():
        assert got["pid"] != os.getpid()  # computed in the child


def test_serial_switch_computes_here(monkeypatch):
    monkeypatch.setenv("LATENCY_MODEL_SERIAL_WRITE", "1")
    assert _beside(_value, "test")()["pid"] == os.getpid()


def test_a_failing_child_is_replaced_by_the_local_call_and_its_error():
    calls = []

    def bad():
        calls.append(os.getpid())
        raise ValueError("too short a free decay")

    result = _beside(bad, "test")
    with pytest.raises(ValueError, match="too short a free decay"):
        result()
    assert calls == [os.getpid()]  # the child's call is not in this process's list; the local one is


def test_discard_only_waits_for_the_child(children):
    before = children()  # other tests' processes (a pool) may live on in this worker
    result = _beside(_value, "test")
    assert children() - before  # the run's child
    assert result(discard=True) is None
    assert children() <= before  # reaped


def _fake_point(scn, g, *, burst_hz, band_hz=None, **_):
    s = 3.0 * (g - 4.87) + 0.4 * (g - 4.87) ** 2  # σ(g) [rad/s], zero at g = 4.87
    return DesPoint(gain=float(g), pole_rad_s=complex(s, 60.0), damping_ratio=-s / abs(complex(s, 60.0)),
                    frequency_hz=60.0 / (2 * np.pi), fit_residual=0.0, limit_hits={})


@pytest.mark.parametrize("guess", [4.8, 3.0, 7.0])
def test_the_bracket_is_the_serial_one(monkeypatch, guess):
    monkeypatch.setattr(loop_mod, "des_point", _fake_point)
    g, runs = des_limit(None, guess, rtol=1e-4, burst_hz=9.5)
    monkeypatch.setenv("LATENCY_MODEL_SERIAL_WRITE", "1")
    g_serial, runs_serial = des_limit(None, guess, rtol=1e-4, burst_hz=9.5)
    assert g == g_serial and runs == runs_serial
    assert [p.gain for p in runs[:2]] == [0.95 * guess, 1.05 * guess]
    assert g == pytest.approx(4.87, rel=1e-4)
