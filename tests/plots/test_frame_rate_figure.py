"""The frame-rate study's figure: found through latency_model.drawing, units on every axis, the
lowest adequate rate marked, the points where the study puts them."""

import re

import numpy as np
from matplotlib.figure import Figure

import latency_model  # noqa: F401  (registers the figures)
from latency_model.drawing import kinds
from latency_model.studies.frame_rate import FrameRatePoint, FrameRateStudy, data_rate, lowest_adequate

UNIT = re.compile(r"\[[^\]]+\]")


def _study(check=None):
    pts = []
    for r, e, dpm in ((50.0, -0.4, -20.0), (200.0, -0.12, -5.0), (1000.0, -0.03, -1.0)):
        ok = abs(e) <= 0.05 and abs(dpm) <= 2.0
        pts.append(FrameRatePoint(rate_hz=r, g_max=5 * (1 + e), g_max_error=e, g_max_equivalent=5 * (1 + e) * 0.99,
                                  phase_margin_deg=40 + dpm, phase_margin_change_deg=dpm, gain_crossover_hz=7.0,
                                  estimate_rms_error_rad=1e-3 / r ** 0.5, estimate_rms_error_fraction=0.01,
                                  stable_at_design_gain=True, adequate=ok, revs=1, frames=int(r * 0.2),
                                  **data_rate(n_inputs=4, n_outputs=3, rate_hz=r)))
    return FrameRateStudy(scenario="synthetic", law="individual", design_gain=2.0,
                          reference={"g_max": 5.0, "phase_margin_deg": 40.0, "sample_rate_hz": 320.0},
                          points=tuple(pts), gain_tolerance=0.05, phase_tolerance_deg=2.0,
                          lowest_adequate_hz=lowest_adequate(pts), interface={}, check=check)


def test_registered_and_units_on_every_axis():
    assert "frame_rate" in kinds()
    fig = _study().plot()
    assert isinstance(fig, Figure) and len(fig.axes) == 4  # three panels and the error's second axis
    for ax in fig.axes:
        xl = " ".join(a.get_xlabel() for a in ax.get_shared_x_axes().get_siblings(ax))
        assert UNIT.search(xl) and UNIT.search(ax.get_ylabel()), (xl, ax.get_ylabel())


def _is(values, expected) -> bool:
    v = np.asarray(values, dtype=float)
    return v.shape == (len(expected),) and np.allclose(v, expected)


def test_points_and_marks_are_the_studys():
    s = _study(check={"rate_hz": 1000.0, "g_max_des": 4.8})
    fig = s.plot()
    a1, a2, a3 = fig.axes[:3]
    x, y = a1.lines[0].get_data()
    assert list(x) == [50.0, 200.0, 1000.0] and np.allclose(y, [-40.0, -12.0, -3.0])
    assert any(_is(ln.get_xdata(), [1000.0]) and _is(ln.get_ydata(), [-4.0]) for ln in a1.lines)
    assert np.allclose(a3.lines[0].get_ydata(), [p.one_rotor_bit_s / 1e3 for p in s.points])
    # the lowest adequate rate, 1000 Hz, marked on every panel and named in the title
    for a in (a1, a2, a3):
        assert any(_is(ln.get_xdata(), [1000.0, 1000.0]) for ln in a.lines)
    assert "1000 Hz" in a1.get_title()
