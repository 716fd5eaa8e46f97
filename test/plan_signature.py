"""The bitwise content of a plan, for tests that compare plans made twice."""

from __future__ import annotations

import hashlib

import numpy as np


def plan_signature(result) -> str:
    """Return a digest of everything that defines a plan's motion, to the last bit.

    Every segment's chart (pattern and base), KR start point and controls, timing and
    time warp, and the plan's effort and reason; not the planning time.
    """
    digest = hashlib.sha256()

    def add(*values) -> None:
        for value in values:
            if isinstance(value, (float, int, np.floating)):
                value = np.float64(value)
            if isinstance(value, np.ndarray) or isinstance(value, np.float64):
                digest.update(np.ascontiguousarray(value, dtype=np.float64).tobytes())
            else:
                digest.update(str(value).encode())

    for segment in result.segments:
        trajectory = segment.trajectory
        add(segment.chart.pattern, segment.chart.base, trajectory.start,
            trajectory.controls.vector, segment.t_start, segment.duration,
            segment.reason, segment.method)
        if segment.warp is not None:
            add(segment.warp.tau, segment.warp.s, segment.warp.slope)
    add(result.effort, result.reason, result.closed_loop_gain, result.min_chart_margin)
    return digest.hexdigest()
