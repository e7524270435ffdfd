"""`acv identify`: the fit on the first FIT_SHARE of the flight, its validation on the rest (the fitted
plant driven open loop by the held-out commands from the measured state, WINDOW_S windows: RMS
position and heading error against the measured trajectory), the printed report, the figure,
and the fitted scenario: the run's scenario with [vehicle] replaced and [model_mismatch] reset."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import msgspec
import numpy as np

from controller_runtime.identify.fit import (
    MEASUREMENT,
    MEASUREMENT_START,
    PARAMETERS,
    WINDOW_S,
    Fit,
    Window,
    fit,
    initial_state,
    window_error,
    windows,
)
from controller_runtime.identify.flight_data import Flight, Segment, read_flight
from controller_runtime.scenario import Scenario, parse_scenario

FIT_SHARE = 0.7  # of each segment's time: fitted on; the rest validates


@dataclass
class Validation:
    rms_position: list[float]  # m, a held-out window each
    rms_heading: list[float]  # rad
    predicted: list[np.ndarray]
    measured: list[Window]


def _split(flight: Flight) -> tuple[Flight, Flight]:
    fit_part, held_out = [], []
    for s in flight.segments:
        cut = s.t[0] + FIT_SHARE * s.seconds
        first, rest = s.t <= cut, s.t > cut
        fit_part.append(Segment(s.t[first], s.state[first], s.commands[first], s.source))
        if rest.sum() >= 10:
            held_out.append(Segment(s.t[rest], s.state[rest], s.commands[rest], s.source))
    return (Flight(flight.scenario, fit_part, flight.command_delay, flight.rate, flight.ages),
            Flight(flight.scenario, held_out, flight.command_delay, flight.rate, flight.ages))


def nominal_scenario(scenario: Scenario) -> Scenario:
    """The run's scenario with its plant made the nominal model (no [model_mismatch])."""
    table = dict(scenario.table)
    table.pop("model_mismatch", None)
    return parse_scenario(table)


def validate(flight: Flight, values: dict[str, float], fmu_path, base: dict,
             measurement=MEASUREMENT_START) -> Validation:
    """The fitted plant open loop over each held-out window, from the state measured when it opens,
    seen through the fitted measurement (its velocity map and heading offset)."""
    v = Validation([], [], [], [])
    for win in windows(flight, WINDOW_S):
        x0 = initial_state(win, flight.ages, measurement)
        sim, d = window_error(fmu_path, base, values, win, x0, flight.ages, measurement)
        v.rms_position.append(float(np.sqrt(np.mean(d[:, 0] ** 2 + d[:, 1] ** 2))))
        v.rms_heading.append(float(np.sqrt(np.mean(d[:, 2] ** 2))))
        v.predicted.append(sim)
        v.measured.append(win)
    return v


def identify(paths: list[Path], names: list[str] | None, t_from=None, t_to=None) -> tuple[Flight, Fit, Validation]:
    from controller_runtime.runtime.plants import plant_fmu_path

    flight = read_flight(paths, t_from, t_to)
    nominal_sc = nominal_scenario(flight.scenario)
    nominal = msgspec.structs.asdict(nominal_sc.vehicle)
    base = nominal_sc.plant_parameters()
    fmu = plant_fmu_path(nominal_sc)
    fit_part, held_out = _split(flight)
    result = fit(fit_part, names, fmu, base, nominal)
    meas = tuple(result.measurement[m][0] for m in MEASUREMENT)
    return flight, result, validate(held_out, result.values, fmu, base, meas)


def report_lines(flight: Flight, result: Fit, validation: Validation) -> list[str]:
    nominal = msgspec.structs.asdict(flight.scenario.vehicle)
    lines = [f"fitted on {FIT_SHARE:.0%} of {flight.seconds:.1f} s of flight ({len(flight.segments)} segments), "
             f"command delay {flight.command_delay * 1e3:.0f} ms, state ages "
             f"{', '.join(f'{a * 1e3:.0f}' for a in flight.ages)} ms (the run's scenario); output error through "
             f"the plant FMU in {WINDOW_S:g} s windows (normalized RMS residual {result.rms:.3g})",
             f"{'parameter':<10}{'fitted':>12}{'95 % +-':>12}{'scenario':>12}"]
    for name in PARAMETERS:
        value = result.values[name]
        if name in result.fitted:
            lines.append(f"{name:<10}{value:>12.5g}{result.interval[name]:>12.3g}{nominal[name]:>12.5g}")
        else:
            why = "not determined: held" if name in result.held_undetermined else "held"
            lines.append(f"{name:<10}{value:>12.5g}{'':>12}{nominal[name]:>12.5g}   {why}")
    strong = [(result.fitted[i], result.fitted[j], result.correlation[i, j]) for i in range(len(result.fitted))
              for j in range(i + 1, len(result.fitted)) if abs(result.correlation[i, j]) > 0.8]
    m = {k: v for k, (v, _) in result.measurement.items()}
    off, off_half = result.measurement["heading_offset"]
    lines.append(f"the measurement's own errors (the estimator's): u_m = {m['u_gain']:.4f} u {m['u_from_v']:+.4f} v "
                 f"{m['u_bias']:+.4f} m/s, v_m = {m['v_from_u']:.4f} u {m['v_gain']:+.4f} v {m['v_bias']:+.4f} m/s, "
                 f"heading offset {math.degrees(off):+.2f} +- {math.degrees(off_half):.2g} deg")
    lines.append("correlations beyond 0.8: " + (", ".join(f"{a}-{b} {c:+.2f}" for a, b, c in strong) or "none"))
    if validation.rms_position:
        lines.append(f"validation on the held-out {1 - FIT_SHARE:.0%}, open loop from the measured state in "
                     f"{len(validation.rms_position)} windows of {WINDOW_S:g} s: RMS position "
                     f"{np.mean(validation.rms_position):.3g} m (worst {max(validation.rms_position):.3g} m), "
                     f"heading {math.degrees(np.mean(validation.rms_heading)):.2f} deg (worst "
                     f"{math.degrees(max(validation.rms_heading)):.2f} deg)")
    return lines


def write_scenario(out: Path, flight: Flight, result: Fit, sources: list[Path]) -> None:
    """The fitted scenario: `extends` the run's built-in scenario where it was one, else the run's
    whole resolved scenario written out; [vehicle] the fitted plant, [model_mismatch] none."""
    from controller_runtime.scenario.loader import BUILTIN_DIR

    name = flight.scenario.name
    head = [f"# acv identify of {', '.join(p.name for p in sources)}: [vehicle] is the plant as fitted"]
    if (BUILTIN_DIR / f"{name}.toml").is_file():
        body = [f'extends = "{name}"', f'name = "{name}_identified"', "", "[model_mismatch]", "mass = 1.0",
                "friction = 1.0", "lever = 1.0"]
    else:
        table = dict(flight.scenario.table)
        table.pop("vehicle", None)
        table.pop("model_mismatch", None)
        table["name"] = f"{name}_identified"[:64]
        body = _toml(table)
    vehicle = ["", "[vehicle]", *(f"{k} = {v!r}" for k, v in result.values.items())]
    out.write_text("\n".join([*head, *body, *vehicle]) + "\n")


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    return repr(v)


def _toml(table: dict, prefix: str = "") -> list[str]:
    plain = [f"{k} = {_value(v)}" for k, v in table.items() if not isinstance(v, dict) and v is not None]
    lines = ([f"[{prefix}]"] if prefix and plain else []) + plain
    for k, v in table.items():
        if isinstance(v, dict) and v:
            lines += ["", *_toml(v, f"{prefix}.{k}" if prefix else k)]
    return lines


def plot(folder: Path, validation: Validation) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder.mkdir(parents=True, exist_ok=True)
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.5))
    for k, (sim, win) in enumerate(zip(validation.predicted, validation.measured, strict=True)):
        ax.plot(win.state[:, 0], win.state[:, 1], "k-", lw=1.2, label="measured" if k == 0 else None)
        ax.plot(sim[:, 0], sim[:, 1], "C1--", lw=1.0, label="fitted plant, open loop" if k == 0 else None)
        bx.plot(win.t, np.degrees(win.state[:, 2]), "k-", lw=1.2)
        bx.plot(win.t, np.degrees(sim[:, 2]), "C1--", lw=1.0)
    ax.set(xlabel="x [m]", ylabel="y [m]", title="held-out windows: path", aspect="equal")
    ax.legend()
    bx.set(xlabel="t [s]", ylabel="heading [deg]", title="held-out windows: heading")
    fig.tight_layout()
    path = folder / "identify.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
