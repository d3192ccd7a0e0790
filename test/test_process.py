"""Every entry point starts ROS through kick_ros.nodes.process.start_ros: Fast DDS asked for
UDP only, rclpy's signal handlers off, SIGINT and SIGTERM raising KeyboardInterrupt, bad
``--ros-args`` as one line. Checked in the source (no other ``rclpy.init`` or signal
handler in the package), in this process, and on the real ``playback`` executable (no
shared-memory segment at the SUBNET range, SIGTERM ends it cleanly). Waits are hang guards.
"""
from __future__ import annotations

import ast
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("rclpy")

import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402

from kick_ros.nodes import process  # noqa: E402
from kick_ros.nodes.process import RosArgumentsError, start_ros  # noqa: E402
from kick_ros.nodes.transport import UDP_ONLY  # noqa: E402

from conftest import domain_id  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "kick_ros"
BIN = Path(sys.executable).parent
DOMAIN_ID = domain_id("process")
#: Processes without ROS that keep their own SIGTERM handling.
NO_ROS = {"kick_ros/hardware/rig.py"}


def _uses_rclpy(tree: ast.AST) -> bool:
    return any(isinstance(n, ast.Import) and any(a.name.split(".")[0] == "rclpy" for a in n.names)
               or isinstance(n, ast.ImportFrom) and (n.module or "").split(".")[0] == "rclpy"
               for n in ast.walk(tree))


def _calls(tree: ast.AST, dotted: str) -> int:
    owner, attr = dotted.split(".")
    return sum(isinstance(n, ast.Call) and isinstance(n.func, ast.Attribute)
               and n.func.attr == attr and isinstance(n.func.value, ast.Name)
               and n.func.value.id == owner for n in ast.walk(tree))


def test_rclpy_is_started_and_signals_are_handled_in_one_place():
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(ROOT).as_posix()
        tree = ast.parse(path.read_text())
        if rel == "kick_ros/nodes/process.py":
            assert _calls(tree, "rclpy.init") == 1 and _calls(tree, "signal.signal") >= 1
            continue
        assert _calls(tree, "rclpy.init") == 0, f"{rel} calls rclpy.init itself"
        if _uses_rclpy(tree):
            assert _calls(tree, "signal.signal") == 0, f"{rel} installs a signal handler"


def test_every_ros_executable_goes_through_start_ros():
    import re

    setup = (ROOT / "setup.py").read_text()
    console = setup[setup.index('"console_scripts"'):]
    console = console[:console.index("]")]          # not the can.interface entry point
    scripts = re.findall(r'"(\w+) = (kick_ros[\w.]+):(\w+)"', console)
    assert len(scripts) >= 8
    for name, module, func in scripts:
        path = ROOT / (module.replace(".", "/") + ".py")
        if path.relative_to(ROOT).as_posix() in NO_ROS or name == "kick":
            continue
        tree = ast.parse(path.read_text())
        main = next(n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == func)
        called = {n.func.id for n in ast.walk(main)
                  if isinstance(n, ast.Call) and isinstance(n.func, ast.Name)}
        assert called & {"run_node", "start_ros", "run_with_priority"}, f"{name}: {module}.{func}"
    # the real-time nodes' main() is run_node behind their priorities
    tree = ast.parse((ROOT / "kick_ros/nodes/thread_priority.py").read_text())
    main = next(n for n in tree.body
                if isinstance(n, ast.FunctionDef) and n.name == "run_with_priority")
    assert "run_node" in {n.func.id for n in ast.walk(main)
                          if isinstance(n, ast.Call) and isinstance(n.func, ast.Name)}
    # kick run and kick run --realtime
    for rel in ("kick_ros/cli/run.py", "kick_ros/cli/realtime.py"):
        tree = ast.parse((ROOT / rel).read_text())
        assert any(isinstance(n, ast.Call) and isinstance(n.func, ast.Name)
                   and n.func.id == "start_ros" for n in ast.walk(tree)), rel


def test_start_ros_asks_for_udp_and_turns_sigterm_into_keyboard_interrupt(monkeypatch):
    for name in list(os.environ):
        if name.startswith(("FASTDDS_", "FASTRTPS_", "RMW_FASTRTPS_")):
            monkeypatch.delenv(name)
    monkeypatch.setenv("ROS_DOMAIN_ID", str(DOMAIN_ID))
    before = signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)
    context = Context()
    ros = start_ros(["test_process"], context=context)
    try:
        assert os.environ["FASTDDS_BUILTIN_TRANSPORTS"] == UDP_ONLY
        assert context.ok() and not ros.interrupted
        for signum in (signal.SIGTERM, signal.SIGINT):
            assert signal.getsignal(signum) is process._interrupt
        with pytest.raises(KeyboardInterrupt):
            signal.raise_signal(signal.SIGTERM)
        assert ros.interrupted
    finally:
        ros.close()
    assert not context.ok()
    assert (signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)) == before
    ros.close()  # idempotent


def test_a_signal_inside_rclpys_take_is_the_interrupt_not_a_runtime_error(monkeypatch):
    """A signal whose handler runs while rclpy's C++ builds a taken message in Python: pybind11
    turns the KeyboardInterrupt into ``RuntimeError: Unable to convert call argument '0'``
    (real rclpy, checked here first); spin_once gives the KeyboardInterrupt back, with the
    RuntimeError as its cause. Without a signal the same error propagates as it is."""
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import String

    monkeypatch.setenv("ROS_DOMAIN_ID", str(DOMAIN_ID))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    context = Context()
    ros = start_ros(["test_process"], context=context)
    nodes: list = []
    built = String.__init__

    def signal_while_built(self, *args, **kwargs):
        signal.raise_signal(signal.SIGTERM)

    def take_one(topic: str, spin) -> None:
        """A new node (rclpy never takes again on a subscription whose take failed), matched,
        then one message taken while its class raises the signal."""
        node = rclpy.create_node(f"signal_in_take_{len(nodes)}", context=context)
        nodes.append(node)
        got: list = []
        node.create_subscription(String, topic, got.append, 10)
        pub = node.create_publisher(String, topic, 10)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        deadline = time.monotonic() + 30.0
        while not got and time.monotonic() < deadline:
            pub.publish(String(data="a"))
            process.spin_once(executor, 0.05)
        assert got, f"{topic}: nothing delivered within 30 s"
        executor.spin_once(timeout_sec=0.2)             # the rest of the burst
        pub.publish(String(data="b"))
        monkeypatch.setattr(String, "__init__", signal_while_built)
        try:
            while time.monotonic() < deadline:
                spin(executor, 0.05)
        finally:
            monkeypatch.setattr(String, "__init__", built)
            executor.shutdown(timeout_sec=2.0)

    try:
        with pytest.raises(RuntimeError, match="Unable to convert call argument"):
            take_one("/signal_in_take_a", lambda ex, t: ex.spin_once(timeout_sec=t))
        assert ros.interrupted
        with pytest.raises(KeyboardInterrupt) as info:
            take_one("/signal_in_take_b", process.spin_once)
        assert isinstance(info.value.__cause__, RuntimeError)
        process._received.clear()                                   # no signal: as it is
        with pytest.raises(ZeroDivisionError):
            process.spin_once(type("Failing", (), {"spin_once": lambda self, timeout_sec: 1 / 0})(),
                              0.05)
    finally:
        for node in nodes:
            node.destroy_node()
        ros.close()


def test_bad_ros_arguments_are_one_line_and_leave_nothing_started():
    before = signal.getsignal(signal.SIGTERM)
    context = Context()
    with pytest.raises(RosArgumentsError) as info:
        start_ros(["test_process", "--ros-args", "-p", "name:="], context=context)
    assert "\n" not in str(info.value) and "name" in str(info.value)
    assert not context.ok() and signal.getsignal(signal.SIGTERM) is before


@pytest.mark.skipif(not Path("/proc/self/maps").exists(), reason="needs /proc")
def test_playback_runs_on_udp_alone_and_stops_on_sigterm(tmp_path):
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock

    from kick_ros.bag import BagWriter, QosProfile

    bag = tmp_path / "bag"
    with BagWriter(bag) as writer:
        writer.add_topic("/clock", "rosgraph_msgs/msg/Clock", offered_qos=[QosProfile()])
        writer.write("/clock", bytes(serialize_message(Clock())), log_time_ns=1)
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("FASTDDS_", "FASTRTPS_", "RMW_FASTRTPS_"))}
    env.update(ROS_DOMAIN_ID=str(DOMAIN_ID), ROS_AUTOMATIC_DISCOVERY_RANGE="SUBNET",
               PYTHONUNBUFFERED="1")
    log = tmp_path / "playback.log"
    with open(log, "w") as out:
        proc = subprocess.Popen([str(BIN / "playback"), "--ros-args", "-p", f"bag:={bag}",
                                 "-p", "exit_when_done:=false"],
                                stdout=out, stderr=subprocess.STDOUT, env=env)
    try:
        deadline = time.monotonic() + 60.0
        while "playing" not in log.read_text():
            assert proc.poll() is None, log.read_text()
            assert time.monotonic() < deadline, "playback did not come up"
            time.sleep(0.05)
        maps = Path(f"/proc/{proc.pid}/maps").read_text()
        assert not any("/dev/shm/fastrtps_port" in line for line in maps.splitlines())
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=20) == 0, log.read_text()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert "Traceback" not in log.read_text()
