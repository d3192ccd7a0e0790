"""``kick run --realtime``: the three nodes as separate OS processes, the simulator on the
wall clock, the plan executed by time at the actuator side.

Behaviour, not timing: one kick of results/best_case1_J0.120.yaml at real-time factor 1.
Bound: the realised take-off velocity equals the offline held-stream prediction
(``predicted_zoh_velocity``: each period's mean torque held over that period) to 1e-9
relative. The timed executor applies exactly those torques, each over the period of sim time
it belongs to, whenever the messages arrived (the plan reaches the simulator while it holds
sim time at 0), so the wall clock cannot enter; the only difference left is the monitor's
report of the velocity with 9 significant digits on /diagnostics. Every period's applied
torque, read back from the bag, is the plan's to 1e-9 N m.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("rclpy")

from kick_ros.core.plan import load_plan  # noqa: E402
from kick_ros.core.zoh import simulate_zoh  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PLAN = ROOT / "results" / "best_case1_J0.120.yaml"
from conftest import domain_id  # noqa: E402
DOMAIN_ID = domain_id("kick_realtime")


def _kick(*args: str, domain: int) -> subprocess.CompletedProcess:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    return subprocess.run([sys.executable, "-m", "kick_ros.cli.main", "run", *args], env=env,
                          capture_output=True, text=True, timeout=600)


def test_a_realtime_kick_through_separate_processes(tmp_path):
    out = tmp_path / "rt"
    proc = _kick("--realtime", "--plan", str(PLAN), "--out", str(out), domain=DOMAIN_ID)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    s = json.loads((out / "summary.json").read_text())
    assert s["faults"] == [] and s["real_time_factor"] == 1.0
    plan = load_plan(out / "plan.yaml")
    held = simulate_zoh(plan, rate_hz=1000.0).takeoff_velocity
    assert s["predicted_zoh_velocity"] == held
    assert s["realised_velocity"] == pytest.approx(held, rel=1e-9)
    assert s["realised_velocity_bag"] == pytest.approx(held, rel=1e-12)   # full precision
    applied = s["applied"]
    assert applied["on_time"] == applied["periods"] == 101 and applied["max_error_nm"] < 1e-9
    assert s["optimizer"]["execution"] == "timed" and s["sim"]["timed_loaded"] == 1
    assert s["sim"]["heartbeat_timeouts"] == 0 and s["sim"]["commands_received"] >= 1
    assert s["monitor"]["J_applied"] == pytest.approx(s["J_stream"], rel=1e-6)
    assert s["message_counts"]["/kick/timed_trajectory"] == 1
    # every child stopped cleanly (SIGINT, its own shutdown), none left behind
    assert {s["optimizer"]["exit_code"], s["sim"]["exit_code"],
            s["monitor"]["exit_code"]} <= {0}
    for name in ("sim_node", "monitor", "optimizer"):
        assert (out / "logs" / f"{name}.log").is_file()


@pytest.mark.parametrize("args, text", [
    (("--real-time-factor", "0"), "must be > 0 with --realtime"),
    (("--watchdog", "0.5"), "not with --realtime"),
    (("--plan", "/nonexistent/plan.yaml"), "no such file"),
])
def test_bad_realtime_options_are_one_line(tmp_path, args, text):
    proc = _kick("--realtime", "--out", str(tmp_path / "x"), *args, domain=domain_id("kick_realtime_bad_input"))
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and text in lines[0], proc.stderr
    assert not (tmp_path / "x").exists()
