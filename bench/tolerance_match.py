#!/usr/bin/env python3
"""Which rtol of the 8(5,3) kernel is as accurate as the 5(4) kernel at its DE rtol 1e-8:
the check behind ``BATCH_TOLERANCES`` in kick_ros/core/simulate.py.

For each population of bench/bench_kernel.py (``random``: ``--n`` DE-like kicks; ``push``,
``impact``, ``push-run``: all the recorded DE trials of bench/data, or ``--n`` of them), the
take-off velocity of every row by the 5(4) kernel at rtol 1e-8 and by the 8(5,3) kernel at each
``--rtols``, against the 8(5,3) kernel at rtol 1e-12 (atol 1e-14, hmax 0.1 ms); prints the
relative errors' median, 90th and 99th percentiles and largest, and for each rtol whether every
one of them is at most the 5(4) kernel's (rows without a take-off in either are left out).

    .venv/bin/python bench/tolerance_match.py [--rtols 1e-8,2e-8,3e-8] [--n 0] [--workers 2]
        [--populations random,push,impact,push-run] [--out FILE.json]

Seeded and deterministic: the same rows and the same figures on every run.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from bench_kernel import H, POPULATIONS  # noqa: E402
from kick_ros.core.simulate import evaluate_batch  # noqa: E402

QUANTILES = (50, 90, 99, 100)


def rows(name: str, n: int) -> np.ndarray:
    """``n`` rows of population ``name`` (seed 1); n = 0: every recorded trial, 200 random kicks."""
    make, _, _ = POPULATIONS[name]
    return np.ascontiguousarray(make(n or (200 if name == "random" else sys.maxsize), 1))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rtols", default="1e-8,2e-8,3e-8",
                    help="the 8(5,3) kernel's tolerances, comma separated")
    ap.add_argument("--n", type=int, default=0,
                    help="rows per population (0: all recorded, 200 random kicks)")
    ap.add_argument("--populations", default=",".join(POPULATIONS))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, help="write the figures as JSON")
    args = ap.parse_args()
    try:
        rtols = [float(v) for v in args.rtols.split(",") if v]
    except ValueError:
        print(f"tolerance_match: --rtols: expected numbers, got {args.rtols!r}", file=sys.stderr)
        return 2
    pops = [p for p in args.populations.split(",") if p]
    if not pops or not set(pops) <= set(POPULATIONS) or not rtols or min(rtols) <= 0.0 \
            or args.n < 0 or args.workers < 1:
        print("tolerance_match: --populations from " + ",".join(POPULATIONS) + ", --rtols > 0, "
              "--n >= 0, --workers >= 1", file=sys.stderr)
        return 2
    out: dict[str, dict] = {}
    for name in pops:
        X = rows(name, args.n)
        _, horizon, stop = POPULATIONS[name]

        def v(**kw) -> np.ndarray:
            r = evaluate_batch(X, h=H, horizon=horizon, workers=args.workers,
                               stop_when_dphi1_positive=stop, **kw)
            return np.where(r.takeoff, r.takeoff_velocity, np.nan)
        ref = v(method="dop853", rtol=1e-12, atol=1e-14, hmax=1e-4)
        errs = {"5(4)@1e-8": np.abs(v(method="dopri5", rtol=1e-8, atol=1e-10) - ref) / np.abs(ref)}
        for rt in rtols:
            errs[f"8(5,3)@{rt:g}"] = (np.abs(v(method="dop853", rtol=rt, atol=rt * 1e-2) - ref)
                                      / np.abs(ref))
        ok = np.logical_and.reduce([np.isfinite(e) for e in errs.values()])
        q = {k: [float(x) for x in np.percentile(e[ok], QUANTILES)] for k, e in errs.items()}
        base = q["5(4)@1e-8"]
        print(f"{name}: {X.shape[0]} rows, {int(ok.sum())} with a take-off in all; relative "
              f"take-off velocity error against the 8(5,3) kernel at rtol 1e-12, median / p90 / "
              f"p99 / max:")
        for k, vals in q.items():
            verdict = "" if k == "5(4)@1e-8" else (
                "  as accurate as 5(4)@1e-8" if all(a <= b for a, b in zip(vals, base))
                else "  LESS accurate than 5(4)@1e-8 at p" + ",".join(
                    str(p) for p, a, b in zip(QUANTILES, vals, base) if a > b))
            print(f"  {k:>14}: " + " / ".join(f"{x:.2e}" for x in vals) + verdict)
        out[name] = {"rows": int(X.shape[0]), "compared": int(ok.sum()), "quantiles": QUANTILES,
                     "errors": q}
    if args.out:
        args.out.write_text(json.dumps(out, indent=1))
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
