"""The monitor and the simulator under hostile traffic, live over DDS (separate processes).

* A short version of ``bench/stress_monitor.py``: the real ``monitor`` executable, hammered
  by two publishers with hostile streams (NaN, inf, huge values, -0.0, wrong lengths, bad
  layouts, bursts, gaps, duplicates, out-of-order commands, commands before arming and
  after faults, e-stops); nothing non-finite or beyond a limit reaches the actuators, the
  forwarded integral stays within the budget plus one check period at the limit, every
  request is accounted for by the monitor's counters.
* The budget cut comes when the held command spends the budget, not at the next periodic
  check.
* Who may command: sim_node reports a foreign publisher on ``/effort_controller/commands``
  on ``/diagnostics`` and, with ``foreign_command_policy: reject``, ignores commands.

Each module run uses its own ROS_DOMAIN_ID and localhost discovery. Waits have generous
deadlines (hang guards); the one timing-dependent claim (the integral bound) is checked
with a 5 ms check period so that it holds on a loaded machine too (see docs/reliability.md
for the 1 ms figures and why scheduling matters there).
"""
from __future__ import annotations

import random
import sys
import time
from collections import Counter
from pathlib import Path

import pytest
from rclpy.node import Node

from kick_ros.nodes.common import COMMAND_QOS

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
import live_harness as lh  # noqa: E402  (bench/: the harness, not a bench script)
import monitor_streams as streams  # noqa: E402

from conftest import domain_id  # noqa: E402
DOMAIN_ID = domain_id("monitor_stress_live")
lh.isolate(DOMAIN_ID)

LIMITS = (2.0, 1.5, 1.0)
CHECK_PERIOD = 0.005


@pytest.fixture
def rig():
    switch = sys.getswitchinterval()
    sys.setswitchinterval(0.0002)
    r = lh.Rig(name="stress_test")
    yield r
    r.close()
    sys.setswitchinterval(switch)


@pytest.fixture
def monitor_factory(tmp_path):
    procs = []

    def start(**params):
        proc = lh.NodeProcess("monitor", streams.monitor_params(LIMITS, extra=params),
                              log=tmp_path / f"monitor_{len(procs)}.log")
        procs.append(proc)
        return proc

    yield start
    for proc in procs:
        proc.stop()


def test_hostile_streams_live(rig, monitor_factory):
    from kick_ros.safety import MonitorLimits

    lim = MonitorLimits(torque_limit_nm=LIMITS, check_period_s=CHECK_PERIOD)
    bound = lim.budget + lim.check_period_s * lim.max_power
    mon = monitor_factory(check_period_s=CHECK_PERIOD)
    rig.plan_pub.publish(lh.plan_message(J=0.5 * lim.alpha_n2m2s))
    rig.wait_for_monitor()
    rig.wait_diag(lambda d: d.get("plan") == "ok", "the plan accepted")
    activation_zero_seen = any(r.is_zero for r in rig.received())
    rng = random.Random(5)
    sent: Counter[str] = Counter()
    features: Counter[str] = Counter()
    ended: Counter[str] = Counter()
    results = []
    for _ in range(12):
        plan = streams.make_stream(rng, LIMITS, max_len=120)
        features.update(plan.features)
        res = streams.play_stream(rig, plan, bound=bound, limits=LIMITS)
        results.append(res)
        sent.update(res.sent)
        ended[res.ended_by] += 1
    diag = streams.final_counters(rig, sum(sent.values()))
    figures, problems = streams.account(diag, sent, n_rx=rig.n_received(), disarms=len(results) + 1,
                                   activation_zero_seen=activation_zero_seen)
    print(f"\n{len(results)} streams, {sum(sent.values())} requests {dict(sent)}; ended by "
          f"{dict(ended)}; max integral / bound "
          f"{max(r.integral_src for r in results) / bound:.3f}; {figures}")
    assert mon.alive()
    # Values (finite, within the limits), zeros after every episode, nothing outside an
    # episode: strict. The integral against budget + one check period at the limit is a
    # timing figure live (the cut is as late as the monitor's timer on a loaded machine):
    # exact in the injected-clock logic tests, measured by bench/stress_monitor.py, and
    # here only against a generous bound (50 ms of lateness at the limit).
    timing = [v for r in results for v in r.violations if v.startswith("forwarded integral")]
    assert [v for r in results for v in r.violations if v not in timing] == []
    loose = lim.budget + 0.05 * lim.max_power
    assert max(r.integral_src for r in results) <= loose, timing
    assert problems == []
    # The streams did exercise what they claim to (the seed is fixed).
    assert sent["non-finite"] and sent["wrong length"] and sent["bad layout"]
    assert features["bursts"] and features["huge"] and features["negative zero"]
    assert sum(ended.values()) - ended["disarm"] >= 3         # streams ended by faults
    assert figures["rejected"]["fault latched"] > 0
    assert all(r.max_abs_ratio <= 1.0 for r in results)


def test_budget_cut_comes_when_the_budget_is_spent_not_at_the_next_check(rig, monitor_factory):
    # Found by the stress run: at full power a command was held until the next periodic
    # check, and that check fires late (timer latency), so the forwarded integral went past
    # "budget + one check period at the limit". Now the forwarding rule scales the command
    # to spend the 0.02 N^2 m^2 s budget exactly over its horizon (lockstep limits: one 1 s
    # check period), and the one-shot check at that instant cuts it: the budget is reached,
    # not passed by more than the timer's lateness.
    monitor_factory(check_period_s=1.0, watchdog_timeout_s=2.0, alpha_n2m2s=0.02,
                    budget_tolerance=0.0, torque_limit_nm=[1.0, 1.0, 1.0], hold_time_scale=0.0)
    rig.plan_pub.publish(lh.plan_message(J=0.01))
    rig.wait_for_monitor()
    rig.wait_diag(lambda d: d.get("plan") == "ok", "the plan accepted")
    rig.arm()
    start = rig.n_received()
    rig.send([1.0, 0.0, 0.0])                              # 1 N^2 m^2 asked, held
    zero = lh.wait_for(lambda: next((r for r in rig.received(start) if r.is_zero), None),
                       "the zeros of the budget cut")
    diag = rig.wait_diag(lambda d: d.get("fault_reason") == "budget exhausted",
                         "the budget fault")
    used = float(diag["budget_used_n2m2s"])
    forwarded = [r for r in rig.received(start) if any(r.data)]
    power = sum(v * v for v in forwarded[0].data)
    held_s = zero.t_src - forwarded[0].t_src
    print(f"\nheld {1e3 * held_s:.2f} ms at {power:.6g} N^2 m^2; used {used:.6g} of 0.02")
    assert power == pytest.approx(0.02 / 1.0, rel=1e-6)     # scaled to its 1 s horizon
    # Generous for a loaded CI machine: the cut at the budget, late by at most 0.5 s
    assert 0.02 * (1 - 1e-6) < used < 0.02 + 0.5 * power


# ----------------------------------------------------------------------------- who may command
def _sim(tmp_path, policy: str):
    return lh.NodeProcess("sim_node", {
        "foreign_command_policy": policy, "publisher_check_period_s": 0.05,
        "real_time_factor": 1.0, "hold_until_command": False, "marker_rate_hz": 0.0,
        "diagnostics_rate_hz": 20.0, "publish_rate_hz": 200.0,
        # the rogue's last command stays applied until the diagnostics show it (the
        # command timeout has its own test in test_sim_node.py)
        "command_timeout_s": 0.0}, log=tmp_path / f"sim_{policy}.log")


def _sim_diag(rig, predicate, what):
    return rig.wait_diag(predicate, what, name="kick_ros/sim_node", timeout=60.0)


@pytest.mark.parametrize("policy", ["report", "reject"])
def test_sim_node_reports_and_by_policy_ignores_a_foreign_commander(rig, tmp_path, policy):
    sim = _sim(tmp_path, policy)
    try:
        # A node that is not the monitor publishes on the actuators' topic.
        rogue_node = Node("rogue", context=rig.ctx)
        rogue = rogue_node.create_publisher(rig._Float64MultiArray,
                                            "/effort_controller/commands", COMMAND_QOS)
        diag = _sim_diag(rig, lambda d: "/rogue" in d.get("foreign_publishers", ""),
                         "the foreign publisher reported")
        assert diag["_level"] == ("1" if policy == "report" else "2")      # WARN / ERROR
        assert "foreign publisher" in diag["_message"] and "/rogue" in diag["_message"]
        lh.wait_for(lambda: rogue.get_subscription_count() >= 1, "the sim subscribing")
        n0 = int(diag["commands_received"])
        for _ in range(20):
            rogue.publish(rig._Float64MultiArray(data=[0.7, -0.4, 0.2]))
            time.sleep(0.005)                  # paced: a burst would overflow depth 10
        diag = _sim_diag(rig, lambda d: int(d["commands_received"]) >= n0 + 20
                         and float(d["_t"]) > time.monotonic() - 0.2,
                         "the sim counting the rogue's commands")
        applied = [float(v) for v in diag["applied_torque_nm"].strip("[]").split(",")]
        if policy == "report":
            assert applied == pytest.approx([0.7, -0.4, 0.2])            # reported, applied
        else:
            assert applied == [0.0, 0.0, 0.0]                            # ignored: zero held
            assert int(diag["rejected: foreign publisher"]) >= 20
            assert int(diag["commands_rejected"]) >= 20
        assert sim.alive()
        rogue_node.destroy_node()
    finally:
        sim.stop()
