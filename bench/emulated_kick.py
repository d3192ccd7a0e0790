"""The emulated kick: the best Case 1 and Case 2 plans through the motor bridge and the
emulated rig, each node in its own process, against the prediction.

``python bench/emulated_kick.py [--plans FILE,...] [--latencies-ms 0,0.5,1,2] [--runs 3]
[--jitter-ms 0.25,0.5,1] [--seeds 5] [--domain-id 45] [--busy] [--no-live] [--keep DIR]
[--out FILE.json]``

For each plan and CAN latency L it prints:

* the offline predictions: the plan's continuous torques (``simulate``) and the same
  torques held over each 1 ms period (``simulate_zoh``, what the timed execution applies);
* ``virtual``: the kick through the bridge's logic, the protocol and the emulated rig on
  a virtual clock in this process (:func:`kick_ros.hardware.virtual_kick.virtual_kick`):
  quantisation and latency alone, no scheduling (deterministic); with ``--jitter-ms``, at
  L = 1 ms with a random extra delay per frame in [0, J] (seeded);
* ``live``: ``--runs`` runs of ``kick run --hardware emulated --can-latency-ms L``, the
  real thing on the wall clock: ``emulated_rig`` (the leg, L ms on every frame),
  ``motor_bridge`` (kick_loopback CAN on loopback, the timed plan by its clock),
  ``monitor`` and ``optimizer``, four processes on ROS_DOMAIN_ID ``--domain-id``; for each,
  the rig's own take-off velocity (its truth) against the held prediction, the periods
  whose planned codes reached the drivers in that period, and the faults.

``--busy`` adds a CPU-bound busy-loop process beside them. The machine's load
(``uptime``) is printed before and after: other jobs share the cores.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
#: The best plans: Case 1 at J = 0.12 and 0.132, Case 2 (push, the best of its seeds).
PLANS = ("results/best_case1_J0.120.yaml", "results/best_case1_J0.132.yaml",
         "results/best/push_J0.12/seed2/plan.yaml")


def _load() -> str:
    return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()


def offline(plan_file: str, latencies_ms: list[float], jitters_ms: list[float],
            seeds: int, rate_hz: float = 1000.0) -> dict[str, Any]:
    from kick_ros.core.plan import load_plan
    from kick_ros.core.simulate import simulate
    from kick_ros.core.zoh import simulate_zoh
    from kick_ros.hardware.motors import load_motors
    from kick_ros.hardware.virtual_kick import virtual_kick

    plan = load_plan(ROOT / plan_file)
    cfg = load_motors(ROOT / "config" / "motors.yaml")
    out = {"continuous": simulate(plan, horizon=0.2).takeoff_velocity,
           "zoh": simulate_zoh(plan, rate_hz=rate_hz,
                               horizon=max(0.2, plan.t_f + 0.05)).takeoff_velocity,
           "virtual": {}}
    for L in latencies_ms:
        r = virtual_kick(plan, cfg, can_latency_s=L * 1e-3, rate_hz=rate_hz)
        out["virtual"][L] = {"velocity": r["takeoff_velocity"], "time": r["takeoff_time"],
                             "fault": r["bridge_fault"]}
    out["jitter"] = {}
    for J in jitters_ms:
        vs = [virtual_kick(plan, cfg, can_latency_s=1e-3, can_jitter_s=J * 1e-3,
                           seed=seed, rate_hz=rate_hz)["takeoff_velocity"] for seed in range(1, seeds + 1)]
        out["jitter"][J] = vs
    return out


def _float(text: Any) -> float | None:
    try:
        return float(text) if text not in (None, "") else None
    except (TypeError, ValueError):
        return None


def live(plan_file: str, latency_ms: float, *, domain_id: int, folder: Path,
         timeout_s: float, rate_hz: float = 1000.0) -> dict[str, Any]:
    """One ``kick run --hardware emulated`` (four processes on the wall clock); the facts
    of its summary.json."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    cmd = [sys.executable, "-m", "kick_ros.cli.main", "run", "--hardware", "emulated",
           "--can-latency-ms", f"{latency_ms:g}", "--plan", str(ROOT / plan_file),
           "--out", str(folder), "--timeout", f"{timeout_s:g}", "--control-rate", f"{rate_hz:g}"]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True,
                          timeout=timeout_s + 300)
    try:
        s = json.loads((folder / "summary.json").read_text())
    except (OSError, ValueError):
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-1:] or ["?"]
        return {"exit_code": proc.returncode, "error": tail[0], "folder": str(folder)}
    rig, bridge, applied = s.get("rig", {}), s.get("bridge", {}), s.get("applied", {})
    return {"exit_code": proc.returncode,
            "rig_velocity": s.get("realised_velocity_rig"),
            "monitor_velocity": s.get("realised_velocity_monitor"),
            "realised_velocity": s.get("realised_velocity"),
            "predicted_velocity": s.get("predicted_velocity"),
            "predicted_zoh_velocity": s.get("predicted_zoh_velocity"),
            "faults": s.get("faults", []),
            "applied": applied,
            "bridge_overruns": _float(bridge.get("overruns")),
            "bridge_periods": _float(bridge.get("periods")),
            "timed_skipped_s": _float(bridge.get("timed_skipped_s")),
            "loop_late_p50_ms": _float(bridge.get("loop_late_p50_ms")),
            "loop_late_p99_ms": _float(bridge.get("loop_late_p99_ms")),
            "loop_late_max_ms": _float(bridge.get("loop_late_max_ms")),
            "realised_takeoff_time": s.get("realised_takeoff_time"),
            "rig_max_lag_ms": rig.get("max_lag_ms"), "rig_late_frames": rig.get("late_frames"),
            "wall_time_kick_s": s.get("wall_time_kick_s"), "folder": str(folder)}


def _rel(v: float | None, ref: float | None) -> str:
    return "none" if v is None or not ref else f"{100 * (v / ref - 1):+.3f}%"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--plans", default=None,
                   help="comma-separated plan files (default: " + ", ".join(PLANS) +
                        ", those present)")
    p.add_argument("--latencies-ms", default="0,0.5,1,2")
    p.add_argument("--runs", type=int, default=3, help="live runs per plan and latency")
    p.add_argument("--control-rate", type=float, default=1000.0, metavar="HZ",
                   help="control rate of the whole run (optimizer, monitor, bridge, the "
                        "rig's sensors) and of the held prediction (default 1000)")
    p.add_argument("--jitter-ms", default="",
                   help="virtual runs at L = 1 ms plus a uniform random delay in [0, J] per "
                        "frame, e.g. 0.25,0.5,1 (default: none)")
    p.add_argument("--seeds", type=int, default=5, help="seeds per jitter (default 5)")
    p.add_argument("--domain-id", type=int, default=45)
    p.add_argument("--busy", action="store_true", help="a CPU busy-loop process beside")
    p.add_argument("--no-live", action="store_true", help="offline and virtual only")
    p.add_argument("--timeout", type=float, default=120.0, help="wall limit per live kick, s")
    p.add_argument("--keep", type=Path, default=None, help="keep the run folders here")
    p.add_argument("--out", type=Path, default=None, help="also write the results as JSON")
    args = p.parse_args(argv)
    try:
        latencies = [float(x) for x in args.latencies_ms.split(",")]
        jitters = [float(x) for x in args.jitter_ms.split(",") if x.strip()]
    except ValueError:
        print(f"error: --latencies-ms / --jitter-ms: expected numbers, got "
              f"{args.latencies_ms!r} / {args.jitter_ms!r}", file=sys.stderr)
        return 2
    if any(not (0.0 <= x < 1000.0) for x in latencies + jitters):
        print("error: --latencies-ms / --jitter-ms: must be in [0, 1000)", file=sys.stderr)
        return 2
    if not 1.0 <= args.control_rate <= 10000.0:
        print(f"error: --control-rate: must be in [1, 10000], got {args.control_rate:g}",
              file=sys.stderr)
        return 2
    if args.runs < 1:
        print(f"error: --runs: must be >= 1, got {args.runs}", file=sys.stderr)
        return 2
    plans = (args.plans.split(",") if args.plans else
             [q for q in PLANS if (ROOT / q).is_file()])
    for plan in plans:
        if not (ROOT / plan).is_file():
            print(f"error: --plans: no file {plan}", file=sys.stderr)
            return 2
    if args.out is not None and not args.out.parent.is_dir():
        print(f"error: --out {args.out}: no folder {args.out.parent}", file=sys.stderr)
        return 2
    busy = (subprocess.Popen([sys.executable, "-c", "while True: pass"]) if args.busy else None)
    keep = args.keep or Path(tempfile.mkdtemp(prefix="emulated_kick_"))
    results: dict[str, Any] = {"load_before": _load(), "busy": args.busy, "runs": [],
                               "control_rate_hz": args.control_rate,
                               "command": " ".join(["bench/emulated_kick.py", *(argv or
                                                                               sys.argv[1:])])}
    print(f"load: {results['load_before']}" + ("; with a busy-loop process" if busy else ""))
    try:
        for plan in plans:
            off = offline(plan, latencies, jitters, args.seeds, rate_hz=args.control_rate)
            print(f"\n{plan}: predicted {off['continuous']:.6f} m/s (continuous), "
                  f"{off['zoh']:.6f} m/s (held {1e3 / args.control_rate:g} ms)", flush=True)
            print(f"{'L ms':>5} {'virtual m/s':>12} {'vs held':>8} | live, rig's truth: "
                  "each run vs held; periods on time at the drivers; faults")
            for L in latencies:
                v = off["virtual"][L]
                row: dict[str, Any] = {"plan": plan, "latency_ms": L,
                                       "predicted_continuous": off["continuous"],
                                       "predicted_zoh": off["zoh"], "virtual": v, "live": []}
                text = f"{L:5g} {v['velocity']:12.6f} {_rel(v['velocity'], off['zoh']):>8}"
                if not args.no_live:
                    cells = []
                    for run in range(1, args.runs + 1):
                        folder = keep / f"{Path(plan).stem}_{Path(plan).parent.name}_L{L:g}_r{run}"
                        r = live(plan, L, domain_id=args.domain_id, folder=folder,
                                 timeout_s=args.timeout, rate_hz=args.control_rate)
                        row["live"].append(r)
                        a = r.get("applied") or {}
                        cells.append(
                            f"{_rel(r.get('rig_velocity'), off['zoh'])} "
                            f"[monitor {_rel(r.get('monitor_velocity'), off['zoh'])}] "
                            f"({a.get('on_time', '?')}/{a.get('periods', '?')}, late max "
                            f"{r.get('loop_late_max_ms') or '?'} ms"
                            + (f"; {', '.join(r['faults'])}" if r.get("faults") else "")
                            + (f"; {r['error']}" if r.get("error") else "") + ")")
                    text += " | " + ", ".join(cells)
                print(text, flush=True)
                results["runs"].append(row)
            for J, vs in off["jitter"].items():
                rel = [100 * (v / off["zoh"] - 1) for v in vs]
                print(f"virtual, L = 1 ms + jitter [0, {J:g}] ms, {len(vs)} seeds: "
                      f"{min(vs):.6f}-{max(vs):.6f} m/s ({min(rel):+.3f}% to {max(rel):+.3f}% "
                      "vs held)", flush=True)
                results["runs"].append({"plan": plan, "latency_ms": 1.0, "jitter_ms": J,
                                        "virtual_velocities": vs,
                                        "predicted_zoh": off["zoh"]})
    finally:
        if busy is not None:
            busy.kill()
    results["load_after"] = _load()
    print(f"\nload: {results['load_after']}")
    if args.out is not None:
        args.out.write_text(json.dumps(results, indent=2, default=str) + "\n")
        print(f"written: {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
