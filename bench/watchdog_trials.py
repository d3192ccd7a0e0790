"""Watchdog trials: stop the command stream at random moments, time the cut.

``python bench/watchdog_trials.py [--trials N] [--seed S] [--timeout S] [--out FILE]``

The real ``monitor`` executable runs in its own process (isolated ``ROS_DOMAIN_ID``,
``budget_clock:=steady``, a budget too large to matter). Each trial arms it, streams
valid requests at the 1 kHz control rate for a random time (20-300 ms, random phase),
stops, and waits for the zero command on ``/effort_controller/commands``. Three
steady-clock intervals per trial, from the last good command to the first zero command:

* ``at_monitor``: the monitor's own figure (``stale_after_ms`` on ``/diagnostics``: age
  of the last valid request when its check cut the torque);
* ``published``: DDS source timestamps of the last forwarded command and of the zero
  (both stamped by the monitor when it published them);
* ``at_actuators``: arrival times here of the last forwarded command and of the zero;
* ``from_last_request``: from this process publishing its last request to the zero
  arriving back (adds two DDS hops).

A trial in which the zero came before the stream stopped (this machine stalled the
stream for more than the timeout: a correct cut, but not of the gap being measured) is
counted as stalled and left out of the statistics. Prints median / p99 / worst against
the configured timeout and writes ``results/reliability/watchdog_trials.json``.
"""
from __future__ import annotations

import argparse
import json
import os
import random
import statistics
import sys
import time
from pathlib import Path
from typing import Any, Sequence

sys.path.insert(0, str(Path(__file__).resolve().parent))
from live_harness import ROOT, NodeProcess, Rig, isolate, plan_message, wait_for  # noqa: E402


def percentile(values: Sequence[float], q: float) -> float:
    """The q-quantile (0..1) by linear interpolation."""
    v = sorted(values)
    if not v:
        return float("nan")
    x = q * (len(v) - 1)
    i = int(x)
    return v[i] if i + 1 >= len(v) else v[i] + (x - i) * (v[i + 1] - v[i])


def stats_ms(values: Sequence[float]) -> dict[str, float]:
    ms = [1e3 * v for v in values]
    return {"n": len(ms), "min_ms": min(ms), "median_ms": statistics.median(ms),
            "p99_ms": percentile(ms, 0.99), "max_ms": max(ms)}


def run(*, trials: int, seed: int, timeout_s: float, domain_id: int,
        log_dir: Path | None = None, rt_priority: int = 0, progress=print) -> dict[str, Any]:
    isolate(domain_id)
    rng = random.Random(seed)
    rig = Rig(name="watchdog_trials")
    mon = NodeProcess("monitor", {"budget_clock": "steady", "alpha_n2m2s": 1000.0,
                                  "watchdog_timeout_s": float(timeout_s),
                                  "diagnostics_rate_hz": 20.0}, rt_priority=rt_priority,
                      log=None if log_dir is None else log_dir / "watchdog_monitor.log")
    series: dict[str, list[float]] = {"at_monitor": [], "published": [], "at_actuators": [],
                                      "from_last_request": []}
    stalled = 0
    early = 0
    t0 = time.monotonic()
    try:
        rig.plan_pub.publish(plan_message())
        rig.wait_for_monitor()
        rig.wait_diag(lambda d: d.get("plan") == "ok", "the plan accepted")
        for trial in range(trials):
            rig.arm()
            good = (0.3, -0.2, 0.1 + 1e-4 * trial)
            start = rig.n_received()
            n = rng.randint(20, 300)
            time.sleep(rng.uniform(0.0, 0.001))                # random phase
            t_first = time.monotonic()
            last_sent = t_first
            cut_early = False
            for k in range(n):
                delay = t_first + 1e-3 * k - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                if k % 16 == 0 and any(r.is_zero for r in rig.received(start)):
                    cut_early = True                           # stalled past the timeout
                    break
                last_sent = rig.send(good)
            zero = wait_for(lambda: next((r for r in rig.received(start) if r.is_zero), None),
                            "the zero command")
            diag = rig.wait_diag(lambda d: d.get("faults.stale commands") == str(trial + 1),
                                 f"stale fault {trial + 1}")
            window = rig.received(start)
            before = [r for r in window if r.data == good and r.t_rx <= zero.t_rx]
            if cut_early or zero.t_rx < last_sent or not before:
                stalled += 1
                continue
            last_good = before[-1]
            series["at_monitor"].append(float(diag["stale_after_ms"]) * 1e-3)
            series["published"].append(zero.t_src - last_good.t_src)
            series["at_actuators"].append(zero.t_rx - last_good.t_rx)
            series["from_last_request"].append(zero.t_rx - last_sent)
            if series["at_monitor"][-1] < timeout_s - 1e-6:
                early += 1
            if (trial + 1) % max(1, trials // 10) == 0:
                progress(f"trial {trial + 1}/{trials}: cut after "
                         f"{1e3 * series['at_monitor'][-1]:.2f} ms (monitor), "
                         f"{1e3 * series['at_actuators'][-1]:.2f} ms (actuators); "
                         f"{stalled} stalled so far")
        alive = mon.alive()
    finally:
        code = mon.stop()
        rig.close()
    return {
        "command": "python bench/watchdog_trials.py " + " ".join(sys.argv[1:]),
        "trials": trials, "measured": len(series["at_monitor"]), "stalled_mid_stream": stalled,
        "seed": seed, "watchdog_timeout_ms": 1e3 * timeout_s, "control_period_ms": 1.0,
        "cut_before_a_whole_timeout": early, "monitor_rt_priority": rt_priority,
        "monitor_alive_at_end": alive, "monitor_exit_code": code,
        "wall_time_s": time.monotonic() - t0,
        "load_average_1_5_15": list(os.getloadavg()),
        **{name: stats_ms(v) for name, v in series.items() if v},
    }


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=300)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--timeout", type=float, default=0.010, help="watchdog_timeout_s")
    parser.add_argument("--rt-priority", type=int, default=0, metavar="P",
                        help="run the monitor under chrt -f P (SCHED_FIFO; 0 = normal)")
    parser.add_argument("--domain-id", type=int, default=40 + (os.getpid() + 17) % 50)
    parser.add_argument("--out", type=Path,
                        default=ROOT / "results" / "reliability" / "watchdog_trials.json")
    args = parser.parse_args(argv)
    sys.setswitchinterval(0.0002)
    out = run(trials=args.trials, seed=args.seed, timeout_s=args.timeout,
              domain_id=args.domain_id, log_dir=Path("/tmp"), rt_priority=args.rt_priority)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=2) + "\n")
    print(f"{out['trials']} trials ({out['stalled_mid_stream']} stalled mid-stream, "
          f"{out['measured']} measured), watchdog {out['watchdog_timeout_ms']:g} ms:")
    for name in ("at_monitor", "published", "at_actuators", "from_last_request"):
        s = out.get(name)
        if s:
            print(f"  {name:18s} median {s['median_ms']:.2f} ms, p99 {s['p99_ms']:.2f} ms, "
                  f"worst {s['max_ms']:.2f} ms, min {s['min_ms']:.2f} ms")
    print(f"  cuts before a whole timeout: {out['cut_before_a_whole_timeout']}")
    print(f"wrote {args.out}")
    return 0 if out["cut_before_a_whole_timeout"] == 0 and out["monitor_alive_at_end"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
