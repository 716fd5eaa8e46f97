"""Node mechanics with a stand-in planner: timing, stamps, cancel, preemption, faults.

The core's planner is replaced by :class:`fakes.OpenLoopPlan` (fixed open-loop
commands), so these tests isolate what the nodes do: the stamped command grid, the
prediction, the state machine, watchdogs and parameter checks.
"""

from __future__ import annotations

import json
import threading
import time

from geometry_msgs.msg import TwistStamped
import numpy as np
import pytest
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from conftest import wait_until
from fakes import OpenLoopPlan, wiggle
from trailer_planner_ros import conversions as cv, planner_node

pytestmark = pytest.mark.timeout(90)

GOAL = [1.0, 0.0, 0.0, 0.0, 0.0]


@pytest.fixture
def fake_planner(monkeypatch):
    """Replace the core planner by a 4 s open-loop wiggle; return the plans made."""
    made: list = []

    def fake_plan(start, goal, **kwargs):
        plan = OpenLoopPlan(start, 4.0, wiggle(4.0, 0.8, 0.6),
                            hitch_length=kwargs.get('hitch_length', 1.0))
        made.append(plan)
        return plan

    monkeypatch.setattr(planner_node, 'make_plan', fake_plan)
    return made


def start(harness, planner=None, simulator=None):
    node, sim = harness.pair(planner=dict({'goal': GOAL, 'goal_tolerance': 0.0},
                                          **(planner or {})),
                             simulator=simulator)
    assert wait_until(lambda: node._latest is not None, 10), 'no configuration'
    return node, sim


def plan_name(harness):
    return f'{harness.namespace}/trailer_planner/plan'


def test_open_loop_maneuver_on_the_command_grid(harness, fake_planner):
    commands = harness.record(TwistStamped, f'{harness.namespace}/cmd_vel', 100)
    node, sim = start(harness)
    response = harness.trigger(plan_name(harness))
    assert response.success, response.message
    summary = json.loads(response.message)
    assert summary['duration'] == 4.0 and summary['preempted'] is False
    assert wait_until(lambda: node.state == 'done', 30)
    assert wait_until(lambda: len(commands) and commands[-1].twist.linear.x == 0.0, 5)
    last = cv.time_to_ns(commands[-1].header.stamp) * 1e-9
    assert wait_until(lambda: sim.simulated_time > last, 5)  # the state lags the clock
    error = np.max(np.abs(sim.configuration - fake_planner[-1].goal))
    assert error < 1e-3
    moving = [cv.time_to_ns(c.header.stamp) for c in commands if c.twist.linear.x != 0.0]
    steps = np.diff(moving)
    assert np.all(steps % 10_000_000 == 0), 'commands off the 100 Hz grid'
    assert len(moving) >= 390
    assert sim.late_commands == 0


def test_cancel_stops_at_once(harness, fake_planner):
    node, sim = start(harness)
    assert harness.trigger(plan_name(harness)).success
    assert wait_until(lambda: sim.simulated_time > 1.0, 10)
    response = harness.trigger(f'{harness.namespace}/trailer_planner/cancel')
    assert response.success
    assert json.loads(response.message) == {'state': 'idle', 'was_executing': True,
                                            'was_planning': False}
    assert node.state == 'idle'
    time.sleep(0.2)
    frozen = sim.configuration
    time.sleep(0.3)
    assert np.array_equal(frozen, sim.configuration)
    again = harness.trigger(f'{harness.namespace}/trailer_planner/cancel')
    assert json.loads(again.message)['was_executing'] is False


def test_plan_while_executing_preempts(harness, fake_planner):
    node, sim = start(harness)
    assert harness.trigger(plan_name(harness)).success
    assert wait_until(lambda: sim.simulated_time > 1.5, 10)
    response = harness.trigger(plan_name(harness))
    assert response.success, response.message
    summary = json.loads(response.message)
    assert summary['preempted'] is True
    assert summary['start'] != [0.0] * 5
    assert wait_until(lambda: node.state == 'done', 30)
    time.sleep(0.2)
    second = fake_planner[-1]
    assert np.allclose(second.start, summary['start'])
    assert np.max(np.abs(sim.configuration - second.goal)) < 1e-3


def test_the_executing_plan_gets_its_messages_when_plans_queue_up(harness, fake_planner):
    """Publish the messages of the plan that executes when two plans queue up.

    Two plans are queued behind a busy planning thread: the second one executes, and
    its path and trajectory must be published (the first plan's messages job must not
    skip them because the second plan's messages job is queued too).
    """
    from nav_msgs.msg import Path
    from trajectory_msgs.msg import JointTrajectory
    paths = harness.record(Path, f'{harness.namespace}/planned_path', cv_qos())
    trajectories = harness.record(JointTrajectory,
                                  f'{harness.namespace}/planned_trajectory', cv_qos())
    node, sim = start(harness)
    release = threading.Event()
    node._submit(lambda: release.wait(10))  # hold the planning thread
    goals = [np.array([0.5, 0.0, 0.0, 0.0, 0.0]), np.array([0.7, 0.1, 0.0, 0.1, 0.2])]
    for goal in goals:
        node._submit(lambda g=goal: node._plan_and_execute(g, 'test'))
    release.set()
    assert wait_until(lambda: len(fake_planner) == 2 and node._execution is not None
                      and node._execution.plan is fake_planner[1], 10)
    executing_end = fake_planner[1].configuration(fake_planner[1].duration)
    assert wait_until(lambda: paths and trajectories, 10), 'no planned_path/trajectory'
    last = paths[-1].poses[-1].pose.position
    assert (last.x, last.y) == pytest.approx(tuple(executing_end[:2]), abs=1e-9)
    assert trajectories[-1].points[-1].positions == pytest.approx(list(executing_end),
                                                                  abs=1e-9)


def test_a_plans_messages_do_not_wait_for_the_planning_thread(harness, fake_planner):
    """Publish a plan's messages while the planning thread is busy with the next job.

    They are built on the node's messages thread: a planning job queued right after a
    plan neither waits for them nor holds them back.
    """
    from nav_msgs.msg import Path
    paths = harness.record(Path, f'{harness.namespace}/planned_path', cv_qos())
    node, sim = start(harness)
    release = threading.Event()

    def plan_then_hold_the_planning_thread() -> None:
        node._plan_and_execute(np.array(GOAL), 'test')  # asks for the messages
        release.wait(10)  # the next job, still running

    node._submit(plan_then_hold_the_planning_thread)
    try:
        assert wait_until(lambda: paths, 10), 'the plan got no planned_path while ' \
            'the planning thread was busy'
        assert not release.is_set()
    finally:
        release.set()
    end = fake_planner[-1].configuration(fake_planner[-1].duration)
    last = paths[-1].poses[-1].pose.position
    assert (last.x, last.y) == pytest.approx(tuple(end[:2]), abs=1e-9)


def test_a_plan_on_request_is_logged_and_reported_after_the_answer(harness, fake_planner):
    """The ~/plan answer goes first; the log line and the status follow (messages thread)."""
    from diagnostic_msgs.msg import DiagnosticArray
    statuses = harness.record(DiagnosticArray, f'{harness.namespace}/status', 50)
    node, sim = start(harness)
    notes: list = []
    logger = node.get_logger()

    class Capture:
        def info(self, message: str) -> None:
            notes.append(message)

        def __getattr__(self, name: str):
            return getattr(logger, name)

    node.get_logger = lambda: Capture()
    response = harness.trigger(plan_name(harness))
    assert response.success, response.message
    expected = 'executing a 4.000 s plan (1 segment, 0 singular crossings) from ~/plan'
    assert wait_until(lambda: expected in notes, 5), notes
    assert wait_until(lambda: any(msg.status[0].message == 'executing' for msg in statuses), 5)


def cv_qos():
    """Return the planner's latched QoS of its plan messages."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def test_goal_topic_starts_a_maneuver(harness, fake_planner):
    node, sim = start(harness)
    pub = harness.client.create_publisher(JointState, f'{harness.namespace}/goal', 10)
    goal = [0.5, 0.5, 0.1, 0.2, 0.3]
    assert wait_until(lambda: pub.get_subscription_count() > 0, 5)
    pub.publish(cv.joint_state_from_configuration(goal, 0))
    assert wait_until(lambda: node.state == 'executing', 10)
    assert list(node.get_parameter('goal').value) == goal


def test_refused_parameters_keep_old_values(harness, fake_planner):
    node, _ = start(harness)
    bad = [
        Parameter('hitch_length', value=-1.0),
        Parameter('hitch_length', value=float('nan')),
        Parameter('mode', value='fast'),
        Parameter('goal', value=[0.0, 1.0]),
        Parameter('goal', value=[0.0, float('nan'), 0.0, 0.0, 0.0]),
        Parameter('trailers', value=3),
        Parameter('command_rate', value=0.0),
        Parameter('frame_id', value=' '),
        Parameter('max_speed', value='fast'),
    ]
    for parameter in bad:
        result = node.set_parameters([parameter])[0]
        assert not result.successful, parameter.name
        assert result.reason
    assert node.get_parameter('hitch_length').value == 1.0
    assert node.get_parameter('mode').value == 'gentle'
    assert list(node.get_parameter('goal').value) == GOAL
    assert node.set_parameters([Parameter('mode', value='minimal')])[0].successful
    assert harness.trigger(plan_name(harness)).success


def test_stale_configuration_stops_and_recovers(harness, fake_planner):
    """Simulator killed mid-maneuver: zero velocity and failed; then plans again."""
    from trailer_planner_ros.simulator_node import TrailerSimulatorNode
    commands = harness.record(TwistStamped, f'{harness.namespace}/cmd_vel', 100)
    node, sim = start(harness, planner={'use_sim_time': False, 'stale_timeout': 0.3},
                      simulator={'publish_clock': False})
    assert harness.trigger(plan_name(harness)).success
    assert wait_until(lambda: node.state == 'executing', 5)
    time.sleep(0.5)
    assert node.state == 'executing', node.status_values()
    harness.detach(sim)
    killed = time.monotonic()
    assert wait_until(lambda: node.state == 'failed', 10.0)
    # stale_timeout (0.3 s) plus scheduling latency, generous for a loaded 2-core CI box.
    assert time.monotonic() - killed < 0.3 + 1.5
    assert 'stale' in node.status_values()['last_error']
    assert wait_until(lambda: commands[-1].twist.linear.x == 0.0, 1.0)
    refused = harness.trigger(plan_name(harness))
    assert not refused.success
    assert json.loads(refused.message)['error'] == 'StaleConfiguration'
    harness.destroy(sim)  # long off the executor now: destroying it races with nothing
    harness.add(TrailerSimulatorNode(
        namespace=harness.namespace, context=harness.context,
        parameter_overrides=harness.overrides({'publish_clock': False})))
    assert wait_until(lambda: harness.trigger(plan_name(harness)).success, 5.0, 0.1)
    assert node.state == 'executing'


def test_planner_killed_simulator_watchdog_stops(harness, fake_planner):
    node, sim = start(harness, simulator={'command_timeout': 0.2})
    assert harness.trigger(plan_name(harness)).success
    assert wait_until(lambda: sim.simulated_time > 1.0, 10)
    harness.detach(node)
    killed_at = sim.simulated_time
    assert wait_until(lambda: sim._command_timed_out, 5)
    stopped_at = sim.simulated_time
    assert stopped_at - killed_at < 0.2 + 0.1
    frozen = sim.configuration
    time.sleep(0.3)
    assert np.array_equal(frozen, sim.configuration)


def test_simulator_reset_and_disturbance(harness, fake_planner):
    _, sim = start(harness)
    pub = harness.client.create_publisher(JointState, f'{harness.namespace}/disturbance', 10)
    assert wait_until(lambda: pub.get_subscription_count() > 0, 5)
    msg = JointState()
    msg.name, msg.position = ['theta_1'], [0.05]
    pub.publish(msg)
    assert wait_until(lambda: sim.configuration[3] == 0.05, 5)
    msg.name, msg.position = ['theta_9'], [1.0]
    pub.publish(msg)
    response = harness.trigger(f'{harness.namespace}/trailer_simulator/reset')
    assert response.success
    assert json.loads(response.message)['configuration'] == [0.0] * 5
    assert np.array_equal(sim.configuration, np.zeros(5))


def slow_planner(monkeypatch):
    """Replace the core planner by one that waits for ``release``; return the events."""
    release = threading.Event()
    entered = threading.Event()
    made: list = []

    def slow_plan(start, goal, **kwargs):
        entered.set()
        assert release.wait(30), 'the test never released the planner'
        plan = OpenLoopPlan(start, 1.0, wiggle(1.0, 0.2, 0.1), hitch_length=1.0)
        made.append((plan, np.array(goal, dtype=float)))
        return plan

    monkeypatch.setattr(planner_node, 'make_plan', slow_plan)
    return release, entered, made


def call_plan(harness):
    """Send a ~/plan request; return its future."""
    client = harness.client.create_client(Trigger, plan_name(harness),
                                          callback_group=harness.group)
    assert client.wait_for_service(timeout_sec=10)
    return client.call_async(Trigger.Request())


def test_cancel_while_planning_abandons_the_plan(harness, monkeypatch):
    """~/cancel during planning: configurations go on, the plan is never executed."""
    release, entered, made = slow_planner(monkeypatch)
    commands = harness.record(TwistStamped, f'{harness.namespace}/cmd_vel', 1000)
    node, sim = start(harness)
    pending = call_plan(harness)
    assert entered.wait(10), 'the plan request did not reach the planner'
    assert node.status_values()['phase'] == 'planning for ~/plan'
    received = node._latest.received_wall
    cancel = harness.trigger(f'{harness.namespace}/trailer_planner/cancel', timeout=5)
    assert cancel.success
    assert json.loads(cancel.message) == {'state': 'idle', 'was_executing': False,
                                          'was_planning': True, 'abandoned': '~/plan'}
    assert wait_until(lambda: commands, 5), 'no zero command after the cancel'
    assert wait_until(lambda: node._latest.received_wall > received, 5), \
        'configurations stopped while planning'
    assert not pending.done()
    release.set()
    assert wait_until(pending.done, 10)
    answer = pending.result()
    assert not answer.success
    assert json.loads(answer.message)['error'] == 'Cancelled', answer.message
    assert len(made) == 1  # the plan was made, then refused
    time.sleep(1.0)
    assert node.state == 'idle' and node._execution is None
    assert all(c.twist.linear.x == 0.0 and c.twist.angular.z == 0.0 for c in commands)
    assert np.array_equal(sim.configuration, np.zeros(5))
    assert json.loads(harness.trigger(
        f'{harness.namespace}/trailer_planner/cancel').message)['was_planning'] is False


def test_plan_while_planning_preempts_the_pending_plan(harness, monkeypatch):
    release, entered, made = slow_planner(monkeypatch)
    node, sim = start(harness)
    first = call_plan(harness)
    assert entered.wait(10)
    second = call_plan(harness)
    # The second request abandons the first at once, while its plan is still computed.
    assert wait_until(lambda: node._generation >= 2, 5)
    release.set()
    assert wait_until(lambda: first.done() and second.done(), 20)
    refused = json.loads(first.result().message)
    assert not first.result().success and refused['error'] == 'Preempted', refused
    assert second.result().success, second.result().message
    summary = json.loads(second.result().message)
    assert summary['abandoned'] == '~/plan' and summary['preempted'] is False
    assert len(made) == 2
    assert wait_until(lambda: node.state == 'done', 30)
    assert node._final_error is not None


def test_goal_while_planning_preempts_the_pending_plan(harness, monkeypatch):
    release, entered, made = slow_planner(monkeypatch)
    node, sim = start(harness)
    pending = call_plan(harness)
    assert entered.wait(10)
    pub = harness.client.create_publisher(JointState, f'{harness.namespace}/goal', 10)
    goal = [0.5, 0.5, 0.1, 0.2, 0.3]
    assert wait_until(lambda: pub.get_subscription_count() > 0, 5)
    pub.publish(cv.joint_state_from_configuration(goal, 0))
    assert wait_until(lambda: node._planning_for == 'goal topic', 5)
    release.set()
    assert wait_until(pending.done, 20)
    refused = json.loads(pending.result().message)
    assert not pending.result().success and refused['error'] == 'Preempted', refused
    assert 'goal topic' in refused['reason']
    assert wait_until(lambda: len(made) == 2, 10)
    assert np.array_equal(made[-1][1], goal)  # the plan executed is the goal's
    assert wait_until(lambda: node.state == 'done', 30)
    assert node._execution is None and node.status_values()['last_error'] == ''


@pytest.mark.parametrize('sim_time', [False, True])
def test_status_cadence_with_running_and_paused_command_timer(harness, sim_time):
    """Status goes out at 5 Hz after ticks, at 2.5 Hz from the watchdog without them.

    The command timer does not fire with sim time and no /clock publisher.
    """
    from diagnostic_msgs.msg import DiagnosticArray
    ns = f'{harness.namespace}/cadence_{int(sim_time)}'
    status = harness.record(DiagnosticArray, f'{ns}/status', 50)
    harness.add(planner_node.TrailerPlannerNode(
        namespace=ns, context=harness.context,
        parameter_overrides=harness.overrides({'use_sim_time': sim_time})))
    assert wait_until(lambda: len(status) >= 2, 10), 'no status'
    first = len(status)
    time.sleep(4.0)
    rate = (len(status) - first) / 4.0
    expected = 1.0 / (2.0 * planner_node.VISUAL_PERIOD) if sim_time \
        else 1.0 / planner_node.VISUAL_PERIOD
    assert expected * 0.6 <= rate <= expected * 1.2, rate
    assert status[-1].status[0].message == 'idle'


def test_a_successful_plan_clears_the_last_error(harness, fake_planner):
    node, sim = start(harness)
    node.set_parameters([Parameter('command_rate', value=-1.0)])  # refused: an error
    assert 'command_rate' in node.status_values()['last_error']
    assert harness.trigger(plan_name(harness)).success
    assert node.status_values()['last_error'] == ''
    assert wait_until(lambda: node.state == 'done', 30)
    assert node.status_values()['last_error'] == ''
