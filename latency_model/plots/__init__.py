"""Figures of a run, each returned as a :class:`matplotlib.figure.Figure`.

Nothing here selects a matplotlib backend or uses pyplot: the ``*_png(s)`` writers work
headless, and a notebook shows a returned Figure inline.

* :mod:`.timeline`: the bytes of one frame on both links (the paper's Figure 9).
* :mod:`.physics`: time histories, correlation cross-plots, start-up transient
  (Figures 10, 13-18).
* :mod:`.bode`: Bode plots from plain data (estimate/true flap; the plant, Figures 11, 12).
* :mod:`.delay`: the delay report's figures from a run.
* :mod:`.frame_rate`: the frame-rate study's figure.
"""

from latency_model.plots.bode import bode_figure, plant_figure
from latency_model.plots.delay import delay_figures, delay_pngs
from latency_model.plots.frame_rate import frame_rate_figure, frame_rate_png
from latency_model.plots.physics import correlation_figure, history_figure, physics_pngs, transient_figure
from latency_model.plots.timeline import pick_frame, timeline_figure, timeline_png

__all__ = ["bode_figure", "correlation_figure", "delay_figures", "delay_pngs", "frame_rate_figure", "frame_rate_png",
           "history_figure", "physics_pngs",
           "pick_frame", "plant_figure", "timeline_figure", "timeline_png", "transient_figure"]
