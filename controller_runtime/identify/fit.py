"""The parameters of eq. (3) from a flight: equation error first (eq. (3)'s body-frame rows are
linear in the parameters, the accelerations from Savitzky-Golay derivatives of the measured
velocities), then output error through the plant FMU itself (scipy.optimize.least_squares on the
simulated state against the measured one, in WINDOW_S windows: multiple shooting, each window's
initial state estimated beside the parameters, so an error early in a window does not run away
over the flight and a measured velocity's error does not become the window's initial state).

The commands reach the plant the link's command delay after they were sent, between ticks where the
delay puts them; the measured state is each part's state-age old. Each state's residual is weighted
by its noise level, estimated from a first fit weighted by the states' spread.

What a flight can determine: eq. (3) holds m, d_u, d_us, d_v, d_vs only over b_f (the thrust's
scale, the calibration's), and J, d_r, d_rs only over a * b_f. So b_f and one of J and a are held
(by default a, a length one measures); a fit of both J and a is refused. A parameter whose 95 %
interval, with every tick's residual taken as independent, is wider than IDENTIFIABLE of its value
is not excited by these data: asked for by name it is refused, named; in the default set it is held
at the scenario's value and said so. The interval printed is the wider of that and the one with each
window one independent draw (identify.uncertainty: an estimator's errors are correlated over seconds).

The measurement's own errors are fitted beside them, nuisances (MEASUREMENT): an autopilot's
estimator need not keep its velocity consistent with its positions (ArduPilot's EKF3 in SITL reads
the body velocity a few per cent low with cross terms, and its heading offset by about 2 deg), so the
measured body velocity is taken as an affine map of the true one and the heading as offset; the
positions, which the estimator keeps to its position source, decide. From an acv sim log the map
comes out the identity."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from controller_runtime.errors import UserError
from controller_runtime.identify.flight_data import Flight, Segment
from controller_runtime.identify.uncertainty import Z95, covariance, half_width, window_variance

PARAMETERS = ("m", "J", "a", "b_f", "d_u", "d_v", "d_r", "d_us", "d_vs", "d_rs")
DEFAULT_FIT = ("m", "J", "d_u", "d_v", "d_r", "d_us", "d_vs", "d_rs")
WINDOW_S = 5.0
IDENTIFIABLE = 0.2  # a 95 % half-width (ticks independent) beyond 20 % of the value: not excited
NOISE_FLOOR = 1e-3  # of each state's spread: the least noise level the weights and the intervals assume
NOISE_FLOOR_SI = 1e-4  # m, rad, m/s, rad/s: and at least this (a state that never moves has no spread)
FIT_STEP = 5e-3  # s: the plant FMU's RK4 step inside the fit's simulations (bench/identify_step.py)


@dataclass
class Fit:
    values: dict[str, float]  # every parameter of eq. (3): fitted or held
    fitted: list[str]
    interval: dict[str, float]  # 95 % half-width of each fitted one (identify.uncertainty.half_width)
    correlation: np.ndarray
    held_undetermined: list[str] = field(default_factory=list)
    rms: float = 0.0  # of the normalized residuals
    equation_error: dict[str, float] = field(default_factory=dict)
    measurement: dict[str, tuple[float, float]] = field(default_factory=dict)  # MEASUREMENT: fitted, 95 % +-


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


@dataclass
class Window:
    """WINDOW_S seconds of one segment: the ticks' times and measured states, and the commands as the
    plant got them: change_cmd[i] from change_t[i] on (each tick's command `delay` after it was sent;
    change_t[0] <= t[0], the one in effect when the window opens)."""

    t: np.ndarray
    state: np.ndarray
    change_t: np.ndarray
    change_cmd: np.ndarray


def windows(flight: Flight, window_s: float = WINDOW_S) -> list[Window]:
    """The flight cut into windows of window_s seconds (the last of a segment may be shorter)."""
    out, delay = [], max(0.0, flight.command_delay)
    for seg in flight.segments:
        applied = seg.t + delay
        n = max(1, math.ceil(seg.seconds / window_s))
        for k in range(n):
            t0, t1 = seg.t[0] + k * window_s, seg.t[0] + (k + 1) * window_s
            keep = (seg.t >= t0) & (seg.t <= t1)
            if keep.sum() < 10:
                continue
            t = seg.t[keep]
            first = max(0, int(np.searchsorted(applied, t[0], side="right")) - 1)
            last = max(first + 1, int(np.searchsorted(applied, t[-1], side="left")))
            change_t = applied[first:last].copy()
            change_t[0] = min(change_t[0], t[0])
            out.append(Window(t, seg.state[keep], change_t, seg.commands[first:last]))
    return out


# The measurement's own errors, fitted beside the plant (module docstring): the estimator's body
# velocities as an affine map of the true ones, (u_m, v_m) = G (u, v) + (u_bias, v_bias), and an
# offset of its heading.
MEASUREMENT = ("u_gain", "u_from_v", "u_bias", "v_from_u", "v_gain", "v_bias", "heading_offset")
MEASUREMENT_START = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0)
MEASUREMENT_BOUNDS = ((0.5, 1.5), (-0.3, 0.3), (-0.2, 0.2), (-0.3, 0.3), (0.5, 1.5), (-0.2, 0.2), (-0.3, 0.3))
MEASUREMENT_SCALE = (1.0, 0.1, 0.01, 0.1, 1.0, 0.01, 0.01)


def initial_state(win: Window, ages, measurement=MEASUREMENT_START) -> np.ndarray:
    """The plant's state when the window opens, from the measurements: each part as measured `age`
    later (it was that old when it arrived), the measurement's errors taken out (`measured`'s inverse)."""
    x0 = np.array([np.interp(win.t[0] + age, win.t, win.state[:, i]) for i, age in enumerate(ages)])
    gu, uv, bu, vu, gv, bv, offset = measurement
    x0[3:5] = np.linalg.solve([[gu, uv], [vu, gv]], [x0[3] - bu, x0[4] - bv])
    x0[2] -= offset
    return x0


def measured(t: np.ndarray, sim: np.ndarray, ages, measurement=MEASUREMENT_START) -> np.ndarray:
    """The simulated state as the link measures it: each part `ages` seconds old at each tick, the
    body velocities through the measurement's affine map, the heading offset."""
    out = aged(t, sim, ages).copy()
    gu, uv, bu, vu, gv, bv, offset = measurement
    u, v = out[:, 3].copy(), out[:, 4].copy()
    out[:, 3] = gu * u + uv * v + bu
    out[:, 4] = vu * u + gv * v + bv
    out[:, 2] += offset
    return out


def simulate(fmu_path, base: dict, values: dict[str, float], win: Window, x0: np.ndarray) -> np.ndarray:
    """The plant FMU with `values` from the state x0 at the window's first tick, each command applied
    from its own time (between ticks where the link's delay puts it): the state at every tick (n x 6)."""
    from controller_runtime.control.vehicle_model import STATE_NAMES
    from controller_runtime.runtime.plant_fmu import PlantFMU

    params = {**base, **values, **{f"{n}0": float(x) for n, x in zip(STATE_NAMES, x0, strict=True)}}
    if "h_internal" in params:  # 5 ms agrees with the scenario's 0.1 ms to 2e-11 m here, 7 x faster
        params["h_internal"] = max(params["h_internal"], FIT_STEP)
    out = np.empty_like(win.state)
    change_t, cmd = win.change_t, win.change_cmd
    with PlantFMU(fmu_path, params, start_time=float(win.t[0]), instance_name="identify") as plant:
        out[0] = list(plant.read_outputs())[:6]
        plant.set_inputs(float(cmd[0, 0]), float(cmd[0, 1]))
        i = 1
        for k in range(1, win.t.size):
            while i < change_t.size and change_t[i] < win.t[k]:
                if change_t[i] > plant.time:
                    plant.advance_to(float(change_t[i]))
                plant.set_inputs(float(cmd[i, 0]), float(cmd[i, 1]))
                i += 1
            plant.advance_to(float(win.t[k]))
            out[k] = list(plant.read_outputs())[:6]
    return out


def aged(t: np.ndarray, sim: np.ndarray, ages) -> np.ndarray:
    """The simulated state as a link measures it: each part `ages` seconds old at each tick."""
    if not any(ages):
        return sim
    return np.column_stack([np.interp(t - age, t, sim[:, i]) for i, age in enumerate(ages)])


def window_error(fmu_path, base: dict, values: dict[str, float], win: Window, x0, ages,
                 measurement=MEASUREMENT_START) -> tuple[np.ndarray, np.ndarray]:
    """(the plant simulated from x0 as the link measures it, that minus the window's measured
    state with the heading error wrapped to (-pi, pi])."""
    pred = measured(win.t, simulate(fmu_path, base, values, win, x0), ages, measurement)
    err = pred - win.state
    err[:, 2] = np.angle(np.exp(1j * err[:, 2]))
    return pred, err


def _residuals(fmu_path, base, held, names, weights, wins, ages=(0.0,) * 6):
    """p = (the fitted parameters, MEASUREMENT, each window's initial state): every window's
    measured-minus-simulated states over `weights` (each state's noise level)."""
    n, m = len(names), len(MEASUREMENT)

    def f(p: np.ndarray) -> np.ndarray:
        values, meas = {**held, **dict(zip(names, p[:n], strict=True))}, p[n:n + m]
        parts = []
        for w, win in enumerate(wins):
            _, err = window_error(fmu_path, base, values, win, p[n + m + 6 * w:n + m + 6 * w + 6], ages, meas)
            parts.append((err / weights).ravel())
        return np.concatenate(parts)
    return f


def _sparsity(n_shared: int, wins: list[Window]):
    """Which residuals each unknown moves: the shared ones all, a window's initial state its own."""
    from scipy.sparse import lil_matrix

    rows = sum(6 * w.t.size for w in wins)
    out = lil_matrix((rows, n_shared + 6 * len(wins)), dtype=int)
    out[:, :n_shared] = 1
    r = 0
    for w, win in enumerate(wins):
        out[r:r + 6 * win.t.size, n_shared + 6 * w:n_shared + 6 * w + 6] = 1
        r += 6 * win.t.size
    return out


def _solve(fmu_path, base, start, names, weights, wins, ages, x0_wins, max_nfev):
    from scipy.optimize import least_squares

    held = {k: v for k, v in start.items() if k not in names}
    f = _residuals(fmu_path, base, held, names, weights, wins, ages)
    fitted = np.array([start[n] for n in names])
    p0 = np.concatenate([fitted, MEASUREMENT_START, *x0_wins])
    big = np.full(6 * len(wins), np.inf)
    lower = np.concatenate([np.full(len(names), 1e-9), [lo for lo, _ in MEASUREMENT_BOUNDS], -big])
    upper = np.concatenate([np.full(len(names), np.inf), [hi for _, hi in MEASUREMENT_BOUNDS], big])
    scale = np.concatenate([np.abs(fitted) + 1e-6, MEASUREMENT_SCALE, np.tile(weights, len(wins))])
    return held, least_squares(f, p0, bounds=(lower, upper), x_scale=scale, diff_step=1e-4, xtol=1e-10,
                               ftol=1e-10, max_nfev=max_nfev,
                               jac_sparsity=_sparsity(len(names) + len(MEASUREMENT), wins))


def _noise(fmu_path, base, values, meas, wins, ages, x0_wins) -> np.ndarray:
    """Each state's RMS residual [its unit] with these values: the noise level the weights take."""
    rows = [window_error(fmu_path, base, values, win, x0, ages, meas)[1]
            for win, x0 in zip(wins, x0_wins, strict=True)]
    return np.sqrt(np.mean(np.vstack(rows) ** 2, axis=0))


def fit(flight: Flight, names: list[str] | None, fmu_path, base: dict, nominal: dict[str, float]) -> Fit:
    """Output error from the equation-error start (module docstring)."""
    explicit = names is not None
    names = list(DEFAULT_FIT if names is None else names)
    check_fit_names(names)
    start = {**nominal}
    eq = equation_error(flight, nominal)
    for k, v in eq.items():
        if k in names and v > 0:
            start[k] = v
    wins = windows(flight)
    spread = np.maximum(np.std(np.vstack([w.state for w in wins]), axis=0), NOISE_FLOOR_SI / NOISE_FLOOR)
    spread[2] = max(spread[2], 0.05)
    x0_wins = [initial_state(win, flight.ages) for win in wins]
    # first weighted by each state's spread; then by each state's noise level as that fit leaves it
    # (a diagonal noise covariance, estimated), never below NOISE_FLOOR of the spread
    held, res = _solve(fmu_path, base, start, names, spread, wins, flight.ages, x0_wins, max_nfev=30)
    n_shared = len(names) + len(MEASUREMENT)
    first = {**held, **dict(zip(names, res.x[:len(names)], strict=True))}
    x0_wins = list(res.x[n_shared:].reshape(-1, 6))
    weights = np.maximum(_noise(fmu_path, base, first, res.x[len(names):n_shared], wins, flight.ages, x0_wins),
                         NOISE_FLOOR * spread)
    start.update({k: v for k, v in first.items() if k in names})
    undetermined: list[str] = []
    while True:
        held, res = _solve(fmu_path, base, start, names, weights, wins, flight.ages, x0_wins, max_nfev=60)
        cov = covariance(res.jac, res.fun)
        sd = np.sqrt(np.clip(np.diag(cov), 0, None))
        n_fit = len(names)  # held or refused by what the flight excites; the interval printed is the wider
        wide = [n for n, h, x in zip(names, Z95 * sd[:n_fit], res.x[:n_fit], strict=True)
                if not h <= IDENTIFIABLE * abs(x)]
        if not wide:
            break
        if explicit:
            n = wide[0]
            raise UserError(f"--fit {n}: these logs do not determine it (its 95 % interval is "
                            f"+-{Z95 * sd[names.index(n)]:.3g} about {res.x[names.index(n)]:.3g}); fly a manoeuvre "
                            f"that excites it, or hold it")
        undetermined += wide
        names = [n for n in names if n not in wide]
        start.update({n: nominal[n] for n in wide})
        if not names:
            raise UserError("these logs determine none of the parameters: fly the built-in scenario identify")
    half = half_width(cov, window_variance(res.jac, res.fun, [6 * w.t.size for w in wins]), len(wins))
    values = {**held, **dict(zip(names, (float(x) for x in res.x[:len(names)]), strict=True))}
    n = len(names)
    corr = cov[:n, :n] / np.outer(sd[:n] + 1e-300, sd[:n] + 1e-300)
    return Fit(values={k: values[k] for k in PARAMETERS}, fitted=names,
               interval=dict(zip(names, (float(h) for h in half[:n]), strict=True)), correlation=corr,
               held_undetermined=undetermined, rms=float(np.sqrt(np.mean(res.fun ** 2))), equation_error=eq,
               measurement={m: (float(x), float(h)) for m, x, h in zip(MEASUREMENT, res.x[n:n + len(MEASUREMENT)],
                                                                        half[n:n + len(MEASUREMENT)],
                                                                        strict=True)})
