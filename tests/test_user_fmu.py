"""A plant FMU of the user's own (`[fmu] path`), from exporters this project did not write:
PythonFMU (FMI 2) and PythonFMU3 (FMI 3) craft models of eq. (3) under other names fly the paper
scenario as the built-in plant does; every way a binding can be wrong is refused before anything
runs, naming the variable; an FMU that fails is said to have failed, in its own words, with the
log finished; the model-exchange route flies the built-in as co-simulation does. In-process tests
use the FMI 3 export only: both exporters' libraries are libpythonfmu-export.so (one soname), so
one process runs FMUs of one of them."""

from __future__ import annotations

import json
import shutil
import struct
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from conftest import acv_run
from helpers.craft_fmus import VARIABLES, craft_fmu, failing_fmu

from controller_runtime.errors import UserError
from controller_runtime.log.reader import read_run
from controller_runtime.runtime import run_cosim
from controller_runtime.runtime.plants import plant_fmu_path
from controller_runtime.scenario import load_scenario

pytest.importorskip("pythonfmu")
pytest.importorskip("pythonfmu3")
STATES = ("x", "y", "theta", "u", "v", "r")
START = {"east0": 0.5, "north0": -0.5}  # the paper scenario's [initial]


@pytest.fixture(scope="module")
def crafts(tmp_path_factory) -> dict[int, Path]:
    out = tmp_path_factory.mktemp("crafts")
    return {fmi: craft_fmu(out / f"fmi{fmi}", fmi) for fmi in (2, 3)}


def _toml(value) -> str:
    return f'"{value}"' if isinstance(value, str) else repr(value)


def scenario_file(folder: Path, fmu: Path, variables=None, start=None, extends: str = "paper", **fmu_keys) -> Path:
    """A scenario that extends a built-in one with `[fmu] path` (relative to the file)."""
    folder.mkdir(parents=True, exist_ok=True)
    local = folder / fmu.name
    if not local.exists():
        shutil.copy(fmu, local)
    variables = VARIABLES if variables is None else variables
    start = START if start is None else start
    lines = [f'extends = "{extends}"', "[fmu]", f'path = "{fmu.name}"',
             *(f"{k} = {_toml(v)}" for k, v in fmu_keys.items()),
             "[fmu.variables]", *(f"{k} = {_toml(v)}" for k, v in variables.items()),
             "[fmu.start]", *(f"{k} = {_toml(v)}" for k, v in start.items())]
    path = folder / "craft.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def _states(log: Path) -> np.ndarray:
    ticks = read_run(log).ticks
    return np.column_stack([ticks[s] for s in STATES])


@pytest.fixture(scope="module")
def builtin_paper(tmp_path_factory) -> np.ndarray:
    out = tmp_path_factory.mktemp("builtin") / "paper.mcap"
    assert run_cosim(load_scenario("paper", overrides={"duration": 3.0}), out).status == "completed"
    return _states(out)


@pytest.mark.parametrize("fmi", [2, 3])
def test_an_exported_craft_flies_the_paper_scenario_as_the_builtin_plant(tmp_path, crafts, builtin_paper, fmi):
    # through acv sim, a process each: PythonFMU's and PythonFMU3's libraries share one soname
    # (libpythonfmu-export.so), so one process runs FMUs of one of the two exporters only
    run = acv_run("sim", "--config", str(scenario_file(tmp_path, crafts[fmi])), "--duration", "3", "--out",
                  str(tmp_path / "craft.mcap"))
    assert run.returncode == 0, run.stdout + run.stderr
    if fmi == 2:  # PythonFMU's model description leaves InitialUnknowns empty: said, not refused
        assert "acv sim: warning: fmpy validate: ModelStructure/InitialUnknowns" in run.stderr, run.stderr
    flown = _states(tmp_path / "craft.mcap")
    assert flown.shape == builtin_paper.shape
    assert np.abs(flown[:, :2] - builtin_paper[:, :2]).max() < 1e-6
    meta = read_run(tmp_path / "craft.mcap").metadata["acv.run"]
    assert meta["fmu_model_name"] == "OtherCraft" and meta["fmi_version"] == fmi
    assert read_run(tmp_path / "craft.mcap").attachments["OtherCraft.fmu"] == crafts[fmi].read_bytes()


def test_a_thrust_lag_and_a_rudder_rate_limit_act_in_the_plant(tmp_path, crafts):
    """The vehicle scenario's controller, unchanged, on the craft with a 0.2 s fan lag and a 1 rad/s
    rudder: from rest the speed builds up more slowly than on the ideal plant (the fan at
    T (1 - exp(-t / 0.2 s))), and the whole flight differs."""
    flown = {}
    for name, extra in (("ideal", {}), ("lagged", {"thrust_lag": 0.2, "rudder_rate": 1.0})):
        path = _vehicle_craft(tmp_path / name, crafts[3], extra)
        result = run_cosim(load_scenario(config=path, overrides={"duration": 2.0}), tmp_path / f"{name}.mcap")
        assert result.status == "completed", result.message
        flown[name] = _states(tmp_path / f"{name}.mcap")
    speed = {k: np.hypot(v[:, 3], v[:, 4]) for k, v in flown.items()}
    assert speed["ideal"][200] > 0.01 and speed["lagged"][200] < 0.8 * speed["ideal"][200]  # t = 0.2 s: one lag in
    assert np.abs(flown["lagged"][:, :2] - flown["ideal"][:, :2]).max() > 1e-3


REFUSED = {
    "no such variable": ({**VARIABLES, "thrust": "fan_power"}, START, {},
                         "thrust = 'fan_power': the FMU has no variable"),
    "an output as the thrust": ({**VARIABLES, "thrust": "pos_east"}, START, {},
                                "the variable is output, the thrust must be an input"),
    "a required role missing": ({k: v for k, v in VARIABLES.items() if k != "r"}, START, {},
                                "r: the FMU has no variable 'r'"),
    "a start on an output": (VARIABLES, {**START, "surge": 1.0}, {}, "a start value is for a parameter or an initial"),
    "a start of no variable": (VARIABLES, {**START, "east1": 1.0}, {}, r"\[fmu.start\] east1: the FMU has no variable"),
    "a start away from [initial]": (VARIABLES, {}, {},
                                    r"the FMU starts at pos_east = 0 \(x\), the scenario's initial.x"),
    "model exchange it lacks": (VARIABLES, START, {"interface": "me"}, "does not offer model exchange"),
}


@pytest.mark.parametrize("case", list(REFUSED))
def test_a_wrong_binding_is_refused_naming_the_variable(tmp_path, crafts, case):
    variables, start, keys, words = REFUSED[case]
    scenario = load_scenario(config=scenario_file(tmp_path, crafts[3], variables, start, **keys))
    with pytest.raises(UserError, match=words):
        run_cosim(scenario, tmp_path / "x.mcap")
    assert not (tmp_path / "x.mcap").exists()  # nothing ran


def test_a_rudder_in_degrees_is_refused_not_converted(tmp_path):
    deg = craft_fmu(tmp_path / "deg", 3, name="DegreeCraft", rudder_unit="deg")
    run = acv_run("sim", "--config", str(scenario_file(tmp_path / "s", deg)))
    assert run.returncode == 2, run.stdout + run.stderr
    assert "rudder = 'rudder_angle': the FMU declares its unit 'deg', which is not the rudder's (rad)" in run.stderr
    assert "Traceback" not in run.stderr


def test_an_fmu_without_a_binary_for_this_machine_is_refused(tmp_path, crafts):
    stripped = tmp_path / "stripped" / "OtherCraft.fmu"
    stripped.parent.mkdir()
    with zipfile.ZipFile(crafts[2]) as src, zipfile.ZipFile(stripped, "w") as dst:
        for item in src.infolist():
            if not item.filename.startswith("binaries/linux64/"):
                dst.writestr(item, src.read(item))
    run = acv_run("sim", "--config", str(scenario_file(tmp_path / "s", stripped)))
    assert run.returncode == 2 and "no binary for this platform (binaries/linux64/) and no sources" in run.stderr


def test_a_disturbance_the_fmu_has_no_input_for_is_refused(tmp_path, crafts):
    variables = {k: v for k, v in VARIABLES.items() if k not in ("F_wu", "F_wv", "M_wr")}
    path = scenario_file(tmp_path, crafts[3], variables)
    with path.open("a") as f:
        f.write("[disturbance]\nF_wu = 0.01\n")
    with pytest.raises(UserError, match=r"disturbance\.F_wu acts, but the FMU has no input for it"):
        run_cosim(load_scenario(config=path), tmp_path / "x.mcap")


@pytest.mark.parametrize(("failure", "words"), [
    ("error", "returned Error: the fan model lost its lookup table"),
    ("nan", r"its output pos_east \(x\) is nan at t = 0.05 s"),
    ("terminate", "the FMU asked to terminate the simulation at t = 0.049 s: the skirt touched down"),
])
def test_a_failing_fmu_is_the_fmus_failure_said_so_with_the_log_finished(tmp_path, failure, words):
    fmu = failing_fmu(tmp_path / "fmus", failure)
    variables = {**VARIABLES}
    run = acv_run("sim", "--config", str(scenario_file(tmp_path / "s", fmu, variables)), "--out",
                  str(tmp_path / "failed.mcap"))
    assert run.returncode == 12, run.stdout + run.stderr
    assert "the plant FMU failed at tick" in run.stderr and "Traceback" not in run.stderr
    assert __import__("re").search(words, run.stderr), run.stderr
    record = read_run(tmp_path / "failed.mcap")
    assert record.complete and record.result()["status"] == "plant_failed"
    assert 40 <= record.ticks.size <= 60  # every tick up to the failure, none after


def test_a_crash_of_the_fmus_library_leaves_a_finished_log(tmp_path):
    fmu = failing_fmu(tmp_path / "fmus", "crash")
    proc = subprocess.Popen([sys.executable, "-m", "controller_runtime.cli", "sim", "--config",
                             str(scenario_file(tmp_path / "s", fmu)), "--out", str(tmp_path / "crashed.mcap")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode < 0 or proc.returncode > 128, out + err  # died of the signal
    assert "Segmentation fault" in err and "plant_fmu.py" in err  # faulthandler says where: in the FMU's call
    deadline = time.monotonic() + 30  # the log's writer, orphaned, finishes the file and removes the ring
    while time.monotonic() < deadline and list(Path("/dev/shm").glob(f"acv_ring_{proc.pid}_*")):
        time.sleep(0.1)
    assert not list(Path("/dev/shm").glob(f"acv_ring_{proc.pid}_*")), "the crashed run's ring was left in /dev/shm"
    record = read_run(tmp_path / "crashed.mcap")
    assert record.complete and record.ticks.size >= 40  # what was flown before the crash is on disk


@pytest.mark.parametrize("fmi", [2, 3])
def test_the_builtin_through_model_exchange_flies_as_co_simulation(tmp_path, builtin_paper, fmi):
    scenario = load_scenario("paper", overrides={"duration": 3.0, "fmu.interface": "me", "fmu.fmi": fmi})
    result = run_cosim(scenario, tmp_path / "me.mcap")
    assert result.status == "completed", result.message
    flown = _states(tmp_path / "me.mcap")
    # the integrators differ by 1e-10 m a step (CVode against RK4); the paper's gains amplify that
    # to 0.14 mm in the first 0.3 s, at 3 s the two are 0.1 um apart
    assert np.abs(flown[:, :2] - builtin_paper[:, :2]).max() < 5e-4
    assert np.abs(flown[-1, :2] - builtin_paper[-1, :2]).max() < 1e-6


def test_acv_fmu_inspect_shows_what_the_table_needs(crafts):
    run = acv_run("fmu", "inspect", str(crafts[3]))
    assert run.returncode == 0, run.stderr
    for words in ("FMI 3.0, model OtherCraft, generated by PythonFMU3", "co-simulation (OtherCraft)",
                  "this machine (x86_64-linux): yes", "fan_thrust",
                  "thrust_lag", '# thrust = "..."   (required)'):
        assert words in run.stdout, run.stdout
    assert any("rudder_angle" in line and "Float64  rad " in line for line in run.stdout.splitlines())


def _vehicle_craft(tmp_path: Path, fmu: Path, extra: dict | None = None) -> Path:
    """The vehicle scenario (limits on) on the exported craft, the same limits its own."""
    scenario = load_scenario("vehicle")
    start = {"thrust_max": scenario.limits.T_max, "rudder_max": scenario.limits.delta_max, **(extra or {}),
             **{f"{n}0": v for n, v in zip(("east", "north", "heading", "surge", "sway", "yaw_rate"),
                                           scenario.initial, strict=True)}}
    return scenario_file(tmp_path, fmu, start=start, extends="vehicle")


def test_ardupilots_physics_flies_the_users_fmu_as_the_builtin(tmp_path, crafts):
    """acv sitl-physics's core on the exported craft: the same replies as on the built-in, for the
    same servo frames (and so the same IMU, from the derived state rates)."""
    from hil.ardupilot.json_physics import SitlPhysics
    from hil.craft.calibration import calibration_of

    def frame(count: int) -> bytes:  # SITL's 16-channel servo frame at 400 Hz: steering 1600, throttle 1750
        pwm = [1500] * 16
        pwm[0], pwm[2] = 1600, 1750
        return struct.pack("<HHI16H", 18458, 400, count, *pwm)

    replies = []
    for scenario in (load_scenario("vehicle"), load_scenario(config=_vehicle_craft(tmp_path, crafts[3]))):
        physics = SitlPhysics(plant_fmu_path(scenario), scenario, calibration_of(scenario))
        try:
            replies.append([physics.handle(frame(n)) for n in range(401)])
        finally:
            physics.close()
    last = [json.loads(r[-1]) for r in replies]
    assert np.allclose(last[0]["position"], last[1]["position"], atol=1e-6), last
    assert np.allclose(last[0]["velocity"], last[1]["velocity"], atol=1e-6)
    assert np.hypot(*last[1]["position"][:2]) > 0.01  # it moved


def test_a_users_fmu_log_resimulates_from_the_fmu_it_carries(tmp_path, crafts):
    scenario_path = scenario_file(tmp_path / "s", crafts[2])
    log = tmp_path / "flown.mcap"
    assert acv_run("sim", "--config", str(scenario_path), "--duration", "1", "--out", str(log)).returncode == 0
    (tmp_path / "s" / "OtherCraft.fmu").unlink()  # the file is gone: the log's copy is what reruns
    replay = acv_run("replay", str(log), "--resimulate")
    assert replay.returncode == 0, replay.stdout + replay.stderr
    assert "resimulate: max position difference 0 m over 1000 ticks" in replay.stdout


def test_a_sweep_varies_the_users_fmus_parameters_by_name(tmp_path, crafts):
    scenario_path = scenario_file(tmp_path / "s", crafts[2])
    sweep = tmp_path / "lag.toml"
    sweep.write_text(f'scenario = "{scenario_path}"\n[overrides]\nduration = 1.0\n[sweep]\nmode = "grid"\n'
                     '[sweep.vary]\n"fmu.start.thrust_lag" = [0.0, 0.2]\n')
    run = acv_run("sweep", str(sweep), "--out", str(tmp_path / "out"), "--workers", "1", timeout=300)
    assert run.returncode == 0, run.stdout + run.stderr
    table = pq.read_table(tmp_path / "out" / "results.parquet").to_pydict()
    assert table["status"] == ["completed", "completed"] and table["fmu.start.thrust_lag"] == [0.0, 0.2]
    assert table["rms_position_m"][0] != table["rms_position_m"][1]  # the lag is the plant's


def test_an_fmu_slower_than_the_period_is_reported_as_overruns(tmp_path, crafts):
    """20 ticks only: the run is SCHED_FIFO on the control CPU and, late on every tick, never
    sleeps; a long one would starve another test's real-time loop on that CPU."""
    slow = _vehicle_craft(tmp_path, crafts[3], {"substep": 1e-5})  # RK4 at 10 us: ~2.5 ms a 1 ms tick
    result = run_cosim(load_scenario(config=slow, overrides={"duration": 0.02}), tmp_path / "slow.mcap",
                       realtime=True)
    assert result.status == "completed", result.message
    assert result.result["overruns"]["plant"] > 0 and result.result["missed_cycles"] > 0, result.result
