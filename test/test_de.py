"""The paper's DE (kick_ros.core.de, de_solver, kick_objective, de_history), its budget
(plan_budget.py) and design layout (design.py).

Synthetic evaluators only: no kick simulator. Every random draw is seeded.
"""
from __future__ import annotations

import csv
import math

import numpy as np
import pytest
from hypothesis import given, settings as hyp_settings, strategies as st

from kick_ros.core.de import optimize
from kick_ros.core.de_history import HISTORY_COLUMNS, history_table, write_history_csv
from kick_ros.core.de_solver import (best_index, binomial_crossover, de_minimize,
                                     pick_difference_pairs, survivor_mask)
from kick_ros.core.kick_objective import FAILURE_COST, PENALTY_OFFSET, Evaluation, kick_cost
from kick_ros.core.plan_budget import (beta_schedule, budget_feasible, budget_violation,
                                       scale_to_budget, torque_consumption)
from kick_ros.core.design import (PRESETS, DesignLayout, OptimizerSettings, find_config_file,
                                  load_preset, load_presets, repair_halfway, sample_population)
from kick_ros.core.errors import EvaluatorError, OptimizerSettingsError
from kick_ros.core.plan import PHI0_BOUNDS, KickPlan, load_plan, save_plan

ALPHA, EPS, RHO = 0.12, 0.012, 10.0


def small(**changes) -> OptimizerSettings:
    """A small paper-like setting (h = 2, 10-element design vectors) for fast loops."""
    base = dict(name="test", population_size=30, generations=60, harmonics=2)
    base.update(changes)
    return PRESETS["paper"].replace(**base)


class SyntheticKick:
    """A smooth stand-in for the simulator: v = 1 + 5 t_f - |phi0 - target|^2 + c * a[0, 0].

    Records every row it is asked to evaluate (and the generation it was asked in, when a
    progress callback tells it). ``interrupt_on_call`` raises KeyboardInterrupt on that call.
    """

    def __init__(self, h: int, *, target=(0.7, -0.4, 0.9), c: float = 0.1,
                 interrupt_on_call: int | None = None):
        self.layout = DesignLayout(h)
        self.target = np.asarray(target)
        self.c = c
        self.calls = 0
        self.rows: list[np.ndarray] = []
        self.velocities: list[np.ndarray] = []
        self.generation_of_call: list[int] = []
        self.generation = 1
        self.interrupt_on_call = interrupt_on_call

    def velocity(self, X: np.ndarray) -> np.ndarray:
        L = self.layout
        return (1.0 + 5.0 * X[:, L.t_f] - np.sum((X[:, L.phi0] - self.target) ** 2, axis=1)
                + self.c * X[:, 0])

    def progress(self, info) -> None:
        self.generation = info.generation + 1

    def __call__(self, X: np.ndarray) -> Evaluation:
        self.calls += 1
        if self.interrupt_on_call is not None and self.calls == self.interrupt_on_call:
            raise KeyboardInterrupt
        v = self.velocity(X)
        self.rows.append(X.copy())
        self.velocities.append(v)
        self.generation_of_call.append(self.generation)
        n = X.shape[0]
        return Evaluation(takeoff=np.ones(n, dtype=bool), takeoff_velocity=v,
                          max_dphi1=np.full(n, -1.0), takeoff_time=np.full(n, 0.05))


# --- beta schedule (13) ---------------------------------------------------------------------

@pytest.mark.parametrize("L", [2, 5, 40, 200])
def test_beta_ends_are_rho_eps_and_eps(L):
    assert beta_schedule(1, generations=L, eps=EPS, rho=RHO) == pytest.approx(RHO * EPS, rel=1e-14)
    assert beta_schedule(L, generations=L, eps=EPS, rho=RHO) == pytest.approx(EPS, rel=1e-14)


@pytest.mark.parametrize("L", [2, 40, 200])
def test_beta_strictly_decreasing_and_exponential_in_n(L):
    n = np.arange(1, L + 1)
    beta = beta_schedule(n, generations=L, eps=EPS, rho=RHO)
    # non-increasing; strictly while the step e^-n is above float resolution of eps
    assert np.all(np.diff(beta) <= 0.0)
    assert np.all(np.diff(beta[:min(L, 30)]) < 0.0)
    # (13) literally: beta(n) - beta(L) is proportional to e^-n - e^-L (checked where the
    # excess over eps is well above rounding).
    k = slice(0, min(L - 1, 15))
    excess = (beta[k] - EPS) / (np.exp(-n[k]) - np.exp(-float(L)))
    assert np.allclose(excess, (RHO - 1) * EPS / (math.exp(-1) - math.exp(-L)), rtol=1e-9)


def test_beta_reaches_eps_within_a_few_generations_as_written():
    beta = beta_schedule(np.arange(1, 201), generations=200, eps=EPS, rho=RHO)
    assert beta[4] / EPS == pytest.approx(1.1648, abs=1e-4)   # n = 5
    assert beta[7] / EPS < 1.01                                 # n = 8


def test_beta_degenerate_cases():
    assert beta_schedule(1, generations=1, eps=EPS, rho=RHO) == EPS
    assert np.allclose(beta_schedule(np.arange(1, 11), generations=10, eps=EPS, rho=1.0), EPS)
    with pytest.raises(OptimizerSettingsError, match="generations"):
        beta_schedule(1, generations=0, eps=EPS, rho=RHO)
    with pytest.raises(OptimizerSettingsError, match="rho"):
        beta_schedule(1, generations=10, eps=EPS, rho=0.5)


# --- budget and layout ----------------------------------------------------------------------

def test_layout_is_row_major_coefficients_then_tf_then_angles():
    lay = DesignLayout(3)
    a = np.arange(9.0).reshape(3, 3)
    x = lay.compose(a, 0.07, [0.1, -0.2, 0.3])
    assert x.shape == (13,)
    assert list(x[:4]) == [a[0, 0], a[0, 1], a[0, 2], a[1, 0]]
    assert x[lay.t_f] == 0.07 and list(x[lay.phi0]) == [0.1, -0.2, 0.3]
    plan = lay.to_plan(x, {"case": "impact"})
    assert np.array_equal(plan.a, a) and plan.t_f == 0.07 and plan.extra == {"case": "impact"}
    assert np.array_equal(lay.from_plan(plan), x)
    with pytest.raises(OptimizerSettingsError, match=r"X: expected shape \(n, 13\)"):
        lay.check(np.zeros((2, 12)))


def test_torque_consumption_matches_quadrature_of_the_torques():
    rng = np.random.default_rng(3)
    lay = DesignLayout(10)
    X = sample_population(PRESETS["paper"], 5, rng)
    J = torque_consumption(X, h=10)
    for x, j in zip(X, J):
        plan = lay.to_plan(x)
        t = np.linspace(0.0, plan.t_f, 200001)
        tau2 = np.sum(plan.torque(t) ** 2, axis=1)
        quad = float(np.sum(0.5 * (tau2[1:] + tau2[:-1]) * np.diff(t)))
        assert j == pytest.approx(quad, rel=1e-6)
        assert j == pytest.approx(plan.J, rel=1e-14)
    assert np.allclose(budget_violation(X, h=10, alpha=ALPHA), np.abs(J - ALPHA))
    assert list(budget_feasible([0.0, 0.012, 0.0120001], 0.012)) == [True, True, False]


def test_scale_to_budget_hits_alpha_and_keeps_shape_tf_and_angles():
    rng = np.random.default_rng(4)
    X = sample_population(PRESETS["paper"], 50, rng)
    Y = scale_to_budget(X, h=10, alpha=ALPHA)
    assert np.max(np.abs(torque_consumption(Y, h=10) - ALPHA)) <= 1e-12
    assert np.array_equal(Y[:, 30:], X[:, 30:])
    ratio = Y[:, :30] / X[:, :30]
    assert np.allclose(ratio, ratio[:, :1], rtol=1e-12)        # one factor per row
    zero = X[:1].copy()
    zero[:, :30] = 0.0
    assert np.array_equal(scale_to_budget(zero, h=10, alpha=ALPHA), zero)


# --- operators ------------------------------------------------------------------------------

def test_survivor_rules_17_and_18_on_hand_made_pairs():
    inf = np.inf
    #            X feasible better | U better | tie  | only X feas | only U feas | both infeasible...
    cost_x = np.array([-1.5, -1.0, -1.0, -1.0, inf, inf, inf, inf])
    cost_u = np.array([-1.0, -1.5, -1.0, inf, -0.1, inf, inf, inf])
    jc_x = np.array([0.0, 0.0, 0.0, 0.0, 0.5, 0.30, 0.10, 0.2])
    jc_u = np.array([0.0, 0.0, 0.0, 0.9, 0.9, 0.10, 0.30, 0.2])
    expected = [False, True, True, False, True, True, False, True]
    assert list(survivor_mask(cost_x, cost_u, jc_x, jc_u)) == expected
    # (17) applies as soon as one of the two is finite, whatever the J_c: a feasible X
    # is never replaced by an infeasible U with a smaller J_c (pair 3).


def test_best_is_smallest_cost_else_smallest_jc():
    inf = np.inf
    assert best_index(np.array([inf, -0.5, -0.9, inf]), np.array([0.0, 0.01, 0.011, 0.0])) == 2
    assert best_index(np.array([inf, inf, inf]), np.array([0.3, 0.05, 0.2])) == 1
    # feasible failures still beat infeasible individuals with a smaller J_c (step a) literally)
    assert best_index(np.array([inf, FAILURE_COST]), np.array([0.0, 0.01])) == 1
    assert best_index(np.array([-1.0, -1.0]), np.array([0.0, 0.0])) == 0   # ties: lowest index


@pytest.mark.parametrize("distinct", [False, True])
def test_difference_pairs_are_distinct_and_uniform(distinct):
    rng = np.random.default_rng(5)
    n, best, reps = 8, 3, 4000
    counts = np.zeros((n, n))
    for _ in range(reps):
        r1, r2 = pick_difference_pairs(rng, n, best, distinct_from_target=distinct)
        assert np.all(r1 != r2) and np.all(r1 != best) and np.all(r2 != best)
        assert np.all((r1 >= 0) & (r1 < n) & (r2 >= 0) & (r2 < n))
        if distinct:
            assert np.all(r1 != np.arange(n)) and np.all(r2 != np.arange(n))
        np.add.at(counts, (np.arange(n), r1), 1)
    for k in range(n):
        allowed = [j for j in range(n) if j != best and not (distinct and j == k)]
        share = counts[k, allowed] / reps
        assert np.all(np.abs(share - 1.0 / len(allowed)) < 0.03), (k, share)


def test_binomial_crossover_takes_the_guaranteed_index():
    rng = np.random.default_rng(6)
    X, M = np.zeros((500, 7)), np.ones((500, 7))
    U = binomial_crossover(rng, X, M, 0.0)           # C = 0: exactly l_rand from M
    assert np.all(U.sum(axis=1) == 1.0)
    U = binomial_crossover(rng, X, M, 0.9)
    assert 0.88 < U.mean() < 0.93                     # 0.9 + 0.1 / 7 = 0.914
    assert np.all(U.sum(axis=1) >= 1.0)


def test_repair_goes_half_way_from_base_to_the_bound():
    lo, hi = np.array([-1.0, 0.02, 0.0]), np.array([1.0, 0.1, 1.5])
    bounded = np.array([False, True, True])
    base = np.array([0.0, 0.08, 0.5])
    trial = np.array([[5.0, 0.3, -2.0], [-7.0, -0.1, 0.7]])
    out = repair_halfway(trial, base, lo, hi, bounded)
    assert np.allclose(out, [[5.0, 0.09, 0.25], [-7.0, 0.05, 0.7]])
    out = repair_halfway(trial, base, lo, hi, np.ones(3, dtype=bool))
    assert np.allclose(out[:, 0], [0.5, -0.5])


# --- the objective --------------------------------------------------------------------------

def test_failures_rank_below_every_real_kick():
    takeoff = np.array([True, True, True, False, True, True, True])
    v = np.array([0.001, 1.5, 0.0, np.nan, -3.0, np.nan, np.inf])
    c = kick_cost(takeoff, v, None, case="impact")
    assert np.all(c[:2] < 0.0)
    assert np.all(c[2:] == FAILURE_COST)
    assert c[1] < c[0]                                  # faster is better
    # 1/v would have ranked the backwards kick (-3 m/s) best; this cost never does
    assert np.argmin(c) == 1


@hyp_settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.booleans(), st.floats(allow_nan=True, allow_infinity=True),
                          st.floats(allow_nan=True, allow_infinity=True)), min_size=1, max_size=30),
       st.sampled_from(["impact", "push"]))
def test_cost_tiers_real_then_penalised_then_failures(rows, case):
    takeoff = np.array([r[0] for r in rows])
    v = np.array([r[1] for r in rows])
    md = np.array([r[2] for r in rows])
    c = kick_cost(takeoff, v, md, case=case)
    with np.errstate(invalid="ignore"):
        real = takeoff & np.isfinite(v) & (v > 0)
        good = real & ((md < 0) if case == "push" else True)
    penal = real & ~good
    assert np.all(np.isfinite(c))
    assert np.all(c[good] == -v[good])
    assert np.all(c[penal] >= PENALTY_OFFSET) and np.all(c[penal] < FAILURE_COST)
    assert np.all(c[~real] == FAILURE_COST)


def test_push_penalty_is_graded():
    takeoff = np.ones(4, dtype=bool)
    v = np.array([0.3, 2.0, 2.0, 0.01])
    md = np.array([-0.5, 0.2, 3.0, -1e-9])
    c = kick_cost(takeoff, v, md, case="push")
    assert c[3] < 0 and c[0] < c[3]                   # compliant kicks by velocity
    assert 0 < c[1] < c[2]                            # smaller violation ranks better
    with pytest.raises(EvaluatorError, match="max_dphi1"):
        kick_cost(takeoff, v, None, case="push")
    with pytest.raises(OptimizerSettingsError, match="case"):
        kick_cost(takeoff, v, md, case="kick")


# --- the DE loop on test functions ----------------------------------------------------------

def sphere(X):
    return np.sum((X - 0.3) ** 2, axis=1)


def rosenbrock(X):
    return np.sum(100.0 * (X[:, 1:] - X[:, :-1] ** 2) ** 2 + (1.0 - X[:, :-1]) ** 2, axis=1)


@pytest.mark.parametrize("seed", range(3))
def test_de_converges_on_sphere_10d(seed):
    rng = np.random.default_rng(seed)
    r = de_minimize(sphere, rng.uniform(-2, 2, (40, 10)), generations=200, scale_factor=0.6,
                    crossover_rate=0.9, rng=rng)
    assert r.population.cost[r.best] < 1e-12
    assert np.allclose(r.population.X[r.best], 0.3, atol=1e-6)
    assert r.n_evaluated == 40 * 201 and not r.interrupted and r.generations_completed == 200


@pytest.mark.parametrize("seed", range(5))
def test_de_converges_on_rosenbrock_2d(seed):
    rng = np.random.default_rng(seed)
    r = de_minimize(rosenbrock, rng.uniform(-2, 2, (40, 2)), generations=300, scale_factor=0.6,
                    crossover_rate=0.9, rng=rng)
    assert r.population.cost[r.best] < 1e-10
    assert np.allclose(r.population.X[r.best], 1.0, atol=1e-5)


def test_de_converges_on_rosenbrock_5d_for_most_seeds():
    # best/1/bin is greedy: on 5-D Rosenbrock it sometimes stalls in the local minimum near
    # (-1, 1, 1, 1, 1) (f = 3.93); most seeds reach the global one.
    hits = 0
    for seed in range(10):
        rng = np.random.default_rng(seed)
        r = de_minimize(rosenbrock, rng.uniform(-2, 2, (60, 5)), generations=600,
                        scale_factor=0.6, crossover_rate=0.9, rng=rng)
        hits += r.population.cost[r.best] < 1e-10
    assert hits >= 7


def test_loop_keeps_rules_17_and_18_generation_by_generation():
    """Constrained sphere with a fixed tolerance: per slot, a feasible cost never worsens
    and never turns infeasible (17); while infeasible, J_c never grows (18)."""
    rng = np.random.default_rng(11)
    target = np.full(6, 0.3)
    violation = lambda X: np.abs(np.sum(X, axis=1) - 1.0)           # noqa: E731
    snaps = []
    r = de_minimize(lambda X: np.sum((X - target) ** 2, axis=1), rng.uniform(-3, 3, (30, 6)),
                    generations=200, scale_factor=0.6, crossover_rate=0.9, rng=rng,
                    violation=violation, tolerance=lambda n: 0.05,
                    on_generation=lambda s: snaps.append((s.effective_cost.copy(), s.population.jc.copy())))
    saw_infeasible = saw_feasible = False
    for (c0, j0), (c1, j1) in zip(snaps, snaps[1:]):
        fin = np.isfinite(c0)
        assert np.all(np.isfinite(c1[fin])) and np.all(c1[fin] <= c0[fin])
        both_inf = ~fin & ~np.isfinite(c1)
        assert np.all(j1[both_inf] <= j0[both_inf])
        saw_infeasible |= bool(both_inf.any())
        saw_feasible |= bool(fin.any())
    assert saw_infeasible and saw_feasible
    best = r.population.X[r.best]
    assert violation(best[None])[0] <= 0.05
    # optimum of |x - 0.3|^2 on sum x in [0.95, 1.05]: x = 1.05 / 6 each
    assert np.allclose(best, 1.05 / 6, atol=1e-3)


# --- optimize() on the kick problem with synthetic evaluators -------------------------------

def test_only_budget_feasible_individuals_are_simulated():
    s = small(population_size=40, generations=40)
    ev = SyntheticKick(2)
    r = optimize(ev, s, seed=1, progress=ev.progress)
    assert sum(len(x) for x in ev.rows) == r.n_simulations
    assert r.n_simulations < 40 * 41                     # the paper's saving
    for X, gen in zip(ev.rows, ev.generation_of_call):
        beta = beta_schedule(gen, generations=40, eps=EPS, rho=RHO)
        assert np.all(budget_violation(X, h=2, alpha=ALPHA) <= beta)
    assert r.valid and abs(r.J - ALPHA) <= EPS
    assert r.J == pytest.approx(float(torque_consumption(r.x, h=2)[0]), rel=1e-15)
    assert len(r.history) == r.generations_completed == 40
    # before any individual meets the budget, the history says so
    first = next(i for i, h in enumerate(r.history) if h.feasible_fraction > 0)
    assert all(math.isnan(h.best_velocity) and h.best_cost == math.inf for h in r.history[:first])


def test_synthetic_optimum_is_found_in_exact_budget_mode():
    # v = 1 + 5 t_f - |phi0 - target|^2 + 0.1 a[0,0] with J == alpha: the optimum puts t_f on
    # its upper bound, phi0 on target and all the budget in a[0,0] = sqrt(2 alpha / t_f).
    s = small(population_size=40, generations=150, exact_budget=True)
    ev = SyntheticKick(2)
    r = optimize(ev, s, seed=2)
    lay = s.layout
    v_opt = 1.0 + 5.0 * 0.1 + 0.1 * math.sqrt(2 * ALPHA / 0.1)
    assert r.valid and r.velocity == pytest.approx(v_opt, rel=1e-4)
    assert 0.0999 < r.x[lay.t_f] <= 0.1
    assert np.allclose(r.x[lay.phi0], ev.target, atol=1e-2)
    assert r.J == pytest.approx(ALPHA, abs=1e-12)


def test_exact_budget_mode_every_individual_has_J_equal_alpha():
    s = small(exact_budget=True, generations=20)
    ev = SyntheticKick(2)
    r = optimize(ev, s, seed=3)
    rows = np.concatenate(ev.rows)
    assert len(rows) == 30 * 21                          # everyone feasible, everyone simulated
    assert np.max(np.abs(torque_consumption(rows, h=2) - ALPHA)) <= 1e-12
    assert np.max(np.abs(r.population_J - ALPHA)) <= 1e-12
    assert all(h.feasible_fraction == 1.0 for h in r.history)


def test_bounds_keep_tf_and_angles_inside_their_ranges():
    # narrow ranges, large F: many trials leave the box; the optimum is outside it
    s = small(scale_factor=1.5, t_f_range_s=(0.04, 0.06), phi0_low_rad=(0.2, -0.3, 0.0),
              phi0_high_rad=(0.4, -0.1, 0.1), generations=50, exact_budget=True)
    ev = SyntheticKick(2, target=(0.5, 0.0, 0.2))
    r = optimize(ev, s, seed=4)
    lay = s.layout
    rows = np.concatenate(ev.rows + [r.population])
    lo, hi = s.lower, s.upper
    for sl in (slice(lay.t_f, lay.t_f + 1), lay.phi0):
        assert np.all(rows[:, sl] >= lo[sl]) and np.all(rows[:, sl] <= hi[sl])
    assert np.all(rows[:, lay.phi0] >= np.array([b[0] for b in PHI0_BOUNDS]))
    # the optimum is the box's corner (t_f = 0.06, phi0 = (0.4, -0.1, 0.1)); the half-way
    # rule lets the population approach it from inside
    assert 0.059 < r.x[lay.t_f] <= 0.06
    assert np.allclose(r.x[lay.phi0], [0.4, -0.1, 0.1], atol=0.02)
    # coefficients have no hard bound by default ([-2.5, 2.5] is the initial draw only)
    assert not s.bounded[lay.coef].any() and s.bounded[lay.t_f] and s.bounded[lay.phi0].all()


def test_bound_coefficients_option_keeps_coefficients_in_range():
    s = small(scale_factor=1.5, bound_coefficients=True, generations=30)
    ev = SyntheticKick(2)
    r = optimize(ev, s, seed=5)
    rows = np.concatenate(ev.rows + [r.population])
    assert np.all(np.abs(rows[:, s.layout.coef]) <= 2.5)


def test_failures_never_win_even_when_1_over_v_would_prefer_them():
    # a region of backward take-offs (v = -5) and no take-offs; real kicks are slow elsewhere
    lay = DesignLayout(2)

    def ev(X):
        phi1 = X[:, lay.phi0][:, 0]
        v = np.where(phi1 < 0.8, -5.0, 0.05 + X[:, lay.t_f])
        takeoff = phi1 < 1.3
        return Evaluation(takeoff=takeoff, takeoff_velocity=np.where(takeoff, v, np.nan),
                          max_dphi1=np.full(len(X), -1.0))

    r = optimize(ev, small(exact_budget=True, generations=30), seed=6)
    assert r.valid and r.velocity > 0.0
    assert 0.8 <= r.x[lay.phi0][0] < 1.3


def test_push_case_avoids_the_penalised_region():
    lay = DesignLayout(2)

    def ev(X):
        v = 1.0 + 5.0 * X[:, lay.t_f]
        md = 0.5 - X[:, lay.phi0][:, 0]       # (20) holds only for phi1(0) > 0.5
        return Evaluation(takeoff=np.ones(len(X), dtype=bool), takeoff_velocity=v + 3.0 * md,
                          max_dphi1=md)

    impact = optimize(ev, small(exact_budget=True, generations=40), seed=7, case="impact")
    push = optimize(ev, small(exact_budget=True, generations=40), seed=7, case="push")
    assert impact.max_dphi1 >= 0.0                       # Case 1 exploits the region
    assert push.valid and push.max_dphi1 < 0.0           # Case 2 does not
    assert push.velocity < impact.velocity


def evaluate_in_chunks(ev, chunk):
    """Evaluator that splits the batch like a worker pool would, last chunk first."""
    def run(X):
        parts = [(i, ev(X[i:i + chunk])) for i in range(0, len(X), chunk)][::-1]
        parts.sort(key=lambda p: p[0])
        return Evaluation(*(np.concatenate([getattr(p, f) for _, p in parts])
                            for f in ("takeoff", "takeoff_velocity", "max_dphi1", "takeoff_time")))
    return run


def _same(r1, r2):
    assert np.array_equal(r1.x, r2.x)
    assert np.array_equal(r1.population, r2.population)
    assert np.array_equal(history_table(r1.history), history_table(r2.history), equal_nan=True)
    assert r1.n_simulations == r2.n_simulations and r1.velocity == r2.velocity


@pytest.mark.parametrize("case", ["impact", "push"])
def test_same_seed_same_result_bit_for_bit_whatever_the_chunking(case):
    s = small(generations=40)
    a = optimize(SyntheticKick(2), s, seed=42, case=case)
    b = optimize(SyntheticKick(2), s, seed=42, case=case)
    c = optimize(evaluate_in_chunks(SyntheticKick(2), 7), s, seed=42, case=case)
    _same(a, b)
    _same(a, c)
    d = optimize(SyntheticKick(2), s, seed=43, case=case)
    assert not np.array_equal(a.population, d.population)
    assert a.seed == 42


def test_seed_none_is_recorded_and_reproduces():
    s = small(generations=15)
    a = optimize(SyntheticKick(2), s, seed=None)
    b = optimize(SyntheticKick(2), s, seed=a.seed)
    _same(a, b)


@pytest.mark.parametrize("call", [3, 9])
def test_ctrl_c_in_the_evaluator_keeps_the_best_seen(call):
    s = small(exact_budget=True, generations=50)
    ev = SyntheticKick(2, interrupt_on_call=call)
    r = optimize(ev, s, seed=8)
    assert r.interrupted
    seen_rows = np.concatenate(ev.rows)
    seen_v = np.concatenate(ev.velocities)
    i = int(np.argmax(seen_v))
    assert r.velocity == seen_v[i] and np.array_equal(r.x, seen_rows[i])
    # call 1 is the initial population, call k >= 2 the trials of generation k - 1
    assert r.generations_completed == call - 2 == len(r.history)
    assert r.n_simulations == len(seen_rows)
    full = optimize(SyntheticKick(2), s, seed=8)
    assert r.history == full.history[: len(r.history)]


def test_ctrl_c_in_the_progress_callback_and_before_any_result():
    s = small(exact_budget=True, generations=50)

    def stop_at_5(info):
        if info.generation == 5:
            raise KeyboardInterrupt

    r = optimize(SyntheticKick(2), s, seed=9, progress=stop_at_5)
    assert r.interrupted and r.generations_completed == 5 and len(r.history) == 5
    assert r.velocity == r.history[-1].best_velocity
    with pytest.raises(KeyboardInterrupt):
        optimize(SyntheticKick(2, interrupt_on_call=1), s, seed=9)


def test_result_plan_history_csv_and_top(tmp_path):
    s = small(generations=40)
    ev = SyntheticKick(2)
    r = optimize(ev, s, seed=10, case="impact")
    plan = r.plan({"note": "test"})
    assert isinstance(plan, KickPlan) and plan.J == pytest.approx(r.J, rel=1e-15)
    assert plan.extra["case"] == "impact" and plan.extra["seed"] == 10
    assert plan.extra["score"] == r.velocity and plan.extra["note"] == "test"
    back = load_plan(save_plan(plan, tmp_path / "plan.yaml"))
    assert np.array_equal(s.layout.from_plan(back), r.x)
    assert back.extra["settings"] == s.to_mapping()
    assert ev.velocity(r.x[None])[0] == r.velocity
    path = write_history_csv(tmp_path / "history.csv", r.history)
    with path.open() as fh:
        rows = list(csv.reader(fh))
    assert tuple(rows[0]) == HISTORY_COLUMNS and len(rows) == 41
    table = history_table(r.history)
    assert np.array_equal(np.array(rows[1:], dtype=float), table, equal_nan=True)
    assert list(table[:, 0]) == list(range(1, 41))
    top = r.top(5)
    assert top[0] == int(np.argmin(r.population_cost))
    assert np.all(np.diff(r.population_cost[top]) >= 0.0)


def test_evaluator_contract_errors():
    def short(X):
        return Evaluation(takeoff=np.ones(len(X) - 1, bool), takeoff_velocity=np.ones(len(X) - 1),
                          max_dphi1=np.ones(len(X) - 1))
    with pytest.raises(EvaluatorError, match="takeoff: evaluator returned shape"):
        optimize(short, small(exact_budget=True), seed=1)

    def no_dphi(X):
        return {"takeoff": np.ones(len(X), bool), "takeoff_velocity": np.ones(len(X))}
    optimize(no_dphi, small(exact_budget=True, generations=2), seed=1, case="impact")
    with pytest.raises(EvaluatorError, match="max_dphi1"):
        optimize(no_dphi, small(exact_budget=True, generations=2), seed=1, case="push")
    with pytest.raises(OptimizerSettingsError, match="case"):
        optimize(no_dphi, small(), seed=1, case="kick")
    with pytest.raises(OptimizerSettingsError, match="seed"):
        optimize(no_dphi, small(), seed=-1)


# --- presets --------------------------------------------------------------------------------

def test_config_file_presets_equal_the_code_presets():
    path = find_config_file()
    assert path is not None and path.name == "optimizer.yaml"
    assert load_presets(path) == PRESETS
    paper = load_preset("paper", path)
    assert (paper.population_size, paper.generations, paper.harmonics) == (200, 200, 10)
    assert (paper.scale_factor, paper.crossover_rate) == (0.6, 0.9)
    assert paper.coef_range_nm == (-2.5, 2.5) and paper.t_f_range_s == (0.02, 0.1)
    assert (paper.horizon_s, paper.alpha, paper.eps, paper.rho) == (0.2, 0.12, 0.012, 10.0)
    assert paper.phi0_low_rad == tuple(b[0] for b in PHI0_BOUNDS)
    assert paper.phi0_high_rad == tuple(b[1] for b in PHI0_BOUNDS)
    assert not paper.exact_budget and not paper.bound_coefficients
    assert load_preset("quick").population_size < paper.population_size


@pytest.mark.parametrize("body, message", [
    ("presets: {paper: {population: 3}}", "presets.paper.population: unknown optimizer setting"),
    ("presets: {paper: {generations: 2.5}}", "presets.paper.generations: expected an integer"),
    ("presets: {paper: {phi0_low_rad: [0, -2, 0]}}", r"presets.paper.phi0_low_rad/phi0_high_rad\[1\]"),
    ("presets: {paper: {t_f_range_s: [0.1, 0.02]}}", "presets.paper.t_f_range_s: need 0 < low <= high"),
    ("presets: {paper: {crossover_rate: 1.5}}", "presets.paper.crossover_rate: must be in"),
    ("presets: {paper: {exact_budget: 1}}", "presets.paper.exact_budget: expected true or false"),
    ("presets: [1, 2]", "presets: expected a mapping"),
    ("optimizer: {ros__parameters: {presets: {q: {rho: 0.5}}}}", "presets.q.rho: must be >= 1"),
])
def test_bad_preset_files_name_the_field(tmp_path, body, message):
    path = tmp_path / "opt.yaml"
    path.write_text(body)
    with pytest.raises(OptimizerSettingsError, match=message) as exc:
        load_presets(path)
    assert "\n" not in str(exc.value)


def test_preset_lookup_and_overrides():
    with pytest.raises(OptimizerSettingsError, match="unknown preset 'fast'"):
        load_preset("fast")
    with pytest.raises(OptimizerSettingsError, match="populaton_size: unknown optimizer setting"):
        PRESETS["quick"].replace(populaton_size=10)
    with pytest.raises(OptimizerSettingsError, match="population_size: must be >= 4"):
        PRESETS["quick"].replace(population_size=3, distinct_from_target=True)
    assert PRESETS["quick"].replace(population_size=12).population_size == 12


def test_initial_population_is_uniform_in_each_range():
    s = PRESETS["paper"]
    X = sample_population(s, 20000, np.random.default_rng(12))
    lay = s.layout
    assert X.shape == (20000, 34)
    for sl, lo, hi in [(lay.coef, -2.5, 2.5), (slice(lay.t_f, lay.t_f + 1), 0.02, 0.1)]:
        v = X[:, sl]
        assert v.min() >= lo and v.max() <= hi
        assert np.mean(v) == pytest.approx((lo + hi) / 2, abs=0.01 * (hi - lo))
        assert np.var(v) == pytest.approx((hi - lo) ** 2 / 12, rel=0.03)
    for i, (lo, hi) in enumerate(PHI0_BOUNDS):
        v = X[:, lay.phi0][:, i]
        assert v.min() >= lo and v.max() <= hi
        assert np.mean(v) == pytest.approx((lo + hi) / 2, abs=0.01 * (hi - lo))


def _noisy(cost, width, seed):
    """A screening cost: ``cost`` plus a deterministic per-row error within +-width."""
    def screened(X):
        c = cost(X)
        u = np.sin(1e3 * X.sum(axis=1) + seed)  # in [-1, 1], the same for the same row
        return c + width * u
    return screened


@pytest.mark.parametrize("seed", range(3))
def test_screened_run_is_the_exact_run_bit_for_bit(seed):
    """A screening cost within a known bound of the exact one: every selection, the bests of
    every generation and the final population are the exact run's, and fewer exact
    evaluations are made than trials."""
    from kick_ros.core.de_solver import Screen
    target = np.linspace(-1.0, 1.0, 6)

    def exact(X):
        return np.sum((X - target) ** 2, axis=1) + 0.1 * np.sum(np.cos(5 * X), axis=1)

    width = 1e-3
    runs = []
    for screen in (None, Screen(exact=exact, uncertainty=lambda c, a: np.full(c.shape, 1.01 * width))):
        rng = np.random.default_rng(seed)
        snaps = []
        r = de_minimize(exact if screen is None else _noisy(exact, width, seed),
                        rng.uniform(-3, 3, (30, 6)), generations=150, scale_factor=0.6,
                        crossover_rate=0.9, rng=rng, violation=lambda X: np.abs(X[:, 0] + 1.0),
                        tolerance=lambda n: 2.0 * 0.99 ** n, screen=screen,
                        on_generation=lambda s: snaps.append((s.best, s.population.X[s.best].copy(),
                                                              s.population.cost[s.best])))
        runs.append((r, snaps))
    (r0, s0), (r1, s1) = runs
    assert np.array_equal(r0.population.X, r1.population.X)
    assert np.array_equal(r0.population.cost, r1.population.cost, equal_nan=True)
    assert np.isfinite(r0.population.cost).sum() > 10
    assert r0.best == r1.best and r0.n_evaluated == r1.n_evaluated
    for a, b in zip(s0, s1):
        assert a[0] == b[0] and np.array_equal(a[1], b[1]) and a[2] == b[2]
    assert r1.n_screen_misses == 0
    assert 0 < r1.n_refined < r1.n_evaluated


def test_a_screen_whose_bound_is_broken_is_counted():
    """A screen that errs by more than its claimed bound: the refined rows outside it count."""
    from kick_ros.core.de_solver import Screen
    exact = lambda X: np.sum(X ** 2, axis=1)  # noqa: E731
    rng = np.random.default_rng(0)
    r = de_minimize(_noisy(exact, 1e-2, 0), rng.uniform(-3, 3, (20, 4)), generations=60,
                    scale_factor=0.6, crossover_rate=0.9, rng=rng,
                    screen=Screen(exact=exact, uncertainty=lambda c, a: np.full(c.shape, 1e-3)))
    assert r.n_screen_misses > 0
