"""The four-link leg in minimal coordinates: kinematics, mass matrix, dynamics, contact.

Generalised coordinates ``z = [y4, phi1, phi2, phi3]`` (torso height on the rail in m,
absolute body angles in rad measured from +y counter-clockwise); state
``x = [z, dz/dt]``. The kernels also carry four quadrature states after the eight
mechanical ones (see :data:`QUAD`): torque work, friction work, torque consumption and
normal impulse.

Every function here is compiled with numba and callable from Python on one state. They
work on a *precomputed constant vector* ``pre`` (:func:`precompute`) rather than on
:class:`~kick_ros.core.params.RobotParams`, so the integrator never touches Python objects.

Derivation (shared/design/model.md): ``G_i = (0, y4) - sum_k c_ik e_k`` with
``e_k = (-sin phi_k, cos phi_k)``, ``c_ik = l_k`` for ``k > i``, ``l_i - s_i`` for ``k = i``,
0 for ``k < i``; the toe ``O_1`` has ``c_0k = l_k``. Then
``M = [[m, D_k sin phi_k], [D_j sin phi_j, C_jk cos(phi_j - phi_k) + I_j delta_jk]]`` with
``D_k = sum_i m_i c_ik``, ``C_jk = sum_i m_i c_ij c_ik``; velocity terms
``b_0 = sum_k D_k cos phi_k dphi_k^2``, ``b_j = sum_k C_jk sin(phi_j - phi_k) dphi_k^2``.
Joint torques map to ``Q = [0, tau1, tau2 - tau1, tau3 - tau2]`` (eq. 5; the hip's
reaction on the torso is taken by the rail).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .jit_cache import drop_stale_cache
from .params import RobotParams

drop_stale_cache()  # before any kernel function is compiled or loaded from the cache

__all__ = [
    "precompute", "initial_state", "dynamics", "dynamics_ws", "N_WORK", "SINCOS", "WS_JX", "WS_UX",
    "N_PRE", "PRE_MTOT", "PRE_D", "PRE_C", "PRE_L", "PRE_I", "PRE_K", "PRE_MU", "PRE_M4S4", "PRE_CC",
    "PRE_M", "PRE_HC", "PRE_INV_MTOT", "toe", "toe_ws", "cog_y", "cog_velocity_y",
    "kinetic_energy", "joint_reactions", "body_points", "body_cogs",
    "joint_from_absolute", "absolute_from_joint", "N_STATE", "N_MECH", "QUAD",
    "FREE", "SLIDE_POS", "SLIDE_NEG", "STICK",
]

N_MECH = 8
N_STATE = 12
#: Index of each quadrature state: torque work (J), friction work (J),
#: torque consumption int sum tau^2 dt (N^2 m^2 s), normal impulse int f_N dt (N s).
QUAD = {"W_tau": 8, "W_fric": 9, "J": 10, "impulse": 11}

# Contact modes: FREE (no contact), sliding along +x / -x, sticking.
FREE = 0
SLIDE_POS = 1
SLIDE_NEG = -1
STICK = 2

#: Layout of the precomputed constant vector ``pre`` (:func:`precompute`): total mass,
#: D (3), C (3x3), link lengths l_1..3 (m), inertias (3), wall stiffness K (N/m), friction
#: coefficient mu, m_4 s_4, c (3x3), masses m_1..3 (kg), the Hunt-Crossley damping c_HC
#: (s/m; 0 = the paper's undamped spring), the inverse of the total mass (1/kg; M's first
#: entry is the total mass). Module constants: numba folds them.
PRE_MTOT, PRE_D, PRE_C, PRE_L, PRE_I, PRE_K, PRE_MU, PRE_M4S4, PRE_CC, PRE_M, PRE_HC = \
    0, 1, 4, 13, 16, 19, 20, 21, 22, 31, 34
PRE_INV_MTOT = 35
N_PRE = 36


def precompute(params: RobotParams) -> np.ndarray:
    """Constants of the dynamics (mass sums and products) as a flat float64 vector."""
    l, m, s, inertia = params.l, params.m, params.s, params.inertia
    c = np.zeros((3, 3))
    for i in range(3):
        for k in range(3):
            c[i, k] = l[k] if k > i else (l[i] - s[i] if k == i else 0.0)
    D = m[:3] @ c
    C = np.einsum("i,ij,ik->jk", m[:3], c, c)
    pre = np.zeros(N_PRE)
    pre[PRE_MTOT] = m.sum()
    pre[PRE_D:PRE_D + 3] = D
    pre[PRE_C:PRE_C + 9] = C.ravel()
    pre[PRE_L:PRE_L + 3] = l[:3]
    pre[PRE_I:PRE_I + 3] = inertia[:3]
    pre[PRE_K] = params.contact_stiffness_n_per_m
    pre[PRE_MU] = params.friction_coefficient
    pre[PRE_M4S4] = m[3] * s[3]
    pre[PRE_CC:PRE_CC + 9] = c.ravel()
    pre[PRE_M:PRE_M + 3] = m[:3]
    pre[PRE_HC] = params.contact_damping_s_per_m
    pre[PRE_INV_MTOT] = 1.0 / pre[PRE_MTOT]
    return pre


def initial_state(params: RobotParams, phi0) -> np.ndarray:
    """Mechanical state (8,) at rest with the toe on the wall: ``y4 = sum l_k cos phi_k``."""
    phi0 = np.asarray(phi0, dtype=float)
    x = np.zeros(N_MECH)
    x[0] = float(np.sum(params.l[:3] * np.cos(phi0)))
    x[1:4] = phi0
    return x


#: Size of the scratch vector the compiled dynamics work in (no heap allocation per call).
N_WORK = 64
#: Where :func:`dynamics_ws` leaves sin phi_1..3, cos phi_1..3 of the state it was given.
SINCOS = 40
#: Where :func:`dynamics_ws` leaves, in contact, the slip speed's Jacobian J_x (4) and
#: M^-1 J_x^T (4) of the state it was given.
WS_JX = 24
WS_UX = 28


@njit(cache=True)
def _solve4(ws, m0, r0, o0):
    """Solve ``M out = rhs`` for the 4x4 SPD matrix at ws[m0:m0+16] (Cholesky, in place).

    The right-hand side is ws[r0:r0+4], the solution goes to ws[o0:o0+4]; the factor
    overwrites the lower triangle of M, so several right-hand sides reuse it
    (:func:`_solve4_again`).
    """
    for j in range(4):
        d = ws[m0 + 5 * j]
        for k in range(j):
            d -= ws[m0 + 4 * j + k] ** 2
        d = math.sqrt(d)
        ws[m0 + 5 * j] = d
        for i in range(j + 1, 4):
            v = ws[m0 + 4 * i + j]
            for k in range(j):
                v -= ws[m0 + 4 * i + k] * ws[m0 + 4 * j + k]
            ws[m0 + 4 * i + j] = v / d
    _solve4_again(ws, m0, r0, o0)


@njit(cache=True)
def _solve4_again(ws, m0, r0, o0):
    """Forward and back substitution with the Cholesky factor left by :func:`_solve4`."""
    for i in range(4):
        v = ws[r0 + i]
        for k in range(i):
            v -= ws[m0 + 4 * i + k] * ws[o0 + k]
        ws[o0 + i] = v / ws[m0 + 5 * i]
    for i in range(3, -1, -1):
        v = ws[o0 + i]
        for k in range(i + 1, 4):
            v -= ws[m0 + 4 * k + i] * ws[o0 + k]
        ws[o0 + i] = v / ws[m0 + 5 * i]


@njit(cache=True)
def dynamics(x, tau, mode, pre, acc):
    """Generalised accelerations of the leg.

    Args:
        x: state, at least the 8 mechanical entries ``[y4, phi1..3, dy4, dphi1..3]``.
        tau: joint torques (ankle, knee, hip) in N m.
        mode: contact mode, FREE / SLIDE_POS / SLIDE_NEG / STICK. In every mode but FREE the
            wall's normal force ``f_N = -K g_N`` acts (the caller keeps ``g_N < 0``); with
            a Hunt-Crossley damping c_HC > 0, ``f_N = max(0, -K g_N (1 - c_HC dg_N/dt))``.
        pre: :func:`precompute` vector.
        acc: output, ``d^2 z / dt^2`` (4,).

    Returns:
        ``(f_N, f_T, f_stick)``: wall force on the toe in N (normal, tangential) and the
        tangential force that would keep the toe's slip speed constant (N; 0 when FREE).
    """
    ws = np.empty(N_WORK)
    return dynamics_ws(x, tau[0], tau[1], tau[2], mode, pre, acc, ws)


@njit(cache=True)
def dynamics_ws(x, tau0, tau1, tau2, mode, pre, acc, ws):
    """:func:`dynamics` working in the scratch vector ``ws`` (N_WORK,): the integrator's form."""
    s1 = math.sin(x[1]); s2 = math.sin(x[2]); s3 = math.sin(x[3])
    c1 = math.cos(x[1]); c2 = math.cos(x[2]); c3 = math.cos(x[3])
    sn = (s1, s2, s3)
    cs = (c1, c2, c3)
    w = (x[5], x[6], x[7])
    # the angles' sines and cosines stay in ws for the caller (toe kinematics without trig)
    ws[SINCOS] = s1; ws[SINCOS + 1] = s2; ws[SINCOS + 2] = s3
    ws[SINCOS + 3] = c1; ws[SINCOS + 4] = c2; ws[SINCOS + 5] = c3
    M, R, U = 0, 16, 20  # M (4x4), right-hand side and solution blocks of ws
    ws[M] = pre[PRE_MTOT]
    b0 = 0.0
    for k in range(3):
        Dk = pre[PRE_D + k]
        ws[M + k + 1] = Dk * sn[k]
        ws[M + 4 * (k + 1)] = Dk * sn[k]
        b0 += Dk * cs[k] * w[k] * w[k]
    ws[R] = -b0
    for j in range(3):
        bj = 0.0
        for k in range(3):
            Cjk = pre[PRE_C + 3 * j + k]
            # cos/sin(phi_j - phi_k) from the products, no extra transcendental calls
            cjk = cs[j] * cs[k] + sn[j] * sn[k]
            sjk = sn[j] * cs[k] - cs[j] * sn[k]
            ws[M + 4 * (j + 1) + k + 1] = Cjk * cjk
            bj += Cjk * sjk * w[k] * w[k]
        ws[M + 5 * (j + 1)] += pre[PRE_I + j]
        ws[R + j + 1] = -bj
    ws[R + 1] += tau0
    ws[R + 2] += tau1 - tau0
    ws[R + 3] += tau2 - tau1
    fN = 0.0
    fT = 0.0
    fstick = 0.0
    if mode == FREE:
        _solve4(ws, M, R, U)
        for i in range(4):
            acc[i] = ws[U + i]
        return fN, fT, fstick
    l1 = pre[PRE_L]; l2 = pre[PRE_L + 1]; l3 = pre[PRE_L + 2]
    g = x[0] - (l1 * c1 + l2 * c2 + l3 * c3)
    fN = -pre[PRE_K] * g
    if pre[PRE_HC] != 0.0:
        # Hunt-Crossley: K delta (1 + c d delta/dt), delta = -g_N; never pulls the toe
        dg = x[4] + l1 * s1 * w[0] + l2 * s2 * w[1] + l3 * s3 * w[2]
        fN *= 1.0 - pre[PRE_HC] * dg
        if fN < 0.0:
            fN = 0.0
    ws[R] += fN
    ws[R + 1] += l1 * s1 * fN
    ws[R + 2] += l2 * s2 * fN
    ws[R + 3] += l3 * s3 * fN
    _solve4(ws, M, R, U)
    # u = M^-1 Jx: the toe's tangential response to a unit tangential force
    JX, UX = WS_JX, WS_UX
    ws[JX] = 0.0; ws[JX + 1] = l1 * c1; ws[JX + 2] = l2 * c2; ws[JX + 3] = l3 * c3
    _solve4_again(ws, M, JX, UX)
    wJ = ws[JX + 1] * ws[UX + 1] + ws[JX + 2] * ws[UX + 2] + ws[JX + 3] * ws[UX + 3]
    a0 = (ws[JX + 1] * ws[U + 1] + ws[JX + 2] * ws[U + 2] + ws[JX + 3] * ws[U + 3]
          - (l1 * s1 * w[0] * w[0] + l2 * s2 * w[1] * w[1] + l3 * s3 * w[2] * w[2]))
    fstick = -a0 / wJ
    if mode == STICK:
        fT = fstick
    elif mode == SLIDE_POS:
        fT = -pre[PRE_MU] * fN
    else:
        fT = pre[PRE_MU] * fN
    for i in range(4):
        acc[i] = ws[U + i] + ws[UX + i] * fT
    return fN, fT, fstick


@njit(cache=True)
def toe(x, pre):
    """Toe kinematics ``(g_T, g_N, dg_T/dt, dg_N/dt)``: position of O_1 in m and its rate in m/s."""
    l1 = pre[PRE_L]; l2 = pre[PRE_L + 1]; l3 = pre[PRE_L + 2]
    s1 = math.sin(x[1]); s2 = math.sin(x[2]); s3 = math.sin(x[3])
    c1 = math.cos(x[1]); c2 = math.cos(x[2]); c3 = math.cos(x[3])
    gT = l1 * s1 + l2 * s2 + l3 * s3
    gN = x[0] - (l1 * c1 + l2 * c2 + l3 * c3)
    dgT = l1 * c1 * x[5] + l2 * c2 * x[6] + l3 * c3 * x[7]
    dgN = x[4] + l1 * s1 * x[5] + l2 * s2 * x[6] + l3 * s3 * x[7]
    return gT, gN, dgT, dgN


@njit(cache=True)
def toe_ws(x, pre, ws):
    """:func:`toe` from the sines and cosines a :func:`dynamics_ws` call on ``x`` left in ``ws``
    (the same arithmetic, so the same bits, without the six trigonometric calls)."""
    l1 = pre[PRE_L]; l2 = pre[PRE_L + 1]; l3 = pre[PRE_L + 2]
    s1 = ws[SINCOS]; s2 = ws[SINCOS + 1]; s3 = ws[SINCOS + 2]
    c1 = ws[SINCOS + 3]; c2 = ws[SINCOS + 4]; c3 = ws[SINCOS + 5]
    gT = l1 * s1 + l2 * s2 + l3 * s3
    gN = x[0] - (l1 * c1 + l2 * c2 + l3 * c3)
    dgT = l1 * c1 * x[5] + l2 * c2 * x[6] + l3 * c3 * x[7]
    dgN = x[4] + l1 * s1 * x[5] + l2 * s2 * x[6] + l3 * s3 * x[7]
    return gT, gN, dgT, dgN


@njit(cache=True)
def cog_y(x, pre):
    """y of the whole-leg centre of gravity G_y in m."""
    v = pre[PRE_MTOT] * x[0] + pre[PRE_M4S4]
    for k in range(3):
        v -= pre[PRE_D + k] * math.cos(x[1 + k])
    return v / pre[PRE_MTOT]


@njit(cache=True)
def cog_velocity_y(x, pre):
    """dG_y/dt of the whole-leg centre of gravity in m/s (y momentum / total mass)."""
    v = pre[PRE_MTOT] * x[4]
    for k in range(3):
        v += pre[PRE_D + k] * math.sin(x[1 + k]) * x[5 + k]
    return v / pre[PRE_MTOT]


@njit(cache=True)
def kinetic_energy(x, pre):
    """Kinetic energy of the leg in J, ``0.5 dz^T M(z) dz``."""
    sn = (math.sin(x[1]), math.sin(x[2]), math.sin(x[3]))
    w = (x[5], x[6], x[7])
    T = pre[PRE_MTOT] * x[4] * x[4]
    for k in range(3):
        T += 2.0 * pre[PRE_D + k] * sn[k] * x[4] * w[k]
        T += pre[PRE_I + k] * w[k] * w[k]
        for j in range(3):
            T += pre[PRE_C + 3 * j + k] * math.cos(x[1 + j] - x[1 + k]) * w[j] * w[k]
    return 0.5 * T


def body_points(params: RobotParams, z) -> np.ndarray:
    """Joint points in m, shape (5, 2): toe O_1, ankle O_2, knee O_3, hip O_4, torso end P_4.

    ``z`` may carry leading batch dimensions: ``(..., 4)`` gives ``(..., 5, 2)``.
    """
    z = np.asarray(z, dtype=float)
    l = params.l
    pts = np.zeros(z.shape[:-1] + (5, 2))
    pts[..., 3, 1] = z[..., 0]
    for body in (3, 2, 1):  # O_i = O_{i+1} - l_i e_i
        phi = z[..., body]
        pts[..., body - 1, 0] = pts[..., body, 0] + l[body - 1] * np.sin(phi)
        pts[..., body - 1, 1] = pts[..., body, 1] - l[body - 1] * np.cos(phi)
    pts[..., 4, 1] = z[..., 0] + l[3]
    return pts


def body_cogs(params: RobotParams, z) -> np.ndarray:
    """Centres of gravity G_1..G_4 in m, shape (..., 4, 2)."""
    z = np.asarray(z, dtype=float)
    pts = body_points(params, z)
    s = params.s
    cogs = np.zeros(z.shape[:-1] + (4, 2))
    for body in range(3):
        phi = z[..., body + 1]
        cogs[..., body, 0] = pts[..., body, 0] - s[body] * np.sin(phi)
        cogs[..., body, 1] = pts[..., body, 1] + s[body] * np.cos(phi)
    cogs[..., 3, 1] = z[..., 0] + s[3]
    return cogs


@njit(cache=True)
def joint_reactions(x, acc, tau, fN, fT, pre, out):
    """Constraint forces (the paper's Q^c) from Newton's law on the sub-chains.

    Args:
        x, acc: state and accelerations (:func:`dynamics`).
        tau, fN, fT: torques in N m and wall force on the toe in N.
        pre: :func:`precompute` vector.
        out: (8,) output: for joints i = 1..3 (ankle, knee, hip) the force (x, y) in N that
            body i+1 exerts on body i at P_i; then the rail's x force on the torso, taken at
            O_4, in N, and the rail's moment on the torso in N m (the hip motor's reaction,
            tau_hip, since the joint force acts at O_4 too).
    """
    # Sub-chain of bodies 1..i: sum_b m_b a_Gb = F_i + (f_T, f_N)
    fx = -fT
    fy = -fN
    for i in range(3):
        ax = 0.0
        ay = acc[0]
        for k in range(i, 3):
            cik = pre[PRE_CC + 3 * i + k]
            phk = x[1 + k]
            wk = x[5 + k]
            ax += cik * (acc[1 + k] * math.cos(phk) - wk * wk * math.sin(phk))
            ay += cik * (acc[1 + k] * math.sin(phk) + wk * wk * math.cos(phk))
        fx += pre[PRE_M + i] * ax
        fy += pre[PRE_M + i] * ay
        out[2 * i] = fx
        out[2 * i + 1] = fy
    out[6] = fx  # the torso does not move in x: the rail carries the hip's x force
    out[7] = tau[2]
    return out


def joint_from_absolute(z, dz=None):
    """Relative joint angles ``theta = [phi1 - phi2, phi2 - phi3, phi3]`` (rad) and rail y4 (m).

    With ``dz`` also returns the rates. Accepts batch dimensions ``(..., 4)``.
    """
    z = np.asarray(z, dtype=float)
    theta = np.stack([z[..., 1] - z[..., 2], z[..., 2] - z[..., 3], z[..., 3]], axis=-1)
    if dz is None:
        return theta, z[..., 0]
    dz = np.asarray(dz, dtype=float)
    dtheta = np.stack([dz[..., 1] - dz[..., 2], dz[..., 2] - dz[..., 3], dz[..., 3]], axis=-1)
    return theta, z[..., 0], dtheta, dz[..., 0]


def absolute_from_joint(theta, rail):
    """Generalised coordinates ``z = [y4, phi1, phi2, phi3]`` from joint angles and rail y4."""
    theta = np.asarray(theta, dtype=float)
    phi3 = theta[..., 2]
    phi2 = theta[..., 1] + phi3
    phi1 = theta[..., 0] + phi2
    return np.stack([np.broadcast_to(np.asarray(rail, dtype=float), phi1.shape), phi1, phi2, phi3],
                    axis=-1)
