"""The kick kernels: the 5(4) kernel's shortcuts change no result, and the DOP853 kernel
(``method="dop853"``) solves the same model with the same events.

The integrator reuses what the last right-hand side computed (toe kinematics, the holding
force), takes the end-of-step values from the event scan, and skips the scan in free flight
when the step's dense output provably cannot reach the wall. None of this may change a bit:
the batch evaluation and the stepper are compared with the frozen copy of the kernel kept
as the speed baseline (bench/kernel_baseline), on DE-like random kicks and on pushes the Case
2 DE simulated, and the bound behind the skip is checked on the dense output itself. The
DOP853 kernel is held to the model's dynamics, to the 5(4) kernel and the oracle at tight
tolerance, to test_physics.py's graze and energy balance, and its own skip bound.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from kick_ros.core import integrator
from kick_ros.core.model import N_STATE
from kick_ros.core.params import RobotParams
from kick_ros.core.simulate import LegStepper, _batch, precompute

BENCH = Path(__file__).resolve().parents[1] / "bench"
sys.path.insert(0, str(BENCH))

from kernel_baseline import batch as frozen_batch  # noqa: E402
from kernel_baseline import integrator as frozen_integrator  # noqa: E402

H = 10
PRE = precompute(RobotParams())


def _random_kicks(n: int, seed: int) -> np.ndarray:
    sys.path.insert(0, str(BENCH))
    from bench_kernel import random_population
    return random_population(n, seed)


def _stats(batch_fn, X, horizon, stop, rtol):
    out = np.zeros((X.shape[0], integrator.N_STATS))
    batch_fn(X, H, PRE, horizon, rtol, rtol * 1e-2, 1e-3, 2_000_000, stop, out)
    return out


@pytest.mark.parametrize("rtol", [1e-8, 1e-11])
def test_batch_equals_the_frozen_kernel_bit_for_bit(rtol):
    pushes = np.load(BENCH / "data" / "push_trials.npz")["X"][:30]
    for X, horizon, stop in ((_random_kicks(30, 7), 0.15, False), (pushes, 0.2, True),
                             (pushes, 0.2, False)):
        new = _stats(_batch, X, horizon, stop, rtol)
        old = _stats(frozen_batch._batch, X, horizon, stop, rtol)
        n = frozen_integrator.N_STATS  # later statistics (the last take-off) are new ones
        assert np.array_equal(new[:, :n], old[:, :n], equal_nan=True)
        assert new[:, 1].sum() > 5  # take-offs happened: the comparison covers contacts


def test_stepper_equals_the_frozen_kernel_bit_for_bit():
    rng = np.random.default_rng(3)
    step = LegStepper(phi0=(1.2, -0.6, 0.6))
    x = step.state.copy()
    mode = integrator.UNDECIDED
    stats = np.zeros(integrator.N_STATS)
    h = 1e-6
    for k in range(150):
        tau = rng.uniform(-1.5, 1.5, 3) * (1.0 if k < 100 else 0.0)
        t0 = step.t
        step.advance(1e-3, tau)
        mode = frozen_integrator.integrate(
            x, t0, t0 + 1e-3, mode, PRE, integrator.TORQUE_CONSTANT, 1.0,
            np.zeros((1, 3)), tau, step._rtol, step._atol, step._hmax, h, False, False,
            np.zeros(0), np.zeros((0, N_STATE)), np.zeros(0, dtype=np.int64), stats, 2_000_000)
        h = stats[integrator.STAT["h_last"]]
        assert np.array_equal(step.state, x)
        assert step.mode == mode
    assert step.contacts > 0


def test_gap_change_bound_holds_on_the_dense_output():
    """|g_N(theta) - g_N(0)| <= the bound for theta in [0, 1], on arbitrary stage values."""
    rng = np.random.default_rng(11)
    buf = np.empty(N_STATE + 7)
    thetas = np.linspace(0.0, 1.0, 2001)
    tight = 0.0
    for _ in range(300):
        x = np.zeros(N_STATE)
        x[1:4] = rng.uniform(-np.pi, np.pi, 3)
        x[0] = float(np.sum(PRE[13:16] * np.cos(x[1:4]))) + rng.uniform(0.0, 0.01)
        K = rng.normal(0.0, 1.0, (7, N_STATE)) * rng.choice([0.1, 1.0, 30.0])
        h = rng.choice([1e-5, 1e-3, 1e-1])
        g0 = x[0] - float(np.sum(PRE[13:16] * np.cos(x[1:4])))
        bound = integrator._gap_change_bound(h, K, PRE)
        worst = 0.0
        for th in thetas:
            integrator._interp(x, h, K, th, buf, 4)
            g = buf[0] - float(np.sum(PRE[13:16] * np.cos(buf[1:4])))
            worst = max(worst, abs(g - g0))
        assert worst <= bound
        tight = max(tight, worst / bound)
    assert tight > 0.2  # the bound is not vacuous


# ---------------------------------------------------------------------- the DOP853 kernel

from kick_ros.core import integrator_dop853 as dop853  # noqa: E402
from kick_ros.core.model import N_WORK, SINCOS, dynamics_ws  # noqa: E402
from kick_ros.core.simulate import evaluate_batch, simulate, simulate_state  # noqa: E402


def test_dop853_dynamics_equal_the_model():
    """The unrolled right-hand side solves the model's equations: accelerations and forces
    to 1e-12 relative (the kernel solves with M by its 3x3 Schur complement's adjugate, the
    model by a 4x4 Cholesky factor; condition numbers up to ~1e4 and ~700), the
    sines and cosines it leaves for the toe bit for bit."""
    rng = np.random.default_rng(5)
    for _ in range(500):
        x = np.zeros(N_STATE)
        x[1:4] = rng.uniform(-np.pi, np.pi, 3)
        x[4:8] = rng.normal(0.0, 5.0, 4)
        x[0] = float(np.sum(PRE[13:16] * np.cos(x[1:4]))) - rng.uniform(0.0, 1e-4)
        tau = rng.normal(0.0, 2.0, 3)
        for mode in (0, 1, -1, 2):
            a_model, a_fast = np.empty(4), np.empty(4)
            w_model, w_fast = np.zeros(N_WORK), np.zeros(N_WORK)
            f_model = np.array(dynamics_ws(x, *tau, mode, PRE, a_model, w_model))
            f_fast = np.array(dop853._dynamics(x, *tau, mode, PRE, a_fast, w_fast))
            assert np.max(np.abs(a_fast - a_model)) <= 1e-12 * max(1.0, np.max(np.abs(a_model)))
            assert np.max(np.abs(f_fast - f_model)) <= 1e-12 * max(1.0, np.max(np.abs(f_model)))
            assert np.array_equal(w_fast[SINCOS:SINCOS + 6], w_model[SINCOS:SINCOS + 6])


def test_dop853_stage_sines_and_cosines_are_within_an_ulp():
    """A stage's sin and cos of an angle come from the step start's and the Taylor series of
    the difference d (to d^9 up to 0.125 rad, to d^5 up to 4e-3 rad, a contact step's
    stages): within 1 eps of the exact values (libm's are within eps / 4), on both sides of
    each threshold; past 0.125 rad libm's own."""
    from numba import njit
    near = njit(lambda p, p0, s0, c0: dop853._sincos_near(p, p0, s0, c0))
    rng = np.random.default_rng(17)
    eps = np.finfo(float).eps
    for lo, hi in ((0.0, 4e-3), (4e-3, 0.125), (0.125, 0.5)):
        worst = 0.0
        for _ in range(20_000):
            p0 = rng.uniform(-7.0, 7.0)
            p = p0 + rng.uniform(lo, hi) * rng.choice([-1.0, 1.0])
            s, c = near(p, p0, np.sin(p0), np.cos(p0))
            worst = max(worst, float(abs(np.longdouble(s) - np.sin(np.longdouble(p)))),
                        float(abs(np.longdouble(c) - np.cos(np.longdouble(p)))))
        assert worst <= eps, (lo, hi, worst / eps)


def test_dop853_chained_step_sines_and_cosines_stay_within_the_stated_bound():
    """A step's start takes its sines and cosines from the last step's final stage (each the
    series on the step before's) for dop853._SC_CHAIN steps, then from libm: along chains of
    that many steps of a contact's and of a swing's size (d up to 4e-3 and 0.125 rad), the
    chained values stay within the 9 ulp (2e-15) the kernel's comment states, with
    sin^2 + cos^2 within as much of 1."""
    from numba import njit
    near = njit(lambda p, p0, s0, c0: dop853._sincos_near(p, p0, s0, c0))
    rng = np.random.default_rng(23)
    eps = np.finfo(float).eps
    for d_max in (4e-3, 0.125):
        worst = norm = 0.0
        for _ in range(500):
            p = rng.uniform(-7.0, 7.0)
            s, c = np.sin(p), np.cos(p)
            for _ in range(dop853._SC_CHAIN):
                q = p + rng.uniform(-d_max, d_max)
                s, c = near(q, p, s, c)
                p = q
                worst = max(worst, float(abs(np.longdouble(s) - np.sin(np.longdouble(p)))),
                            float(abs(np.longdouble(c) - np.cos(np.longdouble(p)))))
                norm = max(norm, abs(s * s + c * c - 1.0))
        assert worst <= 9 * eps and norm <= 9 * eps, (d_max, worst / eps, norm / eps)


def test_dop853_stage_torques_equal_torque3():
    """A step's torques, computed for all its stage times together, are torque3's at each
    time to rounding (the phase's sine and cosine from the step start's: a few ulp, grown
    by the 10 harmonics' recurrence; 1e-14 of sum |a_j|): inside (0, t_f), at its ends and
    past it (exactly 0 there), and for a constant torque (exactly)."""
    from kick_ros.core.integrator import TORQUE_CONSTANT, TORQUE_FOURIER, torque3
    rng = np.random.default_rng(11)
    tq = np.empty(dop853._TQ_SHAPE)
    for _ in range(200):
        A = rng.uniform(-2.5, 2.5, (H, 3))
        tf = rng.uniform(0.02, 0.1)
        t, h = rng.choice([0.0, rng.uniform(0.0, tf), tf - 1e-4, tf]), rng.uniform(1e-6, 2e-3)
        tconst = rng.normal(0.0, 2.0, 3)
        for tk in (TORQUE_FOURIER, TORQUE_CONSTANT):
            for c in (dop853._C_STEP, dop853._C_EXTRA):
                dop853._torques_at(t, h, c, tk, tf, A, tconst, tq)
                for i, ci in enumerate(c):
                    want = np.array(torque3(t + ci * h, tk, tf, A, tconst))
                    if tk == TORQUE_CONSTANT or not 0.0 < t + ci * h < tf:
                        assert np.array_equal(tq[0:3, i], want)
                    else:
                        assert np.max(np.abs(tq[0:3, i] - want)) <= 1e-14 * np.abs(A).sum()


def test_dop853_agrees_with_the_dopri5_kernel_at_tight_tolerance():
    """Two methods at rtol 1e-11: take-off velocities to 1e-8 relative (each is converged to
    ~1e-10, README "Speed"), take-off times to 1e-6 relative (a push leaves the wall
    slowly: test/test_convergence.py), the same take-offs and signs of max dphi1/dt. A row where the 5(4) kernel
    leaves the wall within 10 us of a start at rest at a velocity below 1e-12 m/s is its
    rounding artefact (see test_dop853_start_at_rest_follows_the_oracle) and is skipped."""
    pushes = np.load(BENCH / "data" / "push_trials.npz")["X"][:20]
    for X, horizon, stop in ((_random_kicks(30, 7), 0.15, False), (pushes, 0.2, True)):
        a = evaluate_batch(X, h=H, horizon=horizon, rtol=1e-11, atol=1e-13, hmax=1e-4,
                           stop_when_dphi1_positive=stop, workers=1)
        b = evaluate_batch(X, h=H, horizon=horizon, rtol=1e-11, atol=1e-13, hmax=1e-4,
                           stop_when_dphi1_positive=stop, workers=1, method="dop853")
        artefact = a.takeoff & (a.takeoff_time < 1e-5) & (np.abs(a.takeoff_velocity) < 1e-12)
        assert artefact.sum() <= 1
        keep = ~artefact
        assert np.array_equal(a.takeoff[keep], b.takeoff[keep])
        both = keep & a.takeoff
        assert both.sum() > 10
        va, vb = a.takeoff_velocity[both], b.takeoff_velocity[both]
        assert np.max(np.abs(va - vb) / np.maximum(np.abs(va), 0.01)) < 1e-8
        assert np.allclose(a.takeoff_time[both], b.takeoff_time[both], rtol=1e-6, atol=0.0)
        # max dphi1/dt is a maximum over each method's own scan points (1/4 steps): the
        # sampled peak differs between step grids, its sign (constraint (20)) does not. A
        # negative peak of a push from rest is the first scan point after the start (1 us
        # into the 5(4) kernel's first step, ~25 us into the 8(5,3) kernel's estimated
        # one): only its sign counts. Positive peaks (random kicks run on past dphi1/dt > 0;
        # a push that took off never had one) are in free flight, where the 8(5,3) kernel's
        # steps go past hmax (1e-4 s here) while the toe cannot reach the wall, so its
        # samples are further apart: they agree to 5e-3 (1.7739 against 1.7758 rad/s)
        assert np.array_equal(a.max_dphi1[both] < 0.0, b.max_dphi1[both] < 0.0)
        pos = both & (a.max_dphi1 > 0.0)
        assert pos.sum() > 3 or stop
        assert np.allclose(a.max_dphi1[pos], b.max_dphi1[pos], rtol=5e-3, atol=1e-6)


def test_dop853_start_at_rest_follows_the_oracle():
    """A kick whose toe starts at rest on the wall and leaves it only at 17 ms: in the
    first microseconds g_N ~ c t^3 is below the rounding of y4 - sum l cos phi, and the DOP853
    kernel counts a crossing only past 1e-15 m, so it follows the contact as the
    12-coordinate oracle does (take-off time to 1e-6 relative as in test/test_agreement.py, the
    velocity to 1e-7)."""
    from kick_ros.core.oracle import oracle_simulate
    from kick_ros.core.simulate import plan_from_design
    sys.path.insert(0, str(BENCH))
    from bench_kernel import random_population
    plan = plan_from_design(random_population(40, 1)[29], H)
    ref = oracle_simulate(plan, horizon=0.15)
    got = simulate(plan, horizon=0.15, method="dop853")
    assert ref.takeoff_time == pytest.approx(0.01747, abs=1e-4)
    assert got.takeoff_time == pytest.approx(ref.takeoff_time, rel=1e-6)
    assert got.takeoff_velocity == pytest.approx(ref.takeoff_velocity, rel=1e-7)


@pytest.mark.parametrize("hmax", [1e-4, 1e-3, 1e-2])
def test_dop853_finds_a_graze_inside_one_step(hmax):
    """test_physics.py's graze, with the DOP853 kernel: a 1 nm dip inside one step is a
    contact shorter than 0.1 ms with peak f_N = K * depth (5 %); 1 nm above, no contact."""
    from test_physics import P, _graze_state
    x, t_min = _graze_state(depth=1e-9)
    stats, _ = simulate_state(x, 0.05, params=P.replace(friction_coefficient=0.0), hmax=hmax,
                              method="dop853")
    assert stats["n_contacts"] == 1
    assert stats["takeoff"] == 1.0
    assert stats["contact_start"] < t_min < stats["takeoff_time"]
    assert stats["takeoff_time"] - stats["contact_start"] < 1e-4
    assert stats["peak_fN"] == pytest.approx(P.contact_stiffness_n_per_m * 1e-9, rel=0.05)
    x_above, _ = _graze_state(depth=-1e-9)
    stats, _ = simulate_state(x_above, 0.05, hmax=hmax, method="dop853")
    assert stats["n_contacts"] == 0


def test_dop853_steps_past_hmax_only_off_the_wall():
    """In free flight the DOP853 kernel steps past hmax where its bound keeps the toe off the
    wall, and still finds the 1 nm graze of test_physics.py (the steps on which the toe can
    touch are at most hmax, so the scan sees the dip as before); with the push case's
    dphi1/dt watch (stop_dphi1_positive) it keeps hmax."""
    from test_physics import P, _graze_state
    from kick_ros.core.model import FREE
    x, t_min = _graze_state(depth=1e-9)
    stats, _ = simulate_state(x, 0.05, params=P.replace(friction_coefficient=0.0), hmax=1e-4,
                              method="dop853")
    assert stats["n_contacts"] == 1
    assert stats["contact_start"] < t_min < stats["takeoff_time"]
    assert stats["peak_fN"] == pytest.approx(P.contact_stiffness_n_per_m * 1e-9, rel=0.05)
    assert stats["n_accepted"] < 0.5 * 0.05 / 1e-4  # steps longer than hmax were taken
    # the same flight, 1 mm off the wall all along: long steps, no contact
    far, _ = _graze_state(depth=-1e-3)
    xs = np.zeros(N_STATE)
    xs[:8] = far
    pre = precompute(P)
    out = {}
    for stop in (False, True):
        st = np.zeros(integrator.N_STATS)
        dop853.integrate(xs.copy(), 0.0, 0.05, FREE, pre, integrator.TORQUE_CONSTANT, 1.0,
                         np.zeros((1, 3)), np.zeros(3), 1e-9, 1e-11, 1e-4, 1e-6, False, stop,
                         np.zeros(0), np.zeros((0, N_STATE)), np.zeros(0, dtype=np.int64), st,
                         2_000_000)
        out[stop] = st
    assert out[False][integrator.STAT["n_contacts"]] == 0
    assert out[False][integrator.STAT["n_accepted"]] < 0.5 * 0.05 / 1e-4
    # with the watch every step is at most hmax (however far the run went before a stop)
    w = out[True]
    assert w[integrator.STAT["n_accepted"]] + 1 >= w[integrator.STAT["t_final"]] / 1e-4
    assert w[integrator.STAT["t_final"]] > 1e-3


@pytest.mark.parametrize("index", [0, 1])
def test_dop853_energy_is_conserved_through_an_elastic_impact(index):
    """test_physics.py's balance with the DOP853 kernel: without friction, kinetic plus
    spring energy minus the motors' work is constant to 1e-6 J through the impact."""
    from conftest import IMPACT_PLANS
    from test_physics import P as params
    p = params.replace(friction_coefficient=0.0)
    r = simulate(IMPACT_PLANS[index], p, sample_rate_hz=20000, method="dop853")
    tr = r.trajectory
    assert r.takeoff
    gap = tr.y4 - (p.l[:3] * np.cos(tr.phi)).sum(axis=1)
    E = tr.kinetic_energy + 0.5 * p.contact_stiffness_n_per_m * np.minimum(gap, 0.0) ** 2 - tr.W_tau
    assert r.peak_normal_force > 10.0
    assert np.max(np.abs(E - E[0])) < 1e-6
    assert np.all(tr.W_fric == 0.0)


def test_dop853_gap_drop_bound_holds_on_its_dense_output():
    """g_N(0) - g_N(theta) <= the bound for theta in [0, 1], on arbitrary dense outputs; and
    it is one-sided: a toe moving away from the wall is not charged for that motion."""
    rng = np.random.default_rng(12)
    buf = np.empty(N_STATE)
    thetas = np.linspace(0.0, 1.0, 2001)
    tight = 0.0
    for _ in range(300):
        x = np.zeros(N_STATE)
        x[1:4] = rng.uniform(-np.pi, np.pi, 3)
        x[0] = float(np.sum(PRE[13:16] * np.cos(x[1:4]))) + rng.uniform(0.0, 0.01)
        F = rng.normal(0.0, 1.0, (7, N_STATE)) * rng.choice([1e-5, 1e-3, 0.1])
        g0 = x[0] - float(np.sum(PRE[13:16] * np.cos(x[1:4])))
        bound = dop853._gap_drop_bound(1.0, F, PRE, np.sin(x[1:4]))
        worst = 0.0
        for th in thetas:
            dop853._interp(x, 1.0, F, th, buf, 4)
            g = buf[0] - float(np.sum(PRE[13:16] * np.cos(buf[1:4])))
            worst = max(worst, g0 - g)
        assert worst <= bound
        tight = max(tight, worst / bound)
    assert tight > 0.1  # the bound is not vacuous
    # the rail alone moving 1 cm away (F_0 = +0.01 m): no drop; 1 cm toward the wall: 1 cm
    x = np.zeros(N_STATE)
    x[1:4] = (0.3, -0.2, 0.5)
    F = np.zeros((7, N_STATE))
    F[0, 0] = 0.01
    assert dop853._gap_drop_bound(1.0, F, PRE, np.sin(x[1:4])) == 0.0
    F[0, 0] = -0.01
    assert dop853._gap_drop_bound(1.0, F, PRE, np.sin(x[1:4])) == pytest.approx(0.01, rel=1e-15)


def test_dop853_free_steps_without_dense_output_stay_off_the_wall():
    """A free step the DOP853 kernel takes without its dense output (the quintic through
    the step's ends, slopes and accelerations keeps g_N above _HERMITE_MARGIN by
    _gap_drop_bound_hermite) has the toe off the wall on the dense output too, at 401
    points; the bound holds on the quintic itself; and the quintic's g_N is within a tenth
    of the margin of the dense output's on every accepted step (the margin's reason).
    Free-flight states of Case 1 DE trials and random kicks, steps of 0.5 to 8 ms accepted
    at rtol 1e-8 as the kernel would; most must pass without the dense output."""
    from math import comb

    from kick_ros.core.integrator import _WS, TORQUE_FOURIER
    from kick_ros.core.simulate import plan_from_design
    impacts = np.load(BENCH / "data" / "impact_trials.npz")["X"][::97][:8]
    rows = list(impacts) + list(_random_kicks(8, 5))
    K = np.empty((dop853._NK, N_STATE))
    F = np.empty((dop853._N_F, N_STATE))
    xs, xnew = np.empty(N_STATE), np.empty(N_STATE)
    ws = np.empty(_WS + N_WORK)[_WS:]
    fs, sc0, tq = np.zeros((2, dop853._NS + 1)), np.empty(6), np.empty(dop853._TQ_SHAPE)
    probe = np.empty(N_STATE)
    thetas = np.linspace(0.0, 1.0, 401)
    bern = np.array([[comb(5, j) * th ** j * (1 - th) ** (5 - j) for j in range(6)]
                     for th in thetas])
    L = PRE[13:16]
    skipped = checked = 0
    worst = 0.0
    for row in rows:
        plan = plan_from_design(row, H)
        A = np.ascontiguousarray(plan.a, dtype=float)
        tr = simulate(plan, horizon=0.15, sample_rate_hz=2000, method="dop853").trajectory
        for k in np.flatnonzero(tr.mode == 0)[::4]:
            x = np.zeros(N_STATE)
            x[0], x[1:4], x[4], x[5:8] = tr.y4[k], tr.phi[k], tr.dy4[k], tr.dphi[k]
            t = float(tr.t[k])
            g0 = x[0] - float(np.sum(L * np.cos(x[1:4])))
            for h in (5e-4, 2e-3, 4e-3, 8e-3):
                dop853.rhs(t, x, 0, PRE, TORQUE_FOURIER, plan.t_f, A, np.zeros(3), K[0], ws)
                err = dop853._rk_step(t, x, h, 0, PRE, TORQUE_FOURIER, plan.t_f, A,
                                      np.zeros(3), K, xs, xnew, 1e-8, 1e-10, ws, fs, sc0, tq)
                if err > 1.0:
                    continue
                checked += 1
                dop853._dense(t, x, xnew, h, 0, PRE, TORQUE_FOURIER, plan.t_f, A,
                              np.zeros(3), K, F, xs, ws, sc0, tq)
                q = np.empty((4, 6))
                for i in range(4):
                    dy, v0, v1 = xnew[i] - x[i], h * K[0, i], h * K[dop853._NS, i]
                    a0, a1 = h * h * K[0, 4 + i], h * h * K[dop853._NS, 4 + i]
                    q[i] = (0.0, v0 / 5, 2 * v0 / 5 + a0 / 20, dy - 2 * v1 / 5 + a1 / 20,
                            dy - v1 / 5, dy)
                quintic = x[:4] + bern @ q.T
                g_q = quintic[:, 0] - (L * np.cos(quintic[:, 1:4])).sum(axis=1)
                g_d = np.empty(thetas.size)
                for j, th in enumerate(thetas):
                    dop853._interp(x, h, F, th, probe, 4)
                    g_d[j] = probe[0] - float(np.sum(L * np.cos(probe[1:4])))
                worst = max(worst, float(np.max(np.abs(g_q - g_d))))
                bound = dop853._gap_drop_bound_hermite(x, xnew, h, K, PRE, sc0)
                assert g0 - g_q.min() <= bound + 1e-15
                if g0 > bound + dop853._HERMITE_MARGIN:
                    skipped += 1
                    assert g_d.min() > 0.0
    assert worst < 0.1 * dop853._HERMITE_MARGIN
    assert checked > 200 and skipped > 0.5 * checked


def test_dop853_refuses_the_options_only_the_5_4_kernel_has():
    """Contact damping and judging after the last contact are in the 5(4) kernel only: the
    8(5,3) one says so instead of simulating another model."""
    import dataclasses

    from kick_ros.core.plan import load_plan
    from kick_ros.core.simulate import evaluate_batch, simulate

    plan = load_plan(BENCH.parent / "results" / "best_case1_J0.120.yaml")
    damped = dataclasses.replace(RobotParams(), contact_damping_s_per_m=0.25)
    with pytest.raises(ValueError, match="last_contact needs the dopri5"):
        simulate(plan, method="dop853", last_contact=True)
    with pytest.raises(ValueError, match="contact_damping_s_per_m > 0 needs the dopri5"):
        simulate(plan, damped, method="dop853")
    X = np.zeros((1, 3 * 5 + 4))
    X[0, 3 * 5] = 0.05
    with pytest.raises(ValueError, match="last_contact needs the dopri5"):
        evaluate_batch(X, h=5, method="dop853", last_contact=True)
    # both options stay open to the 5(4) kernel
    assert simulate(plan, damped).takeoff


def test_dop853_quiet_contact_steps_hide_no_event():
    """A contact step the DOP853 kernel takes without its dense output and scan (its 13
    stage samples show f_N clear of 0 and either following dg_N/dt or below the running
    peak, the slip speed or the stick margin clear of 0) has no event on its dense output
    either and no penetration the peak misses: at 401 points of the step, g_N < 0, the slip
    speed or the stick margin of one sign, and g_N monotonic or f_N below the running peak
    (the trajectory's largest f_N so far). Steps of 20 us to 0.5 ms from the contacts of pushes and random kicks, each
    accepted at rtol 1e-8 as the kernel would; the quiet ones must be most of them (else
    the test would check little)."""
    from kick_ros.core.integrator import _BUF, _F_LAST, _WS, TORQUE_FOURIER
    from kick_ros.core.model import PRE_K, SLIDE_POS, STICK, toe
    from kick_ros.core.simulate import plan_from_design
    pushes = np.load(BENCH / "data" / "push_trials.npz")["X"][:6]
    rows = list(pushes) + list(_random_kicks(12, 3))
    K = np.empty((dop853._NK, N_STATE))
    F = np.empty((dop853._N_F, N_STATE))
    xs, xnew, buf = np.empty(N_STATE), np.empty(N_STATE), np.empty(_BUF)
    ws = buf[_WS:_WS + N_WORK]
    fs, q, sc0 = np.zeros((2, dop853._NS + 1)), np.empty(dop853._NS + 1), np.empty(6)
    tq = np.empty(dop853._TQ_SHAPE)
    probe = np.empty(_BUF)
    quiet = checked = turns = 0
    thetas = np.linspace(0.0, 1.0, 401)
    for row in rows:
        plan = plan_from_design(row, H)
        A = np.ascontiguousarray(plan.a, dtype=float)
        tr = simulate(plan, horizon=0.1, sample_rate_hz=5000, method="dop853").trajectory
        for k in np.flatnonzero(tr.mode != 0)[::3]:
            x = np.zeros(N_STATE)
            x[0], x[1:4], x[4], x[5:8] = tr.y4[k], tr.phi[k], tr.dy4[k], tr.dphi[k]
            mode, t = int(tr.mode[k]), float(tr.t[k])
            for h in (2e-5, 1e-4, 5e-4):
                fs[0, 0], fs[1, 0] = dop853.rhs(t, x, mode, PRE, TORQUE_FOURIER, plan.t_f, A,
                                                 np.zeros(3), K[0], ws)
                err = dop853._rk_step(t, x, h, mode, PRE, TORQUE_FOURIER, plan.t_f, A,
                                      np.zeros(3), K, xs, xnew, 1e-8, 1e-10, ws, fs, sc0, tq)
                if err > 1.0:
                    continue
                checked += 1
                dg0, dg1 = toe(x, PRE)[3], toe(xnew, PRE)[3]
                peak = float(np.max(tr.f_N[:k + 1]))
                if not dop853._quiet_contact(mode, fs, K, PRE, dg0, dg1, False, q, peak):
                    continue
                quiet += 1
                dop853._dense(t, x, xnew, h, mode, PRE, TORQUE_FOURIER, plan.t_f, A,
                              np.zeros(3), K, F, xs, ws, sc0, tq)
                g, slip = np.empty(thetas.size), np.empty(thetas.size)
                for i, th in enumerate(thetas):
                    dop853._interp(x, h, F, th, probe, N_STATE)
                    _, g[i], dgT, _ = toe(probe, PRE)
                    slip[i] = (dop853._event_value(3, th, x, h, F, t, mode, PRE, TORQUE_FOURIER,
                                                   plan.t_f, A, np.zeros(3), probe)
                               if mode == STICK else dgT if mode == SLIDE_POS else -dgT)
                assert np.all(g < 0.0)
                steps = np.diff(g) * np.sign(dg0)
                monotonic = dg0 * dg1 > 0.0 and np.all(steps >= -1e-15)
                turns += not monotonic
                assert monotonic or np.max(-PRE[PRE_K] * g) < peak, "a peak missed"
                assert np.all(slip > 0.0)
                assert ws[_F_LAST] > 0.0
    assert checked > 300
    assert quiet > 0.5 * checked
    assert turns > 0  # steps with a turn below the peak were among them


def test_dop853_contact_steps_keep_to_the_worst_phase_of_the_ring():
    """Once 16 contact steps have been taken since the last event, the next is the shortest
    of the steps their errors allow (h err^(-1/8), a rejected one's too); before that the
    larger-of-two rule of free flight, and an event starts the count again."""
    W = dop853._RING_WINDOW
    hlim = np.zeros(W + 1)
    rng = np.random.default_rng(5)
    hs, errs = rng.uniform(1e-4, 3e-4, 3 * W), rng.uniform(0.0, 1.5, 3 * W)
    errs[7] = 0.0
    prev = 0.0
    for i, (h, err) in enumerate(zip(hs, errs)):
        got = dop853._contact_step(h, err, prev, hlim)
        if err > 1.0:
            assert got == 0.0
            continue
        if i + 1 >= W:
            allowed = [hh * ee ** -0.125 if ee > 0 else np.inf
                       for hh, ee in zip(hs[i + 1 - W:i + 1], errs[i + 1 - W:i + 1])]
            assert got == pytest.approx(min(5 * h, max(0.2 * h, min(allowed))), rel=1e-14)
        else:
            e = max(err, prev)
            assert got == pytest.approx(h * max(0.2, min(5.0, 0.9 * e ** -0.125 if e > 0
                                                         else 5.0)), rel=1e-14)
        prev = err
    assert hlim[W] == 3 * W


def test_dop853_long_pushes_are_stepped_without_rejections_at_the_same_accuracy():
    """The Case 2 DE's trials of the whole-run benchmark (exact budget, C 0.5) push for
    ~0.1 s through the wall spring's ring, whose phase makes one step's error estimate 0.0 and
    the next 0.8. Stepped to the ring's worst phase over two rings, fewer than 10 % of the
    steps are rejected (growing on the last two errors: 17 % of 565) and the take-off
    velocity at rtol 1e-8 is within 1e-8 relative of the kernel's at rtol 1e-12 (measured 1.9e-9 median,
    6e-9 max on 200 of them, as against 2.0e-9 and 1.6e-8 before)."""
    from kick_ros.core.integrator import N_STATS, STAT
    from kick_ros.core.simulate import _MAX_STEPS, _batch_dop853
    X = np.ascontiguousarray(np.load(BENCH / "data" / "push_trials_exact_budget.npz")["X"][::125])
    out = np.zeros((X.shape[0], N_STATS))
    _batch_dop853(X, H, PRE, 0.2, 1e-8, 1e-10, 1e-3, _MAX_STEPS, True, out)
    acc, rej = out[:, STAT["n_accepted"]], out[:, STAT["n_rejected"]]
    assert np.all(out[:, STAT["t_final"]] > 0.09)  # long pushes (take-off ~0.097 s)
    assert np.sum(rej) < 0.1 * np.sum(acc + rej)
    a = evaluate_batch(X, h=H, horizon=0.2, stop_when_dphi1_positive=True, workers=1,
                       method="dop853", rtol=1e-8, atol=1e-10)
    ref = evaluate_batch(X, h=H, horizon=0.2, rtol=1e-12, atol=1e-14, hmax=1e-4,
                         stop_when_dphi1_positive=True, workers=1, method="dop853")
    assert np.all(a.takeoff) and np.all(ref.takeoff)
    rel = np.abs(a.takeoff_velocity - ref.takeoff_velocity) / np.abs(ref.takeoff_velocity)
    assert np.max(rel) < 1e-8
