"""Independent oracle: the paper's own 12-coordinate formulation, eq. (1)-(10).

This module is a second implementation of the kicking leg, written from the paper
(shared/paper/kicking-motion-strategy.md, section II) and shared/design/model.md only. It
shares nothing with the fast minimal-coordinate simulator but the parameter and plan
objects, so that the two can check each other. It is slow (pure numpy, one dense linear
solve per right-hand side); it is meant for tests, never for the optimiser.

Formulation
-----------
Coordinates ``q = [q_1, q_2, q_3, q_4]``, ``q_i = [x_i, y_i, phi_i]``: position of the body
end point ``O_i`` (m) and absolute angle (rad, from +y, counter-clockwise).
``e_i = (-sin phi_i, cos phi_i)``, ``G_i = O_i + s_i e_i``, ``P_i = O_i + l_i e_i``.

* Mass matrix (2), block diagonal; velocity term (3); torques through ``H_i`` (5);
  contact ``W_N f_N + W_T f_T`` at ``O_1`` (7)-(8), ``g_N = y_1``, ``g_T = x_1``.
* Constraints (4), read as model.md says: ``P_1 - O_2``, ``P_2 - O_3``, ``P_3 - O_4``,
  ``x_4``, ``phi_4`` (8 rows; 12 - 8 = 4 degrees of freedom: y_4, phi_1..phi_3). In stick,
  a ninth row ``x_1 - x_1^stick`` holds the toe.
* Every right-hand side solves the index-1 system::

      [[M, C_q^T], [C_q, 0]] [qdd; lambda] = [Q^v + Q^e; -gamma - 2 a Cdot - b^2 C]

  with ``gamma = (C_q qd)_q qd`` and the paper's sign ``Q^c = -C_q^T lambda``. The last two
  terms are Baumgarte stabilisation (``a = b = BAUMGARTE_RATE``, 1/s); in addition the
  state is projected back onto ``C = 0`` and ``Cdot = 0`` at every restart (event, torque
  switch-off). The drift seen is reported (``constraint_drift``).

Contact modes and events
------------------------
``free`` (no contact force), ``slide`` (``f_N = -K g_N``, ``f_T = -mu f_N s`` with slide
direction ``s = +-1``), ``stick`` (``f_N = -K g_N``, ``f_T`` = the stick-constraint force),
and frictionless contact when ``mu = 0``. Events (each a function positive while its mode
holds): ``g_N`` crossing 0 (make/break), the slip velocity ``s dx_1/dt`` reaching 0 (stick if
the holding force satisfies ``|f_T| <= mu f_N``, else slide on the other way), and
``mu f_N - |f_T|`` reaching 0 in stick (slide in the direction of the toe's tendency,
``-sign(f_T)``, which is the sign of the frictionless toe acceleration).

Integration: scipy's DOP853 stepper (the engine behind ``solve_ivp(method="DOP853")``),
driven step by step so that each accepted step's dense output can be searched for events:
every event function is evaluated at the step ends and ``SUBSAMPLES - 1`` interior points,
and a dip (or bump) of ``g_N`` inside one sub-interval is found from the sign change of
``dg_N/dt`` (an extremum), root-found on the interpolant; a dip across the wall there is a
contact. ``max_step`` (default 2e-4 s) keeps ``dg_N/dt`` to at most one sign change per
sub-interval. Event times are root-found with ``brentq`` on the dense output to ~1e-16 s.
The torque switch-off at ``t_f`` and the horizon are restart points.

At ``t = 0`` the toe touches the wall at rest with zero torque: the initial mode follows the
sign of the first nonzero time derivative of ``g_N`` in free motion (``g_N ~ c t^3``); a
motion into the wall starts the contact at ``t = 0``, and that touch is never a take-off.
A contact that starts with zero slip velocity slides in the direction of its tendency
(``f_N`` grows from zero faster than any holding force allows).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np
from scipy.integrate import DOP853
from scipy.optimize import brentq

from .errors import PlanError, SimulationError
from .params import RobotParams
from .plan import KickPlan

__all__ = [
    "OracleResult", "OracleTrace", "OracleSamples", "oracle_simulate", "oracle_reactions",
    "oracle_run", "leg_coordinates", "initial_coordinates", "kinetic_energy", "cog_y",
    "cog_velocity_y", "contact_energy", "constraint_residual", "BAUMGARTE_RATE",
]

#: Baumgarte gain (1/s) used for both the velocity and the position terms.
BAUMGARTE_RATE = 20.0
#: Points per accepted step at which the event functions are sampled (step ends included).
SUBSAMPLES = 8
#: Default largest step, s (keeps dg_N/dt to one sign change per sub-interval).
DEFAULT_MAX_STEP = 2e-4
#: Layout of the integrated state: q (12), qd (12), then three quadratures.
N_Q = 12
I_IMPULSE, I_WORK_TAU, I_WORK_FRIC = 24, 25, 26
N_STATE = 27
_MAX_EVENTS = 20000

KIND_FREE, KIND_SLIDE, KIND_STICK, KIND_SMOOTH = "free", "slide", "stick", "frictionless"


@dataclass(frozen=True)
class _Mode:
    kind: str              # a KIND_ constant (KIND_SMOOTH: contact with mu = 0)
    s: float = 0.0         # slide direction of dx_1/dt, +-1 (KIND_SLIDE only)
    x_stick: float = 0.0   # x_1 held in KIND_STICK, m

    @property
    def contact(self) -> bool:
        return self.kind != KIND_FREE


@dataclass(frozen=True)
class OracleSamples:
    """The motion at requested times (arrays over samples).

    Attributes:
        t: times, s, shape (n,).
        q, qd, qdd: coordinates (m, rad), rates, accelerations, shape (n, 12).
        reactions: physical constraint forces, shape (n, 8); see :func:`oracle_reactions`.
        f_N, f_T: toe contact force components (y and x), N, shape (n,).
        mode: contact mode name at each sample (``free``/``slide``/``stick``/``frictionless``).
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    reactions: np.ndarray
    f_N: np.ndarray
    f_T: np.ndarray
    mode: tuple[str, ...]


@dataclass(frozen=True)
class OracleTrace:
    """Everything one oracle run saw.

    Attributes:
        t_end: time the run stopped, s (take-off when stopped there, else the end time).
        x_end: integrated state at ``t_end``: q (12), qd (12), int f_N dt (N s),
            torque work int tau . dtheta dt (J), friction work int f_T dx_1 dt (J).
        events: ``(t, name)`` for every mode switch, in order.
        contact_start: first time the toe is in contact (0.0 for a push from t = 0), or None.
        takeoff_time: first contact-to-free switch, s, or None.
        x_takeoff: state at take-off, or None.
        peak_normal_force: largest f_N up to ``t_end``, N (extrema refined on the dense output).
        constraint_drift: max |C| over all step ends and samples, m or rad.
        velocity_drift: max |dC/dt|, m/s or rad/s.
        n_steps, n_rhs: accepted steps and right-hand-side evaluations.
        samples: the motion at the requested sample times, or None.
    """

    t_end: float
    x_end: np.ndarray
    events: tuple[tuple[float, str], ...]
    contact_start: float | None
    takeoff_time: float | None
    x_takeoff: np.ndarray | None
    peak_normal_force: float
    constraint_drift: float
    velocity_drift: float
    n_steps: int
    n_rhs: int
    samples: OracleSamples | None = None


@dataclass(frozen=True)
class OracleResult:
    """One kick by the oracle. SI units throughout.

    Attributes:
        takeoff: True when the toe leaves the wall (after having been in contact, t = 0
            excluded) within the horizon.
        takeoff_time: s, or None.
        takeoff_velocity: dG_y/dt of the whole-leg centre of gravity at take-off, m/s
            (+ away from the wall), or None.
        contact_start: first time of contact, s (0.0 when the toe pushes from t = 0), or None.
        peak_normal_force: max f_N up to take-off (or the horizon), N.
        G_y_at_takeoff: whole-leg COG y at take-off, m, or None.
        impulse_normal: int f_N dt up to take-off (or the horizon), N s.
        constraint_drift: max |C| seen during the run, m or rad.
        velocity_drift: max |dC/dt| seen, m/s or rad/s.
        n_steps: accepted integrator steps.
        events: ``(t, name)`` of every mode switch.
    """

    takeoff: bool
    takeoff_time: float | None
    takeoff_velocity: float | None
    contact_start: float | None
    peak_normal_force: float
    G_y_at_takeoff: float | None
    impulse_normal: float
    constraint_drift: float
    velocity_drift: float = 0.0
    n_steps: int = 0
    events: tuple[tuple[float, str], ...] = field(default=())


# ----------------------------------------------------------------------------------------
# The model of section II
# ----------------------------------------------------------------------------------------
class _Leg:
    """Parameter arrays and the per-state pieces of eq. (1)-(10)."""

    def __init__(self, params: RobotParams) -> None:
        self.l = params.l.copy()
        self.m = params.m.copy()
        self.s = params.s.copy()
        self.I = params.inertia.copy()
        self.K = float(params.contact_stiffness_n_per_m)
        self.mu = float(params.friction_coefficient)
        self.c_hc = float(params.contact_damping_s_per_m)
        self.M_total = float(self.m.sum())

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Block-diagonal mass matrix (2), shape (12, 12)."""
        M = np.zeros((N_Q, N_Q))
        for i in range(4):
            ph = q[3 * i + 2]
            m, ms = self.m[i], self.m[i] * self.s[i]
            b = 3 * i
            M[b, b] = M[b + 1, b + 1] = m
            M[b, b + 2] = M[b + 2, b] = -ms * math.cos(ph)
            M[b + 1, b + 2] = M[b + 2, b + 1] = -ms * math.sin(ph)
            M[b + 2, b + 2] = self.I[i] + ms * self.s[i]
        return M

    def velocity_term(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Q^v of eq. (3), shape (12,)."""
        Qv = np.zeros(N_Q)
        for i in range(4):
            ph, w = q[3 * i + 2], qd[3 * i + 2]
            ms = self.m[i] * self.s[i]
            Qv[3 * i] = -ms * w * w * math.sin(ph)
            Qv[3 * i + 1] = ms * w * w * math.cos(ph)
        return Qv

    @staticmethod
    def torque_term(tau: np.ndarray) -> np.ndarray:
        """sum_i H_i tau of eq. (5)-(6), shape (12,): tau_i is + on body i, - on body i+1."""
        Q = np.zeros(N_Q)
        Q[2] = tau[0]
        Q[5] = -tau[0] + tau[1]
        Q[8] = -tau[1] + tau[2]
        Q[11] = -tau[2]
        return Q

    def constraints(self, q: np.ndarray, qd: np.ndarray, x_stick: float | None
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """C, C_q and gamma = (C_q qd)_q qd; 8 rows (9 with the stick row)."""
        n = 8 if x_stick is None else 9
        C = np.zeros(n)
        Cq = np.zeros((n, N_Q))
        gam = np.zeros(n)
        for i in range(3):
            b, nb = 3 * i, 3 * (i + 1)
            ph, w, li = q[b + 2], qd[b + 2], self.l[i]
            sn, cs = math.sin(ph), math.cos(ph)
            # P_i - O_{i+1}, P_i = O_i + l_i (-sin phi_i, cos phi_i)
            C[2 * i] = q[b] - li * sn - q[nb]
            C[2 * i + 1] = q[b + 1] + li * cs - q[nb + 1]
            Cq[2 * i, b] = 1.0
            Cq[2 * i, b + 2] = -li * cs
            Cq[2 * i, nb] = -1.0
            Cq[2 * i + 1, b + 1] = 1.0
            Cq[2 * i + 1, b + 2] = -li * sn
            Cq[2 * i + 1, nb + 1] = -1.0
            gam[2 * i] = li * sn * w * w
            gam[2 * i + 1] = -li * cs * w * w
        C[6], Cq[6, 9] = q[9], 1.0      # rail: x_4 = 0
        C[7], Cq[7, 11] = q[11], 1.0    # rail: phi_4 = 0
        if x_stick is not None:
            C[8], Cq[8, 0] = q[0] - x_stick, 1.0
        return C, Cq, gam


def _x_stick(mode: _Mode) -> float | None:
    return mode.x_stick if mode.kind == KIND_STICK else None


def _solve(leg: _Leg, t: float, x: np.ndarray, mode: _Mode, torque: Callable[[float], np.ndarray],
           stabilise: bool = True) -> tuple[np.ndarray, np.ndarray, float, float, np.ndarray]:
    """qdd, lambda, f_N, f_T and tau at state x in a given mode (eq. (1) solved with (4)).

    ``stabilise=False`` drops the Baumgarte terms (used for exact sign decisions at rest).
    """
    q, qd = x[:N_Q], x[N_Q:2 * N_Q]
    tau = np.asarray(torque(t), dtype=float).reshape(3)
    M = leg.mass_matrix(q)
    rhs_q = leg.velocity_term(q, qd) + leg.torque_term(tau)
    f_N = f_T = 0.0
    if mode.contact:
        f_N = -leg.K * q[1]
        if leg.c_hc != 0.0:  # Hunt-Crossley damping, never pulling
            f_N = max(0.0, f_N * (1.0 - leg.c_hc * qd[1]))
        if mode.kind == KIND_SLIDE:
            f_T = -leg.mu * f_N * mode.s
        rhs_q[1] += f_N          # W_N f_N
        rhs_q[0] += f_T          # W_T f_T (stick: supplied by the stick row instead)
    C, Cq, gam = leg.constraints(q, qd, _x_stick(mode))
    Cd = Cq @ qd
    n = C.size
    A = np.zeros((N_Q + n, N_Q + n))
    A[:N_Q, :N_Q] = M
    A[:N_Q, N_Q:] = Cq.T
    A[N_Q:, :N_Q] = Cq
    rhs_c = -gam
    if stabilise:
        rhs_c = rhs_c - 2.0 * BAUMGARTE_RATE * Cd - BAUMGARTE_RATE**2 * C
    b = np.concatenate([rhs_q, rhs_c])
    sol = np.linalg.solve(A, b)
    lam = sol[N_Q:]
    if mode.kind == KIND_STICK:
        f_T = -lam[8]            # the stick row acts on x_1 as -lambda_s
    return sol[:N_Q], lam, f_N, f_T, tau


def _rhs(leg: _Leg, t: float, x: np.ndarray, mode: _Mode, torque: Callable) -> np.ndarray:
    qdd, _lam, f_N, f_T, tau = _solve(leg, t, x, mode, torque)
    qd = x[N_Q:2 * N_Q]
    dx = np.empty(N_STATE)
    dx[:N_Q] = qd
    dx[N_Q:2 * N_Q] = qdd
    dx[I_IMPULSE] = f_N
    dx[I_WORK_TAU] = (tau[0] * (qd[2] - qd[5]) + tau[1] * (qd[5] - qd[8])
                      + tau[2] * (qd[8] - qd[11]))
    dx[I_WORK_FRIC] = f_T * qd[0]
    return dx


def _reactions(lam: np.ndarray) -> np.ndarray:
    """lambda -> physical forces (8,); see :func:`oracle_reactions` for the convention."""
    return -lam[:8].copy()


# ----------------------------------------------------------------------------------------
# Public kinematics helpers (12 coordinates)
# ----------------------------------------------------------------------------------------
def leg_coordinates(params: RobotParams, phi: Sequence[float], y4: float, *,
                    dphi: Sequence[float] = (0.0, 0.0, 0.0), dy4: float = 0.0
                    ) -> tuple[np.ndarray, np.ndarray]:
    """The 12 coordinates and their rates of a leg on the rail.

    Args:
        params: robot parameters.
        phi: absolute angles phi_1..phi_3, rad.
        y4: torso position O_4 along y, m (x_4 = 0, phi_4 = 0).
        dphi: angular rates, rad/s.
        dy4: torso speed along y, m/s.

    Returns:
        ``(q, qd)``, each shape (12,), satisfying C = 0 and dC/dt = 0 exactly (up to
        rounding), built by walking the chain down from the torso.
    """
    phi = np.asarray(phi, dtype=float).reshape(3)
    dphi = np.asarray(dphi, dtype=float).reshape(3)
    l = params.l
    q = np.zeros(N_Q)
    qd = np.zeros(N_Q)
    q[9:12] = (0.0, y4, 0.0)
    qd[9:12] = (0.0, dy4, 0.0)
    for i in (2, 1, 0):  # O_i = O_{i+1} - l_i e_i
        sn, cs = math.sin(phi[i]), math.cos(phi[i])
        nb = 3 * (i + 1)
        q[3 * i] = q[nb] + l[i] * sn
        q[3 * i + 1] = q[nb + 1] - l[i] * cs
        q[3 * i + 2] = phi[i]
        qd[3 * i] = qd[nb] + l[i] * cs * dphi[i]
        qd[3 * i + 1] = qd[nb + 1] + l[i] * sn * dphi[i]
        qd[3 * i + 2] = dphi[i]
    return q, qd


def initial_coordinates(params: RobotParams, phi0: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """Leg at rest with the toe O_1 on the wall (y_1 = 0): ``(q, qd)``, each (12,)."""
    phi0 = np.asarray(phi0, dtype=float).reshape(3)
    y4 = float(np.sum(params.l[:3] * np.cos(phi0)))
    q, qd = leg_coordinates(params, phi0, y4)
    q[1] = 0.0  # exactly on the wall
    return q, qd


def kinetic_energy(params: RobotParams, q: np.ndarray, qd: np.ndarray) -> float:
    """1/2 qd^T M qd, J."""
    M = _Leg(params).mass_matrix(np.asarray(q, dtype=float))
    qd = np.asarray(qd, dtype=float)
    return float(0.5 * qd @ M @ qd)


def contact_energy(params: RobotParams, q: np.ndarray) -> float:
    """Energy stored in the wall spring, K g_N^2 / 2 for g_N < 0, J."""
    g = float(q[1])
    return 0.5 * params.contact_stiffness_n_per_m * g * g if g < 0.0 else 0.0


def cog_y(params: RobotParams, q: np.ndarray) -> float:
    """Whole-leg centre of gravity along y, m."""
    m, s = params.m, params.s
    y = np.array([q[1] + s[0] * math.cos(q[2]), q[4] + s[1] * math.cos(q[5]),
                  q[7] + s[2] * math.cos(q[8]), q[10] + s[3] * math.cos(q[11])])
    return float(m @ y / m.sum())


def cog_velocity_y(params: RobotParams, q: np.ndarray, qd: np.ndarray) -> float:
    """dG_y/dt of the whole leg, m/s."""
    m, s = params.m, params.s
    v = np.array([qd[3 * i + 1] - s[i] * math.sin(q[3 * i + 2]) * qd[3 * i + 2] for i in range(4)])
    return float(m @ v / m.sum())


def constraint_residual(params: RobotParams, q: np.ndarray, qd: np.ndarray) -> tuple[float, float]:
    """``(max |C|, max |dC/dt|)`` of the 8 joint and rail constraints."""
    C, Cq, _ = _Leg(params).constraints(np.asarray(q, float), np.asarray(qd, float), None)
    return float(np.max(np.abs(C))), float(np.max(np.abs(Cq @ qd)))


# ----------------------------------------------------------------------------------------
# The integrator with events
# ----------------------------------------------------------------------------------------
class _Run:
    def __init__(self, leg: _Leg, torque: Callable[[float], np.ndarray], *, rtol: float,
                 atol: float, max_step: float, sample_times: np.ndarray | None) -> None:
        self.leg = leg
        self.torque = torque
        self.rtol, self.atol, self.max_step = rtol, atol, max_step
        self.n_rhs = 0
        self.n_steps = 0
        self.drift = 0.0
        self.vdrift = 0.0
        self.peak_fN = 0.0
        self.events: list[tuple[float, str]] = []
        self.sample_times = sample_times
        self.sample_ptr = 0
        self.samples: list[tuple[float, np.ndarray, np.ndarray, np.ndarray, float, float, str]] = []

    # -- small helpers ---------------------------------------------------------------
    def solve(self, t: float, x: np.ndarray, mode: _Mode, stabilise: bool = True):
        self.n_rhs += 1
        return _solve(self.leg, t, x, mode, self.torque, stabilise)

    def check_drift(self, x: np.ndarray, mode: _Mode) -> None:
        C, Cq, _ = self.leg.constraints(x[:N_Q], x[N_Q:2 * N_Q], _x_stick(mode))
        self.drift = max(self.drift, float(np.max(np.abs(C[:8]))))
        self.vdrift = max(self.vdrift, float(np.max(np.abs((Cq @ x[N_Q:2 * N_Q])[:8]))))

    def project(self, x: np.ndarray, mode: _Mode) -> np.ndarray:
        """Back onto C = 0 (least-squares Newton) and dC/dt = 0 (mass-weighted)."""
        x = x.copy()
        xs = _x_stick(mode)
        for _ in range(4):
            C, Cq, _ = self.leg.constraints(x[:N_Q], x[N_Q:2 * N_Q], xs)
            if np.max(np.abs(C)) < 1e-15:
                break
            x[:N_Q] -= Cq.T @ np.linalg.solve(Cq @ Cq.T, C)
        C, Cq, _ = self.leg.constraints(x[:N_Q], x[N_Q:2 * N_Q], xs)
        M = self.leg.mass_matrix(x[:N_Q])
        Minv_CqT = np.linalg.solve(M, Cq.T)
        qd = x[N_Q:2 * N_Q]
        x[N_Q:2 * N_Q] = qd - Minv_CqT @ np.linalg.solve(Cq @ Minv_CqT, Cq @ qd)
        return x

    def stick_force(self, t: float, x: np.ndarray) -> tuple[float, float]:
        """(f_T needed to hold dx_1/dt = 0, f_N) at state x."""
        x = self.project(x, _Mode(KIND_STICK, x_stick=float(x[0])))
        _qdd, _lam, f_N, f_T, _tau = self.solve(t, x, _Mode(KIND_STICK, x_stick=float(x[0])))
        return f_T, f_N

    def tendency(self, t: float, x: np.ndarray, mode_kind: str, index: int) -> float:
        """Sign of the first nonzero derivative of a rate qd[index] (free or frictionless
        contact motion): acceleration, else its rate estimated over 1e-9 s; 0 if none."""
        mode = _Mode(mode_kind)
        qdd = self.solve(t, x, mode, stabilise=False)[0]
        if qdd[index] != 0.0:
            return math.copysign(1.0, qdd[index])
        h = 1e-9
        xh = x.copy()
        xh[:N_Q] += h * x[N_Q:2 * N_Q]
        xh[N_Q:2 * N_Q] += h * qdd
        jerk = self.solve(t + h, xh, mode, stabilise=False)[0][index]
        return 0.0 if jerk == 0.0 else math.copysign(1.0, jerk)

    def contact_mode(self, t: float, x: np.ndarray) -> _Mode:
        """Mode at the start of a contact (or after slip reaches zero)."""
        if self.leg.mu == 0.0:
            return _Mode(KIND_SMOOTH)
        v = x[N_Q]
        if v != 0.0:
            return _Mode(KIND_SLIDE, s=math.copysign(1.0, v))
        # zero slip at the start of a contact: f_N = 0 here and grows from zero, so the toe
        # slides in the direction it tends to go; it sticks only if it has no tendency.
        s = self.tendency(t, x, KIND_SMOOTH, 0)
        return _Mode(KIND_STICK, x_stick=float(x[0])) if s == 0.0 else _Mode(KIND_SLIDE, s=s)

    def after_slip_zero(self, t: float, x: np.ndarray, old_s: float) -> _Mode:
        f_T, f_N = self.stick_force(t, x)
        if abs(f_T) <= self.leg.mu * f_N:
            return _Mode(KIND_STICK, x_stick=float(x[0]))
        return _Mode(KIND_SLIDE, s=-math.copysign(1.0, f_T) if f_T != 0.0 else -old_s)

    # -- events: each positive while the mode holds ---------------------------------
    def event_values(self, t: float, x: np.ndarray, mode: _Mode) -> list[float]:
        vals = [x[1] if not mode.contact else -x[1]]
        if mode.kind == KIND_SLIDE:
            vals.append(mode.s * x[N_Q])
        elif mode.kind == KIND_STICK:
            _qdd, _lam, f_N, f_T, _tau = self.solve(t, x, mode)
            vals.append(self.leg.mu * f_N - abs(f_T))
        return vals

    def find_event(self, sol, ts: np.ndarray, xs: np.ndarray, mode: _Mode, t_seg0: float
                   ) -> tuple[float, int] | None:
        """Earliest event in this step: (time, event index) or None."""
        vals = np.array([self.event_values(t, xs[:, k], mode) for k, t in enumerate(ts)])
        sign_n = -1.0 if mode.contact else 1.0   # g_N event value = sign_n * y_1
        best: tuple[float, int] | None = None
        for e in range(vals.shape[1]):
            for k in range(1, len(ts)):
                lo, hi = ts[k - 1], ts[k]
                if best is not None and lo >= best[0]:
                    break
                if vals[k, e] < 0.0:
                    bracket_hi = hi
                elif e == 0 and sign_n * xs[N_Q + 1, k - 1] < 0.0 < sign_n * xs[N_Q + 1, k]:
                    # the g_N event value has a minimum inside (lo, hi): a dip (free) or a
                    # bump (contact) that may cross the wall between two samples
                    tm = brentq(lambda tt: float(sol(tt)[N_Q + 1]), lo, hi, xtol=1e-16,
                                rtol=4 * np.finfo(float).eps)
                    if sign_n * float(sol(tm)[1]) >= 0.0:
                        continue
                    bracket_hi = tm
                else:
                    continue
                fa = vals[k - 1, e]
                if fa <= 0.0 and lo == t_seg0:
                    t_ev = lo
                else:
                    f = (lambda tt, e=e: self.event_values(tt, sol(tt), mode)[e])
                    t_ev = brentq(f, lo, bracket_hi, xtol=1e-16, rtol=4 * np.finfo(float).eps)
                if best is None or t_ev < best[0]:
                    best = (t_ev, e)
                break
        return best

    def record_step(self, sol, t_a: float, t_b: float, ts: np.ndarray, xs: np.ndarray,
                    mode: _Mode) -> None:
        """Drift, peak normal force and requested samples over [t_a, t_b]."""
        for k in range(xs.shape[1]):
            self.check_drift(xs[:, k], mode)
        if mode.contact:
            y1 = xs[1]
            self.peak_fN = max(self.peak_fN, -self.leg.K * float(np.min(y1)))
            v = xs[N_Q + 1]
            for k in range(1, len(ts)):
                if v[k - 1] < 0.0 < v[k]:  # a minimum of g_N: a maximum of f_N
                    tm = brentq(lambda tt: float(sol(tt)[N_Q + 1]), ts[k - 1], ts[k],
                                xtol=1e-16, rtol=4 * np.finfo(float).eps)
                    self.peak_fN = max(self.peak_fN, -self.leg.K * float(sol(tm)[1]))
        st = self.sample_times
        if st is None:
            return
        while self.sample_ptr < st.size and st[self.sample_ptr] <= t_b:
            ts_ = float(st[self.sample_ptr])
            if ts_ >= t_a:
                self.add_sample(ts_, np.asarray(sol(ts_)), mode)
            self.sample_ptr += 1

    def add_sample(self, t: float, x: np.ndarray, mode: _Mode) -> None:
        qdd, lam, f_N, f_T, _tau = self.solve(t, x, mode)
        self.samples.append((t, x[:N_Q].copy(), x[N_Q:2 * N_Q].copy(), qdd, _reactions(lam),
                             f_N, f_T, mode.kind))

    def integrate(self, t0: float, x0: np.ndarray, t_stop: float, mode: _Mode
                  ) -> tuple[float, np.ndarray, int | None]:
        """Integrate one mode from t0 towards t_stop; stop at the first event.

        Returns (t, x, event index or None when t_stop was reached).
        """
        if t_stop <= t0:
            return t0, x0, None
        if self.sample_times is not None:
            st = self.sample_times
            while self.sample_ptr < st.size and st[self.sample_ptr] <= t0:
                if st[self.sample_ptr] == t0:
                    self.add_sample(t0, x0, mode)
                self.sample_ptr += 1
        solver = DOP853(lambda t, x: _rhs(self.leg, t, x, mode, self.torque), t0, x0, t_stop,
                        rtol=self.rtol, atol=self.atol, max_step=self.max_step)
        while solver.status == "running":
            msg = solver.step()
            if solver.status == "failed":
                raise SimulationError(f"oracle: DOP853 failed at t = {solver.t:.9g} s ({msg})")
            self.n_steps += 1
            t_a, t_b = solver.t_old, solver.t
            sol = solver.dense_output()
            ts = np.linspace(t_a, t_b, SUBSAMPLES + 1)
            xs = sol(ts)
            xs[:, -1] = solver.y
            if not np.all(np.isfinite(xs)):
                raise SimulationError(f"oracle: non-finite state near t = {t_b:.9g} s")
            ev = self.find_event(sol, ts, xs, mode, t0)
            if ev is not None:
                t_ev, e = ev
                x_ev = np.asarray(sol(t_ev)) if t_ev < t_b else solver.y.copy()
                keep = ts < t_ev
                self.record_step(sol, t_a, t_ev, np.append(ts[keep], t_ev),
                                 np.column_stack([xs[:, keep], x_ev]), mode)
                self.n_rhs += solver.nfev
                return t_ev, x_ev, e
            self.record_step(sol, t_a, t_b, ts, xs, mode)
        self.n_rhs += solver.nfev
        return solver.t, solver.y.copy(), None


def oracle_run(q0: np.ndarray, qd0: np.ndarray, params: RobotParams = RobotParams(), *,
               torque: Callable[[float], np.ndarray] | None = None, t_end: float,
               breaks: Sequence[float] = (), stop_at_takeoff: bool = True,
               sample_times: Sequence[float] | None = None, rtol: float = 1e-11,
               atol: float = 1e-13, max_step: float = DEFAULT_MAX_STEP,
               t0: float = 0.0) -> OracleTrace:
    """Integrate the 12-coordinate leg from any consistent state, with contact events.

    Args:
        q0, qd0: initial coordinates and rates, each (12,) (see :func:`leg_coordinates`).
        params: robot and contact parameters.
        torque: ``tau(t) -> (3,)`` joint torques in N m (ankle, knee, hip); None = zero.
        t_end: final time, s.
        breaks: times (s) at which the torque is not smooth; the integrator restarts there.
        stop_at_takeoff: stop at the first contact-to-free switch after ``t0``.
        sample_times: times (s, within [t0, t_end]) at which to record the motion.
        rtol, atol: DOP853 tolerances (atol applies to every state component).
        max_step: largest step in s.
        t0: initial time, s.

    Returns:
        :class:`OracleTrace`.
    """
    if not (math.isfinite(t_end) and t_end > t0):
        raise SimulationError(f"oracle: t_end must be a finite time > t0 = {t0}, got {t_end}")
    torque_fn = torque if torque is not None else (lambda t: np.zeros(3))
    leg = _Leg(params)
    st = None if sample_times is None else np.sort(np.asarray(sample_times, dtype=float))
    run = _Run(leg, torque_fn, rtol=rtol, atol=atol, max_step=max_step, sample_times=st)
    x = np.zeros(N_STATE)
    x[:N_Q] = np.asarray(q0, dtype=float)
    x[N_Q:2 * N_Q] = np.asarray(qd0, dtype=float)
    t = float(t0)
    run.check_drift(x, _Mode(KIND_FREE))

    # initial mode: sign of g_N, else of its first nonzero derivative in free motion
    g, dg = x[1], x[N_Q + 1]
    if g < 0.0:
        into_wall = True
    elif g > 0.0:
        into_wall = False
    elif dg != 0.0:
        into_wall = dg < 0.0
    else:
        into_wall = run.tendency(t, x, KIND_FREE, 1) < 0.0
    mode = run.contact_mode(t, x) if into_wall else _Mode(KIND_FREE)
    contact_start = t if mode.contact else None
    run.events.append((t, f"start:{mode.kind}"))

    stops = sorted({float(b) for b in breaks if t0 < b < t_end} | {float(t_end)})
    takeoff_time = None
    x_takeoff = None
    seg = 0
    n_events = 0
    while True:
        t_stop = stops[seg]
        t, x, e = run.integrate(t, x, t_stop, mode)
        if e is None:
            if t >= stops[-1]:
                break
            seg += 1
            x = run.project(x, mode)
            continue
        n_events += 1
        if n_events > _MAX_EVENTS:
            raise SimulationError(f"oracle: more than {_MAX_EVENTS} contact events by "
                                  f"t = {t:.9g} s (event storm)")
        if e == 0 and not mode.contact:          # the toe reaches the wall
            x[1] = 0.0
            mode = run.contact_mode(t, x)
            if contact_start is None:
                contact_start = t
            run.events.append((t, f"contact:{mode.kind}"))
        elif e == 0:                            # the toe leaves the wall
            x[1] = 0.0
            mode = _Mode(KIND_FREE)
            run.events.append((t, "leave"))
            if takeoff_time is None:
                takeoff_time = t
                x_takeoff = x.copy()
                if stop_at_takeoff:
                    break
        elif mode.kind == KIND_SLIDE:           # slip speed reaches zero
            x[N_Q] = 0.0
            mode = run.after_slip_zero(t, x, mode.s)
            run.events.append((t, f"slip0:{mode.kind}"))
        else:                                   # stick limit reached
            f_T, _f_N = run.stick_force(t, x)
            mode = _Mode(KIND_SLIDE, s=-math.copysign(1.0, f_T))
            run.events.append((t, "unstick"))
        x = run.project(x, mode)
        while seg < len(stops) - 1 and stops[seg] <= t:
            seg += 1
    samples = None
    if st is not None:
        rows = run.samples
        samples = OracleSamples(
            t=np.array([r[0] for r in rows]), q=np.array([r[1] for r in rows]).reshape(-1, N_Q),
            qd=np.array([r[2] for r in rows]).reshape(-1, N_Q),
            qdd=np.array([r[3] for r in rows]).reshape(-1, N_Q),
            reactions=np.array([r[4] for r in rows]).reshape(-1, 8),
            f_N=np.array([r[5] for r in rows]), f_T=np.array([r[6] for r in rows]),
            mode=tuple(r[7] for r in rows))
    return OracleTrace(t_end=t, x_end=x, events=tuple(run.events), contact_start=contact_start,
                       takeoff_time=takeoff_time, x_takeoff=x_takeoff,
                       peak_normal_force=run.peak_fN, constraint_drift=run.drift,
                       velocity_drift=run.vdrift, n_steps=run.n_steps, n_rhs=run.n_rhs,
                       samples=samples)


# ----------------------------------------------------------------------------------------
# The kick
# ----------------------------------------------------------------------------------------
def _check_plan(plan: KickPlan, horizon: float) -> None:
    if not isinstance(plan, KickPlan):
        raise PlanError(f"plan: expected a KickPlan, got {type(plan).__name__}")
    if not (math.isfinite(horizon) and horizon > 0.0):
        raise SimulationError(f"horizon: must be a finite time > 0 s, got {horizon}")


def oracle_simulate(plan: KickPlan, params: RobotParams = RobotParams(), *, horizon: float = 0.2,
                    rtol: float = 1e-11, atol: float = 1e-13) -> OracleResult:
    """Simulate one kick with the 12-coordinate oracle, stopping at take-off.

    The toe starts at rest on the wall (y_1 = 0, x_4 = 0, phi_4 = 0) in the posture
    ``plan.phi0``; the torques are ``plan.torque(t)``, switched off at ``plan.t_f`` (a
    restart point). A take-off after ``horizon`` (s) counts as none.
    """
    _check_plan(plan, horizon)
    q0, qd0 = initial_coordinates(params, plan.phi0)
    tr = oracle_run(q0, qd0, params, torque=plan.torque, t_end=horizon, breaks=(plan.t_f,),
                    stop_at_takeoff=True, rtol=rtol, atol=atol)
    took_off = tr.takeoff_time is not None
    x = tr.x_takeoff if took_off else tr.x_end
    return OracleResult(
        takeoff=took_off,
        takeoff_time=tr.takeoff_time,
        takeoff_velocity=cog_velocity_y(params, x[:N_Q], x[N_Q:2 * N_Q]) if took_off else None,
        contact_start=tr.contact_start,
        peak_normal_force=tr.peak_normal_force,
        G_y_at_takeoff=cog_y(params, x[:N_Q]) if took_off else None,
        impulse_normal=float(x[I_IMPULSE]),
        constraint_drift=tr.constraint_drift,
        velocity_drift=tr.velocity_drift,
        n_steps=tr.n_steps,
        events=tr.events,
    )


def oracle_reactions(plan: KickPlan, params: RobotParams = RobotParams(),
                     times: Sequence[float] | np.ndarray = (), *, rtol: float = 1e-11,
                     atol: float = 1e-13) -> np.ndarray:
    """Joint and rail reaction forces of a kick at the given times (the paper's Q^c).

    The kick is simulated past take-off up to ``max(times)``. Returns shape
    ``(len(times), 8)``, in the order of ``times``:

    * columns ``2(i-1), 2(i-1)+1`` for joint i = 1, 2, 3 (ankle, knee, hip): the force
      (x, y) in N exerted **on body i by body i+1** at the joint point ``P_i``; the force on
      body i+1 is its negative. In the paper's terms, ``-lambda`` of the joint rows.
    * column 6: the rail's x force on the torso, N, applied at ``O_4``;
    * column 7: the rail's moment on the torso, N m (counter-clockwise +).

    x is along the wall, y away from it. At an event time the values of the mode before it
    are returned.
    """
    times = np.asarray(times, dtype=float).reshape(-1)
    if times.size == 0:
        return np.zeros((0, 8))
    if not np.all(np.isfinite(times)) or np.min(times) < 0.0:
        raise SimulationError(f"times: must be finite and >= 0 s, got min {np.min(times)}")
    _check_plan(plan, 1.0)
    q0, qd0 = initial_coordinates(params, plan.phi0)
    t_end = max(float(np.max(times)), 1e-9)
    tr = oracle_run(q0, qd0, params, torque=plan.torque, t_end=t_end, breaks=(plan.t_f,),
                    stop_at_takeoff=False, sample_times=times, rtol=rtol, atol=atol)
    smp = tr.samples
    assert smp is not None
    out = np.zeros((times.size, 8))
    # samples come back in sorted order, one per requested time
    order = np.argsort(times, kind="stable")
    if smp.t.size != times.size:
        raise SimulationError(f"oracle: got {smp.t.size} samples for {times.size} times")
    out[order] = smp.reactions
    return out
