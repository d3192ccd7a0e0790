"""The batch's worker threads wait passively unless the environment says otherwise
(kick_ros/core/batch_threads.py: spinning idle OpenMP threads took a core from the DE's own
Python and from whatever ran beside it)."""
from __future__ import annotations

import os
import subprocess
import sys


# a batch on two threads, then the process's CPU time over 0.5 s of the main thread asleep:
# what the idle worker burns
PROBE = ("import os, time, numpy as np; import kick_ros.core.simulate as s; "
         "X = np.zeros((2, 34)); X[:, 30] = 0.05; X[:, 31:] = (0.3, 0.2, -0.5); "
         "s.evaluate_batch(X, h=10, horizon=0.01, workers=2); "
         "c = time.process_time(); time.sleep(0.5); "
         "print(os.environ.get('OMP_WAIT_POLICY'), time.process_time() - c)")


def _probe(policy: str | None) -> tuple[str, float]:
    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    if policy is not None:
        env["OMP_WAIT_POLICY"] = policy
    out = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True, text=True,
                         timeout=300, check=True)
    assert "libgomp: Invalid value" not in out.stderr
    name, cpu = out.stdout.split()[-2:]
    return name, float(cpu)


def test_the_batches_wait_passively_by_default():
    """Unset, the policy is PASSIVE and libgomp honours it: the idle worker burns nothing
    while the main thread sleeps (a few ms allowed for the interpreter)."""
    name, cpu = _probe(None)
    assert name == "PASSIVE"
    assert cpu < 0.05, f"{cpu:.3f} s of CPU in 0.5 s asleep: a worker thread spins"


def test_a_policy_in_the_environment_wins():
    """ACTIVE, set by the user, is kept, and then the worker spins through the main thread's
    sleep (the measure above tells the two apart: 0.1 s is a fifth of what a spinning worker
    takes on a free core)."""
    name, cpu = _probe("ACTIVE")
    assert name == "ACTIVE"
    assert cpu > 0.1, f"only {cpu:.3f} s of CPU in 0.5 s asleep with ACTIVE"
