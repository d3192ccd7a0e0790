"""The plan format of model.md: round trip, analytic J, torque switch-off, budget scaling."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad

from kick_ros.core.plan import KickPlan, load_plan, save_plan

from conftest import random_plans


@pytest.mark.parametrize("suffix", [".yaml", ".json"])
def test_round_trip_keeps_numbers_and_extra_keys(tmp_path, suffix):
    plan = random_plans(1, seed=1)[0]
    plan = KickPlan(plan.t_f, plan.phi0, plan.a, extra={"case": "impact", "seed": 3})
    back = load_plan(save_plan(plan, tmp_path / f"p{suffix}"))
    assert back.t_f == plan.t_f
    np.testing.assert_array_equal(back.phi0, plan.phi0)
    np.testing.assert_array_equal(back.a, plan.a)
    assert back.extra == {"case": "impact", "seed": 3}


def test_J_is_the_integral_of_the_squared_torques():
    for plan in random_plans(5, seed=2):
        numeric, _ = quad(lambda t: float(np.sum(plan.torque(t) ** 2)), 0.0, plan.t_f,
                          limit=500, epsabs=1e-14, epsrel=1e-12)
        assert plan.J == pytest.approx(numeric, rel=1e-9)
        assert plan.J == pytest.approx(0.12, rel=1e-12)  # scaled to the budget


def test_torque_is_zero_outside_the_duration():
    plan = random_plans(1, seed=4)[0]
    t = np.array([-0.01, 0.0, plan.t_f, plan.t_f + 1e-3, 1.0])
    np.testing.assert_allclose(plan.torque(t), 0.0, atol=1e-12)
    assert np.any(np.abs(plan.torque(plan.t_f / 3)) > 0)
