"""The worker pool: fair scheduling between owners, per-call budgets, queue time, faults."""

import os
import signal
import threading
import time

import numpy as np
import pytest

from pvfx_mcp.executor import FieldExecutor, FieldFailure, Outcome, compile_field
from pvfx_mcp.executor.budget import FieldBudget, FieldBudgetExceeded
from pvfx_mcp.executor import pool as pool_mod
from pvfx_mcp.executor.pool import default_pool_size
from pvfx_mcp.executor.scheduler import FairScheduler

from .conftest import synthetic_points

N = 20_000
# about 0.1-0.5 s of numpy per sample on a 2-core machine, however loaded (the tests measure, never assume)
SLOW = compile_field("def centers(t, xyz, ctx):\n    k = 0.0\n    for i in range(1500):\n"
                     "        k = k + np.sin(xyz[:, 0] + i).mean()\n    return xyz + t + 0.0 * k\n")
FAST = compile_field("def centers(t, xyz, ctx):\n    return xyz + t\n")


@pytest.fixture(scope="module")
def pool():
    with FieldExecutor(timeout_s=20.0, workers=2) as ex:
        xyz, rgb, alpha = synthetic_points(N)
        ex.evaluate(FAST, xyz, rgb, alpha, [0.0], 4.0, 7)  # start a worker
        yield ex


def _points():
    return synthetic_points(N)


def _busy(ex, deadline=30.0):
    t0 = time.monotonic()
    while not ex.busy_pids():
        assert time.monotonic() - t0 < deadline, "no worker became busy"
        time.sleep(0.01)
    return ex.busy_pids()


# ---- the scheduler alone ---------------------------------------------------------------

def test_scheduler_caps_each_owner_and_serves_the_least_used_first():
    s = FairScheduler(slots=2)
    assert s.per_owner == 1
    s.acquire("a")
    got = []

    def second_for_a():
        try:
            got.append(s.acquire("a", timeout=0.3))
        except TimeoutError:
            got.append("timed out")

    t = threading.Thread(target=second_for_a, daemon=True)
    t.start()
    t.join()
    assert got == ["timed out"]  # a second slot for "a" would leave none for anyone else
    assert s.acquire("b", timeout=1.0) < 0.5  # "b" finds the other slot free
    s.release("a", 5.0)  # "a" used 5 s
    s.release("b", 0.1)
    s.acquire("a")
    s.acquire("b")
    order = []
    waiters = [threading.Thread(target=lambda o=o: (s.acquire(o), order.append(o)), daemon=True) for o in ("a", "c")]
    for w in waiters:
        w.start()
    time.sleep(0.2)
    assert s.should_yield("b", pending_s=0.0) is True  # "c" (no usage yet) waits behind "b" (0.1 s)
    s.release("b", 0.0)
    time.sleep(0.2)
    assert order == ["c"]  # the quiet owner first, although "a" asked first
    s.release("a", 0.0)
    time.sleep(0.2)
    assert order == ["c", "a"]


def test_pool_is_sized_to_the_machine(monkeypatch):
    cpus = len(os.sched_getaffinity(0))
    assert 1 <= default_pool_size() <= min(cpus, 8)
    monkeypatch.setenv("PVFX_FIELD_WORKERS", "3")
    assert default_pool_size() == 3


# ---- budgets ---------------------------------------------------------------------------

def _per_sample_s(ex, prog, xyz=None, rgb=None, alpha=None) -> float:
    if xyz is None:
        xyz, rgb, alpha = _points()
    t0 = time.monotonic()
    ex.evaluate(prog, xyz, rgb, alpha, [0.0, 0.1], 4.0, 7, owner="probe")
    return (time.monotonic() - t0) / 2


def test_a_call_stops_at_its_budget_with_the_partial_result(pool):
    xyz, rgb, alpha = _points()
    per_sample = _per_sample_s(pool, SLOW)
    budget = max(0.5, 3.5 * per_sample)  # room for about three samples (more where a sample is quick)
    # asks for five budgets' worth, so the call cannot finish inside its budget even if the machine
    # gets several times quicker between the probe and the call (a fixed count did, on a quiet CI machine)
    times = [0.5 * i for i in range(max(9, int(5 * budget / per_sample) + 1))]
    with pool.scope("budget-test", budget_s=budget) as scope:
        t0 = time.monotonic()
        with pytest.raises(FieldBudgetExceeded) as info:
            pool.evaluate(SLOW, xyz, rgb, alpha, times, 4.0, 7)
        wall = time.monotonic() - t0
        e = info.value
        assert e.outcome is Outcome.TIMEOUT and f"budget of {budget:g} s" in str(e)
        assert e.times_done + e.times_missing == times and e.times_missing
        assert len(e.frames) == len(e.times_done)
        for t, fr in zip(e.times_done, e.frames):
            np.testing.assert_allclose(fr["centers"], xyz + np.float32(t), rtol=1e-6)
        assert scope.budget.exhausted and scope.budget.used_s <= budget + 0.4
        assert wall < budget + 2.0
        t1 = time.monotonic()
        with pytest.raises(FieldBudgetExceeded) as again:  # the rest of the call gets nothing more
            pool.evaluate(FAST, xyz, rgb, alpha, [0.0], 4.0, 7)
        assert again.value.frames == [] and time.monotonic() - t1 < 0.5
    assert scope.budget.report()["exhausted"] is True
    [fr] = pool.evaluate(FAST, xyz, rgb, alpha, [1.0], 4.0, 7)  # outside the scope: works (a fresh worker)
    np.testing.assert_allclose(fr["centers"], xyz + 1.0)


def test_waiting_for_a_worker_is_not_field_time(pool):
    xyz, rgb, alpha = _points()
    first = {}

    def slow_call():
        with pool.scope("same-session", budget_s=60.0):
            first["frames"] = pool.evaluate(SLOW, xyz, rgb, alpha, [0.0, 0.1], 4.0, 7)

    th = threading.Thread(target=slow_call)
    th.start()
    _busy(pool)
    with pool.scope("same-session", budget_s=60.0) as scope:  # the same owner: its one slot is taken
        pool.evaluate(FAST, xyz, rgb, alpha, [0.0], 4.0, 7)
    th.join()
    b = scope.budget
    assert b.queue_wait_s > 0.05 and b.used_s < b.queue_wait_s, b.report()
    assert len(first["frames"]) == 2


def test_a_slow_session_does_not_hold_up_another(pool):
    xyz, rgb, alpha = _points()
    done = {}

    def slow_session():
        with pool.scope("slow", budget_s=None):
            pool.evaluate(SLOW, xyz, rgb, alpha, [0.0, 0.5, 1.0, 1.5], 4.0, 7)
        done["slow"] = time.monotonic()

    th = threading.Thread(target=slow_session)
    th.start()
    _busy(pool)
    with pool.scope("fast", budget_s=20.0) as scope:
        for t in (0.0, 1.0, 2.0):
            pool.evaluate(FAST, xyz, rgb, alpha, [t], 4.0, 7)
    done["fast"] = time.monotonic()
    th.join()
    assert done["fast"] < done["slow"]  # served beside the slow field, not after it
    assert scope.budget.queue_wait_s < 0.5, scope.budget.report()


def test_killing_a_worker_mid_sample_is_a_clear_error_and_the_next_call_works(pool):
    xyz, rgb, alpha = _points()
    result = {}

    def victim():
        try:
            with pool.scope("victim", budget_s=None):
                pool.evaluate(SLOW, xyz, rgb, alpha, [0.0, 1.0, 2.0], 4.0, 7)
        except FieldFailure as e:
            result["error"] = e

    th = threading.Thread(target=victim)
    th.start()
    [pid] = _busy(pool)
    time.sleep(0.05)
    os.kill(pid, signal.SIGKILL)
    th.join(timeout=30)
    e = result["error"]
    assert "killed (signal 9" in e.message and "next call starts a fresh worker" in e.message
    assert e.t in (0.0, 1.0, 2.0)
    with pool.scope("victim", budget_s=None):
        [fr] = pool.evaluate(FAST, xyz, rgb, alpha, [0.5], 4.0, 7)
    np.testing.assert_allclose(fr["centers"], xyz + 0.5)
    assert pid not in pool.busy_pids()


def test_budgets_can_be_passed_explicitly(pool):
    xyz, rgb, alpha = _points()
    b = FieldBudget(30.0)
    # SLOW: field time is the worker's CPU time, which the kernel counts in ticks once RLIMIT_CPU is set, so a
    # sample of FAST may read 0
    pool.evaluate(SLOW, xyz, rgb, alpha, [0.0, 1.0], 4.0, 7, owner="explicit", budget=b)
    assert b.samples == 2 and 0.02 < b.used_s < 30.0 and not b.exhausted


def _nice_of(pid: int) -> int:
    with open(f"/proc/{pid}/stat") as f:
        return int(f.read().rsplit(")", 1)[1].split()[16])


def _autogroup_nice_of(pid: int) -> int | None:
    """The nice of the process's autogroup (what Linux weighs by default), None where there are none."""
    try:
        with open(f"/proc/{pid}/autogroup") as f:
            return int(f.read().split("nice")[1])
    except (OSError, IndexError, ValueError):
        return None


def test_a_slow_field_yields_the_cpu_and_a_quick_one_runs_at_the_server_priority(monkeypatch):
    """A sample past its first CPU seconds (pool.YIELD_AFTER_S; 0.05 here) runs below the server, in its
    process and in its autogroup (what Linux weighs by default). The next call of that field starts below
    it; a call of a quick field gets a worker at the server's priority (risen again, or where the system
    does not allow that, a fresh one)."""
    monkeypatch.setenv("PVFX_FIELD_YIELD_AFTER_S", "0.05")
    server_nice = os.getpriority(os.PRIO_PROCESS, 0)
    lowered = min(19, server_nice + pool_mod.YIELD_NICE)
    # four times the usual points: a SLOW sample on N takes 0.06 s on a fast machine, and the system counts CPU
    # time in 10 ms ticks, so all four samples of a call could end before their clock read past 0.05
    xyz, rgb, alpha = synthetic_points(4 * N)

    def slow_call_on_a_thread(ex):
        t = threading.Thread(target=lambda: ex.evaluate(SLOW, xyz, rgb, alpha, [0.0, 0.5, 1.0, 1.5], 4.0, 7,
                                                        owner="slow"))
        t.start()
        return t, _busy(ex)[0]

    with FieldExecutor(timeout_s=20.0, workers=1) as ex:
        ex.evaluate(FAST, xyz, rgb, alpha, [0.0], 4.0, 7, owner="warm")
        t, pid = slow_call_on_a_thread(ex)
        try:
            t0 = time.monotonic()
            while _nice_of(pid) != lowered:
                assert t.is_alive(), "the call ended before its worker yielded"
                assert time.monotonic() - t0 < 20.0, f"nice {_nice_of(pid)}, not {lowered}"
                time.sleep(0.01)
            assert _autogroup_nice_of(pid) in (None, pool_mod.YIELD_NICE)
        finally:
            t.join()

        t, pid = slow_call_on_a_thread(ex)  # known to be slow now: below the server from its start
        try:
            assert _nice_of(pid) == lowered and _autogroup_nice_of(pid) in (None, pool_mod.YIELD_NICE)
        finally:
            t.join()

        [fr] = ex.evaluate(FAST, xyz, rgb, alpha, [0.5], 4.0, 7, owner="quick")
        np.testing.assert_allclose(fr["centers"], xyz + 0.5)
        [w] = [w for w in ex._idle if w is not None]
        assert not w.lowered and _nice_of(w.pid) == server_nice and _autogroup_nice_of(w.pid) in (None, 0)


def test_a_yielded_worker_that_still_progresses_is_not_stopped_on_the_backstop(monkeypatch):
    """A yielded sample that gets a twelfth of a core (as beside other sessions' renders) runs past the 4x
    wall-clock backstop and finishes; the backstop is for workers that make no progress at all."""
    monkeypatch.setenv("PVFX_FIELD_YIELD_AFTER_S", "0.001")
    with FieldExecutor(timeout_s=20.0, workers=1) as ex:
        n, per_sample = N, _per_sample_s(ex, SLOW)
        xyz, rgb, alpha = synthetic_points(n)
        for _ in range(10):  # points for about 0.5 s of CPU a sample (sin over more points than the cache holds
            # costs more than in proportion: at most twice as many at a step); steps until a measure is in
            # range (a fixed six steps once ended at 0.34 s on a busy machine)
            if 0.4 < per_sample < 0.7:
                break
            n = max(N, int(n * min(2.0, 0.5 / per_sample)))
            xyz, rgb, alpha = synthetic_points(n)
            per_sample = _per_sample_s(ex, SLOW, xyz, rgb, alpha)
    # (0.38 s a sample at a tenth of a core came to 3.8 s, short of the backstop: hence the narrower range
    # and the smaller share below)
    assert 0.4 < per_sample < 0.7, f"SLOW takes {per_sample:.2f} s a sample on {n} points"
    run_s = 0.02
    with FieldExecutor(timeout_s=1.0, workers=1) as ex:
        ex.evaluate(FAST, xyz, rgb, alpha, [0.0], 4.0, 7, owner="warm")
        for _ in range(3):
            t, got, pid = _slow_sample_on_a_thread(ex, (xyz, rgb, alpha), "trickle")
            try:
                while t.is_alive():  # runs 20 ms in 250: 5-9 s for the sample (the hard stop is at 16 s)
                    time.sleep(run_s)
                    os.kill(pid, signal.SIGSTOP)
                    time.sleep(0.25 - run_s)
                    os.kill(pid, signal.SIGCONT)
            except ProcessLookupError:  # killed: the assertions below say why
                pass
            t.join()
            assert "error" not in got, got.get("error")
            np.testing.assert_allclose(got["frames"][0]["centers"], xyz + np.float32(0.25), rtol=1e-6)
            if got["wall"] > 4.0:
                break
            # Done before the backstop, so nothing was shown: the machine sped up since the measure (this
            # one's speed moves 2-3x within minutes; once 2.3 s). Again, on half the share.
            run_s /= 2
        assert got["wall"] > 4.0, got["wall"]  # it did run past the backstop


# ---- field time is the worker's CPU time ------------------------------------------------

def _slow_sample_on_a_thread(ex, points, owner: str, budget=None):
    """One sample of SLOW started on a thread -> (the thread, what the call gave: ``frames`` or ``error``
    and its ``wall`` time, once it ends; the worker's pid)."""
    xyz, rgb, alpha = points
    got = {}

    def call():
        t0 = time.monotonic()
        try:
            got["frames"] = ex.evaluate(SLOW, xyz, rgb, alpha, [0.25], 4.0, 7, owner=owner, budget=budget)
        except FieldFailure as e:
            got["error"] = e
        got["wall"] = time.monotonic() - t0

    t = threading.Thread(target=call)
    t.start()
    [pid] = _busy(ex)
    return t, got, pid


def _slow_sample_stopped_for(ex, seconds: float | None, owner: str, budget=None) -> tuple[dict, int]:
    """One sample of SLOW on a thread while its worker is SIGSTOPped (it gets no CPU, as when other work on
    the machine starves it) and SIGCONTed after ``seconds`` (None: left stopped). Returns what the call gave
    (``frames`` or ``error``, and its ``wall`` time) and the worker's pid."""
    t, got, pid = _slow_sample_on_a_thread(ex, _points(), owner, budget)
    os.kill(pid, signal.SIGSTOP)
    if seconds is not None:
        time.sleep(seconds)
        os.kill(pid, signal.SIGCONT)
    t.join(timeout=30)
    return got, pid


def test_a_starved_worker_keeps_its_per_sample_limit():
    """A sample that waits 1.5 s for the CPU, past the 1 s limit on the wall clock, is neither stopped nor
    charged for the wait: a busy machine does not turn a valid field into a timeout."""
    xyz, rgb, alpha = _points()
    with FieldExecutor(timeout_s=1.0, workers=1) as ex:
        ex.evaluate(FAST, xyz, rgb, alpha, [0.0], 4.0, 7, owner="warm")  # start the worker
        per_sample = _per_sample_s(ex, SLOW)
        assert per_sample < 0.8, f"SLOW takes {per_sample:.2f} s a sample here: too close to the 1 s limit"
        budget = FieldBudget(30.0)
        got, pid = _slow_sample_stopped_for(ex, 1.5, "starved", budget)
        assert "error" not in got, got.get("error")
        np.testing.assert_allclose(got["frames"][0]["centers"], xyz + np.float32(0.25), rtol=1e-6)
        assert got["wall"] > 1.5
        assert budget.used_s < got["wall"] - 1.0, (budget.used_s, got["wall"])  # the 1.5 s stopped are not field time
        assert ex.last_killed_pid != pid  # not killed


def test_a_worker_that_makes_no_progress_is_stopped_on_the_wall_clock_backstop():
    xyz, rgb, alpha = _points()
    with FieldExecutor(timeout_s=1.0, workers=1) as ex:
        ex.evaluate(FAST, xyz, rgb, alpha, [0.0], 4.0, 7, owner="warm")
        got, pid = _slow_sample_stopped_for(ex, None, "stuck")
        e = got["error"]
        assert e.outcome is Outcome.TIMEOUT and "longer than 1 s" in e.message
        assert "s on the wall clock" in e.message  # says why a field under its CPU limit was stopped
        assert 3.5 < got["wall"] < 8.0, got["wall"]  # four times the limit, on the wall clock
        assert ex.last_killed_pid == pid
        [fr] = ex.evaluate(FAST, xyz, rgb, alpha, [0.5], 4.0, 7, owner="stuck")  # a fresh worker takes over
        np.testing.assert_allclose(fr["centers"], xyz + 0.5)
