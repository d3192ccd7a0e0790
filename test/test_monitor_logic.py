"""The safety monitor's logic (kick_ros.safety), without rclpy.

Time is injected: a FakeClock stands in for time.monotonic (and for the budget's clock),
so stale commands and budget exhaustion are tested at exact instants.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from kick_ros.core.errors import ParameterError
from kick_ros.safety import (JOINTS, ZERO, BudgetIntegrator, MonitorLimits, MonitorLogic,
                             MonitorState, Reason, TakeoffObserver, Watchdog, check_plan,
                             check_torque_request, clamp_command, posture_error,
                             trapezoid_energy, wrap_angle)

POSTURE = (0.6, -1.2, 0.6)          # relative joint angles of plan point 0, rad
STATE_NAMES = ["ankle", "knee", "hip", "rail"]
DT = 2.0 ** -10                      # s, a control period that is exact in binary


class FakeClock:
    """A settable clock (s)."""

    def __init__(self, t: float = 100.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t

    def advance(self, dt: float) -> float:
        self.t += dt
        return self.t


def sine_plan(*, J: float = 0.12, t_f: float = 0.1, n: int = 101, posture=POSTURE,
              peak_joint: int = 0) -> dict:
    """Keyword arguments of MonitorLogic.on_plan: one sine half-wave on one joint with
    int tau^2 dt = J (exactly for the continuous torque)."""
    t = np.linspace(0.0, t_f, n)
    amp = math.sqrt(2.0 * J / t_f)
    effort = np.zeros((n, 3))
    effort[:, peak_joint] = amp * np.sin(math.pi * t / t_f)
    return dict(joint_names=list(JOINTS), times_s=list(t),
                positions=[list(posture)] * n, velocities=[[0.0, 0.0, 0.0]] * n,
                efforts=effort.tolist())


def make_logic(clock: FakeClock | None = None, **limits) -> tuple[MonitorLogic, FakeClock]:
    clock = clock or FakeClock()
    return MonitorLogic(MonitorLimits(**limits), steady_clock=clock), clock


def ready(logic: MonitorLogic, plan: dict | None = None, posture=POSTURE) -> None:
    assert logic.on_plan(**(plan or sine_plan())).ok
    assert logic.on_joint_state(STATE_NAMES, [*posture, 0.55]).ok


def armed(clock: FakeClock | None = None, **limits) -> tuple[MonitorLogic, FakeClock]:
    logic, clock = make_logic(clock, **limits)
    ready(logic, sine_plan(J=0.5 * logic.limits.budget))
    action = logic.arm()
    assert action.ok, action.describe()
    return logic, clock


# ----------------------------------------------------------------------------- limits
def test_default_limits_are_the_papers_budget():
    lim = MonitorLimits()
    assert lim.budget == pytest.approx(0.12 * 1.1)
    assert lim.torque_limit_nm == (10.0, 10.0, 10.0)
    assert lim.watchdog_timeout_s == 0.010
    assert lim.overshoot_bound == 0.0
    assert lim.hold_horizon_s == pytest.approx(0.010 + 0.05 + 0.001)     # watchdog + actuator
    assert MonitorLimits(hold_time_scale=0.0).hold_horizon_s == 0.001   # lockstep: one period
    assert MonitorLimits(hold_time_scale=2.0).hold_horizon_s == pytest.approx(0.122)
    assert lim.tick_period_s == pytest.approx(0.001)


@pytest.mark.parametrize("timeout, check, tick", [(0.010, 0.001, 0.001), (0.0105, 0.001, 0.0105 / 11),
                                                  (0.010, 0.003, 0.0025), (0.002, 0.002, 0.002)])
def test_tick_period_divides_the_watchdog_timeout(timeout, check, tick):
    lim = MonitorLimits(watchdog_timeout_s=timeout, check_period_s=check)
    assert lim.tick_period_s == pytest.approx(tick) and lim.tick_period_s <= check


@pytest.mark.parametrize("field, value", [
    ("alpha_n2m2s", 0.0), ("alpha_n2m2s", -1.0), ("alpha_n2m2s", math.nan),
    ("alpha_n2m2s", "0.12"), ("alpha_n2m2s", True), ("budget_tolerance", -0.01),
    ("budget_tolerance", 1.5), ("torque_limit_nm", (1.0, 2.0)), ("torque_limit_nm", "abc"),
    ("torque_limit_nm", (1.0, -2.0, 3.0)), ("torque_limit_nm", (1.0, math.inf, 3.0)),
    ("watchdog_timeout_s", 0.0), ("arm_timeout_s", -1.0), ("check_period_s", 0.0),
    ("check_period_s", 0.02), ("posture_tolerance_rad", 4.0),
    ("joint_state_max_age_s", 0.0), ("budget_clock", "wall"),
])
def test_bad_limit_is_a_one_line_error_naming_the_field(field, value):
    with pytest.raises(ParameterError) as err:
        MonitorLimits(**{field: value})
    text = str(err.value)
    assert text.startswith(field) and "\n" not in text


def test_limits_from_mapping_rejects_unknown_keys():
    assert MonitorLimits.from_mapping({"alpha_n2m2s": 0.2}).alpha_n2m2s == 0.2
    with pytest.raises(ParameterError, match="^alpha: unknown"):
        MonitorLimits.from_mapping({"alpha": 0.2})


# ----------------------------------------------------------------------------- budget
def test_trapezoid_energy_of_a_sampled_sine_matches_the_analytic_J():
    # tau = a sin(pi t / t_f): J = t_f a^2 / 2, sampled at 1 kHz.
    t_f, a = 0.0874, 1.7
    t = np.arange(0.0, t_f + 1e-12, 1e-3)
    t = np.append(t, t_f) if t[-1] < t_f else t
    eff = np.zeros((t.size, 3))
    eff[:, 1] = a * np.sin(math.pi * t / t_f)
    assert trapezoid_energy(t, eff) == pytest.approx(0.5 * t_f * a * a, rel=1e-4)
    assert trapezoid_energy([0.0, 2.0], [[1.0, 2.0, 2.0], [1.0, 2.0, 2.0]]) == 18.0


def test_budget_integrator_zero_order_hold_and_clock_jumps():
    b = BudgetIntegrator(1.0)
    b.reset(0.0)
    b.hold((1.0, 0.0, 0.0), 0.0)
    b.hold((0.0, 2.0, 0.0), 0.25)      # 1 * 0.25 charged
    assert b.used == 0.25
    b.advance(0.5)                     # 4 * 0.25
    assert b.used == 1.25 and b.exceeded and b.left == 0.0
    b.advance(0.1)                     # clock went back: nothing charged, counted
    assert b.used == 1.25 and b.clock_jumps == 1
    b.advance(0.2)                     # held again from 0.1
    assert b.used == pytest.approx(1.65)
    with pytest.raises(ValueError, match="budget"):
        BudgetIntegrator(0.0)


def test_watchdog_deadlines():
    w = Watchdog(0.01, 0.5)
    assert w.deadline() is None and not w.expired(1e9)
    w.start(1.0)
    assert w.deadline() == 1.5 and not w.expired(1.4999999) and w.expired(1.5)
    w.feed(1.2)
    assert w.deadline() == pytest.approx(1.21) and w.age(1.205) == pytest.approx(0.005)
    w.stop()
    assert not w.running and not w.expired(10.0)


# ----------------------------------------------------------------------------- commands
@pytest.mark.parametrize("data", [[], [1.0], [1.0, 2.0], [1.0, 2.0, 3.0, 4.0]])
def test_wrong_length_command(data):
    check = check_torque_request(data)
    assert check.reason is Reason.WRONG_LENGTH and f"got {len(data)} values" in check.detail


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("i", range(3))
def test_non_finite_command(bad, i):
    data = [0.5, 0.5, 0.5]
    data[i] = bad
    check = check_torque_request(data)
    assert check.reason is Reason.NON_FINITE and f"tau_{JOINTS[i]}" in check.detail


@pytest.mark.parametrize("dims, offset, ok", [
    ((), 0, True), ((("joints", 3, 3),), 0, True), ((("joints", 3, 0),), 0, True),
    ((("rows", 1, 3), ("joints", 3, 3)), 0, True),
    ((), 1, False), ((("joints", 4, 4),), 0, False), ((("joints", 3, 4),), 0, False),
    ((("rows", 1, 3), ("joints", 3, 1)), 0, False),
])
def test_layout_consistency(dims, offset, ok):
    check = check_torque_request([1.0, 2.0, 3.0], dims, offset)
    assert check.ok is ok
    if not ok:
        assert check.reason is Reason.BAD_LAYOUT


def test_negative_zero_and_huge_values_are_valid_and_clamped():
    check = check_torque_request([-0.0, 1e300, -1e300])
    assert check.ok
    values, cut = clamp_command(check.values, (10.0, 5.0, 2.0))
    assert values == (-0.0, 5.0, -2.0) and cut == 2


# ----------------------------------------------------------------------------- plans
def test_good_plan_reports_J_peak_and_posture():
    check = check_plan(**sine_plan(J=0.12), limits=MonitorLimits())
    assert check.ok, check.describe()
    assert check.J == pytest.approx(0.12, rel=1e-3)
    assert check.peak_effort_nm[0] == pytest.approx(math.sqrt(2 * 0.12 / 0.1), rel=1e-9)
    assert check.initial_posture_rad == POSTURE and check.n_points == 101


def _edit(plan: dict, key: str, k: int, value) -> dict:
    plan = {kk: (list(v) if isinstance(v, list) else v) for kk, v in plan.items()}
    plan[key][k] = value
    return plan


@pytest.mark.parametrize("edit, needle", [
    (lambda p: {**p, "joint_names": ["knee", "ankle", "hip"]}, "joint_names"),
    (lambda p: {**p, "joint_names": ["ankle", "knee"]}, "joint_names"),
    (lambda p: {k: v[:1] if isinstance(v, list) and k != "joint_names" else v
                for k, v in p.items()}, "at least 2"),
    (lambda p: _edit(p, "times_s", 5, p["times_s"][4]), "points[5].time_from_start"),
    (lambda p: _edit(p, "times_s", 5, p["times_s"][3]), "is not after"),
    (lambda p: _edit(p, "times_s", 0, -0.001), "points[0].time_from_start"),
    (lambda p: _edit(p, "times_s", 7, math.nan), "points[7].time_from_start"),
    (lambda p: _edit(p, "positions", 3, [0.1, 0.2]), "points[3].positions"),
    (lambda p: _edit(p, "velocities", 2, [0.0, math.nan, 0.0]), "points[2].velocities[knee]"),
    (lambda p: _edit(p, "efforts", 9, [0.0, 0.0, math.inf]), "points[9].effort[hip]"),
    (lambda p: {**p, "velocities": p["velocities"][:-1]}, "velocities rows"),
])
def test_malformed_plans_are_refused_with_the_field(edit, needle):
    check = check_plan(**edit(sine_plan()), limits=MonitorLimits())
    assert check.reason is Reason.PLAN_MALFORMED
    assert needle in check.detail, check.detail


def test_plan_accelerations_empty_or_three():
    plan = sine_plan()
    n = len(plan["times_s"])
    assert check_plan(**plan, limits=MonitorLimits(), accelerations=[[]] * n).ok
    bad = [[]] * n
    bad[4] = [1.0]
    check = check_plan(**plan, limits=MonitorLimits(), accelerations=bad)
    assert check.reason is Reason.PLAN_MALFORMED and "points[4].accelerations" in check.detail


def test_plan_over_torque_limit_names_the_joint():
    plan = sine_plan(J=0.12, peak_joint=2)                     # peak 1.549 N m on the hip
    check = check_plan(**plan, limits=MonitorLimits(torque_limit_nm=(10.0, 10.0, 1.5)))
    assert check.reason is Reason.PLAN_OVER_LIMIT and "effort[hip]" in check.detail
    assert check_plan(**plan, limits=MonitorLimits(torque_limit_nm=(1.0, 1.0, 1.55))).ok


def test_plan_budget_boundary():
    lim = MonitorLimits(alpha_n2m2s=0.12, budget_tolerance=0.1)
    t = [0.0, 0.5, 1.0]
    exact = [[math.sqrt(lim.budget), 0.0, 0.0]] * 3              # J = budget exactly
    assert check_plan(list(JOINTS), t, [list(POSTURE)] * 3, [[0.0] * 3] * 3, exact, lim).ok
    over = [[math.sqrt(lim.budget) * 1.001, 0.0, 0.0]] * 3
    check = check_plan(list(JOINTS), t, [list(POSTURE)] * 3, [[0.0] * 3] * 3, over, lim)
    assert check.reason is Reason.PLAN_OVER_BUDGET and "exceeds alpha (1 + tolerance)" in \
        check.detail


def test_posture_error_wraps_angles():
    assert wrap_angle(2 * math.pi + 0.1) == pytest.approx(0.1)
    assert wrap_angle(-math.pi) == math.pi
    err, i = posture_error((0.0, 1.0, 2.0), (0.0, 1.0 + 2 * math.pi, 2.3))
    assert err == pytest.approx(0.3) and i == 2


# ----------------------------------------------------------------------------- arming
def test_arm_refusals_each_with_its_reason():
    logic, clock = make_logic(joint_state_max_age_s=0.5, posture_tolerance_rad=0.05)
    refused = logic.arm()
    assert refused.reason is Reason.NO_PLAN and logic.state is MonitorState.DISARMED
    assert logic.on_plan(**sine_plan(J=0.2)).reason is Reason.PLAN_OVER_BUDGET
    assert logic.arm().reason is Reason.PLAN_OVER_BUDGET
    assert logic.on_plan(**sine_plan()).ok
    assert logic.arm().reason is Reason.NO_JOINT_STATE
    assert logic.on_joint_state(STATE_NAMES, [POSTURE[0] + 0.06, POSTURE[1], POSTURE[2], 0.5]).ok
    refused = logic.arm()
    assert refused.reason is Reason.POSTURE_MISMATCH and "ankle" in refused.detail
    assert logic.on_joint_state(STATE_NAMES, [POSTURE[0] + 0.04, POSTURE[1], POSTURE[2], 0.5]).ok
    clock.advance(0.6)
    assert logic.arm().reason is Reason.JOINT_STATE_OLD
    assert logic.on_joint_state(STATE_NAMES[::-1], [0.5, POSTURE[2], POSTURE[1],
                                                    POSTURE[0] + 2 * math.pi]).ok
    assert logic.arm().ok and logic.state is MonitorState.ARMED
    assert logic.arm().reason is Reason.ALREADY_ARMED
    assert dict(logic.arm_refused) == {Reason.NO_PLAN: 1, Reason.PLAN_OVER_BUDGET: 1,
                                       Reason.NO_JOINT_STATE: 1, Reason.POSTURE_MISMATCH: 1,
                                       Reason.JOINT_STATE_OLD: 1, Reason.ALREADY_ARMED: 1}


@pytest.mark.parametrize("names, positions, needle", [
    (["ankle", "knee", "hip"], [0.6, -1.2, 0.6], "'rail' appears 0 times"),
    (["ankle", "knee", "hip", "hip", "rail"], [0.6, -1.2, 0.6, 0.6, 0.5], "'hip' appears 2"),
    (STATE_NAMES, [0.6, -1.2, 0.6], "3 positions for 4 names"),
    (STATE_NAMES, [0.6, math.nan, 0.6, 0.5], "position[knee] = nan"),
])
def test_malformed_joint_states_are_counted_and_ignored(names, positions, needle):
    logic, _ = make_logic()
    assert logic.on_plan(**sine_plan()).ok
    action = logic.on_joint_state(names, positions)
    assert action.reason is Reason.JOINT_STATE_MALFORMED and needle in action.detail
    assert logic.rejected[Reason.JOINT_STATE_MALFORMED] == 1
    assert logic.arm().reason is Reason.NO_JOINT_STATE


def test_joint_state_velocity_length_is_checked():
    logic, _ = make_logic()
    action = logic.on_joint_state(STATE_NAMES, [*POSTURE, 0.5], [0.0, 0.0])
    assert action.reason is Reason.JOINT_STATE_MALFORMED and "2 velocities" in action.detail


def test_wrench_must_be_finite():
    logic, _ = make_logic()
    assert logic.on_wrench((1.0, 2.0, 0.0), (0.0, 0.0, 0.0)).ok
    action = logic.on_wrench((1.0, math.nan, 0.0), (0.0, 0.0, 0.0))
    assert action.reason is Reason.WRENCH_MALFORMED and "force.y" in action.detail


# ----------------------------------------------------------------------------- forwarding
def test_commands_are_forwarded_only_while_armed():
    logic, clock = make_logic(alpha_n2m2s=100.0)       # a budget the rule never scales for
    ready(logic)
    assert logic.on_command([1.0, 2.0, 3.0]).reason is Reason.NOT_ARMED
    assert logic.on_command([1.0, 2.0]).reason is Reason.WRONG_LENGTH   # counted, no fault
    assert logic.state is MonitorState.DISARMED
    assert logic.arm().ok
    clock.advance(DT)
    action = logic.on_command([1.0, -2.0, 0.5])
    assert action.ok and action.publish == (1.0, -2.0, 0.5)
    clock.advance(DT)
    action = logic.on_command([11.0, -20.0, 0.5])
    assert action.publish == (10.0, -10.0, 0.5) and action.clamped == 2
    assert logic.commands_clamped == 1 and logic.values_clamped == 2
    disarm = logic.disarm()
    assert disarm.publish == ZERO and logic.state is MonitorState.DISARMED
    assert logic.on_command([1.0, 2.0, 3.0]).reason is Reason.NOT_ARMED
    assert logic.commands_received == 5 and logic.commands_forwarded == 2
    assert dict(logic.rejected) == {Reason.NOT_ARMED: 2, Reason.WRONG_LENGTH: 1}


@pytest.mark.parametrize("data, dims, offset, reason", [
    ([math.nan, 0.0, 0.0], (), 0, Reason.NON_FINITE),
    ([0.0, math.inf, 0.0], (), 0, Reason.NON_FINITE),
    ([0.0, 0.0, -math.inf], (), 0, Reason.NON_FINITE),
    ([0.0, 0.0], (), 0, Reason.WRONG_LENGTH),
    ([0.0, 0.0, 0.0, 0.0], (), 0, Reason.WRONG_LENGTH),
    ([0.0, 0.0, 0.0], (("joints", 4, 4),), 0, Reason.BAD_LAYOUT),
])
def test_bad_command_while_armed_latches_a_fault_and_sends_zeros(data, dims, offset, reason):
    logic, clock = armed()
    clock.advance(DT)
    assert logic.on_command([1.0, 1.0, 1.0]).ok
    clock.advance(DT)
    action = logic.on_command(data, dims, offset)
    assert action.publish == ZERO and action.reason is reason and action.state_changed
    assert logic.state is MonitorState.FAULT and logic.fault.reason is reason
    clock.advance(DT)
    after = logic.on_command([1.0, 1.0, 1.0])
    assert after.publish is None and after.reason is Reason.FAULT_LATCHED
    assert logic.message().startswith(f"FAULT: {reason.value}")
    assert logic.level() == "ERROR"


def _stream(logic, clock, tau, n, dt=DT):
    """n commands tau at spacing dt (the first one dt after now); the actions."""
    out = []
    for _ in range(n):
        clock.advance(dt)
        out.append(logic.on_command(tau))
    return out


def test_a_command_that_would_overspend_in_one_period_is_scaled_to_the_rest():
    # Lockstep limits (held one period, DT): |tau|^2 = 1 N^2 m^2 every DT, budget 10.5 DT.
    # Commands 1-10 fit; the 11th, held DT, would spend 1 DT of the 0.5 DT left: it is
    # scaled by sqrt(0.5), and held its period it spends exactly the rest.
    logic, clock = armed(alpha_n2m2s=10.5 * DT, budget_tolerance=0.0, hold_time_scale=0.0,
                         check_period_s=DT)
    actions = _stream(logic, clock, [1.0, 0.0, 0.0], 11)
    assert all(a.ok for a in actions)
    assert [a.scaled for a in actions] == [False] * 10 + [True]
    assert actions[10].publish[0] == pytest.approx(math.sqrt(0.5), rel=1e-9)
    clock.advance(DT)                                  # its period is over: the check cuts
    assert logic.tick().reason is Reason.BUDGET_EXHAUSTED
    assert logic.budget.used == pytest.approx(10.5 * DT, rel=1e-9)
    assert logic.budget.used <= logic.budget.budget * (1 + 1e-12)
    assert logic.commands_scaled == 1


def test_budget_spent_exactly_refuses_torque_but_not_zeros():
    logic, clock = armed(alpha_n2m2s=10 * DT, budget_tolerance=0.0, hold_time_scale=0.0,
                         check_period_s=DT)
    assert all(a.ok for a in _stream(logic, clock, [0.0, 1.0, 0.0], 10))
    zero = _stream(logic, clock, [0.0, 0.0, 0.0], 1)[0]      # 10 DT == budget: zeros pass
    assert zero.ok and logic.budget.used == 10 * DT and logic.state is MonitorState.ARMED
    torque = _stream(logic, clock, [0.0, 1e-3, 0.0], 1)[0]
    assert torque.reason is Reason.BUDGET_EXHAUSTED and logic.state is MonitorState.FAULT


def test_budget_exhausted_by_a_held_command_is_caught_by_the_check():
    # lockstep limits: a check period at the limit spends 0.3, the budget is 0.05; the rule
    # scales the command, the held command is then cut by the check when it is spent
    lim = dict(alpha_n2m2s=0.05, budget_tolerance=0.0, watchdog_timeout_s=1.0,
               hold_time_scale=0.0, check_period_s=DT)
    logic, clock = armed(**lim)
    clock.advance(DT)
    assert logic.on_command([10.0, 10.0, 10.0]).ok           # 300 N^2 m^2: 0.05 in 1/6000 s
    period = logic.limits.check_period_s
    for _ in range(5):
        clock.advance(period)
        action = logic.tick()
        if not action.ok:
            break
    assert action.reason is Reason.BUDGET_EXHAUSTED and action.publish == ZERO
    assert logic.budget.used <= logic.limits.budget + logic.limits.overshoot_bound


def test_stale_commands_via_the_injected_steady_clock():
    logic, clock = armed(watchdog_timeout_s=0.010)
    clock.advance(DT)
    assert logic.on_command([1.0, 1.0, 1.0]).ok
    t_cmd = clock.t
    clock.t = t_cmd + 0.0099999
    assert logic.tick().ok and logic.state is MonitorState.ARMED        # just inside
    clock.t = t_cmd + 0.010
    action = logic.tick()                                               # a whole timeout
    assert action.reason is Reason.STALE and action.publish == ZERO
    assert logic.stale_after_s == pytest.approx(0.010)
    assert "no valid command for 10 ms" in logic.fault.detail


def test_a_late_command_is_stale_even_before_the_check_runs():
    logic, clock = armed()
    clock.advance(DT)
    assert logic.on_command([1.0, 1.0, 1.0]).ok
    clock.advance(0.02)
    action = logic.on_command([1.0, 1.0, 1.0])
    assert action.reason is Reason.STALE and action.publish == ZERO
    assert logic.commands_forwarded == 1 and logic.rejected[Reason.STALE] == 1


def test_malformed_commands_do_not_feed_the_watchdog():
    logic, clock = armed(watchdog_timeout_s=0.010)
    clock.advance(DT)
    assert logic.on_command([1.0, 1.0, 1.0]).ok
    logic.disarm()
    assert logic.arm().ok
    assert logic.budget.used == 0.0                   # a new arm starts a new budget
    clock.advance(0.5)
    assert logic.tick().ok                            # no first command yet: arm timeout 1 s
    clock.advance(0.5001)
    action = logic.tick()
    assert action.reason is Reason.NO_COMMAND_AFTER_ARM and action.publish == ZERO


def test_watchdog_is_on_the_steady_clock_and_budget_on_the_budget_clock():
    steady, sim = FakeClock(5.0), FakeClock(0.0)
    logic = MonitorLogic(MonitorLimits(alpha_n2m2s=1.0, budget_tolerance=0.0),
                         steady_clock=steady, budget_clock=sim)
    ready(logic)
    assert logic.arm().ok
    steady.advance(DT)
    assert logic.on_command([1.0, 0.0, 0.0]).ok
    sim.advance(0.5)                                  # sim time runs, steady does not
    assert logic.tick().ok and logic.budget.used == pytest.approx(0.5)
    sim.advance(-0.4)                                 # sim reset: counted, nothing charged
    assert logic.tick().ok and logic.budget.clock_jumps == 1
    steady.advance(0.011)                             # steady runs, sim does not
    assert logic.tick().reason is Reason.STALE
    assert logic.budget.used == pytest.approx(0.5)


def test_estop_latches_until_the_next_successful_arm():
    logic, clock = armed()
    clock.advance(DT)
    assert logic.on_command([1.0, 1.0, 1.0]).ok
    action = logic.estop()
    assert action.reason is Reason.ESTOP and action.publish == ZERO
    assert logic.state is MonitorState.FAULT
    assert logic.on_command([1.0, 1.0, 1.0]).reason is Reason.FAULT_LATCHED
    disarm = logic.disarm()
    assert disarm.publish == ZERO and logic.state is MonitorState.FAULT
    assert "fault still latched" in disarm.detail
    again = logic.estop()                                         # a second e-stop: still latched
    assert again.publish == ZERO and logic.fault.reason is Reason.ESTOP
    # Re-arm fails while a check fails (posture moved) and the fault stays.
    assert logic.on_joint_state(STATE_NAMES, [POSTURE[0], POSTURE[1] + 0.3, POSTURE[2], 0.5]).ok
    assert logic.arm().reason is Reason.POSTURE_MISMATCH and logic.state is MonitorState.FAULT
    assert logic.on_joint_state(STATE_NAMES, [*POSTURE, 0.5]).ok
    rearm = logic.arm()
    assert rearm.ok and "cleared fault: e-stop" in rearm.detail
    assert logic.state is MonitorState.ARMED and logic.fault is None
    assert [f.reason for f in logic.fault_history] == [Reason.ESTOP]
    assert logic.faults[Reason.ESTOP] == 2


def test_estop_while_disarmed_latches_too():
    logic, _ = make_logic()
    ready(logic)
    assert logic.estop().publish == ZERO and logic.state is MonitorState.FAULT
    assert logic.arm().ok


def test_status_values_level_message_and_summary():
    logic, clock = armed(hold_time_scale=0.0)
    clock.advance(DT)
    logic.on_command([20.0, 0.0, 0.0])
    clock.advance(DT)
    logic.on_command([math.nan, 0.0, 0.0])
    values = logic.status_values()
    assert values["state"] == "FAULT" and values["fault_reason"] == "non-finite"
    assert values["budget_used_n2m2s"] == pytest.approx(100.0 * DT)
    assert values["budget_left_n2m2s"] == pytest.approx(0.132 - 100.0 * DT)
    assert values["rejected.non-finite"] == 1 and values["commands_clamped"] == 1
    assert values["faults.non-finite"] == 1 and values["torque_limit_nm"] == [10.0] * 3
    assert values["plan"] == "ok" and values["posture_error_rad"] == 0.0
    summary = logic.summary()
    assert summary["J_applied"] == pytest.approx(100.0 * DT)
    assert summary["faults"] == ["non-finite: tau_ankle = nan"]
    fresh, _ = make_logic()
    assert fresh.level() == "WARN" and fresh.message() == "DISARMED: not ready (no plan)"
    ready(fresh)
    assert fresh.level() == "OK" and fresh.message() == "DISARMED: ready to arm"


def test_takeoff_observer_feeds_the_core_detector():
    # A leg moving off the wall at a constant rail speed after an impulse: samples at
    # 1 kHz, contact at t = 1 ms (f_N > 0), free from t = 2 ms on.
    obs = TakeoffObserver()
    obs.set_prediction(1.5)
    pos = [0.6, -1.2, 0.6, 0.5]
    for k, (v_rail, f_n) in enumerate([(0.0, 0.0), (0.0, 50.0), (0.8, 0.0), (0.8, 0.0)]):
        t = 1e-3 * k
        obs.on_joint_state(t, pos, [0.0, 0.0, 0.0, v_rail])
        obs.on_wrench(t, 0.0, f_n)
    report = obs.report()
    assert report.predicted_velocity_mps == 1.5 and report.in_contact is False
    assert report.n_joint_states == 4 and report.n_wrenches == 4
    # All links translate with the rail: dG_y/dt equals the rail speed.
    assert report.realised_velocity_mps == pytest.approx(0.8, rel=1e-12)
    assert report.takeoff_time_s == pytest.approx(2e-3)
    obs.reset()
    assert obs.report().n_joint_states == 0 and obs.report().realised_velocity_mps is None
    assert obs.report().predicted_velocity_mps == 1.5
    with pytest.raises(ValueError, match="velocity_mps"):
        obs.set_prediction(math.nan)


# ----------------------------------------------------------------------------- properties
LIMITS = MonitorLimits(alpha_n2m2s=0.02, budget_tolerance=0.1, torque_limit_nm=(4.0, 3.0, 2.0),
                       watchdog_timeout_s=0.010, check_period_s=0.001)

_values = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(min_value=-6.0, max_value=6.0),
    st.sampled_from([0.0, -0.0, 1e308, -1e308, 4.0, -4.0, 2.0000001]))
_payload = st.one_of(
    st.lists(st.floats(min_value=-6.0, max_value=6.0), min_size=3, max_size=3),
    st.lists(_values, min_size=3, max_size=3),
    st.lists(_values, min_size=0, max_size=6))
_event = st.one_of(
    st.tuples(st.just("cmd"), st.floats(min_value=0.0, max_value=0.004), _payload),
    st.tuples(st.just("cmd"), st.floats(min_value=0.0, max_value=0.004),
              st.lists(st.floats(min_value=-6.0, max_value=6.0), min_size=3, max_size=3)),
    st.tuples(st.just("gap"), st.floats(min_value=0.0, max_value=0.03), st.none()),
    st.tuples(st.sampled_from(["arm", "disarm", "estop"]), st.just(0.0), st.none()))


def _run_stream(events):
    """Drive a monitor with a random stream; ticks every check period as the node does.

    Returns the logic and, per armed episode, the integral of sum tau^2 dt of what was
    published (zero-order hold from each publish), computed independently of the logic.
    """
    clock = FakeClock(0.0)
    logic = MonitorLogic(LIMITS, steady_clock=clock)
    ready(logic, sine_plan(J=0.01, t_f=0.1))
    published: list[tuple[float, tuple[float, float, float]]] = []
    episodes: list[float] = []
    held, t_held = 0.0, 0.0
    period = LIMITS.check_period_s
    next_tick = period

    def charge(t):
        nonlocal t_held
        if episodes:
            episodes[-1] += held * (t - t_held)
        t_held = t

    def apply(action):
        nonlocal held
        if action.publish is not None:
            charge(clock.t)
            published.append((clock.t, action.publish))
            held = sum(v * v for v in action.publish)

    def run_until(t_end):
        nonlocal next_tick
        while next_tick <= t_end:
            clock.t = next_tick
            apply(logic.tick())
            next_tick += period
        clock.t = t_end

    assert logic.arm().ok
    episodes.append(0.0)
    for kind, gap, payload in events:
        run_until(clock.t + gap)
        if kind == "cmd":
            apply(logic.on_command(payload))
        elif kind == "arm":
            logic.on_joint_state(STATE_NAMES, [*POSTURE, 0.5])
            if logic.arm().ok:
                charge(clock.t)
                episodes.append(0.0)
        elif kind == "disarm":
            apply(logic.disarm())
        elif kind == "estop":
            apply(logic.estop())
        charge(clock.t)
    apply(logic.tick())                     # a last check at the end time: both accounts agree
    return logic, published, episodes


@settings(max_examples=300, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(_event, min_size=1, max_size=120))
def test_random_streams_never_exceed_budget_or_limits(events):
    logic, published, episodes = _run_stream(events)
    bound = LIMITS.budget + LIMITS.check_period_s * LIMITS.max_power
    for integral in episodes:
        assert integral <= bound * (1 + 1e-12)
    for _, tau in published:
        assert all(math.isfinite(v) for v in tau)
        assert all(abs(v) <= lim for v, lim in zip(tau, LIMITS.torque_limit_nm))
    # The logic's own account matches the independent one for the current episode.
    assert logic.budget.used == pytest.approx(episodes[-1], rel=1e-9, abs=1e-15)
    # Every command was forwarded or rejected with a reason, exactly once.
    assert logic.commands_received == logic.commands_forwarded + sum(logic.rejected.values())


@settings(max_examples=60, deadline=None, derandomize=True)
@given(st.lists(st.lists(st.floats(min_value=-4.0, max_value=4.0), min_size=3, max_size=3),
                min_size=50, max_size=400),
       st.floats(min_value=1e-4, max_value=1e-3))
def test_full_power_streams_stop_within_one_period_of_the_budget(stream, spacing):
    # Valid streams only, commands faster than the check period: the budget is what stops
    # them, and the overshoot stays within one check period at full limit.
    logic, published, episodes = _run_stream([("cmd", spacing, tau) for tau in stream])
    assert episodes[0] <= LIMITS.budget + LIMITS.check_period_s * LIMITS.max_power
    if logic.state is MonitorState.FAULT:
        assert logic.fault.reason is Reason.BUDGET_EXHAUSTED
        assert episodes[0] > LIMITS.budget * (1 - 1e-12)
