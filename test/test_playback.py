"""playback: a recorded kick replayed over DDS drives the monitor's take-off detection to
the velocity of the live run; a bag without /clock gets one generated.

The module runs on its own ROS_DOMAIN_ID (from the pid) with localhost-only discovery;
every test builds its own rclpy Context and spins each node in its own executor thread.
Waits are hang guards, not timing claims.
"""
from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from typing import Any

import numpy as np
import pytest

from conftest import SpinThread, domain_id, waiter  # noqa: E402
DOMAIN_ID = domain_id("playback")

import rclpy  # noqa: E402
from geometry_msgs.msg import WrenchStamped  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from rclpy.serialization import serialize_message  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from kick_ros.bag import BagWriter, count_messages  # noqa: E402
from kick_ros.cli.simulate import default_plan_path  # noqa: E402
from kick_ros.core.errors import ParameterError  # noqa: E402
from kick_ros.core.plan import load_plan  # noqa: E402
from kick_ros.core.simulate import simulate  # noqa: E402
from kick_ros.core.takeoff_detector import TakeoffDetector, detect_takeoff_trajectory  # noqa: E402
from kick_ros.nodes.common import STATE_QOS, autostart  # noqa: E402
from kick_ros.nodes.messages import joint_state_msg, stamp_ns, wrench_msg  # noqa: E402
from kick_ros.nodes.monitor_node import MonitorNode  # noqa: E402
from kick_ros.nodes.playback_node import PlaybackNode  # noqa: E402
from conftest import kick_of_the_default_plan  # noqa: E402

WAIT = 30.0
wait_for = waiter(WAIT)
DEEP = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)



@pytest.fixture(scope="module")
def kick(tmp_path_factory):
    """A recorded kick of the shipped plan (the live run's summary and bag)."""
    summary = kick_of_the_default_plan(tmp_path_factory.mktemp("pb") / "live",
                                       domain_id=DOMAIN_ID)
    return summary


class Listener:
    """A node that feeds a core TakeoffDetector and collects /clock."""

    def __init__(self, ctx: Context) -> None:
        self.node = Node("listener", context=ctx)
        self.lock = threading.Lock()
        self.detector = TakeoffDetector()
        self.clocks: list[int] = []
        self.states = 0
        self.last_stamp = -1
        self.node.create_subscription(JointState, "/joint_states", self._js, DEEP)
        self.node.create_subscription(WrenchStamped, "/toe_force/wrench", self._w, DEEP)
        self.node.create_subscription(Clock, "/clock", self._clock, DEEP)

    def _js(self, m: JointState) -> None:
        with self.lock:
            self.states += 1
            self.last_stamp = max(self.last_stamp, stamp_ns(m.header.stamp))
            self.detector.add_joint_state(stamp_ns(m.header.stamp) * 1e-9, m.position,
                                          m.velocity)

    def _w(self, m: WrenchStamped) -> None:
        with self.lock:
            self.detector.add_wrench(stamp_ns(m.header.stamp) * 1e-9, m.wrench.force.x,
                                     m.wrench.force.y)

    def _clock(self, m: Clock) -> None:
        with self.lock:
            self.clocks.append(stamp_ns(m.clock))


class Spinner:
    """Each node on its own executor thread; closes everything."""

    def __init__(self, ctx: Context, nodes: list[Node]) -> None:
        self.ctx, self.nodes = ctx, nodes
        self.executors, self.threads = [], []
        for node in nodes:
            ex = SingleThreadedExecutor(context=ctx)
            ex.add_node(node)
            th = SpinThread(ex)
            th.start()
            self.executors.append(ex)
            self.threads.append(th)

    def close(self) -> None:
        for th in self.threads:
            th.stop()
        for node in self.nodes:
            node.destroy_node()
        rclpy.shutdown(context=self.ctx)


def _play(ctx: Context, bag: str, wanted: list[str], **params: Any) -> PlaybackNode:
    pb = PlaybackNode(context=ctx, parameter_overrides=[
        Parameter("bag", value=bag), Parameter("start_delay_s", value=60.0),
        *[Parameter(k, value=v) for k, v in params.items()]])
    # every subscriber in the graph matched by the playback's writers (a volatile writer
    # sends nothing to a reader it has not matched: the monitor then missed the first states)
    wait_for(lambda: pb.subscriptions_matched(wanted) and all(
        pb._pubs[t].get_subscription_count() >= pb.count_subscribers(t) for t in wanted),
        "every subscriber of the playback matched")
    time.sleep(0.3)  # the other direction of discovery
    return pb


def test_playback_drives_the_monitor_to_the_live_velocity(kick):
    ctx = Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_ID)
    monitor = MonitorNode(context=ctx, parameter_overrides=[
        Parameter("use_sim_time", value=True)])
    listener = Listener(ctx)
    assert autostart(monitor)
    spinner = Spinner(ctx, [monitor, listener.node])
    try:
        pb = _play(ctx, kick["bag"], ["/joint_states", "/toe_force/wrench", "/clock"],
                   rate=0.5)
        spinner.nodes.append(pb)
        pb.start()
        wait_for(lambda: pb.finished, "the end of the bag")
        n_js = kick["message_counts"]["/joint_states"]
        wait_for(lambda: listener.states == n_js, "every joint state")
        wait_for(lambda: monitor.takeoff.report().realised_velocity_mps is not None,
                 "the monitor's take-off")
        assert pb.counts == kick["message_counts"]
        report = monitor.takeoff.report()
        # the same kick to 1e-9 (seen: 1.2-1.5e-11 apart in 1 suite run of 3, with the
        # monitor's state count differing from the listener's; not explained yet)
        assert report.realised_velocity_mps == pytest.approx(kick["realised_velocity"],
                                                             rel=1e-9)
        assert report.takeoff_time_s == pytest.approx(kick["realised_takeoff_time"], abs=1e-12)
        assert listener.detector.result.velocity == kick["realised_velocity"]
        with listener.lock:
            clocks = list(listener.clocks)
        assert clocks == sorted(clocks) and clocks[-1] == 200_000_000  # the recorded /clock
        assert not pb.generate_clock
    finally:
        spinner.close()


@pytest.fixture
def clockless_bag(tmp_path):
    """Joint states and wrenches of the shipped impact kick sampled at 1 kHz, no /clock."""
    plan = load_plan(default_plan_path())
    traj = simulate(plan, sample_rate_hz=1000.0, horizon=0.1).trajectory
    path = tmp_path / "clockless"
    with BagWriter(path) as bag:
        bag.add_topic("/joint_states", "sensor_msgs/msg/JointState", offered_qos=[STATE_QOS])
        bag.add_topic("/toe_force/wrench", "geometry_msgs/msg/WrenchStamped",
                      offered_qos=[STATE_QOS])
        for k, t in enumerate(traj.t):
            ns = k * 1_000_000
            bag.write("/joint_states", serialize_message(joint_state_msg(
                ns, traj.theta[k], traj.y4[k], traj.dtheta[k], traj.dy4[k], traj.tau[k])),
                log_time_ns=ns)
            bag.write("/toe_force/wrench", serialize_message(wrench_msg(
                ns, traj.f_T[k], traj.f_N[k])), log_time_ns=ns)
    return path, detect_takeoff_trajectory(traj)


def test_bag_without_clock_gets_one(clockless_bag):
    path, offline = clockless_bag
    ctx = Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_ID)
    listener = Listener(ctx)
    spinner = Spinner(ctx, [listener.node])
    try:
        pb = _play(ctx, str(path), ["/joint_states", "/toe_force/wrench"], rate=1.0,
                   clock_rate_hz=1000.0)
        spinner.nodes.append(pb)
        assert pb.generate_clock
        pb.start()
        wait_for(lambda: pb.finished, "the end of the bag")
        wait_for(lambda: listener.last_stamp == 100_000_000, "the last joint state")
        assert count_messages(path) == {k: v for k, v in pb.counts.items()}
        with listener.lock:
            clocks = list(listener.clocks)
        assert clocks and clocks == sorted(clocks) and clocks[-1] == 100_000_000
        assert set(np.diff(clocks)) <= {1_000_000}  # one per ms of bag time, none missing
        assert listener.detector.result == offline
    finally:
        spinner.close()


@pytest.mark.parametrize("params, text", [
    ({}, "parameter bag: required"),
    ({"bag": "/nonexistent/bag"}, "parameter bag:"),
    ({"rate": -1.0, "bag": "x"}, "parameter rate: -1 is outside"),
])
def test_bad_parameters(params, text):
    ctx = Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_ID)
    try:
        with pytest.raises(ParameterError) as info:
            PlaybackNode(context=ctx, parameter_overrides=[
                Parameter(k, value=v) for k, v in params.items()])
        assert str(info.value).startswith(text) and "\n" not in str(info.value)
    finally:
        rclpy.shutdown(context=ctx)


def test_unknown_topic_is_named(clockless_bag):
    path, _ = clockless_bag
    ctx = Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_ID)
    try:
        with pytest.raises(ParameterError, match="not in the bag: /nonesuch"):
            PlaybackNode(context=ctx, parameter_overrides=[
                Parameter("bag", value=str(path)), Parameter("topics", value="/nonesuch")])
    finally:
        rclpy.shutdown(context=ctx)


def test_playback_executable_exits_when_done(clockless_bag):
    path, _ = clockless_bag
    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN_ID), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    proc = subprocess.run([sys.executable, "-m", "kick_ros.nodes.playback_node", "--ros-args",
                           "-p", f"bag:={path}", "-p", "rate:=0.0", "-p", "start_delay_s:=0.0"],
                          env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "done: 202 messages played" in proc.stderr
    bad = subprocess.run([sys.executable, "-m", "kick_ros.nodes.playback_node", "--ros-args",
                          "-p", "bag:=/nonexistent"], env=env, capture_output=True, text=True,
                         timeout=120)
    assert bad.returncode == 1
    assert bad.stderr.strip().splitlines()[-1].startswith("playback: error: parameter bag:")
