"""motor_bridge executes the monitor's timed plan as sim_node does, over real DDS, against
the emulated rig on python-can's virtual bus (both in this process): each period gets the
plan's torque at its time on the node clock (zero before the start and after the end), an
empty plan and a direct command cancel to zero, a heartbeat that goes stale stops the
motors (zero, exit motor mode, latched fault), and a malformed plan is counted, never
applied. Each test has its own rclpy Context on this module's ROS_DOMAIN_ID and its own CAN
channel; waits are hang guards, not timing claims."""
from __future__ import annotations

import os
import threading
import time
from typing import Any

import numpy as np
import pytest

from conftest import domain_id, waiter  # noqa: E402
DOMAIN_ID = domain_id("motor_bridge_timed")
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

import can  # noqa: E402
from rclpy.lifecycle import TransitionCallbackReturn  # noqa: E402
from std_msgs.msg import Float64MultiArray, Header  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

from kick_ros.actuator import HeldProfile  # noqa: E402
from kick_ros.contract import MONITOR_HEARTBEAT, TIMED_TRAJECTORY  # noqa: E402
from kick_ros.hardware.protocol import (EXIT_MOTOR_MODE, decode_command,  # noqa: E402
                                       encode_command, special_frame)
from kick_ros.hardware.bridge import BridgeFault  # noqa: E402
from kick_ros.hardware.timed_command import TimedCommand  # noqa: E402
from kick_ros.nodes.common import COMMAND_QOS  # noqa: E402
from kick_ros.nodes.messages import held_trajectory_msg  # noqa: E402
from kick_ros.nodes.motor_bridge import MotorBridgeNode  # noqa: E402
from motor_bridge_stand import CFG, BridgeStand  # noqa: E402

WAIT = 20.0
wait_for = waiter(WAIT)
PERIOD_S = 0.001


class RecordingBridge(MotorBridgeNode):
    """The bridge with its command source wrapped (the node's source seam): every timed
    period's plan (the source's generation), start (steady clock), the torque the source
    gave for it and the executor's state after it."""

    def _make_source(self, values: dict[str, Any]) -> TimedCommand:
        source = super()._make_source(values)
        self.periods: list[tuple[int, float, tuple[float, float, float], str]] = []
        inner = source.torque

        def torque(now_s: float) -> tuple[float, float, float]:
            tau = inner(now_s)
            if source.last_period_s == now_s:  # the executor answered: a timed period
                self.periods.append((source.generation, now_s, tau, source.state.value))
            return tau
        source.torque = torque  # type: ignore[method-assign]
        return source


class Stand(BridgeStand):
    """The bridge node, the rig in a thread, and a monitor stand-in publishing plans and
    (while ``beating`` is set) its heartbeat every 5 ms; a spy on the bus."""

    bridge_class = RecordingBridge

    def __init__(self, **overrides: Any) -> None:
        super().__init__(domain_id=DOMAIN_ID, rig_options={"horizon_s": 5.0},
                         params={"command_timeout_s": 0.5, "heartbeat_timeout_s": 0.3,
                                 **overrides})
        try:
            assert self.bridge.trigger_configure() == TransitionCallbackReturn.SUCCESS
            assert self.bridge.trigger_activate() == TransitionCallbackReturn.SUCCESS
            for pub in (self.timed, self.beat, self.cmd):
                wait_for(lambda: pub.get_subscription_count() >= 1, "discovery of the bridge")
        except BaseException:
            self.close()  # the threads, and the garbage collector given back
            raise

    def wire(self) -> None:
        self.timed = self.node.create_publisher(JointTrajectory, TIMED_TRAJECTORY.name,
                                                COMMAND_QOS)
        self.beat = self.node.create_publisher(Header, MONITOR_HEARTBEAT.name, COMMAND_QOS)
        self.spy = can.Bus(interface="virtual", channel=self.channel)
        self.beating = threading.Event()
        self.beat_gap_max_s = 0.0
        self.threads.append(threading.Thread(target=self._beat_loop, daemon=True))

    def unwire(self) -> None:
        self.spy.shutdown()

    def _beat_loop(self) -> None:
        last = None  # beat_gap_max_s: this source's own longest silence
        while not self.stop.is_set():
            if self.beating.is_set():
                self.beat.publish(Header())
                now = time.monotonic()
                if last is not None:
                    self.beat_gap_max_s = max(self.beat_gap_max_s, now - last)
                last = now
            else:
                last = None
            time.sleep(0.005)

    def fault_report(self) -> str:
        """'' while the bridge has no fault, else the fault and this heartbeat source's
        longest silence (a heartbeat timeout: the stand's delay or the bridge's?)."""
        if self.bridge.core.fault is None:
            return ""
        return (f"fault {self.bridge.core.fault}; the stand's heartbeats were at most "
                f"{1e3 * self.beat_gap_max_s:.0f} ms apart")

    def now_ns(self) -> int:
        return self.bridge.get_clock().now().nanoseconds

    def rig_torque(self) -> tuple[float, ...]:
        """The joint torques the emulated drivers apply now (their last command's t_ff)."""
        out = []
        for m in CFG.motors:
            cmd = self.rig.motors[m.can_id].command
            out.append(0.0 if cmd is None else m.joint_torque(cmd.t_ff))
        return tuple(out)

    def frames(self) -> list[tuple[int, bytes, float]]:
        """Every frame heard on the bus so far: (id, data, send time on time.time())."""
        out = []
        msg = self.spy.recv(0.0)
        while msg is not None:
            out.append((int(msg.arbitration_id), bytes(msg.data), float(msg.timestamp)))
            msg = self.spy.recv(0.0)
        return out

    def commands_sent(self) -> list[tuple[float, tuple[float, ...]]]:
        """The joint torques of every period's commands heard on the bus so far, in order,
        with the hip's send time (one command per motor per period, ankle to hip)."""
        by_id = {m.can_id: (i, m) for i, m in enumerate(CFG.motors)}
        out, cur = [], [0.0, 0.0, 0.0]
        for ident, data, t in self.frames():
            if ident in by_id and len(data) == 8 and special_frame(data) is None:
                i, m = by_id[ident]
                cur[i] = m.joint_torque(decode_command(data, m.ranges).t_ff)
                if i == 2:
                    out.append((t, tuple(cur)))
        return out


def quantised(tau: tuple[float, float, float]) -> tuple[float, ...]:
    """The joint torques as the drivers apply them: through the 12-bit t_ff field."""
    out = []
    for m, t in zip(CFG.motors, tau):
        data = encode_command(p_des=0.0, v_des=0.0, kp=0.0, kd=0.0,
                              t_ff=m.motor_torque(m.clamp(t)), ranges=m.ranges)
        out.append(m.joint_torque(decode_command(data, m.ranges).t_ff))
    return tuple(out)


@pytest.fixture
def stand():
    s = Stand()
    yield s
    s.close()


#: Three held levels of 40 ms each (ankle, knee, hip differ), then zero.
TIMES = [0.0, 0.04, 0.08, 0.12]
LEVELS = np.array([[0.5, -0.3, 0.2], [-0.4, 0.6, -0.1], [0.8, 0.1, 0.45], [0.0, 0.0, 0.0]])


def planned(k: int) -> tuple[float, float, float]:
    """The plan's torque in period k of its grid (k = 0 starts at its start)."""
    edges = np.round(np.array(TIMES) / PERIOD_S).astype(int)
    if k < 0 or k >= edges[-1]:
        return (0.0, 0.0, 0.0)
    level = LEVELS[int(np.searchsorted(edges, k, side="right")) - 1]
    return (float(level[0]), float(level[1]), float(level[2]))


#: Plans sent at most for one that reaches the bridge ahead of its start (see below).
PLAN_ATTEMPTS = 5


def recorded_until_done(s: Stand, generation: int) -> list[tuple[float, tuple[float, ...]]]:
    """The periods recorded for plan ``generation`` up to the one that ended it; empty
    while it has not ended. (The recording itself, not the executor's state, which the
    control thread sets before the wrapper has appended that period.)"""
    out = []
    for g, t0, tau, state in list(s.bridge.periods):
        if g == generation:
            out.append((t0, tau))
            if state == "done":
                return out
    return []


def test_a_timed_plan_is_applied_period_by_period_at_its_time(stand):
    s = stand
    s.beating.set()
    # The claim is about a plan that comes ahead of its start. 0.3 s is not a delivery time
    # a loaded machine guarantees (seen: a plan 342 ms after its start, all of it past, run
    # by the bridge as a late plan, as it must, and no period of it left for the checks
    # below): a plan the bridge received less than 0.1 s ahead (its own arrival and start,
    # both steady) is run out and sent again, stamped anew. The late path has its own test.
    late_ms = []
    for _ in range(PLAN_ATTEMPTS):
        generation = s.bridge.source.generation
        start_ns = s.now_ns() + 300_000_000  # 0.3 s ahead on the node clock
        s.timed.publish(held_trajectory_msg(TIMES, LEVELS, start_ns=start_ns))
        wait_for(lambda: s.bridge.source.generation != generation, "the plan at the bridge")
        generation = s.bridge.source.generation
        lead_s = s.bridge.source.plan_start_s - s.bridge.source.loaded_s
        if lead_s >= 0.1:
            break
        late_ms.append(round(1e3 * (0.3 - lead_s)))
        wait_for(lambda: recorded_until_done(s, generation), "the end of a late plan")
        s.frames()  # what the late plan sent
    else:
        pytest.fail(f"no plan reached the bridge 0.1 s ahead of its start: {PLAN_ATTEMPTS} "
                    f"sent 0.3 s ahead came {late_ms} ms after they were stamped")
    periods = wait_for(lambda: recorded_until_done(s, generation), "the end of the plan")
    s.beating.clear()
    # the periods fall on the plan's grid (its start carried to the steady clock), and each
    # got the plan's torque of that period: zero before the start, each level, zero after
    start = s.bridge.source.plan_start_s
    ks = [(t0 - start) / PERIOD_S for t0, _ in periods]
    # (the period under way when the plan came is on the old grid: zero, >= 0.1 s early)
    assert ks[0] < -100 and periods[0][1] == (0.0, 0.0, 0.0)
    ks, periods = ks[1:], periods[1:]
    assert max(abs(x - round(x)) for x in ks) < 1e-6
    assert round(ks[-1]) >= round(TIMES[-1] / PERIOD_S)
    for x, (_, tau) in zip(ks, periods):
        assert tau == pytest.approx(planned(round(x)), abs=1e-9), f"period {round(x)}"
    # a loaded machine may skip periods (overruns), but each level was applied
    assert {round(x) // 40 for x in ks if 0 <= round(x) < 120} == {0, 1, 2}
    diag = s.bridge.source.status()
    assert diag["timed_skipped_s"] == 0.0 and diag["timed_cancels"] == 0
    # and the drivers were sent each level (through the protocol's quantisation), in
    # order, no non-zero torque before the start, zero after the end
    # (send times and the node clock are both the system clock)
    # (the zero at the rig first: the period that ended the plan sends it after its record)
    wait_for(lambda: s.rig_torque() == quantised((0.0, 0.0, 0.0)), "zero after the plan")
    sent = s.commands_sent()
    zero = quantised((0.0, 0.0, 0.0))
    first = next(t for t, tau in sent if tau != zero)
    assert first >= start_ns * 1e-9 - 1e-4  # 0.1 ms: epoch seconds' round-off, clock reads
    torques = [tau for _, tau in sent]
    idx = [torques.index(quantised(tuple(level))) for level in LEVELS[:-1]]
    assert idx == sorted(idx) and torques[-1] == zero
    assert not s.fault_report(), s.fault_report()
    assert s.bridge.core.active


def test_an_empty_plan_and_a_direct_command_cancel_to_zero(stand):
    s = stand
    level = (0.7, -0.5, 0.3)
    long_plan = np.array([level, level])
    for cancel in ("empty plan", "direct command"):
        s.beating.set()
        s.timed.publish(held_trajectory_msg([0.0, 5.0], long_plan, start_ns=s.now_ns()))
        wait_for(lambda: s.rig_torque() == quantised(level), "the plan's torque at the rig")
        if cancel == "empty plan":
            s.timed.publish(JointTrajectory())
        else:
            s.cmd.publish(Float64MultiArray(data=[0.0, 0.0, 0.0]))
        wait_for(lambda: s.rig_torque() == quantised((0.0, 0.0, 0.0)),
                 f"zero at the rig after the {cancel}")
        want = "cancelled" if cancel == "empty plan" else "idle"
        assert not s.fault_report(), s.fault_report()
        assert s.bridge.source.state.value == want
        s.beating.clear()
        # a cancel is not a fault: the motors stay in motor mode, the bridge active
        assert not s.fault_report(), s.fault_report()
        assert s.bridge.core.active
        assert all(m.in_motor_mode for m in s.rig.motors.values())
    assert s.bridge.source.status()["timed_cancels"] == 2


def test_a_stale_heartbeat_stops_the_motors_and_latches(stand):
    s = stand
    level = (0.6, 0.4, -0.2)
    s.beating.set()
    s.timed.publish(held_trajectory_msg([0.0, 10.0], np.array([level, level]),
                                        start_ns=s.now_ns()))
    wait_for(lambda: s.rig_torque() == quantised(level), "the plan's torque at the rig")
    s.beating.clear()  # the monitor dies
    wait_for(lambda: s.bridge.core.fault is not None, "the heartbeat timeout")
    reason, detail = s.bridge.core.fault
    assert reason.value == "heartbeat timeout" and "no heartbeat from the monitor" in detail
    wait_for(lambda: not any(m.in_motor_mode for m in s.rig.motors.values()),
             "exit motor mode at every driver")
    # zero torque went to every motor before its exit motor mode
    frames = s.frames()
    for m in CFG.motors:
        mine = [f[:2] for f in frames if f[0] == m.can_id]
        k = max(i for i, f in enumerate(mine) if f[1] == EXIT_MOTOR_MODE)
        assert m.joint_torque(decode_command(mine[k - 1][1], m.ranges).t_ff) == \
            quantised((0.0, 0.0, 0.0))[CFG.motors.index(m)]
    assert s.bridge.source.status()["heartbeat_timeouts"] == 1
    # latched: a new plan changes nothing until the next activation
    s.timed.publish(held_trajectory_msg([0.0, 1.0], np.array([level, level]),
                                        start_ns=s.now_ns()))
    wait_for(lambda: s.bridge.timed_rejected.get("inactive"), "the plan's rejection")
    assert not any(m.in_motor_mode for m in s.rig.motors.values())


def test_a_plan_that_arrives_after_its_start_runs_from_now_and_counts_the_time_lost(stand):
    """Its head is past: the bridge applies what is left (the node clock rules), warns, and
    counts the plan's time skipped (``timed_skipped_s``)."""
    s = stand
    level = (0.5, -0.4, 0.3)
    s.beating.set()
    s.timed.publish(held_trajectory_msg([0.0, 5.0], np.array([level, level]),
                                        start_ns=s.now_ns() - 200_000_000))
    wait_for(lambda: s.rig_torque() == quantised(level), "the plan's torque at the rig")
    wait_for(lambda: s.bridge.summary()["timed_skipped_s"] >= 0.2, "the skipped head counted")
    assert s.bridge.summary()["timed_skipped_s"] < 0.2 + WAIT
    s.timed.publish(JointTrajectory())
    wait_for(lambda: s.rig_torque() == quantised((0.0, 0.0, 0.0)), "zero after the cancel")
    s.beating.clear()


def test_a_period_that_began_before_the_plan_came_is_not_the_plans():
    """The bridge's source with injected clocks (no rclpy): the control thread read its
    period's start, then waited for the GIL while a plan 0.2 s late was loaded. That period
    gets zero and leaves the plan alone; the plan's first period, after its arrival, counts
    the skipped head: at least the 0.2 s, never short by the stall (the late plan's test
    above once saw the torque at the rig and timed_skipped_s stuck below 0.2)."""
    steady = [50.0]
    source = TimedCommand(command_timeout_s=0.5, heartbeat_timeout_s=0.3, period_s=PERIOD_S,
                          actuator_clock=lambda: steady[0] + 1000.0,
                          steady_clock=lambda: steady[0])
    level = (0.5, -0.4, 0.3)
    source.load(HeldProfile(1050.0 - 0.2, np.array([0.0, 5.0]), np.array([level, level])),
                50.0)
    assert source.torque(50.0 - 0.012) == (0.0, 0.0, 0.0)  # its start read 12 ms before
    assert source.state.value == "waiting" and source.status()["timed_skipped_s"] == 0.0
    assert source.torque(50.0005) == pytest.approx(level, abs=1e-9)
    assert source.status()["timed_skipped_s"] == pytest.approx(0.2005, abs=1e-9)


def test_a_stall_between_the_clock_reads_does_not_shift_the_plan():
    """The plan's start is carried to the steady clock by the clocks' offset: a stall (a GIL
    switch) right after the actuator clock's read must not shift it (nor the skipped head)."""
    steady = [50.0]
    stalls = [0.005]

    def actuator() -> float:
        now = steady[0] + 1000.0
        if stalls:
            steady[0] += stalls.pop()  # 5 ms pass before the steady clock is read again
        return now
    source = TimedCommand(command_timeout_s=0.5, heartbeat_timeout_s=0.3, period_s=PERIOD_S,
                          actuator_clock=actuator, steady_clock=lambda: steady[0])
    source.load(HeldProfile(1049.0, np.array([0.0, 5.0]), np.zeros((2, 3))), steady[0])
    assert source.plan_start_s == pytest.approx(49.0, abs=1e-9)


def test_a_stall_of_the_bridge_itself_is_not_blamed_on_the_monitor():
    """Injected clocks (no rclpy). Heartbeats every 5 ms, the control loop every 10 ms: a
    gap in the loop's calls longer than the heartbeat timeout (the bridge's process or the
    machine stalled, so its executor heard nothing either) cancels the plan as a "control
    loop stall" naming the gap; the same silence with the loop running is the monitor's
    ("heartbeat timeout"). A gap within the timeout is no fault, and a stall outside a plan
    is none either."""
    def source_at(t0: float) -> tuple[TimedCommand, list[float]]:
        steady = [t0]
        src = TimedCommand(command_timeout_s=0.5, heartbeat_timeout_s=0.2, period_s=PERIOD_S,
                           actuator_clock=lambda: steady[0] + 1000.0,
                           steady_clock=lambda: steady[0])
        return src, steady

    level = (0.5, -0.4, 0.3)
    plan = HeldProfile(1050.5, np.array([0.0, 5.0]), np.array([level, level]))
    # the loop stalls 336 ms while the monitor beats (its beats undelivered meanwhile)
    source, _ = source_at(50.0)
    assert source.torque(49.99) == (0.0, 0.0, 0.0)            # idle: no plan, no verdict
    source.load(plan, 50.0)
    source.torque(50.01)
    assert not source.timed_out
    assert source.torque(50.01 + 0.336) == (0.0, 0.0, 0.0)
    assert source.timed_out and BridgeFault(source.timeout_reason) is BridgeFault.CONTROL_STALL
    assert "did not run for 336 ms" in source.timeout_detail
    assert source.status()["heartbeat_timeouts"] == 0
    # the monitor falls silent while the loop runs on: the monitor's timeout, as before
    source, _ = source_at(50.0)
    source.load(plan, 50.0)
    t = 50.0
    while not source.timed_out and t < 51.0:
        t += 0.01
        source.torque(t)
    assert source.timeout_reason == "heartbeat timeout" and t == pytest.approx(50.21, abs=1e-6)
    assert "no heartbeat from the monitor" in source.timeout_detail
    # a 150 ms stall with the beats coming before and after: nothing to say
    source, _ = source_at(50.0)
    source.load(plan, 50.0)
    source.torque(50.01)
    source.heartbeat(50.01)
    source.heartbeat(50.16)                                   # delivered as the loop wakes
    source.torque(50.16)
    assert not source.timed_out and source.state.value == "waiting"
    # a stall with no plan loaded, then a plan: the plan runs
    source, _ = source_at(50.0)
    source.torque(50.0)
    source.torque(50.5)
    source.load(plan, 50.5)
    source.torque(50.51)
    assert not source.timed_out
    # deactivated and activated again (clear), a plan loaded before the loop's first period:
    # the loop's pause while inactive is no stall
    source.clear()
    source.load(HeldProfile(1060.5, np.array([0.0, 5.0]), np.array([level, level])), 60.0)
    source.torque(60.01)
    assert not source.timed_out and source.state.value == "waiting"


def test_a_malformed_plan_is_counted_and_never_applied(stand):
    s = stand
    msg = held_trajectory_msg([0.0, 0.5], np.array([[1.0, 1.0, 1.0], [0.0, 0.0, 0.0]]),
                              start_ns=s.now_ns())
    msg.joint_names = ["hip", "knee", "ankle"]
    s.timed.publish(msg)
    wait_for(lambda: s.bridge.timed_rejected.get("bad plan"), "the plan's rejection")
    assert s.bridge.source.state.value == "idle"
    assert s.rig_torque() == quantised((0.0, 0.0, 0.0))
