"""Figures: each is a Figure with units on every axis, shows what it claims, and needs no pyplot."""

import re
import subprocess
import sys

import numpy as np
import pytest
from conftest import SCENARIOS
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.text import Text

import latency_model as lm
from latency_model import plots
from latency_model.delay.fit import COHERENCE_MIN
from latency_model.plots.timeline import _frame_transmissions

UNIT = re.compile(r"\[[^\]]+\]")
NUMBER = re.compile(r"[−+\-]?[\d.]+(e[−+\-]?\d+)?")
DURATION = 6.0
CHIRP = {"kind": "chirp", "amplitude": 2.0, "f0_hz": 0.2, "f1_hz": 10.0, "duration_s": DURATION}
OVERRUN = {"uart.baud": 230400, "flap.enabled": False}


@pytest.fixture(scope="module")
def timing_run(paper_path):
    return lm.run(paper_path, duration_s=0.05)


@pytest.fixture(scope="module")
def overrun_run(paper_path):
    return lm.run(paper_path, overrides=OVERRUN, duration_s=0.1)


@pytest.fixture(scope="module")
def physics_run(paper_path):
    return lm.run(paper_path, duration_s=DURATION,
                  overrides={"inputs.lateral_cyclic": CHIRP, "delay.crossover_hz": [2.0, 3.0]})


def _label(ax, axis):
    """An axis's label, or that of an axis sharing it (stacked panels label the bottom one)."""
    get = "get_xlabel" if axis == "x" else "get_ylabel"
    shared = ax.get_shared_x_axes() if axis == "x" else ax.get_shared_y_axes()
    return " ".join(getattr(a, get)() for a in shared.get_siblings(ax))


def _categorical(axis) -> bool:
    """Ticks named, not numbered (the timeline's lanes): no unit to give."""
    labels = [t.get_text() for t in axis.get_ticklabels() if t.get_text()]
    return bool(labels) and not any(NUMBER.fullmatch(t) for t in labels)


def assert_units(fig):
    assert isinstance(fig, Figure)
    assert fig.axes
    for ax in fig.axes:
        assert UNIT.search(_label(ax, "x")), f"no unit on x of {ax.get_title()!r}: {_label(ax, 'x')!r}"
        assert _categorical(ax.yaxis) or UNIT.search(ax.get_ylabel()), \
            f"no unit on y of {ax.get_title()!r}: {ax.get_ylabel()!r}"


def _text_boxes(fig, ax):
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    r = canvas.get_renderer()
    return [(t.get_text(), t.get_window_extent(r)) for t in ax.texts if t.get_text().strip()], ax.get_window_extent(r)


def test_unit_check_fails_without_a_unit():
    fig = Figure()
    ax = fig.add_subplot()
    ax.set_xlabel("time [s]")
    ax.set_ylabel("flap")
    with pytest.raises(AssertionError):
        assert_units(fig)


def test_timeline_figure_units(timing_run):
    assert_units(plots.timeline_figure(timing_run, frame=1))


@pytest.mark.parametrize("make", [plots.history_figure, plots.correlation_figure, plots.transient_figure],
                         ids=lambda f: f.__name__)
def test_physics_figures_units(physics_run, make):
    assert_units(make(physics_run))


def test_history_with_pitch_rate_units():
    r = lm.run(SCENARIOS / "paper_2011_pitch_rate.toml", duration_s=1.0)
    fig = plots.history_figure(r)
    assert len(fig.axes) == 4  # the pitch rate on a twin axis
    assert_units(fig)
    assert "Figure 13" in fig.axes[0].get_title()


def test_delay_figures_units(physics_run):
    figs = plots.delay_figures(physics_run)
    assert set(figs) == {"bode", "plant"}
    for fig in figs.values():
        assert_units(fig)


@pytest.mark.parametrize("baud", [230400, 115200])
def test_overrun_timeline_covers_the_whole_cycle(overrun_run, paper_path, baud):
    r = overrun_run if baud == 230400 else lm.run(paper_path, overrides={**OVERRUN, "uart.baud": baud},
                                                   duration_s=0.1)
    row = r.frames.set_index("frame").loc[0]
    period = r.model.scenario.nominal_frame_period_s
    assert row["cycle_s"] > period  # the case is an overrun
    last = max(tx.last_end_s for link in (r.model.slipring, r.model.databus)
               for tx in _frame_transmissions(r.model, link, 0))
    ax = plots.timeline_figure(r, frame=0).axes[0]
    assert ax.get_xlim()[1] >= (last - row["trigger_s"]) * 1e6
    texts = [t.get_text() for t in ax.texts]
    assert any("next trigger" in t for t in texts)
    slack = [t for t in ax.texts if "slack" in t.get_text()]
    assert len(slack) == 1 and "-" in slack[0].get_text() and slack[0].get_color() == "tab:red"


def test_timeline_slack_positive_when_the_cycle_fits(timing_run):
    ax = plots.timeline_figure(timing_run, frame=1).axes[0]
    (slack,) = [t for t in ax.texts if "slack" in t.get_text()]
    assert "+" in slack.get_text()


@pytest.mark.parametrize("case", ["fits", "overrun"])
def test_timeline_labels_inside_and_apart(timing_run, overrun_run, case):
    r, frame = (timing_run, 1) if case == "fits" else (overrun_run, 0)
    fig = plots.timeline_figure(r, frame=frame)
    boxes, frame_box = _text_boxes(fig, fig.axes[0])
    for text, b in boxes:
        assert frame_box.contains(b.x0, b.y0) and frame_box.contains(b.x1, b.y1), f"{text!r} outside the axes"
    for i, (ta, a) in enumerate(boxes):
        for tb, b in boxes[i + 1:]:
            assert not a.overlaps(b), f"{ta!r} overlaps {tb!r}"


def test_timeline_rejects_an_unknown_frame(timing_run):
    with pytest.raises(ValueError, match="frame = 10000"):
        plots.timeline_figure(timing_run, frame=10000)


def _delay_data(r):
    d = r.delay
    lo = d.loes
    return ({"fr": d.fr, "tau": d.recommended.tau_s, "gain": d.pure_delay.K},
            d.fits["frequency_domain"].extra["band_hz"], {"K": lo.K, "tau_s": lo.tau_s, "T_s": lo.T_s})


def test_bode_limits_come_from_coherent_points(physics_run):
    a, band, loes = _delay_data(physics_run)
    fr = a["fr"]
    fig = plots.bode_figure(fr, band_hz=band, tau_s=a["tau"], gain=a["gain"], loes=loes, rev_hz=5.0)
    ax_mag, ax_ph = fig.axes[0], fig.axes[1]
    ok = fr.coherence >= COHERENCE_MIN
    mag = fr.magnitude_db
    lo, hi = ax_mag.get_ylim()
    assert lo <= mag[ok].min() and hi >= mag[ok].max()
    span = mag[ok].max() - mag[ok].min()
    assert hi - lo < span + 2.5  # padded, not stretched
    # The check means something: the incoherent points would have stretched the axis.
    x_lo, x_hi = ax_mag.get_xlim()
    shown = ~ok & (fr.f_hz > 0) & (fr.f_hz <= 2 * band[1])
    assert np.any((mag[shown] > hi) | (mag[shown] < lo))
    assert x_hi < 2 * band[1]
    plo, phi = ax_ph.get_ylim()
    assert phi - plo < 60.0  # a 4 ms delay to ~17 Hz is ~26 deg, not ±150


def test_bode_marks_and_band(physics_run):
    a, band, loes = _delay_data(physics_run)
    fig = plots.bode_figure(a["fr"], band_hz=band, tau_s=a["tau"], gain=a["gain"], loes=loes, rev_hz=5.0,
                            crossover_hz=[2.0, 3.0])
    texts = " ".join(t.get_text() for t in fig.axes[0].texts)
    for label in ("1/rev", "2/rev", "crossover 2 Hz", "crossover 3 Hz"):
        assert label in texts
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert any(t.startswith("fit band") for t in legend)
    assert "residual" in fig.axes[2].get_ylabel()
    assert [ln.get_label() for ln in fig.axes[2].get_lines() if ln.get_label().startswith("data")] == [
        "data − pure delay", "data − LOES"]


def test_bode_without_loes(physics_run):
    a, band, _ = _delay_data(physics_run)
    fig = plots.bode_figure(a["fr"], band_hz=band, tau_s=a["tau"], gain=a["gain"])
    assert_units(fig)


def test_plant_phase_is_unwrapped(physics_run):
    tpp = physics_run.delay.plant.tpp  # a typed PlantCurve
    fig = plots.plant_figure(tpp=(tpp.identified, tpp.analytic_H))
    ph = fig.axes[1].get_lines()[0].get_ydata()
    ph = ph[np.isfinite(ph)]
    assert ph.size > 10 and np.max(np.abs(np.diff(ph))) < 90.0
    assert_units(fig)
    with pytest.raises(ValueError):
        plots.plant_figure()


@pytest.mark.parametrize("scenario, titles", [
    ("paper_2011_position_error", ["Figure 14"]),
    ("paper_2011_no_coriolis", ["Figure 15"]),
    ("paper_2011_pitch_rate", ["exact", "Figure 16", "Figure 17"]),
])
def test_correlation_panels_name_their_paper_figure(scenario, titles):
    r = lm.run(SCENARIOS / f"{scenario}.toml", duration_s=1.0)
    got = [ax.get_title() for ax in plots.correlation_figure(r).axes]
    for want, title in zip(titles, got):
        assert want in title
    if scenario != "paper_2011_pitch_rate":
        assert not any(t.startswith("Figure 16") for t in got)


def test_transient_is_figure_18(physics_run):
    assert "Figure 18" in plots.transient_figure(physics_run).axes[0].get_title()


def test_no_pyplot_and_files_written(tmp_path):
    """Importing the package and writing the timing figure load no pyplot (no backend is chosen)."""
    code = ("import sys, latency_model as lm\n"
            "from latency_model.plots import delay_pngs, physics_pngs, timeline_png\n"
            "assert 'matplotlib.pyplot' not in sys.modules\n"
            f"r = lm.run({str(SCENARIOS / 'paper_2011.toml')!r}, duration_s=0.05)\n"
            f"p = timeline_png(r, {str(tmp_path / 't.png')!r})\n"
            "assert 'matplotlib.pyplot' not in sys.modules, 'pyplot imported'\n"
            "print(p)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "t.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
def test_run_write_makes_every_png(physics_run, tmp_path):
    written = {p.name for p in physics_run.write(tmp_path)}
    assert {"timeline.png", "history.png", "correlation.png", "transient.png", "bode.png", "plant.png"} <= written


def test_result_plot_methods(physics_run):
    for kind in ("timeline", "history", "correlation", "transient", "bode", "plant"):
        assert_units(physics_run.plot(kind))
    assert_units(physics_run.delay.plot())
    with pytest.raises(ValueError, match="allowed 'timeline'"):
        physics_run.plot("scope")


# -- legends and labels that a reader can read --------------------------------------------------------------
def _drawn(fig):
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return canvas.get_renderer()


def test_feasibility_labels_of_close_marks_do_not_overlap_and_the_legend_is_off_the_map():
    from latency_model.plots.budget import feasibility_figure

    baud = np.geomspace(150e3, 600e3, 20)
    spr = np.array([32, 48, 64, 96])
    min_baud = 3.7 * spr * 1e3  # any boundary: the figure only draws it
    grid = {"baud": baud, "samples_per_rev": spr, "rpm": 300.0, "brg_mode": "exact", "fcy_hz": 36.8e6,
            "min_baud_bps": min_baud, "hub_slack_s": (baud[None, :] - min_baud[:, None]) * 1e-9}
    # The scenario and the minimum achievable baud: 6 % apart at the same samples/rev, as on the paper's rig.
    fig = feasibility_figure(grid, marks={"scenario (256 k, 64/rev)": (256e3, 64),
                                          "min achievable 242.1 k (DES)": (242.1e3, 64)})
    r = _drawn(fig)
    ax = fig.axes[0]
    labels = [Text.get_window_extent(t, r) for t in ax.texts]  # the text alone, not its leader line
    assert len(labels) == 2 and not labels[0].overlaps(labels[1])
    legend = ax.get_legend().get_window_extent(r)
    assert not legend.overlaps(ax.get_window_extent(r))
    assert not legend.overlaps(ax.title.get_window_extent(r))


def test_multiblade_legend_is_outside_every_axes():
    from latency_model.plots.rotor import multiblade_vs_truth

    t = np.linspace(0.0, 1.0, 200)
    truth = {k: np.sin(2 * np.pi * 5 * t + p) for k, p in (("beta1c", 0.0), ("beta1s", 1.0))}
    est = {k: np.roll(v, 3) for k, v in truth.items()}
    fig = multiblade_vs_truth(t, est, truth, compensated=truth)
    r = _drawn(fig)
    (legend,) = fig.legends
    box = legend.get_window_extent(r)
    assert all(not box.overlaps(ax.get_window_extent(r)) for ax in fig.axes)


def _inside_and_apart(fig):
    """Every panel's drawn texts (tick labels, axis labels, title, legend) inside the figure, and none of
    them over another panel's frame (twin axes share theirs)."""
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    r = canvas.get_renderer()
    page = fig.bbox
    axes = fig.axes
    for ax in axes:
        b = ax.get_tightbbox(r)
        assert page.x0 - 1 <= b.x0 and b.x1 <= page.x1 + 1 and page.y0 - 1 <= b.y0 and b.y1 <= page.y1 + 1, \
            f"a text of {ax.get_title() or ax.get_ylabel()!r} outside the figure: {b} in {page}"
        for other in axes:
            if other is ax or other.get_position().bounds == ax.get_position().bounds:
                continue
            f = other.get_window_extent(r)
            name, over = ax.get_title() or ax.get_ylabel(), other.get_title() or other.get_ylabel()
            assert not (b.x0 < f.x1 - 1 and f.x0 < b.x1 - 1 and b.y0 < f.y1 - 1 and f.y0 < b.y1 - 1), \
                f"a text of {name!r} over the panel {over!r}"


@pytest.mark.parametrize("kind", ["timeline", "history", "correlation", "transient", "bode", "plant"])
def test_written_figures_keep_their_texts_inside(physics_run, kind):
    """The fixed margins a written figure gets in place of constrained layout hold every text."""
    from latency_model.plots._figure import fixed_layout

    fig = physics_run.plot(kind)
    fixed_layout(fig)
    _inside_and_apart(fig)


def test_a_written_figure_has_no_layout_engine_left(tmp_path):
    """Fixed margins replace constrained layout with no engine at all: with any engine (even the "none"
    placeholder) savefig would draw the whole figure once more before drawing it into the file."""
    from latency_model.plots._figure import new_figure, write_png

    fig = new_figure(6.0, 4.0)
    fig.subplots(2, 1, sharex=True)[1].set_xlabel("time [s]")
    path = write_png(fig, tmp_path / "f.png")
    assert fig.get_layout_engine() is None
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_figure_with_a_colorbar_keeps_its_layout(tmp_path):
    """A colorbar is placed by the layout engine: such a figure is written with constrained layout, the
    colorbar beside its panel, not over it."""
    from matplotlib.layout_engine import ConstrainedLayoutEngine

    from latency_model.plots._figure import new_figure, write_png

    fig = new_figure(8.0, 5.0)
    ax = fig.add_subplot()
    ax.set_xlabel("baud [kbit/s]")
    ax.set_ylabel("samples per rev [-]")
    fig.colorbar(ax.pcolormesh(np.arange(16.0).reshape(4, 4)), ax=ax, label="slack [us]")
    write_png(fig, tmp_path / "f.png")
    assert isinstance(fig.get_layout_engine(), ConstrainedLayoutEngine)
    _inside_and_apart(fig)


def _bode_like(x_lo_hz: float, x_hi_hz: float):
    """Two stacked log-frequency panels with both grids, the view well inside its end decades."""
    from latency_model.plots._figure import new_figure

    fig = new_figure(6.0, 5.0)
    axs = fig.subplots(2, 1, sharex=True)
    f = np.geomspace(x_lo_hz, x_hi_hz, 200)
    axs[0].semilogx(f, 20 * np.log10(1 / np.abs(1 + 1j * f / 3.0)))
    axs[1].semilogx(f, -np.degrees(np.arctan(f / 3.0)))
    for ax in axs:
        ax.grid(True, which="both", lw=0.3)
    axs[1].set_xlim(x_lo_hz, x_hi_hz)
    axs[1].set_xlabel("frequency [Hz]")
    return fig


@pytest.mark.parametrize("x_lim", [(0.27, 43.0), (0.1, 100.0), (1.7, 2.4)])
def test_log_axes_are_written_with_only_their_ticks_in_view_and_the_same_pixels(tmp_path, x_lim):
    """The picture of a log axis written with its ticks cut to the view is that of the whole tick set
    (decade edges exactly at the limits, a view inside one decade), and its locators are put back."""
    from matplotlib.ticker import LogLocator

    from latency_model.plots._figure import fixed_layout, write_png

    cut, whole = _bode_like(*x_lim), _bode_like(*x_lim)
    write_png(cut, tmp_path / "cut.png")
    fixed_layout(whole)
    whole.savefig(tmp_path / "whole.png", dpi=110, format="png", pil_kwargs={"compress_level": 3})
    assert (tmp_path / "cut.png").read_bytes() == (tmp_path / "whole.png").read_bytes()
    made = [sum(len(a.majorTicks) + len(a.minorTicks) for a in (ax.xaxis,)) for ax in (cut.axes[0], whole.axes[0])]
    assert made[0] <= made[1]
    if x_lim == (0.27, 43.0):
        assert made[0] < made[1]  # the decades' ticks outside 0.27-43 Hz were never made
    for ax in cut.axes:
        assert type(ax.xaxis.get_major_locator()) is LogLocator and ax.xaxis.get_major_locator().axis is not None


def test_a_figure_made_ahead_is_taken_once_with_its_ticks():
    """:func:`prebuild` makes the grid's ticks; :func:`new_subplots` gives that figure once, then new ones;
    the tick hint is not part of the grid (any hint finds the figure)."""
    from latency_model.plots._figure import _PREBUILT, Grid, new_subplots, prebuild

    grid = Grid(width_in=4.0, height_in=3.0, nrows=2, sharex=True, ticks=(3, 12, 6, 1))
    _PREBUILT.pop(grid, None)
    try:
        prebuild([grid])
        made = _PREBUILT[grid][0]
        fig, axs = new_subplots(Grid(width_in=4.0, height_in=3.0, nrows=2, sharex=True))
        assert (fig, axs) == made and len(axs) == 2 and axs[1].get_shared_x_axes().joined(axs[0], axs[1])
        assert [(len(ax.xaxis.majorTicks), len(ax.xaxis.minorTicks), len(ax.yaxis.majorTicks),
                 len(ax.yaxis.minorTicks)) for ax in axs] == [(3, 12, 6, 1)] * 2
        again, _ = new_subplots(grid)
        assert again is not fig and tuple(again.get_size_inches()) == (4.0, 3.0)
    finally:
        _PREBUILT.pop(grid, None)
