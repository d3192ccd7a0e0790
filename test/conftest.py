"""Shared fixtures: a few kicks of each kind, built from the plan format."""
from __future__ import annotations

import numpy as np
import pytest

from kick_ros.core.plan import KickPlan

ALPHA = 0.12


def make_plan(phi0, first_harmonic, *, t_f=0.08, h=10, extra_harmonics=None) -> KickPlan:
    """A plan at the paper's budget J = 0.12 from a few nonzero coefficients."""
    a = np.zeros((h, 3))
    a[0] = first_harmonic
    if extra_harmonics is not None:
        a[1:1 + len(extra_harmonics)] = extra_harmonics
    return KickPlan(t_f, np.array(phi0, dtype=float), a).scaled_to_budget(ALPHA)


#: Impact kicks (the foot spins up and hits the wall) and push kicks (toe on the wall
#: from t = 0, the foot turning clockwise).
IMPACT_PLANS = [
    make_plan([1.2, -0.6, 0.6], [1.6, 0.3, 0.3]),
    make_plan([0.5, -0.5, 0.5], [1.6, 0.3, 0.3]),
    make_plan([0.8, -0.2, 0.1], [1.0, -0.4, 0.5], extra_harmonics=[[0.3, 0.2, -0.1]]),
]
PUSH_PLANS = [
    make_plan([1.2, -0.6, 0.6], [-1.6, -0.3, -0.3]),
    make_plan([0.8, -0.2, 0.1], [-1.6, -0.3, -0.3]),
]


def random_plans(n: int, seed: int, *, h: int = 10) -> list[KickPlan]:
    """Random plans in the paper's sampling ranges, rescaled to the budget."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        phi0 = rng.uniform([0.0, -np.pi / 2, 0.0], [np.pi / 2, 0.0, np.pi / 2])
        a = rng.uniform(-2.5, 2.5, size=(h, 3)) * rng.uniform(0.0, 1.0, size=(h, 1)) ** 2
        out.append(KickPlan(float(rng.uniform(0.02, 0.1)), phi0, a).scaled_to_budget(ALPHA))
    return out


@pytest.fixture(params=range(len(IMPACT_PLANS)), ids=lambda i: f"impact{i}")
def impact_plan(request) -> KickPlan:
    return IMPACT_PLANS[request.param]


@pytest.fixture(params=range(len(PUSH_PLANS)), ids=lambda i: f"push{i}")
def push_plan(request) -> KickPlan:
    return PUSH_PLANS[request.param]


def kick_of_the_default_plan(out, *, domain_id: int, **kwargs):
    """``run_kick`` of the shipped plan on its own ``ROS_DOMAIN_ID`` with localhost
    discovery (the process environment restored afterwards); returns the summary."""
    from kick_ros.cli.run import run_kick
    from kick_ros.cli.simulate import default_plan_path

    with pytest.MonkeyPatch.context() as env:
        env.setenv("ROS_DOMAIN_ID", str(domain_id))
        env.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        return run_kick(out, plan_file=default_plan_path(), log=lambda line: None, **kwargs)
