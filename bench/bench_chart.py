"""Benchmark of the Kumpera–Ruiz chart: construction and evaluation times.

Run: ``python bench/bench_chart.py`` (writes ``bench/results/bench_chart.json``).
Construction is timed on a fresh cache for each (n, pattern) — the first use, which is
what a planner pays once per pattern — for the main evaluation function (φ, ν, η, μ,
ψ) and separately for the lazily built exact derivatives (Jacobian Dφ and
∂(ν, η, μ)/∂ζ, used by the tests and the gentle mode). Evaluation: φ + feedback at one
point and at 10⁴ points, ψ likewise (medians). Working set: φ + feedback of the
pattern R, S, R, … for n = 2..5 at the sizes of the gentle optimiser's passes (176 real
points, and 4 × 176 complex points for its complex-step derivatives) and at 10⁴ points,
as compiled (each intermediate released after its last use, ``expr.release_dead``) and
with the same assignments keeping every intermediate to the end (``release=False``);
the two are timed in turn and their ratio is the median of seven pairs.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
import timeit

# Construction is timed from scratch: no compiled formulas from the disk cache.
os.environ['TRAILER_PLANNER_CACHE'] = 'off'

import numpy as np  # noqa: E402

from trailer_planner_ros.core import Chart, Pattern  # noqa: E402
from trailer_planner_ros.core.chart import _atom_names, _chart_graph, chart_functions  # noqa: E402
from trailer_planner_ros.core.expr import compile_source, graph_source  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import report  # noqa: E402  (bench/report.py)


def alternating(n: int) -> Pattern:
    """Return the pattern R, S, R, S, … (singular joints every other one)."""
    return Pattern('tan', tuple(i % 2 == 1 for i in range(n)))


def base_point(pattern: Pattern) -> np.ndarray:
    """Return a base point whose paper pattern is ``pattern``."""
    hitches = [math.pi / 2 if s else 0.3 for s in pattern.singular]
    return np.array([0.1, -0.2, 0.2] + list(0.2 + np.cumsum(hitches)))


def median_time(function, number: int, repeat: int = 7) -> float:
    """Return the median over ``repeat`` runs of the mean time of ``number`` calls, in s."""
    return float(np.median(timeit.repeat(function, number=number, repeat=repeat)) / number)


def working_set_row(n: int) -> list:
    """Time φ + feedback with intermediates released and kept; one table row for n."""
    pattern = alternating(n)
    graph, outputs, _ = _chart_graph(pattern)
    sources = [graph_source(graph, _atom_names(n), outputs, 'core', release=release)
               for release in (True, False)]
    released, kept = (compile_source(source, 'core') for source, _ in sources)
    size = sources[0][1]
    rng = np.random.default_rng(n)
    row: list = [n, pattern, size]
    for count, kind in ((176, float), (4 * 176, complex), (10_000, float)):
        angles = rng.uniform(-1.2, 1.2, size=(n + 1, count)).astype(kind)
        atoms = [np.sin(angles[0]), np.cos(angles[0])] + [np.sin(a) for a in angles[1:]] \
            + [np.cos(a) for a in angles[1:]]
        number = max(1, 2000 // count)
        pairs = [(timeit.timeit(lambda: released(*atoms), number=number),
                  timeit.timeit(lambda: kept(*atoms), number=number)) for _ in range(7)]
        time_released = float(np.median([a for a, _ in pairs])) / number
        ratio = float(np.median([a / b for a, b in pairs]))
        row.append(f'{time_released * 1e3:.3f} ms ({ratio:.2f})')
    return row


def main() -> None:
    """Print the construction and evaluation tables and write them with their report."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--max-trailers', type=int, default=8)
    parser.add_argument('--derivatives-up-to', type=int, default=6,
                        help='largest n whose exact derivatives are built (slow beyond 6)')
    parser.add_argument('--out', default=str(report.RESULTS / 'bench_chart.json'))
    args = parser.parse_args()
    machine = report.machine()
    print(f'machine: {machine}')
    construction = []
    for n in range(1, args.max_trailers + 1):
        pattern = alternating(n)
        chart_functions.cache_clear()
        started = time.perf_counter()
        functions = chart_functions(pattern)
        Chart(base_point(pattern), pattern)
        build = time.perf_counter() - started
        if n <= args.derivatives_up_to:
            started = time.perf_counter()
            functions.theta_derivatives()
            derivs = f'{time.perf_counter() - started:.3f} s'
        else:
            derivs = 'not built'
        construction.append([n, pattern, functions.graph_size, f'{build:.3f} s', derivs])
        print(f'n = {n}: {build:.3f} s, derivatives {derivs}', flush=True)
    evaluation = []
    rng = np.random.default_rng(0)
    for n in (2, 5):
        pattern = alternating(n)
        chart = Chart(base_point(pattern), pattern)
        z = chart.base + 0.01
        x = chart.phi(z)
        batch = chart.psi(chart.phi(z) + rng.normal(scale=0.1, size=(10_000, n + 3)))
        xs = chart.phi(batch)
        one = median_time(lambda: chart.phi_and_feedback(z), 2000)
        many = median_time(lambda: chart.phi_and_feedback(batch), 5)
        psi_one = median_time(lambda: chart.psi(x), 2000)
        psi_many = median_time(lambda: chart.psi(xs), 5)
        evaluation.append([n, pattern, f'{one * 1e6:.1f} µs', f'{many * 1e3:.2f} ms',
                           f'{psi_one * 1e6:.1f} µs', f'{psi_many * 1e3:.2f} ms'])
    working_set = [working_set_row(n) for n in (2, 3, 4, 5)]
    tables = [
        report.table('Construction on first use of a pattern (φ, ψ, feedback) and of its '
                     'exact derivatives',
                     ['n', 'pattern', 'graph nodes', 'construction (first use)', 'derivatives'],
                     construction),
        report.table('Evaluation, medians (targets: one point for n = 2 ≤ 50 µs, 10⁴ points '
                     '≤ 10 ms)',
                     ['n', 'pattern', 'φ+feedback, 1 point', 'φ+feedback, 10⁴ points',
                      'ψ, 1 point', 'ψ, 10⁴ points'], evaluation),
        report.table('Working set: φ + feedback as compiled, and (in brackets) its time as a '
                     'ratio to the same assignments keeping every intermediate',
                     ['n', 'pattern', 'assignments', '176 points', '4 × 176 complex points',
                      '10⁴ points'], working_set)]
    print(report.markdown(tables))
    report.write_result(args.out, {}, report.make_report(
        'Kumpera–Ruiz chart: construction and evaluation times',
        report.command('bench/bench_chart.py'), report.description(__doc__), tables,
        ['Target: construction for n ≤ 6 within 1 s (φ, ψ and the feedback; the lazily '
         'built derivatives are listed apart).'], machine))


if __name__ == '__main__':
    main()
