"""``optimizer``: finds (or loads) a kick plan, publishes it, streams its torques.

1. At start-up (in the constructor, before spinning) the plan comes from ``plan_file``, or
   from the result cache keyed by its settings, or from a fresh run of the paper's DE
   (:func:`kick_ros.core.optimize_run.run_optimize`, one log line per generation); it is
   written to ``output_file`` (and to the cache).
2. It publishes ``/kick/plan`` (transient local): points at ``plan_rate_hz`` with the
   simulator's predicted joint angles and rates and the planned torques, point 0 the
   initial posture (:func:`kick_ros.nodes.messages.plan_to_trajectory_msg`).
3. Arming (chosen design): with ``arm_monitor`` the node itself calls ``/monitor/arm``
   (retrying every ``arm_retry_period_s`` while the monitor refuses, e.g. before the plan
   or the posture reached it) and starts streaming on the successful reply; without it,
   it starts when the monitor's ``/diagnostics`` status reports ``state: ARMED`` (an
   operator armed it). A monitor that reports FAULT while streaming aborts the stream.
4. It streams one command per control period on ``/kick/torque_request``: the mean of the
   plan's torque over the period (:mod:`kick_ros.core.zoh`), from the arming instant, on
   the node clock. Under ``use_sim_time`` it answers every ``/clock`` tick at once (so a
   lockstep simulator gets each period's command before it integrates that period);
   otherwise a timer at ``control_rate_hz`` drives it. After the plan's last period and
   ``stream_tail_s`` of zeros (or after ``stream_duration_s``) it calls ``/monitor/disarm``.

With ``execution: timed`` the node streams nothing: it publishes the same per-period
commands in advance as one held-effort ``JointTrajectory`` on ``/kick/trajectory_request``
(transient local) and calls ``/monitor/execute``, which approves it and hands it to the
actuators, who apply it by their own clock; the node still follows the clock to disarm at
the end.

Publishes ``/diagnostics`` status ``kick_ros/optimizer`` (plan source, predicted take-off
velocity and time, J of the plan and of the stream, stream state). Parameters:
:data:`PARAMS` (config/optimizer_node.yaml); docs/nodes.md.
"""
from __future__ import annotations

import math
import os
import sys
import time
from pathlib import Path
from typing import Any, Sequence

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from ..contract import (CLOCK, DIAGNOSTICS, MONITOR_ARM, MONITOR_DISARM, MONITOR_EXECUTE,
                        MONITOR_STATUS, OPTIMIZER_NODE, OPTIMIZER_STATUS, PLAN, TORQUE_REQUEST,
                        TRAJECTORY_REQUEST)
from ..core.errors import KickError, ParameterError
from ..core.params import RobotParams
from ..core.plan import KickPlan, load_plan, save_plan
from ..core.plan_source import PlanSource
from .common import (ParamSpec, ThrottledLog, declare_parameters, diagnostic_array,
                     diagnostic_status, qos_profile, read_parameters, run_node, status_values,
                     steady_clock)
from .messages import command_msg, held_trajectory_msg, plan_to_trajectory_msg, stamp_ns
from .robot_params import ROBOT_PREFIX, robot_params_for
from ..streaming.torque_stream import StreamState, TorqueStream

__all__ = ["OptimizerNode", "PARAMS", "default_cache_dir", "main"]


PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec("case", "impact", "the paper's case: impact (Case 1) or push (Case 2)",
              choices=("impact", "push")),
    ParamSpec("preset", "quick", "optimiser preset (config/optimizer.yaml: quick, paper)"),
    ParamSpec("presets_file", "", "optimiser presets YAML; empty = the package's "
              "config/optimizer.yaml (else the built-in presets)"),
    ParamSpec("seed", 1, "seed of the DE's random generator", "", (0, 2**31 - 1)),
    ParamSpec("workers", 0, "simulator threads for the DE; 0 = all cores", "", (0, 1024)),
    ParamSpec("plan_file", "", "plan to run (model.md format); empty = optimise (or use the "
              "cache)"),
    ParamSpec("use_cache", True, "reuse a finished run with the same case, settings, seed and "
              "robot from cache_dir, and store fresh runs there"),
    ParamSpec("cache_dir", "", "result cache folder; empty = $XDG_CACHE_HOME/kick_ros/optimizer "
              "(~/.cache/kick_ros/optimizer)"),
    ParamSpec("output_file", "", "also write the plan here (YAML or .json); empty = cache only"),
    ParamSpec("control_rate_hz", 1000.0, "torque commands per second on the node clock",
              "Hz", (1.0, 100000.0)),
    ParamSpec("plan_rate_hz", 1000.0, f"points per second of {PLAN.name}", "Hz",
              (1.0, 100000.0)),
    ParamSpec("execution", "stream", f"stream = one {TORQUE_REQUEST.name} per control period "
              "(the ros2_control drop-in, lockstep); timed = the whole plan in advance on "
              f"{TRAJECTORY_REQUEST.name} and {MONITOR_EXECUTE.name}: the actuators apply it "
              "by their own clock (real time)", choices=("stream", "timed")),
    ParamSpec("arm_monitor", True, f"call {MONITOR_ARM.name} and stream on success; false = "
              "stream when the monitor's diagnostics report ARMED"),
    ParamSpec("arm_retry_period_s", 0.2, "wall time between arm attempts while the monitor "
              "refuses", "s", (0.01, 60.0)),
    ParamSpec("arm_timeout_s", 60.0, "give up arming after this wall time", "s",
              (0.1, 86400.0)),
    ParamSpec("stream_tail_s", 0.01, "zero commands streamed after the plan's torque ends, "
              "before disarming", "s", (0.0, 10.0)),
    ParamSpec("stream_duration_s", 0.0, "length of the whole stream from arming (zeros after "
              "the plan's torque); 0 = the plan's t_f + stream_tail_s. kick run streams over "
              "its whole horizon so that a lockstep simulator gets one command per period "
              "throughout", "s", (0.0, 3600.0)),
    ParamSpec("disarm_when_done", True, f"call {MONITOR_DISARM.name} when the stream has ended"),
    ParamSpec("diagnostics_rate_hz", 1.0, f"wall rate of {DIAGNOSTICS.name} (also sent on every "
              "state change)", "Hz", (0.1, 100.0)),
    ParamSpec("robot_file", "", "robot parameter YAML (config/robot.yaml format); empty = the "
              "paper's leg"),
)
_PRESET_PREFIX = "presets."
#: ``/clock`` for the stream: keep only the newest tick, so that a node that falls behind
#: acts on the current time (and counts the periods in between as skipped) instead of
#: working through stale ticks; in lockstep only one tick is ever outstanding.
CLOCK_QOS = qos_profile(CLOCK, depth=1)


def default_cache_dir() -> Path:
    """``$XDG_CACHE_HOME/kick_ros/optimizer`` (``~/.cache/kick_ros/optimizer``)."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "kick_ros" / "optimizer"


class OptimizerNode(Node):
    """The optimiser node (see the module docstring).

    Raises ParameterError (after destroying itself) on a bad parameter, and KickError when
    no plan can be had.

    Args:
        plan: use this plan (overrides ``plan_file`` and the DE; for tests and ``kick run``).
        **node_kwargs: passed to ``rclpy.node.Node``.
    """

    def __init__(self, *, plan: KickPlan | None = None, **node_kwargs: Any) -> None:
        super().__init__(OPTIMIZER_NODE, **node_kwargs)
        overrides = getattr(self, "_parameter_overrides", {}) or {}
        preset_specs = tuple(
            ParamSpec(name, overrides[name].value, "optimiser preset setting "
                      "(config/optimizer.yaml form)")
            for name in sorted(overrides) if name.startswith(_PRESET_PREFIX))
        try:
            errors = declare_parameters(self, PARAMS + preset_specs,
                                        ignore_prefixes=(ROBOT_PREFIX,))
            if errors:
                for err in errors[1:]:
                    self.get_logger().error(err)
                raise ParameterError(errors[0])
            self.values = read_parameters(self, PARAMS)
            self.preset_overrides = read_parameters(self, preset_specs)
            self.presets = self._load_presets()
            self.params: RobotParams = robot_params_for(self, self.values["robot_file"])
            self.plan, self.plan_source = self._obtain_plan(plan)
            self._prepare()
        except KickError:
            self.destroy_node()
            raise
        self._throttle = ThrottledLog(self.get_logger())
        self.stream_state_changed = 0
        self.arm_attempts = 0
        self.last_arm_reply = ""
        self.monitor_state = ""
        self._arm_pending = False
        self._arm_started = time.monotonic()
        self._last_clock_ns: int | None = None
        self._plan_pub = self.create_publisher(JointTrajectory, PLAN.name, qos_profile(PLAN))
        self._cmd_pub = self.create_publisher(Float64MultiArray, TORQUE_REQUEST.name,
                                              qos_profile(TORQUE_REQUEST))
        self._diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS.name,
                                               qos_profile(DIAGNOSTICS))
        self.timed = self.values["execution"] == "timed"
        self._arm_service = MONITOR_EXECUTE.name if self.timed else MONITOR_ARM.name
        self._arm_client = self.create_client(Trigger, self._arm_service)
        self._disarm_client = self.create_client(Trigger, MONITOR_DISARM.name)
        self.create_subscription(DiagnosticArray, DIAGNOSTICS.name, self._on_diagnostics,
                                 qos_profile(DIAGNOSTICS))
        wall = steady_clock()
        self._arm_timer = self.create_timer(self.values["arm_retry_period_s"], self._try_arm,
                                            clock=wall)
        self.create_timer(1.0 / self.values["diagnostics_rate_hz"], self.publish_diagnostics,
                          clock=wall)
        if self.get_parameter("use_sim_time").value:
            self.create_subscription(Clock, CLOCK.name, self._on_clock, CLOCK_QOS)
        else:
            self.create_timer(1.0 / self.values["control_rate_hz"], self._on_timer)
        self._plan_pub.publish(self.plan_msg)
        if self.timed:
            self._traj_pub = self.create_publisher(JointTrajectory, TRAJECTORY_REQUEST.name,
                                                   qos_profile(TRAJECTORY_REQUEST))
            self._traj_pub.publish(self.trajectory_request_msg())
        self.get_logger().info(
            f"{PLAN.name}: published {len(self.plan_msg.points)} points over "
            f"{self.plan_duration_s:.4f} s; predicted take-off "
            + (f"{self.prediction.takeoff_velocity:.6f} m/s at {self.prediction.takeoff_time:.6f}"
               " s" if self.prediction.takeoff else "none")
            + f" (held at {self.values['control_rate_hz']:g} Hz: "
            + (f"{self.zoh.takeoff_velocity:.6f} m/s" if self.zoh.takeoff else "none")
            + f"); J plan {self.plan.J:.6g}, stream {self.stream_J:.6g} N^2 m^2 s")
        self.publish_diagnostics()

    # ------------------------------------------------------------------ the plan
    def _obtain_plan(self, plan: KickPlan | None) -> tuple[KickPlan, PlanSource]:
        v = self.values
        if plan is not None:
            source = PlanSource.given()
        elif v["plan_file"]:
            try:
                plan = load_plan(v["plan_file"])
            except KickError as exc:  # the same kind of error, naming the parameter
                raise type(exc)(f"parameter plan_file: {exc}") from None
            source = PlanSource.file(v["plan_file"])
        else:
            plan, source = self._optimise()
        if v["output_file"]:
            path = save_plan(plan, v["output_file"])
            self.get_logger().info(f"plan written to {path}")
        return plan, source

    def _load_presets(self) -> dict[str, Any]:
        """The presets of ``presets_file`` (read at start-up even when a plan is given: a
        bad file is a bad parameter either way), else of the package's file."""
        from ..core.design import find_config_file, load_presets

        if not self.values["presets_file"]:
            return load_presets(find_config_file("optimizer.yaml"))
        try:
            return load_presets(self.values["presets_file"])
        except KickError as exc:  # the same kind of error, naming the parameter
            raise type(exc)(f"parameter presets_file: {exc}") from None

    def _settings(self) -> Any:
        from ..core.design import settings_from_mapping

        v = self.values
        presets = dict(self.presets)
        changes: dict[str, dict[str, Any]] = {}
        for name, value in self.preset_overrides.items():
            parts = name[len(_PRESET_PREFIX):].split(".")
            if len(parts) != 2:
                raise ParameterError(f"parameter {name}: expected presets.<preset>.<setting>")
            changes.setdefault(parts[0], {})[parts[1]] = (tuple(value) if isinstance(value, list)
                                                         else value)
        for preset, fields in changes.items():
            presets[preset] = settings_from_mapping(fields, name=preset,
                                                    base=presets.get(preset))
        if v["preset"] not in presets:
            raise ParameterError(f"parameter preset: unknown preset {v['preset']!r} "
                                 f"(available: {', '.join(sorted(presets))})")
        return presets[v["preset"]]

    def _optimise(self) -> tuple[KickPlan, PlanSource]:
        from ..core.optimize_run import run_optimize
        from ..core.result_cache import ResultCache, cache_key

        v = self.values
        settings = self._settings()
        workers = v["workers"] or None
        log = self.get_logger()

        def progress(info: Any) -> None:
            log.info(f"DE {v['case']} generation {info.generation}/{info.generations}: best "
                     f"{info.best_velocity:.6f} m/s, J {info.best_J:.6g}, feasible "
                     f"{100 * info.feasible_fraction:.0f} %, beta {info.beta:.4g}, "
                     f"{info.n_simulated} kicks")

        log.info(f"optimising: case {v['case']}, preset {settings.name} "
                 f"(N {settings.population_size}, L {settings.generations}), seed {v['seed']}")
        t0 = time.perf_counter()
        if v["use_cache"]:
            cache = ResultCache(Path(v["cache_dir"]) if v["cache_dir"] else default_cache_dir())
            key = cache_key(v["case"], settings, v["seed"], self.params)
            plan, hit = cache.get_or_run(v["case"], settings, seed=v["seed"], params=self.params,
                                         workers=workers, progress=progress)
            where = cache.path(key)
            source = PlanSource.de_run(where, cached=hit)
        else:
            plan = run_optimize(v["case"], settings, seed=v["seed"], workers=workers,
                                params=self.params, progress=progress).plan
            source = PlanSource.de_run(None, cached=False)
        log.info(f"plan from {source} in {time.perf_counter() - t0:.2f} s: score "
                 f"{plan.extra.get('score')} m/s, J {plan.J:.6g}")
        return plan, source

    def _prepare(self) -> None:
        from ..core.zoh import period_mean_torques, simulate_zoh, stream_J, stream_periods

        v = self.values
        rate = v["control_rate_hz"]
        self.plan_msg, self.prediction = plan_to_trajectory_msg(self.plan, self.params,
                                                                rate_hz=v["plan_rate_hz"])
        last = self.plan_msg.points[-1].time_from_start
        self.plan_duration_s = last.sec + 1e-9 * last.nanosec
        if v["stream_duration_s"] > 0.0:
            n = max(1, int(math.floor(v["stream_duration_s"] * rate + 1e-9)))
        else:
            n = stream_periods(self.plan, rate) + int(math.ceil(v["stream_tail_s"] * rate - 1e-9))
        self.torques = period_mean_torques(self.plan, rate, n)
        self.stream_J = stream_J(self.torques, rate)
        self.zoh = simulate_zoh(self.plan, self.params, rate_hz=rate,
                                horizon=max(0.2, self.plan.t_f + 0.05))
        self.stream = TorqueStream(self.torques, rate)

    def trajectory_request_msg(self) -> JointTrajectory:
        """The stream's torque periods as one held-effort trajectory: point k at k / rate
        holds period k's command, the last point (the end of the torque) zero."""
        import numpy as np

        from ..core.zoh import stream_periods

        rate = self.stream.rate_hz
        n = min(len(self.stream), stream_periods(self.plan, rate))
        efforts = np.vstack([self.torques[:n], np.zeros((1, 3))])
        return held_trajectory_msg(np.arange(n + 1) / rate, efforts)

    # ------------------------------------------------------------------ arming
    def _try_arm(self) -> None:
        if self.stream.state is not StreamState.WAITING:
            self._arm_timer.cancel()
            return
        if time.monotonic() - self._arm_started > self.values["arm_timeout_s"]:
            self.get_logger().error(f"{self._arm_service}: no successful arm within "
                                    f"{self.values['arm_timeout_s']:g} s; giving up "
                                    f"(last reply: {self.last_arm_reply or 'none'})")
            self.stream.abort()
            self._arm_timer.cancel()
            self.publish_diagnostics()
            return
        if not self.values["arm_monitor"] or self._arm_pending:
            return
        if not self._arm_client.service_is_ready():
            self._throttle.warning("arm:wait", f"{self._arm_service}: waiting for the monitor")
            return
        self._arm_pending = True
        self.arm_attempts += 1
        self._arm_client.call_async(Trigger.Request()).add_done_callback(self._on_arm_reply)

    def _on_arm_reply(self, future: Any) -> None:
        self._arm_pending = False
        try:
            reply = future.result()
        except Exception as exc:  # the service went away
            self.last_arm_reply = f"call failed: {exc}"
            return
        self.last_arm_reply = reply.message
        if reply.success:
            self.get_logger().info(f"{self._arm_service}: {reply.message}")
            self._start_stream()
        else:
            self._throttle.warning("arm:refused", f"{self._arm_service}: refused ({reply.message}); "
                                   f"retrying every {self.values['arm_retry_period_s']:g} s")

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name != MONITOR_STATUS:
                continue
            state = status_values(status).get("state", "")
            self.monitor_state = state
            if state == "ARMED" and not self.values["arm_monitor"] and \
                    self.stream.state is StreamState.WAITING:
                self.get_logger().info("the monitor reports ARMED: streaming")
                self._start_stream()
            elif state == "FAULT" and self.stream.state is StreamState.STREAMING:
                self.get_logger().error(f"the monitor reports FAULT ({status.message}): "
                                        "stream aborted")
                self.stream.abort()
                self.publish_diagnostics()

    # ------------------------------------------------------------------ streaming
    def _now_ns(self) -> int:
        if self._last_clock_ns is not None:
            return self._last_clock_ns
        return self.get_clock().now().nanoseconds

    def _start_stream(self) -> None:
        if self.stream.state is not StreamState.WAITING:
            return
        t0 = self._now_ns()
        _, tau = self.stream.start(t0)
        if self.timed:
            self.get_logger().info(f"the actuators execute the plan from t = {t0 * 1e-9:.6f} s;"
                                   f" following the clock for {len(self.stream)} periods")
        else:
            self._cmd_pub.publish(command_msg(tau))
            self.get_logger().info(f"streaming {len(self.stream)} commands at "
                                   f"{self.stream.rate_hz:g} Hz from t = {t0 * 1e-9:.6f} s")
        self.publish_diagnostics()

    def _on_clock(self, msg: Clock) -> None:
        self._last_clock_ns = stamp_ns(msg.clock)
        self._tick(self._last_clock_ns)

    def _on_timer(self) -> None:
        self._tick(self.get_clock().now().nanoseconds)

    def _tick(self, now_ns: int) -> None:
        if self.stream.state is not StreamState.STREAMING:
            return
        due = self.stream.due(now_ns)
        if due is not None:
            if not self.timed:
                self._cmd_pub.publish(command_msg(due[1]))
        elif self.stream.state is StreamState.DONE:
            self.get_logger().info(f"stream done: {self.stream.sent} commands sent, "
                                   f"{self.stream.skipped} skipped")
            if self.values["disarm_when_done"]:
                if self._disarm_client.service_is_ready():
                    self._disarm_client.call_async(Trigger.Request())
                else:
                    self.get_logger().warning(f"{MONITOR_DISARM.name}: not available")
            self.publish_diagnostics()

    # ------------------------------------------------------------------ reporting
    def publish_diagnostics(self) -> None:
        """Publish the optimiser's status on /diagnostics now."""
        if not self.context.ok():
            return
        p = self.prediction
        values: dict[str, Any] = {
            "stream": self.stream.state.value,
            "execution": self.values["execution"],
            "plan_source": str(self.plan_source),
            "plan_source_kind": self.plan_source.kind,
            "plan_source_path": self.plan_source.path,
            "case": self.plan.extra.get("case", self.values["case"]),
            "plan_J_n2m2s": self.plan.J,
            "stream_J_n2m2s": self.stream_J,
            "t_f_s": self.plan.t_f,
            "predicted_takeoff_velocity_mps": p.takeoff_velocity,
            "predicted_takeoff_time_s": p.takeoff_time,
            "predicted_zoh_velocity_mps": self.zoh.takeoff_velocity,
            "control_rate_hz": self.stream.rate_hz,
            "commands_total": len(self.stream),
            "commands_sent": self.stream.sent,
            "commands_skipped": self.stream.skipped,
            "stream_start_s": None if self.stream.t0_ns is None else self.stream.t0_ns * 1e-9,
            "arm_attempts": self.arm_attempts,
            "last_arm_reply": self.last_arm_reply,
            "monitor_state": self.monitor_state,
        }
        level = "ERROR" if self.stream.state is StreamState.ABORTED else "OK"
        status = diagnostic_status(OPTIMIZER_STATUS, level, f"stream {self.stream.state.value}",
                                   values)
        self._diag_pub.publish(diagnostic_array(self, [status]))

    def summary(self) -> dict[str, Any]:
        """The optimiser's part of a run summary (JSON-ready)."""
        p = self.prediction
        return {"plan_source": self.plan_source.to_json_dict(), "predicted_velocity": p.takeoff_velocity,
                "predicted_takeoff_time": p.takeoff_time, "plan_J": self.plan.J,
                "predicted_zoh_velocity": self.zoh.takeoff_velocity,
                "predicted_zoh_takeoff_time": None if self.zoh.takeoff is None
                else self.zoh.takeoff.takeoff_time,
                "stream_J": self.stream_J, "stream": self.stream.state.value,
                "execution": self.values["execution"],
                "commands_sent": self.stream.sent, "commands_skipped": self.stream.skipped,
                "stream_start_s": None if self.stream.t0_ns is None
                else self.stream.t0_ns * 1e-9,
                "arm_attempts": self.arm_attempts}


def main(args: Sequence[str] | None = None) -> int:
    """``ros2 run kick_ros optimizer [--ros-args ...]``: see :func:`common.run_node`; a plan
    that cannot be had (unreadable file, bad preset file) is one line on stderr, exit 1."""
    try:
        return run_node(OptimizerNode, args)
    except KickError as exc:
        print(f"optimizer: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    raise SystemExit(main())
