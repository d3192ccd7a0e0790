"""Take-off detection from samples (kick_ros.core.takeoff_detector) and the zero-order-hold stream
(kick_ros.core.zoh), checked against the simulator's exact events and against physics."""
from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import IMPACT_PLANS, PUSH_PLANS
from kick_ros.cli.simulate import default_plan_path
from kick_ros.core.errors import PlanError, SimulationError
from kick_ros.core.params import RobotParams
from kick_ros.core.plan import load_plan
from kick_ros.core.simulate import LegStepper, simulate
from kick_ros.core.takeoff_detector import (TakeoffDetector, cog_velocity_from_joints, detect_takeoff,
                                   detect_takeoff_trajectory)
from kick_ros.core.model import precompute
from kick_ros.core.zoh import period_mean_torques, simulate_zoh, stream_J, stream_periods

RATE = 1000.0
ALL_PLANS = [load_plan(default_plan_path())] + IMPACT_PLANS + PUSH_PLANS
IDS = ["default"] + [f"impact{i}" for i in range(len(IMPACT_PLANS))] + \
    [f"push{i}" for i in range(len(PUSH_PLANS))]


@pytest.fixture(scope="module")
def sampled():
    """Each plan's exact result and its trajectory sampled at 1 kHz."""
    return [(plan, simulate(plan), simulate(plan, sample_rate_hz=RATE).trajectory)
            for plan in ALL_PLANS]


@pytest.mark.parametrize("i", range(len(ALL_PLANS)), ids=IDS)
def test_takeoff_within_one_sample_and_velocity(sampled, i):
    plan, exact, traj = sampled[i]
    assert exact.takeoff
    est = detect_takeoff_trajectory(traj)
    assert est is not None
    # the first free sample after contact: at or after the true take-off, within one period
    assert exact.takeoff_time <= est.takeoff_time < exact.takeoff_time + 1.0 / RATE
    assert est.last_contact_time < exact.takeoff_time
    assert est.velocity == pytest.approx(exact.takeoff_velocity, rel=1e-3)
    # impulse-momentum: the normal impulse seen equals M v (the leg starts at rest)
    assert est.impulse == pytest.approx(RobotParams().total_mass * exact.takeoff_velocity,
                                        rel=1e-6)
    assert exact.impulse == pytest.approx(est.impulse, rel=1e-6)


def test_impact_contact_falls_between_samples(sampled):
    """The default impact kick's contact (~0.3 ms) has no 1 kHz sample with f_N > 0: only
    the momentum rule sees it, and it still finds the take-off."""
    plan, exact, traj = sampled[0]
    assert exact.takeoff_time - exact.contact_start < 1.0 / RATE
    assert not np.any(traj.f_N > 0.0)
    est = detect_takeoff_trajectory(traj)
    assert est is not None and est.peak_normal_force == 0.0
    assert est.velocity == pytest.approx(exact.takeoff_velocity, rel=1e-3)


@pytest.mark.parametrize("i", [3, 4], ids=["push0-force", "push1-force"])
def test_push_contact_is_seen_in_force_samples(sampled, i):
    plan, exact, traj = sampled[i + 1]
    est = detect_takeoff_trajectory(traj)
    assert est.peak_normal_force > 0.0
    assert est.contact_start <= 2.0 / RATE  # the push presses from the start


@pytest.mark.parametrize("i", range(len(ALL_PLANS)), ids=IDS)
def test_without_forces_within_one_sample(sampled, i):
    plan, exact, traj = sampled[i]
    est = detect_takeoff_trajectory(traj, use_force=False)
    assert est is not None
    assert abs(est.takeoff_time - exact.takeoff_time) < 1.0 / RATE
    assert est.velocity == pytest.approx(exact.takeoff_velocity, rel=1e-3)


def test_live_pairing_any_order_and_duplicates(sampled):
    """Joint states and wrenches arriving separately, in either order per stamp, with the
    t = 0 state repeated (the simulator's hold) give the offline result."""
    plan, exact, traj = sampled[4]
    offline = detect_takeoff_trajectory(traj)
    det = TakeoffDetector()
    rng = np.random.default_rng(7)
    pos = np.column_stack([traj.theta, traj.y4])
    vel = np.column_stack([traj.dtheta, traj.dy4])
    for _ in range(3):
        det.add_joint_state(0.0, pos[0], vel[0])
        det.add_wrench(0.0, traj.f_T[0], traj.f_N[0])
    for k in range(1, traj.t.size):
        if rng.random() < 0.5:
            det.add_joint_state(traj.t[k], pos[k], vel[k])
            det.add_wrench(traj.t[k], traj.f_T[k], traj.f_N[k])
        else:
            det.add_wrench(traj.t[k], traj.f_T[k], traj.f_N[k])
            det.add_joint_state(traj.t[k], pos[k], vel[k])
    assert det.result == offline
    assert det.n_ignored == 2


def test_no_contact_no_takeoff():
    """A leg at rest, then one moving without touching the wall: no take-off."""
    n = 50
    t = np.arange(n) / RATE
    pos = np.tile([0.6, -1.2, 0.6, 0.5], (n, 1))
    assert detect_takeoff(t, pos, np.zeros((n, 4)), np.zeros(n)) is None
    step = LegStepper(phi0=[1.2, -0.6, 0.6])
    det = TakeoffDetector()
    for k in range(40):  # pulls the foot away from the wall: never touches it
        th, rail = step.joint_positions()
        dth, drail = step.joint_velocities()
        det.add_sample(k / RATE, [*th, rail], [*dth, drail], step.toe_force[1])
        step.advance(1.0 / RATE, [0.5, 0.0, 0.0])
    assert step.contacts == 0
    assert det.result is None and not det.contact_seen


def test_cog_velocity_from_joints_matches_stepper():
    step = LegStepper(phi0=[1.0, -0.4, 0.3])
    step.advance(0.02, [0.8, -0.3, 0.2])
    th, rail = step.joint_positions()
    dth, drail = step.joint_velocities()
    v = cog_velocity_from_joints(precompute(RobotParams()), [*th, rail], [*dth, drail])
    assert v == pytest.approx(step.cog_velocity_y, rel=1e-12, abs=1e-15)


@pytest.mark.parametrize("i", range(len(ALL_PLANS)), ids=IDS)
def test_a_force_that_may_lag_gives_the_same_takeoff_on_aligned_samples(sampled, i):
    """The confirmation by the next interval changes nothing where the force is the joint
    state's own (the simulator's samples): free flight has no momentum change."""
    _plan, _exact, traj = sampled[i]
    plain = detect_takeoff_trajectory(traj)
    confirmed = detect_takeoff_trajectory(traj, force_may_lag=True)
    # the same take-off, decided one sample later; its velocity is the confirming sample's,
    # the same to the integrator's conservation of free-flight momentum (~1e-9)
    assert confirmed is not None
    a, b = confirmed.to_json_dict(), plain.to_json_dict()
    assert {k: v for k, v in a.items() if k not in ("velocity", "impulse")} == {
        **{k: v for k, v in b.items() if k not in ("velocity", "impulse")},
        "n_samples": plain.n_samples + 1}
    assert a["velocity"] == pytest.approx(b["velocity"], rel=1e-8, abs=1e-10)
    assert a["impulse"] == pytest.approx(b["impulse"], rel=1e-8, abs=1e-9)
    assert TakeoffDetector(force_may_lag=True).force_may_lag


def test_through_motors_a_mixed_state_after_an_impact_is_not_the_takeoff_velocity():
    """The emulated rig once gave, 1.8 ms after an impact's peak, a joint state whose dG_y/dt
    was 1.539 m/s (drivers' replies from before and after the impact's end in one state)
    and 1.6023 m/s at every later one: a change of 4.98 kg x 0.063 m/s = 0.32 N s, under the
    0.384 N s threshold of a leg seen through those motors. The take-off is that state's
    time; its velocity the confirming state's, the leg's."""
    det = TakeoffDetector(impulse_threshold_ns=0.384, force_may_lag=True)
    samples = [(0.0870, 0.00022, 0.0), (0.0881, 0.00084, 0.0), (0.0889, 0.40265, 1127.6),
               (0.0897, 0.44892, 1127.6), (0.0907, 1.53896, 0.0), (0.0918, 1.60229, 0.0),
               (0.0927, 1.60229, 0.0), (0.0937, 1.60230, 0.0)]
    for t, v, f in samples:
        det.add_velocity_sample(t, v, f)
    r = det.result
    assert r is not None
    assert r.takeoff_time == pytest.approx(0.0907) and r.velocity == 1.60229
    assert r.peak_normal_force == pytest.approx(1127.6)


def test_bad_inputs():
    with pytest.raises(SimulationError, match="impulse_threshold_ns"):
        TakeoffDetector(impulse_threshold_ns=-1.0)
    with pytest.raises(SimulationError, match="force_may_lag: expected true or false"):
        TakeoffDetector(force_may_lag="yes")
    with pytest.raises(SimulationError, match="positions/velocities"):
        detect_takeoff(np.zeros(3), np.zeros((3, 3)), np.zeros((3, 4)), None)
    with pytest.raises(PlanError, match="rate_hz"):
        period_mean_torques(ALL_PLANS[0], 0.0)


# ------------------------------------------------------------------ zero-order hold
@pytest.mark.parametrize("i", range(len(ALL_PLANS)), ids=IDS)
def test_period_means_are_exact_integrals(i):
    plan = ALL_PLANS[i]
    tau = period_mean_torques(plan, RATE)
    assert tau.shape == (stream_periods(plan, RATE), 3)
    assert stream_periods(plan, RATE) == math.ceil(plan.t_f * RATE - 1e-9)
    for k in (0, tau.shape[0] // 2, tau.shape[0] - 1):
        ts = np.linspace(k / RATE, (k + 1) / RATE, 4001)
        ref = np.trapezoid(plan.torque(ts), ts, axis=0) * RATE
        np.testing.assert_allclose(tau[k], ref, atol=1e-6)
    # Cauchy-Schwarz: the held stream never uses more than the plan; it converges to it
    assert stream_J(tau, RATE) <= plan.J
    fine = 100 * RATE
    assert stream_J(period_mean_torques(plan, fine), fine) == pytest.approx(plan.J, rel=1e-5)
    # the torque impulse of each joint is kept exactly
    ts = np.linspace(0.0, plan.t_f, 200001)
    np.testing.assert_allclose(tau.sum(axis=0) / RATE,
                               np.trapezoid(plan.torque(ts), ts, axis=0), atol=1e-8)


@pytest.mark.parametrize("i", range(len(ALL_PLANS)), ids=IDS)
def test_zoh_kick_converges_to_the_plan(sampled, i):
    plan, exact, _ = sampled[i]
    errors = []
    for rate in (1000.0, 4000.0):
        kick = simulate_zoh(plan, rate_hz=rate)
        assert kick.takeoff is not None
        errors.append(abs(kick.takeoff_velocity / exact.takeoff_velocity - 1.0))
    assert errors[0] < 0.02          # the 2 % at 1 kHz
    assert errors[1] < max(errors[0] / 4.0, 2e-5)  # second order in the period
