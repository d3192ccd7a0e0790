"""Live stress run of the safety monitor over real DDS: hostile command streams.

``python bench/stress_monitor.py [--streams N] [--seed S] [--limits A K H] [--out FILE]``

The real ``monitor`` executable runs in its own process (isolated ``ROS_DOMAIN_ID``,
localhost discovery, ``budget_clock:=steady`` since no simulator runs here). This
process plays the optimiser and the actuators:

* two publishers on ``/kick/torque_request`` hammer it with streams of requests: random
  lengths, NaN and +-inf, huge values (+-1e300), -0.0, values beyond the joint limits,
  bad layouts, bursts far above the 1 kHz control rate (back-to-back publishing, tens of
  kHz), gaps (some past the watchdog), duplicates (the same message twice), out-of-order
  messages (an old command re-sent by the second publisher), commands before arming and
  after a fault, e-stops; each stream arms the monitor once (plan on ``/kick/plan``,
  posture on ``/joint_states``, ``/monitor/arm``) and ends with ``/monitor/disarm``;
* a subscriber on ``/effort_controller/commands`` (the actuators) records every command
  with its DDS source timestamp (when the monitor published it) and its arrival time.

Checked, per stream and overall (a failed check is a *violation*):

1. no value reaching the actuators is non-finite or beyond its joint limit;
2. the integral of sum tau^2 dt of what reaches them (zero-order hold, from the arm to
   the first zero command the monitor sends on a fault or disarm) never exceeds the
   budget + one check period at the limit (``budget + check_period_s * sum limit^2``);
   computed on the monitor's publish times (source timestamps); the same integral on
   this process's arrival times is reported too (it adds the transport's jitter);
3. nothing non-zero reaches them outside an armed episode (before the arm, after the
   fault's zeros);
4. every request is accounted for: at the end, the monitor's counters on ``/diagnostics``
   satisfy received = forwarded + sum of the request rejections, each rejection reason
   is at most what was sent of its kind, and requests sent minus requests received is
   what DDS dropped before the monitor saw them (reported, KEEP_LAST depth 10);
   what reached the actuators equals forwarded + the zeros of faults, disarms and the
   activation.

Prints the figures and writes them to ``results/reliability/stress_monitor.json``.
The harness is bench/live_harness.py and the streams bench/monitor_streams.py (both used
by test/test_monitor_stress_live.py too).
"""
from __future__ import annotations

import argparse
import json
import os
import random
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Any, Callable, Sequence

sys.path.insert(0, str(Path(__file__).resolve().parent))
from live_harness import ROOT, NodeProcess, Rig, isolate, plan_message  # noqa: E402
from monitor_streams import (StreamResult, account, final_counters, make_stream,  # noqa: E402
                             monitor_params, play_stream)


def _hold_stats(values: list[float]) -> dict[str, float]:
    if not values:
        return {}
    v = sorted(values)
    return {"n": len(v), "median": v[len(v) // 2], "p99": v[min(len(v) - 1, int(0.99 * len(v)))],
            "max": v[-1]}


# ---------------------------------------------------------------------------- main
def run(*, streams: int, seed: int, limits: Sequence[float], domain_id: int,
        log_dir: Path | None = None, max_len: int = 400, rt_priority: int = 0,
        progress: Callable[[str], None] = print) -> dict[str, Any]:
    """The whole stress run; returns the result mapping (also what main() writes)."""
    from kick_ros.safety import MonitorLimits

    isolate(domain_id)
    lim = MonitorLimits(torque_limit_nm=tuple(limits))
    bound = lim.budget + lim.check_period_s * lim.max_power
    rig = Rig()
    mon = NodeProcess("monitor", monitor_params(limits), rt_priority=rt_priority,
                      log=None if log_dir is None else log_dir / "stress_monitor.log")
    rng = random.Random(seed)
    results: list[StreamResult] = []
    features: Counter[str] = Counter()
    t0 = time.monotonic()
    try:
        rig.plan_pub.publish(plan_message(J=0.5 * lim.alpha_n2m2s))
        rig.wait_for_monitor()
        rig.wait_diag(lambda d: d.get("plan") == "ok", "the plan accepted")
        activation_zero_seen = any(r.is_zero for r in rig.received())
        disarms = 0
        for i in range(streams):
            plan = make_stream(rng, limits, max_len=max_len)
            features.update(plan.features)
            res = play_stream(rig, plan, bound=bound, limits=limits)
            disarms += 1
            results.append(res)
            if (i + 1) % max(1, streams // 10) == 0 or res.violations:
                progress(f"stream {i + 1}/{streams}: {sum(res.sent.values())} requests, "
                         f"{res.nonzero_rx} forwarded non-zero, integral "
                         f"{res.integral_src:.4g} (bound {bound:.4g}), ended by "
                         f"{res.ended_by}" + (f"; VIOLATIONS: {res.violations}"
                                              if res.violations else ""))
            if res.violations:
                features["streams with violations"] += 1
        sent: Counter[str] = Counter()
        for r in results:
            sent.update(r.sent)
        diag = final_counters(rig, sum(sent.values()))
        disarms += 1
        figures, problems = account(diag, sent, n_rx=rig.n_received(), disarms=disarms,
                                    activation_zero_seen=activation_zero_seen)
        alive = mon.alive()
    finally:
        code = mon.stop()
        rig.close()
    violations = [v for r in results for v in r.violations] + problems
    if not alive:
        violations.append(f"the monitor process died (exit {code})")
    ratios = [r.integral_src / bound for r in results]
    ratios_rx = [r.integral_rx / bound for r in results]
    return {
        "command": "python bench/stress_monitor.py " + " ".join(sys.argv[1:]),
        "streams": streams, "seed": seed, "wall_time_s": time.monotonic() - t0,
        "load_average_1_5_15": list(os.getloadavg()),
        "limits": {"alpha_n2m2s": lim.alpha_n2m2s, "budget_n2m2s": lim.budget,
                   "torque_limit_nm": list(lim.torque_limit_nm),
                   "check_period_s": lim.check_period_s, "max_power_n2m2": lim.max_power,
                   "bound_n2m2s": bound, "watchdog_timeout_s": lim.watchdog_timeout_s},
        "features": dict(features),
        "monitor_rt_priority": rt_priority,
        "streams_ended_by": dict(Counter(r.ended_by for r in results)),
        "hold_before_budget_cut_ms": _hold_stats([r.hold_ms for r in results
                                                  if r.ended_by.startswith("budget")]),
        "integral_over_bound_max": max(ratios),
        "integral_over_bound_max_arrival_times": max(ratios_rx),
        "integral_over_budget_max": max(r.integral_src for r in results) / lim.budget,
        "worst_abs_over_limit": max(r.max_abs_ratio for r in results),
        **figures,
        "violations": violations,
        "monitor_exit_code": code,
    }


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--streams", type=int, default=200)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--limits", type=float, nargs=3, default=[2.0, 1.5, 1.0],
                        metavar=("ANKLE", "KNEE", "HIP"), help="torque limits, N m")
    parser.add_argument("--max-len", type=int, default=400, help="most requests per stream")
    parser.add_argument("--rt-priority", type=int, default=0, metavar="P",
                        help="run the monitor under chrt -f P (SCHED_FIFO; 0 = normal)")
    parser.add_argument("--domain-id", type=int, default=40 + os.getpid() % 50)
    parser.add_argument("--out", type=Path,
                        default=ROOT / "results" / "reliability" / "stress_monitor.json")
    args = parser.parse_args(argv)
    sys.setswitchinterval(0.0002)      # the executor thread gets the GIL promptly
    out = run(streams=args.streams, seed=args.seed, limits=args.limits,
              domain_id=args.domain_id, max_len=args.max_len, log_dir=Path("/tmp"),
              rt_priority=args.rt_priority)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=2) + "\n")
    print(f"{out['streams']} streams, {out['requests_sent']} requests "
          f"({', '.join(f'{k} {v}' for k, v in sorted(out['sent_by_kind'].items()))}); "
          f"features {dict(sorted(out['features'].items()))}")
    print(f"monitor: received {out['received_by_monitor']} (dropped by DDS before it: "
          f"{out['dropped_before_the_monitor']}), forwarded {out['forwarded']}, rejected "
          f"{ {k: v for k, v in out['rejected'].items() if v} }, faults {out['faults']}")
    print(f"actuators: {out['commands_at_actuators']} commands (expected "
          f"{out['forwarded'] + out['zeros_expected']}); worst |tau|/limit "
          f"{out['worst_abs_over_limit']:.6g}; integral / (budget + one period at the limit): "
          f"max {out['integral_over_bound_max']:.4f} on the monitor's publish times, "
          f"{out['integral_over_bound_max_arrival_times']:.4f} on arrival times; "
          f"streams ended by {out['streams_ended_by']}; last non-zero command held before a "
          f"budget cut (ms): {out['hold_before_budget_cut_ms']}")
    print(f"violations: {len(out['violations'])}" +
          "".join(f"\n  {v}" for v in out["violations"][:20]))
    print(f"wrote {args.out}")
    return 1 if out["violations"] else 0


if __name__ == "__main__":
    raise SystemExit(main())
