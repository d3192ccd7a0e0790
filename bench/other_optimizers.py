"""Other optimisers on the kick problem, for comparisons at equal J and equal simulations.

Every method here meets the torque budget exactly: a candidate's sine coefficients are
rescaled so that ``J == alpha`` (J is analytic, :func:`kick_ros.core.plan_budget.scale_to_budget`),
so no method profits from the paper's tolerance. ``alpha`` is a parameter: the paper's
effective budget at the end of a run is ``alpha + eps`` (its tolerance lets J reach that).

Methods (:data:`METHODS`):

* ``de`` -- the paper's DE (best/1/bin, :func:`kick_ros.core.de.optimize`) in exact-budget
  mode, F and C as given (paper: 0.6, 0.9);
* ``cma`` -- CMA-ES (the ``cma`` package) with IPOP restarts (population doubled at each
  restart, new random start; sigma0 = 0.3, coefficients started in [-1, 1], u in [0, 1];
  a restart also when the best has not improved by 1e-4 m/s in 30 iterations) on a
  box-bounded encoding;
* ``scipy-de`` -- :func:`scipy.optimize.differential_evolution` (its defaults: best1bin with
  dithered F in [0.5, 1), recombination 0.7, Latin hypercube start; no polishing).

Encoding for ``cma`` and ``scipy-de``: ``z = [c (3h), u (4)]``; the coefficients ``c`` are
free (only their direction matters after rescaling), ``u`` in [0, 1] maps linearly to
``t_f`` and the three initial angles within the settings' ranges. Every method is charged one
simulation per candidate evaluated and stops at ``max_simulations``.

The objective is :func:`kick_ros.core.kick_objective.kick_cost` (real kicks by -velocity; Case 2
penalised by the time of the first dphi1/dt > 0; failures last), the same for every method.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from kick_ros.core.plan_budget import scale_to_budget, torque_consumption
from kick_ros.core.de import optimize
from kick_ros.core.kick_objective import CASES, FAILURE_COST, kick_cost
from kick_ros.core.design import OptimizerSettings
from kick_ros.core.errors import OptimizerSettingsError

__all__ = ["METHODS", "MethodResult", "BudgetExhausted", "BudgetedKickObjective", "run_method"]

METHODS = ("de", "cma", "scipy-de")


class BudgetExhausted(Exception):
    """Raised inside an optimiser's loop when the simulation budget is spent."""


@dataclass
class MethodResult:
    """Best kick a method found.

    Attributes:
        method, case, seed: what ran.
        x: best design vector (3h+4,), J == alpha; velocity (m/s) and takeoff_time (s) at the
            screening tolerances (nan if no real kick was found).
        J: its torque consumption, N^2 m^2 s.
        n_simulations: kicks simulated. wall_time_s: whole run.
        trace: (simulations so far, best velocity so far) after every batch.
        info: method-specific details (restarts, population size, ...).
    """

    method: str
    case: str
    seed: int
    x: np.ndarray
    velocity: float
    takeoff_time: float
    J: float
    n_simulations: int
    wall_time_s: float
    trace: list[tuple[int, float]] = field(default_factory=list)
    info: dict[str, Any] = field(default_factory=dict)


class BudgetedKickObjective:
    """Encoded candidates -> kick cost, at J == alpha, counting simulations against a budget.

    ``evaluate`` is a batch evaluator (X (n, 3h+4) -> results with ``takeoff``,
    ``takeoff_velocity``, ``max_dphi1``, ``takeoff_time``, optionally ``t_dphi1_positive``).
    A batch that would exceed the budget is cut to what is left; once nothing is left,
    :class:`BudgetExhausted` is raised.
    """

    def __init__(self, evaluate: Callable[[np.ndarray], Any], settings: OptimizerSettings, *,
                 case: str, alpha: float, max_simulations: int) -> None:
        if case not in CASES:
            raise OptimizerSettingsError(f"case: expected one of {', '.join(CASES)}, got {case!r}")
        self.evaluate, self.s, self.case = evaluate, settings, case
        self.alpha, self.max_simulations = float(alpha), int(max_simulations)
        h = settings.harmonics
        self.h, self.dim = h, 3 * h + 4
        lo, hi = settings.lower, settings.upper
        self.u_lo, self.u_span = lo[3 * h:], hi[3 * h:] - lo[3 * h:]
        self.n = 0
        self.best_cost, self.best_x, self.best_tt = math.inf, None, math.nan
        self.trace: list[tuple[int, float]] = []

    def decode(self, Z: np.ndarray) -> np.ndarray:
        """Design vectors (n, 3h+4) at J == alpha from encoded rows (u clipped to [0, 1])."""
        Z = np.atleast_2d(np.asarray(Z, dtype=float))
        X = np.empty_like(Z)
        X[:, :3 * self.h] = Z[:, :3 * self.h]
        X[:, 3 * self.h:] = self.u_lo + np.clip(Z[:, 3 * self.h:], 0.0, 1.0) * self.u_span
        zero = ~np.any(X[:, :3 * self.h] != 0.0, axis=1)
        X[zero, 0] = 1.0  # an all-zero torque has no direction: give it one
        return scale_to_budget(X, h=self.h, alpha=self.alpha)

    def cost_of_designs(self, X: np.ndarray) -> np.ndarray:
        """Cost of design vectors (already at the budget); charges the budget."""
        left = self.max_simulations - self.n
        if left <= 0:
            raise BudgetExhausted
        return self.evaluate_designs(X[:left])[1]

    def evaluate_designs(self, X: np.ndarray) -> tuple[Any, np.ndarray]:
        """(evaluator results, cost) of design vectors; counts them and tracks the best."""
        out = self.evaluate(X)
        self.n += X.shape[0]
        tv = getattr(out, "t_dphi1_positive", None)
        cost = kick_cost(out.takeoff, out.takeoff_velocity, out.max_dphi1, case=self.case,
                         t_violation=tv, horizon=self.s.horizon_s)
        i = int(np.argmin(cost))
        if cost[i] < self.best_cost:
            self.best_cost, self.best_x = float(cost[i]), X[i].copy()
            self.best_tt = float(out.takeoff_time[i])
        self.trace.append((self.n, -self.best_cost if self.best_cost < 0 else math.nan))
        return out, cost

    def __call__(self, Z: np.ndarray) -> np.ndarray:
        return self.cost_of_designs(self.decode(Z))

    def random_start(self, rng: np.random.Generator) -> np.ndarray:
        """A random encoded point: coefficients uniform in [-1, 1] (a random direction of
        norm ~ sqrt(h); the scale is irrelevant after rescaling), u uniform in [0, 1]."""
        return np.concatenate([rng.uniform(-1.0, 1.0, 3 * self.h), rng.uniform(0.0, 1.0, 4)])


def run_method(method: str, evaluate: Callable[[np.ndarray], Any], settings: OptimizerSettings, *,
               case: str, seed: int, max_simulations: int, alpha: float | None = None,
               population_size: int | None = None) -> MethodResult:
    """Run one method on one case with a simulation budget; J == alpha for every candidate.

    ``settings`` gives h, the ranges, F and C (for ``de``) and the horizon; ``alpha``
    defaults to ``settings.alpha``. ``population_size`` defaults to settings' N for ``de``
    and ``scipy-de`` (rounded to a multiple of the dimension for scipy) and 40 for ``cma``.
    For ``de`` the budget fixes the generations: L = max_simulations / N - 1.
    """
    if method not in METHODS:
        raise OptimizerSettingsError(f"method: expected one of {', '.join(METHODS)}, got {method!r}")
    alpha = settings.alpha if alpha is None else float(alpha)
    t0 = time.perf_counter()
    obj = BudgetedKickObjective(evaluate, settings, case=case, alpha=alpha,
                                max_simulations=max_simulations)
    info: dict[str, Any] = {}
    if method == "de":
        N = population_size or settings.population_size
        L = max(1, max_simulations // N - 1)
        s = settings.replace(population_size=N, generations=L, exact_budget=True, alpha=alpha)
        r = optimize(lambda X: _charge(obj, X), s, case=case, seed=seed)
        info.update(population_size=N, generations=L, scale_factor=s.scale_factor,
                    crossover_rate=s.crossover_rate)
        x, v, tt = r.x, r.velocity if r.valid else math.nan, r.takeoff_time
    else:
        runner = _cma if method == "cma" else _scipy_de
        try:
            runner(obj, seed, population_size, info)
        except BudgetExhausted:
            pass
        x = obj.best_x if obj.best_x is not None else obj.decode(obj.random_start(np.random.default_rng(seed)))[0]
        v = -obj.best_cost if obj.best_cost < 0 else math.nan
        tt = obj.best_tt
    J = float(torque_consumption(x, h=settings.harmonics)[0])
    return MethodResult(method=method, case=case, seed=int(seed), x=np.asarray(x).copy(),
                        velocity=float(v), takeoff_time=float(tt), J=J, n_simulations=obj.n,
                        wall_time_s=time.perf_counter() - t0, trace=obj.trace, info=info)


def _charge(obj: BudgetedKickObjective, X: np.ndarray) -> Any:
    """The DE's evaluator: results passed through after charging the budget."""
    if X.shape[0] > obj.max_simulations - obj.n:  # the DE's size is fixed by the budget
        raise BudgetExhausted
    return obj.evaluate_designs(X)[0]


#: CMA-ES restarts when its best has not improved by this (m/s) in this many iterations.
_STAGNATION_MS = 1e-4
_STAGNATION_ITERATIONS = 30


def _cma(obj: BudgetedKickObjective, seed: int, popsize: int | None, info: dict[str, Any]) -> None:
    import cma

    rng = np.random.default_rng(seed)
    d = obj.dim
    lo = [-np.inf] * (d - 4) + [0.0] * 4
    hi = [np.inf] * (d - 4) + [1.0] * 4
    pop = popsize or 40
    restarts = 0
    while True:
        es = cma.CMAEvolutionStrategy(obj.random_start(rng), 0.3, {
            "bounds": [lo, hi], "popsize": pop, "seed": int(rng.integers(1, 2**31 - 1)),
            "verbose": -9, "tolfun": 1e-9, "tolx": 1e-10})
        run_best, since = math.inf, 0
        while not es.stop():
            Z = np.array(es.ask())
            cost = obj(Z)
            if cost.shape[0] < Z.shape[0]:  # the budget cut the batch: done
                raise BudgetExhausted
            es.tell(list(Z), list(np.minimum(cost, FAILURE_COST)))
            # stagnation: no gain of STAGNATION_MS in STAGNATION_ITERATIONS iterations
            if float(cost.min()) < run_best - _STAGNATION_MS:
                run_best, since = float(cost.min()), 0
            else:
                since += 1
                if since >= _STAGNATION_ITERATIONS:
                    break
        restarts += 1
        info["restarts"] = restarts
        info["final_popsize"] = pop
        pop *= 2


def _scipy_de(obj: BudgetedKickObjective, seed: int, popsize: int | None, info: dict[str, Any]) -> None:
    from scipy.optimize import differential_evolution

    d = obj.dim
    a_lo, a_hi = obj.s.coef_range_nm
    bounds = [(a_lo, a_hi)] * (d - 4) + [(0.0, 1.0)] * 4
    n_pop = popsize or obj.s.population_size
    mult = max(1, round(n_pop / d))
    per_gen = mult * d
    maxiter = max(1, obj.max_simulations // per_gen - 1)
    info.update(population_size=per_gen, generations=maxiter, strategy="best1bin",
                mutation=(0.5, 1.0), recombination=0.7)

    def f(Zt: np.ndarray) -> np.ndarray:  # vectorized: Zt is (d, S)
        cost = obj(Zt.T)
        if cost.shape[0] < Zt.shape[1]:
            raise BudgetExhausted
        return cost

    differential_evolution(f, bounds, popsize=mult, maxiter=maxiter, tol=0.0, atol=0.0,
                           seed=int(seed), polish=False, vectorized=True, updating="deferred",
                           init="latinhypercube")
