"""The two nodes as separate processes over DDS (console scripts or ``python -m``)."""

from __future__ import annotations

import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import time
from typing import Optional

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
import numpy as np
import pytest
from sensor_msgs.msg import JointState

from conftest import wait_until
from trailer_planner_ros import conversions as cv
from trailer_planner_ros.planning_process import DELAY_VARIABLE

pytestmark = pytest.mark.timeout(180)

ROOT = Path(__file__).resolve().parent.parent
GOAL = [0.5, 0.2, 0.1, 0.2, 0.3]


def command(executable: str, module: str) -> list:
    """Return the console script beside this interpreter, else ``python -m module``."""
    script = Path(sys.executable).parent / executable
    if script.exists():
        return [str(script)]
    return [sys.executable, '-m', module]


def environment(extra: Optional[dict] = None) -> dict:
    env = dict(os.environ, **(extra or {}))
    env['PYTHONPATH'] = os.pathsep.join(filter(None, [str(ROOT), env.get('PYTHONPATH')]))
    env['PYTHONUNBUFFERED'] = '1'
    return env


class Processes:
    """Child processes of one test, always ended (SIGINT, then SIGKILL) by id."""

    def __init__(self, tmp_path: Path) -> None:
        self.children: list = []
        self.tmp_path = tmp_path

    def start(self, executable: str, module: str, *ros_args: str,
              env: Optional[dict] = None) -> subprocess.Popen:
        log = open(self.tmp_path / f'{executable}_{len(self.children)}.log', 'w')
        child = subprocess.Popen(command(executable, module) + ['--ros-args', *ros_args],
                                 env=environment(env), stdout=log, stderr=subprocess.STDOUT,
                                 cwd=self.tmp_path)
        self.children.append((child, log))
        return child

    def output(self, child: subprocess.Popen) -> str:
        for c, log in self.children:
            if c is child:
                log.flush()
                return Path(log.name).read_text()
        return ''

    def stop(self, child: subprocess.Popen, timeout: float = 10.0) -> int:
        if child.poll() is None:
            child.send_signal(signal.SIGINT)
            try:
                child.wait(timeout)
            except subprocess.TimeoutExpired:
                child.kill()
                child.wait(5)
        return child.returncode

    def close(self) -> None:
        for child, log in self.children:
            self.stop(child)
            log.close()


@pytest.fixture
def processes(tmp_path):
    p = Processes(tmp_path)
    try:
        yield p
    finally:
        p.close()


def _plan_and_wait_until_done(harness, processes, planner, status: list, timeout: float
                              ) -> dict:
    """Call ~/plan until the planner process has a configuration; wait for 'done'.

    This process hearing the simulator does not mean the planner process does yet:
    until it does, ~/plan answers NoConfiguration (correctly); it is asked again,
    bounded. Returns the plan's summary.
    """
    ns = harness.namespace
    deadline = time.monotonic() + 30.0
    while True:
        response = harness.trigger(f'{ns}/trailer_planner/plan', timeout=timeout)
        if response.success or '"NoConfiguration"' not in response.message \
                or time.monotonic() > deadline:
            break
        time.sleep(0.2)
    assert response.success, response.message

    def state():
        return status[-1].status[0].message if status else ''

    assert wait_until(lambda: state() == 'executing', 30)
    assert wait_until(lambda: state() not in ('', 'executing'), 150), processes.output(planner)
    assert state() == 'done', processes.output(planner)
    return json.loads(response.message)


def _final_configuration(configurations: list, commands: list) -> np.ndarray:
    """Return the configuration measured after the last (zero) command took effect."""
    assert wait_until(lambda: commands and commands[-1].twist.linear.x == 0.0, 5)
    stop = cv.time_to_ns(commands[-1].header.stamp)
    assert wait_until(lambda: cv.time_to_ns(configurations[-1].header.stamp) > stop, 10)
    return np.array(configurations[-1].position)


def _start_simulator(processes, ns: str, start: list):
    """Start the simulator process in ``ns`` at ``start``, 10 times real time, lock-step."""
    return processes.start(
        'trailer_simulator', 'trailer_planner_ros.simulator_node', '-r', f'__ns:={ns}',
        '-p', f'initial_configuration:={json.dumps(start)}',
        '-p', 'real_time_factor:=10.0', '-p', 'lockstep_period:=0.01')


def test_nodes_as_processes_plan_and_execute(harness, processes):
    ns = harness.namespace
    status: list = harness.record(DiagnosticArray, f'{ns}/status', 50)
    configurations = harness.record(JointState, f'{ns}/configuration', 1000)
    commands = harness.record(TwistStamped, f'{ns}/cmd_vel', 1000)
    sim = _start_simulator(processes, ns, [0.0] * 5)
    planner = processes.start(
        'trailer_planner', 'trailer_planner_ros.planner_node', '-r', f'__ns:={ns}',
        '-p', 'use_sim_time:=true', '-p', f'goal:={json.dumps(GOAL)}',
        # Separate processes on a loaded 2-core CI machine: allow the simulator's
        # configuration stream to pause for longer than the 0.5 s default.
        '-p', 'stale_timeout:=3.0')
    assert wait_until(lambda: configurations, 30), processes.output(sim)
    summary = _plan_and_wait_until_done(harness, processes, planner, status, timeout=60)
    final = _final_configuration(configurations, commands)
    assert float(np.max(np.abs(final - np.array(GOAL)))) <= 1e-3
    assert summary['duration'] > 0
    assert processes.stop(planner) == 0, processes.output(planner)
    assert processes.stop(sim) == 0, processes.output(sim)


def test_refused_start_up_parameter_exits_with_its_reason(processes):
    planner = processes.start('trailer_planner', 'trailer_planner_ros.planner_node',
                              '-p', 'hitch_length:=-1.0')
    planner.wait(60)
    assert planner.returncode == 2
    assert 'hitch_length' in processes.output(planner)


def _values(status: list) -> dict:
    """Return the key/value pairs of the latest planner status (empty before one)."""
    return {kv.key: kv.value for kv in status[-1].status[0].values} if status else {}


def test_cancel_while_planning_as_processes_nothing_moves(harness, processes):
    """~/cancel while the planning worker is slowed down: no moving cmd_vel after it.

    The planner runs with the test-only planning delay (its worker sleeps before every
    call), so the plan is still being computed when ~/cancel arrives.
    """
    from std_srvs.srv import Trigger
    ns = harness.namespace
    status: list = harness.record(DiagnosticArray, f'{ns}/status', 50)
    commands = harness.record(TwistStamped, f'{ns}/cmd_vel', 5000)
    _start_simulator(processes, ns, [0.0] * 5)
    planner = processes.start(
        'trailer_planner', 'trailer_planner_ros.planner_node', '-r', f'__ns:={ns}',
        '-p', 'use_sim_time:=true', '-p', f'goal:={json.dumps(GOAL)}',
        '-p', 'stale_timeout:=3.0', env={DELAY_VARIABLE: '3.0'})
    # The planner has a configuration once its status shows a finite error to the goal.
    assert wait_until(lambda: _values(status).get('error_to_goal', 'nan') != 'nan', 60), \
        processes.output(planner)
    client = harness.client.create_client(Trigger, f'{ns}/trailer_planner/plan',
                                          callback_group=harness.group)
    assert client.wait_for_service(timeout_sec=30)
    pending = client.call_async(Trigger.Request())
    assert wait_until(lambda: _values(status).get('phase') == 'planning for ~/plan', 10)
    time.sleep(0.5)
    assert not pending.done(), pending.result()
    before = len(commands)
    cancel = harness.trigger(f'{ns}/trailer_planner/cancel', timeout=10)
    after = len(commands)
    assert cancel.success
    answer = json.loads(cancel.message)
    assert answer == {'state': 'idle', 'was_executing': False, 'was_planning': True,
                      'abandoned': '~/plan'}, answer
    assert wait_until(pending.done, 30), 'the abandoned ~/plan got no answer'
    refused = json.loads(pending.result().message)
    assert not pending.result().success and refused['error'] == 'Cancelled', refused
    # Long enough for the delayed plan to have been made and executed (10 x real time).
    time.sleep(6.0)
    assert len(commands) > before, 'no zero command after the cancel'
    moving = [c for c in commands if c.twist.linear.x or c.twist.angular.z]
    assert moving == [], f'{len(moving)} moving commands (none before the cancel answer)'
    assert _values(status).get('state') == 'idle'
    # The node still plans and moves on the next request (so the count above could fail).
    again = harness.trigger(f'{ns}/trailer_planner/plan', timeout=90)
    assert again.success, again.message
    assert wait_until(lambda: any(c.twist.linear.x for c in commands[after:]), 30)
    assert processes.stop(planner) == 0, processes.output(planner)


FIGURE_1 = ([0.0, 0.0, 0.0, 0.0, 0.7853981633974483],
            [0.0, 1.0, 0.0, 0.7853981633974483, 2.356194490192345])


def test_figure_1_reaches_its_goal_in_one_pass_as_processes(harness, processes):
    # The tracking law (core/tracking.py) in the node, against the simulator process:
    # goal_tolerance 0, so no correction plan; Figure 1 at 1 m/s, 1 rad/s, 100 Hz.
    ns = harness.namespace
    status: list = harness.record(DiagnosticArray, f'{ns}/status', 50)
    configurations = harness.record(JointState, f'{ns}/configuration', 1000)
    commands = harness.record(TwistStamped, f'{ns}/cmd_vel', 1000)
    start, goal = FIGURE_1
    sim = _start_simulator(processes, ns, start)
    planner = processes.start(
        'trailer_planner', 'trailer_planner_ros.planner_node', '-r', f'__ns:={ns}',
        '-p', 'use_sim_time:=true', '-p', f'goal:={json.dumps(goal)}',
        '-p', 'goal_tolerance:=0.0', '-p', 'stale_timeout:=3.0')
    assert wait_until(lambda: configurations, 30), processes.output(sim)
    _plan_and_wait_until_done(harness, processes, planner, status, timeout=120)
    final = _final_configuration(configurations, commands)
    angles = (final[2:] - np.array(goal[2:]) + np.pi) % (2 * np.pi) - np.pi
    error = max(float(np.max(np.abs(final[:2] - np.array(goal[:2])))),
                float(np.max(np.abs(angles))))
    assert error <= 1e-3, error
    assert processes.stop(planner) == 0, processes.output(planner)
    assert processes.stop(sim) == 0, processes.output(sim)
