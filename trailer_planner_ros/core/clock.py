"""The planner's only wall clock: a safety net that aborts a search, never steers it.

Every search of the core is bounded by counted work (:mod:`.budget`): iterations,
seeds, via points, spans. So the same request gives the same plan under any load,
warm or cold, wherever numpy and OpenBLAS compute alike (docs/algorithm.md §6). The
wall clock serves two purposes only, both here:

* the **safety net**: :func:`safety_net` opens a time limit for the calling thread and
  :func:`check` raises :class:`.errors.PlanningTimeout`, naming the stage, once it has
  run out. A check never returns a different answer: it returns, or the whole
  planning call fails. Nested nets keep the earlier deadline of the two.
* **reporting**: :func:`now` is the clock behind the planning time a plan reports and
  the construction time of a chart's formulas.

Tests replace :data:`wall_time` (for instance by a clock that runs 20 times slower)
to show that no decision depends on it.
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from typing import Callable, Iterator

from .errors import ConfigurationError, PlanningTimeout

__all__ = ['check', 'now', 'safety_net', 'time_left', 'wall_time']

#: The clock read by :func:`now` (seconds, monotonic); replaceable in tests.
wall_time: Callable[[], float] = time.perf_counter

_net = threading.local()  # (deadline, seconds) of the innermost safety net, per thread


def now() -> float:
    """Return the wall clock (s, monotonic) that deadlines and reported times use."""
    return wall_time()


@contextlib.contextmanager
def safety_net(seconds: float | None, until: float | None = None) -> Iterator[None]:
    """Give the calling thread a time limit of ``seconds`` from now (None: no new limit).

    Inside the context :func:`check` raises :class:`.errors.PlanningTimeout` once the
    limit, or the limit of an enclosing net if it ends earlier, has passed. ``until``
    (a :func:`now` value) ends the net there instead, ``seconds`` still being the limit
    named in the error: for a limit taken once and applied in several contexts (a
    generator must not hold a net open across its ``yield``).

    Raises
    ------
    ConfigurationError
        ``seconds`` is not a positive number (inf is allowed: no limit).
    """
    previous = getattr(_net, 'value', None)
    if seconds is None:
        yield
        return
    try:
        limit = float(seconds)
    except (TypeError, ValueError):
        raise ConfigurationError(f'time_limit must be a positive number of seconds, got '
                                 f'{seconds!r}') from None
    if not limit > 0.0:
        raise ConfigurationError(f'time_limit must be a positive number of seconds, got '
                                 f'{seconds!r}')
    deadline = now() + limit if until is None else float(until)
    if previous is not None and previous[0] <= deadline:
        deadline, limit = previous
    _net.value = (deadline, limit)
    try:
        yield
    finally:
        _net.value = previous


def check(stage: str) -> None:
    """Raise :class:`.errors.PlanningTimeout` if the thread's safety net has run out.

    ``stage`` names what was running (it goes into the message). Without a net (outside
    :func:`safety_net`) nothing is checked.
    """
    net = getattr(_net, 'value', None)
    if net is not None and math.isfinite(net[0]) and now() > net[0]:
        raise PlanningTimeout(stage, net[1])


def time_left() -> float:
    """Return the seconds left before the thread's safety net runs out (inf without one).

    For a caller that hands the limit on to another process; a search never reads it.
    """
    net = getattr(_net, 'value', None)
    return math.inf if net is None else net[0] - now()
