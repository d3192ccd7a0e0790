"""motor_bridge over real DDS, in-process, against the emulated rig on python-can's
virtual bus (in this process too): activation refused without motors, states and the URDF
published, commands applied by the emulated drivers, the command timeout and the e-stop
take the motors out of motor mode. Each test has its own rclpy Context on this module's
ROS_DOMAIN_ID and its own CAN channel; waits are hang guards, not timing claims (the
bridge's reply timeout is relaxed so that a loaded machine cannot fake a silent motor)."""
from __future__ import annotations

import os
import threading
import time
from typing import Any, Callable

import pytest

from conftest import domain_id, waiter  # noqa: E402
DOMAIN_ID = domain_id("motor_bridge_node")
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from rclpy.lifecycle import TransitionCallbackReturn  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray, String  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from kick_ros.contract import DIAGNOSTICS, JOINT_STATES, MOTOR_BRIDGE_ESTOP  # noqa: E402
from kick_ros.contract import MOTOR_BRIDGE_STATUS as DIAGNOSTIC_NAME  # noqa: E402
from kick_ros.contract import ROBOT_DESCRIPTION  # noqa: E402
from kick_ros.nodes.common import (DIAGNOSTICS_QOS, LATCHED_QOS, STATE_QOS,  # noqa: E402
                                   status_values)
from kick_ros.nodes.motor_bridge import toe_force_in_wall  # noqa: E402
from motor_bridge_stand import BridgeStand  # noqa: E402

WAIT = 20.0
wait_for = waiter(WAIT, poll_s=0.005)


class Stand(BridgeStand):
    """The bridge node, optionally the rig in a thread, and a test node taking the joint
    states, the URDF and the bridge's diagnostics, with a client of the bridge's e-stop."""

    def __init__(self, *, with_rig: bool = True, **overrides: Any) -> None:
        super().__init__(domain_id=DOMAIN_ID, with_rig=with_rig,
                         params={"command_timeout_s": 0.2, **overrides})

    def wire(self) -> None:
        self.lock = threading.Lock()
        self.states: list[JointState] = []
        self.urdf: list[str] = []
        self.diags: list[tuple[int, str, dict[str, str]]] = []
        self.node.create_subscription(JointState, JOINT_STATES.name, self._add(self.states),
                                      STATE_QOS)
        self.node.create_subscription(String, ROBOT_DESCRIPTION.name,
                                      lambda m: self._add(self.urdf)(m.data), LATCHED_QOS)
        self.node.create_subscription(DiagnosticArray, DIAGNOSTICS.name, self._on_diag,
                                      DIAGNOSTICS_QOS)
        self.estop = self.node.create_client(Trigger, MOTOR_BRIDGE_ESTOP.name)

    def _add(self, target: list) -> Callable[[Any], None]:
        def add(value: Any) -> None:
            with self.lock:
                target.append(value)
        return add

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            if st.name == DIAGNOSTIC_NAME:
                with self.lock:
                    self.diags.append((st.level, st.message, status_values(st)))

    def last_diag(self) -> tuple[int, str, dict[str, str]] | None:
        with self.lock:
            return self.diags[-1] if self.diags else None


def test_activation_is_refused_when_no_motor_answers():
    s = Stand(with_rig=False, activate_timeout_s=0.2)
    try:
        assert s.bridge.trigger_configure() == TransitionCallbackReturn.SUCCESS
        assert s.bridge.trigger_activate() != TransitionCallbackReturn.SUCCESS
        assert not s.bridge.core.active
        level, message, values = wait_for(s.last_diag, "the bridge's diagnostics")
        assert "ankle (id 1" in values["fault_detail"] and "hip (id 3" in values["fault_detail"]
    finally:
        s.close()


def test_states_urdf_commands_and_the_command_timeout():
    s = Stand()
    try:
        assert s.bridge.trigger_configure() == TransitionCallbackReturn.SUCCESS
        assert s.bridge.trigger_activate() == TransitionCallbackReturn.SUCCESS
        assert all(m.in_motor_mode for m in s.rig.motors.values())
        msg = wait_for(lambda: s.states and s.states[-1], "joint states from the bridge")
        assert list(msg.name) == ["ankle", "knee", "hip", "rail"]
        assert msg.position[0] == pytest.approx(1.8, abs=1e-3)  # theta_ankle = phi1 - phi2
        assert msg.position[3] > 0.0  # the rail encoder's y4
        urdf = wait_for(lambda: s.urdf and s.urdf[-1], "the latched /robot_description")
        assert "<ros2_control" in urdf and 'name="kick_leg"' in urdf
        wait_for(lambda: s.cmd.get_subscription_count() >= 1, "discovery of the bridge")

        def ankle_command():
            # keep commanding until the driver has it: the first messages after discovery
            # can precede the reliable connection's set-up on a loaded machine
            s.cmd.publish(Float64MultiArray(data=[0.5, 0.2, 0.1]))
            cmd = s.rig.motors[1].command
            return cmd if cmd is not None and cmd.t_ff > 0.4 else None

        applied = wait_for(ankle_command, "the ankle driver's command")
        assert applied.kp == 0.0 and applied.kd == 0.0  # pure torque
        assert applied.t_ff == pytest.approx(0.5, abs=24 / 4095)
        s.cmd.publish(Float64MultiArray(data=[0.5, 0.2]))  # malformed: rejected, counted
        # silence: the bridge's own timeout zeros and takes the motors out of motor mode
        level, message, values = wait_for(
            lambda: (d := s.last_diag()) and d[2]["state"] == "FAULT" and d, "the timeout")
        assert values["fault_reason"] == "command timeout" and level == DiagnosticStatus.ERROR
        assert values["commands_rejected"] == "1"
        wait_for(lambda: not any(m.in_motor_mode for m in s.rig.motors.values()),
                 "exit motor mode at every driver")
        # latched: commands now change nothing
        s.cmd.publish(Float64MultiArray(data=[1.0, 1.0, 1.0]))
        time.sleep(0.1)
        assert not any(m.in_motor_mode for m in s.rig.motors.values())
        # a new activation clears it
        assert s.bridge.trigger_deactivate() == TransitionCallbackReturn.SUCCESS
        assert s.bridge.trigger_activate() == TransitionCallbackReturn.SUCCESS
        assert s.bridge.core.fault is None and all(m.in_motor_mode
                                                   for m in s.rig.motors.values())
    finally:
        s.close()


def test_estop_service_stops_the_motors():
    s = Stand(command_timeout_s=5.0)
    try:
        assert s.bridge.trigger_configure() == TransitionCallbackReturn.SUCCESS
        assert s.bridge.trigger_activate() == TransitionCallbackReturn.SUCCESS
        wait_for(s.estop.service_is_ready, "the e-stop service")
        future = s.estop.call_async(Trigger.Request())
        wait_for(future.done, "the e-stop reply")
        assert future.result().success
        assert s.bridge.core.fault[0].value == "e-stop"
        wait_for(lambda: not any(m.in_motor_mode for m in s.rig.motors.values()),
                 "exit motor mode at every driver")
    finally:
        s.close()


def test_the_monitors_estop_stops_the_motors_once():
    from diagnostic_msgs.msg import KeyValue

    s = Stand(command_timeout_s=5.0)
    try:
        assert s.bridge.trigger_configure() == TransitionCallbackReturn.SUCCESS
        assert s.bridge.trigger_activate() == TransitionCallbackReturn.SUCCESS
        pub = s.node.create_publisher(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
        estop = DiagnosticArray(status=[DiagnosticStatus(
            name="kick_ros/monitor", level=DiagnosticStatus.ERROR,
            values=[KeyValue(key="fault_reason", value="e-stop")])])

        def stopped():
            pub.publish(estop)
            return s.bridge.core.fault is not None
        wait_for(stopped, "the bridge's reaction to the monitor's e-stop")
        assert s.bridge.core.fault[0].value == "e-stop"
        # the monitor still reports its latched e-stop: a new activation stays up
        assert s.bridge.trigger_deactivate() == TransitionCallbackReturn.SUCCESS
        assert s.bridge.trigger_activate() == TransitionCallbackReturn.SUCCESS
        for _ in range(10):
            pub.publish(estop)
            time.sleep(0.02)
        assert s.bridge.core.fault is None and s.bridge.core.active
    finally:
        s.close()


def test_toe_force_from_a_foot_mounted_sensor_is_rotated_into_the_wall_frame():
    # foot at phi_1 = pi/2 (theta sum): the foot's x axis is the wall's y
    f_t, f_n = toe_force_in_wall(10.0, 0.0, frame="foot", theta=[1.0, 0.3, 0.2707963267948966])
    assert (f_t, f_n) == pytest.approx((0.0, 10.0), abs=1e-12)
    assert toe_force_in_wall(3.0, 4.0, frame="wall", theta=[9, 9, 9]) == (3.0, 4.0)
