"""The safety monitor as a plain state machine (no rclpy): the only path to the actuators.

Events in: a plan, joint states, toe wrenches, torque requests, arm / disarm / e-stop, and
a periodic :meth:`MonitorLogic.tick`. Each returns an :class:`Action`: what to publish on
``/effort_controller/commands`` now (or nothing) and, for a rejection or a fault, why.

States (:class:`~kick_ros.safety.faults.MonitorState`): DISARMED -> ARMED by a successful
arm; ARMED -> DISARMED by disarm; any -> FAULT (latched, zeros sent) by an e-stop, or while
armed by a malformed or non-finite request, the budget running out, or stale commands.
FAULT -> ARMED only by an arm whose checks all pass; disarm leaves a fault latched.

Clocks: the watchdog runs on ``steady_clock`` (``time.monotonic``); the budget integral on
``budget_clock`` (the time in which the actuators apply torque: the node passes its ROS
clock, i.e. sim time in simulation; by default the steady clock). Integration rule and
bound: see :mod:`kick_ros.safety.budget_integrator`.
"""
from __future__ import annotations

import math
import time
from collections import Counter, deque
from dataclasses import dataclass
from typing import Callable, Sequence

from ..actuator import HeldProfile, ProfileError
from ..contract import STATE_JOINTS
from .budget_integrator import BudgetIntegrator, squared_norm
from .command import CommandCheck, check_torque_request, clamp_command
from .faults import LATCHING, FaultRecord, MonitorState, Reason
from .limits import JOINTS, MonitorLimits
from .plan_check import PlanCheck, check_plan, posture_error
from .watchdog import Watchdog

__all__ = ["Action", "MonitorLogic", "ZERO"]

#: The zero command.
ZERO: tuple[float, float, float] = (0.0, 0.0, 0.0)

Clock = Callable[[], float]


@dataclass(frozen=True)
class Action:
    """What the node does after one event.

    Attributes:
        publish: torques (N m, ankle, knee, hip) to publish on the actuators' topic now,
            or None for nothing.
        reason: why the input was rejected, the fault latched or the arm refused; None
            when accepted.
        detail: one line with the particulars.
        state_changed: True when the event moved the state machine.
        clamped: how many of the torques were cut to their limit.
        trajectory: an approved plan to hand to the actuators now (timed execution).
        scaled: True when the command was scaled down to fit the budget left.
    """

    publish: tuple[float, float, float] | None = None
    reason: Reason | None = None
    detail: str = ""
    state_changed: bool = False
    clamped: int = 0
    trajectory: HeldProfile | None = None
    scaled: bool = False

    @property
    def ok(self) -> bool:
        """True when the event was accepted."""
        return self.reason is None

    def describe(self) -> str:
        """``"<reason>: <detail>"`` or ``"ok"`` (plus the detail of a success)."""
        if self.reason is None:
            return f"ok: {self.detail}" if self.detail else "ok"
        return f"{self.reason.value}: {self.detail}" if self.detail else self.reason.value


class MonitorLogic:
    """The monitor's state machine.

    Args:
        limits: what to enforce.
        steady_clock: monotonic time source in s for the watchdog and ages.
        budget_clock: time source in s for the budget integral (default: ``steady_clock``).
        history: how many latched faults to remember.
    """

    def __init__(self, limits: MonitorLimits, *, steady_clock: Clock = time.monotonic,
                 budget_clock: Clock | None = None, history: int = 32) -> None:
        self.limits = limits
        self._steady = steady_clock
        self._budget_clock = budget_clock if budget_clock is not None else steady_clock
        self.state = MonitorState.DISARMED
        self.fault: FaultRecord | None = None
        self.fault_history: deque[FaultRecord] = deque(maxlen=history)
        self.budget = BudgetIntegrator(limits.budget)
        self.watchdog = Watchdog(limits.watchdog_timeout_s, limits.arm_timeout_s)
        # Timed execution: the approved plan, and the actuators' feedback while it runs.
        self.feedback = Watchdog(limits.feedback_timeout_s, limits.feedback_timeout_s)
        self.trajectory: HeldProfile | None = None
        self.execution: HeldProfile | None = None
        self.execution_done = False
        self._feedback_suspect = False
        self.executions = 0
        self.applied_J = 0.0           # int |effort|^2 dt of /joint_states while armed
        self._applied_stamp: float | None = None
        self._feedback_period = math.inf
        self.plan: PlanCheck | None = None
        self._posture: tuple[float, float, float] | None = None
        self._posture_time: float | None = None
        self.output: tuple[float, float, float] = ZERO
        self.stale_after_s: float | None = None
        # Counters.
        self.commands_received = 0
        self.commands_forwarded = 0
        self.commands_clamped = 0
        self.commands_scaled = 0
        self.values_clamped = 0
        self.rejected: Counter[Reason] = Counter()
        self.faults: Counter[Reason] = Counter()
        self.arm_refused: Counter[Reason] = Counter()
        self.arms = 0
        self.last_arm: Action | None = None

    # ------------------------------------------------------------------ inputs
    def on_plan(self, joint_names: Sequence[str], times_s: Sequence[float],
                positions: Sequence[Sequence[float]], velocities: Sequence[Sequence[float]],
                efforts: Sequence[Sequence[float]], *,
                accelerations: Sequence[Sequence[float]] | None = None) -> Action:
        """A plan arrived; it replaces the previous one for the next arm (not a running kick)."""
        check = check_plan(joint_names, times_s, positions, velocities, efforts, self.limits,
                           accelerations=accelerations)
        self.plan = check
        if not check.ok:
            assert check.reason is not None
            self.rejected[check.reason] += 1
            return Action(None, check.reason, check.detail)
        return Action(None, None, f"{check.n_points} points, {check.duration_s:.6g} s, "
                                  f"J = {check.J:.6g} N^2 m^2 s")

    def on_plan_malformed(self, detail: str) -> Action:
        """A plan message the node could not even convert (e.g. nanosec >= 1e9)."""
        self.plan = PlanCheck(Reason.PLAN_MALFORMED, detail)
        self.rejected[Reason.PLAN_MALFORMED] += 1
        return Action(None, Reason.PLAN_MALFORMED, detail)

    def on_joint_state(self, names: Sequence[str], positions: Sequence[float],
                       velocities: Sequence[float] = (), efforts: Sequence[float] = (),
                       stamp_s: float | None = None) -> Action:
        """Measured joint positions (rad; rail m): names must hold ankle, knee, hip, rail once
        each, one position per name, velocities and efforts empty or one per name. While
        armed, the efforts (the torque applied over the period that ends at ``stamp_s``, on
        the actuators' clock) are integrated into :attr:`applied_J` (reported; not a stop:
        live runs under heavy load counted more than the bag shows, see docs/nodes.md);
        during a timed execution the state's arrival feeds the feedback watchdog."""
        names = list(names)
        detail = ""
        if len(positions) != len(names):
            detail = f"{len(positions)} positions for {len(names)} names"
        elif len(velocities) not in (0, len(names)):
            detail = f"{len(velocities)} velocities for {len(names)} names"
        elif len(efforts) not in (0, len(names)):
            detail = f"{len(efforts)} efforts for {len(names)} names"
        else:
            for joint in STATE_JOINTS:
                if names.count(joint) != 1:
                    detail = (f"name {joint!r} appears {names.count(joint)} times in {names}, "
                              f"expected once")
                    break
        if not detail:
            values = {joint: float(positions[names.index(joint)]) for joint in STATE_JOINTS}
            bad = [j for j, v in values.items() if not math.isfinite(v)]
            if bad:
                detail = f"position[{bad[0]}] = {values[bad[0]]} is not finite"
        if detail:
            self.rejected[Reason.JOINT_STATE_MALFORMED] += 1
            return Action(None, Reason.JOINT_STATE_MALFORMED, detail)
        self._posture = (values["ankle"], values["knee"], values["hip"])
        self._posture_time = self._steady()
        if self.state is not MonitorState.ARMED:
            return Action()
        if len(efforts) and stamp_s is not None:
            tau = [float(efforts[names.index(j)]) for j in JOINTS]
            if all(math.isfinite(v) for v in tau):
                if self._applied_stamp is not None and stamp_s > self._applied_stamp:
                    # the effort is the torque of the one period that ends at the stamp: a
                    # gap of lost states is not charged with it (the actuators' period is
                    # the shortest gap seen)
                    gap = stamp_s - self._applied_stamp
                    self._feedback_period = min(self._feedback_period, gap)
                    self.applied_J += squared_norm(tau) * self._feedback_period
                if self._applied_stamp is None or stamp_s > self._applied_stamp:
                    self._applied_stamp = float(stamp_s)
        if self.execution is not None:
            self.feedback.feed(self._posture_time)
            self._feedback_suspect = False
            if stamp_s is not None and stamp_s >= self.execution.end_s:
                self.execution_done = True
        return Action()

    def on_wrench(self, force: Sequence[float], torque: Sequence[float]) -> Action:
        """A toe wrench (N, N m): only checked to be finite here."""
        for kind, vec in (("force", force), ("torque", torque)):
            for axis, v in zip("xyz", vec):
                if not math.isfinite(float(v)):
                    self.rejected[Reason.WRENCH_MALFORMED] += 1
                    return Action(None, Reason.WRENCH_MALFORMED, f"{kind}.{axis} = {float(v)}")
        return Action()

    def on_command(self, data: Sequence[float], dims: Sequence[tuple[str, int, int]] = (),
                   data_offset: int = 0, *, malformed: str | None = None) -> Action:
        """One torque request ``[tau_ankle, tau_knee, tau_hip]`` (N m); ``malformed``: the
        request's bytes did not decode, and why (treated as a bad layout)."""
        self.commands_received += 1
        check = (check_torque_request(data, dims, data_offset) if malformed is None
                 else CommandCheck(Reason.BAD_LAYOUT, f"malformed: {malformed}"))
        if self.state is not MonitorState.ARMED:
            reason = check.reason if check.reason is not None else (
                Reason.FAULT_LATCHED if self.state is MonitorState.FAULT else Reason.NOT_ARMED)
            detail = check.detail if check.reason is not None else f"state {self.state.value}"
            self.rejected[reason] += 1
            return Action(None, reason, detail)
        if self.execution is not None:
            self.rejected[Reason.TIMED_RUNNING] += 1
            return Action(None, Reason.TIMED_RUNNING, "the approved plan runs until disarm")
        now_s = self._steady()
        if self.watchdog.expired(now_s):
            action = self._stale(now_s)          # stale, or no command at all after arming
            assert action.reason is not None
            self.rejected[action.reason] += 1
            return action
        self.budget.advance(self._budget_clock())
        if self.budget.exceeded:
            self.rejected[Reason.BUDGET_EXHAUSTED] += 1
            return self._exhausted()
        if not check.ok:
            assert check.reason in LATCHING
            self.rejected[check.reason] += 1
            return self._latch(check.reason, check.detail)
        assert check.values is not None
        values, cut = clamp_command(check.values, self.limits.torque_limit_nm)
        power = squared_norm(values)
        if self.budget.spent and power > 0.0:
            self.rejected[Reason.BUDGET_EXHAUSTED] += 1
            return self._exhausted()
        scaled = False
        horizon = self.limits.hold_horizon_s
        if power * horizon > self.budget.left:
            # held for the whole horizon it would overspend: scale it to spend the rest
            # exactly then (a hair less, for round-off)
            f = math.sqrt(self.budget.left / (power * horizon)) * (1.0 - 1e-12)
            values = (values[0] * f, values[1] * f, values[2] * f)
            scaled = True
            self.commands_scaled += 1
        self.budget.hold(values, self._budget_clock())
        self.watchdog.feed(now_s)
        self.output = values
        self.commands_forwarded += 1
        if cut:
            self.commands_clamped += 1
            self.values_clamped += cut
        return Action(values, None, "", False, cut, scaled=scaled)

    def on_trajectory_request(self, times_s: Sequence[float],
                              efforts_nm: Sequence[Sequence[float]], *,
                              joint_names: Sequence[str] = JOINTS) -> Action:
        """A timed plan to approve (``/kick/trajectory_request``): efforts held from each
        point's time to the next (:class:`kick_ros.actuator.HeldProfile`), offsets from its
        start; it replaces the previous one for the next :meth:`execute`."""
        try:
            if list(joint_names) != list(JOINTS):
                raise ProfileError(f"joint_names {list(joint_names)}, expected {list(JOINTS)}")
            profile = HeldProfile(0.0, times_s, efforts_nm)
        except (ProfileError, TypeError, ValueError) as exc:
            self.trajectory = None
            self.rejected[Reason.TRAJECTORY_MALFORMED] += 1
            return Action(None, Reason.TRAJECTORY_MALFORMED, str(exc))
        for name, peak, lim in zip(JOINTS, profile.peak_nm, self.limits.torque_limit_nm):
            if peak > lim:
                self.trajectory = None
                self.rejected[Reason.TRAJECTORY_OVER_LIMIT] += 1
                return Action(None, Reason.TRAJECTORY_OVER_LIMIT,
                              f"{name} effort {peak:.6g} N m exceeds the limit {lim:g} N m")
        self.trajectory = profile
        return Action(None, None, f"{profile.times_s.size} points over "
                                  f"{profile.times_s[-1]:.6g} s, held J = {profile.J:.6g} "
                                  "N^2 m^2 s")

    def execute(self, start_s: float) -> Action:
        """Arm and approve the timed plan to start at ``start_s`` on the actuators' clock:
        every check of :meth:`arm`, and its exact held consumption within the budget left
        (all of it, after arming); the plan is counted as spent at once. The returned
        action carries the profile to hand to the actuators."""
        refusal: tuple[Reason, str] | None = None
        profile = self.trajectory
        if profile is None:
            refusal = (Reason.NO_TRAJECTORY, "nothing valid received on /kick/trajectory_request")
        elif profile.J > self.limits.budget:
            refusal = (Reason.TRAJECTORY_OVER_BUDGET,
                       f"held J = {profile.J:.6g} N^2 m^2 s exceeds the budget "
                       f"{self.limits.budget:.6g}")
        if refusal is not None:
            self.arm_refused[refusal[0]] += 1
            self.last_arm = Action(None, refusal[0], refusal[1])
            return self.last_arm
        armed = self.arm()
        if not armed.ok:
            return armed
        assert profile is not None
        self.execution = HeldProfile(float(start_s), profile.times_s, profile.efforts_nm)
        self.execution_done = False
        self._feedback_suspect = False
        self.executions += 1
        self.budget.reserve(self.execution.J)
        self.watchdog.stop()                 # no requests expected: the feedback is watched
        self.feedback.start(self._steady())
        detail = (f"{armed.detail}; timed plan approved: sim time {self.execution.start_s:.6g}"
                  f" to {self.execution.end_s:.6g} s, held J = {self.execution.J:.6g} N^2 m^2 s")
        self.last_arm = Action(None, None, detail, True, trajectory=self.execution)
        return self.last_arm

    def reject(self, reason: Reason, detail: str = "", *, command: bool = False,
               arm: bool = False) -> Action:
        """Count a rejection decided outside the logic (e.g. the node is inactive): a torque
        request (``command``), an arm request (``arm``) or another input."""
        if command:
            self.commands_received += 1
        (self.arm_refused if arm else self.rejected)[reason] += 1
        return Action(None, reason, detail)

    def tick(self) -> Action:
        """Periodic check (every ``check_period_s`` on the steady clock): budget, watchdog."""
        if self.state is not MonitorState.ARMED:
            return Action()
        self.budget.advance(self._budget_clock())
        held = self.budget.held_power
        if self.budget.exceeded or (held > 0.0 and (
                self.budget.spent or held * self.limits.tick_period_s > self.budget.left)):
            # spent, or the held command (kept past its horizon: no new command, no stop)
            # would overspend before the next check: cut now
            return self._exhausted()
        now_s = self._steady()
        if self.execution is not None and not self.execution_done:
            # stale on two consecutive checks: after a stall of the monitor itself its check
            # runs before the joint states that waited meanwhile, which then clear it; only
            # the actuators' silence counts (the cost: one check period)
            if not self.feedback.expired(now_s):
                self._feedback_suspect = False
                return Action()
            if not self._feedback_suspect:
                self._feedback_suspect = True
                return Action()
            age = self.feedback.age(now_s) or 0.0
            return self._latch(Reason.FEEDBACK_STALE,
                               f"no valid joint state for {age * 1e3:.3g} ms during the "
                               f"timed plan (feedback_timeout_s "
                               f"{self.limits.feedback_timeout_s:g})")
        if self.execution is not None:
            return Action()                      # the plan is over: the actuators hold zero
        if self.watchdog.expired(now_s):
            return self._stale(now_s)
        return Action()

    def budget_check_in(self) -> float | None:
        """Seconds on the budget clock from now until the held command spends the rest of
        the budget, while armed with torque held (else None): when this is shorter than
        the check period, the node checks again then (see :mod:`kick_ros.safety.budget_integrator`)."""
        if self.state is not MonitorState.ARMED:
            return None
        t = self.budget.exhaustion_time()
        return None if t is None else max(0.0, t - self._budget_clock())

    # ------------------------------------------------------------------ services
    def arm_check(self) -> tuple[Reason, str] | None:
        """Why :meth:`arm` would be refused now, or None if it would succeed."""
        if self.state is MonitorState.ARMED:
            return Reason.ALREADY_ARMED, "disarm first (arming again would reset the budget)"
        if self.plan is None:
            return Reason.NO_PLAN, "nothing received on /kick/plan"
        if not self.plan.ok:
            assert self.plan.reason is not None
            return self.plan.reason, self.plan.detail
        if self._posture is None or self._posture_time is None:
            return Reason.NO_JOINT_STATE, "nothing valid received on /joint_states"
        age = self._steady() - self._posture_time
        if age > self.limits.joint_state_max_age_s:
            return Reason.JOINT_STATE_OLD, (f"latest joint state is {age:.3g} s old "
                                            f"(limit {self.limits.joint_state_max_age_s:g} s)")
        assert self.plan.initial_posture_rad is not None
        err, i = posture_error(self.plan.initial_posture_rad, self._posture)
        if err > self.limits.posture_tolerance_rad:
            return Reason.POSTURE_MISMATCH, (
                f"{JOINTS[i]} is {self._posture[i]:.6g} rad, plan point 0 has "
                f"{self.plan.initial_posture_rad[i]:.6g} rad (|error| {err:.3g} > tolerance "
                f"{self.limits.posture_tolerance_rad:g} rad)")
        return None

    def arm(self) -> Action:
        """Arm if every check passes (clears a latched fault); else refuse with the reason."""
        refusal = self.arm_check()
        if refusal is not None:
            reason, detail = refusal
            self.arm_refused[reason] += 1
            self.last_arm = Action(None, reason, detail)
            return self.last_arm
        cleared = self.fault
        self.state = MonitorState.ARMED
        self.fault = None
        self.stale_after_s = None
        self.budget.reset(self._budget_clock())
        self.watchdog.start(self._steady())
        self.execution = None
        self.applied_J = 0.0
        self._applied_stamp = None
        self._feedback_period = math.inf
        self.output = ZERO
        self.arms += 1
        detail = f"armed, budget {self.limits.budget:.6g} N^2 m^2 s"
        if cleared is not None:
            detail += f" (cleared fault: {cleared.describe()})"
        self.last_arm = Action(None, None, detail, True)
        return self.last_arm

    def disarm(self) -> Action:
        """Stop forwarding and send zeros; a latched fault stays latched."""
        changed = self.state is MonitorState.ARMED
        if changed:
            self.budget.hold(ZERO, self._budget_clock())
            self.watchdog.stop()
            self.state = MonitorState.DISARMED
        self.execution = None
        self.feedback.stop()
        self.output = ZERO
        detail = "zeros sent"
        if self.state is MonitorState.FAULT and self.fault is not None:
            detail += f"; fault still latched ({self.fault.describe()}): arm to clear"
        return Action(ZERO, None, detail, changed)

    def estop(self, detail: str = "e-stop requested") -> Action:
        """Latch an e-stop fault (kept until the next successful arm) and send zeros."""
        if self.state is MonitorState.FAULT:
            self.faults[Reason.ESTOP] += 1
            self.output = ZERO
            return Action(ZERO, Reason.ESTOP, f"{detail}; fault already latched "
                          f"({self.fault.describe() if self.fault else ''})")
        return self._latch(Reason.ESTOP, detail)

    # ------------------------------------------------------------------ faults
    def _latch(self, reason: Reason, detail: str) -> Action:
        if self.state is MonitorState.ARMED:
            self.budget.hold(ZERO, self._budget_clock())
        self.watchdog.stop()
        self.feedback.stop()
        self.execution = None
        self.state = MonitorState.FAULT
        self.fault = FaultRecord(reason, detail, self._steady())
        self.fault_history.append(self.fault)
        self.faults[reason] += 1
        self.output = ZERO
        return Action(ZERO, reason, detail, True)

    def _exhausted(self) -> Action:
        return self._latch(Reason.BUDGET_EXHAUSTED,
                           f"used {self.budget.used:.6g} of {self.budget.budget:.6g} N^2 m^2 s")

    def _stale(self, now_s: float) -> Action:
        age = self.watchdog.age(now_s)
        assert age is not None
        self.stale_after_s = age
        if self.watchdog.t_last is None:
            return self._latch(Reason.NO_COMMAND_AFTER_ARM,
                               f"no command {age * 1e3:.3g} ms after arming "
                               f"(arm_timeout_s {self.limits.arm_timeout_s:g})")
        return self._latch(Reason.STALE, f"no valid command for {age * 1e3:.3g} ms "
                                         f"(watchdog_timeout_s {self.limits.watchdog_timeout_s:g})")

    # ------------------------------------------------------------------ reporting
    def summary(self) -> dict[str, object]:
        """The run summary's part from the monitor (JSON-ready)."""
        return {
            "state": self.state.value,
            "J_applied": self.budget.used,
            "J_applied_feedback": self.applied_J,
            "executions": self.executions,
            "commands_scaled": self.commands_scaled,
            "budget": self.limits.budget,
            "faults": [f.describe() for f in self.fault_history],
            "commands_received": self.commands_received,
            "commands_forwarded": self.commands_forwarded,
            "commands_clamped": self.commands_clamped,
            "rejected": {r.value: n for r, n in sorted(self.rejected.items(),
                                                       key=lambda kv: kv[0].value)},
        }

    def level(self) -> str:
        """Diagnostic level name: ``"ERROR"`` in FAULT, ``"WARN"`` when not ready to arm, after
        clamping or past 90 % of the budget, else ``"OK"``."""
        if self.state is MonitorState.FAULT:
            return "ERROR"
        if self.state is MonitorState.ARMED:
            return "WARN" if (self.commands_clamped or
                              self.budget.used > 0.9 * self.budget.budget) else "OK"
        return "OK" if self.arm_check() is None else "WARN"

    def message(self) -> str:
        """One-line summary for ``DiagnosticStatus.message``."""
        if self.state is MonitorState.FAULT and self.fault is not None:
            return f"FAULT: {self.fault.describe()}"
        if self.state is MonitorState.ARMED:
            return "ARMED"
        refusal = self.arm_check()
        return "DISARMED: ready to arm" if refusal is None else \
            f"DISARMED: not ready ({refusal[0].value})"

    def status_values(self) -> dict[str, object]:
        """Everything worth reporting, as an ordered mapping of key to value (units in keys)."""
        lim = self.limits
        now_s = self._steady()
        plan = self.plan
        posture_err = None
        if plan is not None and plan.initial_posture_rad is not None and self._posture:
            posture_err = posture_error(plan.initial_posture_rad, self._posture)[0]
        age = self.watchdog.age(now_s)
        out: dict[str, object] = {
            "state": self.state.value,
            "fault_reason": self.fault.reason.value if self.fault else "",
            "fault_detail": self.fault.detail if self.fault else "",
            "budget_n2m2s": lim.budget,
            "budget_used_n2m2s": self.budget.used,
            "budget_left_n2m2s": self.budget.left,
            "alpha_n2m2s": lim.alpha_n2m2s,
            "budget_tolerance": lim.budget_tolerance,
            "torque_limit_nm": list(lim.torque_limit_nm),
            "output_nm": list(self.output),
            "watchdog_timeout_s": lim.watchdog_timeout_s,
            "last_command_age_ms": None if age is None else age * 1e3,
            "watchdog_max_gap_ms": self.watchdog.max_gap_s * 1e3,
            "stale_after_ms": None if self.stale_after_s is None else self.stale_after_s * 1e3,
            "plan": "none" if plan is None else plan.describe(),
            "plan_J_n2m2s": None if plan is None else plan.J,
            "plan_points": 0 if plan is None else plan.n_points,
            "plan_duration_s": None if plan is None else plan.duration_s,
            "plan_peak_effort_nm": None if plan is None or plan.peak_effort_nm is None
            else list(plan.peak_effort_nm),
            "posture_error_rad": posture_err,
            "posture_tolerance_rad": lim.posture_tolerance_rad,
            "arms": self.arms,
            "last_arm": "" if self.last_arm is None else self.last_arm.describe(),
            "commands_received": self.commands_received,
            "commands_forwarded": self.commands_forwarded,
            "commands_clamped": self.commands_clamped,
            "values_clamped": self.values_clamped,
            "rejected_total": sum(self.rejected.values()),
            "budget_clock_jumps": self.budget.clock_jumps,
            "hold_horizon_s": lim.hold_horizon_s,
            "commands_scaled": self.commands_scaled,
            "applied_feedback_n2m2s": self.applied_J,
            "timed": ("running" if self.execution is not None and not self.execution_done
                      else "done" if self.execution is not None else "none"),
            "timed_start_s": None if self.execution is None else self.execution.start_s,
            "timed_end_s": None if self.execution is None else self.execution.end_s,
            "trajectory_request": "none" if self.trajectory is None else
            f"{self.trajectory.times_s.size} points, held J {self.trajectory.J:.6g}",
            "executions": self.executions,
        }
        for reason, n in sorted(self.rejected.items(), key=lambda kv: kv[0].value):
            out[f"rejected.{reason.value}"] = n
        for reason, n in sorted(self.faults.items(), key=lambda kv: kv[0].value):
            out[f"faults.{reason.value}"] = n
        for reason, n in sorted(self.arm_refused.items(), key=lambda kv: kv[0].value):
            out[f"arm_refused.{reason.value}"] = n
        return out
