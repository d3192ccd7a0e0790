"""The kick kernel's shortcuts change no result.

The integrator reuses what the last right-hand side computed (toe kinematics, the holding
force), takes the end-of-step values from the event scan, and skips the scan in free flight
when the step's dense output provably cannot reach the wall. None of this may change a bit:
the batch evaluation and the stepper are compared with the frozen copy of the kernel kept
as the speed baseline (bench/kernel_baseline), on DE-like random kicks and on pushes the Case
2 DE simulated, and the bound behind the skip is checked on the dense output itself.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from kick_ros.core import integrator
from kick_ros.core.model import N_STATE
from kick_ros.core.params import RobotParams
from kick_ros.core.simulate import LegStepper, _batch, precompute

BENCH = Path(__file__).resolve().parents[1] / "bench"
sys.path.insert(0, str(BENCH))

from kernel_baseline import batch as frozen_batch  # noqa: E402
from kernel_baseline import integrator as frozen_integrator  # noqa: E402

H = 10
PRE = precompute(RobotParams())


def _random_kicks(n: int, seed: int) -> np.ndarray:
    sys.path.insert(0, str(BENCH))
    from bench_kernel import random_population
    return random_population(n, seed)


def _stats(batch_fn, X, horizon, stop, rtol):
    out = np.zeros((X.shape[0], integrator.N_STATS))
    batch_fn(X, H, PRE, horizon, rtol, rtol * 1e-2, 1e-3, 2_000_000, stop, out)
    return out


@pytest.mark.parametrize("rtol", [1e-8, 1e-11])
def test_batch_equals_the_frozen_kernel_bit_for_bit(rtol):
    pushes = np.load(BENCH / "data" / "push_trials.npz")["X"][:30]
    for X, horizon, stop in ((_random_kicks(30, 7), 0.15, False), (pushes, 0.2, True),
                             (pushes, 0.2, False)):
        new = _stats(_batch, X, horizon, stop, rtol)
        old = _stats(frozen_batch._batch, X, horizon, stop, rtol)
        n = frozen_integrator.N_STATS  # later statistics (the last take-off) are new ones
        assert np.array_equal(new[:, :n], old[:, :n], equal_nan=True)
        assert new[:, 1].sum() > 5  # take-offs happened: the comparison covers contacts


def test_stepper_equals_the_frozen_kernel_bit_for_bit():
    rng = np.random.default_rng(3)
    step = LegStepper(phi0=(1.2, -0.6, 0.6))
    x = step.state.copy()
    mode = integrator.UNDECIDED
    stats = np.zeros(integrator.N_STATS)
    h = 1e-6
    for k in range(150):
        tau = rng.uniform(-1.5, 1.5, 3) * (1.0 if k < 100 else 0.0)
        t0 = step.t
        step.advance(1e-3, tau)
        mode = frozen_integrator.integrate(
            x, t0, t0 + 1e-3, mode, PRE, integrator.TORQUE_CONSTANT, 1.0,
            np.zeros((1, 3)), tau, step._rtol, step._atol, step._hmax, h, False, False,
            np.zeros(0), np.zeros((0, N_STATE)), np.zeros(0, dtype=np.int64), stats, 2_000_000)
        h = stats[integrator.STAT["h_last"]]
        assert np.array_equal(step.state, x)
        assert step.mode == mode
    assert step.contacts > 0


def test_gap_change_bound_holds_on_the_dense_output():
    """|g_N(theta) - g_N(0)| <= the bound for theta in [0, 1], on arbitrary stage values."""
    rng = np.random.default_rng(11)
    buf = np.empty(N_STATE + 7)
    thetas = np.linspace(0.0, 1.0, 2001)
    tight = 0.0
    for _ in range(300):
        x = np.zeros(N_STATE)
        x[1:4] = rng.uniform(-np.pi, np.pi, 3)
        x[0] = float(np.sum(PRE[13:16] * np.cos(x[1:4]))) + rng.uniform(0.0, 0.01)
        K = rng.normal(0.0, 1.0, (7, N_STATE)) * rng.choice([0.1, 1.0, 30.0])
        h = rng.choice([1e-5, 1e-3, 1e-1])
        g0 = x[0] - float(np.sum(PRE[13:16] * np.cos(x[1:4])))
        bound = integrator._gap_change_bound(h, K, PRE)
        worst = 0.0
        for th in thetas:
            integrator._interp(x, h, K, th, buf, 4)
            g = buf[0] - float(np.sum(PRE[13:16] * np.cos(buf[1:4])))
            worst = max(worst, abs(g - g0))
        assert worst <= bound
        tight = max(tight, worst / bound)
    assert tight > 0.2  # the bound is not vacuous
