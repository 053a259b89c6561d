"""What every figure module shares: a Figure without pyplot, a PNG writer, axis limits,
and labelled frequency marks.

Figures are built as :class:`matplotlib.figure.Figure` objects, never through pyplot, so
that importing the package selects no backend and keeps no global figure list: files are
written headless by the Agg canvas that :meth:`Figure.savefig` picks for PNG, and a
notebook displays the returned Figure inline like any other value.
"""

from __future__ import annotations

import dataclasses
import functools
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # annotations only: the import is paid where it is used
    from matplotlib.figure import Figure

from latency_model.drawing import drawer
from latency_model.fileio import atomic_open

#: Frequency marks closer than this fraction of the x-range get staggered labels [-].
_MARK_MIN_SEP = 0.025
#: Resolution of the PNG files [dots per inch].
PNG_DPI = 110
#: zlib level of the PNG files [-]: 3 compresses the figures' flat colours within a few per cent of the
#: default 6, in half its time (measured on this project's figures: 0.35 s against 0.54 s for a run's six).
PNG_COMPRESS_LEVEL = 3
#: Height of a panel's title, its baseline above the panel's top, in axes units [-]: given, matplotlib puts the
#: title there instead of measuring every tick label of the panel and its twins first to clear them (where no
#: tick label is above the panel, the same place).
TITLE_Y = 1.0


def new_figure(width_in: float, height_in: float) -> Figure:
    """An empty Figure of ``width_in`` × ``height_in`` [in], with constrained layout
    (so axis labels, titles and legends are never cut at the figure's edge)."""
    from matplotlib.figure import Figure

    return Figure(figsize=(width_in, height_in), layout="constrained")


@dataclasses.dataclass(frozen=True, kw_only=True)
class Grid:
    """A figure's size and its grid of panels, as :meth:`matplotlib.figure.Figure.subplots` makes them
    (:func:`new_subplots`), and the ticks a figure of it usually draws (:func:`prebuild`).

    Attributes
    ----------
    width_in, height_in : float
        Size of the figure [in].
    nrows, ncols : int
        Panels down and across [-].
    sharex : bool or str
        ``Figure.subplots``'s ``sharex`` (True, ``"col"``, ...).
    squeeze : bool
        ``Figure.subplots``'s ``squeeze``: one panel as an Axes, one row or column as a 1-D array.
    height_ratios : tuple of float or None
        Relative panel heights, top first [-].
    ticks : tuple of int
        Major and minor ticks of each panel's x axis, then of its y axis, that :func:`prebuild` makes ahead
        [-]; only a hint (a figure makes any more it needs when drawn), not part of what the grid is.
    """

    width_in: float
    height_in: float
    nrows: int = 1
    ncols: int = 1
    sharex: bool | str = False
    squeeze: bool = True
    height_ratios: tuple | None = None
    ticks: tuple = dataclasses.field(default=(10, 1, 10, 1), compare=False)


#: Figures made ahead by :func:`prebuild`, each grid's in a list: taken, once each, by :func:`new_subplots`.
_PREBUILT: dict[Grid, list] = {}


def _build(grid: Grid):
    fig = new_figure(grid.width_in, grid.height_in)
    ratios = None if grid.height_ratios is None else list(grid.height_ratios)
    return fig, fig.subplots(grid.nrows, grid.ncols, sharex=grid.sharex, squeeze=grid.squeeze,
                             height_ratios=ratios)


def new_subplots(grid: Grid):
    """A new Figure (:func:`new_figure`) with the panels of ``grid``: one :func:`prebuild` made if there is
    one, else made now; the two are the same (the ticks made ahead are those drawing would make).

    Parameters
    ----------
    grid : Grid
        The figure's size [in] and panels.

    Returns
    -------
    (Figure, Axes or ndarray of Axes)
        As ``Figure.subplots`` returns them.
    """
    made = _PREBUILT.get(grid)
    return made.pop() if made else _build(grid)


def prebuild(grids) -> None:
    """Make a figure of each of ``grids`` ahead, with the ticks of :attr:`Grid.ticks` on every panel, for
    :func:`new_subplots` to take later in this process.

    Making the panels and their ticks (each tick two marks, a grid line and two labels) is a quarter of
    drawing a figure of many panels (measured on the Bode figures), and none of it depends on what the figure
    shows: a process that waits for the data (the figure worker while the run computes) makes them meanwhile.
    Nothing is measured or rendered ahead, so no font is loaded: a process forked afterwards (the worker's
    fork, which draws half the figures) may take them too. (A mathtext string parsed ahead, then drawn in such
    a fork, failed now and then in FreeType, "too many hints": matplotlib reloads its fonts in a forked
    process.)

    Parameters
    ----------
    grids : iterable of Grid
        One figure each (a grid given twice: two figures).
    """
    for grid in grids:
        fig, axs = _build(grid)
        x_major, x_minor, y_major, y_minor = grid.ticks
        for ax in np.ravel(axs):
            for axis, major, minor in ((ax.xaxis, x_major, x_minor), (ax.yaxis, y_major, y_minor)):
                axis.get_major_ticks(max(major, 1))
                axis.get_minor_ticks(max(minor, 1))
        _PREBUILT.setdefault(grid, []).append((fig, axs))


#: Fixed margins of a written figure [in]: room for tick labels and an axis label on the
#: left and at the bottom, a title on top, a twin axis's labels on the right.
_MARGIN_IN = {"left": 0.78, "bottom": 0.52, "top": 0.12, "title": 0.26, "suptitle": 0.3, "right": 0.15,
              "twin": 0.62}
#: Gap between panels [in]: bare, plus tick labels, an axis label and a title where an inner panel has them.
_GAP_IN = {"bare": 0.12, "ticks": 0.24, "label": 0.2, "title": 0.26, "ylabels": 0.7}


def _y_label_room(axes) -> float:
    """Width the y tick labels and the y label of ``axes`` need beside their panels [in]:
    about 0.6 em a character of the longest tick label line, 0.3 in for a label."""
    chars, em_in = 0, 0.0
    for ax in axes:
        for t in ax.get_yticklabels():
            for ln in t.get_text().splitlines():
                if len(ln) > chars:
                    chars, em_in = len(ln), t.get_fontsize() / 72.0
    return 0.2 + 0.6 * em_in * chars + (0.3 if any(ax.get_ylabel() for ax in axes) else 0.0)


def fixed_layout(fig: Figure) -> None:
    """Replace the figure's constrained layout by fixed margins (``subplots_adjust``) from
    what its panels show: tick labels, axis labels, titles, a suptitle, twin axes.

    Constrained layout measures every text of the figure twice before the figure is drawn
    (two thirds of a simple figure's drawing time); the fixed margins are computed from the
    grid without drawing anything. A figure with axes outside its one grid of subplots (a
    colorbar, an inset, a nested grid) keeps its constrained layout."""
    from matplotlib import rc_context

    grid = [ax for ax in fig.axes if ax.get_subplotspec() is not None]
    if not grid or len(grid) < len(fig.axes):  # a colorbar, an inset: the layout engine places them
        return
    gs = grid[0].get_subplotspec().get_gridspec()
    nrows, ncols = gs.get_geometry()
    main = [ax for ax in grid if ax.get_subplotspec().get_gridspec() is gs]
    if len(main) < len(grid):  # nested grids: likewise
        return
    twins = [ax for ax in main if ax.yaxis.get_label_position() == "right" or ax.get_ylabel() == "" and
             any(ax is not o and ax.get_subplotspec().get_geometry() == o.get_subplotspec().get_geometry()
                 for o in main)]
    panels = [ax for ax in main if ax not in twins]
    w_in, h_in = fig.get_size_inches()
    m = dict(_MARGIN_IN)
    # Room for the y tick labels (named lanes can be long: ~0.6 em a character) and the y label.
    left_col = [ax for ax in panels if ax.get_subplotspec().colspan.start == 0]
    m["left"] = max(m["left"], _y_label_room(left_col))
    top = m["top"] + (m["title"] if any(ax.get_title() for ax in panels
                                         if ax.get_subplotspec().rowspan.start == 0) else 0.0)
    if fig._suptitle is not None and fig._suptitle.get_text():
        top += m["suptitle"]
    right = max(m["twin"], _y_label_room(twins)) if twins else m["right"]
    inner_rows = [ax for ax in panels if ax.get_subplotspec().rowspan.stop < nrows]
    lower_rows = [ax for ax in panels if ax.get_subplotspec().rowspan.start > 0]
    g = _GAP_IN
    gap_v = g["bare"]
    # Tick labels are hidden on shared inner panels only once drawn: sharex is what tells.
    if any(ax.xaxis.get_label_text() or not ax.get_shared_x_axes().get_siblings(ax)[1:] for ax in inner_rows):
        gap_v += g["ticks"] + (g["label"] if any(ax.get_xlabel() for ax in inner_rows) else 0.0)
    if any(ax.get_title() for ax in lower_rows):
        gap_v += g["title"]
    right_cols = [ax for ax in panels if ax.get_subplotspec().colspan.start > 0]
    shown = [ax for ax in right_cols if ax.get_ylabel() or not ax.get_shared_y_axes().get_siblings(ax)[1:]]
    gap_h = max(g["ylabels"], _y_label_room(shown)) if shown else g["bare"] + g["ticks"]
    ax_h = (h_in - top - m["bottom"] - (nrows - 1) * gap_v) / nrows
    ax_w = (w_in - m["left"] - right - (ncols - 1) * gap_h) / ncols
    if ax_h <= 0 or ax_w <= 0:  # too small a figure for fixed margins: keep its layout
        return
    # ``height_ratios`` scale the panels; the mean panel height sets the gap's fraction.
    # No engine at all (not the "none" placeholder): with any engine, savefig draws the whole figure once
    # before it draws it into the file (half of a figure's writing time), for the engine to measure.
    with rc_context({"figure.autolayout": False, "figure.constrained_layout.use": False}):
        fig.set_layout_engine(None)
    gs.update(left=m["left"] / w_in, right=1 - right / w_in, bottom=m["bottom"] / h_in, top=1 - top / h_in,
              hspace=gap_v / ax_h, wspace=gap_h / ax_w)
    for ax in main:  # GridSpec.update moves only pyplot's figures' axes
        ax.set_position(ax.get_subplotspec().get_position(fig))
    if fig._suptitle is not None:
        fig._suptitle.set_y(1 - 0.08 / h_in)
        fig._suptitle.set_va("top")


def write_png(fig: Figure, path, dpi: int = PNG_DPI) -> Path:
    """Write ``fig`` to ``path`` as PNG at ``dpi`` [dots per inch] and return the path.

    A figure with constrained layout is written with fixed margins instead
    (:func:`fixed_layout`): the same panels and texts, without measuring them first."""

    from matplotlib.layout_engine import ConstrainedLayoutEngine

    if isinstance(fig.get_layout_engine(), ConstrainedLayoutEngine):
        fixed_layout(fig)
    p = Path(path)
    with atomic_open(p, "wb") as f, _log_ticks_in_view(fig):  # never through a symlink planted at the path
        fig.savefig(f, dpi=dpi, format="png", pil_kwargs={"compress_level": PNG_COMPRESS_LEVEL})
    return p


#: A log axis's tick locations further out of its view than this fraction of its (logarithmic) range are
#: dropped before drawing [-]: matplotlib draws none beyond 1e-10 of it, and a major tick within 1e-5 of a
#: minor one hides the minor; this margin keeps every tick that decides what is drawn.
_TICK_MARGIN = 1e-4


@functools.cache
def _in_view_locator():
    """The locator class that keeps another's tick locations in (and just around) its axis's view."""
    from matplotlib.ticker import Locator

    class InView(Locator):
        def __init__(self, inner):
            self.inner = inner

        def set_axis(self, axis):
            self.axis = axis
            self.inner.set_axis(axis)

        def __call__(self):
            locs = np.asarray(self.inner())
            if locs.size == 0:
                return locs
            tr = self.axis.get_transform()
            lo, hi = sorted(tr.transform(self.axis.get_view_interval()))
            pad = (hi - lo) * _TICK_MARGIN
            with np.errstate(invalid="ignore", divide="ignore"):
                t = tr.transform(locs)
            return locs[(t >= lo - pad) & (t <= hi + pad)]

        def tick_values(self, vmin, vmax):
            return self.inner.tick_values(vmin, vmax)

        def nonsingular(self, v0, v1):
            return self.inner.nonsingular(v0, v1)

        def view_limits(self, vmin, vmax):
            return self.inner.view_limits(vmin, vmax)

    return InView


@contextmanager
def _log_ticks_in_view(fig: Figure):
    """While drawing ``fig``, its log axes' locators return only the ticks in view.

    A log axis's locator gives every tick of each decade it touches, one decade past each end; matplotlib
    makes a tick (two lines, a grid line, two labels) for each and then draws only those in view: a third of
    the ticks of the Bode figures, never seen. The labels of a log axis depend on its view, not on the
    other ticks, so the figure is drawn the same. The locators are put back afterwards."""
    in_view = _in_view_locator()
    swapped = []
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            if axis.get_scale() != "log":
                continue
            for ticker in (axis.major, axis.minor):  # shared axes share their tickers: wrapped once
                if not isinstance(ticker.locator, in_view):
                    swapped.append((ticker, ticker.locator, ticker.locator.axis))
                    loc = in_view(ticker.locator)
                    loc.set_axis(axis)
                    ticker.locator = loc
    try:
        yield
    finally:
        for ticker, loc, axis in reversed(swapped):
            ticker.locator = loc
            loc.axis = axis


@drawer("png_setup")
def png_setup(result=None) -> None:
    """Load what writing any PNG figure loads once per process: matplotlib's Figure and Agg canvas, the
    PNG encoder, the default font and the mathtext parser (log-axis tick labels are mathtext).

    Called before the figures are drawn in child processes (see
    :func:`latency_model.results.files.write_in_parallel`), so that each child inherits them instead of
    loading them again. ``result`` is not used (a drawing function takes one).
    """
    import matplotlib.figure  # noqa: F401  (with matplotlib.image, the PNG encoder)
    from matplotlib.backends.backend_agg import RendererAgg
    from matplotlib.font_manager import FontProperties
    from matplotlib.mathtext import MathTextParser

    MathTextParser("agg").parse(r"$\mathdefault{10^{0}}$", PNG_DPI, FontProperties())
    RendererAgg(8, 8, PNG_DPI).get_text_width_height_descent("0", FontProperties(), ismath=False)


def padded_limits(*arrays, frac: float = 0.08, min_pad: float = 0.0) -> tuple[float, float] | None:
    """Limits that hold every finite value of ``arrays``, padded by ``frac`` of their
    range and at least ``min_pad`` (in the values' unit); None if there is no finite value."""
    vals = [np.asarray(a, dtype=float).ravel() for a in arrays]
    vals = np.concatenate(vals) if vals else np.array([])
    vals = vals[np.isfinite(vals)]
    if vals.size == 0:
        return None
    lo, hi = float(vals.min()), float(vals.max())
    pad = max(frac * (hi - lo), min_pad)
    return lo - pad, hi + pad


def mark_frequencies(axs, marks, x_lim, label_ax=None) -> None:
    """Vertical lines at ``marks`` (``(f_hz, label, style)`` tuples; ``style`` is
    ``"rev"`` or ``"crossover"``) on every axis of ``axs``, labelled at the top of
    ``label_ax`` (default the first axis), inside it.

    ``x_lim`` [Hz] is the (logarithmic) frequency range shown: labels of marks closer than
    ``_MARK_MIN_SEP`` of it are staggered (the other side of the line, then lower) so that they do not
    overlap."""
    styles = {"rev": {"color": "0.35", "ls": "--", "lw": 0.8},
              "crossover": {"color": "tab:purple", "ls": ":", "lw": 1.1}}
    axs = list(axs)
    label_ax = label_ax if label_ax is not None else axs[0]
    from matplotlib.transforms import blended_transform_factory

    tr = blended_transform_factory(label_ax.transData, label_ax.transAxes)
    lo, hi = np.log10(x_lim[0]), np.log10(x_lim[1])
    placed: list[tuple[float, int]] = []
    for f, label, style in sorted(marks, key=lambda m: m[0]):
        if style not in styles:
            raise ValueError(f"style = {style!r}: allowed 'rev', 'crossover'")
        for ax in axs:
            ax.axvline(f, **styles[style], zorder=1)
        frac = (np.log10(f) - lo) / (hi - lo)
        used = {lev for x, lev in placed if abs(frac - x) < _MARK_MIN_SEP}
        lev = next(k for k in range(len(placed) + 1) if k not in used)
        placed.append((frac, lev))
        # Close marks: the second label on the other side of its line at the top, then lower rows, so that a
        # label stays clear of the curves' middle.
        label_ax.text(f, 0.97 - 0.3 * ((lev // 2) % 3), f" {label}", transform=tr, rotation=90,
                      ha="right" if lev % 2 == 0 else "left", va="top",
                      fontsize=7.5, color=styles[style]["color"],
                      bbox={"fc": "w", "ec": "none", "pad": 0.3, "alpha": 0.8})
