"""ROS benchmarks: ``~/plan`` round trip from another process, and cmd_vel timing.

Starts ``trailer_simulator`` and ``trailer_planner`` as separate processes (console
scripts, else ``python -m``) and measures from this process:

* the round trip of ``~/plan`` (request sent → response received, wall clock),
  median and p95 over ``--calls`` calls, each followed by ``~/cancel``; with the
  planner's own ``planning_time_s`` so that the ROS overhead is visible;
* the cmd_vel period at 100 Hz (wall clock, no simulated time): receipt-time
  intervals from the first moving command on, over ``--seconds`` s or the first plan's
  duration if shorter (a replan's zero-velocity hold included, the one zero command
  that starts the new plan left out), |interval − 10 ms| p50/p99/max, and the same for
  the header stamps;
* optionally (``--rates``) the final configuration error of the paper's Figure 1
  executed at several command rates, in lock-step simulated time.

For the round trip and the cmd_vel timing the simulator runs on its node clock (no
``/clock``) and steps every ``--simulator-step`` s (default 0.01: one step a command
period). Its default step, 1 ms, is for simulated time; it is a 1 kHz Python loop that
takes a good part of one of this machine's two cores from the planner: measured, the
round trip's planning went from 7.6 ms to 12.7 ms with it (``--simulator-step 0.001``).

Run it under ``scripts/ros_env.sh`` (own ROS domain), e.g.
``bash -c '. scripts/ros_env.sh && .venv/bin/python bench/bench_ros.py'``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import time
from typing import Callable, List

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', str(os.getpid() % 100 + 1))
_TMP = tempfile.mkdtemp(prefix='bench_ros_')
os.environ.setdefault('ROS_LOG_DIR', os.path.join(_TMP, 'log'))
os.environ.setdefault('ROS_HOME', os.path.join(_TMP, 'home'))

import rclpy  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import TwistStamped  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

FIGURE1 = [0.0, 0.0, 0.0, 0.0, math.pi / 4]
GOAL = [0.0, 1.0, 0.0, math.pi / 4, 3 * math.pi / 4]
NEAR_GOAL = [0.5, 0.2, 0.1, 0.2, 0.3]


def command(executable: str, module: str) -> List[str]:
    """Return the console script beside this interpreter, else ``python -m``."""
    script = Path(sys.executable).parent / executable
    return [str(script)] if script.exists() else [sys.executable, '-m', module]


class Pair:
    """Simulator and planner processes in one namespace, ended by id."""

    def __init__(self, ns: str, planner: List[str], simulator: List[str]) -> None:
        env = dict(os.environ)
        env['PYTHONPATH'] = os.pathsep.join(filter(None, [str(ROOT),
                                                          env.get('PYTHONPATH')]))
        self.logs = [open(os.path.join(_TMP, f'{n}.log'), 'w') for n in ('sim', 'plan')]
        self.children = [
            subprocess.Popen(command('trailer_simulator', 'trailer_planner_ros.simulator_node')
                             + ['--ros-args', '-r', f'__ns:={ns}'] + simulator,
                             env=env, stdout=self.logs[0], stderr=subprocess.STDOUT),
            subprocess.Popen(command('trailer_planner', 'trailer_planner_ros.planner_node')
                             + ['--ros-args', '-r', f'__ns:={ns}'] + planner,
                             env=env, stdout=self.logs[1], stderr=subprocess.STDOUT),
        ]

    def close(self) -> None:
        """Stop both processes (SIGINT, then SIGKILL) by id."""
        for child in self.children:
            if child.poll() is None:
                child.send_signal(signal.SIGINT)
        for child in self.children:
            try:
                child.wait(10)
            except subprocess.TimeoutExpired:
                child.kill()
                child.wait(5)
        for log in self.logs:
            log.close()


def params(values: dict) -> List[str]:
    """Return ``-p name:=value`` arguments for a dict of parameters."""
    out: List[str] = []
    for key, value in values.items():
        text = json.dumps(value) if isinstance(value, list) else str(value).lower() \
            if isinstance(value, bool) else str(value)
        out += ['-p', f'{key}:={text}']
    return out


def spin_until(executor, predicate: Callable[[], bool], timeout: float) -> bool:
    """Spin until ``predicate`` holds or ``timeout`` s pass."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        executor.spin_once(timeout_sec=0.01)
    return predicate()


def call(executor, client, timeout: float = 30.0):
    """Call a Trigger service; return the response (None on time-out)."""
    future = client.call_async(Trigger.Request())
    spin_until(executor, future.done, timeout)
    return future.result() if future.done() else None


def percentile(values, q) -> float:
    """Return the percentile q of values (nan when there are none)."""
    return float(np.percentile(values, q)) if len(values) else float('nan')


def first_plan(executor, plan, timeout: float = 30.0):
    """Call ``~/plan`` until the planner has a configuration (or ``timeout`` s pass).

    This process may hear the simulator before the planner does.
    """
    deadline = time.monotonic() + timeout
    response = call(executor, plan)
    while (response is not None and not response.success
           and 'NoConfiguration' in response.message and time.monotonic() < deadline):
        spin_until(executor, lambda: False, 0.2)
        response = call(executor, plan)
    return response


def round_trip(node, executor, calls: int, mode: str, step: float) -> dict:
    """Measure ``~/plan`` round trips (each followed by ``~/cancel``)."""
    ns = f'/bench_rt_{mode}'
    pair = Pair(ns, params({'goal': NEAR_GOAL, 'mode': mode}),
                params({'publish_clock': False, 'step': step}))
    try:
        plan = node.create_client(Trigger, f'{ns}/trailer_planner/plan')
        cancel = node.create_client(Trigger, f'{ns}/trailer_planner/cancel')
        configs: list = []
        node.create_subscription(JointState, f'{ns}/configuration', configs.append, 10)
        assert plan.wait_for_service(timeout_sec=30) and cancel.wait_for_service(30)
        assert spin_until(executor, lambda: bool(configs), 30)
        first_plan(executor, plan)  # warm-up
        call(executor, cancel)
        times, planning = [], []
        for _ in range(calls):
            started = time.perf_counter()
            response = call(executor, plan)
            times.append(time.perf_counter() - started)
            assert response is not None and response.success, response
            planning.append(json.loads(response.message)['planning_time_s'])
            call(executor, cancel)
        return {'mode': mode, 'calls': calls,
                'round_trip_ms': {'median': 1e3 * percentile(times, 50),
                                  'p95': 1e3 * percentile(times, 95)},
                'planning_time_ms': {'median': 1e3 * percentile(planning, 50),
                                     'p95': 1e3 * percentile(planning, 95)},
                'overhead_ms_median': 1e3 * (percentile(times, 50)
                                             - percentile(planning, 50))}
    finally:
        pair.close()


def jitter(node, executor, seconds: float, step: float) -> dict:
    """Measure cmd_vel periods at 100 Hz on the wall clock during a maneuver."""
    ns = '/bench_jitter'
    pair = Pair(ns, params({'goal': GOAL, 'use_sim_time': False, 'command_rate': 100.0}),
                params({'publish_clock': False, 'step': step,
                        'initial_configuration': FIGURE1}))
    try:
        plan = node.create_client(Trigger, f'{ns}/trailer_planner/plan')
        received: list = []

        def on_command(msg: TwistStamped) -> None:
            received.append((time.monotonic(), msg.header.stamp.sec * 1e9
                             + msg.header.stamp.nanosec, msg.twist.linear.x))

        node.create_subscription(TwistStamped, f'{ns}/cmd_vel', on_command, 100)
        configs: list = []
        watch = node.create_subscription(JointState, f'{ns}/configuration', configs.append, 10)
        assert plan.wait_for_service(timeout_sec=30)
        assert spin_until(executor, lambda: bool(configs), 30)
        # From here on this process only observes cmd_vel, as a consumer would.
        node.destroy_subscription(watch)
        response = first_plan(executor, plan)
        assert response is not None and response.success, response
        start = len(received)
        # For the first plan's duration from its first moving command: the plan's end
        # (the stop, the final correction's plan) is not a period of a maneuver.
        duration = float(json.loads(response.message)['duration'])
        seconds = min(seconds, duration)
        spin_until(executor, lambda: False, seconds)
        # From the first moving command on, every command: a replan's hold publishes
        # zero velocity on the same timer, and those periods count like any other. A
        # new plan starts with one zero command from the planning thread, stamped at
        # (within a microsecond of) the hold's last grid point: not a period of the
        # timer, so a message stamped within half a period of the last one kept is left
        # out.
        first = next((k for k in range(start, len(received)) if received[k][2] != 0.0),
                     len(received))
        moving: list = []
        for r in received[first:]:
            if not moving or r[1] > moving[-1][1] + 5e6:
                moving.append(r)
        if moving:
            end = moving[0][1] + (duration - 0.05) * 1e9
            moving = [r for r in moving if r[1] <= end]
        arrival = np.diff([r[0] for r in moving]) * 1e3
        stamps = np.diff([r[1] for r in moving]) * 1e-6
        deviation = np.abs(arrival - 10.0)
        return {'rate_hz': 100.0, 'seconds': seconds, 'messages': len(moving),
                'period_ms_median': percentile(arrival, 50),
                'jitter_ms': {'p50': percentile(deviation, 50), 'p99': percentile(deviation, 99),
                              'max': float(np.max(deviation)) if len(deviation) else math.nan},
                'stamp_period_ms': sorted({round(float(s), 3) for s in stamps})[:5],
                'missed_periods': int(np.sum(np.round(stamps / 10.0) > 1))}
    finally:
        pair.close()


def rate_errors(node, executor, rates: List[float]) -> list:
    """Measure the final error of Figure 1 at each command rate (lock-step time).

    Each rate runs twice: without final corrections (``goal_tolerance`` 0: the error
    of one closed-loop pass) and with the default ``goal_tolerance``.
    """
    out = []
    for rate, tolerance in [(r, t) for r in rates for t in (0.0, 1e-4)]:
        ns = f'/bench_rate_{int(rate)}_{int(tolerance > 0)}'
        pair = Pair(ns, params({'goal': GOAL, 'use_sim_time': True, 'command_rate': rate,
                                'stale_timeout': 2.0, 'goal_tolerance': tolerance}),
                    params({'initial_configuration': FIGURE1, 'real_time_factor': 20.0,
                            'lockstep_period': 1.0 / rate}))
        try:
            plan = node.create_client(Trigger, f'{ns}/trailer_planner/plan')
            configs: list = []
            commands: list = []
            node.create_subscription(JointState, f'{ns}/configuration', configs.append, 10)
            node.create_subscription(TwistStamped, f'{ns}/cmd_vel', commands.append, 100)
            assert plan.wait_for_service(timeout_sec=30)
            assert spin_until(executor, lambda: bool(configs), 30)
            response = first_plan(executor, plan)
            assert response is not None and response.success, response
            duration = json.loads(response.message)['duration']

            def stamp(msg) -> float:
                return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9

            status: list = []
            node.create_subscription(DiagnosticArray, f'{ns}/status', status.append, 10)

            def finished() -> bool:
                return bool(status) and status[-1].status[0].message in ('done', 'failed') \
                    and bool(commands) and commands[-1].twist.linear.x == 0.0 \
                    and stamp(configs[-1]) > stamp(commands[-1]) + 0.05

            started = time.monotonic()
            spin_until(executor, finished, 20 * duration + 60)
            error = float(np.max(np.abs(np.array(configs[-1].position) - np.array(GOAL))))
            out.append({'rate_hz': rate, 'goal_tolerance': tolerance, 'final_error': error,
                        'first_plan_duration_s': duration,
                        'wall_s': time.monotonic() - started})
            print(f'  {rate:g} Hz, goal_tolerance {tolerance:g}: final error {error:.3g}',
                  file=sys.stderr, flush=True)
        finally:
            pair.close()
    return out


def main() -> int:
    """Run the benchmarks and print one JSON document."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--calls', type=int, default=50)
    parser.add_argument('--seconds', type=float, default=10.0)
    parser.add_argument('--rates', type=float, nargs='*', default=[])
    parser.add_argument('--modes', nargs='*', default=['minimal', 'gentle'])
    parser.add_argument('--simulator-step', type=float, default=0.01,
                        help='simulator step (s) for the round trip and the cmd_vel timing')
    args = parser.parse_args()
    rclpy.init()
    node = rclpy.create_node('bench_ros_client')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    results: dict = {'machine': {'cpus': os.cpu_count()},
                     'simulator_step_s': args.simulator_step}
    try:
        results['plan_round_trip'] = [
            round_trip(node, executor, args.calls, mode, args.simulator_step)
            for mode in args.modes]
        results['cmd_vel_timing'] = jitter(node, executor, args.seconds, args.simulator_step)
        if args.rates:
            results['final_error_by_rate'] = rate_errors(node, executor, args.rates)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    print(json.dumps(results, indent=2))
    return 0


if __name__ == '__main__':
    sys.exit(main())
