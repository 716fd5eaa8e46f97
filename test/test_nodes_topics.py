"""Standard topics: /diagnostics of both nodes, the simulator's odometry and markers, idle.

The simulator publishes the car's nav_msgs/Odometry (``odom`` -> ``base_link``,
REP-105) beside ``configuration``, its bodies on ``~/markers`` and its state on
``/diagnostics``; the planner publishes its status on ``status`` and on
``/diagnostics``. While nothing commands it the simulator's timer idles without
changing the pace of simulated time.
"""

from __future__ import annotations

import math

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from visualization_msgs.msg import MarkerArray

from conftest import wait_until
from trailer_planner_ros import conversions as cv, simulator_node
from trailer_planner_ros.simulator_node import TrailerSimulatorNode

pytestmark = pytest.mark.timeout(90)

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


def simulator(harness, **values):
    """Add a simulator in the test's namespace with ``values`` as parameters."""
    return harness.add(TrailerSimulatorNode(
        namespace=harness.namespace, context=harness.context,
        parameter_overrides=harness.overrides(values)))


@pytest.mark.parametrize('n', [1, 2, 3])
def test_odometry_is_the_car_in_odom_with_the_command_in_base_link(harness, n):
    rng = np.random.default_rng(n)
    zeta = np.concatenate([rng.uniform(-2.0, 2.0, 2), rng.uniform(-0.6, 0.6, n + 1)])
    odometry = harness.record(Odometry, f'{harness.namespace}/odom', 100)
    configurations = harness.record(JointState, f'{harness.namespace}/configuration', 100)
    simulator(harness, trailers=n, hitch_length=0.8,
              initial_configuration=[float(v) for v in zeta])
    assert wait_until(lambda: odometry and configurations, 10)
    first = odometry[0]
    assert first.header.frame_id == 'odom' and first.child_frame_id == 'base_link'
    car = cv.body_positions(zeta, 0.8)[-1]
    pose = first.pose.pose
    assert (pose.position.x, pose.position.y) == pytest.approx(tuple(car), abs=1e-12)
    yaw = 2.0 * math.atan2(pose.orientation.z, pose.orientation.w)
    assert yaw == pytest.approx(float(zeta[-1]), abs=1e-12)
    assert first.twist.twist.linear.x == 0.0 and first.twist.twist.angular.z == 0.0
    stamps = {cv.time_to_ns(c.header.stamp) for c in configurations}
    assert cv.time_to_ns(first.header.stamp) in stamps  # published with a configuration

    pub = harness.client.create_publisher(TwistStamped, f'{harness.namespace}/cmd_vel', 10)
    assert wait_until(lambda: pub.get_subscription_count() > 0, 5)
    moving: list = []

    def commanded():
        pub.publish(cv.twist_from_commands(0.2, 0.5, 0))  # applied on arrival
        moving[:] = [o for o in odometry if o.twist.twist.linear.x != 0.0]
        return moving

    assert wait_until(commanded, 10, period=0.05)
    assert moving[-1].twist.twist.linear.x == 0.5
    assert moving[-1].twist.twist.angular.z == 0.2


def test_simulator_markers_show_the_bodies(harness):
    markers = harness.record(MarkerArray, f'{harness.namespace}/trailer_simulator/markers',
                             LATCHED)
    simulator(harness, trailers=2, initial_configuration=[0.5, 0.0, 0.0, 0.0, 0.0])
    assert wait_until(lambda: markers, 10)
    bodies = [m for m in markers[-1].markers if m.ns == 'bodies']
    assert len(bodies) == 3
    assert all(m.header.frame_id == 'odom' for m in markers[-1].markers)
    assert [m.pose.position.x for m in bodies] == pytest.approx([0.5, 1.5, 2.5])


def test_both_nodes_report_on_diagnostics_with_their_names(harness):
    diagnostics = harness.record(DiagnosticArray, '/diagnostics', 200)
    status = harness.record(DiagnosticArray, f'{harness.namespace}/status', 50)
    harness.pair()
    ns = harness.namespace
    names = {f'{ns}/trailer_planner: execution', f'{ns}/trailer_simulator: simulation'}

    def ours():
        return {s.name: s for msg in diagnostics for s in msg.status if s.name in names}

    assert wait_until(lambda: len(ours()) == 2, 15), [s.name for m in diagnostics
                                                      for s in m.status]
    found = ours()
    assert found[f'{ns}/trailer_planner: execution'].hardware_id == f'{ns}/trailer_planner'
    assert found[f'{ns}/trailer_simulator: simulation'].hardware_id == \
        f'{ns}/trailer_simulator'
    values = {kv.key for kv in found[f'{ns}/trailer_simulator: simulation'].values}
    assert {'simulated_time', 'late_commands', 'command_speed'} <= values
    assert wait_until(lambda: status, 5)  # the planner's status topic stays
    assert status[-1].status[0].name == f'{ns}/trailer_planner: execution'


def test_the_idle_simulator_keeps_simulated_time_and_wakes_on_a_command(harness):
    """Idle: a slow timer with coarser /clock steps; the same configuration stamps."""
    configurations = harness.record(JointState, f'{harness.namespace}/configuration', 1000)
    sim = simulator(harness, trailers=1, command_timeout=0.2)
    idle_ns = int(round(simulator_node.IDLE_WALL_PERIOD * 1e9))
    assert wait_until(lambda: sim.idle, 10)
    assert sim._timer.timer_period_ns == idle_ns
    count = len(configurations)
    assert wait_until(lambda: len(configurations) >= count + 20, 10)
    stamps = np.diff([cv.time_to_ns(c.header.stamp) for c in configurations[count:]])
    assert np.all(stamps == 10_000_000), 'configurations left the 100 Hz grid while idle'

    pub = harness.client.create_publisher(TwistStamped, f'{harness.namespace}/cmd_vel', 10)
    assert wait_until(lambda: pub.get_subscription_count() > 0, 5)
    pub.publish(cv.twist_from_commands(0.0, 0.3, 0))
    assert wait_until(lambda: not sim.idle, 5)
    assert sim._timer.timer_period_ns < idle_ns
    assert wait_until(lambda: sim.configuration[0] > 0.0, 5)  # it moved
    assert wait_until(lambda: sim.idle, 10)  # idle again once the command timed out
    moved = sim.configuration
    assert wait_until(lambda: len(configurations) >= count + 60, 10)
    assert np.array_equal(sim.configuration, moved)


@pytest.mark.parametrize('trailers', [0, 6, 10])
@pytest.mark.parametrize('node_class', ['planner', 'simulator'])
def test_trailers_outside_the_tested_range_are_refused_with_it(harness, trailers, node_class):
    from trailer_planner_ros.planner_node import TrailerPlannerNode
    cls = TrailerPlannerNode if node_class == 'planner' else TrailerSimulatorNode
    with pytest.raises(ValueError, match=r'trailers must lie in \[1, 5\], got '
                                         + str(trailers)):
        cls(namespace=harness.namespace, context=harness.context,
            parameter_overrides=harness.overrides({'trailers': trailers}))
