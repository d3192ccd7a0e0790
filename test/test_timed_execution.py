"""Timed execution at the actuator side and the monitor's scheduler-free budget rule, with
injected clocks (no rclpy): kick_ros.actuator.TimedTorqueExecutor, MonitorLogic.execute,
and the forwarding rule of kick_ros.safety.budget_integrator."""
from __future__ import annotations

import math

import numpy as np
import pytest

from kick_ros.actuator import ExecutionState, HeldProfile, ProfileError, TimedTorqueExecutor
from kick_ros.safety import MonitorLimits, MonitorLogic, MonitorState, Reason, ZERO
from test_monitor_logic import POSTURE, STATE_NAMES, FakeClock, ready, sine_plan

DT = 0.001   # s, the actuator's period

#: Three held periods, then zero.
EFFORTS = np.array([[1.0, -2.0, 0.5], [3.0, 0.0, -1.0], [0.0, 4.0, 2.0], [0.0, 0.0, 0.0]])
TIMES = np.arange(4) * DT


def profile(start: float = 0.0) -> HeldProfile:
    return HeldProfile(start, TIMES, EFFORTS)


# ----------------------------------------------------------------------------- the profile
def test_profile_J_is_the_held_integral_and_bad_profiles_are_refused():
    p = profile()
    assert p.J == pytest.approx(np.sum(EFFORTS[:3] ** 2) * DT, rel=1e-15)
    assert p.end_s == pytest.approx(3 * DT) and p.peak_nm == (3.0, 4.0, 2.0)
    for times, efforts in ((TIMES[::-1], EFFORTS), (TIMES[:1], EFFORTS[:1]),
                           (TIMES, EFFORTS[:, :2]), (TIMES - 1.0, EFFORTS),
                           (TIMES, np.where(EFFORTS == 4.0, math.nan, EFFORTS))):
        with pytest.raises(ProfileError):
            HeldProfile(0.0, times, efforts)


def test_mean_over_misaligned_periods_keeps_the_impulse_and_never_spends_more():
    p = profile(start=0.25 * DT)
    edges = np.arange(0, 6) * 0.7 * DT
    means = np.array([p.mean(a, b) for a, b in zip(edges[:-1], edges[1:])])
    impulse = np.sum(means * 0.7 * DT, axis=0)
    assert impulse == pytest.approx(np.sum(EFFORTS[:3] * DT, axis=0), abs=1e-15)
    assert np.sum(means ** 2) * 0.7 * DT <= p.J * (1 + 1e-12)          # Jensen


# ----------------------------------------------------------------------------- the executor
def test_on_time_each_period_gets_its_effort_then_zero():
    ex = TimedTorqueExecutor(heartbeat_timeout_s=0.05)
    assert ex.torque(0.0, DT) is None                                   # idle: caller's command
    ex.load(profile(), now_s=10.0)
    got = [ex.torque(k * DT, (k + 1) * DT) for k in range(5)]
    assert got[:3] == [pytest.approx(tuple(e)) for e in EFFORTS[:3]]
    assert got[3:] == [ZERO, ZERO] and ex.state is ExecutionState.DONE
    assert ex.periods_applied == 3 and ex.skipped_s == 0.0


def test_a_plan_in_the_future_waits_with_zero_torque():
    ex = TimedTorqueExecutor(heartbeat_timeout_s=0.0)
    ex.load(profile(start=2 * DT), now_s=0.0)
    assert [ex.torque(k * DT, (k + 1) * DT) for k in range(3)] == [ZERO, ZERO,
                                                                     pytest.approx((1.0, -2.0, 0.5))]


def test_a_late_message_does_not_shift_a_torque_in_time():
    # The plan starts at 0 but reaches the actuator during period 2: periods 0 and 1 are
    # lost (counted), period 2 gets the plan's period-2 effort, not period 0's.
    on_time, late = TimedTorqueExecutor(heartbeat_timeout_s=0.0), \
        TimedTorqueExecutor(heartbeat_timeout_s=0.0)
    on_time.load(profile(), now_s=0.0)
    ref = [on_time.torque(k * DT, (k + 1) * DT) for k in range(4)]
    late.load(profile(), now_s=0.0)
    assert late.torque(2 * DT, 3 * DT) == ref[2] == pytest.approx(tuple(EFFORTS[2]))
    assert late.torque(3 * DT, 4 * DT) == ZERO
    assert late.skipped_s == pytest.approx(2 * DT) and late.periods_applied == 1


def test_a_plan_that_comes_after_its_end_is_zero_and_counts_its_length_skipped():
    ex = TimedTorqueExecutor(heartbeat_timeout_s=0.0)
    ex.load(profile(), now_s=0.0)
    assert ex.torque(10 * DT, 11 * DT) == ZERO and ex.state is ExecutionState.DONE
    assert ex.skipped_s == pytest.approx(3 * DT) and ex.periods_applied == 0


def test_cancel_and_a_direct_command():
    ex = TimedTorqueExecutor(heartbeat_timeout_s=0.0)
    ex.load(profile(), now_s=0.0)
    ex.torque(0.0, DT)
    assert ex.cancel("stop") and ex.torque(DT, 2 * DT) == ZERO
    assert ex.state is ExecutionState.CANCELLED and not ex.cancel("again")
    ex.release()                                       # a command takes over
    assert ex.torque(2 * DT, 3 * DT) is None and ex.cancels == 1
    ex.load(profile(start=3 * DT), now_s=0.0)
    ex.release()                                       # cancels a running plan too
    assert ex.cancels == 2 and ex.torque(3 * DT, 4 * DT) is None


def test_the_actuator_drops_to_zero_when_the_heartbeat_goes_stale():
    ex = TimedTorqueExecutor(heartbeat_timeout_s=0.05)
    ex.load(profile(), now_s=0.0)
    assert not ex.check(0.05)                          # exactly the timeout: still alive
    ex.heartbeat(0.04)
    assert not ex.check(0.0899)
    assert ex.check(0.0901) and ex.state is ExecutionState.CANCELLED
    assert ex.heartbeat_timeouts == 1 and "heartbeat" in ex.cancel_reason
    assert ex.torque(0.0, DT) == ZERO and not ex.check(2.0)             # once
    done = TimedTorqueExecutor(heartbeat_timeout_s=0.05)
    done.load(profile(), now_s=0.0)
    for k in range(4):
        done.torque(k * DT, (k + 1) * DT)
    assert not done.check(10.0)                        # a finished plan has nothing to stop


# ----------------------------------------------------------------------------- the monitor
def _armed_for_timed(clock, **limits):
    logic = MonitorLogic(MonitorLimits(**limits), steady_clock=clock)
    ready(logic, sine_plan(J=0.005))
    return logic


def test_execute_approves_the_exact_held_J_and_counts_it_spent():
    clock = FakeClock()
    logic = _armed_for_timed(clock)
    assert logic.execute(0.0).reason is Reason.NO_TRAJECTORY
    assert logic.on_trajectory_request(TIMES, EFFORTS).ok
    action = logic.execute(5.0)
    assert action.ok and logic.state is MonitorState.ARMED
    assert action.trajectory.start_s == 5.0 and action.trajectory.J == profile().J
    assert logic.budget.used == profile().J
    req = logic.on_command([1.0, 0.0, 0.0])            # no stream while the plan runs
    assert req.reason is Reason.TIMED_RUNNING and req.publish is None
    assert logic.state is MonitorState.ARMED
    # the applied torque is counted from the feedback (efforts over the period before)
    for k in range(1, 5):
        clock.advance(DT)
        logic.on_joint_state(STATE_NAMES, [*POSTURE, 0.5], efforts=[*EFFORTS[k - 1], 0.0],
                             stamp_s=5.0 + k * DT)
    assert logic.applied_J == pytest.approx(np.sum(EFFORTS[1:3] ** 2) * DT, rel=1e-12)
    assert logic.execution_done and logic.tick().ok


def test_a_timed_plan_over_the_budget_or_the_limits_is_refused():
    clock = FakeClock()
    logic = _armed_for_timed(clock, alpha_n2m2s=0.01, budget_tolerance=0.0)
    assert logic.on_trajectory_request(TIMES, EFFORTS).ok              # J = 0.0385
    refused = logic.execute(0.0)
    assert refused.reason is Reason.TRAJECTORY_OVER_BUDGET and logic.state is MonitorState.DISARMED
    assert logic.on_trajectory_request(TIMES, 5 * EFFORTS).reason is Reason.TRAJECTORY_OVER_LIMIT
    assert logic.on_trajectory_request(TIMES[::-1], EFFORTS).reason is \
        Reason.TRAJECTORY_MALFORMED
    assert logic.execute(0.0).reason is Reason.NO_TRAJECTORY


def test_silent_feedback_during_a_timed_plan_stops_it():
    clock = FakeClock()
    logic = _armed_for_timed(clock, feedback_timeout_s=0.2)
    logic.on_trajectory_request(TIMES, EFFORTS)
    assert logic.execute(0.0).ok
    clock.advance(0.19)
    assert logic.tick().ok                             # the request watchdog is not asked
    clock.advance(0.011)
    assert logic.tick().ok                             # stale once: maybe the monitor's stall
    logic.on_joint_state(STATE_NAMES, [*POSTURE, 0.5])  # what waited meanwhile clears it
    clock.advance(0.19)
    assert logic.tick().ok
    clock.advance(0.011)
    assert logic.tick().ok and logic.state is MonitorState.ARMED
    clock.advance(0.001)                               # stale on two checks in a row: stop
    action = logic.tick()
    assert action.reason is Reason.FEEDBACK_STALE and action.publish == ZERO
    assert logic.state is MonitorState.FAULT


# ------------------------------------------------------------ the scheduler-free budget rule
def test_a_check_5_ms_late_at_the_torque_limit_stays_within_the_budget():
    """Real-time limits (watchdog 10 ms, the actuators' timeout 50 ms, checks every 1 ms),
    the budget clock = the steady clock. A stream at the torque limit (10 N m on each joint,
    300 N^2 m^2: the budget would last 0.44 ms), then silence, with every check 5 ms late.
    The monitor scales each command so that, held for the whole horizon, it fits in what is
    left; the applied integral, accounted here independently as the actuators hold each
    forwarded value, stays within the budget plus round-off, also if the monitor's zeros
    were lost and only the actuators' own timeout stopped the torque."""
    clock = FakeClock(0.0)
    lim = MonitorLimits()
    logic = MonitorLogic(lim, steady_clock=clock)
    ready(logic, sine_plan(J=0.1))
    assert logic.arm().ok
    forwarded: list[tuple[float, tuple[float, float, float]]] = []
    for _ in range(30):                                # 30 ms of requests at the limit
        clock.advance(DT)
        action = logic.on_command([50.0, -50.0, 50.0])
        assert action.ok and action.scaled
        forwarded.append((clock.t, action.publish))
    t_last = clock.t
    while logic.state is MonitorState.ARMED:           # checks every 6 ms: each 5 ms late
        clock.advance(0.006)
        action = logic.tick()
        if action.publish is not None:
            forwarded.append((clock.t, action.publish))
    assert logic.fault.reason is Reason.STALE and forwarded[-1][1] == ZERO

    def applied(values: list[tuple[float, tuple[float, float, float]]]) -> float:
        return sum(sum(v * v for v in tau) * (t1 - t0)
                   for (t0, tau), (t1, _) in zip(values, values[1:]))

    budget = lim.budget
    assert applied(forwarded) <= budget * (1 + 1e-12)
    # the zeros lost: the last command stays on until the actuators' own 50 ms timeout
    cut_by_actuator = [*forwarded[:30], (t_last + lim.actuator_timeout_s, ZERO)]
    assert applied(cut_by_actuator) <= budget * (1 + 1e-12)
    # what the old rule (clamp only, cut when spent) would have allowed here: far above
    assert 300.0 * (0.4 * 1e-3 + 0.006) > 10 * budget
