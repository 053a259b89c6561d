"""Healthy runs raise no fault flag: no channel declared failed, every estimate VALID.

The case that matters: a run longer than its chirp. When the chirp ends the flap settles and
every channel goes quiet; a reference sitting on a count boundary toggles between two counts,
which is not motion. Taken for motion, it would declare the outboard 7.75 in accelerometer
``stuck`` about 1.1 s after the chirp ended and flag every later estimate REDUCED. The stuck
test asks a reference to span ``REFERENCE_SPAN_COUNTS`` counts smoothly over the same frames
(physics/accommodation.py).
"""

import numpy as np
import pytest
from conftest import PAPER
from hypothesis import given, settings
from hypothesis import strategies as st

import latency_model as lm
from latency_model.physics.accommodation import VALID

STUCK = PAPER.parent / "faults_stuck_outboard_accel.toml"


def _flags(r):
    """(statuses that are not VALID, the observer's declarations) of a run."""
    s = r.traces["status"].to_numpy()
    return int((s != VALID).sum()), list(r.model.observer.events)


def _chirp(duration_s, amplitude=2.0, f1_hz=10.0, start_s=0.0):
    return {"kind": "chirp", "amplitude": amplitude, "f0_hz": 0.2, "f1_hz": f1_hz, "duration_s": duration_s,
            "start_s": start_s, "sweep": "linear"}


def test_a_run_longer_than_its_chirp_raises_no_stuck_alarm():
    """The paper's rig, a 3 s chirp in a 6 s run: the case that raised ``stuck`` at 4.15 s."""
    r = lm.run(PAPER, duration_s=6.0, overrides={"inputs.lateral_cyclic": _chirp(3.0)})
    assert _flags(r) == (0, [])
    assert r.summary["estimate_status"]["counts"]["valid"] == len(r.traces)


def test_the_shipped_stuck_fault_is_still_declared_at_the_same_frame():
    """The shipped fault (channel 5 of the outboard board frozen from 12 s for 3 s) is declared
    stuck ``stuck_frames`` frames after the channel's last change, and recovers; the rest of the
    run is VALID (the run is cut at 16 s to keep the test short)."""
    r = lm.run(STUCK, duration_s=16.0)
    ev = r.model.observer.events
    assert [e[2:] for e in ev] == [("1:5", "failed", "stuck"), ("1:5", "recovered", "stuck")]
    t_fail, frame_fail = ev[0][0], ev[0][1]
    tr = r.traces
    fr = tr["frame"].to_numpy()
    # The channel holds the count of the first frame sampled from 12 s (its last change, the
    # chirp moves it every frame): identical for stuck_frames = 32 frames at that frame + 31.
    first_frozen = int(fr[np.argmax(tr["t_sample_s"].to_numpy() >= 12.0)])
    assert frame_fail == first_frozen + 32 - 1
    assert 12.0 < t_fail < 12.0 + 32 / 320 + 0.005
    s = tr["status"].to_numpy()
    assert (s[fr < frame_fail] == VALID).all() and (s[fr >= frame_fail][:10] != VALID).all()
    t_rec = ev[1][0]
    assert 15.0 < t_rec < 15.1
    assert (s[tr["estimate_s"].to_numpy() > t_rec + 0.5] == VALID).all()


@st.composite
def healthy(draw):
    """A healthy scenario: the paper's rig at a random speed and rate, a chirp shorter than the
    run, and after it nothing, a constant step, a sine or a toggle on another input; sensor noise
    on or off."""
    duration = draw(st.floats(2.0, 4.0))
    chirp_s = draw(st.floats(0.5, duration - 0.5))
    spr = draw(st.sampled_from([32, 48, 64, 96, 128]))
    ov = {"duration_s": duration,
          "rotor.rpm": draw(st.floats(250.0, 340.0)),
          "clock.samples_per_rev": spr,
          "uart.baud": 921600 if spr > 64 else draw(st.sampled_from([460800, 921600])),
          "inputs.lateral_cyclic": _chirp(chirp_s, amplitude=draw(st.floats(0.5, 3.0)),
                                          f1_hz=draw(st.floats(2.0, 10.0)))}
    after = draw(st.sampled_from(["none", "collective_step", "sine", "toggle"]))
    if after == "collective_step":
        ov["inputs.collective"] = {"kind": "constant", "value": draw(st.floats(6.0, 12.0))}
    elif after == "sine":
        ov["inputs.longitudinal_cyclic"] = {"kind": "sine", "amplitude": draw(st.floats(0.05, 1.0)),
                                            "freq_hz": draw(st.floats(0.3, 8.0))}
    elif after == "toggle":
        ov["inputs.pitch_rate"] = {"kind": "toggle", "amplitude": draw(st.floats(1.0, 30.0)),
                                   "half_period_s": 1.0, "start_s": chirp_s}
    if draw(st.booleans()):
        ov["sensors.noise_g"] = draw(st.sampled_from([0.001, 0.005]))
    return ov


@pytest.mark.slow
@settings(max_examples=30, deadline=None)
@given(healthy())
def test_healthy_runs_of_any_length_raise_no_fault_flag(ov):
    r = lm.run(PAPER, duration_s=ov.pop("duration_s"), overrides=ov)
    assert _flags(r) == (0, [])
    assert r.summary["estimate_status"]["events"] == []
