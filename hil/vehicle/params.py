"""The parameters `acv vehicle` answers the MAVLink parameter protocol with: the ones it
actually uses, under the autopilot's own names (PARAM_REQUEST_LIST / _READ / PARAM_SET).
A settable parameter changes the vehicle; the others (the plant's SIM_* numbers, fixed when the
FMU was instantiated, and the calibration) are reported and a write to them is refused with a
STATUSTEXT, as ArduPilot refuses read-only parameters. A value a settable parameter cannot take
(NaN, infinities, outside its documented range, a fraction for an integer) is refused the same
way: the PARAM_VALUE answer carries the value kept."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass


@dataclass
class Param:
    value: float
    on_set: Callable[[float], None] | None = None  # None: read-only
    low: float = -math.inf  # the documented range of a settable parameter
    high: float = math.inf
    integer: bool = False

    def refusal(self, value: float) -> str:
        """Why `value` cannot be set ('' when it can)."""
        if self.on_set is None:
            return "read-only"
        if not math.isfinite(value) or not self.low <= value <= self.high:
            return f"{value:g} outside {self.low:g}..{self.high:g}"
        if self.integer and not float(value).is_integer():
            return f"{value:g} is not an integer"
        return ""


class ParameterTable:
    def __init__(self) -> None:
        self.params: dict[str, Param] = {}

    def add(self, name: str, value: float, on_set: Callable[[float], None] | None = None,
            limits: tuple[float, float] = (-math.inf, math.inf), integer: bool = False) -> None:
        if len(name) > 16:
            raise ValueError(f"parameter name {name!r} is longer than MAVLink's 16 characters")
        self.params[name] = Param(float(value), on_set, *limits, integer)

    @property
    def names(self) -> list[str]:
        return list(self.params)

    def index_of(self, name: str) -> int:
        return self.names.index(name)

    def send(self, mav, name: str) -> None:
        mav.param_value_send(name.encode(), self.params[name].value, 9, len(self.params), self.index_of(name))

    def handle(self, mav, msg, text: Callable[[int, str], None]) -> None:
        """PARAM_REQUEST_LIST, PARAM_REQUEST_READ or PARAM_SET (already checked to be for us)."""
        kind = msg.get_type()
        if kind == "PARAM_REQUEST_LIST":
            for name in self.names:
                self.send(mav, name)
        elif kind == "PARAM_REQUEST_READ":
            name = msg.param_id if msg.param_index < 0 else (self.names[msg.param_index]
                                                                if msg.param_index < len(self.params) else None)
            if name in self.params:
                self.send(mav, name)
        elif kind == "PARAM_SET" and msg.param_id in self.params:
            param = self.params[msg.param_id]
            value = float(msg.param_value)
            why = param.refusal(value)
            if why:
                text(4, f"Param write denied ({msg.param_id}: {why})"[:50])
            else:
                param.on_set(value)
                param.value = value
            self.send(mav, msg.param_id)
