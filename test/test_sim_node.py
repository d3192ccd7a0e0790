"""sim_node: its schedule as a plain class, then the node over real DDS in-process.

The node is checked against the core: driven in lockstep by commands, it publishes exactly
the states a :class:`kick_ros.core.simulate.LegStepper` reaches with the same held
torques. Each DDS test builds its own rclpy Context on this module's ROS_DOMAIN_ID
(conftest.domain_id: one per module) with localhost-only discovery, spins
each node in its own executor thread and shuts all down. Waits are hang guards, not
timing claims.
"""
from __future__ import annotations

import math
import os
import threading
import time
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pytest
import yaml

from conftest import SpinThread, domain_id, waiter  # noqa: E402
DOMAIN_ID = domain_id("sim_node")
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

import rclpy  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from geometry_msgs.msg import WrenchStamped  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.lifecycle import TransitionCallbackReturn  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402
from std_srvs.srv import SetBool, Trigger  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402
from visualization_msgs.msg import MarkerArray  # noqa: E402

from kick_ros.core import model  # noqa: E402
from kick_ros.core.params import RobotParams  # noqa: E402
from kick_ros.core.plan import KickPlan  # noqa: E402
from kick_ros.core.simulate import LegStepper  # noqa: E402
from kick_ros.nodes.common import (COMMAND_QOS, DIAGNOSTICS_QOS, LATCHED_QOS,  # noqa: E402
                                   STATE_QOS, autostart, status_values)
from kick_ros.nodes.messages import plan_to_trajectory_msg, stamp_ns  # noqa: E402
from kick_ros.actuator.command_timeout import CommandTimeout  # noqa: E402
from kick_ros.actuator.effort_command import check_effort_command  # noqa: E402
from kick_ros.simulator.schedule import SimMode, SimSchedule  # noqa: E402
from kick_ros.contract import SIM_STATUS as DIAGNOSTIC_NAME  # noqa: E402
from kick_ros.nodes.sim_node import PARAMS, SimNode  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PHI0 = (1.2, -0.6, 0.6)
WAIT = 15.0
wait_for = waiter(WAIT)



# ------------------------------------------------------------------ plain logic
def test_check_effort_command():
    ok = check_effort_command([1.0, -2.0, 0.0])
    assert ok.ok and ok.tau == (1.0, -2.0, 0.0) and ok.reason == "" and ok.detail == ""
    assert check_effort_command([1, 2, 3]).tau == (1.0, 2.0, 3.0)
    for bad, reason in (([1.0, 2.0], "wrong length"), ([1.0, 2.0, 3.0, 4.0], "wrong length"),
                        ([], "wrong length"), ([float("nan"), 0.0, 0.0], "non-finite"),
                        ([0.0, float("inf"), 0.0], "non-finite"),
                        (None, "not a list of numbers"), (["a", 0.0, 0.0], "not a list of numbers")):
        check = check_effort_command(bad)
        assert not check.ok and check.tau is None, bad
        assert check.reason == reason and check.detail.startswith(f"{reason}: "), (bad, check)
        assert "\n" not in check.detail


def test_schedule_lockstep_hold_timeout_free_run_stop():
    s = SimSchedule(rate_hz=1000.0, real_time_factor=0.0, lockstep_timeout_s=0.1,
                    hold_until_command=True, stop_time_s=0.06)
    assert s.mode is SimMode.HELD and s.lockstep
    assert s.on_tick(1.0) == 0
    assert s.on_command((0.0, 0.0, 0.0), 1.0) == 0 and s.mode is SimMode.HELD  # zeros hold
    assert s.on_command((0.0, 0.1, 0.0), 1.0) == 1 and s.mode is SimMode.RUNNING
    s.stepped(1, 1.0)
    assert s.awaiting and s.on_tick(1.05) == 0          # waiting for the next command
    assert s.on_command((0.0, 0.1, 0.0), 1.06) == 1     # it came: one period
    s.stepped(1, 1.06)
    assert s.on_tick(1.2) == s.max_steps_per_tick and s.timeouts == 1 and s.free_running
    s.stepped(50, 1.2)
    assert s.on_tick(1.21) == 8                          # capped at stop_time_s = 60 periods
    s.stepped(8, 1.21)
    assert s.mode is SimMode.STOPPED and s.k == 60
    assert s.on_command((1.0, 0.0, 0.0), 1.3) == 0 and s.on_tick(1.3) == 0
    s.reset(2.0)
    assert s.mode is SimMode.HELD and s.k == 0


def test_schedule_paced_and_pause():
    s = SimSchedule(rate_hz=1000.0, real_time_factor=2.0, lockstep_timeout_s=0.1,
                    hold_until_command=False)
    s.reset(10.0)
    assert s.mode is SimMode.RUNNING
    assert s.on_tick(10.01) == 20                       # 10 ms of wall at rtf 2 = 20 periods
    s.stepped(20, 10.01)
    assert s.on_tick(10.0105) == 1
    assert s.on_tick(11.0) == s.max_steps_per_tick      # a stall is caught up, 50 at a time
    assert s.pause(True, 11.0) and s.mode is SimMode.PAUSED and s.on_tick(12.0) == 0
    assert not s.pause(True, 12.0)
    assert s.pause(False, 20.0) and s.mode is SimMode.RUNNING
    assert s.on_tick(20.005) == 10                      # re-anchored at resume
    assert s.on_command((1.0, 0.0, 0.0), 20.005) == 0   # paced: commands only change torque


def test_command_timeout_drops_a_held_torque_after_two_late_ticks():
    c = CommandTimeout(0.05)
    assert not c.tick(0.0)                               # nothing held yet
    c.command((0.5, 0.0, 0.0), 1.0)
    assert not c.tick(1.049)                             # within the timeout
    assert not c.tick(1.051)                             # first late tick: commands may wait
    c.command((0.5, 0.0, 0.0), 1.052)                    # ... and one did: the clock restarts
    assert not c.tick(1.1)
    assert not c.tick(1.103) and c.tick(1.104)           # second late tick in a row: dropped
    assert c.tripped and c.timeouts == 1
    assert not c.tick(5.0) and not c.tick(5.001)         # once
    c.command((0.0, 0.0, 0.0), 6.0)                      # zeros: nothing to time out
    assert not c.tick(7.0) and not c.tick(7.001) and not c.tripped
    c.command((0.0, 1.0, 0.0), 8.0)
    c.clear()                                            # reset / rejection hold zero
    assert not c.tick(9.0) and not c.tick(9.001)
    off = CommandTimeout(0.0)
    off.command((1.0, 0.0, 0.0), 0.0)
    assert not off.tick(100.0) and not off.tick(100.001) and off.timeouts == 0


def test_config_file_matches_the_defaults():
    doc = yaml.safe_load((ROOT / "config" / "sim_node.yaml").read_text())
    values = doc["sim_node"]["ros__parameters"]
    assert set(values) == {p.name for p in PARAMS}
    for p in PARAMS:
        assert values[p.name] == p.default, p.name


def _chain(urdf: ET.Element, start: str) -> list[ET.Element]:
    joints = {j.find("parent").get("link"): j for j in urdf.findall("joint")}
    out, link = [], start
    while link in joints:
        out.append(joints[link])
        link = joints[link].find("child").get("link")
    return out


def test_urdf_kinematics_and_inertia_match_the_model():
    """Forward kinematics through the URDF's joint origins and axes gives the core's body
    points; masses, COGs and inertias are the RobotParams defaults."""
    urdf = ET.parse(ROOT / "urdf" / "kick_leg.urdf").getroot()
    chain = _chain(urdf, "wall")
    assert [j.get("name") for j in chain] == ["rail", "hip", "knee", "ankle", "toe_fixed"]
    assert [j.get("type") for j in chain] == ["prismatic", "continuous", "continuous",
                                              "continuous", "fixed"]
    params = RobotParams()
    rng = np.random.default_rng(3)
    for _ in range(20):
        theta = rng.uniform(-4.0, 4.0, 3)
        rail = rng.uniform(0.0, 1.0)
        q = {"rail": rail, "hip": theta[2], "knee": theta[1], "ankle": theta[0]}
        pos, ang, frames = np.zeros(2), 0.0, []
        for j in chain:
            xyz = [float(v) for v in j.find("origin").get("xyz").split()]
            c, s_ = math.cos(ang), math.sin(ang)
            pos = pos + np.array([c * xyz[0] - s_ * xyz[1], s_ * xyz[0] + c * xyz[1]])
            if j.get("type") == "prismatic":
                axis = [float(v) for v in j.find("axis").get("xyz").split()]
                pos = pos + q["rail"] * np.array([c * axis[0] - s_ * axis[1],
                                                  s_ * axis[0] + c * axis[1]])
            elif j.get("type") == "continuous":
                assert j.find("axis").get("xyz").split() == ["0", "0", "1"]
                ang += q[j.get("name")]
            frames.append(pos.copy())
        z = model.absolute_from_joint(theta, rail)
        pts = model.body_points(params, z)  # toe, ankle, knee, hip, torso top
        np.testing.assert_allclose(frames[0], pts[3], atol=1e-12)   # rail -> hip O_4
        np.testing.assert_allclose(frames[2], pts[2], atol=1e-12)   # knee O_3
        np.testing.assert_allclose(frames[3], pts[1], atol=1e-12)   # ankle O_2
        np.testing.assert_allclose(frames[4], pts[0], atol=1e-12)   # toe O_1
    links = {l.get("name"): l for l in urdf.findall("link")}
    for i, name in enumerate(("foot", "shank", "thigh", "torso")):
        inertial = links[name].find("inertial")
        assert float(inertial.find("mass").get("value")) == pytest.approx(params.m[i])
        izz = float(inertial.find("inertia").get("izz"))
        assert izz == pytest.approx(params.inertia[i], rel=1e-5)
        cy = float(inertial.find("origin").get("xyz").split()[1])
        expect = params.s[i] if name == "torso" else params.s[i] - params.l[i]
        assert cy == pytest.approx(expect)


# ------------------------------------------------------------------ over DDS
class Rig:
    """A SimNode and a node playing the monitor (it is named ``monitor``) and a listener."""

    def __init__(self, *, name: str = "monitor", **overrides: Any) -> None:
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=DOMAIN_ID)
        defaults = {"real_time_factor": 0.0, "initial_phi_rad": list(PHI0), "lockstep_timeout_s": 10.0,
                    "diagnostics_rate_hz": 20.0, "publisher_check_period_s": 0.05}
        defaults.update(overrides)
        self.sim = SimNode(context=self.ctx, parameter_overrides=[
            Parameter(k, value=v) for k, v in defaults.items()])
        self.node = Node(name, context=self.ctx)
        self.lock = threading.Lock()
        self.states: list[JointState] = []
        self.wrenches: list[WrenchStamped] = []
        self.clocks: list[int] = []
        self.markers: list[MarkerArray] = []
        self.diags: list[dict[str, str]] = []
        self.diag_levels: list[tuple[int, str]] = []
        n = self.node
        self.cmd = n.create_publisher(Float64MultiArray, "/effort_controller/commands",
                                      COMMAND_QOS)
        self.plan_pub = n.create_publisher(JointTrajectory, "/kick/plan", LATCHED_QOS)
        n.create_subscription(JointState, "/joint_states", self._add("states"), STATE_QOS)
        n.create_subscription(WrenchStamped, "/toe_force/wrench", self._add("wrenches"),
                              STATE_QOS)
        n.create_subscription(Clock, "/clock", lambda m: self._append("clocks",
                                                                      stamp_ns(m.clock)),
                              STATE_QOS)
        n.create_subscription(MarkerArray, "/sim_node/markers", self._add("markers"),
                              STATE_QOS)
        n.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, DIAGNOSTICS_QOS)
        self.reset_cli = n.create_client(Trigger, "/sim_node/reset")
        self.pause_cli = n.create_client(SetBool, "/sim_node/pause")
        self.executors, self.threads = [], []
        for node in (self.sim, self.node):
            ex = SingleThreadedExecutor(context=self.ctx)
            ex.add_node(node)
            self.executors.append(ex)
            self.threads.append(SpinThread(ex))

    def _append(self, key: str, value: Any) -> None:
        with self.lock:
            getattr(self, key).append(value)

    def _add(self, key: str) -> Callable[[Any], None]:
        return lambda msg: self._append(key, msg)

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            if st.name == DIAGNOSTIC_NAME:
                with self.lock:
                    self.diags.append(status_values(st))
                    self.diag_levels.append((st.level, st.message))

    def start(self) -> "Rig":
        for th in self.threads:
            th.start()
        assert autostart(self.sim)
        wait_for(lambda: self.cmd.get_subscription_count() >= 1
                 and self.node.count_publishers("/joint_states") >= 1
                 and self.reset_cli.service_is_ready() and self.pause_cli.service_is_ready(),
                 "discovery between the rig and sim_node")
        wait_for(lambda: self.states, "the held t = 0 state")
        return self

    def close(self) -> None:
        for th in self.threads:
            th.stop()
        self.sim.destroy_node()
        self.node.destroy_node()
        rclpy.shutdown(context=self.ctx)

    def send(self, tau) -> None:
        self.cmd.publish(Float64MultiArray(data=[float(v) for v in tau]))

    def moving_states(self) -> list[JointState]:
        """States after t = 0, one per stamp (the idle republishing repeats a stamp)."""
        with self.lock:
            seen: dict[int, JointState] = {}
            for m in self.states:
                seen.setdefault(stamp_ns(m.header.stamp), m)
        return [m for t, m in sorted(seen.items()) if t > 0]

    def call(self, client: Any, request: Any) -> Any:
        future = client.call_async(request)
        wait_for(future.done, "a service reply")
        return future.result()

    def last_diag(self) -> dict[str, str]:
        with self.lock:
            return dict(self.diags[-1]) if self.diags else {}


@pytest.fixture
def rig(request):
    overrides = getattr(request, "param", {})
    r = Rig(**overrides)
    try:
        yield r.start()
    finally:
        r.close()


def _state(msg: JointState) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return np.array(msg.position), np.array(msg.velocity), np.array(msg.effort)


def test_held_state_at_rest_toe_on_wall(rig):
    msg = rig.states[0]
    assert list(msg.name) == ["ankle", "knee", "hip", "rail"]
    assert stamp_ns(msg.header.stamp) == 0
    pos, vel, eff = _state(msg)
    theta0, rail0 = model.joint_from_absolute(np.array([0.0, *PHI0]))
    np.testing.assert_allclose(pos[:3], theta0, atol=1e-15)
    z = model.absolute_from_joint(pos[:3], pos[3])
    assert model.body_points(RobotParams(), z)[0, 1] == pytest.approx(0.0, abs=1e-15)  # toe
    assert np.all(vel == 0.0) and np.all(eff == 0.0)
    wait_for(lambda: rig.wrenches, "a wrench")
    w = rig.wrenches[0]
    assert w.header.frame_id == "wall" and w.wrench.force.y == 0.0
    rig.send([0.0, 0.0, 0.0])  # zeros keep it held
    wait_for(lambda: rig.last_diag().get("commands_received") == "1", "the zero command")
    assert rig.sim.mode is SimMode.HELD and not rig.moving_states()


def test_lockstep_matches_the_core_stepper(rig):
    """Commands in lockstep: each one is held over exactly one period, and the published
    states are the core stepper's, bit for bit; efforts are the applied torques."""
    rng = np.random.default_rng(11)
    torques = rng.uniform(-1.5, 1.5, size=(40, 3))
    torques[:, 0] = -np.abs(torques[:, 0]) - 0.5  # press the toe into the wall: contacts
    for k, tau in enumerate(torques):
        rig.send(tau)
        wait_for(lambda: len(rig.moving_states()) >= k + 1, f"state {k + 1}")
    states = rig.moving_states()
    assert len(states) == len(torques)
    ref = LegStepper(RobotParams(), PHI0)
    for k, (msg, tau) in enumerate(zip(states, torques)):
        ref.advance(1e-3, tau)
        assert stamp_ns(msg.header.stamp) == (k + 1) * 1_000_000
        pos, vel, eff = _state(msg)
        theta, rail = ref.joint_positions()
        dtheta, drail = ref.joint_velocities()
        np.testing.assert_array_equal(pos, [*theta, rail])
        np.testing.assert_array_equal(vel, [*dtheta, drail])
        np.testing.assert_array_equal(eff, [*tau, 0.0])
    wait_for(lambda: len(rig.wrenches) >= len(torques) + 1, "the wrenches")
    with rig.lock:
        w = {stamp_ns(m.header.stamp): m for m in rig.wrenches}
    f_t, f_n = ref.toe_force
    assert w[len(torques) * 1_000_000].wrench.force.x == f_t
    assert w[len(torques) * 1_000_000].wrench.force.y == f_n
    assert ref.contacts > 0  # the test did exercise contact
    with rig.lock:
        clocks = [c for c in rig.clocks if c > 0]
    assert clocks == [(k + 1) * 1_000_000 for k in range(len(torques))]


def test_bad_commands_are_rejected_with_a_reason(rig):
    rig.send([0.3, 0.0, 0.0])
    wait_for(lambda: len(rig.moving_states()) == 1, "the first period")
    rig.cmd.publish(Float64MultiArray(data=[1.0, 2.0]))
    rig.cmd.publish(Float64MultiArray(data=[float("nan"), 0.0, 0.0]))
    rig.cmd.publish(Float64MultiArray(data=[0.0, float("inf"), 0.0, 1.0]))
    wait_for(lambda: rig.last_diag().get("commands_rejected") == "3", "three rejections")
    d = rig.last_diag()
    assert d["rejected: wrong length"] == "2" and d["rejected: non-finite"] == "1"
    assert d["applied_torque_nm"] == "[0.3, 0, 0]"
    assert len(rig.moving_states()) == 1  # a rejected command does not step the sim


def test_reset_and_pause_services(rig):
    rig.send([0.4, 0.2, 0.0])
    wait_for(lambda: len(rig.moving_states()) == 1, "the first period")
    reply = rig.call(rig.pause_cli, SetBool.Request(data=True))
    assert reply.success and reply.message.startswith("paused")
    rig.send([0.4, 0.2, 0.0])
    wait_for(lambda: rig.last_diag().get("commands_received") == "2"
             and rig.last_diag().get("mode") == "paused", "the command while paused")
    assert len(rig.moving_states()) == 1
    reply = rig.call(rig.pause_cli, SetBool.Request(data=False))
    assert reply.success and reply.message.startswith("resumed")
    rig.send([0.4, 0.2, 0.0])
    wait_for(lambda: len(rig.moving_states()) == 2, "a period after resuming")
    n_before = len(rig.states)
    reply = rig.call(rig.reset_cli, Trigger.Request())
    assert reply.success and "initial_phi_rad" in reply.message
    wait_for(lambda: len(rig.states) > n_before, "the reset state")
    with rig.lock:
        msg = rig.states[n_before]
    assert stamp_ns(msg.header.stamp) == 0
    pos, vel, eff = _state(msg)
    theta0, _ = model.joint_from_absolute(np.array([0.0, *PHI0]))
    np.testing.assert_allclose(pos[:3], theta0, atol=1e-15)
    assert np.all(vel == 0.0) and np.all(eff == 0.0)
    assert rig.sim.mode is SimMode.HELD


def test_plan_point_zero_sets_the_initial_posture(rig):
    plan = KickPlan(0.05, np.array([0.8, -0.3, 0.4]), np.array([[1.0, 0.2, 0.1]])) \
        .scaled_to_budget(0.12)
    msg, _ = plan_to_trajectory_msg(plan, rate_hz=500.0)
    n_before = len(rig.states)
    rig.plan_pub.publish(msg)
    wait_for(lambda: rig.last_diag().get("initial_posture") == "plan point 0", "the plan")
    wait_for(lambda: len(rig.states) > n_before, "the new posture")
    with rig.lock:
        pos = np.array(rig.states[-1].position)
    theta0, _ = model.joint_from_absolute(np.array([0.0, *plan.phi0]))
    np.testing.assert_allclose(pos[:3], theta0, atol=1e-12)


def test_markers_show_the_leg(rig):
    wait_for(lambda: rig.markers, "markers")
    arr = rig.markers[0]
    assert len(arr.markers) == 4
    links = arr.markers[0]
    assert links.header.frame_id == "wall" and len(links.points) == 5
    pts = model.body_points(RobotParams(), model.absolute_from_joint(
        model.joint_from_absolute(np.array([0.0, *PHI0]))[0], np.sum(RobotParams().l[:3]
                                                                      * np.cos(PHI0))))
    np.testing.assert_allclose([[p.x, p.y] for p in links.points], pts, atol=1e-12)


def test_paced_run_stops_at_stop_time():
    r = Rig(real_time_factor=4.0, hold_until_command=False, stop_time_s=0.03)
    try:
        r.start()
        wait_for(lambda: r.sim.mode is SimMode.STOPPED, "the stop time")
        wait_for(lambda: len(r.moving_states()) >= 30, "30 periods")
        stamps = [stamp_ns(m.header.stamp) for m in r.moving_states()]
        assert stamps[:30] == [(k + 1) * 1_000_000 for k in range(30)]
        assert max(stamps) == 30_000_000
        assert r.sim.schedule.measured_rtf(time.monotonic()) is not None
    finally:
        r.close()


def test_foreign_publisher_is_reported():
    r = Rig(name="intruder")
    try:
        r.start()
        wait_for(lambda: r.last_diag().get("foreign_publishers") == "[/intruder]",
                 "the foreign publisher report")
        with r.lock:
            assert any(level == DiagnosticStatus.WARN and "intruder" in text
                       for level, text in r.diag_levels)
        r.send([0.5, 0.0, 0.0])  # policy report: still applied
        wait_for(lambda: len(r.moving_states()) == 1, "the command applied")
    finally:
        r.close()


def test_foreign_publisher_rejected_by_policy():
    r = Rig(name="intruder", foreign_command_policy="reject")
    try:
        r.start()
        wait_for(lambda: r.last_diag().get("foreign_publishers") == "[/intruder]",
                 "the foreign publisher report")
        r.send([0.5, 0.0, 0.0])
        wait_for(lambda: r.last_diag().get("rejected: foreign publisher") == "1",
                 "the rejection")
        with r.lock:
            assert any(level == DiagnosticStatus.ERROR for level, _ in r.diag_levels)
        assert r.sim.mode is SimMode.HELD and r.last_diag()["applied_torque_nm"] == "[0, 0, 0]"
    finally:
        r.close()


def test_command_timeout_zeroes_the_torque_of_a_silent_commander():
    """A paced run with one command and then silence: the held torque drops to zero on the
    node's own timeout (the monitor died), it says so, and the next command applies again.
    With the timeout off (0) the command is held."""
    r = Rig(real_time_factor=1.0, command_timeout_s=0.05)
    try:
        r.start()
        r.send([-0.4, 0.0, 0.0])
        wait_for(lambda: any(m.effort[0] == -0.4 for m in r.moving_states()), "the torque on")
        wait_for(lambda: r.last_diag().get("command_timeouts") == "1", "the command timeout")
        # the diagnostics go out at the trip, the first zero-torque period after it
        wait_for(lambda: any(m.effort[0] == 0.0 for m in r.moving_states()), "zero torque")
        efforts = [m.effort[0] for m in r.moving_states()]
        first_zero = efforts.index(0.0)
        assert set(efforts[:first_zero]) == {-0.4} and first_zero >= 40  # >= 40 ms of sim
        wait_for(lambda: r.moving_states()[-1].effort[0] == 0.0, "zero torque held")
        with r.lock:
            assert any(level == DiagnosticStatus.WARN and "command timeout" in text
                       for level, text in r.diag_levels)
        r.send([-0.2, 0.0, 0.0])
        wait_for(lambda: r.moving_states()[-1].effort[0] == -0.2, "the next command applied")
    finally:
        r.close()
    r = Rig(real_time_factor=1.0, command_timeout_s=0.0)
    try:
        r.start()
        r.send([-0.4, 0.0, 0.0])
        wait_for(lambda: len(r.moving_states()) >= 300, "0.3 s of sim time")
        assert {m.effort[0] for m in r.moving_states()} == {-0.4}
        assert r.last_diag().get("command_timeouts") == "0"
    finally:
        r.close()


@pytest.mark.parametrize("overrides, text", [
    ({"publish_rate_hz": -1.0}, "parameter publish_rate_hz: -1 is outside"),
    ({"real_time_factor": "fast"}, "parameter real_time_factor: expected a number"),
    ({"initial_phi_rad": [1.0, 2.0]}, "parameter initial_phi_rad: expected 3 values"),
    ({"foreign_command_policy": "ignore"}, "parameter foreign_command_policy: expected one of"),
    ({"bogus": 1}, "parameter bogus: unknown to node sim_node"),
    ({"robot_file": "/nonexistent/robot.yaml"}, "cannot read parameter file"),
])
def test_bad_parameters_fail_configure(overrides, text):
    ctx = Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_ID)
    try:
        sim = SimNode(context=ctx, parameter_overrides=[
            Parameter(k, value=v) for k, v in {"autostart": False, **overrides}.items()])
        logs: list[str] = []
        logger = sim.get_logger()
        original = logger.error
        logger.error = lambda m, *a, **k: (logs.append(m), original(m))[1]  # type: ignore
        assert sim.trigger_configure() == TransitionCallbackReturn.FAILURE
        assert any(text in line for line in logs), logs
        assert sim.schedule is None  # nothing half-configured
        sim.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)




def test_robot_yaml_as_params_file_sets_the_leg():
    """config/robot.yaml given with --params-file (its empty lists arrive unset) gives the
    leg; a robot.* value changes it; robot.* together with robot_file is refused."""
    ctx = Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_ID,
               args=["test", "--ros-args", "--params-file", str(ROOT / "config" / "robot.yaml"),
                     "-p", "sim_node:robot.friction_coefficient:=0.3"])
    try:
        sim = SimNode(context=ctx, parameter_overrides=[Parameter("autostart", value=False)])
        assert sim.trigger_configure() == TransitionCallbackReturn.SUCCESS
        assert sim.params == RobotParams(friction_coefficient=0.3)
        sim.destroy_node()
        both = SimNode(context=ctx, parameter_overrides=[
            Parameter("autostart", value=False),
            Parameter("robot_file", value=str(ROOT / "config" / "robot.yaml"))])
        assert both.trigger_configure() == TransitionCallbackReturn.FAILURE
        assert both.schedule is None
        both.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
