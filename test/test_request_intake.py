"""The monitor's lean input path: the gap counter, the latency histogram, the garbage
collector policy (pure), and the intake thread over real DDS.

Live parts use a fresh ``rclpy.Context``, a ROS_DOMAIN_ID of their own (from the pid) and
localhost discovery; waits are hang guards, not timing claims.
"""
from __future__ import annotations

import gc
import os
import threading
import time

from conftest import domain_id, waiter  # noqa: E402
DOMAIN_ID = domain_id("request_intake")
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

import pytest  # noqa: E402

from kick_ros.nodes import gc_policy  # noqa: E402
from kick_ros.nodes.latency_histogram import LatencyHistogram  # noqa: E402
from kick_ros.nodes.sequence_gaps import SequenceGaps  # noqa: E402

WAIT = 15.0
wait_for = waiter(WAIT)



# ----------------------------------------------------------------------------- gap counter
def test_an_unbroken_stream_loses_nothing():
    gaps = SequenceGaps()
    assert [gaps.observe(n) for n in range(1, 101)] == [0] * 100
    assert (gaps.lost, gaps.gaps, gaps.samples, gaps.streams) == (0, 0, 100, 1)


def test_a_jump_counts_the_samples_skipped():
    gaps = SequenceGaps()
    for n in (1, 2, 3):
        gaps.observe(n)
    assert gaps.observe(7) == 3                     # 4, 5, 6 never came
    assert gaps.observe(8) == 0
    assert gaps.observe(10) == 1
    assert (gaps.lost, gaps.gaps, gaps.samples) == (4, 2, 6)


def test_a_writer_that_joins_late_starts_where_it_is():
    gaps = SequenceGaps()
    assert gaps.observe(57, publishers=1) == 0      # published before the match: not lost
    assert gaps.observe(58, publishers=1) == 0
    assert gaps.lost == 0


def test_interleaved_writers_are_told_apart_and_a_gap_in_one_is_counted():
    gaps = SequenceGaps()
    a, b = iter(range(1, 1000)), iter(range(500, 1000))
    seen = []
    for k in range(40):
        seen.append(gaps.observe(next(a), publishers=2))
        seen.append(gaps.observe(next(b), publishers=2))
    assert sum(seen) == 0 and gaps.streams == 2
    for _ in range(5):                             # five of writer b's samples lost
        next(b)
    assert gaps.observe(next(a), publishers=2) == 0
    assert gaps.observe(next(b), publishers=2) == 5
    assert gaps.observe(next(b), publishers=2) == 0
    assert (gaps.lost, gaps.gaps) == (5, 1)


def test_publishers_are_asked_only_when_a_sample_continues_no_stream():
    asked = []
    count = lambda: asked.append(1) or 1  # noqa: E731
    gaps = SequenceGaps()
    for n in range(1, 50):
        gaps.observe(n, publishers=count)
    assert len(asked) == 1                          # the first sample only


def test_a_restarted_writer_restarts_its_stream_without_a_loss():
    gaps = SequenceGaps()
    for n in range(1, 201):
        gaps.observe(n)
    assert gaps.observe(1) == 0 and gaps.observe(2) == 0
    assert (gaps.lost, gaps.restarts) == (0, 1)


def test_samples_without_a_number_are_counted_apart():
    gaps = SequenceGaps()
    assert gaps.observe(None) == 0 and gaps.observe(0) == 0
    assert (gaps.unnumbered, gaps.samples, gaps.lost) == (2, 0, 0)


# ----------------------------------------------------------------------------- histogram
def test_histogram_percentiles_are_exact_to_one_bin():
    hist = LatencyHistogram(low_s=1e-6, high_s=0.01, step=0.02)
    assert hist.percentile(0.5) is None
    for k in range(1, 1001):                       # 1 us .. 1 ms
        hist.add(k * 1e-6)
    # the upper edge of the quantile's bin: at most one bin (2 %) above the exact value
    for q, exact in ((0.5, 5e-4), (0.99, 9.9e-4)):
        assert exact <= hist.percentile(q) <= exact * 1.02 * (1 + 1e-9)
    assert hist.percentile(1.0) == hist.max_s == 1e-3
    hist.add(0.5)                                  # beyond the top: the maximum
    assert hist.percentile(1.0) == hist.max_s == 0.5
    hist.add(-1.0)                                 # two hosts' clocks: counted as 0
    assert hist.count == 1002 and hist.percentile(0.0) == 1e-6


# ----------------------------------------------------------------------------- gc policy
@pytest.fixture
def manual_gc():
    gc_policy.take_over()
    try:
        yield
    finally:
        gc_policy.give_back()


def test_collect_if_due_does_nothing_while_collection_is_automatic():
    assert gc.isenabled() and not gc_policy.manual()
    junk = [[] for _ in range(5000)]               # far past the young threshold
    assert gc_policy.collect_if_due() is None
    del junk


def test_collections_escalate_as_cpythons_thresholds_do():
    state = {"young": 0, "middle": 0}
    generations = [gc_policy.next_generation(state) for _ in range(200)]
    young, ratio1, ratio2 = gc_policy.THRESHOLDS
    assert generations[:ratio1] == [0] * (ratio1 - 1) + [1]
    assert generations.count(2) == 200 // (ratio1 * ratio2)          # 100 young each
    assert generations.count(1) == 200 // ratio1 - generations.count(2)
    assert generations[ratio1 * ratio2 - 1] == 2


def test_collect_if_due_collects_once_the_young_threshold_is_passed(manual_gc):
    assert not gc.isenabled()
    gc.collect()                                   # counts at 0
    assert gc_policy.collect_if_due() is None      # nothing allocated since
    keep = [[] for _ in range(gc_policy.THRESHOLDS[0] + 1)]
    with gc_policy.GcPauses() as pauses:
        # another thread of the process may have collected in between (then not due)
        generation = gc_policy.collect_if_due()
    assert generation in (0, 1, 2) or gc.get_count()[0] < gc_policy.THRESHOLDS[0]
    assert pauses.count >= (generation is not None)
    del keep


def test_gc_pauses_times_each_collection():
    with gc_policy.GcPauses() as pauses:
        gc.collect()
        gc.collect(0)
    assert pauses.count == 2 and pauses.max_s > 0.0 and pauses.total_s >= pauses.max_s
    values = pauses.values()
    assert values["gc_collections"] == 2 and values["gc_automatic"] is True
    gc.collect()
    assert pauses.count == 2                       # closed: no longer counting


# ----------------------------------------------------------------------------- live intake
def test_intake_takes_a_burst_from_two_publishers_under_the_lock():
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray

    from kick_ros.nodes.common import COMMAND_QOS
    from kick_ros.nodes.request_intake import Intake, with_depth

    ctx = Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_ID)
    owner = Node("owner", context=ctx)
    pubs = [Node(f"writer_{k}", context=ctx) for k in range(2)]
    lock = threading.Lock()
    got: list[tuple[float, bool, str]] = []

    def handler(msg, info):
        got.append((msg.data[0], lock.locked(), threading.current_thread().name))

    intake = None
    try:
        writers = [n.create_publisher(Float64MultiArray, "/kick/torque_request", COMMAND_QOS)
                   for n in pubs]
        intake = Intake(owner, Float64MultiArray, "/kick/torque_request",
                        with_depth(COMMAND_QOS), handler, lock=lock)
        wait_for(lambda: intake.publisher_count() == 2, "both writers matched")
        assert owner.count_subscribers("/kick/torque_request") == 1
        n = 250
        for k in range(n):                        # a burst, back to back
            for w, writer in enumerate(writers):
                writer.publish(Float64MultiArray(data=[float(w * 1000 + k)]))
        wait_for(lambda: len(got) == 2 * n, f"{2 * n} messages handled")
        assert all(locked for _, locked, _ in got)
        assert {name for _, _, name in got} == {"intake/kick/torque_request"}
        for w in range(2):                         # each writer's messages in order
            mine = [v for v, _, _ in got if (v >= 1000) == (w == 1)]
            assert mine == [float(w * 1000 + k) for k in range(n)]
        values = intake.values()
        assert values["requests_taken"] == 2 * n
        assert values["requests_lost"] == 0 and values["request_publishers"] == 2
        assert values["request_handle_p99_ms"] is not None
        thread = intake._thread
        intake.close()
        assert not thread.is_alive()
        intake.close()                             # idempotent
        writers[0].publish(Float64MultiArray(data=[-1.0]))
        time.sleep(0.05)
        assert len(got) == 2 * n                   # closed: nothing more handled
    finally:
        if intake is not None:
            intake.close()
        for node in (*pubs, owner):
            node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def test_intake_takes_the_clock_first_so_a_request_sees_the_sim_time_before_it():
    import rclpy
    from builtin_interfaces.msg import Time
    from rclpy.context import Context
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64MultiArray

    from kick_ros.nodes.common import COMMAND_QOS
    from kick_ros.nodes.request_intake import _CLOCK_QOS, Intake, with_depth

    ctx = Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_ID)
    owner = Node("clock_owner", context=ctx)
    sim = Node("sim", context=ctx)
    seen: list[tuple[float, int | None]] = []
    intake = None
    try:
        clock_pub = sim.create_publisher(Clock, "/clock", _CLOCK_QOS)
        req_pub = sim.create_publisher(Float64MultiArray, "/kick/torque_request", COMMAND_QOS)
        intake = Intake(owner, Float64MultiArray, "/kick/torque_request",
                        with_depth(COMMAND_QOS),
                        lambda msg, info: seen.append((msg.data[0], intake.clock_ns)),
                        lock=threading.Lock(), clock_topic="/clock")
        wait_for(lambda: intake.publisher_count() == 1
                 and clock_pub.get_subscription_count() == 1, "matched")
        for k in range(1, 51):   # lockstep: /clock at k ms, the request of k, then the next
            clock_pub.publish(Clock(clock=Time(sec=0, nanosec=k * 1_000_000)))
            req_pub.publish(Float64MultiArray(data=[float(k)]))
            wait_for(lambda: len(seen) == k, f"request {k}")
        assert seen == [(float(k), k * 1_000_000) for k in range(1, 51)]
        clock_pub.publish(Clock(clock=Time(sec=0, nanosec=0)))     # a reset follows too
        req_pub.publish(Float64MultiArray(data=[0.0]))
        wait_for(lambda: len(seen) == 51, "the request after the reset")
        assert seen[-1] == (0.0, 0)
    finally:
        if intake is not None:
            intake.close()
        for node in (sim, owner):
            node.destroy_node()
        rclpy.try_shutdown(context=ctx)


@pytest.mark.parametrize("refused", [False, True])
def test_intake_thread_takes_its_fifo_priority_or_says_why_not(monkeypatch, refused):
    import os

    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray

    from kick_ros.nodes.common import COMMAND_QOS
    from kick_ros.nodes.request_intake import Intake, with_depth

    calls = []

    def setscheduler(pid, policy, param):
        calls.append((pid, policy, param.sched_priority, threading.current_thread().name))
        if refused:
            raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", setscheduler)
    ctx = Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_ID)
    owner = Node("prio_owner", context=ctx)
    try:
        intake = Intake(owner, Float64MultiArray, "/kick/torque_request",
                        with_depth(COMMAND_QOS), lambda msg, info: None,
                        lock=threading.Lock(), priority=42)
        try:
            # asked for by the intake thread itself (pid 0: the calling thread), before it
            # takes anything
            assert calls == [(0, os.SCHED_FIFO, 42, "intake/kick/torque_request")]
            if refused:
                assert "SCHED_FIFO priority 42 refused (Operation not permitted)" in \
                    intake.priority_error
                assert intake.values()["intake_priority"] == 0
            else:
                assert intake.priority_error is None
                assert intake.values()["intake_priority"] == 42
        finally:
            intake.close()
        calls.clear()
        Intake(owner, Float64MultiArray, "/kick/torque_request", with_depth(COMMAND_QOS),
               lambda msg, info: None, lock=threading.Lock()).close()
        assert calls == []                        # priority 0: normal scheduling, no call
    finally:
        owner.destroy_node()
        rclpy.try_shutdown(context=ctx)


def test_fast_dds_threads_of_this_process_are_found_and_set(monkeypatch):
    import os

    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node

    from kick_ros.nodes.fifo_priority import DDS_THREAD_PREFIXES, take_fifo_for_dds_threads

    ctx = Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_ID)
    node = Node("dds_threads", context=ctx)         # a participant: its threads exist now
    try:
        names = {}
        for tid in os.listdir("/proc/self/task"):
            with open(f"/proc/self/task/{tid}/comm") as fh:
                names[int(tid)] = fh.read().strip()
        dds = {tid for tid, name in names.items() if name.startswith(DDS_THREAD_PREFIXES)}
        assert dds, names
        calls = []
        monkeypatch.setattr(os, "sched_setscheduler",
                            lambda tid, policy, param: calls.append((tid, policy,
                                                                     param.sched_priority)))
        n, refused = take_fifo_for_dds_threads(7)
        assert refused is None and n == len(calls) >= len(dds)
        assert {tid for tid, _, _ in calls} >= dds
        assert all(policy == os.SCHED_FIFO and prio == 7 for _, policy, prio in calls)
        assert take_fifo_for_dds_threads(0) == (0, None)

        def refuse(*_):
            raise PermissionError(1, "Operation not permitted")
        monkeypatch.setattr(os, "sched_setscheduler", refuse)
        n, refused = take_fifo_for_dds_threads(7)
        assert n == 0 and "refused (Operation not permitted)" in refused
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
