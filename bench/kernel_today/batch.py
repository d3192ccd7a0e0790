"""``evaluate_batch`` of the kernel of a4b276f: the same signature and result as
:func:`kick_ros.core.simulate.evaluate_batch`, running that kernel's integrator
(the DE's tolerances of a4b276f as defaults)."""
from __future__ import annotations

import math

import numba
import numpy as np
from numba import njit, prange

from kick_ros.core.params import RobotParams
from kick_ros.core.simulate import BatchResult, precompute

from .integrator import N_STATS, STAT, TORQUE_FOURIER, UNDECIDED, integrate
from .model import N_STATE

_MAX_STEPS = 2_000_000
# the DE's defaults at a4b276f (rtol, atol; largest step and horizon in s)
BATCH_RTOL, BATCH_ATOL, DEFAULT_HMAX_S, DEFAULT_HORIZON_S = 1e-8, 1e-10, 1e-3, 0.2


@njit(parallel=True, cache=True)
def _batch(X, h, pre, horizon, rtol, atol, hmax, max_steps, stop_dphi1, out):
    n = X.shape[0]
    for r in prange(n):
        A = np.ascontiguousarray(X[r, :3 * h].reshape((h, 3)))
        tf = X[r, 3 * h]
        x = np.zeros(N_STATE)
        x[0] = (pre[13] * math.cos(X[r, 3 * h + 1]) + pre[14] * math.cos(X[r, 3 * h + 2])
                + pre[15] * math.cos(X[r, 3 * h + 3]))
        x[1] = X[r, 3 * h + 1]; x[2] = X[r, 3 * h + 2]; x[3] = X[r, 3 * h + 3]
        stats = np.zeros(N_STATS)
        integrate(x, 0.0, horizon, UNDECIDED, pre, TORQUE_FOURIER, tf, A, np.zeros(3), rtol,
                  atol, hmax, 1e-6, True, stop_dphi1, np.zeros(0), np.zeros((0, N_STATE)),
                  np.zeros(0, dtype=np.int64), stats, max_steps)
        for i in range(N_STATS):
            out[r, i] = stats[i]


def evaluate_batch_today(X: np.ndarray, *, h: int, params: RobotParams | None = None,
                            horizon: float = DEFAULT_HORIZON_S, workers: int | None = None,
                            rtol: float = BATCH_RTOL, atol: float = BATCH_ATOL,
                            hmax: float = DEFAULT_HMAX_S,
                            stop_when_dphi1_positive: bool = False) -> BatchResult:
    """The batch evaluation of the kernel at a4b276f (see :func:`kick_ros.core.simulate.evaluate_batch`)."""
    X = np.ascontiguousarray(X, dtype=float)
    params = params or RobotParams()
    pre = precompute(params)
    out = np.zeros((X.shape[0], N_STATS))
    prev = numba.get_num_threads()
    if workers is not None:
        numba.set_num_threads(max(1, min(int(workers), numba.config.NUMBA_NUM_THREADS)))
    try:
        _batch(X, h, pre, float(horizon), rtol, atol, hmax, _MAX_STEPS,
               bool(stop_when_dphi1_positive), out)
    finally:
        numba.set_num_threads(prev)
    return batch_result(X, h, out)


def batch_result(X: np.ndarray, h: int, out: np.ndarray) -> BatchResult:
    """The :class:`BatchResult` of a statistics array (n, N_STATS), as evaluate_batch builds it."""
    ok = out[:, STAT["status"]] == 0
    takeoff = (out[:, STAT["takeoff"]] > 0) & ok
    J = 0.5 * X[:, 3 * h] * np.sum(X[:, :3 * h] ** 2, axis=1)
    nan = np.full(X.shape[0], np.nan)
    return BatchResult(
        takeoff=takeoff,
        takeoff_time=np.where(takeoff, out[:, STAT["takeoff_time"]], nan),
        takeoff_velocity=np.where(takeoff, out[:, STAT["takeoff_velocity"]], nan),
        max_dphi1=out[:, STAT["max_dphi1"]], J=J,
        peak_normal_force=out[:, STAT["peak_fN"]],
        contact_start=np.where(out[:, STAT["contact_start"]] >= 0, out[:, STAT["contact_start"]], nan),
        status=out[:, STAT["status"]].astype(np.int64),
        n_steps=out[:, STAT["n_accepted"]].astype(np.int64),
        t_dphi1_positive=np.where(out[:, STAT["t_dphi1_positive"]] >= 0,
                                  out[:, STAT["t_dphi1_positive"]], nan))
