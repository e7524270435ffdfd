"""The virtual craft the FxTSMC feeds forward (control/virtual_craft.py): its samples are
eq. (3)'s own kinematics (velocity the derivative of position, checked by finite differences),
it flies the reference within millimetres, a reference equal by value is flown once per
process, and the HIL bridge has it computed beside its checks (runtime.virtual_craft_process)."""

from __future__ import annotations

import math
import os
import re
import signal

import msgspec
import numpy as np
import pytest
from conftest import acv, free_port

from controller_runtime.control import virtual_craft as vc
from controller_runtime.log.reader import read_run
from controller_runtime.scenario import load_scenario


def test_the_virtual_craft_flies_the_figure_eight_and_is_consistent():
    scenario = load_scenario("vehicle_figure_eight")
    ref, limits = scenario.build_reference(), scenario.limits
    craft = vc.virtual_craft(ref, scenario.vehicle, limits, 1e-3, 20.0)
    assert craft is vc.virtual_craft(scenario.build_reference(), scenario.vehicle, limits, 1e-3, 20.0)
    assert len(craft.states) >= 21_000 and np.isfinite(craft.states).all()
    out, want, errors = [0.0] * 6, [0.0] * 6, []
    for t in np.arange(10.0, 20.0, 0.1):
        craft.reference(t, out)
        ref.sample(t, want)
        errors.append(math.hypot(out[0] - want[0], out[1] - want[1]))
    assert max(errors) < 0.01, f"the virtual craft is {max(errors):.4f} m off the figure eight"
    # its world velocity is its position's rate, its yaw rate its heading's (central differences)
    h, before, after = 1e-3, [0.0] * 6, [0.0] * 6
    for t in (5.0, 12.3, 17.9):
        heading, rate, _ = craft.reference(t, out)
        h0 = craft.reference(t - h, before)[0]
        h1 = craft.reference(t + h, after)[0]
        assert abs((after[0] - before[0]) / (2 * h) - out[2]) < 2e-4
        assert abs((after[1] - before[1]) / (2 * h) - out[3]) < 2e-4
        assert abs((h1 - h0) / (2 * h) - rate) < 2e-3
        assert math.isfinite(heading)


def test_a_different_reference_is_flown_anew():
    a = load_scenario("vehicle_figure_eight")
    b = load_scenario("vehicle_figure_eight", overrides={"reference.omega": 0.09})
    one = vc.virtual_craft(a.build_reference(), a.vehicle, a.limits, 1e-3, 3.0)
    other = vc.virtual_craft(b.build_reference(), b.vehicle, b.limits, 1e-3, 3.0)
    assert one is not other and not np.allclose(one.states[-1, :2], other.states[-1, :2])


def _short():
    a = load_scenario("vehicle_figure_eight")
    return a.build_reference(), a.vehicle, a.limits


def test_the_virtual_craft_is_kept_on_disk_and_read_back_whole(tmp_path, monkeypatch):
    """A second process (here: the process's own copy forgotten) reads it from the cache folder
    instead of flying it again, equal to the last bit; a changed input flies anew."""
    monkeypatch.setenv(vc.CACHE_ENV, str(tmp_path))
    monkeypatch.setattr(vc, "_KEPT", {})
    ref, model, limits = _short()
    first = vc.virtual_craft(ref, model, limits, 1e-2, 2.0)
    files = list((tmp_path / "virtual_craft").glob("*.npz"))
    assert len(files) == 1
    vc._KEPT.clear()
    monkeypatch.setattr(vc, "_fly", lambda *a: (_ for _ in ()).throw(AssertionError("flown again")))
    again = vc.virtual_craft(*_short(), 1e-2, 2.0)
    assert again is not first and np.array_equal(again.states, first.states)
    assert np.array_equal(again.derivatives, first.derivatives) and again.period == first.period
    monkeypatch.undo()
    monkeypatch.setenv(vc.CACHE_ENV, str(tmp_path))
    monkeypatch.setattr(vc, "_KEPT", {})
    heavier = vc.virtual_craft(ref, msgspec.structs.replace(model, m=model.m * 1.1), limits, 1e-2, 2.0)
    assert not np.array_equal(heavier.states, first.states)
    assert len(list((tmp_path / "virtual_craft").glob("*.npz"))) == 2


def test_a_damaged_cache_file_is_flown_again_and_written_over(tmp_path, monkeypatch):
    monkeypatch.setenv(vc.CACHE_ENV, str(tmp_path))
    monkeypatch.setattr(vc, "_KEPT", {})
    first = vc.virtual_craft(*_short(), 1e-2, 2.0)
    (path,) = (tmp_path / "virtual_craft").glob("*.npz")
    path.write_bytes(path.read_bytes()[:200])  # a writer killed half-way, or a full disk
    vc._KEPT.clear()
    again = vc.virtual_craft(*_short(), 1e-2, 2.0)
    assert np.array_equal(again.states, first.states)
    with np.load(path) as data:
        assert np.array_equal(data["states"], first.states)  # whole again
    assert not list((tmp_path / "virtual_craft").glob(".*"))  # no temporary file left


def test_an_empty_cache_setting_keeps_it_in_the_process_only(tmp_path, monkeypatch):
    monkeypatch.setenv(vc.CACHE_ENV, "")
    monkeypatch.setattr(vc, "_KEPT", {})
    monkeypatch.chdir(tmp_path)
    assert vc.cache_dir() is None
    vc.virtual_craft(*_short(), 1e-2, 2.0)
    assert not list(tmp_path.rglob("*.npz"))


def test_only_kept_refuses_to_compute_and_a_kept_craft_is_given(tmp_path, monkeypatch):
    monkeypatch.setenv(vc.CACHE_ENV, str(tmp_path))
    scenario = load_scenario("vehicle_figure_eight")
    args = (scenario.build_reference(), scenario.vehicle, scenario.limits, 1e-2, 3.5)
    with vc.only_kept(), pytest.raises(vc.NotKept):
        vc.virtual_craft(*args)
    assert list(tmp_path.rglob("*.npz")) == []  # nothing flown
    craft = vc.virtual_craft(*args)
    vc._KEPT.clear()
    with vc.only_kept():
        assert np.array_equal(vc.virtual_craft(*args).states, craft.states)  # read back from the disk
    monkeypatch.setenv(vc.CACHE_ENV, "")  # no disk to hand it over through: computed where it is asked for
    vc._KEPT.clear()
    with vc.only_kept():
        assert np.array_equal(vc.virtual_craft(*args).states, craft.states)


def test_the_bridge_checks_the_vehicle_while_the_virtual_craft_is_computed_and_a_second_flight_reads_it(tmp_path):
    """acv hil against acv vehicle on the figure eight, with an empty cache: the craft is computed in
    a process of its own while the bridge connects and checks; it is waited for after the checks,
    before MANUAL and arming; the second flight finds it on disk and starts at once."""
    config = tmp_path / "eight.toml"
    config.write_text('extends = "vehicle_figure_eight"\nduration = 8.0\n')
    env = {**os.environ, vc.CACHE_ENV: str(tmp_path / "cache")}
    port = free_port()
    vehicle = acv("vehicle", "--listen", f"udpin:127.0.0.1:{port}", "--config", str(config), "--duration", "120")
    try:
        outs = []
        for k in range(2):
            hil = acv("hil", "--connect", f"udpout:127.0.0.1:{port}", "--autopilot", "ardupilot", "--config",
                      str(config), "--duration", "3", "--out", str(tmp_path / f"hil{k}.mcap"), env=env)
            out, err = hil.communicate(timeout=180)
            assert hil.returncode == 0, out + err
            outs.append(out.splitlines())
    finally:
        vehicle.send_signal(signal.SIGINT)
        vehicle.communicate(timeout=30)
    first, second = outs
    beside = next(i for i, line in enumerate(first) if "beside the checks" in line)
    checked = next(i for i, line in enumerate(first) if line.startswith("telemetry:"))
    ready = next(i for i, line in enumerate(first) if "the virtual craft is ready" in line)
    armed = first.index("armed")
    assert beside < checked < ready < armed, first
    took, waited = map(float, re.search(r"ready after ([\d.]+) s \(([\d.]+) s of them", first[ready]).groups())
    assert waited < took  # the checks ran while it was computed
    assert len(list((tmp_path / "cache").rglob("*.npz"))) == 1
    assert not any("virtual craft" in line for line in second), second  # read from the disk, no process
    for k in range(2):
        record = read_run(tmp_path / f"hil{k}.mcap")
        assert record.complete and record.ticks.size > 100
