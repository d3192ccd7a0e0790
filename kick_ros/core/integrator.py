"""Compiled Dormand-Prince 5(4) integrator of the leg with exact contact events.

One call of :func:`integrate` advances the 12-entry state (8 mechanical + 4 quadratures,
:mod:`kick_ros.core.model`) from ``t0`` to ``t_end`` (or to the first take-off), switching
the contact mode at located events:

* FREE -> contact when the toe's gap ``g_N`` becomes negative, *including a dip that starts
  and ends inside one step*: every accepted step is scanned on its dense output at
  theta = 1/4, 1/2, 3/4, 1 for ``g_N < 0`` and for a minimum of ``g_N`` (a sign change of
  ``dg_N/dt``), whose depth is then found by root finding on ``dg_N/dt``;
* contact -> FREE (take-off) when ``g_N`` becomes positive, scanned the same way;
* sliding -> stick/reverse when the slip speed ``dg_T/dt`` reaches 0 (Filippov: stick if the
  tangential force that holds the toe satisfies ``|f_T| <= mu f_N``, else slide on in the
  direction the toe tends to go);
* stick -> sliding when ``|f_stick| = mu f_N``.

The torque switch-off at ``t_f`` is a step boundary (the torque's derivative jumps there).
An event is located on the dense output (Illinois root finding) and the state at the event
is then recomputed by a Runge-Kutta step of the shortened length from the step's start, so
the event state is as accurate as an accepted step.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .model import (FREE, N_MECH, N_STATE, N_WORK, PRE_HC, PRE_K, PRE_L, PRE_MU, SINCOS,
                    SLIDE_NEG, SLIDE_POS, STICK, WS_JX, WS_UX, cog_velocity_y, cog_y, dynamics,
                    dynamics_ws, toe, toe_ws)

__all__ = [
    "integrate", "UNDECIDED", "TORQUE_FOURIER", "TORQUE_CONSTANT", "STATUS", "STAT",
    "N_STATS", "ST_STATUS", "ST_TAKEOFF", "ST_TAKEOFF_TIME", "ST_TAKEOFF_VELOCITY",
    "ST_CONTACT_START", "ST_PEAK_FN", "ST_MAX_DPHI1", "ST_MIN_DPHI1", "ST_G_Y_TAKEOFF",
    "ST_N_ACCEPTED", "ST_N_REJECTED", "ST_N_EVENTS", "ST_T_FINAL", "ST_IMPULSE_TAKEOFF",
    "ST_H_LAST", "ST_MODE_FINAL", "ST_N_CONTACTS", "ST_T_FIRST_EVENT",
    "ST_T_DPHI1_POSITIVE", "ST_T_LAST_TAKEOFF", "ST_V_LAST_TAKEOFF", "ST_G_Y_LAST_TAKEOFF",
]

UNDECIDED = -9
TORQUE_FOURIER = 0
TORQUE_CONSTANT = 1

#: Status codes of a run.
STATUS = {0: "ok", 1: "step budget exhausted", 2: "event storm (too many mode switches at one instant)",
          3: "step size underflow", 4: "non-finite state"}
#: Layout of the statistics vector ``stats`` of :func:`integrate` (module constants: numba
#: folds them). Times in s, velocities in m/s (dphi_1/dt in rad/s), forces in N, impulse in
#: N s; ``status`` a :data:`STATUS` code, ``takeoff`` 0 or 1, ``mode_final`` a contact mode;
#: ``contact_start``, ``t_first_event`` and ``t_dphi1_positive`` are -1 until they happen.
ST_STATUS = 0
ST_TAKEOFF = 1
ST_TAKEOFF_TIME = 2
ST_TAKEOFF_VELOCITY = 3
ST_CONTACT_START = 4
ST_PEAK_FN = 5
ST_MAX_DPHI1 = 6
ST_MIN_DPHI1 = 7
ST_G_Y_TAKEOFF = 8
ST_N_ACCEPTED = 9
ST_N_REJECTED = 10
ST_N_EVENTS = 11
ST_T_FINAL = 12
ST_IMPULSE_TAKEOFF = 13
ST_H_LAST = 14
ST_MODE_FINAL = 15
ST_N_CONTACTS = 16
ST_T_FIRST_EVENT = 17
ST_T_DPHI1_POSITIVE = 18
#: The latest take-off (time, dG_y/dt, G_y), updated at every take-off, the first included:
#: after a run to the horizon (not stopped at the first take-off) the kick's last take-off,
#: so a kick that hits the wall more than once is judged after its last contact. -1 / 0 / 0
#: until a take-off happens.
ST_T_LAST_TAKEOFF = 19
ST_V_LAST_TAKEOFF = 20
ST_G_Y_LAST_TAKEOFF = 21
N_STATS = 22
#: Index of each entry of the statistics vector, by name.
STAT = {"status": ST_STATUS, "takeoff": ST_TAKEOFF, "takeoff_time": ST_TAKEOFF_TIME,
        "takeoff_velocity": ST_TAKEOFF_VELOCITY, "contact_start": ST_CONTACT_START,
        "peak_fN": ST_PEAK_FN, "max_dphi1": ST_MAX_DPHI1, "min_dphi1": ST_MIN_DPHI1,
        "G_y_takeoff": ST_G_Y_TAKEOFF, "n_accepted": ST_N_ACCEPTED, "n_rejected": ST_N_REJECTED,
        "n_events": ST_N_EVENTS, "t_final": ST_T_FINAL, "impulse_takeoff": ST_IMPULSE_TAKEOFF,
        "h_last": ST_H_LAST, "mode_final": ST_MODE_FINAL, "n_contacts": ST_N_CONTACTS,
        "t_first_event": ST_T_FIRST_EVENT, "t_dphi1_positive": ST_T_DPHI1_POSITIVE,
        "t_last_takeoff": ST_T_LAST_TAKEOFF, "v_last_takeoff": ST_V_LAST_TAKEOFF,
        "G_y_last_takeoff": ST_G_Y_LAST_TAKEOFF}

# Dormand-Prince 5(4) tableau and its 4th-order continuous extension (as in scipy's RK45).
_C = np.array([0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0])
_A = np.array([
    [0.0, 0.0, 0.0, 0.0, 0.0],
    [1 / 5, 0.0, 0.0, 0.0, 0.0],
    [3 / 40, 9 / 40, 0.0, 0.0, 0.0],
    [44 / 45, -56 / 15, 32 / 9, 0.0, 0.0],
    [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0.0],
    [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656]])
_B = np.array([35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84])
_E = np.array([-71 / 57600, 0.0, 71 / 16695, -71 / 1920, 17253 / 339200, -22 / 525, 1 / 40])
_P = np.array([
    [1.0, -8048581381 / 2820520608, 8663915743 / 2820520608, -12715105075 / 11282082432],
    [0.0, 0.0, 0.0, 0.0],
    [0.0, 131558114200 / 32700410799, -68118460800 / 10900136933, 87487479700 / 32700410799],
    [0.0, -1754552775 / 470086768, 14199869525 / 1410260304, -10690763975 / 1880347072],
    [0.0, 127303824393 / 49829197408, -318862633887 / 49829197408, 701980252875 / 199316789632],
    [0.0, -282668133 / 205662961, 2019193451 / 616988883, -1453857185 / 822651844],
    [0.0, 40617522 / 29380423, -110615467 / 29380423, 69997945 / 29380423]])

_THETAS = np.array([0.25, 0.5, 0.75, 1.0])
# Scratch layout of the integrator's buffer: state, interpolation weights, accelerations, work.
_ACC = N_STATE + 8
_WS = _ACC + 4
_BUF = _WS + N_WORK
_MAX_EVENTS_AT_ONCE = 16
_F_LAST = SINCOS + 6  # ws slots where _rk_step leaves (f_N, f_T) of its last stage, f(t + h, xnew)
_SLIP_EPS = 1e-12  # m/s: a slip speed below this at a contact start counts as zero


@njit(cache=True)
def torque3(t, tk, tf, A, tconst):
    """Joint torques (ankle, knee, hip) in N m at time t: Fourier sine plan on [0, t_f)
    (zero after) or a constant."""
    if tk == TORQUE_CONSTANT:
        return tconst[0], tconst[1], tconst[2]
    if t <= 0.0 or t >= tf:
        return 0.0, 0.0, 0.0
    x = math.pi * t / tf
    c2 = 2.0 * math.cos(x)
    s_prev = 0.0
    s_cur = math.sin(x)
    t0 = 0.0; t1 = 0.0; t2 = 0.0
    for j in range(A.shape[0]):
        t0 += A[j, 0] * s_cur
        t1 += A[j, 1] * s_cur
        t2 += A[j, 2] * s_cur
        s_next = c2 * s_cur - s_prev  # sin((j+2)x) from the Chebyshev recurrence
        s_prev = s_cur
        s_cur = s_next
    return t0, t1, t2


@njit(cache=True)
def torque_at(t, tk, tf, A, tconst, out):
    """:func:`torque3` into the array ``out`` (3,)."""
    out[0], out[1], out[2] = torque3(t, tk, tf, A, tconst)


@njit(cache=True)
def torque_rate_at_zero(tf, A, out):
    """d tau / dt at t = 0 of a Fourier plan: sum_j a_j (j pi / t_f)."""
    out[0] = 0.0; out[1] = 0.0; out[2] = 0.0
    for j in range(A.shape[0]):
        f = (j + 1) * math.pi / tf
        out[0] += A[j, 0] * f
        out[1] += A[j, 1] * f
        out[2] += A[j, 2] * f


@njit(cache=True)
def rhs(t, x, mode, pre, tk, tf, A, tconst, dx, ws):
    """Time derivative of the 12-entry state (``ws``: scratch of N_WORK); returns (f_N, f_T)."""
    tau0, tau1, tau2 = torque3(t, tk, tf, A, tconst)
    fN, fT, _ = dynamics_ws(x, tau0, tau1, tau2, mode, pre, dx[4:8], ws)
    for i in range(4):
        dx[i] = x[4 + i]
    dx[8] = tau0 * (x[5] - x[6]) + tau1 * (x[6] - x[7]) + tau2 * x[7]
    if mode == FREE:
        dx[9] = 0.0
    else:
        l1 = pre[PRE_L]; l2 = pre[PRE_L + 1]; l3 = pre[PRE_L + 2]
        dgT = (l1 * ws[SINCOS + 3] * x[5] + l2 * ws[SINCOS + 4] * x[6]
               + l3 * ws[SINCOS + 5] * x[7])
        dx[9] = fT * dgT
    dx[10] = tau0 * tau0 + tau1 * tau1 + tau2 * tau2
    dx[11] = fN
    return fN, fT


@njit(cache=True)
def _rk_step(t, x, h, mode, pre, tk, tf, A, tconst, K, xs, xnew, rtol, atol, ws):
    """One Dormand-Prince step from (t, x) with K[0] = f(t, x) given; returns the error norm."""
    for s in range(1, 6):
        for i in range(N_STATE):
            v = x[i]
            for j in range(s):
                v += h * _A[s, j] * K[j, i]
            xs[i] = v
        rhs(t + _C[s] * h, xs, mode, pre, tk, tf, A, tconst, K[s], ws)
    for i in range(N_STATE):
        v = x[i]
        for j in range(6):
            v += h * _B[j] * K[j, i]
        xnew[i] = v
    fN, fT = rhs(t + h, xnew, mode, pre, tk, tf, A, tconst, K[6], ws)
    ws[_F_LAST] = fN
    ws[_F_LAST + 1] = fT
    acc = 0.0
    for i in range(N_MECH):  # quadratures are not error-controlled
        e = 0.0
        for j in range(7):
            e += _E[j] * K[j, i]
        e *= h
        sc = atol + rtol * max(abs(x[i]), abs(xnew[i]))
        acc += (e / sc) ** 2
    return math.sqrt(acc / N_MECH)


@njit(cache=True)
def _interp(x, h, K, theta, out, n):
    """Dense output (4th order) of the first n state entries at fraction theta of the step.

    ``out`` needs N_STATE + 7 entries: the weights go after the state.
    """
    b = out[N_STATE:N_STATE + 7]
    t2 = theta * theta
    for j in range(7):
        b[j] = theta * _P[j, 0] + t2 * _P[j, 1] + t2 * theta * _P[j, 2] + t2 * t2 * _P[j, 3]
    for i in range(n):
        v = 0.0
        for j in range(7):
            v += b[j] * K[j, i]
        out[i] = x[i] + h * v


@njit(cache=True)
def _scan_weights():
    """Dense-output weights at the scan points _THETAS, (4, 7): the arithmetic of
    :func:`_interp`, so interpolating with them gives the same bits."""
    W = np.empty((4, 7))
    for s in range(4):
        theta = _THETAS[s]
        t2 = theta * theta
        for j in range(7):
            W[s, j] = theta * _P[j, 0] + t2 * _P[j, 1] + t2 * theta * _P[j, 2] + t2 * t2 * _P[j, 3]
    return W


@njit(cache=True)
def _interp_w(x, h, K, W, s, out, n):
    """:func:`_interp` at the scan point _THETAS[s] from the weights table W."""
    for i in range(n):
        v = 0.0
        for j in range(7):
            v += W[s, j] * K[j, i]
        out[i] = x[i] + h * v


@njit(cache=True)
def _interp_one(x, h, K, W, s, i):
    """Entry i of the dense output at the scan point _THETAS[s] (as :func:`_interp_w`)."""
    v = 0.0
    for j in range(7):
        v += W[s, j] * K[j, i]
    return x[i] + h * v


# Largest |b_j(theta)| of the dense-output weights over theta in [0, 1] (a grid maximum plus
# 0.01: |b_j'| <= sum_k |P_jk| (k+1) < 60, so between grid points 1e-4 apart the maximum
# exceeds the grid's by less than 3e-3).
_B_MAX = np.empty(7)
for _j in range(7):
    _g = np.linspace(0.0, 1.0, 10001)
    _B_MAX[_j] = np.max(np.abs(_g * _P[_j, 0] + _g ** 2 * _P[_j, 1] + _g ** 3 * _P[_j, 2]
                               + _g ** 4 * _P[_j, 3])) + 0.01
_GAP_MARGIN = 1e-12  # m: above the rounding of g_N (~1e-16 m)


@njit(cache=True)
def _gap_change_bound(h, K, pre):
    """Upper bound in m of |g_N(theta) - g_N(0)| on the dense output of a step, theta in [0, 1].

    Each position entry moves by at most |h| sum_j max|b_j| |K_j| on the interpolant, and
    g_N = y4 - sum l_k cos phi_k by at most |dy4| + sum l_k |dphi_k| (cos is 1-Lipschitz).
    """
    d0 = 0.0; d1 = 0.0; d2 = 0.0; d3 = 0.0
    for j in range(7):
        b = _B_MAX[j]
        d0 += b * abs(K[j, 0]); d1 += b * abs(K[j, 1])
        d2 += b * abs(K[j, 2]); d3 += b * abs(K[j, 3])
    return abs(h) * (d0 + pre[PRE_L] * d1 + pre[PRE_L + 1] * d2 + pre[PRE_L + 2] * d3)


# Event functions, all evaluated on the dense output. kind:
# 0 g_N, 1 dg_N/dt, 2 slip speed along the sliding direction, 3 stick margin mu f_N - |f_stick|
@njit(cache=True)
def _event_value(kind, theta, x, h, K, t0, mode, pre, tk, tf, A, tconst, buf):
    _interp(x, h, K, theta, buf, N_MECH)
    if kind <= 2:
        gT, gN, dgT, dgN = toe(buf, pre)
        if kind == 0:
            return gN
        if kind == 1:
            return dgN
        return dgT if mode == SLIDE_POS else -dgT
    tau0, tau1, tau2 = torque3(t0 + theta * h, tk, tf, A, tconst)
    fN, fT, fstick = dynamics_ws(buf, tau0, tau1, tau2, STICK, pre, buf[_ACC:_ACC + 4],
                                 buf[_WS:_WS + N_WORK])
    return pre[PRE_MU] * fN - abs(fstick)


@njit(cache=True)
def _root(kind, lo, hi, flo, fhi, x, h, K, t0, mode, pre, tk, tf, A, tconst, buf):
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
        fm = _event_value(kind, m, x, h, K, t0, mode, pre, tk, tf, A, tconst, buf)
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
def _first_crossing(kind, want_positive, values_at, v0, x, h, K, t0, mode, pre, tk, tf, A,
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
        crossed = v > 0.0 if want_positive else v < 0.0
        if crossed:
            if kind == 0 and prev_t == 0.0 and prev_v == 0.0:
                # the step starts on the wall (just after an event): if g_N first moved the
                # other way, the crossing is after the turning point, not at theta = 0
                d0 = _event_value(1, 0.0, x, h, K, t0, mode, pre, tk, tf, A, tconst, buf)
                d1 = _event_value(1, th, x, h, K, t0, mode, pre, tk, tf, A, tconst, buf)
                away = d0 < 0.0 < d1 if want_positive else d0 > 0.0 > d1
                if away:
                    tm = _root(1, 0.0, th, d0, d1, x, h, K, t0, mode, pre, tk, tf, A, tconst,
                               buf)
                    gm = _event_value(0, tm, x, h, K, t0, mode, pre, tk, tf, A, tconst, buf)
                    if (gm < 0.0) if want_positive else (gm > 0.0):
                        return _root(0, tm, th, gm, v, x, h, K, t0, mode, pre, tk, tf, A,
                                     tconst, buf)
            return _root(kind, prev_t, th, prev_v, v, x, h, K, t0, mode, pre, tk, tf, A, tconst,
                         buf)
        prev_t = th
        prev_v = v
    return 2.0


@njit(cache=True)
def _extremum_crossing(into_wall, gvals, dgvals, g0, dg0, x, h, K, t0, mode, pre, tk, tf, A,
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
            tm = _root(1, prev_t, th, prev_dg, dg, x, h, K, t0, mode, pre, tk, tf, A, tconst,
                       buf)
            gm = _event_value(0, tm, x, h, K, t0, mode, pre, tk, tf, A, tconst, buf)
            past = gm < 0.0 if into_wall else gm > 0.0
            if past:
                glo = min(prev_g, 0.0) if not into_wall else max(prev_g, 0.0)
                return _root(0, prev_t, tm, glo, gm, x, h, K, t0, mode, pre, tk, tf, A, tconst,
                             buf)
        prev_t = th
        prev_g = gvals[s]
        prev_dg = dg
    return 2.0


@njit(cache=True)
def _contact_mode(x, t, pre, tk, tf, A, tconst, at_rest_rate, use_slip):
    """Friction mode at the start of a contact (or at a zero slip speed), Filippov rule.

    With ``use_slip`` a slip speed above _SLIP_EPS decides the direction; otherwise the toe
    sticks if the force that holds it is within the friction cone, else slides the way the
    frictionless toe would accelerate.
    """
    gT, gN, dgT, dgN = toe(x, pre)
    if use_slip and abs(dgT) > _SLIP_EPS:
        return SLIDE_POS if dgT > 0.0 else SLIDE_NEG
    tau = np.empty(3)
    torque_at(t, tk, tf, A, tconst, tau)
    if at_rest_rate:
        torque_rate_at_zero(tf, A, tau)
    acc = np.empty(4)
    fN, fT, fstick = dynamics(x, tau, STICK, pre, acc)
    if abs(fstick) <= pre[PRE_MU] * fN:
        return STICK
    return SLIDE_NEG if fstick > 0.0 else SLIDE_POS


@njit(cache=True)
def _initial_mode(x, t, pre, tk, tf, A, tconst):
    """Mode at the start: by the sign of the first nonzero time derivative of g_N."""
    gT, gN, dgT, dgN = toe(x, pre)
    into = 0
    if gN < 0.0:
        into = 1
    elif gN > 0.0:
        into = -1
    elif dgN < 0.0:
        into = 1
    elif dgN > 0.0:
        into = -1
    rate = False
    if into == 0:
        tau = np.empty(3)
        torque_at(t, tk, tf, A, tconst, tau)
        if tau[0] == 0.0 and tau[1] == 0.0 and tau[2] == 0.0 and tk == TORQUE_FOURIER and t == 0.0:
            # at rest with tau(0) = 0: g_N ~ c t^3 with c set by d tau/dt at 0
            torque_rate_at_zero(tf, A, tau)
            rate = True
        acc = np.empty(4)
        dynamics(x, tau, FREE, pre, acc)
        l1 = pre[PRE_L]; l2 = pre[PRE_L + 1]; l3 = pre[PRE_L + 2]
        ddg = (acc[0] + l1 * math.sin(x[1]) * acc[1] + l2 * math.sin(x[2]) * acc[2]
               + l3 * math.sin(x[3]) * acc[3]
               + l1 * math.cos(x[1]) * x[5] ** 2 + l2 * math.cos(x[2]) * x[6] ** 2
               + l3 * math.cos(x[3]) * x[7] ** 2)
        if ddg < 0.0:
            into = 1
    if into == 1:
        return _contact_mode(x, t, pre, tk, tf, A, tconst, rate, True)
    return FREE


@njit(cache=True)
def _project_to_stick(x, t, pre, tk, tf, A, tconst, buf):
    """Remove the residual slip speed when the toe sticks.

    The event leaves ``dg_T/dt`` at the root finder's and the step's error, not at 0, and
    the stick constraint holds only the slip *acceleration* at 0: without this the stuck toe
    would creep and friction would do (tiny) positive work. The correction is the smallest
    change of the velocities in the kinetic-energy metric, dz -= M^-1 J_x^T (J_x dz) / w.
    """
    ws = buf[_WS:_WS + N_WORK]
    q0, q1, q2 = torque3(t, tk, tf, A, tconst)
    dynamics_ws(x, q0, q1, q2, STICK, pre, buf[_ACC:_ACC + 4], ws)
    v = ws[WS_JX + 1] * x[5] + ws[WS_JX + 2] * x[6] + ws[WS_JX + 3] * x[7]
    w = (ws[WS_JX + 1] * ws[WS_UX + 1] + ws[WS_JX + 2] * ws[WS_UX + 2]
         + ws[WS_JX + 3] * ws[WS_UX + 3])
    for i in range(4):
        x[4 + i] -= ws[WS_UX + i] * v / w


# ------------------------------------------------------------------ pieces of integrate()
# What runs once per call or once per event is a function of its own; what runs on every
# step stays in integrate()'s loop: measured side by side (bench/kernel_vs_rev.py), the peak
# penetration as a function called per contact step costs 4 % of a kick, and the per-step
# pieces inlined by numba (inline="always") 11 %.

@njit(cache=True)
def _reset_stats(stats):
    """The statistics before the first step: zeros, extrema at -inf/+inf, times at -1."""
    for i in range(N_STATS):
        stats[i] = 0.0
    stats[ST_CONTACT_START] = -1.0
    stats[ST_MAX_DPHI1] = -np.inf
    stats[ST_MIN_DPHI1] = np.inf
    stats[ST_T_FIRST_EVENT] = -1.0
    stats[ST_T_DPHI1_POSITIVE] = -1.0
    stats[ST_T_LAST_TAKEOFF] = -1.0


@njit(cache=True)
def _mode_after_event(kind_ev, mode, x, t, pre, tk, tf, A, tconst, buf, stats, takeoff_seen):
    """The contact mode after an event of ``kind_ev`` at (t, x), the contact and take-off
    statistics updated; returns (mode, True if this event is the first take-off)."""
    if kind_ev == 0 and mode == FREE:
        mode = _contact_mode(x, t, pre, tk, tf, A, tconst, False, True)
        stats[ST_N_CONTACTS] += 1.0
        if stats[ST_CONTACT_START] < 0.0:
            stats[ST_CONTACT_START] = t
        return mode, False
    if kind_ev == 0:
        if stats[ST_N_CONTACTS] > 0.0:  # every take-off: the latest one
            stats[ST_T_LAST_TAKEOFF] = t
            stats[ST_V_LAST_TAKEOFF] = cog_velocity_y(x, pre)
            stats[ST_G_Y_LAST_TAKEOFF] = cog_y(x, pre)
        if not takeoff_seen and stats[ST_N_CONTACTS] > 0.0:
            stats[ST_TAKEOFF] = 1.0
            stats[ST_TAKEOFF_TIME] = t
            stats[ST_TAKEOFF_VELOCITY] = cog_velocity_y(x, pre)
            stats[ST_G_Y_TAKEOFF] = cog_y(x, pre)
            stats[ST_IMPULSE_TAKEOFF] = x[11]
            return FREE, True
        return FREE, False
    if kind_ev == 2:
        # the slip speed reached zero: stick, or slide on the way the force drives it
        mode = _contact_mode(x, t, pre, tk, tf, A, tconst, False, False)
        if mode == STICK:
            _project_to_stick(x, t, pre, tk, tf, A, tconst, buf)
        return mode, False
    # the holding force left the friction cone: slide the way it was pushing
    tau = np.empty(3)
    torque_at(t, tk, tf, A, tconst, tau)
    acc = np.empty(4)
    fN, fT, fstick = dynamics(x, tau, STICK, pre, acc)
    return (SLIDE_NEG if fstick > 0.0 else SLIDE_POS), False


@njit(cache=True)
def integrate(x, t0, t_end, mode, pre, tk, tf, A, tconst, rtol, atol, hmax, h0,
              stop_at_takeoff, stop_dphi1_positive, ts, xs, ms, stats, max_steps):
    """Advance the state ``x`` (12,) in place from t0 to t_end.

    Args:
        mode: contact mode at t0, or UNDECIDED to decide from the state and torques.
        pre: :func:`kick_ros.core.model.precompute` vector.
        tk, tf, A, tconst: torque source (TORQUE_FOURIER with duration tf in s and
            coefficients A (h, 3) in N m, or TORQUE_CONSTANT with tconst (3,) in N m).
        rtol, atol: error tolerances on the 8 mechanical states; hmax: step limit in s.
        h0: the first step in s; 0 for 1 us.
        stop_at_takeoff: return at the first take-off after t0.
        stop_dphi1_positive: return as soon as dphi_1/dt > 0 is seen before take-off (the
            push case's constraint (20) is then broken, whatever follows); the time is
            stats[ST_T_DPHI1_POSITIVE] (-1 when it never happens).
        ts, xs, ms: sample times (sorted, s), output states (n, 12) and modes (n,).
        stats: output statistics, see :data:`STAT`.
        max_steps: accepted + rejected step budget.

    Returns:
        The contact mode at the end.
    """
    _reset_stats(stats)
    K = np.empty((7, N_STATE))
    xs_buf = np.empty(N_STATE)
    xnew = np.empty(N_STATE)
    buf = np.empty(_BUF)
    ws = buf[_WS:_WS + N_WORK]
    gv = np.empty(4)
    dgv = np.empty(4)
    ev = np.empty(4)
    dp = np.empty(4)  # dphi_1/dt at the scan points
    W = _scan_weights()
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
    h = h0 if h0 > 0.0 else 1e-6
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
    while t < t_end:
        if n_steps >= max_steps:
            status = 1
            break
        h = min(h, hmax)
        stop = t_end
        if tk == TORQUE_FOURIER and t < tf < t_end:
            stop = tf
        at_stop = False
        if t + h >= stop:
            h = stop - t
            at_stop = True
        err = _rk_step(t, x, h, mode, pre, tk, tf, A, tconst, K, xs_buf, xnew, rtol, atol, ws)
        n_steps += 1
        # K[6] is f(t + h, xnew): keep its toe kinematics and forces for the next step
        _, g1, dgT1, dg1 = toe_ws(xnew, pre, ws)
        fN1 = ws[_F_LAST]; fT1 = ws[_F_LAST + 1]
        if not (err <= 1.0):
            if not math.isfinite(err) and h < 1e-13:
                status = 4
                break
            stats[ST_N_REJECTED] += 1.0
            fac = 0.9 * err ** -0.2 if math.isfinite(err) else 0.1
            h *= max(0.1, min(1.0, fac))
            if h < 1e-14 * max(1.0, abs(t)):
                status = 3
                break
            continue
        stats[ST_N_ACCEPTED] += 1.0
        # ---- the accepted step's first event (theta th_ev of kind kind_ev), if any ----
        th_ev = 2.0
        kind_ev = -1
        far = mode == FREE and g0 > _gap_change_bound(h, K, pre) + _GAP_MARGIN
        if far:
            # the toe cannot reach the wall on this step's dense output: no event, and
            # only dphi_1/dt is needed at the scan points
            for s in range(4):
                dp[s] = _interp_one(x, h, K, W, s, 5)
        else:
            for s in range(4):
                _interp_w(x, h, K, W, s, buf, N_MECH)
                if mode == STICK:
                    # the stick margin mu f_N - |f_stick| here (event kind 3, as
                    # _event_value computes it); the toe then from the same sines and cosines
                    q0, q1, q2 = torque3(t + _THETAS[s] * h, tk, tf, A, tconst)
                    fNs, _, fss = dynamics_ws(buf, q0, q1, q2, STICK, pre, buf[_ACC:_ACC + 4],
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
            th = _first_crossing(0, not into_wall, gv, g_start, x, h, K, t, mode, pre, tk, tf,
                                 A, tconst, buf, 1.0)
            th2 = _extremum_crossing(into_wall, gv, dgv, g_start, dg0, x, h, K, t, mode, pre,
                                     tk, tf, A, tconst, buf)
            th = min(th, th2)
            if th <= 1.0:
                th_ev = th
                kind_ev = 0
        if not far and mode != FREE:
            # the friction event: the stick margin or the slip speed reaching 0
            if mode == STICK:
                if t_k0 == t:
                    fs0 = fT0  # K[0] = f(t, x) in STICK mode: its f_T is the holding force
                else:
                    q0, q1, q2 = torque3(t, tk, tf, A, tconst)
                    fN0, _, fs0 = dynamics_ws(x, q0, q1, q2, STICK, pre, buf[_ACC:_ACC + 4], ws)
                th3 = _first_crossing(3, False, ev, max(pre[PRE_MU] * fN0 - abs(fs0), 0.0), x, h,
                                      K, t, mode, pre, tk, tf, A, tconst, buf, min(th_ev, 1.0))
            else:
                v0 = dgT0 if mode == SLIDE_POS else -dgT0
                th3 = _first_crossing(2, False, ev, max(v0, 0.0), x, h, K, t, mode, pre, tk,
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
                    g_s = _event_value(0, lim, x, h, K, t, mode, pre, tk, tf, A, tconst, buf)
                    dg_s = _event_value(1, lim, x, h, K, t, mode, pre, tk, tf, A, tconst, buf)
                if prev_dg < 0.0 < dg_s:
                    tm = _root(1, prev_t, th_s, prev_dg, dg_s, x, h, K, t, mode, pre,
                               tk, tf, A, tconst, buf)
                    gm = _event_value(0, tm, x, h, K, t, mode, pre, tk, tf, A, tconst, buf)
                    stats[ST_PEAK_FN] = max(stats[ST_PEAK_FN], -pre[PRE_K] * gm)
                # (with a Hunt-Crossley damping its factor; 1 exactly without: the same bits)
                stats[ST_PEAK_FN] = max(stats[ST_PEAK_FN],
                                        -pre[PRE_K] * g_s * (1.0 - pre[PRE_HC] * dg_s))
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
            _interp(x, h, K, min(th, 1.0), buf, N_STATE)
            for i in range(N_STATE):
                xs[ip, i] = buf[i]
            ms[ip] = mode
            ip += 1
        if kind_ev < 0:
            for i in range(N_STATE):
                x[i] = xnew[i]
            for i in range(N_STATE):
                K[0, i] = K[6, i]
            g0 = g1; dgT0 = dgT1; dg0 = dg1
            fN0 = fN1; fT0 = fT1; t_k0 = t + h
            t = t_piece
            if not takeoff_seen:
                stats[ST_MAX_DPHI1] = max(stats[ST_MAX_DPHI1], x[5])
                stats[ST_MIN_DPHI1] = min(stats[ST_MIN_DPHI1], x[5])
            fac = 0.9 * err ** -0.2 if err > 0.0 else 5.0
            h_next = h * max(0.2, min(5.0, fac))
            if not at_stop or h_next > h:
                h = h_next
            continue
        # ---- an event at theta = th_ev: recompute the state there by a shorter step ----
        he = th_ev * h
        if he > 0.0:
            _rk_step(t, x, he, mode, pre, tk, tf, A, tconst, K, xs_buf, xnew, rtol, atol, ws)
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
