"""The controller for a decoded `[controller]` table: its `type` picks the class."""

from __future__ import annotations

from controller_runtime.control.interface import Controller
from controller_runtime.control.nmpc import NMPC
from controller_runtime.control.nmpc_params import NMPCParams
from controller_runtime.control.pid import PIDController, PIDParams
from controller_runtime.control.references import Reference
from controller_runtime.control.sliding_mode import (
    BoundaryLayerParams,
    BoundaryLayerSMC,
    FiniteTimeParams,
    FiniteTimeTSMC,
    FxTSMC,
    FxTSMCParams,
)
from controller_runtime.control.underactuated import UnderactuatedFxTSMC, UnderactuatedParams
from controller_runtime.control.vehicle_model import ActuatorLimits, VehicleModel

ControllerParams = FxTSMCParams | FiniteTimeParams | BoundaryLayerParams | PIDParams | UnderactuatedParams | NMPCParams
CONTROLLERS = {FxTSMCParams: FxTSMC, FiniteTimeParams: FiniteTimeTSMC, BoundaryLayerParams: BoundaryLayerSMC,
               PIDParams: PIDController, UnderactuatedParams: UnderactuatedFxTSMC}


def make_controller(params: ControllerParams, dt: float, model: VehicleModel, limits: ActuatorLimits,
                    reference: Reference | None = None, duration: float | None = None) -> Controller:
    """The controller; `reference` is previewed by the NMPC and flown ahead by the FxTSMC's
    feed-forward over the run's `duration` (the others take one sample a tick)."""
    if isinstance(params, NMPCParams):
        return NMPC(params, dt=dt, model=model, limits=limits, reference=reference)
    if isinstance(params, UnderactuatedParams) and params.feedforward:
        return UnderactuatedFxTSMC(params, dt=dt, model=model, limits=limits, reference=reference, duration=duration)
    return CONTROLLERS[type(params)](params, dt=dt, model=model, limits=limits)
