"""Linear models of the rotor-state-feedback loop, the reference the discrete-event
closed loop is compared against.

Layers, one way: plant (:mod:`.plant`, :mod:`latency_model.physics.inflow`), actuator (:mod:`.actuator`),
data-system equivalents (:mod:`.data_system`), laws (:mod:`.laws`) → :func:`build_loop`
(:mod:`.loop`) → analysis (:mod:`.analysis`) → the designer's figures (:mod:`.figures`). Importing this package loads numpy only;
python-control is imported by the few functions that return its objects.
"""

from latency_model.control.linear.actuator import ActuatorSpec
from latency_model.control.linear.analysis import (
    ClosedLoopPoles,
    GainLimit,
    Margins,
    Mode,
    PitchDisturbance,
    QuadraticCost,
    RootLocus,
    closed_loop_poles,
    closed_loop_response,
    encirclements,
    frequency_grid,
    margins,
    quadratic_cost,
    root_locus,
    stable_gain_limit,
)
from latency_model.control.linear.data_system import DataSystem, pade_realization
from latency_model.control.linear.figures import LoopFigures, compare_data_systems, loop_figures
from latency_model.control.linear.laws import IndividualBladeLaw, TppLaw
from latency_model.control.linear.loop import Loop, build_loop
from latency_model.control.linear.plant import (
    LinearPlant,
    blade_flap_plant,
    multiblade_coordinates,
    multiblade_flap_plant,
)
from latency_model.physics.inflow import PittPetersSpec, hover_inflow_bemt, inflow_blocks, uniform_inflow_rate

__all__ = [
    "ActuatorSpec", "ClosedLoopPoles", "DataSystem", "GainLimit", "IndividualBladeLaw", "LinearPlant", "Loop",
    "LoopFigures", "compare_data_systems", "loop_figures",
    "Margins", "Mode", "PitchDisturbance", "PittPetersSpec", "QuadraticCost", "RootLocus", "TppLaw",
    "blade_flap_plant", "build_loop", "closed_loop_poles", "closed_loop_response", "encirclements",
    "frequency_grid", "hover_inflow_bemt", "inflow_blocks", "margins", "multiblade_coordinates",
    "multiblade_flap_plant", "pade_realization", "quadratic_cost", "root_locus", "stable_gain_limit",
    "uniform_inflow_rate",
]
