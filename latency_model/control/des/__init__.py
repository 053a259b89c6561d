"""The closed loop in the discrete-event model: the law on the held estimate, the
servo, and the flap model driven by them, exactly causal.

:func:`attach_controller` is what :class:`latency_model.runner.Model` calls when
``control.enabled``; :mod:`.identify` reads closed-loop poles from the flap model's time
response; :mod:`.report` runs the ``latency-model loop`` study.
"""

from latency_model.control.des.actuator import ServoTrack
from latency_model.control.des.attach import BypassLaw, BypassTpp, actuator_spec, apply_inflow, attach_controller
from latency_model.control.des.controller import Controller, ControllerSpec, TppController, multiblade_state

__all__ = ["BypassLaw", "BypassTpp", "Controller", "ControllerSpec", "ServoTrack", "TppController",
           "actuator_spec", "apply_inflow", "attach_controller", "multiblade_state"]
