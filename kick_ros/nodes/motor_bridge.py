"""``motor_bridge``: the leg's CAN motor drivers on the wire contract (lifecycle node).

Takes the monitor's output exactly as ``sim_node`` does: ``/effort_controller/commands``
held, with the actuator side's own command timeout, and the approved plan on
``/kick/timed_trajectory`` executed by the node clock (the clock the monitor stamps it on),
period by period, alive while ``/kick/monitor_heartbeat`` comes
(:class:`kick_ros.hardware.timed_command.TimedCommand`, the executor ``sim_node`` runs). It
publishes what
``joint_state_broadcaster`` and a ``force_torque_sensor_broadcaster`` named ``toe_force``
would, from three MIT-mode motors (mini-cheetah drivers, CubeMars AK series) on python-can
buses described in ``config/motors.yaml``. The logic is
:class:`kick_ros.hardware.bridge.BridgeCore`; the control period runs on a thread of its
own on the steady clock (never behind executor callbacks), the executor only takes
commands, services and diagnostics.

=================================  ==============================  ===========================
topic                              type                            notes
=================================  ==============================  ===========================
sub ``/effort_controller/commands`` std_msgs/Float64MultiArray     [ankle, knee, hip] N m
sub ``/kick/timed_trajectory``     trajectory_msgs/JointTrajectory the monitor's approved plan,
                                                                   executed by the node clock
sub ``/kick/monitor_heartbeat``    std_msgs/Header                 the monitor is alive
sub ``/diagnostics``               diagnostic_msgs/DiagnosticArray the monitor's e-stop
sub ``rail_topic`` (topic source)  sensor_msgs/JointState          joint ``rail``, m, m/s
sub ``toe_force_topic`` (topic)    geometry_msgs/WrenchStamped     frame ``toe_force_frame``
pub ``/joint_states``              sensor_msgs/JointState          ankle, knee, hip, rail
pub ``/toe_force/wrench``          geometry_msgs/WrenchStamped     frame wall, x = f_T, y = f_N
pub ``/robot_description``         std_msgs/String                 the URDF, transient local
pub ``/diagnostics``               diagnostic_msgs/DiagnosticArray bridge + one per motor
=================================  ==============================  ===========================

Service ``~/estop`` (std_srvs/Trigger). Parameters: :data:`PARAMS`; README "Hardware".
Stamps are the node clock (wall time: hardware runs without ``use_sim_time``).
"""
from __future__ import annotations

import math
import threading
import time
from typing import Any, Sequence

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rclpy.lifecycle import LifecycleState, TransitionCallbackReturn
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, Header, String
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from ..contract import (DIAGNOSTICS, EFFORT_COMMANDS, JOINT_STATES, MONITOR_HEARTBEAT,
                        MONITOR_STATUS, MOTOR_BRIDGE_ESTOP, MOTOR_BRIDGE_NODE,
                        MOTOR_BRIDGE_STATUS, ROBOT_DESCRIPTION, TIMED_TRAJECTORY, TOE_WRENCH)
from ..core.errors import HardwareConfigError, HardwareError, KickError, ParameterError
from ..hardware.bridge import BridgeCore
from ..hardware.timed_command import TimedCommand
from ..hardware.motors import BusConfig, HardwareConfig
from .common import (COMMAND_QOS, DIAGNOSTICS_QOS, LATCHED_QOS, STATE_QOS, ParamSpec,
                     ReleasingLifecycleNode, ThrottledLog, declare_parameters,
                     diagnostic_array, diagnostic_status, read_parameters,
                     status_values)
from ..actuator.effort_command import check_effort_command
from . import gc_policy
from .latency_histogram import LatencyHistogram
from .messages import held_profile_from_msg
from .state_cdr import joint_state_bytes, wrench_bytes
from .thread_priority import ThreadPriority, run_with_priority

__all__ = ["PARAMS", "MotorBridgeNode", "main", "toe_force_in_wall"]


PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec("autostart", True, "configure and activate on start; false waits for lifecycle "
              "transitions"),
    ParamSpec("motors_file", "", "motor description YAML (config/motors.yaml format); empty = "
              "the package's config/motors.yaml"),
    ParamSpec("can_interface", "", "python-can interface for every motor and sensor, "
              "overriding motors_file (e.g. kick_loopback for the emulated rig); empty = the "
              "file's"),
    ParamSpec("can_channel", "", "channel for every motor and sensor, overriding motors_file; "
              "empty = the file's"),
    ParamSpec("can_port", 0, "udp_multicast port (the emulated rig's); 0 = the interface's "
              "default", "", (0, 65535)),
    ParamSpec("thread_priority", 50, "SCHED_FIFO priority (1-99) of the control loop's thread, "
              "as ros2_control's controller_manager gives its update loop (under the "
              "motor_bridge executable, the executor's thread one below: it holds the GIL the "
              "loop needs; Fast DDS's reception threads two below); 0 = normal scheduling. "
              "Needs CAP_SYS_NICE or an rtprio limit (/etc/security/limits.conf); refused: "
              "one warning, normal scheduling", "", (0, 99)),
    ParamSpec("control_rate_hz", 1000.0, "control periods per second on the steady clock: one "
              "command to every motor each", "Hz", (1.0, 10000.0)),
    ParamSpec("command_timeout_s", 0.05, "steady-clock time without a command after which a "
              "held non-zero torque is dropped: zero torque, exit motor mode, latched fault "
              "(JointGroupEffortController alone would hold it forever)", "s", (0.001, 10.0)),
    ParamSpec("heartbeat_timeout_s", 0.2, f"during a timed plan ({TIMED_TRAJECTORY.name}), "
              "steady-clock time without a heartbeat from the monitor after which the plan is "
              "cancelled: zero torque, exit motor mode, latched fault (as the command "
              "timeout); 0 = never", "s", (0.0, 10.0)),
    ParamSpec("reply_timeout_s", 0.02, "a motor whose last reply is older than this is a "
              "fault: zero torque to the others, exit motor mode, latched", "s",
              (0.001, 10.0)),
    ParamSpec("activate_timeout_s", 1.0, "activation fails unless every motor answers enter "
              "motor mode within this", "s", (0.001, 60.0)),
    ParamSpec("set_zero_on_activate", False, "send set-zero to every motor before entering "
              "motor mode (the leg must then stand at the zero_offset_rad posture)"),
    ParamSpec("rail_source", "can", "where the rail position comes from: can (an encoder "
              "frame on rail_can_id) or topic (sensor_msgs/JointState on rail_topic, joint "
              "rail)", choices=("can", "topic")),
    ParamSpec("rail_can_id", 16, "CAN id of the rail encoder's frames (rail_source can)", "",
              (1, 2047)),
    ParamSpec("rail_topic", "/rail/joint_states", "JointState topic with a joint named rail "
              "(rail_source topic)"),
    ParamSpec("toe_force_source", "can", "where the toe force comes from: can (a sensor frame "
              "on toe_force_can_id) or topic (geometry_msgs/WrenchStamped on toe_force_topic)",
              choices=("can", "topic")),
    ParamSpec("toe_force_can_id", 17, "CAN id of the toe force sensor's frames "
              "(toe_force_source can)", "", (1, 2047)),
    ParamSpec("toe_force_topic", "/toe_sensor/wrench", "WrenchStamped topic of the toe force "
              "sensor (toe_force_source topic); its frame_id must be toe_force_frame"),
    ParamSpec("toe_force_frame", "wall", "frame of the sensor's force: wall (passed on) or "
              "foot (a sensor on the foot: rotated into wall by the foot's angle phi_1 = "
              "theta_ankle + theta_knee + theta_hip plus toe_force_mount_angle_rad)",
              choices=("wall", "foot")),
    ParamSpec("toe_force_mount_angle_rad", 0.0, "rotation of the sensor's axes from the foot "
              "frame's (toe_force_frame foot)", "rad", (-2 * math.pi, 2 * math.pi)),
    ParamSpec("sensor_max_age_s", 0.05, "a rail or toe force reading older than this is stale: "
              "no joint state is published until a fresh one comes", "s", (0.0001, 10.0)),
    ParamSpec("watch_monitor_estop", True, f"an e-stop fault of the monitor on {DIAGNOSTICS.name} "
              "also stops the motors here"),
    ParamSpec("diagnostics_rate_hz", 10.0, f"wall rate of {DIAGNOSTICS.name} (also sent on every "
              "fault)", "Hz", (0.1, 100.0)),
    ParamSpec("publish_robot_description", True, f"publish the URDF on {ROBOT_DESCRIPTION.name} "
              "(transient local) for Foxglove's and RViz's robot panels"),
    ParamSpec("robot_description_file", "", "URDF to publish; empty = the package's "
              "urdf/kick_leg.urdf"),
)


def toe_force_in_wall(fx: float, fy: float, *, frame: str, theta: Sequence[float],
                      mount_angle_rad: float = 0.0) -> tuple[float, float]:
    """``(f_T, f_N)`` in the wall frame from a sensor's ``(fx, fy)`` in ``frame``: ``wall``
    as is; ``foot`` rotated by the foot's absolute angle ``phi_1 = theta_ankle +
    theta_knee + theta_hip`` (model.md: ``theta_i = phi_i - phi_{i+1}``, ``phi_4 = 0``)
    plus the sensor's mount angle."""
    if frame == "wall":
        return float(fx), float(fy)
    a = float(theta[0]) + float(theta[1]) + float(theta[2]) + float(mount_angle_rad)
    c, s = math.cos(a), math.sin(a)
    return c * fx - s * fy, s * fx + c * fy


class MotorBridgeNode(ThreadPriority, ReleasingLifecycleNode):
    """The motor bridge (see the module docstring).

    Args:
        **node_kwargs: passed to ``rclpy.node.Node`` (``context``, ``parameter_overrides``...).
    """

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__(MOTOR_BRIDGE_NODE, **node_kwargs)
        self._param_errors = declare_parameters(self, PARAMS)
        self._throttle = ThrottledLog(self.get_logger())
        self.core: BridgeCore | None = None
        self.source: TimedCommand | None = None
        self._pubs: dict[str, Any] = {}
        self._entities: list[Any] = []
        self._timers: list[Any] = []
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._fault_reported = False
        self.control_priority = 0  # the control thread's SCHED_FIFO priority (0: normal)
        self.lateness: LatencyHistogram | None = None
        self._gc = gc_policy.GcPauses()
        self.commands_received = 0
        self.commands_rejected: dict[str, int] = {}
        self.timed_received = 0
        self.timed_rejected: dict[str, int] = {}
        self.sensor_rejected: dict[str, int] = {}
        self.states_published = 0
        self.stale_periods = 0
        self.overruns = 0
        self._rail_topic: tuple[float, float, float] | None = None  # y, dy, steady t
        self._toe_topic: tuple[float, float, float] | None = None  # fx, fy, steady t
        self._monitor_fault = ""  # the monitor's last fault_reason on /diagnostics

    # ------------------------------------------------------------------ lifecycle
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Check parameters, read the motors, open the buses, create the interfaces."""
        from ..hardware.canbus import open_buses
        from ..hardware.files import package_file
        from ..hardware.motors import default_motors_file, load_motors

        try:
            if self._param_errors:
                for err in self._param_errors[1:]:
                    self.get_logger().error(err)
                raise ParameterError(self._param_errors[0])
            v = read_parameters(self, PARAMS)
            config = load_motors(v["motors_file"] or default_motors_file())
            config = _override_bus(config, v["can_interface"], v["can_channel"])
            urdf = ""
            if v["publish_robot_description"]:
                path = v["robot_description_file"] or package_file("urdf/kick_leg.urdf")
                try:
                    with open(path) as fh:
                        urdf = fh.read()
                except OSError as exc:
                    raise ParameterError(f"parameter robot_description_file: cannot read "
                                         f"{path}: {exc.strerror or exc}") from None
            try:
                buses = open_buses(config, port=v["can_port"])
            except Exception as exc:  # python-can: CanError, OSError, ValueError by interface
                raise HardwareError(f"cannot open the CAN bus "
                                    f"{config.bus.interface}:{config.bus.channel}: {exc}") \
                    from None
        except KickError as exc:
            self.get_logger().error(f"configure failed: {exc}")
            return TransitionCallbackReturn.FAILURE
        self.values = v
        self.config = config
        self.source = self._make_source(v)
        self.core = BridgeCore(
            config, buses, source=self.source, reply_timeout_s=v["reply_timeout_s"],
            rail_can_id=v["rail_can_id"] if v["rail_source"] == "can" else None,
            toe_force_can_id=v["toe_force_can_id"] if v["toe_force_source"] == "can" else None,
            on_frame_rejected=lambda reason, detail: self._throttle.warning(
                f"frame:{reason}", f"CAN frame rejected: {detail}"))
        self._pubs = {
            "js": self.create_publisher(JointState, JOINT_STATES.name, STATE_QOS),
            "wrench": self.create_publisher(WrenchStamped, TOE_WRENCH.name, STATE_QOS),
            "diag": self.create_publisher(DiagnosticArray, DIAGNOSTICS.name, DIAGNOSTICS_QOS),
        }
        if urdf:
            self._pubs["urdf"] = self.create_publisher(String, ROBOT_DESCRIPTION.name,
                                                       LATCHED_QOS)
            self._pubs["urdf"].publish(String(data=urdf))
        self._entities = [
            self.create_subscription(Float64MultiArray, EFFORT_COMMANDS.name, self._on_command,
                                     COMMAND_QOS),
            self.create_subscription(JointTrajectory, TIMED_TRAJECTORY.name, self._on_timed,
                                     COMMAND_QOS),
            self.create_subscription(Header, MONITOR_HEARTBEAT.name, self._on_heartbeat,
                                     COMMAND_QOS),
            self.create_service(Trigger, MOTOR_BRIDGE_ESTOP.private, self._srv_estop),
        ]
        if v["watch_monitor_estop"]:
            self._entities.append(self.create_subscription(
                DiagnosticArray, DIAGNOSTICS.name, self._on_diagnostics, DIAGNOSTICS_QOS))
        if v["rail_source"] == "topic":
            self._entities.append(self.create_subscription(JointState, v["rail_topic"],
                                                           self._on_rail, STATE_QOS))
        if v["toe_force_source"] == "topic":
            self._entities.append(self.create_subscription(WrenchStamped, v["toe_force_topic"],
                                                           self._on_toe_force, STATE_QOS))
        motors = ", ".join(f"{m.joint} id {m.can_id} on {m.bus.interface}:{m.bus.channel}"
                           for m in config.motors)
        self.get_logger().info(f"configured: {motors}; {v['control_rate_hz']:g} Hz, command "
                               f"timeout {v['command_timeout_s'] * 1e3:g} ms, heartbeat "
                               f"timeout {v['heartbeat_timeout_s'] * 1e3:g} ms")
        return TransitionCallbackReturn.SUCCESS

    def _make_source(self, values: dict[str, Any]) -> TimedCommand:
        """The command source of every control period: the latest command held with the
        bridge's own timeout, or the monitor's timed plan by the node clock (the clock it
        is stamped on), alive while its heartbeat comes. The one place to put another
        :class:`~kick_ros.hardware.bridge.CommandSource`."""
        clock = self.get_clock()
        return TimedCommand(command_timeout_s=values["command_timeout_s"],
                            heartbeat_timeout_s=values["heartbeat_timeout_s"],
                            period_s=1.0 / values["control_rate_hz"],
                            actuator_clock=lambda: clock.now().nanoseconds * 1e-9)

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Enter motor mode on every motor (each must answer), start the control thread."""
        assert self.core is not None
        try:
            self.core.activate(timeout_s=self.values["activate_timeout_s"],
                               set_zero=self.values["set_zero_on_activate"])
        except HardwareError as exc:
            self.get_logger().error(f"activate failed: {exc}")
            self.publish_diagnostics(activation_error=str(exc))
            return TransitionCallbackReturn.FAILURE
        self._fault_reported = False
        self._stop.clear()
        self._thread = threading.Thread(target=self._control_loop, name="motor_bridge_control",
                                        daemon=True)
        self._thread.start()
        self._timers = [self.create_timer(1.0 / self.values["diagnostics_rate_hz"],
                                          self._on_diag_timer)]
        self.get_logger().info("active: every motor in motor mode, zero torque")
        self.publish_diagnostics()
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Zero torque, exit motor mode, stop the control thread."""
        self._halt()
        self.publish_diagnostics()
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Close the buses and destroy what configure created."""
        self._halt()
        self._release()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Zero torque, exit motor mode, close everything."""
        self._halt()
        self._release()
        return TransitionCallbackReturn.SUCCESS

    def destroy_node(self) -> None:
        """Motors out of motor mode before the node goes (also without a lifecycle
        shutdown: Ctrl-C)."""
        self._halt()
        if self.core is not None:
            self.core.close()
        self._gc.close()
        super().destroy_node()

    def _halt(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
            self._thread = None
        for timer in self._timers:
            self.destroy_timer(timer)
        self._timers = []
        if self.core is not None:
            self.core.deactivate()

    def _release(self) -> None:
        if self.core is not None:
            self.core.close()
        for entity in self._entities:
            if hasattr(entity, "srv_type"):
                self.destroy_service(entity)
            else:
                self.destroy_subscription(entity)
        for pub in self._pubs.values():
            self.destroy_publisher(pub)
        self._entities, self._pubs = [], {}

    # ------------------------------------------------------------------ control thread
    def _control_loop(self) -> None:
        """One :meth:`BridgeCore.step` per period, then the state, on a grid of the steady
        clock; a timed plan puts the grid on its start (each period then holds one of the
        plan's values). When the loop is more than a period late it goes on with the period
        under way, those in between skipped (counted as an overrun)."""
        assert self.core is not None and self.source is not None
        refused = self.take_thread_priority()
        self.control_priority = 0 if refused else int(self.values["thread_priority"])
        period = 1.0 / self.values["control_rate_hz"]
        anchor, k, generation = time.monotonic(), 0, self.source.generation
        self.lateness = LatencyHistogram(low_s=1e-6, high_s=1.0)
        while not self._stop.is_set():
            if self.source.generation != generation:
                generation = self.source.generation
                self.lateness = LatencyHistogram(low_s=1e-6, high_s=1.0)  # per plan
                if self.source.plan_start_s is not None:
                    anchor = self.source.plan_start_s
                    k = math.ceil((time.monotonic() - anchor) / period)
            t_k = anchor + k * period
            delay = t_k - time.monotonic()
            if delay > 0.0:
                if self._stop.wait(delay):
                    break
            elif delay < -period:  # late by more than a period: on to the one under way
                self.overruns += 1
                k = math.floor((time.monotonic() - anchor) / period)
                t_k = anchor + k * period
            self.lateness.add(time.monotonic() - t_k)
            try:
                self.core.step(t_k)
                self._publish_state()
            except Exception as exc:  # the thread must never die silently with torque on
                self.core.estop(f"control loop error: {exc!r}")
                self.get_logger().error(f"control loop error, motors stopped: {exc!r}")
            if self.core.fault is not None and not self._fault_reported:
                self._fault_reported = True
                reason, detail = self.core.fault
                self.get_logger().error(f"fault: {reason.value}: {detail}; zero torque sent, "
                                        "motors out of motor mode (deactivate and activate "
                                        "to clear)")
                self.publish_diagnostics()
            gc_policy.collect_if_due()  # right after the period's work: the next is a period away
            k += 1

    def _sensor(self, which: str) -> tuple[float, float] | None:
        core, now = self.core, time.monotonic()
        max_age = self.values["sensor_max_age_s"]
        if self.values[f"{which}_source"] == "can":
            r = core.rail if which == "rail" else core.toe_force
            return None if r is None or now - r.t_s > max_age else (r.a, r.b)
        r2 = self._rail_topic if which == "rail" else self._toe_topic
        return None if r2 is None or now - r2[2] > max_age else (r2[0], r2[1])

    def _publish_state(self) -> None:
        joints = self.core.joint_state()
        if joints is None or not self._pubs or not self.context.ok():
            return
        rail, toe = self._sensor("rail"), self._sensor("toe_force")
        if rail is None or toe is None:
            self.stale_periods += 1
            return
        theta, dtheta, tau = joints
        f_t, f_n = toe_force_in_wall(*toe, frame=self.values["toe_force_frame"], theta=theta,
                                     mount_angle_rad=self.values["toe_force_mount_angle_rad"])
        ns = self.get_clock().now().nanoseconds
        # as bytes: building the message objects cost more than the rest of the period
        self._pubs["js"].publish(joint_state_bytes(ns, theta, rail[0], dtheta, rail[1], tau))
        self._pubs["wrench"].publish(wrench_bytes(ns, f_t, f_n))
        self.states_published += 1

    # ------------------------------------------------------------------ inputs
    def _reject(self, table: dict[str, int], key: str, detail: str) -> None:
        table[key] = table.get(key, 0) + 1
        self._throttle.warning(key, detail)

    def _on_command(self, msg: Float64MultiArray) -> None:
        if self.source is None:
            return
        self.commands_received += 1
        check = check_effort_command(msg.data)
        if check.tau is None:
            self._reject(self.commands_rejected, check.reason,
                         f"{EFFORT_COMMANDS.name}: command rejected: {check.detail}")
            return
        self.source.on_command(check.tau, time.monotonic())

    def _on_timed(self, msg: JointTrajectory) -> None:
        """The monitor's approved plan: execute it by the node clock from its stamp (no
        stamp: from now); no points = cancel."""
        if self.source is None:
            return
        self.timed_received += 1
        if self.core is None or not self.core.active:
            self._reject(self.timed_rejected, "inactive",
                         f"{TIMED_TRAJECTORY.name}: rejected: the bridge is not active"
                         + (f" (fault: {self.core.fault[0].value})"
                            if self.core is not None and self.core.fault else ""))
            return
        if not msg.points:
            if self.source.cancel("cancelled by the monitor"):
                self.get_logger().info(f"{TIMED_TRAJECTORY.name}: plan cancelled, zero torque")
                self.publish_diagnostics()
            return
        now_act = self.get_clock().now().nanoseconds * 1e-9
        start = None if (msg.header.stamp.sec or msg.header.stamp.nanosec) else now_act
        try:
            profile = held_profile_from_msg(msg, start_s=start)
        except KickError as exc:
            self._reject(self.timed_rejected, "bad plan", f"{TIMED_TRAJECTORY.name}: rejected: {exc}")
            return
        self.source.load(profile, time.monotonic())
        lead_ms = 1e3 * (profile.start_s - now_act)
        self.get_logger().info(
            f"{TIMED_TRAJECTORY.name}: executing {len(msg.points)} points from {profile.start_s:.6f} s "
            f"to {profile.end_s:.6f} s of the node clock (now {now_act:.6f} s, "
            f"{lead_ms:+.3f} ms to the start)")
        if lead_ms < 0.0:  # the kick is not the plan: say so where the lab reads the run
            self.get_logger().warning(
                f"{TIMED_TRAJECTORY.name}: the plan arrived {-lead_ms:.1f} ms after its start: "
                f"{min(-lead_ms, 1e3 * (profile.end_s - profile.start_s)):.1f} ms of it skipped "
                "(timed_skipped_s; raise the monitor's execute_lead_s)")
        self.publish_diagnostics()

    def _on_heartbeat(self, msg: Header) -> None:
        if self.source is not None:
            self.source.heartbeat(time.monotonic())

    def _on_rail(self, msg: JointState) -> None:
        try:
            i = list(msg.name).index("rail")
            y, dy = float(msg.position[i]), float(msg.velocity[i])
        except (ValueError, IndexError):
            self._reject(self.sensor_rejected, "rail: no rail position and velocity",
                         f"{self.values['rail_topic']}: rejected: no joint rail with a "
                         "position and a velocity")
            return
        if not (math.isfinite(y) and math.isfinite(dy)):
            self._reject(self.sensor_rejected, "rail: non-finite",
                         f"{self.values['rail_topic']}: rejected: non-finite rail state")
            return
        self._rail_topic = (y, dy, time.monotonic())

    def _on_toe_force(self, msg: WrenchStamped) -> None:
        frame = self.values["toe_force_frame"]
        if msg.header.frame_id != frame:
            self._reject(self.sensor_rejected, "toe force: wrong frame",
                         f"{self.values['toe_force_topic']}: rejected: frame "
                         f"{msg.header.frame_id!r}, expected {frame!r}")
            return
        fx, fy = float(msg.wrench.force.x), float(msg.wrench.force.y)
        if not (math.isfinite(fx) and math.isfinite(fy)):
            self._reject(self.sensor_rejected, "toe force: non-finite",
                         f"{self.values['toe_force_topic']}: rejected: non-finite force")
            return
        self._toe_topic = (fx, fy, time.monotonic())

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        """The monitor entering e-stop stops the motors. Only the change counts: the
        monitor keeps reporting its latched e-stop until it is armed again, which needs the
        joint states of an active bridge."""
        for status in msg.status:
            if status.name != MONITOR_STATUS:
                continue
            reason = status_values(status).get("fault_reason", "")
            entered = reason == "e-stop" and self._monitor_fault != "e-stop"
            self._monitor_fault = reason
            if entered and self.core is not None and self.core.active:
                self.core.estop("the monitor's e-stop")
                self.get_logger().error("the monitor reports an e-stop: motors stopped")
                self.publish_diagnostics()

    def _srv_estop(self, request: Trigger.Request, response: Trigger.Response
                   ) -> Trigger.Response:
        if self.core is None:
            response.success, response.message = False, "not configured"
            return response
        self.core.estop("~/estop service")
        response.success = True
        response.message = "zero torque sent, motors out of motor mode; fault latched " \
                           "(deactivate and activate to clear)"
        self.publish_diagnostics()
        return response

    # ------------------------------------------------------------------ diagnostics
    def _on_diag_timer(self) -> None:
        self.publish_diagnostics()
        gc_policy.collect_if_due()  # also while the control loop does not run

    def publish_diagnostics(self, activation_error: str = "") -> None:
        """Publish the bridge's status and one status per motor on /diagnostics now."""
        core = self.core
        if core is None or "diag" not in self._pubs or not self.context.ok():
            return
        now = time.monotonic()
        fault = core.fault
        values: dict[str, Any] = {
            "state": "FAULT" if fault else "ACTIVE" if core.active else "INACTIVE",
            "fault_reason": fault[0].value if fault else "",
            "fault_detail": fault[1] if fault else activation_error,
            "periods": core.periods,
            "overruns": self.overruns,
            "control_priority": self.control_priority,
            **self._lateness_values(),
            **self._gc.values(),
            "applied_torque_nm": list(core.applied),
            "command_timeout_s": self.source.timeout_s if self.source else None,
            "command_timeouts": self.source.timeouts if self.source else 0,
            "commands_received": self.commands_received,
            # writers of the monitor's output this bridge's reader has matched (0: a command
            # sent now reaches nobody here)
            "command_publishers": self._entities[0].get_publisher_count() if self._entities
            else 0,
            "commands_rejected": sum(self.commands_rejected.values()),
            "timed_received": self.timed_received,
            "timed_rejected": sum(self.timed_rejected.values()),
            **(self.source.status() if self.source else {}),
            "frames_rejected": sum(core.counters.rejected.values()),
            "own_command_echoes": core.counters.echoes,
            "backlog_periods": core.counters.backlogs,
            "states_published": self.states_published,
            "stale_sensor_periods": self.stale_periods,
            "rail_source": self.values["rail_source"],
            "toe_force_source": self.values["toe_force_source"],
        }
        for reason, n in sorted(self.commands_rejected.items()):
            values[f"command rejected: {reason}"] = n
        for reason, n in sorted(self.timed_rejected.items()):
            values[f"timed plan rejected: {reason}"] = n
        for reason, n in sorted(core.counters.rejected.items()):
            values[f"frame rejected: {reason}"] = n
        for reason, n in sorted(self.sensor_rejected.items()):
            values[f"sensor rejected: {reason}"] = n
        if fault:
            level, message = "ERROR", f"fault latched: {fault[0].value}: {fault[1]}"
        elif activation_error:
            level, message = "ERROR", f"activation failed: {activation_error}"
        elif not core.active:
            level, message = "WARN", "inactive: motors out of motor mode"
        else:
            level, message = "OK", "active"
        statuses = [diagnostic_status(MOTOR_BRIDGE_STATUS, level, message, values)]
        for s in core.motors:
            silent = s.last_reply_s is None or now - s.last_reply_s > core.reply_timeout_s
            m_level = "ERROR" if fault and fault[0].value == "motor not answering" and silent \
                else "OK" if s.in_motor_mode else "WARN"
            statuses.append(diagnostic_status(
                f"{MOTOR_BRIDGE_STATUS}/{s.config.joint}", m_level,
                "motor mode" if s.in_motor_mode else "not in motor mode", s.values(now),
                hardware_id=f"kick_leg/{s.config.joint}_motor"))
        self._pubs["diag"].publish(diagnostic_array(self, statuses))

    def _lateness_values(self) -> dict[str, Any]:
        """How late the control loop started its periods (steady clock, since activation or
        the last timed plan), ms."""
        h = self.lateness
        if h is None or h.count == 0:
            return {"loop_late_p50_ms": None, "loop_late_p99_ms": None, "loop_late_max_ms": None}
        return {"loop_late_p50_ms": round(h.percentile(0.5) * 1e3, 4),
                "loop_late_p99_ms": round(h.percentile(0.99) * 1e3, 4),
                "loop_late_max_ms": round(h.max_s * 1e3, 4)}

    def summary(self) -> dict[str, Any]:
        """The bridge's part of a run summary (JSON-ready)."""
        core = self.core
        return {"periods": 0 if core is None else core.periods, "overruns": self.overruns,
                "fault": None if core is None or core.fault is None else
                f"{core.fault[0].value}: {core.fault[1]}",
                "commands_received": self.commands_received,
                "timed_received": self.timed_received,
                "timed_rejected": dict(self.timed_rejected),
                **({} if self.source is None else self.source.status()),
                "frames_rejected": {} if core is None else dict(core.counters.rejected),
                "states_published": self.states_published}


def _override_bus(config: HardwareConfig, interface: str, channel: str) -> HardwareConfig:
    if not interface and not channel:
        return config
    if not (interface and channel):
        raise HardwareConfigError("parameters can_interface and can_channel: give both or "
                                  "neither")
    return config.with_bus(BusConfig(interface, channel))


#: The motor_bridge process's GIL switch interval, s (``sys.setswitchinterval``).
GIL_SWITCH_INTERVAL_S = 0.0001


def main(args: Sequence[str] | None = None) -> int:
    """``ros2 run kick_ros motor_bridge [--ros-args ...]``: see :func:`common.run_node`; the
    control loop waits at most 0.1 ms for the GIL and no collection starts inside a period
    (:func:`thread_priority.run_with_priority`)."""
    return run_with_priority(MotorBridgeNode, args, gil_switch_interval_s=GIL_SWITCH_INTERVAL_S)


if __name__ == "__main__":
    raise SystemExit(main())
