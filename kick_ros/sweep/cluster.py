"""Dask, the engine that runs sweeps and populations past one process: import and connect.

``dask[distributed]`` is optional (``pip install 'kick_ros[dist]'``); without it
:func:`require_distributed` raises one :class:`DistributedUnavailableError` line naming
what to install. :func:`open_client` gives a client on an embedded ``LocalCluster`` (worker
processes, one thread each) or on a running scheduler given by its address.
"""
from __future__ import annotations

import contextlib
import logging
import os
from typing import Any, Iterator

from ..core.errors import KickError

__all__ = ["DistributedUnavailableError", "SchedulerError", "require_distributed", "open_client",
           "LOCAL"]

#: The ``--scheduler`` value that asks for an embedded LocalCluster.
LOCAL = "local"


class DistributedUnavailableError(KickError, ImportError):
    """dask.distributed is not installed."""


class SchedulerError(KickError, ConnectionError):
    """The Dask scheduler cannot be reached or the cluster cannot be started."""


def require_distributed() -> Any:
    """The ``distributed`` module, or one line saying what to install."""
    try:
        import distributed
    except ImportError as exc:
        raise DistributedUnavailableError(
            f"dask.distributed is not installed ({exc}); pip install 'kick_ros[dist]'") from None
    return distributed


@contextlib.contextmanager
def open_client(scheduler: str | None = None, *, workers: int | None = None,
                threads_per_worker: int = 1, timeout_s: float = 20.0) -> Iterator[Any]:
    """A ``distributed.Client``: on ``scheduler`` (an address such as ``tcp://host:8786``), or
    on a fresh LocalCluster of ``workers`` processes (default: one per core) when it is None
    or ``"local"``; the LocalCluster is shut down on exit."""
    distributed = require_distributed()
    if scheduler is not None and scheduler != LOCAL:
        try:
            client = distributed.Client(scheduler, timeout=f"{timeout_s}s")
        except (OSError, TimeoutError) as exc:
            raise SchedulerError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
        with client:
            yield client
        return
    n = workers if workers is not None else (os.cpu_count() or 1)
    try:
        cluster = distributed.LocalCluster(n_workers=n, threads_per_worker=threads_per_worker,
                                           processes=True, dashboard_address=":0",  # any free port
                                           silence_logs=logging.CRITICAL)
    except (OSError, RuntimeError) as exc:
        raise SchedulerError(f"cannot start a LocalCluster of {n} workers ({exc})") from None
    with cluster, distributed.Client(cluster) as client:
        yield client


def worker_threads(client: Any) -> int:
    """Total worker threads of the cluster (at least 1)."""
    info = client.scheduler_info()
    return max(1, sum(int(w.get("nthreads", 1)) for w in info.get("workers", {}).values()))
