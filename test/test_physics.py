"""Physics checks of the fast simulator by physics: conservation laws, the work-energy
theorem, impulse and momentum, friction's sign, and event detection on a graze.

Tolerances: the integrator runs at rtol 1e-8 by default; energies of ~5 J accumulate
per-step errors of ~1e-8 relative over a few hundred steps, so energy balances are held to
1e-6 J (2e-7 relative) unless a test tightens the tolerances itself.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad

from kick_ros.core import model
from kick_ros.core.params import RobotParams
from kick_ros.core.simulate import precompute, simulate, simulate_state

from conftest import IMPACT_PLANS, PUSH_PLANS, random_plans

P = RobotParams()


def _gap(params, traj):
    return traj.y4 - (params.l[:3] * np.cos(traj.phi)).sum(axis=1)


def _free_state(y_offset=0.05, rates=(0.4, 12.0, -7.0, 5.0)):
    x = np.zeros(8)
    x[1:4] = [1.0, -0.5, 0.4]
    x[0] = float(np.sum(P.l[:3] * np.cos(x[1:4]))) + y_offset
    x[4:8] = rates
    return x


def test_kinetic_energy_constant_without_torque_or_contact():
    stats, tr = simulate_state(_free_state(y_offset=2.0), 0.2, sample_rate_hz=2000)
    assert stats["n_contacts"] == 0
    T = tr.kinetic_energy
    assert T[0] > 1.0
    assert np.max(np.abs(T - T[0])) / T[0] < 1e-8


def test_work_energy_theorem_with_torques():
    # constant torques in free flight: T(t) - T(0) equals the motors' work
    stats, tr = simulate_state(_free_state(y_offset=2.0), 0.1, tau=(0.8, -0.5, 0.3),
                               sample_rate_hz=2000)
    assert stats["n_contacts"] == 0
    dT = tr.kinetic_energy - tr.kinetic_energy[0]
    assert np.max(np.abs(tr.W_tau)) > 1.0
    assert np.max(np.abs(dT - tr.W_tau)) < 1e-6


@pytest.mark.parametrize("plan", IMPACT_PLANS + PUSH_PLANS)
def test_energy_conserved_through_elastic_impact_without_friction(plan):
    params = P.replace(friction_coefficient=0.0)
    r = simulate(plan, params, sample_rate_hz=20000)
    tr = r.trajectory
    assert r.takeoff
    U = 0.5 * params.contact_stiffness_n_per_m * np.minimum(_gap(params, tr), 0.0) ** 2
    E = tr.kinetic_energy + U - tr.W_tau
    assert r.peak_normal_force > 10.0  # the wall did push
    assert np.max(np.abs(E - E[0])) < 1e-6
    assert np.all(tr.W_fric == 0.0)


@pytest.mark.parametrize("mu", [0.1, 0.5])
def test_friction_never_does_positive_work(mu):
    params = P.replace(friction_coefficient=mu)
    sliding_seen = 0
    for plan in IMPACT_PLANS + PUSH_PLANS + random_plans(8, seed=3):
        r = simulate(plan, params, sample_rate_hz=20000)
        W = r.trajectory.W_fric
        # integration noise of the quadrature of f_T * slip while stuck is ~1e-12 J
        assert np.all(np.diff(W) <= 1e-10), "friction work increased"
        U = 0.5 * params.contact_stiffness_n_per_m * np.minimum(_gap(params, r.trajectory), 0) ** 2
        E = r.trajectory.kinetic_energy + U - r.trajectory.W_tau - W
        assert np.max(np.abs(E - E[0])) < 1e-6  # the full balance, friction included
        sliding_seen += W[-1] < -1e-6
    assert sliding_seen >= 3


@pytest.mark.parametrize("plan", IMPACT_PLANS + PUSH_PLANS)
def test_y_momentum_constant_after_takeoff_and_equal_to_impulse(plan):
    r = simulate(plan, sample_rate_hz=20000)
    assert r.takeoff and r.takeoff_velocity > 0
    tr = r.trajectory
    after = (tr.t > r.takeoff_time) & ~np.cumsum(tr.in_contact & (tr.t > r.takeoff_time)).astype(bool)
    assert after.sum() > 10
    # samples come from the 4th-order dense output: 1e-8 m/s is well inside its error
    assert np.max(np.abs(tr.dG_y[after] - r.takeoff_velocity)) < 1e-8
    # int f_N dt is a quadrature state outside the error control: 1e-8 relative
    assert r.impulse == pytest.approx(P.total_mass * r.takeoff_velocity, rel=1e-8)


def test_y_momentum_constant_with_torques_while_free():
    # the torques are internal and the rail takes only x forces and moments
    # at rtol 1e-12 the samples (dense output between steps) are good to ~1e-10 m/s
    stats, tr = simulate_state(_free_state(y_offset=2.0), 0.1, tau=(1.5, -1.0, 0.7),
                               sample_rate_hz=1000, rtol=1e-12, atol=1e-14)
    assert np.ptp(tr.dG_y) < 1e-9


@pytest.mark.parametrize("plan", IMPACT_PLANS + PUSH_PLANS)
def test_toe_starts_exactly_on_the_wall_at_rest(plan):
    tr = simulate(plan, sample_rate_hz=1000).trajectory
    gT, gN, dgT, dgN = model.toe(np.r_[tr.y4[0], tr.phi[0], tr.dy4[0], tr.dphi[0]], precompute(P))
    assert gN == pytest.approx(0.0, abs=1e-15)
    assert np.all(tr.dphi[0] == 0.0) and tr.dy4[0] == 0.0
    np.testing.assert_array_equal(tr.phi[0], plan.phi0)


def test_push_touches_from_start_impact_hits_later():
    for plan in PUSH_PLANS:
        r = simulate(plan)
        assert r.contact_start == 0.0 and r.max_dphi1 < 0.0
    for plan in IMPACT_PLANS:
        r = simulate(plan)
        assert r.contact_start > 0.01 and r.max_dphi1 > 0.0


def _graze_state(depth):
    """A free spin of the foot whose toe passes ``depth`` m below the wall (negative = above).

    The flight before any contact does not depend on y (the dynamics are invariant under a
    translation along the rail), so the pass is placed by shifting a contact-free run.
    """
    x = _free_state(y_offset=1.0, rates=(0.0, -30.0, 0.0, 0.0))
    stats, tr = simulate_state(x, 0.05, sample_rate_hz=200000)
    assert stats["n_contacts"] == 0
    gap = _gap(P, tr)
    k = int(np.argmin(gap))
    assert 0 < k < gap.size - 1, "the pass must have a minimum inside the run"
    x = x.copy()
    x[0] -= gap[k] + depth
    return x, tr.t[k]


@pytest.mark.parametrize("hmax", [1e-4, 1e-3, 1e-2])
def test_a_graze_inside_one_step_is_found(hmax):
    x, t_min = _graze_state(depth=1e-9)
    stats, _ = simulate_state(x, 0.05, params=P.replace(friction_coefficient=0.0), hmax=hmax)
    assert stats["n_contacts"] == 1
    assert stats["takeoff"] == 1.0
    assert stats["contact_start"] < t_min < stats["takeoff_time"]
    assert stats["takeoff_time"] - stats["contact_start"] < 1e-4
    assert stats["peak_fN"] == pytest.approx(P.contact_stiffness_n_per_m * 1e-9, rel=0.05)
    # the same pass 1 nm above the wall never touches it
    x_above, _ = _graze_state(depth=-1e-9)
    stats, _ = simulate_state(x_above, 0.05, hmax=hmax)
    assert stats["n_contacts"] == 0


def test_torque_consumption_analytic_equals_quadrature(impact_plan):
    plan = impact_plan
    numeric, _ = quad(lambda t: float(np.sum(plan.torque(t) ** 2)), 0.0, plan.t_f, limit=200,
                      epsabs=1e-14, epsrel=1e-12)
    assert plan.J == pytest.approx(numeric, rel=1e-10)
    # and the integrator's own quadrature of sum tau^2 over the whole run
    stats, _ = simulate_state(_free_state(), 0.0, params=P)  # warm-up of the compiled path
    r = simulate(plan, sample_rate_hz=1000, stop_at_takeoff=False)
    from kick_ros.core.simulate import _full_state  # noqa: F401  (state layout documented there)
    assert r.J == pytest.approx(plan.J, rel=1e-12)


def test_integrated_torque_consumption_matches_J():
    from kick_ros.core.integrator import STAT  # noqa: F401
    for plan in IMPACT_PLANS:
        tr = simulate(plan, sample_rate_hz=100000, horizon=plan.t_f).trajectory
        # tau^2 integrated with the state (a quadrature state of the integrator)
        J_traj = np.trapezoid(np.sum(tr.tau ** 2, axis=1), tr.t)
        assert J_traj == pytest.approx(plan.J, rel=1e-6)
