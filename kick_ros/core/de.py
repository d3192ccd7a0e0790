"""The paper's optimiser: differential evolution best/1/bin with a shrinking torque budget.

Section III of shared/paper/kicking-motion-strategy.md, eq. (13)-(18), written against an
abstract batch evaluator so the simulator (or a distributed engine) plugs in from outside.

Two layers:

* :func:`de_minimize` -- the DE loop itself on any cost: step (1) initial population, then for
  n = 1..L: a) simulate the individuals that meet the tolerance and are not simulated yet (the
  others get xi = inf without simulation), pick the best (smallest xi, else smallest J_c);
  b) M_k = X_best + F (X_r1 - X_r2), r1 != r2, both != best; c) binomial crossover (16) with
  R <= C or l = l_rand, then bound repair and an optional transform; d) one batch evaluation of
  the trials that meet the tolerance, survivors by (17) or (18).
* :func:`optimize` -- the kick problem on top: design vector of :mod:`.design`, beta(n) and
  J_c of :mod:`.budget`, the take-off objective, presets, progress, history, Ctrl-C.

Objective (the paper minimises xi-bar = 1/v; the cost here is ordered the same way for real
kicks and keeps failures apart from them):

* a real kick (took off, finite v > 0, and in Case 2 max dphi1/dt < 0): ``cost = -v`` (< 0);
* Case 2 kick that broke (20) (dphi1/dt > 0 seen before take-off): when the evaluator reports
  the time of the violation (``t_dphi1_positive``, as :func:`kick_ros.core.simulate.evaluate_batch`
  does), ``cost = PENALTY_OFFSET + 1 - t_violation / horizon`` (in [1, 2]: a later violation
  ranks better; the same whether the simulator stopped the kick at the violation or ran it on);
  otherwise, for a kick that took off with v > 0, ``cost = PENALTY_OFFSET + min(max_dphi1,
  PENALTY_CAP)`` (>= 1; a smaller violation ranks better; nan max_dphi1 counts as the cap);
* failure (no take-off within the horizon, or v <= 0, or v not finite): ``cost = FAILURE_COST``
  (1e9; all failures tie);
* budget not met in the current generation: ``cost = inf`` (not simulated, as in the paper).

So every real kick ranks above every penalised kick, which ranks above every failure.

Randomness: one :class:`numpy.random.Generator` from the seed, drawn in a fixed order per
generation (pairs r1, r2; N x D uniforms R; N indices l_rand) that never depends on the
evaluator, so the same seed gives the same run bit for bit whatever the evaluator's workers.
"""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Protocol, Sequence

import numpy as np

from .plan_budget import beta_schedule, budget_violation, scale_to_budget, torque_consumption
from .design import PRESETS, OptimizerSettings, repair_halfway, sample_population
from .errors import EvaluatorError, OptimizerSettingsError
from .plan import KickPlan

__all__ = [
    "CASES", "PENALTY_OFFSET", "PENALTY_CAP", "FAILURE_COST", "HISTORY_COLUMNS",
    "Evaluation", "EvaluationLike", "Evaluator", "kick_cost", "survivor_mask", "best_index",
    "pick_difference_pairs", "binomial_crossover", "DEPopulation", "GenerationState",
    "DECoreResult", "de_minimize", "GenerationInfo", "OptimizeResult", "optimize",
    "history_table", "write_history_csv",
]

#: Cases of the paper: 1 = impact (no constraint), 2 = push (constraint (20)).
CASES = ("impact", "push")
#: Cost of a Case 2 kick that breaks (20) is PENALTY_OFFSET + violation (rad/s), capped.
PENALTY_OFFSET = 1.0
PENALTY_CAP = 1.0e6
#: Cost of a failed kick (no take-off, v <= 0): worse than every real or penalised kick.
FAILURE_COST = 1.0e9
#: Columns of :func:`history_table` and of the history CSV.
HISTORY_COLUMNS = ("generation", "best_velocity", "feasible_fraction", "beta", "best_J", "n_simulated")

# Columns of the per-individual record the kick problem keeps beside the cost.
_AUX = ("takeoff", "takeoff_velocity", "takeoff_time", "max_dphi1")


class EvaluationLike(Protocol):
    """What a batch evaluator returns: arrays of length n (BatchResult of docs/core_api.md fits).

    ``takeoff`` bool, ``takeoff_velocity`` m/s (nan without take-off), ``max_dphi1`` rad/s
    (max of dphi1/dt over (0, take-off]; needed for Case 2), ``takeoff_time`` s (optional).
    """

    takeoff: np.ndarray
    takeoff_velocity: np.ndarray
    max_dphi1: np.ndarray


@dataclass(frozen=True)
class Evaluation:
    """A plain batch result, for synthetic evaluators and tests (see :class:`EvaluationLike`)."""

    takeoff: np.ndarray
    takeoff_velocity: np.ndarray
    max_dphi1: np.ndarray
    takeoff_time: np.ndarray | None = None


#: A batch evaluator: design vectors (n, 3h+4) -> results of length n, deterministic per row.
Evaluator = Callable[[np.ndarray], EvaluationLike]


# --- the objective ----------------------------------------------------------------------

def kick_cost(takeoff: np.ndarray, velocity: np.ndarray, max_dphi1: np.ndarray | None, *,
              case: str, t_violation: np.ndarray | None = None,
              horizon: float = 0.2) -> np.ndarray:
    """Cost (lower is better) of simulated kicks; see the module docstring for the tiers.

    ``takeoff`` bool (n,), ``velocity`` m/s (n,), ``max_dphi1`` rad/s (n,) or None (Case 1).

    Case 2 with ``t_violation`` (s, (n,), nan where dphi1/dt > 0 was never seen before
    take-off; the simulator's ``t_dphi1_positive``): a kick that breaks (20) costs
    ``PENALTY_OFFSET + 1 - t_violation / horizon`` (in [1, 2]: the later the violation, the
    better), whether or not it then took off, so the ranking is the same whether the
    simulator ran such a kick to its take-off or stopped it at the violation. A kick with no
    recorded violation time that still has ``max_dphi1 >= 0`` costs ``PENALTY_OFFSET + 1``.
    Without ``t_violation`` a broken kick that took off costs ``PENALTY_OFFSET +
    min(max_dphi1, PENALTY_CAP)`` (graded by the size of the violation).
    """
    if case not in CASES:
        raise OptimizerSettingsError(f"case: expected one of {', '.join(CASES)}, got {case!r}")
    takeoff = np.asarray(takeoff, dtype=bool)
    v = np.asarray(velocity, dtype=float)
    with np.errstate(invalid="ignore"):
        real = takeoff & np.isfinite(v) & (v > 0.0)
    cost = np.full(v.shape, FAILURE_COST)
    cost[real] = -v[real]
    if case == "push":
        if max_dphi1 is None:
            raise EvaluatorError("max_dphi1: Case 2 (push) needs max dphi1/dt per kick, got none")
        md = np.asarray(max_dphi1, dtype=float)
        if t_violation is not None:
            tv = np.asarray(t_violation, dtype=float)
            with np.errstate(invalid="ignore"):
                timed = np.isfinite(tv) & (tv >= 0.0)
                broken_late = real & ~timed & ~(md < 0.0)
            cost[timed] = PENALTY_OFFSET + 1.0 - np.clip(tv[timed] / horizon, 0.0, 1.0)
            cost[broken_late] = PENALTY_OFFSET + 1.0
            return cost
        with np.errstate(invalid="ignore"):
            broken = real & ~(md < 0.0)
        viol = np.clip(np.nan_to_num(md[broken], nan=PENALTY_CAP), 0.0, PENALTY_CAP)
        cost[broken] = PENALTY_OFFSET + viol
    return cost


# --- the DE operators ---------------------------------------------------------------------

def survivor_mask(cost_x: np.ndarray, cost_u: np.ndarray, jc_x: np.ndarray,
                  jc_u: np.ndarray) -> np.ndarray:
    """True where the trial U_k replaces X_k.

    Costs are xi-bar with ``inf`` for individuals outside the budget tolerance. If either is
    finite, rule (17): U wins when cost(U) <= cost(X). If both are inf, rule (18): U wins when
    J_c(U) <= J_c(X).
    """
    cost_x, cost_u = np.asarray(cost_x, dtype=float), np.asarray(cost_u, dtype=float)
    either = np.isfinite(cost_x) | np.isfinite(cost_u)
    return np.where(either, cost_u <= cost_x, np.asarray(jc_u) <= np.asarray(jc_x))


def best_index(cost: np.ndarray, jc: np.ndarray) -> int:
    """Index of the best individual: smallest finite cost; if none is finite, smallest J_c.

    Ties go to the lowest index.
    """
    cost = np.asarray(cost, dtype=float)
    if np.isfinite(cost).any():
        return int(np.argmin(cost))
    return int(np.argmin(np.asarray(jc, dtype=float)))


def _skip_excluded(u: np.ndarray, excluded_sorted: np.ndarray) -> np.ndarray:
    """Map u in [0, n - e) to the u-th smallest index not in the (sorted, distinct) exclusions."""
    out = u.copy()
    for c in range(excluded_sorted.shape[1]):
        out += out >= excluded_sorted[:, c]
    return out


def pick_difference_pairs(rng: np.random.Generator, n: int, best: int, *,
                          distinct_from_target: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """r1, r2 (n,) for each target k: r1 != r2, both != best (and != k if asked), uniform.

    Draws exactly two arrays of n integers, so the generator's use is fixed.
    """
    k = np.arange(n)
    sentinel = n  # an exclusion at n never shifts an index in 0..n-1
    if distinct_from_target:
        excl = np.stack([np.full(n, best), k], axis=1)
        excl.sort(axis=1)
        excl[excl[:, 0] == excl[:, 1], 1] = sentinel
    else:
        excl = np.full((n, 1), best)
    n_excl = np.sum(excl < n, axis=1)
    r1 = _skip_excluded(rng.integers(0, n - n_excl), excl)
    excl2 = np.sort(np.concatenate([excl, r1[:, None]], axis=1), axis=1)
    r2 = _skip_excluded(rng.integers(0, n - n_excl - 1), excl2)
    return r1, r2


def binomial_crossover(rng: np.random.Generator, target: np.ndarray, mutant: np.ndarray,
                       crossover_rate: float) -> np.ndarray:
    """Eq. (16): U_lk = M_lk if R_lk <= C or l = l_rand, else X_lk. Draws R then l_rand."""
    n, d = target.shape
    take = rng.random((n, d)) <= crossover_rate
    take[np.arange(n), rng.integers(0, d, size=n)] = True
    return np.where(take, mutant, target)


# --- the DE loop --------------------------------------------------------------------------

@dataclass(frozen=True)
class DEPopulation:
    """One generation's individuals and what is known about them.

    Attributes:
        X: design vectors (N, D).
        jc: constraint violation J_c (N,), >= 0 (zeros when unconstrained).
        simulated: whether each individual has been evaluated (N,).
        cost: evaluated cost (N,), nan where not simulated.
        aux: per-individual record from the evaluator (N, k), nan where not simulated.
    """

    X: np.ndarray
    jc: np.ndarray
    simulated: np.ndarray
    cost: np.ndarray
    aux: np.ndarray

    def effective_cost(self, beta: float) -> np.ndarray:
        """xi-bar under tolerance beta: the cost where J_c <= beta (and simulated), else inf."""
        return np.where((self.jc <= beta) & self.simulated, self.cost, np.inf)


@dataclass(frozen=True)
class GenerationState:
    """What the loop passes to ``on_generation`` after each generation's selection."""

    generation: int
    population: DEPopulation
    beta: float
    best: int
    n_evaluated: int

    @property
    def effective_cost(self) -> np.ndarray:
        return self.population.effective_cost(self.beta)


@dataclass(frozen=True)
class DECoreResult:
    """Outcome of :func:`de_minimize`.

    ``population`` is judged under ``beta``; ``best`` indexes it. ``generations_completed``
    counts generations whose selection finished (0 if interrupted during the first).
    """

    population: DEPopulation
    beta: float
    best: int
    generations_completed: int
    interrupted: bool
    n_evaluated: int


def _call_evaluate(evaluate: Callable[[np.ndarray], Any], X: np.ndarray,
                   n_aux: int) -> tuple[np.ndarray, np.ndarray]:
    out = evaluate(X)
    cost, aux = out if isinstance(out, tuple) else (out, np.empty((X.shape[0], 0)))
    cost = np.asarray(cost, dtype=float)
    aux = np.asarray(aux, dtype=float).reshape(X.shape[0], -1) if np.size(aux) else np.empty((X.shape[0], 0))
    if cost.shape != (X.shape[0],):
        raise EvaluatorError(f"cost: evaluator returned shape {cost.shape} for {X.shape[0]} rows")
    if aux.shape[1] != n_aux:
        raise EvaluatorError(f"aux: evaluator returned {aux.shape[1]} columns, expected {n_aux}")
    if not np.all(np.isfinite(cost)):
        raise EvaluatorError(f"cost: evaluator returned a non-finite cost at row "
                             f"{int(np.flatnonzero(~np.isfinite(cost))[0])}")
    return cost, aux


def de_minimize(evaluate: Callable[[np.ndarray], Any], initial: np.ndarray, *, generations: int,
                scale_factor: float, crossover_rate: float, rng: np.random.Generator,
                violation: Callable[[np.ndarray], np.ndarray] | None = None,
                tolerance: Callable[[int], float] | None = None,
                repair: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
                transform: Callable[[np.ndarray], np.ndarray] | None = None,
                distinct_from_target: bool = False, n_aux: int = 0,
                on_generation: Callable[[GenerationState], None] | None = None) -> DECoreResult:
    """Minimise a cost with the paper's best/1/bin DE and tolerance-scheduled constraint.

    Args:
        evaluate: X (m, D) -> cost (m,) finite, or (cost, aux (m, n_aux)); called once per
            step on the rows that need it (never with zero rows).
        initial: the initial population (N, D); ``transform`` is applied to it.
        generations: L.
        scale_factor, crossover_rate: F and C.
        rng: the only source of randomness.
        violation: X -> J_c (m,) >= 0; None means every individual is feasible.
        tolerance: n -> beta(n); None means inf (any finite J_c is accepted).
        repair: (U, base (D,)) -> U, bound handling of the trials.
        transform: X -> X applied to every new individual (e.g. exact-budget rescaling).
        distinct_from_target: also require r1, r2 != k.
        n_aux: number of aux columns ``evaluate`` returns.
        on_generation: called after each generation's selection.

    A KeyboardInterrupt inside the loop (evaluator or callback) stops it and returns the last
    complete population with ``interrupted=True``; raised before the initial population is
    evaluated, it propagates (there is nothing to return).
    """
    X0 = np.array(initial, dtype=float, copy=True)
    if X0.ndim != 2 or X0.shape[0] < (4 if distinct_from_target else 3):
        raise OptimizerSettingsError(f"initial: expected a population of shape (N >= 3, D), got {X0.shape}")
    if transform is not None:
        X0 = transform(X0)
    n, d = X0.shape
    jc_of = (lambda X: np.zeros(X.shape[0])) if violation is None else violation
    pop = DEPopulation(X=X0, jc=np.asarray(jc_of(X0), dtype=float), simulated=np.zeros(n, dtype=bool),
                       cost=np.full(n, np.nan), aux=np.full((n, n_aux), np.nan))
    n_eval = 0
    snapshot: tuple[DEPopulation, float, int, int] | None = None
    try:
        for gen in range(1, generations + 1):
            beta = math.inf if tolerance is None else float(tolerance(gen))
            # a) simulate what meets the tolerance and is not known yet; inf for the rest
            need = (pop.jc <= beta) & ~pop.simulated
            if need.any():
                c, a = _call_evaluate(evaluate, pop.X[need], n_aux)
                n_eval += int(need.sum())
                cost, aux, sim = pop.cost.copy(), pop.aux.copy(), pop.simulated.copy()
                cost[need], aux[need], sim[need] = c, a, True
                pop = DEPopulation(X=pop.X, jc=pop.jc, simulated=sim, cost=cost, aux=aux)
            eff = pop.effective_cost(beta)
            m = best_index(eff, pop.jc)
            snapshot = (pop, beta, m, gen - 1)
            # b) mutation around the best, c) crossover, bounds, transform
            r1, r2 = pick_difference_pairs(rng, n, m, distinct_from_target=distinct_from_target)
            base = pop.X[m]
            mutant = base + scale_factor * (pop.X[r1] - pop.X[r2])
            trial = binomial_crossover(rng, pop.X, mutant, crossover_rate)
            if repair is not None:
                trial = repair(trial, base)
            if transform is not None:
                trial = transform(trial)
            # d) evaluate the trials within the tolerance in one batch, select (17)/(18)
            jc_u = np.asarray(jc_of(trial), dtype=float)
            feas_u = jc_u <= beta
            cost_u = np.full(n, np.nan)
            aux_u = np.full((n, n_aux), np.nan)
            if feas_u.any():
                c, a = _call_evaluate(evaluate, trial[feas_u], n_aux)
                n_eval += int(feas_u.sum())
                cost_u[feas_u], aux_u[feas_u] = c, a
            eff_u = np.where(feas_u, cost_u, np.inf)
            win = survivor_mask(eff, eff_u, pop.jc, jc_u)
            pop = DEPopulation(X=np.where(win[:, None], trial, pop.X), jc=np.where(win, jc_u, pop.jc),
                               simulated=np.where(win, feas_u, pop.simulated),
                               cost=np.where(win, cost_u, pop.cost),
                               aux=np.where(win[:, None], aux_u, pop.aux))
            m = best_index(pop.effective_cost(beta), pop.jc)
            snapshot = (pop, beta, m, gen)
            if on_generation is not None:
                on_generation(GenerationState(gen, pop, beta, m, n_eval))
    except KeyboardInterrupt:
        if snapshot is None:
            raise
        pop, beta, m, done = snapshot
        return DECoreResult(pop, beta, m, done, True, n_eval)
    assert snapshot is not None
    pop, beta, m, done = snapshot
    return DECoreResult(pop, beta, m, done, False, n_eval)


# --- the kick problem ---------------------------------------------------------------------

@dataclass(frozen=True)
class GenerationInfo:
    """Progress after one generation (what the CLI shows and the history CSV holds).

    Attributes:
        generation: n, 1..L.
        generations: L.
        best_velocity: take-off velocity of the best individual in m/s; nan if the best is
            not a real kick within the budget (no one feasible, failure, or Case 2 penalty).
        feasible_fraction: share of the population with J_c <= beta(n).
        beta: beta(n), N^2 m^2 s.
        best_J: J of the best individual, N^2 m^2 s.
        n_simulated: kick simulations so far (cumulative).
        best_cost: xi-bar of the best (see module docstring; inf if no one is feasible).
    """

    generation: int
    generations: int
    best_velocity: float
    feasible_fraction: float
    beta: float
    best_J: float
    n_simulated: int
    best_cost: float


@dataclass(frozen=True)
class OptimizeResult:
    """Outcome of :func:`optimize`.

    Attributes:
        x: best design vector (3h+4,).
        velocity: its take-off velocity in m/s (nan without take-off).
        J: its torque consumption in N^2 m^2 s.
        takeoff_time: s (nan without take-off or if the evaluator gave none).
        max_dphi1: rad/s (nan if unknown).
        valid: the best is a real kick within the final tolerance (and meets (20) in Case 2).
        cost: its xi-bar.
        case, seed, settings: what was run.
        n_simulations: kick simulations done.
        generations_completed: generations whose selection finished.
        interrupted: stopped by Ctrl-C (KeyboardInterrupt); the rest is the best so far.
        beta: tolerance the final population was judged under.
        history: one :class:`GenerationInfo` per completed generation.
        population, population_cost, population_J, population_velocity,
        population_takeoff_time: final population (cost inf outside the tolerance; velocity
            and take-off time nan where not simulated), for re-checking the best few.
    """

    x: np.ndarray
    velocity: float
    J: float
    takeoff_time: float
    max_dphi1: float
    valid: bool
    cost: float
    case: str
    seed: int
    settings: OptimizerSettings
    n_simulations: int
    generations_completed: int
    interrupted: bool
    beta: float
    history: list[GenerationInfo] = field(default_factory=list)
    population: np.ndarray = field(default_factory=lambda: np.empty((0, 0)))
    population_cost: np.ndarray = field(default_factory=lambda: np.empty(0))
    population_J: np.ndarray = field(default_factory=lambda: np.empty(0))
    population_velocity: np.ndarray = field(default_factory=lambda: np.empty(0))
    population_takeoff_time: np.ndarray = field(default_factory=lambda: np.empty(0))

    def top(self, k: int) -> np.ndarray:
        """Indices into ``population`` of the k best valid individuals, best first."""
        valid = np.flatnonzero(self.population_cost < 0.0)
        order = valid[np.argsort(self.population_cost[valid], kind="stable")]
        return order[:k]

    def plan(self, extra: dict[str, Any] | None = None) -> KickPlan:
        """The best design as a :class:`KickPlan`, with case, score, J, seed and settings."""
        info: dict[str, Any] = {
            "case": self.case,
            "score": float(self.velocity) if self.valid else None,
            "J": float(self.J),
            "takeoff_time": None if math.isnan(self.takeoff_time) else float(self.takeoff_time),
            "seed": int(self.seed),
            "optimizer": "differential evolution best/1/bin (paper section III)",
            "generations_completed": int(self.generations_completed),
            "n_simulations": int(self.n_simulations),
            "interrupted": bool(self.interrupted),
            "settings": self.settings.to_mapping(),
        }
        info.update(extra or {})
        return self.settings.layout.to_plan(self.x, info)


def _column(ev: Any, name: str, n: int, *, required: bool) -> np.ndarray | None:
    value = getattr(ev, name, None)
    if value is None and isinstance(ev, dict):
        value = ev.get(name)
    if value is None:
        if required:
            raise EvaluatorError(f"{name}: the evaluator's result has no such field")
        return None
    arr = np.asarray(value)
    if arr.shape != (n,):
        raise EvaluatorError(f"{name}: evaluator returned shape {arr.shape} for {n} design vectors")
    return arr


def _kick_core_evaluator(evaluate: Evaluator, case: str,
                         horizon: float) -> Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]:
    def core(X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n = X.shape[0]
        ev = evaluate(X)
        takeoff = _column(ev, "takeoff", n, required=True).astype(bool)  # type: ignore[union-attr]
        v = _column(ev, "takeoff_velocity", n, required=True).astype(float)  # type: ignore[union-attr]
        md = _column(ev, "max_dphi1", n, required=case == "push")
        tt = _column(ev, "takeoff_time", n, required=False)
        tv = _column(ev, "t_dphi1_positive", n, required=False) if case == "push" else None
        md_f = np.full(n, np.nan) if md is None else md.astype(float)
        tt_f = np.full(n, np.nan) if tt is None else tt.astype(float)
        cost = kick_cost(takeoff, v, md_f if md is not None else None, case=case,
                         t_violation=None if tv is None else tv.astype(float), horizon=horizon)
        return cost, np.column_stack([takeoff.astype(float), v, tt_f, md_f])
    return core


def optimize(evaluate: Evaluator, settings: OptimizerSettings | None = None, *, case: str = "impact",
             seed: int | None = None,
             progress: Callable[[GenerationInfo], None] | None = None) -> OptimizeResult:
    """Run the paper's DE on the kick problem.

    Args:
        evaluate: batch evaluator, X (n, 3h+4) -> results with ``takeoff``, ``takeoff_velocity``
            (nan without take-off), ``max_dphi1`` (Case 2) and optionally ``takeoff_time``.
            Called with the rows that meet the budget only, one call per population step.
        settings: an :class:`OptimizerSettings` (default: the ``paper`` preset).
        case: ``"impact"`` (Case 1) or ``"push"`` (Case 2, penalty for dphi1/dt >= 0).
        seed: seed of the generator; None draws one from OS entropy and records it.
        progress: called after each generation with a :class:`GenerationInfo`.

    Returns an :class:`OptimizeResult`; on Ctrl-C the best of the last complete generation
    with ``interrupted=True``.
    """
    settings = PRESETS["paper"] if settings is None else settings
    if not isinstance(settings, OptimizerSettings):
        raise OptimizerSettingsError(f"settings: expected OptimizerSettings, got {type(settings).__name__}")
    if case not in CASES:
        raise OptimizerSettingsError(f"case: expected one of {', '.join(CASES)}, got {case!r}")
    if seed is None:
        seed = int(np.random.SeedSequence().entropy)  # type: ignore[arg-type]
    elif isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise OptimizerSettingsError(f"seed: expected a non-negative integer, got {seed!r}")
    seed = int(seed)
    rng = np.random.default_rng(seed)
    s = settings
    h, L = s.harmonics, s.generations
    lower, upper, bounded = s.lower, s.upper, s.bounded
    history: list[GenerationInfo] = []

    def on_generation(state: GenerationState) -> None:
        info = _info(state, s)
        history.append(info)
        if progress is not None:
            progress(info)

    core = de_minimize(
        _kick_core_evaluator(evaluate, case, s.horizon_s), sample_population(s, s.population_size, rng),
        generations=L, scale_factor=s.scale_factor, crossover_rate=s.crossover_rate, rng=rng,
        violation=lambda X: budget_violation(X, h=h, alpha=s.alpha),
        tolerance=lambda n: float(beta_schedule(n, generations=L, eps=s.eps, rho=s.rho)),
        repair=lambda U, base: repair_halfway(U, base, lower, upper, bounded),
        transform=(lambda X: scale_to_budget(X, h=h, alpha=s.alpha)) if s.exact_budget else None,
        distinct_from_target=s.distinct_from_target, n_aux=len(_AUX), on_generation=on_generation)

    pop, m = core.population, core.best
    eff = pop.effective_cost(core.beta)
    J = torque_consumption(pop.X, h=h)
    return OptimizeResult(
        x=pop.X[m].copy(), velocity=float(pop.aux[m, 1]), J=float(J[m]),
        takeoff_time=float(pop.aux[m, 2]), max_dphi1=float(pop.aux[m, 3]), valid=bool(eff[m] < 0.0),
        cost=float(eff[m]), case=case, seed=seed, settings=s, n_simulations=core.n_evaluated,
        generations_completed=core.generations_completed, interrupted=core.interrupted,
        beta=core.beta, history=history, population=pop.X.copy(), population_cost=eff,
        population_J=J, population_velocity=pop.aux[:, 1].copy(),
        population_takeoff_time=pop.aux[:, 2].copy())


def _info(state: GenerationState, s: OptimizerSettings) -> GenerationInfo:
    pop, m = state.population, state.best
    eff = state.effective_cost
    J_best = float(torque_consumption(pop.X[m], h=s.harmonics)[0])
    return GenerationInfo(
        generation=state.generation, generations=s.generations,
        best_velocity=float(pop.aux[m, 1]) if eff[m] < 0.0 else math.nan,
        feasible_fraction=float(np.mean(pop.jc <= state.beta)), beta=state.beta, best_J=J_best,
        n_simulated=state.n_evaluated, best_cost=float(eff[m]))


def history_table(history: Sequence[GenerationInfo]) -> np.ndarray:
    """History as a float array (n_generations, len(HISTORY_COLUMNS))."""
    return np.array([[getattr(h, c) for c in HISTORY_COLUMNS] for h in history], dtype=float
                    ).reshape(len(history), len(HISTORY_COLUMNS))


def write_history_csv(path: str | Path, history: Sequence[GenerationInfo]) -> Path:
    """Write the convergence history (header :data:`HISTORY_COLUMNS`), one row per generation."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(HISTORY_COLUMNS)
        for h in history:
            writer.writerow([h.generation, repr(h.best_velocity), repr(h.feasible_fraction),
                             repr(h.beta), repr(h.best_J), h.n_simulated])
    return path
