"""Planner + simulator with the real planning core: the required behaviour.

Every maneuver runs on the simulator's clock in lock-step with the planner's command
rate, so the results do not depend on the machine's load; the limits are those of
the paper's figures on ROS: L = 1 m, max_speed 1 m/s, max_yaw_rate 1 rad/s, cmd_vel at 100 Hz.
"""

from __future__ import annotations

import json
import math
import time

from geometry_msgs.msg import TwistStamped
import numpy as np
import pytest
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from conftest import wait_until
from trailer_planner_ros import conversions as cv

pytestmark = pytest.mark.timeout(300)

GOAL = [0.0, 1.0, 0.0, math.pi / 4, 3 * math.pi / 4]
FIGURES = {1: [0.0, 0.0, 0.0, 0.0, math.pi / 4], 2: [0.0, 0.0, 0.0, -math.pi / 4, 0.0]}
TOLERANCE = 1e-3


def names(harness, node='trailer_planner'):
    return f'{harness.namespace}/{node}'


def start(harness, initial, goal=GOAL, planner=None, simulator=None, namespace=None,
          clock=None):
    node, sim = harness.pair(
        namespace=namespace, clock=clock,
        planner=dict({'goal': [float(v) for v in goal]}, **(planner or {})),
        simulator=dict({'initial_configuration': [float(v) for v in initial]},
                       **(simulator or {})))
    assert wait_until(lambda: node._latest is not None, 10), 'no configuration'
    return node, sim


def settle(sim, commands) -> None:
    """Wait until the simulated state has passed the last command."""
    assert wait_until(lambda: commands and commands[-1].twist.linear.x == 0.0
                      and commands[-1].twist.angular.z == 0.0, 5)
    last = cv.time_to_ns(commands[-1].header.stamp) * 1e-9
    assert wait_until(lambda: sim.simulated_time > last + 0.01, 5)


def crossed(configurations, joint) -> bool:
    """Whether hitch angle ``joint`` passed +-pi/2 in the recorded configurations."""
    cosines = [math.cos(c.position[2 + joint] - c.position[1 + joint])
               for c in configurations]
    return any(a * b < 0 for a, b in zip(cosines, cosines[1:]))


@pytest.mark.parametrize('figure', [1, 2])
def test_paper_figure_executed_closed_loop(harness, figure):
    configurations = harness.record(JointState, f'{harness.namespace}/configuration', 1000)
    commands = harness.record(TwistStamped, f'{harness.namespace}/cmd_vel', 1000)
    node, sim = start(harness, FIGURES[figure])
    response = harness.trigger(f'{names(harness)}/plan', timeout=30)
    assert response.success, response.message
    summary = json.loads(response.message)
    assert wait_until(lambda: node.state != 'executing', 240)
    assert node.state == 'done', node.status_values()
    settle(sim, commands)
    error = float(np.max(np.abs(sim.configuration - np.array(GOAL))))
    status = node.status_values()
    assert status['elapsed'] == pytest.approx(status['plan_duration'], rel=1e-9)
    print(f'figure {figure}: duration {summary["duration"]:.2f} s, final error {error:.3g}, '
          f'crossings {summary["singular_crossings"]}')
    assert error <= TOLERANCE
    # Both figures pass through the singular locus of joint 2 (Figure 1 ends on it).
    reached = min(abs(math.cos(c.position[4] - c.position[3])) for c in configurations)
    assert reached <= 1e-3 or crossed(configurations, 2)
    for joint in {c['joint'] for c in summary['singular_crossings']}:
        assert crossed(configurations, joint), f'joint {joint} did not cross +-pi/2'
    # Closed-loop commands stay at the limits up to the tracking correction.
    assert max(abs(c.twist.linear.x) for c in commands) <= 1.0 + 1e-3
    assert max(abs(c.twist.angular.z) for c in commands) <= 1.0 + 1e-3
    # Under heavy machine load a command may miss its stamp by a little; at most 1 %.
    assert sim.late_commands <= max(1, len(commands) // 100)


def test_new_goal_mid_execution_replans_and_reaches_it(harness):
    commands = harness.record(TwistStamped, f'{harness.namespace}/cmd_vel', 1000)
    node, sim = start(harness, FIGURES[2])
    assert harness.trigger(f'{names(harness)}/plan', timeout=30).success
    assert wait_until(lambda: sim.simulated_time > 5.0, 60)
    goal = [0.3, 0.8, 0.1, 0.3, 0.5]
    pub = harness.client.create_publisher(JointState, f'{harness.namespace}/goal', 10)
    assert wait_until(lambda: pub.get_subscription_count() > 0, 5)
    pub.publish(cv.joint_state_from_configuration(goal, 0))
    assert wait_until(lambda: node._execution is not None
                      and list(node._execution.goal) == goal, 30)
    assert wait_until(lambda: node.state != 'executing', 240)
    assert node.state == 'done', node.status_values()
    settle(sim, commands)
    assert list(node.get_parameter('goal').value) == goal
    assert float(np.max(np.abs(sim.configuration - np.array(goal)))) <= TOLERANCE


def test_hitch_jump_triggers_replan_and_goal_is_still_reached(harness):
    logs = harness.logs()
    commands = harness.record(TwistStamped, f'{harness.namespace}/cmd_vel', 1000)
    node, sim = start(harness, FIGURES[1])
    response = harness.trigger(f'{names(harness)}/plan', timeout=30)
    duration = json.loads(response.message)['duration']
    assert wait_until(lambda: sim.simulated_time > duration / 3, 120)
    pub = harness.client.create_publisher(JointState, f'{harness.namespace}/disturbance', 10)
    assert wait_until(lambda: pub.get_subscription_count() > 0, 5)
    jump = JointState()
    jump.name, jump.position = ['theta_1'], [0.05]
    pub.publish(jump)
    assert wait_until(lambda: any('replanning: deviation' in m.msg for m in logs), 30)
    assert wait_until(lambda: node.state != 'executing', 240)
    assert node.state == 'done', node.status_values()
    settle(sim, commands)
    assert float(np.max(np.abs(sim.configuration - np.array(GOAL)))) <= TOLERANCE


def bad_state(names_, values) -> JointState:
    msg = JointState()
    msg.name = list(names_)
    msg.position = [float(v) for v in values]
    return msg


NAMES = cv.configuration_names(2)
BAD_MESSAGES = [
    (bad_state(NAMES[:-1], [0.0] * 4), "missing joint names ['theta_2']"),
    (bad_state(NAMES + ['theta_3'], [0.0] * 6), "unknown joint names ['theta_3']"),
    (bad_state(['x', 'x', 'theta_0', 'theta_1', 'theta_2'], [0.0] * 5),
     "duplicate joint name 'x'"),
    (bad_state(NAMES, [0.0, math.nan, 0.0, 0.0, 0.0]), 'non-finite values for y=nan'),
    (bad_state(NAMES, [0.0, 0.0, 0.0, math.inf, 0.0]), 'non-finite values for theta_1=inf'),
    (bad_state(NAMES, [0.0] * 4), '5 names but 4 positions'),
]
BAD_PARAMETERS = [
    Parameter('hitch_length', value=-1.0), Parameter('hitch_length', value=math.nan),
    Parameter('mode', value='fast'), Parameter('duration', value=-1.0),
    Parameter('max_speed', value=0.0), Parameter('max_yaw_rate', value=math.inf),
    Parameter('command_rate', value=0.0), Parameter('frame_id', value=''),
    Parameter('goal', value=[0.0, 1.0]), Parameter('goal', value=[0.0, math.nan, 0.0, 0.0, 0.0]),
    Parameter('replan_threshold', value=0.0), Parameter('stale_timeout', value=-1.0),
    Parameter('trailers', value=3),
]


def test_every_bad_input_is_refused_with_its_reason_then_the_node_plans(harness):
    from trailer_planner_ros.planner_node import TrailerPlannerNode
    logs = harness.logs()
    node = harness.add(TrailerPlannerNode(
        namespace=harness.namespace, context=harness.context,
        parameter_overrides=harness.overrides({'stale_timeout': 0.5})))
    plan = f'{names(harness)}/plan'
    config_pub = harness.client.create_publisher(
        JointState, f'{harness.namespace}/configuration', 10)
    goal_pub = harness.client.create_publisher(JointState, f'{harness.namespace}/goal', 10)
    assert wait_until(lambda: config_pub.get_subscription_count() > 0
                      and goal_pub.get_subscription_count() > 0, 5)

    def logged(text):
        return wait_until(lambda: any(text in m.msg for m in logs), 5)

    def refused(kind, text, timeout=10.0):
        response = harness.trigger(plan, timeout)
        assert not response.success
        doc = json.loads(response.message)
        assert doc['error'] == kind and text in doc['reason'], doc
        assert logged(text), text

    refused('NoGoal', 'the goal parameter is not set')
    for parameter in BAD_PARAMETERS:
        result = node.set_parameters([parameter])[0]
        assert not result.successful, parameter.name
        assert logged(f'parameter refused: {parameter.name}'), parameter.name
    assert node.set_parameters([Parameter('goal', value=GOAL)])[0].successful
    refused('NoConfiguration', 'no configuration received yet')
    for msg, reason in BAD_MESSAGES:
        config_pub.publish(msg)
        assert logged(f'configuration rejected: configuration: {reason}'), reason
        refused('NoConfiguration', reason)  # the plan answer says why there is none
        goal_pub.publish(msg)
        assert logged(f'goal rejected: goal: {reason}'), reason
    config_pub.publish(cv.joint_state_from_configuration([0.0] * 5, 0))
    assert wait_until(lambda: node._latest is not None, 5)
    assert node.set_parameters([Parameter('goal', value=[0.0, 0.0, 0.0, 0.0, math.pi])])[
        0].successful
    # (a whole search before it fails: seconds of CPU, more on a loaded machine)
    refused('UnreachableError', 'goal not reached', timeout=90.0)
    assert wait_until(lambda: node._stale_reason(node._latest, node._now_ns()), 3)
    refused('StaleConfiguration', 'configuration is stale')
    # Still working: a valid configuration and goal give a plan that executes.
    assert node.set_parameters([Parameter('goal', value=[0.3, 0.8, 0.1, 0.3, 0.5])])[
        0].successful
    answers: list = []

    def plans() -> bool:
        config_pub.publish(cv.joint_state_from_configuration([0.0] * 5, 0))
        time.sleep(0.05)
        answers.append(harness.trigger(plan))
        return answers[-1].success

    assert wait_until(plans, 10, 0.2), answers[-1].message
    assert json.loads(answers[-1].message)['goal'] == [0.3, 0.8, 0.1, 0.3, 0.5]


def test_two_pairs_in_namespaces_do_not_interfere(harness):
    goals = {'a': [0.5, 0.2, 0.1, 0.2, 0.3], 'b': [0.3, 0.8, 0.1, 0.3, 0.5]}
    pairs = {}
    for key, goal in goals.items():
        ns = f'{harness.namespace}/{key}'
        commands = harness.record(TwistStamped, f'{ns}/cmd_vel', 1000)
        pairs[key] = start(harness, [0.0] * 5, goal, namespace=ns, clock=f'{ns}/clock') + (
            commands,)
    for key in goals:
        assert harness.trigger(f'{harness.namespace}/{key}/trailer_planner/plan',
                               timeout=30).success
    for key, goal in goals.items():
        node, sim, commands = pairs[key]
        assert wait_until(lambda: node.state != 'executing', 240)
        assert node.state == 'done', node.status_values()
        settle(sim, commands)
        assert float(np.max(np.abs(sim.configuration - np.array(goal)))) <= TOLERANCE
        assert sim.late_commands <= max(1, len(commands) // 100)


def test_goals_at_10_hz_the_last_one_is_reached(harness):
    commands = harness.record(TwistStamped, f'{harness.namespace}/cmd_vel', 1000)
    node, sim = start(harness, [0.0] * 5, [0.1, 0.0, 0.0, 0.0, 0.0])
    pub = harness.client.create_publisher(JointState, f'{harness.namespace}/goal', 10)
    assert wait_until(lambda: pub.get_subscription_count() > 0, 5)
    goals = [[0.2 + 0.02 * i, 0.1 * (i % 3), 0.05, 0.1, 0.15] for i in range(20)]
    for goal in goals:
        pub.publish(cv.joint_state_from_configuration(goal, 0))
        time.sleep(0.1)
    assert wait_until(lambda: node._execution is not None
                      and list(node._execution.goal) == goals[-1], 60)
    assert wait_until(lambda: node.state != 'executing', 240)
    assert node.state == 'done', node.status_values()
    settle(sim, commands)
    assert float(np.max(np.abs(sim.configuration - np.array(goals[-1])))) <= TOLERANCE
