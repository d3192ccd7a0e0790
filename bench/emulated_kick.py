"""The emulated kick: the best Case 1 and Case 2 plans through the motor bridge and the
emulated rig, each node in its own process, against the prediction.

``python bench/emulated_kick.py [--plans FILE,...] [--latencies-ms 0,0.5,1,2]
[--jitter-ms 0.25,0.5,1] [--seeds 5] [--domain-id 15] [--watchdog-ms MS]
[--reply-timeout-ms MS] [--busy] [--no-live] [--keep DIR] [--out FILE.json]``

For each plan and CAN latency L it prints:

* the offline predictions: the plan's continuous torques (``simulate``) and the same
  torques held over each 1 ms period (``simulate_zoh``, what ``kick run`` realises in
  lockstep);
* ``virtual``: the kick through the bridge's logic, the protocol and the emulated rig on
  a virtual clock in this process (:func:`kick_ros.hardware.virtual_kick.virtual_kick`):
  quantisation and latency alone, no scheduling (deterministic); and at L = 1 ms with a
  random extra delay per frame in [0, J] (``--jitter-ms``, seeded): what an uneven bus
  does;
* ``live``: the real thing on the wall clock: ``emulated_rig`` (the leg, L ms on every
  frame), ``motor_bridge`` (udp_multicast bus on loopback), ``monitor`` and ``optimizer``
  (``plan_file``, streaming on its wall-clock timer), four processes on ROS_DOMAIN_ID
  ``--domain-id``; the rig's own take-off velocity (its truth) and the monitor's
  (measured from the bridge's joint states and toe force), the monitor's faults, the
  rig's worst lag behind real time and the bridge's overruns.

``--busy`` adds a CPU-bound busy-loop process beside them. The machine's load
(``uptime``) is printed before and after: other jobs share the cores.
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

ROOT = Path(__file__).resolve().parents[1]
PLANS = ("results/best_case1_J0.120.yaml", "results/best/push_J0.12/seed1/plan.yaml")


def _load() -> str:
    return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()


def offline(plan_file: str, latencies_ms: list[float], jitters_ms: list[float],
            seeds: int) -> dict[str, Any]:
    from kick_ros.core.plan import load_plan
    from kick_ros.core.simulate import simulate
    from kick_ros.core.zoh import simulate_zoh
    from kick_ros.hardware.motors import load_motors
    from kick_ros.hardware.virtual_kick import virtual_kick

    plan = load_plan(ROOT / plan_file)
    cfg = load_motors(ROOT / "config" / "motors.yaml")
    out = {"continuous": simulate(plan, horizon=0.2).takeoff_velocity,
           "zoh": simulate_zoh(plan).takeoff_velocity, "virtual": {}}
    for L in latencies_ms:
        r = virtual_kick(plan, cfg, can_latency_s=L * 1e-3)
        out["virtual"][L] = {"velocity": r["takeoff_velocity"], "time": r["takeoff_time"],
                             "fault": r["bridge_fault"]}
    out["jitter"] = {}
    for J in jitters_ms:
        vs = [virtual_kick(plan, cfg, can_latency_s=1e-3, can_jitter_s=J * 1e-3,
                           seed=seed)["takeoff_velocity"] for seed in range(1, seeds + 1)]
        out["jitter"][J] = vs
    return out


class Listener:
    """Watches the monitor's and the optimizer's diagnostics and /monitor/budget."""

    def __init__(self, domain_id: int) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from std_msgs.msg import Float64MultiArray

        from kick_ros.nodes.common import COMMAND_QOS, DIAGNOSTICS_QOS, status_values

        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=domain_id)
        self.node = Node("emulated_kick_bench", context=self.ctx)
        self.monitor: dict[str, str] = {}
        self.optimizer: dict[str, str] = {}
        self.bridge: dict[str, str] = {}
        self.faults: set[str] = set()
        self.budget_msgs = 0

        def on_diag(msg: Any) -> None:
            for st in msg.status:
                if st.name == "kick_ros/monitor":
                    self.monitor = status_values(st)
                    if self.monitor.get("fault_reason"):
                        self.faults.add(self.monitor["fault_reason"])
                elif st.name == "kick_ros/optimizer":
                    self.optimizer = status_values(st)
                elif st.name == "kick_ros/motor_bridge":
                    self.bridge = status_values(st)

        def on_budget(msg: Any) -> None:
            self.budget_msgs += 1

        self.node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, DIAGNOSTICS_QOS)
        self.node.create_subscription(Float64MultiArray, "/monitor/budget", on_budget,
                                      COMMAND_QOS)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def close(self) -> None:
        import rclpy

        self.executor.shutdown(timeout_sec=2.0)
        self.thread.join(timeout=5.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


def _float(text: str | None) -> float | None:
    try:
        return float(text) if text not in (None, "") else None
    except ValueError:
        return None


def live(plan_file: str, latency_ms: float, *, domain_id: int, folder: Path,
         watchdog_ms: float | None, reply_timeout_ms: float | None,
         timeout_s: float) -> dict[str, Any]:
    from kick_ros.hardware.emulated import _ros_args, start_emulated_hardware

    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    os.environ.update(ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    listener = Listener(domain_id)
    procs: list[subprocess.Popen] = []
    logs: list[Any] = []
    hw = None
    try:
        bridge_params = ({} if reply_timeout_ms is None else
                         {"reply_timeout_s": reply_timeout_ms * 1e-3})
        hw = start_emulated_hardware(folder, plan_file=ROOT / plan_file,
                                     can_latency_ms=latency_ms, env=env,
                                     bridge_params=bridge_params, start_timeout_s=180.0)
        monitor_params: dict[str, Any] = {"use_sim_time": False}
        if watchdog_ms is not None:
            monitor_params["watchdog_timeout_s"] = watchdog_ms * 1e-3
        for name, module, params in (
            ("monitor", "kick_ros.nodes.monitor_node", monitor_params),
            ("optimizer", "kick_ros.nodes.optimizer_node",
             {"plan_file": str(ROOT / plan_file), "use_sim_time": False, "use_cache": False}),
        ):
            fh = open(folder / f"{name}.log", "w")
            logs.append(fh)
            procs.append(subprocess.Popen([sys.executable, "-m", module, *_ros_args(params)],
                                          stdout=fh, stderr=subprocess.STDOUT, env=env))
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if listener.optimizer.get("stream") in ("done", "aborted"):
                break
            time.sleep(0.05)
        end = time.monotonic() + 5.0  # the last joint states reach the take-off detector
        while time.monotonic() < end and not listener.monitor.get("takeoff_realised_mps"):
            time.sleep(0.05)
        mon, opt, bridge = dict(listener.monitor), dict(listener.optimizer), dict(listener.bridge)
    finally:
        for p in procs:
            p.send_signal(2)
        for p in procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
        rig = hw.stop() if hw is not None else {}
        for fh in logs:
            fh.close()
        listener.close()
    return {"rig_velocity": rig.get("takeoff_velocity"), "rig_time": rig.get("takeoff_time"),
            "monitor_velocity": _float(mon.get("takeoff_realised_mps")),
            "monitor_time": _float(mon.get("takeoff_time_s")),
            "faults": sorted(listener.faults), "stream": opt.get("stream"),
            "stream_skipped": opt.get("commands_skipped"),
            "rig_max_lag_ms": rig.get("max_lag_ms"), "rig_late_frames": rig.get("late_frames"),
            "bridge_fault": bridge.get("fault_reason") or None,
            "bridge_overruns": bridge.get("overruns"),
            "budget_messages": listener.budget_msgs, "folder": str(folder)}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--plans", default=",".join(PLANS))
    p.add_argument("--latencies-ms", default="0,0.5,1,2")
    p.add_argument("--jitter-ms", default="0.25,0.5,1",
                   help="virtual runs at L = 1 ms plus a uniform random delay in [0, J] per "
                        "frame (empty: none)")
    p.add_argument("--seeds", type=int, default=5, help="seeds per jitter (default 5)")
    p.add_argument("--domain-id", type=int, default=15)
    p.add_argument("--watchdog-ms", type=float, default=None,
                   help="the monitor's watchdog (default: its 10 ms)")
    p.add_argument("--reply-timeout-ms", type=float, default=None,
                   help="the bridge's reply timeout (default: its 20 ms)")
    p.add_argument("--busy", action="store_true", help="a CPU busy-loop process beside")
    p.add_argument("--no-live", action="store_true", help="offline and virtual only")
    p.add_argument("--timeout", type=float, default=90.0, help="wall limit per live run, s")
    p.add_argument("--keep", type=Path, default=None, help="keep the run folders here")
    p.add_argument("--out", type=Path, default=None, help="also write the results as JSON")
    args = p.parse_args(argv)
    try:
        latencies = [float(x) for x in args.latencies_ms.split(",")]
        jitters = [float(x) for x in args.jitter_ms.split(",") if x.strip()]
    except ValueError:
        print(f"error: --latencies-ms / --jitter-ms: expected numbers, got "
              f"{args.latencies_ms!r} / {args.jitter_ms!r}", file=sys.stderr)
        return 2
    plans = args.plans.split(",")
    for plan in plans:
        if not (ROOT / plan).is_file():
            print(f"error: --plans: no file {plan}", file=sys.stderr)
            return 2
    busy = (subprocess.Popen([sys.executable, "-c", "while True: pass"]) if args.busy else None)
    keep = args.keep or Path(tempfile.mkdtemp(prefix="emulated_kick_"))
    results: dict[str, Any] = {"load_before": _load(), "busy": args.busy, "runs": []}
    print(f"load: {results['load_before']}" + ("; with a busy-loop process" if busy else ""))
    try:
        for plan in plans:
            off = offline(plan, latencies, jitters, args.seeds)
            print(f"\n{plan}: predicted {off['continuous']:.6f} m/s (continuous), "
                  f"{off['zoh']:.6f} m/s (held 1 ms)")
            print(f"{'L ms':>5} {'virtual m/s':>12} {'vs zoh':>8} | {'live rig':>9} {'vs zoh':>8}"
                  f" {'monitor':>9} {'mon/rig':>8}  faults / notes")
            for L in latencies:
                v = off["virtual"][L]
                row: dict[str, Any] = {"plan": plan, "latency_ms": L,
                                       "predicted_continuous": off["continuous"],
                                       "predicted_zoh": off["zoh"], "virtual": v}
                text = (f"{L:5g} {v['velocity']:12.6f} "
                        f"{100 * (v['velocity'] / off['zoh'] - 1):+7.3f}%")
                if not args.no_live:
                    folder = keep / f"{Path(plan).stem}_{Path(plan).parent.name}_L{L:g}"
                    r = live(plan, L, domain_id=args.domain_id, folder=folder,
                             watchdog_ms=args.watchdog_ms,
                             reply_timeout_ms=args.reply_timeout_ms, timeout_s=args.timeout)
                    row["live"] = r
                    rv, mv = r["rig_velocity"], r["monitor_velocity"]
                    text += (" | " + (f"{rv:9.6f} {100 * (rv / off['zoh'] - 1):+7.3f}%"
                                      if rv is not None else f"{'none':>9} {'':>8}")
                             + " " + (f"{mv:9.6f}" if mv is not None else f"{'none':>9}")
                             + (f" {100 * (mv / rv - 1):+7.3f}%" if mv and rv else f" {'':>8}")
                             + f"  {','.join(r['faults']) or 'no fault'}; rig lag "
                             f"{r['rig_max_lag_ms'] or 0:.1f} ms, bridge overruns "
                             f"{r['bridge_overruns']}")
                print(text, flush=True)
                results["runs"].append(row)
            for J, vs in off["jitter"].items():
                rel = [100 * (v / off["zoh"] - 1) for v in vs]
                print(f"virtual, L = 1 ms + jitter [0, {J:g}] ms, {len(vs)} seeds: "
                      f"{min(vs):.6f}-{max(vs):.6f} m/s ({min(rel):+.3f}% to {max(rel):+.3f}% "
                      "vs zoh)", flush=True)
                results["runs"].append({"plan": plan, "latency_ms": 1.0, "jitter_ms": J,
                                        "virtual_velocities": vs,
                                        "predicted_zoh": off["zoh"]})
    finally:
        if busy is not None:
            busy.kill()
    results["load_after"] = _load()
    print(f"\nload: {results['load_after']}")
    if args.out is not None:
        args.out.write_text(json.dumps(results, indent=2, default=str) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
