"""Per-tick cost of the plant FMU: set inputs + doStep (1 ms) + get outputs, through fmpy's
low-level API (controller_runtime.runtime.plant_fmu) and inside C (bench/fmu_step_harness.c), and their
ratio. Both run the same 10 s with the same inputs; the final x of both is printed as a check.

usage: python bench/fmu_step.py [--ticks N]
"""

from __future__ import annotations

import argparse
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import fmpy
from fmpy import extract, read_model_description

from controller_runtime.runtime import PlantFMU
from fmu_plant.build import ensure_fmu

HERE = Path(__file__).resolve().parent


def python_tick_us(fmu: Path, ticks: int) -> tuple[float, float]:
    with PlantFMU(fmu) as plant:
        t0 = time.perf_counter()
        for k in range(ticks):
            plant.set_inputs(0.4, 0.25 * math.sin(0.7 * k * 1e-3))
            plant.advance_to((k + 1) * 1e-3)
            out = plant.read_outputs()
        elapsed = time.perf_counter() - t0
        return elapsed / ticks * 1e6, out[0]


def c_tick_us(fmu: Path, ticks: int) -> tuple[float, float]:
    with tempfile.TemporaryDirectory() as tmp:
        unzip = extract(str(fmu), tmp + "/fmu")
        md = read_model_description(unzip)
        library = md.coSimulation.modelIdentifier + fmpy.sharedLibraryExtension
        binary = Path(unzip, "binaries", fmpy.platform_tuple, library)
        exe = Path(tmp, "harness")
        headers = Path(fmpy.__file__).parent / "c-code"
        subprocess.run(["cc", "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", f"-I{headers}",
                        str(HERE / "fmu_step_harness.c"), "-o", str(exe), "-ldl", "-lm"], check=True)
        out = subprocess.run([str(exe), str(binary), unzip, md.guid, str(ticks)], check=True, capture_output=True,
                             text=True).stdout.split()
        return float(out[0]), float(out[1])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=10_000, help="1 ms ticks (default 10 s)")
    args = parser.parse_args()
    fmu = ensure_fmu(3)
    py_us, py_x = python_tick_us(fmu, args.ticks)
    c_us, c_x = c_tick_us(fmu, args.ticks)
    print(f"{'driver':<34}{'us/tick':>10}")
    print(f"{'fmpy low-level (PlantFMU)':<34}{py_us:>10.2f}")
    print(f"{'C harness (dlopen, same FMU)':<34}{c_us:>10.2f}")
    print(f"ratio fmpy / C: {py_us / c_us:.1f}   final x: fmpy {py_x!r}, C {c_x!r}")
    return 0 if py_x == c_x else 1


if __name__ == "__main__":
    from results_page import results_page

    with results_page("fmu_step", "The plant FMU's cost per tick: fmpy against C"):
        sys.exit(main())
