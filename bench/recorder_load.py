"""Load: the monitor's recorder at 1 kHz on every contract topic over minutes of sim time.

``python bench/recorder_load.py [--sim-seconds 600] [--rtf 2] [--separate-recorder]
[--out FILE] [--png FILE]``

Separate processes on an isolated ``ROS_DOMAIN_ID`` (localhost discovery):

* ``sim_node`` at ``publish_rate_hz`` 1000, ``real_time_factor`` ``--rtf``, held at t = 0
  until the first forwarded command (so the recorder is up before period 1),
  ``stop_time_s`` = ``--sim-seconds``: one
  ``/joint_states``, ``/toe_force/wrench`` and ``/clock`` per millisecond of sim time,
  ``/sim_node/markers`` at 50 Hz of sim time, ``/diagnostics``;
* the monitor (the real :class:`~kick_ros.nodes.monitor_node.MonitorNode` under
  ``run_node``, through ``bench/crash_trials.py _monitor``) recording the contract's topics
  with the package's recorder, on sim time, ``watchdog_timeout_s`` 1 s (this is not the
  watchdog's test: a stall of this loaded machine must not end the stream);
* this process: a plan on ``/kick/plan`` at the simulator's posture, ``/monitor/arm``, then
  one ``/kick/torque_request`` per ``/clock`` tick, ``[seq * 1e-9, 0, 0]`` N m (unique,
  budget-free: 0.6 mN m at most), which the monitor forwards to
  ``/effort_controller/commands`` at the same rate.

With ``--separate-recorder`` the same recorder (:class:`~kick_ros.nodes.bag_recorder.BagRecorder`)
runs on a plain node in a process of its own (``python bench/recorder_load.py _recorder``,
as ``ros2 bag record`` would) and the monitor is the plain ``monitor`` executable.

At the end (the simulator stopped at ``--sim-seconds``) the monitor is stopped with SIGINT
(the bag is closed) and the bag is read back: every period ``k = 1..N`` of sim time must be
there on ``/joint_states``, ``/toe_force/wrench`` and ``/clock`` (by stamp), every marker
array, every request this process published (by its sequence number) and every command the
monitor reports forwarded (its diagnostics' counters), against what was published. The
monitor's resident memory is sampled every second (``/proc``). Writes the figures (and the
load average, since the machine is shared) to ``results/reliability/recorder_load.json``
and the RSS plot to ``--png``.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any, Sequence

sys.path.insert(0, str(Path(__file__).resolve().parent))
from live_harness import ROOT, NodeProcess, Spinner, isolate, plan_message, wait_for  # noqa: E402

JOINTS = ("ankle", "knee", "hip")
MARKER_RATE_HZ = 50.0


class Driver:
    """Plan, arm, one request per /clock tick; counts what it published."""

    def __init__(self) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.context import Context
        from rclpy.node import Node
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray
        from std_srvs.srv import Trigger
        from trajectory_msgs.msg import JointTrajectory

        from kick_ros.nodes.common import COMMAND_QOS, LATCHED_QOS, status_values

        self._status_values = status_values
        self._Float64MultiArray = Float64MultiArray
        self._Trigger = Trigger
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=int(os.environ["ROS_DOMAIN_ID"]))
        n = self.node = Node("load_driver", context=self.ctx)
        self.lock = threading.Lock()
        self.streaming = False
        self.requests_sent = 0
        self.clock_ticks = 0
        self.posture: list[float] | None = None
        self.monitor_status: dict = {}
        self.sim_status: dict = {}
        self.plan_pub = n.create_publisher(JointTrajectory, "/kick/plan", LATCHED_QOS)
        self.req_pub = n.create_publisher(Float64MultiArray, "/kick/torque_request", COMMAND_QOS)
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
        n.create_subscription(Clock, "/clock", self._on_clock, qos)
        n.create_subscription(JointState, "/joint_states", self._on_js, qos)
        n.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, 100)
        self.arm_client = n.create_client(Trigger, "/monitor/arm")
        self.spinner = Spinner(self.ctx, n)

    def _on_clock(self, msg: Any) -> None:
        self.clock_ticks += 1
        if self.streaming:
            self.requests_sent += 1
            self.req_pub.publish(self._Float64MultiArray(
                data=[self.requests_sent * 1e-9, 0.0, 0.0]))

    def _on_js(self, msg: Any) -> None:
        if self.posture is None:
            names = list(msg.name)
            self.posture = [msg.position[names.index(j)] for j in JOINTS]

    def _on_diag(self, msg: Any) -> None:
        for s in msg.status:
            if s.name == "kick_ros/monitor":
                self.monitor_status = self._status_values(s)
            elif s.name == "kick_ros/sim_node":
                self.sim_status = self._status_values(s)

    def arm(self, timeout: float = 60.0) -> str:
        """Plan at the measured posture, then arm until accepted; streaming from then."""
        wait_for(lambda: self.posture is not None, "a joint state", timeout)
        self.plan_pub.publish(plan_message(posture=self.posture))
        deadline = time.monotonic() + timeout
        message = "?"
        while time.monotonic() < deadline:
            if not self.arm_client.wait_for_service(timeout_sec=1.0):
                continue
            future = self.arm_client.call_async(self._Trigger.Request())
            wait_for(future.done, "/monitor/arm response", 10.0)
            res = future.result()
            message = res.message
            if res.success:
                self.streaming = True
                return message
            time.sleep(0.2)
        raise RuntimeError(f"arm refused: {message}")

    def close(self) -> None:
        import rclpy

        self.streaming = False
        self.spinner.stop()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


def read_bag(bag: Path) -> dict[str, Any]:
    """What the bag holds: stamps per state topic, request sequence numbers, counts."""
    from mcap.reader import make_reader
    from rclpy.serialization import deserialize_message

    from kick_ros.nodes.bag_recorder import CONTRACT_TOPICS

    classes = {t.name: t.msg_class for t in CONTRACT_TOPICS}
    counts: dict[str, int] = {t.name: 0 for t in CONTRACT_TOPICS}
    stamps: dict[str, set[int]] = {"/joint_states": set(), "/toe_force/wrench": set(),
                                   "/clock": set(), "/sim_node/markers": set()}
    requests: set[int] = set()
    commands: set[int] = set()
    zero_commands = 0
    with open(next(bag.glob("*.mcap")), "rb") as fh:
        for _, channel, message in make_reader(fh).iter_messages(log_time_order=False):
            topic = channel.topic
            counts[topic] += 1
            if topic in ("/joint_states", "/toe_force/wrench"):
                m = deserialize_message(message.data, classes[topic])
                stamps[topic].add(m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec)
            elif topic == "/clock":
                m = deserialize_message(message.data, classes[topic])
                stamps[topic].add(m.clock.sec * 1_000_000_000 + m.clock.nanosec)
            elif topic == "/sim_node/markers":
                m = deserialize_message(message.data, classes[topic])
                if m.markers:
                    s = m.markers[0].header.stamp
                    stamps[topic].add(s.sec * 1_000_000_000 + s.nanosec)
            elif topic in ("/kick/torque_request", "/effort_controller/commands"):
                m = deserialize_message(message.data, classes[topic])
                seq = round(m.data[0] * 1e9) if len(m.data) else 0
                if seq == 0:
                    zero_commands += topic == "/effort_controller/commands"
                else:
                    (requests if topic == "/kick/torque_request" else commands).add(seq)
    return {"counts": counts, "stamps": stamps, "requests": requests, "commands": commands,
            "zero_commands": zero_commands}


def _recorder_child(bag: Path, args: Sequence[str]) -> int:
    """The package's recorder alone on a plain node (its own process, like ``ros2 bag
    record``), closed when the process is stopped."""
    from rclpy.node import Node

    from kick_ros.nodes.bag_recorder import BagRecorder
    from kick_ros.nodes.common import run_node

    class RecorderNode(Node):
        def __init__(self) -> None:
            super().__init__("recorder")
            self.recorder = BagRecorder(self, bag)

        def destroy_node(self) -> None:
            self.recorder.close()
            super().destroy_node()

    return run_node(RecorderNode, ["recorder", *args])


def run(*, sim_seconds: float, rtf: float, domain_id: int, separate: bool = False,
        udp_only: bool = False, sample_s: float = 1.0, progress=print) -> dict[str, Any]:
    isolate(domain_id, udp_only=udp_only)
    work = Path(tempfile.mkdtemp(prefix="kick_recorder_load_"))
    bag = work / "bag"
    crash = str(Path(__file__).resolve().parent / "crash_trials.py")
    sim = NodeProcess("sim_node", {"publish_rate_hz": 1000.0, "real_time_factor": rtf,
                                   "hold_until_command": True, "stop_time_s": sim_seconds,
                                   "marker_rate_hz": MARKER_RATE_HZ},
                      log=work / "sim.log")
    mon_params = {"use_sim_time": True, "watchdog_timeout_s": 1.0, "arm_timeout_s": 10.0}
    rec = None
    if separate:
        mon = NodeProcess("monitor", mon_params, log=work / "monitor.log")
        rec = NodeProcess(str(Path(__file__).resolve()), {"use_sim_time": True},
                          log=work / "recorder.log", extra_args=["_recorder", "--bag", str(bag)],
                          python=True)
    else:
        mon = NodeProcess(crash, mon_params, log=work / "monitor.log",
                          extra_args=["_monitor", "--bag", str(bag)], python=True)
    rec_rss: list[tuple[float, int]] = []
    drv = Driver()
    rss: list[tuple[float, int]] = []
    loads: list[tuple[float, float]] = []
    t0 = time.monotonic()
    try:
        message = drv.arm()
        t_arm = time.monotonic()
        progress(f"armed ({message}); streaming at rtf {rtf} until sim time {sim_seconds:g} s")
        last_print = 0.0
        while True:
            now = time.monotonic() - t0
            kb = mon.rss_kb()
            if kb is not None:
                rss.append((now, kb))
            if rec is not None and rec.rss_kb() is not None:
                rec_rss.append((now, rec.rss_kb()))
            loads.append((now, os.getloadavg()[0]))
            sim_t = float(drv.sim_status.get("sim_time_s", 0.0) or 0.0)
            if now - last_print >= 30.0:
                last_print = now
                progress(f"{now:6.0f} s wall: sim {sim_t:8.2f} s, requests {drv.requests_sent}, "
                         f"monitor RSS {kb} kB, load {os.getloadavg()[0]:.2f}, "
                         f"monitor {drv.monitor_status.get('state')}")
            if drv.sim_status.get("mode") == "stopped" or sim_t >= sim_seconds:
                break
            if not mon.alive() or not sim.alive():
                raise RuntimeError("a node died (see the logs in " + str(work) + ")")
            time.sleep(sample_s)
        t_end = time.monotonic()
        drv.streaming = False
        time.sleep(1.5)                       # the last messages reach the recorder
        monitor_status = dict(drv.monitor_status)
        sim_status = dict(drv.sim_status)
        requests_sent = drv.requests_sent
        # SIGINT: the recorder closes the bag
        rec_code = rec.stop(timeout=60.0) if rec is not None else None
        mon_code = mon.stop(timeout=60.0)
    finally:
        drv.close()
        sim.stop()
        for p in (mon, rec):
            if p is not None and p.alive():
                p.stop()
    progress("reading the bag back")
    got = read_bag(bag)
    n = round(sim_seconds * 1000.0)
    expected_ns = {k * 1_000_000 for k in range(1, n + 1)}
    markers_expected = {round(k * 1e9 / MARKER_RATE_HZ)
                        for k in range(1, int(sim_seconds * MARKER_RATE_HZ) + 1)}

    def lost(topic: str, expected: set[int]) -> int:
        return len(expected - got["stamps"][topic])

    forwarded = int(monitor_status.get("commands_forwarded", 0) or 0)
    out: dict[str, Any] = {
        "command": "python bench/recorder_load.py " + " ".join(sys.argv[1:]),
        "sim_seconds": sim_seconds, "real_time_factor_requested": rtf,
        "wall_seconds_streaming": t_end - t_arm,
        "real_time_factor_achieved": sim_seconds / (t_end - t_arm),
        "publish_rate_hz": 1000.0,
        "periods_expected": n,
        "published": {"per_state_topic": n, "markers": len(markers_expected),
                      "requests": requests_sent, "commands_forwarded_by_monitor": forwarded},
        "recorded_counts": got["counts"],
        "lost": {"/joint_states": lost("/joint_states", expected_ns),
                 "/toe_force/wrench": lost("/toe_force/wrench", expected_ns),
                 "/clock": lost("/clock", expected_ns),
                 "/sim_node/markers": lost("/sim_node/markers", markers_expected),
                 "/kick/torque_request": len(set(range(1, requests_sent + 1))
                                             - got["requests"]),
                 "/effort_controller/commands": max(0, forwarded - len(got["commands"]))},
        "monitor_request_counters": {k: v for k, v in monitor_status.items()
                                     if "command" in k or "request" in k or "reject" in k},
        "monitor_state_at_end": monitor_status.get("state"),
        "monitor_fault": monitor_status.get("fault_reason"),
        "sim_status_at_end": {k: sim_status.get(k) for k in
                              ("mode", "sim_time_s", "periods", "measured_rtf")},
        "recorder": "own process (plain node)" if separate else "in the monitor process "
                    "(its recorder hook)",
        "monitor_exit_code": mon_code, "recorder_exit_code": rec_code,
        "recorder_process_rss_kb": None if not rec_rss else {
            "start": rec_rss[0][1], "end": rec_rss[-1][1],
            "peak": max(v for _, v in rec_rss)},
        "monitor_rss_kb": {"start": rss[0][1] if rss else None,
                           "end": rss[-1][1] if rss else None,
                           "peak": max(v for _, v in rss) if rss else None,
                           "min": min(v for _, v in rss) if rss else None,
                           "first_minute_peak": max((v for t, v in rss if t - rss[0][0] < 60),
                                                    default=None),
                           "samples": len(rss)},
        "load_average_1_5_15_at_end": list(os.getloadavg()),
        "load_average_1min_during": {"min": min(v for _, v in loads),
                                     "max": max(v for _, v in loads),
                                     "mean": sum(v for _, v in loads) / len(loads)},
        "rss_series_s_kb": [(round(t, 1), v) for t, v in rss],
    }
    out["lost_total"] = sum(out["lost"].values())
    # Where the state losses fall: per 10 % of the run, in sim time.
    missing = sorted(expected_ns - got["stamps"]["/joint_states"])
    edges = [round(n * i / 10) * 1_000_000 for i in range(11)]
    out["joint_states_lost_per_tenth_of_the_run"] = [
        sum(1 for v in missing if edges[i] < v <= edges[i + 1]) for i in range(10)]
    shutil.rmtree(work, ignore_errors=True)
    return out


def plot_rss(out: dict[str, Any], png: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    series = out["rss_series_s_kb"]
    t = [s[0] - series[0][0] for s in series]
    mb = [s[1] / 1024.0 for s in series]
    fig, ax = plt.subplots(figsize=(7, 3.2), dpi=110)
    ax.plot(t, mb, lw=1.2)
    ax.set_xlabel("wall time since arming (s)")
    ax.set_ylabel("monitor RSS (MiB)")
    ax.set_title(f"monitor + recorder, 1 kHz, {out['sim_seconds']:g} s sim at RTF "
                 f"{out['real_time_factor_achieved']:.2f}; lost {out['lost_total']}", fontsize=9)
    ax.set_ylim(0, max(mb) * 1.15)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sim-seconds", type=float, default=600.0)
    parser.add_argument("--rtf", type=float, default=2.0)
    parser.add_argument("--domain-id", type=int, default=40 + (os.getpid() + 17) % 50)
    parser.add_argument("--out", type=Path,
                        default=ROOT / "results" / "reliability" / "recorder_load.json")
    parser.add_argument("--png", type=Path,
                        default=ROOT / "results" / "reliability" / "recorder_load_rss.png")
    parser.add_argument("--separate-recorder", action="store_true",
                        help="record in a process of its own instead of the monitor's hook")
    parser.add_argument("--transport", choices=("default", "udp"), default="default",
                        help="rmw_fastrtps's LOCALHOST transports (shared memory + UDP), or "
                        "UDP only (SUBNET range, FASTDDS_BUILTIN_TRANSPORTS=UDPv4)")
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["_recorder"]:
        split = argv.index("--ros-args") if "--ros-args" in argv else len(argv)
        own, rest = argv[1:split], argv[split:]
        return _recorder_child(Path(own[own.index("--bag") + 1]), rest)
    args = parser.parse_args(argv)
    out = run(sim_seconds=args.sim_seconds, rtf=args.rtf, domain_id=args.domain_id,
              separate=args.separate_recorder, udp_only=args.transport == "udp")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1) + "\n")
    if args.png:
        plot_rss(out, args.png)
    short = {k: v for k, v in out.items() if k != "rss_series_s_kb"}
    print(json.dumps(short, indent=1))
    print(f"wrote {args.out}")
    return 1 if out["lost_total"] else 0


if __name__ == "__main__":
    raise SystemExit(main())
