"""DIR/summary.png: the settling time against the initial error, one series per controller,
with the fixed-time bound each controller guarantees drawn. The paper's controllers: the
velocity errors against the initial velocity error (Theorem 3, eq. 32: 2 T_max whatever the
start; the finite-time baseline's bound grows with it). The underactuated FxTSMC: its yaw-rate
surface S2 against the initial position error (T_S, docs/vehicle_controller.md). For a grid
over two numeric keys, a heat map of that settling time instead."""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import Any

import numpy as np

from controller_runtime.control.bounds import finite_time_bound, underactuated_bounds, velocity_bound
from controller_runtime.sweep.designs import Choice
from controller_runtime.sweep.spec import SweepSpec

VELOCITY = ("initial_velocity_error_mps", "settling_velocity_s", "initial velocity error |e(0)| [m/s]",
            "velocity errors settled (< 1e-3) [s]")
YAW_RATE_SURFACE = ("initial_position_error_m", "settling_s2_s", "initial position error [m]",
                    "yaw-rate surface S2 settled (< 1e-3) [s]")


def axes(controller: Any) -> tuple[str, str, str, str]:
    """(initial error column, settling column, their labels) of a controller's figure and table."""
    return YAW_RATE_SURFACE if type(controller).__struct_config__.tag == "underactuated_fxtsmc" else VELOCITY


def controller_bound(controller: Any) -> tuple[str, float | None, Any]:
    """(name, fixed bound or None, bound as a function of the initial error or None)."""
    tag = type(controller).__struct_config__.tag
    if tag == "fxtsmc":
        return tag, velocity_bound(controller), None
    if tag == "underactuated_fxtsmc":
        return tag, underactuated_bounds(controller)[0], None
    if tag == "finite_time_tsmc":
        p = controller
        return tag, None, lambda e0: 2.0 * finite_time_bound(p.beta, p.p, p.q, e0)
    return tag, None, None


def _numeric(values: list) -> bool:
    return all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)


def plot_summary(spec: SweepSpec, rows: dict[int, dict[str, Any]], out_dir: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(out_dir) / "summary.png"
    grid_keys = [k for k, v in spec.vary.items() if isinstance(v, Choice) and _numeric(list(v.values))]
    fig, ax = plt.subplots(figsize=(7.5, 5))
    if spec.mode == "grid" and len(spec.vary) == 2 and len(grid_keys) == 2:
        _heat_map(fig, ax, spec, rows, grid_keys)
    else:
        _scatter(ax, spec, rows)
    fig.tight_layout()
    fig.savefig(path, dpi=110, metadata={"Software": None})
    plt.close(fig)
    return path


def _heat_map(fig, ax, spec: SweepSpec, rows: dict[int, dict[str, Any]], keys: list[str]) -> None:
    a, b = (list(spec.vary[k].values) for k in keys)
    grid = np.full((len(b), len(a)), np.nan)
    for run, row in rows.items():
        values = spec.rows[run]
        column = axes(spec.controller_for(run))[1]
        grid[b.index(values[keys[1]]), a.index(values[keys[0]])] = row[column]
    image = ax.imshow(np.where(np.isfinite(grid), grid, np.nan), origin="lower", aspect="auto", cmap="viridis",
                      extent=(min(a), max(a), min(b), max(b)))
    label = axes(spec.controller_for(0))[3]
    fig.colorbar(image, ax=ax, label=f"{label} (blank: not settled)")
    ax.set_xlabel(keys[0])
    ax.set_ylabel(keys[1])
    ax.set_title(f"{len(rows)} runs")


def _scatter(ax, spec: SweepSpec, rows: dict[int, dict[str, Any]]) -> None:
    groups: dict[str, list[tuple[float, float]]] = {}
    bounds: dict[str, tuple[float | None, Any]] = {}
    labels = VELOCITY[2:]
    for run, row in sorted(rows.items()):
        if row["status"] != "completed":
            continue  # a diverged or failed run has no settling time: it is counted in the title
        controller = spec.controller_for(run)
        name, fixed, curve = controller_bound(controller)
        x_key, y_key, *labels = axes(controller)
        groups.setdefault(name, []).append((row[x_key], row[y_key]))
        bounds[name] = (fixed, curve)
    top = max((y for pts in groups.values() for _, y in pts if math.isfinite(y)), default=1.0)
    for i, (name, pts) in enumerate(sorted(groups.items())):
        color = f"C{i}"
        x = np.array([p[0] for p in pts])
        y = np.array([p[1] for p in pts])
        ok = np.isfinite(y) & np.isfinite(x)
        ax.scatter(x[ok], y[ok], s=10, color=color, alpha=0.7, label=f"{name} ({ok.sum()} of {len(pts)} settled)")
        if (~ok).any():
            ax.scatter(x[~ok & np.isfinite(x)], np.full((~ok & np.isfinite(x)).sum(), 1.1 * top), marker="x",
                       color=color)
        fixed, curve = bounds[name]
        if fixed is not None:
            ax.axhline(fixed, color=color, linestyle="--", linewidth=1.2, label=f"{name} bound {fixed:.3g} s")
        if curve is not None and ok.any():
            xs = np.geomspace(max(x[ok].min(), 1e-3), x[ok].max(), 100)
            ax.plot(xs, [curve(v) for v in xs], color=color, linestyle=":", label=f"{name} bound (grows with e0)")
    ax.set_xscale("log")
    ax.set_xlabel(labels[0])
    ax.set_ylabel(labels[1])
    failed = sum(r["status"] != "completed" for r in rows.values())
    note = f" ({failed} not completed)" if failed else ""
    ax.set_title(f"{len(rows)} runs{note}: settling against the initial error")
    ax.grid(True, alpha=0.3, which="both")
    ax.legend(fontsize=8, loc="best")


def settling_table(spec: SweepSpec, rows: dict[int, dict[str, Any]],
                   edges: tuple[float, ...] = (1e-4, 1e-3, 1e-2, 1e-1, 1.0, 10.0, 100.0)) -> list[str]:
    """Median / max settling time (axes()) per decade of the initial error, one column per
    controller, and each controller's bound: the table `acv sweep` prints."""
    by: dict[str, list[tuple[float, float]]] = {}
    bound: dict[str, str] = {}
    what: dict[str, str] = {}
    for run, row in sorted(rows.items()):
        if row["status"] != "completed":
            continue
        controller = spec.controller_for(run)
        name, fixed, curve = controller_bound(controller)
        x_key, y_key, _, _ = axes(controller)
        by.setdefault(name, []).append((row[x_key], row[y_key]))
        what[name] = "S2 by position error [m]" if y_key == "settling_s2_s" else "velocity by |e(0)| [m/s]"
        bound[name] = f"{fixed:.3g} s" if fixed is not None else ("grows with |e(0)|" if curve else "none")
    names = sorted(by)
    if not names:
        return ["  no run completed"]
    lines = [f"  {'initial error':<20}" + "".join(f"{n + ': runs, median / max [s]':>40}" for n in names),
             f"  {'':<20}" + "".join(f"{what[n]:>40}" for n in names)]
    for lo, hi in itertools.pairwise(edges):
        cells = []
        for name in names:
            sel = np.sort([s for e, s in by[name] if lo <= e < hi])
            cells.append(f"{sel.size:>6}  {sel[sel.size // 2]:>9.3f} / {sel[-1]:<9.3f}" if sel.size else "-")
        if any(c != "-" for c in cells):
            lines.append(f"  [{lo:7.0e}, {hi:7.0e})  " + "".join(f"{c:>40}" for c in cells))
    lines.append(f"  {'bound':<20}" + "".join(f"{bound[n]:>40}" for n in names))
    return lines
