"""The planning worker process: results, errors, crashes and hangs (no ROS)."""

from __future__ import annotations

import math
import os
import threading
import time

import numpy as np
import pytest

from trailer_planner_ros import planning_process
from trailer_planner_ros.core import ChartDomainError, UnreachableError, plan
from trailer_planner_ros.planning_process import (PlanningAborted, PlanningProcess,
                                                  PlanningProcessError)

pytestmark = pytest.mark.timeout(120)

START = [0.0, 0.0, 0.0, 0.0, math.pi / 4]
GOAL = [0.0, 1.0, 0.0, math.pi / 4, 3 * math.pi / 4]
HERE = os.path.dirname(os.path.abspath(__file__))


@pytest.fixture
def worker(monkeypatch):
    """Yield a worker that can also import this folder's helpers; close it after."""
    monkeypatch.setenv('PYTHONPATH', HERE)
    process = PlanningProcess()
    try:
        yield process
    finally:
        process.close()


def test_plan_from_the_worker_equals_the_plan_made_here(worker):
    here = plan(START, GOAL, mode='minimal', duration=1.0, time_limit=30.0)
    there = worker.run(plan, START, GOAL, mode='minimal', duration=1.0, time_limit=30.0)
    t = np.linspace(0.0, 1.0, 11)
    np.testing.assert_allclose(there.configuration(t), here.configuration(t), atol=1e-12)
    np.testing.assert_allclose(np.asarray(there.commands(t)), np.asarray(here.commands(t)),
                               atol=1e-9)
    assert there.configuration(1.0) == pytest.approx(GOAL, abs=1e-9)


def test_planning_errors_come_through_with_type_and_message(worker):
    with pytest.raises(UnreachableError, match='too short for the velocity limits'):
        worker.run(plan, START, GOAL, mode='gentle', duration=0.5, max_speed=1.0,
                   max_yaw_rate=1.0, time_limit=30.0)
    # the worker is still there for the next call
    assert worker.run(plan, START, GOAL, mode='minimal', duration=1.0,
                      time_limit=30.0).duration == 1.0


def test_chart_domain_error_keeps_its_joint_through_pickling():
    import pickle
    error = pickle.loads(pickle.dumps(ChartDomainError('at joint 2', joint=2)))
    assert isinstance(error, ChartDomainError) and error.joint == 2
    assert str(error) == 'at joint 2'


def test_a_dead_worker_is_reported_then_restarted(worker):
    import planning_helpers
    with pytest.raises(PlanningProcessError, match='died'):
        worker.run(planning_helpers.exit_now, time_limit=5.0)
    assert worker.run(planning_helpers.sleep_for, 0.0, time_limit=5.0) == 0.0


def test_a_hung_worker_is_ended_after_its_time_limit_and_grace(worker, monkeypatch):
    import planning_helpers
    monkeypatch.setattr(planning_process, 'GRACE', 0.5)
    assert worker.run(planning_helpers.sleep_for, 0.0, time_limit=0.1) == 0.0  # started
    with pytest.raises(PlanningProcessError, match=r'no answer within 0.1 s \+ 0.5 s'):
        worker.run(planning_helpers.sleep_for, 30.0, time_limit=0.1)
    assert worker.run(planning_helpers.sleep_for, 0.0, time_limit=5.0) == 0.0


def test_stdout_noise_in_the_worker_does_not_corrupt_replies(worker):
    import planning_helpers
    assert worker.run(planning_helpers.print_and_return, 7, time_limit=5.0) == 7
    assert worker.run(planning_helpers.print_and_return, 8, time_limit=5.0) == 8


def test_a_closed_worker_refuses_calls():
    process = PlanningProcess()
    process.close()
    with pytest.raises(PlanningProcessError, match='shut down'):
        process.run(plan, START, GOAL, duration=1.0, time_limit=1.0)


def test_the_worker_runs_one_blas_thread_unless_the_caller_chose(monkeypatch):
    import planning_helpers
    monkeypatch.setenv('PYTHONPATH', HERE)
    monkeypatch.delenv('OPENBLAS_NUM_THREADS', raising=False)
    monkeypatch.setenv('OMP_NUM_THREADS', '2')
    process = PlanningProcess()
    try:
        assert process.run(planning_helpers.environment_value, 'OPENBLAS_NUM_THREADS',
                           time_limit=5.0) == '1'
        assert process.run(planning_helpers.environment_value, 'OMP_NUM_THREADS',
                           time_limit=5.0) == '2'
    finally:
        process.close()


def _run_in_thread(worker, *args, **kwargs):
    """Start ``worker.run(*args, **kwargs)`` in a thread; return (thread, outcome list)."""
    outcome: list = []

    def call():
        try:
            outcome.append(('ok', worker.run(*args, **kwargs)))
        except Exception as exc:
            outcome.append(('error', exc))

    thread = threading.Thread(target=call, daemon=True)
    thread.start()
    return thread, outcome


def test_an_abandoned_call_raises_and_the_worker_stays(worker, monkeypatch, tmp_path):
    """abort() ends the running call in the same worker (its caches kept), not the next."""
    import planning_helpers
    # A loaded machine may take seconds to deliver the signal's answer: the worker is
    # only ended past ABORT_TIMEOUT, which this test is not about.
    monkeypatch.setattr(planning_process, 'ABORT_TIMEOUT', 60.0)
    assert worker.abort() is False  # nothing to abandon
    assert worker.run(planning_helpers.sleep_for, 0.0, time_limit=5.0) == 0.0
    pid = worker._process.pid
    started = tmp_path / 'started'
    thread, outcome = _run_in_thread(worker, planning_helpers.sleep_for, 60.0, time_limit=90.0,
                                     started=str(started))
    # The abort is sent once the function runs in the worker: one sent earlier abandons
    # the call before it starts, the case of the idle-abort test below.
    assert wait_for(started.exists, 30)
    assert worker.abort() is True
    thread.join(30)
    assert not thread.is_alive()
    kind, value = outcome[0]
    assert kind == 'error' and isinstance(value, PlanningAborted), outcome
    assert worker._process is not None and worker._process.pid == pid
    assert worker.run(planning_helpers.sleep_for, 0.0, time_limit=5.0) == 0.0


def test_a_worker_that_ignores_the_abort_is_ended_and_restarted(worker, monkeypatch,
                                                                tmp_path):
    import planning_helpers
    monkeypatch.setattr(planning_process, 'ABORT_TIMEOUT', 0.5)
    assert worker.run(planning_helpers.sleep_for, 0.0, time_limit=5.0) == 0.0
    pid = worker._process.pid
    started = tmp_path / 'started'
    thread, outcome = _run_in_thread(worker, planning_helpers.ignore_abort_for, 60.0,
                                     time_limit=90.0, started=str(started))
    # Only a function that runs can ignore the signal: one sent before it starts
    # abandons the call unrun, and the worker rightly stays.
    assert wait_for(started.exists, 30)
    assert worker.abort() is True
    thread.join(30)
    assert isinstance(outcome[0][1], PlanningAborted), outcome
    assert worker.run(planning_helpers.sleep_for, 0.0, time_limit=5.0) == 0.0
    assert worker._process.pid != pid


def test_the_test_delay_hook_holds_every_call_and_can_be_abandoned(monkeypatch):
    import planning_helpers
    monkeypatch.setenv('PYTHONPATH', HERE)
    monkeypatch.setenv(planning_process.DELAY_VARIABLE, '60')
    process = PlanningProcess()
    try:
        thread, outcome = _run_in_thread(process, planning_helpers.sleep_for, 0.0,
                                         time_limit=90.0)
        assert wait_for(lambda: process._busy, 10)
        time.sleep(1.0)
        assert not outcome, 'the call did not wait for the delay'
        process.abort()
        thread.join(30)
        assert isinstance(outcome[0][1], PlanningAborted), outcome
    finally:
        process.close()


def wait_for(predicate, timeout: float) -> bool:
    """Poll ``predicate`` every 10 ms for at most ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)
    return True


def test_an_abort_that_arrives_before_the_call_starts_abandons_that_call(worker):
    """SIGUSR1 between calls is kept: the next call ends unrun instead of running on."""
    import signal
    import planning_helpers
    assert worker.run(planning_helpers.sleep_for, 0.0, time_limit=5.0) == 0.0  # now idle
    process = worker._process

    def call(seconds: float):
        # The worker's own protocol, bypassing run(), which would run a call abandoned
        # by a signal it did not send once more.
        end = time.monotonic() + 60.0
        planning_process._write(process.stdin, ('planning_helpers', 'sleep_for', (seconds,),
                                                {'time_limit': 90.0}))
        return planning_process._read(process.stdout.fileno(), lambda: end)

    process.send_signal(signal.SIGUSR1)
    started = time.monotonic()
    status, value = call(60.0)
    assert status == 'error' and type(value).__name__ == 'PlanningAborted', value
    assert time.monotonic() - started < 30.0  # it did not sleep its minute
    assert call(0.0) == ('ok', 0.0)  # the abort was used up by that call
