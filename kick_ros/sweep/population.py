"""One run's population on a Dask cluster: the DE's batch evaluator, in chunks.

:class:`DaskKickEvaluator` is a :class:`kick_ros.core.evaluator.KickEvaluator` whose
batch goes to the cluster as a few tasks of consecutive rows. Each row is simulated by
the same compiled kernel as in the process, and rows are independent, so a run gives the
same result bit for bit as a local run with the same seed (tested).

Chunk size: a task costs a fixed overhead (scheduler round trip, serialisation), measured
by ``bench/sweep_scaling.py overhead`` (:data:`TASK_OVERHEAD_S`); a kick costs
:data:`KICK_S` on one core (quick preset, Case 1). A chunk is made large enough that the
overhead is at most :data:`MAX_OVERHEAD_FRACTION` of its work, and the batch is cut in
at most two chunks per worker thread (two, so a slow chunk does not leave a thread idle).
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..core.evaluator import KickEvaluator
from ..core.simulate import BatchResult, evaluate_batch

__all__ = ["TASK_OVERHEAD_S", "KICK_S", "MAX_OVERHEAD_FRACTION", "chunk_rows",
           "DaskKickEvaluator"]

#: One kick on one core, s (1 / 1,761 kicks/s on the idle machine, docs/optimizer.md, Case 1).
KICK_S = 5.7e-4
#: Extra cost of a task of 50 kicks on a LocalCluster of worker processes over the same kicks
#: in the process, s: 4.9 kicks' worth (``bench/sweep_scaling.py overhead``: 174 ms against
#: 35.8 ms a kick, both slowed alike by a load average of 29), scaled to :data:`KICK_S`.
TASK_OVERHEAD_S = 4.9 * KICK_S
#: The largest share of a chunk's time that the task overhead may take.
MAX_OVERHEAD_FRACTION = 0.1
CHUNKS_PER_THREAD = 2


def chunk_rows(n_rows: int, threads: int, *, task_overhead_s: float = TASK_OVERHEAD_S,
               kick_s: float = KICK_S, max_overhead: float = MAX_OVERHEAD_FRACTION) -> int:
    """Rows per task for a batch of ``n_rows`` on ``threads`` worker threads."""
    if n_rows <= 0:
        return 1
    least = max(1, math.ceil(task_overhead_s / (max_overhead * kick_s)))
    n_chunks = max(1, min(CHUNKS_PER_THREAD * max(1, threads), n_rows // least))
    return math.ceil(n_rows / n_chunks)


class DaskKickEvaluator(KickEvaluator):
    """The DE's evaluator with the batch spread over a Dask cluster in chunks.

    Args:
        client: a ``distributed.Client``.
        chunk: rows per task (None: :func:`chunk_rows` for the cluster's threads).
        threads_per_task: simulator threads inside each task (1 for one-thread workers).
        Other arguments: as :class:`KickEvaluator`.
    """

    def __init__(self, client: Any, *, h: int, chunk: int | None = None,
                 threads_per_task: int = 1, **kwargs: Any) -> None:
        super().__init__(h=h, workers=threads_per_task, **kwargs)
        from .cluster import worker_threads

        self.client = client
        self.chunk = chunk
        self.threads = worker_threads(client)
        self.n_tasks = 0
        self._params = client.scatter(self.params, broadcast=True)

    def _evaluate(self, X: np.ndarray) -> BatchResult:
        X = np.ascontiguousarray(X, dtype=float)
        n = X.shape[0]
        size = self.chunk if self.chunk is not None else chunk_rows(n, self.threads)
        kwargs = dict(h=self.h, horizon=self.horizon, workers=self.workers, rtol=self.rtol,
                      atol=self.atol, hmax=self.hmax,
                      stop_when_dphi1_positive=self.stop_when_dphi1_positive,
                      last_contact=self.last_contact, method=self.method)
        futs = [self.client.submit(_evaluate_with, X[i:i + size], self._params, kwargs, pure=False)
                for i in range(0, n, size)]
        self.n_tasks += len(futs)
        parts = self.client.gather(futs)
        return concat_results(parts)


def _evaluate_with(X: np.ndarray, params: Any, kwargs: dict[str, Any]) -> BatchResult:
    return evaluate_batch(X, params=params, **kwargs)


def concat_results(parts: list[BatchResult]) -> BatchResult:
    """One BatchResult of the rows of ``parts``, in order."""
    names = BatchResult.__dataclass_fields__
    return BatchResult(**{k: np.concatenate([getattr(p, k) for p in parts]) for k in names})
