"""Zero-order-hold integration of stamped car commands (used by both nodes).

The simulator integrates the true n-trailer with it; the planner uses it to predict
the configuration from the stamp of the latest measurement to the start of the coming
command period, with the commands it has sent (latency compensation). The mathematics
lives in the ROS-free core (:mod:`trailer_planner_ros.core.tracking`, which also runs
the planner's sampled closed loop); this module names it for the nodes.
"""

from __future__ import annotations

from .core.tracking import MAX_STEPS, fast_velocity, integrate_commands, rk4

__all__ = ['fast_velocity', 'rk4', 'integrate_commands', 'MAX_STEPS']
