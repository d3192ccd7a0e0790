"""A bag of two kicks (the simulator's clock back to 0 between them, as after a
``/sim_node/reset``): log times continue across the reset (kick_ros.bag.logtime), and a
recording read from it places every sample -- stamped or not -- on that one timeline."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rosbags")
pytest.importorskip("mcap")

from kick_ros.bag import BagWriter, read_bag, read_bag_raw  # noqa: E402
from kick_ros.bag.logtime import LogTimeline  # noqa: E402
from kick_ros.core.params import RobotParams  # noqa: E402
from kick_ros.core.plan import load_plan  # noqa: E402
from kick_ros.plots.bag_source import load_recording  # noqa: E402
from synthetic_bags import CONTRACT_TOPICS, write_synthetic_bag  # noqa: E402

PLAN = Path(__file__).resolve().parents[1] / "kick_ros" / "data" / "default_plan.yaml"


def test_two_kicks_follow_one_another_on_the_log_timeline(tmp_path):
    one = tmp_path / "one"
    write_synthetic_bag(one, load_plan(PLAN), duration=0.1)
    decoded, raw = list(read_bag(one)), list(read_bag_raw(one))
    two = tmp_path / "two"
    timeline = LogTimeline(sim_time=True)
    with BagWriter(two, background_flush=False) as bag:
        for topic in {m.topic for m in raw}:
            bag.add_topic(topic, CONTRACT_TOPICS[topic])
        for _kick in range(2):
            for m, r in zip(decoded, raw):
                if m.topic == "/clock":
                    timeline.clock(m.message.clock.sec * 10**9 + m.message.clock.nanosec)
                bag.write(r.topic, r.data, log_time_ns=timeline.log_time(0))
    assert timeline.clock_steps_back == 1
    single, _ = load_recording(one, params=RobotParams())
    double, warnings = load_recording(two, params=RobotParams())
    assert any("clock went back 1 time(s)" in w for w in warnings)
    n = len(single.joint_angles)
    t1, t2 = single.joint_angles.t, double.joint_angles.t
    assert len(t2) == 2 * n and np.all(np.diff(t2) > 0)
    # the second kick starts one clock period (1 ms) after the first one's last instant
    offset = t1[-1] + 1e-3
    np.testing.assert_allclose(t2[:n], t1, atol=1e-12)
    np.testing.assert_allclose(t2[n:], t1 + offset, atol=1e-9)
    np.testing.assert_array_equal(double.joint_angles.y[n:], single.joint_angles.y)
    # unstamped commands (log times) stay beside the stamped states of their instant
    c1, c2 = single.commands.t, double.commands.t
    np.testing.assert_allclose(c2[len(c1):], c1 + offset, atol=1e-9)
    assert double.series.takeoff_time == pytest.approx(single.series.takeoff_time, abs=1e-12)
