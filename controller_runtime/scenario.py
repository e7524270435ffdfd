"""Scenario files (TOML): plant parameters, initial state, controller, reference, disturbances,
duration and rates. The built-in scenarios are such files (controller_runtime/scenarios/).
Every key is checked; an unknown key or a bad value is refused with its name and the reason."""

from __future__ import annotations

import math
import tomllib
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from controller_runtime.controller_factory import make_controller
from controller_runtime.errors import ConfigError
from controller_runtime.references import make_reference
from controller_runtime.vehicle_model import ActuatorLimits, VehicleModel

BUILTIN_DIR = Path(__file__).resolve().parent / "scenarios"
STATE_KEYS = ("x", "y", "theta", "u", "v", "r")
DISTURBANCE_KEYS = ("F_wu", "F_wv", "M_wr")
TOP_KEYS = {"name", "description", "duration", "rate", "plant_rate", "actuator_mode", "vehicle", "limits",
            "initial", "controller", "reference", "disturbance", "model_mismatch", "fmu", "divergence", "calibration"}


def builtin_scenarios() -> list[str]:
    return sorted(p.stem for p in BUILTIN_DIR.glob("*.toml"))


@dataclass(frozen=True)
class Signal:
    """constant + amplitude * sin(omega t + phase), one disturbance channel."""

    constant: float = 0.0
    amplitude: float = 0.0
    omega: float = 0.0
    phase: float = 0.0

    def at(self, t: float) -> float:
        if self.amplitude == 0.0:
            return self.constant
        return self.constant + self.amplitude * math.sin(self.omega * t + self.phase)


@dataclass(frozen=True)
class Disturbance:
    """Body-frame disturbance inputs of eq. (3): F_wu, F_wv [N], M_wr [N m]."""

    F_wu: Signal = field(default_factory=Signal)
    F_wv: Signal = field(default_factory=Signal)
    M_wr: Signal = field(default_factory=Signal)

    def active(self) -> bool:
        return any(s != Signal() for s in (self.F_wu, self.F_wv, self.M_wr))


@dataclass(frozen=True)
class DivergenceLimits:
    """Beyond these the closed loop is declared divergent and the run stops (SPEC section 8)."""

    max_position: float = 1e4  # m
    max_speed: float = 1e3  # m/s
    max_yaw_rate: float = 1e4  # rad/s
    max_thrust: float = 1e5  # N


@dataclass(frozen=True)
class FmuOptions:
    fmi: int = 3
    h_internal: float = 1e-4
    sign_epsilon: float = 0.0


@dataclass
class Scenario:
    name: str
    description: str
    duration: float
    rate: float
    plant_rate: float
    actuator_mode: str
    vehicle: VehicleModel
    plant: VehicleModel  # the simulated vehicle: `vehicle` scaled by [model_mismatch]
    limits: ActuatorLimits
    initial: tuple[float, ...]
    controller: dict[str, Any]
    reference: dict[str, Any]
    disturbance: Disturbance
    mismatch: dict[str, float]
    fmu: FmuOptions
    divergence: DivergenceLimits
    calibration_config: dict[str, Any] = field(default_factory=dict)  # [calibration], for the MAVLink links
    source: str = ""  # the file text, attached to the log
    source_name: str = ""

    def calibration(self):
        """PWM calibration of the MAVLink links (hil.calibration), T_max and delta_max from [limits]."""
        from hil.calibration import calibration_from_config

        return calibration_from_config(self.calibration_config, self.limits.T_max, self.limits.delta_max)

    @property
    def divider(self) -> int:
        return round(self.plant_rate / self.rate)

    @property
    def ticks(self) -> int:
        """Control ticks in the run."""
        return round(self.duration * self.rate)

    def build_controller(self):
        return make_controller(self.controller, 1.0 / self.rate, self.vehicle, self.limits)

    def build_reference(self):
        return make_reference(self.reference)

    def plant_parameters(self) -> dict[str, float | bool]:
        params: dict[str, float | bool] = dict(self.plant.fmu_parameters())
        params.update({f"{k}0": v for k, v in zip(STATE_KEYS, self.initial, strict=True)})
        params["h_internal"] = self.fmu.h_internal
        params["sign_epsilon"] = self.fmu.sign_epsilon
        if self.limits.enabled:  # the plant's own actuators saturate where the commands do
            params.update(actuator_limits=True, T_min=0.0, T_max=self.limits.T_max, delta_max=self.limits.delta_max)
        return params

    def resolved(self) -> dict[str, Any]:
        """The fully resolved scenario (defaults filled in), as plain data."""
        return {"name": self.name, "description": self.description, "duration": self.duration, "rate": self.rate,
                "plant_rate": self.plant_rate, "actuator_mode": self.actuator_mode, "vehicle": asdict(self.vehicle),
                "limits": {"T_max": self.limits.T_max, "delta_max": self.limits.delta_max},
                "initial": dict(zip(STATE_KEYS, self.initial, strict=True)),
                "controller": self.build_controller().describe(), "reference": self.build_reference().describe(),
                "disturbance": {k: asdict(getattr(self.disturbance, k)) for k in DISTURBANCE_KEYS},
                "model_mismatch": self.mismatch, "fmu": asdict(self.fmu), "divergence": asdict(self.divergence)}


def _number(key: str, value: Any, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ConfigError(f"{key} must be a finite number, got {value!r}")
    if positive and value <= 0:
        raise ConfigError(f"{key} must be > 0, got {value}")
    return float(value)


def _table(key: str, value: Any, known: set[str] | tuple[str, ...]) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise ConfigError(f"{key} must be a table, got {value!r}")
    unknown = sorted(set(value) - set(known))
    if unknown:
        raise ConfigError(f"unknown key {key}.{unknown[0]} (known: {', '.join(sorted(known))})")
    return value


def _signal(key: str, value: Any) -> Signal:
    if isinstance(value, int | float) and not isinstance(value, bool):
        return Signal(constant=_number(key, value))
    table = _table(key, value, ("constant", "amplitude", "omega", "phase"))
    return Signal(**{k: _number(f"{key}.{k}", v) for k, v in table.items()})


def parse_scenario(data: dict[str, Any], source: str = "", source_name: str = "") -> Scenario:
    unknown = sorted(set(data) - TOP_KEYS)
    if unknown:
        raise ConfigError(f"unknown scenario key {unknown[0]} (known: {', '.join(sorted(TOP_KEYS))})")
    mode = data.get("actuator_mode", "paper")
    if mode not in ("paper", "vehicle"):
        raise ConfigError(f"actuator_mode must be 'paper' or 'vehicle', got {mode!r}")
    duration = _number("duration", data.get("duration", 10.0), positive=True)
    rate = _number("rate", data.get("rate", 1000.0), positive=True)
    plant_rate = _number("plant_rate", data.get("plant_rate", rate), positive=True)
    if abs(plant_rate / rate - round(plant_rate / rate)) > 1e-9 or plant_rate < rate:
        raise ConfigError(f"plant_rate ({plant_rate} Hz) must be a whole multiple of rate ({rate} Hz)")
    vehicle_fields = set(VehicleModel.__dataclass_fields__)
    vehicle_cfg = _table("vehicle", data.get("vehicle", {}), vehicle_fields)
    vehicle = VehicleModel(**{k: _number(f"vehicle.{k}", v) for k, v in vehicle_cfg.items()})
    mismatch_cfg = _table("model_mismatch", data.get("model_mismatch", {}), ("mass", "friction"))
    mismatch = {k: _number(f"model_mismatch.{k}", mismatch_cfg.get(k, 1.0), positive=True)
                for k in ("mass", "friction")}
    plant = vehicle.scaled(mass=mismatch["mass"], friction=mismatch["friction"])
    limits_cfg = _table("limits", data.get("limits", {}), ("T_max", "delta_max"))
    limits = ActuatorLimits(enabled=mode == "vehicle",
                            **{k: _number(f"limits.{k}", v) for k, v in limits_cfg.items()})
    initial_cfg = _table("initial", data.get("initial", {}), STATE_KEYS)
    initial = tuple(_number(f"initial.{k}", initial_cfg.get(k, 0.0)) for k in STATE_KEYS)
    dist_cfg = _table("disturbance", data.get("disturbance", {}), DISTURBANCE_KEYS)
    disturbance = Disturbance(**{k: _signal(f"disturbance.{k}", v) for k, v in dist_cfg.items()})
    fmu_cfg = _table("fmu", data.get("fmu", {}), ("fmi", "h_internal", "sign_epsilon"))
    fmi = fmu_cfg.get("fmi", 3)
    if fmi not in (2, 3):
        raise ConfigError(f"fmu.fmi must be 2 or 3, got {fmi!r}")
    fmu = FmuOptions(fmi=fmi, h_internal=_number("fmu.h_internal", fmu_cfg.get("h_internal", 1e-4), positive=True),
                     sign_epsilon=_number("fmu.sign_epsilon", fmu_cfg.get("sign_epsilon", 0.0)))
    div_cfg = _table("divergence", data.get("divergence", {}), set(DivergenceLimits.__dataclass_fields__))
    divergence = DivergenceLimits(**{k: _number(f"divergence.{k}", v, positive=True) for k, v in div_cfg.items()})
    controller = dict(_table("controller", data.get("controller", {}), _controller_keys()))
    reference = dict(data.get("reference", {"type": "paper"}))
    scenario = Scenario(name=str(data.get("name", source_name or "scenario")),
                        description=str(data.get("description", "")), duration=duration, rate=rate,
                        plant_rate=plant_rate, actuator_mode=mode, vehicle=vehicle, plant=plant, limits=limits,
                        initial=initial, controller=controller, reference=reference, disturbance=disturbance,
                        mismatch=mismatch, fmu=fmu, divergence=divergence,
                        calibration_config=dict(data.get("calibration", {})), source=source, source_name=source_name)
    scenario.build_controller()  # refuse bad controller and reference values now, by name
    scenario.build_reference()
    scenario.calibration()
    return scenario


def _controller_keys() -> set[str]:
    from controller_runtime.controller_factory import CONTROLLERS

    keys = {"type", "guidance"}
    for _, params in CONTROLLERS.values():
        keys |= set(params.__dataclass_fields__)
    return keys


def load_scenario(name_or_path: str | None = None, config: str | Path | None = None) -> Scenario:
    """A built-in scenario by name, or a TOML file (--config wins over --scenario)."""
    if config is not None:
        path = Path(config)
    else:
        name = name_or_path or "paper"
        path = BUILTIN_DIR / f"{name}.toml"
        if not path.is_file():
            raise ConfigError(f"no built-in scenario {name!r} (built-in: {', '.join(builtin_scenarios())})")
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(f"cannot read scenario file {path}: {exc.strerror}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"scenario file {path} is not valid TOML: {exc}") from None
    return parse_scenario(data, source=text, source_name=path.name)


def with_overrides(scenario: Scenario, duration: float | None = None, rate: float | None = None) -> Scenario:
    """The scenario with command-line overrides applied (re-checked like file values)."""
    if duration is not None:
        scenario.duration = _number("--duration", duration, positive=True)
    if rate is not None:
        scenario.rate = _number("--rate", rate, positive=True)
        scenario.plant_rate = max(scenario.plant_rate, scenario.rate)
        if abs(scenario.plant_rate / scenario.rate - round(scenario.plant_rate / scenario.rate)) > 1e-9:
            scenario.plant_rate = scenario.rate
    return scenario
