"""The monitor node over real DDS, in-process: plan, joint states, arm, stream, cut.

Each test builds its own rclpy Context, the monitor and a "rig" node standing in for the
optimiser and the actuators, each spun by its own executor thread. The module uses one
ROS_DOMAIN_ID of its own (from the pid) and localhost-only discovery. Waiting for a message
uses a generous deadline (a hang guard, not a timing claim); the one timing claim is the
watchdog's, measured on the steady clock.
"""
from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import threading
import time
from typing import Any, Callable

from conftest import SpinThread, domain_id, plan_message, waiter  # noqa: E402
DOMAIN_ID = domain_id("monitor_node")
os.environ["ROS_DOMAIN_ID"] = str(DOMAIN_ID)
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

import pytest  # noqa: E402
import rclpy  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from lifecycle_msgs.msg import State, Transition  # noqa: E402
from lifecycle_msgs.srv import ChangeState  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.lifecycle import TransitionCallbackReturn  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

from kick_ros.nodes import f64_cdr  # noqa: E402
from kick_ros.nodes.common import (COMMAND_QOS, DIAGNOSTICS_QOS, LATCHED_QOS, STATE_QOS,  # noqa: E402
                                   autostart, status_values)
from kick_ros.contract import MONITOR_STATUS as DIAGNOSTIC_NAME  # noqa: E402
from kick_ros.nodes.monitor_node import MonitorNode  # noqa: E402

POSTURE = (0.6, -1.2, 0.6)
CONTROL_PERIOD = 0.001      # s, the optimiser's rate
WAIT = 10.0                 # s, hang guard for anything that should happen
wait_for = waiter(WAIT)




class Rig:
    """A monitor plus a node that plays optimiser, encoders and actuators."""

    def __init__(self, **overrides: Any) -> None:
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=DOMAIN_ID)
        params = [Parameter(k, value=v) for k, v in overrides.items()]
        self.monitor = MonitorNode(context=self.ctx, parameter_overrides=params)
        self.node = Node("rig", context=self.ctx)
        self.lock = threading.Lock()
        self.commands: list[tuple[float, tuple[float, ...]]] = []
        self.diags: list[dict[str, str]] = []
        n = self.node
        self.plan_pub = n.create_publisher(JointTrajectory, "/kick/plan", LATCHED_QOS)
        self.js_pub = n.create_publisher(JointState, "/joint_states", STATE_QOS)
        self.req_pub = n.create_publisher(Float64MultiArray, "/kick/torque_request",
                                          COMMAND_QOS)
        n.create_subscription(Float64MultiArray, "/effort_controller/commands",
                              self._on_command, COMMAND_QOS)
        n.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, DIAGNOSTICS_QOS)
        self.clients = {name: n.create_client(Trigger, f"/monitor/{name}")
                        for name in ("arm", "disarm", "estop")}
        self.executors = []
        self.threads = []
        for node in (self.monitor, self.node):
            ex = SingleThreadedExecutor(context=self.ctx)
            ex.add_node(node)
            th = SpinThread(ex)
            self.executors.append(ex)
            self.threads.append(th)

    def start(self) -> "Rig":
        ok = autostart(self.monitor)
        assert ok, "monitor failed to configure/activate"
        for th in self.threads:
            th.start()
        wait_for(lambda: self.req_pub.get_subscription_count() >= 1
                 and self.js_pub.get_subscription_count() >= 1
                 and self.plan_pub.get_subscription_count() >= 1
                 and self.node.count_publishers("/effort_controller/commands") >= 1
                 and all(c.service_is_ready() for c in self.clients.values()),
                 "discovery between the rig and the monitor")
        return self

    def close(self) -> None:
        for th in self.threads:
            th.stop()
        self.monitor.destroy_node()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)

    # -- callbacks (executor thread)
    def _on_command(self, msg: Float64MultiArray) -> None:
        with self.lock:
            self.commands.append((time.monotonic(), tuple(msg.data)))

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name == DIAGNOSTIC_NAME:
                values = status_values(status)
                values["_level"] = int.from_bytes(status.level, "little") \
                    if isinstance(status.level, bytes) else int(status.level)
                values["_message"] = status.message
                with self.lock:
                    self.diags.append(values)

    # -- helpers (test thread)
    def received(self) -> list[tuple[float, tuple[float, ...]]]:
        with self.lock:
            return list(self.commands)

    def diag_where(self, key: str, value: str) -> dict[str, str]:
        return self.diag_match(lambda d: d.get(key) == value, f"{key} = {value!r}")

    def diag_match(self, predicate: Callable[[dict], bool], what: str) -> dict[str, str]:
        def find():
            with self.lock:
                return next((d for d in reversed(self.diags) if predicate(d)), None)
        return wait_for(find, f"/diagnostics with {what}")

    def call(self, name: str) -> Trigger.Response:
        future = self.clients[name].call_async(Trigger.Request())
        wait_for(future.done, f"/monitor/{name} response")
        return future.result()

    def publish_plan(self, **kw: Any) -> None:
        self.plan_pub.publish(plan_message(posture=POSTURE, **kw))

    def publish_posture(self, posture=POSTURE) -> None:
        """Publish one joint state and wait until the monitor has taken it."""
        before = self.monitor.logic._posture_time
        msg = JointState(name=["ankle", "knee", "hip", "rail"], position=[*posture, 0.55],
                         velocity=[0.0] * 4, effort=[0.0] * 4)
        msg.header.stamp = self.node.get_clock().now().to_msg()
        self.js_pub.publish(msg)
        wait_for(lambda: self.monitor.logic._posture_time != before, "posture at the monitor")

    def send(self, data, *, dims=None) -> float:
        msg = Float64MultiArray(data=[float(v) for v in data])
        self.req_pub.publish(msg)
        return time.monotonic()

    def stream(self, data, n: int, period: float = CONTROL_PERIOD) -> float:
        """n commands at the control rate (steady-clock paced, sleeping so that the
        executor threads get the GIL); time of the last one."""
        t0 = time.monotonic()
        last = t0
        for k in range(n):
            delay = t0 + k * period - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            last = self.send(data)
        return last

    def ready_and_arm(self, **plan_kw: Any) -> None:
        self.publish_plan(**plan_kw)
        self.diag_where("plan", "ok")
        self.publish_posture()
        response = self.call("arm")
        assert response.success, response.message
        self.diag_where("state", "ARMED")


@pytest.fixture
def rig_factory():
    # The monitor, the rig and the test share one interpreter here (separate processes in
    # use): hand the GIL over every 0.2 ms rather than every 5 ms, as threads would get it.
    switch = sys.getswitchinterval()
    sys.setswitchinterval(0.0002)
    rigs: list[Rig] = []

    def make(**overrides: Any) -> Rig:
        rig = Rig(**overrides)
        rigs.append(rig)
        return rig.start()

    yield make
    for rig in rigs:
        rig.close()
    sys.setswitchinterval(switch)


def n_forwarded_nonzero(rig: Rig) -> int:
    return sum(1 for _, d in rig.received() if any(v != 0.0 for v in d))


def first_zero_after(commands, t: float):
    return next(((tr, d) for tr, d in commands if tr > t and all(v == 0.0 for v in d)), None)


# ----------------------------------------------------------------------------- tests
def test_arm_refusals_then_forwarding_with_clamp_and_disarm(rig_factory):
    # Single commands, not a stream (long watchdog); 204 N^2 m^2 held for seconds (big budget).
    # (hold_time_scale 0: held one check period, so the forwarding rule leaves them as sent)
    rig = rig_factory(watchdog_timeout_s=5.0, alpha_n2m2s=500.0, hold_time_scale=0.0)
    zeros_at_activate = rig.received()
    response = rig.call("arm")
    assert not response.success and response.message.startswith("no plan")
    rig.publish_plan(J=600.0, t_f=1e4)                        # over alpha (1 + tol) = 550
    rig.diag_match(lambda d: d.get("plan", "").startswith("plan over budget: J = 600"),
                   "the plan refused")
    response = rig.call("arm")
    assert not response.success and response.message.startswith("plan over budget")
    rig.publish_plan()
    rig.diag_where("plan", "ok")
    rig.publish_posture((POSTURE[0], POSTURE[1] + 0.2, POSTURE[2]))
    response = rig.call("arm")
    assert not response.success and response.message.startswith("posture mismatch")
    assert "knee" in response.message
    rig.ready_and_arm()
    assert rig.send([1.0, -2.0, 0.5])
    wait_for(lambda: n_forwarded_nonzero(rig) == 1, "the first forwarded command")
    rig.send([25.0, -2.0, -11.0])                              # limits are 10 N m
    wait_for(lambda: n_forwarded_nonzero(rig) == 2, "the clamped command")
    got = [d for _, d in rig.received() if any(v != 0.0 for v in d)]
    assert got == [(1.0, -2.0, 0.5), (10.0, -2.0, -10.0)]
    diag = rig.diag_where("commands_clamped", "1")
    assert diag["state"] == "ARMED", diag["_message"]
    assert diag["values_clamped"] == "2"
    before = len(rig.received())
    response = rig.call("disarm")
    assert response.success
    wait_for(lambda: len(rig.received()) > before, "zeros on disarm")
    assert rig.received()[-1][1] == (0.0, 0.0, 0.0)
    rig.diag_where("state", "DISARMED")
    rig.send([1.0, 1.0, 1.0])                                 # not armed: rejected, counted
    diag = rig.diag_where("rejected.not armed", "1")
    assert diag["arm_refused.no plan"] == "1" and diag["arm_refused.posture mismatch"] == "1"
    assert zeros_at_activate == [] or zeros_at_activate[-1][1] == (0.0, 0.0, 0.0)


@pytest.mark.parametrize("bad, reason", [([math.nan, 0.0, 0.0], "non-finite"),
                                         ([1.0, 2.0], "wrong length"),
                                         ([0.0, math.inf, 0.0], "non-finite")])
def test_bad_command_cuts_torque_with_reason(rig_factory, bad, reason):
    rig = rig_factory()
    rig.ready_and_arm()
    rig.stream([0.5, 0.5, 0.5], 5)
    # The bad command follows the stream at once: waiting here for the forwarded commands'
    # round trip first can outlast the 10 ms watchdog on a loaded machine, and then the
    # (correct) stale-commands fault comes before the bad command.
    t_bad = rig.send(bad)
    wait_for(lambda: n_forwarded_nonzero(rig) == 5, "5 forwarded commands")
    wait_for(lambda: first_zero_after(rig.received(), t_bad), "zeros after the bad command")
    diag = rig.diag_where("fault_reason", reason)
    assert diag["state"] == "FAULT" and diag["_message"].startswith(f"FAULT: {reason}")
    assert diag["_level"] == 2                                # DiagnosticStatus.ERROR
    rig.stream([0.5, 0.5, 0.5], 3)                            # latched: nothing more forwarded
    rig.diag_where("rejected.fault latched", "3")
    assert n_forwarded_nonzero(rig) == 5


def test_budget_exhaustion_cuts_torque_with_reason(rig_factory):
    # |tau|^2 = 1 N^2 m^2 at 1 kHz against a budget of 0.02 N^2 m^2 s: about 20 commands.
    # hold_time_scale 0 (a command counts as held one check period): the stream spends the
    # budget and the check cuts it; at real-time limits the forwarding rule scales instead
    # (test_timed_execution.py)
    rig = rig_factory(alpha_n2m2s=0.02, budget_tolerance=0.0, torque_limit_nm=[1.0, 1.0, 1.0],
                      budget_clock="steady", hold_time_scale=0.0)
    rig.ready_and_arm(J=0.01)
    rig.stream([1.0, 0.0, 0.0], 60)
    diag = rig.diag_where("fault_reason", "budget exhausted")
    limits = rig.monitor.logic.limits
    used = float(diag["budget_used_n2m2s"])
    # Live over DDS on a shared machine the cut is as late as the monitor's timer: the
    # exact bound (budget + check_period * sum limit^2) is the logic's, asserted with an
    # injected clock in test_monitor_logic.py / test_monitor_hostile.py; here behaviour
    # and reason, and a generous bound (50 ms of lateness at the held 1 N^2 m^2).
    slack = 0.05
    # the check cuts a held command that would overspend before the next check: at most
    # one period of it short of the budget, never (beyond lateness) past it
    assert limits.budget - limits.check_period_s * 1.0 <= used <= limits.budget + slack
    # What reached the actuators, integrated (zero-order hold) on the receiver's clock.
    cmds = rig.received()
    i0 = next(i for i, (_, d) in enumerate(cmds) if d == (1.0, 0.0, 0.0))
    integral = sum((cmds[i + 1][0] - cmds[i][0]) * sum(v * v for v in cmds[i][1])
                   for i in range(i0, len(cmds) - 1))
    assert cmds[-1][1] == (0.0, 0.0, 0.0)
    assert integral <= limits.budget + limits.overshoot_bound + slack
    assert 1 <= n_forwarded_nonzero(rig) < 60                 # cut before the stream ended


def test_stale_commands_cut_never_before_the_watchdog_timeout(rig_factory):
    timeout, trials, n = 0.010, 5, 15
    rig = rig_factory(watchdog_timeout_s=timeout)
    # Steady-clock time of every publish on /effort_controller/commands by the monitor
    # (the real publisher still publishes: this only notes when).
    # Each publish is noted with the monitor's own last steady-clock reading before it: on a
    # loaded machine the callback can wait for the GIL (up to its 5 ms switch interval)
    # between deciding on a command and publishing it, so the last good command's publish
    # can be late by that much and its gap to the cut shorter than the timeout. The
    # watchdog runs from the decision, and that is what is measured.
    published: list[tuple[float, tuple[float, ...]]] = []
    publisher = rig.monitor._cmd_pub
    real_publish = publisher.publish
    logic = rig.monitor.logic
    real_steady, readings = logic._steady, [0.0]

    def noting_steady():
        readings[0] = real_steady()
        return readings[0]

    def noting_publish(msg):
        published.append((readings[0], f64_cdr.decode(msg)[2]))   # the monitor writes bytes
        real_publish(msg)

    logic._steady = noting_steady
    publisher.publish = noting_publish
    rig.ready_and_arm()
    at_monitor, at_actuator, own_age_ms, stalled = [], [], [], 0
    for trial in range(trials):
        good = (0.3, 0.2, 0.1 + 0.01 * trial)
        t0 = time.monotonic()
        rig.stream(good, n)
        diag = rig.diag_match(lambda d: d.get("faults.stale commands") == str(trial + 1),
                              f"stale fault {trial + 1}")
        own_age_ms.append(float(diag["stale_after_ms"]))
        wait_for(lambda: first_zero_after(rig.received(), t0), "zeros at the actuator side")
        sent = [(t, d) for t, d in published if t >= t0]
        last_good = max(t for t, d in sent if d == good)
        if sum(1 for _, d in sent if d == good) < n:
            stalled += 1                       # this machine stalled > timeout mid-stream:
        else:                                  # a correct cut, but not the one measured
            at_monitor.append(first_zero_after(sent, last_good)[0] - last_good)
            cmds = [(t, d) for t, d in rig.received() if t >= t0]
            rx_good = max(t for t, d in cmds if d == good)
            at_actuator.append(first_zero_after(cmds, rx_good)[0] - rx_good)
        rig.publish_posture()
        response = rig.call("arm")
        assert response.success and "cleared fault: stale commands" in response.message
    print(f"stale: last good command to first zero over {len(at_monitor)} trials "
          f"({stalled} stalled mid-stream): at the monitor "
          f"{', '.join(f'{1e3 * v:.2f}' for v in at_monitor)} ms; at the actuator side "
          f"{', '.join(f'{1e3 * v:.2f}' for v in at_actuator)} ms")
    assert at_monitor, f"{stalled} of {trials} streams stalled on this machine"
    # never before a whole timeout, on the monitor's own steady clock: from the reception of
    # the last valid command to the cut
    assert min(own_age_ms) >= 1e3 * timeout, own_age_ms
    # the same seen from what it published: from the decision to forward the last good
    # command to the decision to send zeros (both the monitor's steady-clock readings)
    assert min(at_monitor) >= timeout, at_monitor
    # Latency is a benchmark's figure (bench/watchdog_trials.py, docs/reliability.md): on
    # a loaded CI machine the timer is late by scheduling, so only a generous bound here;
    # the exact rule (cut at the first check at or after the deadline) is asserted with an
    # injected clock in the logic tests.
    assert max(at_monitor) <= timeout + 0.1


def test_estop_latches_and_rearm_clears(rig_factory):
    rig = rig_factory(watchdog_timeout_s=5.0)
    rig.ready_and_arm()
    rig.stream([0.4, 0.0, 0.0], 5)
    wait_for(lambda: n_forwarded_nonzero(rig) == 5, "5 forwarded commands")
    t = time.monotonic()
    response = rig.call("estop")
    assert response.success
    wait_for(lambda: first_zero_after(rig.received(), t), "zeros after the e-stop")
    rig.diag_where("fault_reason", "e-stop")
    rig.send([0.4, 0.0, 0.0])
    rig.diag_where("rejected.fault latched", "1")
    response = rig.call("disarm")                             # does not clear the fault
    assert response.success and "fault still latched" in response.message
    rig.diag_where("state", "FAULT")
    rig.publish_posture()
    response = rig.call("arm")
    assert response.success and "cleared fault: e-stop" in response.message
    rig.send([0.4, 0.0, 0.0])
    wait_for(lambda: n_forwarded_nonzero(rig) == 6, "forwarding after re-arm")


def test_bad_parameter_fails_configure_and_nothing_is_published():
    ctx = Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_ID)
    try:
        node = MonitorNode(context=ctx, parameter_overrides=[
            Parameter("watchdog_timeout_s", value=-0.01), Parameter("torque_limit_nm", value=[1.0])])
        assert node.trigger_configure() == TransitionCallbackReturn.FAILURE
        assert node._state_machine.current_state[0] == State.PRIMARY_STATE_UNCONFIGURED
        assert node.count_publishers("/effort_controller/commands") == 0
        assert node.logic is None
        node.destroy_node()
        node = MonitorNode(context=ctx, parameter_overrides=[
            Parameter("check_period_s", value=0.05)])          # > watchdog_timeout_s
        assert node.trigger_configure() == TransitionCallbackReturn.FAILURE
        node.destroy_node()
        node = MonitorNode(context=ctx, parameter_overrides=[
            Parameter("alpha_n2m2s", value=1), Parameter("torque_limit_nm", value=[5, 6, 7])])
        assert node.trigger_configure() == TransitionCallbackReturn.SUCCESS  # ints as doubles
        assert node.logic.limits.torque_limit_nm == (5.0, 6.0, 7.0)
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def test_deactivate_sends_zeros_and_stops_forwarding(rig_factory):
    rig = rig_factory(watchdog_timeout_s=5.0)
    rig.ready_and_arm()
    rig.stream([0.4, 0.0, 0.0], 3)
    wait_for(lambda: n_forwarded_nonzero(rig) == 3, "3 forwarded commands")
    t = time.monotonic()
    client = rig.node.create_client(ChangeState, "/monitor/change_state")
    assert client.wait_for_service(timeout_sec=WAIT)
    future = client.call_async(ChangeState.Request(
        transition=Transition(id=Transition.TRANSITION_DEACTIVATE)))
    wait_for(future.done, "/monitor/change_state response")
    assert future.result().success
    wait_for(lambda: first_zero_after(rig.received(), t), "zeros on deactivate")
    rig.stream([0.4, 0.0, 0.0], 3)
    assert rig.call("arm").message.startswith("node inactive")
    assert n_forwarded_nonzero(rig) == 3



# ----------------------------------------------------------------------------- common.py
from kick_ros.core.errors import ParameterError  # noqa: E402
from kick_ros.nodes.common import (ParamSpec, ThrottledLog, declare_parameters,  # noqa: E402
                                   diagnostic_status, format_value)


@pytest.mark.parametrize("spec, value, expected", [
    (ParamSpec("x", 0.1, "d", range=(0.0, 1.0)), 1, 1.0),
    (ParamSpec("x", 0.1, "d", range=(0.0, 1.0)), 0.0, 0.0),
    (ParamSpec("x", [1.0, 2.0, 3.0], "d", length=3), [4, 5, 6], [4.0, 5.0, 6.0]),
    (ParamSpec("x", 3, "d", range=(1, 5)), 5, 5),
    (ParamSpec("x", "ros", "d", choices=("ros", "steady")), "steady", "steady"),
    (ParamSpec("x", True, "d"), False, False),
])
def test_param_spec_accepts_and_converts(spec, value, expected):
    got = spec.coerce(value)
    assert got == expected and type(got) is type(expected)


@pytest.mark.parametrize("spec, value, needle", [
    (ParamSpec("x", 0.1, "d", range=(0.0, 1.0), low_open=True), 0.0, "outside (0, 1]"),
    (ParamSpec("x", 0.1, "d", range=(0.0, 1.0)), 1.5, "outside [0, 1]"),
    (ParamSpec("x", 0.1, "d"), math.nan, "must be finite"),
    (ParamSpec("x", 0.1, "d"), "0.1", "expected a number"),
    (ParamSpec("x", 0.1, "d"), True, "expected a number"),
    (ParamSpec("x", 3, "d"), 3.5, "expected an integer"),
    (ParamSpec("x", [1.0, 2.0, 3.0], "d", length=3), [1.0], "expected 3 values, got 1"),
    (ParamSpec("x", [1.0, 2.0, 3.0], "d", range=(0.0, 5.0)), [1.0, 9.0], "x[1]: 9 is outside"),
    (ParamSpec("x", [1.0, 2.0, 3.0], "d"), 2.0, "expected a list of numbers"),
    (ParamSpec("x", "ros", "d", choices=("ros", "steady")), "wall", "expected one of ros"),
    (ParamSpec("x", True, "d"), 1, "expected true or false"),
])
def test_param_spec_errors_are_one_line_naming_the_parameter(spec, value, needle):
    with pytest.raises(ParameterError) as err:
        spec.coerce(value)
    text = str(err.value)
    assert text.startswith("parameter x") and needle in text and "\n" not in text


def test_declared_parameters_carry_descriptors_and_unknown_overrides_are_errors():
    ctx = Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_ID)
    try:
        node = Node("params_probe", context=ctx, parameter_overrides=[
            Parameter("a", value=2), Parameter("typo", value=1.0),
            Parameter("robot.lengths_m", value=[0.1, 0.2, 0.3, 0.4])])
        specs = [ParamSpec("a", 0.5, "the a", unit="s", range=(0.0, 10.0)),
                 ParamSpec("b", [1.0, 1.0, 1.0], "the b", unit="N m", range=(0.0, 5.0),
                           length=3)]
        errors = declare_parameters(node, specs, ignore_prefixes=("robot.",))
        assert errors == [f"parameter typo: unknown to node params_probe (known: a, b)"]
        assert node.get_parameter("a").value == 2.0
        desc = node.describe_parameter("a")
        assert desc.read_only and desc.description == "the a [s]"
        assert desc.floating_point_range[0].to_value == 10.0
        assert "each element in [0, 5]" in node.describe_parameter("b").additional_constraints
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


class _Lines:
    """Collects log lines (an rclpy logger's ``warning`` interface)."""

    def __init__(self) -> None:
        self.lines: list[str] = []

    def warning(self, text: str) -> None:
        self.lines.append(text)


def test_throttled_log_reports_the_first_then_counts_the_rest():
    clock, out = [0.0], _Lines()
    log = ThrottledLog(out, period_s=1.0, clock=lambda: clock[0])
    assert log.warning("a", "bad a")
    assert not log.warning("a", "bad a") and not log.warning("a", "bad a")
    assert log.warning("b", "bad b")                          # keys are independent
    clock[0] = 1.0
    assert log.warning("a", "bad a")
    assert out.lines == ["bad a", "bad b", "bad a (+2 more like it since the last report)"]


def test_diagnostic_status_formats_values():
    status = diagnostic_status("n", "ERROR", "m", {"f": 0.1 + 0.2, "l": [1.0, 2.5], "n": None,
                                                   "b": True, "i": 3})
    assert status.level == DiagnosticStatus.ERROR and status.hardware_id == "kick_leg"
    assert status_values(status) == {"f": "0.3", "l": "[1, 2.5]", "n": "", "b": "true",
                                     "i": "3"}
    assert format_value(1e-12) == "1e-12"
    with pytest.raises(ValueError, match="level"):
        diagnostic_status("n", "BAD", "m", {})


# ----------------------------------------------------------------------------- the executable
MONITOR_EXE = os.path.join(os.path.dirname(sys.executable), "monitor")


def test_executable_exits_with_a_one_line_error_on_a_bad_parameter():
    proc = subprocess.run([MONITOR_EXE, "--ros-args", "-p", "posture_tolerance_rad:=-0.1"],
                          capture_output=True, text=True, timeout=60,
                          env={**os.environ, "ROS_DOMAIN_ID": str(DOMAIN_ID)})
    assert proc.returncode == 1
    errors = [ln for ln in proc.stderr.splitlines() if "[ERROR]" in ln]
    assert len(errors) == 1 and "parameter posture_tolerance_rad: -0.1 is outside [0, " \
        in errors[0]


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@pytest.mark.parametrize("sig, preexec", [
    (signal.SIGTERM, None),
    # Started with SIGINT ignored (a background job of a non-interactive shell, nohup):
    # Python would keep ignoring it and the monitor could only be SIGKILLed, sending no
    # zeros (bench/recorder_load.py starts it so). run_node installs its own handler.
    (signal.SIGINT, _ignore_sigint)], ids=["sigterm", "sigint-ignored-at-start"])
def test_executable_sends_zeros_on_sigterm_and_sigint(sig, preexec):
    ctx = Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_ID)
    node = Node("listener", context=ctx)
    got: list[tuple[float, ...]] = []
    diags: list[DiagnosticArray] = []
    node.create_subscription(Float64MultiArray, "/effort_controller/commands",
                             lambda m: got.append(tuple(m.data)), COMMAND_QOS)
    node.create_subscription(DiagnosticArray, "/diagnostics", diags.append, DIAGNOSTICS_QOS)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    th = SpinThread(ex)
    th.start()
    proc = subprocess.Popen([MONITOR_EXE],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env={**os.environ, "ROS_DOMAIN_ID": str(DOMAIN_ID)},
                            preexec_fn=preexec)
    try:
        # Its diagnostics reaching us means its participant has matched ours (endpoints of a
        # participant are announced together).
        wait_for(lambda: diags, "diagnostics of the monitor process")
        n_before = len(got)                 # the zeros of activation may predate discovery
        proc.send_signal(sig)
        assert proc.wait(timeout=WAIT) == 0
        wait_for(lambda: len(got) > n_before, "zeros sent on the way out")
        assert got[-1] == (0.0, 0.0, 0.0)
    finally:
        if proc.poll() is None:
            proc.kill()
        th.stop()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def test_requests_come_in_on_the_intake_and_none_is_reported_lost(rig_factory):
    rig = rig_factory(watchdog_timeout_s=5.0)
    rig.ready_and_arm()
    rig.stream([0.1, 0.1, 0.1], 200)                # 0.006 N^2 m^2 s of the budget
    diag = rig.diag_match(lambda d: d.get("commands_forwarded") == "200", "200 forwarded")
    assert diag["requests_taken"] == diag["commands_received"] == "200"
    assert diag["requests_lost"] == "0" and diag["requests_lost_gaps"] == "0"
    assert diag["request_publishers"] == "1"
    assert float(diag["request_handle_p99_ms"]) > 0.0
    assert {"gc_collections", "gc_pause_max_ms", "gc_automatic"} <= set(diag)
    summary = rig.monitor.summary()
    assert summary["requests_lost"] == 0 and summary["requests_taken"] == 200
