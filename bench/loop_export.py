"""The closed loop in masters this project did not write, against acv sim of the same scenario:
FMPy's container FMU (acv export container) run by fmpy.simulate_fmu, and the SSP (acv export ssp)
run by FMPy's SSP master. Prints, per master and scenario, how far its positions are from acv
sim's (largest after 0, 1 and 5 s, RMS after 1 s), its tracking RMS over the second half beside
acv sim's, or when and how it ended.

usage: python bench/loop_export.py [--scenario paper_circle --scenario paper ...]
"""

from __future__ import annotations

import argparse
import contextlib
import io
import re
import tempfile
from pathlib import Path

import numpy as np
from fmpy import simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.ssp.simulation import simulate_ssp
from fmpy.ssp.ssd import read_ssv

from controller_runtime.export.container import write_container
from controller_runtime.export.ssp import PARAMETERS, write_ssp
from controller_runtime.log.reader import read_run
from controller_runtime.runtime import run_cosim
from controller_runtime.scenario import load_scenario


def _row(master: str, name: str, ticks, x, y, shift: int) -> str:
    """x, y: the master's positions; shift 1 where its row k holds tick k + 1's state."""
    n = ticks.size - shift
    d = np.hypot(x[:n] - ticks["x"][shift:], y[:n] - ticks["y"][shift:])
    t = ticks["t"][shift:]
    half = t >= t[-1] / 2
    track = np.hypot(x[:n] - ticks["x_d"][shift:], y[:n] - ticks["y_d"][shift:])
    sim_track = np.hypot(ticks["x_e"], ticks["y_e"])[ticks["t"] >= t[-1] / 2]
    figures = " | ".join(f"{d[t >= a].max():.2g} m" for a in (0.0, 1.0, 5.0))
    return (f"| {master} | {name} | {figures} | {np.sqrt(np.mean(d[t >= 1.0] ** 2)):.2g} m | "
            f"{np.sqrt(np.mean(track[half] ** 2)):.2g} m (acv sim {np.sqrt(np.mean(sim_track ** 2)):.2g} m) |")


def _ended(fmu_log: str, exc: Exception) -> str:
    """How a master's run ended, from the controller FMU's log (it names the time of a diverged loop)."""
    diverged = re.search(r"the command at t = ([0-9.]+) s .*the loop diverged", fmu_log)
    if diverged:
        return f"diverges at t = {float(diverged.group(1)):g} s (the controller FMU refuses the command)"
    return f"{exc}: {fmu_log.strip().splitlines()[-1] if fmu_log.strip() else 'the FMUs logged nothing'}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", action="append", help="built-in scenario (default: paper and paper_circle)")
    names = ap.parse_args().scenario or ["paper", "paper_circle"]
    print("| master | scenario | farthest from acv sim | after 1 s | after 5 s | RMS after 1 s | tracking RMS, "
          "second half |")
    print("|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        for name in names:
            scenario = load_scenario(name)
            ticks = read_run(run_cosim(scenario, work / f"{name}.mcap").log_path).ticks
            h = 1.0 / scenario.rate
            loop = write_container(scenario, work / f"{name}.fmu")
            res = simulate_fmu(str(loop), stop_time=scenario.duration, output_interval=h, output=["plant.x", "plant.y"])
            print(_row("FMPy container", name, ticks, res["plant.x"], res["plant.y"], 0))
            ssp = write_ssp(scenario, work / f"{name}.ssp")
            fmu_log = io.StringIO()  # fmpy prints the FMUs' log messages
            try:
                with contextlib.redirect_stdout(fmu_log):
                    res = simulate_ssp(str(ssp), stop_time=scenario.duration, step_size=h,
                                       parameter_set=read_ssv(str(ssp), resource=PARAMETERS))
            except FMICallException as exc:
                print(f"| FMPy SSP master (Jacobi) | {name} | {_ended(fmu_log.getvalue(), exc)} | | | | |")
                continue
            print(_row("FMPy SSP master (Jacobi)", name, ticks, res["plant.x"], res["plant.y"], 1))


if __name__ == "__main__":
    from results_page import results_page

    with results_page("loop_export", "The closed loop in other FMI masters: SSP and container against acv sim"):
        main()
