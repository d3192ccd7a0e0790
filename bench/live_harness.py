"""The live harness of the bench scripts and of the live tests (test/conftest.py,
test/test_monitor_stress_live.py): the real executables in processes of their own on an
isolated ``ROS_DOMAIN_ID`` (:class:`NodeProcess`, :func:`isolate`), a rig that plays the
optimiser and the actuators around a monitor (:class:`Rig`), executors spun in threads
(:class:`Spinner`), the ``/kick/plan`` they publish (:func:`plan_message`), and a watch
on the machine itself (:class:`HostStalls`). A library, not a benchmark.
"""
from __future__ import annotations

import math
import os
import subprocess
import sys
import threading
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

from kick_ros.contract import PLAN_JOINTS

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
POSTURE = (0.6, -1.2, 0.6)
WAIT_S = 15.0            # hang guard for anything that should happen


class HostStalls(threading.Thread):
    """The machine's own stalls while open (a context manager): a thread under SCHED_FIFO
    99 where allowed (else normal scheduling: then it also counts its process's waits)
    sleeps ``tick_s`` at a time and records each wake-up later than ``threshold_s``. No
    thread of the project runs above priority 60, so a late wake-up of this one is time
    the machine gave nobody here: a virtual machine's host taking its vCPUs, not a process
    of the kick holding its own (or this process's other threads held the GIL it wakes to:
    keep them waiting on a child meanwhile, as subprocess.run does). Times in s, on the
    steady clock (``time.monotonic``).

    Attributes:
        stalls: ``(steady time at the wake-up, how late)`` of each, s.
        fifo: whether SCHED_FIFO 99 was granted.
    """

    def __init__(self, *, threshold_s: float = 0.05, tick_s: float = 0.001) -> None:
        super().__init__(name="host_stalls", daemon=True)
        self.threshold_s, self.tick_s = float(threshold_s), float(tick_s)
        self.stalls: list[tuple[float, float]] = []
        self.fifo = False
        self._stop_event = threading.Event()

    @property
    def longest_s(self) -> float:
        """The longest stall seen, s (0 if none)."""
        return max((late for _, late in self.stalls), default=0.0)

    def run(self) -> None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(99))  # this thread
            self.fifo = True
        except (OSError, AttributeError):
            pass
        last = time.monotonic()
        while not self._stop_event.wait(self.tick_s):
            now = time.monotonic()
            if now - last - self.tick_s > self.threshold_s:
                self.stalls.append((now, now - last - self.tick_s))
            last = now

    def within(self, t0: float, t1: float) -> float:
        """How much of the steady interval ``[t0, t1]`` the stalls took, s."""
        return sum(max(0.0, min(t1, t) - max(t0, t - late)) for t, late in list(self.stalls))

    def stop(self) -> None:
        """End the watch (the thread exits within a tick)."""
        self._stop_event.set()
        self.join(timeout=1.0)

    def __enter__(self) -> "HostStalls":
        self.start()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.stop()

    def describe(self) -> str:
        """One line: how many stalls, the longest, under which scheduling."""
        how = "SCHED_FIFO 99" if self.fifo else "normal scheduling"
        return (f"{len(self.stalls)} host stall(s) over {self.threshold_s * 1e3:g} ms, longest "
                f"{self.longest_s * 1e3:.0f} ms (watch under {how})")


def isolate(domain_id: int, *, udp_only: bool = False) -> None:
    """Use ``domain_id`` and localhost discovery for this process and its children; with
    ``udp_only`` the SUBNET range and Fast DDS over UDP alone instead: Jazzy's
    rmw_fastrtps installs shared memory + UDP itself at the LOCALHOST range (overriding
    ``FASTDDS_BUILTIN_TRANSPORTS`` and XML profiles); the domain id keeps runs apart."""
    os.environ["ROS_DOMAIN_ID"] = str(int(domain_id))
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET" if udp_only else "LOCALHOST"
    if udp_only:
        os.environ["FASTDDS_BUILTIN_TRANSPORTS"] = "UDPv4"


def wait_for(predicate: Callable[[], Any], what: str, timeout: float = WAIT_S) -> Any:
    """Poll until ``predicate()`` is truthy; RuntimeError naming ``what`` after timeout."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.001)
    raise RuntimeError(f"timed out after {timeout:g} s waiting for {what}")


def ros_args(params: dict[str, Any]) -> list[str]:
    """``--ros-args -p name:=value ...`` for a parameter mapping (YAML literals)."""
    out = ["--ros-args"]
    for name, value in params.items():
        if isinstance(value, bool):
            text = "true" if value else "false"
        elif isinstance(value, (list, tuple)):
            text = "[" + ", ".join(repr(float(v)) for v in value) + "]"
        elif isinstance(value, float):
            text = repr(value)
        else:
            text = str(value)
        out += ["-p", f"{name}:={text}"]
    return out


class NodeProcess:
    """One of the package's executables in its own process (stdout+stderr to a log)."""

    def __init__(self, executable: str, params: dict[str, Any], *, log: Path | None = None,
                 extra_args: Sequence[str] = (), rt_priority: int = 0, nice: int = 0,
                 python: bool = False) -> None:
        """``executable``: a name in the virtualenv's bin/, or (``python``) a script path;
        ``rt_priority``: under ``chrt -f``; ``nice``: under ``nice -n`` (negative: favoured)."""
        self.executable = executable
        self.log_path = log
        self._log = open(log, "w") if log is not None else subprocess.DEVNULL
        prefix = ["chrt", "-f", str(int(rt_priority))] if rt_priority else []
        if nice:
            prefix = ["nice", "-n", str(int(nice)), *prefix]
        program = [sys.executable, executable] if python else [str(BIN / executable)]
        self.proc = subprocess.Popen([*prefix, *program, *extra_args, *ros_args(params)],
                                     stdout=self._log, stderr=subprocess.STDOUT,
                                     env=dict(os.environ, PYTHONUNBUFFERED="1"))

    @property
    def pid(self) -> int:
        return self.proc.pid

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self, timeout: float = 10.0) -> int | None:
        """SIGINT, then SIGKILL after ``timeout``; the exit code."""
        if self.proc.poll() is None:
            self.proc.send_signal(2)
            try:
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        if self._log is not subprocess.DEVNULL:
            self._log.close()
        return self.proc.returncode

    def kill(self) -> None:
        """SIGKILL now."""
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait()
        if self._log is not subprocess.DEVNULL:
            self._log.close()

    def rss_kb(self) -> int | None:
        """Resident set size in kB (None once gone)."""
        try:
            with open(f"/proc/{self.proc.pid}/status") as fh:
                for line in fh:
                    if line.startswith("VmRSS:"):
                        return int(line.split()[1])
        except OSError:
            return None
        return None


def plan_message(*, posture: Sequence[float] = POSTURE, J: float = 0.06, t_f: float = 0.1,
                 n: int = 101) -> Any:
    """A ``/kick/plan`` JointTrajectory: a sine half-wave on the ankle with int tau^2 dt = J
    (N^2 m^2 s) over ``t_f`` s in ``n`` points, every point at ``posture`` (rad)."""
    from builtin_interfaces.msg import Duration
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    msg = JointTrajectory(joint_names=list(PLAN_JOINTS))
    amp = math.sqrt(2.0 * J / t_f)
    for k in range(n):
        t = t_f * k / (n - 1)
        ns = int(round(t * 1e9))
        msg.points.append(JointTrajectoryPoint(
            positions=list(posture), velocities=[0.0, 0.0, 0.0],
            effort=[amp * math.sin(math.pi * t / t_f), 0.0, 0.0],
            time_from_start=Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)))
    return msg


@dataclass
class Received:
    """One command at the actuators: arrival (steady, s), DDS source time (s), values."""

    t_rx: float
    t_src: float
    data: tuple[float, ...]

    @property
    def is_zero(self) -> bool:
        """The monitor's zero command: exactly +0.0 three times (a forwarded request of
        -0.0 keeps its sign bits, and the stress never sends +0.0 x 3 as a request)."""
        return len(self.data) == 3 and all(v == 0.0 and math.copysign(1.0, v) > 0
                                           for v in self.data)


class Spinner:
    """A SingleThreadedExecutor over ``nodes`` in a daemon thread, spun with spin_once until
    :meth:`stop` (Executor.shutdown() from another thread while spin() runs can hit the
    executor's destroyed guard condition, rclpy 7)."""

    def __init__(self, context: Any, *nodes: Any) -> None:
        from rclpy.executors import SingleThreadedExecutor

        self.context = context
        self.executor = SingleThreadedExecutor(context=context)
        for node in nodes:
            self.executor.add_node(node)
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set() and self.context.ok():
            self.executor.spin_once(timeout_sec=0.05)

    def stop(self) -> None:
        self._stop.set()
        self.thread.join(timeout=2.0)
        self.executor.shutdown(timeout_sec=2.0)


class Rig:
    """Plays optimiser, encoders and actuators for a monitor running elsewhere.

    One rclpy context, a node with two request publishers, the plan and joint-state
    publishers, the arm/disarm/estop clients, and subscribers on the actuators' topic and
    ``/diagnostics``; spun by an executor thread.
    """

    def __init__(self, *, name: str = "stress") -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray
        from std_srvs.srv import Trigger
        from trajectory_msgs.msg import JointTrajectory

        from kick_ros.nodes.common import (COMMAND_QOS, DIAGNOSTICS_QOS, LATCHED_QOS,
                                           STATE_QOS, status_values)

        self._status_values = status_values
        self._Float64MultiArray = Float64MultiArray
        self._JointState = JointState
        self._Trigger = Trigger
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=int(os.environ["ROS_DOMAIN_ID"]))
        self.node = Node(name, context=self.ctx)
        self.node_b = Node(name + "_b", context=self.ctx)
        n = self.node
        self.req_a = n.create_publisher(Float64MultiArray, "/kick/torque_request", COMMAND_QOS)
        self.req_b = self.node_b.create_publisher(Float64MultiArray, "/kick/torque_request",
                                                  COMMAND_QOS)
        self.plan_pub = n.create_publisher(JointTrajectory, "/kick/plan", LATCHED_QOS)
        self.js_pub = n.create_publisher(JointState, "/joint_states", STATE_QOS)
        self.lock = threading.Lock()
        self.commands: list[Received] = []
        self.diags: list[dict[str, str]] = []
        self.diag_names: Counter[str] = Counter()
        # Deep queue here: the actuators' side must not be where messages are lost.
        deep = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)
        n.create_subscription(Float64MultiArray, "/effort_controller/commands",
                              self._on_command, deep)
        n.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, DIAGNOSTICS_QOS)
        self.clients = {c: n.create_client(Trigger, f"/monitor/{c}")
                        for c in ("arm", "disarm", "estop")}
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(n)
        self.executor.add_node(self.node_b)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    # ------------------------------------------------------------------ callbacks
    def _on_command(self, msg: Any, info: dict) -> None:
        t = time.monotonic()
        src = info.get("source_timestamp") if isinstance(info, dict) else None
        rec = Received(t, (src or 0) * 1e-9, tuple(msg.data))
        with self.lock:
            self.commands.append(rec)

    def _on_diag(self, msg: Any) -> None:
        for status in msg.status:
            values = self._status_values(status)
            values["_name"] = status.name
            values["_message"] = status.message
            values["_level"] = str(int.from_bytes(status.level, "little")
                                   if isinstance(status.level, bytes) else int(status.level))
            values["_t"] = repr(time.monotonic())
            with self.lock:
                self.diags.append(values)
                self.diag_names[status.name] += 1
                if len(self.diags) > 5000:
                    del self.diags[:2500]

    # ------------------------------------------------------------------ helpers
    def received(self, start: int = 0) -> list[Received]:
        with self.lock:
            return self.commands[start:]

    def n_received(self) -> int:
        with self.lock:
            return len(self.commands)

    def last_diag(self, name: str = "kick_ros/monitor",
                  predicate: Callable[[dict], bool] = lambda d: True) -> dict[str, str] | None:
        with self.lock:
            return next((d for d in reversed(self.diags)
                         if d["_name"] == name and predicate(d)), None)

    def wait_diag(self, predicate: Callable[[dict], bool], what: str,
                  name: str = "kick_ros/monitor", timeout: float = WAIT_S) -> dict[str, str]:
        return wait_for(lambda: self.last_diag(name, predicate), f"/diagnostics with {what}",
                        timeout)

    def wait_for_monitor(self, timeout: float = 60.0) -> None:
        """Until the monitor's subscriptions, services and diagnostics are matched here."""
        wait_for(lambda: self.req_a.get_subscription_count() >= 1
                 and self.req_b.get_subscription_count() >= 1
                 and self.js_pub.get_subscription_count() >= 1
                 and self.plan_pub.get_subscription_count() >= 1
                 and all(c.service_is_ready() for c in self.clients.values())
                 and self.last_diag() is not None, "discovery of the monitor", timeout)

    def call(self, name: str, timeout: float = WAIT_S) -> Any:
        future = self.clients[name].call_async(self._Trigger.Request())
        wait_for(future.done, f"/monitor/{name} response", timeout)
        return future.result()

    def send(self, data: Sequence[float], *, publisher: str = "a", dims=(),
             data_offset: int = 0) -> float:
        from std_msgs.msg import MultiArrayDimension

        msg = self._Float64MultiArray(data=[float(v) for v in data])
        if dims:
            msg.layout.dim = [MultiArrayDimension(label=l, size=s, stride=st)
                              for l, s, st in dims]
        msg.layout.data_offset = int(data_offset)
        (self.req_a if publisher == "a" else self.req_b).publish(msg)
        return time.monotonic()

    def publish_posture(self, posture=POSTURE) -> None:
        msg = self._JointState(name=["ankle", "knee", "hip", "rail"],
                               position=[*posture, 0.55], velocity=[0.0] * 4,
                               effort=[0.0] * 4)
        msg.header.stamp = self.node.get_clock().now().to_msg()
        self.js_pub.publish(msg)

    def arm(self, attempts: int = 200) -> Any:
        """Publish the posture and call arm until it succeeds (the joint state and the
        service call travel separately: the first calls may beat the posture)."""
        response = None
        for _ in range(attempts):
            self.publish_posture()
            time.sleep(0.002)
            response = self.call("arm")
            if response.success:
                return response
            if not response.message.startswith(("no joint state", "no plan")):
                break
        raise RuntimeError(f"arm refused: {response.message if response else '?'}")

    def close(self) -> None:
        import rclpy

        self.executor.shutdown(timeout_sec=2.0)
        self.thread.join(timeout=2.0)
        self.node.destroy_node()
        self.node_b.destroy_node()
        rclpy.try_shutdown(context=self.ctx)
