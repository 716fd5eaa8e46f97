"""ROS demo: the paper's Figure 1 maneuver, planner and simulator as separate processes.

Starts ``trailer_simulator`` (the clock source, lock-step with the planner, at up to
``--real-time-factor`` times real time) and ``trailer_planner`` (``use_sim_time``,
L = 1 m, max_speed 1 m/s, max_yaw_rate 1 rad/s, cmd_vel at 100 Hz) over DDS on
loopback, requests the maneuver through ``~/plan``, follows it on ``configuration``
and ``status``, then prints the final configuration error and the singular crossings
and writes the figure: the last trailer's path with every body drawn at the start and
at the goal, and theta_0..theta_2 against time with the crossings marked.

Run through ``scripts/setup_and_demo.sh`` (own ROS domain, clean-up).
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

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
_TMP = tempfile.mkdtemp(prefix='trailer_demo_')
os.environ.setdefault('ROS_LOG_DIR', os.path.join(_TMP, 'log'))
os.environ.setdefault('ROS_HOME', os.path.join(_TMP, 'home'))

import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import TwistStamped  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from trailer_planner_ros import conversions as cv  # noqa: E402

START = [0.0, 0.0, 0.0, 0.0, math.pi / 4]
GOAL = [0.0, 1.0, 0.0, math.pi / 4, 3 * math.pi / 4]
NS = '/demo'


def command(executable: str, module: str) -> List[str]:
    """Return the console script beside this interpreter, else ``python -m``."""
    script = Path(sys.executable).parent / executable
    return [str(script)] if script.exists() else [sys.executable, '-m', module]


def spin_until(executor, predicate: Callable[[], bool], timeout: float) -> bool:
    """Spin until ``predicate`` holds or ``timeout`` s pass."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not predicate():
        executor.spin_once(timeout_sec=0.02)
    return predicate()


def stamp(msg) -> float:
    """Return the header stamp of a message in s."""
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def draw(path: Path, configurations: list, crossings: list) -> None:
    """Write the figure (matplotlib, the package's ``plot`` extra)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    t = np.array([stamp(c) for c in configurations])
    z = np.array([list(c.position) for c in configurations])
    t = t - t[0]
    fig, (ax_path, ax_angles) = plt.subplots(1, 2, figsize=(12, 5))
    ax_path.plot(z[:, 0], z[:, 1], color='tab:orange', label="last trailer's axle")
    for zeta, color, label in ((START, 'tab:blue', 'start'), (GOAL, 'tab:green', 'goal')):
        bodies = cv.body_positions(zeta, 1.0)
        ax_path.plot(bodies[:, 0], bodies[:, 1], '-o', color=color, label=label)
        for (px, py), heading in zip(bodies, zeta[2:]):
            ax_path.arrow(px, py, 0.25 * math.cos(heading), 0.25 * math.sin(heading),
                          width=0.01, color=color)
    ax_path.set_aspect('equal')
    ax_path.set_xlabel('x [m]')
    ax_path.set_ylabel('y [m]')
    ax_path.legend()
    ax_path.set_title('Figure 1 executed by trailer_planner + trailer_simulator')
    for i in range(z.shape[1] - 2):
        ax_angles.plot(t, z[:, 2 + i], label=f'theta_{i}')
    for crossing in crossings:
        ax_angles.axvline(crossing['t'], color='k', linestyle=':', linewidth=1)
    ax_angles.set_xlabel('t [s]')
    ax_angles.set_ylabel('heading [rad]')
    ax_angles.legend()
    ax_angles.set_title('headings; dotted: singular crossings')
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def request_plan(executor: SingleThreadedExecutor, client, timeout: float):
    """Call ``~/plan``; repeat while the planner has no configuration yet (bounded).

    This process may hear the simulator before the planner does.
    """
    deadline = time.monotonic() + timeout
    while True:
        future = client.call_async(Trigger.Request())
        spin_until(executor, future.done, max(1.0, deadline - time.monotonic()))
        response = future.result()
        if (response is None or response.success or 'NoConfiguration' not in response.message
                or time.monotonic() > deadline):
            return response
        spin_until(executor, lambda: False, 0.2)


def main() -> int:
    """Run the demo; return 0 when the goal is reached within 1e-3."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--output', default=str(ROOT / 'docs' / 'ros_demo_figure1.png'))
    parser.add_argument('--real-time-factor', type=float, default=20.0)
    parser.add_argument('--mode', default='gentle', choices=['gentle', 'minimal'])
    args = parser.parse_args()

    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join(filter(None, [str(ROOT), env.get('PYTHONPATH')]))
    logs = [open(os.path.join(_TMP, name), 'w') for name in ('simulator.log', 'planner.log')]
    children = [
        subprocess.Popen(command('trailer_simulator', 'trailer_planner_ros.simulator_node')
                         + ['--ros-args', '-r', f'__ns:={NS}',
                            '-p', f'initial_configuration:={json.dumps(START)}',
                            '-p', f'real_time_factor:={args.real_time_factor}',
                            '-p', 'lockstep_period:=0.01'],
                         env=env, stdout=logs[0], stderr=subprocess.STDOUT),
        subprocess.Popen(command('trailer_planner', 'trailer_planner_ros.planner_node')
                         + ['--ros-args', '-r', f'__ns:={NS}', '-p', 'use_sim_time:=true',
                            '-p', f'goal:={json.dumps(GOAL)}', '-p', f'mode:={args.mode}',
                            '-p', 'max_speed:=1.0', '-p', 'max_yaw_rate:=1.0',
                            '-p', 'command_rate:=100.0', '-p', 'stale_timeout:=2.0'],
                         env=env, stdout=logs[1], stderr=subprocess.STDOUT),
    ]
    rclpy.init()
    node = rclpy.create_node('trailer_demo_client')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    code = 1
    try:
        configurations: list = []
        commands: list = []
        status: list = []
        node.create_subscription(JointState, f'{NS}/configuration', configurations.append, 100)
        node.create_subscription(TwistStamped, f'{NS}/cmd_vel', commands.append, 100)
        node.create_subscription(DiagnosticArray, f'{NS}/status', status.append, 10)
        client = node.create_client(Trigger, f'{NS}/trailer_planner/plan')
        if not client.wait_for_service(timeout_sec=60) or not spin_until(
                executor, lambda: bool(configurations), 60):
            print('the nodes did not come up; logs in', _TMP, file=sys.stderr)
            return 1
        print('requesting Figure 1 through /demo/trailer_planner/plan ...', flush=True)
        response = request_plan(executor, client, 60)
        if response is None or not response.success:
            print('~/plan failed:', None if response is None else response.message,
                  file=sys.stderr)
            return 1
        summary = json.loads(response.message)
        first = len(configurations)
        print(f"plan: {summary['mode']}, duration {summary['duration']:.2f} s, "
              f"{len(summary['segments'])} segment(s), effort {summary['effort']:.3g}, "
              f"planning time {1e3 * summary['planning_time_s']:.1f} ms", flush=True)

        def state() -> str:
            return status[-1].status[0].message if status else ''

        spin_until(executor, lambda: state() == 'executing', 30)
        spin_until(executor, lambda: state() not in ('', 'executing'),
                   20 * summary['duration'] + 120)
        spin_until(executor, lambda: bool(commands) and commands[-1].twist.linear.x == 0.0
                   and stamp(configurations[-1]) > stamp(commands[-1]), 30)
        final = np.array(configurations[-1].position)
        error = final - np.array(GOAL)
        executed = configurations[first:]
        t0 = stamp(executed[0]) if executed else 0.0
        hitch = [c.position[4] - c.position[3] for c in executed]
        observed = [stamp(b) - t0 for a, b in zip(executed, executed[1:])
                    if math.cos(a.position[4] - a.position[3])
                    * math.cos(b.position[4] - b.position[3]) < 0]
        print(f'state: {state()}')
        print('final configuration error (x, y m; theta_0..2 rad): '
              + ', '.join(f'{v:+.2e}' for v in error)
              + f'; max {np.max(np.abs(error)):.2e}')
        print('singular crossings planned (joint, t s): '
              + (', '.join(f"({c['joint']}, {c['t']:.2f})" for c in summary['singular_crossings'])
                 or 'none strictly inside the plan'))
        print('singular locus reached in execution: min |cos(theta_2 - theta_1)| = '
              f'{min(abs(math.cos(h)) for h in hitch):.2e}; crossings observed at t = '
              + (', '.join(f'{t:.2f} s' for t in observed) or 'none (ends on it)'))
        try:
            draw(Path(args.output), executed, summary['singular_crossings'])
            print(f'figure written to {args.output}')
        except ImportError:
            print('matplotlib missing: install the plot extra to write the figure')
        code = 0 if state() == 'done' and np.max(np.abs(error)) <= 1e-3 else 1
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
        for child in children:
            if child.poll() is None:
                child.send_signal(signal.SIGINT)
        for child in children:
            try:
                child.wait(10)
            except subprocess.TimeoutExpired:
                child.kill()
                child.wait(5)
        for log in logs:
            log.close()
    return code


if __name__ == '__main__':
    sys.exit(main())
