"""``kick simulate``: one kick from a plan file, its result as text or one JSON line."""
from __future__ import annotations

import argparse
import json
import math
from importlib import resources
from pathlib import Path

from ..core.errors import KickError

DEFAULT_PLAN = "default_plan.yaml"


def default_plan_path() -> Path:
    """The plan shipped with the package (the impact kick of the README)."""
    return Path(str(resources.files("kick_ros") / "data" / DEFAULT_PLAN))


def _positive_seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seconds, got {text!r}") from None
    if not (value > 0.0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"must be a positive number of seconds, got {text!r}")
    return value


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("simulate", help="simulate one kick from a plan file",
                       description="Simulate one kick: the toe starts on the wall at rest.")
    p.add_argument("plan", nargs="?", type=Path, default=None,
                   help=f"plan file, YAML or JSON (model.md format); default: the shipped {DEFAULT_PLAN}")
    p.add_argument("--json", action="store_true", help="print one JSON object on one line")
    p.add_argument("--horizon", type=_positive_seconds, default=0.2, metavar="S",
                   help="simulated time in s; a later take-off counts as none (default 0.2)")
    p.add_argument("--params", type=Path, default=None, metavar="FILE",
                   help="robot parameter file (config/robot.yaml format)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..core.params import load_params
    from ..core.plan import load_plan
    from ..core.simulate import simulate

    plan_path = args.plan or default_plan_path()
    plan = load_plan(plan_path)
    params = load_params(args.params)
    result = simulate(plan, params, horizon=args.horizon)
    if result.status != "ok":
        raise KickError(f"simulation failed: {result.status}")
    doc = result.to_json_dict()
    if args.json:
        print(json.dumps(doc, separators=(",", ":")))
        return 0
    print(f"plan              {plan_path}")
    print(f"J                 {result.J:.6g} N^2 m^2 s   (t_f = {plan.t_f:.6g} s, h = {plan.h})")
    if not result.takeoff:
        print(f"take-off          none within {result.horizon:g} s")
    else:
        print(f"take-off          t = {result.takeoff_time:.6f} s, "
              f"dG_y/dt = {result.takeoff_velocity:.6f} m/s")
        print(f"contact           {result.contact_start:.6f} s to {result.contact_end:.6f} s, "
              f"peak f_N = {result.peak_normal_force:.1f} N")
        print(f"G_y(0.2 s)        {result.G_y_at_0_2:.4f} m")
    print(f"dphi1/dt          max {result.max_dphi1:.3f}, min {result.min_dphi1:.3f} rad/s "
          f"(push case needs max < 0)")
    print(f"integrator        {result.n_steps} steps, {result.n_rejected} rejected, "
          f"{result.n_events} events")
    return 0
