"""the paper's frames (ENU world, FLU body) against MAVLink's (NED world, FRD body), both ways."""

from __future__ import annotations

import math
import random

import pytest

from hil.craft.frames import GRAVITY, NedState, heading_from_yaw, imu_frd, ned_to_spec, spec_to_ned, yaw_from_heading


@pytest.mark.parametrize(("theta", "yaw"), [(0.0, math.pi / 2), (math.pi / 2, 0.0), (math.pi, -math.pi / 2),
                                            (-math.pi / 2, -math.pi)])
def test_heading_and_yaw_name_the_same_direction(theta, yaw):
    assert math.remainder(yaw_from_heading(theta) - yaw, 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
    assert math.remainder(heading_from_yaw(yaw) - theta, 2 * math.pi) == pytest.approx(0.0, abs=1e-12)


def test_hand_values():
    # heading north (theta = pi/2), moving forward at 1 m/s, turning left (CCW) at 0.1 rad/s
    n = spec_to_ned(3.0, 4.0, math.pi / 2, 1.0, 0.0, 0.1)
    assert (n.north, n.east) == (4.0, 3.0)
    assert n.yaw == pytest.approx(0.0, abs=1e-12)
    assert n.vn == pytest.approx(1.0) and n.ve == pytest.approx(0.0, abs=1e-12)
    assert n.yawspeed == -0.1  # a left turn is negative yaw rate in NED/FRD
    # heading east, sliding to the left (north) at 0.5 m/s
    n = spec_to_ned(0.0, 0.0, 0.0, 0.0, 0.5, 0.0)
    assert n.vn == pytest.approx(0.5) and n.ve == pytest.approx(0.0)


def test_round_trip_both_directions():
    rng = random.Random(3)
    for _ in range(200):
        s = (rng.uniform(-50, 50), rng.uniform(-50, 50), rng.uniform(-math.pi, math.pi), rng.uniform(-3, 3),
             rng.uniform(-3, 3), rng.uniform(-2, 2))
        back = ned_to_spec(spec_to_ned(*s))
        assert back[:2] == s[:2]
        assert math.remainder(back[2] - s[2], 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
        assert back[3:] == pytest.approx(s[3:], abs=1e-12)
        n = NedState(*(rng.uniform(-5, 5) for _ in range(6)))
        again = spec_to_ned(*ned_to_spec(n))
        assert (again.north, again.east, again.vn, again.ve, again.yawspeed) == pytest.approx(
            (n.north, n.east, n.vn, n.ve, n.yawspeed), abs=1e-12)
        assert math.remainder(again.yaw - n.yaw, 2 * math.pi) == pytest.approx(0.0, abs=1e-12)


def test_imu_in_frd():
    gyro, accel = imu_frd(u=0.0, v=0.0, r=0.0, u_dot=0.0, v_dot=0.0)
    assert gyro == (0.0, 0.0, -0.0) and accel == (0.0, -0.0, -GRAVITY)
    # steady left turn at speed U: centripetal acceleration U*r to the left = -U*r along FRD y
    gyro, accel = imu_frd(u=2.0, v=0.0, r=0.5, u_dot=0.0, v_dot=0.0)  # v stays 0: a steady turn
    assert gyro[2] == -0.5
    assert accel[0] == pytest.approx(0.0) and accel[1] == pytest.approx(-2.0 * 0.5)
