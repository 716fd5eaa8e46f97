"""Time the minimal-plan solver and the exact quadrature.

Run from the repository root::

    python bench/bench_solver.py [--calls 200]

For each pattern, goals are made reachable by construction (random minimal controls
with |b0| ≥ 0.5 from a random start), so every call returns a plan; the median and
95th percentile wall time per call of the minimal solve and the time of one exact end
point with its Jacobian are printed and written to ``bench/results/bench_solver.json``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from trailer_planner_ros.core.quadrature import (PolynomialControls, endpoint,  # noqa: E402
                                                 endpoint_map)
from trailer_planner_ros.core.solver import minimal_structure, solve_minimal  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import report  # noqa: E402  (bench/report.py)

CASES = [
    (False, False),                     # n = 2, linear
    (False, True),                      # n = 2, quadratic (paper §5)
    (True, True, False),                # n = 3, quadratic
    (True, True, True),                 # n = 3, Newton (quadratic + cubic)
    (False,) * 5,                       # n = 5, linear
    (True, True, False, False, False),  # n = 5, quadratic
    (True, True, True, False, False),   # n = 5, Newton
]


def goals(flags: tuple, count: int, seed: int = 0) -> list:
    """Return ``count`` (p, q) pairs with q reachable from p by minimal controls."""
    rng = np.random.default_rng(seed)
    dim = len(flags) + 3
    out = []
    for _ in range(count):
        p = rng.normal(size=dim)
        b0 = rng.choice([-1.0, 1.0]) * rng.uniform(0.5, 1.5)
        controls = PolynomialControls(0.5 * rng.normal(size=dim - 1), [b0])
        out.append((p, endpoint(flags, p, controls)))
    return out


def main() -> None:
    """Print the timing table and write it with its report."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--calls', type=int, default=200)
    parser.add_argument('--out', default=str(report.RESULTS / 'bench_solver.json'))
    args = parser.parse_args()
    machine = report.machine()
    rows = []
    for flags in CASES:
        pairs = goals(flags, args.calls)
        solve_minimal(flags, *pairs[0])           # warm the caches
        times, solved = [], 0
        for p, q in pairs:
            start = time.perf_counter()
            try:
                solve_minimal(flags, p, q)
                solved += 1
            except ValueError:
                pass
            times.append(time.perf_counter() - start)
        emap = endpoint_map(flags, len(flags) + 1, 0)
        p, _ = pairs[0]
        c1, c2 = np.ones(len(flags) + 2), np.array([0.7])
        start = time.perf_counter()
        for _ in range(200):
            emap.endpoint_jacobian(p, c1, c2, 1)
        jac_time = (time.perf_counter() - start) / 200
        name = ''.join('S' if s else 'R' for s in flags)
        rows.append([name, len(flags), minimal_structure(flags).method,
                     f'{np.median(times) * 1e3:.3f} ms',
                     f'{np.percentile(times, 95) * 1e3:.2f} ms', f'{jac_time * 1e6:.1f} µs',
                     f'{solved}/{len(pairs)}'])
    tables = [report.table(
        f'Minimal solve per joint pattern (R regular, S singular), {args.calls} reachable '
        'goals each',
        ['joints', 'n', 'method', 'solve median', 'solve p95', 'end point + Jacobian',
         'solved'], rows)]
    print(report.markdown(tables))
    report.write_result(args.out, {}, report.make_report(
        'Minimal-plan solver and exact quadrature', report.command('bench/bench_solver.py'),
        report.description(__doc__), tables, [], machine))


if __name__ == '__main__':
    main()
