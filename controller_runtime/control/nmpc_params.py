"""The NMPC's parameters (control.nmpc): the `[controller]` table of `type = "nmpc"`, checked as it
is read."""

from __future__ import annotations

from typing import Annotated

import msgspec

from controller_runtime.control.constraints import NonNegative, Positive
from controller_runtime.control.delay_compensation import Delay, StateAge

MAX_INTERVALS = 400
MAX_SUBSTEPS = 20
MAX_RK4_STEPS = 800  # intervals x substeps; the built-in scenarios use 80
MAX_ITER = 10_000  # IPOPT iterations of one solve


class NMPCParams(msgspec.Struct, frozen=True, forbid_unknown_fields=True, tag_field="type", tag="nmpc"):
    """horizon and interval [s]; substeps of RK4 an interval; position_weight w_p [1/(m^2 s)];
    velocity_weight w_v [s^2] relative to the position's; thrust_weight w_T [1/(N^2 s)];
    rate_weight w_du on each change of (T [N], delta [rad]) between intervals; sign_smoothing
    [m/s, rad/s] of Coulomb friction's sign in the model; observer_gain in [0, 1]: each solve
    moves the disturbance estimate that share toward what the last interval's prediction missed
    (0: none, the gusts unknown); rescue_distance [m]: a plan that ends farther than this from
    the reference is solved again from the reference itself (a cold start), and the cheaper of
    the two kept, since a warm start can sit in a local optimum (at rest facing away from the
    path, thrust's first effect is only a push the wrong way); max_iter of IPOPT a warm-started
    solve, cold_max_iter one from the reference (the first, and those solved again);
    plan_budget [s]: the planner's time for a solve, at most one interval: a plan solved from the
    state at t is flown from t + plan_budget (the simulated clock models the solve as taking
    exactly that; on the wall clock a plan not ready by then is late, counted, and flown when it
    arrives), its controls taken at the time they were planned for (the plan shifted);
    command_delay and state_age [s]: as the vehicle controller's (control.delay_compensation): over
    a link, the state is carried forward over each part's age plus the command's delay before it is
    planned from (all 0: as measured); velocity_trim [s]: as the vehicle controller's
    (control.velocity_trim), the measured velocity trimmed to the measured position's rate over
    this time before that (0: as measured)."""

    horizon: Positive = 8.0  # s
    interval: Positive = 0.2  # s, one control move
    substeps: Annotated[int, msgspec.Meta(gt=0, le=MAX_SUBSTEPS)] = 2  # RK4 steps an interval
    position_weight: Positive = 1e4  # w_p
    velocity_weight: NonNegative = 0.3  # w_v, relative to the position's
    thrust_weight: NonNegative = 100.0  # w_T
    rate_weight: NonNegative = 1.0  # w_du
    sign_smoothing: Positive = 0.02  # m/s, rad/s
    observer_gain: Annotated[float, msgspec.Meta(ge=0.0, le=1.0)] = 0.0  # in [0, 1], the disturbance estimate's step
    rescue_distance: Positive = 0.1  # m, a plan ending farther is solved again cold
    max_iter: Annotated[int, msgspec.Meta(gt=0, le=MAX_ITER)] = 100  # IPOPT, a warm start
    cold_max_iter: Annotated[int, msgspec.Meta(gt=0, le=MAX_ITER)] = 1000  # IPOPT, a cold start
    plan_budget: NonNegative = 0.0  # s, the planner's time for a solve
    command_delay: Delay = 0.0  # s, from a command sent to the actuator
    state_age: StateAge = msgspec.field(default_factory=StateAge)
    velocity_trim: Annotated[float, msgspec.Meta(ge=0.0, le=1e3)] = 0.0  # s; 0 or >= 4 periods: Scenario

    def __post_init__(self) -> None:
        n = self.horizon / self.interval
        if abs(n - round(n)) > 1e-9 or not 2 <= round(n) <= MAX_INTERVALS:
            raise ValueError(f"horizon ({self.horizon:g} s) must be a whole number of intervals "
                             f"({self.interval:g} s), 2 to {MAX_INTERVALS} of them")
        if self.plan_budget > self.interval:
            raise ValueError(f"plan_budget ({self.plan_budget:g} s) must be at most one interval "
                             f"({self.interval:g} s): the planner solves once an interval")
        if round(n) * self.substeps > MAX_RK4_STEPS:  # the solver's graph: CasADi builds it before the first tick
            raise ValueError(f"horizon / interval x substeps ({round(n)} x {self.substeps}) must be at most "
                             f"{MAX_RK4_STEPS}: a plan of more integration steps takes minutes to build")

    @property
    def intervals(self) -> int:
        return round(self.horizon / self.interval)
