"""What makes `acv vehicle` ArduPilot Rover or PX4: the modes it knows and how a mode change is
asked for and answered, the HEARTBEAT's custom mode, the arming rule, and the parameter names.

ArduPilot Rover: custom mode = the mode number (mode_mapping_rover); boots in MANUAL; DO_SET_MODE
p2 (or SET_MODE's custom_mode) names the mode; a mode it does not fly is DENIED.
PX4: HEARTBEAT.custom_mode = main << 16 | sub << 24 (px4_custom_mode.h); boots in AUTO.LOITER;
DO_SET_MODE p2 = main mode, p3 = sub mode; a mode it does not fly is acknowledged ACCEPTED and
then TEMPORARILY_REJECTED with "Unsupported main mode", as PX4's commander answers; arming in
Manual needs MANUAL_CONTROL arriving. Rover reads the throttle as a whole percent; PX4 takes
it as it comes. Both fly MANUAL (commands pass) and a hold (no thrust,
steering centred): HOLD on ArduPilot, AUTO.LOITER on PX4."""

from __future__ import annotations

from hil.craft.calibration import ChannelCalibration
from hil.mavlink.dialect import ARDUPILOT_MODES, PX4_MODES, mavlink, px4_custom_mode

MANUAL_CONTROL_FRESH_S = 0.5


class ArduPilotFlavour:
    autopilot = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
    flown = frozenset({"MANUAL", "HOLD"})

    hold_mode = ARDUPILOT_MODES["HOLD"]

    def boot_mode(self) -> int:
        return ARDUPILOT_MODES["MANUAL"]

    def manual(self, custom_mode: int) -> bool:
        return custom_mode == ARDUPILOT_MODES["MANUAL"]

    def requested_mode(self, p1: float, p2: float, p3: float) -> tuple[int | None, str]:
        """(custom mode, name) asked for by DO_SET_MODE; (None, why) if refused."""
        names = {number: name for name, number in ARDUPILOT_MODES.items()}
        number = int(p2) if p2 == p2 and abs(p2) < 1e9 and float(p2).is_integer() else None
        if number is None or number not in names:
            return None, f"Unknown mode {p2:g}"
        if names[number] not in self.flown:
            return None, f"Mode {names[number]} is not flown by acv vehicle (MANUAL, HOLD)"
        return number, names[number]

    def answer_refusal(self, ack) -> None:
        ack(mavlink.MAV_RESULT_DENIED)

    def unpack_custom_mode(self, custom_mode: int) -> tuple[float, float]:
        """SET_MODE's custom mode as DO_SET_MODE's (p2, p3): Rover's mode number as it is."""
        return float(custom_mode), 0.0

    def arming_refusal(self, custom_mode: int, manual_control_age: float) -> str:
        return ""

    def throttle_norm(self, channel: ChannelCalibration, pwm: float) -> float:
        """Rover's MANUAL throttle: the stick read as a whole percent (RC_Channel's control_in)."""
        return channel.to_percent(pwm) / 100.0


class PX4Flavour:
    autopilot = mavlink.MAV_AUTOPILOT_PX4
    flown = frozenset({"MANUAL", "LOITER"})

    hold_mode = px4_custom_mode("LOITER")

    def boot_mode(self) -> int:
        return px4_custom_mode("LOITER")

    def manual(self, custom_mode: int) -> bool:
        return custom_mode == px4_custom_mode("MANUAL")

    def requested_mode(self, p1: float, p2: float, p3: float) -> tuple[int | None, str]:
        valid = all(p == p and abs(p) < 256 and float(p).is_integer() for p in (p2, p3))
        if not valid:
            return None, "Unsupported main mode"
        for name, (_, main, sub) in PX4_MODES.items():
            if (main, sub) == (int(p2), int(p3)):
                if name not in self.flown:
                    return None, f"Mode {name} is not flown by acv vehicle (MANUAL, LOITER)"
                return px4_custom_mode(name), name
        return None, "Unsupported main mode"

    def unpack_custom_mode(self, custom_mode: int) -> tuple[float, float]:
        """SET_MODE's packed custom mode (main << 16 | sub << 24) as DO_SET_MODE's (main, sub)."""
        return float((custom_mode >> 16) & 0xFF), float((custom_mode >> 24) & 0xFF)

    def answer_refusal(self, ack) -> None:
        ack(mavlink.MAV_RESULT_ACCEPTED)  # PX4's receiver acknowledges first, commander answers after
        ack(mavlink.MAV_RESULT_TEMPORARILY_REJECTED)

    def arming_refusal(self, custom_mode: int, manual_control_age: float) -> str:
        if self.manual(custom_mode) and manual_control_age > MANUAL_CONTROL_FRESH_S:
            return "Arming denied: Resolve system health failures first"
        return ""

    def throttle_norm(self, channel: ChannelCalibration, pwm: float) -> float:
        """PX4 passes MANUAL_CONTROL's throttle on as a float."""
        return channel.to_norm(pwm)


def flavour(autopilot: str) -> ArduPilotFlavour | PX4Flavour:
    return ArduPilotFlavour() if autopilot == "ardupilot" else PX4Flavour()
