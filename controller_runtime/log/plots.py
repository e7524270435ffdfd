"""The paper's figures 3-7 and two more, drawn from a log alone (so `acv sim --plot` and
`acv replay --plot` draw the very same PNGs), streaming through it: each line is decimated to
at most BUCKETS time buckets, each keeping its minimum and its maximum in the order they came,
so no spike disappears and memory does not grow with the log."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from controller_runtime.errors import UserError
from controller_runtime.log.destinations import write_failed
from controller_runtime.log.messages import TICK_FIELDS
from controller_runtime.log.reader import LogStream, Ticks

BUCKETS = 2000
FIGURES = {
    "fig3_sliding_surfaces.png": "Fig. 3: sliding surfaces",
    "fig4_velocities.png": "Fig. 4: velocities against desired",
    "fig5_positions.png": "Fig. 5: positions against desired",
    "fig6_position_errors.png": "Fig. 6: position errors",
    "fig7_velocity_errors.png": "Fig. 7: velocity errors",
    "xy_path.png": "Path in the plane",
    "commands.png": "Commands sent",
    "heading.png": "Heading against the heading asked for",
}


class MinMaxDecimator:
    """Per time bucket and field: (time, value) of the minimum and of the maximum."""

    def __init__(self, t0: float, span: float, buckets: int = BUCKETS) -> None:
        self.t0, self.width, self.n = t0, max(span, 1e-9) / buckets, buckets
        shape = (buckets, len(TICK_FIELDS))
        self.lo, self.hi = np.full(shape, np.inf), np.full(shape, -np.inf)
        self.t_lo, self.t_hi = np.zeros(shape), np.zeros(shape)
        self.used = np.zeros(buckets, dtype=bool)

    def update(self, rows: np.ndarray) -> None:
        values = rows.view("<f8").reshape(rows.size, len(TICK_FIELDS))
        t = values[:, 0]
        idx = np.clip(((t - self.t0) / self.width).astype(np.int64), 0, self.n - 1)
        starts = np.flatnonzero(np.r_[True, idx[1:] != idx[:-1]])
        for a, b in zip(starts, np.r_[starts[1:], idx.size], strict=True):
            k = idx[a]
            block = values[a:b]
            i_lo, i_hi = block.argmin(axis=0), block.argmax(axis=0)
            cols = np.arange(block.shape[1])
            v_lo, v_hi = block[i_lo, cols], block[i_hi, cols]
            take_lo, take_hi = v_lo < self.lo[k], v_hi > self.hi[k]
            self.lo[k] = np.where(take_lo, v_lo, self.lo[k])
            self.t_lo[k] = np.where(take_lo, t[a + i_lo], self.t_lo[k])
            self.hi[k] = np.where(take_hi, v_hi, self.hi[k])
            self.t_hi[k] = np.where(take_hi, t[a + i_hi], self.t_hi[k])
            self.used[k] = True

    def series(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(t, value) of a field: each used bucket's min and max, in time order."""
        j = TICK_FIELDS.index(name)
        b = np.flatnonzero(self.used)
        t = np.stack([self.t_lo[b, j], self.t_hi[b, j]], axis=1)
        v = np.stack([self.lo[b, j], self.hi[b, j]], axis=1)
        order = np.argsort(t, axis=1, kind="stable")
        return np.take_along_axis(t, order, 1).ravel(), np.take_along_axis(v, order, 1).ravel()


def decimate_log(path: str | Path) -> tuple[MinMaxDecimator, np.ndarray, dict]:
    """One pass over the log: the decimated ticks, the vehicle's and the reference's xy paths
    (x, y, x_d, y_d at the first tick of each bucket, and at the last tick), the scenario."""
    stream = LogStream(path)
    dec: MinMaxDecimator | None = None
    xy: list[np.ndarray] = []
    last_bucket = -1
    rows = None
    for item in stream:
        if not isinstance(item, Ticks) or not item.rows.size:
            continue
        if dec is None:
            span = float(stream.scenario().get("duration", 0.0)) or float(item.rows["t"][-1] - item.rows["t"][0])
            dec = MinMaxDecimator(float(item.rows["t"][0]), span)
        dec.update(item.rows)
        rows = item.rows
        idx = ((rows["t"] - dec.t0) / dec.width).astype(np.int64)
        first = np.flatnonzero(np.r_[idx[0] != last_bucket, idx[1:] != idx[:-1]])
        xy.append(np.stack([rows[f][first] for f in ("x", "y", "x_d", "y_d")], axis=1))
        last_bucket = int(idx[-1])
    if dec is None or rows is None:
        raise UserError(f"{path} holds no ticks to plot")
    xy.append(np.array([[rows[f][-1] for f in ("x", "y", "x_d", "y_d")]]))
    return dec, np.concatenate(xy), stream.scenario()


def plot_log(path: str | Path, out_dir: str | Path) -> list[Path]:
    """Write the PNGs of a log into out_dir; returns their paths. A write that fails is a
    UserError naming it."""
    try:
        return _plot_log(path, out_dir)
    except OSError as exc:
        raise write_failed("--plot", Path(out_dir), exc) from None


def _plot_log(path: str | Path, out_dir: str | Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    dec, xy, scenario = decimate_log(path)
    title = str(scenario.get("name", ""))
    limits = scenario.get("limits", {}) if scenario.get("actuator_mode") == "vehicle" else {}
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []

    def save(fig, name: str) -> None:
        path = out / name
        fig.savefig(path, dpi=110, metadata={"Software": None})
        plt.close(fig)
        written.append(path)

    def figure(name: str, panels: list[tuple[str, list[tuple[str, str, str]]]],
               bounds: tuple[tuple[float, ...], ...] = ()) -> None:
        fig, axes = plt.subplots(len(panels), 1, figsize=(7, 2.6 * len(panels)), sharex=True, squeeze=False)
        for i, (ax, (ylabel, series)) in enumerate(zip(axes[:, 0], panels, strict=True)):
            for field, label, style in series:
                ax.plot(*dec.series(field), style, label=label, linewidth=1.2)
            for j, level in enumerate(bounds[i] if i < len(bounds) else ()):
                ax.axhline(level, color="tab:red", linestyle=":", linewidth=1.0, label="limit" if j == 0 else None)
            ax.set_ylabel(ylabel)
            ax.grid(True, alpha=0.3)
            ax.legend(loc="best", fontsize=8)
        axes[-1, 0].set_xlabel("t [s]")
        fig.suptitle(f"{FIGURES[name]}{' - ' + title if title else ''}")
        fig.tight_layout()
        save(fig, name)

    figure("fig3_sliding_surfaces.png", [("S1 [m/s]", [("s1", "S1", "-")]), ("S2 [m/s]", [("s2", "S2", "-")])])
    figure("fig4_velocities.png", [("u [m/s]", [("u", "u", "-"), ("u_d", "u_d", "--")]),
                                   ("v [m/s]", [("v", "v", "-"), ("v_d", "v_d", "--")])])
    figure("fig5_positions.png", [("x [m]", [("x", "x", "-"), ("x_d", "x_d", "--")]),
                                  ("y [m]", [("y", "y", "-"), ("y_d", "y_d", "--")])])
    figure("fig6_position_errors.png", [("x_e [m]", [("x_e", "x_e", "-")]), ("y_e [m]", [("y_e", "y_e", "-")])])
    figure("fig7_velocity_errors.png", [("e_u [m/s]", [("e_u", "e_u", "-")]), ("e_v [m/s]", [("e_v", "e_v", "-")])])
    t_max, d_max = limits.get("T_max"), limits.get("delta_max")
    figure("commands.png", [("T [N]", [("thrust", "T", "-")]), ("delta [rad]", [("delta", "delta", "-")])],
           ((0.0, t_max), (-d_max, d_max)) if t_max and d_max else ())
    figure("heading.png", [("theta [rad]", [("theta", "theta", "-"), ("heading_d", "heading asked", "--")]),
                           ("e_heading [rad]", [("e_heading", "e_heading", "-")])])

    fig, ax = plt.subplots(figsize=(6, 6))
    px, py, rx, ry = xy.T
    ax.plot(px, py, "-", color="tab:orange", linewidth=2.5, label="vehicle")
    ax.plot(rx, ry, "--", color="black", linewidth=1.0, label="reference")
    ax.plot(px[:1], py[:1], "o", label="start")
    ax.set_xlabel("x (east) [m]")
    ax.set_ylabel("y (north) [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(f"{FIGURES['xy_path.png']}{' - ' + title if title else ''}")
    fig.tight_layout()
    save(fig, "xy_path.png")
    return written
