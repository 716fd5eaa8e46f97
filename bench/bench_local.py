"""Benchmark of local moves next to the singular locus (core.local) against CasADi.

Run: ``python bench/bench_local.py [--cases K] [--trailers 1,2,3,4,5] [--no-casadi]
[--local-share S]``.

Seeded local cases, ``--cases`` per n: the start exactly on a singular pattern (one
hitch at ±π/2, two in every fourth case from n = 2 on; the other hitches in [−0.6, 0.6],
θ0 in [−0.5, 0.5], ξ = 0), the goal 0.1–0.3 away in every coordinate (random signs),
drawn again until one chart holds both (``select_chart``); unit hitch, T = 1 s. Each
case is planned as a user plans it, by :func:`trailer_planner_ros.core.plan` with its
defaults (``duration=1``, the default search budget, whose ``local_share`` of the steps
the local planner :func:`trailer_planner_ros.core.local.plan_local` may use; ``--local-share``
changes that share alone), after a warm-up (``compile_charts(n)`` and one call on the
n's first case). A case counts as planned locally when the plan is the local planner's
(one segment in a turned frame) and at most 3 segments long; where the local planner
finds nothing, the planner's other strategies answer (the straightening route), which
is recorded and not counted. Every plan is re-simulated in closed loop by
:func:`trailer_planner_ros.core.execute`. Measured per case: the strategy, segments,
effort ∫(v1² + v2²) dt at T = 1 s, closed-loop end error (max-norm, m and rad),
planning time (wall and CPU). The baseline, in the same run, is CasADi + IPOPT
multiple shooting (bench/casadi_baseline.py: 50 intervals, RK4 × 4, straight-line warm
start) on the same cases, counted where it converges and its controls reach the goal
within 1e-3 on the true equations; the effort ratio local / baseline is taken on the
cases both plan. Results are printed and written with their report to
``bench/results/bench_local.json``.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import single_thread  # noqa: E402,F401  (before numpy: one BLAS thread per process)

import numpy as np  # noqa: E402

from trailer_planner_ros.core import TrailerPlannerError, execute, plan  # noqa: E402
from trailer_planner_ros.core.budget import DEFAULT_BUDGET, SearchBudget  # noqa: E402
from trailer_planner_ros.core.chart import compile_charts  # noqa: E402
from trailer_planner_ros.core.planner import configuration_error, select_chart  # noqa: E402

import report  # noqa: E402  (bench/report.py)

#: Seed of the cases' random stream (with n and the case index).
SEED = 2500


def local_case(n: int, index: int) -> tuple[np.ndarray, np.ndarray]:
    """Return the seeded local case ``index`` for n trailers (unit model, start at ξ = 0).

    Parameters
    ----------
    n : int
        Trailers, ≥ 1.
    index : int
        Case number; every fourth (index % 4 == 3) has two singular joints when n ≥ 2.

    Returns
    -------
    start, goal : numpy.ndarray, shape (n + 3,)
    """
    rng = np.random.default_rng([SEED, n, index])
    two = n >= 2 and index % 4 == 3
    while True:
        start = np.zeros(n + 3)
        start[2] = rng.uniform(-0.5, 0.5)
        hitch = rng.uniform(-0.6, 0.6, n)
        for joint in rng.choice(n, size=2 if two else 1, replace=False):
            hitch[joint] = rng.choice([-1.0, 1.0]) * math.pi / 2
        start[3:] = start[2] + np.cumsum(hitch)
        goal = start + rng.choice([-1.0, 1.0], n + 3) * rng.uniform(0.1, 0.3, n + 3)
        if select_chart(start, goal) is not None:
            return start, goal


def _run_local(start: np.ndarray, goal: np.ndarray, budget: SearchBudget) -> dict:
    """Plan one case with ``plan``; return its record (wall and CPU time of the call)."""
    wall, cpu = time.perf_counter(), time.process_time()
    try:
        planned = plan(start, goal, duration=1.0, budget=budget)
    except TrailerPlannerError as exc:
        planned, error = None, f'{type(exc).__name__}: {exc}'
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    record: dict = {'wall': wall, 'cpu': cpu, 'planned': False}
    if planned is None:
        record['strategy'] = error[:200]
        return record
    reason = planned.segments[0].reason
    local = reason.startswith('local move')
    final = execute(planned).final
    record.update(planned=local and len(planned.segments) <= 3,
                  strategy=reason[:160], segments=len(planned.segments),
                  effort=planned.effort, end_error=planned.predicted_final_error,
                  closed_loop=configuration_error(final, planned.goal),
                  margin=planned.min_chart_margin, gain=planned.closed_loop_gain)
    return record


def _run_casadi(baseline, start: np.ndarray, goal: np.ndarray) -> dict:
    """Solve one case with the CasADi baseline; its record."""
    from casadi_baseline import simulate_open_loop
    solved = baseline.solve(start, goal)
    final = simulate_open_loop(start, solved.times, solved.v1, solved.v2).final
    miss = configuration_error(final, goal)
    fold = float(np.max(np.abs(np.diff(solved.nodes[:, 2:], axis=1))))
    return {'converged': solved.converged, 'effort': solved.effort, 'miss': miss,
            'reached': bool(solved.converged and miss <= 1e-3), 'time': solved.solve_time,
            'max_hitch': fold}


def _median(values) -> float:
    values = [v for v in values if math.isfinite(v)]
    return float(np.median(values)) if values else math.nan


def _fmt(value: float, digits: int = 3) -> str:
    return '–' if not math.isfinite(value) else f'{value:.{digits}g}'


def main() -> None:
    """Run the cases, print the tables and write bench/results/bench_local.json."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--cases', type=int, default=20)
    parser.add_argument('--trailers', default='1,2,3,4,5')
    parser.add_argument('--no-casadi', action='store_true')
    parser.add_argument('--local-share', type=float, default=DEFAULT_BUDGET.local_share,
                        help='the budget share of the local planner (default: the planner\'s)')
    parser.add_argument('--out', default=str(report.RESULTS / 'bench_local.json'))
    args = parser.parse_args()
    machine = report.machine()
    trailers = [int(item) for item in args.trailers.split(',')]
    budget = dataclasses.replace(DEFAULT_BUDGET, local_share=args.local_share)
    casadi_note = ''
    make_baseline = None
    if not args.no_casadi:
        try:
            from casadi_baseline import MultipleShootingBaseline
            make_baseline = MultipleShootingBaseline
        except ImportError:
            casadi_note = 'casadi is not installed: the baseline columns are empty.'
    data: dict = {'cases': {}}
    rows = []
    for n in trailers:
        cases = [local_case(n, k) for k in range(args.cases)]
        compile_charts(n)  # warm-up: every chart pattern's formulas, once per process
        _run_local(*cases[0], budget)
        baseline = make_baseline(n) if make_baseline else None
        records = []
        for k, (start, goal) in enumerate(cases):
            record = {'start': start.tolist(), 'goal': goal.tolist(),
                      'two_singular': bool(n >= 2 and k % 4 == 3),
                      'local': _run_local(start, goal, budget)}
            if baseline is not None:
                record['casadi'] = _run_casadi(baseline, start, goal)
            records.append(record)
            local = record['local']
            print(n, k, 'plan', local.get('segments', 0), _fmt(local.get('effort', math.nan), 4),
                  f'{local["wall"]:.2f} s', _fmt(local.get('closed_loop', math.nan), 2),
                  'casadi', _fmt(record.get('casadi', {}).get('effort', math.nan), 4),
                  record.get('casadi', {}).get('reached'), flush=True)
        data['cases'][str(n)] = records
        planned = [r['local'] for r in records if r['local']['planned']]
        routed = [r['local'] for r in records
                  if not r['local']['planned'] and 'segments' in r['local']]
        ratios = [r['local']['effort'] / r['casadi']['effort'] for r in records
                  if r['local']['planned'] and r.get('casadi', {}).get('reached')]
        reached = [r['casadi'] for r in records if r.get('casadi', {}).get('reached')]
        walls = [r['local']['wall'] for r in records]
        cpus = [r['local']['cpu'] for r in records]
        rows.append([
            str(n), f'{len(planned)}/{len(records)}',
            f'{len(routed)} ({_fmt(_median([r["segments"] for r in routed]), 3)})',
            _fmt(max((p['closed_loop'] for p in planned), default=math.nan), 2),
            str(max((p['segments'] for p in planned), default=0)),
            _fmt(_median([p['effort'] for p in planned]), 4),
            f'{len(reached)}/{len(records)}' if baseline is not None else '–',
            _fmt(_median([c['effort'] for c in reached]), 4),
            _fmt(_median(ratios)), _fmt(max(ratios, default=math.nan)),
            f'{_median(walls):.2f}, {float(np.percentile(walls, 95)):.2f}',
            f'{_median(cpus):.2f}',
            _fmt(_median([c['time'] for c in reached]), 3)])
        print(' | '.join(rows[-1]), flush=True)
    columns = ['n', 'planned locally', 'other plans (median segments)', 'closed loop (max)',
               'segments (max)', 'effort (median)', 'CasADi reached', 'CasADi effort (median)',
               'ratio local/CasADi (median)', 'ratio (max)', 'wall s (median, p95)',
               'CPU s (median)', 'CasADi s (median)']
    tables = [report.table(f'{args.cases} local cases per n (T = 1 s, unit hitch)', columns,
                           rows)]
    print(report.markdown(tables))
    notes = ['Targets (issue): 100 % planned, closed loop ≤ 1e-8, ≤ 3 segments, median '
             'effort ≤ 2 × the baseline, warm time ≤ 0.5 s for n ≤ 3 and ≤ 2 s for n = 4, 5.',
             'Times are wall and CPU seconds of plan() per case (the other strategies '
             'included where the local planner finds nothing), warm (chart formulas '
             'compiled first), on a machine shared with other work (see the load average).',
             f'Budget: the default, local_share = {args.local_share:g} of its '
             f'{budget.steps} steps. Closed loop, segments, effort and ratios are of the '
             'cases planned locally; the records of the other plans are in the results.']
    if casadi_note:
        notes.append(casadi_note)
    report.write_result(args.out, data, report.make_report(
        'Local moves next to the singular locus', report.command('bench/bench_local.py'),
        report.description(__doc__), tables, notes, machine))


if __name__ == '__main__':
    main()
