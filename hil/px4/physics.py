"""The hovercraft FMU as PX4's simulator (`simulator_mavlink`, the interface jMAVSim and Gazebo
Classic use): PX4 connects to our TCP port 4560, we send HIL_SENSOR, HIL_GPS and
HIL_STATE_QUATERNION (hil.px4.sensors), PX4 sends HIL_ACTUATOR_CONTROLS.

Time is the plant's. PX4 runs in lockstep: its clock is HIL_SENSOR's time_usec (it sets its
clock from each one), so it never runs ahead of the plant. One HIL_SENSOR period (4 ms, the 250 Hz
PX4's estimator expects) is one plant step, on the last controls received: a HIL_ACTUATOR_CONTROLS
takes effect from the step after it arrives. PX4 sends its controls only when its outputs are
published: never while disarmed, and about every 20 ms while PX4's rover module drives them
(measured on the shared PX4), so a strict one-step-per-control handshake, as jMAVSim does with a
multicopter whose rate loop runs on every IMU sample, would stall it; instead the plant waits
while PX4's answers lag its clock by more than MAX_LAG_S (for WAIT_S at most: PX4 stops
answering when it disarms, and then the plant goes on until it answers again). The plant is paced at `speed` times
the wall clock (1 for a flight against a controller on the wall clock).

Outputs (the airframe in hil/px4/, `PWM_MAIN_FUNCn`): the rudder on the scenario's steering
channel (a servo, -1..1), the fan on its throttle channel (a non-reversible motor, 0..1), the
same channel numbers and the same calibration as ArduPilot's (hil.craft.calibration): T = T_max * n^exp,
delta = delta_max * n. What is not a valid command is neutral and counted: controls not finite or
outside [-1, 1], the armed flag clear, PX4 silent for STALL_S while armed (a stall), a message
from another system than the PX4 that connected first. A closed connection is counted; the next
PX4 that connects starts a fresh plant, as ArduPilot's restart does on the JSON backend.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from controller_runtime.runtime.plants import open_plant
from hil.craft.calibration import ActuatorCalibration
from hil.mavlink.dialect import mavlink
from hil.px4.sensors import Home, SensorModel, SensorNoise

STEP_US = 4000  # one HIL_SENSOR period [us]: 250 Hz
GPS_EVERY = 25  # steps: 10 Hz
MAG_BARO_EVERY = 5  # steps: 50 Hz, as Gazebo's models
TRUTH_EVERY_DEFAULT = 5  # steps, until PX4 asks for another interval (it asks for 5 ms)
MAX_INTERVAL_US = 10e6  # a longer interval asked for the ground truth is ignored
STALL_S = 0.5  # plant time without controls while armed: PX4 stalled, neutral
MAX_LAG_S = 0.1  # PX4's answers this far behind the plant's clock: the plant waits...
WAIT_S = 0.05  # ...this long on the wall clock at most, then goes on until PX4 answers again
ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED  # 128, in HIL_ACTUATOR_CONTROLS.mode


@dataclass
class Counters:
    steps: int = 0
    controls: int = 0  # HIL_ACTUATOR_CONTROLS taken
    invalid_controls: int = 0  # not finite, or outside [-1, 1]: neutral
    disarmed_controls: int = 0  # the armed flag clear: neutral
    stalls: int = 0  # PX4 armed and silent for STALL_S: neutral
    other_systems: int = 0  # messages from another system id: dropped
    other_messages: int = 0  # heartbeats, commands, ...
    bad_data: int = 0  # bytes that are no MAVLink frame
    connections: int = 0
    disconnects: int = 0
    waits: int = 0  # steps the plant held back for PX4 to catch up
    notes: list[str] = field(default_factory=list)  # what happened, in words, once each

    def note(self, text: str) -> None:
        if text not in self.notes and len(self.notes) < 50:
            self.notes.append(text)


class Px4Physics:
    """Transport-free core: `start()` on each new connection, `sensors()` for the messages of the
    current step, `take(msg)` for each message from PX4, `step()` to advance the plant."""

    def __init__(self, fmu_path, scenario, calibration: ActuatorCalibration, seed: int = 1,
                 home: Home | None = None, noise: SensorNoise | None = None) -> None:
        self.fmu_path, self.scenario, self.calibration = fmu_path, scenario, calibration
        self.seed, self.home, self.noise = seed, home, noise
        self.counters = Counters()
        self.plant = None
        self.on_step = None  # callback(t, thrust, delta, outputs) after each step
        self.on_controls = None  # callback(t, mode, controls) for each HIL_ACTUATOR_CONTROLS taken
        self.peer: int | None = None

    def start(self) -> None:
        """A fresh plant and sensors, for a PX4 that has just connected."""
        self.close()
        self.plant = open_plant(self.scenario, self.fmu_path, instance_name="px4")
        self.sensors_model = SensorModel(self.home, self.noise, self.seed + self.counters.connections)
        self.counters.connections += 1
        self.k = 0
        self.thrust = self.delta = 0.0
        self.px4_time_us = 0  # the last control's time_usec: PX4's clock when it sent them
        self.last_control_k: int | None = None
        self.quiet = False  # PX4 stopped answering: nothing to wait for until it answers again
        self.truth_every = TRUTH_EVERY_DEFAULT
        self.peer = None
        self.out = self.plant.read_outputs()

    def close(self) -> None:
        if self.plant is not None:
            self.plant.close()
            self.plant = None

    @property
    def time_us(self) -> int:
        return STEP_US * (self.k + 1)  # PX4 refuses a first sample at 0

    def sensors(self) -> list:
        """HIL_SENSOR every step, HIL_GPS and HIL_STATE_QUATERNION at their rates."""
        k, t, out, model = self.k, self.time_us, self.out, self.sensors_model
        msgs = [model.imu(t, out, mag=k % MAG_BARO_EVERY == 0, baro=k % MAG_BARO_EVERY == 0)]
        if k % GPS_EVERY == 0:
            msgs.append(model.gps(t, out))
        if k % self.truth_every == 0:
            msgs.append(model.truth(t, out))
        return msgs

    def take(self, msg) -> None:
        c = self.counters
        if msg.get_type() == "BAD_DATA":
            c.bad_data += 1
            return
        sysid = msg.get_srcSystem()
        if self.peer is None:
            self.peer = sysid
        elif sysid != self.peer:
            c.other_systems += 1
            c.note(f"messages from system {sysid} dropped: PX4 is system {self.peer}")
            return
        kind = msg.get_type()
        if kind == "HIL_ACTUATOR_CONTROLS":
            self._controls(msg)
        elif kind == "COMMAND_LONG" and msg.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL \
                and msg.param1 == mavlink.MAVLINK_MSG_ID_HIL_STATE_QUATERNION:  # a NaN or inf compares unequal
            if math.isfinite(msg.param2) and 0 < msg.param2 <= MAX_INTERVAL_US:
                self.truth_every = max(1, round(msg.param2 / STEP_US))
            else:
                c.note(f"SET_MESSAGE_INTERVAL for HIL_STATE_QUATERNION of {msg.param2} us ignored")
            c.other_messages += 1
        else:
            c.other_messages += 1

    def _controls(self, msg) -> None:
        c, cal = self.counters, self.calibration
        c.controls += 1
        self.px4_time_us = msg.time_usec
        self.last_control_k = self.k
        self.quiet = False
        controls = tuple(msg.controls)
        if self.on_controls is not None:
            self.on_controls(self.k * STEP_US * 1e-6, msg.mode, controls)
        steer, fan = controls[cal.steering.channel - 1], controls[cal.throttle.channel - 1]
        if not (msg.mode & ARMED):
            c.disarmed_controls += 1
            steer = fan = 0.0
        elif not all(math.isfinite(v) and -1.0 <= v <= 1.0 for v in (steer, fan)):
            c.invalid_controls += 1
            c.note(f"controls not finite or outside [-1, 1] (steering {steer}, fan {fan}): neutral")
            steer = fan = 0.0
        self.thrust = cal.norm_to_thrust(max(0.0, fan))  # the fan blows one way only
        self.delta = cal.delta_max * steer
        self.plant.set_inputs(self.thrust, self.delta)

    def lagging(self) -> bool:
        """Whether PX4, while it answers, is more than MAX_LAG_S behind the plant's clock."""
        live = self.last_control_k is not None and not self.quiet
        return live and self.time_us - self.px4_time_us > MAX_LAG_S * 1e6

    def step(self) -> None:
        """One HIL_SENSOR period of the plant, on the last controls."""
        c = self.counters
        if self.last_control_k is not None and (self.k - self.last_control_k) * STEP_US >= STALL_S * 1e6 \
                and (self.thrust or self.delta):
            c.stalls += 1
            c.note(f"PX4 sent no HIL_ACTUATOR_CONTROLS for {STALL_S:g} s (at t = {self.time_us / 1e6:.2f} s; "
                   "disarmed or stalled): neutral")
            self.thrust = self.delta = 0.0
            self.plant.set_inputs(0.0, 0.0)
        self.k += 1
        c.steps += 1
        t = self.k * STEP_US * 1e-6
        self.plant.advance_to(t)
        self.out = self.plant.read_outputs()
        if self.on_step is not None:
            self.on_step(t, self.thrust, self.delta, self.out)

