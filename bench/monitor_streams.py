"""Hostile request streams for the monitor and the accounting of what it did with them
(bench/stress_monitor.py, test/test_monitor_stress_live.py): :func:`make_stream` draws a
stream, :func:`play_stream` plays it on a :class:`live_harness.Rig` and checks what reached
the actuators, :func:`final_counters` and :func:`account` check the monitor's counters.
"""
from __future__ import annotations

import math
import random
import time
from collections import Counter
from dataclasses import dataclass, field
from typing import Any, Sequence

from live_harness import WAIT_S, Rig, wait_for  # bench/


# ---------------------------------------------------------------------------- streams
KINDS = ("valid", "wrong length", "non-finite", "bad layout")


@dataclass
class StreamPlan:
    """One hostile stream: what to send, as (kind, payload, dims, offset, publisher, sleep)."""

    pre_arm: list[tuple] = field(default_factory=list)
    armed: list[tuple] = field(default_factory=list)
    estop: bool = False
    features: Counter = field(default_factory=Counter)


def _valid_payload(rng: random.Random, base: list[float], limits: Sequence[float],
                   features: Counter) -> list[float]:
    r = rng.random()
    if r < 0.04:
        features["huge"] += 1
        v = [rng.choice([1e300, -1e300, 1e30, -1.7976931348623157e308]) for _ in range(3)]
    elif r < 0.08:
        features["negative zero"] += 1
        v = [-0.0 if rng.random() < 0.6 else b for b in base]
    elif r < 0.16:
        features["beyond the limit"] += 1
        v = [rng.uniform(1.0, 3.0) * lim * rng.choice([-1, 1]) for lim in limits]
    else:
        v = [b + rng.gauss(0.0, 0.05 * lim) for b, lim in zip(base, limits)]
    if all(x == 0.0 and math.copysign(1.0, x) > 0 for x in v):
        v[0] = -0.0       # +0.0 x 3 is reserved for the monitor's zeros (see Received)
    return v


def _invalid_payload(rng: random.Random, features: Counter) -> tuple[str, list, tuple, int]:
    kind = rng.choice(("wrong length", "non-finite", "non-finite", "bad layout"))
    features[kind] += 1
    if kind == "wrong length":
        return kind, [rng.uniform(-1, 1) for _ in range(rng.choice([0, 1, 2, 4, 5, 7, 64]))], (), 0
    if kind == "non-finite":
        v = [rng.uniform(-1, 1) for _ in range(3)]
        v[rng.randrange(3)] = rng.choice([math.nan, math.inf, -math.inf])
        return kind, v, (), 0
    v = [rng.uniform(-1, 1) for _ in range(3)]
    if rng.random() < 0.5:
        return kind, v, (("joints", rng.choice([1, 2, 4, 6]), 0),), 0
    return kind, v, (), rng.choice([1, 2, 3])


def make_stream(rng: random.Random, limits: Sequence[float], *, max_len: int = 400) -> StreamPlan:
    """A random hostile stream (see the module docstring)."""
    plan = StreamPlan()
    f = plan.features
    for _ in range(rng.randint(0, 4)):                     # before arming
        if rng.random() < 0.5:
            kind, v, dims, off = _invalid_payload(rng, f)
        else:
            kind, v, dims, off = "valid", _valid_payload(rng, [0.3, 0.3, 0.3], limits, f), (), 0
        plan.pre_arm.append((kind, v, dims, off, "a", 0.001))
        f["before arming"] += 1
    dirt = rng.choice([0.0, 0.0, 0.0, 0.003, 0.02, 0.1])   # invalid requests per request
    gap_rate = rng.choice([0.0, 0.0, 0.005, 0.02])
    burst_rate = rng.choice([0.0, 0.01, 0.03])
    scale = rng.choice([0.05, 0.2, 0.5, 1.2])          # 0.05: the budget lasts seconds
    base = [rng.uniform(-scale, scale) * lim for lim in limits]
    history: list[list[float]] = []
    n = rng.randint(20, max_len)
    burst = 0
    while len(plan.armed) < n:
        if rng.random() < 0.02:
            base = [rng.uniform(-scale, scale) * lim for lim in limits]
        sleep = 0.001
        if burst > 0:
            sleep = 0.0
            burst -= 1
        elif rng.random() < burst_rate:
            burst = rng.choice([rng.randint(3, 9), rng.randint(20, 150)])
            f["bursts"] += 1
            sleep = 0.0
        elif rng.random() < gap_rate:
            sleep = rng.choice([rng.uniform(0.002, 0.008), rng.uniform(0.012, 0.04)])
            f["gaps"] += 1
        if rng.random() < dirt:
            kind, v, dims, off = _invalid_payload(rng, f)
            plan.armed.append((kind, v, dims, off, "a", sleep))
            continue
        v = _valid_payload(rng, base, limits, f)
        plan.armed.append(("valid", v, (), 0, "a", sleep))
        history.append(v)
        r = rng.random()
        if r < 0.02:
            f["duplicates"] += 1
            plan.armed.append(("valid", v, (), 0, "a", 0.0))
        elif r < 0.03 and len(history) > 5:
            f["out of order"] += 1
            old = history[rng.randrange(max(0, len(history) - 50), len(history) - 1)]
            plan.armed.append(("valid", old, (), 0, "b", 0.0))
    plan.estop = rng.random() < 0.15
    f["e-stops"] += plan.estop
    return plan


@dataclass
class StreamResult:
    """What one stream did and what reached the actuators."""

    sent: Counter
    n_rx: int
    nonzero_rx: int
    integral_src: float
    integral_rx: float
    max_abs_ratio: float
    violations: list[str]
    ended_by: str             # the fault's reason, or "disarm"
    hold_ms: float            # last non-zero command to the zeros, monitor publish times


def play_stream(rig: Rig, plan: StreamPlan, *, bound: float,
                limits: Sequence[float]) -> StreamResult:
    """Send one stream (pre-arm requests, arm, requests, [e-stop], disarm) and check what
    reached the actuators (see the module docstring, checks 1-3)."""
    sent: Counter[str] = Counter()
    start = rig.n_received()
    violations: list[str] = []

    def go(items):
        next_t = time.monotonic()
        for kind, v, dims, off, pub, sleep in items:
            next_t += sleep
            delay = next_t - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif sleep == 0.0:
                next_t = time.monotonic()
            rig.send(v, publisher=pub, dims=dims, data_offset=off)
            sent[kind] += 1

    go(plan.pre_arm)
    time.sleep(0.003)
    pre = rig.received(start)
    if any(not r.is_zero for r in pre):
        violations.append(f"{sum(not r.is_zero for r in pre)} non-zero commands before arming")
    rig.arm()
    armed_at = rig.n_received()
    go(plan.armed)
    if plan.estop:
        rig.call("estop")
    n_before_disarm = rig.n_received()
    t_disarm = time.monotonic()
    rig.call("disarm")
    wait_for(lambda: any(r.is_zero and r.t_rx >= t_disarm
                         for r in rig.received(n_before_disarm)), "the zeros of the disarm")
    window = rig.received(armed_at)
    # 1: finite and within the limits.
    worst = 0.0
    for r in window:
        if len(r.data) != 3 or not all(math.isfinite(v) for v in r.data):
            violations.append(f"non-finite or malformed command reached the actuators: {r.data}")
            continue
        worst = max(worst, max(abs(v) / lim for v, lim in zip(r.data, limits)))
    if worst > 1.0:
        violations.append(f"a command reached {worst:.6g} x its joint limit")
    # 2 + 3: the episode ends at the first zero; nothing non-zero after it.
    end = next((i for i, r in enumerate(window) if r.is_zero), None)
    if end is None:
        violations.append("no zero command after the stream")
        end = len(window) - 1
    episode = window[:end + 1]
    after = [r for r in window[end + 1:] if not r.is_zero]
    if after:
        violations.append(f"{len(after)} non-zero commands after the episode's zeros")
    integral_src = sum(sum(v * v for v in a.data) * (b.t_src - a.t_src)
                       for a, b in zip(episode, episode[1:]))
    integral_rx = sum(sum(v * v for v in a.data) * (b.t_rx - a.t_rx)
                      for a, b in zip(episode, episode[1:]))
    nonzero = [r for r in episode if not r.is_zero and any(v != 0.0 for v in r.data)]
    hold_ms = 1e3 * (episode[-1].t_src - nonzero[-1].t_src) if nonzero else 0.0
    # The disarm answers with diagnostics at once; a latched fault is still reported there.
    diag = rig.wait_diag(lambda d: float(d["_t"]) > t_disarm, "diagnostics after the disarm")
    ended_by = diag.get("fault_reason") or "disarm"
    if integral_src > bound:
        violations.append(f"forwarded integral {integral_src:.6g} > bound {bound:.6g} "
                          f"(monitor publish times; ended by {ended_by}, last non-zero command "
                          f"held {hold_ms:.2f} ms)")
    return StreamResult(sent, len(window), sum(not r.is_zero for r in window), integral_src,
                        integral_rx, worst, violations, ended_by, hold_ms)


# ---------------------------------------------------------------------------- accounting
REQUEST_REASONS = ("wrong length", "non-finite", "bad layout", "budget exhausted",
                   "stale commands", "no command after arm", "not armed", "fault latched",
                   "node inactive")


def final_counters(rig: Rig, sent_total: int, settle_s: float = 0.5) -> dict[str, str]:
    """The monitor's diagnostics once its request count has stopped moving."""
    rig.call("disarm")           # a state change publishes /diagnostics at once
    last = None
    t_end = time.monotonic() + WAIT_S
    while time.monotonic() < t_end:
        time.sleep(settle_s)
        d = rig.last_diag()
        if d is not None and last is not None and \
                d["commands_received"] == last["commands_received"] and \
                float(d["_t"]) > float(last["_t"]):
            return d
        last = d
    raise RuntimeError("the monitor's counters did not settle")


def account(diag: dict[str, str], sent: Counter, *, n_rx: int, disarms: int,
            activation_zero_seen: bool) -> tuple[dict[str, Any], list[str]]:
    """Check 4 of the module docstring; returns the figures and the violations."""
    g = lambda k: int(diag.get(k, "0") or 0)  # noqa: E731
    rejected = {r: g(f"rejected.{r}") for r in REQUEST_REASONS}
    faults = {k[len("faults."):]: int(v) for k, v in diag.items() if k.startswith("faults.")}
    received, forwarded = g("commands_received"), g("commands_forwarded")
    total_sent = sum(sent.values())
    problems = []
    if received != forwarded + sum(rejected.values()):
        problems.append(f"received {received} != forwarded {forwarded} + rejected "
                        f"{sum(rejected.values())}")
    for kind in ("wrong length", "non-finite", "bad layout"):
        if rejected[kind] > sent[kind]:
            problems.append(f"rejected '{kind}' {rejected[kind]} > sent {sent[kind]}")
    if forwarded + rejected["not armed"] + rejected["fault latched"] > sent["valid"]:
        problems.append("forwarded + not armed + fault latched > valid requests sent")
    if received > total_sent:
        problems.append(f"the monitor counted {received} requests, {total_sent} were sent")
    zeros = disarms + sum(faults.values()) + (1 if activation_zero_seen else 0)
    if n_rx != forwarded + zeros:
        problems.append(f"actuators got {n_rx} commands, expected forwarded {forwarded} + "
                        f"zeros {zeros}")
    figures = {"requests_sent": total_sent, "sent_by_kind": dict(sent),
               "received_by_monitor": received, "dropped_before_the_monitor":
               total_sent - received, "forwarded": forwarded, "rejected": rejected,
               "faults": faults, "commands_at_actuators": n_rx, "zeros_expected": zeros}
    return figures, problems


def monitor_params(limits: Sequence[float], *, extra: dict | None = None) -> dict[str, Any]:
    return {"budget_clock": "steady", "torque_limit_nm": [float(v) for v in limits],
            "diagnostics_rate_hz": 20.0, **(extra or {})}
