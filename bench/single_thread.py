"""One BLAS thread per benchmark process (import before numpy).

numpy's OpenBLAS starts one thread per core for matrix products. The planner's matrices
are small: the threads make no plan faster but take the other core, so that two
benchmark processes on two cores, or a planner beside a baseline, slow each other down
(docs/tuning.md). Variables already set are kept. The planning worker gets the same variables
(``trailer_planner_ros.planning_process.WORKER_ENVIRONMENT``; importing it here would
import numpy first).
"""

import os

for _name in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ.setdefault(_name, '1')
