"""Continuous commands at the junctions of multi-segment plans (core.timing, core.warp).

Every segment of a plan of several segments starts and ends at rest
(:meth:`TimeWarp.ramped`): its commands are 0 at both ends, so v1 and v2 are continuous
across the junctions, while the path, the end points and the closed loop stay those
planned.
"""

import math

import numpy as np
import pytest

from trailer_planner_ros.core import Chart, Segment, execute, plan
from trailer_planner_ros.core.plan import Plan
from trailer_planner_ros.core.planner import configuration_error
from trailer_planner_ros.core.quadrature import PolynomialControls, kr_trajectory
from trailer_planner_ros.core.timing import WARP_LIMIT_MARGIN, Piece, time_scaling

#: Largest jump of v1 or v2 across a junction that counts as continuous.
JUMP = 1e-6


def junction_jump(result):
    """Return the largest |Δv1|, |Δv2| across the junctions of a plan's segments."""
    jump = 0.0
    for a, b in zip(result.segments[:-1], result.segments[1:]):
        (a1,), (a2,) = a.commands(np.array([a.t_end]))
        (b1,), (b2,) = b.commands(np.array([b.t_start]))
        jump = max(jump, abs(float(a1 - b1)), abs(float(a2 - b2)))
    return jump


def _random_pieces(n, seed, count=3):
    """Pieces of random smooth KR controls in the regular chart at a straight train."""
    rng = np.random.default_rng(seed)
    zeta = np.zeros(n + 3)
    zeta[2:] = rng.uniform(-0.2, 0.2, n + 1)
    chart = Chart(zeta, 'tan' + ',R' * n)
    point = chart.phi(zeta)
    pieces = []
    for _ in range(count):
        controls = PolynomialControls(rng.normal(scale=0.3, size=n + 2),
                                      rng.normal(scale=0.3, size=3))
        trajectory = kr_trajectory(chart.pattern.singular, point, controls)
        pieces.append(Piece(chart, trajectory, 'test', 'test', 1.0, 1.0))
        point = trajectory(np.array([1.0]))[0]
    return pieces


def _as_plan(pieces, timing, warp):
    """Time the pieces and return them as a Plan (its start and goal from the path)."""
    durations, effort, warps = time_scaling(pieces, 1.0, *timing, warp=warp)
    segments, t = [], 0.0
    for piece, duration, w in zip(pieces, durations, warps):
        segments.append(Segment(piece.chart, piece.trajectory, t, duration, 1.0, 'test',
                                'test', (0.0, 0.0), w))
        t += duration
    start = segments[0].configuration(np.array(0.0))
    goal = segments[-1].configuration(np.array(t))
    n = pieces[0].chart.trailers
    return Plan(n, 'gentle', 1.0, start, goal, tuple(segments), (), effort, 1.0, 0.0, 0.0,
                0.0, 'test', 1.0), durations, effort


TIMINGS = {'duration': (2.0, None, None), 'limits': (None, 0.5, 0.8),
           'duration-and-limits': (200.0, 0.5, 0.8)}


@pytest.mark.parametrize('warp', [True, False])
@pytest.mark.parametrize('timing', sorted(TIMINGS))
@pytest.mark.parametrize('n', [1, 2, 3, 4, 5])
def test_time_scaling_of_several_pieces_is_continuous_and_keeps_the_path(n, timing, warp):
    pieces = _random_pieces(n, seed=100 + n)
    result, durations, effort = _as_plan(pieces, TIMINGS[timing], warp)
    assert junction_jump(result) <= JUMP
    total, speed, yaw = TIMINGS[timing]
    if total is not None:
        assert sum(durations) == pytest.approx(total, rel=1e-12)
    for piece, seg in zip(pieces, result.segments):
        assert seg.warp is not None and seg.warp.slope[0] == seg.warp.slope[-1] == 0.0
        # Commands at rest at both ends of every segment.
        for t in (seg.t_start, seg.t_end):
            v1, v2 = seg.commands(np.array([t]))
            assert abs(float(v1[0])) <= JUMP and abs(float(v2[0])) <= JUMP
        # The same path: at any time the configuration is the un-warped path's at w(τ).
        tau = np.linspace(0.0, 1.0, 41)
        here = seg.configuration(seg.t_start + tau * seg.duration)
        there = piece.chart.psi(piece.trajectory(seg.warp(tau)))
        assert np.max(np.abs(here - there)) <= 1e-12
        # The commands are continuous inside and within the limits.
        t = np.linspace(seg.t_start, seg.t_end, 4001)
        v1, v2 = seg.commands(t)
        assert np.max(np.abs(np.diff(v1))) < 0.05 * max(1.0, float(np.max(np.abs(v1))))
        # (a warp's fit finds its level on its points: between them the commands may
        # rise a little above it, by a small share of WARP_LIMIT_MARGIN)
        if yaw is not None:
            assert np.max(np.abs(v1)) <= yaw * (1.0 + WARP_LIMIT_MARGIN)
        if speed is not None:
            assert np.max(np.abs(v2)) <= speed * (1.0 + WARP_LIMIT_MARGIN)
    # The effort reported is that of the commands (dense trapezoidal rule).
    dense = 0.0
    for seg in result.segments:
        t = np.linspace(seg.t_start, seg.t_end, 20001)
        v1, v2 = seg.commands(t)
        f = v1 ** 2 + v2 ** 2
        dense += float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(t)))
    assert effort == pytest.approx(dense, rel=1e-5)
    # The closed loop starts and ends each segment at rest and reaches the end.
    if timing == 'duration':
        assert configuration_error(execute(result).final, result.goal) <= 1e-9


@pytest.mark.parametrize('n', [1, 3, 5])
def test_a_single_piece_keeps_its_pace(n):
    pieces = _random_pieces(n, seed=7, count=1)
    assert time_scaling(pieces, 1.0, 1.0, None, None, warp=False)[2] == [None]
    warp, = time_scaling(pieces, 1.0, 1.0, None, None, warp=True)[2]
    assert warp is not None and warp.slope[0] > 0.0 and warp.slope[-1] > 0.0


def test_ramps_cost_little_effort():
    # The end ramps raise the least effort of a path by about 2 r / 3 (r = WARP_RAMP).
    from trailer_planner_ros.core.warp import WARP_RAMP
    for n in (1, 3):
        pieces = _random_pieces(n, seed=11)
        ramped = time_scaling(pieces, 1.0, 1.0, None, None, warp=True)[1]
        alone = sum(time_scaling([piece], 1.0, 1.0, None, None, warp=True)[1] ** 0.5
                    for piece in pieces) ** 2
        assert alone < ramped < alone * (1.0 + 2.0 * WARP_RAMP)


CHAIN_CASES = {
    'n1': ([0.0, 0.0, 0.0, 0.3], [1.0, 0.5, math.pi, math.pi + 0.2]),
    'n2': ([0.0, 0.0, 0.0, 0.0, 0.0], [0.0, 0.0, math.pi, math.pi, math.pi]),
}


@pytest.mark.parametrize('mode', ['gentle', 'minimal'])
@pytest.mark.parametrize('name', sorted(CHAIN_CASES))
def test_planned_chains_are_continuous_at_their_junctions(name, mode):
    start, goal = (np.array(v) for v in CHAIN_CASES[name])
    for timing in ({'duration': 1.0}, {'max_speed': 1.0, 'max_yaw_rate': 1.0}):
        result = plan(start, goal, mode=mode, time_limit=20.0, route=False, **timing)
        assert len(result.segments) >= 2
        assert junction_jump(result) <= JUMP
        assert result.predicted_final_error <= 1e-9
        assert configuration_error(execute(result).final, goal) <= 1e-8
