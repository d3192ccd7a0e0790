"""``kick run``: one kick on the node stack, recorded, with a summary.

``kick run [--out DIR] [--preset quick|paper] [--plan FILE]`` optimises (the quick preset
by default; cached by its settings) or takes the given plan, starts sim_node, optimizer
and monitor in this process (:class:`kick_ros.nodes.bringup.Stack`) on an isolated DDS
domain, executes the kick in simulation and records the bag. DIR then holds:

* ``plan.yaml``: the plan that ran;
* ``DIR/<name of DIR>/``: the rosbag2 bag (MCAP + metadata.yaml), recorded by the
  monitor through its recorder hook with ``raw=True`` subscriptions and
  :class:`kick_ros.bag.BagWriter`, log times in sim time;
* ``history.csv``: the optimiser's convergence, when the plan came from a DE run;
* ``summary.json``: ``predicted_velocity`` (the plan's continuous torques, offline),
  ``predicted_zoh_velocity`` (the same torques held over each control period, offline),
  ``realised_velocity`` (what the run did: from the monitor's take-off report when it has
  one, else from the recorded joint states and wrenches through
  :mod:`kick_ros.core.takeoff_detector`), ``J_applied`` (the monitor's count of what it
  forwarded), ``faults``, the bag's path and message counts.

Timing: the simulator holds sim time at 0 until the first non-zero command, so sim time 0
is the start of the kick and the recorded stamps are times of the kick. By default it
runs in lockstep (``--real-time-factor 0``): each control period waits for its command,
so every command is applied over exactly the period it was computed for and the realised
take-off matches ``predicted_zoh_velocity`` whatever the machine's speed; the optimiser
streams one command per period over the whole horizon (zeros after ``t_f``) so the run
stays in lockstep to the end. In lockstep the monitor's watchdog is relaxed to
:data:`LOCKSTEP_WATCHDOG_S` (``--watchdog``), see there, and a period waits up to twice the
watchdog for its command, so a stall ends in the monitor's zeros, not in a free-running sim.

What differs from the prediction, and why: the optimiser holds the **mean** of the plan's
torque over each control period; that keeps every joint's torque impulse but not the shape
within the period, so the work done (and J, slightly lower) differs at second order in
the period. Measured at 1 kHz: -0.008 % (the shipped plan), -0.03 % and -0.05 % (the
paper-preset Case 1 and Case 2 plans), -0.04 % / -0.14 % (quick impact / push); the take-off
time is the first 1 kHz sample after take-off (at most 1 ms late by construction).
"""
from __future__ import annotations

import argparse
import gc
import json
import math
import shutil
import sys
import time
from datetime import datetime
from pathlib import Path
from typing import Any, Callable, Mapping

from ..core.errors import RunError
from ..core.plan_source import PlanSource

__all__ = ["check_out", "read_takeoff_from_bag", "register", "run_kick", "summarise",
           "write_summary"]

PLAN_FILE = "plan.yaml"
SUMMARY_FILE = "summary.json"
#: The monitor's watchdog in lockstep runs, s: the simulated leg waits for every command
#: there, so a stall of the Python loop (a garbage collection, a busy machine: pauses of
#: 57-107 ms and gaps of 9-13 ms between 1 kHz commands on a loaded 2-core machine) cannot
#: let it move unattended, but it would trip the 10 ms real-time watchdog.
LOCKSTEP_WATCHDOG_S = 0.5
#: Wall time the optimiser keeps asking the monitor to arm, s.
ARM_TIMEOUT_S = 15.0


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
    return value


def _non_negative(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (math.isfinite(value) and value >= 0.0):
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text!r}")
    return value


def _seed(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}") \
            from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="execute one kick on the ROS 2 node stack and record it",
                       description=__doc__.splitlines()[0].replace("``", ""))
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="run folder (default: runs/kick_YYYYmmdd_HHMMSS); must be new or empty")
    p.add_argument("--preset", default="quick", metavar="NAME",
                   help="optimiser preset when no --plan is given: quick (default) or paper")
    p.add_argument("--plan", type=Path, default=None, metavar="FILE",
                   help="run this plan (model.md format) instead of optimising")
    p.add_argument("--case", default="impact", choices=("impact", "push"),
                   help="the paper's case to optimise (default impact)")
    p.add_argument("--seed", type=_seed, default=1, metavar="S", help="DE seed (default 1)")
    p.add_argument("--control-rate", type=_positive, default=1000.0, metavar="HZ",
                   help="control and simulation rate (default 1000)")
    p.add_argument("--real-time-factor", type=_non_negative, default=None, metavar="R",
                   help="0 = lockstep, as fast as possible (default); 1 = wall clock "
                        "(with --realtime: default 1, must be > 0)")
    p.add_argument("--realtime", action="store_true",
                   help="sim_node, monitor and optimizer as separate processes, the simulator "
                        "on the wall clock, the plan executed by time at the actuator side "
                        "(docs/nodes.md)")
    p.add_argument("--hardware", default=None, metavar="KIND",
                   help="the kick through the motor bridge instead of sim_node, each node in "
                        "its own process as on the leg: emulated = the emulated rig on a "
                        "private CAN bus (the only kind here; README, Hardware)")
    p.add_argument("--can-latency-ms", type=_non_negative, default=None, metavar="L",
                   help="with --hardware emulated: extra one-way delay of every CAN frame, "
                        "ms (default 0)")
    p.add_argument("--horizon", type=_positive, default=0.2, metavar="S",
                   help="sim time to run and record (default 0.2 s, the paper's)")
    p.add_argument("--no-cache", action="store_true", help="always run the DE afresh")
    p.add_argument("--timeout", type=_positive, default=120.0, metavar="S",
                   help="wall-clock limit of the kick itself (default 120 s)")
    p.add_argument("--watchdog", type=_positive, default=None, metavar="S",
                   help=f"the monitor's watchdog in s (default {LOCKSTEP_WATCHDOG_S:g} in "
                        "lockstep, the monitor's 0.01 otherwise)")
    p.set_defaults(func=_cli)


def _cli(args: argparse.Namespace) -> int:
    out = args.out or Path("runs") / datetime.now().strftime("kick_%Y%m%d_%H%M%S")
    if args.can_latency_ms is not None and args.hardware is None:
        raise RunError("--can-latency-ms: only with --hardware emulated")
    if args.hardware is not None:
        from .realtime import HARDWARE

        if args.hardware not in HARDWARE:
            raise RunError(f"--hardware {args.hardware}: expected one of {', '.join(HARDWARE)}")
        if args.real_time_factor not in (None, 1.0):
            raise RunError("--real-time-factor: not with --hardware (the leg runs on the wall "
                           "clock)")
        if args.can_latency_ms is not None and args.can_latency_ms >= 1000.0:
            raise RunError(f"--can-latency-ms {args.can_latency_ms:g}: must be < 1000")
    if args.realtime or args.hardware is not None:
        from .realtime import run_realtime

        rtf = 1.0 if args.real_time_factor is None else args.real_time_factor
        if rtf <= 0.0:
            raise RunError("--real-time-factor: must be > 0 with --realtime (0 is lockstep)")
        if args.watchdog is not None:
            raise RunError("--watchdog: not with --realtime or --hardware (the monitor's own "
                           "watchdog runs; a timed plan is watched through its feedback)")
        if args.plan is not None and not Path(args.plan).is_file():
            raise RunError(f"--plan {args.plan}: no such file")
        try:
            summary = run_realtime(out, plan_file=args.plan, preset=args.preset,
                                   case=args.case, seed=args.seed,
                                   control_rate_hz=args.control_rate, real_time_factor=rtf,
                                   horizon_s=args.horizon, use_cache=not args.no_cache,
                                   timeout_s=args.timeout, arm_timeout_s=ARM_TIMEOUT_S,
                                   hardware=args.hardware,
                                   can_latency_ms=args.can_latency_ms or 0.0)
        except KeyboardInterrupt:
            print("kick run: interrupted", file=sys.stderr)
            return 130
        print(format_summary(summary))
        return 0 if summary["realised_velocity"] is not None and not summary["faults"] else 1
    summary = run_kick(out, plan_file=args.plan, preset=args.preset, case=args.case,
                       seed=args.seed, control_rate_hz=args.control_rate,
                       real_time_factor=args.real_time_factor or 0.0, horizon_s=args.horizon,
                       use_cache=not args.no_cache, timeout_s=args.timeout,
                       watchdog_timeout_s=args.watchdog)
    print(format_summary(summary))
    return 0 if summary["realised_velocity"] is not None and not summary["faults"] else 1


def check_out(out: Path) -> None:
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise RunError(f"--out {out}: exists and is not an empty folder")


def run_kick(out: str | Path, *, plan_file: str | Path | None = None, preset: str = "quick",
             case: str = "impact", seed: int = 1, control_rate_hz: float = 1000.0,
             real_time_factor: float = 0.0, horizon_s: float = 0.2, use_cache: bool = True,
             cache_dir: str | Path | None = None, timeout_s: float = 120.0,
             arm_timeout_s: float = ARM_TIMEOUT_S, multithreaded: bool = False,
             watchdog_timeout_s: float | None = None,
             monitor_overrides: dict[str, Any] | None = None,
             log: Callable[[str], None] = print) -> dict[str, Any]:
    """Run one kick (see the module docstring); returns the summary (also in summary.json).

    Args:
        out: run folder, new or empty.
        plan_file: plan to run; None = optimise with ``preset``, ``case``, ``seed``.
        control_rate_hz: the optimiser's control rate and the simulator's period.
        real_time_factor: the simulator's (0 = lockstep).
        horizon_s: sim time run and recorded, s.
        use_cache, cache_dir: the optimiser's result cache.
        timeout_s: wall-clock limit of the kick, s (RunError past it).
        arm_timeout_s: how long the optimiser asks the monitor to arm, s (RunError, with the
            monitor's reason, if it never does).
        multithreaded: spin on a MultiThreadedExecutor (default: single-threaded).
        watchdog_timeout_s: the monitor's watchdog, s; default :data:`LOCKSTEP_WATCHDOG_S`
            in lockstep (see the module docstring), the monitor's own (10 ms) otherwise.
        monitor_overrides: extra monitor parameters (name -> value).
        log: where progress lines go.
    """
    try:  # before anything is written: without ROS there is nothing to run the kick on
        import rclpy
        from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor

        from ..nodes.bringup import Stack, isolate_ros_environment
        from ..nodes.process import spin_once, start_ros
        from ..simulator.schedule import SimMode
        from ..streaming.torque_stream import StreamState
    except ImportError as exc:
        raise RunError(f"kick run needs the ROS 2 wheels and the bag writer ({exc}); "
                       "pip install 'kick_ros[ros,bag]'") from None

    out = Path(out)
    check_out(out)
    env = isolate_ros_environment()
    out.mkdir(parents=True, exist_ok=True)
    bag_path = out / out.resolve().name
    log(f"kick run: {out} (ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']}, "
        f"ROS_AUTOMATIC_DISCOVERY_RANGE={env['ROS_AUTOMATIC_DISCOVERY_RANGE']})")

    optimizer: dict[str, Any] = {"output_file": str(out / PLAN_FILE),
                                 "control_rate_hz": float(control_rate_hz),
                                 "use_cache": bool(use_cache),
                                 "stream_duration_s": float(horizon_s),
                                 "arm_timeout_s": float(arm_timeout_s)}
    if plan_file is not None:
        optimizer["plan_file"] = str(plan_file)
    else:
        optimizer.update(preset=preset, case=case, seed=int(seed))
    if cache_dir is not None:
        optimizer["cache_dir"] = str(cache_dir)
    monitor = dict(monitor_overrides or {})
    if watchdog_timeout_s is not None:
        monitor["watchdog_timeout_s"] = float(watchdog_timeout_s)
    elif real_time_factor == 0.0:
        monitor.setdefault("watchdog_timeout_s", LOCKSTEP_WATCHDOG_S)
    if real_time_factor == 0.0:
        # the simulated leg waits for every command: each one is applied one period
        monitor.setdefault("hold_time_scale", 0.0)
    else:
        monitor.setdefault("hold_time_scale", float(real_time_factor))
    sim = {"publish_rate_hz": float(control_rate_hz), "real_time_factor": float(real_time_factor),
           "stop_time_s": float(horizon_s), "hold_until_command": True}
    if real_time_factor == 0.0:
        # a period waits longer than the watchdog: a stalled stream then ends in the monitor's
        # zeros, never in a free-running sim that holds the last torque (a loaded machine
        # can stall the loop longer than sim_node's default 0.1 s)
        sim["lockstep_timeout_s"] = min(10.0, 2.0 * float(monitor.get("watchdog_timeout_s",
                                                                      LOCKSTEP_WATCHDOG_S)))
    context = rclpy.Context()
    ros = start_ros(["kick_run"], context=context)
    stack: Stack | None = None
    t_wall = time.perf_counter()
    switch_interval = sys.getswitchinterval()
    try:
        stack = Stack(context, optimizer=optimizer, monitor=monitor, sim=sim,
                      bag_path=bag_path)
        stack.start()
        executor = (MultiThreadedExecutor if multithreaded else SingleThreadedExecutor)(
            context=context)
        for node in stack.nodes:
            executor.add_node(node)
        gc.collect()
        gc.freeze()  # a full collection later would pause the loop for 50-100 ms
        # The executor, the monitor's request intake and the bag recorder's thread share
        # one GIL here: hand it over every 0.5 ms, not every 5 ms, so that the recorder's
        # thread keeps up with the kick (a kill then loses no more than the writer's bound).
        sys.setswitchinterval(0.0005)
        t_kick = time.perf_counter()
        deadline = t_kick + timeout_s
        opt, sim_node = stack.optimizer, stack.sim
        while True:
            spin_once(executor, 0.02)
            if ros.interrupted:
                raise KeyboardInterrupt("signal")
            stream_over = opt.stream.state in (StreamState.DONE, StreamState.ABORTED)
            if stream_over and sim_node.mode in (SimMode.STOPPED, SimMode.HELD):
                break
            if time.perf_counter() > deadline:
                raise RunError(f"the kick did not finish within {timeout_s:g} s of wall time "
                               f"(stream {opt.stream.state.value}, sim "
                               f"{sim_node.mode.value if sim_node.mode else '?'} at "
                               f"{sim_node.sim_time_ns * 1e-9:.4f} s)")
        t_done = time.perf_counter()
        if opt.stream.t0_ns is None:
            raise RunError(f"the monitor did not arm within {arm_timeout_s:g} s (its last "
                           f"reply: {opt.last_arm_reply or 'none'})")
        settle = time.perf_counter() + 0.3  # let the last messages reach the recorder
        while time.perf_counter() < settle:
            spin_once(executor, 0.02)
        parts = {"optimizer": opt.summary(), "sim": sim_node.summary(),
                 "monitor": stack.monitor.summary()}
        parts["monitor"]["watchdog_timeout_s"] = stack.monitor.get_parameter(
            "watchdog_timeout_s").value
        executor.shutdown(timeout_sec=1.0)
    finally:
        gc.unfreeze()
        sys.setswitchinterval(switch_interval)
        if stack is not None:
            stack.shutdown()
        ros.close()
    summary = summarise(out, bag_path, parts, wall_kick_s=t_done - t_kick,
                         wall_total_s=time.perf_counter() - t_wall, env=env,
                         control_rate_hz=control_rate_hz, real_time_factor=real_time_factor)
    _copy_history(out, PlanSource.from_json_dict(parts["optimizer"].get("plan_source")))
    write_summary(out / SUMMARY_FILE, summary)
    return summary


def write_summary(path: Path, summary: dict[str, Any]) -> None:
    """``summary.json``, written whole or not at all."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(summary, indent=2, allow_nan=False) + "\n")
    tmp.replace(path)


def _copy_history(out: Path, source: PlanSource | None) -> None:
    """Put the optimiser's convergence history (``history.csv`` of the DE run or cache entry
    the plan came from) into the run folder, so that the folder stands on its own."""
    from ..core.run_folder import HISTORY_FILE

    folder = source.result_folder() if source is not None else None
    if folder is not None and (folder / HISTORY_FILE).is_file():
        shutil.copyfile(folder / HISTORY_FILE, out / HISTORY_FILE)


def read_takeoff_from_bag(bag: str | Path, params: Any = None, *,
                          seen_through: Mapping[str, Any] | None = None
                          ) -> tuple[Any, dict[str, Any]]:
    """The take-off in a recorded bag (joint states + toe wrenches through
    :class:`kick_ros.core.takeoff_detector.TakeoffDetector`) and facts about the stamps.

    ``seen_through``: the monitor's take-off parameters of a leg seen through motor drivers
    (:func:`kick_ros.hardware.resolution.monitor_parameters`: the impulse threshold in N s,
    whether the force may lag the joint states); None = the detector's defaults, for
    simulated states."""
    from ..bag import read_bag
    from ..contract import JOINT_STATES, STATE_JOINTS, TOE_WRENCH
    from ..core.takeoff_detector import detector_from_parameters
    from ..nodes.messages import stamp_ns

    det = detector_from_parameters(seen_through, params)
    topics = (JOINT_STATES.name, TOE_WRENCH.name)
    last = dict.fromkeys(topics, -1)
    decreasing = dict.fromkeys(topics, 0)
    repeated = dict.fromkeys(topics, 0)
    for topic, _type, _t, msg in read_bag(bag, topics=list(last)):
        ns = stamp_ns(msg.header.stamp)
        if ns < last[topic]:
            decreasing[topic] += 1
        elif ns == last[topic]:
            repeated[topic] += 1
        last[topic] = max(last[topic], ns)
        if topic == JOINT_STATES.name:
            names = list(msg.name)
            idx = [names.index(j) for j in STATE_JOINTS]
            det.add_joint_state(ns * 1e-9, [msg.position[i] for i in idx],
                                [msg.velocity[i] for i in idx])
        else:
            det.add_wrench(ns * 1e-9, msg.wrench.force.x, msg.wrench.force.y)
    return det.result, {"stamps_decreasing": decreasing, "stamps_repeated": repeated,
                        "last_stamp_s": {k: v * 1e-9 for k, v in last.items()}}


def summarise(out: Path, bag_path: Path, parts: dict[str, dict[str, Any]], *,
               wall_kick_s: float, wall_total_s: float, env: dict[str, str],
               control_rate_hz: float, real_time_factor: float,
               seen_through: Mapping[str, Any] | None = None) -> dict[str, Any]:
    from ..bag import count_messages

    opt, mon = parts["optimizer"], parts["monitor"]
    counts = count_messages(bag_path)
    takeoff, stamps = read_takeoff_from_bag(bag_path, seen_through=seen_through)
    bag_v = None if takeoff is None else takeoff.velocity
    mon_v = mon.get("realised_velocity")
    realised = mon_v if mon_v is not None else bag_v
    predicted = opt["predicted_velocity"]
    rel = (None if realised is None or not predicted else realised / predicted - 1.0)
    rel_zoh = (None if realised is None or not opt["predicted_zoh_velocity"]
               else realised / opt["predicted_zoh_velocity"] - 1.0)
    return {
        "predicted_velocity": predicted,
        "predicted_zoh_velocity": opt["predicted_zoh_velocity"],
        "realised_velocity": realised,
        "realised_velocity_source": ("monitor" if mon_v is not None else
                                     "bag (core take-off detector)" if bag_v is not None
                                     else None),
        "realised_velocity_bag": bag_v,
        "realised_velocity_monitor": mon_v,
        "relative_difference": rel,
        "relative_difference_zoh": rel_zoh,
        "predicted_takeoff_time": opt["predicted_takeoff_time"],
        "realised_takeoff_time": None if takeoff is None else takeoff.takeoff_time,
        "takeoff": None if takeoff is None else takeoff.to_json_dict(),
        "J_plan": opt["plan_J"],
        "J_stream": opt["stream_J"],
        "J_applied": mon.get("J_applied"),
        "faults": list(mon.get("faults", [])),
        "bag": str(bag_path),
        "plan": str(out / PLAN_FILE),
        "message_counts": counts,
        "stamps": stamps,
        "control_rate_hz": control_rate_hz,
        "real_time_factor": real_time_factor,
        "wall_time_kick_s": wall_kick_s,
        "wall_time_total_s": wall_total_s,
        "ros": env,
        "optimizer": opt,
        "sim": parts["sim"],
        "monitor": mon,
    }


def format_summary(s: dict[str, Any]) -> str:
    """The summary as a few lines of text."""
    def v(x: Any, unit: str = "m/s") -> str:
        return "none" if x is None else f"{x:.6f} {unit}"

    rel = s["relative_difference"]
    lines = [
        f"predicted velocity   {v(s['predicted_velocity'])} (plan, continuous torques)",
        f"                     {v(s['predicted_zoh_velocity'])} (held over each "
        f"{1e3 / s['control_rate_hz']:g} ms period)",
        f"realised velocity    {v(s['realised_velocity'])}"
        + ("" if rel is None else f" ({100 * rel:+.3f} % of the prediction)")
        + (f", from the {s['realised_velocity_source']}" if s["realised_velocity_source"] else ""),
        f"take-off             predicted {v(s['predicted_takeoff_time'], 's')}, realised "
        f"{v(s['realised_takeoff_time'], 's')}",
        f"J                    plan {s['J_plan']:.6g}, stream {s['J_stream']:.6g}, applied "
        + ("?" if s["J_applied"] is None else f"{s['J_applied']:.6g}") + " N^2 m^2 s",
        f"faults               {', '.join(s['faults']) if s['faults'] else 'none'}",
    ]
    if "realised_velocity_rig" in s:
        a = s.get("applied") or {}
        lines += [
            f"rig (its own truth)  {v(s['realised_velocity_rig'])}, CAN latency "
            f"{s['can_latency_ms']:g} ms; periods applied on time {a.get('on_time')} of "
            f"{a.get('periods')} at the drivers"]
    lines += [
        f"bag                  {s['bag']} ({sum(s['message_counts'].values())} messages)",
        f"wall time            {s['wall_time_kick_s']:.2f} s for the kick, "
        f"{s['wall_time_total_s']:.2f} s in all",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """``python -m kick_ros.cli.run``: the same as ``kick run``."""
    from .main import main as kick_main

    return kick_main(["run", *(argv or [])])


if __name__ == "__main__":
    raise SystemExit(main())
