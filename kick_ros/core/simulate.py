"""Simulating kicks: one plan with dense trajectories, a batch of design vectors, or a
leg driven step by step with commanded torques (the simulator node's engine)."""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Any

import numba
import numpy as np
from numba import njit, prange

from . import model
from .batch_threads import wait_passively
from .errors import SimulationError
from .integrator import (N_STATS, ST_G_Y_LAST_TAKEOFF, ST_G_Y_TAKEOFF, ST_IMPULSE_TAKEOFF,
                         ST_MODE_FINAL, ST_T_LAST_TAKEOFF, ST_TAKEOFF, ST_TAKEOFF_TIME,
                         ST_TAKEOFF_VELOCITY, ST_V_LAST_TAKEOFF, STAT, STATUS, TORQUE_CONSTANT,
                         TORQUE_FOURIER, UNDECIDED, integrate, torque_at)
from .integrator_dop853 import integrate as integrate_dop853
from .model import FREE, N_MECH, N_STATE, PRE_L, QUAD
from .model import precompute as _precompute
from .params import RobotParams
from .plan import KickPlan

# before the first batch loads libgomp (kick_ros/core/batch_threads.py says why)
wait_passively()

__all__ = ["simulate", "simulate_state", "KickResult", "Trajectory", "evaluate_batch", "BatchResult", "LegStepper",
           "DEFAULT_RTOL", "DEFAULT_ATOL", "BATCH_RTOL", "BATCH_ATOL", "BATCH_TOLERANCES", "DEFAULT_HORIZON_S", "METHODS", "BATCH_METHOD", "design_vector", "plan_from_design"]

#: Default tolerances of :func:`simulate` (relative, and absolute on m, rad, m/s, rad/s):
#: the take-off velocity is converged to ~1e-8 and the take-off time to ~1e-6 relative
#: (test/test_convergence.py, test/test_agreement.py). The take-off time of a push is the
#: ill-conditioned one: the toe leaves the wall slowly, so an error in g_N of rtol x 0.6 m
#: moves it by that over dg_N/dt.
DEFAULT_RTOL = 1e-9
DEFAULT_ATOL = 1e-11
#: Screening tolerances (rtol, atol) of :func:`evaluate_batch` (the optimiser's inner loop)
#: for each method; reported results are re-simulated. The 5(4) kernel's 1e-8 gives the
#: take-off velocity to ~2e-8 relative (median) at 40 % less work than the defaults. The
#: 8(5,3) kernel's is the loosest rtol at which its take-off velocity errors (median, 90th and
#: 99th percentiles, against rtol 1e-12) are at most the 5(4) kernel's at 1e-8 on each of the
#: four bench populations (random kicks, Case 1 and Case 2 DE trials, the exact-budget run's
#: long pushes; bench/tolerance_match.py, README "Speed"): 2e-8, binding on the long pushes.
#: The largest errors are single rows in either kernel (1 of 1,000 pushes above 1e-7 each).
BATCH_TOLERANCES = {"dopri5": (1e-8, 1e-10), "dop853": (2e-8, 2e-10)}
BATCH_RTOL, BATCH_ATOL = BATCH_TOLERANCES["dopri5"]
#: The paper plots to 0.2 s and quotes G_y(0.2); a take-off later than this counts as none.
DEFAULT_HORIZON_S = 0.2
#: Largest step in s: keeps the per-step scan for grazing dips on a resolved trajectory.
DEFAULT_HMAX_S = 1e-3
_MAX_STEPS = 2_000_000
#: Integration methods: Dormand-Prince 5(4) (:mod:`.integrator`, the default everywhere and
#: the only one of :class:`LegStepper`) and 8(5,3) (:mod:`.integrator_dop853`: a fraction of
#: the steps at the same accuracy, README "Speed").
METHODS = ("dopri5", "dop853")
#: Default method of :func:`evaluate_batch` (the optimiser's evaluations and the re-check).
BATCH_METHOD = "dopri5"


@dataclass(frozen=True)
class Trajectory:
    """Dense samples of one kick. Every array has one row per sample time.

    Attributes:
        t: sample times in s.
        phi, dphi: absolute body angles phi_1..phi_3 (rad, from +y, counter-clockwise) and
            their rates (rad/s), shape (n, 3).
        y4, dy4: torso height on the rail (m) and its rate (m/s).
        theta, dtheta: relative joint angles ankle, knee, hip (rad; theta_i = phi_i -
            phi_{i+1}, theta_3 = phi_3) and rates (rad/s), shape (n, 3): what encoders read.
        tau: joint torques ankle, knee, hip in N m, shape (n, 3).
        f_N, f_T: force of the wall on the toe in N, normal (+y, pushes the leg off the
            wall) and tangential (+x).
        reactions: joint reaction forces (the paper's Q^c), shape (n, 8): for the ankle, knee
            and hip the force (x, y) in N that body i+1 exerts on body i, then the rail's x
            force on the torso (N, at the hip O_4) and the rail's moment on it (N m).
        G_y, dG_y: whole-leg centre of gravity height (m) and its rate (m/s).
        kinetic_energy: J. W_tau, W_fric: work done by the motors and by friction since t = 0 (J).
        in_contact: True where the toe presses on the wall. mode: the contact mode code.
    """

    t: np.ndarray
    phi: np.ndarray
    dphi: np.ndarray
    y4: np.ndarray
    dy4: np.ndarray
    theta: np.ndarray
    dtheta: np.ndarray
    tau: np.ndarray
    f_N: np.ndarray
    f_T: np.ndarray
    reactions: np.ndarray
    G_y: np.ndarray
    dG_y: np.ndarray
    kinetic_energy: np.ndarray
    W_tau: np.ndarray
    W_fric: np.ndarray
    in_contact: np.ndarray
    mode: np.ndarray

    @property
    def z(self) -> np.ndarray:
        """Generalised coordinates [y4, phi1, phi2, phi3], shape (n, 4)."""
        return np.column_stack([self.y4, self.phi])


@dataclass(frozen=True)
class KickResult:
    """The outcome of one kick. SI units throughout.

    Attributes:
        takeoff: the toe left the wall, after touching it, within the horizon (t = 0 excluded).
        takeoff_time: s, None without take-off.
        takeoff_velocity: dG_y/dt of the whole-leg centre of gravity at take-off, m/s
            (positive = away from the wall); None without take-off. After take-off no y force
            acts, so it stays constant.
        contact_start: s, start of the contact that ended in the take-off (0.0 if the toe
            presses from the start); None if the toe never touched.
        contact_end: s, equal to takeoff_time.
        peak_normal_force: largest f_N in N up to take-off (or the horizon).
        G_y_at_0_2: G_y in m at t = 0.2 s (ballistic from take-off when the integration stops
            there: exact, since no y force acts after take-off). None without take-off.
        G_y_at_takeoff: m.
        J: torque consumption int sum tau^2 dt in N^2 m^2 s (analytic).
        max_dphi1, min_dphi1: extremes of dphi_1/dt in rad/s over (0, take-off]; Case 2
            (push) requires max_dphi1 < 0.
        impulse: int f_N dt up to take-off in N s (equals total mass x take-off velocity).
        horizon: s. status: "ok" or why integration stopped.
        n_steps, n_rejected, n_events: integrator work.
        trajectory: dense samples when asked for, else None.
    """

    takeoff: bool
    takeoff_time: float | None
    takeoff_velocity: float | None
    contact_start: float | None
    contact_end: float | None
    peak_normal_force: float
    G_y_at_0_2: float | None
    G_y_at_takeoff: float | None
    J: float
    max_dphi1: float
    min_dphi1: float
    impulse: float | None
    horizon: float
    status: str
    n_steps: int
    n_rejected: int
    n_events: int
    trajectory: Trajectory | None = field(default=None, repr=False)

    def to_json_dict(self) -> dict[str, Any]:
        """Plain JSON-ready mapping of the scalar fields."""
        out = {k: getattr(self, k) for k in (
            "takeoff", "takeoff_time", "takeoff_velocity", "contact_start", "contact_end",
            "peak_normal_force", "G_y_at_0_2", "G_y_at_takeoff", "J", "max_dphi1", "min_dphi1",
            "impulse", "horizon", "status", "n_steps", "n_rejected", "n_events")}
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                for k, v in out.items()}


@functools.lru_cache(maxsize=64)
def precompute(params: RobotParams) -> np.ndarray:
    """Cached :func:`kick_ros.core.model.precompute` (parameters are immutable)."""
    pre = _precompute(params)
    pre.setflags(write=False)
    return pre


def _full_state(params: RobotParams, phi0) -> np.ndarray:
    x = np.zeros(N_STATE)
    x[:N_MECH] = model.initial_state(params, phi0)
    return x


def _integrator(method: str, params: RobotParams | None = None, last_contact: bool = False):
    """The compiled ``integrate`` of a method name of :data:`METHODS`; the model options
    that only the 5(4) kernel has (contact damping, judging after the last contact) are
    refused with the 8(5,3) one."""
    if method not in METHODS:
        raise ValueError(f"method: expected one of {', '.join(METHODS)}, got {method!r}")
    if method == "dop853":
        if last_contact:
            raise ValueError("method 'dop853': last_contact needs the dopri5 kernel")
        if params is not None and params.contact_damping_s_per_m != 0.0:
            raise ValueError("method 'dop853': contact_damping_s_per_m > 0 needs the dopri5 "
                             "kernel")
    return integrate if method == "dopri5" else integrate_dop853


def batch_tolerances(method: str, rtol: float | None = None,
                     atol: float | None = None) -> tuple[float, float]:
    """(rtol, atol) of a batch of ``method``: those given, else its :data:`BATCH_TOLERANCES`."""
    if method not in BATCH_TOLERANCES:
        raise ValueError(f"method: expected one of {', '.join(METHODS)}, got {method!r}")
    rt, at = BATCH_TOLERANCES[method]
    return (rt if rtol is None else float(rtol)), (at if atol is None else float(atol))


def simulate(plan: KickPlan, params: RobotParams | None = None, *,
             horizon: float = DEFAULT_HORIZON_S, sample_rate_hz: float | None = None,
             stop_at_takeoff: bool | None = None, rtol: float = DEFAULT_RTOL,
             atol: float = DEFAULT_ATOL, hmax: float = DEFAULT_HMAX_S,
             method: str = "dopri5", last_contact: bool = False) -> KickResult:
    """Simulate one kick from rest with the toe on the wall.

    Args:
        plan: torque duration, initial angles and sine coefficients.
        params: the leg and the wall (defaults: the paper's).
        horizon: s; a take-off later than this counts as none.
        sample_rate_hz: when given, dense trajectories sampled at this rate from 0 to the
            horizon (the integration then runs to the horizon).
        stop_at_takeoff: stop at take-off (default: True without samples, False with).
        rtol, atol, hmax: integrator tolerances and largest step (s).
        method: the integrator, one of :data:`METHODS`.
        last_contact: judge the kick after its last contact within the horizon instead of
            at its first take-off (repeated hits): the run goes on to the horizon, and the
            take-off reported is the last one, a take-off only if the toe is off the wall
            at the horizon; peak f_N and the impulse are over the whole run.
    """
    params = params or RobotParams()
    run = _integrator(method, params, last_contact)
    if not (horizon > 0.0 and math.isfinite(horizon)):
        raise SimulationError(f"horizon: must be a positive number of seconds, got {horizon}")
    if stop_at_takeoff is None:
        stop_at_takeoff = sample_rate_hz is None
    if sample_rate_hz is not None:
        if not (sample_rate_hz > 0.0 and math.isfinite(sample_rate_hz)):
            raise SimulationError(f"sample_rate_hz: must be > 0, got {sample_rate_hz}")
        n = int(math.floor(horizon * sample_rate_hz + 1e-9)) + 1
        ts = np.arange(n) / sample_rate_hz
    else:
        ts = np.zeros(0)
    pre = precompute(params)
    x = _full_state(params, plan.phi0)
    xs = np.zeros((ts.shape[0], N_STATE))
    ms = np.zeros(ts.shape[0], dtype=np.int64)
    stats = np.zeros(N_STATS)
    run(x, 0.0, horizon, UNDECIDED, pre, TORQUE_FOURIER, float(plan.t_f),
              np.ascontiguousarray(plan.a, dtype=float), np.zeros(3), rtol, atol, hmax, 0.0,
              stop_at_takeoff and not last_contact, False, ts, xs, ms, stats, _MAX_STEPS)
    if last_contact:
        _last_contact_stats(stats, x)
    traj = _trajectory(params, pre, plan, ts, xs, ms) if ts.shape[0] else None
    return _result(stats, plan.J, horizon, traj)


@njit(cache=True)
def _last_contact_stats(stats, x):
    """The statistics of a run to the horizon, judged after its last contact: the take-off
    fields become the last take-off's, and a kick still on the wall at the end has none."""
    if stats[ST_TAKEOFF] > 0.0 and stats[ST_MODE_FINAL] != FREE:
        stats[ST_TAKEOFF] = 0.0
    if stats[ST_TAKEOFF] > 0.0:
        stats[ST_TAKEOFF_TIME] = stats[ST_T_LAST_TAKEOFF]
        stats[ST_TAKEOFF_VELOCITY] = stats[ST_V_LAST_TAKEOFF]
        stats[ST_G_Y_TAKEOFF] = stats[ST_G_Y_LAST_TAKEOFF]
        stats[ST_IMPULSE_TAKEOFF] = x[11]


def _result(stats: np.ndarray, J: float, horizon: float, traj: Trajectory | None) -> KickResult:
    status = STATUS[int(stats[STAT["status"]])]
    takeoff = bool(stats[STAT["takeoff"]]) and status == "ok"
    t_to = float(stats[STAT["takeoff_time"]]) if takeoff else None
    v_to = float(stats[STAT["takeoff_velocity"]]) if takeoff else None
    g_to = float(stats[STAT["G_y_takeoff"]]) if takeoff else None
    cs = float(stats[STAT["contact_start"]])
    g02 = None
    if takeoff:
        if traj is not None and traj.t.size and abs(traj.t[-1] - 0.2) < 1e-12:
            g02 = float(traj.G_y[-1])
        elif t_to <= 0.2:
            g02 = g_to + v_to * (0.2 - t_to)
    return KickResult(
        takeoff=takeoff, takeoff_time=t_to, takeoff_velocity=v_to,
        contact_start=cs if cs >= 0.0 else None, contact_end=t_to,
        peak_normal_force=float(stats[STAT["peak_fN"]]), G_y_at_0_2=g02, G_y_at_takeoff=g_to,
        J=float(J), max_dphi1=float(stats[STAT["max_dphi1"]]),
        min_dphi1=float(stats[STAT["min_dphi1"]]),
        impulse=float(stats[STAT["impulse_takeoff"]]) if takeoff else None,
        horizon=float(horizon), status=status, n_steps=int(stats[STAT["n_accepted"]]),
        n_rejected=int(stats[STAT["n_rejected"]]), n_events=int(stats[STAT["n_events"]]),
        trajectory=traj)


@njit(cache=True)
def _derive(pre, tk, tf, A, tconst, ts, xs, ms, tau, fN, fT, reac, Gy, dGy, T):
    acc = np.empty(4)
    tq = np.empty(3)
    r = np.empty(8)
    for n in range(ts.shape[0]):
        x = xs[n]
        torque_at(ts[n], tk, tf, A, tconst, tq)
        f_n, f_t, _ = model.dynamics(x, tq, ms[n], pre, acc)
        model.joint_reactions(x, acc, tq, f_n, f_t, pre, r)
        for i in range(3):
            tau[n, i] = tq[i]
        for i in range(8):
            reac[n, i] = r[i]
        fN[n] = f_n
        fT[n] = f_t
        Gy[n] = model.cog_y(x, pre)
        dGy[n] = model.cog_velocity_y(x, pre)
        T[n] = model.kinetic_energy(x, pre)


def _trajectory(params, pre, plan, ts, xs, ms, tconst=None) -> Trajectory:
    n = ts.shape[0]
    tau = np.zeros((n, 3)); fN = np.zeros(n); fT = np.zeros(n); reac = np.zeros((n, 8))
    Gy = np.zeros(n); dGy = np.zeros(n); T = np.zeros(n)
    if plan is not None:
        _derive(pre, TORQUE_FOURIER, float(plan.t_f), np.ascontiguousarray(plan.a), np.zeros(3),
                ts, xs, ms, tau, fN, fT, reac, Gy, dGy, T)
    else:
        _derive(pre, TORQUE_CONSTANT, 1.0, np.zeros((1, 3)), np.asarray(tconst, dtype=float),
                ts, xs, ms, tau, fN, fT, reac, Gy, dGy, T)
    z = xs[:, :4]
    dz = xs[:, 4:8]
    theta, _, dtheta, _ = model.joint_from_absolute(z, dz)
    return Trajectory(t=ts.copy(), phi=z[:, 1:4].copy(), dphi=dz[:, 1:4].copy(),
                      y4=z[:, 0].copy(), dy4=dz[:, 0].copy(), theta=theta, dtheta=dtheta,
                      tau=tau, f_N=fN, f_T=fT, reactions=reac, G_y=Gy, dG_y=dGy,
                      kinetic_energy=T, W_tau=xs[:, QUAD["W_tau"]].copy(),
                      W_fric=xs[:, QUAD["W_fric"]].copy(), in_contact=ms != FREE,
                      mode=ms.copy())


# ---------------------------------------------------------------------------------------
# Batches of design vectors (the optimiser's unit of work)


def design_vector(plan: KickPlan) -> np.ndarray:
    """``[a.ravel() (row-major), t_f, phi0_1, phi0_2, phi0_3]``, length 3h + 4."""
    return np.concatenate([plan.a.ravel(), [plan.t_f], plan.phi0])


def plan_from_design(X: np.ndarray, h: int, **extra: Any) -> KickPlan:
    """Inverse of :func:`design_vector`."""
    X = np.asarray(X, dtype=float)
    if X.shape != (3 * h + 4,):
        raise ValueError(f"design vector: expected length {3 * h + 4} for h = {h}, got {X.shape}")
    return KickPlan(t_f=float(X[3 * h]), phi0=X[3 * h + 1:3 * h + 4].copy(),
                    a=X[:3 * h].reshape(h, 3).copy(), extra=dict(extra))


@dataclass(frozen=True)
class BatchResult:
    """Per-row outcome of :func:`evaluate_batch`; arrays of length n (SI units).

    ``takeoff_velocity`` and ``takeoff_time`` are NaN without take-off; ``status`` is the
    integrator status code (0 = ok, see :data:`kick_ros.core.integrator.STATUS`);
    ``t_dphi1_positive`` is the first time (s) dphi_1/dt > 0 was seen before take-off, NaN
    if never (the push constraint (20) holds).
    """

    takeoff: np.ndarray
    takeoff_time: np.ndarray
    takeoff_velocity: np.ndarray
    max_dphi1: np.ndarray
    J: np.ndarray
    peak_normal_force: np.ndarray
    contact_start: np.ndarray
    status: np.ndarray
    n_steps: np.ndarray
    t_dphi1_positive: np.ndarray

    def __len__(self) -> int:
        return int(self.takeoff.shape[0])


@njit(parallel=True, cache=True)
def _batch(X, h, pre, horizon, rtol, atol, hmax, max_steps, stop_dphi1, out, last_contact=False):
    n = X.shape[0]
    for r in prange(n):
        A = np.ascontiguousarray(X[r, :3 * h].reshape((h, 3)))
        tf = X[r, 3 * h]
        x = np.zeros(N_STATE)
        x[0] = (pre[PRE_L] * math.cos(X[r, 3 * h + 1]) + pre[PRE_L + 1] * math.cos(X[r, 3 * h + 2])
                + pre[PRE_L + 2] * math.cos(X[r, 3 * h + 3]))
        x[1] = X[r, 3 * h + 1]; x[2] = X[r, 3 * h + 2]; x[3] = X[r, 3 * h + 3]
        stats = np.zeros(N_STATS)
        integrate(x, 0.0, horizon, UNDECIDED, pre, TORQUE_FOURIER, tf, A, np.zeros(3), rtol,
                  atol, hmax, 1e-6, not last_contact, stop_dphi1, np.zeros(0),
                  np.zeros((0, N_STATE)), np.zeros(0, dtype=np.int64), stats, max_steps)
        if last_contact:
            _last_contact_stats(stats, x)
        for i in range(N_STATS):
            out[r, i] = stats[i]


@njit(parallel=True, cache=True)
def _batch_dop853(X, h, pre, horizon, rtol, atol, hmax, max_steps, stop_dphi1, out):
    n = X.shape[0]
    for r in prange(n):
        A = np.ascontiguousarray(X[r, :3 * h].reshape((h, 3)))
        tf = X[r, 3 * h]
        x = np.zeros(N_STATE)
        x[0] = (pre[PRE_L] * math.cos(X[r, 3 * h + 1]) + pre[PRE_L + 1] * math.cos(X[r, 3 * h + 2])
                + pre[PRE_L + 2] * math.cos(X[r, 3 * h + 3]))
        x[1] = X[r, 3 * h + 1]; x[2] = X[r, 3 * h + 2]; x[3] = X[r, 3 * h + 3]
        stats = np.zeros(N_STATS)
        integrate_dop853(x, 0.0, horizon, UNDECIDED, pre, TORQUE_FOURIER, tf, A, np.zeros(3), rtol,
                  atol, hmax, 0.0, True, stop_dphi1, np.zeros(0), np.zeros((0, N_STATE)),
                  np.zeros(0, dtype=np.int64), stats, max_steps)
        for i in range(N_STATS):
            out[r, i] = stats[i]


def evaluate_batch(X: np.ndarray, *, h: int, params: RobotParams | None = None,
                   horizon: float = DEFAULT_HORIZON_S, workers: int | None = None,
                   rtol: float | None = None, atol: float | None = None,
                   hmax: float = DEFAULT_HMAX_S,
                   stop_when_dphi1_positive: bool = False,
                   method: str = BATCH_METHOD, last_contact: bool = False) -> BatchResult:
    """Simulate every row of ``X`` (n, 3h + 4) to its take-off, in parallel threads.

    ``method`` is one of :data:`METHODS`: the integrator (the same events, statistics and
    result fields; ``n_steps`` counts its steps). ``rtol`` and ``atol`` (on m, rad, m/s,
    rad/s) left None are the method's :data:`BATCH_TOLERANCES`.

    Rows are independent, so the result is the same bit for bit for any ``workers``.
    With ``stop_when_dphi1_positive`` (the push case) a row stops as soon as
    dphi_1/dt > 0 is seen before take-off: constraint (20) is broken whatever follows, so
    the row reports no take-off, ``max_dphi1 > 0`` (the largest rate seen up to the stop)
    and ``t_dphi1_positive``, the time of the violation, which can grade a penalty.
    With ``last_contact`` every row runs to the horizon and is judged after its last
    contact (see :func:`simulate`).
    """
    X = np.ascontiguousarray(X, dtype=float)
    if X.ndim != 2 or X.shape[1] != 3 * h + 4:
        raise ValueError(f"X: expected shape (n, {3 * h + 4}) for h = {h}, got {X.shape}")
    if not np.all(np.isfinite(X)):
        raise ValueError("X: contains non-finite values")
    if np.any(X[:, 3 * h] <= 0.0):
        raise ValueError("X: t_f column must be > 0")
    params = params or RobotParams()
    batch = _batch if _integrator(method, params, last_contact) is integrate else _batch_dop853
    rtol, atol = batch_tolerances(method, rtol, atol)
    pre = precompute(params)
    out = np.zeros((X.shape[0], N_STATS))
    prev = numba.get_num_threads()
    if workers is not None:
        numba.set_num_threads(max(1, min(int(workers), numba.config.NUMBA_NUM_THREADS)))
    try:
        # last_contact only reaches _batch (the 8(5,3) kernel refuses it above); without it
        # the call keeps the compiled signature it always had
        batch(X, h, pre, float(horizon), rtol, atol, hmax, _MAX_STEPS,
              bool(stop_when_dphi1_positive), out, *((True,) if last_contact else ()))
    finally:
        numba.set_num_threads(prev)
    ok = out[:, STAT["status"]] == 0
    takeoff = (out[:, STAT["takeoff"]] > 0) & ok
    J = 0.5 * X[:, 3 * h] * np.sum(X[:, :3 * h] ** 2, axis=1)
    nan = np.full(X.shape[0], np.nan)
    return BatchResult(
        takeoff=takeoff,
        takeoff_time=np.where(takeoff, out[:, STAT["takeoff_time"]], nan),
        takeoff_velocity=np.where(takeoff, out[:, STAT["takeoff_velocity"]], nan),
        max_dphi1=out[:, STAT["max_dphi1"]], J=J,
        peak_normal_force=out[:, STAT["peak_fN"]],
        contact_start=np.where(out[:, STAT["contact_start"]] >= 0, out[:, STAT["contact_start"]], nan),
        status=out[:, STAT["status"]].astype(np.int64),
        n_steps=out[:, STAT["n_accepted"]].astype(np.int64),
        t_dphi1_positive=np.where(out[:, STAT["t_dphi1_positive"]] >= 0,
                                  out[:, STAT["t_dphi1_positive"]], nan))


# ---------------------------------------------------------------------------------------
# The leg driven by commanded torques (zero-order hold), for the simulator node


class LegStepper:
    """The leg advanced in slices with a torque held constant over each (like a motor driver).

    Contact make/break and stick/slip are located inside every slice exactly as in
    :func:`simulate`. Time in s, torques in N m.
    """

    def __init__(self, params: RobotParams | None = None, phi0=(0.0, 0.0, 0.0), *,
                 rtol: float = DEFAULT_RTOL, atol: float = DEFAULT_ATOL,
                 hmax: float = DEFAULT_HMAX_S) -> None:
        self.params = params or RobotParams()
        self._pre = precompute(self.params)
        self._rtol, self._atol, self._hmax = rtol, atol, hmax
        self._stats = np.zeros(N_STATS)
        self._ts = np.zeros(0)
        self._xs = np.zeros((0, N_STATE))
        self._ms = np.zeros(0, dtype=np.int64)
        self._A = np.zeros((1, 3))
        self.reset(phi0)

    def reset(self, phi0) -> None:
        """Back to rest at the posture ``phi0`` (absolute angles, rad), toe on the wall, t = 0."""
        phi0 = np.asarray(phi0, dtype=float)
        if phi0.shape != (3,) or not np.all(np.isfinite(phi0)):
            raise SimulationError(f"phi0: expected 3 finite angles in rad, got {phi0.tolist()}")
        self.t = 0.0
        self.state = _full_state(self.params, phi0)
        self.mode = UNDECIDED
        self._h = 1e-6
        self._tau = np.zeros(3)
        self.contacts = 0

    def advance(self, dt: float, tau) -> None:
        """Integrate ``dt`` seconds with the torques ``tau`` (ankle, knee, hip) held constant."""
        tau = np.asarray(tau, dtype=float)
        if tau.shape != (3,) or not np.all(np.isfinite(tau)):
            raise SimulationError(f"tau: expected 3 finite torques in N m, got {tau.tolist()}")
        if not (dt > 0.0 and math.isfinite(dt)):
            raise SimulationError(f"dt: must be > 0 s, got {dt}")
        self._tau = tau.copy()
        t_end = self.t + dt
        self.mode = int(integrate(self.state, self.t, t_end, self.mode, self._pre, TORQUE_CONSTANT,
                                  1.0, self._A, self._tau, self._rtol, self._atol, self._hmax,
                                  self._h, False, False, self._ts, self._xs, self._ms, self._stats,
                                  _MAX_STEPS))
        status = int(self._stats[STAT["status"]])
        if status != 0:
            raise SimulationError(f"integration failed at t = {self.t:.6f} s: {STATUS[status]}")
        self.contacts += int(self._stats[STAT["n_contacts"]])
        self._h = float(self._stats[STAT["h_last"]])
        self.t = t_end

    @property
    def in_contact(self) -> bool:
        """The toe presses on the wall."""
        return self.mode not in (FREE, UNDECIDED)

    @property
    def toe_force(self) -> tuple[float, float]:
        """Force of the wall on the toe ``(f_T, f_N)`` in N at the current state."""
        if not self.in_contact:
            return 0.0, 0.0
        acc = np.empty(4)
        fN, fT, _ = model.dynamics(self.state, self._tau, self.mode, self._pre, acc)
        return float(fT), float(fN)

    def joint_positions(self) -> tuple[np.ndarray, float]:
        """Relative joint angles (ankle, knee, hip) in rad and the rail position y4 in m."""
        theta, rail = model.joint_from_absolute(self.state[:4])
        return theta, float(rail)

    def joint_velocities(self) -> tuple[np.ndarray, float]:
        """Joint rates in rad/s and the rail rate in m/s."""
        _, _, dtheta, drail = model.joint_from_absolute(self.state[:4], self.state[4:8])
        return dtheta, float(drail)

    @property
    def cog_velocity_y(self) -> float:
        """dG_y/dt of the whole leg in m/s."""
        return float(model.cog_velocity_y(self.state, self._pre))

    @property
    def cog_y(self) -> float:
        """G_y of the whole leg in m."""
        return float(model.cog_y(self.state, self._pre))


def simulate_state(x0, duration: float, *, tau=(0.0, 0.0, 0.0),
                   params: RobotParams | None = None, sample_rate_hz: float | None = None,
                   stop_at_takeoff: bool = False, rtol: float = DEFAULT_RTOL,
                   atol: float = DEFAULT_ATOL, hmax: float = DEFAULT_HMAX_S,
                   method: str = "dopri5") -> tuple[dict[str, float], Trajectory | None]:
    """Integrate from an arbitrary mechanical state (8,) with constant torques (N m).

    For tests and studies that need a start other than rest on the wall. Returns the
    integrator statistics (:data:`kick_ros.core.integrator.STAT` names) and, when a sample
    rate is given, the trajectory sampled from t = 0. ``method``: one of :data:`METHODS`.
    """
    params = params or RobotParams()
    run = _integrator(method, params)
    pre = precompute(params)
    x = np.zeros(N_STATE)
    x[:N_MECH] = np.asarray(x0, dtype=float)
    if sample_rate_hz:
        ts = np.arange(int(math.floor(duration * sample_rate_hz + 1e-9)) + 1) / sample_rate_hz
    else:
        ts = np.zeros(0)
    xs = np.zeros((ts.shape[0], N_STATE))
    ms = np.zeros(ts.shape[0], dtype=np.int64)
    stats = np.zeros(N_STATS)
    tconst = np.asarray(tau, dtype=float)
    run(x, 0.0, float(duration), UNDECIDED, pre, TORQUE_CONSTANT, 1.0, np.zeros((1, 3)),
              tconst, rtol, atol, hmax, 0.0, stop_at_takeoff, False, ts, xs, ms, stats, _MAX_STEPS)
    named = {name: float(stats[i]) for name, i in STAT.items()}
    named["status_text"] = STATUS[int(stats[STAT["status"]])]
    traj = _trajectory(params, pre, None, ts, xs, ms, tconst) if ts.shape[0] else None
    return named, traj
