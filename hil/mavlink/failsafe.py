"""The autopilot's own failsafe for a silent bridge: what `acv hil` requires before it arms.

A bridge that dies without a chance to stop (SIGKILL, the OOM killer, a native crash, a
companion computer losing power) cannot neutralise the craft: only the autopilot can. So the
preflight reads these parameters back and refuses a vehicle whose loss action would leave thrust
on (exit 5, the parameter named), sets them itself where asked (`--set-failsafe`; `acv sitl`
always does), and flies without them only when the user says so (`--no-autopilot-failsafe`).

The action chosen is **disarm**: a hovercraft has no brakes and nothing holds it where it is, so
a hold mode gains nothing over no thrust, while staying armed lets any stick input, mode change
or lapsed override spin the fan again next to a person reaching for the craft. A hold (zero
thrust, armed) is accepted where a user has set it on purpose.

- ArduPilot Rover (Rover/failsafe.cpp): the GCS failsafe fires FS_GCS_TIMEOUT s after the last
  HEARTBEAT from MAV_GCS_SYSID, its action follows FS_TIMEOUT s later; FS_ACTION 5 (Terminate)
  disarms, 2 holds. It also clears the RC overrides.
- PX4 (commander/failsafe): manual input lost for COM_RC_LOSS_T s (the bridge's MANUAL_CONTROL)
  and the data link lost for COM_DL_LOSS_T s each take their NAV_*_ACT: 6 disarms, 1 holds;
  COM_FAIL_ACT_T s of hold come before a disarm.
"""

from __future__ import annotations

from dataclasses import dataclass

from controller_runtime.errors import UserError


@dataclass(frozen=True)
class FailsafeParam:
    name: str
    accepted: tuple[float, float] | frozenset[float]  # a closed range, or the values that stop the craft
    safe: float  # what --set-failsafe writes
    meaning: str

    def accepts(self, value: float) -> bool:
        if isinstance(self.accepted, frozenset):
            return value in self.accepted
        low, high = self.accepted
        return low <= value <= high

    def wanted(self) -> str:
        if isinstance(self.accepted, frozenset):
            return " or ".join(f"{v:g}" for v in sorted(self.accepted))
        return f"{self.accepted[0]:g}..{self.accepted[1]:g}"


ARDUPILOT_FAILSAFE = (
    FailsafeParam("FS_GCS_ENABLE", frozenset({1.0, 2.0}), 1.0, "the GCS failsafe on"),
    FailsafeParam("FS_ACTION", frozenset({2.0, 5.0}), 5.0, "its action: 5 disarms, 2 holds without thrust"),
    FailsafeParam("FS_GCS_TIMEOUT", (1.0, 10.0), 2.0, "seconds without our HEARTBEAT before it fires"),
    FailsafeParam("FS_TIMEOUT", (0.0, 5.0), 1.0, "seconds from the failsafe to its action"),
)
PX4_FAILSAFE = (
    FailsafeParam("NAV_RCL_ACT", frozenset({1.0, 6.0}), 6.0, "manual input lost: 6 disarms, 1 holds"),
    FailsafeParam("COM_RC_LOSS_T", (0.1, 5.0), 0.5, "seconds without MANUAL_CONTROL before it fires"),
    FailsafeParam("NAV_DLL_ACT", frozenset({1.0, 6.0}), 6.0, "data link lost: 6 disarms, 1 holds"),
    FailsafeParam("COM_DL_LOSS_T", (1.0, 30.0), 5.0, "seconds without our HEARTBEAT before it fires"),
)
FAILSAFE = {"ardupilot": ARDUPILOT_FAILSAFE, "px4": PX4_FAILSAFE}
DISARM = {"ardupilot": 5.0, "px4": 6.0}  # the action value that disarms (FS_ACTION; NAV_RCL_ACT, NAV_DLL_ACT)


class FailsafeMissing(UserError):
    """The vehicle would keep its last command when the bridge goes silent (exit 5)."""


def stop_after(autopilot: str, values: dict[str, float]) -> float:
    """Seconds from the bridge's last message to the autopilot's action (no thrust)."""
    if autopilot == "ardupilot":
        return values["FS_GCS_TIMEOUT"] + values["FS_TIMEOUT"]
    return min(values["COM_RC_LOSS_T"], values["COM_DL_LOSS_T"])


def describe(autopilot: str, values: dict[str, float]) -> str:
    """One line for the user and the log: what the autopilot does when the bridge goes silent."""
    action = "FS_ACTION" if autopilot == "ardupilot" else "NAV_RCL_ACT"
    what = "disarms" if values[action] == DISARM[autopilot] else "holds without thrust"
    settings = ", ".join(f"{name} {values[name]:g}" for name in values)
    return f"if acv hil goes silent the vehicle {what} after {stop_after(autopilot, values):g} s ({settings})"


def refusal(param: FailsafeParam, value: float | None) -> str:
    """Why the vehicle is refused for this parameter's value, in words ('' when it is fine)."""
    if value is None:
        return (f"the vehicle does not answer {param.name} ({param.meaning}): nothing shows that it stops the craft "
                f"if acv hil dies")
    if param.accepts(value):
        return ""
    return (f"{param.name} is {value:g}, not {param.wanted()} ({param.meaning}): if acv hil dies the vehicle keeps "
            f"its last command; set it (or pass --set-failsafe), or fly without with --no-autopilot-failsafe")
