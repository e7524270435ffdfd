"""The scenario schema: every table of a scenario file, its keys, types, defaults and ranges,
declared once (msgspec structs). A file is decoded against it by scenario.validation, which
names the key of anything refused; there are no other checks."""

from __future__ import annotations

import math
from typing import Annotated, Literal

import msgspec
from msgspec import Meta, field

from controller_runtime.control.constraints import NonNegative, Positive
from controller_runtime.control.factory import ControllerParams
from controller_runtime.control.nmpc_params import NMPCParams
from controller_runtime.control.references import PaperParams, ReferenceParams
from controller_runtime.control.sliding_mode import FxTSMCParams
from controller_runtime.control.underactuated import UnderactuatedParams
from controller_runtime.control.vehicle_model import STATE_NAMES, VehicleModel

DISTURBANCE_KEYS = ("F_wu", "F_wv", "M_wr")
MAX_DURATION_S = 1e6  # about 11.6 days
MAX_RATE_HZ = 1e5
MIN_RATE_HZ = 0.1
Pwm = Annotated[int, Meta(ge=800, le=2200)]  # us; the range of ArduPilot's RCn_MIN/MAX and PX4's PWM_*
Channel = Annotated[int, Meta(ge=1, le=16)]  # servo/RC channels every link carries (16 in SITL frames)


class _Table(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    pass


class Signal(_Table):
    """constant + amplitude * sin(omega t + phase), one disturbance channel."""

    constant: float = 0.0
    amplitude: float = 0.0
    omega: float = 0.0
    phase: float = 0.0

    def at(self, t: float) -> float:
        if self.amplitude == 0.0:
            return self.constant
        return self.constant + self.amplitude * math.sin(self.omega * t + self.phase)


class Disturbance(_Table):
    """Body-frame disturbance inputs of eq. (3): F_wu, F_wv [N], M_wr [N m]; a number is a constant."""

    F_wu: float | Signal = 0.0  # N, along the body's u axis
    F_wv: float | Signal = 0.0  # N, along the body's v axis
    M_wr: float | Signal = 0.0  # N m, about r

    def signals(self) -> tuple[Signal, Signal, Signal]:
        return tuple(s if isinstance(s, Signal) else Signal(constant=float(s))  # type: ignore[return-value]
                     for s in (self.F_wu, self.F_wv, self.M_wr))

    def active(self) -> bool:
        return any(s != Signal() for s in self.signals())


class Initial(_Table):
    """Initial state of the plant (docs/spec.md §1 frames)."""

    x: float = 0.0  # m, east
    y: float = 0.0  # m, north
    theta: float = 0.0  # rad, heading counter-clockwise from east
    u: float = 0.0  # m/s, surge (body forward)
    v: float = 0.0  # m/s, sway (body left)
    r: float = 0.0  # rad/s, yaw rate counter-clockwise

    def as_tuple(self) -> tuple[float, ...]:
        return tuple(float(getattr(self, k)) for k in STATE_NAMES)


class Limits(_Table):
    """T_max [N] and delta_max [rad]: the actuator limits in vehicle mode, and the full scale of
    the PWM calibration of the MAVLink links in either mode."""

    T_max: Positive = 2.0  # N, the fan's most thrust
    delta_max: Positive = 0.5  # rad, the rudder's stop


class ModelMismatch(_Table):
    """The plant's factors against the controller's nominal model: mass (m and J), friction (every
    drag and Coulomb term), lever (a, the rudder's arm)."""

    mass: Positive = 1.0  # the plant's m and J over the controller's
    friction: Positive = 1.0  # every drag and Coulomb term
    lever: Positive = 1.0  # the rudder's arm a


class Excitation(_Table):
    """[excitation]: a pseudo-random binary sequence added to the commands, for identification
    (acv identify): each `hold` seconds thrust and rudder each step by +-amplitude (a seeded
    draw), and the sums are clipped to the actuator limits. With `coast` > 0, the thrust is cut to
    0 for the last `coast` seconds of every `coast_every`: a coast-down, in which the craft slows
    under its friction alone (the shape of that deceleration separates the viscous terms d_u,
    d_r from the Coulomb terms d_us, d_rs, which a craft at one cruising speed cannot). All 0: off."""

    thrust: NonNegative = 0.0  # N
    rudder: NonNegative = 0.0  # rad
    hold: Annotated[float, Meta(ge=0.01, le=100.0)] = 0.5  # s
    seed: Annotated[int, Meta(ge=0, le=2**31 - 1)] = 1  # of the sequence's draw
    coast: Annotated[float, Meta(ge=0.0, le=100.0)] = 0.0  # s
    coast_every: Annotated[float, Meta(ge=0.1, le=1000.0)] = 10.0  # s

    def __post_init__(self) -> None:
        if self.coast >= self.coast_every:
            raise ValueError(f"coast ({self.coast:g} s) must be shorter than coast_every ({self.coast_every:g} s): the "
                             "thrust would never come back")

    def active(self) -> bool:
        return self.thrust > 0 or self.rudder > 0 or self.coast > 0


VariableName = Annotated[str, Meta(max_length=1000)]


class FmuVariables(_Table):
    """[fmu.variables]: the user's FMU's variable for each role the runtime drives (runtime.plant_binding);
    a role left out takes the built-in's name where the FMU has it; "" says the FMU has none."""

    thrust: VariableName | None = None  # input, N
    rudder: VariableName | None = None  # input, rad
    F_wu: VariableName | None = None  # input, N
    F_wv: VariableName | None = None  # input, N
    M_wr: VariableName | None = None  # input, N m
    x: VariableName | None = None  # output, m
    y: VariableName | None = None  # output, m
    theta: VariableName | None = None  # output, rad
    u: VariableName | None = None  # output, m/s
    v: VariableName | None = None  # output, m/s
    r: VariableName | None = None  # output, rad/s
    x_dot: VariableName | None = None  # output, m/s
    y_dot: VariableName | None = None  # output, m/s
    u_dot: VariableName | None = None  # output, m/s^2
    v_dot: VariableName | None = None  # output, m/s^2
    r_dot: VariableName | None = None  # output, rad/s^2


class FmuOptions(_Table):
    """[fmu]: the plant. The built-in HovercraftPlant (fmi chooses 2 or 3; h_internal and
    sign_epsilon are its own), or `path`, a user's FMU (relative to the scenario file), bound by
    `variables`, started from `start` (its own names), through `interface` cs or me."""

    fmi: Literal[2, 3] = 3  # the built-in plant's FMI version
    h_internal: Annotated[float, Meta(ge=1e-9, le=0.1)] = 1e-4  # the FMU takes at most 1e9 steps a tick
    sign_epsilon: NonNegative = 0.0  # the built-in's Coulomb sign smoothing (0: sign)
    path: Annotated[str, Meta(max_length=4096)] = ""  # a user's FMU, relative to this file ("": the built-in)
    interface: Literal["cs", "me"] = "cs"  # co-simulation or model exchange
    variables: FmuVariables = field(default_factory=FmuVariables)
    start: dict[VariableName, float | bool] = field(default_factory=dict)  # start values by the FMU's own names


class DivergenceLimits(_Table):
    """Beyond these the closed loop is declared divergent and the run stops (docs/spec.md §8)."""

    max_position: Positive = 1e4  # m
    max_speed: Positive = 1e3  # m/s
    max_yaw_rate: Positive = 1e4  # rad/s
    max_thrust: Positive = 1e5  # N


class _ChannelTable(_Table):
    pwm_min: Pwm = 1000  # us at full negative
    pwm_trim: Pwm = 1500  # us at neutral
    pwm_max: Pwm = 2000  # us at full positive
    reversed: bool = False  # the channel's direction flipped

    def __post_init__(self) -> None:
        if not self.pwm_min < self.pwm_trim < self.pwm_max:
            raise ValueError(f"pwm_min, pwm_trim, pwm_max must increase (min < trim < max), got {self.pwm_min}, "
                             f"{self.pwm_trim}, {self.pwm_max}")


class SteeringChannel(_ChannelTable):
    channel: Channel = 1  # the RC or servo channel


class ThrottleChannel(_ChannelTable):
    channel: Channel = 3  # the RC or servo channel


class Calibration(_Table):
    """PWM of the MAVLink links and the SITL servo frames (hil.craft.calibration gives it behaviour):
    T = T_max sign(n) |n|^thrust_exponent for the throttle's normalized n."""

    thrust_exponent: Annotated[float, Meta(gt=0.0, le=10.0)] = 1.0  # T = T_max sign(n) |n|^this
    steering: SteeringChannel = field(default_factory=SteeringChannel)
    throttle: ThrottleChannel = field(default_factory=ThrottleChannel)

    def __post_init__(self) -> None:
        if self.steering.channel == self.throttle.channel:
            raise ValueError(f"steering.channel and throttle.channel must differ, both are {self.steering.channel}")


class ScenarioConfig(_Table):
    """A whole scenario file (`extends` is resolved by the loader before decoding)."""

    name: Annotated[str, Meta(pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")] = "scenario"  # in the log's name
    description: str = ""  # one line for people, shown by acv replay
    duration: Annotated[float, Meta(gt=0.0, le=MAX_DURATION_S)] = 10.0  # s of the run
    rate: Annotated[float, Meta(ge=MIN_RATE_HZ, le=MAX_RATE_HZ)] = 1000.0  # Hz of the control task
    plant_rate: Annotated[float, Meta(ge=MIN_RATE_HZ, le=MAX_RATE_HZ)] | None = None  # Hz, n x rate (unset: rate)
    actuator_mode: Literal["paper", "vehicle"] = "paper"  # paper: as published, no limits; vehicle: [limits] hold
    vehicle: VehicleModel = field(default_factory=VehicleModel)
    limits: Limits = field(default_factory=Limits)
    initial: Initial = field(default_factory=Initial)
    controller: ControllerParams = field(default_factory=FxTSMCParams)
    reference: ReferenceParams = field(default_factory=PaperParams)
    disturbance: Disturbance = field(default_factory=Disturbance)
    model_mismatch: ModelMismatch = field(default_factory=ModelMismatch)
    excitation: Excitation = field(default_factory=Excitation)
    fmu: FmuOptions = field(default_factory=FmuOptions)
    divergence: DivergenceLimits = field(default_factory=DivergenceLimits)
    calibration: Calibration = field(default_factory=Calibration)

    def __post_init__(self) -> None:
        plant_rate = self.rate if self.plant_rate is None else self.plant_rate
        ratio = plant_rate / self.rate
        if plant_rate < self.rate or abs(ratio - round(ratio)) > 1e-9:
            raise ValueError(f"plant_rate ({plant_rate:g} Hz) must be a whole multiple of rate ({self.rate:g} Hz)")
        if round(self.duration * self.rate) < 1:
            raise ValueError(f"duration ({self.duration:g} s) must hold at least one tick at rate {self.rate:g} Hz")
        if self.actuator_mode == "vehicle" and self.limits.delta_max > math.pi / 2:
            raise ValueError(f"limits.delta_max must be <= pi/2 rad in vehicle mode, got {self.limits.delta_max}")
        if isinstance(self.controller, NMPCParams):
            if self.actuator_mode != "vehicle":
                raise ValueError('controller.type = "nmpc" plans within the actuator limits: it needs '
                                 'actuator_mode = "vehicle"')
            ticks = self.controller.interval * self.rate
            if abs(ticks - round(ticks)) > 1e-6:
                raise ValueError(f"controller.interval ({self.controller.interval:g} s) must be a whole number of "
                                 f"control periods (rate {self.rate:g} Hz)")
        if isinstance(self.controller, UnderactuatedParams):
            _check_per_period(self.controller, 1.0 / self.rate)
        if isinstance(self.controller, UnderactuatedParams | NMPCParams):
            _check_link_terms(self.controller, 1.0 / self.rate)


MAX_PREDICTION_STEPS = 1000  # control periods the delay predictor walks each tick (control.delay_compensation)


def _check_per_period(c: UnderactuatedParams, dt: float) -> None:
    """The underactuated FxTSMC's heading command filter against the period (explicit, stable for
    w dt well below 1)."""
    if c.heading_bandwidth * dt > 0.5:
        raise ValueError(f"controller.heading_bandwidth ({c.heading_bandwidth:g} rad/s) times the period ({dt:g} s) "
                         "must be at most 0.5: the command filter would not be stable")


def _check_link_terms(c: UnderactuatedParams | NMPCParams, dt: float) -> None:
    """What a controller over a link integrates once a period, against the period: the velocity
    trim's observer (gain 2 / T a period) and the delay predictor's walk over its horizon (work at
    every tick)."""
    if 0.0 < c.velocity_trim < 4.0 * dt:
        raise ValueError(f"controller.velocity_trim ({c.velocity_trim:g} s) must be 0 (off) or at least 4 periods "
                         f"({4.0 * dt:g} s): its observer would not be stable")
    steps = max(c.state_age.horizons(c.command_delay)) / dt
    if steps > MAX_PREDICTION_STEPS:
        raise ValueError(f"the delay predictor's horizon ({steps * dt:g} s) is {steps:.0f} control periods, more "
                         f"than {MAX_PREDICTION_STEPS}: each tick would integrate all of them (lower the rate or the "
                         "delays)")
