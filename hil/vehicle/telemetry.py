"""The telemetry `acv vehicle` streams, at intervals a ground station may change
(MAV_CMD_SET_MESSAGE_INTERVAL), reported as an autopilot's EKF would: LOCAL_POSITION_NED from
where the craft started (the EKF's origin), GLOBAL_POSITION_INT from home, sensors present and
healthy, the EKF's status healthy."""

from __future__ import annotations

import math

from hil.mavlink.dialect import mavlink

EARTH_RADIUS = 6_378_137.0
# message id -> default interval [s]
DEFAULT_INTERVALS = {
    mavlink.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    mavlink.MAVLINK_MSG_ID_EKF_STATUS_REPORT: 1.0,
    mavlink.MAVLINK_MSG_ID_ATTITUDE: 0.1,
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 0.1,
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 0.2,
    mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: 0.1,
}
S = mavlink
SENSORS = (S.MAV_SYS_STATUS_SENSOR_3D_GYRO | S.MAV_SYS_STATUS_SENSOR_3D_ACCEL | S.MAV_SYS_STATUS_SENSOR_3D_MAG
           | S.MAV_SYS_STATUS_SENSOR_GPS | S.MAV_SYS_STATUS_AHRS | S.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
           | S.MAV_SYS_STATUS_PREARM_CHECK)
EKF_HEALTHY = (S.EKF_ATTITUDE | S.EKF_VELOCITY_HORIZ | S.EKF_VELOCITY_VERT | S.EKF_POS_HORIZ_REL
               | S.EKF_POS_HORIZ_ABS | S.EKF_POS_VERT_ABS | S.EKF_PRED_POS_HORIZ_REL | S.EKF_PRED_POS_HORIZ_ABS)


class TelemetrySender:
    def __init__(self, vehicle, home: tuple[float, float]) -> None:
        self.vehicle, self.home = vehicle, home
        self.intervals = dict(DEFAULT_INTERVALS)
        if vehicle.autopilot != "ardupilot":  # PX4 has its own estimator messages, not ArduPilot's
            del self.intervals[mavlink.MAVLINK_MSG_ID_EKF_STATUS_REPORT]
        self.next_send = dict.fromkeys(self.intervals, 0.0)
        x0, y0 = vehicle.scenario.initial[:2]
        self.start = (y0, x0)  # north, east where the craft starts: the EKF-like origin

    def set_interval(self, msg_id: float, interval_us: float, now: float, max_hz: float) -> int:
        """MAV_CMD_SET_MESSAGE_INTERVAL's result: refused when not a message it sends, not a
        finite interval, or faster than `max_hz`."""
        if not (math.isfinite(msg_id) and math.isfinite(interval_us)) or int(msg_id) not in DEFAULT_INTERVALS:
            return mavlink.MAV_RESULT_DENIED
        msg_id = int(msg_id)
        if msg_id not in self.intervals:
            return mavlink.MAV_RESULT_DENIED
        if interval_us < 0:
            self.intervals[msg_id] = math.inf
        elif interval_us == 0:
            self.intervals[msg_id] = DEFAULT_INTERVALS[msg_id]
        elif 1e6 / interval_us > max_hz * (1 + 1e-9):
            self.vehicle.text(mavlink.MAV_SEVERITY_WARNING, f"Requested rate for message ID {msg_id} too fast. "
                                                            "Increase SCHED_LOOP_RATE")
            return mavlink.MAV_RESULT_DENIED
        else:
            self.intervals[msg_id] = interval_us * 1e-6
        self.next_send[msg_id] = now
        return mavlink.MAV_RESULT_ACCEPTED

    def send_due(self, now: float) -> None:
        for msg_id, interval in self.intervals.items():
            due = self.next_send[msg_id]
            if now >= due:
                # keep the phase, so the rate is what was asked; start afresh after a long gap
                self.next_send[msg_id] = due + interval if now - due < interval else now + interval
                self.send(msg_id)

    def send(self, msg_id: int) -> None:
        v = self.vehicle
        mav = v.conn.mav
        boot_ms = int(v.k * v.dt * 1000) & 0xFFFFFFFF
        ned = v.state_ned()
        north, east = ned.north - self.start[0], ned.east - self.start[1]
        if msg_id == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
            base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
            if v.armed:
                base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
            state = mavlink.MAV_STATE_ACTIVE if v.armed else mavlink.MAV_STATE_STANDBY
            mav.heartbeat_send(mavlink.MAV_TYPE_SURFACE_BOAT, v.flavour.autopilot, base, v.custom_mode, state)
        elif msg_id == mavlink.MAVLINK_MSG_ID_SYS_STATUS:
            # as ArduPilot reports a fence it has and does not use: present, not enabled, healthy
            fence = mavlink.MAV_SYS_STATUS_GEOFENCE
            mav.sys_status_send(SENSORS | fence, SENSORS, SENSORS | fence, 100, 12600, -1, -1, 0, 0, 0, 0, 0, 0)
        elif msg_id == mavlink.MAVLINK_MSG_ID_EKF_STATUS_REPORT:
            mav.ekf_status_report_send(EKF_HEALTHY, 0.01, 0.01, 0.01, 0.01, 0.0)
        elif msg_id == mavlink.MAVLINK_MSG_ID_ATTITUDE:
            mav.attitude_send(boot_ms, 0.0, 0.0, ned.yaw, 0.0, 0.0, ned.yawspeed)
        elif msg_id == mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            mav.local_position_ned_send(boot_ms, north, east, 0.0, ned.vn, ned.ve, 0.0)
        elif msg_id == mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            lat0, lon0 = self.home
            lat = lat0 + math.degrees(north / EARTH_RADIUS)
            lon = lon0 + math.degrees(east / (EARTH_RADIUS * math.cos(math.radians(lat0))))
            hdg = round(math.degrees(ned.yaw) % 360 * 100) % 36000
            mav.global_position_int_send(boot_ms, round(lat * 1e7), round(lon * 1e7), 0, 0, round(ned.vn * 100),
                                         round(ned.ve * 100), 0, hdg)
        elif msg_id == mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW:
            servo = [0] * 16
            servo[v.cal.steering.channel - 1] = v.steer_pwm
            servo[v.cal.throttle.channel - 1] = v.throttle_pwm if v.armed else v.cal.throttle.pwm_trim
            mav.servo_output_raw_send(int(v.k * v.dt * 1e6) & 0xFFFFFFFF, 0, *servo)
