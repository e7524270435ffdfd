"""The paper's controller and its baselines, with nothing of the runtime in it.

| module | paper |
|---|---|
| guidance | eqs. (4)-(9), with the exact derivatives of u_d, v_d |
| surfaces | sliding surfaces (12) and reaching laws (13): fixed-time, finite-time, boundary layer |
| equivalent_control | eqs. (17)-(18): the body forces of the equivalent control |
| allocation | docs/spec.md §5: (T, delta) for those forces (paper, vectored, heading) |
| sliding_mode | the FxTSMC and baselines: (12)-(21) composed, reaching terms (19)-(21), anti-windup |
| notation | sig^g, sign, sgm of eq. (21) |
| bounds | Lemma 1 (T_max = 2.0 s), Theorem 3 (2 T_max = 4.0 s), eqs. (27)-(28) |
| references | the reference trajectories with exact derivatives |
| vehicle_model | the nominal eq. (3) model and the actuator limits |
| pid | PID baseline |
"""

from controller_runtime.control.bounds import lemma1_bound, theorem3_bound
from controller_runtime.control.factory import CONTROLLERS, ControllerParams, make_controller
from controller_runtime.control.interface import Controller, Diagnostics
from controller_runtime.control.references import REF_SIZE, Reference, ReferenceParams, make_reference
from controller_runtime.control.sliding_mode import FxTSMCParams
from controller_runtime.control.vehicle_model import STATE_NAMES, ActuatorLimits, VehicleModel, bound_command

__all__ = ["CONTROLLERS", "REF_SIZE", "STATE_NAMES", "ActuatorLimits", "Controller", "ControllerParams", "Diagnostics",
           "FxTSMCParams", "Reference", "ReferenceParams", "VehicleModel", "bound_command", "lemma1_bound",
           "make_controller", "make_reference", "theorem3_bound"]
