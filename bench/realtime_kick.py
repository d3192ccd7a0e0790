"""The kick at real time, as a user meets it: N runs of ``kick run --realtime`` per configuration.

Each run is the real command in a process of its own (sim_node, monitor and optimizer each in
their own OS process under it, the simulator on the wall clock, the plan executed by time at
the actuator side). Per configuration (plan, real-time factor R, with or without a CPU-bound
busy-loop process beside it) it prints: runs whose realised take-off velocity is within 0.5 %
of the prediction (``predicted_velocity``: the plan, as in the lockstep summary), runs with a
fault, runs with a command missing or applied late/early by a period or more (measured from
the bag: the applied torque of every period against the plan's held command), and the worst
deviation. ``uptime`` is printed beside the figures: other jobs may share the cores.

    .venv/bin/python bench/realtime_kick.py                       # 20 runs x R 1, 0.1, 0.5, 2
    .venv/bin/python bench/realtime_kick.py --runs 3 --rtf 1 --busy on \\
        --plans results/best_case1_J0.120.yaml,results/best_case1_J0.132.yaml --out r.json

Runs use ``ROS_DOMAIN_ID`` ``--domain-id`` (default 0) so that they talk to nobody else.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
KICK = str(Path(sys.executable).parent / "kick")
WITHIN = 0.005


def _floats(text: str) -> list[float]:
    return [float(v) for v in text.split(",") if v.strip()]


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


def uptime() -> str:
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    except OSError:
        return "?"


def one_run(plan: str, rtf: float, folder: Path, *, domain_id: int, timeout_s: float) -> dict:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id))
    t0 = time.perf_counter()
    proc = subprocess.Popen([KICK, "run", "--realtime", "--plan", plan, "--out", str(folder),
                             "--real-time-factor", f"{rtf:g}"], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        _, stderr = proc.communicate(timeout=timeout_s)
    except BaseException as exc:
        # Ctrl-C, SIGTERM or the timeout: let kick stop its own node processes (SIGINT),
        # never leave them behind on the domain for the next run
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=30.0)
        except subprocess.TimeoutExpired:
            proc.kill()
        if not isinstance(exc, subprocess.TimeoutExpired):
            raise
        stderr = f"timed out after {timeout_s:g} s"
    wall = time.perf_counter() - t0
    path = folder / "summary.json"
    if not path.is_file():
        return {"ok": False, "error": (stderr.strip().splitlines() or ["?"])[-1],
                "exit_code": proc.returncode, "wall_s": wall}
    s = json.loads(path.read_text())
    rel = s.get("relative_difference")
    applied = s.get("applied") or {}
    return {"ok": True, "exit_code": proc.returncode, "wall_s": wall,
            "realised": s["realised_velocity"], "predicted": s["predicted_velocity"],
            "predicted_zoh": s["predicted_zoh_velocity"], "relative": rel,
            "faults": s["faults"], "applied": applied,
            "J_applied": s.get("J_applied"),
            "sim_rtf": (s.get("sim") or {}).get("real_time_factor")}


def summarise(runs: list[dict]) -> dict:
    rels = [abs(r["relative"]) for r in runs if r["ok"] and r["relative"] is not None]
    bad_periods = [r for r in runs if not r["ok"] or
                   (r["applied"].get("missing_or_wrong", 1) + r["applied"].get("late_or_early", 1))]
    return {"runs": len(runs),
            "within_0.5%": sum(1 for r in runs if r["ok"] and r["relative"] is not None
                               and abs(r["relative"]) <= WITHIN),
            "with_fault": sum(1 for r in runs if not r["ok"] or r["faults"]),
            "missing_or_late": len(bad_periods),
            "worst_deviation": max(rels) if rels else None,
            "median_wall_s": statistics.median(r["wall_s"] for r in runs) if runs else None}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=20, help="runs per configuration (default 20)")
    p.add_argument("--plans", default="results/best_case1_J0.120.yaml",
                   help="comma-separated plan files (default results/best_case1_J0.120.yaml)")
    p.add_argument("--rtf", type=_floats, default=[1.0, 0.1, 0.5, 2.0],
                   help="comma-separated real-time factors (default 1,0.1,0.5,2)")
    p.add_argument("--busy", choices=("off", "on", "both"), default="both",
                   help="a CPU-bound busy loop beside the runs: off, on, or both (default)")
    p.add_argument("--domain-id", type=int, default=0, help="ROS_DOMAIN_ID of the runs")
    p.add_argument("--timeout", type=float, default=300.0, help="wall limit of one run, s")
    p.add_argument("--keep", type=Path, default=None, help="keep the run folders here")
    p.add_argument("--out", type=Path, default=None, help="write the figures as JSON here")
    args = p.parse_args(argv)
    signal.signal(signal.SIGTERM, _interrupt)     # clean up (children, busy loop) on TERM too
    if args.runs < 1:
        p.error("--runs: must be >= 1")
    plans = [str((ROOT / v).resolve()) if not Path(v).is_absolute() else v
             for v in args.plans.split(",") if v.strip()]
    for plan in plans:
        if not Path(plan).is_file():
            p.error(f"--plans: no such file {plan}")
    busy_modes = {"off": [False], "on": [True], "both": [False, True]}[args.busy]
    base = args.keep or Path(tempfile.mkdtemp(prefix="realtime_kick_"))
    results = []
    print(f"load before: {uptime()}", flush=True)
    try:
        for plan in plans:
            for rtf in args.rtf:
                for busy in busy_modes:
                    hog = (subprocess.Popen([sys.executable, "-c", "while True: pass"])
                           if busy else None)
                    try:
                        runs = []
                        for i in range(args.runs):
                            name = f"{Path(plan).stem}_R{rtf:g}_{'busy' if busy else 'idle'}_{i}"
                            folder = base / name
                            shutil.rmtree(folder, ignore_errors=True)
                            r = one_run(plan, rtf, folder, domain_id=args.domain_id,
                                        timeout_s=args.timeout)
                            runs.append(r)
                            print(f"  {name}: " + (
                                f"{r['realised']} m/s ({100 * r['relative']:+.3f} %), faults "
                                f"{r['faults'] or 'none'}, periods {r['applied']}, "
                                f"{r['wall_s']:.1f} s" if r["ok"] and r["relative"] is not None
                                else f"FAILED: {r.get('error') or r.get('faults')}"),
                                flush=True)
                            if args.keep is None:
                                shutil.rmtree(folder, ignore_errors=True)
                    finally:
                        if hog is not None:
                            hog.kill()
                            hog.wait()
                    row = {"plan": Path(plan).name, "rtf": rtf, "busy": busy,
                           **summarise(runs), "load": uptime(), "detail": runs}
                    results.append(row)
                    print(f"{row['plan']} R {rtf:g} {'busy' if busy else 'idle'}: "
                          f"within 0.5 % {row['within_0.5%']}/{row['runs']}, with fault "
                          f"{row['with_fault']}, missing or late {row['missing_or_late']}, worst "
                          f"deviation " + ("-" if row["worst_deviation"] is None
                                           else f"{100 * row['worst_deviation']:.3f} %")
                          + f" | {row['load']}", flush=True)
    finally:
        if args.keep is None:
            shutil.rmtree(base, ignore_errors=True)
    print("\nplan | R | busy | within 0.5 % | fault | missing/late | worst | median wall")
    for r in results:
        print(f"{r['plan']} | {r['rtf']:g} | {'yes' if r['busy'] else 'no'} | "
              f"{r['within_0.5%']}/{r['runs']} | {r['with_fault']} | {r['missing_or_late']} | "
              + ("-" if r["worst_deviation"] is None else f"{100 * r['worst_deviation']:.3f} %")
              + f" | {r['median_wall_s']:.1f} s")
    print(f"load after: {uptime()}")
    if args.out is not None:
        args.out.write_text(json.dumps({"command": " ".join(sys.argv), "results": results},
                                       indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
