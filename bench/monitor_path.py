"""The monitor's per-request work, old way against new, side by side in one process.

``python bench/monitor_path.py [--requests N] [--rounds R] [--rate-hz F]``

Per torque request the monitor reads the request, checks it (``MonitorLogic``), publishes
the command on ``/effort_controller/commands`` and the budget on ``/monitor/budget``.
Two ways of doing the reading and the publishing, the logic the same:

* **messages** (the baseline): the request as a generated ``Float64MultiArray`` (what a
  non-raw take builds, here ``deserialize_message`` of the same bytes), a new message per
  command, and a ``/monitor/budget`` message with every command;
* **bytes** (the monitor now): the request decoded from its CDR bytes
  (:mod:`kick_ros.nodes.f64_cdr`), the command published as CDR bytes, the budget at most
  every 10 ms (:class:`kick_ros.nodes.budget_topic.BudgetPublisher`).

Both publish to one subscriber in another process (UDP, as the executables), paced at
``--rate-hz`` on absolute deadlines (the DDS write costs more at 1 kHz than back to back);
rounds alternate. Printed: CPU time of this whole process (every thread: Fast DDS's too)
per request for each, and the ratio baseline / new per round and over all rounds.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from live_harness import isolate, wait_for  # noqa: E402

_SUBSCRIBER = """import os, sys, time, rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray
from kick_ros.nodes.common import COMMAND_QOS
from kick_ros.nodes.process import start_ros
ctx = Context()
ros = start_ros(["monitor_path_sub"], context=ctx)
n = Node("monitor_path_sub", context=ctx)
for topic in ("/effort_controller/commands", "/monitor/budget"):
    n.create_subscription(Float64MultiArray, topic, lambda m: None, COMMAND_QOS)
ex = SingleThreadedExecutor(context=ctx)
ex.add_node(n)
try:
    while ctx.ok() and not ros.interrupted:
        ex.spin_once(timeout_sec=0.1)
except KeyboardInterrupt:
    pass
"""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--requests", type=int, default=3000, help="requests per round")
    ap.add_argument("--rounds", type=int, default=6, help="rounds (alternating ways)")
    ap.add_argument("--rate-hz", type=float, default=1000.0, help="pacing of the requests")
    ap.add_argument("--domain", type=int, default=13, help="ROS_DOMAIN_ID")
    args = ap.parse_args(argv)
    if args.requests < 1 or args.rounds < 1 or args.rate_hz <= 0:
        ap.exit(2, "monitor_path: error: --requests, --rounds and --rate-hz must be > 0\n")
    isolate(args.domain)

    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node
    from rclpy.serialization import deserialize_message, serialize_message
    from std_msgs.msg import Float64MultiArray

    from kick_ros.nodes import f64_cdr
    from kick_ros.nodes.budget_topic import BudgetPublisher, budget_msg
    from kick_ros.nodes.common import COMMAND_QOS
    from kick_ros.nodes.process import start_ros
    from kick_ros.safety import MonitorLimits, MonitorLogic

    sub = subprocess.Popen([sys.executable, "-c", _SUBSCRIBER], env=dict(os.environ))
    ctx = Context()
    start_ros(["monitor_path"], context=ctx)
    node = Node("monitor_path", context=ctx)
    try:
        cmd_pub = node.create_publisher(Float64MultiArray, "/effort_controller/commands",
                                        COMMAND_QOS)
        budget = BudgetPublisher(node)
        wait_for(lambda: cmd_pub.get_subscription_count() >= 1
                 and budget.pub.get_subscription_count() >= 1, "the subscriber", 60.0)
        limits = MonitorLimits(watchdog_timeout_s=10.0, arm_timeout_s=3600.0)
        requests = [serialize_message(Float64MultiArray(data=[0.0, 0.0, 1e-7 * k]))
                    for k in range(args.requests)]

        def messages(logic: MonitorLogic, raw: bytes) -> None:
            msg = deserialize_message(raw, Float64MultiArray)
            dims = [(d.label, d.size, d.stride) for d in msg.layout.dim]
            action = logic.on_command(msg.data, dims, msg.layout.data_offset)
            if action.publish is not None:
                cmd_pub.publish(Float64MultiArray(data=[float(v) for v in action.publish]))
                budget.pub.publish(budget_msg(logic))

        def as_bytes(logic: MonitorLogic, raw: bytes) -> None:
            dims, offset, values = f64_cdr.decode(raw)
            action = logic.on_command(values, dims, offset)
            if action.publish is not None:
                cmd_pub.publish(f64_cdr.encode([float(v) for v in action.publish]))
                budget.publish(logic)

        def round_cpu(way) -> float:
            logic = MonitorLogic(limits, steady_clock=time.monotonic,
                                 budget_clock=time.monotonic)
            _arm(logic)
            period = 1.0 / args.rate_hz
            cpu0, t0 = time.process_time(), time.perf_counter()
            for k, raw in enumerate(requests):
                delay = t0 + k * period - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
                way(logic, raw)
            time.sleep(0.05)                      # the acknowledgements of the last ones
            cpu = time.process_time() - cpu0
            if logic.commands_forwarded < len(requests):
                raise RuntimeError(f"only {logic.commands_forwarded} of {len(requests)} "
                                   "forwarded: the comparison would be unfair")
            return cpu / len(requests)

        print(f"load before: {os.getloadavg()[0]:.2f}; {args.requests} requests a round at "
              f"{args.rate_hz:g} Hz, one subscriber in another process (UDP)")
        old, new = [], []
        for r in range(args.rounds):
            a = round_cpu(messages)
            b = round_cpu(as_bytes)
            old.append(a)
            new.append(b)
            print(f"round {r + 1}: messages {a * 1e6:7.1f} us CPU/request, bytes "
                  f"{b * 1e6:7.1f} us, ratio {a / b:.2f}", flush=True)
        print(f"all rounds: messages {sum(old) / len(old) * 1e6:.1f} us, bytes "
              f"{sum(new) / len(new) * 1e6:.1f} us per request: ratio "
              f"{sum(old) / sum(new):.2f} (median of rounds "
              f"{sorted(a / b for a, b in zip(old, new))[len(old) // 2]:.2f}); load after: "
              f"{os.getloadavg()[0]:.2f}")
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        sub.terminate()
        sub.wait(timeout=10)
    return 0


def _arm(logic) -> None:
    """Arm ``logic`` with a tiny one-joint plan at the leg's posture (as the client of
    bench/monitor_keepup.py does over DDS)."""
    posture, n = (0.6, -1.2, 0.6), 11
    t = [0.01 * k for k in range(n)]
    efforts = [[0.01, 0.0, 0.0]] * n
    plan = logic.on_plan(joint_names=["ankle", "knee", "hip"], times_s=t,
                         positions=[list(posture)] * n, velocities=[[0.0] * 3] * n,
                         efforts=efforts)
    state = logic.on_joint_state(["ankle", "knee", "hip", "rail"], [*posture, 0.55])
    armed = logic.arm()
    if not (plan.ok and state.ok and armed.ok):
        raise RuntimeError(f"arming the logic failed: {armed.describe()}")


if __name__ == "__main__":
    raise SystemExit(main())
