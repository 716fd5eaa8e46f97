"""Companion simulator node ``trailer_simulator``: the n-trailer driven by cmd_vel.

It integrates the model (same n and L as the planner) under the received commands,
publishes ``configuration`` and the car's ``odom`` (nav_msgs/Odometry, ``frame_id`` to
``base_link``, REP-105) at ``publish_rate``, the bodies as ``~/markers`` and its state
on ``/diagnostics``, and, when ``publish_clock`` is true (the default), is the clock
source: ``/clock`` starts at 0 and advances by ``step`` of simulated time every
``step / real_time_factor`` of wall time (at least 2 ms), so nodes run with
``use_sim_time:=true`` go faster than real time.

Idle. While no command is in force or pending (none received, or the last one timed
out), the simulation timer runs every :data:`IDLE_WALL_PERIOD` of wall time instead,
each tick advancing the clock by as much more simulated time: simulated time keeps
its pace (``real_time_factor``) and configurations keep their rate, only ``/clock``
comes in coarser steps. The first command received switches back at once. (In
lock-step mode the timer never idles.)

Timing model: the configuration published at clock time t is the state at
t - ``measurement_delay`` and is stamped with that time. A command applies from its
header stamp when it arrives before the simulated state has passed that stamp (that
is, within ``measurement_delay``), otherwise from its arrival; zero or implausible
stamps (another time base) also apply on arrival. Each command holds until the next
one; the watchdog replaces a command older than ``command_timeout`` by zero velocity.

Test hook: a JointState on ``disturbance`` adds each named entry once to the state,
e.g. ``name=['theta_1'], position=[0.05]`` makes hitch angle 1 jump by 0.05 rad.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
import sys
import time
from typing import Any, List, Optional

import numpy as np
import rclpy
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rcl_interfaces.msg import SetParametersResult
from rosgraph_msgs.msg import Clock as ClockMsg
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
from rclpy.qos import DurabilityPolicy
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from . import conversions, params
from .interrupts import InterruptRecord
from .core import ConfigurationError, validate_configuration
from .integration import rk4

__all__ = ['TrailerSimulatorNode', 'main']

#: Smallest wall period of the simulation timer in s.
MIN_WALL_PERIOD = 0.002
#: Largest number of pending (future-stamped) commands kept.
MAX_PENDING = 1000
#: Stamps further than this from the simulated time (ns) are treated as unusable.
STAMP_TOLERANCE_NS = 2_000_000_000
#: Largest number of integration events handled in one tick (bounded loop).
MAX_EVENTS_PER_TICK = 10_000
#: Wall period (s) of the simulation timer while idle (see the module docstring).
IDLE_WALL_PERIOD = 0.05
#: Wall periods (s) of the body markers while commands are in force, and while idle.
MARKER_PERIOD = 0.1
IDLE_MARKER_PERIOD = 1.0
#: Wall period (s) of the simulator's diagnostics.
DIAGNOSTICS_PERIOD = 1.0


@dataclass(frozen=True)
class _Settings:
    publish_period_ns: int
    command_timeout_ns: int
    noise: float
    real_time_factor: float
    frame_id: str
    lockstep_ns: int


class TrailerSimulatorNode(Node):
    """Kinematic n-trailer simulator driven by cmd_vel, publishing configuration.

    Parameters
    ----------
    node_name : str
        Node name (default ``trailer_simulator``).
    **kwargs
        Passed to :class:`rclpy.node.Node` (``context``, ``namespace``,
        ``parameter_overrides``, ...).
    """

    def __init__(self, node_name: str = 'trailer_simulator', **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self._group = MutuallyExclusiveCallbackGroup()
        values = params.declare(self, params.SIMULATOR_PARAMETERS)
        self._n = int(values['trailers'])
        self._hitch = float(values['hitch_length'])
        self._publish_clock = bool(values['publish_clock'])
        self._step_ns = int(round(float(values['step']) * 1e9))
        self._delay_ns = int(round(float(values['measurement_delay']) * 1e9))
        self._initial = validate_configuration(values['initial_configuration'], self._n,
                                               'initial_configuration')
        self._settings = self._settings_from(values)
        self._validator = params.on_set_validator(params.SIMULATOR_PARAMETERS,
                                                  lambda: self._n)
        params.install_logging(self, params.SIMULATOR_PARAMETERS, lambda: self._n)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._after_set_parameters)

        self._rng = np.random.default_rng(0)
        self._zeta = self._initial.copy()
        self._clock_ns = 0 if self._publish_clock else self.get_clock().now().nanoseconds
        self._t_ns = max(0, self._clock_ns - self._delay_ns)
        self._next_publish_ns = self._t_ns
        self._command = (0.0, 0.0)
        self._command_since_ns = self._t_ns
        self._command_timed_out = True
        self._pending: List[tuple] = []  # sorted (effective_ns, v1, v2)
        self._late_commands = 0
        self._last_stamp: Optional[int] = None   # raw stamp of the latest stamped command
        self._last_command_wall = -math.inf
        self._pace_clock, self._pace_wall = self._clock_ns, time.monotonic()
        self._warned_stamp = False
        self._last_reject = ('', 0.0)
        self._idle = False
        self._last_markers = -math.inf
        self._last_diagnostics = -math.inf

        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self._config_pub = self.create_publisher(JointState, 'configuration', qos)
        self._odom_pub = self.create_publisher(Odometry, 'odom', qos)
        self._markers_pub = self.create_publisher(
            MarkerArray, '~/markers', QoSProfile(
                depth=1, reliability=ReliabilityPolicy.RELIABLE,
                durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, '/diagnostics', qos)
        self._clock_pub = self.create_publisher(
            ClockMsg, '/clock', QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)) \
            if self._publish_clock else None
        self.create_subscription(TwistStamped, 'cmd_vel', self._on_cmd_vel, qos,
                                 callback_group=self._group)
        self.create_subscription(JointState, 'disturbance', self._on_disturbance, qos,
                                 callback_group=self._group)
        self.create_service(Trigger, '~/reset', self._on_reset, callback_group=self._group)
        if self._publish_clock:
            self._timer = self.create_timer(
                self._wall_period(), self._on_tick, callback_group=self._group,
                clock=Clock(clock_type=ClockType.STEADY_TIME))
        else:
            self._timer = self.create_timer(self._step_ns * 1e-9, self._on_tick,
                                            callback_group=self._group)
        self.get_logger().info(
            f'simulating {self._n} trailers, L = {self._hitch} m, from '
            f'{[round(float(v), 6) for v in self._zeta]}; '
            + (f'publishing /clock at real_time_factor {self._settings.real_time_factor}'
               if self._publish_clock else 'on the node clock'))

    # ----------------------------------------------------------------- parameters
    def _settings_from(self, values: dict) -> _Settings:
        return _Settings(
            publish_period_ns=int(round(1e9 / float(values['publish_rate']))),
            command_timeout_ns=int(round(float(values['command_timeout']) * 1e9)),
            noise=float(values['noise']),
            real_time_factor=float(values['real_time_factor']),
            frame_id=str(values['frame_id']),
            lockstep_ns=int(round(float(values['lockstep_period']) * 1e9)))

    def _wall_period(self) -> float:
        period = max(self._step_ns * 1e-9 / self._settings.real_time_factor, MIN_WALL_PERIOD)
        return max(period, IDLE_WALL_PERIOD) if self._idle else period

    def _update_idle(self) -> None:
        """Idle the timer while no command is in force or pending, else run it fast."""
        idle = (self._publish_clock and self._settings.lockstep_ns <= 0
                and self._command_timed_out and not self._pending)
        if idle != self._idle:
            self._idle = idle
            self._timer.timer_period_ns = int(round(self._wall_period() * 1e9))

    def _advance_ns(self) -> int:
        return int(round(self._wall_period() * self._settings.real_time_factor * 1e9))

    def _on_set_parameters(self, parameters: list) -> SetParametersResult:
        try:
            reason = self._validator(parameters)
        except Exception as exc:  # never let an exception escape a callback
            reason = f'invalid parameter: {exc!r}'
        if reason:
            return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _after_set_parameters(self, parameters: list) -> None:
        try:
            names = {p.name for p in parameters}
            values = {spec.name: self.get_parameter(spec.name).value
                      for spec in params.SIMULATOR_PARAMETERS}
            self._settings = self._settings_from(values)
            if 'initial_configuration' in names:
                self._initial = np.array(values['initial_configuration'], dtype=float)
            if names & {'real_time_factor', 'lockstep_period'} and self._publish_clock:
                self._timer.timer_period_ns = int(round(self._wall_period() * 1e9))
                self._update_idle()
        except Exception as exc:
            self.get_logger().error(f'applying parameters failed: {exc!r}')

    # -------------------------------------------------------------------- inputs
    def _reject(self, reason: str) -> None:
        last, when = self._last_reject
        now = time.monotonic()
        if reason != last or now - when > 1.0:
            self.get_logger().warning(reason)
            self._last_reject = (reason, now)

    def _on_cmd_vel(self, msg: TwistStamped) -> None:
        try:
            try:
                v1, v2 = conversions.commands_from_twist(msg)
            except ConfigurationError as exc:
                self._reject(f'{exc}; commanding zero velocity')
                v1, v2 = 0.0, 0.0
            stamp = conversions.time_to_ns(msg.header.stamp)
            if stamp == 0 or abs(stamp - self._clock_ns) > STAMP_TOLERANCE_NS:
                if stamp != 0 and not self._warned_stamp:
                    self.get_logger().warning(
                        f'cmd_vel stamps ({stamp * 1e-9:.3f} s) are not in the simulated '
                        f'time base ({self._clock_ns * 1e-9:.3f} s): applying commands on '
                        'arrival; run the commanding node with use_sim_time:=true')
                    self._warned_stamp = True
                effective = self._t_ns
            else:
                self._last_stamp = max(stamp, self._last_stamp or 0)
                self._last_command_wall = time.monotonic()
                if stamp < self._t_ns:
                    self._late_commands += 1
                    self.get_logger().debug(
                        f'late command: stamp {stamp * 1e-9:.4f} s, state at '
                        f'{self._t_ns * 1e-9:.4f} s, clock {self._clock_ns * 1e-9:.4f} s')
                    effective = self._t_ns
                else:
                    effective = stamp
            keys = [p[0] for p in self._pending]
            index = bisect.bisect_left(keys, effective)
            # A command supersedes every pending command stamped at or after it.
            del self._pending[index:]
            self._pending.append((effective, v1, v2))
            if len(self._pending) > MAX_PENDING:
                del self._pending[0]
            if self._settings.lockstep_ns > 0 and self._publish_clock:
                self._step()  # lock-step: move on as soon as the command is here
            self._update_idle()
        except Exception as exc:
            self.get_logger().error(f'cmd_vel callback failed: {exc!r}')

    def _on_disturbance(self, msg: JointState) -> None:
        try:
            offset = conversions.offsets_from_joint_state(msg, self._n)
        except ConfigurationError as exc:
            self._reject(str(exc))
            return
        except Exception as exc:
            self.get_logger().error(f'disturbance callback failed: {exc!r}')
            return
        self._zeta = self._zeta + offset
        self.get_logger().info(
            f'disturbance applied at t = {self._t_ns * 1e-9:.3f} s: '
            + ', '.join(f'{n} += {v:g}' for n, v in zip(
                conversions.configuration_names(self._n), offset) if v != 0.0))

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        try:
            self._zeta = np.array(self._initial, dtype=float)
            self._pending = []
            self._command = (0.0, 0.0)
            self._command_timed_out = True
            self._next_publish_ns = self._t_ns
            self._last_stamp = None
            response.success = True
            response.message = conversions.reset_json(self._zeta, self._t_ns)
            self.get_logger().info('reset to the initial configuration')
        except Exception as exc:
            response.success = False
            response.message = conversions.error_json(type(exc).__name__, str(exc), 'idle')
        return response

    # ------------------------------------------------------------------- physics
    def _on_tick(self) -> None:
        try:
            self._step()
            self._update_idle()
            self._publish_periodic()
        except Exception as exc:
            self.get_logger().error(f'simulation tick failed: {exc!r}')

    def _publish_periodic(self) -> None:
        """Publish the body markers and the diagnostics when their wall period is up."""
        now = time.monotonic()
        if now - self._last_markers >= (IDLE_MARKER_PERIOD if self._idle else MARKER_PERIOD):
            self._last_markers = now
            self._markers_pub.publish(conversions.markers_for(
                self._zeta, self._hitch, self._settings.frame_id, self._t_ns))
        if now - self._last_diagnostics >= DIAGNOSTICS_PERIOD:
            self._last_diagnostics = now
            name = self.get_fully_qualified_name()
            v1, v2 = (0.0, 0.0) if self._command_timed_out else self._command
            self._diagnostics_pub.publish(conversions.diagnostic_array(
                f'{name}: simulation', 'idle' if self._command_timed_out else 'commanded',
                self._clock_ns, {
                    'simulated_time': self._t_ns * 1e-9,
                    'clock': '/clock' if self._publish_clock else 'node clock',
                    'real_time_factor': self._settings.real_time_factor,
                    'command_yaw_rate': float(v1), 'command_speed': float(v2),
                    'late_commands': self._late_commands, 'trailers': self._n,
                }, hardware_id=name))

    def _step(self) -> None:
        """Advance the clock (when it is ours) and the state; publish what is due."""
        if self._publish_clock:
            clock = self._next_clock()
            if clock == self._clock_ns:
                return
            self._clock_ns = clock
            if self._clock_pub is not None:
                msg = ClockMsg()
                msg.clock = conversions.ns_to_time(self._clock_ns)
                self._clock_pub.publish(msg)
        else:
            self._clock_ns = self.get_clock().now().nanoseconds
        self._advance(self._clock_ns - self._delay_ns)

    def _paced(self) -> int:
        """Latest clock that wall time allows: real_time_factor × elapsed wall time."""
        wall = time.monotonic()
        rate = self._settings.real_time_factor
        budget = self._pace_clock + int((wall - self._pace_wall) * rate * 1e9)
        slack = 5 * self._advance_ns()
        if budget - self._clock_ns > slack:  # fell behind: do not catch up in a burst
            self._pace_clock, self._pace_wall = self._clock_ns + slack, wall
            budget = self._clock_ns + slack
        return budget

    def _next_clock(self) -> int:
        """Clock after this tick: one step, or paced and held back in lock-step mode.

        With ``lockstep_period`` P > 0, while commands arrive, the clock stays below
        E + min(measurement_delay, P), E = last command stamp + P: the commander's
        timer reaches E but not E + P before the command for E arrives, and the state
        (``measurement_delay`` behind) does not pass E, so no command is late. The
        clock then also moves as soon as a command arrives (not only on the timer),
        paced by real_time_factor.
        """
        settings = self._settings
        period = settings.lockstep_ns
        if period <= 0:
            return self._clock_ns + self._advance_ns()
        free = self._clock_ns + min(self._advance_ns(), period)  # never jump a tick
        if self._last_stamp is None:
            return free
        waited = time.monotonic() - self._last_command_wall
        if waited > settings.command_timeout_ns * 1e-9:
            return free  # the commander is gone
        expected = self._last_stamp + period
        limit = expected + min(self._delay_ns, period - 1)
        return max(self._clock_ns, min(self._paced(), limit))

    def _advance(self, target_ns: int) -> None:
        """Integrate up to ``target_ns``, publishing configurations when due."""
        settings = self._settings
        for _ in range(MAX_EVENTS_PER_TICK):
            while self._pending and self._pending[0][0] <= self._t_ns:
                since, v1, v2 = self._pending.pop(0)
                self._command = (v1, v2)
                self._command_since_ns = since
                self._command_timed_out = False
            if self._next_publish_ns <= self._t_ns:
                self._publish_configuration(settings)
                self._next_publish_ns = max(self._next_publish_ns + settings.publish_period_ns,
                                            self._t_ns + 1)
            if self._t_ns >= target_ns:
                return
            end = min(target_ns, self._next_publish_ns)
            if self._pending:
                end = min(end, self._pending[0][0])
            timeout_at: Optional[int] = None
            if not self._command_timed_out:
                timeout_at = self._command_since_ns + settings.command_timeout_ns
                end = min(end, max(timeout_at, self._t_ns))
            v1, v2 = (0.0, 0.0) if self._command_timed_out else self._command
            self._zeta = rk4(self._zeta, v1, v2, (end - self._t_ns) * 1e-9, self._hitch)
            self._t_ns = end
            if timeout_at is not None and self._t_ns >= timeout_at:
                if self._command != (0.0, 0.0):
                    self.get_logger().warning(
                        f'no command for {settings.command_timeout_ns * 1e-9:g} s: '
                        'watchdog stops the vehicle')
                self._command_timed_out = True
                self._command = (0.0, 0.0)
        self.get_logger().error('simulation tick hit its event bound; state may lag')

    def _publish_configuration(self, settings: _Settings) -> None:
        """Publish the configuration and the car's odometry (same state and stamp)."""
        zeta = self._zeta
        if settings.noise > 0.0:
            zeta = zeta + settings.noise * self._rng.standard_normal(zeta.shape)
        self._config_pub.publish(conversions.joint_state_from_configuration(
            zeta, self._t_ns, settings.frame_id))
        v1, v2 = (0.0, 0.0) if self._command_timed_out else self._command
        self._odom_pub.publish(conversions.odometry_from_configuration(
            zeta, v1, v2, self._t_ns, settings.frame_id, self._hitch))

    # ------------------------------------------------------------------- queries
    @property
    def configuration(self) -> np.ndarray:
        """Return a copy of the true simulated state, without noise."""
        return np.array(self._zeta)

    @property
    def simulated_time(self) -> float:
        """Simulated time of the state in s."""
        return self._t_ns * 1e-9

    @property
    def idle(self) -> bool:
        """Whether the simulation timer is idling (no command in force or pending)."""
        return self._idle

    @property
    def late_commands(self) -> int:
        """Number of commands that arrived after their stamp had passed."""
        return self._late_commands


def main(args: Optional[list] = None) -> int:
    """Run the simulator node (console script ``trailer_simulator``)."""
    interrupts = InterruptRecord().install()
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = TrailerSimulatorNode()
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
        print(f'trailer_simulator: {exc}', file=sys.stderr)
        code = 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        interrupts.uninstall()
    return code


if __name__ == '__main__':
    sys.exit(main())
