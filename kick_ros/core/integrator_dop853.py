"""Compiled Dormand-Prince 8(5,3) integrator (DOP853) of the leg with exact contact events
(``method="dop853"`` of :func:`kick_ros.core.simulate.evaluate_batch` and
:func:`kick_ros.core.simulate.simulate`).

The same contract, state, statistics and event rules as :mod:`kick_ros.core.integrator`
(the Dormand-Prince 5(4) kernel, the default of the DE, :func:`kick_ros.core.simulate.simulate`
and the simulator's stepper): :func:`integrate` has its signature and fills the same ``stats``.
What differs is the method. DOP853 (Hairer, Norsett and Wanner, *Solving ODEs I*, II.10;
the coefficients are scipy's, ``scipy.integrate.DOP853``) is of order 8 with a 5th/3rd-order
error estimate and a 7th-order dense output: at the tolerances a take-off velocity needs to
~1e-9 it takes a fraction of the 5th-order method's steps, most of all through the wall
spring's ringing in contact.

An accepted step builds its dense output (3 more stages) and is scanned on it at
theta = 1/4, 1/2, 3/4, 1 exactly as the 5(4) kernel scans: g_N for a crossing and for an
extremum past the wall (a dip or lift inside one step), the slip speed or the stick margin,
and dphi_1/dt; in free flight the scan is skipped when a one-sided bound on the dense
output's motion shows that the toe cannot come to the wall within the step (a toe moving
away is not charged for it), and the dense output itself when the same bound on the quintic
through the step's ends, slopes and accelerations (free data) leaves 1 um of the gap
(:func:`_gap_drop_bound_hermite`; dphi_1/dt then sampled on the cubic Hermite, as in a quiet
contact step). A contact step whose 13 stage
samples show that nothing can happen in it (:func:`_quiet_contact`: f_N and the slip speed
or stick margin clear of 0, no turn of g_N inside or none that can raise the peak f_N)
needs neither the dense output nor the scan. An event is located on the dense
output (Illinois) and the state there recomputed by a DOP853 step of the shortened length.

The first step is Hairer's estimate (:func:`_initial_step`, one right-hand side) unless
``h0`` > 0 sets it. A step grows on the larger of its own error and the last one's, except
in a contact of 16 steps or more since the last event: there the next step is the shortest
that the last 16 steps' errors allow (:func:`_contact_step`), since the wall spring's ring
makes one step's error estimate depend on where in the ring it falls. The step limit
``hmax`` (1 ms by default: the scan's resolution for a dip inside one step) is lifted in
free flight where that bound shows the toe cannot reach the wall: the next step may be as
long as half the gap over the last far step's bound per second of step, and a step longer
than ``hmax`` is kept only if its own bound (the quintic's or the dense output's) keeps the
toe off the wall (else it is redone at ``hmax``, counted as rejected). So every step on
which the toe can touch the wall is at most ``hmax`` long and scanned as before. Not with
``stop_dphi1_positive`` (the push case): there dphi_1/dt is sampled at quarter steps of at
most ``hmax`` throughout, as in the 5(4) kernel.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit
from scipy.integrate._ivp import dop853_coefficients as _dop853

from .integrator import (ST_MAX_DPHI1, ST_MIN_DPHI1, ST_N_ACCEPTED,
                         ST_N_EVENTS, ST_N_REJECTED, ST_PEAK_FN, ST_STATUS, ST_T_DPHI1_POSITIVE,
                         ST_T_FINAL, ST_T_FIRST_EVENT, ST_H_LAST, ST_MODE_FINAL, ST_CONTACT_START,
                         ST_N_CONTACTS, TORQUE_FOURIER, UNDECIDED, _ACC, _BUF, _F_LAST,
                         _GAP_MARGIN, _MAX_EVENTS_AT_ONCE, _WS, _initial_mode, _mode_after_event,
                         _reset_stats, TORQUE_CONSTANT, torque3)
from .model import (FREE, N_MECH, N_STATE, N_WORK, PRE_C, PRE_D, PRE_I, PRE_INV_MTOT, PRE_K,
                    PRE_L, PRE_MU, SINCOS, SLIDE_NEG, SLIDE_POS, STICK, toe, toe_ws)

__all__ = ["integrate", "N_STAGES"]

#: Stages of one step (the 13th, f at the step's end, is the next step's first).
N_STAGES = _dop853.N_STAGES
_NS = N_STAGES
_NK = _dop853.N_STAGES_EXTENDED  # with the 3 stages of the dense output
_A = np.ascontiguousarray(_dop853.A[:_NS, :_NS])
_B = np.ascontiguousarray(_dop853.B)
_C = np.ascontiguousarray(_dop853.C[:_NS])
_E3 = np.ascontiguousarray(_dop853.E3)
_E5 = np.ascontiguousarray(_dop853.E5)
_A_EXTRA = np.ascontiguousarray(_dop853.A[_NS + 1:])
_C_EXTRA = np.ascontiguousarray(_dop853.C[_NS + 1:])
# the abscissae of the stages a step evaluates, 2..12 and its end (c = 1: t + 1.0 h is t + h)
_C_STEP = np.ascontiguousarray(np.append(_C[1:], 1.0))
_D = np.ascontiguousarray(_dop853.D)
_N_F = _dop853.INTERPOLATOR_POWER  # 7 coefficient rows of the dense output
_THETAS = np.array([0.25, 0.5, 0.75, 1.0])
# m: g_N = y4 - sum l_k cos phi_k carries a rounding error of a few 1e-16 m, so a crossing
# counts when g_N passes the wall by more than this (a toe that starts at rest on the wall
# leaves it as c t^3, below the rounding for the first microseconds).
_G_NOISE = 1e-15
# max over theta in [0, 1] of the factor theta^a (1 - theta)^b that multiplies the dense
# output's row k (a = ceil((k+1)/2), b = floor((k+1)/2)): a^a b^b / (a + b)^(a + b)
_F_MAX = np.array([1.0, 1 / 4, 4 / 27, 1 / 16, 108 / 3125, 1 / 64, 6912 / 823543])


@njit(cache=True)
def _dynamics(x, tau0, tau1, tau2, mode, pre, acc, ws):
    """:func:`kick_ros.core.model.dynamics_ws` in scalars: the same equations (mass matrix,
    velocity terms, wall force, the solve with M, friction by mode), unrolled, for the
    right-hand side this kernel evaluates 12 to 15 times a step. Returns (f_N, f_T, f_stick) in N,
    accelerations into ``acc`` (4,); leaves sin phi_1..3, cos phi_1..3 in ws[SINCOS:SINCOS+6]
    as the model's does (for :func:`kick_ros.core.model.toe_ws`)."""
    return _dynamics_sc(x, math.sin(x[1]), math.sin(x[2]), math.sin(x[3]), math.cos(x[1]),
                        math.cos(x[2]), math.cos(x[3]), tau0, tau1, tau2, mode, pre, acc, ws)


# |d| in rad up to which sin and cos of phi_0 + d come from those of phi_0 and the Taylor
# series of d (the terms left out are below 1e-17 there)
_NEAR = 0.125
# |d| up to which the series to d^5 (sin) and d^4 (cos) do (a contact step's stages: the
# terms left out are below 6e-18 there)
_NEAR_SHORT = 4e-3
# accepted steps whose start's sines and cosines come from the step before (see integrate)
_SC_CHAIN = 16
_R6, _R12, _R20, _R30, _R42, _R56, _R72, _R90 = (1.0 / 6.0, 1.0 / 12.0, 1.0 / 20.0, 1.0 / 30.0,
                                                  1.0 / 42.0, 1.0 / 56.0, 1.0 / 72.0, 1.0 / 90.0)


@njit(inline="always")
def _sincos_near(phi, phi0, s0, c0):
    """(sin phi, cos phi) from s0, c0 = sin phi0, cos phi0 when phi is near phi0 (the
    angle-sum formulas on the Taylor series of d = phi - phi0; a few ulp from libm's),
    else from libm: a stage's angles are within h |dphi/dt| of the step's start."""
    d = phi - phi0
    if abs(d) > _NEAR:
        return math.sin(phi), math.cos(phi)
    d2 = d * d
    # reciprocals as constants: a division by 6.0 is not a multiplication to the compiler
    if abs(d) <= _NEAR_SHORT:
        sd = d * (1.0 - d2 * _R6 * (1.0 - d2 * _R20))
        cm1 = -0.5 * d2 * (1.0 - d2 * _R12)
    else:
        sd = d * (1.0 - d2 * _R6 * (1.0 - d2 * _R20 * (1.0 - d2 * _R42 * (1.0 - d2 * _R72))))
        cm1 = -0.5 * d2 * (1.0 - d2 * _R12 * (1.0 - d2 * _R30 * (1.0 - d2 * _R56 * (1.0 - d2 * _R90))))
    return s0 + (s0 * cm1 + c0 * sd), c0 + (c0 * cm1 - s0 * sd)


@njit(inline="always")
def _dynamics_sc(x, s1, s2, s3, c1, c2, c3, tau0, tau1, tau2, mode, pre, acc, ws):
    """:func:`_dynamics` with the sines and cosines of phi_1..3 given."""
    ws[SINCOS] = s1; ws[SINCOS + 1] = s2; ws[SINCOS + 2] = s3
    ws[SINCOS + 3] = c1; ws[SINCOS + 4] = c2; ws[SINCOS + 5] = c3
    w1 = x[5]; w2 = x[6]; w3 = x[7]
    q1 = w1 * w1; q2 = w2 * w2; q3 = w3 * w3
    D1 = pre[PRE_D]; D2 = pre[PRE_D + 1]; D3 = pre[PRE_D + 2]
    C11 = pre[PRE_C]; C12 = pre[PRE_C + 1]; C13 = pre[PRE_C + 2]
    C22 = pre[PRE_C + 4]; C23 = pre[PRE_C + 5]; C33 = pre[PRE_C + 8]
    # cos and sin of phi_j - phi_k from the products
    c12 = c1 * c2 + s1 * s2; c13 = c1 * c3 + s1 * s3; c23 = c2 * c3 + s2 * s3
    s12 = s1 * c2 - c1 * s2; s13 = s1 * c3 - c1 * s3; s23 = s2 * c3 - c2 * s3
    m10 = D1 * s1; m20 = D2 * s2; m30 = D3 * s3
    m11 = C11 * (c1 * c1 + s1 * s1) + pre[PRE_I]
    m22 = C22 * (c2 * c2 + s2 * s2) + pre[PRE_I + 1]
    m33 = C33 * (c3 * c3 + s3 * s3) + pre[PRE_I + 2]
    m21 = C12 * c12; m31 = C13 * c13; m32 = C23 * c23
    r0 = -(D1 * c1 * q1 + D2 * c2 * q2 + D3 * c3 * q3)
    r1 = -(C12 * s12 * q2 + C13 * s13 * q3) + tau0
    r2 = -(-C12 * s12 * q1 + C23 * s23 * q3) + (tau1 - tau0)
    r3 = -(-C13 * s13 * q1 - C23 * s23 * q2) + (tau2 - tau1)
    fN = 0.0
    if mode != FREE:
        l1 = pre[PRE_L]; l2 = pre[PRE_L + 1]; l3 = pre[PRE_L + 2]
        fN = -pre[PRE_K] * (x[0] - (l1 * c1 + l2 * c2 + l3 * c3))
        r0 += fN
        r1 += l1 * s1 * fN
        r2 += l2 * s2 * fN
        r3 += l3 * s3 * fN
    # M = [[m, b^T], [b, C]] with m the total mass: eliminate the rail's row (1/m is a
    # constant), then the 3x3 Schur complement S = C - b b^T / m by its adjugate: one
    # division and independent products, where a Cholesky factor chains 4 square roots and
    # 4 divisions (S is SPD with a condition number below ~700 on this leg, so the rounding
    # is of the same order as the factor's)
    im = pre[PRE_INV_MTOT]
    b1 = m10 * im; b2 = m20 * im; b3 = m30 * im
    S11 = m11 - m10 * b1; S22 = m22 - m20 * b2; S33 = m33 - m30 * b3
    S12 = m21 - m10 * b2; S13 = m31 - m10 * b3; S23 = m32 - m20 * b3
    A11 = S22 * S33 - S23 * S23; A22 = S11 * S33 - S13 * S13; A33 = S11 * S22 - S12 * S12
    A12 = S13 * S23 - S12 * S33; A13 = S12 * S23 - S13 * S22; A23 = S12 * S13 - S11 * S23
    idet = 1.0 / (S11 * A11 + S12 * A12 + S13 * A13)
    p1 = r1 - b1 * r0; p2 = r2 - b2 * r0; p3 = r3 - b3 * r0
    u1 = (A11 * p1 + A12 * p2 + A13 * p3) * idet
    u2 = (A12 * p1 + A22 * p2 + A23 * p3) * idet
    u3 = (A13 * p1 + A23 * p2 + A33 * p3) * idet
    u0 = r0 * im - (b1 * u1 + b2 * u2 + b3 * u3)
    if mode == FREE:
        acc[0] = u0; acc[1] = u1; acc[2] = u2; acc[3] = u3
        return 0.0, 0.0, 0.0
    # M^-1 J_x for the slip direction J_x = (0, l1 c1, l2 c2, l3 c3)
    j1 = l1 * c1; j2 = l2 * c2; j3 = l3 * c3
    v1 = (A11 * j1 + A12 * j2 + A13 * j3) * idet
    v2 = (A12 * j1 + A22 * j2 + A23 * j3) * idet
    v3 = (A13 * j1 + A23 * j2 + A33 * j3) * idet
    v0 = -(b1 * v1 + b2 * v2 + b3 * v3)
    wJ = j1 * v1 + j2 * v2 + j3 * v3
    a0 = j1 * u1 + j2 * u2 + j3 * u3 - (l1 * s1 * q1 + l2 * s2 * q2 + l3 * s3 * q3)
    fstick = -a0 / wJ
    if mode == STICK:
        fT = fstick
    elif mode == SLIDE_POS:
        fT = -pre[PRE_MU] * fN
    else:
        fT = pre[PRE_MU] * fN
    acc[0] = u0 + v0 * fT; acc[1] = u1 + v1 * fT; acc[2] = u2 + v2 * fT; acc[3] = u3 + v3 * fT
    return fN, fT, fstick


# kick_ros.core.model.toe_ws itself (the same source, so the same arithmetic), inlined into
# the step loop, where a call costs more than its dozen products
_toe_ws = njit(inline="always")(toe_ws.py_func)


@njit(cache=True)
def rhs(t, x, mode, pre, tk, tf, A, tconst, dx, ws):
    """Time derivative of the 12-entry state (as :func:`kick_ros.core.integrator.rhs`, on
    :func:`_dynamics`); returns (f_N, f_T) in N."""
    return _rhs_sc(t, x, math.sin(x[1]), math.sin(x[2]), math.sin(x[3]), math.cos(x[1]),
                   math.cos(x[2]), math.cos(x[3]), mode, pre, tk, tf, A, tconst, dx, ws)


@njit(inline="always")
def _rhs_stage(x, x0, sc0, mode, pre, tq, i, dx, ws):
    """:func:`rhs` at a stage state x of the step from x0, whose sines and cosines of
    phi_1..3 are sc0 (6,): the stage's from them (:func:`_sincos_near`); the torques are
    tq[0:3, i] (:func:`_torques_at`)."""
    s1, c1 = _sincos_near(x[1], x0[1], sc0[0], sc0[3])
    s2, c2 = _sincos_near(x[2], x0[2], sc0[1], sc0[4])
    s3, c3 = _sincos_near(x[3], x0[3], sc0[2], sc0[5])
    return _rhs_tau(x, s1, s2, s3, c1, c2, c3, mode, pre, tq[0, i], tq[1, i], tq[2, i], dx, ws)


#: shape of :func:`_torques_at`'s array: 3 rows of torques and 3 of the recurrences' state, for
#: up to 16 abscissae (a step's 12, the dense output's 3)
_TQ_SHAPE = (6, 16)


@njit(inline="always")
def _torques_at(t, h, c, tk, tf, A, tconst, tq):
    """Joint torques in N m at t + c_i h for each abscissa c_i into tq[0:3, i]:
    :func:`kick_ros.core.integrator.torque3`'s sum, with sin and cos of each time's phase
    from those at t (:func:`_sincos_near`, a few ulp from libm's) and the harmonics'
    recurrences of all the times advanced together, one harmonic at a time across the times
    (12 independent chains side by side for the processor, where groups of four left it
    waiting; the compiler does not vectorise the loop; tq[3:6] hold sin jx, 2 cos x and
    sin (j-1)x of each); times past t_f cost nothing."""
    n = c.shape[0]
    if tk == TORQUE_CONSTANT:
        for i in range(n):
            tq[0, i] = tconst[0]; tq[1, i] = tconst[1]; tq[2, i] = tconst[2]
        return
    x0 = math.pi * t / tf
    sin0 = math.sin(x0)
    cos0 = math.cos(x0)
    live = False
    for i in range(n):
        tq[0, i] = 0.0; tq[1, i] = 0.0; tq[2, i] = 0.0
        # sin x and 2 cos x of the time; 0 and 0 outside (0, t_f), where every term is
        # then 0 as torque3's (0, 0, 0) there
        tq[3, i] = 0.0; tq[4, i] = 0.0; tq[5, i] = 0.0
        ti = t + c[i] * h
        if 0.0 < ti < tf:
            live = True
            sx, cx = _sincos_near(math.pi * ti / tf, x0, sin0, cos0)
            tq[3, i] = sx; tq[4, i] = 2.0 * cx
    if not live:
        return
    for j in range(A.shape[0]):
        q0 = A[j, 0]; q1 = A[j, 1]; q2 = A[j, 2]
        for i in range(n):
            sj = tq[3, i]
            tq[0, i] += q0 * sj; tq[1, i] += q1 * sj; tq[2, i] += q2 * sj
            # sin((j+2)x) from the Chebyshev recurrence
            tq[3, i] = tq[4, i] * sj - tq[5, i]
            tq[5, i] = sj


@njit(inline="always")
def _rhs_sc(t, x, s1, s2, s3, c1, c2, c3, mode, pre, tk, tf, A, tconst, dx, ws):
    """:func:`rhs` with the sines and cosines of phi_1..3 given."""
    tau0, tau1, tau2 = torque3(t, tk, tf, A, tconst)
    return _rhs_tau(x, s1, s2, s3, c1, c2, c3, mode, pre, tau0, tau1, tau2, dx, ws)


@njit(inline="always")
def _rhs_tau(x, s1, s2, s3, c1, c2, c3, mode, pre, tau0, tau1, tau2, dx, ws):
    """:func:`rhs` with the sines and cosines of phi_1..3 and the torques given."""
    fN, fT, _ = _dynamics_sc(x, s1, s2, s3, c1, c2, c3, tau0, tau1, tau2, mode, pre, dx[4:8],
                             ws)
    for i in range(4):
        dx[i] = x[4 + i]
    dx[8] = tau0 * (x[5] - x[6]) + tau1 * (x[6] - x[7]) + tau2 * x[7]
    if mode == FREE:
        dx[9] = 0.0
    else:
        dgT = (pre[PRE_L] * ws[SINCOS + 3] * x[5] + pre[PRE_L + 1] * ws[SINCOS + 4] * x[6]
               + pre[PRE_L + 2] * ws[SINCOS + 5] * x[7])
        dx[9] = fT * dgT
    dx[10] = tau0 * tau0 + tau1 * tau1 + tau2 * tau2
    dx[11] = fN
    return fN, fT


@njit(inline="always")
def _stage_state(x, h, K, a, s, xs, n):
    """xs[:n] = x[:n] + h sum_{j < s} a_j K_j[:n] (the zero coefficients skipped; rows of K
    are contiguous, so the inner loop vectorises). A stage's state needs only the N_MECH
    mechanical entries: the right-hand side never reads the quadratures."""
    for i in range(n):
        xs[i] = 0.0
    for j in range(s):
        c = a[j]
        if c != 0.0:
            for i in range(n):
                xs[i] += c * K[j, i]
    for i in range(n):
        xs[i] = x[i] + h * xs[i]


@njit(inline="always")
def _start_sincos(x, sc0):
    """sin and cos of x's phi_1..3 into sc0 (6,), from libm."""
    for i in range(3):
        sc0[i] = math.sin(x[1 + i])
        sc0[3 + i] = math.cos(x[1 + i])


@njit(inline="always")
def _rk_step(t, x, h, mode, pre, tk, tf, A, tconst, K, xs, xnew, rtol, atol, ws, fs, sc0, tq):
    """One DOP853 step from (t, x) with K[0] = f(t, x) given; K[12] = f(t + h, xnew) after,
    each stage's (f_N, f_T) in N into fs[:, 1..12], sin and cos of x's phi_1..3 into sc0 (6,);
    tq (_TQ_SHAPE) scratch for the stage torques.

    Returns the error norm (the 5th- and 3rd-order estimates combined as in Hairer's code).
    """
    _start_sincos(x, sc0)
    return _rk_step_sc(t, x, h, mode, pre, tk, tf, A, tconst, K, xs, xnew, rtol, atol, ws, fs,
                       sc0, tq)


@njit(inline="always")
def _rk_step_sc(t, x, h, mode, pre, tk, tf, A, tconst, K, xs, xnew, rtol, atol, ws, fs, sc0,
                tq):
    """:func:`_rk_step` with sc0 given (sin and cos of x's phi_1..3); the final stage's, of
    xnew's, are in ws[SINCOS:SINCOS+6] after it."""
    _torques_at(t, h, _C_STEP, tk, tf, A, tconst, tq)
    for s in range(1, _NS):
        _stage_state(x, h, K, _A[s], s, xs, N_MECH)
        fs[0, s], fs[1, s] = _rhs_stage(xs, x, sc0, mode, pre, tq, s - 1, K[s], ws)
    _stage_state(x, h, K, _B, _NS, xnew, N_STATE)
    fN, fT = _rhs_stage(xnew, x, sc0, mode, pre, tq, _NS - 1, K[_NS], ws)
    fs[0, _NS] = fN
    fs[1, _NS] = fT
    ws[_F_LAST] = fN
    ws[_F_LAST + 1] = fT
    e5 = 0.0
    e3 = 0.0
    for i in range(N_MECH):  # quadratures are not error-controlled
        a5 = 0.0
        a3 = 0.0
        for j in range(_NS + 1):
            if _E5[j] != 0.0:
                a5 += _E5[j] * K[j, i]
            if _E3[j] != 0.0:
                a3 += _E3[j] * K[j, i]
        sc = atol + rtol * max(abs(x[i]), abs(xnew[i]))
        e5 += (a5 / sc) ** 2
        e3 += (a3 / sc) ** 2
    if e5 == 0.0 and e3 == 0.0:
        return 0.0
    return abs(h) * e5 / math.sqrt((e5 + 0.01 * e3) * N_MECH)


# the step as a call, for the rare shortened step to an event: inlining the step twice
# into the loop would double the loop's compile time for nothing. With sc0 as the full
# step had it: the event was located on that step's dense output, built on the same sc0
# (from libm instead, the two differ by an ulp, and a graze's state at its located
# contact came out a hair off the wall: a take-off 1e-13 s after it, and a second contact)
_rk_step_sc_call = njit(cache=True)(_rk_step_sc.py_func)


@njit(inline="always")
def _dense(t, x, xnew, h, mode, pre, tk, tf, A, tconst, K, F, xs, ws, sc0, tq):
    """The 7th-order dense output of an accepted step into F (7, N_STATE): 3 more stages
    (sc0: sin and cos of x's phi_1..3, as :func:`_rk_step` left them; tq scratch)."""
    _torques_at(t, h, _C_EXTRA, tk, tf, A, tconst, tq)
    for e in range(_NK - _NS - 1):
        s = _NS + 1 + e
        _stage_state(x, h, K, _A_EXTRA[e], s, xs, N_MECH)
        _rhs_stage(xs, x, sc0, mode, pre, tq, e, K[s], ws)
    for i in range(N_STATE):
        dy = xnew[i] - x[i]
        F[0, i] = dy
        F[1, i] = h * K[0, i] - dy
        F[2, i] = 2.0 * dy - h * (K[_NS, i] + K[0, i])
    for r in range(4):
        for i in range(N_STATE):
            F[3 + r, i] = 0.0
        for j in range(_NK):
            c = _D[r, j]
            if c != 0.0:
                for i in range(N_STATE):
                    F[3 + r, i] += c * K[j, i]
        for i in range(N_STATE):
            F[3 + r, i] *= h


@njit(inline="always")
def _interp_one(x, F, theta, i):
    """Entry i of the dense output at fraction theta of the step."""
    u = 1.0 - theta
    v = F[6, i] * theta
    v = (v + F[5, i]) * u
    v = (v + F[4, i]) * theta
    v = (v + F[3, i]) * u
    v = (v + F[2, i]) * theta
    v = (v + F[1, i]) * u
    v = (v + F[0, i]) * theta
    return x[i] + v


@njit(cache=True)
def _interp(x, h, F, theta, out, n):
    """Dense output of the first n state entries at fraction theta of the step into out
    (``h`` unused: the signature of the 5(4) kernel's, so the event helpers read alike)."""
    for i in range(n):
        out[i] = _interp_one(x, F, theta, i)


@njit(inline="always")
def _with_remainder(drop, d0, d1, d2, d3, pre):
    """A bound in m on how far the toe comes toward the wall, from ``drop``, the bound on its
    first-order motion P, and d0 (y4), d1..d3 (phi_1..3), the most each entry moves: drop
    plus the cosines' remainder sum l_k d_k^2 / 2, or the cruder d_0 + sum l_k d_k (cos is
    1-Lipschitz) when that is smaller."""
    l1 = pre[PRE_L]; l2 = pre[PRE_L + 1]; l3 = pre[PRE_L + 2]
    crude = d0 + l1 * d1 + l2 * d2 + l3 * d3
    return min(crude, drop + 0.5 * (l1 * d1 * d1 + l2 * d2 * d2 + l3 * d3 * d3))


@njit(inline="always")
def _gap_drop_bound(h, F, pre, sc0):
    """Upper bound in m of g_N(0) - min g_N(theta) on the dense output of a step, theta in
    [0, 1]: how far the toe can come toward the wall within it.

    The interpolant is x(0) + sum_k F_k theta^a (1-theta)^b, every basis function >= 0 on
    [0, 1] with largest value _F_MAX[k]. With cos(phi + d) - cos phi = -sin(phi) d + r,
    |r| <= d^2 / 2, the change of g_N = y4 - sum l_k cos phi_k is P(theta) + R, P = dy4 +
    sum l_k sin phi_k(0) dphi_k (the toe's normal motion to first order, a combination of
    the interpolant's entries: the leg's and the foot's motions that cancel at the toe
    cancel in the bound) and |R| <= sum l_k d_k^2 / 2, d_k = sum_j _F_MAX[j] |F_j,k| the
    most phi_k moves. P's rows combined are P's coefficients c_k, so P >= sum_k _F_MAX[k]
    min(c_k, 0): a toe moving away from the wall (c_k > 0) is not charged for it. The
    cruder d_0 + sum l_k d_k (cos is 1-Lipschitz) when that is smaller. ``h`` unused (the
    rows of F carry it); sc0 holds sin phi_1..3 at the step's start.
    """
    a1 = pre[PRE_L] * sc0[0]; a2 = pre[PRE_L + 1] * sc0[1]; a3 = pre[PRE_L + 2] * sc0[2]
    drop = 0.0; d0 = 0.0; d1 = 0.0; d2 = 0.0; d3 = 0.0
    for k in range(_N_F):
        b = _F_MAX[k]
        drop += b * max(0.0, -(F[k, 0] + a1 * F[k, 1] + a2 * F[k, 2] + a3 * F[k, 3]))
        d0 += b * abs(F[k, 0]); d1 += b * abs(F[k, 1])
        d2 += b * abs(F[k, 2]); d3 += b * abs(F[k, 3])
    return _with_remainder(drop, d0, d1, d2, d3, pre)


# m: what a free step's quintic bound (:func:`_gap_drop_bound_hermite`) must leave of the gap
# for the step to need no dense output. The quintic through the step's ends, slopes and
# accelerations is within 1.7e-8 m in g_N of the 7th-order dense output on the free steps of
# Case 1 DE trials and random kicks (test_kernel), so 1 um is 60 times what it errs by there.
_HERMITE_MARGIN = 1e-6


@njit(inline="always")
def _gap_drop_bound_hermite(x, xnew, h, K, pre, sc0):
    """:func:`_gap_drop_bound` on the quintic Hermite interpolant of the positions (y4,
    phi_1..3) instead of the dense output: its data, the step's end values, slopes (the
    velocities) and second derivatives (the accelerations, K[0] and K[12]), are there after
    every step, where the dense output costs 3 right-hand sides. Its Bernstein coefficients
    (b_0 = 0, b_1 = h v_0 / 5, b_2 = 2 h v_0 / 5 + h^2 a_0 / 20, and their mirror images from
    the end) bound it: the combination P's least coefficient bounds P below, each angle's
    largest |b_j| bounds how far it moves (d_k)."""
    c1 = 0.0; c2 = 0.0; c3 = 0.0; c4 = 0.0; c5 = 0.0
    d0 = 0.0; d1 = 0.0; d2 = 0.0; d3 = 0.0
    h2 = h * h
    for i in range(4):
        dy = xnew[i] - x[i]
        v0 = h * K[0, i]; v1 = h * K[_NS, i]
        a0 = h2 * K[0, 4 + i]; a1 = h2 * K[_NS, 4 + i]
        b1 = 0.2 * v0
        b2 = 0.4 * v0 + 0.05 * a0
        b3 = dy - 0.4 * v1 + 0.05 * a1
        b4 = dy - 0.2 * v1
        if i == 0:
            w = 1.0
        else:
            w = pre[PRE_L + i - 1] * sc0[i - 1]
        c1 += w * b1; c2 += w * b2; c3 += w * b3; c4 += w * b4; c5 += w * dy
        d = max(abs(b1), abs(b2), abs(b3), abs(b4), abs(dy))
        if i == 0:
            d0 = d
        elif i == 1:
            d1 = d
        elif i == 2:
            d2 = d
        else:
            d3 = d
    return _with_remainder(-min(0.0, c1, c2, c3, c4, c5), d0, d1, d2, d3, pre)


@njit(inline="always")
def _hermite_one(x, xnew, h, K, theta, i):
    """Entry i at fraction theta of an accepted step on the cubic Hermite interpolant (the
    dense output's first three rows: the step's ends and slopes)."""
    dy = xnew[i] - x[i]
    f1 = h * K[0, i] - dy
    f2 = 2.0 * dy - h * (K[_NS, i] + K[0, i])
    return x[i] + ((f2 * theta + f1) * (1.0 - theta) + dy) * theta


# the stages in the order of their abscissae c (the 13th at c = 1 is the step's end)
_ORDER = np.argsort(np.append(_C, 1.0), kind="stable")
# a sampled quantity must stay this share of its variation over the step away from 0
_QUIET_MARGIN = 0.1


@njit(inline="always")
def _span(vals, n):
    """(smallest, largest) of the first n samples."""
    lo = vals[0]
    hi = vals[0]
    for i in range(1, n):
        lo = min(lo, vals[i])
        hi = max(hi, vals[i])
    return lo, hi


@njit(inline="always")
def _clear_of_zero(lo, hi):
    """Samples spanning [lo, hi] are positive by at least _QUIET_MARGIN of their spread."""
    return lo > _QUIET_MARGIN * (hi - lo)


@njit(inline="always")
def _monotonic(fs, dg0, dg1):
    """No extremum of g_N inside the step by its samples: dg_N/dt has one sign at both ends,
    and the stage samples of f_N follow it up to _QUIET_MARGIN of their spread (two extrema
    in one step would turn them back by about their whole spread)."""
    if not (dg0 * dg1 > 0.0):
        return False
    tol = _QUIET_MARGIN * (fs[0, _ORDER[_NS]] - fs[0, _ORDER[0]])
    if dg0 > 0.0:  # g_N rising: f_N falling
        tol = -tol
        for j in range(1, _NS + 1):
            if fs[0, _ORDER[j]] - fs[0, _ORDER[j - 1]] > tol:
                return False
    else:
        for j in range(1, _NS + 1):
            if fs[0, _ORDER[j]] - fs[0, _ORDER[j - 1]] < -tol:
                return False
    return True


@njit(inline="always")
def _quiet_contact(mode, fs, K, pre, dg0, dg1, watch_dphi1, q, peak):
    """True when a contact step's 13 stage samples show that nothing can happen in it, so
    that it needs neither its dense output nor the scan: f_N clear of 0 (no take-off, no
    lift) and either monotonic in time (no deeper penetration inside the step than at its
    ends) or, with its largest sample, clear below the running peak ``peak`` (N); the stick
    margin mu f_N - |f_T| or the slip speed clear of 0; with ``watch_dphi1``, dphi_1/dt < 0
    at every stage. Clear of 0 means by _QUIET_MARGIN of the quantity's spread over the
    step, far above the stage states' own error; a step that
    fails any of these goes through the dense output and the scan as before. fs[:, 0]
    holds the start's (f_N, f_T); q (13,) is scratch."""
    lo, hi = _span(fs[0], _NS + 1)
    if not _clear_of_zero(lo, hi):
        return False
    # an extremum inside: a maximum of f_N needs no locating when even the largest sample
    # plus the margin stays below the running peak
    if not _monotonic(fs, dg0, dg1) and hi + _QUIET_MARGIN * (hi - lo) >= peak:
        return False
    mu = pre[PRE_MU]
    if mode == STICK:
        for j in range(_NS + 1):
            q[j] = mu * fs[0, j] - abs(fs[1, j])
    else:
        if mu <= 0.0:
            return False
        for j in range(_NS + 1):
            # the friction power f_T dg_T/dt = -mu f_N v (K[:, 9]) gives the slip speed v
            q[j] = -K[j, 9] / (mu * fs[0, j])
    lo, hi = _span(q, _NS + 1)
    if not _clear_of_zero(lo, hi):
        return False
    if watch_dphi1:
        for j in range(_NS + 1):
            if K[j, 1] >= 0.0:
                return False
    return True


# Event functions, all evaluated on the dense output. kind:
# 0 g_N, 1 dg_N/dt, 2 slip speed along the sliding direction, 3 stick margin mu f_N - |f_stick|
@njit(cache=True)
def _event_value(kind, theta, x, h, F, t0, mode, pre, tk, tf, A, tconst, buf):
    _interp(x, h, F, theta, buf, N_MECH)
    if kind <= 2:
        gT, gN, dgT, dgN = toe(buf, pre)
        if kind == 0:
            return gN
        if kind == 1:
            return dgN
        return dgT if mode == SLIDE_POS else -dgT
    tau0, tau1, tau2 = torque3(t0 + theta * h, tk, tf, A, tconst)
    fN, fT, fstick = _dynamics(buf, tau0, tau1, tau2, STICK, pre, buf[_ACC:_ACC + 4],
                                 buf[_WS:_WS + N_WORK])
    return pre[PRE_MU] * fN - abs(fstick)


@njit(cache=True)
def _root(kind, lo, hi, flo, fhi, x, h, F, t0, mode, pre, tk, tf, A, tconst, buf):
    """Illinois root of an event function between theta lo and hi (sign change given)."""
    if flo == 0.0:
        return lo
    side = 0
    for _ in range(100):
        if hi - lo <= 1e-14:
            break
        m = (lo * fhi - hi * flo) / (fhi - flo)
        if not (lo < m < hi):
            m = 0.5 * (lo + hi)
        fm = _event_value(kind, m, x, h, F, t0, mode, pre, tk, tf, A, tconst, buf)
        if fm == 0.0:
            return m
        if (fm > 0.0) == (fhi > 0.0):
            hi = m; fhi = fm
            if side == 1:
                flo *= 0.5
            side = 1
        else:
            lo = m; flo = fm
            if side == -1:
                fhi *= 0.5
            side = -1
    return hi


@njit(cache=True)
def _first_crossing(kind, want_positive, values_at, v0, x, h, F, t0, mode, pre, tk, tf, A,
                    tconst, buf, limit):
    """Earliest theta in (0, limit] where an event function crosses to the wanted sign.

    ``values_at`` holds the function at _THETAS; ``v0`` at theta = 0 (clamped to the
    starting side). Returns 2.0 when there is no crossing.
    """
    prev_t = 0.0
    prev_v = v0
    for s in range(4):
        th = _THETAS[s]
        if th > limit:
            break
        v = values_at[s]
        eps = _G_NOISE if kind == 0 else 0.0
        crossed = v > eps if want_positive else v < -eps
        if crossed:
            if kind == 0 and prev_t == 0.0 and abs(prev_v) <= _G_NOISE:
                # the step starts on the wall (just after an event; its g_N there exactly 0
                # or a rounding off it: a graze entered at -1.1e-16 m once took off 1e-13 s
                # later, before its dip): if g_N first moved the other way, the crossing is
                # after the turning point, not at theta = 0
                d0 = _event_value(1, 0.0, x, h, F, t0, mode, pre, tk, tf, A, tconst, buf)
                d1 = _event_value(1, th, x, h, F, t0, mode, pre, tk, tf, A, tconst, buf)
                away = d0 < 0.0 < d1 if want_positive else d0 > 0.0 > d1
                if away:
                    tm = _root(1, 0.0, th, d0, d1, x, h, F, t0, mode, pre, tk, tf, A, tconst,
                               buf)
                    gm = _event_value(0, tm, x, h, F, t0, mode, pre, tk, tf, A, tconst, buf)
                    if (gm < 0.0) if want_positive else (gm > 0.0):
                        return _root(0, tm, th, gm, v, x, h, F, t0, mode, pre, tk, tf, A,
                                     tconst, buf)
            return _root(kind, prev_t, th, prev_v, v, x, h, F, t0, mode, pre, tk, tf, A, tconst,
                         buf)
        prev_t = th
        prev_v = v
    return 2.0


@njit(cache=True)
def _extremum_crossing(into_wall, gvals, dgvals, g0, dg0, x, h, F, t0, mode, pre, tk, tf, A,
                       tconst, buf):
    """A dip (FREE) or a lift (contact) of g_N between two scan points.

    Finds an interior extremum of g_N (sign change of dg_N/dt between scan points) whose
    value is past the wall, and returns the theta where g_N first crosses 0 before it
    (2.0 when there is none). ``into_wall`` True looks for a minimum below 0.
    """
    prev_t = 0.0
    prev_g = g0
    prev_dg = dg0
    for s in range(4):
        th = _THETAS[s]
        dg = dgvals[s]
        turns = (prev_dg < 0.0 < dg) if into_wall else (prev_dg > 0.0 > dg)
        if turns:
            tm = _root(1, prev_t, th, prev_dg, dg, x, h, F, t0, mode, pre, tk, tf, A, tconst,
                       buf)
            gm = _event_value(0, tm, x, h, F, t0, mode, pre, tk, tf, A, tconst, buf)
            past = gm < -_G_NOISE if into_wall else gm > _G_NOISE
            if past:
                glo = min(prev_g, 0.0) if not into_wall else max(prev_g, 0.0)
                return _root(0, prev_t, tm, glo, gm, x, h, F, t0, mode, pre, tk, tf, A, tconst,
                             buf)
        prev_t = th
        prev_g = gvals[s]
        prev_dg = dg
    return 2.0


# a rejected step's error norm above which its shrink factor takes 0.85 more (see the loop)
_FAR_OFF_ERR = 1e4
#: contact steps whose errors set the next one (:func:`_contact_step`): a ring of the wall
#: spring (~650 Hz) is 6-8 steps of a push at rtol 1e-8, so two rings
_RING_WINDOW = 16


@njit(inline="always")
def _eighth_root_inv(e):
    """e^(-1/8) for e > 0 by three square roots (correctly rounded each, so within a few ulp
    of pow's), at a fraction of pow's cost on the step controller's path."""
    return 1.0 / math.sqrt(math.sqrt(math.sqrt(e)))


@njit(inline="always")
def _grown_step(h, err, err_prev):
    """The step after an accepted one of length h: grown (or shrunk) on the larger of its
    error norm and the last accepted one's, err_prev (see the loop), within 0.2-5x."""
    e = max(err, err_prev)
    return h * max(0.2, min(5.0, 0.9 * _eighth_root_inv(e) if e > 0.0 else 5.0))


@njit(cache=True)
def _contact_step(h, err, err_prev, hlim):
    """The step after a contact step of length h with error norm err (accepted if <= 1,
    else rejected; err_prev the last accepted one's): the shortest of the steps the last
    _RING_WINDOW contact steps' errors allow (the error goes as h^8), once there are that many
    since the last event, else the larger-of-two rule of free flight (:func:`_grown_step`).
    hlim (_RING_WINDOW + 1,) keeps those steps and, in its last entry, how many were recorded
    since the event.

    The error estimate of one step depends on where in the ring it falls (0.00 one step, 0.8
    the next): a step grown on the last one or two comes back at the ring's worst phase and
    is rejected (17 % of a 0.1 s push's steps were), one that keeps to the worst of two rings
    is not, and is as long as the rejected ones would have allowed."""
    n = int(hlim[_RING_WINDOW])
    hlim[n % _RING_WINDOW] = h * _eighth_root_inv(err) if err > 0.0 else math.inf
    hlim[_RING_WINDOW] = n + 1
    if err > 1.0:
        return 0.0
    if n + 1 >= _RING_WINDOW:
        lim = hlim[0]
        for i in range(1, _RING_WINDOW):
            lim = min(lim, hlim[i])
        return min(5.0 * h, max(0.2 * h, lim))
    return _grown_step(h, err, err_prev)


# the order in the step-size estimate of :func:`_initial_step` (Hairer's, for DOP853)
_ORDER_EST = 8.0


@njit(cache=True)
def _initial_step(t, x, f0, mode, pre, tk, tf, A, tconst, rtol, atol, hmax, xs, f1, ws):
    """A first step size in s from (t, x) with f0 = f(t, x): Hairer's estimate (HINIT of
    DOP853, norms as the error norm's, over the N_MECH mechanical entries). A Euler step of
    0.01 ||x|| / ||f|| gives the second derivative's size d2; the step is the one whose
    8th-order term (0.01 / max(||f||, d2))^(1/9) would be about the tolerance, at most 100
    times the Euler step and ``hmax``. One right-hand side (xs, f1 scratch); every later step
    is the error controller's, so an estimate off by a factor costs a step or a rejection,
    where the fixed 1 us start cost five steps of growth."""
    dny = 0.0
    dnf = 0.0
    for i in range(N_MECH):
        sk = atol + rtol * abs(x[i])
        dny += (x[i] / sk) ** 2
        dnf += (f0[i] / sk) ** 2
    if dnf <= 1e-10 or dny <= 1e-10:
        h = 1e-6
    else:
        h = 0.01 * math.sqrt(dny / dnf)
    h = min(h, hmax)
    for i in range(N_STATE):
        xs[i] = x[i] + h * f0[i]
    rhs(t + h, xs, mode, pre, tk, tf, A, tconst, f1, ws)
    d2 = 0.0
    for i in range(N_MECH):
        sk = atol + rtol * abs(x[i])
        d2 += ((f1[i] - f0[i]) / sk) ** 2
    d2 = math.sqrt(d2 / N_MECH) / h
    d12 = max(d2, math.sqrt(dnf / N_MECH))
    if d12 <= 1e-15:
        h1 = max(1e-6, h * 1e-3)
    else:
        h1 = (0.01 / d12) ** (1.0 / (_ORDER_EST + 1.0))
    return min(100.0 * h, h1, hmax)


@njit(cache=True)
def integrate(x, t0, t_end, mode, pre, tk, tf, A, tconst, rtol, atol, hmax, h0,
              stop_at_takeoff, stop_dphi1_positive, ts, xs, ms, stats, max_steps):
    """Advance the state ``x`` (12,) in place from t0 to t_end by DOP853 steps
    (:func:`kick_ros.core.integrator.integrate`'s contract).

    Args:
        mode: contact mode at t0, or UNDECIDED to decide from the state and torques.
        pre: :func:`kick_ros.core.model.precompute` vector.
        tk, tf, A, tconst: torque source (TORQUE_FOURIER with duration tf in s and
            coefficients A (h, 3) in N m, or TORQUE_CONSTANT with tconst (3,) in N m).
        rtol, atol: error tolerances on the 8 mechanical states; hmax: step limit in s.
        h0: the first step in s; 0 for :func:`_initial_step`'s estimate.
        stop_at_takeoff: return at the first take-off after t0.
        stop_dphi1_positive: return as soon as dphi_1/dt > 0 is seen before take-off (the
            push case's constraint (20) is then broken, whatever follows); the time is
            stats[ST_T_DPHI1_POSITIVE] (-1 when it never happens).
        ts, xs, ms: sample times (sorted, s), output states (n, 12) and modes (n,).
        stats: output statistics, see :data:`kick_ros.core.integrator.STAT`.
        max_steps: accepted + rejected step budget.

    Returns:
        The contact mode at the end.
    """
    _reset_stats(stats)
    K = np.empty((_NK, N_STATE))
    F = np.empty((_N_F, N_STATE))  # the accepted step's dense output
    xs_buf = np.empty(N_STATE)
    xnew = np.empty(N_STATE)
    buf = np.empty(_BUF)
    ws = buf[_WS:_WS + N_WORK]
    gv = np.empty(4)
    dgv = np.empty(4)
    ev = np.empty(4)
    dp = np.empty(4)  # dphi_1/dt at the scan points
    fs = np.zeros((2, _NS + 1))  # (f_N, f_T) at the stages of the last step
    qbuf = np.empty(_NS + 1)
    sc0 = np.empty(6)  # sin, cos of phi_1..3 at the last step's start
    sc1 = np.empty(6)  # the same at its end (its final stage's)
    # accepted steps since sc0 came from libm: the next step starts from the last one's
    # final-stage values (the angle-sum series on the step's start, within 0.55 ulp of
    # libm for the values it is given: after _SC_CHAIN steps at most ~9 ulp, 2e-15, against
    # the step's rtol of 1e-8), and from libm again after _SC_CHAIN or any event
    chained = 0
    tq = np.empty(_TQ_SHAPE)  # the stage torques of a step and their scratch (_torques_at)
    t = t0
    if mode == UNDECIDED:
        mode = _initial_mode(x, t, pre, tk, tf, A, tconst)
        if mode != FREE:
            stats[ST_CONTACT_START] = t
            stats[ST_N_CONTACTS] = 1.0
    fN, fT = rhs(t, x, mode, pre, tk, tf, A, tconst, K[0], ws)
    # toe kinematics and wall forces at x, from the right-hand side evaluated there (K[0])
    _, g0, dgT0, dg0 = toe_ws(x, pre, ws)
    fN0 = fN; fT0 = fT; t_k0 = t
    if h0 > 0.0:
        h = h0
    else:
        h = _initial_step(t, x, K[0], mode, pre, tk, tf, A, tconst, rtol, atol, hmax, xs_buf,
                          K[1], ws)
    n_steps = 0
    events_here = 0
    t_last_event = -1.0
    ip = 0
    while ip < ts.shape[0] and ts[ip] <= t:
        for i in range(N_STATE):
            xs[ip, i] = x[i]
        ms[ip] = mode
        ip += 1
    takeoff_seen = False
    status = 0
    # steps longer than hmax in free flight (see the module docstring): the bound on the
    # last far step's g_N change per second of step; 0 when there is none to go by
    free_rate = 0.0
    long_ok = not stop_dphi1_positive
    err_prev = 0.0  # the error norm of the last accepted step
    hlim = np.zeros(_RING_WINDOW + 1)  # :func:`_contact_step`'s record
    while t < t_end:
        if n_steps >= max_steps:
            status = 1
            break
        cap = hmax
        if long_ok and mode == FREE and free_rate > 0.0:
            cap = max(hmax, 0.5 * (g0 - _GAP_MARGIN) / free_rate)
        h = min(h, cap)
        stop = t_end
        if tk == TORQUE_FOURIER and t < tf < t_end:
            stop = tf
        at_stop = False
        if t + h >= stop:
            h = stop - t
            at_stop = True
        if chained == 0:
            _start_sincos(x, sc0)
        err = _rk_step_sc(t, x, h, mode, pre, tk, tf, A, tconst, K, xs_buf, xnew, rtol, atol,
                          ws, fs, sc0, tq)
        for i in range(6):
            sc1[i] = ws[SINCOS + i]
        n_steps += 1
        # K[12] is f(t + h, xnew): keep its toe kinematics and forces for the next step
        _, g1, dgT1, dg1 = _toe_ws(xnew, pre, ws)
        fN1 = ws[_F_LAST]; fT1 = ws[_F_LAST + 1]
        if not (err <= 1.0):
            if not math.isfinite(err) and h < 1e-13:
                status = 4
                break
            stats[ST_N_REJECTED] += 1.0
            if mode != FREE and math.isfinite(err):
                _contact_step(h, err, err_prev, hlim)
            fac = 0.9 * _eighth_root_inv(err) if math.isfinite(err) else 0.1
            if err > _FAR_OFF_ERR:
                # far outside the regime where the error goes as h^8 (a free-flight step
                # into the wall's 650 Hz ring, err ~ 5e5): the prediction lands ~15 % long
                # and was rejected again in most Case 1 trials
                fac *= 0.85
            h *= max(0.1, min(1.0, fac))
            if h < 1e-14 * max(1.0, abs(t)):
                status = 3
                break
            continue
        stats[ST_N_ACCEPTED] += 1.0
        # ---- the accepted step's first event (theta th_ev of kind kind_ev), if any ----
        th_ev = 2.0
        kind_ev = -1
        # a contact step in which nothing can happen by its stage samples needs neither
        # its dense output nor the scan (unless a sample time falls in the step)
        quiet = False
        # a free step whose quintic keeps the toe off the wall needs no dense output either
        hermite_far = False
        sampled = ip < ts.shape[0] and ts[ip] <= t + h
        if mode != FREE and not sampled:
            fs[0, 0] = fN0
            fs[1, 0] = fT0
            quiet = _quiet_contact(mode, fs, K, pre, dg0, dg1,
                                   stop_dphi1_positive and not takeoff_seen, qbuf,
                                   stats[ST_PEAK_FN])
        elif mode == FREE and not sampled:
            bound = _gap_drop_bound_hermite(x, xnew, h, K, pre, sc0)
            hermite_far = g0 > bound + _HERMITE_MARGIN
        if quiet:
            far = False
        elif hermite_far:
            far = True
            free_rate = bound / h
        else:
            _dense(t, x, xnew, h, mode, pre, tk, tf, A, tconst, K, F, xs_buf, ws, sc0, tq)
            bound = _gap_drop_bound(h, F, pre, sc0) if mode == FREE else 0.0
            far = mode == FREE and g0 > bound + _GAP_MARGIN
            if h > hmax and not far:
                # a step longer than hmax is kept only where the toe provably stays off the
                # wall: redo it at hmax, where the scan resolves a dip inside one step
                stats[ST_N_REJECTED] += 1.0
                h = hmax
                free_rate = 0.0
                continue
            free_rate = bound / h if far else 0.0
        if quiet or hermite_far:
            if quiet:
                # nothing happens in this contact step: the deepest penetration is at an end
                stats[ST_PEAK_FN] = max(stats[ST_PEAK_FN], fN1)
            for s in range(4):
                dp[s] = _hermite_one(x, xnew, h, K, _THETAS[s], 5)
        elif far:
            # the toe cannot reach the wall on this step's dense output: no event, and
            # only dphi_1/dt is needed at the scan points
            for s in range(4):
                dp[s] = _interp_one(x, F, _THETAS[s], 5)
        else:
            for s in range(4):
                _interp(x, h, F, _THETAS[s], buf, N_MECH)
                if mode == STICK:
                    # the stick margin mu f_N - |f_stick| here (event kind 3, as
                    # _event_value computes it); the toe then from the same sines and cosines
                    q0, q1, q2 = torque3(t + _THETAS[s] * h, tk, tf, A, tconst)
                    fNs, _, fss = _dynamics(buf, q0, q1, q2, STICK, pre, buf[_ACC:_ACC + 4],
                                              buf[_WS:_WS + N_WORK])
                    ev[s] = pre[PRE_MU] * fNs - abs(fss)
                    gT, gN, dgT, dgN = toe_ws(buf, pre, buf[_WS:_WS + N_WORK])
                else:
                    gT, gN, dgT, dgN = toe(buf, pre)
                gv[s] = gN
                dgv[s] = dgN
                dp[s] = buf[5]
                if mode == SLIDE_POS:
                    ev[s] = dgT
                elif mode == SLIDE_NEG:
                    ev[s] = -dgT
            # g_N crossing 0 into the wall (free) or off it (contact), at a scan point or at
            # an extremum between two; g0 clamped to the side the step starts on
            into_wall = mode == FREE
            g_start = max(g0, 0.0) if into_wall else min(g0, 0.0)
            th = _first_crossing(0, not into_wall, gv, g_start, x, h, F, t, mode, pre, tk, tf,
                                 A, tconst, buf, 1.0)
            th2 = _extremum_crossing(into_wall, gv, dgv, g_start, dg0, x, h, F, t, mode, pre,
                                     tk, tf, A, tconst, buf)
            th = min(th, th2)
            if th <= 1.0:
                th_ev = th
                kind_ev = 0
        if not far and not quiet and mode != FREE:
            # the friction event: the stick margin or the slip speed reaching 0
            if mode == STICK:
                if t_k0 == t:
                    fs0 = fT0  # K[0] = f(t, x) in STICK mode: its f_T is the holding force
                else:
                    q0, q1, q2 = torque3(t, tk, tf, A, tconst)
                    fN0, _, fs0 = _dynamics(x, q0, q1, q2, STICK, pre, buf[_ACC:_ACC + 4], ws)
                th3 = _first_crossing(3, False, ev, max(pre[PRE_MU] * fN0 - abs(fs0), 0.0), x, h,
                                      F, t, mode, pre, tk, tf, A, tconst, buf, min(th_ev, 1.0))
            else:
                v0 = dgT0 if mode == SLIDE_POS else -dgT0
                th3 = _first_crossing(2, False, ev, max(v0, 0.0), x, h, F, t, mode, pre, tk,
                                      tf, A, tconst, buf, min(th_ev, 1.0))
            if th3 < th_ev:
                th_ev = th3
                kind_ev = 3 if mode == STICK else 2
            # deepest penetration inside the step (up to an event): a minimum of g_N
            prev_dg = dg0
            prev_t = 0.0
            lim = min(th_ev, 1.0)
            for s in range(5):
                if s < 4 and _THETAS[s] < lim:
                    th_s = _THETAS[s]
                    g_s = gv[s]
                    dg_s = dgv[s]
                elif lim == 1.0:
                    th_s = lim
                    g_s = gv[3]
                    dg_s = dgv[3]
                else:
                    th_s = lim
                    g_s = _event_value(0, lim, x, h, F, t, mode, pre, tk, tf, A, tconst, buf)
                    dg_s = _event_value(1, lim, x, h, F, t, mode, pre, tk, tf, A, tconst, buf)
                if prev_dg < 0.0 < dg_s:
                    tm = _root(1, prev_t, th_s, prev_dg, dg_s, x, h, F, t, mode, pre,
                               tk, tf, A, tconst, buf)
                    gm = _event_value(0, tm, x, h, F, t, mode, pre, tk, tf, A, tconst, buf)
                    stats[ST_PEAK_FN] = max(stats[ST_PEAK_FN], -pre[PRE_K] * gm)
                stats[ST_PEAK_FN] = max(stats[ST_PEAK_FN], -pre[PRE_K] * g_s)
                if th_s >= lim:
                    break
                prev_dg = dg_s
                prev_t = th_s
        lim = min(th_ev, 1.0)
        if not takeoff_seen:
            for s in range(4):
                if _THETAS[s] > lim:
                    break
                stats[ST_MAX_DPHI1] = max(stats[ST_MAX_DPHI1], dp[s])
                stats[ST_MIN_DPHI1] = min(stats[ST_MIN_DPHI1], dp[s])
                if dp[s] > 0.0 and stats[ST_T_DPHI1_POSITIVE] < 0.0:
                    stats[ST_T_DPHI1_POSITIVE] = t + _THETAS[s] * h
            if stop_dphi1_positive and stats[ST_T_DPHI1_POSITIVE] >= 0.0:
                break
        t_piece = t + lim * h
        if kind_ev < 0:
            t_piece = stop if at_stop else t + h
        while ip < ts.shape[0] and ts[ip] <= t_piece:
            th = (ts[ip] - t) / h
            _interp(x, h, F, min(th, 1.0), buf, N_STATE)
            for i in range(N_STATE):
                xs[ip, i] = buf[i]
            ms[ip] = mode
            ip += 1
        if kind_ev < 0:
            for i in range(N_STATE):
                x[i] = xnew[i]
            for i in range(N_STATE):
                K[0, i] = K[_NS, i]
            g0 = g1; dgT0 = dgT1; dg0 = dg1
            fN0 = fN1; fT0 = fT1; t_k0 = t + h
            chained += 1
            if chained < _SC_CHAIN:
                for i in range(6):
                    sc0[i] = sc1[i]
            else:
                chained = 0
            t = t_piece
            if not takeoff_seen:
                stats[ST_MAX_DPHI1] = max(stats[ST_MAX_DPHI1], x[5])
                stats[ST_MIN_DPHI1] = min(stats[ST_MIN_DPHI1], x[5])
            # grow by the larger of this step's error and the last one's: the estimate of
            # one step can be small by chance (the wall spring's ring passing a node),
            # and a step grown on it alone is rejected (4 in 10 of a push's steps were)
            if mode != FREE:
                h_next = _contact_step(h, err, err_prev, hlim)
            else:
                h_next = _grown_step(h, err, err_prev)
            err_prev = err
            if not at_stop or h_next > h:
                h = h_next
            continue
        # ---- an event at theta = th_ev: recompute the state there by a shorter step ----
        chained = 0
        he = th_ev * h
        if he > 0.0:
            _rk_step_sc_call(t, x, he, mode, pre, tk, tf, A, tconst, K, xs_buf, xnew, rtol,
                             atol, ws, fs, sc0, tq)
            for i in range(N_STATE):
                x[i] = xnew[i]
        te = t + he
        if te == t_last_event:
            events_here += 1
            if events_here > _MAX_EVENTS_AT_ONCE:
                status = 2
                break
        else:
            events_here = 0
            t_last_event = te
        stats[ST_N_EVENTS] += 1.0
        if stats[ST_T_FIRST_EVENT] < 0.0:
            stats[ST_T_FIRST_EVENT] = te
        if not takeoff_seen and he > 0.0:
            stats[ST_MAX_DPHI1] = max(stats[ST_MAX_DPHI1], x[5])
            stats[ST_MIN_DPHI1] = min(stats[ST_MIN_DPHI1], x[5])
        t = te
        mode, took_off = _mode_after_event(kind_ev, mode, x, t, pre, tk, tf, A, tconst, buf,
                                           stats, takeoff_seen)
        if took_off:
            takeoff_seen = True
            if stop_at_takeoff:
                break
        fN0, fT0 = rhs(t, x, mode, pre, tk, tf, A, tconst, K[0], ws)
        _, g0, dgT0, dg0 = toe_ws(x, pre, ws)
        t_k0 = t
        free_rate = 0.0
        hlim[_RING_WINDOW] = 0.0
    if status == 0:
        for i in range(N_STATE):
            if not math.isfinite(x[i]):
                status = 4
    stats[ST_STATUS] = status
    stats[ST_T_FINAL] = t
    stats[ST_H_LAST] = h
    stats[ST_MODE_FINAL] = mode
    while ip < ts.shape[0] and ts[ip] <= t:
        ip += 1
    return mode
