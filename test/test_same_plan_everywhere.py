"""The Python API, ``trailer-plan`` and the node's ``~/plan`` give the same plan.

All three use the same default search budget (core/budget.py) and the same safety net,
so the same request gives the same plan, to the last bit (:meth:`Plan.digest`): the
paper's figures and one case each of three, four and five trailers, at the node's
default limits (1 m/s, 1 rad/s, the shortest duration within them).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

from conftest import wait_until
from trailer_planner_ros.core import plan

GOAL = [0.0, 1.0, 0.0, math.pi / 4, 3 * math.pi / 4]
CASES = {
    'figure 1': ([0.0, 0.0, 0.0, 0.0, math.pi / 4], GOAL),
    'figure 2': ([0.0, 0.0, 0.0, -math.pi / 4, 0.0], GOAL),
    'three trailers': ([0.0, 0.0, 0.0, 0.3, -0.2, 0.1], [0.3, 0.2, 0.1, 0.4, 0.0, 0.2]),
    'four trailers': ([0.0, 0.0, 0.0, 0.2, 0.1, -0.1, 0.2],
                      [0.3, 0.2, 0.1, 0.3, 0.0, 0.0, 0.3]),
    'five trailers': ([0.0, 0.0, 0.0, 0.2, 0.1, -0.1, 0.2, 0.1],
                      [0.2, 0.2, 0.1, 0.3, 0.0, 0.0, 0.3, 0.2]),
}


def _cli(start, goal) -> dict:
    values = [f'{v!r}' for v in start], [f'{v!r}' for v in goal]
    command = [sys.executable, '-m', 'trailer_planner_ros.cli', '--trailers',
               str(len(start) - 3), '--start', *values[0], '--goal', *values[1],
               '--max-speed', '1', '--max-yaw-rate', '1', '--json']
    out = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


@pytest.mark.timeout(900)
@pytest.mark.parametrize('name', list(CASES))
def test_api_cli_and_node_give_the_same_plan(harness, name):
    start, goal = CASES[name]
    reference = plan(start, goal, max_speed=1.0, max_yaw_rate=1.0)
    document = _cli(start, goal)
    summary = document.get('summary', document)
    assert summary['digest'] == reference.digest()
    node, _ = harness.pair(planner={'trailers': len(start) - 3, 'goal': goal},
                           simulator={'trailers': len(start) - 3,
                                      'initial_configuration': start})
    assert wait_until(lambda: node._latest is not None, 10), 'no configuration'
    response = harness.trigger(f'{harness.namespace}/trailer_planner/plan', timeout=300)
    assert response.success, response.message
    answer = json.loads(response.message)
    assert answer['digest'] == reference.digest()
    assert answer['search_steps'] == reference.search_steps
