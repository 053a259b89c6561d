"""The figures a control designer reads, for one loop and several data-system models.

:func:`compare_data_systems` builds the same plant, law and actuator with each
:class:`~latency_model.control.linear.data_system.DataSystem` and returns, per model, the largest
stable gain, the margins at the design gain, and the flap mode at half the stability limit
(the ``loop.json`` figures, for the linear models). Values are plain floats; an
infinite limit is ``math.inf`` in the result and ``None`` in :meth:`LoopFigures.as_dict`.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from latency_model.control.linear.analysis import closed_loop_poles, margins, stable_gain_limit
from latency_model.control.linear.loop import build_loop


@dataclass(frozen=True, kw_only=True)
class LoopFigures:
    """Linear closed-loop figures of one loop.

    Attributes
    ----------
    stable_gain_limit : float
        g_max [-] (inf when none).
    limit_frequency_hz : float or None
        Where the loop goes unstable at g_max [Hz].
    gain : float
        The design gain the margins are for [-].
    phase_margin_deg, gain_margin, delay_margin_s : float
        At ``gain`` (:class:`~latency_model.control.linear.analysis.Margins`).
    mode : str
        The flap mode reported (``"blade"``, ``"regressing"``, ``"advancing"``).
    damping_at_half_limit : float or None
        ζ of that mode at g_max/2 [-] (None when g_max is inf).
    frequency_at_half_limit_hz : float or None
        Its damped frequency there [Hz].
    """

    stable_gain_limit: float
    limit_frequency_hz: float | None
    gain: float
    phase_margin_deg: float
    gain_margin: float
    delay_margin_s: float
    mode: str
    damping_at_half_limit: float | None
    frequency_at_half_limit_hz: float | None

    def as_dict(self) -> dict:
        """JSON-ready: inf becomes None."""
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in asdict(self).items()}


def loop_figures(loop, *, gain: float = 1.0, mode: str | None = None) -> LoopFigures:
    """:class:`LoopFigures` of one loop at a design gain.

    Parameters
    ----------
    loop : Loop
        The loop (:func:`~latency_model.control.linear.loop.build_loop`).
    gain : float
        Loop-gain multiplier g at which the margins are taken [-]; default 1.
    mode : {"blade", "regressing", "advancing"} or None
        The flap mode whose damping is reported at half the stability limit; None:
        ``"blade"`` for a rotating-frame loop, ``"regressing"`` for a multiblade one.

    Returns
    -------
    LoopFigures
        The damping and frequency entries are None when the loop is stable at every gain.
    """
    mode = mode or ("blade" if loop.plant.frame == "rotating" else "regressing")
    lim = stable_gain_limit(loop)
    m = margins(loop, gain)
    if math.isfinite(lim.g_max):
        md = closed_loop_poles(loop, 0.5 * lim.g_max).mode(mode)
        z, f = md.damping_ratio, md.frequency_hz
    else:
        z = f = None
    return LoopFigures(stable_gain_limit=lim.g_max, limit_frequency_hz=lim.frequency_hz, gain=float(gain),
                       phase_margin_deg=m.phase_margin_deg, gain_margin=m.gain_margin,
                       delay_margin_s=m.delay_margin_s, mode=mode, damping_at_half_limit=z,
                       frequency_at_half_limit_hz=f)


def compare_data_systems(*, plant, law, data_systems: dict, actuator=None, gain: float = 1.0,
                         mode: str | None = None) -> dict:
    """``{name: LoopFigures}`` for the same plant, law and actuator with each data-system model.

    Parameters
    ----------
    plant : LinearPlant
        The flap plant (rotating frame or multiblade).
    law : IndividualBladeLaw or TppLaw
        The feedback law, matching the plant's frame.
    data_systems : dict of str to DataSystem
        Name -> data-system model; each gives one entry of the result.
    actuator : ActuatorSpec or None
        The actuator; None: none (ideal pitch).
    gain : float
        Design gain for the margins [-]; default 1.
    mode : str or None
        As :func:`loop_figures`.

    Returns
    -------
    dict of str to LoopFigures
        Keyed as ``data_systems``, in its order.

    Examples
    --------
    >>> import math
    >>> from latency_model.physics.flap import FlapCoefficients
    >>> from latency_model.control.linear import blade_flap_plant, IndividualBladeLaw, DataSystem, ActuatorSpec
    >>> figs = compare_data_systems(
    ...     plant=blade_flap_plant(FlapCoefficients(1.3, 12.0, 3.69), 10 * math.pi),
    ...     law=IndividualBladeLaw(k_beta_dot=1.0), actuator=ActuatorSpec(),
    ...     data_systems={"ideal": DataSystem.ideal(), "pure_delay": DataSystem.pure_delay(4.52e-3)})
    >>> {k: round(v.stable_gain_limit, 3) for k, v in figs.items()}
    {'ideal': 7.532, 'pure_delay': 4.882}
    """
    return {name: loop_figures(build_loop(plant=plant, law=law, data=d, actuator=actuator), gain=gain, mode=mode)
            for name, d in data_systems.items()}
