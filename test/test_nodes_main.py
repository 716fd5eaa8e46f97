"""The console scripts' ``main()``: a stop that interrupts a message take is not an error.

SIGINT arriving while the executor converts a received message comes out of rclpy as
a RuntimeError from the take, sometimes before rclpy has shut the context down. The
executor is replaced by one whose ``spin`` reproduces each order of events:

- ``shutdown``: the context goes down, then the take error;
- ``signal``: SIGINT arrives (its handler runs), the context is still up, then the
  take error;
- ``error``: the take error with no SIGINT and the context up, which is a real error
  and leaves ``main()``.

Each ``main()`` runs in a child process, since it initialises and shuts down rclpy's
default context and installs a SIGINT handler; the child has the test's ROS
environment (domain, discovery range, log folder).
"""

from __future__ import annotations

import subprocess
import sys

import pytest

TAKE_ERROR = "Unable to convert call argument '0' to Python object"

_SCRIPT = '''
import os
import signal
import sys
import rclpy
from trailer_planner_ros import {module} as module

MODE = {mode!r}


class Executor:
    def add_node(self, node):
        self.node = node

    def spin(self):
        if MODE == 'shutdown':
            rclpy.shutdown()
        elif MODE == 'signal':
            # The recording handler is the one rclpy chains to; calling it is what a
            # delivered SIGINT does, without rclpy's own shutdown of the context.
            handler = signal.getsignal(signal.SIGINT)
            try:
                handler(signal.SIGINT, None)
            except KeyboardInterrupt:
                pass
        raise RuntimeError({error!r})


module.SingleThreadedExecutor = Executor
# (SIGINT is ignored, not the default, in a child of a shell's background job)
before = signal.getsignal(signal.SIGINT)
try:
    code = module.main(['--ros-args', '-r', '__ns:=/main_stop'])
except RuntimeError as exc:
    print('raised', exc)
    sys.exit(3)
print('exit', code, 'restored', signal.getsignal(signal.SIGINT) is before)
sys.exit(code)
'''


def _run(module: str, mode: str) -> subprocess.CompletedProcess:
    script = _SCRIPT.format(module=module, mode=mode, error=TAKE_ERROR)
    return subprocess.run([sys.executable, '-c', script], capture_output=True, text=True,
                          timeout=90)


@pytest.mark.timeout(120)
@pytest.mark.parametrize('mode', ['shutdown', 'signal'])
@pytest.mark.parametrize('module', ['planner_node', 'simulator_node'])
def test_take_error_after_a_stop_request_is_a_clean_stop(module, mode):
    result = _run(module, mode)
    assert result.returncode == 0, result.stdout + result.stderr
    assert 'exit 0 restored True' in result.stdout


@pytest.mark.timeout(120)
@pytest.mark.parametrize('module', ['planner_node', 'simulator_node'])
def test_take_error_without_a_stop_request_leaves_main(module):
    result = _run(module, 'error')
    assert result.returncode == 3, result.stdout + result.stderr
    assert TAKE_ERROR in result.stdout
