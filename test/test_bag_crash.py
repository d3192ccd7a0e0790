"""SIGKILL a recording process mid-recording: nothing flushed is lost or corrupted.

Each trial starts a child that records /clock, /joint_states and /kick/torque_request
at 1 kHz (rclpy-serialised) and reports its durable message count after every flush;
the parent kills it with SIGKILL at a seeded random moment after three flushes.
Checked (test/bag_kill_trial.py): the bag holds exactly the first N messages written,
in order, each decoding to the message written, N >= the last durable count reported;
rosbags and the mcap reader read it as found (unless the kill landed inside a flush's
write, which leaves a file not ending in the MCAP magic); after recovery the content is the
same and metadata.yaml counts match. The loss in wall time (newest recorded message to
the kill) is printed, not asserted: it is a measurement of the machine, see the report
of ``.venv/bin/python test/bag_kill_trial.py --trials 20``.
"""
from __future__ import annotations

import pytest

pytest.importorskip("rclpy")
pytest.importorskip("rosbags")
pytest.importorskip("mcap")

from bag_kill_trial import run_trial  # noqa: E402


@pytest.mark.parametrize("seed", [1, 2])
def test_sigkill_loses_only_unflushed_messages(tmp_path, seed):
    result = run_trial(workdir=tmp_path, seed=seed, rate_hz=1000.0, flush_period_s=0.2)
    print(f"seed {seed}: recorded {result.recorded}, durable reported "
          f"{result.reported_durable}, readable as is {result.readable_as_is}, "
          f"loss {result.loss_s * 1e3:.1f} ms")
    assert result.problems == []
    assert result.recorded >= result.reported_durable > 0
    assert result.intact and result.recovered_consistent
    # unless the kill hit the microseconds of a flush's pwrite, the file reads as it is
    assert result.readable_as_is or result.cut_mid_write
