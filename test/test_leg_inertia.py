"""The effective normal mass at the toe and the singularity measures of the posture.

Checks: 1 / (J M^-1 J^T) against the toe's acceleration under a wall force on a leg at
rest, from the simulator's dynamics and from the 12-coordinate oracle (at rest with no
torque the free acceleration is exactly zero, so the response to f_N is the operational
inertia itself; agreement to 1e-12 relative, rounding of a 4x4 and a 20x20 solve); the
bound m_eff <= m_total with equality for the stretched leg (an energy argument, see
kick_ros/core/leg_inertia.py); sigma_min = 0 exactly when the links are collinear; the
mass matrix against the simulator's kinetic energy.
"""
from __future__ import annotations

import numpy as np
import pytest

from kick_ros.core import model
from kick_ros.core.leg_inertia import (effective_normal_mass, mass_matrix, normal_jacobian,
                                       posture_at_impact, singularity_measures, state_at,
                                       toe_joint_jacobian)
from kick_ros.core.oracle import leg_coordinates, oracle_run
from kick_ros.core.params import RobotParams
from kick_ros.core.simulate import precompute, simulate

from conftest import IMPACT_PLANS, PUSH_PLANS

P = RobotParams()
P0 = RobotParams(friction_coefficient=0.0)  # a normal force alone
RNG = np.random.default_rng(7)
POSTURES = [RNG.uniform(-np.pi, np.pi, 3) for _ in range(8)]


@pytest.mark.parametrize("phi", POSTURES)
def test_effective_mass_is_the_toe_response_to_a_wall_force(phi):
    y4 = float(np.sum(P.l[:3] * np.cos(phi))) - 1e-6   # toe 1 um into the wall: f_N = 17 N
    z = np.concatenate([[y4], phi])
    m_eff = float(effective_normal_mass(P, z))
    x = np.zeros(8)
    x[:4] = z
    acc = np.zeros(4)
    f_n, f_t, _ = model.dynamics(x, np.zeros(3), model.SLIDE_POS, precompute(P0), acc)
    assert f_t == 0.0 and f_n == pytest.approx(17.0)
    assert f_n / float(normal_jacobian(P, z) @ acc) == pytest.approx(m_eff, rel=1e-12)
    q, qd = leg_coordinates(P0, phi, y4)
    tr = oracle_run(q, qd, P0, t_end=1e-9, sample_times=[0.0], stop_at_takeoff=False)
    s = tr.samples
    assert s.mode[0] == "frictionless"
    assert s.f_N[0] / s.qdd[0, 1] == pytest.approx(m_eff, rel=1e-12)


@pytest.mark.parametrize("phi", POSTURES)
def test_effective_mass_is_below_the_total_mass(phi):
    z = np.concatenate([[0.5], phi])
    assert 0.0 < effective_normal_mass(P, z) < P.m.sum()


def test_the_stretched_leg_takes_an_impulse_as_one_body():
    m_tot = float(P.m.sum())
    for phi in ([0.0, 0.0, 0.0], [np.pi, np.pi, np.pi], [2 * np.pi, 0.0, -2 * np.pi]):
        z = np.concatenate([[0.6], phi])
        assert effective_normal_mass(P, z) == pytest.approx(m_tot, rel=1e-12)
        sig, manip = singularity_measures(P, z)
        assert sig == pytest.approx(0.0, abs=1e-15) and manip == pytest.approx(0.0, abs=1e-15)
    # folded (the foot turned back on the lower leg): collinear, singular, but not rigid along y
    sig, _ = singularity_measures(P, [0.6, np.pi, 0.0, 0.0])
    assert sig == pytest.approx(0.0, abs=1e-15)


def test_the_joint_jacobian_is_the_toe_velocity():
    from kick_ros.core.model import absolute_from_joint, body_points
    theta = np.array([0.4, -0.7, 0.3])
    dtheta = np.array([1.0, -2.0, 0.5])
    h = 1e-7
    z_plus = absolute_from_joint(theta + h * dtheta, 0.0)
    z_minus = absolute_from_joint(theta - h * dtheta, 0.0)
    toe_rate = (body_points(P, z_plus)[0] - body_points(P, z_minus)[0]) / (2 * h)
    J = toe_joint_jacobian(P, absolute_from_joint(theta, 0.0))
    assert J @ dtheta == pytest.approx(toe_rate, rel=1e-7)


@pytest.mark.parametrize("phi", POSTURES[:3])
def test_mass_matrix_gives_the_simulator_kinetic_energy(phi):
    z = np.concatenate([[0.5], phi])
    dz = np.array([0.3, 2.0, -1.0, 0.5])
    T = 0.5 * dz @ mass_matrix(P, z) @ dz
    assert T == pytest.approx(model.kinetic_energy(np.concatenate([z, dz]), precompute(P)),
                              rel=1e-13)


@pytest.mark.parametrize("t", [0.05851582585777245, 0.013458331905482082, 0.0038457624957173786])
def test_state_at_awkward_times_is_filled(t):
    """Times where 1 / (1 / t) rounds past t (seen on random kicks)."""
    x = state_at(IMPACT_PLANS[0], P, t)
    tr = simulate(IMPACT_PLANS[0], P, horizon=t + 1e-3, sample_rate_hz=1e5).trajectory
    assert x[0] == pytest.approx(np.interp(t, tr.t, tr.y4), rel=1e-6)


def test_state_at_is_the_dense_trajectory_state():
    plan = IMPACT_PLANS[0]
    t = 0.04
    x = state_at(plan, P, t)
    tr = simulate(plan, P, horizon=0.05, sample_rate_hz=100.0).trajectory
    k = int(np.argmin(np.abs(tr.t - t)))
    assert x[:4] == pytest.approx(tr.z[k], rel=1e-7)
    with pytest.raises(Exception, match="t must be"):
        state_at(plan, P, 0.0)


def test_posture_at_impact_of_an_impact_and_a_push():
    hit = posture_at_impact(IMPACT_PLANS[0], P)
    push = posture_at_impact(PUSH_PLANS[0], P)
    assert hit is not None and not hit.push and hit.contact_start > 0.0
    assert push is not None and push.push and push.contact_start == 0.0
    for r in (hit, push):
        assert 0.0 < r.m_eff_ratio_impact < 1.0
        assert r.m_eff_impact == pytest.approx(r.m_eff_ratio_impact * float(P.m.sum()))
        assert np.isfinite(r.m_eff_mean_contact) and r.sigma_min_impact >= 0.0
    # a hit from rest: the leg meets the wall still at rest along y, toe moving into it
    assert hit.cog_velocity_before == pytest.approx(0.0, abs=1e-9)
    assert hit.toe_normal_speed_impact < 0.0
    assert np.isnan(push.rigid_impact_estimate)
    # the point-mass impact bounds the take-off velocity from above within 20 %: the contact
    # lasts ~1 ms, during which the posture moves and the links ring (README, open questions)
    assert hit.takeoff_velocity < hit.rigid_impact_estimate < 1.2 * hit.takeoff_velocity
    # the impact posture is where the toe meets the wall
    z = np.array(hit.z_impact)
    g_n = z[0] - float(np.sum(P.l[:3] * np.cos(z[1:])))
    assert abs(g_n) < 1e-9
