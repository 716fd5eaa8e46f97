"""Conversions between ROS 2 messages and the planning core's arrays and plans.

This is the only module that knows both the message types and the core: the nodes
convert a message with a function from here, call the core, and convert the result
back. Every rejection raises :class:`~trailer_planner_ros.core.ConfigurationError`
with a message that names the offending entry.

Configurations are ``(x, y, theta_0, ..., theta_n)``: the midpoint of the last
trailer's axle in m and the headings in rad (theta_0 the last trailer, theta_n the
car). Commands are ``(v1, v2)``: the car's yaw rate in rad/s and speed in m/s.
"""

from __future__ import annotations

import json
import math
from typing import Any, Iterable, Optional

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, PoseStamped, Quaternion, TwistStamped
from nav_msgs.msg import Odometry, Path
import numpy as np
from numpy.typing import ArrayLike
from sensor_msgs.msg import JointState
from std_msgs.msg import ColorRGBA, Header
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from visualization_msgs.msg import Marker, MarkerArray

from . import cdr, schemas
from .core import ConfigurationError, velocity

__all__ = [
    'configuration_names', 'configuration_from_joint_state', 'offsets_from_joint_state',
    'joint_state_from_configuration', 'twist_from_commands', 'commands_from_twist',
    'time_to_ns', 'ns_to_time', 'path_from_plan', 'trajectory_from_plan', 'plan_samples',
    'path_bytes_from_plan', 'trajectory_bytes_from_plan',
    'body_positions',
    'markers_for', 'plan_path_xy', 'diagnostic_array', 'plan_summary', 'plan_response_json',
    'error_json', 'cancel_json', 'reset_json', 'odometry_from_configuration', 'BASE_FRAME',
    'MAX_SAMPLES', 'VISUAL_RATE',
    'MARKER_PATH_POINTS',
]

#: Frame of the car (REP-105 ``base_link``: at the midpoint of the car's rear axle, x
#: forward along theta_n, z up): the frame of cmd_vel and of the odometry's twist.
BASE_FRAME = 'base_link'
#: Largest number of samples in a published path or trajectory.
MAX_SAMPLES = 2000
#: Largest number of joint entries looked at in a JointState (longer ones are refused).
MAX_ENTRIES = 64


def configuration_names(trailers: int) -> list:
    """Return ``['x', 'y', 'theta_0', ..., 'theta_<trailers>']``."""
    return ['x', 'y'] + [f'theta_{i}' for i in range(int(trailers) + 1)]


def _named_values(msg: JointState, trailers: int, what: str) -> dict:
    """Return name → float of ``msg`` after checking names, lengths and duplicates."""
    names = list(msg.name)
    positions = list(msg.position)
    if len(names) > MAX_ENTRIES:
        raise ConfigurationError(f'{what}: {len(names)} names, more than {MAX_ENTRIES}')
    if len(positions) != len(names):
        raise ConfigurationError(
            f'{what}: {len(names)} names but {len(positions)} positions')
    expected = configuration_names(trailers)
    seen: dict = {}
    for name, value in zip(names, positions):
        if name in seen:
            raise ConfigurationError(f'{what}: duplicate joint name {name!r}')
        seen[name] = float(value)
    extra = [n for n in names if n not in expected]
    if extra:
        raise ConfigurationError(
            f'{what}: unknown joint names {extra} (expected {", ".join(expected)} '
            f'for {trailers} trailers)')
    bad = [n for n in names if not math.isfinite(seen[n])]
    if bad:
        raise ConfigurationError(
            f'{what}: non-finite values for ' + ', '.join(f'{n}={seen[n]!r}' for n in bad))
    return seen


def configuration_from_joint_state(msg: JointState, trailers: int,
                                   what: str = 'configuration') -> np.ndarray:
    """Read a full configuration from a JointState (names in any order).

    Parameters
    ----------
    msg : sensor_msgs.msg.JointState
        ``name`` must hold x, y, theta_0..theta_<trailers> exactly once each, with
        finite ``position`` values; ``velocity`` and ``effort`` are ignored.
    trailers : int
        Number of trailers n.
    what : str
        Name used in error messages (``'configuration'``, ``'goal'``).

    Returns
    -------
    numpy.ndarray, shape (trailers + 3,)

    Raises
    ------
    ConfigurationError
        Missing, unknown, duplicate or non-finite entries, or name/position lengths
        that differ; the message says which.
    """
    values = _named_values(msg, trailers, what)
    expected = configuration_names(trailers)
    missing = [n for n in expected if n not in values]
    if missing:
        raise ConfigurationError(f'{what}: missing joint names {missing}')
    return np.array([values[n] for n in expected], dtype=float)


def offsets_from_joint_state(msg: JointState, trailers: int,
                             what: str = 'disturbance') -> np.ndarray:
    """Read a partial configuration offset (absent names count as 0).

    Raises
    ------
    ConfigurationError
        Unknown, duplicate or non-finite entries, or lengths that differ.
    """
    values = _named_values(msg, trailers, what)
    return np.array([values.get(n, 0.0) for n in configuration_names(trailers)], dtype=float)


def time_to_ns(stamp: Time) -> int:
    """Return a ``builtin_interfaces/Time`` in integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_time(ns: int) -> Time:
    """Return integer nanoseconds (>= 0) as a ``builtin_interfaces/Time``."""
    ns = max(0, int(ns))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _set_time(field: Any, ns: int) -> None:
    """Set a Time or Duration field in place from integer nanoseconds (>= 0).

    Much faster than building a new message for every pose of a long plan.
    """
    field.sec, field.nanosec = divmod(max(0, ns), 1_000_000_000)


def joint_state_from_configuration(zeta: ArrayLike, stamp_ns: int,
                                   frame_id: str = '') -> JointState:
    """Build the JointState of a configuration (names x, y, theta_0..theta_n)."""
    z = np.asarray(zeta, dtype=float)
    msg = JointState()
    msg.header = Header(stamp=ns_to_time(stamp_ns), frame_id=frame_id)
    msg.name = configuration_names(z.size - 3)
    msg.position = [float(v) for v in z]
    return msg


def twist_from_commands(v1: float, v2: float, stamp_ns: int,
                        frame_id: str = BASE_FRAME) -> TwistStamped:
    """Build cmd_vel: ``linear.x = v2`` (m/s), ``angular.z = v1`` (rad/s)."""
    msg = TwistStamped()
    msg.header = Header(stamp=ns_to_time(stamp_ns), frame_id=frame_id)
    msg.twist.linear.x = float(v2)
    msg.twist.angular.z = float(v1)
    return msg


def commands_from_twist(msg: TwistStamped) -> tuple:
    """Return ``(v1, v2)`` = (angular.z, linear.x) of a cmd_vel message.

    Raises
    ------
    ConfigurationError
        Either value is not finite.
    """
    v1 = float(msg.twist.angular.z)
    v2 = float(msg.twist.linear.x)
    if not (math.isfinite(v1) and math.isfinite(v2)):
        raise ConfigurationError(
            f'cmd_vel: non-finite command angular.z={v1!r}, linear.x={v2!r}')
    return v1, v2


def _yaw_quaternion(yaw: float) -> Quaternion:
    return Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2.0), w=math.cos(yaw / 2.0))


def plan_samples(plan: Any, rate_hz: float, max_samples: int = MAX_SAMPLES) -> Any:
    """Sample a plan for its messages: at ``rate_hz``, reduced to ``max_samples``.

    The rate is never reduced below 1 Hz, so a plan longer than ``max_samples − 1``
    seconds gets one sample per second (and t = T) instead.
    """
    duration = float(plan.duration)
    rate = float(rate_hz)
    if duration > 0.0:
        rate = min(rate, max(1.0, (max_samples - 1) / duration))
    return plan.sample(rate)


#: Sampling rate (Hz) of planned_path and planned_trajectory (before MAX_SAMPLES).
VISUAL_RATE = 20.0
#: Most points of the path marker.
MARKER_PATH_POINTS = 1000


def _path_arrays(samples: Any, stamp_ns: int) -> tuple:
    """Return the pose stamps (ns), positions (m) and yaws (rad) of a plan's samples."""
    zeta = np.asarray(samples.configuration, dtype=float)
    stamps = stamp_ns + np.round(np.asarray(samples.t, dtype=float) * 1e9).astype(np.int64)
    return stamps, zeta[:, :2], zeta[:, 2]


def _trajectory_arrays(plan: Any, samples: Any) -> tuple:
    """Return time_from_start (ns), positions and velocities of a plan's samples."""
    zeta = np.asarray(samples.configuration, dtype=float)
    rates = velocity(zeta, np.asarray(samples.v1, dtype=float),
                     np.asarray(samples.v2, dtype=float), float(plan.hitch_length))
    offsets = np.round(np.asarray(samples.t, dtype=float) * 1e9).astype(np.int64)
    return offsets, zeta, rates


def path_from_plan(plan: Any, stamp_ns: int, frame_id: str, rate_hz: float = VISUAL_RATE,
                   samples: Any = None) -> Path:
    """Build the nav_msgs/Path of the last trailer's axle midpoint along a plan.

    Parameters
    ----------
    plan : Plan
        The core's plan (``sample``, ``duration``).
    stamp_ns : int
        Stamp of the path; pose ``i`` is stamped ``stamp_ns + t_i``.
    frame_id : str
    rate_hz : float
        Sampling rate (reduced so that at most :data:`MAX_SAMPLES` poses are sent, but
        not below 1 Hz: see :func:`plan_samples`).
    samples : PlanSamples, optional
        ``plan_samples(plan, rate_hz)`` when already computed (shared with
        :func:`trajectory_from_plan`).

    See Also
    --------
    path_bytes_from_plan : the same message serialized, 20 times faster to build.
    """
    if samples is None:
        samples = plan_samples(plan, rate_hz)
    msg = Path()
    msg.header = Header(stamp=ns_to_time(stamp_ns), frame_id=frame_id)
    stamps, xy, yaw = _path_arrays(samples, stamp_ns)
    rows = zip(stamps.tolist(), xy[:, 0].tolist(), xy[:, 1].tolist(),
               np.sin(0.5 * yaw).tolist(), np.cos(0.5 * yaw).tolist())
    poses = []
    for ns, x, y, qz, qw in rows:
        # Field by field: much faster than building Header, Point and Quaternion.
        pose = PoseStamped()
        header = pose.header
        _set_time(header.stamp, ns)
        header.frame_id = frame_id
        position, orientation = pose.pose.position, pose.pose.orientation
        position.x, position.y = x, y
        orientation.z, orientation.w = qz, qw
        poses.append(pose)
    msg.poses = poses
    return msg


def path_bytes_from_plan(plan: Any, stamp_ns: int, frame_id: str, samples: Any) -> bytes:
    """Return :func:`path_from_plan` serialized (for ``Publisher.publish``), from arrays.

    A 2000-pose path takes about 1 ms here against 26 ms as message objects (see
    :mod:`.cdr`).
    """
    stamps, xy, yaw = _path_arrays(samples, stamp_ns)
    return cdr.path_bytes(max(0, int(stamp_ns)), frame_id, stamps, xy, yaw)


def trajectory_from_plan(plan: Any, stamp_ns: int, frame_id: str,
                         rate_hz: float = VISUAL_RATE, samples: Any = None) -> JointTrajectory:
    """Build the trajectory_msgs/JointTrajectory of a plan.

    Positions are the configuration, velocities its derivative from the model
    (``velocity(zeta, v1, v2, L)``), ``time_from_start`` the plan time. ``samples`` as
    in :func:`path_from_plan`; :func:`trajectory_bytes_from_plan` builds the same message
    serialized.
    """
    if samples is None:
        samples = plan_samples(plan, rate_hz)
    offsets, zeta, rates = _trajectory_arrays(plan, samples)
    msg = JointTrajectory()
    msg.header = Header(stamp=ns_to_time(stamp_ns), frame_id=frame_id)
    msg.joint_names = configuration_names(zeta.shape[1] - 3)
    points = []
    for ns, z, r in zip(offsets.tolist(), zeta.tolist(), rates.tolist()):
        point = JointTrajectoryPoint()
        point.positions = z
        point.velocities = r
        _set_time(point.time_from_start, ns)
        points.append(point)
    msg.points = points
    return msg


def trajectory_bytes_from_plan(plan: Any, stamp_ns: int, frame_id: str,
                               samples: Any) -> bytes:
    """Return :func:`trajectory_from_plan` serialized (for ``Publisher.publish``)."""
    offsets, zeta, rates = _trajectory_arrays(plan, samples)
    return cdr.joint_trajectory_bytes(max(0, int(stamp_ns)), frame_id,
                                      configuration_names(zeta.shape[1] - 3), offsets,
                                      zeta, rates)


def body_positions(zeta: ArrayLike, hitch_length: float) -> np.ndarray:
    """Axle midpoints of every body, shape (n + 1, 2), from the last trailer to the car.

    Trailer ``j`` is hitched to the axle midpoint of body ``j + 1`` by a bar of length
    L along its own heading, so body ``i`` sits at
    ``(x, y) + L * sum_{j=0..i-1} (cos theta_j, sin theta_j)``.
    """
    z = np.asarray(zeta, dtype=float)
    theta = z[2:]
    steps = float(hitch_length) * np.stack([np.cos(theta[:-1]), np.sin(theta[:-1])],
                                           axis=-1)
    points = np.vstack([z[:2], z[:2] + np.cumsum(steps, axis=0)]) if theta.size > 1 \
        else z[None, :2]
    return points


def _body_markers(ns: str, zeta: np.ndarray, hitch_length: float, header: Header,
                  color: ColorRGBA) -> list:
    points = body_positions(zeta, hitch_length)
    out = []
    for i, (p, yaw) in enumerate(zip(points, zeta[2:])):
        marker = Marker(header=header, ns=ns, id=i, type=Marker.CUBE, action=Marker.ADD)
        marker.pose.position = Point(x=float(p[0]), y=float(p[1]), z=0.1 * hitch_length)
        marker.pose.orientation = _yaw_quaternion(float(yaw))
        marker.scale.x = 0.6 * hitch_length
        marker.scale.y = 0.35 * hitch_length
        marker.scale.z = 0.2 * hitch_length
        marker.color = color
        out.append(marker)
    return out


def odometry_from_configuration(zeta: ArrayLike, v1: float, v2: float, stamp_ns: int,
                                frame_id: str, hitch_length: float,
                                child_frame_id: str = BASE_FRAME) -> Odometry:
    """Return the car's odometry (REP-105) at configuration ``zeta`` under (v1, v2).

    Parameters
    ----------
    zeta : array_like, shape (n + 3,)
        Configuration (x, y, theta_0..theta_n), x and y in m in ``frame_id``.
    v1, v2 : float
        The command in force: yaw rate (rad/s) and speed (m/s) of the car.
    stamp_ns : int
        Time the configuration refers to (ns).
    frame_id : str
        Fixed frame of the pose (``odom``).
    hitch_length : float
        L in m: the car's axle is ``n`` hitches ahead of the last trailer's
        (:func:`body_positions`).
    child_frame_id : str
        Frame of the twist (the car, ``base_link``).

    Returns
    -------
    nav_msgs.msg.Odometry
        Pose: the midpoint of the car's axle, heading theta_n; twist in the car's
        frame: ``linear.x = v2``, ``angular.z = v1`` (the car does not slip sideways).
        The covariances are zero: the simulator's state is exact (noise aside).
    """
    z = np.asarray(zeta, dtype=float)
    car = body_positions(z, hitch_length)[-1]
    msg = Odometry()
    msg.header = Header(stamp=ns_to_time(stamp_ns), frame_id=frame_id)
    msg.child_frame_id = child_frame_id
    msg.pose.pose.position = Point(x=float(car[0]), y=float(car[1]), z=0.0)
    msg.pose.pose.orientation = _yaw_quaternion(float(z[-1]))
    msg.twist.twist.linear.x = float(v2)
    msg.twist.twist.angular.z = float(v1)
    return msg


def plan_path_xy(plan: Any, samples: Any = None) -> np.ndarray:
    """Sample the last trailer's axle along ``plan`` for the path marker.

    ``samples`` (optional) is ``plan_samples(plan, ...)`` when already computed: every
    k-th of them is taken (at most :data:`MARKER_PATH_POINTS`, the last one included)
    instead of sampling the plan again.

    Returns
    -------
    numpy.ndarray, shape (k, 2)
        (x, y) in m: 20 Hz for plans up to 50 s, then at most
        :data:`MARKER_PATH_POINTS` points (but at least 1 Hz, see :func:`plan_samples`).
    """
    if samples is None:
        samples = plan_samples(plan, VISUAL_RATE, MARKER_PATH_POINTS)
    xy = np.asarray(samples.configuration, dtype=float)[:, :2]
    stride = -(-(len(xy) - 1) // (MARKER_PATH_POINTS - 1))
    return np.concatenate([xy[:-1:stride], xy[-1:]]) if stride > 1 else xy


def markers_for(zeta: Optional[ArrayLike], hitch_length: float, frame_id: str,
                stamp_ns: int, plan: Any = None, goal: Optional[ArrayLike] = None,
                samples: Any = None) -> MarkerArray:
    """Build RViz markers: bodies and hitches at ``zeta``, the plan's path, the goal.

    Any of ``zeta``, ``plan`` and ``goal`` may be ``None``; their markers are left out.
    ``samples`` (optional) is ``plan_samples(plan, ...)`` when already computed (see
    :func:`plan_path_xy`).
    """
    header = Header(stamp=ns_to_time(stamp_ns), frame_id=frame_id)
    array = MarkerArray()
    items: list = []
    if zeta is not None:
        z = np.asarray(zeta, dtype=float)
        items += _body_markers('bodies', z, hitch_length, header,
                               ColorRGBA(r=0.2, g=0.4, b=0.9, a=1.0))
        hitches = Marker(header=header, ns='hitches', id=0, type=Marker.LINE_LIST,
                         action=Marker.ADD)
        hitches.scale.x = 0.05 * hitch_length
        hitches.color = ColorRGBA(r=0.1, g=0.1, b=0.1, a=1.0)
        hitches.pose.orientation.w = 1.0
        points = body_positions(z, hitch_length)
        for a, b in zip(points[:-1], points[1:]):
            hitches.points.append(Point(x=float(a[0]), y=float(a[1]), z=0.1 * hitch_length))
            hitches.points.append(Point(x=float(b[0]), y=float(b[1]), z=0.1 * hitch_length))
        items.append(hitches)
    if plan is not None:
        xy = plan_path_xy(plan, samples)
        path = Marker(header=header, ns='path', id=0, type=Marker.LINE_STRIP,
                      action=Marker.ADD)
        path.scale.x = 0.03 * hitch_length
        path.color = ColorRGBA(r=0.9, g=0.5, b=0.1, a=1.0)
        path.pose.orientation.w = 1.0
        path.points = [Point(x=float(c[0]), y=float(c[1]), z=0.0) for c in xy]
        items.append(path)
    if goal is not None:
        items += _body_markers('goal', np.asarray(goal, dtype=float), hitch_length, header,
                               ColorRGBA(r=0.1, g=0.8, b=0.2, a=0.4))
    array.markers = items
    return array


def _text(value: Any) -> str:
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, tuple, np.ndarray)):
        return json.dumps([float(v) for v in value])
    return str(value)


def diagnostic_array(name: str, state: str, stamp_ns: int, values: dict,
                     hardware_id: str = 'trailer_planner') -> DiagnosticArray:
    """Build the status message: one DiagnosticStatus, level ERROR when failed.

    Parameters
    ----------
    name : str
        Status name, e.g. ``'/trailer_planner: execution'``.
    state : {'idle', 'executing', 'done', 'failed'}
        Goes into ``message`` and into the ``state`` value.
    stamp_ns : int
    values : dict
        Further key/value pairs (floats rendered with ``repr``, arrays as JSON).
    hardware_id : str
    """
    status = DiagnosticStatus()
    status.level = DiagnosticStatus.ERROR if state == 'failed' else DiagnosticStatus.OK
    status.name = name
    status.message = state
    status.hardware_id = hardware_id
    status.values = [KeyValue(key='state', value=state)] + [
        KeyValue(key=str(k), value=_text(v)) for k, v in values.items()]
    msg = DiagnosticArray()
    msg.header = Header(stamp=ns_to_time(stamp_ns))
    msg.status = [status]
    return msg


def _floats(values: Iterable[float]) -> list:
    return [float(v) for v in values]


def plan_summary(plan: Any, preempted: bool = False, abandoned: Optional[str] = None) -> dict:
    """Return the ``~/plan`` response document of a plan, validated against its schema.

    ``preempted``: the plan replaced an executing maneuver; ``abandoned``: the origin
    of the request being planned that this one abandoned (``'~/plan'``, ``'goal topic'``
    or ``'replan'``), if any.

    Raises
    ------
    schemas.SchemaError
        The plan's numbers do not fit the schema (e.g. a NaN effort).
    """
    doc = {
        'trailers': int(plan.trailers),
        'mode': str(plan.mode),
        'hitch_length': float(plan.hitch_length),
        'start': _floats(plan.start),
        'goal': _floats(plan.goal),
        'duration': float(plan.duration),
        'segments': [{'pattern': str(s.pattern), 't_start': float(s.t_start),
                      't_end': float(s.t_end), 'reason': str(s.reason)}
                     for s in plan.segments],
        'singular_crossings': [{'joint': int(c.joint), 't': float(c.t)}
                               for c in plan.singular_crossings],
        'effort': float(plan.effort),
        'min_chart_margin': float(plan.min_chart_margin),
        'predicted_final_error': float(plan.predicted_final_error),
        'planning_time_s': float(plan.planning_time),
        'preempted': bool(preempted),
    }
    if callable(getattr(plan, 'digest', None)):
        # What identifies the plan: the same request gives the same digest everywhere.
        doc['digest'] = str(plan.digest())
        doc['search_steps'] = int(plan.search_steps)
    if abandoned is not None:
        doc['abandoned'] = str(abandoned)
    gain = float(getattr(plan, 'closed_loop_gain', float('nan')))
    if math.isfinite(gain):
        doc['closed_loop_gain'] = gain
    schemas.validate(doc, 'plan_response.schema.json')
    return doc


def plan_response_json(plan: Any, preempted: bool = False,
                       abandoned: Optional[str] = None) -> str:
    """Return :func:`plan_summary` as a JSON string."""
    return json.dumps(plan_summary(plan, preempted, abandoned), allow_nan=False)


def error_json(error: str, reason: str, state: str) -> str:
    """Return the failure document of a Trigger response (validated)."""
    doc = {'error': str(error) or 'Error', 'reason': str(reason) or 'unknown', 'state': state}
    schemas.validate(doc, 'error_response.schema.json')
    return json.dumps(doc)


def cancel_json(was_executing: bool, abandoned: Optional[str] = None) -> str:
    """Return the ``~/cancel`` response document (validated).

    Parameters
    ----------
    was_executing : bool
        A maneuver was stopped.
    abandoned : str, optional
        Origin of the request whose plan was being computed and is abandoned
        (``'~/plan'``, ``'goal topic'`` or ``'replan'``); ``None`` when none was.
    """
    doc: dict = {'state': 'idle', 'was_executing': bool(was_executing),
                 'was_planning': abandoned is not None}
    if abandoned is not None:
        doc['abandoned'] = str(abandoned)
    schemas.validate(doc, 'cancel_response.schema.json')
    return json.dumps(doc)


def reset_json(zeta: ArrayLike, stamp_ns: int) -> str:
    """Return the simulator's ``~/reset`` response document (validated)."""
    doc = {'configuration': _floats(zeta), 'stamp': max(0, int(stamp_ns)) / 1e9}
    schemas.validate(doc, 'reset_response.schema.json')
    return json.dumps(doc)
