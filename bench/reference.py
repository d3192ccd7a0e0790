"""A plain scipy implementation of one kick: the speed baseline of the benchmarks.

The same minimal-coordinate model as :mod:`kick_ros.core.model`, written directly in
numpy, integrated by ``scipy.integrate.solve_ivp`` (RK45 by default, rtol 1e-8) with
terminal events for contact make/break, zero slip speed and stick release, restarted after
each event. Like any step-end event detection it cannot see a dip of the toe that starts
and ends inside one step; it serves to measure speed, and as a third opinion on smooth
kicks.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from kick_ros.core.params import RobotParams
from kick_ros.core.plan import KickPlan

__all__ = ["reference_simulate", "ReferenceResult"]

_FREE, _POS, _NEG, _STICK = 0, 1, -1, 2


@dataclass(frozen=True)
class ReferenceResult:
    """Take-off time (s) and COG velocity (m/s), or None without take-off; RHS calls."""

    takeoff_time: float | None
    takeoff_velocity: float | None
    n_rhs: int


class _Leg:
    def __init__(self, params: RobotParams, plan: KickPlan) -> None:
        l, m, s, inertia = params.l, params.m, params.s, params.inertia
        c = np.zeros((3, 3))
        for i in range(3):
            for k in range(3):
                c[i, k] = l[k] if k > i else (l[i] - s[i] if k == i else 0.0)
        self.l = l[:3]
        self.mtot = m.sum()
        self.D = m[:3] @ c
        self.C = np.einsum("i,ij,ik->jk", m[:3], c, c)
        self.I = inertia[:3]
        self.m4s4 = m[3] * s[3]
        self.K = params.contact_stiffness_n_per_m
        self.mu = params.friction_coefficient
        self.plan = plan
        self.j = np.arange(1, plan.h + 1)
        self.nfev = 0

    def tau(self, t: float) -> np.ndarray:
        if t <= 0.0 or t >= self.plan.t_f:
            return np.zeros(3)
        return np.sin(self.j * math.pi * t / self.plan.t_f) @ self.plan.a

    def accel(self, t: float, x: np.ndarray, mode: int):
        """Accelerations, (f_N, f_T) and the force that would hold the toe (stick)."""
        phi, w = x[1:4], x[5:8]
        sn, cs = np.sin(phi), np.cos(phi)
        M = np.empty((4, 4))
        M[0, 0] = self.mtot
        M[0, 1:] = M[1:, 0] = self.D * sn
        M[1:, 1:] = self.C * np.cos(phi[:, None] - phi[None, :]) + np.diag(self.I)
        b = np.empty(4)
        b[0] = np.sum(self.D * cs * w**2)
        b[1:] = (self.C * np.sin(phi[:, None] - phi[None, :])) @ (w**2)
        tau = self.tau(t)
        Q = np.array([0.0, tau[0], tau[1] - tau[0], tau[2] - tau[1]]) - b
        if mode == _FREE:
            return np.linalg.solve(M, Q), 0.0, 0.0, 0.0
        fN = -self.K * (x[0] - np.sum(self.l * cs))
        Jy = np.concatenate([[1.0], self.l * sn])
        Jx = np.concatenate([[0.0], self.l * cs])
        a = np.linalg.solve(M, Q + Jy * fN)
        u = np.linalg.solve(M, Jx)
        fstick = -(Jx @ a - np.sum(self.l * sn * w**2)) / (Jx @ u)
        fT = fstick if mode == _STICK else -self.mu * fN * mode
        return a + u * fT, fN, fT, fstick

    def rhs(self, t, x, mode):
        self.nfev += 1
        a, *_ = self.accel(t, x, mode)
        return np.concatenate([x[4:8], a])

    def gN(self, x):
        return x[0] - np.sum(self.l * np.cos(x[1:4]))

    def slip(self, x):
        return np.sum(self.l * np.cos(x[1:4]) * x[5:8])

    def vG(self, x):
        return (self.mtot * x[4] + np.sum(self.D * np.sin(x[1:4]) * x[5:8])) / self.mtot


def reference_simulate(plan: KickPlan, params: RobotParams | None = None, *,
                       horizon: float = 0.2, rtol: float = 1e-8, atol: float = 1e-10,
                       method: str = "RK45") -> ReferenceResult:
    """Simulate to the first take-off with solve_ivp and terminal events."""
    leg = _Leg(params or RobotParams(), plan)
    x = np.zeros(8)
    x[1:4] = plan.phi0
    x[0] = np.sum(leg.l * np.cos(plan.phi0))
    t = 0.0
    # initial mode from the torque's rate at rest (g_N ~ c t^3); same rule as the fast core
    probe = 1e-6 * plan.t_f
    a0, *_ = leg.accel(probe, x, _FREE)
    ddg = a0[0] + np.sum(leg.l * np.sin(x[1:4]) * a0[1:])
    mode = _FREE
    touched = False
    if ddg < 0.0:
        touched = True
        mode = _slip_mode(leg, probe, x)
    breaks = [plan.t_f, horizon] if plan.t_f < horizon else [horizon]
    for _ in range(10_000):
        if t >= horizon:
            return ReferenceResult(None, None, leg.nfev)
        t_stop = next(b for b in breaks if b > t)
        events = _events(leg, mode)
        sol = solve_ivp(leg.rhs, (t, t_stop), x, method=method, rtol=rtol, atol=atol,
                        events=events, args=(mode,), max_step=1e-3)
        hit = [k for k, te in enumerate(sol.t_events) if te.size]
        if not hit:
            t, x = t_stop, sol.y[:, -1]
            continue
        k = min(hit, key=lambda i: sol.t_events[i][0])
        t, x = float(sol.t_events[k][0]), sol.y_events[k][0]
        name = events[k].kind
        if name == "contact":
            touched = True
            mode = _slip_mode(leg, t, x)
        elif name == "takeoff":
            if touched:
                return ReferenceResult(t, float(leg.vG(x)), leg.nfev)
            mode = _FREE
        elif name == "slip":
            mode = _slip_mode(leg, t, x, use_slip=False)
        else:  # stick released
            _, _, _, fstick = leg.accel(t, x, _STICK)
            mode = _NEG if fstick > 0.0 else _POS
    raise RuntimeError("reference integration: too many events")


def _slip_mode(leg: _Leg, t: float, x: np.ndarray, use_slip: bool = True) -> int:
    v = leg.slip(x)
    if use_slip and abs(v) > 1e-12:
        return _POS if v > 0.0 else _NEG
    _, fN, _, fstick = leg.accel(t, x, _STICK)
    if abs(fstick) <= leg.mu * fN:
        return _STICK
    return _NEG if fstick > 0.0 else _POS


def _events(leg: _Leg, mode: int):
    def event(kind, fun, direction):
        fun.terminal = True
        fun.direction = direction
        fun.kind = kind
        return fun

    if mode == _FREE:
        return [event("contact", lambda t, x, m: leg.gN(x), -1)]
    out = [event("takeoff", lambda t, x, m: leg.gN(x), 1)]
    if mode == _STICK:
        out.append(event("release", lambda t, x, m: leg.mu * leg.accel(t, x, _STICK)[1]
                         - abs(leg.accel(t, x, _STICK)[3]), -1))
    else:
        out.append(event("slip", lambda t, x, m: mode * leg.slip(x), -1))
    return out
