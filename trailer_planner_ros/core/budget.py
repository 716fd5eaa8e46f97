"""The planner's search budget: every search bounded by counted work, never by time.

A :class:`SearchBudget` fixes how much work each search of :func:`.planner.plan` may
do: Newton starts and iterations of the minimal solve, via points and meeting points
per chart, spans of a chain of charts, steering gains and halvings of the
straightening route, seeds and steps of the gentle optimiser. On top of these counts,
the whole call is metered in *steps*, units of work: an iteration of a solver on the
end-point map (Newton, Gauss–Newton, Levenberg–Marquardt) costs one, a step of the
gentle optimiser, which also integrates the effort along the path, costs
:func:`gentle_step_units` (16 for one trailer, 105 for five), and a check of a path
(margins, closed-loop gain), which evaluates the chart's formulas at every point,
costs :func:`check_units`. A unit is 0.02 to 0.2 ms of one core here, so the
default 200 000 is several seconds of work (docs/tuning.md). Each stage of the search gets a fixed
share of the call's steps
(:func:`allowance`, :func:`spend`): a stage that uses up its share fails like any
other failed search, with :class:`WorkExhausted`, and the planner goes on with its next
strategy. The same request with the same budget therefore gives the same plan on every
machine, warm or cold, quiet or loaded; the wall clock only aborts a call that
overruns its safety net (:mod:`.clock`).

Named presets (:data:`BUDGETS`): ``'default'`` (used by the Python API, the CLI and
the planner node alike), ``'quick'`` (less search: fewer cases planned, sooner) and
``'thorough'`` (more search: more cases planned, later). A budget is chosen by name or
given as a :class:`SearchBudget`, e.g. ``dataclasses.replace(DEFAULT_BUDGET,
chain_spans=4)``.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, fields
import threading
from typing import Iterator

from .errors import ConfigurationError, UnreachableError
from .failures import Failure

__all__ = ['BUDGETS', 'DEFAULT_BUDGET', 'SearchBudget', 'WorkExhausted', 'allowance',
           'check_units', 'gentle_step_units', 'resolve_budget', 'spend', 'steps_spent']


def gentle_step_units(trailers: int) -> int:
    """Return the units of one step of the gentle optimiser for ``trailers`` trailers.

    Its cost grows by about 1.6 times a trailer (measured per step in docs/tuning.md).
    """
    return round(10.0 * 1.6 ** max(0, trailers))


def check_units(core_size: int, samples: int) -> int:
    """Return the units of a check of a path on ``samples`` points.

    The check evaluates the chart's compiled formulas (``core_size`` assignments) at
    every point.
    """
    return max(1, round(core_size * samples / 4000.0))


@dataclass(frozen=True)
class SearchBudget:
    """Counted work of each search of the planner (all positive integers).

    Attributes
    ----------
    minimal_seeds : int
        Newton starts of a numerical minimal solve (patterns without a closed form).
    minimal_iterations : int
        Newton iterations per start.
    via_points : int
        Fixed via points tried per chart (:func:`.one_chart.via_points` lists 24).
    meeting_attempts : int
        Seeds of the meeting-point search per chart (minimal mode).
    meeting_points : int
        Meeting points tried per chart at most.
    meeting_iterations : int
        Gauss–Newton steps per meeting-point seed.
    chain_spans : tuple of int
        Most spans of a chain of charts, by number of trailers (the last entry for
        more); ``plan(max_charts=...)`` overrides it.
    route_gains : int
        Steering gains of the straightening route tried, in order, each after the
        route under the previous one failed.
    route_splits : int
        Halvings in depth of a failing forward span of the route.
    route_middle_spans : int
        Spans of the chain that joins the route's trains, or corrects its end.
    gentle_middle_spans : int
        Spans of the gentle middle of the route (gentle mode).
    gentle_seeds : tuple of int
        Generic seeds the gentle optimiser makes exact, by number of trailers (the last
        entry for more).
    steps : int
        Steps (units of work, see the module docstring) of one planning call.
    chain_share : tuple of float
        Share of ``steps`` the chain of charts may use before the straightening route,
        by number of trailers (the last entry for more); each in (0, 1].
    middle_share : float
        Share of ``steps`` the gentle middle of the route may use; in (0, 1].
    local_share : float
        Share of ``steps`` the local planner (:mod:`.local`) may use; in (0, 1].
    """

    minimal_seeds: int = 16
    minimal_iterations: int = 40
    via_points: int = 24
    meeting_attempts: int = 12
    meeting_points: int = 4
    meeting_iterations: int = 120
    chain_spans: tuple[int, ...] = (8, 8, 8, 8, 8, 8)
    route_gains: int = 3
    route_splits: int = 5
    route_middle_spans: int = 8
    gentle_middle_spans: int = 2
    gentle_seeds: tuple[int, ...] = (6, 6, 6, 4)
    steps: int = 200_000
    chain_share: tuple[float, ...] = (0.5, 0.5, 0.5, 0.5, 0.25, 0.1)
    middle_share: float = 0.5
    local_share: float = 0.5

    def __post_init__(self) -> None:
        """Check that every count is a positive integer (tuples: non-empty)."""
        shares = (self.chain_share if isinstance(self.chain_share, tuple) else ()) + (
            self.middle_share, self.local_share)
        if not (isinstance(self.chain_share, tuple) and self.chain_share and all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and 0.0 < v <= 1.0
                for v in shares)):
            raise ConfigurationError(f'budget shares must be numbers in (0, 1], got '
                                     f'chain_share={self.chain_share!r}, '
                                     f'middle_share={self.middle_share!r}, '
                                     f'local_share={self.local_share!r}')
        for item in fields(self):
            if item.name in ('chain_share', 'middle_share', 'local_share'):
                continue
            value = getattr(self, item.name)
            values = value if isinstance(value, tuple) else (value,)
            if not values or not all(isinstance(v, int) and not isinstance(v, bool)
                                     and v >= 1 for v in values):
                raise ConfigurationError(f'budget {item.name} must be a positive integer '
                                         f'(or a non-empty tuple of them), got {value!r}')

    def spans(self, trailers: int) -> int:
        """Return the most spans of a chain of charts for ``trailers`` trailers."""
        return self.chain_spans[min(trailers, len(self.chain_spans) - 1)]

    def seeds(self, trailers: int) -> int:
        """Return the gentle optimiser's generic seeds for ``trailers`` trailers."""
        return self.gentle_seeds[min(trailers, len(self.gentle_seeds) - 1)]

    def chain_steps(self, trailers: int) -> int:
        """Return the steps the chain of charts may use for ``trailers`` trailers."""
        share = self.chain_share[min(trailers, len(self.chain_share) - 1)]
        return max(1, int(share * self.steps))


#: The budget of the Python API, the CLI and the node unless another is asked for.
DEFAULT_BUDGET = SearchBudget()

#: Named budgets.
BUDGETS: dict[str, SearchBudget] = {
    'default': DEFAULT_BUDGET,
    'quick': SearchBudget(minimal_seeds=8, via_points=12, meeting_attempts=6,
                          meeting_points=2, chain_spans=(4, 4, 4, 4, 2, 2), route_gains=1,
                          route_splits=4, gentle_middle_spans=1, gentle_seeds=(3, 3, 3, 2),
                          steps=50_000),
    'thorough': SearchBudget(minimal_seeds=32, meeting_attempts=24, meeting_points=8,
                             chain_spans=(16, 16, 16, 16, 8, 4), route_splits=6,
                             route_middle_spans=16, gentle_middle_spans=4,
                             gentle_seeds=(8, 8, 8, 6), steps=800_000),
}


def resolve_budget(budget: SearchBudget | str | None) -> SearchBudget:
    """Return the :class:`SearchBudget` for a name of :data:`BUDGETS`, a budget or None.

    Raises
    ------
    ConfigurationError
        An unknown name or another type.
    """
    if budget is None:
        return DEFAULT_BUDGET
    if isinstance(budget, SearchBudget):
        return budget
    if isinstance(budget, str) and budget in BUDGETS:
        return BUDGETS[budget]
    names = ', '.join(repr(name) for name in BUDGETS)
    raise ConfigurationError(f'budget must be a SearchBudget or one of {names}, got '
                             f'{budget!r}')


class WorkExhausted(UnreachableError):
    """A stage of the search used up its share of the call's steps (a failed search).

    Attributes
    ----------
    stage : str
        The share that ran out (what the planner was doing).
    steps : int
        Its size in steps.
    """

    def __init__(self, stage: str, steps: int) -> None:
        super().__init__(f'{stage} used up its budget of {steps} steps')
        self.stage = stage
        self.steps = steps

    def __reduce__(self) -> tuple:
        """Pickle with the stage and size (errors travel from the planning process)."""
        return (type(self), (self.stage, self.steps))

    @property
    def failure(self) -> Failure:
        """The failure's record (:mod:`.failures`): kind ``'budget'``, the stage."""
        return Failure('budget', str(self), params=(self.stage,))


class _Share:
    """One open allowance: its name, its size and the steps spent in it."""

    def __init__(self, name: str, size: int) -> None:
        self.name = name
        self.size = size
        self.spent = 0


_meter = threading.local()  # the open allowances of this thread, outermost first


@contextlib.contextmanager
def allowance(steps: int, name: str) -> Iterator[None]:
    """Open a share of ``steps`` steps named ``name`` for the calling thread.

    Inside it every :func:`spend` counts against this share and every enclosing one;
    the first share that would be exceeded raises :class:`WorkExhausted`.
    """
    stack = getattr(_meter, 'stack', None)
    if stack is None:
        stack = _meter.stack = []
    stack.append(_Share(name, int(steps)))
    try:
        yield
    finally:
        stack.pop()


def spend(steps: int = 1) -> None:
    """Count ``steps`` steps against every open share; raise once one is used up.

    Outside any :func:`allowance` nothing is counted (the solvers called on their own).
    A step refused is not counted, so no share ever counts more than its size. Work
    that takes no steps (closed-form solves, checks) goes on after a share is used up.
    """
    stack = getattr(_meter, 'stack', ())
    for share in stack:
        if share.spent + steps > share.size:
            raise WorkExhausted(share.name, share.size)
    for share in stack:
        share.spent += steps


def steps_spent() -> int:
    """Return the steps spent so far in the outermost open share (0 without one)."""
    stack = getattr(_meter, 'stack', ())
    return stack[0].spent if stack else 0
