"""The executive's timekeeping on a fake clock, where a stall, a slow task and a stop happen
exactly when the test says: a stall of N periods gives N missed periods, one skip and no burst;
budget overruns and whole-cycle overruns are counted apart; the tick ring keeps order through
wrap-around and says when it is full; a wall-clock run drops rows instead of waiting."""

from __future__ import annotations

import pytest

from controller_runtime.log.tick_ring import TickRing
from controller_runtime.runtime import executive as ex
from controller_runtime.runtime.executive import Executive, LatencyHistogram, Task

PERIOD_NS = 1_000_000  # 1 kHz


class FakeClock:
    """Time moves only when a task says it took time, or when the loop waits for a deadline."""

    realtime = True

    def __init__(self) -> None:
        self.now = 0

    def start(self, period_ns: int) -> None:
        self.now = 0

    def wait(self, deadline_ns: int) -> int:
        self.now = max(self.now, deadline_ns)
        return self.now - deadline_ns

    def now_ns(self) -> int:
        return self.now


@pytest.fixture
def clock(monkeypatch) -> FakeClock:
    c = FakeClock()
    monkeypatch.setattr(ex, "_now_ns", lambda: c.now)  # task compute times on the same fake clock
    return c


def _recorder(clock: FakeClock, costs: dict[int, int] | None = None):
    """A task that records (cycle, clock time at its start) and takes costs[cycle] ns."""
    seen: list[tuple[int, int]] = []

    def fn(k: int) -> None:
        seen.append((k, clock.now))
        clock.now += (costs or {}).get(k, 10_000)

    return fn, seen


@pytest.mark.parametrize("stall_periods", [1, 3, 10])
def test_a_stall_of_n_periods_drops_n_periods_once_without_a_burst(clock, stall_periods):
    late = stall_periods * PERIOD_NS + 500_000  # cycle 21 starts N.5 periods late: cycle 20 took N + 1.5 periods
    fn, seen = _recorder(clock, {20: PERIOD_NS + late})
    skips = []
    e = Executive(1e-3, [Task("t", fn)], clock, on_skip=lambda k, missed, late: skips.append((k, missed, late)))
    ran = e.run(100)
    assert e.stats.missed == stall_periods and e.stats.skips == 1
    assert ran == 100 - stall_periods == e.stats.cycles
    assert skips == [(21 + stall_periods, stall_periods, late)]
    ks = [k for k, _ in seen]
    assert ks == [*range(21), *range(21 + stall_periods, 100)]  # the dropped cycles never run
    starts = dict(seen)
    after = [starts[k] - k * PERIOD_NS for k in range(22 + stall_periods, 100)]
    assert after == [0] * len(after)  # back on the period at once: no catch-up burst


def test_a_start_ten_and_a_half_periods_late_counts_ten_missed_not_fifty(clock):
    fn, _ = _recorder(clock, {5: 11_500_000})
    e = Executive(1e-3, [Task("t", fn)], clock)
    e.run(1000)
    assert (e.stats.missed, e.stats.skips) == (10, 1)
    assert e.stats.histogram.max_ns == 10_500_000  # the skip's lateness is the one recorded


def test_lateness_within_a_period_builds_up_until_one_period_is_dropped(clock):
    fn, _ = _recorder(clock, {k: 1_400_000 for k in range(10, 15)})  # 0.4 ms over, five cycles in a row
    e = Executive(1e-3, [Task("t", fn, budget_us=1000.0)], clock)
    e.run(50)
    s = e.stats
    # cycles 11 and 12 start 0.4 and 0.8 ms late, 13 would be 1.2 ms late: it is dropped and 14 runs
    assert (s.missed, s.skips) == (1, 1)
    assert e.tasks[0].overruns == 4 == s.cycle_overruns  # 10, 11, 12 and 14 ran slow
    assert s.histogram.percentile_us(100) == pytest.approx(1200.0)


def test_budget_overruns_and_cycle_overruns_are_counted_apart(clock):
    a, _ = _recorder(clock, {k: 600_000 for k in range(0, 100, 10)})
    b, _ = _recorder(clock, {k: 600_000 for k in range(0, 100, 10)})
    c, _ = _recorder(clock, {7: 300_000})
    e = Executive(1e-3, [Task("a", a, budget_us=700.0), Task("b", b, budget_us=700.0),
                         Task("c", c, budget_us=200.0)], clock)
    e.run(100)
    assert [t.overruns for t in e.tasks] == [0, 0, 1]  # each of a and b stays within its own budget
    assert e.stats.cycle_overruns == 10  # but together they take 1.2 ms of a 1 ms period, every 10th cycle
    assert e.tasks[2].compute_ns_max == 300_000


def test_a_divided_task_runs_at_the_first_cycle_at_or_after_its_due_one(clock):
    fast, _ = _recorder(clock, {13: 2_200_000})  # cycle 14 is dropped; the slow task's 16 is not
    slow, slow_seen = _recorder(clock)
    e = Executive(1e-3, [Task("fast", fast), Task("slow", slow, divider=4)], clock)
    e.run(24)
    assert [k for k, _ in slow_seen] == [0, 4, 8, 12, 16, 20]
    fn2, _ = _recorder(clock, {11: 3_200_000})  # now 12 and 13 are dropped: the slow task's 12 runs at 14
    slow2, seen2 = _recorder(clock)
    e2 = Executive(1e-3, [Task("fast", fn2), Task("slow", slow2, divider=4)], clock)
    e2.run(24)
    assert [k for k, _ in seen2] == [0, 4, 8, 14, 16, 20]


def test_stop_ends_the_run_after_the_current_cycle(clock):
    seen = []
    e = Executive(1e-3, [Task("t", lambda k: (seen.append(k), k == 5 and e.stop()))], clock)
    assert e.run(100) == 6 and seen == list(range(6))


def test_an_exception_propagates_with_the_counters_updated(clock):
    def fail(k: int) -> None:
        if k == 7:
            raise RuntimeError("boom")

    e = Executive(1e-3, [Task("t", fail)], clock)
    with pytest.raises(RuntimeError, match="boom"):
        e.run(100)
    assert e.stats.cycles == 7 and e.cycle == 7


def test_lateness_histogram_percentiles_and_exact_maximum():
    h = LatencyHistogram()
    for us in [*[5] * 98, 250, 12_345]:
        h.add(us * 1000 + 300)
    assert h.percentile_us(50) == 6.0  # bins of 1 us: the upper edge of [5, 6)
    assert h.percentile_us(99) == 251.0
    assert h.max_ns / 1e3 == pytest.approx(12_345.3)
    assert h.percentile_us(100) == pytest.approx(12_345.3)  # never above the exact maximum
    assert LatencyHistogram().percentile_us(99) == 0.0


def test_the_ring_keeps_order_through_wrap_around_and_refuses_when_full():
    ring = TickRing(3, capacity=4)
    try:
        assert all(ring.push([float(i), 0.0, -float(i)]) for i in range(4))
        assert not ring.push([99.0, 0.0, 0.0])  # a whole ring behind: nothing written
        assert ring.pop_all()[:, 0].tolist() == [0.0, 1.0, 2.0, 3.0]
        for batch in ([4, 5, 6], [7, 8, 9]):  # slots 0-2, then 3, 0, 1: across the end of the buffer
            assert all(ring.push([float(i), 0.0, -float(i)]) for i in batch)
            rows = ring.pop_all()
            assert rows[:, 0].tolist() == batch and rows[:, 2].tolist() == [-float(i) for i in batch]
        assert ring.pending() == 0 and ring.pop_all().shape == (0, 3)
    finally:
        ring.release()


def test_a_wall_clock_run_drops_and_counts_rows_a_full_ring_cannot_take(tmp_path):
    from controller_runtime.log.writer import LogSpec, RunLog

    log = RunLog(LogSpec(path=tmp_path / "drop.mcap", start_ns=0, metadata={}), realtime=True)
    real = log.ring
    log.ring = TickRing(log.width, capacity=2)  # nobody drains this one
    try:
        for _ in range(5):
            log.push()  # never waits: a paced loop keeps its period
        assert log.dropped == 3
    finally:
        log.ring.release()
        log.ring = real
        log.close()


def _stalled_run(monkeypatch, path, scenario: str, cycle: int, stall_s: float, fmu: str):
    """run_cosim of `scenario` (2 s) on the wall clock, the process really asleep `stall_s` as
    the loop waits for cycle `cycle`."""
    import time

    from controller_runtime.runtime import cosim
    from controller_runtime.scenario import load_scenario, with_overrides

    class StallingClock(ex.WallClock):
        def wait(self, deadline_ns: int) -> int:
            if deadline_ns == cycle * PERIOD_NS:
                time.sleep(stall_s)
            return super().wait(deadline_ns)

    monkeypatch.setattr(cosim, "WallClock", StallingClock)
    return cosim.run_cosim(with_overrides(load_scenario(scenario), duration=2.0), path, realtime=True, fmu_path=fmu)


def test_a_divergence_after_a_real_stall_says_the_deadlines_were_missed(tmp_path, monkeypatch, fmu3):
    """The paper's scenario, paced on the wall clock, with the process really asleep 20 ms at cycle
    50: the plant goes on under the held command (about 1 kN in that transient), the loop diverges,
    and the message says the machine dropped periods, not only that a command went out of range."""
    from controller_runtime.log.reader import read_run

    result = _stalled_run(monkeypatch, tmp_path / "stall.mcap", "paper", 50, 0.020, fmu3)
    assert result.status == "diverged"
    assert "command thrust" in result.message
    assert "the wall clock dropped" in result.message
    assert "the machine did not keep the loop's deadlines" in result.message
    assert result.result["missed_cycles"] >= 19 and result.result["lateness_max_us"] >= 19_000
    assert read_run(tmp_path / "stall.mcap").complete


def test_the_vehicle_scenario_flies_through_a_half_second_stall(tmp_path, monkeypatch, fmu3):
    """The vehicle scenario, its commands within the actuator limits, asleep 500 ms at cycle 20:
    the periods are dropped and counted, and the run completes."""
    result = _stalled_run(monkeypatch, tmp_path / "stall.mcap", "vehicle", 20, 0.5, fmu3)
    assert result.status == "completed", result.message
    assert result.result["missed_cycles"] >= 499 and result.result["skips"] >= 1
