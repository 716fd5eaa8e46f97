"""Reliability of the planner node: hostile input, load and hygiene.

The faults of a deployment (killed peers, cancel, ``~/plan`` while executing, goals at
10 Hz) are covered in ``test_nodes_core.py`` and ``test_nodes_process.py``; this file
adds a stream of fuzzed messages, property-based tests of the message conversions,
load scaled for CI (the full-size figures come from ``bench/bench_load.py``) and a
check that the tests leave no child processes and no shared-memory files behind.
"""

from __future__ import annotations

import json
import math
import os
import random
import threading
import time

from geometry_msgs.msg import TwistStamped
from hypothesis import HealthCheck, given, settings, strategies as st
import numpy as np
import pytest
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from conftest import wait_until
from trailer_planner_ros import conversions as cv
from trailer_planner_ros import schemas
from trailer_planner_ros.core import TrailerPlannerError

pytestmark = pytest.mark.timeout(120)


def _children() -> set:
    """Return the ids of the live child processes of this process."""
    found = set()
    me = str(os.getpid())
    for entry in os.listdir('/proc'):
        if not entry.isdigit():
            continue
        try:
            with open(f'/proc/{entry}/stat') as f:
                fields = f.read().rsplit(')', 1)[1].split()
        except OSError:
            continue
        if fields[1] == me and fields[0] != 'Z':
            found.add(int(entry))
    return found


def _held_shm() -> set:
    """Return the /dev/shm files this process has open or mapped."""
    held = set()
    for fd in os.listdir('/proc/self/fd'):
        try:
            target = os.readlink(f'/proc/self/fd/{fd}')
        except OSError:
            continue
        if target.startswith('/dev/shm/'):
            held.add(target.split(' ')[0])
    with open('/proc/self/maps') as maps:
        for line in maps:
            parts = line.split()
            if len(parts) >= 6 and parts[5].startswith('/dev/shm/'):
                held.add(parts[5])
    return held


#: Snapshots taken when this module is imported (before any test of it runs).
CHILDREN_BEFORE = _children()
SHM_BEFORE = set(os.listdir('/dev/shm')) if os.path.isdir('/dev/shm') else set()
HELD_BEFORE = _held_shm()

NAMES = cv.configuration_names(2)
START = [0.0] * 5
#: Plan parameters that keep maneuvers simple without a simulator: no replans on
#: deviation (the fed configuration does not move), no final corrections.
QUIET = {'stale_timeout': 60.0, 'replan_threshold': 10.0, 'goal_tolerance': 0.0}


def rss_kib() -> int:
    """Return the resident set size of this process in KiB (from /proc/self/status)."""
    with open('/proc/self/status') as status:
        for line in status:
            if line.startswith('VmRSS:'):
                return int(line.split()[1])
    raise RuntimeError('no VmRSS in /proc/self/status')


def planner(harness, values: dict):
    """Add a planner node (no simulator) with parameter ``values``."""
    from trailer_planner_ros.planner_node import TrailerPlannerNode
    return harness.add(TrailerPlannerNode(
        namespace=harness.namespace, context=harness.context,
        parameter_overrides=harness.overrides(values)))


class Feeder:
    """Publish a fixed configuration on ``configuration`` at ``rate`` Hz from a thread."""

    def __init__(self, harness, zeta, rate: float = 20.0) -> None:
        self.pub = harness.client.create_publisher(
            JointState, f'{harness.namespace}/configuration', 10)
        self.zeta = list(zeta)
        self.period = 1.0 / rate
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                self.pub.publish(cv.joint_state_from_configuration(self.zeta, 0))
            except Exception:  # context shut down under our feet
                return
            self._stop.wait(self.period)

    def __enter__(self) -> 'Feeder':
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)


class Flood(Feeder):
    """Publish the simulator's current configuration at 1 kHz (receipt-time stamps)."""

    def __init__(self, harness, sim, rate: float = 1000.0) -> None:
        super().__init__(harness, START, rate)
        self.sim = sim
        self.sent = 0

    def _run(self) -> None:
        next_time = time.monotonic()
        while not self._stop.is_set():
            try:
                self.pub.publish(cv.joint_state_from_configuration(self.sim.configuration, 0))
                self.sent += 1
            except Exception:  # context shut down under our feet
                return
            next_time += self.period
            delay = next_time - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif delay < -0.1:
                next_time = time.monotonic()  # fell behind: do not burst


def node_counts(node) -> dict:
    """Return the number of each kind of ROS entity of ``node``."""
    return {kind: len(list(getattr(node, kind))) for kind in
            ('timers', 'subscriptions', 'publishers', 'services', 'clients', 'guards',
             'waitables')}


def check_plan_answer(response, goal) -> dict:
    """Check a successful ``~/plan`` answer: schema-valid JSON for ``goal``."""
    assert response.success, response.message
    doc = json.loads(response.message)
    schemas.validate(doc, 'plan_response.schema.json')
    assert np.allclose(doc['goal'], goal), doc
    return doc


# ------------------------------------------------------------------- hostile input
_NAME_POOL = NAMES + ['', 'theta_3', 'X', 'theta_-1', 'x ', 'ü', 'theta_0\x00', 'z' * 300]
_VALUE_POOL = [0.0, -0.0, 1.0, -1.0, math.pi, math.nan, math.inf, -math.inf, 1e308, -1e308,
               5e-324, -5e-324, 2.2250738585072014e-308, 1e15, -1e15, 1e300]


def fuzzed_state(rng: random.Random) -> JointState:
    """Return a random JointState: names from a pool (duplicates, unknown, empty)."""
    msg = JointState()
    shape = rng.random()
    if shape < 0.15:  # the right names, absurd values (often valid: planned for)
        names = list(NAMES)
        rng.shuffle(names)
    else:
        names = [rng.choice(_NAME_POOL) for _ in range(rng.choice([0, 1, 3, 4, 5, 5, 6, 70]))]
    count = len(names) if rng.random() < 0.8 else rng.randrange(0, 8)

    def value() -> float:
        if rng.random() < 0.5:
            return rng.choice(_VALUE_POOL)
        return rng.uniform(-1.0, 1.0) * 10.0 ** rng.randint(-320, 308)

    msg.name = names
    msg.position = [value() for _ in range(count)]
    if rng.random() < 0.3:
        msg.velocity = [value() for _ in range(rng.randrange(0, 8))]
    stamp = rng.choice([0, 1, 2**31 - 1, rng.randrange(0, 2**31)])
    msg.header.stamp.sec = stamp
    msg.header.stamp.nanosec = rng.randrange(0, 10**9)
    return msg


@pytest.mark.timeout(180)
def test_ten_thousand_fuzzed_messages_leave_the_planner_able_to_plan(harness, monkeypatch):
    """Check that 10^4 fuzzed configurations and goals neither crash nor wedge the node."""
    seen = {'n': 0, 'unexpected': []}
    original = cv.configuration_from_joint_state

    def counting(msg, trailers, what='configuration'):
        seen['n'] += 1
        try:
            return original(msg, trailers, what)
        except TrailerPlannerError:
            raise
        except Exception as exc:  # noqa: BLE001  (recorded: an undocumented exception)
            seen['unexpected'].append(repr(exc))
            raise

    monkeypatch.setattr(cv, 'configuration_from_joint_state', counting)
    errors: list = []
    logs = harness.logs()
    node = planner(harness, dict(QUIET, stale_timeout=2.0))
    ns = harness.namespace
    reliable = 100
    config_pub = harness.client.create_publisher(JointState, f'{ns}/configuration', reliable)
    goal_pub = harness.client.create_publisher(JointState, f'{ns}/goal', reliable)
    assert wait_until(lambda: config_pub.get_subscription_count() > 0
                      and goal_pub.get_subscription_count() > 0, 10)
    rng = random.Random(6)
    total = 10_000
    started = time.monotonic()
    for i in range(total):
        (goal_pub if i % 2 else config_pub).publish(fuzzed_state(rng))
        if i % 100 == 99:  # pace: the configuration subscription is best effort
            wait_until(lambda: seen['n'] >= 0.8 * (i + 1), 0.3, 0.002)
    wait_until(lambda: seen['n'] >= 0.8 * total, 10.0)
    elapsed = time.monotonic() - started
    print(f'fuzz: {total} messages in {elapsed:.1f} s, {seen["n"]} converted by the node')
    # On a loaded 2-core box the node converts far fewer than it is sent (the best
    # effort subscription drops the rest, and every distinct reason is logged): at
    # least a tenth must have gone through the node's callbacks.
    assert seen['n'] >= 0.1 * total, seen['n']
    assert not seen['unexpected'], seen['unexpected'][:5]
    errors = [m.msg for m in logs if 'failed' in m.msg and 'Error(' in m.msg
              and 'ConfigurationError' not in m.msg]
    # Still working: cancel whatever a fuzzed (valid) goal started, then plan.
    assert harness.trigger(f'{ns}/trailer_planner/cancel', timeout=30).success
    goal = [0.2, 0.0, 0.0, 0.0, 0.0]
    from rclpy.parameter import Parameter
    assert wait_until(lambda: node.set_parameters([Parameter('goal', value=goal)])[
        0].successful, 30, 0.5)
    answers: list = []

    def plans() -> bool:
        config_pub.publish(cv.joint_state_from_configuration(START, 0))
        time.sleep(0.05)
        answers.append(harness.trigger(f'{ns}/trailer_planner/plan', timeout=30))
        return answers[-1].success

    assert wait_until(plans, 60, 0.2), answers[-1].message
    doc = check_plan_answer(answers[-1], goal)
    assert np.allclose(doc['start'], START, atol=1e-9), doc['start']
    assert harness.executor.context.ok() and node.handle is not None
    assert not [e for e in errors if 'InternalError' in e or 'callback failed' in e], errors


FLOATS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([1e308, -1e308, 5e-324, -5e-324, 2.2250738585072014e-308, math.nan]))
HOSTILE = settings(derandomize=True, database=None, deadline=None, max_examples=300,
                   suppress_health_check=list(HealthCheck))


def documented(call, *args, **kwargs):
    """Call a conversion; only TrailerPlannerError or ValueError with a message may escape."""
    try:
        return call(*args, **kwargs)
    except (TrailerPlannerError, ValueError) as exc:
        assert str(exc), f'{type(exc).__name__} without a message'
        return None


@HOSTILE
@given(names=st.lists(st.sampled_from(_NAME_POOL) | st.text(max_size=8), max_size=70),
       positions=st.lists(FLOATS, max_size=70), trailers=st.integers(1, 10),
       what=st.sampled_from(['configuration', 'goal', 'disturbance']))
def test_conversions_from_hostile_joint_states(names, positions, trailers, what):
    """Check that hostile JointStates give a configuration or a documented error."""
    msg = JointState()
    msg.name = names
    msg.position = positions
    zeta = documented(cv.configuration_from_joint_state, msg, trailers, what)
    if zeta is not None:
        assert zeta.shape == (trailers + 3,) and np.all(np.isfinite(zeta))
    offsets = documented(cv.offsets_from_joint_state, msg, trailers, what)
    if offsets is not None:
        assert offsets.shape == (trailers + 3,) and np.all(np.isfinite(offsets))


@HOSTILE
@given(zeta=st.lists(FLOATS, min_size=0, max_size=14), v1=FLOATS, v2=FLOATS,
       stamp=st.integers(-2**70, 2**70), hitch=FLOATS,
       frame=st.text(max_size=20), state=st.sampled_from(['idle', 'executing', 'done',
                                                          'failed']))
def test_conversions_to_messages_from_hostile_values(zeta, v1, v2, stamp, hitch, frame,
                                                     state):
    """Check the builders of messages and documents on hostile numbers."""
    documented(cv.ns_to_time, stamp)
    documented(cv.joint_state_from_configuration, zeta, stamp, frame)
    twist = documented(cv.twist_from_commands, v1, v2, stamp, frame)
    if twist is not None:
        back = documented(cv.commands_from_twist, twist)
        if back is not None:
            assert back == (float(v1), float(v2))
    if len(zeta) >= 3:
        documented(cv.body_positions, zeta, hitch)
        documented(cv.markers_for, zeta, hitch, frame, stamp, None, zeta)
    documented(cv.diagnostic_array, frame, state, stamp, {'a': v1, 'b': zeta, 'c': frame})
    documented(cv.error_json, frame, frame, state)
    documented(cv.reset_json, zeta, stamp)
    documented(cv.cancel_json, bool(stamp % 2))


# ---------------------------------------------------------------------------- load
@pytest.mark.timeout(150)
def test_configuration_at_1khz_while_executing(harness):
    """Check that 1 kHz configurations leave cmd_vel on time and memory flat."""
    from trailer_planner_ros.planner_node import TrailerPlannerNode
    from trailer_planner_ros.simulator_node import TrailerSimulatorNode
    ns = harness.namespace
    goal = [0.3, 0.8, 0.1, 0.3, 0.5]
    arrivals: list = []
    harness.client.create_subscription(
        TwistStamped, f'{ns}/cmd_vel', lambda m: arrivals.append(time.monotonic()), 1000,
        callback_group=harness.group)
    configurations: list = []
    harness.client.create_subscription(
        JointState, f'{ns}/configuration', lambda m: configurations.append(time.monotonic()),
        1000, callback_group=harness.group)
    logs = harness.logs()
    sim = harness.add(TrailerSimulatorNode(
        namespace=ns, context=harness.context, parameter_overrides=harness.overrides(
            {'publish_clock': False, 'publish_rate': 100.0, 'initial_configuration': START,
             'command_timeout': 2.0})))
    node = harness.add(TrailerPlannerNode(
        namespace=ns, context=harness.context, parameter_overrides=harness.overrides(
            {'goal': goal, 'stale_timeout': 2.0})))
    assert wait_until(lambda: node._latest is not None, 10)
    response = harness.trigger(f'{ns}/trailer_planner/plan', timeout=30)
    check_plan_answer(response, goal)
    flood = Flood(harness, sim)
    with flood:
        time.sleep(1.0)  # warm-up
        before = rss_kib()
        n_arrivals, n_configs, n_sent = len(arrivals), len(configurations), flood.sent
        t0 = time.monotonic()
        time.sleep(5.0)
        window = time.monotonic() - t0
        after = rss_kib()
        sent_rate = (flood.sent - n_sent) / window
    state = node.state
    got = arrivals[n_arrivals:]
    config_rate = (len(configurations) - n_configs) / window
    gaps = np.diff(got) if len(got) > 1 else np.array([math.inf])
    p99 = float(np.percentile(gaps, 99))
    print(f'1 kHz load: configurations {sent_rate:.0f} Hz sent, {config_rate:.0f} Hz '
          'received by the test client, cmd_vel '
          f'{len(got) / window:.1f} Hz, period p50 {np.median(gaps) * 1e3:.1f} ms '
          f'p99 {p99 * 1e3:.1f} ms max {gaps.max() * 1e3:.1f} ms, RSS {before} -> {after} '
          f'KiB, state {state}, late commands {sim.late_commands}')
    harness.trigger(f'{ns}/trailer_planner/cancel')
    failures = [m.msg for m in logs if 'failed' in m.msg and 'Error' in m.msg]
    assert not failures, failures[:3]
    assert state == 'executing', node.status_values()
    assert sent_rate >= 150.0, sent_rate  # the stream really is heavy (1 kHz when idle)
    # cmd_vel at command_rate (100 Hz) with bounded gaps, generous for a loaded CI box.
    assert len(got) / window >= 50.0
    assert gaps.max() <= 0.5, gaps.max()
    # The node keeps only the latest configuration. The process also holds this test's
    # own recordings (every cmd_vel and configuration received), and allocator arenas
    # and DDS history pools are still filling: 5 to 26 MiB of growth were measured over
    # these 5 s on a loaded CI machine. 40 MiB still catches a node that keeps every
    # message with its DDS sample (5000 x ~10 KiB); the 30 s bench (bench_load.py) shows
    # the growth levelling off (1.7 MiB over 30 s).
    assert after - before <= 40 * 1024, (before, after)


@pytest.mark.timeout(180)
def test_sequential_plan_calls_leak_nothing(harness):
    """Check RSS, ROS entities, executor tasks and the planning process over 200 plans."""
    ns = harness.namespace
    node = planner(harness, dict(QUIET, goal=[0.1, 0.0, 0.0, 0.0, 0.0]))
    plan = harness.client.create_client(Trigger, f'{ns}/trailer_planner/plan',
                                        callback_group=harness.group)
    cancel = harness.client.create_client(Trigger, f'{ns}/trailer_planner/cancel',
                                          callback_group=harness.group)
    from rclpy.parameter import Parameter
    with Feeder(harness, START):
        assert wait_until(lambda: node._latest is not None, 10)
        calls, warm_up = 200, 20
        before = counts = None
        started = time.monotonic()
        for i in range(calls):
            if i == warm_up:
                before, counts = rss_kib(), node_counts(node)
                tasks_before = len(harness.executor._tasks)
                worker_pid = node._workers._process.pid
            goal = [0.1 + 0.001 * (i % 50), 0.0, 0.0, 0.0, 0.0]
            node.set_parameters([Parameter('goal', value=goal)])
            check_plan_answer(harness.call(plan, Trigger.Request(), 30), goal)
            assert harness.call(cancel, Trigger.Request(), 30).success
        elapsed = time.monotonic() - started
        after = rss_kib()
    print(f'{calls} sequential plans in {elapsed:.1f} s: RSS {before} -> {after} KiB '
          f'({after / before:.3f}), entities {counts}')
    assert after <= 1.10 * before, (before, after)
    assert node_counts(node) == counts
    assert not plan._pending_requests and not cancel._pending_requests
    assert wait_until(lambda: len(harness.executor._tasks) <= tasks_before + 1, 5), \
        len(harness.executor._tasks)
    assert node._workers._process.pid == worker_pid  # one planning process throughout


@pytest.mark.timeout(150)
def test_ten_concurrent_clients_all_answered(harness):
    """Check that 10 clients calling ``~/plan`` at once all get an answer."""
    from rclpy.node import Node
    ns = harness.namespace
    goal = [0.2, 0.0, 0.0, 0.0, 0.0]
    node = planner(harness, dict(QUIET, goal=goal))
    clients = []
    for i in range(10):
        peer = harness.add(Node(f'peer_{i}', namespace=ns, context=harness.context))
        clients.append(peer.create_client(Trigger, f'{ns}/trailer_planner/plan'))
    with Feeder(harness, START):
        assert wait_until(lambda: node._latest is not None, 10)
        for client in clients:
            assert client.wait_for_service(timeout_sec=10)
        futures = [client.call_async(Trigger.Request()) for client in clients]
        assert wait_until(lambda: all(f.done() for f in futures), 120), \
            sum(f.done() for f in futures)
    answers = [f.result() for f in futures]
    ok = [a for a in answers if a.success]
    for answer in answers:
        if answer.success:
            check_plan_answer(answer, goal)
        else:  # a clear failure: the error document
            doc = json.loads(answer.message)
            schemas.validate(doc, 'error_response.schema.json')
    print(f'10 concurrent clients: {len(answers)} answered, {len(ok)} succeeded')
    assert len(answers) == 10 and len(ok) >= 1
    assert sum(json.loads(a.message)['preempted'] for a in ok) >= len(ok) - 1


# ------------------------------------------------------------------------- hygiene
def test_no_processes_or_shared_memory_left_behind():
    """Check that the tests above left no child process and hold no new /dev/shm file."""
    assert wait_until(lambda: not (_children() - CHILDREN_BEFORE), 10), \
        _children() - CHILDREN_BEFORE
    if not os.path.isdir('/dev/shm'):
        pytest.skip('no /dev/shm')
    # Every Context of the tests is shut down: Fast DDS has unmapped and removed the
    # segments of its participants; none created during this module is still held.
    new = set(os.listdir('/dev/shm')) - SHM_BEFORE
    held = {p for p in _held_shm() - HELD_BEFORE if 'fastrtps' in p or p[9:] in new}
    assert not held, sorted(held)
