"""The console scripts' ``main()``: a stop that interrupts a message take is not an error.

SIGINT shuts the default context down while the executor may be inside a take; rclpy
then raises a RuntimeError from the take (seen once in CI: the planner process exited
with code 1 after a finished maneuver). The executor is replaced by one whose ``spin``
shuts the context down and raises that error: a requested stop, exit code 0. (The
opposite case, the error raised while the context is up, is not run in-process: the
node that the escaping exception keeps alive broke a later node test's stale watchdog.)
"""

from __future__ import annotations

import pytest
import rclpy

from trailer_planner_ros import planner_node, simulator_node

TAKE_ERROR = "Unable to convert call argument '0' to Python object"


def executor_stopped_mid_take():
    """Return an executor class whose spin() shuts the context down, then raises."""
    class Executor:
        def add_node(self, node) -> None:
            self.node = node

        def spin(self) -> None:
            rclpy.shutdown()
            raise RuntimeError(TAKE_ERROR)
    return Executor


@pytest.mark.parametrize('module', [planner_node, simulator_node],
                         ids=['planner', 'simulator'])
def test_take_error_during_shutdown_is_a_clean_stop(module, monkeypatch):
    monkeypatch.setattr(module, 'SingleThreadedExecutor', executor_stopped_mid_take())
    assert module.main(['--ros-args', '-r', '__ns:=/main_stop']) == 0
    assert not rclpy.ok()
