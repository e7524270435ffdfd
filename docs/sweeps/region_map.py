"""The region-of-attraction map of a `region_of_attraction*.toml` sweep: for each controller and
initial position error, every start (u, v, one marker per heading) coloured by what the run did:
settled within its bound, settled late, not settled by the end, or diverged (and which state
or command left its bound, read from the row's message). Prints the counts as a table. What
settles: the velocity errors and surfaces (FxTSMC, Theorem 3's bound; the finite-time baseline,
its bound for the run's initial error) or the yaw-rate surface S2 (underactuated FxTSMC, T_S).

    python docs/sweeps/region_map.py logs/region_of_attraction docs/figures/region_of_attraction.png
"""

from __future__ import annotations

import functools
import math
import re
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from controller_runtime.control.bounds import finite_time_bound, theorem3_bound, underactuated_bounds
from controller_runtime.scenario import load_scenario

CLASSES = {  # class -> colour
    "within its bound": "tab:green",
    "settled late": "gold",
    "not settled by the end": "tab:orange",
    "diverged: r": "tab:red",
    "diverged: thrust": "tab:purple",
    "diverged: other": "black",
}
HEADING_SHIFT = {0.0: (-1, 1), 1.5708: (1, 1), 3.14159: (1, -1), -1.5708: (-1, -1)}  # x a twentieth of the span


def settling(row: dict) -> float:
    if row["controller.type"] == "underactuated_fxtsmc":
        return row["settling_s2_s"]
    return max(row["settling_velocity_s"], row["settling_surfaces_s"])


def offset_of(row: dict) -> float:
    return round(row["initial_position_error_m"], 2)


def classify(row: dict, bound: float) -> str:
    if row["status"] == "diverged":
        found = re.search(r"(?:plant state|command) (\w+)", row["message"] or "")
        name = found.group(1) if found else "other"
        return f"diverged: {name}" if f"diverged: {name}" in CLASSES else "diverged: other"
    if row["status"] != "completed":
        return "diverged: other"
    settle = settling(row)
    if not math.isfinite(settle):
        return "not settled by the end"
    return "within its bound" if settle <= bound else "settled late"


@functools.cache
def _params(controller: str):
    """A controller's built-in parameters (read once, not once per row)."""
    scenario = "vehicle" if controller == "underactuated_fxtsmc" else "paper"
    return load_scenario(scenario, overrides={"controller.type": controller}).config.controller


def bound_of(controller: str, e0: float) -> float:
    p = _params(controller)
    if controller == "underactuated_fxtsmc":
        return underactuated_bounds(p)[0]
    return theorem3_bound(p) if controller == "fxtsmc" else 2.0 * finite_time_bound(p.beta, p.p, p.q, e0)


def main(results: Path, figure: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = pq.read_table(results / "results.parquet").to_pylist()
    offsets = sorted({offset_of(r) for r in t})
    span = max(r["initial.u"] for r in t) - min(r["initial.u"] for r in t)
    reach = 0.575 * span
    controllers = sorted({r["controller.type"] for r in t})
    counts: Counter = Counter()
    fig, axes = plt.subplots(len(controllers), len(offsets), figsize=(3.2 * len(offsets), 3.3 * len(controllers)),
                             squeeze=False, sharex=True, sharey=True)
    for r in t:
        offset = offset_of(r)
        kind = classify(r, bound_of(r["controller.type"], r["initial_velocity_error_mps"]))
        counts[(r["controller.type"], offset, kind)] += 1
        ax = axes[controllers.index(r["controller.type"])][offsets.index(offset)]
        dx, dy = HEADING_SHIFT.get(r["initial.theta"], (0.0, 0.0))
        ax.scatter(r["initial.u"] + dx * span / 40, r["initial.v"] + dy * span / 40, s=9, color=CLASSES[kind],
                   marker="s")
    for i, name in enumerate(controllers):
        for j, offset in enumerate(offsets):
            ax = axes[i][j]
            ax.set_title(f"{name}, position error {offset:g} m", fontsize=9)
            ax.set_xlim(-reach, reach)
            ax.set_ylim(-reach, reach)
            if i == len(controllers) - 1:
                ax.set_xlabel("u(0) [m/s]")
            if j == 0:
                ax.set_ylabel("v(0) [m/s]")
    handles = [plt.Line2D([], [], marker="s", linestyle="", color=c, label=k) for k, c in CLASSES.items()]
    fig.legend(handles=handles, loc="lower center", ncol=len(CLASSES), fontsize=8)
    fig.suptitle(f"{len(t)} runs: four markers per (u, v), one per heading (0, 90, 180, -90 deg)", fontsize=10)
    fig.tight_layout(rect=(0, 0.05, 1, 0.96))
    figure.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(figure, dpi=100, metadata={"Software": None})
    kinds = [k for k in CLASSES if any(key[2] == k for key in counts)]
    print(f"{'controller':<22}{'pos. error [m]':>15}" + "".join(f"{k:>24}" for k in kinds))
    for name in controllers:
        for offset in offsets:
            cells = [counts[(name, offset, k)] for k in kinds]
            print(f"{name:<22}{offset:>15g}" + "".join(f"{c:>24}" for c in cells))
    for name in controllers:
        if name == "finite_time_tsmc":
            continue
        settled = np.array([settling(r) for r in t if r["controller.type"] == name and r["status"] == "completed"])
        finite = settled[np.isfinite(settled)]
        print(f"{name}: worst settling among runs that settled {finite.max():.3f} s; its bound "
              f"{bound_of(name, 0.0):.3g} s")


if __name__ == "__main__":
    main(Path(sys.argv[1]), Path(sys.argv[2]))
