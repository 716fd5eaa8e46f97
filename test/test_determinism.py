"""The same request gives the same plan, to the last bit, however fast the clock runs.

Every search is bounded by counted work (core/budget.py); the wall clock is only a
safety net (core/clock.py). These tests plan the paper's figures and cases of three to
five trailers twice: once as they are, once with the clock running 20 times faster
(as on a machine 20 times slower: the safety net then stands at a twentieth of its
real length), once in another process with an empty disk cache of chart formulas.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import pytest

from plan_signature import plan_signature
from trailer_planner_ros.core import chart_functions, plan
from trailer_planner_ros.core import clock

FIGURE_1 = ([0.0, 0.0, 0.0, 0.0, math.pi / 4], [0.0, 1.0, 0.0, math.pi / 4, 3 * math.pi / 4])
FIGURE_2 = ([0.0, 0.0, 0.0, -math.pi / 4, 0.0], FIGURE_1[1])
THREE = ([0.0, 0.0, 0.0, 0.3, -0.2, 0.1], [0.3, 0.2, 0.1, 0.4, 0.0, 0.2])

CASES = {
    'figure 1 gentle': (FIGURE_1, 'gentle'),
    'figure 1 minimal': (FIGURE_1, 'minimal'),
    'figure 2 gentle': (FIGURE_2, 'gentle'),
    'figure 2 minimal': (FIGURE_2, 'minimal'),
    'three trailers gentle': (THREE, 'gentle'),
}


def _plan(name: str):
    (start, goal), mode = CASES[name]
    return plan(start, goal, mode=mode, duration=1.0)


@pytest.mark.parametrize('name', sorted(CASES))
def test_a_clock_twenty_times_faster_gives_the_same_plan(name, monkeypatch):
    reference = plan_signature(_plan(name))
    real = clock.wall_time
    origin = real()
    monkeypatch.setattr(clock, 'wall_time', lambda: origin + 20.0 * (real() - origin))
    assert plan_signature(_plan(name)) == reference


@pytest.mark.parametrize('name', ['figure 1 gentle', 'three trailers gentle'])
def test_a_cold_process_gives_the_same_plan(name, tmp_path):
    # Another process, with an empty disk cache: every chart compiled afresh.
    script = ('import json, sys; sys.path.insert(0, sys.argv[1]); '
              'from test_determinism import _plan; from plan_signature import plan_signature; '
              'print(json.dumps(plan_signature(_plan(sys.argv[2]))))')
    env = dict(os.environ, TRAILER_PLANNER_CACHE=str(tmp_path / 'cache'))
    out = subprocess.run([sys.executable, '-c', script, os.path.dirname(__file__), name],
                         env=env, capture_output=True, text=True, timeout=300, check=True)
    assert json.loads(out.stdout.strip().splitlines()[-1]) == plan_signature(_plan(name))


def test_charts_compiled_again_give_the_same_plan():
    reference = plan_signature(_plan('figure 2 gentle'))
    chart_functions.cache_clear()  # the formulas come back from the disk cache or are rebuilt
    assert plan_signature(_plan('figure 2 gentle')) == reference
