"""The console scripts' ``main()``: a stop that interrupts a message take is not an error.

SIGINT shuts the default context down while the executor may be inside a take; rclpy
then raises a RuntimeError from the take (seen once in CI: the planner process exited
with code 1 after a finished maneuver). The executor is replaced by one whose ``spin``
raises that error, with the context shut down (a requested stop: exit code 0) or still
up (a real error: raised).
"""

from __future__ import annotations

import pytest
import rclpy

from trailer_planner_ros import planner_node, simulator_node

TAKE_ERROR = "Unable to convert call argument '0' to Python object"


def executor_raising(shutdown_first: bool):
    """Return an executor class whose spin() raises the take error."""
    class Executor:
        def add_node(self, node) -> None:
            self.node = node

        def spin(self) -> None:
            if shutdown_first:
                rclpy.shutdown()
            raise RuntimeError(TAKE_ERROR)
    return Executor


@pytest.mark.parametrize('module', [planner_node, simulator_node],
                         ids=['planner', 'simulator'])
def test_take_error_during_shutdown_is_a_clean_stop(module, monkeypatch):
    monkeypatch.setattr(module, 'SingleThreadedExecutor', executor_raising(True))
    assert module.main(['--ros-args', '-r', '__ns:=/main_stop']) == 0
    assert not rclpy.ok()


@pytest.mark.parametrize('module', [planner_node, simulator_node],
                         ids=['planner', 'simulator'])
def test_take_error_while_running_is_raised(module, monkeypatch):
    monkeypatch.setattr(module, 'SingleThreadedExecutor', executor_raising(False))
    with pytest.raises(RuntimeError, match='Unable to convert call argument'):
        module.main(['--ros-args', '-r', '__ns:=/main_error'])
    assert not rclpy.ok()  # main's finally still shut the context down
