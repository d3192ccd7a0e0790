#!/usr/bin/env python3
"""What the wall spring's ring costs the 8(5,3) kernel: steps of the same Case 2 DE trials with
the paper's wall stiffness K and with K softened by factors of 10.

The ring's frequency goes with sqrt(K): 650 Hz at K = 1.7e7 N/m, 205 Hz at K / 10, 65 Hz at
K / 100. The steps left at a soft wall are what the torque plan (10 harmonics over t_f) and
the leg's motion need; the difference is the ring's share, the most a method that stepped
over the ring exactly could save. The pushes change a little with K (a softer wall is another
model), so this bounds the saving, it is not a benchmark of such a method.

    .venv/bin/python bench/ring_cost.py [--n 100] [--factors 1,10,100,1000]
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from bench_kernel import H, push_population  # noqa: E402

from kick_ros.core.params import RobotParams  # noqa: E402
from kick_ros.core.simulate import evaluate_batch  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=100, help="Case 2 DE trials (bench/data/push_trials.npz)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--factors", default="1,10,100,1000", help="K divided by each of these")
    args = ap.parse_args()
    try:
        factors = [float(f) for f in args.factors.split(",") if f]
    except ValueError:
        print(f"ring_cost: --factors: expected numbers separated by commas, got {args.factors!r}",
              file=sys.stderr)
        return 2
    if args.n < 1 or not factors or any(f <= 0.0 for f in factors):
        print("ring_cost: --n must be >= 1 and every factor > 0", file=sys.stderr)
        return 2
    X = push_population(args.n, args.seed)
    base = RobotParams()
    print(f"{X.shape[0]} Case 2 DE trials, 8(5,3) kernel, rtol 1e-8, early stop at dphi1/dt > 0")
    print("| K (N/m) | ring (Hz, m_eff 1 kg) | steps median | take-offs | take-off time median (s) |")
    print("|---:|---:|---:|---:|---:|")
    for f in factors:
        k = base.contact_stiffness_n_per_m / f
        p = dataclasses.replace(base, contact_stiffness_n_per_m=k)
        r = evaluate_batch(X, h=H, params=p, horizon=0.2, workers=1, method="dop853",
                           stop_when_dphi1_positive=True)
        t_to = np.nanmedian(r.takeoff_time) if r.takeoff.any() else float("nan")
        print(f"| {k:.3g} | {np.sqrt(k) / (2 * np.pi):.0f} | {np.median(r.n_steps):.1f} | "
              f"{int(r.takeoff.sum())} | {t_to:.4f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
