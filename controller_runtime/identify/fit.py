"""The parameters of eq. (3) from a flight: equation error first (eq. (3)'s body-frame rows are
linear in the parameters, the accelerations from Savitzky-Golay derivatives of the measured
velocities), then output error through the plant FMU itself (scipy.optimize.least_squares on the
simulated state against the measured one, in WINDOW_S windows each started from the measured
state: multiple shooting, so an error early in a window does not run away over the flight).

What a flight can determine: eq. (3) holds m, d_u, d_us, d_v, d_vs only over b_f (the thrust's
scale, the calibration's), and J, d_r, d_rs only over a * b_f. So b_f and one of J and a are held
(by default a, a length one measures); a fit of both J and a is refused. A parameter whose 95 %
interval is wider than IDENTIFIABLE of its value is not determined by these data: asked for by
name it is refused, named; in the default set it is held at the scenario's value and said so.

The measured velocity's scale is fitted beside them, a nuisance (VELOCITY_SCALE): an autopilot's
estimator need not keep its velocity and its positions consistent (ArduPilot's EKF3 in SITL reads
the speed 9 % low, docs/vehicle_controller.md, the velocity trim); positions and heading then
decide. From an acv sim log it comes out 1."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from controller_runtime.errors import UserError
from controller_runtime.identify.flight_data import Flight, Segment

PARAMETERS = ("m", "J", "a", "b_f", "d_u", "d_v", "d_r", "d_us", "d_vs", "d_rs")
DEFAULT_FIT = ("m", "J", "d_u", "d_v", "d_r", "d_us", "d_vs", "d_rs")
WINDOW_S = 5.0
IDENTIFIABLE = 0.2  # a 95 % half-width beyond 20 % of the value: not determined
NOISE_FLOOR = 1e-3  # of each state's spread: the least residual the intervals assume
Z95 = 1.959964


@dataclass
class Fit:
    values: dict[str, float]  # every parameter of eq. (3): fitted or held
    fitted: list[str]
    interval: dict[str, float]  # 95 % half-width of each fitted one
    correlation: np.ndarray
    held_undetermined: list[str] = field(default_factory=list)
    rms: float = 0.0  # of the normalized residuals
    equation_error: dict[str, float] = field(default_factory=dict)
    velocity_scale: tuple[float, float] = (1.0, 0.0)  # fitted, its 95 % half-width


def check_fit_names(names: list[str]) -> None:
    unknown = [n for n in names if n not in PARAMETERS]
    if unknown:
        raise UserError(f"--fit {','.join(unknown)}: not a parameter of eq. (3) (those are {', '.join(PARAMETERS)})")
    if "b_f" in names:
        raise UserError("--fit b_f: eq. (3) holds the thrust's scale b_f only together with m and every friction "
                        "term: it is the calibration's (hold it, fit the others)")
    if "J" in names and "a" in names:
        raise UserError("--fit J,a: eq. (3) holds J only over a (the yaw acceleration is a b_f T sin(delta) / J): "
                        "fit one of them, hold the other")


def _limits(flight: Flight, commands: np.ndarray) -> np.ndarray:
    lim = flight.scenario.limits
    if not lim.enabled:
        return commands
    return np.column_stack([np.clip(commands[:, 0], 0.0, lim.T_max), np.clip(commands[:, 1], -lim.delta_max,
                                                                              lim.delta_max)])


def equation_error(flight: Flight, nominal: dict[str, float]) -> dict[str, float]:
    """m, d_u, d_us, d_v, d_vs and J, d_r, d_rs by linear least squares on eq. (3)'s body rows
    (b_f and a held at `nominal`); the start of the output-error fit."""
    from scipy.signal import savgol_filter

    rows_uv, rhs_uv, rows_r, rhs_r = [], [], [], []
    for seg in flight.segments:
        dt = float(np.median(np.diff(seg.t)))
        window = max(5, round(0.2 / dt) | 1)
        if seg.t.size <= window:
            continue
        u, v, r = (np.interp(seg.t + flight.ages[k], seg.t, seg.state[:, k]) for k in (3, 4, 5))  # ages undone
        du, dv, dr = (savgol_filter(z, window, 3, deriv=1, delta=dt) for z in (u, v, r))
        thrust, delta = _limits(flight, _delayed(seg, flight.command_delay)).T
        fx, fy = nominal["b_f"] * thrust * np.cos(delta), nominal["b_f"] * thrust * np.sin(delta)
        zero = np.zeros_like(u)
        rows_uv += [np.column_stack([du - v * r, u, zero, np.sign(u), zero]),
                    np.column_stack([dv + u * r, zero, v, zero, np.sign(v)])]
        rhs_uv += [fx, fy]
        rows_r.append(np.column_stack([dr, r, np.sign(r)]))
        rhs_r.append(-nominal["a"] * fy)
    (m, d_u, d_v, d_us, d_vs), *_ = np.linalg.lstsq(np.vstack(rows_uv), np.concatenate(rhs_uv), rcond=None)
    (j, d_r, d_rs), *_ = np.linalg.lstsq(np.vstack(rows_r), np.concatenate(rhs_r), rcond=None)
    found = {"m": m, "d_u": d_u, "d_v": d_v, "d_us": d_us, "d_vs": d_vs, "J": j, "d_r": d_r, "d_rs": d_rs}
    return {k: float(v) for k, v in found.items()}


def _delayed(seg: Segment, delay: float) -> np.ndarray:
    """The commands the plant had at each tick: those sent `delay` seconds before (held)."""
    if delay <= 0:
        return seg.commands
    idx = np.searchsorted(seg.t, seg.t - delay, side="right") - 1
    out = seg.commands[np.clip(idx, 0, None)].copy()
    out[idx < 0] = seg.commands[0]
    return out


def windows(flight: Flight, window_s: float = WINDOW_S) -> list[Segment]:
    """The flight cut into windows of window_s seconds (the last of a segment may be shorter)."""
    out = []
    for seg in flight.segments:
        n = max(1, math.ceil(seg.seconds / window_s))
        for k in range(n):
            keep = (seg.t >= seg.t[0] + k * window_s) & (seg.t <= seg.t[0] + (k + 1) * window_s)
            if keep.sum() >= 10:
                out.append(Segment(seg.t[keep], seg.state[keep], _delayed(seg, flight.command_delay)[keep],
                                   seg.source))
    return out


def simulate(fmu_path, base: dict, values: dict[str, float], win: Segment, limits) -> np.ndarray:
    """The plant FMU with `values` from the window's first measured state, the window's commands
    held over each tick: the state at every tick (n x 6)."""
    from controller_runtime.control.vehicle_model import STATE_NAMES
    from controller_runtime.runtime.plant_fmu import PlantFMU

    params = {**base, **values, **{f"{n}0": float(x) for n, x in zip(STATE_NAMES, win.state[0], strict=True)}}
    out = np.empty_like(win.state)
    with PlantFMU(fmu_path, params, start_time=float(win.t[0]), instance_name="identify") as plant:
        out[0] = list(plant.read_outputs())[:6]
        for k in range(1, win.t.size):
            plant.set_inputs(float(win.commands[k - 1, 0]), float(win.commands[k - 1, 1]))
            plant.advance_to(float(win.t[k]))
            out[k] = list(plant.read_outputs())[:6]
    return out


def aged(t: np.ndarray, sim: np.ndarray, ages) -> np.ndarray:
    """The simulated state as a link measures it: each part `ages` seconds old at each tick."""
    if not any(ages):
        return sim
    return np.column_stack([np.interp(t - age, t, sim[:, i]) for i, age in enumerate(ages)])


def _residuals(fmu_path, base, held, names, scales, wins, limits, ages=(0.0,) * 6):
    def f(p: np.ndarray) -> np.ndarray:
        values, scale = {**held, **dict(zip(names, p[:-1], strict=True))}, p[-1]
        parts = []
        for win in wins:
            sim = aged(win.t, simulate(fmu_path, base, values, win, limits), ages)
            sim[:, 3:5] *= scale  # the measured velocity's scale (VELOCITY_SCALE)
            err = sim - win.state
            err[:, 2] = np.angle(np.exp(1j * err[:, 2]))  # heading error wrapped to (-pi, pi]
            parts.append((err[1:] / scales).ravel())
        return np.concatenate(parts)
    return f


def _covariance(jac: np.ndarray, residual: np.ndarray, n: int) -> np.ndarray:
    """s^2 (J^T J)^-1 through the SVD: a direction the data do not see (a singular value below
    1e-9 of the largest) has an infinite variance, never the zero a pseudo-inverse gives it. The
    residual's variance is taken at least NOISE_FLOOR^2 (the residuals are normalized by each
    state's spread): a noiseless fit does not make every parameter look determined."""
    dof = max(1, residual.size - n)
    s2 = max(float(residual @ residual) / dof, NOISE_FLOOR ** 2)
    _, sv, vt = np.linalg.svd(jac, full_matrices=False)
    seen = sv > 1e-9 * sv.max() if sv.size and sv.max() > 0 else np.zeros(sv.size, bool)
    cov = (vt[seen].T / sv[seen] ** 2) @ vt[seen]
    unseen = (np.abs(vt[~seen]) > 1e-6).any(axis=0)  # a parameter with a share in an unseen direction
    cov[unseen, :] = cov[:, unseen] = np.inf
    return s2 * cov


def fit(flight: Flight, names: list[str] | None, fmu_path, base: dict, nominal: dict[str, float]) -> Fit:
    """Output error from the equation-error start (module docstring)."""
    from scipy.optimize import least_squares

    explicit = names is not None
    names = list(DEFAULT_FIT if names is None else names)
    check_fit_names(names)
    start = {**nominal}
    eq = equation_error(flight, nominal)
    for k, v in eq.items():
        if k in names and v > 0:
            start[k] = v
    wins = windows(flight)
    scales = np.std(np.vstack([w.state for w in wins]), axis=0) + 1e-9
    scales[2] = max(scales[2], 0.05)
    undetermined: list[str] = []
    while True:
        held = {k: v for k, v in start.items() if k not in names}
        f = _residuals(fmu_path, base, held, names, scales, wins, flight.scenario.limits, flight.ages)
        x0 = np.array([*(start[n] for n in names), 1.0])
        res = least_squares(f, x0, bounds=([*(1e-9 for _ in names), 0.5], [*(np.inf for _ in names), 1.5]),
                            x_scale=np.abs(x0) + 1e-6, diff_step=1e-4, xtol=1e-10, ftol=1e-10, max_nfev=60)
        cov = _covariance(res.jac, res.fun, len(names) + 1)
        sd = np.sqrt(np.clip(np.diag(cov), 0, None))
        half = Z95 * sd
        wide = [n for n, h, x in zip(names, half[:-1], res.x[:-1], strict=True) if not h <= IDENTIFIABLE * abs(x)]
        if not wide:
            break
        if explicit:
            n = wide[0]
            raise UserError(f"--fit {n}: these logs do not determine it (its 95 % interval is "
                            f"+-{half[names.index(n)]:.3g} about {res.x[names.index(n)]:.3g}); fly a manoeuvre "
                            f"that excites it, or hold it")
        undetermined += wide
        names = [n for n in names if n not in wide]
        start.update({n: nominal[n] for n in wide})
        if not names:
            raise UserError("these logs determine none of the parameters: fly the built-in scenario identify")
    values = {**held, **dict(zip(names, (float(x) for x in res.x[:-1]), strict=True))}
    n = len(names)
    corr = cov[:n, :n] / np.outer(sd[:n] + 1e-300, sd[:n] + 1e-300)
    return Fit(values={k: values[k] for k in PARAMETERS}, fitted=names,
               interval=dict(zip(names, (float(h) for h in half[:n]), strict=True)), correlation=corr,
               held_undetermined=undetermined, rms=float(np.sqrt(np.mean(res.fun ** 2))), equation_error=eq,
               velocity_scale=(float(res.x[-1]), float(half[-1])))
