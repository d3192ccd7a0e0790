"""An elastic toe: the contact's own stiffness K and a Hunt-Crossley damping c.

Off by default and bit-identical (c = 0 maps, caches and simulates as before the option);
with damping the fast kernel agrees with the independent oracle, the work the damping does
equals the energy the leg loses over the contact, and the impact becomes inelastic (less
energy back than an undamped contact returns).
"""
from __future__ import annotations

import numpy as np
import pytest

from kick_ros.core import oracle as O
from kick_ros.core.errors import ParameterError
from kick_ros.core.params import RobotParams
from kick_ros.core.simulate import design_vector, evaluate_batch, simulate

from conftest import IMPACT_PLANS, PUSH_PLANS, random_plans

P = RobotParams()
TIGHT = {"rtol": 1e-11, "atol": 1e-13}


def test_zero_damping_is_the_default_and_changes_no_bit():
    assert P.contact_damping_s_per_m == 0.0
    assert "contact_damping_s_per_m" not in P.to_mapping()  # cache keys as before
    zero = RobotParams(contact_damping_s_per_m=0.0)
    assert zero == P
    X = np.array([design_vector(p) for p in random_plans(30, 4) + IMPACT_PLANS + PUSH_PLANS])
    a = evaluate_batch(X, h=10)
    b = evaluate_batch(X, h=10, params=zero)
    for name in a.__dataclass_fields__:
        assert np.array_equal(getattr(a, name), getattr(b, name), equal_nan=True), name


def test_a_negative_damping_is_refused_naming_the_field():
    with pytest.raises(ParameterError, match="robot.contact_damping_s_per_m"):
        RobotParams(contact_damping_s_per_m=-0.1)
    assert P.replace(contact_damping_s_per_m=0.2).to_mapping()["contact_damping_s_per_m"] == 0.2


def _toe(tr, params):
    l = params.l[:3]
    g = tr.y4 - np.sum(l * np.cos(tr.phi), axis=1)
    dg = tr.dy4 + np.sum(l * np.sin(tr.phi) * tr.dphi, axis=1)
    return g, dg


@pytest.mark.parametrize("K,c", [(1.7e7, 0.3), (1.7e5, 1.0)])
def test_damping_work_equals_the_energy_lost(K, c):
    """E = T + K g^2 / 2 - W_tau - W_fric falls over the contact by the damping's work
    -int (f_N - (-K g)) dg_N/dt dt (trapezoid on 2 MHz samples: measured 7e-6 relative at
    the end of the kick)."""
    params = P.replace(contact_stiffness_n_per_m=K, contact_damping_s_per_m=c)
    plan = IMPACT_PLANS[0]
    tr = simulate(plan, params, horizon=0.2, sample_rate_hz=2e6, **TIGHT).trajectory
    g, dg = _toe(tr, params)
    V = np.where(tr.in_contact, 0.5 * K * np.minimum(g, 0.0) ** 2, 0.0)
    E = tr.kinetic_energy + V - tr.W_tau - tr.W_fric
    p_damp = np.where(tr.in_contact, (tr.f_N + K * g) * dg, 0.0)
    W_damp = np.concatenate([[0.0], np.cumsum(0.5 * (p_damp[1:] + p_damp[:-1]) * np.diff(tr.t))])
    loss = E[0] - E[-1]
    assert loss > 0.5  # a real loss, J
    assert -W_damp[-1] == pytest.approx(loss, rel=1e-5)
    # and at every sample (the balance holds through the contact, not only at its ends; the
    # trapezoid's error inside the 1 ms contact, measured 2e-5 of the loss, is the limit)
    assert np.max(np.abs((E - E[0]) - W_damp)) < 5e-5 * loss
    assert np.all(tr.f_N >= 0.0)


def test_without_damping_the_same_balance_loses_nothing():
    tr = simulate(IMPACT_PLANS[0], P.replace(friction_coefficient=0.0), horizon=0.2,
                  sample_rate_hz=2e6, **TIGHT).trajectory
    g, _ = _toe(tr, P)
    V = np.where(tr.in_contact, 0.5 * P.contact_stiffness_n_per_m * np.minimum(g, 0.0) ** 2, 0.0)
    E = tr.kinetic_energy + V - tr.W_tau
    assert np.max(np.abs(E - E[0])) < 1e-6 * np.max(tr.kinetic_energy)


@pytest.mark.parametrize("plan", [IMPACT_PLANS[0], IMPACT_PLANS[1], PUSH_PLANS[0]],
                         ids=["impact0", "impact1", "push0"])
def test_damped_contact_agrees_with_the_oracle(plan):
    params = P.replace(contact_damping_s_per_m=0.3)
    fast = simulate(plan, params)
    slow = O.oracle_simulate(plan, params, horizon=0.2)
    assert fast.takeoff and slow.takeoff
    # the agreement of the undamped contact (test_agreement.py): six digits
    assert fast.takeoff_velocity == pytest.approx(slow.takeoff_velocity, rel=1e-6)
    assert fast.takeoff_time == pytest.approx(slow.takeoff_time, rel=1e-6)
    assert fast.takeoff_velocity != simulate(plan).takeoff_velocity  # the damping acts


def test_damping_makes_the_impact_inelastic_and_the_force_start_from_zero():
    plan = IMPACT_PLANS[0]
    K = 1.7e7
    und = simulate(plan, horizon=0.2, sample_rate_hz=2e6, **TIGHT)
    dam = simulate(plan, P.replace(contact_damping_s_per_m=0.3), horizon=0.2,
                   sample_rate_hz=2e6, **TIGHT)
    # the damped force at the first contact sample: K delta (1 + c ddelta) with delta -> 0
    tr = dam.trajectory
    i = int(np.argmax(tr.in_contact & (tr.t > 0)))
    assert tr.f_N[i] < 0.05 * dam.peak_normal_force
    assert dam.takeoff_velocity < und.takeoff_velocity
    assert dam.peak_normal_force != und.peak_normal_force
    assert K == P.contact_stiffness_n_per_m
