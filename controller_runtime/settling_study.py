"""Monte Carlo of settling times over random initial conditions: the fixed-time property shown,
not asserted. Each run is the closed loop with the plant FMU (no logging), stopped once the
velocity errors and surfaces have stayed settled for `hold_s`."""

from __future__ import annotations

import itertools
import math
import random
from dataclasses import dataclass
from pathlib import Path

from controller_runtime.metrics import SETTLE_THRESHOLD
from controller_runtime.plant_fmu import FmuError, PlantFMU
from controller_runtime.scenario import Scenario


@dataclass
class SettlingRun:
    initial: tuple[float, ...]
    initial_error: float  # max(|S1(0)|, |S2(0)|) = initial velocity error magnitude
    settling_s: float  # inf when it did not settle within the horizon


def random_initial_states(n: int, seed: int = 1, min_speed: float = 1e-3, max_speed: float = 5.0
                          ) -> list[tuple[float, ...]]:
    """On the paper reference's start, moving with it plus a velocity error of log-uniform size in
    [min, max] m/s in a random direction, with a random heading: initial velocity errors over more than three decades.
    Above about 6 m/s some directions are no longer held by a 1 kHz zero-order-hold loop (they
    diverge, as SPEC section 8 says of y(0) = -1 m), so 5 m/s is the default top."""
    rng = random.Random(seed)
    states = []
    for _ in range(n):
        speed = 10 ** rng.uniform(math.log10(min_speed), math.log10(max_speed))
        angle = rng.uniform(-math.pi, math.pi)
        heading = rng.uniform(-math.pi, math.pi)
        # the reference's own velocity at t = 0, (0, 0.1) m/s in the world, in the body frame
        u_ref, v_ref = 0.1 * math.sin(heading), 0.1 * math.cos(heading)
        states.append((0.0, 0.0, heading, u_ref + speed * math.cos(angle), v_ref + speed * math.sin(angle), 0.0))
    return states


def settle_once(fmu_path: Path, scenario: Scenario, controller, initial: tuple[float, ...], horizon_s: float = 10.0,
                hold_s: float = 0.5) -> SettlingRun:
    """One closed-loop run from `initial`; settling time of max(|e_u|, |e_v|, |S1|, |S2|) < 1e-3."""
    controller.reset()
    reference = scenario.build_reference()
    params = {**scenario.plant.fmu_parameters(),
              **{f"{k}0": v for k, v in zip(("x", "y", "theta", "u", "v", "r"), initial, strict=True)}}
    dt = 1.0 / scenario.rate
    state, ref = [0.0] * 6, [0.0] * 6
    settled_since = None
    first_error = math.nan
    with PlantFMU(fmu_path, params) as plant:
        out = plant.read_outputs()
        for k in range(round(horizon_s / dt)):
            t = k * dt
            state[:] = out[0:6]
            reference.sample(t, ref)
            try:
                thrust, delta, d = controller.step(t, state, ref)
            except ArithmeticError:  # a runaway error overflowed the powers: diverged
                break
            err = max(abs(d.e_u), abs(d.e_v), abs(d.s1), abs(d.s2))
            if k == 0:
                first_error = err
            if err < SETTLE_THRESHOLD:
                settled_since = t if settled_since is None else settled_since
                if t - settled_since >= hold_s:
                    return SettlingRun(initial, first_error, settled_since)
            else:
                settled_since = None
            if not (math.isfinite(thrust) and math.isfinite(delta)):
                break
            try:
                plant.set_inputs(thrust, delta)
                plant.advance_to((k + 1) * dt)
                plant.read_outputs()
            except FmuError:  # the plant state blew up: diverged
                break
    return SettlingRun(initial, first_error, math.inf)


def table(rows: list[tuple[str, list[SettlingRun]]], bins: list[float]) -> list[str]:
    """Median and max settling time per decade of initial error, one column per controller."""
    head = "".join(f"{name + ' median / max [s]':>34}" for name, _ in rows)
    lines = [f"  {'initial error [m/s]':<22}{'runs':>6}{head}"]
    for lo, hi in itertools.pairwise(bins):
        cells, count = [], 0
        for _, runs in rows:
            sel = sorted(r.settling_s for r in runs if lo <= r.initial_error < hi)
            count = len(sel)
            cells.append(f"{sel[len(sel) // 2]:>10.3f} / {sel[-1]:<10.3f}" if sel else "-")
        if count:
            lines.append(f"  [{lo:7.0e}, {hi:7.0e})    {count:>6}" + "".join(f"{c:>34}" for c in cells))
    return lines
