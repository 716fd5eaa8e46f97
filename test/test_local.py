"""Tests of the local planner next to the singular locus (core.local)."""

import math

import numpy as np
import pytest

from trailer_planner_ros.core import ConfigurationError, execute
from trailer_planner_ros.core.local import (is_local_case, local_frames, plan_local,
                                            rotate)
from trailer_planner_ros.core.model import velocity
from trailer_planner_ros.core.plan import Plan
from trailer_planner_ros.core.planner import GOAL_TOLERANCE, configuration_error, select_chart
from trailer_planner_ros.core.timing import time_scaling


def local_case(n, seed):
    """Return a seeded local case (as bench/bench_local.py draws them), start on the locus."""
    rng = np.random.default_rng([seed, n])
    while True:
        start = np.zeros(n + 3)
        start[2] = rng.uniform(-0.5, 0.5)
        hitch = rng.uniform(-0.6, 0.6, n)
        hitch[rng.integers(n)] = rng.choice([-1.0, 1.0]) * math.pi / 2
        start[3:] = start[2] + np.cumsum(hitch)
        goal = start + rng.choice([-1.0, 1.0], n + 3) * rng.uniform(0.1, 0.3, n + 3)
        if select_chart(start, goal) is not None:
            return start, goal


@pytest.mark.parametrize('seed', [0, 1])
def test_rotation_is_invertible_and_commutes_with_the_equations(seed):
    rng = np.random.default_rng(seed)
    z = rng.uniform(-1.0, 1.0, 6)
    angle = float(rng.uniform(-3.0, 3.0))
    assert rotate(rotate(z, angle), -angle) == pytest.approx(z, abs=1e-15)
    # ζ' of the turned configuration is the turned ζ' (the same commands).
    v1, v2 = 0.7, -1.3
    turned = velocity(rotate(z, angle), v1, v2)
    plain = velocity(z, v1, v2)
    c, s = math.cos(angle), math.sin(angle)
    assert turned[:2] == pytest.approx([c * plain[0] - s * plain[1],
                                        s * plain[0] + c * plain[1]], abs=1e-14)
    assert turned[2:] == pytest.approx(plain[2:], abs=1e-14)


def test_local_cases_are_recognised():
    start, goal = local_case(3, 0)
    assert is_local_case(start, goal)
    far = goal.copy()
    far[0] += 2.0
    assert not is_local_case(start, far)
    off = start.copy()
    off[3:] += 0.1 * np.arange(1, 4)  # no hitch on the locus any more
    assert not is_local_case(off, goal)
    assert not is_local_case(start, goal[:-1])


def test_frames_start_with_the_plain_one_and_are_distinct():
    start, goal = local_case(4, 1)
    frames = local_frames(start, goal)
    assert frames[0] == 0.0 and 2 <= len(frames) <= 6
    gaps = [abs((a - b + math.pi) % (2 * math.pi) - math.pi)
            for i, a in enumerate(frames) for b in frames[:i]]
    assert min(gaps) > 1e-3
    assert local_frames(start, goal, 2) == frames[:2]
    # The mean heading of the last trailer is 0 in the second frame.
    turned = rotate(np.stack([start, goal]), frames[1])
    assert math.atan2(np.sum(np.sin(turned[:, 2])), np.sum(np.cos(turned[:, 2]))) \
        == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize('n', [1, 2])
def test_plan_local_reaches_the_goal_exactly_in_its_frame(n):
    start, goal = local_case(n, 3)
    stages = []
    result = plan_local(start, goal, check=stages.append)
    assert result is not None
    assert 1 <= len(result.pieces) <= 3
    assert stages == ['local frame'] * len(local_frames(start, goal))
    assert len(result.tried) == len(stages)
    planned = result.as_plan(start, goal)
    end = planned.segments[-1].configuration(np.array(planned.duration))
    assert configuration_error(end, planned.goal) <= GOAL_TOLERANCE
    assert configuration_error(execute(planned).final, planned.goal) <= 1e-8
    assert planned.effort == pytest.approx(result.effort, rel=1e-12)
    # The plain frame is among those tried: the choice costs no more than it.
    plain = plan_local(start, goal, frames=1)
    assert plain is not None and plain.rotation == 0.0
    assert result.effort <= plain.effort


def test_plan_local_stops_where_the_check_raises():
    start, goal = local_case(1, 0)

    def check(stage):
        raise RuntimeError(stage)

    with pytest.raises(RuntimeError, match='local frame'):
        plan_local(start, goal, check=check)


def test_plan_local_validates_its_configurations():
    with pytest.raises(ConfigurationError, match='two finite configurations'):
        plan_local(np.zeros(4), np.array([0.0, 0.0, 0.0, math.nan]))
    with pytest.raises(ConfigurationError, match='two finite configurations'):
        plan_local(np.zeros(4), np.zeros(5))


def test_turned_segments_run_a_local_plan_in_the_original_frame():
    from trailer_planner_ros.core.local import TurnedSegment
    start, goal = local_case(2, 5)
    result = plan_local(start, goal)
    assert result is not None
    # Physical start and goal away from the origin, hitch length 2 m.
    length, shift = 2.0, np.array([3.0, -1.0])
    physical_start, physical_goal = start.copy(), goal.copy()
    physical_start[:2] = start[:2] * length + shift
    physical_goal[:2] = goal[:2] * length + shift
    durations, effort, warps = time_scaling(result.pieces, length, 1.0, None, None,
                                            warp=True)
    segments, t = [], 0.0
    for piece, duration, warp in zip(result.pieces, durations, warps):
        segments.append(TurnedSegment(piece.chart, piece.trajectory, t, duration, length,
                                      piece.reason, piece.method, tuple(shift), warp,
                                      rotation=result.rotation))
        t += duration
    planned = Plan(2, 'gentle', length, physical_start, physical_goal, tuple(segments), (),
                   effort, 1.0, 0.0, 0.0, 0.0, 'local', 1.0)
    assert configuration_error(planned.configuration(0.0), physical_start) <= 1e-12
    assert configuration_error(planned.configuration(planned.duration),
                               physical_goal) <= GOAL_TOLERANCE
    assert configuration_error(execute(planned).final, physical_goal) <= 1e-8
    # to_unit inverts to_physical.
    z = planned.configuration(0.37 * planned.duration)
    assert segments[0].to_physical(segments[0].to_unit(z)) == pytest.approx(z, abs=1e-12)


@pytest.mark.parametrize('n', [1, 2, 3])
def test_plan_takes_a_local_move_in_one_turned_segment(n):
    # Through the planner: the local strategy comes first for a local move in the gentle
    # mode, its segment runs in the original frame (L = 1.5 m, away from the origin)
    # and the closed loop reaches the goal.
    from trailer_planner_ros.core import plan
    start, goal = local_case(n, 7)
    for zeta in (start, goal):
        zeta[:2] = 1.5 * zeta[:2] + (2.0, -1.0)
    result = plan(start, goal, duration=1.0, hitch_length=1.5)
    assert len(result.segments) == 1
    assert result.reason.startswith('local move: 1 segment in chart ')
    assert result.predicted_final_error <= GOAL_TOLERANCE
    assert configuration_error(result.configuration(0.0), start) <= 1e-12
    assert configuration_error(execute(result).final, goal) <= 1e-8
    assert plan(start, goal, duration=1.0, hitch_length=1.5).digest() == result.digest()


def test_the_minimal_mode_and_allow_fold_false_skip_the_local_strategy():
    from trailer_planner_ros.core import plan
    start, goal = local_case(1, 7)
    assert not plan(start, goal, mode='minimal', duration=1.0).reason.startswith('local')
    assert not plan(start, goal, duration=1.0, allow_fold=False).reason.startswith('local')
