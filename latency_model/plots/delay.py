"""The delay report's figures from a run: the one place that reads ``result.delay``."""

from __future__ import annotations

import math
from pathlib import Path

from latency_model.drawing import drawer
from latency_model.plots._figure import write_png
from latency_model.plots.bode import plant_figure, report_figure


def _bode(result):
    """The Bode figure of a run's delay report (see :func:`delay_figures`)."""
    return report_figure(result.delay, title=f"{result.model.scenario.name}: estimate / true flap")


def has_plant(result) -> bool:
    """Whether a run's delay report holds identified plant responses (a ``"plant"`` figure)."""
    plant = result.delay.plant
    return plant is not None and not isinstance(plant, dict)  # a dict: {"error": ...}


def _plant(result):
    """The plant figure of a run's delay report, or None when it identified no plant (see :func:`delay_figures`)."""
    if not has_plant(result):
        return None
    model = result.model
    rev_hz = float(model.rotor_speed.omega(0.0)) / (2 * math.pi)
    plant = result.delay.plant
    zero = (plant.flap_to_accel or {}).get("analytic_zero_hz")
    curves = {k: None if c is None else (c.identified, c.analytic_H)
              for k, c in (("tpp", plant.tpp), ("accel", plant.accel))}
    return plant_figure(tpp=curves["tpp"], accel=curves["accel"], rev_hz=rev_hz, accel_zero_hz=zero,
                        title=f"{model.scenario.name}: plant responses from the chirp")


def delay_figures(result) -> dict:
    """The Figures of a run's delay report: ``"bode"`` (estimate/true flap with the fitted
    delay, see :func:`bode_figure`) and, when the run identified the plant, ``"plant"``
    (see :func:`plant_figure`).

    Parameters
    ----------
    result : RunResult
        A physics run with a delay report (:class:`~latency_model.delay.report.DelayReport`).

    Returns
    -------
    dict of str to matplotlib.figure.Figure
    """
    figs = {"bode": _bode(result)}
    plant = _plant(result)
    if plant is not None:
        figs["plant"] = plant
    return figs


@drawer("delay_pngs")
def delay_pngs(result, out_dir) -> list[Path]:
    """Write ``bode.png`` and (when the run identified the plant) ``plant.png`` into
    ``out_dir`` and return their paths; see :func:`delay_figures`."""
    out = Path(out_dir)
    return [write_png(fig, out / f"{name}.png") for name, fig in delay_figures(result).items()]


@drawer("bode")
def bode_of_run(result):
    """The Bode plot of a run's estimate against the true flap with the fitted delay (see :func:`delay_figures`)."""
    return _bode(result)


@drawer("plant")
def plant_of_run(result):
    """The plant responses a run identified from its chirp (see :func:`delay_figures`).

    Raises
    ------
    ValueError
        When the run identified no plant response.
    """
    fig = _plant(result)
    if fig is None:
        raise ValueError("kind = 'plant': this run identified no plant response")
    return fig
