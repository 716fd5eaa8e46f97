"""Parameter declarations of the two nodes: descriptors, ranges and validation.

Each parameter is a :class:`ParamSpec`; :func:`declare` declares a list of them on a
node with a full :class:`rcl_interfaces.msg.ParameterDescriptor` (description with
unit, range, read-only flag), and :func:`check` gives the reason an (already
type-checked) value is refused, or ``None``. The same table is described in
``msg_schemas/interfaces.json``; ``test/test_schemas.py`` checks that the two agree.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Callable, Optional, Sequence

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType)
from rclpy.node import Node
from rclpy.parameter import Parameter

from .core.budget import BUDGETS
from .core.planner import TIME_LIMIT

__all__ = ['ParamSpec', 'PLANNER_PARAMETERS', 'SIMULATOR_PARAMETERS', 'declare', 'check',
           'refusal', 'MODES', 'install_logging']

#: Planner modes accepted by the ``mode`` parameter.
MODES = ('gentle', 'minimal')

_TYPES = {
    'integer': (ParameterType.PARAMETER_INTEGER, Parameter.Type.INTEGER),
    'double': (ParameterType.PARAMETER_DOUBLE, Parameter.Type.DOUBLE),
    'string': (ParameterType.PARAMETER_STRING, Parameter.Type.STRING),
    'bool': (ParameterType.PARAMETER_BOOL, Parameter.Type.BOOL),
    'double_array': (ParameterType.PARAMETER_DOUBLE_ARRAY, Parameter.Type.DOUBLE_ARRAY),
}


@dataclass(frozen=True)
class ParamSpec:
    """One declared parameter.

    Parameters
    ----------
    name : str
        Parameter name.
    type : {'integer', 'double', 'string', 'bool', 'double_array'}
        ROS parameter type.
    default : object or None
        Default value; ``None`` declares the parameter without a value (not set), a
        callable receives the node's ``trailers`` and returns the default.
    description : str
        What it does; the unit is appended.
    unit : str or None
        Unit of the value (``None`` when it has none).
    low, high : float or None
        Inclusive range, when there is one.
    read_only : bool
        Whether it can only be given at start-up.
    choices : tuple of str
        Allowed values of a string parameter (empty: any non-empty string).
    constraints : str
        Text for ``ParameterDescriptor.additional_constraints``.
    """

    name: str
    type: str
    default: Any
    description: str
    unit: Optional[str] = None
    low: Optional[float] = None
    high: Optional[float] = None
    read_only: bool = False
    choices: tuple = ()
    constraints: str = ''

    def default_for(self, trailers: int) -> Any:
        """Return the default value for a node with ``trailers`` trailers."""
        if callable(self.default):
            return self.default(trailers)
        return self.default

    def descriptor(self) -> ParameterDescriptor:
        """Build the ROS parameter descriptor."""
        text = self.description
        if self.unit:
            text = f'{text} [{self.unit}]'
        constraints = self.constraints
        if self.choices:
            constraints = (constraints + '; ' if constraints else '') + 'one of ' + ', '.join(
                self.choices)
        descriptor = ParameterDescriptor(
            name=self.name, type=_TYPES[self.type][0], description=text,
            additional_constraints=constraints, read_only=self.read_only)
        if self.type == 'double' and self.low is not None and self.high is not None:
            descriptor.floating_point_range = [FloatingPointRange(
                from_value=float(self.low), to_value=float(self.high), step=0.0)]
        if self.type == 'integer' and self.low is not None and self.high is not None:
            descriptor.integer_range = [IntegerRange(
                from_value=int(self.low), to_value=int(self.high), step=1)]
        return descriptor


def _zeros(trailers: int) -> list:
    return [0.0] * (int(trailers) + 3)


#: Numbers of trailers the nodes accept: the range the planner is tested for.
TRAILERS_RANGE = (1, 5)
_TRAILERS = ParamSpec(
    'trailers', 'integer', 2, 'number n of trailers behind the car (read-only; the range the '
    'planner is tested for)', None, TRAILERS_RANGE[0], TRAILERS_RANGE[1], read_only=True)
_HITCH = ParamSpec(
    'hitch_length', 'double', 1.0, 'hitch length L between consecutive axles', 'm', 0.01, 100.0)
_PLANNER_FRAME = ParamSpec(
    'frame_id', 'string', 'odom', 'fixed frame of x, y (of configuration and goal) and of '
    'the published planned_path, planned_trajectory and markers', constraints='non-empty')
_SIMULATOR_FRAME = ParamSpec(
    'frame_id', 'string', 'odom', 'fixed frame of what the simulator publishes: the '
    'header of configuration, odom (the parent of base_link) and ~/markers',
    constraints='non-empty')

#: Parameters of the planner node, in declaration order.
PLANNER_PARAMETERS: tuple = (
    _TRAILERS,
    _HITCH,
    ParamSpec('mode', 'string', 'gentle',
              'planner mode: gentle (least effort, margin to the chart boundary) or minimal '
              '(the paper\'s minimal polynomial controls)', choices=MODES),
    ParamSpec('duration', 'double', 0.0,
              'duration of a plan; 0 chooses the shortest one within max_speed and '
              'max_yaw_rate', 's', 0.0, 3600.0),
    ParamSpec('max_speed', 'double', 1.0,
              'limit on |v2|, the car speed: of every plan and of cmd_vel', 'm/s', 0.001,
              100.0),
    ParamSpec('max_yaw_rate', 'double', 1.0,
              'limit on |v1|, the car yaw rate: of every plan and of cmd_vel', 'rad/s', 0.001,
              100.0),
    ParamSpec('command_rate', 'double', 100.0, 'rate of cmd_vel while executing', 'Hz',
              1.0, 1000.0),
    _PLANNER_FRAME,
    ParamSpec('goal', 'double_array', None,
              'goal configuration (x, y, theta_0..theta_n) used by ~/plan; not set until given',
              'm, m, rad...', constraints='trailers + 3 finite values'),
    ParamSpec('replan_threshold', 'double', 0.02,
              'largest deviation (max over x, y in m and angles in rad) of the measured '
              'configuration from the plan before replanning from it', 'm, rad', 1e-6, 10.0),
    ParamSpec('goal_tolerance', 'double', 1e-4,
              'at the end of a plan, once a configuration measured after the stop arrives, '
              'a final error (max over x, y in m and angles in rad) above this starts a '
              'correction plan from the measured configuration (at most 5); 0 = none',
              'm, rad', 0.0, 1.0),
    ParamSpec('stale_timeout', 'double', 0.5,
              'largest age of the latest configuration (node time and wall time) before '
              'execution stops with zero velocity and fails', 's', 0.01, 60.0),
    ParamSpec('planning_time_limit', 'double', TIME_LIMIT,
              'safety net of one plan: planning that takes longer stops with '
              'PlanningTimeout; it never changes the plan, which the search budget '
              'fixes', 's', 0.1, 600.0),
    ParamSpec('planning_budget', 'string', 'default',
              'search budget in counted work (the same plan for the same request under any '
              'load): default (as the Python API and trailer-plan), quick or thorough',
              choices=tuple(sorted(BUDGETS))),
    ParamSpec('planning_process', 'bool', True,
              'plan in a separate worker process, so that planning does not delay cmd_vel '
              '(read-only)', read_only=True),
)

#: Parameters of the simulator node, in declaration order.
SIMULATOR_PARAMETERS: tuple = (
    _TRAILERS,
    ParamSpec('hitch_length', 'double', 1.0,
              'hitch length L between consecutive axles (read-only)', 'm', 0.01, 100.0,
              read_only=True),
    ParamSpec('initial_configuration', 'double_array', _zeros,
              'configuration (x, y, theta_0..theta_n) at start-up and after ~/reset',
              'm, m, rad...', constraints='trailers + 3 finite values'),
    ParamSpec('publish_rate', 'double', 100.0,
              'rate of configuration messages, in simulated time', 'Hz', 1.0, 1000.0),
    ParamSpec('command_timeout', 'double', 0.5,
              'a command older than this (simulated time) is replaced by zero velocity',
              's', 0.01, 60.0),
    ParamSpec('noise', 'double', 0.0,
              'standard deviation of Gaussian noise added to published configurations '
              '(seeded, reproducible)', 'm, rad', 0.0, 1.0),
    ParamSpec('real_time_factor', 'double', 1.0,
              'simulated seconds per wall second (at most; the simulator slows down when '
              'the machine cannot keep up)', None, 0.01, 100.0),
    ParamSpec('publish_clock', 'bool', True,
              'publish /clock (the simulator is the time source for nodes with '
              'use_sim_time); when false the simulator runs on its node clock (read-only)',
              read_only=True),
    ParamSpec('step', 'double', 0.001,
              'simulated time between /clock messages (stretched so that the wall period is '
              'at least 2 ms; while idle, 50 ms)', 's', 1e-4, 0.1, read_only=True),
    ParamSpec('measurement_delay', 'double', 0.05,
              'age of a published configuration: the one published at time t is the state '
              'at t - measurement_delay (its header stamp); stamped commands arriving '
              'within it take effect exactly at their stamp', 's', 0.0, 1.0, read_only=True),
    ParamSpec('lockstep_period', 'double', 0.0,
              'lock-step mode for tests on a loaded machine, 0 = off: while stamped '
              'commands arrive, the clock never passes the last command stamp plus this '
              'period (plus at most measurement_delay), so that a commander with this '
              'period gets every tick and no command is late; the clock waits at most '
              'command_timeout of wall time for a command', 's', 0.0, 1.0),
    _SIMULATOR_FRAME,
)


def _finite(value: float) -> bool:
    return isinstance(value, (int, float)) and math.isfinite(value)


def check(spec: ParamSpec, value: Any, trailers: int) -> Optional[str]:
    """Return why ``value`` is refused for ``spec`` (``None`` when it is accepted).

    The ROS type and range checks of the descriptor run before this; this adds what
    a descriptor cannot say (finite values, array lengths, choices, non-empty text).

    Parameters
    ----------
    spec : ParamSpec
    value : object
        The new value (already of the declared type).
    trailers : int
        The node's number of trailers.
    """
    if spec.type == 'integer':
        if spec.low is not None and spec.high is not None and not (
                spec.low <= value <= spec.high):
            return f'{spec.name} must lie in [{spec.low}, {spec.high}], got {value!r}'
    elif spec.type == 'double':
        if not _finite(value):
            return f'{spec.name} must be a finite number, got {value!r}'
        if spec.low is not None and spec.high is not None and not (
                spec.low <= value <= spec.high):
            return f'{spec.name} must lie in [{spec.low}, {spec.high}], got {value!r}'
    elif spec.type == 'string':
        if spec.choices and value not in spec.choices:
            return f'{spec.name} must be one of {", ".join(spec.choices)}, got {value!r}'
        if not spec.choices and not str(value).strip():
            return f'{spec.name} must be a non-empty string'
    elif spec.type == 'double_array':
        values = list(value)
        if len(values) != trailers + 3:
            return (f'{spec.name} must have trailers + 3 = {trailers + 3} entries '
                    f'(x, y, theta_0..theta_{trailers}), got {len(values)}')
        bad = [i for i, v in enumerate(values) if not _finite(v)]
        if bad:
            return f'{spec.name} has non-finite entries at indices {bad}'
    return None


def declare(node: Node, specs: Sequence[ParamSpec],
            trailers: Optional[int] = None) -> dict:
    """Declare ``specs`` on ``node`` and validate the start-up values.

    Parameters
    ----------
    node : rclpy.node.Node
    specs : sequence of ParamSpec
        ``trailers`` must come first when ``trailers`` is not given.
    trailers : int, optional
        Number of trailers, when already known.

    Returns
    -------
    dict
        Name → start-up value (``None`` for a parameter without value).

    Raises
    ------
    ValueError
        A start-up value (from overrides or a parameter file) is refused; the message
        names the parameter and the reason.
    """
    values: dict = {}
    for spec in specs:
        n = trailers if trailers is not None else values.get('trailers', 0)
        default = spec.default_for(n)
        initial: Any = _TYPES[spec.type][1] if default is None else default
        # A start-up value outside the range is refused here with its reason (rclpy
        # would refuse it too, with a message that does not name the range).
        given = getattr(node, '_parameter_overrides', {}).get(spec.name)
        if spec.type == 'integer' and given is not None and isinstance(given.value, int):
            reason = check(spec, given.value, n)
            if reason:
                raise ValueError(f'parameter {reason}')
        try:
            parameter = node.declare_parameter(spec.name, initial, spec.descriptor())
        except Exception as exc:  # rclpy raises several types for a bad override
            raise ValueError(f'parameter {spec.name}: {exc}') from None
        value = parameter.value
        if spec.name == 'trailers':
            trailers = int(value)
        if value is not None:
            reason = check(spec, value, trailers if trailers is not None else 0)
            if reason:
                raise ValueError(f'parameter {reason}')
        values[spec.name] = list(value) if spec.type == 'double_array' and value is not None \
            else value
    return values


def refusal(spec: ParamSpec, parameter: Parameter, trailers: int) -> Optional[str]:
    """Return why setting ``parameter`` is refused, including type and read-only checks.

    This runs before rclpy's own descriptor checks (from a pre-set callback), so that
    every refusal is logged with its reason.
    """
    if spec.read_only:
        return f'{spec.name} is read-only (set it at start-up)'
    if parameter.type_ != _TYPES[spec.type][1]:
        return (f'{spec.name} must be of type {spec.type}, got '
                f'{parameter.type_.name.lower()} {parameter.value!r}')
    return check(spec, parameter.value, trailers)


def spec_map(specs: Sequence[ParamSpec]) -> dict:
    """Return name → ParamSpec."""
    return {spec.name: spec for spec in specs}


def on_set_validator(specs: Sequence[ParamSpec], trailers: Callable[[], int]):
    """Return a function ``(parameters) -> reason or None`` for on-set callbacks."""
    table = spec_map(specs)

    def validate(parameters: Sequence[Parameter]) -> Optional[str]:
        for parameter in parameters:
            spec = table.get(parameter.name)
            if spec is None or parameter.value is None:
                continue
            reason = check(spec, parameter.value, trailers())
            if reason:
                return reason
        return None

    return validate


def install_logging(node: Node, specs: Sequence[ParamSpec], trailers: Callable[[], int],
                    on_refusal: Optional[Callable[[str], None]] = None) -> None:
    """Log every refused parameter change of ``node`` with its reason.

    Registers a pre-set callback (it runs before the descriptor checks, which refuse
    out-of-range and read-only values without calling the on-set callbacks) that
    leaves the list unchanged.
    """
    table = spec_map(specs)

    def pre_set(parameters: list) -> list:
        try:
            for parameter in parameters:
                spec = table.get(parameter.name)
                if spec is None or parameter.type_ == Parameter.Type.NOT_SET:
                    continue
                reason = refusal(spec, parameter, trailers())
                if reason:
                    node.get_logger().warning(f'parameter refused: {reason}')
                    if on_refusal is not None:
                        on_refusal(reason)
        except Exception as exc:  # logging must never break parameter handling
            node.get_logger().error(f'checking parameters failed: {exc!r}')
        return parameters

    node.add_pre_set_parameters_callback(pre_set)
