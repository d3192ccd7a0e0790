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

Children: their output goes to ``DIR/logs/<node>.log``; on success, failure or Ctrl-C each
gets SIGINT (its entry point then sends its last zeros and shuts down), then SIGKILL after
:data:`STOP_TIMEOUT_S`. None outlives this process's ``run_realtime``.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Callable

import yaml

from ..core.errors import RunError

__all__ = ["NODES", "STOP_TIMEOUT_S", "node_command", "run_realtime"]

#: The executables, in start order (the monitor first: the others need it).
NODES = ("monitor", "sim_node", "optimizer")
#: Wall time a child gets to exit after SIGINT before SIGKILL, s.
STOP_TIMEOUT_S = 5.0
#: Wall time the optimiser gets to end its stream after the simulator stopped, s.
STOP_GRACE_S = 2.0
#: Wall time the last messages get to reach the recorder after the kick, s.
SETTLE_S = 0.5
_CONFIG = {"sim_node": ("robot.yaml", "sim_node.yaml"), "monitor": ("monitor.yaml",),
           "optimizer": ("robot.yaml", "optimizer_node.yaml")}


def _executable(name: str) -> str:
    path = Path(sys.executable).parent / name
    if not path.is_file():
        raise RunError(f"kick run --realtime: executable {name} not found next to "
                       f"{sys.executable} (pip install the package with its extras)")
    return str(path)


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

    def stop(self) -> dict[str, int | None]:
        """SIGINT to every child still running, SIGKILL to those still there after
        STOP_TIMEOUT_S; returns the exit codes."""
        for p in self.procs.values():
            if p.poll() is None:
                try:
                    p.send_signal(signal.SIGINT)
                except ProcessLookupError:
                    pass
        deadline = time.monotonic() + STOP_TIMEOUT_S
        for p in self.procs.values():
            try:
                p.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        for log in self._logs:
            log.close()
        return {n: p.returncode for n, p in self.procs.items()}


class _Watcher:
    """The last status of each node on /diagnostics, and every monitor fault seen."""

    def __init__(self) -> None:
        self.last: dict[str, dict[str, str]] = {}
        self.faults: list[str] = []

    def on_diagnostics(self, msg: Any) -> None:
        from ..nodes.common import status_values

        for status in msg.status:
            values = status_values(status)
            self.last[status.name] = values
            if status.name == "kick_ros/monitor" and values.get("fault_reason"):
                text = values["fault_reason"] + (f": {values['fault_detail']}"
                                                 if values.get("fault_detail") else "")
                if text not in self.faults:
                    self.faults.append(text)

    def get(self, node: str, key: str) -> str:
        return self.last.get(f"kick_ros/{node}", {}).get(key, "")


def run_realtime(out: Path, *, plan_file: str | Path | None, preset: str, case: str, seed: int,
                 control_rate_hz: float, real_time_factor: float, horizon_s: float,
                 use_cache: bool, timeout_s: float, arm_timeout_s: float,
                 log: Callable[[str], None] = print) -> dict[str, Any]:
    """Run one kick in separate processes (see the module docstring); the summary."""
    try:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.parameter import Parameter
        from rclpy.signals import SignalHandlerOptions
        from diagnostic_msgs.msg import DiagnosticArray

        from ..nodes.bag_recorder import BagRecorder
        from ..nodes.bringup import isolate_ros_environment
        from ..nodes.common import DIAGNOSTICS_QOS
        from ..nodes.transport import prefer_udp
    except ImportError as exc:
        raise RunError(f"kick run --realtime needs the ROS 2 wheels and the bag writer "
                       f"({exc}); pip install 'kick_ros[ros,bag]'") from None
    from .run import PLAN_FILE, SUMMARY_FILE, check_out, summarise, write_summary

    if real_time_factor <= 0.0:
        raise RunError("--realtime: --real-time-factor must be > 0 (0 is lockstep)")
    out = Path(out)
    check_out(out)
    env = isolate_ros_environment()
    prefer_udp()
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
    log(f"kick run --realtime: {out} (R {rtf:g}, ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']}, "
        f"ROS_AUTOMATIC_DISCOVERY_RANGE={env['ROS_AUTOMATIC_DISCOVERY_RANGE']})")
    commands = {n: node_command(n, _write_overrides(params_dir, n, overrides[n]))
                for n in NODES}
    context = rclpy.Context()
    rclpy.init(args=["kick_run"], context=context, signal_handler_options=SignalHandlerOptions.NO)
    children = _Children(log_dir)
    watcher = _Watcher()
    recorder = node = executor = None
    t_wall = time.perf_counter()
    interrupted = False
    try:
        node = Node("kick_run", context=context,
                    parameter_overrides=[Parameter("use_sim_time", value=True)])
        node.create_subscription(DiagnosticArray, "/diagnostics", watcher.on_diagnostics,
                                 DIAGNOSTICS_QOS)
        recorder = BagRecorder(node, bag_path)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        for name in NODES:
            children.start(name, commands[name])
        t_kick = time.perf_counter()
        deadline = t_kick + timeout_s
        stopped_at: float | None = None
        while True:
            executor.spin_once(timeout_sec=0.02)
            dead = children.dead()
            if dead:
                name, code = dead[0]
                raise RunError(f"{name} exited with code {code} during the kick "
                               f"({children.log_tail(name)}; log {log_dir / (name + '.log')})")
            stream = watcher.get("optimizer", "stream")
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
                raise RunError(f"the kick did not finish within {timeout_s:g} s of wall time "
                               f"(stream {stream or '?'}, sim {mode or '?'} at "
                               f"{watcher.get('sim_node', 'sim_time_s') or '?'} s)")
        t_done = time.perf_counter()
        settle = time.perf_counter() + SETTLE_S
        while time.perf_counter() < settle:
            executor.spin_once(timeout_sec=0.02)
    except KeyboardInterrupt:
        interrupted = True
        raise
    finally:
        codes = children.stop()
        if recorder is not None:
            recorder.close()
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown(context=context)
        if interrupted:
            log(f"interrupted: children stopped ({codes}); bag kept in {bag_path}")
    parts = _parts(out, watcher, codes, control_rate_hz=control_rate_hz, horizon_s=horizon_s)
    summary = summarise(out, bag_path, parts, wall_kick_s=t_done - t_kick,
                        wall_total_s=time.perf_counter() - t_wall, env=env,
                        control_rate_hz=control_rate_hz, real_time_factor=rtf)
    summary["faults"] = list(dict.fromkeys(summary["faults"] + _actuator_faults(parts["sim"])))
    summary["mode"] = "realtime (separate processes, timed execution)"
    summary["applied"] = applied_against_plan(bag_path, out / PLAN_FILE,
                                              rate_hz=control_rate_hz)
    write_summary(out / SUMMARY_FILE, summary)
    return summary


def _actuator_faults(sim: dict[str, Any]) -> list[str]:
    """The simulator's own stops, which are faults of the kick too."""
    faults = []
    if sim.get("timed_cancel_reason"):
        faults.append(f"actuator: timed plan cancelled: {sim['timed_cancel_reason']}")
    if (sim.get("command_timeouts") or 0) > 0:
        faults.append(f"actuator: {int(sim['command_timeouts'])} command timeout(s)")
    return faults


def _parts(out: Path, watcher: _Watcher, codes: dict[str, int | None], *,
           control_rate_hz: float, horizon_s: float) -> dict[str, dict[str, Any]]:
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
    sim = diag("sim_node")
    sim["exit_code"] = codes.get("sim_node")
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
    from ..nodes.messages import PLAN_JOINTS, stamp_ns

    plan = load_plan(plan_file)
    n = stream_periods(plan, rate_hz)
    want = period_mean_torques(plan, rate_hz, n + 2)
    got: dict[int, np.ndarray] = {}
    for _topic, _type, _t, msg in read_bag(bag, topics=["/joint_states"]):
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
