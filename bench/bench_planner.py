"""Benchmark of the planner: planning time per n and mode, success and segments.

Run: ``python bench/bench_planner.py [--cases K]``. First the paper's Figures 1 and 2
(one segment each; 20 timed runs in the minimal mode, 5 in the gentle mode, wall and
CPU), then seeded random start/goal pairs: ξ in [−1, 1]², θ0 in [−1, 1], hitch angles
in [−2, 2], every fourth case with a joint exactly on the singular locus at the start
or the goal; T = 1 s, L = 1 m. The
planning time is what :func:`plan` reports (chart + solve + domain check + crossings +
summary) plus sampling at 100 Hz, measured on the successful cases; each case is planned
once to warm the caches, then timed. The tables are printed and written with their
report to ``bench/results/bench_planner_<modes>.json`` (e.g. ``bench_planner_minimal``).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
import warnings

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import single_thread  # noqa: E402,F401  (before numpy: one BLAS thread per process)

import numpy as np  # noqa: E402

from trailer_planner_ros.core import TrailerPlannerError, plan  # noqa: E402

import report  # noqa: E402  (bench/report.py)

_GOAL = [0.0, 1.0, 0.0, math.pi / 4, 3 * math.pi / 4]
#: The paper's Figures 1 and 2 (start, goal); bench_gentle.py times them too.
FIGURES = {
    'figure 1': ([0.0, 0.0, 0.0, 0.0, math.pi / 4], _GOAL),
    'figure 2': ([0.0, 0.0, 0.0, -math.pi / 4, 0.0], _GOAL),
}


def figure_rows(modes: list[str], repeats: int = 20) -> list[list[str]]:
    """Return the planning time rows of the paper's figures (plan + 100 Hz sampling)."""
    rows = []
    for name, (start, goal) in FIGURES.items():
        for mode in modes:
            runs = repeats if mode == 'minimal' else max(3, repeats // 4)
            plan(start, goal, mode=mode, duration=1.0)
            walls, cpus = [], []
            for _ in range(runs):
                began, began_cpu = time.perf_counter(), time.process_time()
                result = plan(start, goal, mode=mode, duration=1.0)
                result.sample(100.0)
                walls.append(time.perf_counter() - began)
                cpus.append(time.process_time() - began_cpu)
            rows.append([name, mode, str(len(result.segments)),
                         f'{1e3 * np.median(walls):.1f} ms', f'{1e3 * min(walls):.1f} ms',
                         f'{1e3 * np.median(cpus):.1f} ms'])
            print(' | '.join(rows[-1]), flush=True)
    return rows


def random_case(rng: np.random.Generator, n: int, singular: bool) -> tuple:
    """Draw a random start/goal pair; with ``singular`` one joint is at ±π/2 at one end."""
    def configuration(on_locus: int | None) -> np.ndarray:
        xy = rng.uniform(-1.0, 1.0, 2)
        theta0 = rng.uniform(-1.0, 1.0)
        hitch = rng.uniform(-2.0, 2.0, n)
        if on_locus is not None:
            hitch[on_locus] = rng.choice([-1.0, 1.0]) * math.pi / 2
        return np.concatenate([xy, [theta0], theta0 + np.cumsum(hitch)])

    joint = int(rng.integers(n)) if singular and n > 0 else None
    at_start = bool(rng.integers(2))
    start = configuration(joint if at_start else None)
    goal = configuration(None if at_start else joint)
    return start, goal


def main() -> None:
    """Print planning-time and success tables and write them with their report."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--cases', type=int, default=20, help='cases per n and mode')
    parser.add_argument('--max-trailers', type=int, default=5)
    parser.add_argument('--modes', default='minimal,gentle')
    parser.add_argument('--out', default=None,
                        help='result file (default bench/results/bench_planner_<modes>.json)')
    args = parser.parse_args()
    warnings.filterwarnings('ignore')
    modes = args.modes.split(',')
    machine = report.machine()
    print(f'machine: {machine}; {args.cases} cases per row, T = 1 s')
    figures = figure_rows(modes)
    randoms = []
    for mode in modes:
        for n in range(1, args.max_trailers + 1):
            rng = np.random.default_rng(1000 + n)
            times, segments, ok = [], [], 0
            for k in range(args.cases):
                start, goal = random_case(rng, n, k % 4 == 0)
                try:
                    plan(start, goal, mode=mode, duration=1.0, time_limit=10.0)
                    started = time.perf_counter()
                    result = plan(start, goal, mode=mode, duration=1.0, time_limit=10.0)
                    result.sample(100.0)
                    times.append(time.perf_counter() - started)
                    segments.append(len(result.segments))
                    ok += 1
                except TrailerPlannerError:
                    continue
            if times:
                randoms.append([mode, n, f'{ok}/{args.cases}', f'{1e3 * np.median(times):.1f} ms',
                                f'{1e3 * np.percentile(times, 95):.1f} ms',
                                f'{int(np.median(segments))}, {max(segments)}'])
            else:
                randoms.append([mode, n, f'0/{args.cases}', '–', '–', '–'])
            print(' | '.join(map(str, randoms[-1])), flush=True)
    tables = [
        report.table("The paper's figures, one segment each (plan + 100 Hz sampling)",
                     ['case', 'mode', 'segments', 'wall median', 'wall min', 'CPU median'],
                     figures),
        report.table(f'Random start/goal pairs, {args.cases} per n (T = 1 s, time limit 10 s)',
                     ['mode', 'n', 'success', 'median time', 'p95 time',
                      'segments (median, max)'], randoms)]
    print(report.markdown(tables))
    out = args.out or str(report.RESULTS / f'bench_planner_{"_".join(modes)}.json')
    report.write_result(out, {}, report.make_report(
        'Planner: planning time per n and mode', report.command('bench/bench_planner.py'),
        report.description(__doc__), tables,
        ['Targets: minimal n = 2 ≤ 1 ms, n = 3 ≤ 3 ms, n = 5 ≤ 20 ms; gentle n = 2 ≤ 10 ms, '
         'n = 4 ≤ 50 ms.'], machine))


if __name__ == '__main__':
    main()
