"""What every figure module shares: a Figure without pyplot, a PNG writer, axis limits,
and labelled frequency marks.

Figures are built as :class:`matplotlib.figure.Figure` objects, never through pyplot, so
that importing the package selects no backend and keeps no global figure list: files are
written headless by the Agg canvas that :meth:`Figure.savefig` picks for PNG, and a
notebook displays the returned Figure inline like any other value.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # annotations only: the import is paid where it is used
    from matplotlib.figure import Figure

from latency_model.fileio import atomic_open

#: Frequency marks closer than this fraction of the x-range get staggered labels [-].
_MARK_MIN_SEP = 0.025
#: Resolution of the PNG files [dots per inch].
PNG_DPI = 110


def new_figure(width_in: float, height_in: float) -> Figure:
    """An empty Figure of ``width_in`` × ``height_in`` [in], with constrained layout
    (so axis labels, titles and legends are never cut at the figure's edge)."""
    from matplotlib.figure import Figure

    return Figure(figsize=(width_in, height_in), layout="constrained")


def write_png(fig: Figure, path, dpi: int = PNG_DPI) -> Path:
    """Write ``fig`` to ``path`` as PNG at ``dpi`` [dots per inch] and return the path."""

    p = Path(path)
    with atomic_open(p, "wb") as f:  # never through a symlink planted at the path
        fig.savefig(f, dpi=dpi, format="png")
    return p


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
