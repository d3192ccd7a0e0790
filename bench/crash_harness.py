"""The crash trials' harness (bench/crash_trials.py, bench/bag_crash_trials.py): the
actuator-side observer and independent raw recorder with its unique probe messages
(:class:`Harness`), the processes' parameters, and the waits around a kill (the kick's
start, a random kill within the torque, the zeros after it; :class:`Void` for a trial that
measures nothing). A library, not a benchmark.
"""
from __future__ import annotations

import os
import random
import threading
import time
from pathlib import Path
from typing import Any

from live_harness import ROOT, HostStalls, NodeProcess, Received, Spinner, wait_for  # bench/

DEFAULT_PLAN = ROOT / "kick_ros" / "data" / "default_plan.yaml"
WRITER_BOUND_S = 0.25 + 0.1        # BagWriter: 1.25 x flush period (0.2 s), + scheduling
PROBE_PERIOD_S = 0.01              # the watcher's unique probe messages on /diagnostics


class Harness:
    """Actuator-side observer and independent raw recorder (one context, one thread), and a
    watch on the machine's own stalls (:attr:`host_stalls`)."""

    def __init__(self) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.context import Context
        from rclpy.node import Node
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray
        from std_srvs.srv import Trigger

        from kick_ros.nodes.bag_recorder import CONTRACT_TOPICS
        from kick_ros.nodes.common import status_values

        self._status_values = status_values
        self._Trigger = Trigger
        self.host_stalls = HostStalls(threshold_s=0.02)
        self.host_stalls.start()
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=int(os.environ["ROS_DOMAIN_ID"]))
        self.node = Node("crash_watcher", context=self.ctx)
        self.lock = threading.Lock()
        self.commands: list[Received] = []
        self.efforts: list[tuple[float, int, tuple[float, ...]]] = []   # t_rx, stamp ns, effort
        self.diags: list[tuple[float, str, str, dict]] = []
        self.raw: list[tuple[float, str, bytes]] = []
        deep = lambda durability: QoSProfile(  # noqa: E731
            history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE,
            durability=durability)
        n = self.node
        n.create_subscription(Float64MultiArray, "/effort_controller/commands", self._on_cmd,
                              deep(DurabilityPolicy.VOLATILE))
        n.create_subscription(JointState, "/joint_states", self._on_js,
                              deep(DurabilityPolicy.VOLATILE))
        n.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag,
                              deep(DurabilityPolicy.VOLATILE))
        for topic in CONTRACT_TOPICS:
            n.create_subscription(topic.msg_class, topic.name, self._raw_cb(topic.name),
                                  deep(topic.qos.durability), raw=True)
        self.reset_client = n.create_client(Trigger, "/sim_node/reset")
        # A probe of unique messages for the recorder's bound: /diagnostics status
        # "crash_watcher/probe" with a sequence number, every PROBE_PERIOD_S (wall).
        self.probes: list[tuple[float, int]] = []         # publish time, sequence number
        self._probe_pub = n.create_publisher(DiagnosticArray, "/diagnostics",
                                             deep(DurabilityPolicy.VOLATILE))
        self._probe_seq = 0
        self._probe_node = n
        self._DiagnosticArray = DiagnosticArray
        n.create_timer(PROBE_PERIOD_S, self._probe)
        self.spinner = Spinner(self.ctx, n)

    def diagnostics_readers(self) -> set[bytes]:
        """The endpoint GIDs of every /diagnostics reader in this watcher's graph."""
        return {bytes(info.endpoint_gid)
                for info in self._probe_node.get_subscriptions_info_by_topic("/diagnostics")}

    def probes_reach_new_reader(self, before: set[bytes]) -> bool:
        """Whether the graph holds a /diagnostics reader not in ``before`` (the GIDs seen
        before a new process started) and the probe writer has matched every reader in it.
        A volatile writer sends nothing to a reader it has not matched; and before the new
        process's reader is discovered at all, "matched every reader" holds vacuously."""
        now = self.diagnostics_readers()
        return bool(now - before) and self._probe_pub.get_subscription_count() >= len(now)

    def _probe(self) -> None:
        from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

        self._probe_seq += 1
        msg = self._DiagnosticArray(status=[DiagnosticStatus(
            name="crash_watcher/probe", message=str(self._probe_seq),
            values=[KeyValue(key="seq", value=str(self._probe_seq))])])
        t = time.monotonic()
        self._probe_pub.publish(msg)
        with self.lock:
            self.probes.append((t, self._probe_seq))

    def _on_cmd(self, msg: Any, info: dict) -> None:
        rec = Received(time.monotonic(), (info.get("source_timestamp") or 0) * 1e-9,
                       tuple(msg.data))
        with self.lock:
            self.commands.append(rec)

    def _on_js(self, msg: Any) -> None:
        ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        with self.lock:
            self.efforts.append((time.monotonic(), ns, tuple(msg.effort[:3])))

    def _on_diag(self, msg: Any) -> None:
        t = time.monotonic()
        with self.lock:
            for s in msg.status:
                self.diags.append((t, s.name, s.message, self._status_values(s)))

    def _raw_cb(self, name: str):
        def cb(data: bytes) -> None:
            with self.lock:
                self.raw.append((time.monotonic(), name, bytes(data)))
        return cb

    def since(self, attr: str, t0: float) -> list:
        with self.lock:
            return [x for x in getattr(self, attr) if _t(x) >= t0]

    def forget_before(self, t0: float) -> None:
        """Drop the raw messages and efforts received before ``t0`` (a long run at 1 kHz
        would otherwise hold gigabytes, and every trial would scan them all)."""
        with self.lock:
            self.raw = [x for x in self.raw if x[0] >= t0]
            self.efforts = [x for x in self.efforts if x[0] >= t0]

    def diag(self, name: str, t0: float, predicate=lambda v: True):
        with self.lock:
            return next((d for d in reversed(self.diags) if d[1] == name and d[0] >= t0
                         and predicate(d[3])), None)

    def reset_sim(self, timeout: float = 90.0) -> None:
        """Reset the simulator, re-sending the request every 3 s: after a SIGKILL the dead
        sim_node's service stays in the DDS graph until its lease ends, so a first
        request may go to it (or before the new one is up) and never be answered."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if not self.reset_client.wait_for_service(timeout_sec=1.0):
                continue
            future = self.reset_client.call_async(self._Trigger.Request())
            t = time.monotonic() + 3.0
            while time.monotonic() < t and not future.done():
                time.sleep(0.005)
            if future.done() and future.result() is not None and future.result().success:
                return
        raise RuntimeError(f"timed out after {timeout:g} s waiting for /sim_node/reset")

    def close(self) -> None:
        import rclpy

        self.spinner.stop()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)
        self.host_stalls.stop()

    def writer_bound_s(self, t_kill: float) -> tuple[float, float]:
        """The loss bound of a kill at steady ``t_kill``, s: :data:`WRITER_BOUND_S` of the
        writer's time, widened by the machine's stalls inside it (the writer had none of
        that time); and that widening, s."""
        bound = WRITER_BOUND_S
        for _ in range(5):       # a stall inside the widened part widens it again
            stalled = self.host_stalls.within(t_kill - bound, t_kill)
            if WRITER_BOUND_S + stalled <= bound + 1e-6:
                break
            bound = WRITER_BOUND_S + stalled
        return bound, bound - WRITER_BOUND_S


def _t(x: Any) -> float:
    """Arrival time of a record: a :class:`Received` or a tuple whose first item it is."""
    return x.t_rx if isinstance(x, Received) else x[0]


# ---------------------------------------------------------------------------- processes
SIM_PARAMS = {"real_time_factor": 1.0, "hold_until_command": True}


def optimizer_params(plan: Path) -> dict:
    return {"plan_file": str(plan), "use_sim_time": True, "stream_duration_s": 0.2,
            "arm_retry_period_s": 0.05, "diagnostics_rate_hz": 5.0}


def wait_kick_start(h: Harness, t0: float, timeout: float = 30.0) -> Received:
    """The first non-zero command since ``t0``; Void if the monitor faults after arming
    and before it (the arm reply reached the optimiser after ``arm_timeout_s``: seen on
    this loaded machine, 1.2 s)."""
    t_give_up = time.monotonic() + timeout

    def started() -> Received | None:
        if time.monotonic() > t_give_up:
            # Seen once after a monitor was SIGKILLed: the next monitor got no
            # /joint_states at all (arm refused "no joint state" for 60 s; Fast DDS shared
            # memory after a killed peer). Counted as void, with the monitor's log kept.
            raise Void(f"the kick did not start within {timeout:g} s")
        first = next((r for r in h.since("commands", t0) if not r.is_zero
                      and any(v != 0.0 for v in r.data)), None)
        if first is not None:
            return first
        with h.lock:
            states = [d[3].get("state") for d in h.diags
                      if d[0] >= t0 and d[1] == "kick_ros/monitor"]
        if "ARMED" in states and "FAULT" in states[states.index("ARMED"):]:
            raise Void("the monitor faulted after arming, before the first command")
        return None
    return wait_for(started, "the first non-zero command (the kick starting)", timeout + 5.0)


def first_zero_after(h: Harness, t: float) -> Received | None:
    return next((r for r in h.since("commands", t) if r.is_zero), None)


class Void(Exception):
    """The monitor had already cut (its watchdog saw a stall of the live stream) before
    the kill: the trial measures nothing about the kill and is repeated."""


def kill_at_random(h: Harness, rng: random.Random, t_f: float, start: Received,
                   victim: NodeProcess) -> tuple[float, float]:
    """Sleep a random time within the plan's torque and SIGKILL ``victim``; Void if the
    monitor sent zeros first. Returns the kill's (steady, wall) times."""
    time.sleep(rng.uniform(0.0, t_f))
    if first_zero_after(h, start.t_rx) is not None:
        raise Void("the monitor cut before the kill")
    t_kill, t_kill_wall = time.monotonic(), time.time()
    victim.kill()
    return t_kill, t_kill_wall


def zero_after_kill(h: Harness, start: Received, t_kill_wall: float) -> Received:
    zero = wait_for(lambda: first_zero_after(h, start.t_rx), "zeros after the kill", 5.0)
    if zero.t_src < t_kill_wall:                      # published before the kill, seen after
        raise Void("the monitor cut before the kill (zeros in flight)")
    return zero
