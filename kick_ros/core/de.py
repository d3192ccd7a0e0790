"""The paper's optimiser on the kick problem: the DE solver (:mod:`.de_solver`) on the
design vector of :mod:`.design`, with beta(n) and J_c of :mod:`.plan_budget` and the
take-off objective of :mod:`.kick_objective`; presets, progress, history, Ctrl-C.

Section III of shared/paper/kicking-motion-strategy.md, written against an abstract batch
evaluator so the simulator (or a distributed engine) plugs in from outside.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from .de_history import GenerationInfo
from .de_solver import GenerationState, Screen, de_minimize
from .design import PRESETS, OptimizerSettings, repair_halfway, sample_population
from .errors import OptimizerSettingsError
from .kick_objective import (CASES, KICK_AUX, Evaluator, ScreenBounds, kick_batch_cost,
                             screen_uncertainty)
from .plan import KickPlan
from .plan_budget import beta_schedule, budget_violation, scale_to_budget, torque_consumption

__all__ = ["OptimizeResult", "optimize"]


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
        n_refined, n_screen_misses: with a screen, the kicks re-simulated by the exact
            evaluator, and how many of them fell outside the screen's bound (0: every
            decision is the exact evaluator's).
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
    n_refined: int = 0
    n_screen_misses: int = 0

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


def optimize(evaluate: Evaluator, settings: OptimizerSettings | None = None, *, case: str = "impact",
             seed: int | None = None,
             progress: Callable[[GenerationInfo], None] | None = None,
             screen: tuple[Evaluator, ScreenBounds] | None = None,
             refine: Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], np.ndarray] | None = None
             ) -> OptimizeResult:
    """Run the paper's DE on the kick problem.

    Args:
        evaluate: batch evaluator, X (n, 3h+4) -> results with ``takeoff``, ``takeoff_velocity``
            (nan without take-off), ``max_dphi1`` (Case 2) and optionally ``takeoff_time``.
            Called with the rows that meet the budget only, one call per population step.
        settings: an :class:`OptimizerSettings` (default: the ``paper`` preset).
        case: ``"impact"`` (Case 1) or ``"push"`` (Case 2, penalty for dphi1/dt >= 0).
        seed: seed of the generator; None draws one from OS entropy and records it.
        progress: called after each generation with a :class:`GenerationInfo`.
        screen: (a cheaper evaluator, its :class:`ScreenBounds` against ``evaluate``): trials
            are simulated by it, and every decision it could get wrong is re-decided by
            ``evaluate`` (:class:`kick_ros.core.de_solver.Screen`), so the run is
            ``evaluate``'s as long as the bounds hold. None: ``evaluate`` alone.
        refine: an extra constraint on the kick that may only raise a cost, checked on the
            trials that would otherwise win (see :func:`.de_solver.de_minimize`;
            :class:`.kick_constraints.KickConstraints` is the kick's).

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

    cost_fn = kick_batch_cost(evaluate, case, s.horizon_s)
    screening = None
    if screen is not None:
        screen_ev, bounds = screen
        screening = Screen(exact=cost_fn, uncertainty=lambda c, a: screen_uncertainty(
            c, a, case=case, horizon=s.horizon_s, bounds=bounds))
        cost_fn = kick_batch_cost(screen_ev, case, s.horizon_s)
    core = de_minimize(
        cost_fn, sample_population(s, s.population_size, rng),
        generations=L, scale_factor=s.scale_factor, crossover_rate=s.crossover_rate, rng=rng,
        violation=lambda X: budget_violation(X, h=h, alpha=s.alpha),
        tolerance=lambda n: float(beta_schedule(n, generations=L, eps=s.eps, rho=s.rho)),
        repair=lambda U, base: repair_halfway(U, base, lower, upper, bounded),
        transform=(lambda X: scale_to_budget(X, h=h, alpha=s.alpha)) if s.exact_budget else None,
        distinct_from_target=s.distinct_from_target, n_aux=len(KICK_AUX), on_generation=on_generation,
        screen=screening, refine=refine)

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
        population_takeoff_time=pop.aux[:, 2].copy(), n_refined=core.n_refined,
        n_screen_misses=core.n_screen_misses)


def _info(state: GenerationState, s: OptimizerSettings) -> GenerationInfo:
    pop, m = state.population, state.best
    eff = state.effective_cost
    J_best = float(torque_consumption(pop.X[m], h=s.harmonics)[0])
    return GenerationInfo(
        generation=state.generation, generations=s.generations,
        best_velocity=float(pop.aux[m, 1]) if eff[m] < 0.0 else math.nan,
        feasible_fraction=float(np.mean(pop.jc <= state.beta)), beta=state.beta, best_J=J_best,
        n_simulated=state.n_evaluated, best_cost=float(eff[m]))
