"""The physical limit of tracking for a vehicle scenario: an optimal-control solution of the
scenario's own plant (eq. 3 with its mass and friction mismatch), limits (0 <= T <= T_max,
|delta| <= delta_max), start and disturbances (the gusts known in advance), so a user sees how
far any controller is from what the craft can do.

Direct multiple shooting (CasADi, IPOPT): the controls held over `--dt` (0.05 s), each interval
integrated by RK4 in four substeps, Coulomb friction's sign smoothed as tanh(z / 1e-3), the
disturbance taken at each substep's midpoint. The cost is the integral of the squared position
error over the whole run, plus 1e-9 times the squared change of the controls (it only picks one
of many equally good control sequences). Started from the reference itself (its heading, speed
and turn rate, the thrust that holds the speed against drag).

    python bench/optimal_bound.py --scenario vehicle_figure_eight [--duration 60] [--dt 0.05]

The last line is `... <value> m`: the optimal trajectory's RMS position error over the run's
second half, the figure a controller's `acv sim` result is compared with.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np

from controller_runtime.control.eq3_casadi import rk4_interval
from controller_runtime.control.references import REF_SIZE
from controller_runtime.scenario import load_scenario, with_overrides

SUBSTEPS = 4
SIGN_SMOOTHING = 1e-3
SMOOTHNESS = 1e-9
COST_SCALE = 1e6


def _reference(scenario, times: np.ndarray) -> np.ndarray:
    ref, out = scenario.build_reference(), [0.0] * REF_SIZE
    rows = []
    for t in times:
        ref.sample(float(t), out)
        rows.append(list(out))
    return np.array(rows)  # x_d, y_d, their rates, their accelerations


def _disturbance(scenario, times: np.ndarray) -> np.ndarray:
    signals = scenario.disturbance.signals()
    return np.array([[s.at(float(t)) for t in times] for s in signals])


def _initial_guess(scenario, ref: np.ndarray, n: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    plant = scenario.plant
    heading = np.unwrap(np.arctan2(ref[:, 3], ref[:, 2]))
    speed = np.hypot(ref[:, 2], ref[:, 3])
    rate = np.gradient(heading, dt)
    xs = np.vstack([ref[:, 0], ref[:, 1], heading, speed, np.zeros_like(speed), rate])
    thrust = np.clip(plant.d_u * speed[:-1] + plant.d_us, 0.0, scenario.limits.T_max)
    return xs, np.vstack([thrust, np.zeros(n)])


def solve(scenario, dt: float, verbose: bool = False) -> dict:
    import casadi as ca

    n = round(scenario.duration / dt)
    times = np.arange(n + 1) * dt
    ref = _reference(scenario, times)
    mids = (np.arange(n * SUBSTEPS) + 0.5) * (dt / SUBSTEPS)
    step = rk4_interval(ca, scenario.plant, dt, SUBSTEPS, SIGN_SMOOTHING, disturbance_per_substep=True).map(n)
    opti = ca.Opti()
    X, U = opti.variable(6, n + 1), opti.variable(2, n)
    # interval k's SUBSTEPS columns side by side, as the mapped function takes them
    opti.subject_to(X[:, 1:] == step(X[:, :n], U, ca.DM(_disturbance(scenario, mids))))
    opti.subject_to(X[:, 0] == ca.DM(scenario.initial))
    lim = scenario.limits
    opti.subject_to(opti.bounded(0.0, U[0, :], lim.T_max))
    opti.subject_to(opti.bounded(-lim.delta_max, U[1, :], lim.delta_max))
    ex, ey = X[0, :] - ca.DM(ref[:, 0]).T, X[1, :] - ca.DM(ref[:, 1]).T
    # in mm^2 s: the optimum's errors are far below a metre, and IPOPT's tolerances are absolute
    cost = COST_SCALE * (dt * ca.sumsqr(ca.horzcat(ex, ey)) + SMOOTHNESS * ca.sumsqr(U[:, 1:] - U[:, :-1]))
    opti.minimize(cost)
    xs, us = _initial_guess(scenario, ref, n, dt)
    xs[:, 0] = scenario.initial
    opti.set_initial(X, xs)
    opti.set_initial(U, us)
    opti.solver("ipopt", {"print_time": False, "expand": True},
                {"print_level": 5 if verbose else 0, "max_iter": 3000, "tol": 1e-8, "mu_strategy": "adaptive",
                 "sb": "yes"})
    t0 = time.perf_counter()
    try:
        sol = opti.solve()
        status = "solved"
    except RuntimeError:
        sol, status = opti.debug, "NOT solved (the last iterate is shown)"
    x, u = np.array(sol.value(X)), np.array(sol.value(U))
    late = times >= scenario.duration / 2
    err2 = (x[0] - ref[:, 0]) ** 2 + (x[1] - ref[:, 1]) ** 2
    late_u = late[:-1]
    return {"status": status, "solve_s": time.perf_counter() - t0, "n": n, "x": x, "u": u,
            "rms_late": math.sqrt(float(np.mean(err2[late]))), "rms_all": math.sqrt(float(np.mean(err2))),
            "rudder_at_limit": float(np.mean(np.abs(u[1, late_u]) >= lim.delta_max - 1e-4)),
            "thrust_range": (float(u[0, late_u].min()), float(u[0, late_u].max())),
            "max_delta": float(np.abs(u[1, late_u]).max()),
            "max_sideslip_deg": math.degrees(float(np.abs(np.arctan2(x[4, late], x[3, late])).max())),
            "iterations": int(sol.stats()["iter_count"])}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", default="vehicle_figure_eight")
    parser.add_argument("--duration", type=float, help="override the scenario's duration [s]")
    parser.add_argument("--dt", type=float, default=0.05, help="how long each control is held [s]")
    parser.add_argument("--verbose", action="store_true", help="IPOPT's iterations")
    args = parser.parse_args(argv)
    try:
        import casadi  # noqa: F401
    except ImportError:
        print("bench/optimal_bound.py needs CasADi, a dependency of acv-cosim: pip install -e .", file=sys.stderr)
        return 2
    scenario = load_scenario(args.scenario)
    if args.duration:
        scenario = with_overrides(scenario, duration=args.duration)
    if scenario.actuator_mode != "vehicle":
        print(f"{args.scenario} is not a vehicle scenario (no actuator limits): its optimum is unbounded",
              file=sys.stderr)
        return 2
    r = solve(scenario, args.dt, args.verbose)
    print(f"{args.scenario}: {r['n']} intervals of {args.dt:g} s, IPOPT {r['status']} in {r['iterations']} "
          f"iterations, {r['solve_s']:.1f} s")
    print(f"  second half: thrust {r['thrust_range'][0]:.4f}..{r['thrust_range'][1]:.4f} N, |delta| <= "
          f"{r['max_delta']:.3f} rad, rudder at its limit {r['rudder_at_limit']:.0%} of the time, sideslip up to "
          f"{r['max_sideslip_deg']:.0f} deg")
    print(f"  RMS position error over the whole run {r['rms_all']:.3g} m")
    print(f"optimal RMS position error over the second half of {scenario.duration:g} s: {r['rms_late']:.3g} m")
    return 0 if r["status"] == "solved" else 1


if __name__ == "__main__":
    from results_page import results_page

    with results_page("optimal_bound", "The optimal-control limit of tracking"):
        sys.exit(main())
