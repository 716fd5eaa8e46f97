"""The console scripts' ``main()``: a stop that interrupts a message take is not an error.

SIGINT shuts the default context down while the executor may be inside a take; rclpy
then raises a RuntimeError from the take (seen once in CI: the planner process exited
with code 1 after a finished maneuver). The executor is replaced by one whose ``spin``
shuts the context down and raises that error: a requested stop, exit code 0.

Each ``main()`` runs in a child process: it initialises and shuts down rclpy's default
context, and in the test process that left state behind which made a later node test's
stale watchdog miss its deadline (seen in three of four runs of this file followed by
``test_nodes_mechanics.py``). The child runs a short script with the same environment
(ROS domain, discovery range, log folder).
"""

from __future__ import annotations

import subprocess
import sys

import pytest

TAKE_ERROR = "Unable to convert call argument '0' to Python object"

_SCRIPT = '''
import sys
import rclpy
from trailer_planner_ros import {module} as module


class Executor:
    def add_node(self, node):
        self.node = node

    def spin(self):
        rclpy.shutdown()
        raise RuntimeError({error!r})


module.SingleThreadedExecutor = Executor
code = module.main(['--ros-args', '-r', '__ns:=/main_stop'])
print('exit', code, 'ok', rclpy.ok())
sys.exit(0 if code == 0 and not rclpy.ok() else 1)
'''


@pytest.mark.timeout(120)
@pytest.mark.parametrize('module', ['planner_node', 'simulator_node'])
def test_take_error_during_shutdown_is_a_clean_stop(module):
    result = subprocess.run([sys.executable, '-c', _SCRIPT.format(module=module,
                                                                  error=TAKE_ERROR)],
                            capture_output=True, text=True, timeout=90)
    assert result.returncode == 0, result.stdout + result.stderr
    assert 'exit 0 ok False' in result.stdout
