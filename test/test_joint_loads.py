"""Joint forces (the paper's Q^c) by Newton-Euler per link against the 12-coordinate oracle's
Lagrange multipliers, on an impact, a push and random kicks.

Tolerances: at the same state the two formulations solve the same mechanics in different
coordinates, so they agree to rounding: 1e-9 of the kick's largest joint force (seen:
1e-11; a small force early in a kick carries the rounding of the solve's inertial terms,
~1e-10 N, so the scale is the kick's, not the sample's). Euler's equations, which Newton-Euler does not use to
find the forces, must hold to rounding too: 1e-9 of (largest torque + largest joint force x
link length). Along the oracle's own integration the forces agree to 1e-3 of the peak at
the peak of an impact: there the two trajectories are compared at equal times, not equal
states, and each is converged to ~1e-6 relative in its contact time (test_agreement.py).
"""
from __future__ import annotations

import numpy as np
import pytest

from kick_ros.core import model
from kick_ros.core.joint_loads import (kick_joint_loads, newton_euler_loads, oracle_comparable,
                                       oracle_loads_at, peak_loads)
from kick_ros.core.oracle import oracle_reactions
from kick_ros.core.params import RobotParams

from conftest import IMPACT_PLANS, PUSH_PLANS, random_plans

P = RobotParams()
PLANS = IMPACT_PLANS[:1] + PUSH_PLANS[:1] + random_plans(3, seed=5)


@pytest.fixture(scope="module", params=range(len(PLANS)))
def kick(request):
    plan = PLANS[request.param]
    res, loads = kick_joint_loads(plan, P, horizon=0.12, sample_rate_hz=100_000)
    return plan, res, loads


def _scale(loads, i=None):
    mag = loads.magnitude if i is None else loads.magnitude[i]
    return float(np.max(mag)) + 1e-9


def test_forces_agree_with_the_oracle_multipliers_at_the_same_states(kick):
    plan, res, loads = kick
    tr = res.trajectory
    ok = oracle_comparable(P, tr)
    idx = np.flatnonzero(ok)
    pick = idx[np.linspace(0, idx.size - 1, 10).astype(int)]
    if tr.in_contact.any():  # and the samples of the largest ankle force in contact
        c = np.flatnonzero(ok & tr.in_contact)
        if c.size:
            pick = np.append(pick, c[np.argmax(loads.magnitude[c, 0])])
    dz = np.column_stack([tr.dy4, tr.dphi])
    slow = oracle_loads_at(plan, P, tr.t[pick], tr.z[pick], dz[pick], contact=tr.in_contact[pick])
    scale = _scale(loads)
    for row, k in enumerate(pick):
        assert np.max(np.abs(loads.force[k] - slow[row])) <= 1e-9 * scale, (k, tr.t[k])


def test_euler_residuals_vanish(kick):
    _plan, res, loads = kick
    tau_max = float(np.max(np.abs(res.trajectory.tau))) + 1e-9
    moment_scale = tau_max + float(np.max(loads.magnitude)) * float(np.max(P.l[:3]))
    assert np.max(np.abs(loads.moment_residual)) <= 1e-9 * moment_scale
    assert np.max(np.abs(loads.rail_y_residual)) <= 1e-9 * (_scale(loads) + 1.0)


def test_the_kernel_sub_chain_forces_match(kick):
    _plan, res, loads = kick
    kern = res.trajectory.reactions[:, :6].reshape(-1, 3, 2)
    assert np.max(np.abs(kern - loads.force)) <= 1e-9 * _scale(loads)


def test_newton_euler_on_a_hanging_still_chain_is_zero():
    z = np.array([[0.5, 0.3, -0.2, 0.1]])
    loads = newton_euler_loads(P, z, np.zeros((1, 4)), np.zeros((1, 4)), np.zeros((1, 3)),
                               [0.0], [0.0])
    assert np.all(loads.force == 0.0)


def test_a_straight_leg_pushed_axially_carries_the_push_down_the_chain():
    """Leg along y (all phi = 0), at rest, a normal force f on the toe and no torque: every
    link translates with a = f / m_total, so the ankle carries f - m_1 a, the knee
    f - (m_1 + m_2) a, the hip f - (m_1 + m_2 + m_3) a, all along y."""
    f = 1000.0
    a = f / float(P.m.sum())
    z = np.array([[0.67, 0.0, 0.0, 0.0]])
    ddz = np.array([[a, 0.0, 0.0, 0.0]])
    loads = newton_euler_loads(P, z, np.zeros((1, 4)), ddz, np.zeros((1, 3)), [f], [0.0])
    expect = [f - P.m[:k + 1].sum() * a for k in range(3)]
    assert loads.force[0, :, 1] == pytest.approx(-np.array(expect), rel=1e-12)
    assert np.allclose(loads.force[0, :, 0], 0.0)
    assert np.max(np.abs(loads.moment_residual)) < 1e-12


def test_the_peak_along_the_oracle_trajectory_agrees():
    plan = IMPACT_PLANS[0]
    res, loads = kick_joint_loads(plan, P, horizon=0.1, sample_rate_hz=1_000_000)
    pk = peak_loads(loads, t_end=res.takeoff_time)
    tr = res.trajectory
    k = int(np.argmin(np.abs(tr.t - pk.time[0])))
    times = tr.t[k - 2:k + 3]
    slow = oracle_reactions(plan, P, times)[:, :6].reshape(-1, 3, 2)
    slow_peak = float(np.max(np.hypot(slow[:, 0, 0], slow[:, 0, 1])))
    assert slow_peak == pytest.approx(pk.peak[0], rel=1e-3)


def test_peak_loads_window_is_checked():
    _res, loads = kick_joint_loads(IMPACT_PLANS[0], P, horizon=0.01, sample_rate_hz=10_000)
    with pytest.raises(Exception, match="no sample"):
        peak_loads(loads, t_start=1.0, t_end=2.0)
