"""``monitor``: the only path from software to the actuators (lifecycle node).

Forwards ``/kick/torque_request`` to ``/effort_controller/commands`` while armed, after
checking the plan, the measured posture, every command, the torque budget and the
watchdog; a thin adapter over :class:`kick_ros.safety.monitor_logic.MonitorLogic`.

Interface (names as in shared/design/architecture.md):

=================================  ==============================  ===========================
subscribes                         type                            notes
=================================  ==============================  ===========================
``/kick/plan``                     trajectory_msgs/JointTrajectory transient-local, depth 1
``/kick/torque_request``           std_msgs/Float64MultiArray      [ankle, knee, hip] N m; taken
                                                                   by a thread of its own
``/joint_states``                  sensor_msgs/JointState          posture check, take-off hook
``/toe_force/wrench``              geometry_msgs/WrenchStamped     take-off hook
``/kick/trajectory_request``       trajectory_msgs/JointTrajectory a timed plan, held efforts
=================================  ==============================  ===========================

Timed execution: ``~/execute`` arms and approves the timed plan of
``/kick/trajectory_request`` (its exact held J within the budget) and hands it to the
actuators on ``/kick/timed_trajectory``, stamped with its start on the node clock; while
the timed plan is armed the monitor sends ``/kick/monitor_heartbeat`` (std_msgs/Header) from a thread of its
own every ``heartbeat_period_s``, so that the actuators drop to zero when it goes silent.

publishes ``/effort_controller/commands`` (std_msgs/Float64MultiArray, what the actuators
apply: every forwarded command, and zeros on disarm, fault, e-stop, activate, deactivate)
and ``/diagnostics`` (diagnostic_msgs/DiagnosticArray, status ``kick_ros/monitor``,
hardware_id ``kick_leg``, at ``diagnostics_rate_hz`` and on every state change).
Services ``/monitor/arm``, ``/monitor/disarm``, ``/monitor/estop`` (std_srvs/Trigger).
Parameters: :data:`PARAMS` (config/monitor.yaml).
"""
from __future__ import annotations

import math
import threading
import time
from dataclasses import fields
from typing import Any, Callable, Protocol, Sequence

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rclpy.duration import Duration
from rclpy.lifecycle import LifecycleState, TransitionCallbackReturn
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, Header
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from ..contract import (CLOCK, DIAGNOSTICS, EFFORT_COMMANDS, JOINT_STATES, MONITOR_ARM,
                        MONITOR_DISARM, MONITOR_ESTOP, MONITOR_EXECUTE, MONITOR_HEARTBEAT,
                        MONITOR_NODE, MONITOR_STATUS, PLAN, STATE_JOINTS, TIMED_TRAJECTORY,
                        TOE_WRENCH, TORQUE_REQUEST, TRAJECTORY_REQUEST)
from ..core.errors import ParameterError
from ..core.takeoff_detector import DEFAULT_IMPULSE_THRESHOLD_NS, detector_from_parameters
from ..safety import Action, MonitorLimits, MonitorLogic, MonitorState, Reason, TakeoffObserver
from . import gc_policy
from .common import (ParamSpec, ReleasingLifecycleNode, ThrottledLog, declare_parameters,
                     diagnostic_array, diagnostic_status, qos_profile, read_parameters,
                     steady_clock)
from . import f64_cdr
from .budget_topic import BudgetPublisher
from .messages import duration_s, held_trajectory_msg
from .request_intake import Intake, serialized, with_depth
from .thread_priority import ThreadPriority, run_with_priority

__all__ = ["MonitorNode", "PARAMS", "Recorder", "main"]

#: Period of the steady-clock check during a timed plan, s (feedback and applied budget).
TIMED_CHECK_PERIOD_S = 0.01
#: The monitor process's GIL switch interval, s (``sys.setswitchinterval``).
GIL_SWITCH_INTERVAL_S = 0.0005

#: The monitor's parameters (all read-only: a safety limit changes only with a restart).
PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec("autostart", True, "configure and activate on start; false waits for lifecycle "
              "transitions (ros2 lifecycle set /monitor configure)"),
    ParamSpec("alpha_n2m2s", 0.12, "torque budget alpha, int sum tau^2 dt", "N^2 m^2 s",
              (0.0, 1000.0), low_open=True),
    ParamSpec("budget_tolerance", 0.1, "relative tolerance: a plan and the forwarded stream "
              "may use alpha * (1 + budget_tolerance)", "", (0.0, 1.0)),
    ParamSpec("torque_limit_nm", [10.0, 10.0, 10.0], "per-joint torque magnitude limit, "
              "ankle, knee, hip; commands are clamped to it, plans beyond it refused", "N m",
              (0.0, 1e4), low_open=True, length=3),
    ParamSpec("watchdog_timeout_s", 0.010, "longest steady-clock gap between valid commands "
              "while armed", "s", (1e-4, 10.0)),
    ParamSpec("arm_timeout_s", 1.0, "longest steady-clock wait for the first command after "
              "arming (output is zero until then)", "s", (1e-3, 3600.0)),
    ParamSpec("check_period_s", 0.001, "period of the steady-clock watchdog and budget check; "
              "keep it <= one control period and <= watchdog_timeout_s", "s", (1e-5, 1.0)),
    ParamSpec("posture_tolerance_rad", 0.05, "largest |measured - planned| initial joint "
              "angle for arming (wrapped to (-pi, pi])", "rad", (0.0, math.pi)),
    ParamSpec("joint_state_max_age_s", 1.0, "the posture check needs a joint state at most "
              "this old (steady clock)", "s", (1e-3, 1e6)),
    ParamSpec("diagnostics_rate_hz", 10.0, f"rate of {DIAGNOSTICS.name} (also sent on every state "
              "change)", "Hz", (0.1, 1000.0)),
    ParamSpec("budget_clock", "ros", "time base of the budget integral: ros = node clock "
              "(sim time under use_sim_time, the actuators' time), steady = steady clock",
              choices=("ros", "steady")),
    ParamSpec("actuator_timeout_s", 0.05, "the actuators' own command timeout (sim_node's "
              "command_timeout_s, a motor driver's watchdog), steady clock: with "
              "watchdog_timeout_s and check_period_s, how long a forwarded command can stay "
              "applied before anything stops it", "s", (0.0, 10.0)),
    ParamSpec("hold_time_scale", 1.0, "most budget-clock seconds per steady second (the "
              "simulator's real_time_factor; 1 on the leg); 0 = lockstep, where the actuators "
              "wait for every command and a command stays applied one check period. No "
              "command is forwarded that, held for hold_time_scale x (watchdog_timeout_s + "
              "actuator_timeout_s + check_period_s), would spend more than the budget left: "
              "it is scaled down", "", (0.0, 1000.0)),
    ParamSpec("feedback_timeout_s", 0.5, "during a timed plan, longest steady-clock gap "
              f"between valid {JOINT_STATES.name} before the monitor stops (sends zeros, latches "
              "stale feedback)", "s", (1e-3, 60.0)),
    ParamSpec("heartbeat_period_s", 0.005, f"steady-clock period of {MONITOR_HEARTBEAT.name} "
              "while a timed plan is armed (keep it well below the actuators' timeout)", "s", (1e-4, 1.0)),
    ParamSpec("takeoff_impulse_threshold_ns", DEFAULT_IMPULSE_THRESHOLD_NS, "least y-momentum "
              "change over one joint-state interval that the take-off report counts as a "
              "contact (the simulator's states: the default; a leg seen through quantised "
              "encoders needs the total mass times their dG_y/dt resolution, which kick run "
              "--hardware and hardware.launch.py set)", "N s", (0.0, 1000.0)),
    ParamSpec("takeoff_force_may_lag", False, "a zero toe force after contact is a take-off only "
              "once the next joint-state interval shows no momentum change (for a force sensor "
              "not sampled with the motors, whose reading beside a joint state may be a period "
              "older; kick run --hardware and hardware.launch.py set it)"),
    ParamSpec("thread_priority", 50, "SCHED_FIFO priority (1-99) of the thread that takes "
              f"{TORQUE_REQUEST.name} and runs the 1 kHz check, as ros2_control's "
              "controller_manager gives its update loop (under the monitor executable, the "
              "executor's and the heartbeat's threads one below: they hold the GIL it needs; "
              "Fast DDS's reception threads two below); 0 = normal scheduling. Needs "
              "CAP_SYS_NICE or an rtprio limit (/etc/security/limits.conf); refused: one "
              "warning, normal scheduling", "", (0, 99)),
    ParamSpec("execute_lead_s", 0.0, "a timed plan approved by ~/execute starts this long "
              "after the call on the node clock, so that it reaches actuators on the wall "
              "clock before its start (they skip what has passed when it arrives); 0 = at the "
              "call (under sim time the simulator holds its clock until the plan comes)", "s",
              (0.0, 10.0)),
)
_LIMIT_FIELDS = tuple(f.name for f in fields(MonitorLimits))


class Recorder(Protocol):
    """What the monitor needs of a bag recorder (kick_ros.bag's BagWriter plugs in here)."""

    def close(self) -> None:
        """Flush and finish the recording."""


RecorderFactory = Callable[["MonitorNode"], Recorder]


class MonitorNode(ThreadPriority, ReleasingLifecycleNode):
    """The safety monitor (see the module docstring).

    Args:
        recorder_factory: called with the node on activate to start recording (the
            recorder creates its own ``raw=True`` subscriptions on the node); closed on
            deactivate and on destroy. None: no recording.
        **node_kwargs: passed to ``rclpy.node.Node`` (``context``, ``parameter_overrides``,
            ``namespace``...).
    """

    def __init__(self, *, recorder_factory: RecorderFactory | None = None,
                 **node_kwargs: Any) -> None:
        super().__init__(MONITOR_NODE, **node_kwargs)
        self._param_errors = declare_parameters(self, PARAMS)
        self._recorder_factory = recorder_factory
        self.recorder: Recorder | None = None
        self.logic: MonitorLogic | None = None
        self.takeoff = TakeoffObserver()
        self._plan_key: tuple | None = None
        self._throttle = ThrottledLog(self.get_logger())
        self._active = False
        self._entities: list[Any] = []
        self._timers: list[Any] = []
        self._cmd_pub: Any = None
        self._budget_pub: BudgetPublisher | None = None
        self._diag_pub: Any = None
        self._check_timer: Any = None
        self._budget_timer: Any = None
        self._timed_pub: Any = None
        self._beat_pub: Any = None
        self._beat_thread: threading.Thread | None = None
        self._beat_stop = threading.Event()
        # set exactly while a timed plan is armed: the heartbeat thread sleeps on it otherwise
        # (200 wake-ups a second for nothing each took the GIL from the request intake)
        self._beat_wanted = threading.Event()
        self.heartbeats_sent = 0
        # /kick/torque_request comes in on the intake's thread; this lock serialises it
        # with every executor callback that touches the logic.
        self._intake_lock = threading.RLock()
        self._state_intakes: list[Intake] = []
        self._intake: Intake | None = None
        self._intake_values: dict[str, Any] = {}
        self._gc = gc_policy.GcPauses()

    # ------------------------------------------------------------------ lifecycle
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Read and check the parameters; create publishers, subscriptions and services."""
        try:
            if self._param_errors:
                for err in self._param_errors[1:]:
                    self.get_logger().error(err)
                raise ParameterError(self._param_errors[0])
            values = read_parameters(self, PARAMS)
            limits = MonitorLimits(**{k: values[k] for k in _LIMIT_FIELDS})
        except ParameterError as exc:
            self.get_logger().error(f"configure failed: {exc}")
            return TransitionCallbackReturn.FAILURE
        budget_clock = time.monotonic if limits.budget_clock == "steady" else self._ros_seconds
        self.logic = MonitorLogic(limits, steady_clock=time.monotonic, budget_clock=budget_clock)
        self.takeoff = TakeoffObserver(detector_from_parameters(values))
        self._plan_key = None
        self._takeoff_logged = False
        self._diag_period = 1.0 / float(values["diagnostics_rate_hz"])
        self._cmd_pub = self.create_lifecycle_publisher(Float64MultiArray, EFFORT_COMMANDS.name,
                                                        qos_profile(EFFORT_COMMANDS))
        self._diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS.name,
                                               qos_profile(DIAGNOSTICS))
        self._budget_pub = BudgetPublisher(self)
        self._timed_pub = self.create_lifecycle_publisher(JointTrajectory, TIMED_TRAJECTORY.name,
                                                          qos_profile(TIMED_TRAJECTORY))
        self._beat_pub = self.create_lifecycle_publisher(Header, MONITOR_HEARTBEAT.name,
                                                         qos_profile(MONITOR_HEARTBEAT))
        self._heartbeat_period = float(values["heartbeat_period_s"])
        self._execute_lead_ns = int(round(float(values["execute_lead_s"]) * 1e9))
        self._entities = [
            self.create_subscription(JointTrajectory, TRAJECTORY_REQUEST.name,
                                     self._on_trajectory_request,
                                     qos_profile(TRAJECTORY_REQUEST)),
            self.create_service(Trigger, MONITOR_EXECUTE.private, self._srv_execute),
            self.create_subscription(JointTrajectory, PLAN.name, self._on_plan,
                                     qos_profile(PLAN)),
            self.create_service(Trigger, MONITOR_ARM.private, self._srv_arm),
            self.create_service(Trigger, MONITOR_DISARM.private, self._srv_disarm),
            self.create_service(Trigger, MONITOR_ESTOP.private, self._srv_estop),
        ]
        self._timers = [self.create_timer(self._diag_period, self.publish_diagnostics,
                                          clock=steady_clock())]
        sim_time = bool(self.get_parameter("use_sim_time").value)
        self._intake = Intake(self, Float64MultiArray, TORQUE_REQUEST.name,
                              with_depth(qos_profile(TORQUE_REQUEST)),
                              self._take_request, lock=self._intake_lock,
                              clock_topic=CLOCK.name if sim_time else None, raw=True,
                              priority=int(values["thread_priority"]))
        if self._intake.priority_error:
            self.get_logger().warning(f"{TORQUE_REQUEST.name} intake: "
                                      f"{self._intake.priority_error}")
        # The leg's state at 1 kHz each, also taken by threads of their own, at normal
        # priority: through the executor (SCHED_FIFO, one below the intake) each message
        # cost ~0.3 ms of executor overhead, 0.8 of a core at 2 kHz, which starved every
        # process at normal priority (the optimizer's stream); nothing in them is due
        # within a period (the feedback timeout is 0.5 s)
        self._state_intakes = [
            Intake(self, JointState, JOINT_STATES.name, qos_profile(JOINT_STATES),
                   lambda msg, info: self._on_joint_state(msg), lock=self._intake_lock,
                   name="joint_states_intake"),
            Intake(self, WrenchStamped, TOE_WRENCH.name, qos_profile(TOE_WRENCH),
                   lambda msg, info: self._on_wrench(msg), lock=self._intake_lock,
                   name="wrench_intake")]
        self.get_logger().info(
            f"configured: budget {limits.budget:.6g} N^2 m^2 s (alpha {limits.alpha_n2m2s:g}, "
            f"tolerance {limits.budget_tolerance:g}), limits {list(limits.torque_limit_nm)} N m, "
            f"watchdog {limits.watchdog_timeout_s * 1e3:g} ms, check every "
            f"{limits.tick_period_s * 1e3:.4g} ms while armed, commands held at most "
            f"{limits.hold_horizon_s * 1e3:.4g} ms of budget clock (scaled to fit the budget "
            f"left), budget clock {limits.budget_clock}")
        return super().on_configure(state)

    @serialized
    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Enable the command output (zeros first), start the check timer and the recorder."""
        ret = super().on_activate(state)
        if ret != TransitionCallbackReturn.SUCCESS:
            return ret
        assert self.logic is not None
        self._active = True
        self._publish_command((0.0, 0.0, 0.0))
        # The check runs only while armed, on the request intake's thread (its wait times out
        # at each check): no executor wake-up per period, none between requests.
        assert self._intake is not None
        self._check_timer = self._intake.timer(self.logic.limits.tick_period_s, self._on_check)
        # One-shot check at the instant the held command spends the budget, when that comes
        # before the next periodic check; on the budget's clock (sim time under sim).
        budget_clock = (steady_clock() if self.logic.limits.budget_clock == "steady"
                        else self.get_clock())
        self._budget_timer = self.create_timer(self.logic.limits.tick_period_s,
                                               self._on_budget_deadline, clock=budget_clock,
                                               autostart=False)
        self._timers.append(self._budget_timer)
        self._start_recorder()
        self._beat_stop.clear()
        self._beat_wanted.clear()
        self._beat_thread = threading.Thread(target=self._beat_loop, name="monitor_heartbeat",
                                             daemon=True)
        self._beat_thread.start()
        self.get_logger().info("active: DISARMED, call /monitor/arm to forward commands")
        self.publish_diagnostics()
        return ret

    @serialized
    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Send zeros, disarm (a fault stays latched), stop the check timer and the recorder."""
        self._stop_output("deactivate")
        self._stop_heartbeat()
        while len(self._timers) > 1:
            self.destroy_timer(self._timers.pop())
        if self._check_timer is not None:
            self._check_timer.cancel()
        self._check_timer = self._budget_timer = None
        self._stop_recorder()
        self.publish_diagnostics()
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Destroy what configure created."""
        self._destroy_entities()
        return super().on_cleanup(state)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Send zeros and release everything."""
        self._stop_output("shutdown")
        self._stop_heartbeat()
        self._stop_recorder()
        self._destroy_entities()
        return super().on_shutdown(state)

    def destroy_node(self) -> None:
        """Send zeros if still active (and wait up to 0.5 s for the subscribers to
        acknowledge them: DDS sends asynchronously), close the recorder, destroy the node."""
        was_active = self._active
        self._stop_output("destroy")
        self._stop_heartbeat()
        if was_active and self._cmd_pub is not None and self.context.ok():
            self._cmd_pub.wait_for_all_acked(Duration(seconds=0.5))
        self._close_intake()
        self._stop_recorder()
        self._gc.close()
        super().destroy_node()

    def _close_intake(self) -> None:
        if self._intake is not None:
            intake, self._intake = self._intake, None
            intake.close()
            self._intake_values = intake.values()
        states, self._state_intakes = self._state_intakes, []
        for state_intake in states:
            state_intake.close()

    def _destroy_entities(self) -> None:
        self._close_intake()
        for timer in self._timers:
            self.destroy_timer(timer)
        self._timers = []
        self._check_timer = self._budget_timer = None
        for entity in self._entities:
            if hasattr(entity, "srv_type"):
                self.destroy_service(entity)
            else:
                self.destroy_subscription(entity)
        self._entities = []
        if self._cmd_pub is not None:
            self.destroy_lifecycle_publisher(self._cmd_pub)
        if self._diag_pub is not None:
            self.destroy_publisher(self._diag_pub)
        for pub in (self._timed_pub, self._beat_pub):
            if pub is not None:
                self.destroy_lifecycle_publisher(pub)
        if self._budget_pub is not None:
            self.destroy_publisher(self._budget_pub.pub)
        self._cmd_pub = self._diag_pub = self._timed_pub = self._beat_pub = None
        self._budget_pub = None
        self.logic = None

    @serialized
    def _stop_output(self, why: str) -> None:
        if self._active and self.logic is not None:
            self._apply(self.logic.disarm(), why)
        self._active = False

    def _beat_loop(self) -> None:
        """While a timed plan is armed, a heartbeat every heartbeat_period_s of steady time,
        from this thread (not behind the executor's callbacks): the actuators' sign of life.
        A streamed kick has its commands for that (and the actuators' command timeout); a
        200 Hz publisher beside it only takes the GIL from the stream (lockstep kick run:
        2.2 s against 2.7 s)."""
        self.take_thread_priority(offset=-1)
        while not self._beat_stop.is_set():
            if not self._beat_wanted.wait(0.5):
                continue
            if self._beat_stop.wait(self._heartbeat_period):
                break
            logic, pub = self.logic, self._beat_pub
            if logic is None or pub is None or not self.context.ok():
                continue
            if self._active and logic.state is MonitorState.ARMED and \
                    logic.execution is not None:
                try:
                    pub.publish(Header(stamp=self.get_clock().now().to_msg()))
                    self.heartbeats_sent += 1
                except Exception:  # noqa: BLE001  (torn down under us: the loop ends)
                    if not self.context.ok():
                        return

    def _stop_heartbeat(self) -> None:
        self._beat_stop.set()
        self._beat_wanted.set()
        if self._beat_thread is not None and self._beat_thread is not threading.current_thread():
            self._beat_thread.join(timeout=1.0)
        self._beat_thread = None

    # ------------------------------------------------------------------ recorder hook
    def _start_recorder(self) -> None:
        """Start the bag recorder (kick_ros.bag) if a factory was given."""
        if self._recorder_factory is not None and self.recorder is None:
            self.recorder = self._recorder_factory(self)

    def _stop_recorder(self) -> None:
        if self.recorder is not None:
            recorder, self.recorder = self.recorder, None
            recorder.close()

    # ------------------------------------------------------------------ inputs
    @serialized
    def _on_plan(self, msg: JointTrajectory) -> None:
        assert self.logic is not None
        times = []
        for k, p in enumerate(msg.points):
            if p.time_from_start.nanosec >= 1_000_000_000:
                self._report(self.logic.on_plan_malformed(
                    f"points[{k}].time_from_start.nanosec = {p.time_from_start.nanosec} "
                    f"(must be < 1e9)"), PLAN.name)
                return
            times.append(p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec)
        action = self.logic.on_plan(
            list(msg.joint_names), times, [list(p.positions) for p in msg.points],
            [list(p.velocities) for p in msg.points], [list(p.effort) for p in msg.points],
            accelerations=[list(p.accelerations) for p in msg.points])
        if action.ok:
            # A new plan is a new kick; the same plan delivered again (latched, to a late
            # joiner's path, or replayed from a bag mid-kick) must not wipe the take-off.
            key = (tuple(times), tuple(tuple(p.effort) for p in msg.points),
                   tuple(tuple(p.positions) for p in msg.points))
            if key != self._plan_key:
                self._plan_key = key
                self.takeoff.reset()
                self._takeoff_logged = False
            self.get_logger().info(f"{PLAN.name}: plan accepted ({action.detail})")
        else:
            self._report(action, PLAN.name, "arm will be refused")
        self.publish_diagnostics()

    def _on_request(self, data: Sequence[float], dims: Sequence[tuple[str, int, int]],
                    data_offset: int, malformed: str | None = None) -> None:
        assert self.logic is not None
        if not self._active:
            self._report(self.logic.reject(Reason.INACTIVE, "activate the node first",
                                           command=True), TORQUE_REQUEST.name)
            return
        action = self.logic.on_command(data, dims, data_offset, malformed=malformed)
        if action.ok and self._check_timer is not None:
            # Restart the check from this command, half a period late: a stream at the check
            # period would otherwise bring its next command at the very instant of a check,
            # and wait behind it (forward delay p99 1.85 ms against 1.05-1.19 ms with the
            # checks off the stream's beat, bench/monitor_keepup.py --awake); the watchdog
            # then trips half a period after its deadline, at the latest
            self._check_timer.reset(extra_ns=self._check_timer.timer_period_ns // 2)
        self._apply(action, TORQUE_REQUEST.name)
        if action.ok:
            self._schedule_budget_check()

    @serialized
    def _on_trajectory_request(self, msg: JointTrajectory) -> None:
        assert self.logic is not None
        action = self.logic.on_trajectory_request(
            [duration_s(p.time_from_start) for p in msg.points],
            [list(p.effort) for p in msg.points], joint_names=list(msg.joint_names))
        if action.ok:
            self.get_logger().info(f"{TRAJECTORY_REQUEST.name}: accepted ({action.detail})")
        else:
            self._report(action, TRAJECTORY_REQUEST.name, "execute will be refused")
        self.publish_diagnostics()

    def _take_request(self, data: bytes, info: dict) -> None:
        """A request's CDR bytes, on the intake's thread (under the lock). The executor sees
        a timer moved earlier from here (the budget check) only when it next waits: wake it."""
        try:
            dims, data_offset, values = f64_cdr.decode(data)
        except f64_cdr.CdrError as exc:
            self._on_request((), (), 0, malformed=str(exc))
        else:
            self._on_request(values, dims, data_offset)
        if self._budget_timer is not None and not _parked(self._budget_timer):
            self._wake_executor()

    @serialized
    def _on_joint_state(self, msg: JointState) -> None:
        assert self.logic is not None
        action = self.logic.on_joint_state(msg.name, msg.position, msg.velocity, msg.effort,
                                           _stamp_seconds(msg))
        if action.state_changed:
            self._apply(action, JOINT_STATES.name)
            return
        if not action.ok:
            self._report(action, JOINT_STATES.name)
            return
        names = list(msg.name)
        index = [names.index(j) for j in STATE_JOINTS]
        velocity = [msg.velocity[i] for i in index] if len(msg.velocity) else []
        self.takeoff.on_joint_state(_stamp_seconds(msg), [msg.position[i] for i in index],
                                    velocity)
        self._log_takeoff()

    @serialized
    def _on_wrench(self, msg: WrenchStamped) -> None:
        assert self.logic is not None
        f, t = msg.wrench.force, msg.wrench.torque
        action = self.logic.on_wrench((f.x, f.y, f.z), (t.x, t.y, t.z))
        if not action.ok:
            self._report(action, TOE_WRENCH.name)
            return
        self.takeoff.on_wrench(_stamp_seconds(msg), f.x, f.y)
        self._log_takeoff()

    def _log_takeoff(self) -> None:
        """One line when the take-off is first seen (a lab reads it beside the kick)."""
        if self._takeoff_logged or self.takeoff.detector.result is None:
            return
        self._takeoff_logged = True
        r = self.takeoff.detector.result
        predicted = self.takeoff.report().predicted_velocity_mps
        self.get_logger().info(
            f"take-off at {r.takeoff_time:.4f} s (contact from {r.contact_start:.4f} s, peak "
            f"f_N {r.peak_normal_force:.1f} N): realised {r.velocity:.4f} m/s"
            + ("" if predicted is None else f", predicted {predicted:.4f} m/s"))

    @serialized
    def _on_check(self) -> None:
        if self.logic is not None and self._active:
            self._apply(self.logic.tick(), "watchdog")
            self._schedule_budget_check()

    @serialized
    def _on_budget_deadline(self) -> None:
        if self._budget_timer is not None:
            _park(self._budget_timer)                    # one-shot
        self._on_check()

    def _schedule_budget_check(self) -> None:
        """Check again when the held command will have spent the budget, if that comes
        before the next periodic check (so the overshoot is the timer's lateness times the
        held power, not up to a whole check period at the limit)."""
        timer = self._budget_timer
        if timer is None or self.logic is None:
            return
        delay = self.logic.budget_check_in()
        # the next periodic check is at most 1.5 periods away (after a command, above)
        if delay is None or delay >= 1.5 * self.logic.limits.tick_period_s:
            _park(timer)
            return
        # 1 us after the instant: the integral is then past the budget, not a rounding short.
        timer.timer_period_ns = max(1, math.ceil(delay * 1e9) + 1000)
        timer.reset()

    # ------------------------------------------------------------------ services
    @serialized
    def _srv_arm(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        if self.logic is None or not self._active:
            if self.logic is not None:
                self.logic.reject(Reason.INACTIVE, arm=True)
            response.success, response.message = False, "node inactive: activate it first"
            return response
        action = self.logic.arm()
        self._sync_check_timer()
        response.success, response.message = action.ok, action.describe()
        if action.ok:
            self.get_logger().info(f"arm: {action.detail}")
        else:
            self.get_logger().warning(f"arm refused: {action.describe()}")
        self.publish_diagnostics()
        return response

    @serialized
    def _srv_execute(self, request: Trigger.Request,
                     response: Trigger.Response) -> Trigger.Response:
        if self.logic is None or not self._active:
            if self.logic is not None:
                self.logic.reject(Reason.INACTIVE, arm=True)
            response.success, response.message = False, "node inactive: activate it first"
            return response
        start_ns = self.get_clock().now().nanoseconds + self._execute_lead_ns
        action = self.logic.execute(start_ns * 1e-9)
        self._sync_check_timer()
        response.success, response.message = action.ok, action.describe()
        if action.ok and action.trajectory is not None:
            prof = action.trajectory
            self._timed_pub.publish(held_trajectory_msg(prof.times_s, prof.efforts_nm,
                                                        start_ns=start_ns))
            self.get_logger().info(f"execute: {action.detail}")
        else:
            self.get_logger().warning(f"execute refused: {action.describe()}")
        self.publish_diagnostics()
        return response

    @serialized
    def _srv_disarm(self, request: Trigger.Request,
                    response: Trigger.Response) -> Trigger.Response:
        if self.logic is None:
            response.success, response.message = False, "node not configured"
            return response
        action = self.logic.disarm()
        self._apply(action, "disarm")
        response.success, response.message = True, action.detail
        self.get_logger().info(f"disarm: {action.detail}")
        self.publish_diagnostics()
        return response

    @serialized
    def _srv_estop(self, request: Trigger.Request,
                   response: Trigger.Response) -> Trigger.Response:
        if self.logic is None:
            response.success, response.message = False, "node not configured"
            return response
        action = self.logic.estop("e-stop service called")
        self._apply(action, "estop")
        response.success, response.message = True, f"zeros sent, fault latched ({action.detail})"
        self.publish_diagnostics()
        return response

    # ------------------------------------------------------------------ outputs
    def _apply(self, action: Action, source: str) -> None:
        """Publish what the logic asks for and log why, for one event."""
        if action.publish is not None:
            self._publish_command(action.publish)
        if action.state_changed and self.logic is not None:
            self._sync_check_timer()
            if action.reason is not None:
                self.get_logger().error(f"FAULT latched ({source}): {action.describe()}; "
                                        "zeros sent")
            self.publish_diagnostics()
        elif action.reason is not None:
            self._report(action, source)

    def _sync_check_timer(self) -> None:
        """Run the check timer exactly while armed (and the heartbeat while a timed plan is)."""
        if self.logic is None:
            return
        armed = self.logic.state is MonitorState.ARMED
        if armed and self.logic.execution is not None:
            self._beat_wanted.set()
        else:
            self._beat_wanted.clear()
        if self._check_timer is None:
            return
        # a timed plan is watched through its feedback: a check every TIMED_CHECK_PERIOD_S
        # is enough there, and leaves the cores to the nodes that run the kick
        period_ns = int(round(1e9 * (TIMED_CHECK_PERIOD_S if self.logic.execution is not None
                                     else self.logic.limits.tick_period_s)))
        if armed:
            if _parked(self._check_timer) or self._check_timer.timer_period_ns != period_ns:
                self._check_timer.timer_period_ns = period_ns
                self._check_timer.reset()
        else:
            _park(self._check_timer)
            if self._budget_timer is not None:
                _park(self._budget_timer)

    def _report(self, action: Action, source: str, consequence: str = "") -> None:
        assert action.reason is not None
        self._throttle.warning(f"{source}:{action.reason.value}",
                               f"{source}: rejected: {action.describe()}"
                               + (f" ({consequence})" if consequence else ""))

    def _publish_command(self, tau: Sequence[float]) -> None:
        if self._cmd_pub is not None and self._active and self.context.ok():
            self._cmd_pub.publish(f64_cdr.encode([float(v) for v in tau]))
            if self._budget_pub is not None:
                self._budget_pub.publish(self.logic)

    @serialized
    def publish_diagnostics(self) -> None:
        """Publish the monitor's status on /diagnostics now."""
        if self.logic is None or self._diag_pub is None or not self.context.ok():
            return
        values: dict[str, Any] = {"lifecycle": "active" if self._active else "inactive"}
        values.update(self.logic.status_values())
        report = self.takeoff.report()
        values.update({"takeoff_predicted_mps": report.predicted_velocity_mps,
                       "takeoff_realised_mps": report.realised_velocity_mps,
                       "takeoff_time_s": report.takeoff_time_s,
                       "toe_in_contact": report.in_contact,
                       "recording": self.recorder is not None,
                       "heartbeats_sent": self.heartbeats_sent})
        values.update(self._transport_values())
        level = self.logic.level() if self._active or self.logic.level() == "ERROR" else "WARN"
        message = self.logic.message() if self._active else f"inactive; {self.logic.message()}"
        status = diagnostic_status(MONITOR_STATUS, level, message, values)
        self._diag_pub.publish(diagnostic_array(self, [status]))
        gc_policy.collect_if_due()       # also while no request comes (idle, disarmed)

    def summary(self) -> dict[str, Any]:
        """The monitor's part of a run summary (JSON-ready): J applied, faults, take-off."""
        out: dict[str, Any] = {} if self.logic is None else self.logic.summary()
        report = self.takeoff.report()
        out.update(predicted_velocity=report.predicted_velocity_mps,
                   realised_velocity=report.realised_velocity_mps,
                   takeoff_time=report.takeoff_time_s)
        out.update(self._transport_values())
        return out

    def _transport_values(self) -> dict[str, Any]:
        """The request intake's counts (requests_lost: dropped by the transport) and the
        garbage collector's pauses."""
        out = dict(self._intake_values if self._intake is None else self._intake.values())
        out.update(self._gc.values())
        return out

    def _ros_seconds(self) -> float:
        """The node clock, s; under sim time the latest /clock the request intake took (the
        executor may not have applied it to the node clock yet)."""
        intake = self._intake
        if intake is not None and intake.clock_ns is not None:
            return intake.clock_ns * 1e-9
        return self.get_clock().now().nanoseconds * 1e-9


#: Period of a parked timer, ns: an hour, never reached while the node runs.
_PARKED_NS = 3_600 * 10**9


def _park(timer: Any) -> None:
    """Stop a timer without cancelling it. rclpy 7.1.6 raises out of the executor's spin when
    a timer found ready is cancelled before the executor calls it (ros2/rclpy#1485, fixed
    after 7.1.6), and these timers are stopped from the request intake's thread and from
    other callbacks. A parked timer still ready runs once more; its callbacks allow that."""
    if timer.timer_period_ns != _PARKED_NS:
        timer.timer_period_ns = _PARKED_NS
        timer.reset()


def _parked(timer: Any) -> bool:
    """Whether a timer is stopped: parked, or created with ``autostart=False``."""
    return timer.is_canceled() or timer.timer_period_ns == _PARKED_NS


def _stamp_seconds(msg: Any) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def main(args: Sequence[str] | None = None) -> int:
    """``ros2 run kick_ros monitor [--ros-args ...]``: see :func:`common.run_node`; garbage
    collection runs only between requests (:mod:`kick_ros.nodes.gc_policy`), the intake
    waits at most 0.5 ms for the GIL (:func:`thread_priority.run_with_priority`)."""
    return run_with_priority(MonitorNode, args, gil_switch_interval_s=GIL_SWITCH_INTERVAL_S)


if __name__ == "__main__":
    raise SystemExit(main())
