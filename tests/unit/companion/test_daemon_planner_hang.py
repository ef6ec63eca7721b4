"""A hung planner stops the watchdog and ends the run (exit 11, systemd restarts us); a
discarded plan resets the planner's warm start (FakeLink, injected time)."""

import threading
import types

import numpy as np

import companion.daemon as daemon_mod
from companion.config.mission import RateParams
from companion.daemon import PLANNER_HUNG_STEPS, exit_code
from companion.supervisor import State
from tests.unit.companion import test_daemon as td
from tests.unit.companion.planners import WrappedPlanner


class Notifier:
    def __init__(self):
        self.fed = []

    def ready(self, status=""):
        pass

    def watchdog(self, now_s):
        self.fed.append(now_s)

    def status(self, text):
        pass

    def stopping(self):
        pass


class StuckPlanner(WrappedPlanner):
    """Plans normally until stuck is set, then blocks until released."""

    def __init__(self, inner):
        super().__init__(inner)
        self.stuck, self.release = False, threading.Event()

    def plan(self, state, goal, field):
        if self.stuck:
            self.release.wait(30.0)
        return self.inner.plan(state, goal, field)


def test_hung_planner_stops_the_watchdog_and_ends_the_run():
    rig = td.Rig()
    planner = StuckPlanner(rig.daemon.planner)
    notifier = Notifier()
    d = rig.daemon
    d.planner, d.notifier = planner, notifier
    d._executor = daemon_mod.concurrent.futures.ThreadPoolExecutor(1)
    try:
        # the clock is injected but the planner thread is real: let each healthy step finish
        # before time moves on, so a slow first step on a busy machine is not an overrun
        for _ in range(100):
            dec = rig.step()
            if d._job is not None and d._job.future is not None:
                d._job.future.result(timeout=30.0)
            if dec.state is State.FLYING:
                break
        assert dec.state is State.FLYING, dec.state
        planner.stuck = True
        max_s = d.params.rates.planner_step_max_s
        # let the step start, then wait (in injected time) past the hang limit
        for _ in range(int(PLANNER_HUNG_STEPS * max_s / 0.05) + 10):
            rig.step()
            if d.planner_hung:
                break
        assert d.planner_hung
        n_fed = len(notifier.fed)
        for _ in range(5):
            rig.step()
        assert len(notifier.fed) == n_fed  # systemd's watchdog will fire
        # and run() leaves by itself with its own exit code
        clock = iter(np.arange(rig.clock.t, rig.clock.t + 100.0, 0.01))
        d.clock = lambda: float(next(clock))
        assert d.run(timeout_s=5.0) == "planner_hung"
        assert exit_code("planner_hung") == 11
    finally:
        planner.release.set()
        d._executor.shutdown(wait=True)


class CountingPlanner(WrappedPlanner):
    def __init__(self, inner, overrun_calls):
        super().__init__(inner)
        self.overrun_calls, self.calls, self.resets = overrun_calls, 0, 0
        self.shifts = []

    def shift(self, elapsed_s):
        self.shifts.append((self.calls, elapsed_s))
        self.inner.shift(elapsed_s)

    def reset(self):
        self.resets += 1
        self.inner.reset()

    def plan(self, state, goal, field):
        self.calls += 1
        if self.calls in self.overrun_calls:
            FAKE_PERF["t"] += 1.0  # this step took a second (planner_step_max_s 0.5)
        return self.inner.plan(state, goal, field)


FAKE_PERF = {"t": 0.0}


def test_overrun_plan_is_discarded_and_the_warm_start_reset(monkeypatch):
    monkeypatch.setattr(daemon_mod, "time", types.SimpleNamespace(
        perf_counter=lambda: FAKE_PERF["t"], monotonic=daemon_mod.time.monotonic,
        process_time=daemon_mod.time.process_time))
    rig = td.Rig()
    planner = CountingPlanner(rig.daemon.planner, overrun_calls={5})
    rig.daemon.planner = planner
    rig.run_until(lambda dec: planner.calls >= 8, max_s=5.0)
    assert rig.daemon.counters["planner_overrun"] == 1
    assert planner.resets == 1
    period_s = 1.0 / RateParams().planner_hz
    # no shift of the fresh warm start after the discarded step; otherwise one planner period
    # at most (never the two since the last accepted plan)
    assert 5 not in [calls for calls, _ in planner.shifts], planner.shifts
    assert all(e <= period_s + 1e-6 for _, e in planner.shifts), planner.shifts
