"""``kick run`` end to end: optimiser, monitor and simulator over real DDS in one process,
the bag read back with rosbags and with the mcap reader and checked against the plan and
against physics (the lockstep run realises exactly the offline zero-order-hold kick).

The module runs on its own ROS_DOMAIN_ID (from the pid) with localhost-only discovery.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from conftest import domain_id  # noqa: E402
DOMAIN_ID = domain_id("kick_run")

from kick_ros.cli.run import PLAN_FILE, SUMMARY_FILE, read_takeoff_from_bag, run_kick  # noqa: E402
from kick_ros.cli.simulate import default_plan_path  # noqa: E402
from conftest import kick_of_the_default_plan  # noqa: E402
from kick_ros.core.model import joint_from_absolute  # noqa: E402
from kick_ros.core.params import RobotParams  # noqa: E402
from kick_ros.core.plan import load_plan  # noqa: E402
from kick_ros.core.simulate import simulate  # noqa: E402
from kick_ros.core.zoh import period_mean_torques, simulate_zoh, stream_J  # noqa: E402

PLAN = load_plan(default_plan_path())
CONTRACT = ("/kick/plan", "/kick/torque_request", "/effort_controller/commands",
            "/joint_states", "/toe_force/wrench", "/clock", "/diagnostics")


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """One kick of the shipped plan, lockstep at 1 kHz, 0.2 s."""
    out = tmp_path_factory.mktemp("kick") / "run1"
    summary = kick_of_the_default_plan(out, domain_id=DOMAIN_ID, timeout_s=120.0)
    return out, summary


def test_run_folder(run):
    out, summary = run
    assert load_plan(out / PLAN_FILE).to_mapping() == PLAN.to_mapping()
    on_disk = json.loads((out / SUMMARY_FILE).read_text())
    assert on_disk == json.loads(json.dumps(summary))
    for key in ("predicted_velocity", "realised_velocity", "J_applied", "faults"):
        assert key in on_disk
    bag = Path(summary["bag"])
    assert bag.parent == out and bag.name == out.name
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap"
    counts = {t["topic_metadata"]["name"]: t["message_count"]
              for t in meta["topics_with_message_count"]}
    assert counts == summary["message_counts"]
    assert summary["ros"]["ROS_DOMAIN_ID"] == str(DOMAIN_ID)


def test_realised_velocity_is_the_zero_order_hold_prediction(run):
    """Lockstep at 1 kHz: every command is held over exactly its period, so the run
    realises the offline ZOH kick to the last bit; that differs from the continuous plan by
    the hold alone (here -8e-5 relative, well inside the issue's 2 %)."""
    _, s = run
    exact = simulate(PLAN)
    zoh = simulate_zoh(PLAN, rate_hz=1000.0)
    assert s["faults"] == []
    assert s["predicted_velocity"] == pytest.approx(exact.takeoff_velocity, rel=1e-12)
    assert s["predicted_zoh_velocity"] == pytest.approx(zoh.takeoff_velocity, rel=1e-12)
    assert s["realised_velocity"] == pytest.approx(zoh.takeoff_velocity, rel=1e-12)
    assert abs(s["relative_difference"]) < 0.02
    assert s["realised_velocity_bag"] == pytest.approx(s["realised_velocity"], rel=1e-12)
    # take-off within one period after the exact one
    assert exact.takeoff_time <= s["realised_takeoff_time"] < exact.takeoff_time + 1e-3
    # the monitor counted what it forwarded: the held stream's consumption
    assert s["J_applied"] == pytest.approx(s["J_stream"], rel=1e-9)
    assert s["J_stream"] <= s["J_plan"]
    # impulse-momentum on the recorded data: M v = int f_N dt
    assert s["takeoff"]["impulse"] == pytest.approx(RobotParams().total_mass
                                                    * s["realised_velocity"], rel=1e-9)
    assert s["sim"]["lockstep_timeouts"] == 0


def _rosbags_messages(bag: Path):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        out: dict[str, list] = {}
        for conn, t, raw in reader.messages():
            out.setdefault(conn.topic, []).append((t, reader.deserialize(raw, conn.msgtype)))
    return out


def _ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def test_bag_with_rosbags(run):
    out, s = run
    msgs = _rosbags_messages(Path(s["bag"]))
    assert set(CONTRACT) <= set(msgs)
    # (the timed-execution topics are recorded too, and empty in a streamed kick)
    assert {k: len(v) for k, v in msgs.items()} == {k: n for k, n in
                                                    s["message_counts"].items() if n}
    # one plan, as published: point 0 the initial posture, times strictly increasing
    (t_plan, plan_msg), = msgs["/kick/plan"]
    times = np.array([p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec
                      for p in plan_msg.points])
    assert list(plan_msg.joint_names) == ["ankle", "knee", "hip"]
    assert times[0] == 0.0 and np.all(np.diff(times) > 0)
    theta0, _ = joint_from_absolute(np.array([0.0, *PLAN.phi0]))
    np.testing.assert_allclose(plan_msg.points[0].positions, theta0, atol=1e-15)
    np.testing.assert_allclose([p.effort for p in plan_msg.points], PLAN.torque(times),
                               atol=1e-12)
    # joint states: t = 0 repeated while held, then one per millisecond to the horizon
    for topic in ("/joint_states", "/toe_force/wrench"):
        stamps = [_ns(m.header.stamp) for _, m in msgs[topic]]
        assert all(b >= a for a, b in zip(stamps, stamps[1:])), f"{topic} not monotonic"
        assert sorted(set(stamps)) == [k * 1_000_000 for k in range(201)]
    log_times = [t for t, _ in msgs["/joint_states"]]
    assert all(b >= a for a, b in zip(log_times, log_times[1:]))
    clocks = [_ns(m.clock) for _, m in msgs["/clock"]]
    assert all(b >= a for a, b in zip(clocks, clocks[1:])) and clocks[-1] == 200_000_000
    # the stream: one command per period over the horizon, the plan's period means
    requests = np.array([m.data for _, m in msgs["/kick/torque_request"]])
    np.testing.assert_array_equal(requests, period_mean_torques(PLAN, 1000.0, 200))
    assert stream_J(requests, 1000.0) == pytest.approx(s["J_applied"], rel=1e-9)
    forwarded = np.array([m.data for _, m in msgs["/effort_controller/commands"]])
    nonzero = forwarded[np.any(forwarded != 0.0, axis=1)]
    np.testing.assert_array_equal(nonzero, requests[np.any(requests != 0.0, axis=1)])
    # efforts reported by the leg are the forwarded commands, period by period
    js = {_ns(m.header.stamp): m for _, m in msgs["/joint_states"]}
    for k in (1, 10, 50, 87):
        np.testing.assert_array_equal(js[k * 1_000_000].effort[:3], requests[k - 1])
    statuses = {st.name for _, m in msgs["/diagnostics"] for st in m.status}
    assert {"kick_ros/monitor", "kick_ros/sim_node", "kick_ros/optimizer"} <= statuses


def test_bag_with_the_mcap_reader(run):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    _, s = run
    bag = Path(s["bag"])
    (mcap_file,) = bag.glob("*.mcap")
    counts: dict[str, int] = {}
    with open(mcap_file, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/toe_force/wrench":
                assert decoded.header.frame_id == "wall"
    assert counts == {k: n for k, n in s["message_counts"].items() if n}
    takeoff, stamps = read_takeoff_from_bag(bag)
    assert takeoff.velocity == s["realised_velocity"]
    assert stamps["stamps_decreasing"] == {"/joint_states": 0, "/toe_force/wrench": 0}


def test_kick_run_cli_quick_preset(tmp_path):
    """The README's command on a fresh cache: the quick DE, then the kick; exit 0."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id("kick_run_cli")),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", XDG_CACHE_HOME=str(tmp_path / "cache"))
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "kick_ros.cli.main", "run", "--out", str(out),
                           "--preset", "quick"], env=env, capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "realised velocity" in proc.stdout and "faults               none" in proc.stdout
    s = json.loads((out / SUMMARY_FILE).read_text())
    plan = load_plan(out / PLAN_FILE)
    assert plan.extra["preset"] == "quick" and s["faults"] == []
    assert abs(s["realised_velocity"] / s["predicted_velocity"] - 1.0) < 0.02
    assert s["realised_velocity"] == pytest.approx(
        simulate_zoh(plan, rate_hz=1000.0).takeoff_velocity, rel=1e-12)
    cached = list((tmp_path / "cache").rglob("history.csv"))  # the DE result is cached
    assert len(cached) == 1
    assert (out / "history.csv").read_bytes() == cached[0].read_bytes()  # and in the run folder


def test_monitor_refusal_is_a_one_line_error(tmp_path, monkeypatch):
    """A plan over the budget: the monitor never arms, kick run says why."""
    from kick_ros.core.errors import RunError
    from kick_ros.core.plan import save_plan

    monkeypatch.setenv("ROS_DOMAIN_ID", str(DOMAIN_ID))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    over = save_plan(PLAN.scaled_to_budget(0.2), tmp_path / "over.yaml")
    with pytest.raises(RunError, match="did not arm .* plan over budget: J = 0.2") as info:
        # 3 s: the optimiser asks again until then, and the first reply of a monitor just
        # started in this process took more than 1 s in a fresh clone's full suite
        run_kick(tmp_path / "run", plan_file=over, arm_timeout_s=3.0, log=lambda line: None)
    assert "\n" not in str(info.value)


def test_kick_run_refuses_a_used_folder(tmp_path):
    (tmp_path / "old.txt").write_text("x")
    proc = subprocess.run([sys.executable, "-m", "kick_ros.cli.main", "run", "--out",
                           str(tmp_path), "--plan", str(default_plan_path())],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "exists and is not an empty folder" in lines[0]
