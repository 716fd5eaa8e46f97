"""ROS isolation for the tests: environment, one Context per test, bounded waits.

Before rclpy is imported the environment gets a ROS domain of its own (unless the
runner gave one), localhost-only discovery and ROS_LOG_DIR / ROS_HOME in a temporary
folder (scripts/ros_env.sh also removes the shared-memory files a run leaves). Every
test that needs ROS gets a fresh :class:`rclpy.context.Context` with that domain, its
own namespace and an executor spinning in a background thread, all torn down after.
"""

from __future__ import annotations

import itertools
import os
import tempfile
import threading
import time
from typing import Any, Callable, Optional

import pytest

_TMP = tempfile.mkdtemp(prefix='trailer_planner_test_')
os.environ.setdefault('ROS_DOMAIN_ID', str(os.getpid() % 100 + 1))
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_LOG_DIR', os.path.join(_TMP, 'log'))
os.environ.setdefault('ROS_HOME', os.path.join(_TMP, 'home'))
os.environ.setdefault('RCUTILS_COLORIZED_OUTPUT', '0')

import rclpy  # noqa: E402  (after the environment is set)
from rclpy.callback_groups import ReentrantCallbackGroup  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

DOMAIN_ID = int(os.environ['ROS_DOMAIN_ID'])
_namespaces = itertools.count()


def wait_until(predicate: Callable[[], Any], timeout: float, period: float = 0.005) -> Any:
    """Poll ``predicate`` until it returns a truthy value or ``timeout`` s pass.

    Returns the last value (falsy on time-out).
    """
    deadline = time.monotonic() + timeout
    value = predicate()
    while not value and time.monotonic() < deadline:
        time.sleep(period)
        value = predicate()
    return value


class Harness:
    """A Context, a single-threaded executor thread and the nodes of one test."""

    def __init__(self) -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=DOMAIN_ID)
        self.namespace = f'/t{os.getpid()}_{next(_namespaces)}'
        self.executor = SingleThreadedExecutor(context=self.context)
        self.nodes: list = []
        self.group = ReentrantCallbackGroup()
        self._clients: dict = {}
        self.client = self.add(Node('test_client', namespace=self.namespace,
                                    context=self.context))
        self.spin_error: Optional[BaseException] = None
        self._closing = False
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        try:
            self.executor.spin()
        except Exception as error:  # shut down under our feet at teardown, or a real fault
            if not (self._closing or isinstance(error, ExternalShutdownException)
                    and not self.context.ok()):
                self.spin_error = error

    def detach(self, node: Node) -> None:
        """Take ``node`` off the executor: its timers, subscriptions and services stop.

        (Threads of its own, such as the planner's planning thread, go on.) The node is
        not destroyed here: destroying it while the executor thread may still hold its
        ready entities from the last wait is a race. Teardown destroys it, or the test
        does once the executor has long moved on (:meth:`destroy`).
        """
        self.executor.remove_node(node)

    def destroy(self, node: Node) -> None:
        """Destroy a node taken off the executor by :meth:`detach` a while ago."""
        self.nodes.remove(node)
        node.destroy_node()

    def add(self, node: Node) -> Node:
        """Add a node to the executor (destroyed at teardown)."""
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def overrides(self, values: dict) -> list:
        """Turn a dict into ``parameter_overrides``."""
        return [Parameter(k, value=v) for k, v in values.items()]

    def pair(self, namespace: Optional[str] = None, planner: Optional[dict] = None,
             simulator: Optional[dict] = None, clock: Optional[str] = None) -> tuple:
        """Create a planner and a simulator in ``namespace`` (default: the test's).

        The simulator runs in lock-step with the planner's command rate at up to ten
        times real time; ``clock`` remaps /clock for both (several pairs per domain).
        """
        from trailer_planner_ros.planner_node import TrailerPlannerNode
        from trailer_planner_ros.simulator_node import TrailerSimulatorNode
        ns = namespace or self.namespace
        plan_params = {'use_sim_time': True, 'stale_timeout': 2.0}
        plan_params.update(planner or {})
        rate = float(plan_params.get('command_rate', 100.0))
        sim_params = {'real_time_factor': 10.0, 'lockstep_period': 1.0 / rate}
        sim_params.update(simulator or {})
        args = ['--ros-args', '-r', f'/clock:={clock}'] if clock else None
        sim = self.add(TrailerSimulatorNode(
            namespace=ns, context=self.context, cli_args=args,
            parameter_overrides=self.overrides(sim_params)))
        node = self.add(TrailerPlannerNode(
            namespace=ns, context=self.context, cli_args=args,
            parameter_overrides=self.overrides(plan_params)))
        return node, sim

    def record(self, msg_type: Any, topic: str, qos: Any = 10) -> list:
        """Subscribe the client node to ``topic``; return the list messages go to."""
        received: list = []
        self.client.create_subscription(msg_type, topic, received.append, qos,
                                        callback_group=self.group)
        return received

    def logs(self) -> list:
        """Collect /rosout messages of every node of this test (list of Log)."""
        from rcl_interfaces.msg import Log
        return self.record(Log, '/rosout', 1000)

    def trigger(self, name: str, timeout: float = 10.0) -> Any:
        """Call a std_srvs/Trigger service by (absolute) name; return the response."""
        from std_srvs.srv import Trigger
        client = self._clients.get(name)
        if client is None:
            client = self.client.create_client(Trigger, name, callback_group=self.group)
            self._clients[name] = client
        return self.call(client, Trigger.Request(), timeout)

    def call(self, client: Any, request: Any, timeout: float = 10.0) -> Any:
        """Call a service with a bounded wait; fail the test on time-out."""
        assert client.wait_for_service(timeout_sec=timeout), f'{client.srv_name} not up'
        future = client.call_async(request)
        assert wait_until(future.done, timeout), f'{client.srv_name}: no answer'
        return future.result()

    def close(self) -> None:
        """Tear everything down (bounded)."""
        self._closing = True
        try:
            self.executor.shutdown(timeout_sec=5.0)
        except Exception:
            pass
        # The spin thread ends with the shutdown: only then are the nodes destroyed
        # (rclpy 7.1's shutdown does not wait for a callback in progress).
        self._thread.join(timeout=5.0)
        for node in self.nodes:
            try:
                node.destroy_node()
            except Exception:
                pass
        try:
            rclpy.shutdown(context=self.context)
        except Exception:
            pass
        self._thread.join(timeout=5.0)


@pytest.fixture
def harness():
    """Yield a fresh :class:`Harness`; always torn down."""
    h = Harness()
    try:
        yield h
        assert h.spin_error is None, f'the executor thread died: {h.spin_error!r}'
    finally:
        h.close()
