"""Hostile inputs to the safety monitor's logic (kick_ros.safety), property-based, no rclpy.

test_monitor_logic.py already drives random command streams on one clock with a tick
every check period. This file goes further:

* a stateful machine (hypothesis.stateful) that interleaves everything the monitor can
  receive -- plans good and bad, joint states good, mismatched and malformed, wrenches,
  commands of any length / value / layout, duplicates (several at one instant), arm,
  disarm, e-stop, checks at arbitrary (also missing) times -- with the steady clock and
  the budget clock running at different rates (sim time faster or slower than wall
  time, or standing still), and checks after every step what must always hold;
* a variant whose budget clock jumps backwards (a sim reset, a replayed bag);
* total-function properties of the input checks: no input makes them raise, and each
  verdict agrees with an independent statement of the rule.

The integral of sum tau^2 dt "reaching the actuators" is computed here from what the
logic asks to publish (zero-order hold on the budget clock), independently of the
logic's own integrator.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, initialize, invariant, precondition, rule

from kick_ros.core.errors import ParameterError
from kick_ros.safety import (JOINTS, ZERO, MonitorLimits, MonitorLogic, MonitorState, Reason,
                             check_plan, check_torque_request, trapezoid_energy)
from kick_ros.safety.faults import LATCHING

POSTURE = (0.6, -1.2, 0.6)
STATE_NAMES = ["ankle", "knee", "hip", "rail"]
LIMITS = MonitorLimits(alpha_n2m2s=0.02, budget_tolerance=0.1, torque_limit_nm=(4.0, 3.0, 2.0),
                       watchdog_timeout_s=0.010, arm_timeout_s=0.05, check_period_s=0.001,
                       posture_tolerance_rad=0.05, joint_state_max_age_s=0.5)
#: Reasons a torque request can be counted under (each request under exactly one).
COMMAND_REASONS = frozenset({Reason.WRONG_LENGTH, Reason.NON_FINITE, Reason.BAD_LAYOUT,
                             Reason.BUDGET_EXHAUSTED, Reason.STALE, Reason.NO_COMMAND_AFTER_ARM,
                             Reason.NOT_ARMED, Reason.FAULT_LATCHED, Reason.INACTIVE})
REL = 1e-9   # relative slack for float sums compared with the logic's own


class Clock:
    """A settable clock (s)."""

    def __init__(self, t: float) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


def sine_plan(*, J: float, t_f: float = 0.1, n: int = 41, posture=POSTURE, joint: int = 0,
              peak: float | None = None) -> dict:
    """MonitorLogic.on_plan keyword arguments: a sine half-wave on one joint with
    int tau^2 dt = J (or with the given peak torque), point 0 at ``posture``."""
    t = np.linspace(0.0, t_f, n)
    amp = peak if peak is not None else math.sqrt(2.0 * J / t_f)
    effort = np.zeros((n, 3))
    effort[:, joint] = amp * np.sin(math.pi * t / t_f)
    return dict(joint_names=list(JOINTS), times_s=list(t), positions=[list(posture)] * n,
                velocities=[[0.0, 0.0, 0.0]] * n, efforts=effort.tolist())


PLANS = {
    "good": sine_plan(J=0.5 * LIMITS.budget),
    "good_elsewhere": sine_plan(J=0.5 * LIMITS.budget, posture=(0.9, -1.2, 0.6)),
    "over_budget": sine_plan(J=1.5 * LIMITS.budget, t_f=2.0),
    "over_limit": sine_plan(J=0.0, joint=2, peak=2.5),
    "malformed": {**sine_plan(J=0.01), "joint_names": ["ankle", "knee"]},
}
PLAN_OK = {"good": True, "good_elsewhere": True, "over_budget": False, "over_limit": False,
           "malformed": False}

_floats = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=64),
                    st.floats(min_value=-6.0, max_value=6.0),
                    st.sampled_from([0.0, -0.0, 5e-324, -5e-324, 1e308, -1e308, 4.0, -4.0,
                                     3.0000000000000004, -2.0000000000000004]))
_valid = st.lists(st.floats(min_value=-6.0, max_value=6.0), min_size=3, max_size=3)
_payloads = st.one_of(
    _valid, _valid, _valid,
    st.lists(st.floats(min_value=-0.5, max_value=0.5), min_size=3, max_size=3),
    st.lists(_floats, min_size=3, max_size=3),
    st.lists(_floats, min_size=0, max_size=7))
_dims = st.one_of(
    st.just(()), st.just(()), st.just(()), st.just((("joints", 3, 3),)),
    st.just((("joints", 3, 0),)),
    st.lists(st.tuples(st.text(max_size=4), st.integers(0, 5), st.integers(0, 12)),
             min_size=1, max_size=3).map(tuple))
_offsets = st.sampled_from([0] * 12 + [1, 3])


def payload_class(data, dims, offset) -> Reason | None:
    """The reason a request is unusable whatever the state, stated independently of
    kick_ros.safety.command (None: 3 finite values in a consistent layout)."""
    if len(data) != 3:
        return Reason.WRONG_LENGTH
    if not all(math.isfinite(v) for v in data):
        return Reason.NON_FINITE
    if offset != 0:
        return Reason.BAD_LAYOUT
    if dims:
        sizes = [s for _, s, _ in dims]
        if math.prod(sizes) != 3:
            return Reason.BAD_LAYOUT
        for i, (_, _, stride) in enumerate(dims):
            if stride not in (0, math.prod(sizes[i:])):
                return Reason.BAD_LAYOUT
    return None


class MonitorMachine(RuleBasedStateMachine):
    """Everything the monitor can be sent, in any order, on two clocks.

    The budget clock advances by ``rate`` times the steady clock's step (rate 0: sim
    paused; 10: a sim at ten times real time); :attr:`backwards` lets it jump back.
    """

    backwards = False

    def __init__(self) -> None:
        super().__init__()
        self.steady = Clock(1000.0)
        self.sim = Clock(0.0)
        self.logic = MonitorLogic(LIMITS, steady_clock=self.steady, budget_clock=self.sim)
        self.plan_kind: str | None = None
        self.posture: tuple[float, float, float] | None = None
        self.posture_t: float | None = None
        self.published: list[tuple[float, float, float]] = []
        # The current armed episode, accounted independently (budget clock, ZOH).
        self.episode = False
        self.held = 0.0            # sum tau^2 of what the actuators hold, N^2 m^2
        self.t_held = 0.0          # budget-clock time since which it is held, s
        self.integral = 0.0        # int sum tau^2 dt of the episode so far, N^2 m^2 s
        self.t_check = 0.0         # budget-clock time of the last budget check, s
        self.max_gap = 0.0         # longest budget-clock time between checks, s
        self.jumped = False        # the budget clock went back during this episode
        self.t_last_cmd: float | None = None   # steady time of the last forwarded command
        self.t_armed = 0.0
        self.episodes = 0

    # -------------------------------------------------------------- bookkeeping
    def _charge(self) -> None:
        """The held command acted from t_held to now (budget clock), as the actuators do."""
        now = self.sim.t
        if now >= self.t_held:
            self.integral += self.held * (now - self.t_held)
        else:
            self.jumped = True
        self.t_held = now

    def _checked(self) -> None:
        """The logic just compared its integral with the budget (a command or a tick)."""
        self.max_gap = max(self.max_gap, self.sim.t - self.t_check)
        self.t_check = self.sim.t

    def _end_episode(self) -> None:
        self._charge()
        self.max_gap = max(self.max_gap, self.sim.t - self.t_check)
        bound = LIMITS.budget + self.max_gap * LIMITS.max_power
        if not self.jumped:
            assert self.integral <= bound * (1 + REL) + 1e-15, (
                f"forwarded integral {self.integral!r} > budget + max gap x max power "
                f"{bound!r} (max gap {self.max_gap} s)")
        self.episode = False
        self.held = 0.0

    def _after(self, action, *, event_checks_budget: bool) -> None:
        """Account for one action of the logic."""
        if self.episode:
            self._charge()
            if event_checks_budget:
                self._checked()
        if action.publish is not None:
            tau = action.publish
            self.published.append(tau)
            assert all(type(v) is float and math.isfinite(v) for v in tau), tau
            assert all(abs(v) <= lim for v, lim in zip(tau, LIMITS.torque_limit_nm)), tau
            if self.episode:
                self.held = sum(v * v for v in tau)
        if self.episode and self.logic.state is not MonitorState.ARMED:
            # A latched fault or a disarm ends the episode with zeros out.
            assert action.publish == ZERO and all(v == 0.0 for v in self.logic.output)
            self._end_episode()
        if self.episode and not self.jumped:
            assert self.logic.budget.used == pytest.approx(self.integral, rel=REL, abs=1e-15)

    def _ready_to_arm(self) -> Reason | None:
        """Why an arm must be refused now (stated from the spec), None if it must succeed."""
        if self.logic.state is MonitorState.ARMED:
            return Reason.ALREADY_ARMED
        if self.plan_kind is None:
            return Reason.NO_PLAN
        if not PLAN_OK[self.plan_kind]:
            return {"over_budget": Reason.PLAN_OVER_BUDGET, "over_limit": Reason.PLAN_OVER_LIMIT,
                    "malformed": Reason.PLAN_MALFORMED}[self.plan_kind]
        if self.posture is None:
            return Reason.NO_JOINT_STATE
        if self.steady.t - self.posture_t > LIMITS.joint_state_max_age_s:
            return Reason.JOINT_STATE_OLD
        planned = PLANS[self.plan_kind]["positions"][0]
        if max(abs(math.remainder(m - p, 2 * math.pi))
               for p, m in zip(planned, self.posture)) > LIMITS.posture_tolerance_rad:
            return Reason.POSTURE_MISMATCH
        return None

    # -------------------------------------------------------------- rules
    @initialize(kind=st.sampled_from(list(PLANS)))
    def first_plan(self, kind):
        self.plan(kind)

    @rule(kind=st.sampled_from(list(PLANS)))
    def plan(self, kind):
        state, used = self.logic.state, self.logic.budget.used
        action = self.logic.on_plan(**PLANS[kind])
        assert action.ok == PLAN_OK[kind] and action.publish is None
        assert self.logic.state is state and self.logic.budget.used == used  # not the kick
        self.plan_kind = kind

    @rule(where=st.sampled_from(["plan", "off", "wrapped", "malformed", "nan"]))
    def joint_state(self, where):
        planned = PLANS[self.plan_kind]["positions"][0] if self.plan_kind else POSTURE
        if where == "malformed":
            action = self.logic.on_joint_state(STATE_NAMES[:3], list(planned))
        elif where == "nan":
            action = self.logic.on_joint_state(STATE_NAMES, [planned[0], math.nan, 0.0, 0.5])
        else:
            pos = list(planned)
            if where == "off":
                pos[1] += 0.2
            elif where == "wrapped":
                pos[2] -= 2 * math.pi
            action = self.logic.on_joint_state(STATE_NAMES[::-1], [0.5, *pos[::-1]])
            assert action.ok
            self.posture, self.posture_t = tuple(pos), self.steady.t
        if where in ("malformed", "nan"):
            assert action.reason is Reason.JOINT_STATE_MALFORMED
        assert action.publish is None

    @rule(force=st.lists(_floats, min_size=3, max_size=3),
          torque=st.lists(_floats, min_size=3, max_size=3))
    def wrench(self, force, torque):
        action = self.logic.on_wrench(force, torque)
        assert action.ok == all(math.isfinite(v) for v in force + torque)
        assert action.publish is None

    @rule(payload=_payloads, dims=_dims, offset=_offsets,
          copies=st.sampled_from([1, 1, 1, 2, 5]))
    def command(self, payload, dims, offset, copies):
        """One request, or several identical ones at the same instant (duplicates)."""
        for _ in range(copies):
            self._command(payload, dims, offset)

    @rule(tau=_valid, n=st.integers(1, 40), dt=st.sampled_from([0.0, 1e-4, 5e-4, 1e-3, 2e-3]),
          rate=st.sampled_from([1.0, 1.0, 0.0, 0.5, 3.0]))
    def stream(self, tau, n, dt, rate):
        """A stream of one valid request every dt (a burst when dt is small), with the
        node's check every check period in between."""
        period = LIMITS.check_period_s
        for _ in range(n):
            t_next = self.steady.t + dt
            while self.steady.t + period < t_next:
                self.advance(period, rate)
                self.tick()
            self.advance(t_next - self.steady.t, rate)
            self._command(tau, (), 0)

    @rule(kind=st.sampled_from(["nan", "inf", "-inf", "short", "long", "layout", "offset"]),
          where=st.integers(0, 2))
    def bad_command(self, kind, where):
        """A request that must never reach the actuators."""
        data, dims, offset = [0.5, -0.5, 0.25], (), 0
        if kind in ("nan", "inf", "-inf"):
            data[where] = float(kind)
        elif kind == "short":
            data = data[:where]
        elif kind == "long":
            data = data + [0.0] * (where + 1)
        elif kind == "layout":
            dims = (("joints", 3 + where + 1, 0),)
        else:
            offset = where + 1
        self._command(data, dims, offset)

    @rule(which=st.sampled_from(["watchdog", "arm"]),
          delta=st.sampled_from([-1e-9, 0.0, 1e-9, 1e-3]), then=st.sampled_from(["tick", "cmd"]))
    def wait_out(self, which, delta, then):
        """Time right up to (or just past) a deadline, then a check or a request."""
        timeout = LIMITS.watchdog_timeout_s if which == "watchdog" else LIMITS.arm_timeout_s
        self.advance(max(0.0, timeout + delta), 1.0)
        if then == "tick":
            self.tick()
        else:
            self._command([0.1, 0.1, 0.1], (), 0)

    @rule(call=st.sampled_from(["arm", "arm", "disarm", "disarm", "estop"]))
    def service(self, call):
        getattr(self, call)()

    @rule()
    def get_ready_and_arm(self):
        """The usual way in: the measured posture at the plan's point 0, then arm."""
        self.joint_state("plan")
        self.arm()

    def _command(self, payload, dims, offset):
        state = self.logic.state
        before = (self.logic.commands_received, self.logic.commands_forwarded,
                  sum(self.logic.rejected[r] for r in COMMAND_REASONS))
        rejected_before = self.logic.rejected.copy()
        deadline = self.logic.watchdog.deadline()
        action = self.logic.on_command(payload, dims, offset)
        self._after(action, event_checks_budget=state is MonitorState.ARMED)
        after = (self.logic.commands_received, self.logic.commands_forwarded,
                 sum(self.logic.rejected[r] for r in COMMAND_REASONS))
        # Exactly one count per request: forwarded, or rejected under the reason returned.
        assert after[0] == before[0] + 1
        if action.ok:
            assert after[1] == before[1] + 1 and after[2] == before[2]
        else:
            assert after[1] == before[1] and after[2] == before[2] + 1
            diff = self.logic.rejected - rejected_before
            assert dict(diff) == {action.reason: 1}, (action.reason, dict(diff))
        klass = payload_class(payload, dims, offset)
        if state is not MonitorState.ARMED:
            assert action.publish is None
            assert action.reason is (klass if klass is not None else
                                     Reason.FAULT_LATCHED if state is MonitorState.FAULT
                                     else Reason.NOT_ARMED)
            return
        stale = self.steady.t >= deadline
        if stale:
            assert action.reason in (Reason.STALE, Reason.NO_COMMAND_AFTER_ARM)
        elif klass is not None:
            assert action.reason in (klass, Reason.BUDGET_EXHAUSTED)
        if action.reason in (Reason.STALE, Reason.NO_COMMAND_AFTER_ARM):
            assert stale, "stale fault before a whole timeout"
        if action.ok:
            assert klass is None
            clamped = tuple(min(max(v, -lim), lim)
                            for v, lim in zip(payload, LIMITS.torque_limit_nm))
            if action.scaled:   # scaled down by one factor < 1 to fit the budget left
                # the factor from the largest component: a subnormal one (hypothesis draws
                # them) has too few significant bits to give it to 1e-12
                a, b = max(zip(action.publish, clamped), key=lambda ab: abs(ab[1]))
                f = abs(a) / abs(b)
                assert 0.0 <= f < 1.0
                assert action.publish == pytest.approx(tuple(f * v for v in clamped),
                                                       rel=1e-12, abs=1e-300)
            else:
                assert action.publish == clamped
            assert all(math.copysign(1, a) == math.copysign(1, b)
                       for a, b in zip(action.publish, clamped))      # -0.0 stays -0.0
            # the forwarding rule: held for the whole horizon, it fits in the budget left
            power = sum(v * v for v in action.publish)
            assert power * LIMITS.hold_horizon_s <= self.logic.budget.left * (1 + REL) + 1e-15
            self.t_last_cmd = self.steady.t

    @rule()
    def tick(self):
        state = self.logic.state
        deadline = self.logic.watchdog.deadline()
        action = self.logic.tick()
        self._after(action, event_checks_budget=state is MonitorState.ARMED)
        if state is not MonitorState.ARMED:
            assert action.publish is None and action.ok
        elif action.reason in (Reason.STALE, Reason.NO_COMMAND_AFTER_ARM):
            assert self.steady.t >= deadline
        elif action.reason is None:
            assert self.steady.t < deadline, "a check at the deadline did not cut"

    @rule(dt=st.one_of(st.floats(min_value=0.0, max_value=0.002),
                       st.floats(min_value=0.0, max_value=0.06)),
          rate=st.sampled_from([1.0, 1.0, 0.0, 0.5, 3.0, 10.0]))
    def advance(self, dt, rate):
        self.steady.t += dt
        self.sim.t += dt * rate

    @precondition(lambda self: self.backwards)
    @rule(back=st.floats(min_value=1e-6, max_value=0.5))
    def sim_reset(self, back):
        self.sim.t -= back

    def arm(self):
        expected = self._ready_to_arm()
        state = self.logic.state
        action = self.logic.arm()
        assert action.reason is expected, (action.describe(), expected)
        assert action.publish is None
        if action.ok:
            assert self.logic.state is MonitorState.ARMED and self.logic.fault is None
            assert self.logic.budget.used == 0.0 and self.logic.output == ZERO
            self.episode, self.held, self.integral = True, 0.0, 0.0
            self.t_held = self.t_check = self.sim.t
            self.max_gap, self.jumped, self.t_last_cmd = 0.0, False, None
            self.t_armed = self.steady.t
            self.episodes += 1
        else:
            assert self.logic.state is state

    def disarm(self):
        fault = self.logic.fault
        action = self.logic.disarm()
        assert action.publish == ZERO
        self._after(action, event_checks_budget=False)
        assert self.logic.fault is fault          # a latched fault stays latched
        assert self.logic.state is (MonitorState.FAULT if fault else MonitorState.DISARMED)

    def estop(self):
        action = self.logic.estop()
        assert action.publish == ZERO and action.reason is Reason.ESTOP
        self._after(action, event_checks_budget=False)
        assert self.logic.state is MonitorState.FAULT

    # -------------------------------------------------------------- invariants
    @invariant()
    def state_is_consistent(self):
        logic = self.logic
        assert (logic.fault is not None) == (logic.state is MonitorState.FAULT)
        if logic.state is not MonitorState.ARMED:
            assert logic.output == ZERO and not logic.watchdog.running
        assert logic.budget.used >= 0.0
        received = logic.commands_received
        assert received == logic.commands_forwarded + sum(logic.rejected[r]
                                                          for r in COMMAND_REASONS)
        assert logic.level() in ("OK", "WARN", "ERROR")
        assert (logic.level() == "ERROR") == (logic.state is MonitorState.FAULT)
        values = logic.status_values()
        assert values["state"] == logic.state.value

    def teardown(self):
        if self.episode:
            self._end_episode()


MonitorMachine.TestCase.settings = settings(
    max_examples=250, stateful_step_count=60, deadline=None, derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
test_monitor_state_machine = MonitorMachine.TestCase


class MonitorMachineWithSimResets(MonitorMachine):
    """The same, with the budget clock jumping backwards now and then."""

    backwards = True


MonitorMachineWithSimResets.TestCase.settings = settings(
    max_examples=120, stateful_step_count=60, deadline=None, derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
test_monitor_state_machine_with_sim_resets = MonitorMachineWithSimResets.TestCase


# ----------------------------------------------------------------------------- the bugs found
def test_a_request_after_the_arm_timeout_is_counted_under_the_fault_it_latches():
    # Found by the state machine: the request that discovers "no command after arm" was
    # counted as "stale commands", so /diagnostics showed rejected.stale commands = 1 next
    # to fault_reason "no command after arm" (and a rejection counter no fault matched).
    steady = Clock(0.0)
    logic = MonitorLogic(LIMITS, steady_clock=steady)
    assert logic.on_plan(**PLANS["good"]).ok
    assert logic.on_joint_state(STATE_NAMES, [*POSTURE, 0.5]).ok
    assert logic.arm().ok
    steady.t += LIMITS.arm_timeout_s
    action = logic.on_command([0.1, 0.1, 0.1])
    assert action.reason is Reason.NO_COMMAND_AFTER_ARM and action.publish == ZERO
    assert dict(logic.rejected) == {Reason.NO_COMMAND_AFTER_ARM: 1}
    assert logic.status_values()["rejected.no command after arm"] == 1


def test_the_budget_deadline_is_known_and_a_check_there_cuts_with_no_overshoot():
    # Found by bench/stress_monitor.py: the node checked the budget only every check
    # period, and its timer fires a little after each period (0.1-0.3 ms here), so a
    # command at the limit overshot "budget + one period at the limit". The logic now says
    # when the held command will have spent the budget, and a check at that instant cuts
    # (before: not until the integral was strictly past the budget).
    # (lockstep limits: the command is held one check period, so it is not scaled down)
    steady, sim = Clock(0.0), Clock(0.0)
    logic = MonitorLogic(dataclasses.replace(LIMITS, hold_time_scale=0.0), steady_clock=steady,
                         budget_clock=sim)
    assert logic.on_plan(**PLANS["good"]).ok
    assert logic.on_joint_state(STATE_NAMES, [*POSTURE, 0.5]).ok
    assert logic.arm().ok and logic.budget_check_in() is None          # nothing held yet
    steady.t = sim.t = 0.01
    assert logic.on_command([2.0, 1.0, 0.5]).ok                         # 5.25 N^2 m^2
    expected = LIMITS.budget / 5.25
    assert logic.budget_check_in() == pytest.approx(expected, rel=1e-12)
    steady.t += 0.5 * expected
    sim.t += 0.5 * expected
    assert logic.budget_check_in() == pytest.approx(0.5 * expected, rel=1e-9)
    sim.t = 0.01 + expected                                             # the deadline itself
    logic.budget.advance(sim.t)
    assert logic.budget.used == pytest.approx(LIMITS.budget, rel=1e-12)
    logic.budget.used = LIMITS.budget                                   # exactly spent
    action = logic.tick()
    assert action.reason is Reason.BUDGET_EXHAUSTED and action.publish == ZERO
    assert logic.budget.used == LIMITS.budget and logic.budget_check_in() is None


def test_zeros_held_at_the_budget_are_not_a_fault():
    steady = Clock(0.0)
    logic = MonitorLogic(MonitorLimits(alpha_n2m2s=0.005, budget_tolerance=0.0),
                         steady_clock=steady)
    assert logic.on_plan(**sine_plan(J=0.004)).ok
    assert logic.on_joint_state(STATE_NAMES, [*POSTURE, 0.5]).ok
    assert logic.arm().ok
    assert logic.on_command([1.0, 0.0, 0.0]).ok
    steady.t = 0.005                                                    # exactly spent
    assert logic.on_command([0.0, -0.0, 0.0]).ok                        # zeros still pass
    assert logic.budget_check_in() is None
    steady.t = 0.006
    assert logic.tick().ok and logic.state is MonitorState.ARMED


# ----------------------------------------------------------------------------- input checks
@settings(max_examples=400, deadline=None, derandomize=True)
@given(data=st.lists(_floats, max_size=8), dims=_dims,
       offset=st.integers(min_value=0, max_value=2**32 - 1))
def test_check_torque_request_is_total_and_agrees_with_the_rule(data, dims, offset):
    check = check_torque_request(data, dims, offset)
    expected = payload_class(data, dims, offset)
    assert check.reason is expected
    assert check.ok == (expected is None) and (check.values is not None) == check.ok
    assert "\n" not in check.detail and (check.ok or check.detail)
    if check.ok:
        # Exactly the values given, bit for bit (the sign of -0.0 included).
        assert [np.float64(v).tobytes() for v in check.values] == \
            [np.float64(v).tobytes() for v in data]


@settings(max_examples=200, deadline=None, derandomize=True)
@given(data=st.lists(_floats, min_size=3, max_size=3),
       limits=st.lists(st.floats(min_value=1e-3, max_value=1e4), min_size=3, max_size=3),
       t=st.floats(min_value=0.0, max_value=1e6))
def test_armed_output_is_finite_and_within_the_limits_for_any_finite_input(data, limits, t):
    lim = MonitorLimits(alpha_n2m2s=1e3, budget_tolerance=0.0, torque_limit_nm=tuple(limits),
                        watchdog_timeout_s=1.0)
    clock = Clock(t)
    logic = MonitorLogic(lim, steady_clock=clock)
    plan = sine_plan(J=0.0, peak=min(0.5 * min(limits), 1.0))
    assert logic.on_plan(**plan).ok
    assert logic.on_joint_state(STATE_NAMES, [*POSTURE, 0.5]).ok
    assert logic.arm().ok
    action = logic.on_command(data)
    if all(math.isfinite(v) for v in data):
        assert action.ok
        assert all(abs(v) <= m for v, m in zip(action.publish, limits))
        assert action.clamped == sum(abs(v) > m for v, m in zip(data, limits))
    else:
        assert action.reason is Reason.NON_FINITE and action.publish == ZERO


_ragged_rows = st.lists(st.lists(_floats, max_size=4), max_size=6)


@settings(max_examples=300, deadline=None, derandomize=True)
@given(names=st.one_of(st.just(list(JOINTS)), st.lists(st.sampled_from(
           ["ankle", "knee", "hip", "rail", ""]), max_size=4)),
       times=st.lists(st.one_of(st.floats(min_value=0.0, max_value=1.0), _floats), max_size=6),
       positions=_ragged_rows, velocities=_ragged_rows, efforts=_ragged_rows,
       accelerations=st.one_of(st.none(), _ragged_rows))
def test_check_plan_never_raises_on_junk(names, times, positions, velocities, efforts,
                                         accelerations):
    check = check_plan(names, times, positions, velocities, efforts, LIMITS,
                       accelerations=accelerations)
    assert "\n" not in check.detail
    if check.ok:
        assert names == list(JOINTS) and len(times) >= 2
        rows = positions + velocities + efforts
        assert all(len(r) == 3 and all(math.isfinite(v) for v in r) for r in rows)
        assert all(b > a for a, b in zip(times, times[1:]))


@settings(max_examples=200, deadline=None, derandomize=True)
@given(n=st.integers(min_value=2, max_value=30),
       steps=st.lists(st.floats(min_value=1e-4, max_value=0.1), min_size=29, max_size=29),
       scale=st.floats(min_value=0.0, max_value=3.0),
       shape=st.lists(st.floats(min_value=-1.0, max_value=1.0), min_size=90, max_size=90))
def test_an_accepted_plan_is_within_limits_and_budget(n, steps, scale, shape):
    times = np.concatenate([[0.0], np.cumsum(steps[:n - 1])])
    efforts = scale * np.asarray(shape[:3 * n]).reshape(n, 3)
    check = check_plan(list(JOINTS), list(times), [list(POSTURE)] * n, [[0.0] * 3] * n,
                       efforts.tolist(), LIMITS)
    p = np.sum(efforts ** 2, axis=1)
    J = float(np.sum(0.5 * (p[1:] + p[:-1]) * np.diff(times)))   # trapezoid, stated again
    over_limit = bool(np.any(np.abs(efforts) > np.asarray(LIMITS.torque_limit_nm)))
    assert check.J == pytest.approx(J, rel=1e-12, abs=1e-300)
    assert check.J == pytest.approx(trapezoid_energy(times, efforts), rel=1e-12, abs=1e-300)
    if over_limit:
        assert check.reason is Reason.PLAN_OVER_LIMIT
    elif J > LIMITS.budget:
        assert check.reason is Reason.PLAN_OVER_BUDGET
    else:
        assert check.ok


@settings(max_examples=300, deadline=None, derandomize=True)
@given(names=st.lists(st.sampled_from(STATE_NAMES + ["x", ""]), max_size=6),
       positions=st.lists(_floats, max_size=6), velocities=st.lists(_floats, max_size=6))
def test_joint_states_are_accepted_exactly_when_well_formed(names, positions, velocities):
    logic = MonitorLogic(LIMITS, steady_clock=Clock(0.0))
    action = logic.on_joint_state(names, positions, velocities)
    well_formed = (len(positions) == len(names) and len(velocities) in (0, len(names))
                   and all(names.count(j) == 1 for j in STATE_NAMES)
                   and all(math.isfinite(positions[names.index(j)]) for j in STATE_NAMES))
    assert action.ok == well_formed and action.publish is None
    assert logic.rejected[Reason.JOINT_STATE_MALFORMED] == (0 if well_formed else 1)


def test_latching_reasons_are_exactly_the_payload_reasons():
    # The state machine's expectation "a bad payload while armed latches its own reason"
    # rests on this set.
    assert LATCHING == {Reason.WRONG_LENGTH, Reason.NON_FINITE, Reason.BAD_LAYOUT}


@settings(max_examples=200, deadline=None, derandomize=True)
@given(st.dictionaries(
    st.sampled_from(["alpha_n2m2s", "budget_tolerance", "torque_limit_nm", "watchdog_timeout_s",
                     "arm_timeout_s", "check_period_s", "posture_tolerance_rad",
                     "joint_state_max_age_s", "budget_clock", "alpha", "timeout"]),
    st.one_of(_floats, st.integers(-5, 5), st.booleans(), st.none(), st.text(max_size=5),
              st.lists(_floats, max_size=4), st.sampled_from(["ros", "steady"])),
    max_size=4))
def test_limits_from_any_mapping_are_valid_or_one_line_naming_the_field(mapping):
    try:
        lim = MonitorLimits.from_mapping(mapping)
    except ParameterError as exc:
        text = str(exc)
        assert "\n" not in text
        assert any(text.startswith(k) for k in mapping) or text.startswith("check_period_s")
        return
    assert lim.budget > 0.0 and lim.check_period_s <= lim.watchdog_timeout_s
    assert lim.tick_period_s <= lim.check_period_s * (1 + 1e-9)
    assert all(math.isfinite(v) and v > 0.0 for v in lim.torque_limit_nm)
