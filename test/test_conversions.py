"""Tests of the message conversions, the schema validator and the integrator."""

from __future__ import annotations

import json
import math

from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import TwistStamped
from hypothesis import given, settings, strategies as st
import jsonschema
import numpy as np
from nav_msgs.msg import Path
import pytest
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from fakes import FakeCrossing, FakeSegment, OpenLoopPlan, wiggle
from trailer_planner_ros import conversions as cv, schemas
from trailer_planner_ros.core import ConfigurationError, velocity
from trailer_planner_ros.integration import fast_velocity, integrate_commands, rk4

pytestmark = pytest.mark.timeout(120)

NAMES = ['x', 'y', 'theta_0', 'theta_1', 'theta_2']


def state(names, values) -> JointState:
    msg = JointState()
    msg.name = list(names)
    msg.position = [float(v) for v in values]
    return msg


def test_names():
    assert cv.configuration_names(2) == NAMES
    assert cv.configuration_names(0) == ['x', 'y', 'theta_0']


def test_configuration_any_order():
    msg = state(['theta_2', 'x', 'theta_0', 'y', 'theta_1'], [5, 1, 3, 2, 4])
    assert cv.configuration_from_joint_state(msg, 2).tolist() == [1, 2, 3, 4, 5]


@pytest.mark.parametrize('names, values, match', [
    (['x', 'y', 'theta_0', 'theta_1'], [0, 0, 0, 0], r"missing joint names \['theta_2'\]"),
    (NAMES + ['theta_3'], [0] * 6, r"unknown joint names \['theta_3'\]"),
    (NAMES + ['wheel'], [0] * 6, r"unknown joint names \['wheel'\]"),
    (['x', 'x', 'theta_0', 'theta_1', 'theta_2'], [0] * 5, "duplicate joint name 'x'"),
    (NAMES, [0, math.nan, 0, 0, 0], 'non-finite values for y=nan'),
    (NAMES, [0, 0, 0, math.inf, 0], 'non-finite values for theta_1=inf'),
    (NAMES, [0, 0, 0, 0], '5 names but 4 positions'),
    ([], [], 'missing joint names'),
    ([f'j{i}' for i in range(100)], [0] * 100, 'more than 64'),
])
def test_configuration_rejected(names, values, match):
    msg = JointState()
    msg.name = names
    msg.position = [float(v) for v in values]
    with pytest.raises(ConfigurationError, match=match):
        cv.configuration_from_joint_state(msg, 2)


def test_goal_message_names_itself():
    with pytest.raises(ConfigurationError, match='^goal: missing'):
        cv.configuration_from_joint_state(state(['x'], [0]), 2, 'goal')


def test_offsets_partial():
    offset = cv.offsets_from_joint_state(state(['theta_1'], [0.05]), 2)
    assert offset.tolist() == [0, 0, 0, 0.05, 0]
    with pytest.raises(ConfigurationError, match='unknown'):
        cv.offsets_from_joint_state(state(['theta_9'], [0.05]), 2)


def test_joint_state_round_trip():
    zeta = np.array([1.0, -2.0, 0.1, 0.2, 0.3])
    msg = cv.joint_state_from_configuration(zeta, 3_500_000_001, 'odom')
    assert msg.name == NAMES
    assert msg.header.frame_id == 'odom'
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (3, 500_000_001)
    assert cv.time_to_ns(msg.header.stamp) == 3_500_000_001
    assert np.array_equal(cv.configuration_from_joint_state(msg, 2), zeta)


def test_twist_round_trip_and_rejection():
    msg = cv.twist_from_commands(0.25, -0.5, 10)
    assert msg.twist.linear.x == -0.5 and msg.twist.angular.z == 0.25
    assert msg.header.frame_id == cv.BASE_FRAME
    assert cv.commands_from_twist(msg) == (0.25, -0.5)
    bad = TwistStamped()
    bad.twist.linear.x = math.nan
    with pytest.raises(ConfigurationError, match='non-finite'):
        cv.commands_from_twist(bad)


def test_ns_to_time_clamps_negative():
    assert cv.time_to_ns(cv.ns_to_time(-5)) == 0


@pytest.fixture(scope='module')
def fake_plan():
    plan = OpenLoopPlan(np.array([0.0, 0.0, 0.0, 0.3, 0.6]), 2.0, wiggle(2.0))
    plan.segments = (FakeSegment('tan,R,R', 0.0, 1.0), FakeSegment('tan,R,S', 1.0, 2.0, 'via'))
    plan.singular_crossings = (FakeCrossing(2, 1.0),)
    return plan


def test_path_and_trajectory(fake_plan):
    path = cv.path_from_plan(fake_plan, 1_000_000_000, 'map', rate_hz=10.0)
    assert path.header.frame_id == 'map'
    assert len(path.poses) == 21
    last = path.poses[-1]
    assert cv.time_to_ns(last.header.stamp) == 3_000_000_000
    goal = fake_plan.goal
    assert last.pose.position.x == pytest.approx(goal[0])
    assert 2 * math.atan2(last.pose.orientation.z, last.pose.orientation.w) == \
        pytest.approx(goal[2])
    trajectory = cv.trajectory_from_plan(fake_plan, 0, 'map', rate_hz=10.0)
    assert trajectory.joint_names == NAMES
    assert len(trajectory.points) == 21
    point = trajectory.points[5]
    t = point.time_from_start.sec + point.time_from_start.nanosec * 1e-9
    assert t == pytest.approx(0.5)
    v1, v2 = fake_plan.command(t)
    expected = velocity(np.array(point.positions), v1, v2, 1.0)
    assert np.allclose(point.velocities, expected)


def test_builders_share_samples_and_the_serialized_ones_match(fake_plan):
    samples = cv.plan_samples(fake_plan, 1e3)
    path = cv.path_from_plan(fake_plan, 10**9, 'map', samples=samples)
    trajectory = cv.trajectory_from_plan(fake_plan, 10**9, 'map', samples=samples)
    assert len(path.poses) == len(trajectory.points) == len(samples.t) == cv.MAX_SAMPLES
    assert path.poses[7].pose.position.y == pytest.approx(samples.configuration[7][1])
    # the bytes the node publishes are the same messages
    assert deserialize_message(cv.path_bytes_from_plan(fake_plan, 10**9, 'map', samples),
                               Path) == path
    assert deserialize_message(cv.trajectory_bytes_from_plan(fake_plan, 10**9, 'map',
                                                             samples),
                               JointTrajectory) == trajectory


@pytest.mark.parametrize('count', [5, cv.MARKER_PATH_POINTS, cv.MARKER_PATH_POINTS + 1, 4001])
def test_path_marker_from_shared_samples(fake_plan, count):
    samples = cv.plan_samples(fake_plan, (count - 1) / fake_plan.duration, max_samples=count)
    assert len(samples.t) == count
    markers = cv.markers_for(None, 1.0, 'map', 0, fake_plan, None, samples=samples).markers
    points = [m for m in markers if m.ns == 'path'][0].points
    assert len(points) <= cv.MARKER_PATH_POINTS
    if count <= cv.MARKER_PATH_POINTS:
        assert len(points) == count
    else:
        assert len(points) > cv.MARKER_PATH_POINTS // 2
    first, last = samples.configuration[0], samples.configuration[-1]
    assert (points[0].x, points[0].y) == pytest.approx((first[0], first[1]))
    assert (points[-1].x, points[-1].y) == pytest.approx((last[0], last[1]))


def test_long_plans_are_subsampled(fake_plan):
    path = cv.path_from_plan(fake_plan, 0, 'map', rate_hz=1e6)
    assert len(path.poses) <= cv.MAX_SAMPLES


def test_body_positions_are_one_hitch_apart():
    zeta = np.array([1.0, 2.0, 0.1, 1.0, -0.7])
    points = cv.body_positions(zeta, 1.5)
    assert points.shape == (3, 2)
    assert np.allclose(points[0], [1.0, 2.0])
    assert np.allclose(np.linalg.norm(np.diff(points, axis=0), axis=1), 1.5)
    # The car's axle moves along the car's heading: check with the model.
    tau = np.array(velocity(zeta, 0.0, 1.0, 1.5))
    eps = 1e-7
    moved = cv.body_positions(zeta + eps * tau, 1.5)[-1]
    direction = (moved - points[-1]) / eps
    assert np.allclose(direction, [math.cos(zeta[4]), math.sin(zeta[4])], atol=1e-5)


def test_markers(fake_plan):
    array = cv.markers_for(fake_plan.start, 1.0, 'odom', 5, fake_plan, fake_plan.goal)
    by_ns: dict = {}
    for m in array.markers:
        by_ns.setdefault(m.ns, []).append(m)
        assert m.header.frame_id == 'odom'
    assert len(by_ns['bodies']) == 3 and len(by_ns['goal']) == 3
    assert len(by_ns['hitches'][0].points) == 4
    assert len(by_ns['path'][0].points) > 10
    assert cv.markers_for(None, 1.0, 'odom', 5).markers == []


def test_diagnostics():
    msg = cv.diagnostic_array('/p: execution', 'failed', 7,
                              {'progress': 0.5, 'goal': [1.0, 2.0]})
    status = msg.status[0]
    assert status.level == DiagnosticStatus.ERROR and status.message == 'failed'
    values = {kv.key: kv.value for kv in status.values}
    assert values['state'] == 'failed' and values['progress'] == '0.5'
    assert json.loads(values['goal']) == [1.0, 2.0]
    assert cv.diagnostic_array('n', 'done', 0, {}).status[0].level == DiagnosticStatus.OK


def _jsonschema(name):
    schema = schemas.load(name)
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def test_plan_summary_matches_schema(fake_plan):
    doc = json.loads(cv.plan_response_json(fake_plan, preempted=True))
    _jsonschema('plan_response.schema.json').validate(doc)
    assert doc['singular_crossings'] == [{'joint': 2, 't': 1.0}]
    assert doc['segments'][1]['pattern'] == 'tan,R,S' and doc['preempted'] is True
    assert doc['trailers'] == 2 and len(doc['goal']) == 5


def test_plan_summary_refuses_nan(fake_plan):
    plan = OpenLoopPlan(fake_plan.start, 1.0, wiggle(1.0))
    plan.effort = math.nan
    with pytest.raises(schemas.SchemaError, match=r'\$.effort'):
        cv.plan_summary(plan)


def test_other_documents_match_schemas():
    _jsonschema('error_response.schema.json').validate(
        json.loads(cv.error_json('NoGoal', 'goal not set', 'idle')))
    _jsonschema('cancel_response.schema.json').validate(json.loads(cv.cancel_json(True)))
    _jsonschema('reset_response.schema.json').validate(
        json.loads(cv.reset_json([0.0] * 5, 2_000_000_000)))
    with pytest.raises(schemas.SchemaError, match='not one of'):
        cv.error_json('X', 'y', 'sleeping')


documents = st.recursive(
    st.none() | st.booleans() | st.integers(-5, 5) | st.floats(-10, 10) | st.text(max_size=3),
    lambda children: st.lists(children, max_size=3) | st.dictionaries(
        st.sampled_from(['mode', 'effort', 'joint', 't', 'error', 'reason', 'state',
                         'segments']), children, max_size=4),
    max_leaves=8)


@settings(max_examples=300, deadline=None)
@given(documents, st.sampled_from(['plan_response.schema.json',
                                   'error_response.schema.json',
                                   'cancel_response.schema.json',
                                   'reset_response.schema.json']))
def test_validator_agrees_with_jsonschema(document, name):
    reference = _jsonschema(name).is_valid(document)
    try:
        schemas.validate(document, name)
        ours = True
    except schemas.SchemaError:
        ours = False
    assert ours == reference


finite = st.floats(-10, 10, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(st.lists(finite, min_size=3, max_size=9), finite, finite,
       st.floats(0.1, 5.0))
def test_fast_velocity_is_the_model(zeta, v1, v2, length):
    assert np.allclose(fast_velocity(zeta, v1, v2, length),
                       velocity(np.array(zeta), v1, v2, length), rtol=1e-12, atol=1e-12)


def test_integration_follows_commands():
    zeta = np.array([0.0, 0.0, 0.0, 0.2, 0.4])
    straight = rk4(np.zeros(5), 0.0, 1.0, 2.0, 1.0)
    assert np.allclose(straight, [2.0, 0, 0, 0, 0])
    commands = [(0, 0.3, 0.5), (500_000_000, -0.3, 0.5)]
    split = integrate_commands(zeta, 0, 1_000_000_000, commands, 1.0)
    first = rk4(zeta, 0.3, 0.5, 0.5, 1.0)
    assert np.allclose(split, rk4(first, -0.3, 0.5, 0.5, 1.0))
    # Before the first stamp the vehicle stands still.
    late = integrate_commands(zeta, 0, 1_000_000_000, [(600_000_000, 0.3, 0.5)], 1.0)
    assert np.allclose(late, rk4(zeta, 0.3, 0.5, 0.4, 1.0))


joint_names = st.sampled_from(NAMES + ['theta_3', 'z', '', 'theta_-1', 'X'])
values = st.floats(allow_nan=True, allow_infinity=True) | st.sampled_from(
    [1e308, -1e308, 5e-324, 0.0])


@settings(max_examples=500, deadline=None)
@given(st.lists(joint_names, max_size=8), st.lists(values, max_size=8),
       st.integers(0, 4))
def test_fuzzed_joint_states_raise_only_configuration_error(names, positions, trailers):
    msg = JointState()
    msg.name = names
    msg.position = positions
    try:
        zeta = cv.configuration_from_joint_state(msg, trailers)
    except ConfigurationError as exc:
        assert str(exc).startswith('configuration: ')
    else:
        assert zeta.shape == (trailers + 3,) and np.all(np.isfinite(zeta))
