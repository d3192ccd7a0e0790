"""Repeated hits (``last_contact``): a kick judged after its last contact within the horizon.

Default off and bit-identical to the first-take-off evaluation; on, the velocity after the
last contact is the y momentum the wall gave, impulse / total mass (the leg starts at rest
and only the wall pushes along y), and a kick with one contact reports the same take-off.
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from kick_ros.core.design import PRESETS
from kick_ros.core.errors import OptimizerSettingsError
from kick_ros.core.params import RobotParams
from kick_ros.core.simulate import design_vector, evaluate_batch, simulate

from conftest import IMPACT_PLANS, random_plans

BENCH = Path(__file__).resolve().parents[1] / "bench"
M = RobotParams().total_mass


def _X(plans):
    return np.array([design_vector(p) for p in plans])


def test_the_default_is_bit_identical_to_an_explicit_off():
    X = _X(random_plans(40, 5) + IMPACT_PLANS)
    a = evaluate_batch(X, h=10)
    b = evaluate_batch(X, h=10, last_contact=False)
    for name in a.__dataclass_fields__:
        assert np.array_equal(getattr(a, name), getattr(b, name), equal_nan=True), name
    r0 = simulate(IMPACT_PLANS[0])
    r1 = simulate(IMPACT_PLANS[0], last_contact=False)
    assert r0.to_json_dict() == r1.to_json_dict()


def test_the_default_equals_the_frozen_kernel_bit_for_bit():
    sys.path.insert(0, str(BENCH))
    from kernel_baseline import batch as frozen_batch
    X = _X(random_plans(30, 9) + IMPACT_PLANS)
    new = evaluate_batch(X, h=10)
    old = frozen_batch.evaluate_batch_baseline(X, h=10)
    for name in new.__dataclass_fields__:
        assert np.array_equal(getattr(new, name), getattr(old, name), equal_nan=True), name


def test_velocity_after_the_last_contact_is_the_wall_impulse_over_the_mass():
    plans = random_plans(60, 3) + IMPACT_PLANS
    for plan in plans:
        r = simulate(plan, horizon=0.4, last_contact=True, rtol=1e-11, atol=1e-13)
        if not r.takeoff:
            continue
        # M dG_y/dt = int f_N dt from rest: holds after the last contact, not between contacts
        assert r.takeoff_velocity == pytest.approx(r.impulse / M, rel=1e-7, abs=1e-10)


def test_a_single_hit_reports_the_same_take_off_either_way():
    for plan in IMPACT_PLANS:
        first = simulate(plan, horizon=0.4)
        last = simulate(plan, horizon=0.4, last_contact=True)
        tr = simulate(plan, horizon=0.4, sample_rate_hz=20_000).trajectory
        ic = tr.in_contact.astype(int)
        if int(ic[0] + np.sum(np.diff(ic) == 1)) != 1:
            continue  # this kick hits again: the two evaluations differ by design
        assert last.takeoff and first.takeoff
        assert last.takeoff_time == first.takeoff_time
        assert last.takeoff_velocity == first.takeoff_velocity


def test_a_kick_found_hitting_twice_is_judged_after_the_second_contact():
    """Among random kicks, those with several contacts: the last-contact velocity is the one
    after all of them (the sampled dG_y/dt at the horizon), not the first take-off's."""
    found = 0
    for plan in random_plans(150, 21):
        last = simulate(plan, horizon=0.3, last_contact=True)
        first = simulate(plan, horizon=0.3)
        if not (last.takeoff and first.takeoff) or last.takeoff_time == first.takeoff_time:
            continue
        found += 1
        assert last.takeoff_time > first.takeoff_time
        tr = simulate(plan, horizon=0.3, sample_rate_hz=20_000).trajectory
        assert not tr.in_contact[-1]
        assert tr.dG_y[-1] == pytest.approx(last.takeoff_velocity, rel=1e-6, abs=1e-9)
        if found >= 3:
            break
    assert found >= 1, "no random kick with a second contact: widen the draw"


def test_a_kick_still_on_the_wall_at_the_horizon_has_no_take_off():
    plan = IMPACT_PLANS[0]
    r = simulate(plan)
    assert r.takeoff and r.contact_start is not None
    # end the run inside the contact
    t_end = 0.5 * (r.contact_start + r.takeoff_time)
    cut = simulate(plan, horizon=t_end, last_contact=True)
    assert not cut.takeoff and cut.takeoff_velocity is None


def test_the_optimiser_setting_is_validated_and_maps_only_when_on():
    s = PRESETS["quick"]
    assert "last_contact" not in s.to_mapping()
    on = s.replace(last_contact=True)
    assert on.to_mapping()["last_contact"] is True
    with pytest.raises(OptimizerSettingsError, match="last_contact"):
        s.replace(last_contact="yes")


def test_a_quick_run_with_last_contact_reports_the_last_take_off(tmp_path):
    from kick_ros.core.optimize_run import run_optimize
    s = PRESETS["quick"].replace(population_size=8, generations=3, last_contact=True,
                                 horizon_s=0.3, exact_budget=True)
    out = run_optimize("impact", s, seed=1, workers=1, out_dir=tmp_path)
    m = out.motion
    if m["takeoff"]:
        r = simulate(out.plan, horizon=0.3, last_contact=True)
        assert math.isclose(m["takeoff_velocity"], r.takeoff_velocity, rel_tol=1e-12)
        assert m["n_contacts"] >= 1
