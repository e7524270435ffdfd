"""The FMI importers of ../shared/fmi-tools that this project did not write: the Reference-FMUs
`fmusim` (FMI 3 here) and FMUComplianceChecker (FMI 2), found through ACV_FMI_TOOLS or the shared
folder; runs under ASan and UBSan (libasan preloaded, since the importers are not instrumented);
and FMUComplianceChecker's summary read as numbers. Tests skip, saying why, where one is missing."""

from __future__ import annotations

import os
import re
import subprocess
from pathlib import Path

from helpers.sitl_harness import SHARED

TOOLS = Path(os.environ.get("ACV_FMI_TOOLS", SHARED / "fmi-tools"))
FMUSIM = TOOLS / "bin" / "fmusim"
FMUCHECK = TOOLS / "bin" / "fmuCheck.linux64"


def missing(tool: Path) -> str | None:
    """Why `tool` cannot run here (None: it can)."""
    if not (tool.is_file() and os.access(tool, os.X_OK)):
        return f"no {tool} (ACV_FMI_TOOLS or ../shared/fmi-tools)"
    probe = subprocess.run([str(tool), "--help"] if tool == FMUSIM else [str(tool)], capture_output=True, text=True)
    if "error while loading shared libraries" in probe.stderr:
        return f"{tool.name} cannot load its libraries ({probe.stderr.strip()}; make fmitools installs them)"
    return None


def sanitizer_env() -> dict[str, str]:
    """The environment of an uninstrumented importer loading an FMU built with ASan and UBSan.
    Leak checking is off: fmusim and libxml2 leak on their own, which LeakSanitizer reports."""
    libs = []
    for name in ("libasan.so", "libubsan.so"):
        out = subprocess.run(["gcc", f"-print-file-name={name}"], capture_output=True, text=True).stdout.strip()
        libs.append(out)
    return {**os.environ, "LD_PRELOAD": ":".join(libs), "ASAN_OPTIONS": "detect_leaks=0:abort_on_error=0",
            "UBSAN_OPTIONS": "print_stacktrace=1:halt_on_error=1"}


def fmusim(fmu: Path, out_csv: Path, stop: float, interval: float, inputs: Path | None = None,
           env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    args = [str(FMUSIM), "--interface-type", "cs", "--stop-time", repr(float(stop)),
            "--output-interval", repr(float(interval)), "--output-file", str(out_csv)]
    args += ["--input-file", str(inputs)] if inputs else []
    return subprocess.run([*args, str(fmu)], capture_output=True, text=True, env=env, timeout=120)


def fmucheck(fmu: Path, out_csv: Path, stop: float, step: float, inputs: Path | None = None,
             env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    args = [str(FMUCHECK), "-k", "cs", "-h", repr(float(step)), "-s", repr(float(stop)), "-o", str(out_csv)]
    args += ["-i", str(inputs)] if inputs else []
    return subprocess.run([*args, str(fmu)], capture_output=True, text=True, env=env, timeout=120)


def fmucheck_summary(text: str) -> dict[str, int]:
    """FMUComplianceChecker's last lines as numbers: what the FMU reported, the checker's warnings
    and errors (its exit status is no verdict)."""
    fmu = re.search(r"FMU reported:\s*(\d+) warning\(s\) and error\(s\)", text)
    warnings = re.search(r"Checker reported:\s*(\d+) Warning\(s\)", text)
    errors = re.search(r"(\d+) Error\(s\)", text)
    if not (fmu and warnings and errors):
        raise AssertionError(f"no FMUComplianceChecker summary in:\n{text[-2000:]}")
    return {"fmu": int(fmu[1]), "warnings": int(warnings[1]), "errors": int(errors[1])}


def write_inputs(path: Path, ticks, names=("x", "y", "theta", "u", "v", "r")) -> Path:
    """An input CSV for both importers: time and the plant's state of each logged tick, 17 digits."""
    with open(path, "w") as f:
        f.write(",".join(("time", *names)) + "\n")
        for row in ticks:
            f.write(",".join(repr(float(row[n])) for n in ("t", *names)) + "\n")
    return path
