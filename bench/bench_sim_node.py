"""The largest real-time factor sim_node sustains at 1 kHz publishing.

For each requested real-time factor, runs a SimNode alone in this process
(``hold_until_command`` off, no controller: zero torque held on a leg at rest, so the
cost measured is the node's stepping and publishing, not a kick's contact events) for
``--duration`` seconds of sim time, with a listener on ``/joint_states`` in a separate
process (its own interpreter, as ``ros2 topic hz`` would be), and reports:

* ``sim RTF``: sim time integrated / wall time, measured by the node's schedule;
* ``listener RTF``: sim time covered / wall time between the first and last state the
  listener received;
* received / published states (loss at the listener would show here);
* sustained: both RTFs >= 98 % of the request and nothing lost.

``free`` (real_time_factor 0 without commands) runs as fast as the node can.

    .venv/bin/python bench/bench_sim_node.py [--duration 1.0] [--rtf 1 2 3 4 6 0]
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

LISTENER = r"""
import json, sys, time, rclpy
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState
from kick_ros.nodes.common import STATE_QOS
rclpy.init()
node = rclpy.create_node("bench_listener")
got = []
node.create_subscription(JointState, "/joint_states", lambda m: got.append(
    (time.monotonic(), m.header.stamp.sec * 10**9 + m.header.stamp.nanosec)), STATE_QOS)
ex = SingleThreadedExecutor(); ex.add_node(node)
print("ready", flush=True)
idle_since = None
end = time.monotonic() + float(sys.argv[1])
while time.monotonic() < end:
    n = len(got)
    ex.spin_once(timeout_sec=0.05)
    if got and len(got) == n:
        idle_since = idle_since or time.monotonic()
        if time.monotonic() - idle_since > 1.5:
            break
    else:
        idle_since = None
moving = [g for g in got if g[1] > 0]
rtf = ((moving[-1][1] - moving[0][1]) * 1e-9 / (moving[-1][0] - moving[0][0])
       if len(moving) > 1 else float("nan"))
print(json.dumps({"received": len(got), "rtf": rtf}), flush=True)
node.destroy_node(); rclpy.shutdown()
"""


def run_one(rtf: float, duration: float, rate: float) -> dict[str, float]:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.lifecycle import TransitionCallbackReturn
    from rclpy.parameter import Parameter

    from kick_ros.simulator.schedule import SimMode
    from kick_ros.nodes.sim_node import SimNode

    wall_limit = 10.0 * duration / max(rtf, 0.1) + 30.0
    listener = subprocess.Popen([sys.executable, "-c", LISTENER, str(wall_limit)],
                                stdout=subprocess.PIPE, text=True)
    assert listener.stdout is not None
    if listener.stdout.readline().strip() != "ready":
        raise SystemExit("listener did not start")
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    sim = SimNode(context=ctx, parameter_overrides=[
        Parameter("real_time_factor", value=float(rtf)),
        Parameter("publish_rate_hz", value=float(rate)),
        Parameter("hold_until_command", value=False),
        Parameter("stop_time_s", value=float(duration)),
        Parameter("autostart", value=False)])
    if sim.trigger_configure() != TransitionCallbackReturn.SUCCESS:
        raise SystemExit("sim_node: configure failed")
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(sim)
    deadline = time.monotonic() + 5.0
    while sim.count_subscribers("/joint_states") == 0 and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.01)
    time.sleep(0.3)
    sim.trigger_activate()
    t0 = time.monotonic()
    while sim.mode is not SimMode.STOPPED and time.monotonic() - t0 < wall_limit:
        ex.spin_once(timeout_sec=0.01)
    sim_rtf = sim.schedule.measured_rtf(time.monotonic())
    published = sim.published
    out, _ = listener.communicate(timeout=wall_limit + 10)
    ex.shutdown()
    sim.destroy_node()
    rclpy.shutdown(context=ctx)
    result = json.loads(out.strip().splitlines()[-1])
    return {"requested": rtf, "sim_rtf": sim_rtf, "listener_rtf": result["rtf"],
            "received": result["received"], "published": published}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=1.0, help="sim seconds per run")
    p.add_argument("--rate", type=float, default=1000.0, help="publish rate, Hz")
    p.add_argument("--rtf", type=float, nargs="+", default=[1.0, 2.0, 3.0, 4.0, 6.0, 0.0])
    args = p.parse_args()
    os.environ.setdefault("ROS_DOMAIN_ID", str(150 + os.getpid() % 80))
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    print(f"sim_node at {args.rate:g} Hz, {args.duration:g} s of sim time per run; "
          f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    print(f"{'requested':>10} {'sim RTF':>8} {'listener RTF':>13} {'received':>9} "
          f"{'published':>10}  sustained")
    best = 0.0
    for rtf in args.rtf:
        r = run_one(rtf, args.duration, args.rate)
        lost = r["published"] - r["received"]
        achieved = min(r["sim_rtf"] or 0.0, r["listener_rtf"])
        ok = lost == 0 and (rtf == 0.0 or achieved >= 0.98 * rtf)
        if ok:
            best = max(best, achieved)
        print(f"{'free' if rtf == 0 else f'{rtf:g}':>10} {r['sim_rtf'] or 0:8.2f} "
              f"{r['listener_rtf']:13.2f} {r['received']:9d} {r['published']:10d}  "
              f"{'yes' if ok else 'no'}" + ("" if lost == 0 else f" ({lost} lost)"))
    print(f"largest sustained real-time factor at {args.rate:g} Hz: {best:.2f}")


if __name__ == "__main__":
    main()
