"""The throttle as ArduPilot Rover reads it: a whole percent, by the integer division of
RC_Channel::pwm_to_angle_dz_trim (re-implemented here from ArduPilot's source, the reference).
What reaches the fan must average to what the controller asked, and no value may fall a
percent short through the truncation."""

from __future__ import annotations

import numpy as np
import pytest

from hil.bridge.actuator_messages import ActuatorSender, ErrorFeedback
from hil.craft.calibration import ActuatorCalibration
from hil.vehicle.flavours import flavour


def ardupilot_percent(pwm: int, trim: int = 1500, pwm_min: int = 1000, pwm_max: int = 2000) -> int:
    """control_in of Rover's throttle (high_in 100), as C's int division gives it (toward zero)."""
    span = (pwm_max - trim) if pwm > trim else (trim - pwm_min)
    return int(100 * (pwm - trim) / span)


class _Mav:
    def __init__(self) -> None:
        self.sent: list[tuple] = []

    def rc_channels_override_send(self, *args) -> None:
        self.sent.append(args)


@pytest.mark.parametrize("thrust", [0.044, 0.057, 0.013, 1.234, -0.37])
def test_the_fan_averages_what_was_asked_in_whole_percents(thrust):
    cal = ActuatorCalibration(T_max=2.0, delta_max=0.5)
    mav = _Mav()
    sender = ActuatorSender(mav, "ardupilot", "rc_override", cal, target_system=1)
    for _ in range(400):
        sender.send(thrust, 0.0)
    throttle_pwm = np.array([args[2 + cal.throttle.channel - 1] for args in mav.sent])
    applied = np.array([cal.T_max * ardupilot_percent(int(p)) / 100 for p in throttle_pwm])
    assert len(set(applied)) <= 2  # two neighbouring percents, no more
    assert abs(applied.mean() - thrust) < 2e-4  # 1 % of T_max is 0.02 N: the mean is 100 x finer
    naive = cal.T_max * ardupilot_percent(cal.throttle.to_pwm(cal.thrust_to_norm(thrust))) / 100
    if thrust in (0.044, 0.057):
        assert abs(naive - thrust) > 0.0035  # what sending the plain PWM gave: off by up to a percent


def test_every_percent_is_read_back_as_itself_and_neutral_is_exact():
    cal = ActuatorCalibration(T_max=2.0, delta_max=0.5)
    feedback = ErrorFeedback(0.01, cal)
    for percent in range(-100, 101):
        feedback.carry = 0.0
        norm = feedback(cal.T_max * percent / 100)
        assert ardupilot_percent(cal.throttle.to_pwm(norm)) == percent
    feedback.carry = 0.01
    assert feedback(0.0) == 0.0 and feedback.carry == 0.0


def test_px4_takes_the_throttle_unrounded():
    cal = ActuatorCalibration(T_max=2.0, delta_max=0.5)
    sender = ActuatorSender(_Mav(), "px4", "manual_control", cal, target_system=1)
    assert sender.norms(0.0437, 0.1)[1] == pytest.approx(0.0437 / 2.0)


def test_acv_vehicle_reads_rovers_throttle_as_rover_does_and_px4s_unrounded():
    cal = ActuatorCalibration(T_max=2.0, delta_max=0.5)
    rover, px4 = flavour("ardupilot"), flavour("px4")
    for pwm in range(1000, 2001):
        assert cal.throttle.to_percent(pwm) == ardupilot_percent(pwm)
        assert rover.throttle_norm(cal.throttle, pwm) == ardupilot_percent(pwm) / 100
        assert px4.throttle_norm(cal.throttle, pwm) == cal.throttle.to_norm(pwm)
    assert rover.throttle_norm(cal.throttle, 0) == 0.0 == rover.throttle_norm(cal.throttle, 2200)  # off: neutral
