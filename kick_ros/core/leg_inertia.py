"""How the posture shapes a kick: the leg's effective mass at the toe and how close the leg
is to a singular (stretched or folded) configuration.

* **Effective mass along the wall normal** (operational-space inertia),
  ``m_N = 1 / (J_N M(z)^-1 J_N^T)`` with ``J_N = d g_N / d z = [1, l_1 sin phi_1, l_2 sin
  phi_2, l_3 sin phi_3]``: a normal impulse ``P`` on the toe of a leg changes the toe's
  normal speed by ``P / m_N``. An impulse on the rail-mounted leg leaves its y momentum
  changed by exactly ``P`` and its kinetic energy by ``P^2 / (2 m_N)``, which is at least
  the energy of the centre of gravity's motion, ``P^2 / (2 m_total)``: so ``m_N <=
  m_total``, with equality when the leg takes the impulse as one rigid body (every link
  along the normal, the stretched leg).
* **Closeness to singularity**: the toe's position relative to the hip as a function of
  the three joint angles, ``J_theta`` (2 x 3), and its smallest singular value
  ``sigma_min`` (m/rad; 0 when the three links are collinear, stretched or folded) and the
  manipulability ``w = sqrt(det(J_theta J_theta^T))`` (m^2/rad^2).

``M(z)`` is written here from its closed form (kick_ros/core/model.py's docstring) and
checked against the simulator's dynamics by a finite impulse in the tests.

Units: kg, m, rad, s.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import SimulationError
from .model import PRE_C, PRE_D, PRE_I, precompute
from .params import RobotParams
from .plan import KickPlan
from .simulate import simulate

__all__ = ["mass_matrix", "normal_jacobian", "effective_normal_mass", "toe_joint_jacobian",
           "singularity_measures", "PostureAtImpact", "posture_at_impact", "state_at"]


def _chain_constants(params: RobotParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """D (3), C (3x3) and the inertias I_1..3 of the simulator's mass matrix."""
    pre = precompute(params)
    return (pre[PRE_D:PRE_D + 3].copy(), pre[PRE_C:PRE_C + 9].reshape(3, 3).copy(),
            pre[PRE_I:PRE_I + 3].copy())


def mass_matrix(params: RobotParams, z) -> np.ndarray:
    """M(z), kg and kg m and kg m^2, shape (..., 4, 4) for ``z`` of shape (..., 4)."""
    z = np.asarray(z, dtype=float)
    D, C, inertia = _chain_constants(params)
    phi = z[..., 1:4]
    M = np.zeros(z.shape[:-1] + (4, 4))
    M[..., 0, 0] = float(params.m.sum())
    M[..., 0, 1:] = D * np.sin(phi)
    M[..., 1:, 0] = M[..., 0, 1:]
    M[..., 1:, 1:] = C * np.cos(phi[..., :, None] - phi[..., None, :]) + np.diag(inertia)
    return M


def normal_jacobian(params: RobotParams, z) -> np.ndarray:
    """``d g_N / d z`` (..., 4): g_N = y4 - sum l_k cos phi_k."""
    z = np.asarray(z, dtype=float)
    J = np.ones(z.shape[:-1] + (4,))
    J[..., 1:] = params.l[:3] * np.sin(z[..., 1:4])
    return J


def effective_normal_mass(params: RobotParams, z) -> np.ndarray:
    """``1 / (J_N M^-1 J_N^T)`` in kg, shape (...)."""
    M = mass_matrix(params, z)
    J = normal_jacobian(params, z)
    x = np.linalg.solve(M, J[..., None])[..., 0]
    return 1.0 / np.sum(J * x, axis=-1)


def toe_joint_jacobian(params: RobotParams, z) -> np.ndarray:
    """d(toe - hip) / d(theta_ankle, theta_knee, theta_hip), m/rad, shape (..., 2, 3).

    The toe relative to the hip is ``-sum_k l_k e_k``; ``phi_1 = theta_1 + theta_2 +
    theta_3``, ``phi_2 = theta_2 + theta_3``, ``phi_3 = theta_3``.
    """
    z = np.asarray(z, dtype=float)
    phi = z[..., 1:4]
    l = params.l[:3]
    J_phi = np.stack([l * np.cos(phi), l * np.sin(phi)], axis=-2)      # (..., 2, 3)
    T = np.array([[1.0, 1.0, 1.0], [0.0, 1.0, 1.0], [0.0, 0.0, 1.0]])  # dphi / dtheta
    return J_phi @ T


def singularity_measures(params: RobotParams, z) -> tuple[np.ndarray, np.ndarray]:
    """``(sigma_min, manipulability)`` of :func:`toe_joint_jacobian`, shapes (...)."""
    J = toe_joint_jacobian(params, z)
    sv = np.linalg.svd(J, compute_uv=False)
    return sv[..., -1], sv[..., 0] * sv[..., -1]


def state_at(plan: KickPlan, params: RobotParams, t: float, **sim: Any) -> np.ndarray:
    """Mechanical state ``[z, dz]`` (8,) of the kick at time ``t`` > 0 s (one simulation to
    ``t`` sampled at exactly 0 and ``t``)."""
    if not (t > 0.0 and math.isfinite(t)):
        raise SimulationError(f"state_at: t must be a time > 0 s, got {t}")
    # 1 / (1 / t) may round an ulp past t: the horizon leaves room for that sample
    res = simulate(plan, params, horizon=t * (1.0 + 1e-12), sample_rate_hz=1.0 / t, **sim)
    tr = res.trajectory
    assert tr is not None
    if tr.t.size != 2 or abs(tr.t[-1] - t) > 1e-12 * t or tr.y4[-1] == 0.0:
        raise SimulationError(f"state_at: expected samples at 0 and {t} s, got {tr.t.tolist()}")
    return np.concatenate([tr.z[-1], [tr.dy4[-1]], tr.dphi[-1]])


@dataclass(frozen=True)
class PostureAtImpact:
    """The posture of one kick where its contact starts, and over the contact.

    Attributes:
        takeoff_velocity: dG_y/dt at take-off, m/s. J: N^2 m^2 s.
        contact_start, takeoff_time: s. push: the contact starts at t = 0.
        z_impact: coordinates at the contact start (at t = 0 for a push), [y4, phi1..3].
        m_eff_impact: effective normal mass there, kg; ratio to the total mass in
            ``m_eff_ratio_impact``.
        sigma_min_impact, manipulability_impact: m/rad, m^2/rad^2.
        knee_impact: knee angle theta_2 = phi_2 - phi_3 there, rad (0 = straight).
        m_eff_mean_contact, sigma_min_mean_contact: impulse-weighted means over the contact
            (``int x f_N dt / int f_N dt``), kg and m/rad.
        toe_normal_speed_impact: dg_N/dt at the contact start, m/s (< 0: into the wall).
        cog_velocity_before: dG_y/dt at the contact start, m/s.
        rigid_impact_estimate: the take-off velocity of a leg that met the wall as the point
            mass m_eff on an elastic contact, ``dG_y/dt + 2 m_eff |dg_N/dt| / m_total``, m/s
            (nan for a push from t = 0).
    """

    takeoff_velocity: float
    J: float
    contact_start: float
    takeoff_time: float
    push: bool
    z_impact: tuple[float, float, float, float]
    m_eff_impact: float
    m_eff_ratio_impact: float
    sigma_min_impact: float
    manipulability_impact: float
    knee_impact: float
    m_eff_mean_contact: float
    sigma_min_mean_contact: float
    toe_normal_speed_impact: float = math.nan
    cog_velocity_before: float = 0.0
    rigid_impact_estimate: float = math.nan

    def to_json_dict(self) -> dict[str, Any]:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.__dict__.items()}


def posture_at_impact(plan: KickPlan, params: RobotParams | None = None, *,
                      horizon: float = 0.2, sample_rate_hz: float = 200_000.0
                      ) -> PostureAtImpact | None:
    """:class:`PostureAtImpact` of ``plan``, or None if it does not take off.

    The impact posture is the state at the exact contact start (a separate simulation to
    that instant); the means over the contact use samples at ``sample_rate_hz``.
    """
    params = params or RobotParams()
    res = simulate(plan, params, horizon=horizon, sample_rate_hz=sample_rate_hz)
    if not res.takeoff or res.contact_start is None or res.takeoff_time is None:
        return None
    tr = res.trajectory
    assert tr is not None
    tc, tt = float(res.contact_start), float(res.takeoff_time)
    push = tc == 0.0
    if push:
        x0 = np.concatenate([[float(np.sum(params.l[:3] * np.cos(plan.phi0)))], plan.phi0,
                             np.zeros(4)])
    else:
        x0 = state_at(plan, params, tc)
    z0 = x0[:4]
    m_tot = float(params.m.sum())
    m_eff = float(effective_normal_mass(params, z0))
    sig, manip = singularity_measures(params, z0)
    sel = (tr.t >= tc) & (tr.t <= tt) & tr.in_contact
    w = tr.f_N[sel]
    zs = tr.z[sel]
    if w.size and np.sum(w) > 0.0:
        m_mean = float(np.sum(effective_normal_mass(params, zs) * w) / np.sum(w))
        s_mean = float(np.sum(singularity_measures(params, zs)[0] * w) / np.sum(w))
    else:
        m_mean = s_mean = math.nan
    u = float(normal_jacobian(params, z0) @ x0[4:8])
    v_pre = float((m_tot * x0[4] + np.sum(_chain_constants(params)[0] * np.sin(z0[1:4]) * x0[5:8]))
                  / m_tot)
    estimate = math.nan if push else v_pre + 2.0 * m_eff * max(-u, 0.0) / m_tot
    return PostureAtImpact(
        takeoff_velocity=float(res.takeoff_velocity), J=float(plan.J), contact_start=tc,
        takeoff_time=tt, push=push, z_impact=tuple(float(v) for v in z0),  # type: ignore[arg-type]
        m_eff_impact=m_eff, m_eff_ratio_impact=m_eff / m_tot, sigma_min_impact=float(sig),
        manipulability_impact=float(manip), knee_impact=float(z0[2] - z0[3]),
        m_eff_mean_contact=m_mean, sigma_min_mean_contact=s_mean,
        toe_normal_speed_impact=u, cog_velocity_before=v_pre, rigid_impact_estimate=estimate)
