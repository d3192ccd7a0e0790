"""Start the emulated rig and the motor bridge, each in its own process, as on the leg.

:func:`start_emulated_hardware` is for scripts that bring their own commander
(``kick run --hardware emulated`` starts the same two processes itself, with the monitor
and the optimiser, in :mod:`kick_ros.cli.realtime`): it makes a private CAN bus
(:func:`new_bus_channel`: a ``kick_loopback`` bus, :mod:`kick_ros.hardware.loopback_bus`),
starts ``emulated_rig`` on it (initial posture from the plan),
waits for the rig to serve, then starts ``motor_bridge`` on the same bus. The nodes that
command the bridge (monitor, optimizer or a streamer) are the caller's: they run on the
wall clock (no ``use_sim_time``; nothing publishes ``/clock``). :meth:`EmulatedHardware.stop`
stops the bridge first (zero torque, exit motor mode), then the rig, and returns the
rig's summary (its own take-off truth). Logs go to ``<out>/rig.log`` and
``<out>/motor_bridge.log``.
"""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

from ..core.errors import HardwareError
from .canbus import LOOPBACK_INTERFACE as EMULATED_INTERFACE

__all__ = ["EMULATED_INTERFACE", "EmulatedHardware", "new_bus_channel", "remove_bus_channel",
           "start_emulated_hardware"]


def new_bus_channel() -> Path:
    """A private ``kick_loopback`` CAN bus for one run: a new, empty directory."""
    return Path(tempfile.mkdtemp(prefix="kick_can_"))


def remove_bus_channel(channel: str | Path) -> None:
    """Remove a bus directory made by :func:`new_bus_channel` (its buses shut or gone)."""
    shutil.rmtree(channel, ignore_errors=True)


def _ros_args(params: Mapping[str, Any]) -> list[str]:
    out = ["--ros-args"]
    for name, value in params.items():
        if isinstance(value, bool):
            text = "true" if value else "false"
        elif isinstance(value, (list, tuple)):
            text = "[" + ",".join(str(v) for v in value) + "]"
        else:
            text = str(value)
        out += ["-p", f"{name}:={text}"]
    return out


@dataclass
class EmulatedHardware:
    """The rig and the bridge processes (see the module docstring)."""

    rig: subprocess.Popen
    bridge: subprocess.Popen
    channel: Path
    out: Path
    summary_path: Path
    logs: list[Any] = field(default_factory=list)

    def alive(self) -> bool:
        """Both processes still run."""
        return self.rig.poll() is None and self.bridge.poll() is None

    def stop(self, *, timeout_s: float = 10.0) -> dict[str, Any]:
        """SIGINT to the bridge (it sends zero torque and exit motor mode), then to the rig;
        SIGKILL whatever is left after ``timeout_s``; then removes the bus. Returns the
        rig's summary ({} if it wrote none)."""
        for proc in (self.bridge, self.rig):
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
                try:
                    proc.wait(timeout=timeout_s)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
        for fh in self.logs:
            fh.close()
        self.logs = []
        remove_bus_channel(self.channel)
        try:
            return json.loads(self.summary_path.read_text())
        except (OSError, ValueError):
            return {}

    def __enter__(self) -> "EmulatedHardware":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.stop()


def start_emulated_hardware(out: str | Path, *, plan_file: str | Path | None = None,
                            phi0: Sequence[float] | None = None, can_latency_ms: float = 0.0,
                            motor_timeout_ms: float = 50.0, motors_file: str | Path | None = None,
                            bridge_params: Mapping[str, Any] | None = None,
                            env: Mapping[str, str] | None = None, horizon_s: float = 0.3,
                            python: str = sys.executable, start_timeout_s: float = 60.0,
                            rig_priority: int | None = None) -> EmulatedHardware:
    """Start ``emulated_rig`` and ``motor_bridge`` (see the module docstring).

    Args:
        out: folder for the logs and the rig's summary (created).
        plan_file / phi0: the initial posture (the plan's phi0 wins).
        can_latency_ms: the rig's extra one-way delay of every frame, ms.
        motor_timeout_ms: the emulated drivers' own command timeout, ms.
        motors_file: motor description (default: the package's).
        bridge_params: extra motor_bridge parameters (name -> value).
        env: environment of both processes (ROS_DOMAIN_ID...); default: this one's.
        horizon_s: kick time after which the rig's leg stands still, s.
        start_timeout_s: wall time allowed for the rig to serve and the bridge to become
            active, s (HardwareError past it, with the log's last lines).
        rig_priority: the rig's SCHED_FIFO priority (0: normal scheduling; None: its
            default, ``emulated_rig --priority``).
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    channel = new_bus_channel()
    summary = out / "rig_summary.json"
    environ = dict(os.environ if env is None else env)
    environ["PYTHONUNBUFFERED"] = "1"
    rig_cmd = [python, "-m", "kick_ros.hardware.rig", "--interface", EMULATED_INTERFACE,
               "--channel", str(channel), "--can-latency-ms", f"{can_latency_ms:g}",
               "--motor-timeout-ms", f"{motor_timeout_ms:g}", "--summary", str(summary),
               "--horizon", f"{horizon_s:g}"]
    if plan_file is not None:
        rig_cmd += ["--plan", str(plan_file)]
    elif phi0 is not None:
        rig_cmd += ["--phi0", *(f"{float(p)!r}" for p in phi0)]
    if motors_file is not None:
        rig_cmd += ["--motors", str(motors_file)]
    if rig_priority is not None:
        rig_cmd += ["--priority", str(int(rig_priority))]
    rig_log = open(out / "rig.log", "w")
    rig = subprocess.Popen(rig_cmd, stdout=rig_log, stderr=subprocess.STDOUT, env=environ)
    logs = [rig_log]
    deadline = time.monotonic() + start_timeout_s
    while "serving" not in (out / "rig.log").read_text():
        if rig.poll() is not None or time.monotonic() > deadline:
            rig.kill()
            rig_log.close()
            remove_bus_channel(channel)
            raise HardwareError(f"the emulated rig did not start: "
                                f"{(out / 'rig.log').read_text()[-600:]}")
        time.sleep(0.05)
    params: dict[str, Any] = {"can_interface": EMULATED_INTERFACE, "can_channel": str(channel)}
    if motors_file is not None:
        params["motors_file"] = str(motors_file)
    params.update(bridge_params or {})
    bridge_log = open(out / "motor_bridge.log", "w")
    bridge = subprocess.Popen([python, "-m", "kick_ros.nodes.motor_bridge", *_ros_args(params)],
                              stdout=bridge_log, stderr=subprocess.STDOUT, env=environ)
    logs.append(bridge_log)
    hw = EmulatedHardware(rig=rig, bridge=bridge, channel=channel, out=out, summary_path=summary,
                          logs=logs)
    while "active: every motor in motor mode" not in (out / "motor_bridge.log").read_text():
        if not hw.alive() or time.monotonic() > deadline:
            hw.stop(timeout_s=3.0)
            raise HardwareError(f"the motor bridge did not become active: "
                                f"{(out / 'motor_bridge.log').read_text()[-800:]}")
        time.sleep(0.05)
    return hw
