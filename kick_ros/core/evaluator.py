"""The DE's evaluator: a population of design vectors in, the simulated kicks out.

The DE (:mod:`.de`) only sees a batch evaluator, ``X (n, 3h+4) -> results``;
:class:`KickEvaluator` wraps :func:`kick_ros.core.simulate.evaluate_batch`, so that a
distributed engine (:class:`kick_ros.sweep.population.DaskKickEvaluator`) can replace the
evaluation without touching the DE.
"""
from __future__ import annotations

import math
import time

import numpy as np

from .params import RobotParams
from .simulate import BATCH_METHOD, DEFAULT_HMAX_S, BatchResult, batch_tolerances, evaluate_batch

__all__ = ["KickEvaluator"]


class KickEvaluator:
    """The population-to-results interface of the DE: ``X (n, 3h+4) -> BatchResult``.

    Wraps :func:`kick_ros.core.simulate.evaluate_batch` (numba threads, deterministic per
    row whatever ``workers``) and counts the kicks and the seconds spent simulating;
    ``method`` picks its integrator (:data:`kick_ros.core.simulate.METHODS`), and with it
    the tolerances unless given (:data:`kick_ros.core.simulate.BATCH_TOLERANCES`).
    """

    def __init__(self, *, h: int, params: RobotParams | None = None, horizon: float = 0.2,
                 workers: int | None = None, rtol: float | None = None,
                 atol: float | None = None, hmax: float = DEFAULT_HMAX_S,
                 stop_when_dphi1_positive: bool = False, method: str = BATCH_METHOD,
                 last_contact: bool = False) -> None:
        self.h = int(h)
        self.params = params or RobotParams()
        self.horizon = float(horizon)
        self.workers = workers
        # the method's screening tolerances unless given (BATCH_TOLERANCES)
        self.rtol, self.atol = batch_tolerances(str(method), rtol, atol)
        self.hmax = float(hmax)
        self.stop_when_dphi1_positive = bool(stop_when_dphi1_positive)
        self.method = str(method)
        self.last_contact = bool(last_contact)
        self.n_kicks = 0
        self.n_calls = 0
        self.seconds = 0.0

    def __call__(self, X: np.ndarray) -> BatchResult:
        t0 = time.perf_counter()
        out = self._evaluate(X)
        self.seconds += time.perf_counter() - t0
        self.n_kicks += int(np.shape(X)[0])
        self.n_calls += 1
        return out

    def _evaluate(self, X: np.ndarray) -> BatchResult:
        """The batch itself; a distributed evaluator overrides this (same rows, same results)."""
        return evaluate_batch(X, h=self.h, params=self.params, horizon=self.horizon,
                              workers=self.workers, rtol=self.rtol, atol=self.atol, hmax=self.hmax,
                              stop_when_dphi1_positive=self.stop_when_dphi1_positive,
                              method=self.method, last_contact=self.last_contact)

    @property
    def kicks_per_second(self) -> float:
        """Simulated kicks per second of simulation time (nan before the first call)."""
        return self.n_kicks / self.seconds if self.seconds > 0.0 else math.nan
