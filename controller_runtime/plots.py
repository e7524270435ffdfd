"""The paper's figures 3-7 and two more, drawn from the logged ticks alone, so that `acv sim
--plot` and `acv replay --plot` draw the very same data."""

from __future__ import annotations

from pathlib import Path

import numpy as np

FIGURES = {
    "fig3_sliding_surfaces.png": "Fig. 3: sliding surfaces",
    "fig4_velocities.png": "Fig. 4: velocities against desired",
    "fig5_positions.png": "Fig. 5: positions against desired",
    "fig6_position_errors.png": "Fig. 6: position errors",
    "fig7_velocity_errors.png": "Fig. 7: velocity errors",
    "xy_path.png": "Path in the plane",
    "commands.png": "Commands sent",
}


def plot_run(ticks: np.ndarray, out_dir: str | Path, title: str = "") -> list[Path]:
    """Write the PNGs into out_dir; returns their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t = ticks["t"]
    written = []

    def figure(name: str, panels: list[tuple[str, list[tuple[str, str, str]]]]) -> None:
        fig, axes = plt.subplots(len(panels), 1, figsize=(7, 2.6 * len(panels)), sharex=True, squeeze=False)
        for ax, (ylabel, series) in zip(axes[:, 0], panels, strict=True):
            for field, label, style in series:
                ax.plot(t, ticks[field], style, label=label, linewidth=1.2)
            ax.set_ylabel(ylabel)
            ax.grid(True, alpha=0.3)
            ax.legend(loc="best", fontsize=8)
        axes[-1, 0].set_xlabel("t [s]")
        fig.suptitle(f"{FIGURES[name]}{' - ' + title if title else ''}")
        fig.tight_layout()
        path = out / name
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)

    figure("fig3_sliding_surfaces.png", [("S1 [m/s]", [("s1", "S1", "-")]), ("S2 [m/s]", [("s2", "S2", "-")])])
    figure("fig4_velocities.png", [("u [m/s]", [("u", "u", "-"), ("u_d", "u_d", "--")]),
                                   ("v [m/s]", [("v", "v", "-"), ("v_d", "v_d", "--")])])
    figure("fig5_positions.png", [("x [m]", [("x", "x", "-"), ("x_d", "x_d", "--")]),
                                  ("y [m]", [("y", "y", "-"), ("y_d", "y_d", "--")])])
    figure("fig6_position_errors.png", [("x_e [m]", [("x_e", "x_e", "-")]), ("y_e [m]", [("y_e", "y_e", "-")])])
    figure("fig7_velocity_errors.png", [("e_u [m/s]", [("e_u", "e_u", "-")]), ("e_v [m/s]", [("e_v", "e_v", "-")])])
    figure("commands.png", [("T [N]", [("thrust", "T", "-")]), ("delta [rad]", [("delta", "delta", "-")])])

    fig, ax = plt.subplots(figsize=(6, 6))
    ax.plot(ticks["x"], ticks["y"], "-", color="tab:orange", linewidth=2.5, label="vehicle")
    ax.plot(ticks["x_d"], ticks["y_d"], "--", color="black", linewidth=1.0, label="reference")
    ax.plot(ticks["x"][:1], ticks["y"][:1], "o", label="start")
    ax.set_xlabel("x (east) [m]")
    ax.set_ylabel("y (north) [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(f"{FIGURES['xy_path.png']}{' - ' + title if title else ''}")
    fig.tight_layout()
    path = out / "xy_path.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    written.append(path)
    return written
