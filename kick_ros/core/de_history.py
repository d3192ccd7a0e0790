"""The DE's convergence record: one :class:`GenerationInfo` per generation, and the
``history.csv`` of a run folder."""
from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

__all__ = ["HISTORY_COLUMNS", "GenerationInfo", "history_table", "write_history_csv"]

#: Columns of :func:`history_table` and of the history CSV.
HISTORY_COLUMNS = ("generation", "best_velocity", "feasible_fraction", "beta", "best_J", "n_simulated")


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
        best_cost: xi-bar of the best (:mod:`kick_ros.core.kick_objective`; inf if no one
            is feasible).
    """

    generation: int
    generations: int
    best_velocity: float
    feasible_fraction: float
    beta: float
    best_J: float
    n_simulated: int
    best_cost: float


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
