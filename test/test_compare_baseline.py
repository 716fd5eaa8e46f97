"""The comparison bench: the CasADi baseline reaches a goal, the report builds from rows.

The baseline test is skipped where casadi is not installed; the table tests need only
numpy (``bench/compare.py`` imports the baseline lazily).
"""

from __future__ import annotations

import importlib.util
import math
import os
import sys
from types import ModuleType

import numpy as np
import pytest

_BENCH = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), 'bench')


def _load(name: str) -> ModuleType:
    """Import ``bench/<name>.py`` by path (bench/ is not a package)."""
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, os.path.join(_BENCH, f'{name}.py'))
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


compare = _load('compare')


def test_baseline_reaches_two_trailer_goal_on_true_equations() -> None:
    """Multiple shooting on a mild n = 2 case; open-loop re-simulation lands within 1e-4."""
    pytest.importorskip('casadi')
    baseline_module = _load('casadi_baseline')
    start = np.array([0.0, 0.0, 0.0, 0.2, 0.3])
    goal = np.array([0.6, 0.2, 0.3, 0.1, 0.4])
    baseline = baseline_module.MultipleShootingBaseline(2, duration=1.0, intervals=50,
                                                        substeps=4, max_iter=3000)
    result = baseline.solve(start, goal)
    assert result.converged, result.status
    assert result.v1.shape == (50,) and result.v2.shape == (50,)
    # The NLP's own terminal node meets the goal; the true equations land close to it.
    assert np.max(np.abs(result.nodes[-1] - goal)) < 1e-8
    trajectory = baseline_module.simulate_open_loop(start, result.times, result.v1, result.v2,
                                                    rtol=1e-12, atol=1e-12)
    assert compare.final_error(trajectory.final, goal) <= 1e-4
    # The reported effort is ∫ (v1² + v2²) dt of the piecewise-constant controls.
    assert result.effort == pytest.approx(np.sum(result.v1 ** 2 + result.v2 ** 2) / 50.0)


def _fake_row(case: str, kind: str, n: int, method: str, *, success: bool = True,
              time: float = 1.0, effort: float = 10.0, returned: bool = True,
              reason: str = '') -> dict:
    """Build a row shaped like compare.run_ours / run_baseline output."""
    return {'case': case, 'kind': kind, 'n': n, 'singular': '', 'start': [], 'goal': [],
            'method': method, 'returned': returned, 'success': success, 'reason': reason,
            'time': time, 'times': [time], 'final_error': 1e-12 if success else 1e-3,
            'effort': effort, 'crossings': 1 if success else -1,
            'max_hitch': 1.0 if success else math.nan, 'detail': {}}


def _fake_rows() -> list[dict]:
    rows = []
    for n in (1, 2):
        for k in range(2):
            name = f'n{n}-{k:02d}'
            rows.append(_fake_row(name, 'random', n, 'gentle', time=0.01, effort=20.0))
            rows.append(_fake_row(name, 'random', n, 'minimal', time=0.001, effort=50.0))
            rows.append(_fake_row(name, 'random', n, 'baseline', time=1.0, effort=10.0))
    # One failure of ours (planner error) and one of the baseline (did not converge).
    rows.append(_fake_row('n2-02', 'random', 2, 'gentle', success=False, returned=False,
                          time=10.0, effort=math.nan, reason='planner error | no chart'))
    rows.append(_fake_row('n2-02', 'random', 2, 'minimal', time=0.002, effort=40.0))
    rows.append(_fake_row('n2-02', 'random', 2, 'baseline', success=False, returned=False,
                          reason='IPOPT: Maximum_Iterations_Exceeded'))
    for method in compare.METHODS:
        rows.append(_fake_row('figure1', 'figure', 2, method))
    return rows


def test_summary_ratios_use_cases_where_both_returned() -> None:
    """Per-case ratios baseline/ours and ours/baseline, medians over paired cases."""
    summary = compare.summarise([r for r in _fake_rows() if r['n'] == 2
                                 and r['kind'] == 'random'])
    assert summary['cases'] == 3
    assert summary['gentle']['successes'] == 2 and summary['gentle']['total'] == 3
    assert summary['ratio_gentle'] == pytest.approx(100.0)
    assert summary['ratio_minimal'] == pytest.approx(1000.0)
    assert summary['effort_gentle'] == pytest.approx(2.0)
    assert summary['pairs_gentle'] == 2 and summary['pairs_minimal'] == 2
    assert summary['solved_effort_gentle'] == pytest.approx(2.0)
    assert summary['solved_pairs_gentle'] == 2


def test_the_solved_effort_ratio_leaves_out_a_baseline_that_missed_the_goal() -> None:
    rows = [_fake_row('n3-00', 'random', 3, 'gentle', effort=60.0),
            _fake_row('n3-00', 'random', 3, 'baseline', effort=10.0),
            _fake_row('n3-01', 'random', 3, 'gentle', effort=300.0),
            # returned, but 1e-3 from the goal: its small effort is not a solution's
            _fake_row('n3-01', 'random', 3, 'baseline', success=False, effort=1.0)]
    summary = compare.summarise(rows)
    assert summary['effort_gentle'] == pytest.approx((6.0 + 300.0) / 2)
    assert summary['pairs_gentle'] == 2
    assert summary['solved_effort_gentle'] == pytest.approx(6.0)
    assert summary['solved_pairs_gentle'] == 1


def test_table_builder_on_fake_rows() -> None:
    """The markdown has the targets, one row per n plus 'all', the figures and failures."""
    machine = {'arch': 'x86_64', 'cpu': 'Test CPU', 'cores': 2, 'python': '3.11',
               'load_at_start': '0.00'}
    table = compare.build_table(_fake_rows(), machine, {'random cases per n': 2})
    lines = table.splitlines()
    assert lines[0].startswith('# ')
    assert 'Machine: `x86_64`, Test CPU, 2 cores' in table
    # The targets are printed next to the measured values with a verdict.
    prefix = '| median time ratio baseline/gentle'
    target = next(line for line in lines if line.startswith(prefix))
    assert f'≥ {compare.TARGETS["ratio_gentle"]:g}' in target and '| 100 |' in target \
        and 'met' in target
    success = next(line for line in lines if line.startswith('| our success rate'))
    assert 'MISSED' in success
    effort = next(line for line in lines if line.startswith('| median effort'))
    assert '| 2 |' in effort and 'met' in effort
    # Per-n rows (random cases only) and the aggregate.
    per_n = [line for line in lines if line.startswith('| 1 | 2 |')
             or line.startswith('| 2 | 3 |') or line.startswith('| all | 5 |')]
    assert len(per_n) == 3
    assert '2/3 (67%)' in per_n[1]
    # Figure rows, and failures with their reasons ('|' escaped so the table holds).
    assert sum(line.startswith('| figure1 |') for line in lines) == 3
    assert '## Failures (2)' in table
    assert 'planner error / no chart' in table
    assert 'Maximum_Iterations_Exceeded' in table
    # Every table line has the column count of its header.
    for block in table.split('\n\n'):
        rows = [line for line in block.splitlines() if line.startswith('|')]
        if rows:
            assert len({line.count('|') - line.count('\\|') for line in rows}) == 1, block


def test_path_metrics() -> None:
    """Sign changes of cos(hitch) with a band at the locus, and the largest |hitch|."""
    t = np.linspace(0.0, 1.0, 101)
    hitch = 0.5 + 1.5 * t              # crosses pi/2 once, ends at 2.0
    zeta = np.stack([t, t, 0 * t, hitch, hitch + 0.1], axis=1)
    assert compare.sign_changes(zeta) == 1
    assert compare.max_hitch_angle(zeta) == pytest.approx(2.0)
    # Starting exactly on the locus and leaving it is not a crossing.
    on_locus = np.stack([t, t, 0 * t, math.pi / 2 + 0.3 * t], axis=1)
    assert compare.sign_changes(on_locus) == 0
    assert compare.final_error([0, 0, 2 * math.pi, 0], [0, 0, 0, 1e-7]) == pytest.approx(
        1e-7, abs=1e-12)
