"""Planner node ``trailer_planner``: exact plans for the n-trailer, executed closed loop.

Interfaces (machine-readable in ``msg_schemas/interfaces.json``): subscribes
``configuration`` and ``goal`` (sensor_msgs/JointState), serves ``~/plan`` and
``~/cancel`` (std_srvs/Trigger, JSON messages), publishes ``cmd_vel``
(geometry_msgs/TwistStamped), ``planned_path``, ``planned_trajectory``, ``markers``
and ``status``, the same diagnostics also on ``/diagnostics`` (docs/ros.md: frames,
QoS, time).

Execution. Commands are stamped on a grid of 1/``command_rate`` (node clock, so
simulated time with ``use_sim_time``). For the period starting at stamp t_k the node
predicts the configuration at t_k + dt/2 from the latest measurement (integrating the
model under the commands it has sent since the measurement's stamp) and evaluates the
plan's inverse feedback there (``Plan.feedback_commands``): a midpoint rule, so the
sampled loop stays second-order accurate. The node keeps its own plan time: where those
commands would exceed ``max_speed`` or ``max_yaw_rate`` (a gentle plan runs at one limit
or the other all along, and the feedback's correction adds to it), it advances along
the plan more slowly and scales the commands by the same factor (the same path: the
system is driftless), so cmd_vel stays within the limits (down to ``MIN_PACE``). When
the configuration predicted at t_k leaves the plan by more than ``replan_threshold``, or
leaves the plan's chart, the node stops (zero velocity from t_k on; the system is
driftless, so it stays where it is) and replans from there to the same goal.
``~/plan`` and a new ``goal`` while executing preempt the same way: stop, then plan from
the stopped configuration. When the latest configuration is older than
``stale_timeout`` (node time or wall time) the node commands zero velocity and reports
``failed``.

Cancel and preemption while planning. Every request (``~/plan``, ``goal``, an automatic
replan) carries a token, the request generation at its start. ``~/cancel``, a new
``goal`` and a new ``~/plan`` start a new generation: the request being planned is
abandoned (its worker call is interrupted, :meth:`PlanningProcess.abort`), zero
velocity is commanded at once, and a plan made for an out-of-date token is never
installed (the check and the install happen under one lock, so a plan that finishes
while ~/cancel runs is refused). The abandoned ``~/plan`` answers ``Cancelled`` or
``Preempted``; the ``~/cancel`` answer names the abandoned request.

Threads. Every callback is short, so the node runs under a single-threaded executor
(rclpy's multi-threaded executor costs milliseconds per callback in Python). Planning
(``~/plan``, ``goal``, replanning) runs on the node's own planning thread, one job at a
time: ``~/plan`` is an ``async`` service callback that awaits its job, so the command
timer, the configuration subscription, ``~/cancel`` and the wall-clock watchdog keep
running while a plan is computed. A plan's path, trajectory and markers (and for
~/plan its status and log line) go out from a third thread, so that a planning job
never waits for them (for ~/plan, once the answer is on its way). Status and markers
go out right after a command, so that building them never delays the next one. The
callback groups still make the node safe under a multi-threaded executor (``~/plan``'s
is reentrant, so that a new request can abandon one still awaiting its plan). Every
callback catches its exceptions: bad input is logged with its reason and the node
keeps working.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
import itertools
import math
import queue
import sys
import threading
import time
from typing import Any, Optional

import numpy as np
import rclpy
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.task import Future
from rclpy.qos import (DurabilityPolicy, QoSProfile, ReliabilityPolicy,
                       qos_profile_sensor_data)
from rcl_interfaces.msg import SetParametersResult
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Path
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from . import conversions, params
from .interrupts import InterruptRecord
from .core import ChartDomainError, ConfigurationError, Plan, TrailerPlannerError, error_name
from .core.tracking import Tracker, TrackingLaw, period_command
from .integration import integrate_commands, rk4
from .planning_process import PlanningAborted, PlanningProcess, PlanningProcessError

__all__ = ['TrailerPlannerNode', 'main', 'IDLE', 'EXECUTING', 'DONE', 'FAILED']

IDLE, EXECUTING, DONE, FAILED = 'idle', 'executing', 'done', 'failed'
#: Zero commands sent after a maneuver ends, is cancelled or fails.
ZERO_TICKS = 10
#: Largest number of automatic replans towards one goal.
MAX_REPLANS = 50
#: Largest number of correction plans at the end of a maneuver.
MAX_CORRECTIONS = 5
#: Shortest automatic replan, in command periods (short plans track poorly).
MIN_REPLAN_PERIODS = 200
#: Slowest pace along the plan when a command is scaled into the velocity limits (see
#: the module docstring): below it the command exceeds the limits instead of the
#: maneuver stalling (a feedback that large means a deviation that the replan threshold
#: catches).
MIN_PACE = 0.1
#: Command history kept for prediction.
HISTORY = 256
#: Rate of the wall-clock watchdog in Hz.
WATCHDOG_RATE = 20.0
#: Wall-clock period (s) of the status and marker messages. They go out right after a
#: command (so that building them never delays the next one); the watchdog sends them
#: when the command timer has not fired for twice this period (sim time paused).
VISUAL_PERIOD = 0.2
#: Distance (max-abs, m and rad) below which the goal counts as already reached.
GOAL_REACHED = 1e-9
#: Interpreter switch interval (s) set by :func:`main` (the node's own process).
SWITCH_INTERVAL = 5e-4
#: Seconds that destroy_node waits for a running planning job to end.
WORKER_JOIN_TIMEOUT = 5.0


def make_plan(*args: Any, workers: Optional[PlanningProcess] = None, **kwargs: Any) -> Any:
    """Call :func:`trailer_planner_ros.core.plan`, in ``workers`` when given."""
    from . import core
    if workers is None:
        return core.plan(*args, **kwargs)
    return workers.run(core.plan, *args, **kwargs)


def _count(number: int, noun: str) -> str:
    """Return e.g. '1 segment' or '3 segments'."""
    return f'{number} {noun}' + ('' if number == 1 else 's')


@dataclass
class _Measurement:
    zeta: np.ndarray
    stamp_ns: int       # time the configuration refers to (node time base)
    received_ns: int    # node clock at receipt
    received_wall: float  # time.monotonic() at receipt


@dataclass
class _Execution:
    plan: Any
    goal: np.ndarray
    replans: int = 0
    corrections: int = 0
    ident: int = 0
    settle_stamp: Optional[int] = None
    t0_ns: Optional[int] = None
    last_k: int = -1
    plan_time: float = 0.0  # plan time (s) at the start of the next command period
    pace: float = 1.0  # plan time per node time of the last command
    hold: bool = False
    hold_reason: str = ''
    replan_wanted: bool = False
    freeze: Optional[np.ndarray] = None
    hold_event: threading.Event = field(default_factory=threading.Event)
    tracker: Any = None  # core.tracking.Tracker of the plan (made at the first command)


class _PlanRefused(Exception):
    """A ``~/plan`` request cannot be served (``kind`` names the cause)."""

    def __init__(self, kind: str, reason: str) -> None:
        super().__init__(reason)
        self.kind = kind


class _Abandoned(_PlanRefused):
    """The request was cancelled or preempted while it was planned (not an error)."""


class TrailerPlannerNode(Node):
    """Plans exact n-trailer maneuvers and executes them on cmd_vel in closed loop.

    Parameters
    ----------
    node_name : str
        Node name (default ``trailer_planner``).
    **kwargs
        Passed to :class:`rclpy.node.Node` (``context``, ``namespace``,
        ``parameter_overrides``, ...).
    """

    def __init__(self, node_name: str = 'trailer_planner', **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self._control = MutuallyExclusiveCallbackGroup()
        # Reentrant: a ~/plan callback awaiting its plan must not hold back the next
        # ~/plan request, which abandons it.
        self._planning = ReentrantCallbackGroup()
        self._monitor = MutuallyExclusiveCallbackGroup()
        self._lock = threading.RLock()
        values = params.declare(self, params.PLANNER_PARAMETERS)
        self._n = int(values['trailers'])
        self._values = values
        self._validator = params.on_set_validator(params.PLANNER_PARAMETERS, lambda: self._n)
        params.install_logging(self, params.PLANNER_PARAMETERS, lambda: self._n,
                               self._remember_error)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._after_set_parameters)

        self._state = IDLE
        self._phase = 'waiting for a goal'
        self._last_error = ''
        self._execution: Optional[_Execution] = None
        self._latest: Optional[_Measurement] = None
        self._history: deque = deque(maxlen=HISTORY)
        self._zero_ticks = 0
        self._tracking_error = 0.0
        self._final_error: Optional[float] = None
        self._ids = itertools.count(1)
        self._rejects: dict = {}
        self._last_visuals = -math.inf
        self._warned_stamp = False
        self._config_rejected = ''
        self._done_replans = 0

        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._cmd_pub = self.create_publisher(TwistStamped, 'cmd_vel', reliable)
        self._path_pub = self.create_publisher(Path, 'planned_path', latched)
        self._trajectory_pub = self.create_publisher(JointTrajectory, 'planned_trajectory',
                                                     latched)
        self._markers_pub = self.create_publisher(MarkerArray, 'markers', latched)
        self._status_pub = self.create_publisher(DiagnosticArray, 'status', reliable)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, '/diagnostics',
                                                      reliable)
        self.create_subscription(JointState, 'configuration', self._on_configuration,
                                 qos_profile_sensor_data, callback_group=self._control)
        self.create_subscription(JointState, 'goal', self._on_goal, reliable,
                                 callback_group=self._monitor)
        # Request generations (see the module docstring): the origin of the request
        # being planned, and why each abandoned token was abandoned.
        self._generation = 0
        self._planning_for: Optional[str] = None
        self._phase_before_planning = self._phase
        self._abandoned: dict = {}
        self.create_service(Trigger, '~/plan', self._on_plan, callback_group=self._planning)
        self.create_service(Trigger, '~/cancel', self._on_cancel,
                            callback_group=self._control)
        # The latest plan's messages: built by the messages thread once requested.
        self._visuals: Any = None
        self._visuals_requested = False
        self._status_due = False
        self._notes: list = []
        self._visuals_ready = threading.Condition()
        self._stopping = False
        self._static_markers: list = []  # the latest plan's path and goal markers
        # Planning thread: jobs run one at a time, off the executor's thread; a job
        # that answers ~/plan wakes the executor through this guard condition.
        self._workers: Optional[PlanningProcess] = (
            PlanningProcess() if bool(values['planning_process']) else None)
        self._jobs: queue.Queue = queue.Queue()
        self._wake = self.create_guard_condition(lambda: None, callback_group=self._monitor)
        self._worker = threading.Thread(target=self._work, daemon=True,
                                        name=f'{self.get_name()}_planning')
        self._worker.start()
        self._messages = threading.Thread(target=self._build_messages, daemon=True,
                                          name=f'{self.get_name()}_messages')
        self._messages.start()
        self._timer = self.create_timer(1.0 / float(values['command_rate']), self._on_tick,
                                        callback_group=self._control)
        self.create_timer(1.0 / WATCHDOG_RATE, self._on_watchdog,
                          callback_group=self._monitor,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(
            f'planning for {self._n} trailers, L = {values["hitch_length"]} m, '
            f'mode {values["mode"]}, cmd_vel at {values["command_rate"]} Hz')

    # ----------------------------------------------------------------- parameters
    def _param(self, name: str) -> Any:
        return self._values[name]

    @property
    def _period_ns(self) -> int:
        return int(round(1e9 / float(self._values['command_rate'])))

    def _on_set_parameters(self, parameters: list) -> SetParametersResult:
        try:
            reason = self._validator(parameters)
            if reason is None and any(p.name == 'command_rate' for p in parameters):
                with self._lock:
                    if self._state == EXECUTING:
                        reason = 'command_rate cannot change while executing; cancel first'
        except Exception as exc:  # never let an exception escape a callback
            reason = f'invalid parameter: {exc!r}'
        if reason:
            if reason.startswith('command_rate cannot'):
                self.get_logger().warning(f'parameter refused: {reason}')
                self._remember_error(reason)
            return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _after_set_parameters(self, parameters: list) -> None:
        try:
            values = dict(self._values)
            for p in parameters:
                if p.name in values:
                    values[p.name] = list(p.value) if isinstance(
                        p.value, (list, tuple, np.ndarray)) else p.value
            self._values = values
            if any(p.name == 'command_rate' for p in parameters):
                self._timer.timer_period_ns = self._period_ns
        except Exception as exc:
            self.get_logger().error(f'applying parameters failed: {exc!r}')

    # -------------------------------------------------------------------- helpers
    def _remember_error(self, reason: str) -> None:
        with self._lock:
            self._last_error = reason

    def _reject(self, reason: str) -> None:
        """Log a rejected input (identical reasons at most once per second)."""
        now = time.monotonic()
        last = self._rejects.get(reason)
        if last is None or now - last > 1.0:
            if len(self._rejects) > 256:
                self._rejects.clear()
            self._rejects[reason] = now
            self.get_logger().warning(reason)
        self._remember_error(reason)

    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def _stale_reason(self, meas: Optional[_Measurement], now_ns: int) -> Optional[str]:
        timeout = float(self._values['stale_timeout'])
        if meas is None:
            reason = 'no configuration received yet on ' + self.resolve_topic_name(
                'configuration')
            if self._config_rejected:
                reason += f' (last one rejected: {self._config_rejected})'
            return reason
        age_node = (now_ns - meas.received_ns) * 1e-9
        age_wall = time.monotonic() - meas.received_wall
        if age_node > timeout or age_wall > timeout:
            return (f'configuration is stale: last one {max(age_node, age_wall):.3f} s ago '
                    f'(stale_timeout {timeout:g} s)')
        return None

    def _predict(self, meas: _Measurement, t_ns: int) -> np.ndarray:
        """Predict the configuration at ``t_ns`` from ``meas`` and the commands sent."""
        relevant = []
        for command in reversed(self._history):
            relevant.append(command)
            if command[0] <= meas.stamp_ns:
                break
        relevant.reverse()
        return integrate_commands(meas.zeta, meas.stamp_ns, t_ns, relevant,
                                  float(self._values['hitch_length']))

    def _publish_command(self, v1: float, v2: float, stamp_ns: int) -> None:
        self._history.append((stamp_ns, float(v1), float(v2)))
        self._cmd_pub.publish(conversions.twist_from_commands(v1, v2, stamp_ns))

    def _scheduled_ns(self) -> tuple:
        """Return ``(now, scheduled time of the running timer call)`` in ns.

        The timer's next call time minus one period is the grid point of this call;
        the clock is read on both sides of the timer query so that a clock update in
        between (another thread) cannot skew it.
        """
        now = self._now_ns()
        for _ in range(3):
            try:
                until = self._timer.time_until_next_call()
            except Exception:
                return now, now
            after = self._now_ns()
            if until is None:
                return after, after
            if after == now:
                break
            now = after
        scheduled = now + int(until) - self._period_ns
        return now, min(scheduled, now)

    # -------------------------------------------------------------- state changes
    def _fail(self, reason: str) -> None:
        """Stop (zero velocity) and report failed; safe from any thread."""
        with self._lock:
            ex = self._execution
            self._execution = None
            self._state = FAILED
            self._phase = 'stopped'
            self._last_error = reason
            self._zero_ticks = ZERO_TICKS
            if ex is not None:
                ex.hold_event.set()
            self._publish_command(0.0, 0.0, self._now_ns())
        self.get_logger().error(f'execution failed: {reason}')
        self._publish_status()

    def _finish(self, ex: _Execution, zeta: np.ndarray) -> None:
        error = float(np.max(np.abs(zeta - ex.goal)))
        with self._lock:
            if self._execution is ex:
                self._execution = None
            self._state = DONE
            self._phase = 'goal reached'
            self._final_error = error
            self._done_replans = ex.replans
            self._zero_ticks = ZERO_TICKS
        self.get_logger().info(
            f'maneuver done: measured final error {error:.3g} (m, rad) after '
            f'{ex.replans} replans ({ex.corrections} final corrections)')
        self._publish_status()

    def _install(self, plan: Any, goal: np.ndarray, replans: int,
                 corrections: int = 0, visuals_now: bool = True, note: str = '',
                 token: Optional[int] = None) -> bool:
        """Start executing ``plan``; its status, ``note`` (logged) and messages follow.

        Those three are the messages thread's (each costs about a millisecond in this
        process on the answer's path). With ``visuals_now`` False (~/plan) they wait
        until the service callback has its answer. A plan made for ``token`` is
        installed only while ``token`` is the current request generation; returns
        whether it was installed. A successful plan clears ``last_error``.
        """
        ex = _Execution(plan=plan, goal=np.array(goal, dtype=float), replans=replans,
                        corrections=corrections, ident=next(self._ids))
        with self._lock:
            if token is not None and token != self._generation:
                return False  # cancelled or preempted while it was planned
            self._last_error = ''
            old = self._execution
            self._execution = ex
            # The vehicle stands still here; this zero command, stamped on the timer
            # grid at or before the first tick of the plan, also tells a lock-step
            # simulator where the command stream starts.
            self._publish_command(0.0, 0.0, self._scheduled_ns()[1])
            self._state = EXECUTING
            self._phase = 'tracking'
            self._final_error = None
            self._zero_ticks = 0
            if old is not None:
                old.hold_event.set()
        with self._visuals_ready:
            self._visuals = (plan, np.array(goal, dtype=float), self._now_ns())
            self._status_due = True
            if note:
                self._notes.append(note)
        if visuals_now:
            self._request_visuals()
        return True

    def _request_visuals(self) -> None:
        """Let the messages thread build the latest plan's messages."""
        with self._visuals_ready:
            self._visuals_requested = True
            self._visuals_ready.notify()

    def _build_messages(self) -> None:
        """Messages thread: when asked, publish the status, the notes and the plan's messages.

        Plans installed faster than their messages are built coalesce: only the latest
        one's messages are published (every note is logged).
        """
        while True:
            with self._visuals_ready:
                while not (self._stopping or (self._visuals_requested and (
                        self._visuals is not None or self._status_due or self._notes))):
                    self._visuals_ready.wait()
                if self._stopping:
                    return
                pending, self._visuals = self._visuals, None
                notes, self._notes = self._notes, []
                status, self._status_due = self._status_due, False
                self._visuals_requested = False
            try:
                if status:
                    self._publish_status()
                for note in notes:
                    self.get_logger().info(note)
                if pending is not None:
                    self._publish_visuals(*pending)
            except Exception as exc:  # this thread must outlive any one plan's messages
                self.get_logger().error(f'messages thread: {exc!r}')

    def _publish_visuals(self, plan: Any, goal: np.ndarray, stamp: int) -> None:
        """Publish planned_path, planned_trajectory and markers of a plan.

        The three messages share one sampling of the plan; path and trajectory are
        written as serialized bytes from arrays (``conversions.*_bytes_from_plan``: for
        2000 poses 2.4 ms against 50 ms of this process's interpreter as message
        objects).
        """
        try:
            frame = str(self._values['frame_id'])
            samples = conversions.plan_samples(plan, conversions.VISUAL_RATE)
            self._static_markers = list(conversions.markers_for(
                None, float(self._values['hitch_length']), frame, stamp, plan, goal,
                samples=samples).markers)
            meas = self._latest
            self._publish_markers(None if meas is None else meas.zeta)
            self._path_pub.publish(conversions.path_bytes_from_plan(plan, stamp, frame,
                                                                    samples))
            self._trajectory_pub.publish(conversions.trajectory_bytes_from_plan(
                plan, stamp, frame, samples))
        except Exception as exc:  # visualisation must never stop execution
            self.get_logger().error(f'publishing the plan failed: {exc!r}')

    def _plan(self, start: np.ndarray, goal: np.ndarray, replan: bool = False) -> Any:
        """Call the core planner with the node's parameters.

        Automatic replans choose their duration from the limits (the ``duration``
        parameter is for whole maneuvers), and last at least MIN_REPLAN_PERIODS
        command periods (a short plan is tracked poorly by sampled commands).
        """
        v = self._values
        duration = 0.0 if replan else float(v['duration'])
        arguments = dict(mode=str(v['mode']), max_speed=float(v['max_speed']),
                         max_yaw_rate=float(v['max_yaw_rate']),
                         hitch_length=float(v['hitch_length']),
                         time_limit=float(v['planning_time_limit']),
                         budget=str(v['planning_budget']), workers=self._workers)
        plan = make_plan(start, goal, duration=duration if duration > 0.0 else None,
                         **arguments)
        shortest = MIN_REPLAN_PERIODS * self._period_ns * 1e-9
        if replan and float(plan.duration) < shortest:
            plan = make_plan(start, goal, duration=shortest, **arguments)
        return plan

    # ------------------------------------------------------------------- control
    def _on_tick(self) -> None:
        try:
            self._tick()
        except Exception as exc:  # never let an exception escape a callback
            self.get_logger().error(f'control tick failed: {exc!r}')
            try:
                self._fail(f'internal error in the control loop: {exc!r}')
            except Exception:
                pass
        self._publish_periodic(VISUAL_PERIOD)

    def _publish_periodic(self, period: float) -> None:
        """Publish status and markers when ``period`` s (wall) have passed since the last."""
        try:
            now = time.monotonic()
            if now - self._last_visuals < period:
                return
            self._last_visuals = now
            with self._lock:
                meas = self._latest
            self._publish_status()
            if meas is not None:
                self._publish_markers(meas.zeta)
        except Exception as exc:
            self.get_logger().error(f'publishing status and markers failed: {exc!r}')

    def _tick(self) -> None:
        period = self._period_ns
        with self._lock:
            now, scheduled = self._scheduled_ns()
            ex = self._execution
            if ex is None or self._state != EXECUTING:
                if self._zero_ticks > 0:
                    self._zero_ticks -= 1
                    self._publish_command(0.0, 0.0, now)
                return
            if ex.t0_ns is None:
                ex.t0_ns = scheduled
            k = int(round((scheduled - ex.t0_ns) / period))
            if k < ex.last_k:
                ex_reason = 'the clock jumped backwards'
            else:
                ex_reason = ''
            if k == ex.last_k:
                return  # the same grid point twice (timer jitter)
            missed = max(0, k - ex.last_k - 1) if ex.last_k >= 0 else 0
            ex.last_k = k
            stamp = ex.t0_ns + k * period
            meas = self._latest
            stale = self._stale_reason(meas, now)
            if ex_reason or stale or meas is None:
                failure = ex_reason or stale or 'no configuration'
            else:
                failure = ''
            if not failure:
                self._control_step(ex, meas, missed, stamp, period)
        if failure:
            self._fail(failure)

    def _control_step(self, ex: _Execution, meas: _Measurement, missed: int, stamp: int,
                      period: int) -> None:
        """Publish the command for [stamp, stamp + period) (called with the lock held).

        ``missed``: command periods skipped since the last one (the last command ran
        through them, so the plan time advances by them at its pace).
        """
        zeta = self._predict(meas, stamp)
        if ex.hold:
            self._hold(ex, zeta, stamp)
            return
        plan = ex.plan
        duration = float(plan.duration)
        dt = period * 1e-9
        ex.plan_time += missed * ex.pace * dt
        s0 = min(ex.plan_time, duration)
        if s0 >= duration - 1e-12:
            self._settle(ex, meas, stamp)
            return
        if ex.tracker is None:
            # The re-anchoring law on a core plan (a stand-in plan of the tests: the
            # paper's closed loop on its own commands).
            law = TrackingLaw() if isinstance(plan, Plan) else None
            ex.tracker = Tracker(plan, law)
        # The deviation from the plan as it is executed: the running anchor's reference
        # (which follows the planned path to the planned end from where the vehicle
        # was at the last anchoring), before this period's anchoring.
        reference = np.asarray(ex.tracker.reference(s0), dtype=float)
        deviation = float(np.max(np.abs(zeta - reference)))
        self._tracking_error = deviation
        threshold = float(self._values['replan_threshold'])
        if deviation > threshold:
            self._start_hold(ex, f'deviation {deviation:.3g} from the plan exceeds '
                             f'replan_threshold {threshold:g}', replan=True)
            self._hold(ex, zeta, stamp)
            return
        previous = self._history[-1][1:] if self._history else (0.0, 0.0)
        hitch = float(self._values['hitch_length'])
        try:
            # The period's command at its midpoint, slowed along the plan where it would
            # exceed a limit.
            command = period_command(ex.tracker, s0, zeta, previous, dt, hitch,
                                     float(self._values['max_speed']),
                                     float(self._values['max_yaw_rate']))
        except ChartDomainError as exc:
            self._start_hold(ex, f'configuration left the chart of the plan: {exc}',
                             replan=True)
            self._hold(ex, zeta, stamp)
            return
        ex.plan_time, ex.pace = command.t_end, (command.t_end - s0) / dt
        self._publish_command(command.v1, command.v2, stamp)
        try:
            # Re-anchor the running segment when the law says so, once this period's
            # command is out (its cost never delays a command): from the configuration
            # predicted at the next period's start under this command.
            ahead = rk4(zeta, command.v1, command.v2, dt, hitch)
            ex.tracker = ex.tracker.update(command.t_end, ahead)
        except ChartDomainError:
            pass  # the next period's command finds the configuration outside and stops

    def _settle(self, ex: _Execution, meas: _Measurement, stamp: int) -> None:
        """Stand still after the plan; judge the end on a measurement taken after the stop.

        Called with the lock held. A final error above ``goal_tolerance`` starts a
        correction plan from the measured configuration (at most MAX_CORRECTIONS).
        """
        self._publish_command(0.0, 0.0, stamp)
        if ex.settle_stamp is None:
            ex.settle_stamp = stamp
            self._phase = 'settling: waiting for a configuration measured after the stop'
        if meas.stamp_ns < ex.settle_stamp:
            return
        error = float(np.max(np.abs(meas.zeta - ex.goal)))
        self._tracking_error = error
        tolerance = float(self._values['goal_tolerance'])
        if tolerance <= 0.0 or error <= tolerance or ex.corrections >= MAX_CORRECTIONS:
            self._finish(ex, meas.zeta)
            return
        ex.corrections += 1
        self._start_hold(ex, f'final error {error:.3g} above goal_tolerance {tolerance:g} '
                         f'(correction {ex.corrections} of at most {MAX_CORRECTIONS})',
                         replan=True)
        ex.freeze = np.array(meas.zeta, dtype=float)
        ex.hold_event.set()
        self._submit(self._replan)

    def _start_hold(self, ex: _Execution, reason: str, replan: bool) -> None:
        if not ex.hold:
            ex.hold = True
            ex.hold_reason = reason
            ex.replan_wanted = replan
            self._phase = f'stopping: {reason}'
            if replan:
                self.get_logger().info(f'replanning: {reason}')

    def _hold(self, ex: _Execution, zeta: np.ndarray, stamp: int) -> None:
        """Command zero from ``stamp``; the first time, record where the vehicle stops."""
        self._publish_command(0.0, 0.0, stamp)
        if ex.freeze is None:
            ex.freeze = np.array(zeta, dtype=float)
            ex.hold_event.set()
            if ex.replan_wanted:
                self._submit(self._replan)

    def _on_configuration(self, msg: JointState) -> None:
        try:
            zeta = conversions.configuration_from_joint_state(msg, self._n)
        except Exception as exc:  # ConfigurationError: the reason; others: a bug, logged
            detail = str(exc) if isinstance(exc, ConfigurationError) else repr(exc)
            self._config_rejected = detail
            self._reject(f'configuration rejected: {detail}')
            return
        try:
            now = self._now_ns()
            stamp = conversions.time_to_ns(msg.header.stamp)
            limit = int(max(float(self._values['stale_timeout']), 1.0) * 1e9)
            if stamp == 0 or stamp > now + limit or now - stamp > limit:
                if stamp != 0 and not self._warned_stamp:
                    self.get_logger().warning(
                        f'configuration stamps ({stamp * 1e-9:.3f} s) are not in this '
                        f'node\'s time base ({now * 1e-9:.3f} s): using receipt times; '
                        'check use_sim_time')
                    self._warned_stamp = True
                stamp = now
            with self._lock:
                self._latest = _Measurement(zeta, stamp, now, time.monotonic())
        except Exception as exc:
            self.get_logger().error(f'configuration callback failed: {exc!r}')

    def _on_cancel(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        """Serve ``~/cancel``: stop the maneuver and abandon the request being planned."""
        try:
            with self._lock:
                ex = self._execution
                was = ex is not None and self._state == EXECUTING
                abandoned = self._abandon_planning(
                    'Cancelled', '~/cancel was called while it was planned')
                self._execution = None
                self._state = IDLE
                self._phase = 'cancelled' if was or abandoned else 'waiting for a goal'
                self._phase_before_planning = self._phase
                self._zero_ticks = ZERO_TICKS
                if ex is not None:
                    ex.hold_event.set()
                self._publish_command(0.0, 0.0, self._now_ns())
            if was or abandoned:
                self.get_logger().info(
                    'cancelled: zero velocity' + (' (maneuver stopped)' if was else '')
                    + (f' (abandoned the plan for {abandoned})' if abandoned else ''))
            response.success = True
            response.message = conversions.cancel_json(was, abandoned)
            self._publish_status()
        except Exception as exc:
            self.get_logger().error(f'cancel failed: {exc!r}')
            response.success = False
            response.message = conversions.error_json('InternalError', repr(exc), FAILED)
        return response

    # ------------------------------------------------------------------ planning
    async def _on_plan(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        """Serve ``~/plan``: the plan is computed on the planning thread, awaited here."""
        try:
            token, abandoned = self._begin_request('~/plan')
            done = Future()
            self._submit(lambda: self._plan_request(response, token, abandoned), done)
            answer = await done
            self._request_visuals()  # the plan's messages, after the answer
            return answer
        except Exception as exc:  # never let an exception escape a callback
            self.get_logger().error(f'~/plan failed: {exc!r}')
            response.success = False
            response.message = self._refusal('InternalError', repr(exc))
            return response

    def _plan_request(self, response: Trigger.Response, token: int,
                      abandoned: Optional[str]) -> Trigger.Response:
        """Fill the ``~/plan`` response (runs on the planning thread)."""
        try:
            goal = self._values.get('goal')
            if goal is None:
                raise _PlanRefused('NoGoal', 'the goal parameter is not set: set it '
                                   '(x, y, theta_0..theta_n) or publish on goal')
            response.message = self._plan_and_execute(
                np.array(goal, dtype=float), '~/plan', token, abandoned, answer_first=True)
            response.success = True
        except _Abandoned as exc:
            self.get_logger().info(str(exc))
            response.success = False
            response.message = conversions.error_json(exc.kind, str(exc), self.state)
        except _PlanRefused as exc:
            response.success = False
            response.message = self._refusal(exc.kind, str(exc))
        except Exception as exc:
            self.get_logger().error(f'~/plan failed: {exc!r}')
            response.success = False
            response.message = self._refusal('InternalError', repr(exc))
        finally:
            self._end_request(token)
        return response

    # ------------------------------------------------------------ request tokens
    def _begin_request(self, origin: str) -> tuple:
        """Start a new request generation for ``origin``; return ``(token, abandoned)``.

        ``abandoned`` is the origin of the request this one abandoned (``None``: none).
        """
        with self._lock:
            abandoned = self._abandon_planning(
                'Preempted', f'a new request from {origin} arrived while it was planned')
            self._planning_for = origin
            if self._state != EXECUTING:
                self._phase_before_planning = self._phase
                self._phase = f'planning for {origin}'
            return self._generation, abandoned

    def _abandon_planning(self, kind: str, reason: str) -> Optional[str]:
        """Abandon the request being planned, if any; return its origin (lock held).

        A new generation starts in any case. The abandoned request's worker call is
        interrupted and, unless a maneuver is holding still already, zero velocity is
        commanded at once.
        """
        with self._lock:
            self._generation += 1
            origin, self._planning_for = self._planning_for, None
            if origin is None:
                return None
            self._abandoned[self._generation - 1] = (kind, reason)
            if len(self._abandoned) > 64:
                self._abandoned.pop(next(iter(self._abandoned)))
            if self._state != EXECUTING:
                self._zero_ticks = ZERO_TICKS
                self._publish_command(0.0, 0.0, self._now_ns())
        if self._workers is not None:
            self._workers.abort()
        return origin

    def _check_current(self, token: int, origin: str) -> None:
        """Raise :class:`_Abandoned` when ``token`` is no longer the current generation."""
        with self._lock:
            if token == self._generation:
                return
            kind, reason = self._abandoned.pop(token, ('Preempted',
                                                       'a newer request replaced it'))
        raise _Abandoned(kind, f'the plan for {origin} was abandoned: {reason}')

    def _end_request(self, token: int) -> None:
        """Mark the request of ``token`` as planned no longer (done, refused or failed)."""
        with self._lock:
            if token == self._generation:
                self._planning_for = None
                if self._phase.startswith('planning for'):
                    self._phase = self._phase_before_planning

    # ----------------------------------------------------------- planning thread
    def _submit(self, job: Any, done: Optional[Future] = None) -> None:
        """Queue ``job`` for the planning thread; ``done`` receives its result."""
        if not self._worker.is_alive():
            raise RuntimeError('the planning thread has stopped (node destroyed?)')
        self._jobs.put((job, done))
        time.sleep(0)  # hand the interpreter lock to the planning thread now

    def _work(self) -> None:
        """Run queued planning jobs until destroy_node queues None."""
        while True:
            item = self._jobs.get()
            if item is None:
                return
            job, done = item
            try:
                result = job()
            except Exception as exc:  # jobs catch their own; this is a last resort
                self.get_logger().error(f'planning job failed: {exc!r}')
                result = None
                if done is not None:
                    done.set_exception(exc)
            else:
                if done is not None:
                    done.set_result(result)
            if done is not None:
                try:
                    self._wake.trigger()  # let the executor resume the awaiting callback
                except Exception:
                    pass  # destroyed meanwhile

    def destroy_node(self) -> None:
        """Stop the planning and messages threads (bounded waits), then destroy the node."""
        self._jobs.put(None)
        with self._visuals_ready:
            self._stopping = True
            self._visuals_ready.notify()
        if self._workers is not None:
            self._workers.close()  # a plan in progress fails at once
        for thread in (self._worker, self._messages):
            if thread is not threading.current_thread():
                thread.join(timeout=WORKER_JOIN_TIMEOUT)
        super().destroy_node()

    def _refusal(self, kind: str, reason: str) -> str:
        self._reject(f'plan refused: {reason}')
        with self._lock:
            state = self._state
        return conversions.error_json(kind, reason, state)

    def _on_goal(self, msg: JointState) -> None:
        try:
            goal = conversions.configuration_from_joint_state(msg, self._n, 'goal')
        except ConfigurationError as exc:
            self._reject(f'goal rejected: {exc}')
            return
        except Exception as exc:
            self._reject(f'goal rejected: {exc!r}')
            return
        try:
            result = self.set_parameters([Parameter('goal', value=[float(v) for v in goal])])
            if not result[0].successful:
                self._reject(f'goal rejected: {result[0].reason}')
                return
            # Goals faster than planning coalesce: each one abandons the one before,
            # whose queued job then ends at once; only the latest one is planned for.
            token, abandoned = self._begin_request('goal topic')
            self._submit(lambda: self._plan_goal(goal, token, abandoned))
        except Exception as exc:
            self.get_logger().error(f'goal callback failed: {exc!r}')

    def _plan_goal(self, goal: np.ndarray, token: int, abandoned: Optional[str]) -> None:
        try:
            self._plan_and_execute(goal, 'goal topic', token, abandoned)
        except _Abandoned as exc:
            self.get_logger().debug(str(exc))
        except _PlanRefused as exc:
            self._reject(f'plan for the new goal refused: {exc}')
        except Exception as exc:
            self.get_logger().error(f'planning for a new goal failed: {exc!r}')
        finally:
            self._end_request(token)

    def _stop_for_replan(self, reason: str) -> Optional[np.ndarray]:
        """Stop a running maneuver and return where the vehicle stopped (None: idle)."""
        with self._lock:
            ex = self._execution
            if ex is None or self._state != EXECUTING:
                return None
            self._start_hold(ex, reason, replan=False)
            ex.replan_wanted = False
            event = ex.hold_event
        wait = 2.0 + float(self._values['stale_timeout'])
        if not event.wait(timeout=wait):
            self._fail(f'could not stop the maneuver within {wait:g} s (no control tick: '
                       'is the clock running?)')
            raise _PlanRefused('Timeout', 'no control tick to stop the running maneuver')
        with self._lock:
            if self._execution is not ex or ex.freeze is None:
                raise _PlanRefused('Preempted', 'the running maneuver ended meanwhile: '
                                   + (self._last_error or self._state))
            return np.array(ex.freeze)

    def _plan_and_execute(self, goal: np.ndarray, origin: str, token: Optional[int] = None,
                          abandoned: Optional[str] = None, answer_first: bool = False) -> str:
        """Plan from the current configuration to ``goal`` and start executing.

        Returns the ``~/plan`` response JSON; raises :class:`_PlanRefused`
        (:class:`_Abandoned` when ``token`` goes out of date meanwhile). ``abandoned``:
        the request this one abandoned, for the answer. With ``answer_first`` the plan's
        status, log line and messages wait for the caller's :meth:`_request_visuals`.
        ``token`` ``None``: the current generation.
        """
        if token is None:
            with self._lock:
                token = self._generation
        self._check_current(token, origin)
        try:
            start = self._stop_for_replan(f'new request from {origin}')
        except _PlanRefused:
            self._check_current(token, origin)
            raise
        preempted = start is not None
        if start is None:
            with self._lock:
                meas = self._latest
                stale = self._stale_reason(meas, self._now_ns())
            if stale or meas is None:
                raise _PlanRefused('NoConfiguration' if meas is None else 'StaleConfiguration',
                                   stale or 'no configuration')
            start = np.array(meas.zeta)
        self._check_current(token, origin)
        try:
            plan = self._plan(start, goal)
            message = conversions.plan_response_json(plan, preempted, abandoned)
        except (ValueError, PlanningProcessError) as exc:  # TrailerPlannerError too
            self._check_current(token, origin)
            if preempted:
                self._fail(f'replanning for {origin} failed: {exc}')
            named = isinstance(exc, (TrailerPlannerError, PlanningProcessError))
            kind = error_name(exc) if named else 'InvalidPlan'
            raise _PlanRefused(kind, str(exc)) from None
        if not self._install(plan, goal, 0, visuals_now=not answer_first, token=token, note=(
                f'executing a {plan.duration:.3f} s plan '
                f'({_count(len(plan.segments), "segment")}, '
                f'{_count(len(plan.singular_crossings), "singular crossing")}) from {origin}'
                + (' (preempted the running maneuver)' if preempted else ''))):
            self._check_current(token, origin)
        return message

    def _replan(self) -> None:
        """Replan the running maneuver from where it stopped (planning thread).

        A user request being planned takes over instead (it stops the maneuver itself).
        """
        token: Optional[int] = None
        try:
            with self._lock:
                ex = self._execution
                if ex is None or not ex.replan_wanted or ex.freeze is None \
                        or self._planning_for is not None:
                    return
                ex.replan_wanted = False
                self._planning_for = 'replan'
                token = self._generation
                start, goal, replans = np.array(ex.freeze), ex.goal, ex.replans + 1
                corrections = ex.corrections
                reason = ex.hold_reason
            if replans > MAX_REPLANS:
                self._fail(f'gave up after {MAX_REPLANS} replans (last: {reason})')
                return
            if float(np.max(np.abs(start - goal))) <= GOAL_REACHED:
                self._finish(ex, start)
                return
            try:
                plan = self._plan(start, goal, replan=True)
            except (TrailerPlannerError, ValueError, PlanningProcessError) as exc:
                with self._lock:
                    current = token == self._generation and self._execution is ex
                if current and not isinstance(exc, PlanningAborted):
                    self._fail(f'replanning failed ({reason}): {exc}')
                return
            with self._lock:
                if self._execution is not ex:
                    return  # cancelled or preempted meanwhile
            self._install(plan, goal, replans, corrections, token=token)
        except Exception as exc:
            self.get_logger().error(f'replanning failed: {exc!r}')
            try:
                self._fail(f'internal error while replanning: {exc!r}')
            except Exception:
                pass
        finally:
            if token is not None:
                self._end_request(token)

    # ---------------------------------------------------------------- monitoring
    def _on_watchdog(self) -> None:
        try:
            with self._lock:
                executing = self._state == EXECUTING
                meas = self._latest
            if executing:
                timeout = float(self._values['stale_timeout'])
                if meas is None or time.monotonic() - meas.received_wall > timeout:
                    self._fail(self._stale_reason(meas, self._now_ns())
                               or 'configuration is stale')
        except Exception as exc:
            self.get_logger().error(f'watchdog failed: {exc!r}')
        self._publish_periodic(2.0 * VISUAL_PERIOD)

    def _publish_markers(self, zeta: Optional[np.ndarray]) -> None:
        """Publish the bodies at ``zeta`` with the latest plan's path and goal markers.

        The plan's markers are built once per plan (by the messages thread), so this
        costs only the body markers.
        """
        array = conversions.markers_for(zeta, float(self._values['hitch_length']),
                                        str(self._values['frame_id']), self._now_ns())
        array.markers = list(array.markers) + self._static_markers
        self._markers_pub.publish(array)

    def status_values(self) -> dict:
        """Return the current status fields (as published on ``status``)."""
        with self._lock:
            ex = self._execution
            meas = self._latest
            goal = ex.goal if ex is not None else self._values.get('goal')
            progress = 1.0 if self._state == DONE else 0.0
            elapsed = 0.0
            duration = 0.0
            if ex is not None:
                duration = float(ex.plan.duration)
                if ex.t0_ns is not None and ex.last_k >= 0:
                    # plan time reached by the end of the last command's period
                    elapsed = min(ex.plan_time, duration)
                    progress = elapsed / duration if duration > 0 else 1.0
            error_to_goal = float('nan')
            if meas is not None and goal is not None:
                error_to_goal = float(np.max(np.abs(meas.zeta - np.asarray(goal, float))))
            return {
                'state': self._state,
                'phase': self._phase,
                'progress': float(progress),
                'tracking_error': float(self._tracking_error),
                'error_to_goal': error_to_goal,
                'final_error': (float('nan') if self._final_error is None
                                else self._final_error),
                'last_error': self._last_error,
                'plan_duration': duration,
                'elapsed': elapsed,
                'replans': self._done_replans if ex is None else ex.replans,
                'mode': str(self._values['mode']),
                'trailers': self._n,
            }

    def _publish_status(self) -> None:
        try:
            values = self.status_values()
            state = values.pop('state')
            name = self.get_fully_qualified_name()
            msg = conversions.diagnostic_array(f'{name}: execution', state, self._now_ns(),
                                               values, hardware_id=name)
            self._status_pub.publish(msg)
            self._diagnostics_pub.publish(msg)
        except Exception as exc:
            self.get_logger().error(f'publishing status failed: {exc!r}')

    @property
    def state(self) -> str:
        """Execution state: idle, executing, done or failed."""
        with self._lock:
            return self._state

    def stop(self) -> None:
        """Command zero velocity once (used at shutdown)."""
        try:
            self._cmd_pub.publish(conversions.twist_from_commands(0.0, 0.0, self._now_ns()))
        except Exception:
            pass


def main(args: Optional[list] = None) -> int:
    """Run the planner node (console script ``trailer_planner``)."""
    # The planning thread hands the interpreter lock to the command timer within
    # 0.5 ms (Python's default switch interval, 5 ms, would show as cmd_vel jitter).
    sys.setswitchinterval(SWITCH_INTERVAL)
    interrupts = InterruptRecord().install()
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = TrailerPlannerNode()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        # SIGINT arriving while the executor takes a message comes out of rclpy as a
        # RuntimeError; after SIGINT (or once the context is down) that is the
        # requested stop, otherwise a real error.
        if not interrupts.explains(rclpy.ok()):
            raise
    except ValueError as exc:
        print(f'trailer_planner: {exc}', file=sys.stderr)
        code = 2
    finally:
        if node is not None:
            node.stop()
            node.destroy_node()
        rclpy.try_shutdown()
        interrupts.uninstall()
    return code


if __name__ == '__main__':
    sys.exit(main())
