"""A recorded kick from a rosbag2 MCAP bag (the topics of shared/design/architecture.md).

Reads with :func:`kick_ros.bag.read_bag` (rosbags). Times: every message is placed at its
log (receive) time, the one clock the recorder used for all topics, and a stamped sample
(joint states, wrenches) at its header stamp on that clock. When those times are sim time
(below 1e6 s; sim time starts at 0 with the kick) they are kept as they are; if the
simulator's clock went back during the recording (a reset, a second kick), the recorder
continued the log time (:mod:`kick_ros.bag.logtime`), and each stamp is put on the log
timeline with its segment's offset, found from the ``/clock`` messages;
otherwise (a recorder on the wall clock) they are mapped to sim time through the
``/clock`` messages (median offset), or, without ``/clock``, counted from the start of the
first timed plan on ``/kick/timed_trajectory`` (its stamp: the kick's t = 0 on the leg), or
from the first nonzero command on ``/effort_controller/commands``.

Take-off: the core's detector, with the monitor's settings for a leg seen through motor
drivers (:func:`kick_ros.hardware.resolution.monitor_parameters` of the package's
``config/motors.yaml``) when the bag holds the motor bridge's diagnostics.
"""
from __future__ import annotations

import math
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterable, Sequence

import numpy as np

from kick_ros.contract import (CLOCK, DIAGNOSTICS, EFFORT_COMMANDS, JOINT_STATES,
                               MOTOR_BRIDGE_STATUS, PLAN, PLAN_JOINTS, RAIL_JOINT,
                               TIMED_TRAJECTORY, TOE_WRENCH, TORQUE_REQUEST)
from kick_ros.core import model
from kick_ros.core.params import RobotParams

from .data import Fault, KickSeries, PlanPoints, Recording, Signal
from .errors import MissingDataError

if TYPE_CHECKING:
    from kick_ros.bag.logtime import ClockSegment

__all__ = ["CONTRACT_TOPICS", "KICK_TOPICS", "load_recording", "detect_takeoff"]

_FIGURE_TOPICS = (JOINT_STATES, TOE_WRENCH, EFFORT_COMMANDS, TORQUE_REQUEST, PLAN, DIAGNOSTICS,
                  CLOCK, TIMED_TRAJECTORY)
#: Topic -> ROS type of the wire contract that figures use.
CONTRACT_TOPICS: dict[str, str] = {t.name: t.type for t in _FIGURE_TOPICS}
#: A bag must hold at least one of these to make any kick figure.
KICK_TOPICS = (JOINT_STATES.name, TOE_WRENCH.name, EFFORT_COMMANDS.name)
#: Topics only some runs have (a timed plan: kick run --realtime and --hardware): not "lacking".
_ONLY_SOME_RUNS = frozenset({TIMED_TRAJECTORY.name})
_SIM_TIME_LIMIT_NS = 10**15  # 1e6 s: stamps below this are sim time (kick time)
_ERROR_LEVEL = 2  # diagnostic_msgs/DiagnosticStatus.ERROR


def _stamp_ns(stamp: Any) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _sample_ns(log_ns: int, msg: Any, segments: Sequence["ClockSegment"] = ()) -> int:
    """When a stamped sample was taken: its header stamp when that is on the log times'
    clock (both sim time, or both wall time; on sim time with the offset of its clock
    segment), else its log time. A recorder logs the reception (a state arrives just
    before the /clock of its own instant), the stamp is the sample's own time."""
    stamp = _stamp_ns(msg.header.stamp)
    if stamp and (stamp < _SIM_TIME_LIMIT_NS) == (log_ns < _SIM_TIME_LIMIT_NS):
        if segments:
            from kick_ros.bag.logtime import place_stamp
            return place_stamp(list(segments), stamp, log_ns)
        return stamp
    return log_ns


def _level(value: Any) -> int:
    if isinstance(value, (bytes, bytearray)):
        return int.from_bytes(value, "little") if value else 0
    return int(value)


def _rows(values: Iterable[Any], n: int) -> np.ndarray:
    out = np.full(n, math.nan)
    values = list(values)
    out[:min(n, len(values))] = [float(v) for v in values[:n]]
    return out


def detect_takeoff(force: Signal, *, after: float = 0.0) -> tuple[float, float] | None:
    """Contact that ended in a take-off, from sampled f_N: ``(start, end)`` in s.

    The take-off is the first sample with f_N <= 0 after a sample with f_N > 0 at a time
    > ``after`` (model.md: the touch at t = 0 is not a take-off). The start is the first
    sample of that run of contact samples. None if the samples show no such contact
    (a sub-millisecond impact can fall between 1 kHz samples).
    """
    t, f = force.t, np.asarray(force.y, dtype=float).reshape(-1)
    pressing = f > 0.0
    for k in range(1, t.size):
        if pressing[k - 1] and not pressing[k] and t[k] > after:
            j = k - 1
            while j > 0 and pressing[j - 1]:
                j -= 1
            return float(t[j]), float(t[k])
    return None


def _takeoff(params: RobotParams, angles: Signal | None, rates: Signal | None,
             normal: Signal | None, *, seen_through: dict[str, Any] | None = None
             ) -> tuple[float | None, float | None, tuple[float, float] | None]:
    """Take-off time, velocity and contact window of the recorded kick.

    With joint states: the core's :class:`kick_ros.core.takeoff_detector.TakeoffDetector` (the code
    the monitor runs), each joint state paired with the wrench of the same stamp (within
    0.1 ms; unknown otherwise). With only wrenches: :func:`detect_takeoff` (no velocity).
    """
    from kick_ros.core.takeoff_detector import detector_from_parameters

    usable = angles is not None and rates is not None and np.isfinite(angles.y).all() \
        and np.isfinite(rates.y).all()
    if not usable:
        if normal is None:
            return None, None, None
        window = detect_takeoff(normal)
        return (window[1] if window else None), None, window
    det = detector_from_parameters(seen_through, params)
    f_at = [None] * len(angles)
    if normal is not None and len(normal):
        idx = np.clip(np.searchsorted(normal.t, angles.t), 0, len(normal) - 1)
        for k, t in enumerate(angles.t):
            best = min((j for j in (idx[k] - 1, idx[k]) if 0 <= j < len(normal)),
                       key=lambda j: abs(normal.t[j] - t))
            if abs(normal.t[best] - t) <= 1e-4:
                f_at[k] = float(normal.y[best])
    for k in range(len(angles)):
        if det.add_sample(float(angles.t[k]), angles.y[k], rates.y[k], f_at[k]) is not None:
            break
    est = det.result
    if est is None:
        return None, None, None
    return est.takeoff_time, est.velocity, (est.contact_start, est.takeoff_time)


def load_recording(path: str | os.PathLike[str], *, params: RobotParams) -> tuple[Recording, list[str]]:
    """Read a bag into a :class:`Recording` and the warnings it gave (one line each).

    Raises:
        BagNotFoundError, BagFormatError: no bag there, or a bag rosbags cannot read
            (truncated: run ``kick bag recover``).
        MissingDataError: the bag holds none of :data:`KICK_TOPICS`.
    """
    from kick_ros.bag import count_messages, read_bag

    path = Path(path)
    counts = count_messages(path)
    warnings: list[str] = []
    present = [t for t in CONTRACT_TOPICS if counts.get(t, 0) > 0]
    missing = tuple(t for t in CONTRACT_TOPICS
                    if counts.get(t, 0) == 0 and t not in _ONLY_SOME_RUNS)
    if not any(t in present for t in KICK_TOPICS):
        held = ", ".join(f"{t} ({n})" for t, n in sorted(counts.items())) or "no topics"
        raise MissingDataError(f"{path}: bag holds none of the topics a kick figure needs "
                               f"({', '.join(KICK_TOPICS)}); it holds: {held}")
    raw: dict[str, list[tuple[int, Any]]] = {t: [] for t in present}
    wrong_type: set[str] = set()
    for msg in read_bag(path, topics=present):
        if msg.msgtype != CONTRACT_TOPICS[msg.topic]:
            wrong_type.add(f"{msg.topic} is {msg.msgtype}, expected {CONTRACT_TOPICS[msg.topic]}")
            continue
        raw[msg.topic].append((msg.timestamp_ns, msg.message))
    for text in sorted(wrong_type):
        warnings.append(f"{path}: {text}; topic ignored")
    if wrong_type:
        bad = {w.split(" is ")[0] for w in wrong_type}
        missing = tuple(sorted(set(missing) | bad, key=list(CONTRACT_TOPICS).index))
        for topic in bad:
            raw[topic] = []
    if missing:
        warnings.append(f"{path}: bag lacks topic(s) {', '.join(missing)}")

    to_s, time_base = _time_base(raw)
    segments = _segments(raw)
    if len(segments) > 1:
        warnings.append(f"{path}: the simulator's clock went back {len(segments) - 1} time(s) "
                        "(a reset or another kick); the kicks follow one another on the "
                        "bag's log time")

    # /joint_states -> angles, rail, rates, effort
    joint_angles = joint_rates = joint_effort = None
    js = raw.get(JOINT_STATES.name, [])
    if js:
        names = list(js[0][1].name)
        index = {n: i for i, n in enumerate(names)}
        if not all(j in index for j in PLAN_JOINTS):
            warnings.append(f"{path}: {JOINT_STATES.name} names {names} lack one of "
                            f"{list(PLAN_JOINTS)}; joint figures skipped")
        else:
            cols = [index[j] for j in PLAN_JOINTS] + ([index[RAIL_JOINT]] if RAIL_JOINT in index
                                                      else [])
            t = np.array([to_s(_sample_ns(ns, m, segments)) for ns, m in js])
            pos = np.array([_rows(m.position, len(names))[cols] if len(m.position) else
                            np.full(len(cols), math.nan) for _, m in js])
            vel = np.array([_rows(m.velocity, len(names))[cols] if len(m.velocity) else
                            np.full(len(cols), math.nan) for _, m in js])
            eff = np.array([_rows(m.effort, len(names))[cols[:3]] if len(m.effort) else
                            np.full(3, math.nan) for _, m in js])
            if RAIL_JOINT not in index:
                warnings.append(f"{path}: {JOINT_STATES.name} has no '{RAIL_JOINT}' joint; "
                                "posture figures skipped")
                pos = np.column_stack([pos, np.full(len(t), math.nan)])
                vel = np.column_stack([vel, np.full(len(t), math.nan)])
            order = np.argsort(t, kind="stable")
            joint_angles = Signal(t[order], pos[order])
            joint_rates = Signal(t[order], vel[order])
            if np.isfinite(eff).any():
                joint_effort = Signal(t[order], eff[order])

    force = None
    wr = raw.get(TOE_WRENCH.name, [])
    if wr:
        t = np.array([to_s(_sample_ns(ns, m, segments)) for ns, m in wr])
        order = np.argsort(t, kind="stable")
        f = np.array([[m.wrench.force.y, m.wrench.force.x] for _, m in wr], dtype=float)
        force = Signal(t[order], f[order])

    commands = _torque_signal(raw.get(EFFORT_COMMANDS.name, []), to_s,
                              EFFORT_COMMANDS.name, path, warnings)
    requests = _torque_signal(raw.get(TORQUE_REQUEST.name, []), to_s,
                              TORQUE_REQUEST.name, path, warnings)
    plan_points = _plan_points(raw.get(PLAN.name, []), path, warnings)
    faults, budget_used, diagnostics = _diagnostics(raw.get(DIAGNOSTICS.name, []), to_s)

    posture = cog = None
    if joint_angles is not None and np.isfinite(joint_angles.y[:, 3]).all():
        z = model.absolute_from_joint(joint_angles.y[:, :3], joint_angles.y[:, 3])
        posture = Signal(joint_angles.t, z)
        cog = Signal(joint_angles.t, _cog(params, joint_angles, joint_rates))
    normal = Signal(force.t, force.y[:, 0]) if force is not None else None
    takeoff_time, takeoff_velocity, window = _takeoff(
        params, joint_angles, joint_rates, normal, seen_through=_seen_through(raw, params))
    # a timed plan reaches the actuators on /kick/timed_trajectory: its commands topic holds
    # only the disarm zeros, and the drivers' own torques (joint states) are the kick's
    if commands is not None and (joint_effort is None or np.any(commands.y != 0.0)):
        torque, step = commands, True
    else:
        torque, step = joint_effort, False
    series = KickSeries(label="recorded", posture=posture, torque=torque, torque_is_step=step,
                        normal_force=normal, impact=None, reactions=None, cog=cog,
                        takeoff_time=takeoff_time, takeoff_velocity=takeoff_velocity,
                        contact_window=window)
    for topic, sig in ((JOINT_STATES.name, joint_angles), (TOE_WRENCH.name, force)):
        gaps = sig.gaps() if sig is not None else []
        if gaps:
            spans = ", ".join(f"{a:.4f}-{b:.4f} s" for a, b in gaps[:4])
            more = f" and {len(gaps) - 4} more" if len(gaps) > 4 else ""
            warnings.append(f"{path}: {topic} has gaps longer than 3 sample periods: "
                            f"{spans}{more}; figures show them as breaks")
    rec = Recording(path=path, counts=dict(counts), missing=missing, series=series,
                    joint_angles=joint_angles, joint_effort=joint_effort, commands=commands,
                    requests=requests, plan_points=plan_points, faults=faults,
                    budget_used=budget_used, diagnostics=diagnostics, time_base=time_base)
    return rec, warnings


def _seen_through(raw: dict[str, list[tuple[int, Any]]],
                  params: RobotParams) -> dict[str, Any] | None:
    """The monitor's take-off settings of a leg seen through the motor bridge's drivers
    (12-bit rates, a force sensor not sampled with them), if the bag holds its status."""
    if not any(str(st.name) == MOTOR_BRIDGE_STATUS
               for _, arr in raw.get(DIAGNOSTICS.name, []) for st in arr.status):
        return None
    from kick_ros.hardware.motors import default_motors_file, load_motors
    from kick_ros.hardware.resolution import monitor_parameters

    return monitor_parameters(load_motors(default_motors_file()), params)


def _segments(raw: dict[str, list[tuple[int, Any]]]) -> list["ClockSegment"]:
    """The clock segments of a bag on sim time (none for a bag on the wall clock, or
    one segment with no offset: stamps are then log times as they are)."""
    from kick_ros.bag.logtime import clock_segments

    clock = raw.get(CLOCK.name, [])
    if not clock or max(ns for ns, _ in clock) >= _SIM_TIME_LIMIT_NS:
        return []
    segments = clock_segments((ns, _stamp_ns(m.clock)) for ns, m in clock)
    return segments if len(segments) > 1 or segments[0].offset_ns else []


def _time_base(raw: dict[str, list[tuple[int, Any]]]):
    stamps = [ns for msgs in raw.values() for ns, _ in msgs]
    if not stamps:
        return (lambda ns: ns * 1e-9), "no messages"
    if max(stamps) < _SIM_TIME_LIMIT_NS:
        return (lambda ns: ns * 1e-9), "log times are sim time (s from the kick's start)"
    clock = raw.get(CLOCK.name, [])
    if clock:
        offset = int(np.median([ns - _stamp_ns(m.clock) for ns, m in clock]))
        return (lambda ns: (ns - offset) * 1e-9), \
            (f"wall-clock log times mapped to sim time by {CLOCK.name} (offset "
             f"{offset * 1e-9:.6f} s)")
    timed = [_stamp_ns(m.header.stamp) for _, m in raw.get(TIMED_TRAJECTORY.name, [])
             if len(m.points) and _stamp_ns(m.header.stamp)]
    if timed:
        origin = timed[0]
        return (lambda ns: (ns - origin) * 1e-9), \
            (f"wall-clock log times counted from the timed plan's start on "
             f"{TIMED_TRAJECTORY.name} (its stamp)")
    cmds = raw.get(EFFORT_COMMANDS.name, [])
    nonzero = [ns for ns, m in cmds if np.any(np.asarray(m.data, dtype=float) != 0.0)]
    origin = min(nonzero) if nonzero else min(stamps)
    what = "the first nonzero command" if nonzero else "the first message"
    return (lambda ns: (ns - origin) * 1e-9), f"wall-clock log times counted from {what}"


def _torque_signal(msgs, to_s, topic: str, path: Path, warnings: list[str]) -> Signal | None:
    if not msgs:
        return None
    good = [(to_s(ns), np.asarray(m.data, dtype=float)) for ns, m in msgs]
    bad = sum(1 for _, d in good if d.shape != (3,))
    good = [(t, d) for t, d in good if d.shape == (3,)]
    if bad:
        warnings.append(f"{path}: {topic}: {bad} message(s) without exactly 3 torques ignored")
    if not good:
        return None
    t = np.array([g[0] for g in good])
    order = np.argsort(t, kind="stable")
    return Signal(t[order], np.array([g[1] for g in good])[order])


def _plan_points(msgs, path: Path, warnings: list[str]) -> PlanPoints | None:
    if not msgs:
        return None
    msg = msgs[-1][1]
    names = list(msg.joint_names)
    index = {n: i for i, n in enumerate(names)}
    if not all(j in index for j in PLAN_JOINTS) or not msg.points:
        warnings.append(f"{path}: /kick/plan has joint_names {names} or no points; ignored")
        return None
    cols = [index[j] for j in PLAN_JOINTS]

    def grab(field: str) -> np.ndarray:
        return np.array([_rows(getattr(p, field), len(names))[cols] if len(getattr(p, field))
                         else np.full(3, math.nan) for p in msg.points])

    t = np.array([_stamp_ns(p.time_from_start) * 1e-9 for p in msg.points])
    return PlanPoints(t=t, positions=grab("positions"), velocities=grab("velocities"),
                      effort=grab("effort"))


def _diagnostics(msgs, to_s) -> tuple[tuple[Fault, ...], Signal | None, dict[str, str]]:
    faults: list[Fault] = []
    last_key: dict[str, tuple[str, str] | None] = {}
    used_t: list[float] = []
    used: list[float] = []
    values: dict[str, str] = {}
    for ns, arr in msgs:
        t = to_s(ns)
        for st in arr.status:
            kv = {k.key: k.value for k in st.values}
            values.update(kv)
            name = str(st.name)
            if _level(st.level) == _ERROR_LEVEL:
                key = (kv.get("fault_reason") or str(st.message), kv.get("fault_detail", ""))
                if last_key.get(name) != key:
                    faults.append(Fault(t=t, name=name, message=str(st.message)))
                last_key[name] = key
            else:
                last_key[name] = None
            if "budget_used_n2m2s" in kv:
                try:
                    used.append(float(kv["budget_used_n2m2s"]))
                    used_t.append(t)
                except ValueError:
                    pass
    budget = Signal(np.array(used_t), np.array(used)) if used else None
    return tuple(faults), budget, values


def _cog(params: RobotParams, angles: Signal, rates: Signal | None) -> np.ndarray:
    """G_y (m) and dG_y/dt (m/s) of the whole leg at each joint-state sample."""
    from kick_ros.core.simulate import precompute

    z = model.absolute_from_joint(angles.y[:, :3], angles.y[:, 3])
    cogs = model.body_cogs(params, z)
    m = params.m
    gy = cogs[:, :, 1] @ m / m.sum()
    dgy = np.full(len(angles), math.nan)
    if rates is not None and np.isfinite(rates.y).all():
        _, dz = z, model.absolute_from_joint(rates.y[:, :3], rates.y[:, 3])
        pre = precompute(params)
        x = np.zeros(8)
        for k in range(len(angles)):
            x[:4] = z[k]
            x[4:] = dz[k]
            dgy[k] = model.cog_velocity_y(x, pre)
    return np.column_stack([gy, dgy])
