"""What the search budget's units cost: CPU time per unit of work, by stage and n.

Run: ``python bench/bench_budget.py [--cases 4]``. Plans the paper's Figures 1 and 2
and seeded local cases (goal 0.1–0.3 from the start) for n = 1..5, each once warm, in
the gentle mode without the route (the work metered by the gentle optimiser and the
checks) and in the minimal mode with it (the solver's iterations, the checks and the
route's unmetered motion fits), with an unlimited step budget, and reports the steps
each plan spent (:attr:`Plan.search_steps`), its CPU time and the CPU time per unit.
Where the default budget's share (:class:`SearchBudget`) would have stopped the stage,
the case is marked. The evidence for ``budget.gentle_step_units``,
``budget.check_units`` and ``SearchBudget.steps`` (docs/tuning.md).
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

import report  # noqa: E402  (bench/report.py)
from trailer_planner_ros.core import DEFAULT_BUDGET, TrailerPlannerError, plan  # noqa: E402

FIGURE_GOAL = [0.0, 1.0, 0.0, math.pi / 4, 3 * math.pi / 4]
FIGURES = {'figure 1': ([0.0, 0.0, 0.0, 0.0, math.pi / 4], FIGURE_GOAL),
           'figure 2': ([0.0, 0.0, 0.0, -math.pi / 4, 0.0], FIGURE_GOAL)}


def local_cases(count: int) -> dict:
    """Return seeded local cases: small hitch angles, goal 0.1–0.3 away in every value."""
    out = {}
    for n in range(1, 6):
        rng = np.random.default_rng(300 + n)
        for k in range(count):
            start = np.concatenate([[0.0, 0.0, 0.0], np.cumsum(rng.uniform(-0.3, 0.3, n))])
            step = rng.uniform(0.1, 0.3, n + 3) * rng.choice([-1.0, 1.0], n + 3)
            out[f'n{n}-{k}'] = (start.tolist(), (start + step).tolist())
    return out


def row(name: str, start: list, goal: list, mode: str, route: bool) -> list:
    """Plan one case warm with an unlimited budget; return its table row."""
    unlimited = dataclasses.replace(DEFAULT_BUDGET, steps=10**9)
    n = len(start) - 3
    try:
        plan(start, goal, mode=mode, duration=1.0, route=route, budget=unlimited,
             time_limit=math.inf)
        began = time.process_time()
        result = plan(start, goal, mode=mode, duration=1.0, route=route, budget=unlimited,
                      time_limit=math.inf)
        cpu = time.process_time() - began
    except TrailerPlannerError as error:
        return [name, mode, str(n), '–', '–', '–', type(error).__name__]
    steps = result.search_steps
    share = DEFAULT_BUDGET.chain_steps(n) if route else DEFAULT_BUDGET.steps
    note = 'over the default share' if steps > share else ''
    per_unit = f'{1e3 * cpu / steps:.3f}' if steps else '–'
    return [name, mode, str(n), str(steps), f'{cpu:.2f}', per_unit, note]


def main() -> int:
    """Run the cases and write the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--cases', type=int, default=4, help='local cases per n')
    parser.add_argument('--out', default=os.path.join(os.path.dirname(__file__), 'results',
                                                      'bench_budget.json'))
    args = parser.parse_args()
    machine = report.machine()
    cases = dict(FIGURES, **local_cases(args.cases))
    rows = []
    for name, (start, goal) in cases.items():
        for mode, route in (('gentle', False), ('minimal', True)):
            rows.append(row(name, start, goal, mode, route))
            print(' | '.join(rows[-1]), flush=True)
    columns = ['case', 'mode', 'n', 'steps', 'CPU s', 'ms per unit', 'note']
    tables = [{'caption': 'Steps spent and CPU time per case (warm, unlimited budget; '
                          'gentle without the route, minimal with it)',
               'columns': columns, 'rows': rows}]
    report.write_result(args.out, {'rows': rows}, report.make_report(
        'Cost of the search budget\'s units', report.command('bench/bench_budget.py'),
        report.description(__doc__), tables, [], machine))
    return 0


if __name__ == '__main__':
    sys.exit(main())
