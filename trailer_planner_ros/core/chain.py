"""Step 5 of the planner: a chain of charts along the straight line between two configurations.

When no chart contains both configurations, or planning in the common chart fails,
the straight line between them in (ξ, θ0, hitch angles) is bisected: each half is
planned in its own chart (:func:`.one_chart.plan_in_chart`), and only a half that fails
is split again, up to a number of spans.
"""

from __future__ import annotations

import numpy as np

from .chart_choice import select_chart
from .distance import wrap
from .errors import UnreachableError
from .failures import Failure, SearchFailure, chain_failure, failure_of
from .one_chart import plan_in_chart
from .search import SearchContext
from .timing import Piece

__all__ = ['NO_COMMON_CHART', 'plan_span', 'way_points']

#: The failure of a span that no chart holds.
NO_COMMON_CHART = Failure('no-common-chart', 'no single chart contains both start and goal')


def way_points(za: np.ndarray, zb: np.ndarray, pieces: int) -> list[np.ndarray]:
    """Cut the straight line in (ξ, θ0, hitch angles) into ``pieces`` parts."""
    hitch_a = wrap(np.diff(za[2:]))
    hitch_b = wrap(np.diff(zb[2:]))
    theta_a = za[2]
    theta_b = theta_a + float(wrap(zb[2] - za[2]))
    out = [za]
    for k in range(1, pieces):
        f = k / pieces
        hitch = (1 - f) * hitch_a + f * hitch_b
        theta0 = (1 - f) * theta_a + f * theta_b
        xy = (1 - f) * za[:2] + f * zb[:2]
        out.append(np.concatenate([xy, [theta0], theta0 + np.cumsum(hitch)]))
    out.append(zb)
    return out


def plan_span(ctx: SearchContext, za: np.ndarray, zb: np.ndarray, spans: list[int]
              ) -> list[Piece]:
    """Plan one span of a chain; ``spans[0]`` is the number of spans still allowed.

    Each span that fails is recorded in ``ctx.failures``; when the spans run out the
    chain fails with :func:`.failures.chain_failure` of that record.
    """
    chart = select_chart(za, zb, evaluations=ctx.settings.select_evaluations)
    why = NO_COMMON_CHART
    if chart is not None:
        try:
            return plan_in_chart(ctx, chart, za, zb)
        except UnreachableError as exc:
            why = failure_of(exc)
    ctx.failed(why)
    # Splitting turns one span into two: it needs one more span of the budget.
    if spans[0] < 2:
        raise SearchFailure(chain_failure(ctx.failures))
    spans[0] -= 1
    middle = way_points(za, zb, 2)[1]
    first = plan_span(ctx, za, middle, spans)
    return first + plan_span(ctx, middle, zb, spans)
