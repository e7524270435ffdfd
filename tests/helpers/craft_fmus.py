"""Plant FMUs this project did not write: a craft model of eq. (3) under other names, with a
first-order thrust lag and a rudder rate limit, exported by PythonFMU (FMI 2) and PythonFMU3
(FMI 3) from a Python class written here, and small FMUs that fail in each way an FMU can
(an error status, a NaN output, a request to terminate, a crash of its library)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

# The model, written once and placed in both exporters' classes. Coulomb friction as the built-in
# takes it (docs/spec.md §2): each of surge, sway and yaw rate keeps its sign over an RK4 substep,
# the substep is cut where it crosses zero, and at rest it moves only once the other forces exceed
# the friction (Filippov). The thrust lag and the rudder's rate limit are off at 0.
MODEL = '''
import math

PARAMS = dict(mass=0.585, inertia=0.01, lever=0.14, fan_gain=1.0, drag_surge=0.10, drag_sway=0.20, drag_yaw=0.005,
              stiction_surge=0.01, stiction_sway=0.01, stiction_yaw=0.0005, thrust_lag=0.0, rudder_rate=0.0,
              thrust_max=0.0, rudder_max=0.0, substep=1e-4, east0=0.0, north0=0.0, heading0=0.0, surge0=0.0,
              sway0=0.0, yaw_rate0=0.0)
STATES = ("pos_east", "pos_north", "heading", "surge", "sway", "yaw_rate")


def _clamp(z, lo, hi):
    return lo if z < lo else (hi if z > hi else z)


class CraftModel:
    def setup(self):
        for k, v in PARAMS.items():
            setattr(self, k, v)
        self.fan_thrust = self.rudder_angle = self.gust_surge = self.gust_sway = self.gust_yaw = 0.0
        self.start_states()

    def start_states(self):
        self.pos_east, self.pos_north, self.heading = self.east0, self.north0, self.heading0
        self.surge, self.sway, self.yaw_rate = self.surge0, self.sway0, self.yaw_rate0
        self.fan, self.rudder = 0.0, 0.0
        self.modes = [self._sign(z) for z in (self.surge, self.sway, self.yaw_rate)]
        self.fan_at_rest = True

    @staticmethod
    def _sign(z):
        return 1 if z > 0 else (-1 if z < 0 else 0)

    def _forces(self, s, fan):
        u, v, r = s[3], s[4], s[5]
        fy = self.fan_gain * fan * math.sin(self.rudder)
        fx = self.fan_gain * fan * math.cos(self.rudder)
        return (-self.drag_surge * u + fx + self.gust_surge + self.mass * v * r,
                -self.drag_sway * v + fy + self.gust_sway - self.mass * u * r,
                -self.drag_yaw * r - self.lever * fy + self.gust_yaw)

    def _rhs(self, s, cmd):
        fan = s[6] if self.thrust_lag > 0 else cmd
        f = self._forces(s, fan)
        stick = (self.stiction_surge, self.stiction_sway, self.stiction_yaw)
        acc = []
        for i in range(3):
            fric = stick[i] * self.modes[i] if self.modes[i] else _clamp(f[i], -stick[i], stick[i])
            acc.append((f[i] - fric) / (self.mass if i < 2 else self.inertia))
        c, sn = math.cos(s[2]), math.sin(s[2])
        ds = [c * s[3] - sn * s[4], sn * s[3] + c * s[4], s[5], *acc]
        return [*ds, (cmd - s[6]) / self.thrust_lag if self.thrust_lag > 0 else 0.0]

    def _rk4(self, s, h, cmd):
        k1 = self._rhs(s, cmd)
        k2 = self._rhs([a + 0.5 * h * b for a, b in zip(s, k1)], cmd)
        k3 = self._rhs([a + 0.5 * h * b for a, b in zip(s, k2)], cmd)
        k4 = self._rhs([a + h * b for a, b in zip(s, k3)], cmd)
        return [a + h / 6 * (b + 2 * c + 2 * d + e) for a, b, c, d, e in zip(s, k1, k2, k3, k4)]

    def _crossing(self, s, h, cmd):
        """The share of the substep at which the first moving velocity reaches zero, or None."""
        end = self._rk4(s, h, cmd)
        if not any(m and m * end[3 + i] < 0 for i, m in enumerate(self.modes)):
            return end, None
        lo, hi = 0.0, 1.0
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            z = self._rk4(s, mid * h, cmd)
            if any(m and m * z[3 + i] < 0 for i, m in enumerate(self.modes)):
                hi = mid
            else:
                lo = mid
        return self._rk4(s, hi * h, cmd), hi

    def _substep(self, s, h, cmd):
        left = h
        while left > 1e-15:
            end, share = self._crossing(s, left, cmd)
            if share is None:
                s, left = end, 0.0
            else:
                s, left = end, left * (1.0 - share)
                for i in range(3):
                    if self.modes[i] and self.modes[i] * s[3 + i] <= 0:
                        s[3 + i] = 0.0
                        self.modes[i] = 0
            f = self._forces(s, s[6] if self.thrust_lag > 0 else cmd)
            stick = (self.stiction_surge, self.stiction_sway, self.stiction_yaw)
            for i in range(3):
                if self.modes[i] == 0:
                    if s[3 + i] != 0.0:
                        self.modes[i] = self._sign(s[3 + i])
                    elif abs(f[i]) > stick[i]:
                        self.modes[i] = self._sign(f[i])
        return s

    def advance(self, h):
        cmd = self.fan_thrust
        target = self.rudder_angle
        if self.thrust_max > 0:
            cmd = _clamp(cmd, 0.0, self.thrust_max)
        if self.rudder_max > 0:
            target = _clamp(target, -self.rudder_max, self.rudder_max)
        n = max(1, math.ceil(h / self.substep - 1e-9))
        dt = h / n
        s = [self.pos_east, self.pos_north, self.heading, self.surge, self.sway, self.yaw_rate, self.fan]
        for _ in range(n):
            if self.rudder_rate > 0:
                self.rudder += _clamp(target - self.rudder, -self.rudder_rate * dt, self.rudder_rate * dt)
            else:
                self.rudder = target
            s = self._substep(s, dt, cmd)
        (self.pos_east, self.pos_north, self.heading, self.surge, self.sway, self.yaw_rate, self.fan) = s
        if self.thrust_lag <= 0:
            self.fan = cmd
'''

FMI2_CLASS = MODEL + '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class {name}(Fmi2Slave, CraftModel):
    author = "acv-cosim tests"
    description = "eq. (3) under other names, a thrust lag and a rudder rate limit (PythonFMU)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.setup()
        for k in PARAMS:
            self.register_variable(Real(k, causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable))
        for k in ("fan_thrust", "rudder_angle", "gust_surge", "gust_sway", "gust_yaw"):
            self.register_variable(Real(k, causality=Fmi2Causality.input))
        for k in STATES:
            self.register_variable(Real(k, causality=Fmi2Causality.output))

    def exit_initialization_mode(self):
        self.start_states()

    def do_step(self, current_time, step_size):
        self.advance(step_size)
        return True
'''

FMI3_CLASS = MODEL + '''
from pythonfmu3 import Fmi3Causality, Fmi3Slave, Fmi3Variability, Float64
from pythonfmu3.unit import Unit

UNIT_DEFINITIONS = [Unit("N", kg=1, m=1, s=-2), Unit("m", m=1), Unit("rad", rad=1), Unit("m/s", m=1, s=-1),
                    Unit("rad/s", rad=1, s=-1), Unit("deg", rad=1, factor=0.017453292519943295)]

UNITS = {{"fan_thrust": "N", "rudder_angle": "{rudder_unit}", "pos_east": "m", "pos_north": "m", "heading": "rad",
          "surge": "m/s", "sway": "m/s", "yaw_rate": "rad/s"}}


class {name}(Fmi3Slave, CraftModel):
    author = "acv-cosim tests"
    description = "eq. (3) under other names, a thrust lag and a rudder rate limit (PythonFMU3)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.setup()
        self.time = 0.0
        self.register_units(UNIT_DEFINITIONS)
        self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                       variability=Fmi3Variability.continuous))
        for k in PARAMS:
            self.register_variable(Float64(k, causality=Fmi3Causality.parameter,
                                           variability=Fmi3Variability.tunable))
        for k in ("fan_thrust", "rudder_angle", "gust_surge", "gust_sway", "gust_yaw"):
            self.register_variable(Float64(k, causality=Fmi3Causality.input, unit=UNITS.get(k)))
        for k in STATES:
            self.register_variable(Float64(k, causality=Fmi3Causality.output, unit=UNITS.get(k)))

    def exit_initialization_mode(self):
        self.start_states()

    def do_step(self, current_time, step_size):
        self.advance(step_size)
        self.time = current_time + step_size
        {failing}
        return True
'''


def build(script: str, name: str, out: Path, fmi: int) -> Path:
    """The FMU `name`.fmu exported from `script` (a class named `name`) by PythonFMU (2) or PythonFMU3 (3)."""
    out.mkdir(parents=True, exist_ok=True)
    source = out / f"{name}.py"
    source.write_text(script)
    tool = "pythonfmu" if fmi == 2 else "pythonfmu3"
    subprocess.run([sys.executable, "-m", tool, "build", "-f", str(source), "-d", str(out)], check=True,
                   capture_output=True, text=True, cwd=out)
    return out / f"{name}.fmu"


def craft_fmu(out: Path, fmi: int, name: str = "OtherCraft", rudder_unit: str = "rad") -> Path:
    script = (FMI2_CLASS if fmi == 2 else FMI3_CLASS).format(name=name, rudder_unit=rudder_unit, failing="")
    return build(script, name, out, fmi)


# roles as the craft FMUs name them, for [fmu.variables]
VARIABLES = {"thrust": "fan_thrust", "rudder": "rudder_angle", "F_wu": "gust_surge", "F_wv": "gust_sway",
             "M_wr": "gust_yaw", "x": "pos_east", "y": "pos_north", "theta": "heading", "u": "surge", "v": "sway",
             "r": "yaw_rate"}


FAILING = """if current_time + step_size >= 0.05:  # the failure, 0.05 s in
            import ctypes
            from pythonfmu3 import Fmi3Status, Fmi3StepResult
            if "{failure}" == "error":
                self.log("the fan model lost its lookup table", Fmi3Status.error)
                return Fmi3StepResult(status=Fmi3Status.error)
            if "{failure}" == "nan":
                self.pos_east = math.nan
            if "{failure}" == "terminate":
                self.log("the skirt touched down: stop", Fmi3Status.ok)
                return Fmi3StepResult(terminateSimulation=True)
            if "{failure}" == "crash":
                ctypes.string_at(0)  # a segmentation fault inside the FMU's library"""


def failing_fmu(out: Path, failure: str) -> Path:
    """An FMI 3 craft (PythonFMU3) that fails 0.05 s in: error, nan, terminate or crash."""
    name = f"Failing{failure.capitalize()}"
    script = FMI3_CLASS.format(name=name, rudder_unit="rad", failing=FAILING.format(failure=failure))
    return build(script, name, out / failure, 3)
