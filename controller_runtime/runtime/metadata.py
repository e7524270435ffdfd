"""What every log of a run says about it: the `acv.run` metadata (resolved scenario, versions,
FMU identity, clock), where logs go by default, and the reference path drawn in Foxglove."""

from __future__ import annotations

from datetime import datetime
from pathlib import Path
from typing import Any

from controller_runtime import __version__
from controller_runtime.log.messages import TICK_FIELDS
from controller_runtime.scenario import Scenario

REFERENCE_PATH_POINTS = 400
LOG_DIR = Path("logs")


def default_log_path(scenario_name: str, kind: str = "") -> Path:
    """logs/<time>-<scenario>[-kind].mcap; the scenario name holds no path (the schema says so)."""
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S-%f")[:-3]
    suffix = f"-{kind}" if kind else ""
    return LOG_DIR / f"{stamp}-{scenario_name}{suffix}.mcap"


def run_metadata(scenario: Scenario, clock: str, scheduler: str, **extra: Any) -> dict[str, Any]:
    """acv.run: values of any JSON type (the writer stores each as a JSON text, and adds the git
    revision, found in its own process while the run starts)."""
    import fmpy

    from controller_runtime.runtime.plants import plant_identity

    return {"scenario": scenario.resolved(), "scenario_name": scenario.name, "acv_cosim_version": __version__,
            "fmpy_version": fmpy.__version__, **plant_identity(scenario), "clock": clock, "scheduler": scheduler,
            "tick_fields": list(TICK_FIELDS),
            **extra}


def reference_path(scenario: Scenario, duration: float | None = None) -> list[tuple[float, float]]:
    """The reference's path over the run: `duration` when the run is not the scenario's length
    (`acv hil` and `acv sitl --duration`), else the scenario's."""
    span = scenario.duration if duration is None else duration
    ref = scenario.build_reference()
    buf = [0.0] * 6
    points = []
    for i in range(REFERENCE_PATH_POINTS + 1):
        ref.sample(span * i / REFERENCE_PATH_POINTS, buf)
        points.append((buf[0], buf[1]))
    return points
