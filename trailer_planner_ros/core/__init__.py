"""ROS-free planning core: the n-trailer model, its Kumpera–Ruiz charts and the planner.

Nothing in this package imports rclpy or a message package.
"""

from .budget import BUDGETS, DEFAULT_BUDGET, SearchBudget
from .chart_cache import clear_chart_cache
from .chart import (Chart, ChartFunctions, JointMargin, chart_functions, compile_charts,
                    universal_configuration)
from .execution import execute
from .errors import (ChartDomainError, ConfigurationError, PatternError, PlanningError,
                     PlanningTimeout, TrailerPlannerError, UnreachableError, error_name)
from .model import Trajectory, simulate, simulate_commands, vector_fields, velocity
from .pattern import Pattern, SINGULAR_TOLERANCE, validate_configuration
from .plan import Crossing, Plan, Samples
from .planner import GOAL_TOLERANCE, MAX_CLOSED_LOOP_GAIN, MODES, TIME_LIMIT, plan, select_chart
from .segment import Segment
from .settings import SETTINGS, PlannerSettings
from .sensitivity import closed_loop_gain, segment_sensitivity
from .tracking import Tracker, TrackingLaw, simulate_tracking
from .warp import TimeWarp

__all__ = [
    'BUDGETS', 'DEFAULT_BUDGET', 'SearchBudget', 'clear_chart_cache',
    'Chart', 'ChartFunctions', 'JointMargin', 'chart_functions', 'compile_charts',
    'universal_configuration',
    'ChartDomainError', 'ConfigurationError', 'PatternError', 'PlanningError',
    'PlanningTimeout', 'TrailerPlannerError', 'UnreachableError', 'error_name',
    'execute', 'Trajectory', 'simulate', 'simulate_commands', 'vector_fields', 'velocity',
    'Pattern', 'SINGULAR_TOLERANCE', 'validate_configuration',
    'Crossing', 'Plan', 'Samples', 'GOAL_TOLERANCE', 'MAX_CLOSED_LOOP_GAIN', 'MODES',
    'TIME_LIMIT', 'plan',
    'select_chart', 'Segment', 'SETTINGS', 'PlannerSettings', 'closed_loop_gain',
    'segment_sensitivity', 'TimeWarp',
    'Tracker', 'TrackingLaw', 'simulate_tracking',
]
