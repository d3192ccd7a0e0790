"""The plain baseline of bench/bench_kernel.py: a textbook numba Dormand-Prince 5(4) of the
same leg model with no event location at all.

The contact force is switched by the sign of ``g_N`` inside the right-hand side, friction is
regularised (``f_T = -mu f_N v / max(|v|, 1e-4 m/s)`` on the slip speed v), the torque switch
at ``t_f`` is not a breakpoint, and take-off is the first step end with ``g_N > 0`` after a
contact: dG_y/dt is constant after take-off, so the velocity there is the take-off velocity up
to the integration error. It uses the frozen model of bench/kernel_baseline (a fixed
right-hand side whatever the project's kernel becomes). Units SI.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from kernel_baseline.integrator import torque3
from kernel_baseline.model import _solve4, cog_velocity_y, toe

SLIP_REG = 1e-4  # m/s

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


@njit(cache=True)
def _rhs(t, x, pre, tf, A, dx, ws):
    """dx/dt of the 8 mechanical states: one trig evaluation per angle, one 4x4 Cholesky."""
    tau0, tau1, tau2 = torque3(t, 0, tf, A, np.zeros(3))
    s1 = math.sin(x[1]); s2 = math.sin(x[2]); s3 = math.sin(x[3])
    c1 = math.cos(x[1]); c2 = math.cos(x[2]); c3 = math.cos(x[3])
    sn = (s1, s2, s3)
    cs = (c1, c2, c3)
    w = (x[5], x[6], x[7])
    for i in range(4):
        dx[i] = x[4 + i]
    ws[0] = pre[0]
    b0 = 0.0
    for k in range(3):
        ws[k + 1] = pre[1 + k] * sn[k]
        ws[4 * (k + 1)] = pre[1 + k] * sn[k]
        b0 += pre[1 + k] * cs[k] * w[k] * w[k]
    ws[16] = -b0
    for j in range(3):
        bj = 0.0
        for k in range(3):
            Cjk = pre[4 + 3 * j + k]
            ws[4 * (j + 1) + k + 1] = Cjk * (cs[j] * cs[k] + sn[j] * sn[k])
            bj += Cjk * (sn[j] * cs[k] - cs[j] * sn[k]) * w[k] * w[k]
        ws[5 * (j + 1)] += pre[16 + j]
        ws[17 + j] = -bj
    ws[17] += tau0
    ws[18] += tau1 - tau0
    ws[19] += tau2 - tau1
    l1 = pre[13]; l2 = pre[14]; l3 = pre[15]
    gN = x[0] - (l1 * c1 + l2 * c2 + l3 * c3)
    if gN < 0.0:
        fN = -pre[19] * gN
        v = l1 * c1 * w[0] + l2 * c2 * w[1] + l3 * c3 * w[2]
        fT = -pre[20] * fN * v / max(abs(v), SLIP_REG)
        ws[16] += fN
        ws[17] += l1 * (s1 * fN + c1 * fT)
        ws[18] += l2 * (s2 * fN + c2 * fT)
        ws[19] += l3 * (s3 * fN + c3 * fT)
    _solve4(ws, 0, 16, 20)
    for i in range(4):
        dx[4 + i] = ws[20 + i]


@njit(cache=True)
def plain_kick(x, pre, tf, A, horizon, rtol, atol, hmax, out):
    """Integrate one kick from rest; out = [took off, t, v, accepted steps]."""
    K = np.empty((7, 8))
    xs = np.empty(8)
    xn = np.empty(8)
    ws = np.empty(64)
    t = 0.0
    h = 1e-6
    _rhs(t, x, pre, tf, A, K[0], ws)
    touched = False
    n_acc = 0
    out[0] = 0.0
    out[1] = np.nan
    out[2] = np.nan
    while t < horizon and n_acc < 2_000_000:
        h = min(h, hmax, horizon - t)
        for s in range(1, 6):
            for i in range(8):
                v = x[i]
                for j in range(s):
                    v += h * _A[s, j] * K[j, i]
                xs[i] = v
            _rhs(t + _C[s] * h, xs, pre, tf, A, K[s], ws)
        for i in range(8):
            v = x[i]
            for j in range(6):
                v += h * _B[j] * K[j, i]
            xn[i] = v
        _rhs(t + h, xn, pre, tf, A, K[6], ws)
        acc = 0.0
        for i in range(8):
            e = 0.0
            for j in range(7):
                e += _E[j] * K[j, i]
            sc = atol + rtol * max(abs(x[i]), abs(xn[i]))
            acc += (h * e / sc) ** 2
        err = math.sqrt(acc / 8)
        if not (err <= 1.0):
            h *= max(0.1, 0.9 * err ** -0.2) if math.isfinite(err) else 0.1
            continue
        n_acc += 1
        t += h
        for i in range(8):
            x[i] = xn[i]
            K[0, i] = K[6, i]
        gT, gN, dgT, dgN = toe(x, pre)
        if gN < 0.0:
            touched = True
        elif gN > 0.0 and touched:
            out[0] = 1.0
            out[1] = t
            out[2] = cog_velocity_y(x, pre)
            break
        h *= min(5.0, max(0.2, 0.9 * err ** -0.2 if err > 0.0 else 5.0))
    out[3] = n_acc


@njit(parallel=True, cache=True)
def plain_batch(X, h, pre, horizon, rtol, atol, hmax, out):
    """Every row of the design matrix X (n, 3h+4); out (n, 4) as :func:`plain_kick`."""
    for r in prange(X.shape[0]):
        A = np.ascontiguousarray(X[r, :3 * h].reshape((h, 3)))
        x = np.zeros(8)
        x[0] = (pre[13] * math.cos(X[r, 3 * h + 1]) + pre[14] * math.cos(X[r, 3 * h + 2])
                + pre[15] * math.cos(X[r, 3 * h + 3]))
        x[1] = X[r, 3 * h + 1]; x[2] = X[r, 3 * h + 2]; x[3] = X[r, 3 * h + 3]
        plain_kick(x, pre, X[r, 3 * h], A, horizon, rtol, atol, hmax, out[r])
