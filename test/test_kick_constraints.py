"""The optimiser's optional kick constraints: a bound on the largest joint force and one on
the initial knee bend (settings ``joint_force_limit_n``, ``knee_bend_min_rad``).

Checks: checking the dear constraint only on trials that would win is exact (the same run
bit for bit as checking every row); a reported best keeps its bound when re-simulated at
tight tolerance; settings, ``--set`` and their bad values (one line, exit 2); a run without
the constraints maps and caches as before.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from kick_ros.cli.main import main
from kick_ros.core.de_solver import de_minimize
from kick_ros.core.design import PRESETS
from kick_ros.core.errors import EvaluatorError, OptimizerSettingsError
from kick_ros.core.joint_loads import kick_joint_loads, peak_loads
from kick_ros.core.kick_constraints import (CONSTRAINT_OFFSET, KickConstraints, knee_bend,
                                            largest_joint_force)
from kick_ros.core.optimize_run import run_optimize
from kick_ros.core.params import RobotParams
from kick_ros.core.plan import load_plan
from kick_ros.core.simulate import design_vector, simulate

from conftest import IMPACT_PLANS

TINY = PRESETS["quick"].replace(population_size=10, generations=6)


def kick(*argv: str) -> int:
    try:
        return main(list(argv))
    except SystemExit as exc:
        return int(exc.code)


# --- the solver's refine hook ----------------------------------------------------------

def _sphere(X):
    return np.sum((X - 0.3) ** 2, axis=1) - 10.0  # negative: "real kicks"


def _constraint(X, cost, rival, *, lazy, calls):
    out = cost.copy()
    rows = np.flatnonzero(cost <= rival) if lazy else np.arange(cost.size)
    calls.append(rows.size)
    bad = X[rows, 0] > 0.1  # the dear check: x_0 <= 0.1
    out[rows[bad]] = CONSTRAINT_OFFSET + X[rows[bad], 0]
    return out


def _run(lazy, calls):
    rng = np.random.default_rng(3)
    init = rng.uniform(-1.0, 1.0, (12, 4))
    return de_minimize(_sphere, init, generations=30, scale_factor=0.6, crossover_rate=0.9,
                       rng=np.random.default_rng(4),
                       refine=lambda X, c, a, r: _constraint(X, c, r, lazy=lazy, calls=calls))


def test_checking_only_would_be_winners_is_exact():
    lazy_calls, full_calls = [], []
    lazy = _run(True, lazy_calls)
    full = _run(False, full_calls)
    assert np.array_equal(lazy.population.X, full.population.X)
    assert np.array_equal(lazy.population.cost, full.population.cost)
    assert sum(lazy_calls) < sum(full_calls)          # and it saves checks
    best = lazy.population.X[lazy.best]
    assert best[0] <= 0.1 and lazy.population.cost[lazy.best] < 0.0


def test_a_refine_may_not_lower_a_cost():
    with pytest.raises(EvaluatorError, match="refine"):
        de_minimize(_sphere, np.random.default_rng(1).uniform(-1, 1, (6, 3)), generations=2,
                    scale_factor=0.6, crossover_rate=0.9, rng=np.random.default_rng(2),
                    refine=lambda X, c, a, r: c - 1.0)


# --- the kick's constraints -------------------------------------------------------------

def test_largest_joint_force_is_the_newton_euler_peak():
    plan = load_plan("results/best_case1_J0.120.yaml")
    res = simulate(plan)
    fast = largest_joint_force(design_vector(plan), h=plan.h, params=RobotParams(),
                               t_end=res.takeoff_time * (1 + 1e-6))
    r, loads = kick_joint_loads(plan, horizon=0.2, sample_rate_hz=2e6)
    exact = peak_loads(loads, t_end=r.takeoff_time).largest
    assert fast <= exact * (1 + 1e-9)
    assert fast == pytest.approx(exact, rel=1e-4)  # the sampling error the margin covers


def test_constraints_raise_costs_only_of_would_be_winners_over_the_bound():
    plan = IMPACT_PLANS[0]
    res = simulate(plan)
    x = design_vector(plan)
    X = np.stack([x, x, x])
    aux = np.array([[1.0, res.takeoff_velocity, res.takeoff_time, np.nan]] * 3)
    peak = largest_joint_force(x, h=plan.h, params=RobotParams(), t_end=res.takeoff_time)
    c = KickConstraints(TINY.replace(joint_force_limit_n=peak / 2))
    cost = np.full(3, -res.takeoff_velocity)
    rival = np.array([np.inf, -10.0, -res.takeoff_velocity])  # the second cannot win anyway
    out = c(X, cost, aux, rival)
    assert out[0] == pytest.approx(CONSTRAINT_OFFSET + 1.0, rel=2e-3)
    assert out[1] == cost[1]
    assert out[2] > CONSTRAINT_OFFSET
    assert c.n_force_checks == 2
    loose = KickConstraints(TINY.replace(joint_force_limit_n=peak * 2))
    assert np.array_equal(loose(X, cost, aux, rival), cost)


def test_knee_bend_is_phi3_minus_phi2():
    X = np.zeros((1, 34))
    X[0, 31:34] = [0.2, -0.4, 0.5]
    assert knee_bend(X, h=10)[0] == pytest.approx(0.9)


@pytest.fixture(scope="module")
def force_run():
    s = TINY.replace(joint_force_limit_n=2500.0)
    return run_optimize("impact", s, seed=2, workers=1)


def test_the_reported_best_keeps_the_force_bound_at_tight_tolerance(force_run):
    con = force_run.summary["constraints"]
    assert con["kept"] is True
    assert con["largest_joint_force_tight_n"] <= 2500.0
    assert con["n_force_checks"] > 0
    plan = force_run.plan
    res, loads = kick_joint_loads(plan, horizon=0.2, sample_rate_hz=2e6, rtol=1e-11, atol=1e-13)
    assert peak_loads(loads, t_end=res.takeoff_time).largest <= 2500.0
    assert plan.extra["settings"]["joint_force_limit_n"] == 2500.0


def test_the_reported_best_keeps_the_knee_bound():
    out = run_optimize("impact", TINY.replace(knee_bend_min_rad=1.2), seed=1, workers=1)
    assert out.summary["constraints"]["kept"] is True
    assert out.plan.phi0[2] - out.plan.phi0[1] >= 1.2
    assert "joint_force_limit_n" not in out.plan.extra["settings"]


def test_unset_constraints_leave_the_mapping_and_the_run_as_they_were():
    m = PRESETS["quick"].to_mapping()
    assert "joint_force_limit_n" not in m and "knee_bend_min_rad" not in m
    a = run_optimize("impact", TINY, seed=5, workers=1)
    assert "constraints" not in a.summary


@pytest.mark.parametrize("setting, message", [
    ("joint_force_limit_n=-5", "joint_force_limit_n: must be > 0"),
    ("joint_force_limit_n=abc", "joint_force_limit_n: expected a number"),
    ("knee_bend_min_rad=4", "knee_bend_min_rad: must be > 0 and <= 3.14159"),
    ("knee_bend_min_rad=.inf", "knee_bend_min_rad: must be finite"),
])
def test_bad_constraint_settings_are_one_line_exit_2(setting, message, tmp_path, capsys):
    assert kick("optimize", "--case", "impact", "--set", setting, "--out", str(tmp_path / "o")) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0] and "Traceback" not in err[0]


def test_the_settings_reject_bad_values_directly():
    with pytest.raises(OptimizerSettingsError, match="joint_force_limit_n"):
        PRESETS["quick"].replace(joint_force_limit_n=0.0)
    assert PRESETS["quick"].replace(joint_force_limit_n=None).joint_force_limit_n is None


def test_kick_optimize_with_a_bound_reports_it(tmp_path, capsys):
    out = tmp_path / "run"
    assert kick("optimize", "--case", "impact", "--seed", "3", "--workers", "1", "--progress",
                "none", "--set", "population_size=8", "--set", "generations=3", "--set",
                "joint_force_limit_n=4000", "--out", str(out)) == 0
    text = capsys.readouterr().out
    assert "bounds    largest joint force" in text and "kept at tight tolerance" in text
    summary = json.loads((out / "result.json").read_text())
    assert summary["constraints"]["kept"] is True
    assert "joint_force_limit_n=4000" in summary["command"]
