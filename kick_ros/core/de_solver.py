"""Differential evolution best/1/bin with a tolerance-scheduled constraint, on any cost.

The solver of the paper's section III (shared/paper/kicking-motion-strategy.md, eq.
(13)-(18)), free of the kick: the problem comes from outside as a batch cost function, a
constraint violation and its tolerance schedule (the kick problem is :mod:`.de`).

:func:`de_minimize`: step (1) initial population, then for n = 1..L: a) evaluate the
individuals that meet the tolerance and are not evaluated yet (the others get xi = inf
without evaluation), pick the best (smallest xi, else smallest J_c); b) M_k = X_best + F
(X_r1 - X_r2), r1 != r2, both != best; c) binomial crossover (16) with R <= C or l = l_rand,
then bound repair and an optional transform; d) one batch evaluation of the trials that meet
the tolerance, survivors by (17) or (18).

Randomness: one :class:`numpy.random.Generator`, drawn in a fixed order per generation
(pairs r1, r2; N x D uniforms R; N indices l_rand) that never depends on the evaluator, so
the same seed gives the same run bit for bit whatever the evaluator's workers.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from .errors import EvaluatorError, OptimizerSettingsError

__all__ = ["survivor_mask", "best_index", "pick_difference_pairs", "binomial_crossover",
           "DEPopulation", "GenerationState", "DECoreResult", "Screen", "de_minimize"]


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
    n_refined: int = 0
    n_screen_misses: int = 0


@dataclass(frozen=True)
class Screen:
    """A screening evaluation for :func:`de_minimize`: ``evaluate`` (its cost function) is a
    cheap approximation, and every decision it could get wrong is re-decided on ``exact``.

    Attributes:
        exact: X (m, D) -> (cost, aux) of the exact cost function (the run's decisions are
            those it would make alone).
        uncertainty: (cost, aux) of ``evaluate`` -> half-width (m,) >= 0 (inf allowed) of an
            interval around each screened cost that holds the exact one.

    Where a trial's and its target's intervals overlap, both are re-evaluated exactly before (17) decides;
    the best of a population is re-evaluated together with every individual whose interval
    reaches below the best's upper end; the final population is re-evaluated. So as long as the
    intervals hold, every selection, every best and every reported cost are the exact cost
    function's, and the run is the same as with ``exact`` alone, bit for bit.
    """

    exact: Callable[[np.ndarray], Any]
    uncertainty: Callable[[np.ndarray, np.ndarray], np.ndarray]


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


def _refined(refine: Callable[..., np.ndarray], X: np.ndarray, cost: np.ndarray, aux: np.ndarray,
             rival: np.ndarray) -> np.ndarray:
    out = np.asarray(refine(X, cost, aux, rival), dtype=float)
    if out.shape != cost.shape or not np.all(np.isfinite(out)) or np.any(out < cost):
        raise EvaluatorError("refine: must return a finite cost per row, never below the cost given")
    return out


def de_minimize(evaluate: Callable[[np.ndarray], Any], initial: np.ndarray, *, generations: int,
                scale_factor: float, crossover_rate: float, rng: np.random.Generator,
                violation: Callable[[np.ndarray], np.ndarray] | None = None,
                tolerance: Callable[[int], float] | None = None,
                repair: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
                transform: Callable[[np.ndarray], np.ndarray] | None = None,
                distinct_from_target: bool = False, n_aux: int = 0,
                on_generation: Callable[[GenerationState], None] | None = None,
                screen: Screen | None = None,
                refine: Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], np.ndarray] | None = None
                ) -> DECoreResult:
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
        screen: ``evaluate`` is a screening evaluation re-decided on ``screen.exact``
            (:class:`Screen`); None: ``evaluate`` decides alone.
        refine: ``(X, cost, aux, rival) -> cost``, an extra constraint that may only raise a
            cost (a dearer check, e.g. one more simulation): called on evaluated rows with the
            effective cost of the individual each must beat (``rival``; inf for a row that has
            none, as in step a). A trial whose cost is above its rival's loses whatever the
            check says, so ``refine`` may skip it; every individual that enters the population
            has been refined, so the rival's cost already holds its constraint.

    A KeyboardInterrupt inside the loop (evaluator or callback) stops it and returns the last
    complete population with ``interrupted=True``; raised before the initial population is
    evaluated, it propagates (there is nothing to return).
    """
    X0 = np.array(initial, dtype=float, copy=True)
    if X0.ndim != 2 or X0.shape[0] < (4 if distinct_from_target else 3):
        raise OptimizerSettingsError(f"initial: expected a population of shape (N >= 3, D), got {X0.shape}")
    if screen is not None and refine is not None:
        # a screened cost is not yet the cost a constraint check may raise; not combined
        raise OptimizerSettingsError("screen and refine: use one or the other, not both")
    if transform is not None:
        X0 = transform(X0)
    n, d = X0.shape
    jc_of = (lambda X: np.zeros(X.shape[0])) if violation is None else violation
    pop = DEPopulation(X=X0, jc=np.asarray(jc_of(X0), dtype=float), simulated=np.zeros(n, dtype=bool),
                       cost=np.full(n, np.nan), aux=np.full((n, n_aux), np.nan))
    n_eval = 0
    # screening: the half-width of each individual's cost interval (0 = the exact cost)
    err = np.zeros(n)
    refined = [0, 0]  # rows refined, of them outside their interval (the screen's bound broken)

    def exact_rows(X: np.ndarray, rows: np.ndarray, cost: np.ndarray, aux: np.ndarray,
                    e: np.ndarray) -> None:
        """The exact cost of X[rows] into cost, aux (in place), e[rows] = 0."""
        rows = rows[e[rows] > 0.0]
        if rows.size:
            c, a = _call_evaluate(screen.exact, X[rows], n_aux)  # type: ignore[union-attr]
            refined[1] += int(np.sum(np.abs(c - cost[rows]) > e[rows]))
            cost[rows], aux[rows], e[rows] = c, a, 0.0
            refined[0] += int(rows.size)

    def certain_best(p: DEPopulation, b: float) -> tuple[DEPopulation, int]:
        """best_index on exact costs (the best and every rival whose interval reaches it
        re-evaluated exactly)."""
        eff = p.effective_cost(b)
        if screen is None or not np.isfinite(eff).any():
            return p, best_index(eff, p.jc)
        e = np.where(np.isfinite(eff), err, 0.0)
        top = float(np.min(eff + e))
        rows = np.flatnonzero(np.isfinite(eff) & (eff - e <= top))
        cost, aux = p.cost.copy(), p.aux.copy()
        exact_rows(p.X, rows, cost, aux, err)
        p = DEPopulation(X=p.X, jc=p.jc, simulated=p.simulated, cost=cost, aux=aux)
        return p, best_index(p.effective_cost(b), p.jc)

    snapshot: tuple[DEPopulation, float, int, int] | None = None
    try:
        for gen in range(1, generations + 1):
            beta = math.inf if tolerance is None else float(tolerance(gen))
            # a) simulate what meets the tolerance and is not known yet; inf for the rest
            need = (pop.jc <= beta) & ~pop.simulated
            if need.any():
                c, a = _call_evaluate(evaluate, pop.X[need], n_aux)
                if refine is not None:
                    c = _refined(refine, pop.X[need], c, a, np.full(c.shape, np.inf))
                n_eval += int(need.sum())
                cost, aux, sim = pop.cost.copy(), pop.aux.copy(), pop.simulated.copy()
                cost[need], aux[need], sim[need] = c, a, True
                if screen is not None:
                    err[need] = screen.uncertainty(c, a)
                pop = DEPopulation(X=pop.X, jc=pop.jc, simulated=sim, cost=cost, aux=aux)
            pop, m = certain_best(pop, beta)
            eff = pop.effective_cost(beta)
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
            err_u = np.zeros(n)
            if feas_u.any():
                c, a = _call_evaluate(evaluate, trial[feas_u], n_aux)
                if refine is not None:
                    c = _refined(refine, trial[feas_u], c, a, eff[feas_u])
                n_eval += int(feas_u.sum())
                cost_u[feas_u], aux_u[feas_u] = c, a
                if screen is not None:
                    err_u[feas_u] = screen.uncertainty(c, a)
            eff_u = np.where(feas_u, cost_u, np.inf)
            if screen is not None:
                # (17) on two finite costs whose intervals overlap: decide on exact costs
                both = np.isfinite(eff) & np.isfinite(eff_u)
                gap = np.abs(np.where(both, eff_u, 0.0) - np.where(both, eff, 0.0))
                close = np.flatnonzero(both & (gap <= err_u + np.where(both, err, 0.0)))
                if close.size:
                    exact_rows(trial, close, cost_u, aux_u, err_u)
                    cost_x, aux_x = pop.cost.copy(), pop.aux.copy()
                    exact_rows(pop.X, close, cost_x, aux_x, err)
                    pop = DEPopulation(X=pop.X, jc=pop.jc, simulated=pop.simulated, cost=cost_x,
                                       aux=aux_x)
                    eff = pop.effective_cost(beta)
                    eff_u = np.where(feas_u, cost_u, np.inf)
            win = survivor_mask(eff, eff_u, pop.jc, jc_u)
            err = np.where(win, err_u, err)
            pop = DEPopulation(X=np.where(win[:, None], trial, pop.X), jc=np.where(win, jc_u, pop.jc),
                               simulated=np.where(win, feas_u, pop.simulated),
                               cost=np.where(win, cost_u, pop.cost),
                               aux=np.where(win[:, None], aux_u, pop.aux))
            if screen is not None and gen == generations:
                # the final population with exact costs (the re-check ranks it)
                cost, aux = pop.cost.copy(), pop.aux.copy()
                exact_rows(pop.X, np.flatnonzero(pop.simulated), cost, aux, err)
                pop = DEPopulation(X=pop.X, jc=pop.jc, simulated=pop.simulated, cost=cost, aux=aux)
            pop, m = certain_best(pop, beta)
            snapshot = (pop, beta, m, gen)
            if on_generation is not None:
                on_generation(GenerationState(gen, pop, beta, m, n_eval))
    except KeyboardInterrupt:
        if snapshot is None:
            raise
        pop, beta, m, done = snapshot
        return DECoreResult(pop, beta, m, done, True, n_eval, *refined)
    assert snapshot is not None
    pop, beta, m, done = snapshot
    return DECoreResult(pop, beta, m, done, False, n_eval, *refined)
