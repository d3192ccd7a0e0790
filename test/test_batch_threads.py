"""The batch's worker threads wait passively unless the environment says otherwise
(kick_ros/core/batch_threads.py: spinning idle OpenMP threads took a core from the DE's own
Python and from whatever ran beside it)."""
from __future__ import annotations

import os
import subprocess
import sys

import pytest

PROBE = ("import os, numpy as np; import kick_ros.core.simulate as s; "
         "X = np.zeros((2, 34)); X[:, 30] = 0.05; X[:, 31:] = (0.3, 0.2, -0.5); "
         "s.evaluate_batch(X, h=10, horizon=0.01, workers=2); "
         "print(os.environ.get('OMP_WAIT_POLICY'))")


@pytest.mark.parametrize("given, expected", [(None, "PASSIVE"), ("ACTIVE", "ACTIVE")])
def test_the_batches_wait_passively_unless_told_otherwise(given, expected):
    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    if given is not None:
        env["OMP_WAIT_POLICY"] = given
    out = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True, text=True,
                         timeout=300, check=True)
    assert out.stdout.split()[-1] == expected
    assert "libgomp: Invalid value" not in out.stderr
