"""Builds a controller from a scenario's [controller] table, refusing unknown keys by name."""

from __future__ import annotations

import dataclasses
from typing import Any

from controller_runtime.errors import ConfigError
from controller_runtime.guidance import GuidanceGains
from controller_runtime.pid import PIDController, PIDParams
from controller_runtime.sliding_mode import (
    BoundaryLayerParams,
    BoundaryLayerSMC,
    FiniteTimeParams,
    FiniteTimeTSMC,
    FxTSMC,
    FxTSMCParams,
)
from controller_runtime.vehicle_model import ActuatorLimits, VehicleModel

CONTROLLERS = {
    "fxtsmc": (FxTSMC, FxTSMCParams),
    "finite_time_tsmc": (FiniteTimeTSMC, FiniteTimeParams),
    "boundary_layer_smc": (BoundaryLayerSMC, BoundaryLayerParams),
    "pid": (PIDController, PIDParams),
}


def build_dataclass(cls: type, values: dict[str, Any], prefix: str) -> Any:
    """cls(**values) with every key checked against the dataclass's fields first."""
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - names)
    if unknown:
        raise ConfigError(f"unknown key {prefix}.{unknown[0]} (known: {', '.join(sorted(names))})")
    return cls(**values)


def make_controller(config: dict[str, Any], dt: float, model: VehicleModel, limits: ActuatorLimits) -> Any:
    config = dict(config)
    kind = config.pop("type", "fxtsmc")
    if kind not in CONTROLLERS:
        raise ConfigError(f"controller.type {kind!r} is not one of {', '.join(CONTROLLERS)}")
    controller_cls, params_cls = CONTROLLERS[kind]
    guidance = build_dataclass(GuidanceGains, dict(config.pop("guidance", {})), "controller.guidance")
    params = build_dataclass(params_cls, {**config, "guidance": guidance}, "controller")
    return controller_cls(params, dt=dt, model=model, limits=limits)
