"""The optimiser node: its stream as a plain class, then the node over real DDS with a rig
standing in for the monitor (arm/disarm services, diagnostics) and the simulator (/clock).

Each DDS test builds its own rclpy Context on this module's ROS_DOMAIN_ID (from the pid)
with localhost-only discovery, spins every node in its own executor thread and shuts all
down. Waits are hang guards, not timing claims.
"""
from __future__ import annotations

import math
import os
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from conftest import SpinThread, domain_id, waiter  # noqa: E402
DOMAIN_ID = domain_id("optimizer_node")
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

import rclpy  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

from kick_ros.cli.simulate import default_plan_path  # noqa: E402
from kick_ros.core.errors import OptimizerSettingsError, ParameterError, PlanError  # noqa: E402
from kick_ros.core.model import joint_from_absolute  # noqa: E402
from kick_ros.core.plan import load_plan  # noqa: E402
from kick_ros.core.plan_source import PlanSource  # noqa: E402
from kick_ros.core.simulate import simulate  # noqa: E402
from kick_ros.core.zoh import period_mean_torques, stream_J  # noqa: E402
from kick_ros.nodes.common import (COMMAND_QOS, DIAGNOSTICS_QOS, LATCHED_QOS,  # noqa: E402
                                   STATE_QOS, diagnostic_status, status_values)
from kick_ros.nodes.messages import clock_msg, time_msg, trajectory_arrays  # noqa: E402
from kick_ros.contract import OPTIMIZER_STATUS as DIAGNOSTIC_NAME  # noqa: E402
from kick_ros.nodes.optimizer_node import PARAMS, OptimizerNode  # noqa: E402
from kick_ros.streaming.torque_stream import StreamState, TorqueStream  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PLAN = load_plan(default_plan_path())
RATE = 1000.0
WAIT = 20.0
wait_for = waiter(WAIT)



# ------------------------------------------------------------------ plain logic
def test_stream_one_command_per_period_skips_counted_done_at_the_end():
    tau = np.arange(15, dtype=float).reshape(5, 3)
    s = TorqueStream(tau, 1000.0)
    assert s.state is StreamState.WAITING and s.due(0) is None
    assert s.start(2_000_000) == (0, (0.0, 1.0, 2.0))
    assert s.due(2_000_000) is None and s.due(2_999_999) is None  # still period 0
    assert s.due(3_000_000) == (1, (3.0, 4.0, 5.0))
    assert s.due(3_000_000) is None                               # sent once
    assert s.due(5_500_000) == (3, (9.0, 10.0, 11.0)) and s.skipped == 1  # jumped over 2
    assert s.due(6_000_000) == (4, (12.0, 13.0, 14.0))
    assert s.due(7_000_000) is None and s.state is StreamState.DONE
    assert s.sent == 4 and s.skipped == 1
    s2 = TorqueStream(tau, 1000.0)
    s2.start(0)
    s2.abort()
    assert s2.state is StreamState.ABORTED and s2.due(1_000_000) is None
    for bad in (np.zeros((0, 3)), np.zeros((3, 2)), np.full((2, 3), np.nan)):
        with pytest.raises(ValueError):
            TorqueStream(bad, 1000.0)


def test_config_file_matches_the_defaults():
    doc = yaml.safe_load((ROOT / "config" / "optimizer_node.yaml").read_text())
    values = dict(doc["optimizer"]["ros__parameters"])
    assert values.pop("use_sim_time") is True
    assert set(values) == {p.name for p in PARAMS}
    for p in PARAMS:
        assert values[p.name] == p.default, p.name


# ------------------------------------------------------------------ over DDS
class FakeMonitor:
    """Plays the monitor (arm/disarm services, /diagnostics) and the simulator (/clock)."""

    def __init__(self, ctx: Context, *, refusals: int = 0) -> None:
        self.node = Node("monitor", context=ctx)
        self.lock = threading.Lock()
        self.refusals = refusals
        self.arm_calls = 0
        self.disarm_calls = 0
        self.plans: list[JointTrajectory] = []
        self.commands: list[tuple[float, ...]] = []
        self.optimizer_diags: list[dict[str, str]] = []
        n = self.node
        n.create_service(Trigger, "/monitor/arm", self._arm)
        n.create_service(Trigger, "/monitor/disarm", self._disarm)
        n.create_subscription(JointTrajectory, "/kick/plan", self._plan, LATCHED_QOS)
        n.create_subscription(Float64MultiArray, "/kick/torque_request", self._cmd,
                              COMMAND_QOS)
        n.create_subscription(DiagnosticArray, "/diagnostics", self._diag, DIAGNOSTICS_QOS)
        self.clock = n.create_publisher(Clock, "/clock", STATE_QOS)
        self.diag = n.create_publisher(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)

    def _arm(self, req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        with self.lock:
            self.arm_calls += 1
            ok = self.arm_calls > self.refusals
        res.success, res.message = ok, ("armed" if ok else "posture mismatch: not yet")
        return res

    def _disarm(self, req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        with self.lock:
            self.disarm_calls += 1
        res.success, res.message = True, "zeros sent"
        return res

    def _plan(self, msg: JointTrajectory) -> None:
        with self.lock:
            self.plans.append(msg)

    def _cmd(self, msg: Float64MultiArray) -> None:
        with self.lock:
            self.commands.append(tuple(msg.data))

    def _diag(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            if st.name == DIAGNOSTIC_NAME:
                with self.lock:
                    self.optimizer_diags.append(status_values(st))

    def n_commands(self) -> int:
        with self.lock:
            return len(self.commands)

    def tick(self, k: int) -> None:
        self.clock.publish(clock_msg(k * 1_000_000))

    def report_state(self, state: str) -> None:
        st = diagnostic_status("kick_ros/monitor", "ERROR" if state == "FAULT" else "OK",
                               state, {"state": state})
        msg = DiagnosticArray(status=[st])
        msg.header.stamp = time_msg(0)
        self.diag.publish(msg)


class Rig:
    def __init__(self, *, plan: Any = None, refusals: int = 0, **overrides: Any) -> None:
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=DOMAIN_ID)
        self.fake = FakeMonitor(self.ctx, refusals=refusals)
        params = {"use_sim_time": True, "arm_retry_period_s": 0.05, "diagnostics_rate_hz": 20.0,
                  **overrides}
        if plan is None and "plan_file" not in params and "preset" not in params:
            params["plan_file"] = str(default_plan_path())
        self.opt = OptimizerNode(plan=plan, context=self.ctx, parameter_overrides=[
            Parameter(k, value=v) for k, v in params.items()])
        self.executors, self.threads = [], []
        for node in (self.opt, self.fake.node):
            ex = SingleThreadedExecutor(context=self.ctx)
            ex.add_node(node)
            self.executors.append(ex)
            self.threads.append(SpinThread(ex))
        for th in self.threads:
            th.start()

    def close(self) -> None:
        for th in self.threads:
            th.stop()
        self.opt.destroy_node()
        self.fake.node.destroy_node()
        rclpy.shutdown(context=self.ctx)


@pytest.fixture
def rig(request):
    r = Rig(**getattr(request, "param", {}))
    try:
        yield r
    finally:
        r.close()


def test_plan_message_carries_the_prediction(rig):
    """Points at 1 kHz plus t_f, strictly increasing; point 0 is the initial posture at
    rest; positions and rates are the simulator's, efforts the plan's torques."""
    msg = wait_for(lambda: rig.fake.plans and rig.fake.plans[0], "/kick/plan")
    arr = trajectory_arrays(msg)
    assert list(msg.joint_names) == ["ankle", "knee", "hip"]
    assert np.all(np.diff(arr.times) > 0.0) and arr.times[0] == 0.0
    assert np.any(np.isclose(arr.times, PLAN.t_f, atol=1e-9))
    exact = simulate(PLAN)
    assert arr.times[-1] >= max(PLAN.t_f, exact.takeoff_time)
    theta0, _ = joint_from_absolute(np.array([0.0, *PLAN.phi0]))
    np.testing.assert_allclose(arr.positions[0], theta0, atol=1e-15)
    np.testing.assert_array_equal(arr.velocities[0], 0.0)
    np.testing.assert_allclose(arr.efforts, PLAN.torque(arr.times), atol=1e-12)
    grid = simulate(PLAN, sample_rate_hz=RATE, horizon=0.08, stop_at_takeoff=False).trajectory
    for k in (1, 20, 50, 80):
        i = int(np.argmin(np.abs(arr.times - k / RATE)))
        np.testing.assert_allclose(arr.positions[i], grid.theta[k], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(arr.velocities[i], grid.dtheta[k], rtol=1e-9, atol=1e-9)
    d = wait_for(lambda: rig.fake.optimizer_diags and rig.fake.optimizer_diags[-1],
                 "optimizer diagnostics")
    assert float(d["predicted_takeoff_velocity_mps"]) == pytest.approx(exact.takeoff_velocity,
                                                                       rel=1e-8)
    assert float(d["plan_J_n2m2s"]) == pytest.approx(PLAN.J)


@pytest.mark.parametrize("rig", [{"refusals": 2}], indirect=True)
def test_arms_then_streams_one_period_mean_per_clock_tick(rig):
    fake = rig.fake
    wait_for(lambda: fake.n_commands() >= 1, "the first command after arming")
    assert fake.arm_calls == 3  # refused twice, retried
    expected = period_mean_torques(PLAN, RATE, len(rig.opt.stream))
    assert len(expected) == math.ceil(PLAN.t_f * RATE - 1e-9) + 10  # plan + 10 ms of zeros
    for k in range(1, len(expected)):
        fake.tick(k)
        wait_for(lambda: fake.n_commands() >= k + 1, f"command {k}")
    fake.tick(len(expected))  # the end of the last period: the stream is done
    wait_for(lambda: fake.disarm_calls == 1, "the disarm call")
    with fake.lock:
        got = np.array(fake.commands)
    np.testing.assert_array_equal(got, expected)
    assert rig.opt.stream.state is StreamState.DONE and rig.opt.stream.skipped == 0
    assert rig.opt.stream_J == pytest.approx(stream_J(expected, RATE)) and \
        rig.opt.stream_J <= PLAN.J


@pytest.mark.parametrize("rig", [{"arm_monitor": False}], indirect=True)
def test_starts_on_the_monitors_armed_report_and_aborts_on_fault(rig):
    fake = rig.fake
    wait_for(lambda: fake.node.count_subscribers("/diagnostics") >= 1, "discovery")
    time.sleep(0.2)
    assert fake.n_commands() == 0 and fake.arm_calls == 0
    fake.report_state("ARMED")
    wait_for(lambda: fake.n_commands() == 1, "the first command")
    fake.tick(1)
    wait_for(lambda: fake.n_commands() == 2, "the second command")
    fake.report_state("FAULT")
    wait_for(lambda: rig.opt.stream.state is StreamState.ABORTED, "the abort")
    fake.tick(2)
    fake.tick(3)
    wait_for(lambda: fake.optimizer_diags and fake.optimizer_diags[-1]["stream"] == "aborted",
             "the aborted report")
    assert fake.n_commands() == 2 and fake.arm_calls == 0


@pytest.mark.parametrize("rig", [{"use_sim_time": False, "control_rate_hz": 200.0}],
                         indirect=True)
def test_wall_clock_mode_streams_on_a_timer(rig):
    """Without sim time (hardware) a timer at the control rate drives the stream; every
    period is sent or counted as skipped, in order, never late."""
    wait_for(lambda: rig.opt.stream.state is StreamState.DONE, "the end of the stream")
    s = rig.opt.stream
    assert s.sent + s.skipped == len(s)
    expected = period_mean_torques(PLAN, 200.0, len(s))
    with rig.fake.lock:
        got = [tuple(c) for c in rig.fake.commands]
    assert len(got) == s.sent and got[0] == tuple(expected[0])
    j = 0  # the commands are the expected rows in order, some (the skipped) left out
    for c in got:
        while j < len(expected) and tuple(expected[j]) != c:
            j += 1
        assert j < len(expected), f"command {c} out of order"
        j += 1


def _tiny_preset(cache: Path) -> dict[str, Any]:
    return {"preset": "quick", "presets.quick.population_size": 8,
            "presets.quick.generations": 3, "seed": 5, "workers": 1,
            "cache_dir": str(cache), "arm_monitor": False}


def test_de_run_is_cached_by_its_settings(tmp_path):
    first = Rig(**_tiny_preset(tmp_path / "cache"), output_file=str(tmp_path / "plan.yaml"))
    try:
        assert first.opt.plan_source.kind == "de"
        plan = first.opt.plan
        assert plan.h == 10 and plan.extra["settings"]["population_size"] == 8
    finally:
        first.close()
    saved = load_plan(tmp_path / "plan.yaml")
    np.testing.assert_array_equal(saved.a, plan.a)
    second = Rig(**_tiny_preset(tmp_path / "cache"))
    try:
        assert second.opt.plan_source == PlanSource.de_run(first.opt.plan_source.path, cached=True)
        np.testing.assert_array_equal(second.opt.plan.a, plan.a)
    finally:
        second.close()
    third = Rig(**{**_tiny_preset(tmp_path / "cache"), "seed": 6})  # other settings: a miss
    try:
        assert third.opt.plan_source.kind == "de"
    finally:
        third.close()


@pytest.mark.parametrize("overrides, error, text", [
    ({"preset": "nonesuch"}, ParameterError, "parameter preset: unknown preset 'nonesuch'"),
    ({"plan_file": "/nonexistent/plan.yaml"}, PlanError, "cannot read plan"),
    ({"case": "lob"}, ParameterError, "parameter case: expected one of impact, push"),
    ({"control_rate_hz": 0.0}, ParameterError, "parameter control_rate_hz: 0 is outside"),
    ({"bogus": True}, ParameterError, "parameter bogus: unknown to node optimizer"),
    ({"preset": "quick", "presets.quick.nonesuch": 3}, OptimizerSettingsError, "nonesuch"),
    ({"preset": "quick", "presets.quick.generations": -1}, OptimizerSettingsError,
     "generations"),
])
def test_bad_parameters_are_one_line_errors(overrides, error, text):
    ctx = Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_ID)
    try:
        with pytest.raises(error) as info:
            OptimizerNode(context=ctx, parameter_overrides=[
                Parameter(k, value=v) for k, v in overrides.items()])
        assert text in str(info.value) and "\n" not in str(info.value)
    finally:
        rclpy.shutdown(context=ctx)
