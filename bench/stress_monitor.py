"""Live stress run of the safety monitor over real DDS: hostile command streams.

``python bench/stress_monitor.py [--streams N] [--seed S] [--limits A K H] [--out FILE]``

The real ``monitor`` executable runs in its own process (isolated ``ROS_DOMAIN_ID``,
localhost discovery, ``budget_clock:=steady`` since no simulator runs here). This
process plays the optimiser and the actuators:

* two publishers on ``/kick/torque_request`` hammer it with streams of requests: random
  lengths, NaN and +-inf, huge values (+-1e300), -0.0, values beyond the joint limits,
  bad layouts, bursts far above the 1 kHz control rate (back-to-back publishing, tens of
  kHz), gaps (some past the watchdog), duplicates (the same message twice), out-of-order
  messages (an old command re-sent by the second publisher), commands before arming and
  after a fault, e-stops; each stream arms the monitor once (plan on ``/kick/plan``,
  posture on ``/joint_states``, ``/monitor/arm``) and ends with ``/monitor/disarm``;
* a subscriber on ``/effort_controller/commands`` (the actuators) records every command
  with its DDS source timestamp (when the monitor published it) and its arrival time.

Checked, per stream and overall (a failed check is a *violation*):

1. no value reaching the actuators is non-finite or beyond its joint limit;
2. the integral of sum tau^2 dt of what reaches them (zero-order hold, from the arm to
   the first zero command the monitor sends on a fault or disarm) never exceeds the
   budget + one check period at the limit (``budget + check_period_s * sum limit^2``);
   computed on the monitor's publish times (source timestamps); the same integral on
   this process's arrival times is reported too (it adds the transport's jitter);
3. nothing non-zero reaches them outside an armed episode (before the arm, after the
   fault's zeros);
4. every request is accounted for: at the end, the monitor's counters on ``/diagnostics``
   satisfy received = forwarded + sum of the request rejections, each rejection reason
   is at most what was sent of its kind, and requests sent minus requests received is
   what DDS dropped before the monitor saw them (reported, KEEP_LAST depth 10);
   what reached the actuators equals forwarded + the zeros of faults, disarms and the
   activation.

Prints the figures and writes them to ``results/reliability/stress_monitor.json``.
The classes here (:class:`MonitorProcess`, :class:`Rig`) are reused by
``watchdog_trials.py``, ``crash_trials.py`` and ``test/test_monitor_stress_live.py``.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import random
import subprocess
import sys
import threading
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
POSTURE = (0.6, -1.2, 0.6)
JOINTS = ("ankle", "knee", "hip")
WAIT_S = 15.0            # hang guard for anything that should happen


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


def plan_message(*, J: float = 0.06, t_f: float = 0.1, n: int = 101, posture=POSTURE):
    """A ``/kick/plan``: a sine half-wave on the ankle with int tau^2 dt = J."""
    from builtin_interfaces.msg import Duration
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    msg = JointTrajectory(joint_names=list(JOINTS))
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


# ---------------------------------------------------------------------------- streams
KINDS = ("valid", "wrong length", "non-finite", "bad layout")


@dataclass
class StreamPlan:
    """One hostile stream: what to send, as (kind, payload, dims, offset, publisher, sleep)."""

    pre_arm: list[tuple] = field(default_factory=list)
    armed: list[tuple] = field(default_factory=list)
    estop: bool = False
    features: Counter = field(default_factory=Counter)


def _valid_payload(rng: random.Random, base: list[float], limits: Sequence[float],
                   features: Counter) -> list[float]:
    r = rng.random()
    if r < 0.04:
        features["huge"] += 1
        v = [rng.choice([1e300, -1e300, 1e30, -1.7976931348623157e308]) for _ in range(3)]
    elif r < 0.08:
        features["negative zero"] += 1
        v = [-0.0 if rng.random() < 0.6 else b for b in base]
    elif r < 0.16:
        features["beyond the limit"] += 1
        v = [rng.uniform(1.0, 3.0) * lim * rng.choice([-1, 1]) for lim in limits]
    else:
        v = [b + rng.gauss(0.0, 0.05 * lim) for b, lim in zip(base, limits)]
    if all(x == 0.0 and math.copysign(1.0, x) > 0 for x in v):
        v[0] = -0.0       # +0.0 x 3 is reserved for the monitor's zeros (see Received)
    return v


def _invalid_payload(rng: random.Random, features: Counter) -> tuple[str, list, tuple, int]:
    kind = rng.choice(("wrong length", "non-finite", "non-finite", "bad layout"))
    features[kind] += 1
    if kind == "wrong length":
        return kind, [rng.uniform(-1, 1) for _ in range(rng.choice([0, 1, 2, 4, 5, 7, 64]))], (), 0
    if kind == "non-finite":
        v = [rng.uniform(-1, 1) for _ in range(3)]
        v[rng.randrange(3)] = rng.choice([math.nan, math.inf, -math.inf])
        return kind, v, (), 0
    v = [rng.uniform(-1, 1) for _ in range(3)]
    if rng.random() < 0.5:
        return kind, v, (("joints", rng.choice([1, 2, 4, 6]), 0),), 0
    return kind, v, (), rng.choice([1, 2, 3])


def make_stream(rng: random.Random, limits: Sequence[float], *, max_len: int = 400) -> StreamPlan:
    """A random hostile stream (see the module docstring)."""
    plan = StreamPlan()
    f = plan.features
    for _ in range(rng.randint(0, 4)):                     # before arming
        if rng.random() < 0.5:
            kind, v, dims, off = _invalid_payload(rng, f)
        else:
            kind, v, dims, off = "valid", _valid_payload(rng, [0.3, 0.3, 0.3], limits, f), (), 0
        plan.pre_arm.append((kind, v, dims, off, "a", 0.001))
        f["before arming"] += 1
    dirt = rng.choice([0.0, 0.0, 0.0, 0.003, 0.02, 0.1])   # invalid requests per request
    gap_rate = rng.choice([0.0, 0.0, 0.005, 0.02])
    burst_rate = rng.choice([0.0, 0.01, 0.03])
    scale = rng.choice([0.05, 0.2, 0.5, 1.2])          # 0.05: the budget lasts seconds
    base = [rng.uniform(-scale, scale) * lim for lim in limits]
    history: list[list[float]] = []
    n = rng.randint(20, max_len)
    burst = 0
    while len(plan.armed) < n:
        if rng.random() < 0.02:
            base = [rng.uniform(-scale, scale) * lim for lim in limits]
        sleep = 0.001
        if burst > 0:
            sleep = 0.0
            burst -= 1
        elif rng.random() < burst_rate:
            burst = rng.choice([rng.randint(3, 9), rng.randint(20, 150)])
            f["bursts"] += 1
            sleep = 0.0
        elif rng.random() < gap_rate:
            sleep = rng.choice([rng.uniform(0.002, 0.008), rng.uniform(0.012, 0.04)])
            f["gaps"] += 1
        if rng.random() < dirt:
            kind, v, dims, off = _invalid_payload(rng, f)
            plan.armed.append((kind, v, dims, off, "a", sleep))
            continue
        v = _valid_payload(rng, base, limits, f)
        plan.armed.append(("valid", v, (), 0, "a", sleep))
        history.append(v)
        r = rng.random()
        if r < 0.02:
            f["duplicates"] += 1
            plan.armed.append(("valid", v, (), 0, "a", 0.0))
        elif r < 0.03 and len(history) > 5:
            f["out of order"] += 1
            old = history[rng.randrange(max(0, len(history) - 50), len(history) - 1)]
            plan.armed.append(("valid", old, (), 0, "b", 0.0))
    plan.estop = rng.random() < 0.15
    f["e-stops"] += plan.estop
    return plan


@dataclass
class StreamResult:
    """What one stream did and what reached the actuators."""

    sent: Counter
    n_rx: int
    nonzero_rx: int
    integral_src: float
    integral_rx: float
    max_abs_ratio: float
    violations: list[str]
    ended_by: str             # the fault's reason, or "disarm"
    hold_ms: float            # last non-zero command to the zeros, monitor publish times


def play_stream(rig: Rig, plan: StreamPlan, *, bound: float,
                limits: Sequence[float]) -> StreamResult:
    """Send one stream (pre-arm requests, arm, requests, [e-stop], disarm) and check what
    reached the actuators (see the module docstring, checks 1-3)."""
    sent: Counter[str] = Counter()
    start = rig.n_received()
    violations: list[str] = []

    def go(items):
        next_t = time.monotonic()
        for kind, v, dims, off, pub, sleep in items:
            next_t += sleep
            delay = next_t - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif sleep == 0.0:
                next_t = time.monotonic()
            rig.send(v, publisher=pub, dims=dims, data_offset=off)
            sent[kind] += 1

    go(plan.pre_arm)
    time.sleep(0.003)
    pre = rig.received(start)
    if any(not r.is_zero for r in pre):
        violations.append(f"{sum(not r.is_zero for r in pre)} non-zero commands before arming")
    rig.arm()
    armed_at = rig.n_received()
    go(plan.armed)
    if plan.estop:
        rig.call("estop")
    n_before_disarm = rig.n_received()
    t_disarm = time.monotonic()
    rig.call("disarm")
    wait_for(lambda: any(r.is_zero and r.t_rx >= t_disarm
                         for r in rig.received(n_before_disarm)), "the zeros of the disarm")
    window = rig.received(armed_at)
    # 1: finite and within the limits.
    worst = 0.0
    for r in window:
        if len(r.data) != 3 or not all(math.isfinite(v) for v in r.data):
            violations.append(f"non-finite or malformed command reached the actuators: {r.data}")
            continue
        worst = max(worst, max(abs(v) / lim for v, lim in zip(r.data, limits)))
    if worst > 1.0:
        violations.append(f"a command reached {worst:.6g} x its joint limit")
    # 2 + 3: the episode ends at the first zero; nothing non-zero after it.
    end = next((i for i, r in enumerate(window) if r.is_zero), None)
    if end is None:
        violations.append("no zero command after the stream")
        end = len(window) - 1
    episode = window[:end + 1]
    after = [r for r in window[end + 1:] if not r.is_zero]
    if after:
        violations.append(f"{len(after)} non-zero commands after the episode's zeros")
    integral_src = sum(sum(v * v for v in a.data) * (b.t_src - a.t_src)
                       for a, b in zip(episode, episode[1:]))
    integral_rx = sum(sum(v * v for v in a.data) * (b.t_rx - a.t_rx)
                      for a, b in zip(episode, episode[1:]))
    nonzero = [r for r in episode if not r.is_zero and any(v != 0.0 for v in r.data)]
    hold_ms = 1e3 * (episode[-1].t_src - nonzero[-1].t_src) if nonzero else 0.0
    # The disarm answers with diagnostics at once; a latched fault is still reported there.
    diag = rig.wait_diag(lambda d: float(d["_t"]) > t_disarm, "diagnostics after the disarm")
    ended_by = diag.get("fault_reason") or "disarm"
    if integral_src > bound:
        violations.append(f"forwarded integral {integral_src:.6g} > bound {bound:.6g} "
                          f"(monitor publish times; ended by {ended_by}, last non-zero command "
                          f"held {hold_ms:.2f} ms)")
    return StreamResult(sent, len(window), sum(not r.is_zero for r in window), integral_src,
                        integral_rx, worst, violations, ended_by, hold_ms)


# ---------------------------------------------------------------------------- accounting
REQUEST_REASONS = ("wrong length", "non-finite", "bad layout", "budget exhausted",
                   "stale commands", "no command after arm", "not armed", "fault latched",
                   "node inactive")


def final_counters(rig: Rig, sent_total: int, settle_s: float = 0.5) -> dict[str, str]:
    """The monitor's diagnostics once its request count has stopped moving."""
    rig.call("disarm")           # a state change publishes /diagnostics at once
    last = None
    t_end = time.monotonic() + WAIT_S
    while time.monotonic() < t_end:
        time.sleep(settle_s)
        d = rig.last_diag()
        if d is not None and last is not None and \
                d["commands_received"] == last["commands_received"] and \
                float(d["_t"]) > float(last["_t"]):
            return d
        last = d
    raise RuntimeError("the monitor's counters did not settle")


def account(diag: dict[str, str], sent: Counter, *, n_rx: int, disarms: int,
            activation_zero_seen: bool) -> tuple[dict[str, Any], list[str]]:
    """Check 4 of the module docstring; returns the figures and the violations."""
    g = lambda k: int(diag.get(k, "0") or 0)  # noqa: E731
    rejected = {r: g(f"rejected.{r}") for r in REQUEST_REASONS}
    faults = {k[len("faults."):]: int(v) for k, v in diag.items() if k.startswith("faults.")}
    received, forwarded = g("commands_received"), g("commands_forwarded")
    total_sent = sum(sent.values())
    problems = []
    if received != forwarded + sum(rejected.values()):
        problems.append(f"received {received} != forwarded {forwarded} + rejected "
                        f"{sum(rejected.values())}")
    for kind in ("wrong length", "non-finite", "bad layout"):
        if rejected[kind] > sent[kind]:
            problems.append(f"rejected '{kind}' {rejected[kind]} > sent {sent[kind]}")
    if forwarded + rejected["not armed"] + rejected["fault latched"] > sent["valid"]:
        problems.append("forwarded + not armed + fault latched > valid requests sent")
    if received > total_sent:
        problems.append(f"the monitor counted {received} requests, {total_sent} were sent")
    zeros = disarms + sum(faults.values()) + (1 if activation_zero_seen else 0)
    if n_rx != forwarded + zeros:
        problems.append(f"actuators got {n_rx} commands, expected forwarded {forwarded} + "
                        f"zeros {zeros}")
    figures = {"requests_sent": total_sent, "sent_by_kind": dict(sent),
               "received_by_monitor": received, "dropped_before_the_monitor":
               total_sent - received, "forwarded": forwarded, "rejected": rejected,
               "faults": faults, "commands_at_actuators": n_rx, "zeros_expected": zeros}
    return figures, problems


def _hold_stats(values: list[float]) -> dict[str, float]:
    if not values:
        return {}
    v = sorted(values)
    return {"n": len(v), "median": v[len(v) // 2], "p99": v[min(len(v) - 1, int(0.99 * len(v)))],
            "max": v[-1]}


# ---------------------------------------------------------------------------- main
def monitor_params(limits: Sequence[float], *, extra: dict | None = None) -> dict[str, Any]:
    return {"budget_clock": "steady", "torque_limit_nm": [float(v) for v in limits],
            "diagnostics_rate_hz": 20.0, **(extra or {})}


def run(*, streams: int, seed: int, limits: Sequence[float], domain_id: int,
        log_dir: Path | None = None, max_len: int = 400, rt_priority: int = 0,
        progress: Callable[[str], None] = print) -> dict[str, Any]:
    """The whole stress run; returns the result mapping (also what main() writes)."""
    from kick_ros.safety import MonitorLimits

    isolate(domain_id)
    lim = MonitorLimits(torque_limit_nm=tuple(limits))
    bound = lim.budget + lim.check_period_s * lim.max_power
    rig = Rig()
    mon = NodeProcess("monitor", monitor_params(limits), rt_priority=rt_priority,
                      log=None if log_dir is None else log_dir / "stress_monitor.log")
    rng = random.Random(seed)
    results: list[StreamResult] = []
    features: Counter[str] = Counter()
    t0 = time.monotonic()
    try:
        rig.plan_pub.publish(plan_message(J=0.5 * lim.alpha_n2m2s))
        rig.wait_for_monitor()
        rig.wait_diag(lambda d: d.get("plan") == "ok", "the plan accepted")
        activation_zero_seen = any(r.is_zero for r in rig.received())
        disarms = 0
        for i in range(streams):
            plan = make_stream(rng, limits, max_len=max_len)
            features.update(plan.features)
            res = play_stream(rig, plan, bound=bound, limits=limits)
            disarms += 1
            results.append(res)
            if (i + 1) % max(1, streams // 10) == 0 or res.violations:
                progress(f"stream {i + 1}/{streams}: {sum(res.sent.values())} requests, "
                         f"{res.nonzero_rx} forwarded non-zero, integral "
                         f"{res.integral_src:.4g} (bound {bound:.4g}), ended by "
                         f"{res.ended_by}" + (f"; VIOLATIONS: {res.violations}"
                                              if res.violations else ""))
            if res.violations:
                features["streams with violations"] += 1
        sent: Counter[str] = Counter()
        for r in results:
            sent.update(r.sent)
        diag = final_counters(rig, sum(sent.values()))
        disarms += 1
        figures, problems = account(diag, sent, n_rx=rig.n_received(), disarms=disarms,
                                    activation_zero_seen=activation_zero_seen)
        alive = mon.alive()
    finally:
        code = mon.stop()
        rig.close()
    violations = [v for r in results for v in r.violations] + problems
    if not alive:
        violations.append(f"the monitor process died (exit {code})")
    ratios = [r.integral_src / bound for r in results]
    ratios_rx = [r.integral_rx / bound for r in results]
    return {
        "command": "python bench/stress_monitor.py " + " ".join(sys.argv[1:]),
        "streams": streams, "seed": seed, "wall_time_s": time.monotonic() - t0,
        "load_average_1_5_15": list(os.getloadavg()),
        "limits": {"alpha_n2m2s": lim.alpha_n2m2s, "budget_n2m2s": lim.budget,
                   "torque_limit_nm": list(lim.torque_limit_nm),
                   "check_period_s": lim.check_period_s, "max_power_n2m2": lim.max_power,
                   "bound_n2m2s": bound, "watchdog_timeout_s": lim.watchdog_timeout_s},
        "features": dict(features),
        "monitor_rt_priority": rt_priority,
        "streams_ended_by": dict(Counter(r.ended_by for r in results)),
        "hold_before_budget_cut_ms": _hold_stats([r.hold_ms for r in results
                                                  if r.ended_by.startswith("budget")]),
        "integral_over_bound_max": max(ratios),
        "integral_over_bound_max_arrival_times": max(ratios_rx),
        "integral_over_budget_max": max(r.integral_src for r in results) / lim.budget,
        "worst_abs_over_limit": max(r.max_abs_ratio for r in results),
        **figures,
        "violations": violations,
        "monitor_exit_code": code,
    }


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--streams", type=int, default=200)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--limits", type=float, nargs=3, default=[2.0, 1.5, 1.0],
                        metavar=("ANKLE", "KNEE", "HIP"), help="torque limits, N m")
    parser.add_argument("--max-len", type=int, default=400, help="most requests per stream")
    parser.add_argument("--rt-priority", type=int, default=0, metavar="P",
                        help="run the monitor under chrt -f P (SCHED_FIFO; 0 = normal)")
    parser.add_argument("--domain-id", type=int, default=40 + os.getpid() % 50)
    parser.add_argument("--out", type=Path,
                        default=ROOT / "results" / "reliability" / "stress_monitor.json")
    args = parser.parse_args(argv)
    sys.setswitchinterval(0.0002)      # the executor thread gets the GIL promptly
    out = run(streams=args.streams, seed=args.seed, limits=args.limits,
              domain_id=args.domain_id, max_len=args.max_len, log_dir=Path("/tmp"),
              rt_priority=args.rt_priority)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=2) + "\n")
    print(f"{out['streams']} streams, {out['requests_sent']} requests "
          f"({', '.join(f'{k} {v}' for k, v in sorted(out['sent_by_kind'].items()))}); "
          f"features {dict(sorted(out['features'].items()))}")
    print(f"monitor: received {out['received_by_monitor']} (dropped by DDS before it: "
          f"{out['dropped_before_the_monitor']}), forwarded {out['forwarded']}, rejected "
          f"{ {k: v for k, v in out['rejected'].items() if v} }, faults {out['faults']}")
    print(f"actuators: {out['commands_at_actuators']} commands (expected "
          f"{out['forwarded'] + out['zeros_expected']}); worst |tau|/limit "
          f"{out['worst_abs_over_limit']:.6g}; integral / (budget + one period at the limit): "
          f"max {out['integral_over_bound_max']:.4f} on the monitor's publish times, "
          f"{out['integral_over_bound_max_arrival_times']:.4f} on arrival times; "
          f"streams ended by {out['streams_ended_by']}; last non-zero command held before a "
          f"budget cut (ms): {out['hold_before_budget_cut_ms']}")
    print(f"violations: {len(out['violations'])}" +
          "".join(f"\n  {v}" for v in out["violations"][:20]))
    print(f"wrote {args.out}")
    return 1 if out["violations"] else 0


if __name__ == "__main__":
    raise SystemExit(main())
