"""The NMPC's planner beside the control task (runtime.planner, control.nmpc): the plan slot
hands over whole plans while another process writes them as fast as it can; a plan is flown from
its budget's end at the interval its time falls in, a late one when it arrives, the safe law when
there is none or the last is older than the horizon; on the simulated clock the modelled latency
gives the same log every run (acv replay --verify); on the wall clock the solves run beside the
1 kHz loop, which never waits for them."""

from __future__ import annotations

import math
import multiprocessing as mp
import subprocess
import sys
from multiprocessing import shared_memory

import numpy as np
import pytest

from controller_runtime.control.nmpc import Plan
from controller_runtime.log.reader import read_run
from controller_runtime.runtime import run_cosim
from controller_runtime.runtime.planner import PlanSlot
from controller_runtime.scenario import load_scenario

N = 40
NMPC = {"controller.type": "nmpc", "controller.plan_budget": 0.1}


def _write_plans(name: str, count: int) -> None:
    shm = shared_memory.SharedMemory(name=name)
    slot = PlanSlot(N, shm)
    for k in range(1, count + 1):  # every number of plan k is k: a torn copy mixes two plans
        slot.publish(Plan(float(k), float(k), np.full((6, N + 1), float(k)), np.full((2, N), float(k))))
    slot.counters[0] = 1.0  # done
    del slot
    shm.close()


def test_the_slot_hands_over_whole_plans_while_another_process_writes():
    shm = shared_memory.SharedMemory(create=True, size=8 * PlanSlot.words(N))
    try:
        np.ndarray((PlanSlot.words(N),), dtype=np.float64, buffer=shm.buf)[:] = 0.0
        slot = PlanSlot(N, shm)
        writer = mp.get_context("fork").Process(target=_write_plans, args=(shm.name, 200_000))
        writer.start()
        seen, last = 0, 0.0
        while slot.counters[0] == 0.0 and writer.is_alive():
            plan = slot.latest(0.0)
            if plan is None:
                continue
            values = np.concatenate([plan.X.ravel(), plan.U.ravel(), [plan.t, plan.ready]])
            assert values.min() == values.max(), "a torn plan: numbers of two plans in one"
            assert plan.t >= last  # never an older plan after a newer one
            seen += plan.t != last
            last = plan.t
        writer.join(timeout=30)
        assert writer.exitcode == 0
        assert seen > 100, f"only {seen} distinct plans read"  # it did read while the writer wrote
        del slot
    finally:
        shm.close()
        shm.unlink()


class _LatePlanner:
    """A planner whose one plan arrives after it was due."""

    def __init__(self, plan: Plan, arrives: float) -> None:
        self.plan, self.arrives, self.states, self.seen = plan, arrives, [], False

    def publish_state(self, t: float, state, command) -> None:
        self.states.append((t, list(state), command))

    def latest(self, now: float) -> Plan | None:
        if now < self.arrives:
            return None
        if not self.seen:  # first seen now, as PlanSlot.latest records it
            self.plan.arrived, self.seen = now, True
        return self.plan

    def was_late(self, plan: Plan) -> bool:
        return plan.arrived > plan.ready + 1e-3


def test_a_plan_is_flown_at_its_time_late_when_it_comes_late_and_the_safe_law_without_one():
    scenario = load_scenario("vehicle", overrides=NMPC)
    ctrl, ref = scenario.build_controller(), [0.0] * 6
    state = [2.7, 0.0, math.pi / 2, 0.0, 0.0, 0.0]
    ctrl.plan(0.0, state)  # from the state predicted at 0.1 s, flown from then
    plan, h = ctrl.pending, ctrl.params.interval
    assert plan.t == plan.ready == pytest.approx(0.1)
    fresh = scenario.build_controller()
    fresh.planner = _LatePlanner(plan, arrives=0.35)
    for t in (0.0, 0.2, 0.349):  # nothing yet: no thrust, rudder centred
        assert fresh.step(t, state, ref)[:2] == (0.0, 0.0)
    assert fresh.fallback_ticks == 3
    for t in (0.35, 0.45, 0.7):  # arrived 0.25 s late: flown at the interval its time falls in
        j = int((t - plan.t) / h + 1e-9)
        expected = ctrl.limits.apply(float(plan.U[0, j]), float(plan.U[1, j]))[:2]
        assert fresh.step(t, state, ref)[:2] == expected
    assert fresh.late_plans == 1 and fresh.plans_flown == 1
    assert [s[0] for s in fresh.planner.states] == [0.0, 0.2, 0.349, 0.35, 0.45, 0.7]  # each tick's, for the planner
    assert fresh.age_max == pytest.approx(0.6)
    assert fresh.step(plan.t + ctrl.params.horizon, state, ref)[:2] == (0.0, 0.0)  # older than the horizon
    assert fresh.fallback_ticks == 4


def test_the_simulated_clock_models_the_budget_and_gives_the_same_log_every_run(tmp_path):
    scenario = load_scenario("vehicle", overrides={**NMPC, "duration": 4.0})
    runs = [run_cosim(scenario, tmp_path / f"{i}.mcap") for i in range(2)]
    ticks = [read_run(r.log_path).ticks for r in runs]
    assert all(r.status == "completed" for r in runs)
    for name in ("x", "y", "thrust", "delta"):
        assert np.array_equal(ticks[0][name], ticks[1][name]), name
    r = runs[0].result
    assert r["nmpc_plan_budget_s"] == 0.1 and r["nmpc_late_plans"] == 0 and r["nmpc_plans_flown"] == 20
    assert r["nmpc_fallback_ticks"] == 100  # the first plan is flown from 0.1 s
    first = ticks[0]["thrust"][:100]
    assert (first == 0.0).all() and ticks[0]["thrust"][100] > 0.0
    out = subprocess.run([sys.executable, "-m", "controller_runtime.cli", "replay", str(runs[0].log_path), "--verify"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and "4000 ticks reproduced bit for bit" in out.stdout, out.stdout + out.stderr
    assert "budget 0.1 s" in out.stdout


@pytest.mark.slow
def test_on_the_wall_clock_the_solves_run_beside_the_loop(tmp_path):
    """acv sim --realtime with the NMPC at 1 kHz: the solves in the planner process, none in the
    control task (its longest tick far below one solve), the plans flown. How well it tracks
    depends on how much CPU the planner gets: bench/planner.py measures it, not this test."""
    scenario = load_scenario("vehicle", overrides={**NMPC, "duration": 6.0, "controller.plan_budget": 0.15})
    run = run_cosim(scenario, tmp_path / "wall.mcap", realtime=True)
    assert run.status == "completed", run.message
    r = run.result
    # how many solves there are is the CPU's: at nice 19 beside two busy test workers the planner gets
    # about 1.5 % of a CPU (CFS weight 15 against 1024), and 2 solves in 6 s were seen; the first plan
    # is solved before the loop starts and flown
    assert r["nmpc_solves"] >= 1 and r["nmpc_plans_flown"] >= 1, r
    assert r["nmpc_solve_mean_us"] > 5_000  # the solves are the planner's, tens of milliseconds each
    controller = read_run(run.log_path).ticks["compute_us"]
    assert controller.max() < 20_000, f"a control tick took {controller.max() / 1e3:.1f} ms: it waited for a solve"
    assert "nmpc" not in r["overruns"]  # no planner task in the loop's table
