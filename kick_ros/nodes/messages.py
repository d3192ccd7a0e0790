"""Message builders and readers of the wire contract (shared/design/architecture.md).

Conversions between the core's numbers and the ROS messages the nodes exchange:

* a :class:`~kick_ros.core.plan.KickPlan` to the ``/kick/plan`` ``JointTrajectory``
  (predicted positions and velocities from the simulator, planned efforts) and back to
  arrays and to the initial posture;
* joint states, the toe wrench, ``/clock``, torque commands;
* the ``MarkerArray`` that shows the leg in Foxglove or RViz;
* a message class from its type name (playback).

Times on the wire are integer nanoseconds of sim time; angles are the relative joint
angles (ankle, knee, hip) of model.md, the rail is the torso height y4 in m.
"""
from __future__ import annotations

import importlib
import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Point, WrenchStamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import ColorRGBA, Float64MultiArray
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from visualization_msgs.msg import Marker, MarkerArray

from ..contract import PLAN_JOINTS, STATE_JOINTS, WALL_FRAME
from ..core import model
from ..core.errors import PlanError
from ..core.params import RobotParams
from ..core.plan import KickPlan

__all__ = [
    "TrajectoryArrays", "clock_msg", "command_msg", "duration_s", "held_profile_from_msg",
    "held_trajectory_msg", "initial_phi_from_plan_msg", "joint_state_msg", "leg_markers",
    "message_class", "plan_sample_times", "plan_to_trajectory_msg",
    "stamp_ns", "time_msg", "trajectory_arrays", "trajectory_msg", "wrench_msg",
]

_NS = 1_000_000_000


# ------------------------------------------------------------------ time
def time_msg(ns: int) -> Time:
    """``builtin_interfaces/Time`` of ``ns`` nanoseconds (>= 0)."""
    ns = int(ns)
    return Time(sec=ns // _NS, nanosec=ns % _NS)


def stamp_ns(stamp: Any) -> int:
    """Nanoseconds of a ``Time`` (or anything with ``sec`` and ``nanosec``)."""
    return int(stamp.sec) * _NS + int(stamp.nanosec)


def duration_s(d: Any) -> float:
    """Seconds of a ``Duration``."""
    return int(d.sec) + 1e-9 * int(d.nanosec)


def clock_msg(ns: int) -> Clock:
    """``/clock`` at ``ns`` nanoseconds of sim time."""
    return Clock(clock=time_msg(ns))


# ------------------------------------------------------------------ state and commands
def joint_state_msg(ns: int, theta: Sequence[float], rail: float, dtheta: Sequence[float],
                    drail: float, tau: Sequence[float]) -> JointState:
    """``/joint_states``: names ankle, knee, hip, rail; relative angles (rad) and y4 (m),
    their rates, efforts = applied torques (N m), rail effort 0."""
    msg = JointState()
    msg.header.stamp = time_msg(ns)
    msg.name = list(STATE_JOINTS)
    msg.position = [float(theta[0]), float(theta[1]), float(theta[2]), float(rail)]
    msg.velocity = [float(dtheta[0]), float(dtheta[1]), float(dtheta[2]), float(drail)]
    msg.effort = [float(tau[0]), float(tau[1]), float(tau[2]), 0.0]
    return msg


def wrench_msg(ns: int, f_t: float, f_n: float, *, frame_id: str = WALL_FRAME) -> WrenchStamped:
    """``/toe_force/wrench``: the wall's force on the toe, ``force.x = f_T``,
    ``force.y = f_N`` (N); a point contact has no moment."""
    msg = WrenchStamped()
    msg.header.stamp = time_msg(ns)
    msg.header.frame_id = frame_id
    msg.wrench.force.x = float(f_t)
    msg.wrench.force.y = float(f_n)
    return msg


def command_msg(tau: Sequence[float]) -> Float64MultiArray:
    """``[tau_ankle, tau_knee, tau_hip]`` in N m (``/kick/torque_request`` and
    ``/effort_controller/commands``)."""
    return Float64MultiArray(data=[float(v) for v in tau])


# ------------------------------------------------------------------ the plan
def plan_sample_times(plan: KickPlan, rate_hz: float, end_s: float) -> np.ndarray:
    """Times of the plan's points: the grid ``k / rate`` from 0 to ``end_s`` rounded up, plus
    ``t_f`` itself when it is not on the grid (so the planned efforts end at zero exactly)."""
    if not (math.isfinite(rate_hz) and rate_hz > 0.0):
        raise PlanError(f"rate_hz: expected a positive number of Hz, got {rate_hz!r}")
    end = max(float(end_s), plan.t_f)
    n = int(math.ceil(end * rate_hz - 1e-9))
    grid = np.arange(n + 1) / rate_hz
    if np.min(np.abs(grid - plan.t_f)) > 1e-9:
        grid = np.sort(np.append(grid, plan.t_f))
    return grid


def trajectory_msg(times: Sequence[float], theta: np.ndarray, dtheta: np.ndarray,
                   effort: np.ndarray) -> JointTrajectory:
    """A ``JointTrajectory`` of joints ankle, knee, hip from arrays (n,), (n, 3) x 3.

    Raises PlanError unless the times strictly increase from 0.
    """
    times = np.asarray(times, dtype=float)
    if times.ndim != 1 or times.size < 2 or times[0] != 0.0 or np.any(np.diff(times) <= 0.0):
        raise PlanError("plan points: times must start at 0 and strictly increase")
    ns = np.round(times * _NS).astype(np.int64)
    if np.any(np.diff(ns) <= 0):
        raise PlanError("plan points: two times within one nanosecond")
    msg = JointTrajectory()
    msg.joint_names = list(PLAN_JOINTS)
    for k in range(times.size):
        pt = JointTrajectoryPoint()
        pt.positions = [float(v) for v in theta[k]]
        pt.velocities = [float(v) for v in dtheta[k]]
        pt.effort = [float(v) for v in effort[k]]
        pt.time_from_start = Duration(sec=int(ns[k] // _NS), nanosec=int(ns[k] % _NS))
        msg.points.append(pt)
    return msg


def plan_to_trajectory_msg(plan: KickPlan, params: RobotParams | None = None, *,
                           rate_hz: float = 1000.0, end_s: float | None = None
                           ) -> tuple[JointTrajectory, Any]:
    """``/kick/plan`` for ``plan``: points at :func:`plan_sample_times` (to ``end_s``,
    default the predicted take-off or t_f, whichever is later) with the simulator's
    predicted joint angles and rates and the planned torque at each point.

    Returns ``(message, KickResult)`` (the prediction, its trajectory at the points).
    """
    from ..core.simulate import simulate  # compiled kernels: import on use

    params = params or RobotParams()
    exact = simulate(plan, params)
    if end_s is None:
        end_s = max(plan.t_f, exact.takeoff_time or 0.0)
    times = plan_sample_times(plan, rate_hz, end_s)
    horizon = float(times[-1])
    grid = simulate(plan, params, horizon=max(horizon, 1e-6), sample_rate_hz=rate_hz,
                    stop_at_takeoff=False).trajectory
    theta = np.zeros((times.size, 3))
    dtheta = np.zeros((times.size, 3))
    on_grid = np.round(times * rate_hz).astype(int)
    exact_grid = np.abs(on_grid / rate_hz - times) <= 1e-9
    theta[exact_grid] = grid.theta[on_grid[exact_grid]]
    dtheta[exact_grid] = grid.dtheta[on_grid[exact_grid]]
    for k in np.flatnonzero(~exact_grid):  # t_f off the grid: one more exact sample
        t_k = float(times[k])
        at = simulate(plan, params, horizon=t_k, sample_rate_hz=1.0 / t_k,
                      stop_at_takeoff=False).trajectory
        theta[k], dtheta[k] = at.theta[-1], at.dtheta[-1]
    effort = plan.torque(times)
    return trajectory_msg(times, theta, dtheta, effort), exact


@dataclass(frozen=True)
class TrajectoryArrays:
    """The points of a ``JointTrajectory`` in the plan's joint order.

    Attributes:
        times: time_from_start of each point, s (n,).
        positions, velocities, efforts: (n, 3) in the order ankle, knee, hip (rad, rad/s,
            N m); a field a point does not carry is NaN.
    """

    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    efforts: np.ndarray


def trajectory_arrays(msg: Any) -> TrajectoryArrays:
    """Arrays of a ``JointTrajectory`` (rclpy or rosbags message), reordered to ankle, knee,
    hip. Raises PlanError if a joint is missing or there are no points."""
    names = list(msg.joint_names)
    try:
        order = [names.index(j) for j in PLAN_JOINTS]
    except ValueError:
        raise PlanError(f"joint_names {names}: expected {list(PLAN_JOINTS)}") from None
    n = len(msg.points)
    if n == 0:
        raise PlanError("points: the trajectory has no points")
    out = {k: np.full((n, 3), np.nan) for k in ("positions", "velocities", "effort")}
    times = np.zeros(n)
    for i, pt in enumerate(msg.points):
        times[i] = duration_s(pt.time_from_start)
        for key in out:
            values = list(getattr(pt, key))
            if len(values) == len(names):
                out[key][i] = [values[j] for j in order]
    return TrajectoryArrays(times, out["positions"], out["velocities"], out["effort"])


def initial_phi_from_plan_msg(msg: Any) -> np.ndarray:
    """Absolute initial angles phi_1..phi_3 (rad) from point 0's joint positions."""
    arrays = trajectory_arrays(msg)
    theta0 = arrays.positions[0]
    if not np.all(np.isfinite(theta0)):
        raise PlanError("points[0].positions: expected 3 finite joint angles")
    return model.absolute_from_joint(theta0, 0.0)[1:4]


# ------------------------------------------------------------------ markers
def _color(r: float, g: float, b: float, a: float = 1.0) -> ColorRGBA:
    return ColorRGBA(r=r, g=g, b=b, a=a)


def leg_markers(params: RobotParams, z: Sequence[float], ns_time: int, *,
                frame_id: str = WALL_FRAME, in_contact: bool = False,
                namespace: str = "kick_leg") -> MarkerArray:
    """The leg as markers: links (line strip toe - ankle - knee - hip - torso top), joints
    (spheres), the whole-leg COG (sphere) and the wall (a thin box along y = 0, red while
    the toe presses on it). ``z = [y4, phi1, phi2, phi3]``."""
    z = np.asarray(z, dtype=float)
    pts = model.body_points(params, z)
    cogs = model.body_cogs(params, z)
    m = params.m
    cog = (cogs * m[:, None]).sum(axis=0) / m.sum()
    stamp = time_msg(ns_time)

    def marker(mid: int, kind: int) -> Marker:
        mk = Marker()
        mk.header.stamp = stamp
        mk.header.frame_id = frame_id
        mk.ns = namespace
        mk.id = mid
        mk.type = kind
        mk.action = Marker.ADD
        mk.pose.orientation.w = 1.0
        return mk

    links = marker(0, Marker.LINE_STRIP)
    links.scale.x = 0.015
    links.color = _color(0.2, 0.4, 0.9)
    links.points = [Point(x=float(p[0]), y=float(p[1]), z=0.0) for p in pts]
    joints = marker(1, Marker.SPHERE_LIST)
    joints.scale.x = joints.scale.y = joints.scale.z = 0.03
    joints.color = _color(0.1, 0.1, 0.1)
    joints.points = [Point(x=float(p[0]), y=float(p[1]), z=0.0) for p in pts[:4]]
    centre = marker(2, Marker.SPHERE)
    centre.scale.x = centre.scale.y = centre.scale.z = 0.04
    centre.color = _color(0.9, 0.6, 0.1)
    centre.pose.position = Point(x=float(cog[0]), y=float(cog[1]), z=0.0)
    wall = marker(3, Marker.CUBE)
    wall.scale.x, wall.scale.y, wall.scale.z = 1.2, 0.01, 0.05
    wall.pose.position = Point(x=0.0, y=-0.005, z=0.0)
    wall.color = _color(0.8, 0.1, 0.1) if in_contact else _color(0.5, 0.5, 0.5)
    return MarkerArray(markers=[links, joints, centre, wall])


# ------------------------------------------------------------------ types by name
def message_class(type_name: str) -> type:
    """The rclpy message class of ``pkg/msg/Name`` (or ``pkg/Name``)."""
    parts = type_name.split("/")
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    if len(parts) != 3 or not all(parts):
        raise ValueError(f"message type {type_name!r}: expected pkg/msg/Name")
    try:
        module = importlib.import_module(f"{parts[0]}.{parts[1]}")
        return getattr(module, parts[2])
    except (ImportError, AttributeError):
        raise ValueError(f"message type {type_name!r}: not installed") from None


# ------------------------------------------------------------------ timed execution
def held_trajectory_msg(times_s: Sequence[float], efforts_nm: np.ndarray, *,
                        start_ns: int = 0) -> JointTrajectory:
    """A held-effort ``JointTrajectory`` (``/kick/trajectory_request``,
    ``/kick/timed_trajectory``): joints ankle, knee, hip, point k's ``effort`` held from its
    ``time_from_start`` to the next point's, header stamp = the start on the actuators'
    clock (ns). No positions: it is a torque plan, not a motion."""
    times = np.asarray(times_s, dtype=float)
    ns = np.round(times * _NS).astype(np.int64)
    if times.ndim != 1 or times.size < 2 or np.any(np.diff(ns) <= 0) or ns[0] < 0:
        raise PlanError("held trajectory: times must start >= 0 and strictly increase")
    msg = JointTrajectory()
    msg.header.stamp = time_msg(start_ns)
    msg.joint_names = list(PLAN_JOINTS)
    for k in range(times.size):
        pt = JointTrajectoryPoint()
        pt.effort = [float(v) for v in efforts_nm[k]]
        pt.time_from_start = Duration(sec=int(ns[k] // _NS), nanosec=int(ns[k] % _NS))
        msg.points.append(pt)
    return msg


def held_profile_from_msg(msg: Any, *, start_s: float | None = None) -> Any:
    """The :class:`kick_ros.actuator.HeldProfile` of a held-effort ``JointTrajectory``
    (start = its header stamp unless ``start_s`` is given). Raises PlanError naming what is
    wrong (joint names, a missing or non-finite effort, times not increasing)."""
    from ..actuator import HeldProfile, ProfileError

    names = list(msg.joint_names)
    if names != list(PLAN_JOINTS):
        raise PlanError(f"joint_names {names}: expected {list(PLAN_JOINTS)}")
    n = len(msg.points)
    times = np.zeros(n)
    efforts = np.zeros((n, 3))
    for k, pt in enumerate(msg.points):
        if pt.time_from_start.nanosec >= _NS:
            raise PlanError(f"points[{k}].time_from_start.nanosec >= 1e9")
        times[k] = duration_s(pt.time_from_start)
        if len(pt.effort) != 3:
            raise PlanError(f"points[{k}].effort: {len(pt.effort)} values, expected 3")
        efforts[k] = list(pt.effort)
    start = stamp_ns(msg.header.stamp) * 1e-9 if start_s is None else float(start_s)
    try:
        return HeldProfile(start, times, efforts)
    except ProfileError as exc:
        raise PlanError(str(exc)) from None
