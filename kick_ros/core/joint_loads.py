"""The forces in the joints over a kick (the paper's Q^c), from Newton-Euler per link.

Given the simulated motion (generalised coordinates ``z = [y4, phi1, phi2, phi3]``, their
rates and accelerations), the torques and the wall force on the toe, every link's centre
of gravity acceleration follows from the chain's kinematics (shared/design/model.md):
``O_4 = (0, y4)``, ``O_i = O_{i+1} - l_i e_i``, ``G_i = O_i + s_i e_i`` with
``e_i = (-sin phi_i, cos phi_i)``, so ``d^2 e_i/dt^2 = -e_i dphi_i^2 - u_i ddphi_i`` with
``u_i = (cos phi_i, sin phi_i)``.

Newton on each link, with ``F_i`` the force **on body i by body i+1** at the joint ``P_i``
(ankle i = 1, knee 2, hip 3) and ``W = (f_T, f_N)`` the wall's force on the toe ``O_1``::

    body 1:    m_1 a_G1 = W + F_1
    body i:    m_i a_Gi = F_i - F_{i-1}        (i = 2, 3)
    torso:     m_4 a_G4 = -F_3 + (R_x, 0)      (the rail takes x only)

gives the joint forces link by link from the toe up. Euler on each link about its centre
of gravity is then **not used** to find them: it is left over as a check of the motion,
``I_i ddphi_i = tau_i - tau_{i-1} + (P_i - G_i) x F_i - (O_i - G_i) x F_{i-1}`` (``tau_0 = 0``,
``F_0 = -W``), and so is the torso's y equation, ``m_4 ddy_4 = -F_3y``. Their residuals
(:attr:`JointLoads.moment_residual`, :attr:`JointLoads.rail_y_residual`) vanish to rounding
when the accelerations come from the same multibody model.

The independent check is the paper's own 12-coordinate formulation
(:mod:`kick_ros.core.oracle`), whose Lagrange multipliers are these forces
(``Q^c = -C_q^T lambda``): :func:`oracle_loads_at` solves it at given states.

Units: N, N m, m, s, rad.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
from numba import njit

from . import model
from .errors import SimulationError
from .params import RobotParams
from .plan import KickPlan
from .simulate import DEFAULT_ATOL, DEFAULT_RTOL, Trajectory, precompute, simulate

__all__ = ["JointLoads", "PeakLoads", "JOINTS", "newton_euler_loads", "trajectory_accelerations",
           "loads_of_trajectory", "kick_joint_loads", "peak_loads", "oracle_loads_at",
           "oracle_comparable", "ANALYSIS_RATE_HZ"]

#: Joint names in the order of the force arrays (body i+1 on body i at P_i).
JOINTS = ("ankle", "knee", "hip")
#: Sample rate of :func:`kick_joint_loads` (0.5 us: an impact of 1 ms is 2,000 samples, so a
#: sampled peak is within ~1e-6 of the true one for a half-sine pulse).
ANALYSIS_RATE_HZ = 2_000_000.0


@dataclass(frozen=True)
class JointLoads:
    """Joint forces along a motion; one row per sample.

    Attributes:
        t: sample times, s (n,).
        force: force on body i by body i+1 at joint i (ankle, knee, hip), N, shape (n, 3, 2)
            as (x along the wall, y away from it). The force on body i+1 is its negative.
        rail_force_x: the rail's x force on the torso, N (n,).
        f_N, f_T: the wall's force on the toe, N (n,).
        moment_residual: Euler's equation of bodies 1..3 about their centres of gravity, left
            side minus right side, N m, shape (n, 3).
        rail_y_residual: ``m_4 ddy_4 + F_3y``, N (n,): the rail carries no y force.
        in_contact: the toe presses on the wall (n,).
    """

    t: np.ndarray
    force: np.ndarray
    rail_force_x: np.ndarray
    f_N: np.ndarray
    f_T: np.ndarray
    moment_residual: np.ndarray
    rail_y_residual: np.ndarray
    in_contact: np.ndarray

    @property
    def magnitude(self) -> np.ndarray:
        """|F_i| per joint, N, shape (n, 3)."""
        return np.hypot(self.force[..., 0], self.force[..., 1])


@dataclass(frozen=True)
class PeakLoads:
    """The largest joint force of each joint over an interval.

    Attributes:
        peak: max |F_i| per joint (ankle, knee, hip), N.
        time: when each peak occurs, s.
        f_N_at_peak: the wall's normal force at that instant, N.
        peak_f_N: the largest normal force over the interval, N.
        window: ``(t_start, t_end)`` of the interval, s.
    """

    peak: tuple[float, float, float]
    time: tuple[float, float, float]
    f_N_at_peak: tuple[float, float, float]
    peak_f_N: float
    window: tuple[float, float]

    @property
    def largest(self) -> float:
        """The largest of the three joints' peaks, N."""
        return float(max(self.peak))

    def to_json_dict(self) -> dict[str, Any]:
        return {"peak_n": dict(zip(JOINTS, self.peak)), "time_s": dict(zip(JOINTS, self.time)),
                "f_N_at_peak_n": dict(zip(JOINTS, self.f_N_at_peak)),
                "largest_n": self.largest, "peak_f_N_n": self.peak_f_N,
                "window_s": list(self.window)}


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def newton_euler_loads(params: RobotParams, z, dz, ddz, tau, f_N, f_T, *, t=None,
                       in_contact=None) -> JointLoads:
    """Joint forces by Newton on each link, and Euler's residuals (see the module docstring).

    Args:
        params: the leg.
        z, dz, ddz: coordinates ``[y4, phi1..3]`` (m, rad), rates, accelerations, (n, 4).
        tau: joint torques ankle, knee, hip, N m, (n, 3).
        f_N, f_T: wall force on the toe (normal +y, tangential +x), N, (n,).
        t: sample times, s (default: the sample index).
        in_contact: flags (default: f_N > 0).
    """
    z, dz, ddz = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (z, dz, ddz))
    tau = np.atleast_2d(np.asarray(tau, dtype=float))
    f_N = np.atleast_1d(np.asarray(f_N, dtype=float))
    f_T = np.atleast_1d(np.asarray(f_T, dtype=float))
    n = z.shape[0]
    l, m, s, inertia = params.l, params.m, params.s, params.inertia
    phi, w, al = z[:, 1:4], dz[:, 1:4], ddz[:, 1:4]
    e = np.stack([-np.sin(phi), np.cos(phi)], axis=-1)          # (n, 3, 2)
    u = np.stack([np.cos(phi), np.sin(phi)], axis=-1)
    edd = -e * (w ** 2)[..., None] - u * al[..., None]          # d^2 e / dt^2
    a_O = np.zeros((n, 4, 2))                                   # O_1..O_4
    a_O[:, 3, 1] = ddz[:, 0]
    for i in (2, 1, 0):
        a_O[:, i] = a_O[:, i + 1] - l[i] * edd[:, i]
    a_G = a_O[:, :3] + s[:3, None] * edd                         # bodies 1..3
    W = np.stack([f_T, f_N], axis=-1)
    F = np.zeros((n, 3, 2))
    below = -W                                                  # F_0 = -W
    for i in range(3):
        F[:, i] = m[i] * a_G[:, i] + below
        below = F[:, i]
    res = np.zeros((n, 3))
    tau_pad = np.concatenate([np.zeros((n, 1)), tau], axis=1)
    F_below = np.concatenate([-W[:, None, :], F[:, :2]], axis=1)  # F_{i-1} with F_0 = -W
    for i in range(3):
        rhs = (tau_pad[:, i + 1] - tau_pad[:, i]
               + _cross((l[i] - s[i]) * e[:, i], F[:, i])
               - _cross(-s[i] * e[:, i], F_below[:, i]))
        res[:, i] = inertia[i] * al[:, i] - rhs
    rail_y = m[3] * ddz[:, 0] + F[:, 2, 1]
    rail_x = F[:, 2, 0]  # m_4 a_G4x = 0 = -F_3x + R_x
    return JointLoads(
        t=np.arange(n, dtype=float) if t is None else np.asarray(t, dtype=float),
        force=F, rail_force_x=rail_x, f_N=f_N, f_T=f_T, moment_residual=res,
        rail_y_residual=rail_y,
        in_contact=(f_N > 0.0) if in_contact is None else np.asarray(in_contact, dtype=bool))


@njit(cache=True)
def _accelerations(xs, tau, modes, pre, out_acc, out_f):
    acc = np.empty(4)
    for k in range(xs.shape[0]):
        fN, fT, _ = model.dynamics(xs[k], tau[k], modes[k], pre, acc)
        for i in range(4):
            out_acc[k, i] = acc[i]
        out_f[k, 0] = fN
        out_f[k, 1] = fT


def trajectory_accelerations(params: RobotParams, traj: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    """Generalised accelerations (n, 4) and wall force ``(f_N, f_T)`` (n, 2) along ``traj``,
    from the multibody model at each sample's state, torque and contact mode."""
    xs = np.ascontiguousarray(np.column_stack([traj.y4, traj.phi, traj.dy4, traj.dphi]))
    acc = np.zeros((xs.shape[0], 4))
    f = np.zeros((xs.shape[0], 2))
    _accelerations(xs, np.ascontiguousarray(traj.tau), np.ascontiguousarray(traj.mode, dtype=np.int64),
                   precompute(params), acc, f)
    return acc, f


def loads_of_trajectory(params: RobotParams, traj: Trajectory) -> JointLoads:
    """:func:`newton_euler_loads` along a simulated trajectory."""
    acc, f = trajectory_accelerations(params, traj)
    z = np.column_stack([traj.y4, traj.phi])
    dz = np.column_stack([traj.dy4, traj.dphi])
    return newton_euler_loads(params, z, dz, acc, traj.tau, f[:, 0], f[:, 1], t=traj.t,
                              in_contact=traj.in_contact)


def peak_loads(loads: JointLoads, *, t_start: float = 0.0, t_end: float = math.inf) -> PeakLoads:
    """Largest |F_i| of each joint over samples with ``t_start <= t <= t_end``."""
    sel = (loads.t >= t_start) & (loads.t <= t_end)
    if not sel.any():
        raise SimulationError(f"peak_loads: no sample in [{t_start}, {t_end}] s")
    mag = loads.magnitude[sel]
    t = loads.t[sel]
    fN = loads.f_N[sel]
    k = np.argmax(mag, axis=0)
    return PeakLoads(peak=tuple(float(mag[k[i], i]) for i in range(3)),  # type: ignore[arg-type]
                     time=tuple(float(t[k[i]]) for i in range(3)),  # type: ignore[arg-type]
                     f_N_at_peak=tuple(float(fN[k[i]]) for i in range(3)),  # type: ignore[arg-type]
                     peak_f_N=float(np.max(fN)), window=(float(t[0]), float(t[-1])))


def kick_joint_loads(plan: KickPlan, params: RobotParams | None = None, *,
                     horizon: float = 0.2, sample_rate_hz: float = ANALYSIS_RATE_HZ,
                     rtol: float = DEFAULT_RTOL, atol: float = DEFAULT_ATOL):
    """Simulate ``plan`` densely from 0 to ``horizon`` and return ``(result, loads)``.

    ``result`` is the :class:`~kick_ros.core.simulate.KickResult` (take-off facts, trajectory),
    ``loads`` the :class:`JointLoads` at every sample.
    """
    params = params or RobotParams()
    result = simulate(plan, params, horizon=horizon, sample_rate_hz=sample_rate_hz, rtol=rtol,
                      atol=atol)
    assert result.trajectory is not None
    return result, loads_of_trajectory(params, result.trajectory)


def oracle_comparable(params: RobotParams, traj: Trajectory, *, grazing_m: float = 1e-12) -> np.ndarray:
    """Samples (bool mask) that :func:`oracle_loads_at` can solve as the simulator did: after
    t = 0, not in stick (the oracle would pick a slide from the slip's sign), and with the
    toe clear of the wall's surface by more than ``grazing_m`` (within rounding of g_N = 0 the
    two formulations may see opposite signs of g_N)."""
    g_n = traj.y4 - np.sum(params.l[:3] * np.cos(traj.phi), axis=1)
    return (traj.t > 0.0) & (traj.mode != model.STICK) & (np.abs(g_n) > grazing_m)


def oracle_loads_at(plan: KickPlan, params: RobotParams, t: Sequence[float], z, dz, *,
                    contact: Sequence[bool]) -> np.ndarray:
    """Joint forces (n, 3, 2) from the 12-coordinate oracle's Lagrange multipliers, solved at
    the given states (one oracle start per state, so trajectories cannot drift apart).

    ``contact`` says whether the toe is on the wall at each state (g_N < 0 is required then);
    the oracle picks the slide direction from the toe's slip speed, so states in stick
    (zero slip) are not for this function.
    """
    from .oracle import leg_coordinates, oracle_run

    z = np.atleast_2d(np.asarray(z, dtype=float))
    dz = np.atleast_2d(np.asarray(dz, dtype=float))
    out = np.zeros((z.shape[0], 3, 2))
    for k, tk in enumerate(np.asarray(t, dtype=float)):
        q, qd = leg_coordinates(params, z[k, 1:4], z[k, 0], dphi=dz[k, 1:4], dy4=dz[k, 0])
        if bool(contact[k]) != (q[1] < 0.0):
            raise SimulationError(f"oracle_loads_at: state {k} at t = {tk:.9g} s: contact flag "
                                  f"{bool(contact[k])} but g_N = {q[1]:.3g} m")
        tr = oracle_run(q, qd, params, torque=plan.torque, t0=float(tk), t_end=float(tk) + 1e-9,
                        breaks=(plan.t_f,), stop_at_takeoff=False, sample_times=[float(tk)])
        assert tr.samples is not None and tr.samples.t.size == 1
        out[k] = tr.samples.reactions[0, :6].reshape(3, 2)
    return out
