"""Exception classes of the planning core.

Every error raised on purpose by the core subclasses :class:`TrailerPlannerError`,
which itself subclasses :class:`ValueError`, so that callers (the ROS nodes, the CLI)
can catch the whole family in one clause and report ``str(error)`` verbatim.
"""

from __future__ import annotations

__all__ = [
    'TrailerPlannerError',
    'ConfigurationError',
    'PatternError',
    'ChartDomainError',
    'UnreachableError',
    'PlanningError',
    'PlanningTimeout',
    'error_name',
]


class TrailerPlannerError(ValueError):
    """Base class of every error the planning core raises deliberately."""


class ConfigurationError(TrailerPlannerError):
    """A configuration, control or parameter has the wrong shape or a non-finite value."""


class PatternError(TrailerPlannerError):
    """A chart pattern (branch and regular/singular joints) is malformed."""


class ChartDomainError(TrailerPlannerError):
    """A configuration lies outside the domain (or the sheet) of a chart.

    Attributes
    ----------
    joint : int or None
        The joint whose formula breaks down: 0 for the base (theta_0 at the pole of
        the tan or cot branch), ``i`` (1..n) for the joint between body ``i - 1``
        and body ``i``; ``None`` when not attributable to one joint.
    """

    def __init__(self, message: str, joint: int | None = None) -> None:
        super().__init__(message)
        self.joint = joint

    def __reduce__(self) -> tuple:
        """Pickle with the joint (errors travel from the planning process)."""
        return (type(self), (str(self), self.joint))


class UnreachableError(TrailerPlannerError):
    """No plan within the planner's limits reaches the goal; the message says why."""


class PlanningError(TrailerPlannerError):
    """Planning failed for an internal numerical reason (reported, never hidden)."""


class PlanningTimeout(TrailerPlannerError):
    """The planning call's time limit (a safety net) ran out; no plan is returned.

    The searches are bounded by counted work, so this means the machine is far slower
    than the work needs, not that a worse plan was chosen. Never caught inside the core.

    Attributes
    ----------
    stage : str
        What was running when the limit ran out.
    limit : float
        The time limit in s.
    """

    def __init__(self, stage: str, limit: float) -> None:
        super().__init__(f'the time limit of {limit:g} s (a safety net) ran out during '
                         f'{stage}; planning stopped without a plan (raise time_limit, or '
                         f'lower the search budget)')
        self.stage = stage
        self.limit = limit

    def __reduce__(self) -> tuple:
        """Pickle with the stage and limit (errors travel from the planning process)."""
        return (type(self), (self.stage, self.limit))


def error_name(error: BaseException) -> str:
    """Return the name of the public class of ``error`` that a user is told.

    The first class of this module in ``error``'s hierarchy (internal subclasses such as
    :class:`.failures.SearchFailure` and :class:`.budget.WorkExhausted` are reported as
    :class:`UnreachableError`); the error's own class name otherwise.
    """
    for cls in type(error).__mro__:
        if cls.__module__ == __name__ and cls.__name__ in __all__:
            return cls.__name__
    return type(error).__name__
