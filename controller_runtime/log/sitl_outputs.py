"""/sitl/servo and /sitl/controls: what an autopilot's SITL asked of the plant, as it sent it.
ArduPilot's JSON backend sends servo PWM frames (/sitl/servo: frame rate, frame count, PWM [us]);
PX4's simulator_mavlink sends HIL_ACTUATOR_CONTROLS (/sitl/controls: plant time, mode, controls
-1..1). Written by hil.ardupilot and hil.px4, read by Foxglove, the benches and the tests."""

from __future__ import annotations

import struct

from controller_runtime.log.messages import CDR_LE

SERVO_TOPIC = "/sitl/servo"
SERVO_SCHEMA = "acv_msgs/msg/SitlServo"
SERVO_MSGDEF = "uint16 frame_rate\nuint32 frame_count\nuint16[] pwm\n"
SERVO_CHANNEL = (SERVO_TOPIC, SERVO_SCHEMA, "cdr", SERVO_MSGDEF)

CONTROLS_TOPIC = "/sitl/controls"
CONTROLS_SCHEMA = "acv_msgs/msg/Px4Controls"
CONTROLS_MSGDEF = "float64 t\nuint8 mode\nfloat32[] controls\n"
CONTROLS_CHANNEL = (CONTROLS_TOPIC, CONTROLS_SCHEMA, "cdr", CONTROLS_MSGDEF)


def encode_servo(frame_rate: int, frame_count: int, pwm: tuple[int, ...]) -> bytes:
    """CDR of SERVO_MSGDEF."""
    n = len(pwm)
    return struct.pack(f"<4sH2xII{n}H", CDR_LE, frame_rate, frame_count, n, *pwm)


def encode_controls(t: float, mode: int, controls: tuple[float, ...]) -> bytes:
    """CDR of CONTROLS_MSGDEF."""
    n = len(controls)
    return struct.pack(f"<4sdB3xI{n}f", CDR_LE, t, mode, n, *controls)
