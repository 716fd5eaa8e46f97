"""Step 2 of the planner: the chart that holds two configurations (paper §3).

A chart (:class:`.chart.Chart`) is a base branch of θ0 (tan or cot) and a kind, regular
(R) or singular (S), for every joint. :func:`select_chart` chooses them joint by joint so
that both configurations lie on the same sheets with the largest margin.
"""

from __future__ import annotations

import math

import numpy as np

from .chart import Chart
from .distance import wrap
from .errors import ChartDomainError
from .pattern import Pattern
from .settings import SETTINGS

__all__ = ['joint_score', 'select_chart']


def select_chart(za: np.ndarray, zb: np.ndarray, through: np.ndarray | None = None,
                 evaluations: int = SETTINGS.select_evaluations) -> Chart | None:
    """Return a chart based at ``za`` that also contains ``zb``, or None.

    The branch of θ0 and then the kind of every joint are chosen in turn; joint i's
    margin depends only on joints 0..i, so each choice is made on the truncated
    (i-trailer) system, preferring the option with the larger smaller margin of the two
    configurations. Joint i's singular margin depends on the kinds of the joints below
    it (through their feedback levels), so a choice that leaves no option for a later
    joint is undone: the search goes depth first, best option first, and backtracks
    (at most ``evaluations`` truncated charts). Where the best option at
    every joint leads through, the chart is the greedy choice. Unit-model
    configurations, shape (n + 3,); ``through``, shape (m, n + 3), optional: more
    configurations the chart must contain (the margins scored are those of all).
    """
    n = za.size - 3
    evaluated = [0]
    extra = None if through is None else np.asarray(through, dtype=float).reshape(-1, n + 3)
    # The charts of whole patterns that were scored: the chart returned is one of them.
    whole: dict[Pattern, Chart] = {}

    def score(joint: int, pattern: Pattern) -> float:
        value, chart = _joint_score(za[:joint + 3], zb[:joint + 3], pattern, joint,
                                    None if extra is None else extra[:, :joint + 3])
        if joint == n and chart is not None:
            whole[pattern] = chart
        return value

    def ranked(branch: str, flags: tuple[bool, ...]) -> list[tuple[bool, ...]]:
        # The kinds of the next joint that contain both configurations, best first
        # (a tie keeps the regular kind first).
        joint = len(flags) + 1
        scored = []
        for option in (flags + (False,), flags + (True,)):
            if evaluated[0] >= evaluations:
                break
            evaluated[0] += 1
            value = score(joint, Pattern(branch, option))
            if value > 0.0:
                scored.append((value, option))
        return [option for _, option in sorted(scored, key=lambda item: -item[0])]

    def extend(branch: str, flags: tuple[bool, ...]) -> tuple[bool, ...] | None:
        # Step 2: depth first over the joints' kinds.
        if len(flags) == n:
            return flags
        for option in ranked(branch, flags):
            found = extend(branch, option)
            if found is not None:
                return found
        return None

    # Step 1: the branches of θ0 that contain both, best first.
    branches = sorted(((value, branch) for branch in ('tan', 'cot')
                       if (value := score(0, Pattern(branch, ()))) > 0.0),
                      key=lambda item: -item[0])
    for _, branch in branches:
        flags = extend(branch, ())
        if flags is not None:
            pattern = Pattern(branch, flags)
            return whole[pattern] if pattern in whole else Chart(za, pattern)
    return None


def joint_score(za: np.ndarray, zb: np.ndarray, pattern: Pattern, joint: int,
                through: np.ndarray | None = None) -> float:
    """Score min(margin of za, margin of zb) at ``joint`` in the chart of ``pattern`` at za.

    0 when the chart does not contain both, or when going from za to zb inside the
    chart's sheet would fold the hitch (carry θ_j − θ_{j−1} through ±π). ``through``
    (m, joint + 3): more configurations whose margins count in the minimum.
    """
    return _joint_score(za, zb, pattern, joint, through)[0]


def _joint_score(za: np.ndarray, zb: np.ndarray, pattern: Pattern, joint: int,
                 through: np.ndarray | None = None) -> tuple[float, Chart | None]:
    """Return :func:`joint_score` and the chart it built (None where za is outside)."""
    try:
        chart = Chart(za, pattern)
    except ChartDomainError:
        return 0.0, None
    points = np.stack([za, zb]) if through is None else np.vstack([za, zb, through])
    score = float(np.min(chart.margins(points)[:, joint]))
    if score <= 0.0 or joint == 0:
        return max(score, 0.0), chart
    representative = chart.psi(chart.phi(zb, check=False))
    start_hitch = float(za[joint + 2] - za[joint + 1])
    end = float(wrap(start_hitch)) + float(representative[joint + 2] - representative[joint + 1]
                                           - start_hitch)
    return (score if abs(end) < math.pi else 0.0), chart
