"""How the batch's worker threads wait: passively.

:func:`kick_ros.core.simulate.evaluate_batch` runs on numba's threads, here its "omp"
threading layer (GNU OpenMP), whose idle threads spin, after each batch and at its end while
the other thread finishes its rows. Between the DE's batches that takes a core from the DE's
own Python and from whatever runs beside it (the nodes, a test run): with a busy loop beside
it, a Case 1 whole run's DE CPU time against the a4b276f kernel fell from 2.96-3.00x
(passive) to 2.41-2.43x (spinning), `bench/bench_kernel.py run`, README "Speed". Waiting
passively costs one wake-up per batch (a batch is 10-100 ms). libgomp reads the policy when
it loads, at the first batch, so :mod:`kick_ros.core.simulate` sets it on import; a value
already in the environment wins.
"""
from __future__ import annotations

import os

#: the OpenMP wait policy the batches run with unless the environment says otherwise
WAIT_POLICY = "PASSIVE"


def wait_passively() -> None:
    """OMP_WAIT_POLICY = :data:`WAIT_POLICY` unless the environment has one (call before the
    first batch: libgomp reads it once, when it loads)."""
    os.environ.setdefault("OMP_WAIT_POLICY", WAIT_POLICY)
