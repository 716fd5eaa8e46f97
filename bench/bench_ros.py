"""ROS benchmarks: ~/plan round trip, cmd_vel timing, final error, cancel, idle CPU.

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
* optionally (``--rates``) first the node's sampled loop on the paper's Figure 1 in the
  core alone (:func:`trailer_planner_ros.core.simulate_tracking`, exact model), the
  paper's closed loop against the re-anchoring law, at each rate; then the final
  configuration error of Figure 1 (gentle, at 1 m/s and 1 rad/s) executed by the two
  nodes at these command rates, in lock-step simulated time: one pass
  (``goal_tolerance`` 0) and with the default final corrections, their number, how long
  the vehicle moved, and how far the last trailer's axle went from the goal after the
  first plan's duration (during the corrections);
* optionally (``--real-time``) the same at 100 Hz in real time: the simulator's
  defaults (its /clock at real_time_factor 1, 1 ms step, 50 ms measurement delay),
  also the error at the plan's duration + 3 s;
* optionally (``--cancel-trials``) ~/cancel sent 1 s after ~/plan while the planning
  worker is held back by the test-only planning delay (3 s): the moving cmd_vel
  messages received after the cancel's answer (for 6 s), which should be none;
* optionally (``--idle-seconds``) the CPU time of both nodes, idle with no goal (the
  simulator with its defaults), as a percentage of one core.

For the round trip and the cmd_vel timing the simulator runs on its node clock (no
``/clock``) and steps every ``--simulator-step`` s (default 0.01: one step a command
period). Its default step, 1 ms, is for simulated time; it is a 1 kHz Python loop that
takes a good part of one of this machine's two cores from the planner.

Run it under ``scripts/ros_env.sh`` (own ROS domain), e.g.
``bash -c '. scripts/ros_env.sh && .venv/bin/python bench/bench_ros.py --rates 20 50 100
200 --real-time --cancel-trials 3 --idle-seconds 10'``; it writes its tables with their
report to ``bench/results/bench_ros.json``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import time
from typing import Callable, List, Optional

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / 'bench'))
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

import report  # noqa: E402  (bench/report.py)
from trailer_planner_ros.planning_process import DELAY_VARIABLE  # noqa: E402

FIGURE1 = [0.0, 0.0, 0.0, 0.0, math.pi / 4]
GOAL = [0.0, 1.0, 0.0, math.pi / 4, 3 * math.pi / 4]
NEAR_GOAL = [0.5, 0.2, 0.1, 0.2, 0.3]


def command(executable: str, module: str) -> List[str]:
    """Return the console script beside this interpreter, else ``python -m``."""
    script = Path(sys.executable).parent / executable
    return [str(script)] if script.exists() else [sys.executable, '-m', module]


class Pair:
    """Simulator and planner processes in one namespace, ended by id."""

    def __init__(self, ns: str, planner: List[str], simulator: List[str],
                 env: Optional[dict] = None) -> None:
        env = dict(os.environ, **(env or {}))
        env['PYTHONPATH'] = os.pathsep.join(filter(None, [str(ROOT),
                                                          env.get('PYTHONPATH')]))
        self.logs = [open(os.path.join(_TMP, f'{ns.strip("/")}_{n}.log'), 'w')
                     for n in ('sim', 'plan')]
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


def _stamp(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def _log_figures(path: str) -> dict:
    """Read the planner's last 'maneuver done' line: final error and corrections."""
    found: dict = {}
    with open(path, encoding='utf-8', errors='replace') as handle:
        for line in handle:
            match = re.search(r'maneuver done: measured final error (\S+) \(m, rad\) after '
                              r'(\d+) replans \((\d+) final corrections\)', line)
            if match:
                found = {'logged_final_error': float(match.group(1)),
                         'replans': int(match.group(2)),
                         'corrections': int(match.group(3))}
    return found


def figure_1(node, executor, ns: str, planner: dict, simulator: dict,
             timeout_factor: float) -> dict:
    """Execute Figure 1 once and measure its end (see :func:`rate_errors`).

    Returns the final error, the time from the first moving command to the last one
    (the node's clock: simulated time), the error at the plan's duration + 3 s after
    the first moving command, the corrections and replans the planner logged, and the
    largest distance of the last trailer's axle (x, y) from the goal's after the first
    plan's duration (during the corrections).
    """
    pair = Pair(ns, params(dict({'goal': GOAL, 'use_sim_time': True}, **planner)),
                params(dict({'initial_configuration': FIGURE1}, **simulator)))
    try:
        plan = node.create_client(Trigger, f'{ns}/trailer_planner/plan')
        configs: list = []
        commands: list = []
        status: list = []
        node.create_subscription(JointState, f'{ns}/configuration', configs.append, 100)
        node.create_subscription(TwistStamped, f'{ns}/cmd_vel', commands.append, 100)
        node.create_subscription(DiagnosticArray, f'{ns}/status', status.append, 10)
        node.create_subscription(DiagnosticArray, '/diagnostics',
                                 lambda msg: status.append(msg) if any(
                                     ns in s.name for s in msg.status) else None, 10)
        assert plan.wait_for_service(timeout_sec=30)
        assert spin_until(executor, lambda: bool(configs), 30)
        response = first_plan(executor, plan)
        assert response is not None and response.success, response
        duration = float(json.loads(response.message)['duration'])

        def state() -> str:
            for msg in reversed(status):
                for entry in msg.status:
                    if 'execution' in entry.name or entry.message in ('done', 'failed'):
                        return entry.message
            return ''

        def finished() -> bool:
            return state() in ('done', 'failed') and bool(commands) \
                and commands[-1].twist.linear.x == 0.0 \
                and _stamp(configs[-1]) > _stamp(commands[-1]) + 0.05

        started = time.monotonic()
        spin_until(executor, finished, timeout_factor * duration + 60)
        moving = [c for c in commands if c.twist.linear.x or c.twist.angular.z]
        t0 = _stamp(moving[0]) if moving else math.nan
        goal = np.array(GOAL)

        def error(msg) -> float:
            return float(np.max(np.abs(np.array(msg.position) - goal)))

        by = [c for c in configs if _stamp(c) <= t0 + duration + 3.0]
        late = [c for c in configs if _stamp(c) > t0 + duration]
        axle = max((float(np.hypot(*(np.array(c.position[:2]) - goal[:2]))) for c in late),
                   default=math.nan)
        out = {'final_error': error(configs[-1]), 'first_plan_duration_s': duration,
               'state': state(),
               'moving_s': (_stamp(moving[-1]) - t0) if moving else math.nan,
               'error_at_duration_plus_3s': error(by[-1]) if by else math.nan,
               'axle_from_goal_after_first_plan_m': axle,
               'wall_s': time.monotonic() - started}
    finally:
        pair.close()
    out.update(_log_figures(pair.logs[1].name))
    return out


def rate_errors(node, executor, rates: List[float]) -> list:
    """Measure the final error of Figure 1 at each command rate (lock-step time).

    Each rate runs twice: without final corrections (``goal_tolerance`` 0: the error
    of one closed-loop pass) and with the default ``goal_tolerance``.
    """
    out = []
    for rate, tolerance in [(r, t) for r in rates for t in (0.0, 1e-4)]:
        ns = f'/bench_rate_{int(rate)}_{int(tolerance > 0)}'
        row = figure_1(node, executor, ns,
                       {'command_rate': rate, 'stale_timeout': 2.0,
                        'goal_tolerance': tolerance},
                       {'real_time_factor': 20.0, 'lockstep_period': 1.0 / rate}, 20)
        row.update({'rate_hz': rate, 'goal_tolerance': tolerance})
        out.append(row)
        print(f'  {rate:g} Hz, goal_tolerance {tolerance:g}: final error '
              f'{row["final_error"]:.3g}', file=sys.stderr, flush=True)
    return out


def real_time(node, executor) -> list:
    """Figure 1 at 100 Hz in real time (the simulator's clock at real_time_factor 1).

    Once with ``goal_tolerance`` 0 (one pass) and once with the node's defaults.
    """
    out = []
    for tolerance in (0.0, None):
        planner = {'command_rate': 100.0}
        if tolerance is not None:
            planner['goal_tolerance'] = tolerance
        row = figure_1(node, executor, f'/bench_real_{int(tolerance is None)}', planner,
                       {}, 3)
        row['goal_tolerance'] = 'default' if tolerance is None else tolerance
        out.append(row)
        print(f'  real time, goal_tolerance {row["goal_tolerance"]}: final error '
              f'{row["final_error"]:.3g}', file=sys.stderr, flush=True)
    return out


def cancel_while_planning(node, executor, trials: int, delay: float = 3.0) -> dict:
    """Count moving cmd_vel messages after ~/cancel answers, sent while planning.

    The planner runs with the test-only planning delay (its worker sleeps ``delay`` s
    before every call); ~/plan is called and, 1 s later, ~/cancel. Commands are
    counted for ``delay`` + 3 s after the cancel's answer.
    """
    ns = '/bench_cancel'
    pair = Pair(ns, params({'goal': NEAR_GOAL, 'use_sim_time': True}), params({}),
                env={DELAY_VARIABLE: str(delay)})
    try:
        plan = node.create_client(Trigger, f'{ns}/trailer_planner/plan')
        cancel = node.create_client(Trigger, f'{ns}/trailer_planner/cancel')
        commands: list = []
        configs: list = []
        node.create_subscription(TwistStamped, f'{ns}/cmd_vel', commands.append, 1000)
        node.create_subscription(JointState, f'{ns}/configuration', configs.append, 10)
        assert plan.wait_for_service(timeout_sec=30) and cancel.wait_for_service(30)
        assert spin_until(executor, lambda: bool(configs), 30)
        spin_until(executor, lambda: False, 2.0)  # the planner hears the simulator
        results = []
        for _ in range(trials):
            pending = plan.call_async(Trigger.Request())
            spin_until(executor, lambda: False, 1.0)
            answer = call(executor, cancel)
            after = len(commands)
            spin_until(executor, lambda: False, delay + 3.0)
            spin_until(executor, pending.done, 10.0)
            moving = [c for c in commands[after:] if c.twist.linear.x or c.twist.angular.z]
            reply = json.loads(pending.result().message) if pending.done() else {}
            results.append({'cancel_answer': json.loads(answer.message) if answer else None,
                            'plan_answer_error': reply.get('error'),
                            'moving_after_answer': len(moving)})
        return {'trials': trials, 'planning_delay_s': delay, 'results': results,
                'moving_after_answer_total': sum(r['moving_after_answer'] for r in results)}
    finally:
        pair.close()


def core_loop(rates: List[float]) -> list:
    """Run the node's sampled loop on Figure 1 in the core alone (no ROS), per rate.

    :func:`trailer_planner_ros.core.simulate_tracking` at the limits 1 m/s and 1 rad/s:
    the paper's closed loop on the planned controls and the re-anchoring law, each
    against the exact model; the final error and the largest deviation from the plan.
    """
    from trailer_planner_ros import core
    figure = core.plan(FIGURE1, GOAL, mode='gentle', max_speed=1.0, max_yaw_rate=1.0)
    out = []
    for rate in rates:
        row: dict = {'rate_hz': rate, 'plan_duration_s': float(figure.duration)}
        for name, anchored in (('paper', False), ('anchored', True)):
            started = time.process_time()
            try:
                run = core.simulate_tracking(figure, rate, anchored=anchored, max_speed=1.0,
                                             max_yaw_rate=1.0)
                row[name] = {'final_error': run.final_error,
                             'max_deviation': run.max_deviation,
                             'anchorings': run.anchorings, 'refusals': run.refusals}
            except core.ChartDomainError as exc:
                row[name] = {'final_error': math.inf, 'failure': str(exc)}
            row[name]['cpu_s'] = time.process_time() - started
        out.append(row)
    return out


def _cpu_seconds(pid: int) -> float:
    """Return the user + system CPU time of a process, s (from /proc)."""
    with open(f'/proc/{pid}/stat', encoding='ascii') as handle:
        fields = handle.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def idle_cpu(seconds: float) -> dict:
    """Measure both nodes' CPU while idle (simulator defaults, no goal), % of one core."""
    pair = Pair('/bench_idle', params({'use_sim_time': True}), params({}))
    try:
        time.sleep(5.0)  # start-up (imports, discovery) is not idle
        pids = [child.pid for child in pair.children]
        before = [_cpu_seconds(pid) for pid in pids]
        started = time.monotonic()
        time.sleep(seconds)
        elapsed = time.monotonic() - started
        after = [_cpu_seconds(pid) for pid in pids]
    finally:
        pair.close()
    share = [100.0 * (b - a) / elapsed for a, b in zip(before, after)]
    return {'seconds': elapsed, 'simulator_percent': share[0], 'planner_percent': share[1]}


def _g(value, digits: int = 2) -> str:
    """Format a figure with ``digits`` significant digits ('-' for NaN)."""
    return '-' if not isinstance(value, (int, float)) or math.isnan(value) \
        else f'{value:.{digits}g}'


def tables(results: dict) -> list:
    """Return the report's tables of whatever ``results`` holds."""
    out = []
    trips = results.get('plan_round_trip', [])
    if trips:
        out.append(report.table(
            f'~/plan round trip from another process (simulator step '
            f'{results["simulator_step_s"]:g} s)',
            ['mode', 'calls', 'round trip median (ms)', 'p95 (ms)', 'planning median (ms)',
             'p95 (ms)', 'overhead median (ms)'],
            [[r['mode'], r['calls'], f'{r["round_trip_ms"]["median"]:.1f}',
              f'{r["round_trip_ms"]["p95"]:.1f}', f'{r["planning_time_ms"]["median"]:.1f}',
              f'{r["planning_time_ms"]["p95"]:.1f}', f'{r["overhead_ms_median"]:.1f}']
             for r in trips]))
    timing = results.get('cmd_vel_timing')
    if timing:
        out.append(report.table(
            'cmd_vel at 100 Hz, wall clock, received in another process',
            ['messages', 'period median (ms)', 'jitter p50 (ms)', 'jitter p99 (ms)',
             'jitter max (ms)', 'missed periods'],
            [[timing['messages'], f'{timing["period_ms_median"]:.2f}',
              f'{timing["jitter_ms"]["p50"]:.2f}', f'{timing["jitter_ms"]["p99"]:.2f}',
              f'{timing["jitter_ms"]["max"]:.2f}', timing['missed_periods']]]))
    rates = results.get('final_error_by_rate', [])
    if rates:
        rows = []
        for rate in sorted({r['rate_hz'] for r in rates}):
            one = next((r for r in rates if r['rate_hz'] == rate
                        and r['goal_tolerance'] == 0.0), {})
            fixed = next((r for r in rates if r['rate_hz'] == rate
                          and r['goal_tolerance'] > 0.0), {})
            rows.append([f'{rate:g} Hz', _g(one.get('final_error')),
                         _g(fixed.get('final_error')), fixed.get('corrections', '-'),
                         _g(fixed.get('moving_s'), 3),
                         _g(fixed.get('axle_from_goal_after_first_plan_m'))])
        duration = rates[0]['first_plan_duration_s']
        out.append(report.table(
            f"Final configuration error of the paper's Figure 1 (gentle, at the limits 1 m/s "
            f'and 1 rad/s: a {duration:.1f} s plan), lock-step simulated time',
            ['command rate', 'one pass (goal_tolerance 0)',
             'with the final corrections (goal_tolerance 1e-4)', 'corrections',
             'moving (s)', "last trailer's axle from the goal after the plan (m)"], rows))
    loop = results.get('core_loop', [])
    if loop:
        out.append(report.table(
            f"The node's sampled loop on Figure 1 in the core alone (exact model, "
            f'{loop[0]["plan_duration_s"]:.1f} s plan at the limits): the paper\'s closed '
            'loop against the re-anchoring law',
            ['command rate', 'paper: final error', 'paper: largest deviation',
             're-anchored: final error', 're-anchored: largest deviation', 'anchorings',
             'refusals'],
            [[f'{r["rate_hz"]:g} Hz', _g(r['paper']['final_error']),
              _g(r['paper'].get('max_deviation')), _g(r['anchored']['final_error']),
              _g(r['anchored'].get('max_deviation')), r['anchored'].get('anchorings', '-'),
              r['anchored'].get('refusals', '-')] for r in loop]))
    real = results.get('figure_1_real_time', [])
    if real:
        out.append(report.table(
            "The paper's Figure 1 at 100 Hz in real time (simulator at real_time_factor 1, "
            'its default 1 ms step and 50 ms measurement delay)',
            ['goal_tolerance', 'final error', 'error at duration + 3 s', 'corrections',
             'plan (s)', 'moving (s)', "last trailer's axle from the goal after the plan (m)"],
            [[r['goal_tolerance'], _g(r['final_error']),
              _g(r['error_at_duration_plus_3s']), r.get('corrections', '-'),
              _g(r['first_plan_duration_s'], 3), _g(r['moving_s'], 3),
              _g(r['axle_from_goal_after_first_plan_m'])] for r in real]))
    cancel = results.get('cancel_while_planning')
    if cancel:
        out.append(report.table(
            f'~/cancel while a plan is computed (planning delayed by '
            f'{cancel["planning_delay_s"]:g} s): moving cmd_vel messages after the answer',
            ['trial', 'cancel answer', "the abandoned ~/plan's error", 'moving commands'],
            [[k + 1, json.dumps(r['cancel_answer']), r['plan_answer_error'],
              r['moving_after_answer']] for k, r in enumerate(cancel['results'])]))
    idle = results.get('idle_cpu')
    if idle:
        out.append(report.table(
            f'CPU of the idle nodes over {idle["seconds"]:.0f} s (% of one core; simulator '
            'defaults: /clock every 1 ms of simulated time)',
            ['simulator', 'planner'],
            [[f'{idle["simulator_percent"]:.1f}', f'{idle["planner_percent"]:.1f}']]))
    return out


def _arguments(argv: List[str]) -> List[str]:
    """Return the command-line arguments without ``--out`` and its value."""
    out: List[str] = []
    skip = False
    for arg in argv:
        if skip:
            skip = False
        elif arg == '--out':
            skip = True
        elif not arg.startswith('--out='):
            out.append(arg)
    return out


def main() -> int:
    """Run the benchmarks, print their tables and write them with their report."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--calls', type=int, default=50)
    parser.add_argument('--seconds', type=float, default=10.0)
    parser.add_argument('--rates', type=float, nargs='*', default=[])
    parser.add_argument('--modes', nargs='*', default=['minimal', 'gentle'])
    parser.add_argument('--simulator-step', type=float, default=0.01,
                        help='simulator step (s) for the round trip and the cmd_vel timing')
    parser.add_argument('--real-time', action='store_true',
                        help="execute Figure 1 at 100 Hz in real time")
    parser.add_argument('--cancel-trials', type=int, default=0,
                        help='~/cancel while planning, this many times')
    parser.add_argument('--idle-seconds', type=float, default=0.0,
                        help="measure the idle nodes' CPU over this many seconds")
    parser.add_argument('--out', default=str(report.RESULTS / 'bench_ros.json'))
    args = parser.parse_args()
    machine = report.machine()
    rclpy.init()
    node = rclpy.create_node('bench_ros_client')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    results: dict = {'machine': {'cpus': os.cpu_count()},
                     'simulator_step_s': args.simulator_step}
    try:
        if args.calls > 0:
            results['plan_round_trip'] = [
                round_trip(node, executor, args.calls, mode, args.simulator_step)
                for mode in args.modes]
        if args.seconds > 0:
            results['cmd_vel_timing'] = jitter(node, executor, args.seconds,
                                               args.simulator_step)
        if args.rates:
            results['core_loop'] = core_loop(args.rates)
            results['final_error_by_rate'] = rate_errors(node, executor, args.rates)
        if args.real_time:
            results['figure_1_real_time'] = real_time(node, executor)
        if args.cancel_trials > 0:
            results['cancel_while_planning'] = cancel_while_planning(
                node, executor, args.cancel_trials)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    if args.idle_seconds > 0:
        results['idle_cpu'] = idle_cpu(args.idle_seconds)
    made = tables(results)
    print(report.markdown(made))
    report.write_result(args.out, results, report.make_report(
        'ROS: ~/plan round trip, cmd_vel timing, final error, cancel and idle CPU',
        "bash -c '. scripts/ros_env.sh && .venv/bin/python bench/bench_ros.py "
        + ' '.join(_arguments(sys.argv[1:])) + "'",
        report.description(__doc__), made, machine_line=machine))
    return 0


if __name__ == '__main__':
    sys.exit(main())
