"""An optimiser run's folder: ``plan.yaml`` (written first: the one file that must
exist), ``history.csv`` (the DE's convergence) and ``result.json`` (the run's summary)."""
from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

from .de_history import write_history_csv
from .errors import OptimizeOutputError
from .plan import save_plan

if TYPE_CHECKING:
    from .optimize_run import RunOutcome

__all__ = ["PLAN_FILE", "HISTORY_FILE", "RESULT_FILE", "write_run"]

PLAN_FILE = "plan.yaml"
HISTORY_FILE = "history.csv"
RESULT_FILE = "result.json"


def write_run(outcome: "RunOutcome", out_dir: str | Path) -> dict[str, Path]:
    """Write DIR/plan.yaml (first: the one file that must exist), history.csv, result.json."""
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
        paths = {"plan": save_plan(outcome.plan, out / PLAN_FILE),
                 "history": write_history_csv(out / HISTORY_FILE, outcome.result.history)}
        res = out / RESULT_FILE
        tmp = res.with_name(res.name + ".tmp")
        tmp.write_text(json.dumps(outcome.summary, indent=2, allow_nan=False) + "\n")
        tmp.replace(res)
        paths["result"] = res
    except OSError as exc:
        raise OptimizeOutputError(f"--out {out}: cannot write the run's files "
                                  f"({exc.strerror or exc})") from None
    outcome.paths = paths
    return paths
