"""A recorded kick without ROS: a bag and a run folder written from a simulated kick.

For the tests of the figures and the report without a live run. The
leg is advanced like ``sim_node`` does it, with :class:`kick_ros.core.simulate.LegStepper`
holding each command for one control period; the messages are those of the wire contract
(shared/design/architecture.md), serialised to CDR by rosbags' Jazzy typestore and
written by :class:`kick_ros.bag.BagWriter`. Log times are sim time (the kick starts at
t = 0), as a recorder with ``use_sim_time`` writes them.
"""
from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from kick_ros.core.params import RobotParams
from kick_ros.core.plan import KickPlan, save_plan
from kick_ros.core.simulate import LegStepper, simulate

from kick_ros.plots.bag_source import CONTRACT_TOPICS

__all__ = ["SyntheticFault", "SyntheticKick", "write_synthetic_bag", "write_synthetic_run"]

DIAGNOSTIC_NAME = "kick_ros/monitor"


@dataclass(frozen=True)
class SyntheticFault:
    """A fault to inject: from time ``t`` (s) the monitor sends zero torque and reports
    ``reason: detail`` with level ERROR."""

    t: float
    reason: str
    detail: str = ""

    @property
    def message(self) -> str:
        return f"{self.reason}: {self.detail}" if self.detail else self.reason


@dataclass(frozen=True)
class SyntheticKick:
    """What was written: the bag, the realised take-off and the torque applied.

    Attributes:
        bag: the bag folder.
        predicted_velocity: offline simulation of the plan, m/s (None without take-off).
        realised_velocity: dG_y/dt at the first control tick after take-off, m/s.
        realised_takeoff_time: s. J_applied: int sum tau^2 dt of the commands, N^2 m^2 s.
        counts: messages written per topic.
    """

    bag: Path
    predicted_velocity: float | None
    realised_velocity: float | None
    realised_takeoff_time: float | None
    J_applied: float
    counts: dict[str, int]


def _ns(t: float) -> int:
    return int(round(t * 1e9))


def write_synthetic_bag(path: str | os.PathLike[str], plan: KickPlan,
                        params: RobotParams | None = None, *, rate_hz: float = 1000.0,
                        duration: float = 0.2, topics: Iterable[str] | None = None,
                        faults: Sequence[SyntheticFault] = (), alpha: float = 0.12,
                        diagnostics_every: int = 20,
                        drop: tuple[float, float] | None = None) -> SyntheticKick:
    """Run ``plan`` on a stepped leg at ``rate_hz`` for ``duration`` s and record it.

    Args:
        path: the bag folder to create (must not exist or be empty).
        topics: topics to record (default: all of the contract); others are left out.
        faults: faults to inject (commands are zero from each fault's time).
        alpha: torque budget reported on ``/diagnostics``, N^2 m^2 s.
        diagnostics_every: one ``/diagnostics`` message every this many control ticks.
        drop: ``(t0, t1)`` in s: joint states and wrenches stamped strictly inside are not
            recorded (a recorder that lost messages).
    """
    from rosbags.typesys import Stores, get_typestore

    from kick_ros.bag import BagWriter

    params = params or RobotParams()
    wanted = list(CONTRACT_TOPICS) if topics is None else [t for t in CONTRACT_TOPICS
                                                          if t in set(topics)]
    store = get_typestore(Stores.ROS2_JAZZY)
    T = store.types
    Time = T["builtin_interfaces/msg/Time"]
    Duration = T["builtin_interfaces/msg/Duration"]
    Header = T["std_msgs/msg/Header"]
    Layout = T["std_msgs/msg/MultiArrayLayout"]
    F64 = T["std_msgs/msg/Float64MultiArray"]
    Vector3 = T["geometry_msgs/msg/Vector3"]

    def stamp(t: float):
        ns = _ns(t)
        return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)

    def header(t: float, frame: str = ""):
        return Header(stamp=stamp(t), frame_id=frame)

    predicted = simulate(plan, params).takeoff_velocity
    dt = 1.0 / rate_hz
    n = int(math.floor(duration * rate_hz + 1e-9))
    leg = LegStepper(params, plan.phi0)
    faults = sorted(faults, key=lambda f: f.t)
    path = Path(path)
    J = 0.0
    applied = np.zeros(3)
    n_active = 0
    was_pressing = False
    realised = takeoff_time = None
    with BagWriter(path, background_flush=False) as bag:
        for topic in wanted:
            bag.add_topic(topic, CONTRACT_TOPICS[topic])

        def put(topic: str, msg, t: float) -> None:
            if drop is not None and drop[0] < t < drop[1] and \
                    topic in ("/joint_states", "/toe_force/wrench"):
                return
            if topic in wanted:
                bag.write(topic, bytes(store.serialize_cdr(msg, CONTRACT_TOPICS[topic])),
                          log_time_ns=_ns(t))

        # the plan, latched, at t = 0: positions/velocities predicted at 1 kHz, effort planned
        pred = simulate(plan, params, sample_rate_hz=rate_hz, horizon=duration).trajectory
        assert pred is not None
        JTP = T["trajectory_msgs/msg/JointTrajectoryPoint"]
        points = []
        for k in range(len(pred.t)):
            ns = _ns(float(pred.t[k]))
            points.append(JTP(positions=pred.theta[k].astype(float),
                              velocities=pred.dtheta[k].astype(float),
                              accelerations=np.zeros(0), effort=pred.tau[k].astype(float),
                              time_from_start=Duration(sec=ns // 1_000_000_000,
                                                       nanosec=ns % 1_000_000_000)))
        put("/kick/plan", T["trajectory_msgs/msg/JointTrajectory"](
            header=header(0.0), joint_names=["ankle", "knee", "hip"], points=points), 0.0)
        for k in range(n + 1):
            t = k * dt
            theta, rail = leg.joint_positions()
            dtheta, drail = leg.joint_velocities()
            f_t, f_n = leg.toe_force
            pressing = f_n > 0.0
            if was_pressing and not pressing and takeoff_time is None and t > 0.0:
                takeoff_time, realised = t, leg.cog_velocity_y
            was_pressing = pressing
            request = plan.torque(t) if t < duration else np.zeros(3)
            active = [f for f in faults if f.t <= t + 1e-12]
            command = np.zeros(3) if active else request
            put("/clock", T["rosgraph_msgs/msg/Clock"](clock=stamp(t)), t)
            put("/joint_states", T["sensor_msgs/msg/JointState"](
                header=header(t), name=["ankle", "knee", "hip", "rail"],
                position=np.append(theta, rail).astype(float),
                velocity=np.append(dtheta, drail).astype(float),
                effort=np.append(applied, 0.0).astype(float)), t)
            put("/toe_force/wrench", T["geometry_msgs/msg/WrenchStamped"](
                header=header(t, "wall"), wrench=T["geometry_msgs/msg/Wrench"](
                    force=Vector3(x=f_t, y=f_n, z=0.0), torque=Vector3(x=0.0, y=0.0, z=0.0))),
                t)
            if k == n:
                break
            put("/kick/torque_request", F64(layout=Layout(dim=[], data_offset=0),
                                            data=np.asarray(request, dtype=float)), t)
            put("/effort_controller/commands", F64(layout=Layout(dim=[], data_offset=0),
                                                   data=np.asarray(command, dtype=float)), t)
            if k % diagnostics_every == 0 or len(active) > n_active:  # faults at once
                n_active = len(active)
                level = 2 if active else 0
                msg = active[-1].message if active else "armed; forwarding"
                kv = {"state": "fault" if active else "armed",
                      "fault_reason": active[-1].reason if active else "",
                      "fault_detail": active[-1].detail if active else "",
                      "budget_used_n2m2s": f"{J:.9g}", "alpha_n2m2s": f"{alpha:.9g}",
                      "budget_n2m2s": f"{alpha * 1.1:.9g}",
                      "takeoff_predicted_mps": "" if predicted is None else f"{predicted:.9g}",
                      "takeoff_realised_mps": "" if realised is None else f"{realised:.9g}"}
                status = T["diagnostic_msgs/msg/DiagnosticStatus"](
                    level=level, name=DIAGNOSTIC_NAME, message=msg, hardware_id="kick_leg",
                    values=[T["diagnostic_msgs/msg/KeyValue"](key=a, value=b)
                            for a, b in kv.items()])
                put("/diagnostics", T["diagnostic_msgs/msg/DiagnosticArray"](
                    header=header(t), status=[status]), t)
            leg.advance(dt, command)
            applied = np.asarray(command, dtype=float)
            J += float(np.sum(np.square(command))) * dt
        counts = bag.counts()
    return SyntheticKick(bag=path, predicted_velocity=predicted, realised_velocity=realised,
                         realised_takeoff_time=takeoff_time, J_applied=J, counts=counts)


def write_synthetic_run(run_dir: str | os.PathLike[str], plan: KickPlan,
                        params: RobotParams | None = None, *, bag_name: str = "kick_bag",
                        **bag_options) -> SyntheticKick:
    """A run folder as ``kick run`` leaves it: ``plan.yaml``, ``summary.json`` and a bag.

    ``bag_options`` go to :func:`write_synthetic_bag`.
    """
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    save_plan(plan, run_dir / "plan.yaml")
    kick = write_synthetic_bag(run_dir / bag_name, plan, params, **bag_options)
    faults = [f.message for f in bag_options.get("faults", ())]
    summary = {"predicted_velocity": kick.predicted_velocity,
               "realised_velocity": kick.realised_velocity,
               "realised_takeoff_time": kick.realised_takeoff_time,
               "J_applied": kick.J_applied, "faults": faults, "bag": bag_name,
               "note": "synthetic run written by test/synthetic_bags.py"}
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return kick
