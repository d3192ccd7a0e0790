"""The whole emulated kick as on the leg: emulated_rig, motor_bridge, monitor and optimizer,
each its own process, on the wall clock (kick_loopback CAN on loopback, DDS on this
module's ROS_DOMAIN_ID). Asserts behaviour, not timing: the rig's leg kicks and takes off,
the bridge has no fault, and the monitor's take-off velocity, measured through the
protocol's quantised replies and the sensor frames, is the rig's own truth. The timeouts
are relaxed (monitor watchdog 0.5 s, bridge reply timeout 1 s) so that a loaded machine
slows the kick down instead of faulting it; bench/emulated_kick.py measures it at the
real settings."""
from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("can")
pytest.importorskip("rclpy")

from conftest import SpinThread, domain_id  # noqa: E402
DOMAIN_ID = domain_id("emulated_kick_live")
ROOT = Path(__file__).resolve().parents[1]
PLAN = ROOT / "results" / "best" / "push_J0.12" / "seed1" / "plan.yaml"


def test_emulated_kick_through_the_bridge_in_four_processes(tmp_path):
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    from kick_ros.hardware.emulated import _ros_args, start_emulated_hardware
    from kick_ros.hardware.motors import load_motors
    from kick_ros.hardware.resolution import monitor_parameters
    from kick_ros.nodes.common import DIAGNOSTICS_QOS, status_values

    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN_ID),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    ctx = Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_ID)
    node = Node("emulated_kick_watcher", context=ctx)
    seen: dict[str, dict[str, str]] = {}
    faults: set[str] = set()

    def on_diag(msg):
        for st in msg.status:
            seen[st.name] = status_values(st)
            if st.name == "kick_ros/monitor" and seen[st.name].get("fault_reason"):
                faults.add(seen[st.name]["fault_reason"])

    node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, DIAGNOSTICS_QOS)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    th = SpinThread(ex)
    th.start()
    procs, logs, hw = [], [], None
    try:
        # Normal scheduling for the rig and the bridge: this kick is streamed by the
        # optimizer at normal priority, and under SCHED_FIFO the emulated drivers (which
        # on the leg are hardware, not this machine's CPU) and the bridge's loop took a
        # core between them, which on a loaded 2-core machine starved the stream for
        # 0.5 s at a time (the monitor's watchdog then stopped the kick; measured).
        # kick run --hardware (timed execution) runs them under SCHED_FIFO:
        # test_kick_hardware.py.
        hw = start_emulated_hardware(tmp_path, plan_file=PLAN, env=env, motor_timeout_ms=1000,
                                     bridge_params={"reply_timeout_s": 1.0,
                                                    "command_timeout_s": 1.0,
                                                    "thread_priority": 0},
                                     start_timeout_s=180.0, rig_priority=0)
        for name, module, params in (
            # the leg seen through the motors, as kick run --hardware and hardware.launch.py
            # configure it (the simulator's 1e-5 N s took a stale zero force beside the
            # kick's first rate code step for a take-off: 0.020 m/s against 0.206, in CI)
            ("monitor", "kick_ros.nodes.monitor_node",
             {"use_sim_time": False, "watchdog_timeout_s": 0.5, "arm_timeout_s": 5.0,
              **monitor_parameters(load_motors(ROOT / "config" / "motors.yaml"))}),
            ("optimizer", "kick_ros.nodes.optimizer_node",
             {"plan_file": str(PLAN), "use_sim_time": False, "use_cache": False}),
        ):
            if name == "optimizer":
                # it arms and streams at once: the bridge's reader must have matched the
                # monitor's command writer first (its own side of the discovery; seen: a
                # whole streamed kick sent before it had, the rig never saw a torque)
                until = time.monotonic() + 60.0
                while time.monotonic() < until and seen.get("kick_ros/motor_bridge", {}).get(
                        "command_publishers", "0") in ("0", ""):
                    time.sleep(0.05)
            fh = open(tmp_path / f"{name}.log", "w")
            logs.append(fh)
            procs.append(subprocess.Popen([sys.executable, "-m", module, *_ros_args(params)],
                                          stdout=fh, stderr=subprocess.STDOUT, env=env))
        deadline = time.monotonic() + 180.0
        while time.monotonic() < deadline and \
                seen.get("kick_ros/optimizer", {}).get("stream") not in ("done", "aborted"):
            time.sleep(0.05)
        end = time.monotonic() + 10.0  # the last states reach the monitor's detector
        while time.monotonic() < end and \
                not seen.get("kick_ros/monitor", {}).get("takeoff_realised_mps"):
            time.sleep(0.05)
        monitor = dict(seen.get("kick_ros/monitor", {}))
        bridge = dict(seen.get("kick_ros/motor_bridge", {}))
        stream = seen.get("kick_ros/optimizer", {}).get("stream")
    finally:
        for p in procs:
            p.send_signal(2)
        for p in procs:
            try:
                p.wait(timeout=15)
            except subprocess.TimeoutExpired:
                p.kill()
        rig = hw.stop() if hw is not None else {}
        for fh in logs:
            fh.close()
        th.stop()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    logs_text = "\n".join((tmp_path / f).read_text()[-1500:] for f in
                          ("rig.log", "motor_bridge.log", "monitor.log", "optimizer.log")
                          if (tmp_path / f).exists())
    assert stream == "done" and not faults, logs_text
    assert bridge.get("fault_reason") == "" and bridge.get("state") == "ACTIVE", bridge
    assert rig["kick_started"] and rig["takeoff_velocity"] is not None, rig
    assert rig["ignored"].get("malformed command", 0) == 0
    measured = float(monitor["takeoff_realised_mps"])
    # The same kick seen twice: the rig's exact state, and the monitor's view through the
    # protocol. A loaded machine changes the kick (the wall-clock stream skips periods),
    # never this agreement; what separates the two is the quantisation of the joint rates
    # (truncated: at most one step, 2 v_max / 4095) times the joint's lever on dG_y/dt,
    # at most (mass below the joint) x (chain length below it) / total mass, plus the
    # rail encoder's 1 um/s.
    assert measured == pytest.approx(rig["takeoff_velocity"], abs=_quantisation_bound()), (
        f"monitor: take-off {monitor.get('takeoff_realised_mps')} m/s at "
        f"{monitor.get('takeoff_time_s')} s (node clock); rig: "
        f"{rig['takeoff_velocity']} m/s at {rig['takeoff_time']} s of the kick, "
        f"{rig.get('contacts')} contacts; {logs_text[-1500:]}")


def _quantisation_bound() -> float:
    from kick_ros.hardware.motors import load_motors
    from kick_ros.hardware.resolution import cog_velocity_resolution_mps

    return cog_velocity_resolution_mps(load_motors(ROOT / "config" / "motors.yaml"))
