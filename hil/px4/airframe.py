"""Our PX4 airframe (22100_acv_hovercraft beside this file: the rover modules, MANUAL mapped to
the rudder and the fan, the failsafe for a silent ground station) and the model name PX4 boots it as."""

from __future__ import annotations

from pathlib import Path

AIRFRAME = Path(__file__).resolve().parent / "22100_acv_hovercraft"
MODEL = "acv_hovercraft"
