"""Shared fixtures and rigs: a few kicks of each kind, built from the plan format; the
live tests' ROS_DOMAIN_IDs, their hang-guard wait and the ``/kick/plan`` they publish (the
bench harness's :func:`live_harness.plan_message`: one sine plan for benches and tests)."""
from __future__ import annotations

import os
import sys
import threading
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pytest

from kick_ros.core.plan import KickPlan

#: bench/: the live harness the bench scripts share (a library; no bench script runs here).
BENCH = Path(__file__).resolve().parents[1] / "bench"
if str(BENCH) not in sys.path:
    sys.path.insert(0, str(BENCH))
from live_harness import plan_message  # noqa: E402,F401  (re-exported to the live tests)

ALPHA = 0.12


def make_plan(phi0, first_harmonic, *, t_f=0.08, h=10, extra_harmonics=None) -> KickPlan:
    """A plan at the paper's budget J = 0.12 from a few nonzero coefficients."""
    a = np.zeros((h, 3))
    a[0] = first_harmonic
    if extra_harmonics is not None:
        a[1:1 + len(extra_harmonics)] = extra_harmonics
    return KickPlan(t_f, np.array(phi0, dtype=float), a).scaled_to_budget(ALPHA)


#: Impact kicks (the foot spins up and hits the wall) and push kicks (toe on the wall
#: from t = 0, the foot turning clockwise).
IMPACT_PLANS = [
    make_plan([1.2, -0.6, 0.6], [1.6, 0.3, 0.3]),
    make_plan([0.5, -0.5, 0.5], [1.6, 0.3, 0.3]),
    make_plan([0.8, -0.2, 0.1], [1.0, -0.4, 0.5], extra_harmonics=[[0.3, 0.2, -0.1]]),
]
PUSH_PLANS = [
    make_plan([1.2, -0.6, 0.6], [-1.6, -0.3, -0.3]),
    make_plan([0.8, -0.2, 0.1], [-1.6, -0.3, -0.3]),
]


def random_plans(n: int, seed: int, *, h: int = 10) -> list[KickPlan]:
    """Random plans in the paper's sampling ranges, rescaled to the budget."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        phi0 = rng.uniform([0.0, -np.pi / 2, 0.0], [np.pi / 2, 0.0, np.pi / 2])
        a = rng.uniform(-2.5, 2.5, size=(h, 3)) * rng.uniform(0.0, 1.0, size=(h, 1)) ** 2
        out.append(KickPlan(float(rng.uniform(0.02, 0.1)), phi0, a).scaled_to_budget(ALPHA))
    return out


@pytest.fixture(params=range(len(IMPACT_PLANS)), ids=lambda i: f"impact{i}")
def impact_plan(request) -> KickPlan:
    return IMPACT_PLANS[request.param]


@pytest.fixture(params=range(len(PUSH_PLANS)), ids=lambda i: f"push{i}")
def push_plan(request) -> KickPlan:
    return PUSH_PLANS[request.param]


def kick_of_the_default_plan(out, *, domain_id: int, **kwargs):
    """``run_kick`` of the shipped plan on its own ``ROS_DOMAIN_ID`` with localhost
    discovery (the process environment restored afterwards); returns the summary."""
    from kick_ros.cli.run import run_kick
    from kick_ros.cli.simulate import default_plan_path

    with pytest.MonkeyPatch.context() as env:
        env.setenv("ROS_DOMAIN_ID", str(domain_id))
        env.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        return run_kick(out, plan_file=default_plan_path(), log=lambda line: None, **kwargs)


#: The live test modules, each with a ROS_DOMAIN_ID of its own: :func:`domain_id` gives the
#: n-th name the n-th id of this pytest process's block.
DOMAIN_SLOTS: tuple[str, ...] = (
    "sim_node", "optimizer_node", "kick_run", "kick_run_cli", "playback", "bag_crash_live",
    "emulated_kick_live", "motor_bridge_node", "bag_recorder", "kick_realtime", "launch_plan",
    "monitor_node", "monitor_stress_live", "node_release", "plot_live", "request_intake",
    "transport", "bad_config", "motor_bridge_timed", "contract", "kick_hardware",
    "kick_hardware_bad_input", "kick_realtime_bad_input", "process", "robot_parameters",
)
_DOMAIN_BLOCK = 28      # ids per pytest process: room for a few more modules
_DOMAIN_BLOCKS = 8      # highest id 1 + 7 * 28 + 27 = 224 <= 232, Fast DDS's highest


def domain_id(module: str) -> int:
    """The ROS_DOMAIN_ID of live test ``module`` (a name of :data:`DOMAIN_SLOTS`).

    A block of ids per pytest process (from the pid, so that suites run side by side by
    different people rarely meet), one id per module within it (so that a module never
    hears the processes another module of the same run left behind).
    """
    return 1 + (os.getpid() % _DOMAIN_BLOCKS) * _DOMAIN_BLOCK + DOMAIN_SLOTS.index(module)


def waiter(default_timeout_s: float, *, poll_s: float = 0.002) -> Callable[..., Any]:
    """A ``wait_for(predicate, what, timeout=default_timeout_s)`` for a test module: it polls
    ``predicate()`` every ``poll_s`` s until it is truthy and returns its value, and fails the
    test naming ``what`` after ``timeout`` s (a hang guard, not a timing claim)."""
    def wait_for(predicate: Callable[[], Any], what: str,
                 timeout: float = default_timeout_s) -> Any:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            value = predicate()
            if value:
                return value
            time.sleep(poll_s)
        pytest.fail(f"timed out after {timeout} s waiting for {what}")
    return wait_for


class SpinThread(threading.Thread):
    """An executor spun in a daemon thread and stopped cleanly: :meth:`stop` ends the loop
    (``spin_once`` with a short timeout, then a flag), joins the thread, and only then shuts
    the executor down. ``Executor.shutdown()`` from another thread while ``spin()`` waits
    destroys the executor's guard condition under it (``AttributeError: 'NoneType' object
    has no attribute 'handle'``, ``InvalidHandle``: seen in the suite's spin threads)."""

    def __init__(self, executor: Any, *, poll_s: float = 0.05) -> None:
        super().__init__(daemon=True)
        self.executor = executor
        self._poll_s = poll_s
        self._halt = threading.Event()

    def run(self) -> None:
        while not self._halt.is_set():
            self.executor.spin_once(timeout_sec=self._poll_s)

    def stop(self, timeout_s: float = 5.0) -> None:
        """End the loop, join, shut the executor down (idempotent)."""
        self._halt.set()
        self.executor.wake()
        if self.is_alive():
            self.join(timeout=timeout_s)
        self.executor.shutdown(timeout_sec=2.0)
