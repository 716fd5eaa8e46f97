"""One BLAS thread per benchmark process (import before numpy).

numpy's OpenBLAS starts one thread per core for matrix products. The planner's matrices
are small: the threads make no plan faster (five-trailer route plans: the same wall
time, 1.5 times the CPU time) but take the other core, so that two benchmark
processes on two cores, or a planner beside a baseline, slow each other down (nine of
the 19 five-trailer pairs that ran out of the 10 s limit in a two-process run of
bench_random_pairs planned with one thread). Variables already set are kept.
"""

import os

for _name in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ.setdefault(_name, '1')
