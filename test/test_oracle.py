"""Physics checks of the 12-coordinate oracle (kick_ros.core.oracle).

Every check is a law of mechanics the oracle must obey on its own: energy, momentum,
impulse, constraint drift, Newton's law per body for the reaction forces, event detection
of a grazing toe. Agreement with the fast simulator lives in test_agreement.py.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from kick_ros.core import oracle as O
from kick_ros.core.errors import SimulationError
from kick_ros.core.params import RobotParams
from kick_ros.core.plan import KickPlan

PARAMS = RobotParams()
ALPHA = 0.12


def _impact_plan() -> KickPlan:
    a = np.zeros((10, 3))
    a[0, 0] = 1.6
    return KickPlan(0.0874, [1.2, -0.6, 0.6], a).scaled_to_budget(ALPHA)


def _push_plan() -> KickPlan:
    a = np.zeros((10, 3))
    a[0, 0] = -1.6
    return KickPlan(0.0659, [0.3, -0.6, 0.6], a).scaled_to_budget(ALPHA)


def _stick_slip_plan() -> KickPlan:
    """A random plan (seeded) whose contact sticks and releases twice."""
    rng = np.random.default_rng(1)
    for _ in range(12):
        a = rng.uniform(-2.5, 2.5, (10, 3))
        t_f = rng.uniform(0.02, 0.1)
        phi0 = [rng.uniform(0, math.pi / 2), rng.uniform(-math.pi / 2, 0),
                rng.uniform(0, math.pi / 2)]
    return KickPlan(t_f, phi0, a).scaled_to_budget(ALPHA)


@pytest.fixture(scope="module")
def impact_result() -> O.OracleResult:
    return O.oracle_simulate(_impact_plan(), PARAMS)


def test_initial_state_is_consistent_and_on_the_wall() -> None:
    plan = _impact_plan()
    q, qd = O.initial_coordinates(PARAMS, plan.phi0)
    assert q[1] == 0.0 and np.all(qd == 0.0)
    c, cd = O.constraint_residual(PARAMS, q, qd)
    assert c < 1e-15 and cd == 0.0
    assert q[9] == 0.0 and q[11] == 0.0                        # torso on the rail


def test_kinetic_energy_constant_without_torque_or_contact() -> None:
    q, qd = O.leg_coordinates(PARAMS, [1.0, -0.5, 0.4], 1.0, dphi=[30.0, -10.0, 5.0], dy4=0.3)
    e0 = O.kinetic_energy(PARAMS, q, qd)
    tr = O.oracle_run(q, qd, PARAMS, t_end=0.2, stop_at_takeoff=False,
                      sample_times=np.linspace(0.0, 0.2, 21))
    smp = tr.samples
    assert smp is not None and smp.t.size == 21
    assert np.min(smp.q[:, 1]) > 0.1                           # never near the wall
    energy = np.array([O.kinetic_energy(PARAMS, a, b) for a, b in zip(smp.q, smp.qd)])
    assert np.max(np.abs(energy - e0)) < 1e-10 * e0
    # no external y force: the COG moves at constant speed along y
    vy = np.array([O.cog_velocity_y(PARAMS, a, b) for a, b in zip(smp.q, smp.qd)])
    assert np.ptp(vy) < 1e-11
    assert tr.constraint_drift < 1e-9 and tr.velocity_drift < 1e-9


def test_constraint_drift_small_through_a_kick(impact_result: O.OracleResult) -> None:
    assert impact_result.constraint_drift < 1e-9
    assert impact_result.velocity_drift < 1e-9


def test_impact_plan_takes_off_with_positive_velocity(impact_result: O.OracleResult) -> None:
    r = impact_result
    assert math.isclose(_impact_plan().J, ALPHA, rel_tol=1e-12)
    assert r.takeoff and r.takeoff_velocity is not None and r.takeoff_velocity > 0.0
    assert r.contact_start is not None and r.contact_start > 0.0   # a hit, not a push
    assert r.contact_start < r.takeoff_time < 0.2
    assert r.peak_normal_force > 1000.0                             # an impact force
    assert r.G_y_at_takeoff is not None and r.G_y_at_takeoff > 0.0


def test_push_plan_contacts_from_the_start() -> None:
    r = O.oracle_simulate(_push_plan(), PARAMS)
    assert r.contact_start == 0.0
    assert r.takeoff and r.takeoff_time > 0.0 and r.takeoff_velocity > 0.0


def test_impulse_equals_momentum_at_takeoff(impact_result: O.OracleResult) -> None:
    r = impact_result
    momentum = PARAMS.total_mass * r.takeoff_velocity
    assert math.isclose(momentum, r.impulse_normal, rel_tol=1e-8)


def test_energy_minus_torque_work_conserved_through_frictionless_impact() -> None:
    params = PARAMS.replace(friction_coefficient=0.0)
    plan = _impact_plan()
    q, qd = O.initial_coordinates(params, plan.phi0)
    times = np.linspace(0.0, 0.1, 201)
    tr = O.oracle_run(q, qd, params, torque=plan.torque, t_end=0.1, breaks=(plan.t_f,),
                      stop_at_takeoff=False, sample_times=times)
    assert tr.takeoff_time is not None and tr.takeoff_time < 0.1  # the impact is inside
    # energy at take-off and at the end against the accumulated torque work
    for x in (tr.x_takeoff, tr.x_end):
        energy = O.kinetic_energy(params, x[:12], x[12:24]) + O.contact_energy(params, x[:12])
        work = x[O.I_WORK_TAU]
        assert work > 1.0
        assert abs(energy - work) < 1e-9 * work
    assert tr.x_end[O.I_WORK_FRIC] == 0.0


def test_energy_balance_mid_impact_includes_the_wall_spring() -> None:
    """While the toe is in the wall, kinetic energy alone is short by K g^2 / 2."""
    params = PARAMS.replace(friction_coefficient=0.0)
    plan = _impact_plan()
    r = O.oracle_simulate(plan, params)
    t_mid = 0.5 * (r.contact_start + r.takeoff_time)
    q, qd = O.initial_coordinates(params, plan.phi0)
    tr = O.oracle_run(q, qd, params, torque=plan.torque, t_end=t_mid, breaks=(plan.t_f,))
    x = tr.x_end
    kinetic = O.kinetic_energy(params, x[:12], x[12:24])
    spring = O.contact_energy(params, x[:12])
    work = x[O.I_WORK_TAU]
    assert spring > 1e-3 * work
    assert abs(kinetic + spring - work) < 1e-9 * work


def test_friction_never_does_positive_work_in_stick_slip() -> None:
    plan = _stick_slip_plan()
    q, qd = O.initial_coordinates(PARAMS, plan.phi0)
    tr = O.oracle_run(q, qd, PARAMS, torque=plan.torque, t_end=0.2, breaks=(plan.t_f,))
    kinds = [name for _, name in tr.events]
    assert "slip0:stick" in kinds and "unstick" in kinds
    assert tr.x_end[O.I_WORK_FRIC] <= 0.0
    # energy balance with friction: kinetic + spring = torque work + friction work
    x = tr.x_end
    energy = O.kinetic_energy(PARAMS, x[:12], x[12:24]) + O.contact_energy(PARAMS, x[:12])
    work = x[O.I_WORK_TAU] + x[O.I_WORK_FRIC]
    assert abs(energy - work) < 1e-9 * abs(x[O.I_WORK_TAU])


def _graze_start(depth: float, duration: float) -> tuple[np.ndarray, np.ndarray, float]:
    """A free leg whose toe reaches its lowest point y_1 = -depth after ``duration`` s.

    Built by time reversal of zero-torque free flight, run far from the wall (the motion
    is invariant to a shift along y).
    """
    phi = [1.0, -0.4, 0.5]
    dphi = np.array([60.0, -5.0, 3.0])
    l = PARAMS.l
    dy4 = -float(np.sum(l[:3] * np.sin(phi) * dphi))          # toe dy/dt = 0 here
    shift = 1.0
    y4 = float(np.sum(l[:3] * np.cos(phi))) - depth + shift
    q, qd = O.leg_coordinates(PARAMS, phi, y4, dphi=dphi, dy4=dy4)
    tr = O.oracle_run(q, -qd, PARAMS, t_end=duration, stop_at_takeoff=False)
    assert tr.contact_start is None
    x = tr.x_end
    q0, qd0 = x[:12].copy(), -x[12:24].copy()
    q0[[1, 4, 7, 10]] -= shift
    return q0, qd0, float(q[1] - shift)


@pytest.mark.parametrize("max_step", [1e-4, 1e-3, 5e-3])
def test_a_grazing_toe_inside_one_step_is_a_contact(max_step: float) -> None:
    depth, duration = 1e-9, 2.0137e-3
    q0, qd0, y_min = _graze_start(depth, duration)
    assert y_min == pytest.approx(-depth, abs=1e-15)
    assert q0[1] > 1e-4                                          # starts clear of the wall
    tr = O.oracle_run(q0, qd0, PARAMS, t_end=0.01, max_step=max_step)
    assert tr.contact_start is not None and tr.takeoff_time is not None
    assert tr.contact_start == pytest.approx(duration, abs=1e-4)
    dip = tr.takeoff_time - tr.contact_start
    assert 0.0 < dip < 1e-4                                      # microseconds
    # the same pass 1e-9 m above the wall makes no contact
    q1, qd1, _ = _graze_start(-depth, duration)
    tr1 = O.oracle_run(q1, qd1, PARAMS, t_end=0.01, max_step=max_step)
    assert tr1.contact_start is None and tr1.takeoff_time is None


def test_reactions_obey_newton_per_body() -> None:
    """Foot and torso: m a_G = sum of forces; rail moment = hip torque reaction."""
    plan = _impact_plan()
    r = O.oracle_simulate(plan, PARAMS)
    t_c = 0.5 * (r.contact_start + r.takeoff_time)
    centres = np.array([0.02, 0.05, t_c, 0.12])
    d = 1e-7
    times = np.concatenate([centres, centres - d, centres + d])
    reac = O.oracle_reactions(plan, PARAMS, times)
    assert reac.shape == (times.size, 8)
    q, qd = O.initial_coordinates(PARAMS, plan.phi0)
    tr = O.oracle_run(q, qd, PARAMS, torque=plan.torque, t_end=float(times.max()),
                      breaks=(plan.t_f,), stop_at_takeoff=False, sample_times=times)
    smp = tr.samples
    assert smp is not None
    order = np.argsort(times, kind="stable")
    qs, qds = np.empty_like(smp.q), np.empty_like(smp.qd)
    qs[order], qds[order] = smp.q, smp.qd
    fN, fT = np.empty(times.size), np.empty(times.size)
    fN[order], fT[order] = smp.f_N, smp.f_T
    n = centres.size
    m, s = PARAMS.m, PARAMS.s
    for k in range(n):
        lo, hi = n + k, 2 * n + k
        # foot: m_1 dG_1/dt = force from the lower leg at P_1 + toe contact force
        vG = [np.array([v[0] - s[0] * math.cos(p[2]) * v[2], v[1] - s[0] * math.sin(p[2]) * v[2]])
              for p, v in ((qs[lo], qds[lo]), (qs[hi], qds[hi]))]
        aG = (vG[1] - vG[0]) / (2 * d)
        force = reac[k, 0:2] + np.array([fT[k], fN[k]])
        scale = max(1.0, float(np.max(np.abs(force))))
        assert np.allclose(m[0] * aG, force, atol=1e-5 * scale)
        # torso: only y moves, driven by the thigh's force on it (minus the force on body 3)
        a4 = (qds[hi][10] - qds[lo][10]) / (2 * d)
        assert m[3] * a4 == pytest.approx(-reac[k, 5], abs=1e-5 * max(1.0, abs(reac[k, 5])))
        # torso static in x and in rotation: rail balances the thigh's force and hip torque
        assert reac[k, 6] == pytest.approx(reac[k, 4], abs=1e-9 * max(1.0, abs(reac[k, 4])))
        tau3 = float(plan.torque(times[k])[2])
        assert reac[k, 7] == pytest.approx(tau3, abs=1e-9 * max(1.0, abs(tau3)))


def test_takeoff_after_the_horizon_counts_as_none() -> None:
    plan = _impact_plan()
    r = O.oracle_simulate(plan, PARAMS, horizon=0.05)
    assert not r.takeoff and r.takeoff_time is None and r.takeoff_velocity is None
    assert r.contact_start is None


def test_bad_horizon_is_a_clear_error() -> None:
    with pytest.raises(SimulationError, match="horizon"):
        O.oracle_simulate(_impact_plan(), PARAMS, horizon=-1.0)
