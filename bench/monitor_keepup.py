"""Does the monitor keep up with a steady 1 kHz request stream from another process?

``python bench/monitor_keepup.py [--requests N] [--busy] [--awake] [--gc automatic] [--out FILE.json]``

The real ``monitor`` executable runs in its own process (ROS_DOMAIN_ID 5 by default,
localhost discovery, ``budget_clock:=steady``: no simulator here), armed with a small plan.
This process plays the controller: a dedicated thread publishes ``/kick/torque_request``
at ``--rate-hz`` on absolute steady-clock deadlines, ``[0, 0, k * 1e-7]`` N m for request k
(tiny torques: 100 s of them spend 3e-3 N^2 m^2 s of the 0.132 budget, and the last value
names the request). Two take threads (:class:`kick_ros.nodes.request_intake.Intake`, no
executor callbacks) read the requests and the forwarded commands back with their DDS
message info. With ``--busy`` a CPU-bound busy-loop process runs beside it all along.
With ``--awake`` one SCHED_IDLE busy loop per core keeps the cores from halting while they
have nothing else to do (SCHED_IDLE: any other thread takes the core from it at once): what
a real-time PC gets from disabling deep idle states (``/dev/cpu_dma_latency`` = 0, or
``idle=poll``), which this virtual machine, with no cpuidle driver, cannot be told; an
idle vCPU here halts, and the host takes milliseconds to run it again (cyclictest: README).

Printed (and written to ``--out``):

* requests sent; received by the monitor's logic (``commands_received`` on its
  /diagnostics, counted from the arm); dropped before the logic (sent - received); counted
  lost by the monitor's gap counter (``requests_lost``); forwarded;
* forward delay: the request's DDS source timestamp to the forwarded command's source
  timestamp (both stamped by Fast DDS on the sending side, same host clock), p50/p99/max;
* where the monitor's time goes (its own ``request_*_p99_ms``: transport to its RMW, wake-up
  and take by its intake thread, handling + publishing), its largest gap between valid
  requests, and its garbage-collector pauses (``gc_*``); faults, if any;
* the machine's load (``uptime``) before and after.

``--watchdog-s`` (default 1 s) is the monitor's ``watchdog_timeout_s`` here, so that one
scheduler hiccup of this client does not end the measurement: the monitor's largest gap
(``watchdog_max_gap_ms``) says whether the 10 ms of config/monitor.yaml would have held.
``--gc automatic`` starts the monitor without its garbage-collection policy (the
comparison baseline). ``--thread-priority P`` is the monitor's ``thread_priority`` (its
request intake thread under SCHED_FIFO P, default 50 as the node's; 0: normal scheduling,
the baseline); ``--sender-priority P`` gives this client's sender thread SCHED_FIFO P so
that the stream stays a steady 1 kHz on a loaded machine (0: normal).
``--rt-priority P`` runs the whole monitor under ``chrt -f P`` (a core of
its own, as on the leg); run the bench itself under ``chrt -f`` too to keep the client's
sender punctual on a loaded machine (the busy loop stays at normal priority).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from live_harness import NodeProcess, Spinner, isolate, plan_message, wait_for  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
POSTURE = (0.6, -1.2, 0.6)
SCALE = 1e-7            # request k carries k * SCALE N m on the hip
#: Starts the monitor with Python's automatic collection (``--gc automatic``).
_AUTOMATIC_GC_MAIN = """import sys
from kick_ros.nodes.common import run_node
from kick_ros.nodes.monitor_node import MonitorNode
sys.exit(run_node(MonitorNode, sys.argv[1:], warn_shared_memory=True))
"""


def uptime() -> str:
    return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()


def cpu_ticks() -> tuple[int, int]:
    """(all, steal) clock ticks of every CPU so far (/proc/stat): steal is the time the
    hypervisor ran something else while this virtual machine's vCPUs wanted to run."""
    with open("/proc/stat") as f:
        v = [int(x) for x in f.readline().split()[1:]]
    return sum(v[:8]), v[7]


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of process ``pid`` and its threads so far, s."""
    with open(f"/proc/{pid}/stat") as fh:
        fields = fh.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def percentiles(values: list[float]) -> dict[str, float | None]:
    if not values:
        return {"p50": None, "p99": None, "max": None}
    v = sorted(values)
    pick = lambda q: v[min(len(v) - 1, int(q * len(v)))]  # noqa: E731
    return {"p50": pick(0.5), "p99": pick(0.99), "max": v[-1]}


class Client:
    """The controller side: publishers, arm/disarm clients, diagnostics, take threads."""

    def __init__(self) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.context import Context
        from rclpy.node import Node
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray
        from std_srvs.srv import Trigger
        from trajectory_msgs.msg import JointTrajectory

        from kick_ros.nodes.common import (COMMAND_QOS, DIAGNOSTICS_QOS, LATCHED_QOS,
                                           STATE_QOS, status_values)
        from kick_ros.nodes.request_intake import Intake, with_depth

        self._status_values = status_values
        self._Float64MultiArray = Float64MultiArray
        self._JointState = JointState
        self._Trigger = Trigger
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=int(os.environ["ROS_DOMAIN_ID"]))
        self.node = Node("keepup_client", context=self.ctx)
        n = self.node
        self.req_pub = n.create_publisher(Float64MultiArray, "/kick/torque_request", COMMAND_QOS)
        self.plan_pub = n.create_publisher(JointTrajectory, "/kick/plan", LATCHED_QOS)
        self.js_pub = n.create_publisher(JointState, "/joint_states", STATE_QOS)
        self.lock = threading.Lock()
        self.diag: dict[str, str] | None = None
        n.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, DIAGNOSTICS_QOS)
        self.clients = {c: n.create_client(Trigger, f"/monitor/{c}") for c in ("arm", "disarm")}
        self.request_src: dict[int, int] = {}     # k -> source timestamp, ns
        self.command_src: dict[int, int] = {}
        self.commands_seen = 0
        take_lock = threading.Lock()
        self.requests_in = Intake(n, Float64MultiArray, "/kick/torque_request",
                                  with_depth(COMMAND_QOS, 10_000), self._on_request,
                                  lock=take_lock)
        self.commands_in = Intake(n, Float64MultiArray, "/effort_controller/commands",
                                  with_depth(COMMAND_QOS, 10_000), self._on_command,
                                  lock=take_lock)
        self.spinner = Spinner(self.ctx, n)

    def _on_diag(self, msg: Any) -> None:
        for status in msg.status:
            if status.name == "kick_ros/monitor":
                values = self._status_values(status)
                values["_message"] = status.message
                with self.lock:
                    self.diag = values

    def _on_request(self, msg: Any, info: dict) -> None:
        k = round(msg.data[2] / SCALE) if len(msg.data) == 3 else 0
        if k > 0:
            self.request_src[k] = int(info["source_timestamp"])

    def _on_command(self, msg: Any, info: dict) -> None:
        self.commands_seen += 1
        k = round(msg.data[2] / SCALE) if len(msg.data) == 3 else 0
        if k > 0:
            self.command_src[k] = int(info["source_timestamp"])

    def last_diag(self) -> dict[str, str] | None:
        with self.lock:
            return self.diag

    def fresh_diag(self, after: float) -> dict[str, str]:
        """The first monitor diagnostics that arrive after now + ``after`` s."""
        time.sleep(after)
        with self.lock:
            self.diag = None
        return wait_for(self.last_diag, "fresh /diagnostics of the monitor")

    def call(self, name: str) -> Any:
        future = self.clients[name].call_async(self._Trigger.Request())
        wait_for(future.done, f"/monitor/{name} response")
        return future.result()

    def arm(self) -> None:
        self.plan_pub.publish(plan_message(posture=POSTURE))
        for _ in range(500):
            msg = self._JointState(name=["ankle", "knee", "hip", "rail"],
                                   position=[*POSTURE, 0.55], velocity=[0.0] * 4,
                                   effort=[0.0] * 4)
            msg.header.stamp = self.node.get_clock().now().to_msg()
            self.js_pub.publish(msg)
            time.sleep(0.005)
            response = self.call("arm")
            if response.success:
                return
            if not response.message.startswith(("no joint state", "no plan")):
                raise RuntimeError(f"arm refused: {response.message}")
        raise RuntimeError("arm refused: no plan or joint state reached the monitor")

    def stream(self, n: int, rate_hz: float, progress: bool,
               priority: int = 0) -> dict[str, float]:
        """Publish requests 1..n at ``rate_hz`` on absolute deadlines (this thread, under
        SCHED_FIFO ``priority`` if > 0); the sender's own lateness, s."""
        if priority > 0:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        period = 1.0 / rate_hz
        late_max = 0.0
        t0 = time.monotonic() + 0.01
        msg = self._Float64MultiArray(data=[0.0, 0.0, 0.0])
        report = max(1, n // 10)
        for k in range(1, n + 1):
            deadline = t0 + (k - 1) * period
            delay = deadline - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            late_max = max(late_max, time.monotonic() - deadline)
            msg.data[2] = k * SCALE
            self.req_pub.publish(msg)
            if progress and k % report == 0:
                print(f"  {k} / {n} requests sent", flush=True)
        return {"sender_late_max_ms": late_max * 1e3,
                "stream_duration_s": time.monotonic() - t0}

    def close(self) -> None:
        import rclpy

        self.requests_in.close()
        self.commands_in.close()
        self.spinner.stop()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


def _steal_share(t0: tuple[int, int], t1: tuple[int, int]) -> float:
    return (t1[1] - t0[1]) / max(t1[0] - t0[0], 1)


def run(args: argparse.Namespace) -> dict[str, Any]:
    isolate(args.domain)
    load_before = uptime()
    ticks0 = cpu_ticks()
    params = {"budget_clock": "steady", "watchdog_timeout_s": args.watchdog_s,
              "arm_timeout_s": 10.0, "thread_priority": args.thread_priority}
    if args.check_period_s is not None:
        params["check_period_s"] = args.check_period_s
    log = Path(tempfile.gettempdir()) / f"monitor_keepup_{os.getpid()}.log"
    busy = None
    if args.busy:
        # at normal priority even when this bench runs under chrt (a real-time busy loop
        # would take a whole core)
        busy = subprocess.Popen([sys.executable, "-c", "while True: pass"],
                                preexec_fn=lambda: os.sched_setscheduler(
                                    0, os.SCHED_OTHER, os.sched_param(0)))
    awake = [subprocess.Popen([sys.executable, "-c", "while True: pass"],
                              preexec_fn=lambda: os.sched_setscheduler(
                                  0, os.SCHED_IDLE, os.sched_param(0)))
             for _ in range(os.cpu_count() or 1)] if args.awake else []
    script = None
    if args.gc == "automatic":
        script = Path(tempfile.gettempdir()) / f"monitor_autogc_{os.getpid()}.py"
        script.write_text(_AUTOMATIC_GC_MAIN)
        monitor = NodeProcess(str(script), params, log=log, python=True,
                              rt_priority=args.rt_priority)
    else:
        monitor = NodeProcess("monitor", params, log=log, rt_priority=args.rt_priority)
    client = Client()
    try:
        wait_for(lambda: client.req_pub.get_subscription_count() >= 2
                 and client.plan_pub.get_subscription_count() >= 1
                 and client.js_pub.get_subscription_count() >= 1
                 and all(c.service_is_ready() for c in client.clients.values())
                 and client.commands_in.publisher_count() >= 1
                 and client.last_diag() is not None, "discovery of the monitor", 60.0)
        client.arm()
        before = client.fresh_diag(0.0)
        received0 = int(before["commands_received"])
        lost0 = int(before.get("requests_lost", "0") or 0)
        gc0 = int(before.get("gc_collections", "0") or 0)
        print(f"monitor armed; sending {args.requests} requests at {args.rate_hz:g} Hz"
              f"{' beside a busy loop' if busy else ''}", flush=True)
        cpu0 = cpu_seconds(monitor.pid)
        result: dict[str, Any] = {}
        # a thread of its own: a SCHED_FIFO sender must not leave this main thread RT
        t = threading.Thread(target=lambda: result.update(client.stream(
            args.requests, args.rate_hz, progress=not args.quiet,
            priority=args.sender_priority)), name="sender")
        t.start()
        t.join()
        if not result:
            raise RuntimeError("the sender thread failed")
        sender = result
        monitor_cpu = cpu_seconds(monitor.pid) - cpu0
        after = client.fresh_diag(0.5)
        client.call("disarm")
        if not monitor.alive():
            raise RuntimeError(f"the monitor exited: see {log}")
    finally:
        client.close()
        monitor.stop()
        for p in ([busy] if busy is not None else []) + awake:
            p.kill()
            p.wait()
        if script is not None:
            script.unlink(missing_ok=True)
    received = int(after["commands_received"]) - received0
    delays = [(client.command_src[k] - t) * 1e-6 for k, t in client.request_src.items()
              if k in client.command_src]
    num = lambda key: None if after.get(key, "") == "" else float(after[key])  # noqa: E731
    return {
        "requests_sent": args.requests,
        "received_by_logic": received,
        "dropped_before_logic": args.requests - received,
        "counted_lost_by_gap_counter": int(after.get("requests_lost", "0") or 0) - lost0,
        "forwarded_seen_here": len(delays),
        "requests_seen_here": len(client.request_src),
        "forward_delay_ms": percentiles(delays),
        # per second of requests (1,000 at 1 kHz): where a backlog forms and whether it drains
        "forward_delay_ms_per_window": _per_window(client, int(args.rate_hz)),
        "monitor_stages_p99_ms": {s: num(f"request_{s}_p99_ms")
                                  for s in ("transport", "wake", "handle")},
        "monitor_stages_max_ms": {s: num(f"request_{s}_max_ms")
                                  for s in ("transport", "wake", "handle")},
        "monitor_max_gap_ms": num("watchdog_max_gap_ms"),
        "monitor_cpu_share": monitor_cpu / sender["stream_duration_s"],
        "gc": {"policy": args.gc, "collections": int(after.get("gc_collections", "0") or 0) - gc0,
               "pause_max_ms": num("gc_pause_max_ms"), "pause_total_ms": num("gc_pause_total_ms")},
        "monitor_state": after.get("state"), "fault": after.get("fault_reason", ""),
        "busy_loop": bool(args.busy), "cores_kept_awake": bool(args.awake),
        "rate_hz": args.rate_hz, "rt_priority": args.rt_priority,
        "thread_priority": args.thread_priority, "sender_priority": args.sender_priority,
        "watchdog_timeout_s": args.watchdog_s, "check_period_s": args.check_period_s,
        **sender,
        "load_before": load_before, "load_after": uptime(),
        # the share of the vCPUs' time the host took (steal) over the whole measurement
        "steal_share": _steal_share(ticks0, cpu_ticks()),
    }


def _per_window(client: Client, size: int) -> list[dict[str, Any]]:
    """Forward delay p50 / max (ms) and requests not forwarded, per ``size`` requests."""
    out = []
    n = max(client.request_src, default=0)
    for start in range(1, n + 1, max(1, size)):
        ks = range(start, min(n + 1, start + size))
        d = sorted((client.command_src[k] - client.request_src[k]) * 1e-6 for k in ks
                   if k in client.request_src and k in client.command_src)
        out.append({"first": start, "p50": d[len(d) // 2] if d else None,
                    "max": d[-1] if d else None, "missing": len(ks) - len(d)})
    return out


def print_summary(r: dict[str, Any]) -> None:
    d = r["forward_delay_ms"]
    f = lambda x: "n/a" if x is None else f"{x:.3f}"  # noqa: E731
    print(f"load before: {r['load_before']}")
    print(f"requests sent {r['requests_sent']}, received by the logic {r['received_by_logic']}, "
          f"dropped before the logic {r['dropped_before_logic']}, counted lost by the gap "
          f"counter {r['counted_lost_by_gap_counter']}, forwarded (seen here) "
          f"{r['forwarded_seen_here']}")
    print(f"forward delay p50 {f(d['p50'])} ms, p99 {f(d['p99'])} ms, max {f(d['max'])} ms"
          f"{' (busy loop beside it)' if r['busy_loop'] else ''}"
          f"{' (cores kept awake)' if r.get('cores_kept_awake') else ''}")
    w = r["forward_delay_ms_per_window"]
    print("forward delay per second of requests, p50/max ms (missing): " + " ".join(
        f"{f(x['p50'])}/{f(x['max'])}" + (f"({x['missing']})" if x["missing"] else "")
        for x in w[:40]) + (" ..." if len(w) > 40 else ""))
    st, mx = r["monitor_stages_p99_ms"], r["monitor_stages_max_ms"]
    print("monitor stages p99 / max (ms): " + ", ".join(
        f"{s} {f(st[s])} / {f(mx[s])}" for s in st))
    g = r["gc"]
    print(f"monitor CPU: {100 * r['monitor_cpu_share']:.0f} % of one core while streaming; intake "
          f"thread SCHED_FIFO {r['thread_priority']}, sender {r['sender_priority'] or 'normal'}")
    print(f"monitor largest gap between valid requests {f(r['monitor_max_gap_ms'])} ms; "
          f"sender late by up to {r['sender_late_max_ms']:.3f} ms")
    print(f"gc ({g['policy']}): {g['collections']} collections during the run, longest "
          f"pause {f(g['pause_max_ms'])} ms, total {f(g['pause_total_ms'])} ms")
    print(f"monitor state at the end {r['monitor_state']}"
          + (f", fault: {r['fault']}" if r["fault"] else ""))
    print(f"load after: {r['load_after']}; the host took {100 * r['steal_share']:.1f} % "
          f"of the vCPUs' time (steal)")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--requests", type=int, default=100_000, help="requests to send")
    ap.add_argument("--rate-hz", type=float, default=1000.0, help="request rate (Hz)")
    ap.add_argument("--busy", action="store_true", help="run a CPU-bound busy loop beside it")
    ap.add_argument("--awake", action="store_true",
                    help="keep the cores from halting: a SCHED_IDLE busy loop per core")
    ap.add_argument("--gc", choices=("policy", "automatic"), default="policy",
                    help="the monitor's garbage collection: its policy, or Python's default")
    ap.add_argument("--watchdog-s", type=float, default=1.0,
                    help="the monitor's watchdog_timeout_s for the run (s)")
    ap.add_argument("--check-period-s", type=float, default=None,
                    help="the monitor's check_period_s (default: its own, 1 ms): how much of "
                         "the delay is its 1 kHz check timer's")
    ap.add_argument("--thread-priority", type=int, default=50,
                    help="the monitor's thread_priority (SCHED_FIFO of its intake; 0: normal)")
    ap.add_argument("--sender-priority", type=int, default=0,
                    help="SCHED_FIFO priority of this client's sender thread (0: normal)")
    ap.add_argument("--rt-priority", type=int, default=0,
                    help="run the monitor under chrt -f at this priority (0: normal)")
    ap.add_argument("--domain", type=int, default=5, help="ROS_DOMAIN_ID")
    ap.add_argument("--out", type=Path, help="also write the figures here (JSON)")
    ap.add_argument("--quiet", action="store_true", help="no progress lines")
    args = ap.parse_args(argv)
    if args.requests < 1 or args.rate_hz <= 0 or args.watchdog_s <= 0:
        print("error: --requests, --rate-hz and --watchdog-s must be positive", file=sys.stderr)
        return 2
    result = run(args)
    print_summary(result)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=2) + "\n")
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
