"""Tests of the serialized Path and JointTrajectory builders against rclpy's serializer."""

from __future__ import annotations

import math

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from trailer_planner_ros import cdr
from trailer_planner_ros.conversions import ns_to_time

pytestmark = pytest.mark.timeout(60)

#: Frame names of every length modulo 8 (the padding before each pose's doubles
#: depends on it), and a non-ASCII one.
FRAMES = ['', 'm', 'ab', 'map', 'odom', 'world', 'frame6', 'frame_7', 'frame_08', 'ξ_frame']


def reference_path(stamp_ns, frame, stamps, xy, yaw) -> Path:
    msg = Path()
    msg.header.stamp, msg.header.frame_id = ns_to_time(stamp_ns), frame
    for ns, (x, y), angle in zip(stamps, xy, yaw):
        pose = PoseStamped()
        pose.header.stamp, pose.header.frame_id = ns_to_time(int(ns)), frame
        pose.pose.position.x, pose.pose.position.y = float(x), float(y)
        pose.pose.orientation.z = math.sin(0.5 * angle)
        pose.pose.orientation.w = math.cos(0.5 * angle)
        msg.poses.append(pose)
    return msg


@pytest.mark.parametrize('frame', FRAMES)
@pytest.mark.parametrize('count', [0, 1, 2, 3, 50])
def test_path_bytes_deserialize_to_the_same_path(frame, count):
    rng = np.random.default_rng(count + 11 * len(frame))
    stamps = rng.integers(0, 10**11, count)
    xy, yaw = rng.normal(scale=30.0, size=(count, 2)), rng.uniform(-7.0, 7.0, count)
    data = cdr.path_bytes(123_456_789_012, frame, stamps, xy, yaw)
    assert data[:4] == cdr.ENCAPSULATION
    expected = reference_path(123_456_789_012, frame, stamps, xy, yaw)
    assert deserialize_message(data, Path) == expected
    # rclpy's buffer can be longer (zero tail), never shorter than the message
    assert len(data) <= len(serialize_message(expected))


@pytest.mark.parametrize('frame', FRAMES[:9])
@pytest.mark.parametrize('joints', [0, 1, 3, 5, 8])
@pytest.mark.parametrize('count', [0, 1, 4])
def test_joint_trajectory_bytes_deserialize_to_the_same_trajectory(frame, joints, count):
    rng = np.random.default_rng(100 * joints + count + len(frame))
    names = [f'joint_{k}' + 'x' * k for k in range(joints)]
    offsets = rng.integers(0, 10**12, count)
    positions, velocities = rng.normal(size=(2, count, joints))
    data = cdr.joint_trajectory_bytes(7, frame, names, offsets, positions, velocities)
    expected = JointTrajectory()
    expected.header.stamp, expected.header.frame_id = ns_to_time(7), frame
    expected.joint_names = names
    for ns, q, dq in zip(offsets, positions, velocities):
        point = JointTrajectoryPoint()
        point.positions, point.velocities = q.tolist(), dq.tolist()
        point.time_from_start.sec, point.time_from_start.nanosec = divmod(int(ns), 10**9)
        expected.points.append(point)
    assert deserialize_message(data, JointTrajectory) == expected


def test_negative_stamps_are_clamped_like_the_message_builders():
    data = cdr.path_bytes(-5, 'map', np.array([-3]), np.zeros((1, 2)), np.zeros(1))
    path = deserialize_message(data, Path)
    assert (path.header.stamp.sec, path.header.stamp.nanosec) == (0, 0)
    assert (path.poses[0].header.stamp.sec, path.poses[0].header.stamp.nanosec) == (0, 0)


def test_mismatched_lengths_are_refused():
    with pytest.raises(ValueError, match='as many stamps, positions and yaws, got 2, 3'):
        cdr.path_bytes(0, 'map', np.zeros(2, int), np.zeros((3, 2)), np.zeros(3))
    with pytest.raises(ValueError, match=r'shape \(2, 3\), got \(2, 2\)'):
        cdr.joint_trajectory_bytes(0, 'map', ['a', 'b', 'c'], np.zeros(2, int),
                                   np.zeros((2, 2)), np.zeros((2, 2)))
