"""The bitwise content of a plan, for tests that compare plans made twice."""

from __future__ import annotations


def plan_signature(result) -> str:
    """Return :meth:`Plan.digest` (everything that defines the motion, not the time)."""
    return result.digest()
