"""Benchmark of gentle plans: effort and planning time, figures and random cases.

Run: ``python bench/bench_gentle.py [--cases K] [--max-trailers N] [--repeat R]``.

* **Figures.** The paper's Figure 1 and Figure 2 (n = 2, L = 1, T = 1): effort of the
  minimal and of the gentle plan, the gentle plan's chart margin and its planning time
  (median and p95 over ``--repeat`` runs, caches warm).
* **Random cases.** Seeded start/goal pairs as in ``bench_planner.py``: ξ in [−1, 1]²,
  θ0 in [−1, 1], hitch angles in [−2, 2], every fourth case with a joint exactly on the
  singular locus (±π/2) at the start or the goal; T = 1 s, L = 1 m. Per n: how many
  cases each mode plans, the gentle/minimal effort ratio where both plan, the cases
  where gentle is worse than minimal, and the median / p95 planning time of
  :func:`plan` in gentle mode and of the gentle optimisation alone
  (:func:`.gentle.gentle_controls`, timed by wrapping the planner's reference to it).

Times are wall time and CPU time (``time.process_time``) of the process; on a shared,
loaded machine the CPU time is the meaningful one. ``plan`` runs with a 30 s time
limit so that results do not depend on the machine's load. The tables are printed and
written with their report to ``bench/results/bench_gentle.json``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import single_thread  # noqa: E402,F401  (before numpy: one BLAS thread per process)

import numpy as np  # noqa: E402

from trailer_planner_ros.core import TrailerPlannerError, plan  # noqa: E402
from trailer_planner_ros.core import one_chart  # noqa: E402

from bench_planner import FIGURES, random_case  # noqa: E402  (the same cases)
import report  # noqa: E402  (bench/report.py)

#: Wall and CPU seconds spent inside gentle_controls during the current plan() call.
_GENTLE_TIME = [0.0, 0.0]


def _timed_gentle(function):
    """Wrap gentle_controls so that its wall and CPU time add to ``_GENTLE_TIME``."""
    def wrapper(*args, **kwargs):
        started, cpu = time.perf_counter(), time.process_time()
        try:
            return function(*args, **kwargs)
        finally:
            _GENTLE_TIME[0] += time.perf_counter() - started
            _GENTLE_TIME[1] += time.process_time() - cpu
    return wrapper


def timed_plan(start, goal, mode: str, repeat: int = 1):
    """Plan ``repeat`` + 1 times (the first warms caches); the plan and the timings.

    Returns (plan or None, list of plan() wall times, list of plan() CPU times, list
    of gentle_controls CPU times).
    """
    result = None
    times, cpu_times, gentle_times = [], [], []
    for k in range(repeat + 1):
        _GENTLE_TIME[:] = [0.0, 0.0]
        started, cpu = time.perf_counter(), time.process_time()
        try:
            result = plan(start, goal, mode=mode, duration=1.0, time_limit=30.0)
        except TrailerPlannerError:
            return None, [], [], []
        if k:
            times.append(time.perf_counter() - started)
            cpu_times.append(time.process_time() - cpu)
            gentle_times.append(_GENTLE_TIME[1])
    return result, times, cpu_times, gentle_times


def _ms(values: list[float], q: float) -> str:
    return f'{1e3 * float(np.percentile(values, q)):.1f} ms' if values else '–'


def main() -> None:
    """Print the figure table and the random-case table and write them with their report."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--cases', type=int, default=12, help='random cases per n')
    parser.add_argument('--max-trailers', type=int, default=4)
    parser.add_argument('--repeat', type=int, default=5, help='timed runs per figure')
    parser.add_argument('--out', default=str(report.RESULTS / 'bench_gentle.json'))
    args = parser.parse_args()
    warnings.filterwarnings('ignore')
    one_chart.gentle_controls = _timed_gentle(one_chart.gentle_controls)
    machine = report.machine()
    print(f'machine: {machine}; T = 1 s, L = 1 m')

    # Figures: effort and time, gentle against minimal.
    figures = []
    for name, (start, goal) in FIGURES.items():
        minimal = timed_plan(start, goal, 'minimal')[0]
        gentle, times, cpu, gentle_cpu = timed_plan(start, goal, 'gentle', args.repeat)
        low = f'{minimal.effort:.1f}' if minimal is not None else 'fails'
        if gentle is None:
            figures.append([name, low, 'fails', '–', '–', '–', '–'])
        else:
            figures.append([name, low, f'{gentle.effort:.1f}', f'{gentle.min_chart_margin:.3f}',
                            _ms(times, 50), f'{_ms(cpu, 50)}, {_ms(cpu, 95)}',
                            _ms(gentle_cpu, 50)])
        print(' | '.join(figures[-1]), flush=True)

    # Random cases per n.
    randoms = []
    for n in range(1, args.max_trailers + 1):
        rng = np.random.default_rng(1000 + n)
        ratios, times, cpu, gentle_cpu = [], [], [], []
        planned = {'minimal': 0, 'gentle': 0}
        worse = 0
        for k in range(args.cases):
            start, goal = random_case(rng, n, k % 4 == 0)
            minimal = timed_plan(start, goal, 'minimal')[0]
            gentle, run_times, run_cpu, run_gentle = timed_plan(start, goal, 'gentle')
            planned['minimal'] += minimal is not None
            planned['gentle'] += gentle is not None
            times += run_times
            cpu += run_cpu
            gentle_cpu += run_gentle
            if minimal is not None and gentle is not None:
                ratios.append(gentle.effort / minimal.effort)
                worse += gentle.effort > minimal.effort * (1.0 + 1e-9)
        ratio = (f'{np.median(ratios):.3g}, {np.max(ratios):.3g}' if ratios else '–')
        randoms.append([n, f'{planned["minimal"]}/{args.cases}',
                        f'{planned["gentle"]}/{args.cases}', ratio, worse, _ms(times, 50),
                        f'{_ms(cpu, 50)}, {_ms(cpu, 95)}',
                        f'{_ms(gentle_cpu, 50)}, {_ms(gentle_cpu, 95)}'])
        print(' | '.join(map(str, randoms[-1])), flush=True)
    tables = [
        report.table("The paper's figures (n = 2, T = 1 s): effort ∫(v1² + v2²) dt and "
                     'planning time',
                     ['case', 'minimal effort', 'gentle effort', 'gentle margin', 'wall median',
                      'CPU median, p95', 'gentle_controls CPU median'], figures),
        report.table(f'{args.cases} random cases per n (time limit 30 s)',
                     ['n', 'minimal plans', 'gentle plans',
                      'effort ratio gentle/minimal (median, max)', 'gentle worse',
                      'wall median', 'CPU median, p95', 'gentle_controls CPU median, p95'],
                     randoms)]
    print(report.markdown(tables))
    report.write_result(args.out, {}, report.make_report(
        'Gentle plans: effort and planning time', report.command('bench/bench_gentle.py'),
        report.description(__doc__), tables,
        ['Times: wall and CPU of plan(), CPU of gentle_controls (the CPU times do not '
         'depend on the load of a shared machine).',
         "Targets: the figures' effort within 3 times an unconstrained optimiser's (95 and "
         '92, so ≤ 285 and ≤ 276); planning time per figure ≤ 10 ms.'], machine))


if __name__ == '__main__':
    main()
