"""An autopilot's link on the simulated clock: the closed loop flown with each part of the state as
old as the autopilot reports it, each command reaching the actuator as late as it does, and the
estimator's velocity read with a gain, as measured against ArduPilot SITL and PX4 SITL (the
scenarios' `state_age` and `command_delay`). It answers "what does this link cost a controller"
deterministically and in seconds, and gives a flight through SITL its simulated-clock figure: the
same plant, link and planner latency, without the wall clock.

The plant FMU is stepped at `physics_hz` (SITL's physics runs at 400 Hz), the controller at the
scenario's rate. A planning controller (the NMPC) solves inline, its solve modelled as taking its
plan_budget, as on `acv sim`'s simulated clock."""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass, field

import numpy as np

from controller_runtime.runtime.closed_loop import ClosedLoop
from controller_runtime.runtime.plant_fmu import PlantFMU
from controller_runtime.scenario import Scenario
from fmu_plant.build import ensure_fmu

COMPONENTS = ("position", "position", "heading", "velocity", "velocity", "yaw_rate")  # of (x, y, theta, u, v, r)


@dataclass(frozen=True)
class Link:
    """How old each part of the state is when the controller gets it [s], how late each command
    reaches its actuator [s], and the estimator's velocity gain: the measured body velocity
    (u + i v) is the true one times `speed_gain` (ArduPilot's EKF3 in SITL: 0.906, turned 3.3 deg)."""

    ages: dict[str, float] = field(default_factory=lambda: dict.fromkeys(("position", "heading", "velocity",
                                                                          "yaw_rate"), 0.0))
    thrust_late: float = 0.0
    rudder_late: float = 0.0
    speed_gain: complex = 1.0
    physics_hz: float = 400.0


# what a 40 s flight against ArduPilot Rover 4.7 SITL measured (docs/guide/sitl-ardupilot.md): the
# state's ages as acv hil gets it, SITL's outputs after the command, and EKF3's velocity
ARDUPILOT_SITL = Link(ages={"position": 0.135, "heading": 0.0, "velocity": 0.0, "yaw_rate": 0.05},
                      thrust_late=0.020, rudder_late=0.045,
                      speed_gain=0.906 * complex(math.cos(math.radians(3.3)), math.sin(math.radians(3.3))))
# and against PX4 SITL on acv's physics (acv replay of four 60 s flights, each axis's GNSS bias taken
# out): EKF2's position 25-40 ms old, PX4's rudder output 35 ms after the command
PX4_SITL = Link(ages={"position": 0.035, "heading": 0.0, "velocity": 0.0, "yaw_rate": 0.0},
                thrust_late=0.035, rudder_late=0.035)
LINKS = {"ardupilot": ARDUPILOT_SITL, "px4": PX4_SITL, "none": Link()}


@dataclass
class LinkFlight:
    """What a flight over an emulated link gave, over its second half: the RMS position error [m] of
    the plant's true position and of the position as the controller got it (its age old, against
    the reference of the tick: the measure of a SITL flight from the vehicle's own
    LOCAL_POSITION_NED), the share of ticks with the rudder at its limit, and the controller's own
    report (the NMPC's counters)."""

    rms: float
    rms_as_measured: float
    rudder_at_limit: float
    report: dict = field(default_factory=dict)


def fly(scenario: Scenario, link: Link, duration: float | None = None,
        state_error: np.ndarray | None = None) -> LinkFlight:
    """The scenario's closed loop over `link` for `duration` s (the scenario's when None);
    `state_error` (a row of x, y, theta, u, v, r per control tick: log.estimate_error of a
    flight) is added to the plant's current state in place of the link's ages and velocity gain,
    which that error holds already."""
    duration = scenario.duration if duration is None else duration
    loop = ClosedLoop(scenario)
    loop.reset()
    h = 1.0 / link.physics_hz
    sub = link.physics_hz / scenario.rate
    if abs(sub - round(sub)) > 1e-9:
        raise ValueError(f"the physics rate ({link.physics_hz:g} Hz) must be a whole multiple of the control rate "
                         f"({scenario.rate:g} Hz)")
    sub = round(sub)
    ages = [0 if state_error is not None else round(link.ages[c] * link.physics_hz) for c in COMPONENTS]
    speed_gain = 1.0 if state_error is not None else link.speed_gain
    seen: collections.deque = collections.deque(maxlen=max(ages) + 1)  # the plant's past, newest last
    queues: tuple[collections.deque, collections.deque] = (collections.deque(), collections.deque())
    applied, errors, measured_errors, at_limit = [0.0, 0.0], [], [], 0
    delta_max = scenario.limits.delta_max
    with PlantFMU(ensure_fmu(scenario.fmu.fmi), scenario.plant_parameters()) as plant:
        for k in range(round(duration * link.physics_hz)):
            t = k * h
            out = list(plant.read_outputs())[:6]
            seen.append(out)
            if k % sub == 0:
                state = [seen[max(0, len(seen) - 1 - age)][i] for i, age in enumerate(ages)]
                measured = complex(state[3], state[4]) * speed_gain
                state[2] = math.remainder(state[2], math.tau)  # a heading as an autopilot reports it, in [-pi, pi]
                state[3], state[4] = measured.real, measured.imag
                if state_error is not None and k // sub < len(state_error):
                    state = [a + b for a, b in zip(state, state_error[k // sub].tolist(), strict=True)]
                thrust, delta, _ = loop.command(k // sub, t, state)
                queues[0].append((t + link.thrust_late, thrust))
                queues[1].append((t + link.rudder_late, delta))
                if t >= duration / 2:
                    errors.append(math.hypot(out[0] - loop.ref[0], out[1] - loop.ref[1]))
                    measured_errors.append(math.hypot(state[0] - loop.ref[0], state[1] - loop.ref[1]))
                    at_limit += abs(delta) >= delta_max - 1e-9
            for i, queue in enumerate(queues):
                while queue and queue[0][0] <= t + 1e-9:
                    applied[i] = queue.popleft()[1]
            plant.set_inputs(*applied)
            plant.advance_to((k + 1) * h)
    report = loop.controller.report()
    return LinkFlight(_rms(errors), _rms(measured_errors), at_limit / len(errors), report)


def _rms(values: list[float]) -> float:
    return math.sqrt(float(np.mean(np.square(values))))
