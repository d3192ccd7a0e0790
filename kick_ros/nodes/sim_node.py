"""``sim_node``: the leg and the wall, integrated in sim time (lifecycle node).

Stands where the physical leg's ros2_control stack would: it listens like an
``effort_controllers/JointGroupEffortController`` named ``effort_controller`` and publishes
what ``joint_state_broadcaster`` and a ``force_torque_sensor_broadcaster`` named
``toe_force`` would (shared/design/architecture.md), plus ``/clock``. The physics is
:class:`kick_ros.core.simulate.LegStepper` (the core's model and integrator, contact events
inside every period); :class:`kick_ros.simulator.schedule.SimSchedule` decides when to step.

=================================  ==============================  ===========================
topic                              type                            notes
=================================  ==============================  ===========================
sub ``/effort_controller/commands`` std_msgs/Float64MultiArray     [ankle, knee, hip] N m,
                                                                   held (zero-order hold)
sub ``/kick/plan``                 trajectory_msgs/JointTrajectory point 0 = initial posture
sub ``/kick/timed_trajectory``     trajectory_msgs/JointTrajectory the monitor's approved plan,
                                                                   executed by sim time
sub ``/kick/monitor_heartbeat``    std_msgs/Header                 the monitor is alive
pub ``/clock``                     rosgraph_msgs/Clock             after every period
pub ``/joint_states``              sensor_msgs/JointState          ankle, knee, hip, rail
pub ``/toe_force/wrench``          geometry_msgs/WrenchStamped     frame wall, x = f_T, y = f_N
pub ``/sim_node/markers``          visualization_msgs/MarkerArray  links, joints, COG, wall
pub ``/diagnostics``               diagnostic_msgs/DiagnosticArray status ``kick_ros/sim_node``
=================================  ==============================  ===========================

Services ``/sim_node/reset`` (std_srvs/Trigger) and ``/sim_node/pause`` (std_srvs/SetBool,
true = pause). Parameters: :data:`PARAMS` (config/sim_node.yaml); docs/nodes.md.

Timed execution: a plan on ``/kick/timed_trajectory`` is applied by sim time, period by
period, by :class:`kick_ros.actuator.TimedTorqueExecutor` (the class the leg's motor bridge
runs): a late message cannot shift a torque in time. At ``real_time_factor > 0`` the
per-period work (taking commands, plans and heartbeats, stepping, publishing the state) runs
on a thread of its own that takes the messages directly, not behind executor callbacks.

Stamps are sim time, ``k / publish_rate_hz`` for the state after period k, in integer
nanoseconds; the toe force is the force at that instant (0 when the toe is free), the
joint efforts the torque applied over the period that just ended. The node does not use
sim time itself: it is the source.
"""
from __future__ import annotations

import math
import threading
import time
from typing import Any, Sequence

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rclpy.lifecycle import LifecycleState, TransitionCallbackReturn
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, Header
from std_srvs.srv import SetBool, Trigger
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from ..actuator import TimedTorqueExecutor
from ..contract import (CLOCK, DIAGNOSTICS, EFFORT_COMMANDS, JOINT_STATES, MONITOR_HEARTBEAT,
                        MONITOR_NODE, PLAN, SIM_MARKERS, SIM_NODE, SIM_PAUSE, SIM_RESET,
                        SIM_STATUS, TIMED_TRAJECTORY, TOE_WRENCH)
from ..core.errors import KickError, ParameterError
from ..core.model import joint_from_absolute
from ..core.params import RobotParams
from .common import (ParamSpec, ReleasingLifecycleNode, ThrottledLog, declare_parameters,
                     diagnostic_array, diagnostic_status, qos_profile, read_parameters,
                     run_node, steady_clock)
from .messages import (clock_msg, held_profile_from_msg, initial_phi_from_plan_msg,
                       joint_state_msg, leg_markers, time_msg, wrench_msg)
from .robot_params import ROBOT_PREFIX, robot_params_for
from ..actuator.command_timeout import CommandTimeout
from ..actuator.effort_command import check_effort_command
from ..simulator.schedule import SimMode, SimSchedule

__all__ = ["PARAMS", "SimNode", "main"]

#: Wall period of the stepping timer (paced ticks, lockstep timeouts), s.
TICK_S = 0.001
#: Wall time one tick may spend integrating while running free, s (> TICK_S).
FREE_RUN_BUDGET_S = 0.004
#: Longest wait of the real-time stepping thread when no period is due, s: its actuator
#: inputs wake it at once (an rcl wait on their subscriptions); the wait ends this often so
#: that the timeouts are checked and a stop is seen.
LOOP_POLL_S = 0.01

PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec("autostart", True, "configure and activate on start; false waits for lifecycle "
              "transitions"),
    ParamSpec("publish_rate_hz", 1000.0, "integration period and publishing rate of "
              f"{CLOCK.name}, {JOINT_STATES.name} and {TOE_WRENCH.name}, per second of sim "
              "time", "Hz", (1.0, 100000.0)),
    ParamSpec("real_time_factor", 1.0, "sim seconds per wall second; 0 = lockstep: each "
              "period waits for the next command (at most lockstep_timeout_s), as fast as "
              "possible", "", (0.0, 1000.0)),
    ParamSpec("lockstep_timeout_s", 0.1, "at real_time_factor 0, longest wall time a period "
              "waits for a command before the held command is kept and the sim runs free",
              "s", (1e-4, 10.0)),
    ParamSpec("command_timeout_s", 0.05, "wall time without a command after which a held "
              "non-zero torque drops to zero, as a motor driver's own command timeout does "
              "(the monitor's watchdog cuts first; this covers a dead or silent monitor); "
              "0 = hold forever", "s", (0.0, 10.0)),
    ParamSpec("heartbeat_timeout_s", 0.2, f"during a timed plan ({TIMED_TRAJECTORY.name}), wall "
              "time without a heartbeat from the monitor after which the plan is cancelled "
              "and zero torque held; 0 = never (the plan's consumption was approved as a "
              "whole, so this stops a kick whose monitor died, it does not bound the budget)",
              "s", (0.0, 10.0)),
    ParamSpec("hold_until_command", True, "after activation and reset, keep sim time at 0 "
              "(leg at rest, in equilibrium) until the first non-zero command"),
    ParamSpec("initial_phi_rad", [1.2, -0.6, 0.6], "absolute initial body angles phi_1..phi_3 "
              f"used until a plan arrives on {PLAN.name} (its point 0 then wins)", "rad",
              (-2 * math.pi, 2 * math.pi), length=3),
    ParamSpec("stop_time_s", 0.0, "sim time at which the sim stops (time stands still until "
              "a reset); 0 = never", "s", (0.0, 1e6)),
    ParamSpec("idle_publish_rate_hz", 20.0, f"wall rate at which the state (and {CLOCK.name}) is "
              "republished while held, paused or stopped", "Hz", (0.1, 1000.0)),
    ParamSpec("marker_rate_hz", 50.0, f"rate of {SIM_MARKERS.name} per second of sim time; 0 = "
              "off", "Hz", (0.0, 1000.0)),
    ParamSpec("diagnostics_rate_hz", 2.0, f"wall rate of {DIAGNOSTICS.name} (also sent on every "
              "mode change)", "Hz", (0.1, 100.0)),
    ParamSpec("allowed_commanders", [MONITOR_NODE], "node names allowed to publish on "
              f"{EFFORT_COMMANDS.name} (the monitor is the only path to the actuators)"),
    ParamSpec("foreign_command_policy", "report", "what to do while another node publishes on "
              f"{EFFORT_COMMANDS.name}: report (diagnostics WARN, commands applied) or "
              "reject (diagnostics ERROR, every command ignored and zero torque held: rclpy "
              "cannot tell which publisher sent a message)", choices=("report", "reject")),
    ParamSpec("publisher_check_period_s", 0.5, "wall period of the check for foreign "
              f"publishers on {EFFORT_COMMANDS.name}", "s", (0.01, 60.0)),
    ParamSpec("robot_file", "", "robot parameter YAML (config/robot.yaml format); empty = the "
              "paper's leg"),
)


class SimNode(ReleasingLifecycleNode):
    """The simulated leg (see the module docstring).

    Args:
        **node_kwargs: passed to ``rclpy.node.Node`` (``context``, ``parameter_overrides``...).
    """

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__(SIM_NODE, **node_kwargs)
        self._param_errors = declare_parameters(self, PARAMS, ignore_prefixes=(ROBOT_PREFIX,))
        self._throttle = ThrottledLog(self.get_logger())
        self._entities: list[Any] = []
        self._timers: list[Any] = []
        self._pubs: dict[str, Any] = {}
        self._active = False
        self.stepper: Any = None
        self.schedule: SimSchedule | None = None
        self.params: RobotParams | None = None
        self.plan_phi: np.ndarray | None = None
        self.tau = (0.0, 0.0, 0.0)
        self.applied = (0.0, 0.0, 0.0)  # torque over the period that just ended
        self.command_timeout = CommandTimeout(0.0)  # the parameter's, from configure on
        self.timed = TimedTorqueExecutor(heartbeat_timeout_s=0.0)
        self.timed_rejected = 0
        self.heartbeats = 0
        # the stepping thread (real time) and the executor's callbacks share the state
        self._lock = threading.RLock()
        self._loop: threading.Thread | None = None
        self._loop_stop = threading.Event()
        self._taker: Any = None
        self._takes: list[tuple[Any, Any]] = []
        self.commands_received = 0
        self.commands_rejected: dict[str, int] = {}
        self.foreign_publishers: list[str] = []
        self.published = 0

    # ------------------------------------------------------------------ lifecycle
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Check parameters, build the leg, create publishers, subscriptions, services."""
        try:
            if self._param_errors:
                for err in self._param_errors[1:]:
                    self.get_logger().error(err)
                raise ParameterError(self._param_errors[0])
            v = read_parameters(self, PARAMS)
            self.params = robot_params_for(self, v["robot_file"])
            from ..core.simulate import LegStepper  # compiled kernels: import on use
            self.stepper = LegStepper(self.params, v["initial_phi_rad"])
            _warm_up(LegStepper(self.params, v["initial_phi_rad"]), 1.0 / v["publish_rate_hz"])
        except KickError as exc:
            self.get_logger().error(f"configure failed: {exc}")
            return TransitionCallbackReturn.FAILURE
        self.values = v
        self.rate = float(v["publish_rate_hz"])
        self.dt = 1.0 / self.rate
        self.schedule = SimSchedule(rate_hz=self.rate, real_time_factor=v["real_time_factor"],
                                    lockstep_timeout_s=v["lockstep_timeout_s"],
                                    hold_until_command=v["hold_until_command"],
                                    stop_time_s=v["stop_time_s"])
        self.command_timeout = CommandTimeout(v["command_timeout_s"])
        self.timed = TimedTorqueExecutor(heartbeat_timeout_s=v["heartbeat_timeout_s"])
        self._marker_every = (max(1, int(round(self.rate / v["marker_rate_hz"])))
                              if v["marker_rate_hz"] > 0.0 else 0)
        self._allowed = set(v["allowed_commanders"])
        self._reject_foreign = v["foreign_command_policy"] == "reject"
        self._pubs = {
            "clock": self.create_publisher(Clock, CLOCK.name, qos_profile(CLOCK)),
            "js": self.create_publisher(JointState, JOINT_STATES.name, qos_profile(JOINT_STATES)),
            "wrench": self.create_publisher(WrenchStamped, TOE_WRENCH.name,
                                             qos_profile(TOE_WRENCH)),
            "markers": self.create_publisher(MarkerArray, SIM_MARKERS.private,
                                              qos_profile(SIM_MARKERS)),
            "diag": self.create_publisher(DiagnosticArray, DIAGNOSTICS.name,
                                           qos_profile(DIAGNOSTICS)),
        }
        actuator_inputs = ((Float64MultiArray, EFFORT_COMMANDS, self._on_command),
                           (JointTrajectory, TIMED_TRAJECTORY, self._on_timed),
                           (Header, MONITOR_HEARTBEAT, self._on_heartbeat))
        self._entities = []
        if self.schedule.lockstep:  # each period waits for a command: executor callbacks
            self._entities += [self.create_subscription(t, topic.name, cb, qos_profile(topic))
                               for t, topic, cb in actuator_inputs]
        else:  # real time: the stepping thread takes them itself (see _run_loop)
            from rclpy.node import Node
            self._taker = Node(f"{SIM_NODE}_actuator", context=self.context,
                               start_parameter_services=False, enable_rosout=False)
            self._takes = [(self._taker.create_subscription(t, topic.name, _never_called,
                                                            qos_profile(topic)), cb)
                           for t, topic, cb in actuator_inputs]
        self._entities += [
            self.create_subscription(JointTrajectory, PLAN.name, self._on_plan,
                                     qos_profile(PLAN)),
            self.create_service(Trigger, SIM_RESET.private, self._srv_reset),
            self.create_service(SetBool, SIM_PAUSE.private, self._srv_pause),
        ]
        self.get_logger().info(
            f"configured: {self.rate:g} Hz, real_time_factor {self.schedule.rtf:g}"
            f"{' (lockstep)' if self.schedule.lockstep else ''}, hold_until_command "
            f"{self.schedule.hold_until_command}, stop at "
            f"{v['stop_time_s']:g} s" + (" (never)" if v["stop_time_s"] == 0 else ""))
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Reset to the initial posture and start the clock."""
        self._active = True
        self.reset()
        wall = steady_clock()
        v = self.values
        self._timers = [
            self.create_timer(1.0 / v["idle_publish_rate_hz"], self._on_idle, clock=wall),
            self.create_timer(1.0 / v["diagnostics_rate_hz"], self.publish_diagnostics,
                              clock=wall),
            self.create_timer(v["publisher_check_period_s"], self._check_publishers,
                              clock=wall),
        ]
        if self._taker is None:
            self._timers.append(self.create_timer(TICK_S, self._on_tick, clock=wall))
        else:
            self._loop_stop.clear()
            self._loop = threading.Thread(target=self._run_loop, name="sim_node_steps",
                                          daemon=True)
            self._loop.start()
        self.get_logger().info(f"active: {self._mode_text()}")
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop stepping (time stands still)."""
        self._active = False
        self._destroy_timers()
        self.publish_diagnostics()
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Destroy what configure created."""
        self._destroy_entities()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Release everything."""
        self._active = False
        self._destroy_timers()
        self._destroy_entities()
        return TransitionCallbackReturn.SUCCESS

    def destroy_node(self) -> None:
        """Stop the stepping thread and release its node, then destroy this one."""
        self._active = False
        self._destroy_timers()
        if self._taker is not None:
            taker, self._taker, self._takes = self._taker, None, []
            try:
                taker.destroy_node()
            except Exception:  # the context may already be going down
                pass
        super().destroy_node()

    def _destroy_timers(self) -> None:
        self._loop_stop.set()
        if self._loop is not None and self._loop is not threading.current_thread():
            self._loop.join(timeout=2.0)
        self._loop = None
        for timer in self._timers:
            self.destroy_timer(timer)
        self._timers = []

    def _destroy_entities(self) -> None:
        for entity in self._entities:
            if hasattr(entity, "srv_type"):
                self.destroy_service(entity)
            else:
                self.destroy_subscription(entity)
        for pub in self._pubs.values():
            self.destroy_publisher(pub)
        self._entities, self._pubs = [], {}
        if self._taker is not None:
            taker, self._taker, self._takes = self._taker, None, []
            try:
                taker.destroy_node()
            except Exception:  # the context may already be going down
                pass

    # ------------------------------------------------------------------ state
    @property
    def k(self) -> int:
        """Periods integrated since the last reset."""
        return 0 if self.schedule is None else self.schedule.k

    @property
    def sim_time_ns(self) -> int:
        """Current sim time in ns (``k / rate``, exact)."""
        return int(round(self.k * 1e9 / self.rate))

    @property
    def mode(self) -> SimMode | None:
        """Current :class:`SimMode` (None before configure)."""
        return None if self.schedule is None else self.schedule.mode

    def _mode_text(self) -> str:
        assert self.schedule is not None
        return (f"{self.schedule.mode.value} at t = {self.sim_time_ns * 1e-9:.6f} s"
                + (" (waiting for the first non-zero command)"
                   if self.schedule.mode is SimMode.HELD else ""))

    def reset(self) -> str:
        """Back to the initial posture (the plan's point 0, else initial_phi_rad), at rest,
        toe on the wall, sim time 0, zero torque held; publishes that state."""
        assert self.schedule is not None and self.stepper is not None
        phi = self.plan_phi if self.plan_phi is not None else np.asarray(
            self.values["initial_phi_rad"])
        source = "plan point 0" if self.plan_phi is not None else "initial_phi_rad"
        with self._lock:
            self.stepper.reset(phi)
            self.tau = self.applied = (0.0, 0.0, 0.0)
            self.command_timeout.clear()
            self.timed.release()
            self.schedule.reset(time.monotonic())
            self.publish_state()
        self.publish_diagnostics()
        return f"reset to {source} phi = {[round(float(p), 6) for p in phi]} rad, t = 0"

    # ------------------------------------------------------------------ stepping
    def _step(self, n: int) -> None:
        """Integrate ``n`` periods with the held torque, publishing after each."""
        assert self.schedule is not None
        k0, done = self.schedule.k, 0
        for _ in range(n):
            k = k0 + done
            timed = self.timed.torque(k * self.dt, (k + 1) * self.dt)
            self.applied = self.tau if timed is None else timed
            try:
                self.stepper.advance(self.dt, self.applied)
            except KickError as exc:
                self.get_logger().error(f"integration failed, pausing: {exc}")
                self.schedule.stepped(done, time.monotonic())
                self.schedule.pause(True, time.monotonic())
                return
            done += 1
            self.publish_state(k0 + done)
        self.schedule.stepped(done, time.monotonic())
        if self.schedule.mode is SimMode.STOPPED:
            self.get_logger().info(f"stop_time_s reached: {self._mode_text()}")
            self.publish_diagnostics()

    def _on_tick(self) -> None:
        """Wall-clock tick: paced periods, lockstep timeouts, and free running (lockstep
        without commands: integrate for a wall budget longer than the tick, so the timer is
        due again at once, then let the other callbacks in)."""
        if not (self._active and self.schedule is not None):
            return
        self._check_timeouts(time.monotonic())
        n = self.schedule.on_tick(time.monotonic())
        if not self.schedule.free_running:
            if n:
                self._step(n)
            return
        t_end = time.monotonic() + FREE_RUN_BUDGET_S
        while n > 0:
            self._step(min(n, 10))
            if not self.schedule.free_running or time.monotonic() > t_end:
                break
            n = self.schedule.on_tick(time.monotonic())

    def _check_timeouts(self, now_s: float) -> None:
        """The actuator side's own timeouts, on the steady clock: a held command without a
        new one, a timed plan without the monitor's heartbeat."""
        if self.command_timeout.tick(now_s):
            self.tau = (0.0, 0.0, 0.0)
            self.get_logger().warning(
                f"{EFFORT_COMMANDS.name}: no command for "
                f"{self.command_timeout.timeout_s * 1e3:g} ms: zero torque held until the next "
                "command")
            self.publish_diagnostics()
        if self.timed.check(now_s):
            self.get_logger().warning(f"{TIMED_TRAJECTORY.name}: plan cancelled, zero torque: "
                                      f"{self.timed.cancel_reason}")
            self.publish_diagnostics()

    def _run_loop(self) -> None:
        """Real time: take the actuator inputs, check the timeouts, integrate the periods
        that are due, then wait in rcl on the inputs until the next period (at most
        LOOP_POLL_S); nothing else runs on this thread, so a period is not held up behind
        other callbacks, and a held or stopped simulator does not poll."""
        import contextlib

        from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

        takes = list(self._takes)
        wait_set = _rclpy.WaitSet(len(takes), 0, 0, 0, 0, 0, self.context.handle)
        try:
            with contextlib.ExitStack() as handles:
                for sub, _ in takes:
                    handles.enter_context(sub.handle)
                while not self._loop_stop.is_set() and self.context.ok():
                    with self._lock:
                        now = time.monotonic()
                        for sub, callback in takes:
                            while True:
                                got = sub.handle.take_message(sub.msg_type, False)
                                if got is None:
                                    break
                                callback(got[0])
                        if self._active and self.schedule is not None:
                            self._check_timeouts(now)
                            n = self.schedule.on_tick(time.monotonic())
                            if n:
                                self._step(n)
                            due = self.schedule.next_due_s()
                        else:
                            due = None
                    wait = LOOP_POLL_S if due is None else min(due - time.monotonic(),
                                                               LOOP_POLL_S)
                    if wait > 0.0:
                        # sleep in rcl's wait on the inputs: a command or a plan wakes it
                        wait_set.clear_entities()
                        for sub, _ in takes:
                            wait_set.add_subscription(sub.handle)
                        wait_set.wait(int(wait * 1e9))
        except Exception as exc:  # noqa: BLE001  (reported; the timers keep the node visible)
            if self.context.ok():
                self.get_logger().error(f"stepping thread stopped: {exc!r}")

    # ------------------------------------------------------------------ publishing
    def publish_state(self, k: int | None = None) -> None:
        """Joint states, toe wrench, /clock (in that order) after period ``k`` (default: the
        current one)."""
        if not self._pubs or not self.context.ok():
            return
        k = self.k if k is None else k
        ns = int(round(k * 1e9 / self.rate))
        x = self.stepper.state
        theta, rail, dtheta, drail = joint_from_absolute(x[:4], x[4:8])
        f_t, f_n = self.stepper.toe_force
        self._pubs["js"].publish(joint_state_msg(ns, theta, rail, dtheta, drail, self.applied))
        self._pubs["wrench"].publish(wrench_msg(ns, f_t, f_n))
        self._pubs["clock"].publish(clock_msg(ns))
        self.published += 1
        if self._marker_every and k % self._marker_every == 0:
            self._pubs["markers"].publish(leg_markers(self.params, self.stepper.state[:4], ns,
                                                      in_contact=self.stepper.in_contact))

    def _on_idle(self) -> None:
        with self._lock:
            if self._active and self.schedule is not None and self.schedule.mode is not \
                    SimMode.RUNNING:
                self.publish_state()

    def publish_diagnostics(self) -> None:
        """Publish the simulator's status on /diagnostics now."""
        if "diag" not in self._pubs or self.schedule is None or not self.context.ok():
            return
        s = self.schedule
        now = time.monotonic()
        values: dict[str, Any] = {
            "lifecycle": "active" if self._active else "inactive",
            "mode": s.mode.value,
            "sim_time_s": self.sim_time_ns * 1e-9,
            "periods": s.k,
            "publish_rate_hz": self.rate,
            "real_time_factor": s.rtf,
            "measured_real_time_factor": s.measured_rtf(now),
            "lockstep_timeouts": s.timeouts,
            "applied_torque_nm": list(self.applied),
            "command_timeout_s": self.command_timeout.timeout_s,
            "command_timeouts": self.command_timeout.timeouts,
            "commands_received": self.commands_received,
            "commands_rejected": sum(self.commands_rejected.values()),
            "in_contact": bool(self.stepper.in_contact),
            "contacts": int(self.stepper.contacts),
            "cog_y_m": self.stepper.cog_y,
            "cog_velocity_y_mps": self.stepper.cog_velocity_y,
            "initial_posture": "plan point 0" if self.plan_phi is not None
            else "initial_phi_rad",
            "foreign_publishers": list(self.foreign_publishers),
            "foreign_command_policy": self.values["foreign_command_policy"],
            "heartbeats": self.heartbeats,
            "timed_rejected": self.timed_rejected,
            **self.timed.status(),
        }
        for reason, n in sorted(self.commands_rejected.items()):
            values[f"rejected: {reason}"] = n
        if self.foreign_publishers:
            level = "ERROR" if self._reject_foreign else "WARN"
            message = (f"foreign publisher(s) on {EFFORT_COMMANDS.name}: "
                       f"{', '.join(self.foreign_publishers)}"
                       + ("; commands ignored, zero torque" if self._reject_foreign else ""))
        elif not self._active:
            level, message = "WARN", "inactive"
        elif self.timed.heartbeat_timeouts and self.timed.state.value == "cancelled":
            level, message = "WARN", (f"{self._mode_text()}; timed plan cancelled: "
                                      f"{self.timed.cancel_reason}")
        elif self.command_timeout.tripped:
            level, message = "WARN", (f"{self._mode_text()}; command timeout: zero torque held "
                                      "until the next command")
        else:
            level, message = "OK", self._mode_text()
        status = diagnostic_status(SIM_STATUS, level, message, values)
        msg = diagnostic_array(self, [status])
        msg.header.stamp = time_msg(self.sim_time_ns)
        self._pubs["diag"].publish(msg)

    # ------------------------------------------------------------------ inputs
    def _reject(self, reason: str, detail: str) -> None:
        self.commands_rejected[reason] = self.commands_rejected.get(reason, 0) + 1
        self._throttle.warning(f"{EFFORT_COMMANDS.name}:{reason}",
                               f"{EFFORT_COMMANDS.name}: command rejected: {detail}")

    def _on_command(self, msg: Float64MultiArray) -> None:
        if not self._active or self.schedule is None:
            return
        self.commands_received += 1
        check = check_effort_command(msg.data)
        if check.tau is None:
            self._reject(check.reason, check.detail)
            return
        tau = check.tau
        if self._reject_foreign and self.foreign_publishers:
            self.tau = (0.0, 0.0, 0.0)
            self.command_timeout.clear()
            self._reject("foreign publisher", f"ignored while {', '.join(self.foreign_publishers)}"
                         f" publish(es) on {EFFORT_COMMANDS.name} (zero torque held)")
            return
        self.timed.release()  # a direct command (the monitor's zeros, a stream) takes over
        self.tau = tau
        self.command_timeout.command(tau, time.monotonic())
        was_held = self.schedule.mode is SimMode.HELD
        n = self.schedule.on_command(tau, time.monotonic())
        if was_held and self.schedule.mode is SimMode.RUNNING:
            self.get_logger().info("first non-zero command: the kick starts at sim time 0")
            self.publish_diagnostics()
        if n:
            self._step(n)

    def _on_timed(self, msg: JointTrajectory) -> None:
        """An approved plan from the monitor: execute it by sim time (no points = cancel)."""
        if not self._active or self.schedule is None:
            return
        now = time.monotonic()
        if not msg.points:
            if self.timed.cancel("cancelled by the monitor"):
                self.get_logger().info(f"{TIMED_TRAJECTORY.name}: plan cancelled, zero torque")
            return
        start = None if (msg.header.stamp.sec or msg.header.stamp.nanosec) else self.k * self.dt
        try:
            profile = held_profile_from_msg(msg, start_s=start)
        except KickError as exc:
            self.timed_rejected += 1
            self._throttle.warning(f"{TIMED_TRAJECTORY.name}:bad",
                                   f"{TIMED_TRAJECTORY.name}: rejected: {exc}")
            return
        self.tau = (0.0, 0.0, 0.0)
        self.command_timeout.clear()
        self.timed.load(profile, now)
        self.schedule.release(now)
        self.get_logger().info(
            f"{TIMED_TRAJECTORY.name}: executing {len(msg.points)} points from sim time "
            f"{profile.start_s:.6f} s to {profile.end_s:.6f} s (now {self.k * self.dt:.6f} s)")
        self.publish_diagnostics()

    def _on_heartbeat(self, msg: Header) -> None:
        self.heartbeats += 1
        self.timed.heartbeat(time.monotonic())

    def _on_plan(self, msg: JointTrajectory) -> None:
        try:
            phi = initial_phi_from_plan_msg(msg)
        except KickError as exc:
            self._throttle.warning(f"{PLAN.name}:bad", f"{PLAN.name}: ignored: {exc}")
            return
        self.plan_phi = phi
        if self._active and self.schedule is not None and self.schedule.mode is SimMode.HELD \
                and self.schedule.k == 0:
            self.get_logger().info(f"{PLAN.name}: {self.reset()}")
        else:
            self.get_logger().info(f"{PLAN.name}: initial posture stored for the next reset")

    def _check_publishers(self) -> None:
        infos = self.get_publishers_info_by_topic(EFFORT_COMMANDS.name)
        foreign = sorted({(i.node_namespace.rstrip("/") + "/" + i.node_name)
                          for i in infos if i.node_name not in self._allowed})
        if foreign != self.foreign_publishers:
            self.foreign_publishers = foreign
            if foreign:
                self.get_logger().warning(
                    f"foreign publisher(s) on {EFFORT_COMMANDS.name}: {', '.join(foreign)} "
                    f"(allowed: {', '.join(sorted(self._allowed))})"
                    + ("; ignoring every command while they are there"
                       if self._reject_foreign else ""))
            else:
                self.get_logger().info(f"{EFFORT_COMMANDS.name}: no foreign publisher any more")
            self.publish_diagnostics()

    # ------------------------------------------------------------------ services
    def _srv_reset(self, request: Trigger.Request, response: Trigger.Response
                   ) -> Trigger.Response:
        if not self._active:
            response.success, response.message = False, "node inactive: activate it first"
            return response
        response.success, response.message = True, self.reset()
        self.get_logger().info(f"reset: {response.message}")
        return response

    def _srv_pause(self, request: SetBool.Request, response: SetBool.Response
                   ) -> SetBool.Response:
        if not self._active or self.schedule is None:
            response.success, response.message = False, "node inactive: activate it first"
            return response
        with self._lock:
            changed = self.schedule.pause(bool(request.data), time.monotonic())
        response.success = True
        response.message = (("paused" if request.data else "resumed") if changed else
                            "unchanged") + f": {self._mode_text()}"
        self.publish_diagnostics()
        return response

    def summary(self) -> dict[str, Any]:
        """The simulator's part of a run summary (JSON-ready)."""
        s = self.schedule
        return {"sim_time_s": self.sim_time_ns * 1e-9, "periods": self.k,
                "mode": None if s is None else s.mode.value,
                "lockstep_timeouts": None if s is None else s.timeouts,
                "command_timeouts": self.command_timeout.timeouts,
                "commands_received": self.commands_received,
                "heartbeats": self.heartbeats, **self.timed.status(),
                "commands_rejected": dict(self.commands_rejected),
                "foreign_publishers": list(self.foreign_publishers),
                "contacts": None if self.stepper is None else int(self.stepper.contacts)}


def _never_called(_: Any) -> None:  # pragma: no cover  (the stepping thread takes them)
    raise AssertionError("the real-time inputs are taken by the stepping thread, not spun")


def _warm_up(stepper: Any, dt: float) -> None:
    """Call every compiled function the stepping path uses once, so that loading them
    (0.1-0.3 s from numba's cache, longer on a first run) happens at configure and not at
    the first command, where it would stall the loop past the monitor's watchdog."""
    stepper.advance(dt, (0.0, 0.0, 0.0))
    stepper.advance(dt, (-5.0, 0.0, 0.0))  # presses the toe into the wall: contact kernels
    _ = (stepper.toe_force, stepper.cog_y, stepper.cog_velocity_y, stepper.in_contact)


def main(args: Sequence[str] | None = None) -> int:
    """``ros2 run kick_ros sim_node [--ros-args ...]``: see :func:`common.run_node`."""
    return run_node(SimNode, args, warn_shared_memory=True)


if __name__ == "__main__":
    raise SystemExit(main())
