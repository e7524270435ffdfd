"""A decoded scenario and what the rest of the project derives from it: the controller, the
reference, the plant's FMU parameters, and the resolved table that logs carry."""

from __future__ import annotations

from typing import Any

import msgspec

from controller_runtime.control import ActuatorLimits, Controller, Reference, make_controller, make_reference
from controller_runtime.control.vehicle_model import STATE_NAMES, VehicleModel
from controller_runtime.scenario.schema import ScenarioConfig


class Scenario:
    """`config` is the validated schema; `table` the merged table it was decoded from (overrides
    are merged into it and decoded again); `source` the file's text, attached to logs."""

    def __init__(self, config: ScenarioConfig, source: str = "", source_name: str = "",
                 table: dict[str, Any] | None = None) -> None:
        self.config = config
        self.source = source
        self.source_name = source_name
        self.table = table if table is not None else msgspec.to_builtins(config)

    # -- the schema's values, by name ----------------------------------------------------------
    @property
    def name(self) -> str:
        return self.config.name

    @property
    def description(self) -> str:
        return self.config.description

    @property
    def duration(self) -> float:
        return float(self.config.duration)

    @property
    def rate(self) -> float:
        return float(self.config.rate)

    @property
    def plant_rate(self) -> float:
        return float(self.config.rate if self.config.plant_rate is None else self.config.plant_rate)

    @property
    def actuator_mode(self) -> str:
        return self.config.actuator_mode

    @property
    def vehicle(self) -> VehicleModel:
        return self.config.vehicle

    @property
    def plant(self) -> VehicleModel:
        """The simulated vehicle: `vehicle` scaled by [model_mismatch]."""
        mm = self.config.model_mismatch
        return self.config.vehicle.scaled(mass=mm.mass, friction=mm.friction, lever=mm.lever)

    @property
    def limits(self) -> ActuatorLimits:
        lim = self.config.limits
        return ActuatorLimits(enabled=self.actuator_mode == "vehicle", T_max=lim.T_max, delta_max=lim.delta_max)

    @property
    def initial(self) -> tuple[float, ...]:
        return self.config.initial.as_tuple()

    @property
    def disturbance(self):
        return self.config.disturbance

    @property
    def divergence(self):
        return self.config.divergence

    @property
    def fmu(self):
        return self.config.fmu

    @property
    def calibration(self):
        return self.config.calibration

    # -- derived ------------------------------------------------------------------------------
    @property
    def divider(self) -> int:
        return round(self.plant_rate / self.rate)

    @property
    def ticks(self) -> int:
        """Control ticks in the run."""
        return round(self.duration * self.rate)

    def build_controller(self) -> Controller:
        return make_controller(self.config.controller, 1.0 / self.rate, self.vehicle, self.limits,
                               reference=self.build_reference(), duration=self.duration)

    def build_reference(self) -> Reference:
        return make_reference(self.config.reference)

    def startup_work(self) -> str:
        """What building the controller computes before the first tick when that takes seconds
        (the NMPC's solver, the virtual craft of the feed-forward), in words; '' when nothing."""
        c = self.config.controller
        if self.controller_type == "nmpc":
            return (f"building the NMPC's solver ({c.intervals} intervals x {c.substeps} RK4 substeps; a few seconds, "
                    f"up to ~15 s at the largest the schema allows)")
        if getattr(c, "feedforward", False):
            return f"computing the virtual craft over the reference ({self.duration:g} s of it; seconds)"
        return ""

    @property
    def controller_type(self) -> str:
        return self.config.controller.__struct_config__.tag

    def plant_parameters(self) -> dict[str, float | bool]:
        params: dict[str, float | bool] = dict(self.plant.fmu_parameters())
        params.update({f"{k}0": v for k, v in zip(STATE_NAMES, self.initial, strict=True)})
        params["h_internal"] = self.fmu.h_internal
        params["sign_epsilon"] = self.fmu.sign_epsilon
        if self.limits.enabled:  # the plant's own actuators saturate where the commands do
            params.update(actuator_limits=True, T_min=0.0, T_max=self.limits.T_max, delta_max=self.limits.delta_max)
        return params

    def resolved(self) -> dict[str, Any]:
        """Every key with its value (defaults filled in), as plain data: the `acv.run` metadata."""
        data = msgspec.to_builtins(self.config)
        data["plant_rate"] = self.plant_rate
        return data
