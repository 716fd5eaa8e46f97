"""Reliability under load, full size: 1 kHz configurations, sequential and concurrent plans.

In one process (planner, simulator and clients in one Context, as in
``test/test_reliability.py``, which runs the same measurements scaled for CI):

* configuration at 1 kHz for ``--seconds`` s while executing: cmd_vel period
  (receipt times, wall clock) p50/p99/max and RSS before/after;
* ``--calls`` sequential ``~/plan`` calls (each followed by ``~/cancel``): RSS after
  a warm-up of 20 calls and at the end, and their ratio;
* ``--clients`` concurrent clients calling ``~/plan``: answered/total, latency
  median/p95.

Prints a markdown table and writes it with its report to
``bench/results/bench_load.json``. Run it under ``scripts/ros_env.sh``:
``bash -c '. scripts/ros_env.sh && .venv/bin/python bench/bench_load.py'``.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys
import time

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / 'test'))
sys.path.insert(0, str(ROOT / 'bench'))

from conftest import Harness, wait_until  # noqa: E402  (sets the ROS environment)
import numpy as np  # noqa: E402
from geometry_msgs.msg import TwistStamped  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
import test_reliability as tr  # noqa: E402

import report  # noqa: E402,I100  (bench/report.py)


def bench_flood(seconds: float) -> list:
    """Return table rows for the configuration flood while executing."""
    from trailer_planner_ros.planner_node import TrailerPlannerNode
    from trailer_planner_ros.simulator_node import TrailerSimulatorNode
    h = Harness()
    try:
        ns = h.namespace
        arrivals: list = []
        h.client.create_subscription(TwistStamped, f'{ns}/cmd_vel',
                                     lambda m: arrivals.append(time.monotonic()), 1000,
                                     callback_group=h.group)
        sim = h.add(TrailerSimulatorNode(namespace=ns, context=h.context,
                                         parameter_overrides=h.overrides(
                                             {'publish_clock': False, 'command_timeout': 2.0})))
        # A long maneuver (about 60 s at max_speed 0.2) so it outlasts the flood.
        node = h.add(TrailerPlannerNode(namespace=ns, context=h.context,
                                        parameter_overrides=h.overrides(
                                            {'goal': [0.3, 0.8, 0.1, 0.3, 0.5],
                                             'stale_timeout': 2.0, 'max_speed': 0.2,
                                             'max_yaw_rate': 0.2})))
        assert wait_until(lambda: node._latest is not None, 10)
        assert h.trigger(f'{ns}/trailer_planner/plan', 60).success
        flood = tr.Flood(h, sim)
        with flood:
            time.sleep(2.0)
            before, n0, s0 = tr.rss_kib(), len(arrivals), flood.sent
            t0 = time.monotonic()
            time.sleep(seconds)
            window = time.monotonic() - t0
            after, sent = tr.rss_kib(), flood.sent - s0
        state = node.state
        gaps = np.diff(arrivals[n0:]) * 1e3
        h.trigger(f'{ns}/trailer_planner/cancel')
    finally:
        h.close()
    return [
        (f'configuration flood, {seconds:g} s', f'{sent / window:.0f} Hz sent'),
        ('cmd_vel period p50 / p99 / max (ms, 100 Hz nominal)',
         f'{np.median(gaps):.1f} / {np.percentile(gaps, 99):.1f} / {gaps.max():.1f}'),
        ('cmd_vel rate (Hz)', f'{len(gaps) / window:.1f}'),
        ('RSS before / after flood (MiB)', f'{before / 1024:.1f} / {after / 1024:.1f}'),
        ('planner state after flood', state),
    ]


def bench_sequential(calls: int) -> list:
    """Return table rows for ``calls`` sequential ``~/plan`` calls."""
    h = Harness()
    try:
        ns = h.namespace
        node = tr.planner(h, dict(tr.QUIET, goal=[0.1, 0.0, 0.0, 0.0, 0.0]))
        plan = h.client.create_client(Trigger, f'{ns}/trailer_planner/plan')
        cancel = h.client.create_client(Trigger, f'{ns}/trailer_planner/cancel')
        failures = 0
        with tr.Feeder(h, tr.START):
            assert wait_until(lambda: node._latest is not None, 10)
            for i in range(calls):
                if i == 20:
                    before, counts = tr.rss_kib(), tr.node_counts(node)
                goal = [0.1 + 0.001 * (i % 50), 0.0, 0.0, 0.0, 0.0]
                node.set_parameters([Parameter('goal', value=goal)])
                failures += not h.call(plan, Trigger.Request(), 60).success
                h.call(cancel, Trigger.Request(), 60)
            after = tr.rss_kib()
        same = tr.node_counts(node) == counts
        pending = len(plan._pending_requests) + len(cancel._pending_requests)
    finally:
        h.close()
    return [
        (f'{calls} sequential ~/plan: failures', str(failures)),
        ('RSS after 20 / after all (MiB), ratio',
         f'{before / 1024:.1f} / {after / 1024:.1f}, {after / before:.3f}'),
        ('entity counts unchanged, pending futures', f'{same}, {pending}'),
    ]


def bench_concurrent(clients: int) -> list:
    """Return table rows for ``clients`` concurrent ``~/plan`` callers."""
    h = Harness()
    try:
        ns = h.namespace
        node = tr.planner(h, dict(tr.QUIET, goal=[0.2, 0.0, 0.0, 0.0, 0.0]))
        peers = [h.add(Node(f'peer_{i}', namespace=ns, context=h.context))
                 for i in range(clients)]
        services = [p.create_client(Trigger, f'{ns}/trailer_planner/plan') for p in peers]
        with tr.Feeder(h, tr.START):
            assert wait_until(lambda: node._latest is not None, 10)
            for s in services:
                assert s.wait_for_service(timeout_sec=10)
            t0 = time.monotonic()
            done: dict = {}
            futures = [s.call_async(Trigger.Request()) for s in services]
            for i, f in enumerate(futures):
                f.add_done_callback(lambda _f, i=i: done.setdefault(i, time.monotonic()))
            wait_until(lambda: len(done) == clients, 300)
        answered = sum(f.done() for f in futures)
        ok = sum(f.done() and f.result().success for f in futures)
        latency = np.array([done[i] - t0 for i in done]) * 1e3
    finally:
        h.close()
    return [
        (f'{clients} concurrent clients: answered / total (succeeded)',
         f'{answered} / {clients} ({ok})'),
        ('latency median / p95 (ms)',
         f'{np.median(latency):.0f} / {np.percentile(latency, 95):.0f}'),
    ]


def main() -> int:
    """Run the benchmarks, print and save the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=30.0)
    parser.add_argument('--calls', type=int, default=1000)
    parser.add_argument('--clients', type=int, default=10)
    parser.add_argument('--output', default=str(ROOT / 'bench' / 'results' / 'bench_load.json'))
    args = parser.parse_args()
    machine = report.machine()
    rows = bench_flood(args.seconds) + bench_sequential(args.calls) + bench_concurrent(
        args.clients)
    tables = [report.table('Reliability under load (planner, simulator and clients in one '
                           'process)', ['measurement', 'value'], rows)]
    print(report.markdown(tables))
    report.write_result(args.output, {}, report.make_report(
        'Reliability: configuration flood, sequential and concurrent plans',
        "bash -c '. scripts/ros_env.sh && .venv/bin/python "
        + report.command('bench/bench_load.py')[len('python '):] + "'",
        report.description(__doc__), tables, [], machine))
    return 0


if __name__ == '__main__':
    sys.exit(main())
