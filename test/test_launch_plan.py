"""kick.launch.py's plan (kick_ros.nodes.launch_plan): the nodes, their parameter files and
overrides in launch_ros's order, and -- live -- every launch argument reaching its node.

The live test starts each real executable with exactly the arguments launch_ros would give
it (``NodeLaunch.ros_arguments``) and reads the node's parameters over DDS through its
parameter services. A fresh ``rclpy.Context``, a ROS_DOMAIN_ID of its own (from the pid),
localhost discovery; waits are hang guards, not timing claims.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from conftest import SpinThread, domain_id  # noqa: E402
DOMAIN_ID = domain_id("launch_plan")
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

import pytest  # noqa: E402
import yaml  # noqa: E402

from kick_ros.cli.simulate import default_plan_path  # noqa: E402
from kick_ros.nodes.launch_plan import (LAUNCH_ARGUMENTS, LaunchArgumentError,  # noqa: E402
                                        kick_launch)

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
WAIT = 180.0         # hang guard: three nodes starting at once on a loaded 2-core machine


def by_name(nodes):
    return {n.name: n for n in nodes}


def test_the_launch_arguments_and_their_defaults():
    assert [a.name for a in LAUNCH_ARGUMENTS] == ["preset", "case", "plan_file",
                                                  "real_time_factor", "use_rsp"]
    nodes = by_name(kick_launch(ROOT, **{a.name: a.default for a in LAUNCH_ARGUMENTS}))
    assert list(nodes) == ["monitor", "sim_node", "optimizer"]
    assert nodes["sim_node"].parameters[-1] == {"real_time_factor": 0.0}
    assert nodes["optimizer"].parameters[-1] == {"use_sim_time": True, "preset": "quick",
                                                 "case": "impact", "plan_file": ""}
    for node in nodes.values():
        assert node.package == "kick_ros" and node.namespace == "/"
        for entry in node.parameters[:-1]:
            assert Path(entry).is_file(), entry


def test_overrides_go_last_in_a_file_keyed_by_the_node(tmp_path):
    sim = by_name(kick_launch(ROOT, real_time_factor="0.5"))["sim_node"]
    args = sim.ros_arguments(params_dir=tmp_path)
    assert args[:5] == ["--ros-args", "-r", "__node:=sim_node", "-r", "__ns:=/"]
    files = args[6::2]
    assert args[5::2] == ["--params-file"] * 3
    assert [Path(f).name for f in files[:2]] == ["robot.yaml", "sim_node.yaml"]
    assert yaml.safe_load(Path(files[2]).read_text()) == {
        "/sim_node": {"ros__parameters": {"real_time_factor": 0.5}}}


def _overrides_seen_by(name: str, ros_args: list[str]) -> dict:
    """The parameter overrides rcl + rclpy give node ``name`` for these --ros-args."""
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node

    ctx = Context()
    rclpy.init(context=ctx, args=["probe", *ros_args], domain_id=DOMAIN_ID)
    try:
        node = Node(name, context=ctx, start_parameter_services=False, enable_rosout=False)
        try:
            return {k: v.value for k, v in node._parameter_overrides.items()}
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def test_rcl_ranks_the_node_keyed_overrides_last_and_a_wildcard_file_below(tmp_path):
    sim = by_name(kick_launch(ROOT, real_time_factor="0.0"))["sim_node"]
    assert _overrides_seen_by("sim_node", sim.ros_arguments(params_dir=tmp_path))[
        "real_time_factor"] == 0.0
    # The same overrides under /** (what launch_ros writes for a node without a namespace)
    # rank below sim_node.yaml's own block, because robot.yaml's /** block comes first.
    wildcard = tmp_path / "wildcard.yaml"
    wildcard.write_text(yaml.dump({"/**": {"ros__parameters": {"real_time_factor": 0.0}}}))
    args = sim.ros_arguments(params_dir=tmp_path)[:-2] + ["--params-file", str(wildcard)]
    assert _overrides_seen_by("sim_node", args)["real_time_factor"] == 1.0


def test_bad_launch_arguments_name_themselves():
    with pytest.raises(LaunchArgumentError, match="launch argument real_time_factor: "
                                                  "expected a number, got 'fast'"):
        kick_launch(ROOT, real_time_factor="fast")
    with pytest.raises(LaunchArgumentError, match="launch argument use_rsp"):
        kick_launch(ROOT, use_rsp="maybe")


def test_use_rsp_adds_the_robot_state_publisher_with_the_urdf():
    assert "robot_state_publisher" not in by_name(kick_launch(ROOT, use_rsp="false"))
    rsp = by_name(kick_launch(ROOT, use_rsp="true"))["robot_state_publisher"]
    assert rsp.package == "robot_state_publisher"
    assert rsp.parameters[0]["robot_description"].lstrip().startswith("<")
    assert rsp.parameters[0]["use_sim_time"] is True


def _get_parameters(node, remote: str, names: list[str]) -> dict:
    from rclpy.parameter import parameter_value_to_python
    from rclpy.parameter_client import AsyncParameterClient

    # The services exist from the node's construction, but are served once its start-up
    # (configure, activate: the simulator compiles its kernels) is done and it spins.
    client = AsyncParameterClient(node, remote)
    assert client.wait_for_services(timeout_sec=WAIT), f"{remote}'s parameter services"
    future = client.get_parameters(names)
    deadline = time.monotonic() + WAIT
    while not future.done() and time.monotonic() < deadline:
        time.sleep(0.01)
    assert future.done(), f"{remote}/get_parameters answered"
    return {n: parameter_value_to_python(v) for n, v in zip(names, future.result().values)}


def test_every_launch_argument_reaches_its_node(tmp_path):
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    plan = str(default_plan_path())
    # Each argument away from its node's own YAML value (sim_node.yaml: real_time_factor 1.0,
    # optimizer_node.yaml: impact / quick / "", monitor.yaml: use_sim_time false).
    nodes = kick_launch(ROOT, case="push", preset="paper", plan_file=plan,
                        real_time_factor="0.0", use_rsp="false")
    expected = {"sim_node": {"real_time_factor": 0.0},
                "optimizer": {"case": "push", "preset": "paper", "plan_file": plan,
                              "use_sim_time": True},
                "monitor": {"use_sim_time": True}}
    env = {**os.environ, "ROS_DOMAIN_ID": str(DOMAIN_ID), "PYTHONUNBUFFERED": "1"}
    procs = {}
    ctx = Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_ID)
    probe = Node("launch_probe", context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(probe)
    spin = SpinThread(executor)
    spin.start()
    try:
        for node in nodes:
            log = open(tmp_path / f"{node.name}.log", "w")
            procs[node.name] = (subprocess.Popen(
                [str(BIN / node.executable), *node.ros_arguments(params_dir=tmp_path)],
                stdout=log, stderr=subprocess.STDOUT, env=env), log)
        for name, want in expected.items():
            got = _get_parameters(probe, f"/{name}", list(want))
            assert got == want, (name, (tmp_path / f"{name}.log").read_text()[-2000:])
    finally:
        for proc, log in procs.values():
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        for proc, log in procs.values():
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            log.close()
        spin.stop()
        probe.destroy_node()
        rclpy.try_shutdown(context=ctx)
