"""Step-size convergence: the take-off velocity and time at the default tolerances against
a run 1000x tighter. Requirement: converged to 1e-6 relative."""
from __future__ import annotations

import numpy as np
import pytest

from kick_ros.core.simulate import design_vector, evaluate_batch, simulate

from conftest import IMPACT_PLANS, PUSH_PLANS, random_plans

PLANS = IMPACT_PLANS + PUSH_PLANS + random_plans(6, seed=5)


@pytest.fixture(scope="module")
def tight():
    return [simulate(p, rtol=1e-12, atol=1e-14, hmax=2e-4) for p in PLANS]


def test_default_tolerances_converged_to_1e_6(tight):
    n = 0
    for plan, ref in zip(PLANS, tight):
        r = simulate(plan)
        assert r.takeoff == ref.takeoff
        if ref.takeoff:
            n += 1
            assert r.takeoff_velocity == pytest.approx(ref.takeoff_velocity, rel=1e-6)
            assert r.takeoff_time == pytest.approx(ref.takeoff_time, rel=1e-6)
    assert n >= 6


def test_error_shrinks_with_tolerance(tight):
    plan, ref = PLANS[3], tight[3]  # a push: the costly, vibrating contact
    errs = [abs(simulate(plan, rtol=rt, atol=rt * 1e-2).takeoff_velocity / ref.takeoff_velocity - 1)
            for rt in (1e-6, 1e-8, 1e-10)]
    assert errs[0] > errs[1] > errs[2]
    assert errs[0] < 1e-4  # even a loose run is close: the method, not luck, converges


def test_batch_screening_tolerances_converged_to_1e_6(tight):
    h = PLANS[0].h
    X = np.array([design_vector(p) for p in PLANS])
    for workers in (1, 2):
        b = evaluate_batch(X, h=h, workers=workers)
        for i, ref in enumerate(tight):
            assert bool(b.takeoff[i]) == ref.takeoff
            if ref.takeoff:
                assert b.takeoff_velocity[i] == pytest.approx(ref.takeoff_velocity, rel=1e-6)


def test_batch_is_bitwise_independent_of_worker_count():
    X = np.array([design_vector(p) for p in PLANS])
    a = evaluate_batch(X, h=10, workers=1)
    b = evaluate_batch(X, h=10, workers=2)
    np.testing.assert_array_equal(a.takeoff_velocity, b.takeoff_velocity)
    np.testing.assert_array_equal(a.takeoff_time, b.takeoff_time)
    np.testing.assert_array_equal(a.max_dphi1, b.max_dphi1)
