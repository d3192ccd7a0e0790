"""``kick run --realtime``: one kick with each node in its own OS process, on the wall clock.

``sim_node``, ``monitor`` and ``optimizer`` run as separate processes, their executables
from this environment's ``bin`` with the package's parameter files (``config/robot.yaml``,
``config/<node>.yaml``) and one more file of overrides per node, written into the run folder
(``DIR/params/``), as a launch file would start them. The simulator runs on the wall clock at
``--real-time-factor`` R (default 1); the optimiser executes the plan **timed**: it sends the
whole held command stream in advance (``/kick/trajectory_request``) and calls
``/monitor/execute``, the monitor approves it and hands it to the simulator, which applies it
by sim time, period by period (:class:`kick_ros.actuator.TimedTorqueExecutor`), while the
monitor's heartbeat keeps it alive. This process records the bag (a recorder of its own, as
``ros2 bag record`` would) and follows the nodes' ``/diagnostics``; the summary is the
lockstep ``kick run``'s (:func:`kick_ros.cli.run.summarise`), the predictions computed from
the plan that ran with the core, as the optimiser computes them.

``kick run --hardware emulated [--can-latency-ms L]`` is the same run with the leg's
hardware side in place of ``sim_node``, as on the leg: ``emulated_rig`` (the leg behind
emulated MIT-mode drivers, every CAN frame L ms late) and ``motor_bridge`` on a private
CAN bus (:func:`kick_ros.hardware.emulated.new_bus_channel`), the monitor and the optimiser on the
wall clock (no ``use_sim_time``, nothing publishes ``/clock``), four processes. The rig
takes its initial posture from the plan, so it starts once the optimiser has written it;
the bridge once the rig serves. The monitor starts the approved plan
:data:`kick_ros.hardware.launch_plan.EXECUTE_LEAD_S` after ``/monitor/execute`` on the
node clock, so that the bridge has it before its start and applies it from its first period (it puts its period
grid on the plan's start). The summary adds the rig's own take-off velocity
(``realised_velocity_rig``, its truth), the bridge's and the rig's counters, and
``applied`` from the drivers' decoded commands
(:func:`kick_ros.hardware.applied.applied_at_rig`).

Children: their output goes to ``DIR/logs/<node>.log``; on success, failure or Ctrl-C each
gets SIGINT (its entry point then sends its last zeros and shuts down), then SIGKILL after
:data:`STOP_TIMEOUT_S`; the motor bridge goes first (zero torque, exit motor mode while
the rig still listens). None outlives this process's ``run_realtime``.
"""
from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Callable

import yaml

from ..contract import CLOCK, EFFORT_COMMANDS, JOINT_STATES, TOE_WRENCH
from ..core.errors import RunError
from ..hardware.launch_plan import timed_execution

__all__ = ["HARDWARE", "HARDWARE_NODES", "NODES", "STOP_TIMEOUT_S", "node_command",
           "run_realtime"]

#: The executables, in start order (the monitor first: the others need it).
NODES = ("monitor", "sim_node", "optimizer")
#: With ``--hardware emulated``, in start order (the rig once the plan is written, the
#: bridge once the rig serves).
HARDWARE_NODES = ("monitor", "optimizer", "emulated_rig", "motor_bridge")
#: The same with a plan given (``--plan``): the rig starts from that file, and the
#: optimiser, which arms the monitor at once, only once the recorder has the bridge's
#: topics (seen: the recorder matched the bridge's writers 1.06 s after the plan started,
#: and the bag held none of the kick).
HARDWARE_NODES_PLAN_GIVEN = ("monitor", "emulated_rig", "motor_bridge", "optimizer")
#: The values of ``--hardware``.
HARDWARE = ("emulated",)
#: The bridge's reply timeout against the emulated rig, s (the leg's default is 20 ms): the
#: rig is a Python process on cores shared with the other nodes, and a stall of it (50 ms
#: seen on a loaded 2-core machine) is the emulator's, not a motor gone silent; it applies
#: every command at its frame's time when it catches up, and reports its worst lag.
EMULATED_REPLY_TIMEOUT_S = 0.25
#: Wall time the rig gets to load its compiled kernels and serve, s.
RIG_START_TIMEOUT_S = 120.0
#: Wall time a child gets to exit after SIGINT before SIGKILL, s.
STOP_TIMEOUT_S = 5.0
#: Wall time the optimiser gets to end its stream after the simulator stopped, s.
STOP_GRACE_S = 2.0
#: The simulator's topics, which the recorder must have received a message of (the held
#: state it republishes before the kick) before the optimiser starts the kick: a reader
#: matched with a writer may not yet be matched by it, and a volatile writer sends nothing
#: to a reader it has not matched (one bag in 20 lacked the kick's first 5 to 101 periods).
RECEIVE_FIRST = (JOINT_STATES.name, TOE_WRENCH.name, CLOCK.name)
#: The motor bridge's state topics (no /clock on the wall clock), the same way.
RECEIVE_FIRST_HARDWARE = (JOINT_STATES.name, TOE_WRENCH.name)
#: The monitor's output, which it publishes only on change: matched is what can be waited for.
MATCH_FIRST = (EFFORT_COMMANDS.name,)
#: Wall time the simulator and the monitor get to come up and match the recorder, s.
MATCH_TIMEOUT_S = 60.0
#: Wall time the last messages get to reach the recorder after the kick, s.
SETTLE_S = 0.5
_CONFIG = {"sim_node": ("robot.yaml", "sim_node.yaml"), "monitor": ("monitor.yaml",),
           "optimizer": ("robot.yaml", "optimizer_node.yaml"), "motor_bridge": ()}


def _executable(name: str) -> str:
    path = Path(sys.executable).parent / name
    if not path.is_file():
        raise RunError(f"kick run --realtime: executable {name} not found next to "
                       f"{sys.executable} (pip install the package with its extras)")
    return str(path)


def _await_recorder(recorder: Any, executor: Any, children: "_Children", *,
                    receive_first: tuple[str, ...] = RECEIVE_FIRST,
                    actuator: str = "sim_node") -> None:
    """Wait until the recorder has the actuator side's topics (``receive_first``) and is
    matched with the monitor's."""
    from ..nodes.process import spin_once

    deadline = time.perf_counter() + MATCH_TIMEOUT_S
    while True:
        missing = [t for t in receive_first if recorder.counts.get(t, 0) < 1]
        missing += recorder.unmatched(MATCH_FIRST)
        if not missing:
            return
        dead = children.dead()
        if dead:
            name, code = dead[0]
            raise RunError(f"{name} exited with code {code} while starting "
                           f"({children.log_tail(name)})")
        if time.perf_counter() > deadline:
            raise RunError(f"the recorder received nothing from {', '.join(missing)} within "
                           f"{MATCH_TIMEOUT_S:g} s of starting {actuator} and monitor")
        spin_once(executor, 0.02)


def node_command(name: str, override_file: Path) -> list[str]:
    """The command line of one node: its executable, the package's parameter files, then
    ``override_file`` (a ``name: ros__parameters:`` block; the last file wins)."""
    from ..core.design import find_config_file

    files = []
    for base in _CONFIG[name]:
        path = find_config_file(base)
        if path is None:
            raise RunError(f"kick run --realtime: config/{base} not found")
        files.append(str(path))
    args = [_executable(name), "--ros-args"]
    for path in [*files, str(override_file)]:
        args += ["--params-file", path]
    return args


def _write_overrides(folder: Path, name: str, values: dict[str, Any]) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.yaml"
    path.write_text(yaml.safe_dump({name: {"ros__parameters": values}}, sort_keys=False))
    return path


def _plan_source(optimizer_values: dict[str, Any]) -> dict[str, Any] | None:
    """The optimiser's plan source record from its ``/diagnostics`` values."""
    from ..core.plan_source import PlanSource

    path = optimizer_values.get("plan_source_path")
    source = PlanSource.from_json_dict({"kind": optimizer_values.get("plan_source_kind"),
                                        "path": None if path is None else str(path)})
    return None if source is None else source.to_json_dict()


def _number(text: str | None) -> Any:
    if text is None or text == "":
        return None
    try:
        return float(text)
    except ValueError:
        return text


class _Children:
    """The node processes; :meth:`stop` ends every one (SIGINT, then SIGKILL)."""

    def __init__(self, log_dir: Path) -> None:
        self.log_dir = log_dir
        self.procs: dict[str, subprocess.Popen] = {}
        self._logs: list[Any] = []

    def start(self, name: str, cmd: list[str]) -> None:
        self.log_dir.mkdir(parents=True, exist_ok=True)
        log = open(self.log_dir / f"{name}.log", "wb")
        self._logs.append(log)
        # a session of its own: a terminal's Ctrl-C reaches this process only, which then
        # stops the children in order (their exit zeros included)
        self.procs[name] = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT,
                                            stdin=subprocess.DEVNULL, start_new_session=True)

    def dead(self) -> list[tuple[str, int]]:
        return [(n, p.returncode) for n, p in self.procs.items() if p.poll() is not None]

    def log_tail(self, name: str, lines: int = 5) -> str:
        try:
            text = (self.log_dir / f"{name}.log").read_text(errors="replace").splitlines()
        except OSError:
            return ""
        return " | ".join(text[-lines:])

    def stop(self, first: tuple[str, ...] = ()) -> dict[str, int | None]:
        """SIGINT to the children named in ``first`` and a wait for them, then to every
        other child still running; SIGKILL to those still there after STOP_TIMEOUT_S;
        returns the exit codes."""
        for group in ([n for n in first if n in self.procs],
                      [n for n in self.procs if n not in first]):
            for n in group:
                if self.procs[n].poll() is None:
                    try:
                        self.procs[n].send_signal(signal.SIGINT)
                    except ProcessLookupError:
                        pass
            deadline = time.monotonic() + STOP_TIMEOUT_S
            for n in group:
                try:
                    self.procs[n].wait(timeout=max(0.0, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    self.procs[n].kill()
                    self.procs[n].wait()
        for log in self._logs:
            log.close()
        self._logs = []
        return {n: p.returncode for n, p in self.procs.items()}

    def wait_for_log(self, name: str, text: str, timeout_s: float, what: str) -> None:
        """Until ``text`` is in the child's log; RunError if it exits or ``timeout_s``
        passes first."""
        deadline = time.monotonic() + timeout_s
        path = self.log_dir / f"{name}.log"
        while text not in path.read_text(errors="replace"):
            code = self.procs[name].poll()
            if code is not None:
                raise RunError(f"{name} exited with code {code} before {what} "
                               f"({self.log_tail(name)}; log {path})")
            if time.monotonic() > deadline:
                raise RunError(f"{name}: no {what} within {timeout_s:g} s "
                               f"({self.log_tail(name)}; log {path})")
            time.sleep(0.05)


class _Watcher:
    """The last status of each node on /diagnostics, and every monitor fault seen."""

    def __init__(self) -> None:
        self.last: dict[str, dict[str, str]] = {}
        self.faults: list[str] = []

    def on_diagnostics(self, msg: Any) -> None:
        from ..contract import MONITOR_STATUS
        from ..nodes.common import status_values

        for status in msg.status:
            values = status_values(status)
            self.last[status.name] = values
            if status.name == MONITOR_STATUS and values.get("fault_reason"):
                text = values["fault_reason"] + (f": {values['fault_detail']}"
                                                 if values.get("fault_detail") else "")
                if text not in self.faults:
                    self.faults.append(text)

    def get(self, node: str, key: str) -> str:
        return self.last.get(f"kick_ros/{node}", {}).get(key, "")


def run_realtime(out: Path, *, plan_file: str | Path | None, preset: str, case: str, seed: int,
                 control_rate_hz: float, real_time_factor: float, horizon_s: float,
                 use_cache: bool, timeout_s: float, arm_timeout_s: float,
                 hardware: str | None = None, can_latency_ms: float = 0.0,
                 log: Callable[[str], None] = print) -> dict[str, Any]:
    """Run one kick in separate processes (see the module docstring); the summary.

    ``hardware``: None (``sim_node``) or ``"emulated"`` (the emulated rig and the motor
    bridge, every CAN frame ``can_latency_ms`` late); see the module docstring."""
    try:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.parameter import Parameter
        from diagnostic_msgs.msg import DiagnosticArray

        from ..nodes.bag_recorder import BagRecorder
        from ..nodes.bringup import isolate_ros_environment
        from ..contract import DIAGNOSTICS
        from ..nodes.common import qos_profile
        from ..nodes.process import spin_once, start_ros
    except ImportError as exc:
        raise RunError(f"kick run --realtime needs the ROS 2 wheels and the bag writer "
                       f"({exc}); pip install 'kick_ros[ros,bag]'") from None
    from .run import PLAN_FILE, SUMMARY_FILE, check_out, summarise, write_summary

    if real_time_factor <= 0.0:
        raise RunError("--realtime: --real-time-factor must be > 0 (0 is lockstep)")
    if hardware is not None and hardware not in HARDWARE:
        raise RunError(f"--hardware: expected one of {', '.join(HARDWARE)}, got {hardware!r}")
    if hardware is not None and real_time_factor != 1.0:
        raise RunError("--real-time-factor: hardware runs on the wall clock (R = 1)")
    if not (can_latency_ms >= 0.0 and can_latency_ms < 1e3):
        raise RunError(f"--can-latency-ms: must be in [0, 1000), got {can_latency_ms!r}")
    out = Path(out)
    check_out(out)
    env = isolate_ros_environment()
    out.mkdir(parents=True, exist_ok=True)
    bag_path = out / out.resolve().name
    params_dir, log_dir = out / "params", out / "logs"
    rtf = float(real_time_factor)
    optimizer: dict[str, Any] = {
        "use_sim_time": True, "execution": "timed", "output_file": str(out / PLAN_FILE),
        "control_rate_hz": float(control_rate_hz), "use_cache": bool(use_cache),
        "arm_timeout_s": float(arm_timeout_s)}
    if plan_file is not None:
        optimizer["plan_file"] = str(Path(plan_file).resolve())
    else:
        optimizer.update(preset=preset, case=case, seed=int(seed))
    overrides = {
        "monitor": {"use_sim_time": True, "hold_time_scale": rtf},
        "sim_node": {"real_time_factor": rtf, "publish_rate_hz": float(control_rate_hz),
                     "stop_time_s": float(horizon_s), "hold_until_command": True},
        "optimizer": optimizer,
    }
    nodes = (NODES if hardware is None else
             HARDWARE_NODES_PLAN_GIVEN if plan_file is not None else HARDWARE_NODES)
    rig_plan = out / PLAN_FILE if plan_file is None else Path(plan_file).resolve()
    channel: Path | None = None
    seen_through: dict[str, Any] | None = None  # None: the detector's, for simulated states
    if hardware is not None:
        from ..hardware.emulated import EMULATED_INTERFACE, new_bus_channel, remove_bus_channel

        channel = new_bus_channel()
        optimizer["use_sim_time"] = False
        # it follows the plan's time from its execute reply, the plan starts the lead later:
        # its tail covers the lead, so that it disarms (zeros) after the plan's end
        monitor_timed, optimizer_timed = timed_execution()
        optimizer.update(optimizer_timed)
        # the rig and the bridge start after the plan is written: the optimiser waits
        optimizer["arm_timeout_s"] = float(arm_timeout_s) + RIG_START_TIMEOUT_S
        from ..hardware.motors import default_motors_file, load_motors
        from ..hardware.resolution import monitor_parameters

        # the monitor sees the leg through the replies' 12-bit rates, not the exact state
        seen_through = monitor_parameters(load_motors(default_motors_file()))
        overrides["monitor"] = {"use_sim_time": False, **monitor_timed, **seen_through}
        overrides["motor_bridge"] = {"can_interface": EMULATED_INTERFACE,
                                     "can_channel": str(channel),
                                     "control_rate_hz": float(control_rate_hz),
                                     "reply_timeout_s": EMULATED_REPLY_TIMEOUT_S}
    mode = ("realtime" if hardware is None else
            f"--hardware {hardware}, CAN latency {can_latency_ms:g} ms, CAN bus {channel}")
    log(f"kick run {mode}: {out} (R {rtf:g}, ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']}, "
        f"ROS_AUTOMATIC_DISCOVERY_RANGE={env['ROS_AUTOMATIC_DISCOVERY_RANGE']})")
    commands = {n: node_command(n, _write_overrides(params_dir, n, overrides[n]))
                for n in nodes if n in overrides}
    if hardware is not None:
        commands["emulated_rig"] = [
            _executable("emulated_rig"), "--plan", str(rig_plan), "--interface",
            EMULATED_INTERFACE, "--channel", str(channel), "--can-latency-ms", f"{can_latency_ms!r}",
            "--summary", str(out / RIG_SUMMARY_FILE), "--horizon", f"{horizon_s + 0.1!r}",
            "--sensor-rate-hz", f"{float(control_rate_hz)!r}"]
    stop_first = ("motor_bridge",) if hardware is not None else ()
    context = rclpy.Context()
    ros = start_ros(["kick_run"], context=context)
    children = _Children(log_dir)
    watcher = _Watcher()
    recorder = node = executor = None
    t_wall = time.perf_counter()
    interrupted = False
    try:
        node = Node("kick_run", context=context,
                    parameter_overrides=[Parameter("use_sim_time", value=hardware is None)])
        node.create_subscription(DiagnosticArray, DIAGNOSTICS.name, watcher.on_diagnostics,
                                 qos_profile(DIAGNOSTICS))
        recorder = BagRecorder(node, bag_path)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        for name in nodes:
            if name == "optimizer" and hardware is None:  # the simulator's state recorded
                _await_recorder(recorder, executor, children)
            elif name == "optimizer" and plan_file is not None:   # the bridge's, the same
                _await_recorder(recorder, executor, children,
                                receive_first=RECEIVE_FIRST_HARDWARE, actuator="motor_bridge")
            if name == "emulated_rig" and plan_file is None:  # its posture is the plan's
                children.wait_for_log("optimizer", "plan written to", timeout_s,
                                      "the plan")
            if name == "motor_bridge":  # its activation needs every motor to answer
                children.wait_for_log("emulated_rig", "serving", RIG_START_TIMEOUT_S,
                                      "CAN bus served")
            children.start(name, commands[name])
        t_kick = time.perf_counter()
        deadline = t_kick + timeout_s
        stopped_at: float | None = None
        while True:
            spin_once(executor, 0.02)
            dead = children.dead()
            if dead:
                name, code = dead[0]
                raise RunError(f"{name} exited with code {code} during the kick "
                               f"({children.log_tail(name)}; log {log_dir / (name + '.log')})")
            stream = watcher.get("optimizer", "stream")
            if hardware is not None:
                mode = _bridge_mode(watcher)
            else:
                mode = watcher.get("sim_node", "mode")
            if stream == "aborted" and watcher.get("optimizer", "stream_start_s") == "":
                raise RunError(f"the monitor did not execute the plan (its last reply: "
                               f"{watcher.get('optimizer', 'last_arm_reply') or 'none'})")
            if mode == "stopped" and stopped_at is None:
                stopped_at = time.perf_counter()
            if stream in ("done", "aborted") and mode in ("stopped", "held"):
                break
            # the optimiser follows the clock from its arm reply, which may come a few
            # periods into the plan: its stream may then end after the simulator stopped
            if stopped_at is not None and stream == "streaming" and \
                    time.perf_counter() - stopped_at > STOP_GRACE_S:
                break
            if time.perf_counter() > deadline:
                where = (f"bridge {mode or '?'}" if hardware is not None else
                         f"sim {mode or '?'} at {watcher.get('sim_node', 'sim_time_s') or '?'} s")
                raise RunError(f"the kick did not finish within {timeout_s:g} s of wall time "
                               f"(stream {stream or '?'}, {where})")
        t_done = time.perf_counter()
        settle = time.perf_counter() + SETTLE_S
        while time.perf_counter() < settle:
            spin_once(executor, 0.02)
    except KeyboardInterrupt:
        interrupted = True
        raise
    finally:
        codes = children.stop(first=stop_first)
        if recorder is not None:
            recorder.close()
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
        if node is not None:
            node.destroy_node()
        ros.close()
        if channel is not None:
            remove_bus_channel(channel)
        if interrupted:
            log(f"interrupted: children stopped ({codes}); bag kept in {bag_path}")
    parts = _parts(out, watcher, codes, control_rate_hz=control_rate_hz, horizon_s=horizon_s,
                   actuator="sim_node" if hardware is None else "motor_bridge")
    summary = summarise(out, bag_path, parts, wall_kick_s=t_done - t_kick,
                        wall_total_s=time.perf_counter() - t_wall, env=env,
                        control_rate_hz=control_rate_hz, real_time_factor=rtf,
                        seen_through=seen_through)
    summary["faults"] = list(dict.fromkeys(summary["faults"] + _actuator_faults(parts["sim"])))
    if hardware is None:
        summary["mode"] = "realtime (separate processes, timed execution)"
        summary["applied"] = applied_against_plan(bag_path, out / PLAN_FILE,
                                                  rate_hz=control_rate_hz)
    else:
        _add_hardware(summary, out, parts["sim"], hardware=hardware,
                      can_latency_ms=can_latency_ms, control_rate_hz=control_rate_hz)
    write_summary(out / SUMMARY_FILE, summary)
    return summary


#: The emulated rig's own summary in the run folder.
RIG_SUMMARY_FILE = "rig_summary.json"


def _bridge_mode(watcher: _Watcher) -> str:
    """The bridge's part of the end condition, in sim_node's words: ``stopped`` once it has
    loaded the timed plan and is no longer executing it (done, cancelled, or released by
    the monitor's zeros at its end), or it has faulted."""
    if watcher.get("motor_bridge", "state") == "FAULT":
        return "stopped"
    state = watcher.get("motor_bridge", "timed_state")
    loaded = (_number(watcher.get("motor_bridge", "timed_loaded")) or 0) >= 1
    return "stopped" if loaded and state not in ("waiting", "running") else state


def _add_hardware(summary: dict[str, Any], out: Path, bridge: dict[str, Any], *,
                  hardware: str, can_latency_ms: float, control_rate_hz: float) -> None:
    """The rig's truth, its counters and the drivers' applied torques, in the summary."""
    import json

    from ..core.plan import load_plan
    from ..hardware.applied import applied_at_rig
    from ..hardware.motors import default_motors_file, load_motors

    try:
        rig = json.loads((out / RIG_SUMMARY_FILE).read_text())
    except (OSError, ValueError):
        rig = {}
    applied_rows = rig.pop("applied_torques", [])
    v_rig = rig.get("takeoff_velocity")
    predicted = summary["predicted_velocity"]
    summary["mode"] = (f"hardware {hardware} (emulated rig, motor_bridge, monitor, optimizer "
                       "as separate processes, timed execution)")
    summary["realised_velocity_rig"] = v_rig
    summary["relative_difference_rig"] = (None if v_rig is None or not predicted
                                          else v_rig / predicted - 1.0)
    summary["realised_takeoff_time_rig"] = rig.get("takeoff_time")
    # the bag's stamps are the node clock's (wall time, no /clock): kick time from the
    # plan's start at the bridge, as the rig and the prediction count it
    start = _timed_plan_start_s(Path(summary["bag"]) if summary.get("bag") else None)
    if summary.get("realised_takeoff_time") is not None and start is not None:
        summary["realised_takeoff_time_node_clock_s"] = summary["realised_takeoff_time"]
        summary["realised_takeoff_time"] = summary["realised_takeoff_time"] - float(start)
    summary["can_latency_ms"] = can_latency_ms
    summary["bridge"] = bridge
    summary["rig"] = rig
    if bridge.get("fault_reason"):
        summary["faults"] = list(dict.fromkeys(
            summary["faults"] + [f"motor_bridge: {bridge['fault_reason']}: "
                                 f"{bridge.get('fault_detail', '')}"]))
    if not rig:
        summary["faults"].append(f"emulated_rig: no summary ({out / RIG_SUMMARY_FILE})")
    summary["applied"] = applied_at_rig(applied_rows, load_plan(out / "plan.yaml"),
                                        load_motors(default_motors_file()),
                                        rate_hz=control_rate_hz)


def _timed_plan_start_s(bag: Path | None) -> float | None:
    """The start of the timed plan the monitor sent (its header stamp, node clock, s)."""
    if bag is None:
        return None
    from ..bag import BagError, read_bag
    from ..contract import TIMED_TRAJECTORY
    from ..nodes.messages import stamp_ns

    try:
        for m in read_bag(bag, topics=[TIMED_TRAJECTORY.name]):
            if m.message.points:
                return stamp_ns(m.message.header.stamp) * 1e-9
    except BagError:
        return None
    return None


def _actuator_faults(sim: dict[str, Any]) -> list[str]:
    """The simulator's own stops, which are faults of the kick too."""
    faults = []
    if sim.get("timed_cancel_reason"):
        faults.append(f"actuator: timed plan cancelled: {sim['timed_cancel_reason']}")
    if (sim.get("command_timeouts") or 0) > 0:
        faults.append(f"actuator: {int(sim['command_timeouts'])} command timeout(s)")
    return faults


def _parts(out: Path, watcher: _Watcher, codes: dict[str, int | None], *,
           control_rate_hz: float, horizon_s: float,
           actuator: str = "sim_node") -> dict[str, dict[str, Any]]:
    """The optimiser's part (predictions from the plan that ran, with the core, as the node
    computes them; stream facts from its diagnostics), the monitor's and the simulator's
    (their last diagnostics)."""
    from ..core.plan import load_plan
    from ..core.simulate import simulate
    from ..core.zoh import period_mean_torques, simulate_zoh, stream_J

    def diag(node: str) -> dict[str, Any]:
        return {k: _number(v) for k, v in watcher.last.get(f"kick_ros/{node}", {}).items()}

    plan_path = out / "plan.yaml"
    if not plan_path.is_file():
        raise RunError(f"the optimiser wrote no plan ({plan_path})")
    plan = load_plan(plan_path)
    exact = simulate(plan)
    zoh = simulate_zoh(plan, rate_hz=control_rate_hz, horizon=max(0.2, plan.t_f + 0.05))
    o = diag("optimizer")
    n = max(1, int(round(horizon_s * control_rate_hz)))
    optimizer = {
        "plan_source": _plan_source(o), "predicted_velocity": exact.takeoff_velocity,
        "predicted_takeoff_time": exact.takeoff_time, "plan_J": plan.J,
        "predicted_zoh_velocity": zoh.takeoff_velocity,
        "predicted_zoh_takeoff_time": None if zoh.takeoff is None else zoh.takeoff.takeoff_time,
        "stream_J": stream_J(period_mean_torques(plan, control_rate_hz, n), control_rate_hz),
        "stream": o.get("stream"), "execution": o.get("execution"),
        "stream_start_s": o.get("stream_start_s"), "arm_attempts": o.get("arm_attempts"),
        "last_arm_reply": o.get("last_arm_reply"), "exit_code": codes.get("optimizer")}
    m = diag("monitor")
    monitor = {"state": m.get("state"), "J_applied": m.get("budget_used_n2m2s"),
               "J_applied_feedback": m.get("applied_feedback_n2m2s"),
               "budget": m.get("budget_n2m2s"), "faults": list(watcher.faults),
               "realised_velocity": m.get("takeoff_realised_mps"),
               "takeoff_time": m.get("takeoff_time_s"), "timed": m.get("timed"),
               "heartbeats_sent": m.get("heartbeats_sent"),
               "commands_forwarded": m.get("commands_forwarded"),
               "exit_code": codes.get("monitor")}
    sim = diag(actuator)
    sim["exit_code"] = codes.get(actuator)
    return {"optimizer": optimizer, "monitor": monitor, "sim": sim}


def applied_against_plan(bag: Path, plan_file: Path, *, rate_hz: float,
                         tolerance_nm: float = 1e-9) -> dict[str, Any]:
    """The torque applied in each period (the efforts of ``/joint_states`` in the bag: the
    torque over the period that ends at the stamp) against the plan's held command for that
    period: how many periods got theirs, how many a neighbour's (applied late or early by
    one period or more) or none (missing), and the largest difference, N m."""
    import numpy as np

    from ..bag import read_bag
    from ..core.plan import load_plan
    from ..core.zoh import period_mean_torques, stream_periods
    from ..contract import JOINT_STATES, PLAN_JOINTS
    from ..nodes.messages import stamp_ns

    plan = load_plan(plan_file)
    n = stream_periods(plan, rate_hz)
    want = period_mean_torques(plan, rate_hz, n + 2)
    got: dict[int, np.ndarray] = {}
    for _topic, _type, _t, msg in read_bag(bag, topics=[JOINT_STATES.name]):
        k = int(round(stamp_ns(msg.header.stamp) * 1e-9 * rate_hz)) - 1   # period k ends at k+1
        if 0 <= k < n + 2:
            names = list(msg.name)
            got[k] = np.array([msg.effort[names.index(j)] for j in PLAN_JOINTS])
    on_time = missing = shifted = 0
    worst = 0.0
    for k in range(n + 1):                     # every torque period, and the first zero one
        if k not in got:
            missing += 1
            continue
        err = float(np.max(np.abs(got[k] - want[k])))
        worst = max(worst, err)
        if err <= tolerance_nm:
            on_time += 1
        elif any(k + d in range(n + 2) and np.max(np.abs(got[k] - want[k + d])) <= tolerance_nm
                 for d in (-2, -1, 1, 2)):
            shifted += 1
        else:
            missing += 1
    return {"periods": n + 1, "on_time": on_time, "late_or_early": shifted,
            "missing_or_wrong": missing, "max_error_nm": worst}
