"""What PX4's `simulator_mavlink` reads from its simulator, made from the plant's state: HIL_SENSOR
(accelerometer, gyro, magnetometer, barometer), HIL_GPS and HIL_STATE_QUATERNION (ground truth).

The craft moves in a plane at the home's altitude. Body vectors are FRD and the world NED, from
the paper's frames through hil.craft.frames. The accelerometer reads specific force (-g on z at rest), the
magnetometer the home's field turned into the body by the heading, the barometer the standard
atmosphere's pressure at the home's altitude. Noise and biases are drawn from one seeded
generator, so a run is repeatable. Their sizes (SensorNoise) are chosen, not measured: the IMU's
white noise is the ADIS16448 default of the Gazebo IMU plugin PX4's Gazebo Classic models come
from (0.00034 rad/s and 0.004 m/s^2 per sqrt(Hz), at 250 Hz), about twice what PX4's own iris.sdf
sets (0.00019, 0.0019); the biases, the compass's 2 mG and the barometer's 0.1 m are round
values of a hobby-grade board; the GPS is a receiver with SBAS under open sky as assumed here (a
slowly wandering bias, first-order Gauss-Markov, on top of white noise); RECEIVERS names it and a
receiver with an RTK fix.

The field at PX4's default home (Zurich, 47.397742 N 8.545594 E, 488 m) is what PX4's own SIH
produces there from PX4's world magnetic model (read from `sensor_mag` of the shared PX4 SIH):
0.2397 G north, 0.0143 G east, 0.4527 G down. A field inconsistent with that model is refused by
EKF2's heading checks ("heading estimate not stable"), so another home needs its own field.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hil.craft.frames import imu_frd, yaw_from_heading
from hil.mavlink.dialect import mavlink

EARTH_RADIUS = 6_378_137.0  # m (WGS-84 equatorial), for the flat-earth map around the home
ACCEL, GYRO, MAG, BARO = 0x0007, 0x0038, 0x01C0, 0x1A00  # HIL_SENSOR.fields_updated groups


@dataclass(frozen=True)
class Home:
    lat: float = 47.397742  # deg
    lon: float = 8.545594  # deg
    alt: float = 488.0  # m above mean sea level
    field_ned: tuple[float, float, float] = (0.2397, 0.01426, 0.4527)  # G


@dataclass(frozen=True)
class SensorNoise:
    """Standard deviations: white noise per sample, and of each constant bias drawn at start."""

    accel: float = 0.06  # m/s^2 (0.004 m/s^2/sqrt(Hz) at 250 Hz: 0.063)
    accel_bias: float = 0.03  # m/s^2
    gyro: float = 0.005  # rad/s (0.00034 rad/s/sqrt(Hz) at 250 Hz: 0.0054)
    gyro_bias: float = 0.002  # rad/s
    mag: float = 0.002  # G
    baro: float = 0.1  # m of altitude
    gps: float = 0.1  # m, white, each horizontal axis; twice that vertically
    gps_wander: float = 0.2  # m, the Gauss-Markov bias of each horizontal axis...
    gps_wander_tau: float = 120.0  # s ...and its correlation time
    gps_velocity: float = 0.05  # m/s
    gps_eph: float = 0.5  # m, the accuracy the receiver reports (HIL_GPS.eph)
    gps_epv: float = 0.8  # m


@dataclass(frozen=True)
class Receiver:
    """A GNSS receiver: its errors, and the EKF2 parameters a PX4 user sets for it."""

    noise: SensorNoise
    ekf2: tuple[tuple[str, float], ...] = ()


# sbas: the hobby-grade receiver above, with PX4's own EKF2 defaults. rtk: a receiver with an RTK fix
# (u-blox ZED-F9P class: 0.01 m + 1 ppm CEP horizontally, 0.05 m/s in velocity as its datasheet gives),
# 1 cm of white noise and 1 cm of wandering bias an axis, the velocity's noise kept; EKF2's floors on the
# GNSS's position and velocity noise (EKF2_GPS_P_NOISE 0.5 m, EKF2_GPS_V_NOISE 0.3 m/s by default; EKF2
# takes the larger of each and what the receiver reports) lowered to 0.2, as PX4 users flying an F9P set
# them. ArduPilot's SITL GNSS, which its JSON backend simulates itself, has no horizontal noise at all.
RECEIVERS = {
    "sbas": Receiver(SensorNoise()),
    "rtk": Receiver(SensorNoise(gps=0.01, gps_wander=0.01, gps_eph=0.02, gps_epv=0.03),
                    (("EKF2_GPS_P_NOISE", 0.2), ("EKF2_GPS_V_NOISE", 0.2))),
}


def pressure_hpa(alt: float) -> float:
    """The standard atmosphere's pressure at an altitude [hPa]."""
    return 1013.25 * (1.0 - 2.25577e-5 * alt) ** 5.25588


class SensorModel:
    """One simulated sensor set: `imu(...)`, `gps(...)` and `truth(...)` give the messages for the
    plant's outputs (x, y, theta, u, v, r, x_dot, y_dot, u_dot, v_dot, ...) at time_usec."""

    def __init__(self, home: Home | None = None, noise: SensorNoise | None = None, seed: int = 1) -> None:
        self.home, self.noise = home or Home(), noise or SensorNoise()
        home, noise = self.home, self.noise
        self.rng = np.random.default_rng(seed)
        self.accel_bias = self.rng.normal(0.0, noise.accel_bias, 3)
        self.gyro_bias = self.rng.normal(0.0, noise.gyro_bias, 3)
        self.wander = self.rng.normal(0.0, noise.gps_wander, 2)
        self.wander_t: float | None = None
        self.p0 = pressure_hpa(home.alt)
        self.hpa_per_m = pressure_hpa(home.alt - 0.5) - pressure_hpa(home.alt + 0.5)

    def geodetic(self, north: float, east: float) -> tuple[int, int]:
        """(lat, lon) in 1e-7 deg of a point `north`, `east` metres from the home."""
        lat = self.home.lat + math.degrees(north / EARTH_RADIUS)
        lon = self.home.lon + math.degrees(east / (EARTH_RADIUS * math.cos(math.radians(self.home.lat))))
        return round(lat * 1e7), round(lon * 1e7)

    def imu(self, time_usec: int, out, mag: bool = True, baro: bool = True) -> mavlink.MAVLink_hil_sensor_message:
        theta, u, v, r = out[2:6]
        u_dot, v_dot = out[8], out[9]
        gyro, accel = imu_frd(u, v, r, u_dot, v_dot)
        n = self.noise
        a = np.asarray(accel) + self.accel_bias + self.rng.normal(0.0, n.accel, 3)
        g = np.asarray(gyro) + self.gyro_bias + self.rng.normal(0.0, n.gyro, 3)
        yaw = yaw_from_heading(theta)
        fn, fe, fd = self.home.field_ned
        c, s = math.cos(yaw), math.sin(yaw)
        m = np.array([fn * c + fe * s, -fn * s + fe * c, fd]) + self.rng.normal(0.0, n.mag, 3)
        alt = self.home.alt + self.rng.normal(0.0, n.baro)
        fields = ACCEL | GYRO | (MAG if mag else 0) | (BARO if baro else 0)
        return mavlink.MAVLink_hil_sensor_message(
            time_usec, *a.tolist(), *g.tolist(), *m.tolist(), self.p0 - (alt - self.home.alt) * self.hpa_per_m,
            0.0, alt, 20.0, fields, 0)

    def gps(self, time_usec: int, out) -> mavlink.MAVLink_hil_gps_message:
        x, y = out[0], out[1]
        x_dot, y_dot = out[6], out[7]
        n, t = self.noise, time_usec * 1e-6
        if self.wander_t is not None:  # first-order Gauss-Markov: exact over any step
            phi = math.exp(-(t - self.wander_t) / n.gps_wander_tau)
            self.wander = phi * self.wander + n.gps_wander * math.sqrt(1.0 - phi * phi) * self.rng.normal(0.0, 1.0, 2)
        self.wander_t = t
        e = self.wander + self.rng.normal(0.0, n.gps, 2)
        lat, lon = self.geodetic(y + e[0], x + e[1])
        alt = self.home.alt + self.rng.normal(0.0, 2 * n.gps)
        vn, ve = (np.array([y_dot, x_dot]) + self.rng.normal(0.0, n.gps_velocity, 2)).tolist()
        speed = math.hypot(vn, ve)
        cog = round(math.degrees(math.atan2(ve, vn)) % 360.0 * 100) % 36000 if speed > 0.1 else 65535
        return mavlink.MAVLink_hil_gps_message(
            time_usec, 3, lat, lon, round(alt * 1000), round(n.gps_eph * 100), round(n.gps_epv * 100),
            round(speed * 100), round(vn * 100), round(ve * 100), 0, cog, 12, 0, 0)

    def truth(self, time_usec: int, out) -> mavlink.MAVLink_hil_state_quaternion_message:
        """The plant's true state, without noise (PX4 logs it as ground truth)."""
        x, y, theta, u, v, r, x_dot, y_dot, u_dot, v_dot = out[0:10]
        yaw = yaw_from_heading(theta)
        q = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
        lat, lon = self.geodetic(y, x)
        _, accel = imu_frd(u, v, r, u_dot, v_dot)
        mg = [round(a / 9.80665 * 1000) for a in accel]
        return mavlink.MAVLink_hil_state_quaternion_message(
            time_usec, q, 0.0, 0.0, -r, lat, lon, round(self.home.alt * 1000), round(y_dot * 100),
            round(x_dot * 100), 0, round(math.hypot(u, v) * 100), round(math.hypot(u, v) * 100), *mg)
