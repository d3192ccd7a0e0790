"""``kick run --hardware emulated``: the kick through motor_bridge and the emulated rig, each
node in its own OS process (emulated_rig, motor_bridge, monitor, optimizer) on the wall
clock, with the plan executed by the bridge's clock.

Behaviour, not timing: one kick of the best Case 2 plan with a CAN latency of 1 ms, at
100 Hz. The
summary is the real-time runner's, plus the rig's own truth; the take-off velocity
measured through the protocol's quantised replies and the sensor frames (the monitor's, or
the recorded states') equals the rig's within the quantisation bound (as in
test_emulated_kick_live.py); the bridge
loaded the plan once before its start (nothing skipped) and every child exited cleanly.
How close the kick comes to the prediction on this machine is bench/emulated_kick.py's.
A kick during which the machine itself stalled (:class:`live_harness.HostStalls`: a
priority-99 thread of this process woke >= 100 ms late, time no process of the kick had)
and which then failed is run again, twice at most: a host that takes the vCPUs from a
100 Hz kick for longer than its heartbeat timeout stops it, as it should. A failure without
such a stall fails at once.
Bad flags: one line, exit 2, nothing written.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("rclpy")
pytest.importorskip("can")

ROOT = Path(__file__).resolve().parents[1]
PLAN = ROOT / "results" / "best" / "push_J0.12" / "seed2" / "plan.yaml"
from conftest import domain_id  # noqa: E402
from live_harness import HostStalls  # noqa: E402
DOMAIN_ID = domain_id("kick_hardware")
#: A failed kick is run again when the machine stalled this long during it, s.
HOST_STALL_S = 0.1
ATTEMPTS = 3


def _kick(*args: str, domain: int) -> subprocess.CompletedProcess:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    return subprocess.run([sys.executable, "-m", "kick_ros.cli.main", "run", *args], env=env,
                          capture_output=True, text=True, timeout=900)


def _quantisation_bound() -> float:
    """The monitor's view against the rig's truth: one step of each joint rate's 12-bit
    field times the joint's lever on dG_y/dt, plus the rail's 1 um/s."""
    from kick_ros.hardware.motors import load_motors
    from kick_ros.hardware.resolution import cog_velocity_resolution_mps

    return cog_velocity_resolution_mps(load_motors(ROOT / "config" / "motors.yaml"))


def test_a_kick_through_the_bridge_and_the_emulated_rig(tmp_path):
    for attempt in range(1, ATTEMPTS + 1):
        out = tmp_path / f"hw{attempt}"
        # 100 Hz: the emulated rig and the bridge are Python processes exchanging 8 frames
        # a period over kick_loopback; at 1 kHz they need about half a core each, which a
        # shared 2-core machine running the test suite does not give (bench/emulated_kick.py
        # measures 1 kHz)
        with HostStalls(threshold_s=0.02) as stalls:
            proc = _kick("--hardware", "emulated", "--can-latency-ms", "1", "--control-rate",
                         "100", "--plan", str(PLAN), "--out", str(out), domain=DOMAIN_ID)
        if proc.returncode == 0 or stalls.longest_s < HOST_STALL_S or attempt == ATTEMPTS:
            break
        print(f"attempt {attempt}: {stalls.describe()}; the kick failed: run again\n"
              + proc.stdout[-600:])
    logs = "\n".join(f"{f.name}: {f.read_text()[-800:]}" for f in (out / "logs").glob("*.log")) \
        if (out / "logs").is_dir() else ""
    assert proc.returncode == 0, (f"attempt {attempt}: {stalls.describe()}\n" + proc.stdout[-2000:]
                                  + proc.stderr[-2000:] + logs)
    s = json.loads((out / "summary.json").read_text())
    assert s["mode"].startswith("hardware emulated") and s["can_latency_ms"] == 1.0
    assert s["faults"] == []
    assert s["rig"]["kick_started"] and s["rig"]["can_latency_s"] == pytest.approx(1e-3)
    assert s["rig"]["ignored"].get("malformed command", 0) == 0
    # the kick seen twice: the rig's exact state, and the bridge's joint states through the
    # protocol (the monitor's take-off report, or the core's detector on the recorded
    # states when a starved machine left gaps the monitor's observer does not bridge)
    v_rig, v = s["realised_velocity_rig"], s["realised_velocity"]
    assert v_rig is not None and v is not None
    assert v == pytest.approx(v_rig, abs=_quantisation_bound())
    assert s["realised_velocity_bag"] == pytest.approx(v_rig, abs=_quantisation_bound())
    # the bridge ran the timed plan by its clock, from before its start, to its end
    b = s["bridge"]
    # (done, then released to the monitor's zeros at its end)
    assert b["timed_loaded"] == 1 and b["timed_state"] in ("done", "idle")
    assert b["timed_cancels"] == 0 and b["timed_periods_applied"] >= 1
    assert b["timed_skipped_s"] == 0 and b["heartbeat_timeouts"] == 0
    assert b["state"] == "ACTIVE" and b["fault_reason"] in ("", None)
    assert s["optimizer"]["execution"] == "timed" and s["message_counts"][
        "/kick/timed_trajectory"] == 1
    a = s["applied"]
    assert a["on_time"] + a["late_or_early"] + a["missing_or_wrong"] == a["periods"]
    assert a["on_time"] >= 1
    assert {s["optimizer"]["exit_code"], s["monitor"]["exit_code"], b["exit_code"]} <= {0}
    for name in ("emulated_rig", "motor_bridge", "monitor", "optimizer"):
        assert (out / "logs" / f"{name}.log").is_file()
    # kick plot's view of the bag: on the kick's time (from the timed plan's stamp), and the
    # take-off seen through the motors with the monitor's settings
    from kick_ros.core.params import RobotParams
    from kick_ros.plots.bag_source import load_recording

    rec, _warnings = load_recording(s["bag"], params=RobotParams())
    assert "timed plan's start" in rec.time_base
    assert rec.series.takeoff_velocity == pytest.approx(v_rig, abs=_quantisation_bound())
    assert rec.series.takeoff_time == pytest.approx(s["realised_takeoff_time"], abs=1e-6)
    # the kick's torques are the drivers' (its commands topic holds only the disarm zeros)
    assert rec.series.torque is rec.joint_effort and not rec.series.torque_is_step
    assert abs(rec.series.torque.y).max() > 0.5


@pytest.mark.parametrize("args, text", [
    (("--can-latency-ms", "1"), "only with --hardware"),
    (("--hardware", "leg"), "expected one of emulated"),
    (("--hardware", "emulated", "--real-time-factor", "2"), "not with --hardware"),
    (("--hardware", "emulated", "--can-latency-ms", "-1"), "must be >= 0"),
    (("--hardware", "emulated", "--watchdog", "0.5"), "not with --realtime or --hardware"),
])
def test_bad_hardware_options_are_one_line(tmp_path, args, text):
    proc = _kick("--out", str(tmp_path / "x"), *args, domain=domain_id("kick_hardware_bad_input"))
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and text in lines[0], proc.stderr
    assert not (tmp_path / "x").exists()
