"""A cache of finished optimiser runs, keyed by everything that decides the result."""
from __future__ import annotations

import hashlib
import json
import os
import shutil
from pathlib import Path
from typing import Callable

import numpy as np

from .. import __version__
from .de_history import GenerationInfo
from .design import OptimizerSettings
from .errors import OptimizeOutputError, OptimizerSettingsError, PlanError
from .optimize_run import RunOutcome, run_optimize
from .params import RobotParams
from .plan import KickPlan, load_plan
from .recheck import RECHECK_AGREEMENT, RECHECK_TOP, TIGHT_ATOL, TIGHT_HMAX_S, TIGHT_RTOL
from .run_folder import PLAN_FILE, RESULT_FILE, write_run
from .simulate import (BATCH_ATOL, BATCH_METHOD, BATCH_RTOL, BATCH_TOLERANCES, DEFAULT_ATOL,
                       DEFAULT_HMAX_S, DEFAULT_RTOL)

__all__ = ["CACHE_FORMAT", "ResultCache", "cache_key"]

CACHE_FORMAT = 1


def cache_key(case: str, settings: OptimizerSettings, seed: int, params: RobotParams | None = None,
              *, recheck_top: int = RECHECK_TOP) -> str:
    """Hex digest of the inputs that decide a run's result (case, settings, seed, robot,
    simulator tolerances and the DE's integration method, re-check, code version). The worker count is not part of it: the
    result does not depend on it."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise OptimizerSettingsError(f"seed: a cached run needs a non-negative integer seed, got {seed!r}")
    doc = {"format": CACHE_FORMAT, "version": __version__, "case": case,
           "settings": {k: v for k, v in settings.to_mapping().items() if k != "name"},
           "seed": int(seed), "params": (params or RobotParams()).to_mapping(),
           "sim": [BATCH_RTOL, BATCH_ATOL, DEFAULT_RTOL, DEFAULT_ATOL, DEFAULT_HMAX_S, BATCH_METHOD]
           # the DE's kernel's own tolerances, when it is not the default one (so that the
           # keys of runs on the default kernel stay what they were)
           + ([list(BATCH_TOLERANCES[settings.kernel])] if settings.kernel != BATCH_METHOD else []),
           "recheck": [recheck_top, TIGHT_RTOL, TIGHT_ATOL, TIGHT_HMAX_S, RECHECK_AGREEMENT]}
    text = json.dumps(doc, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:20]


class ResultCache:
    """Finished runs on disk, ``ROOT/<cache_key>/{plan.yaml,history.csv,result.json}``.

    Only complete, uninterrupted runs are stored. For the optimiser node: ``get_or_run``
    returns the cached plan when the settings match, else runs and stores.
    """

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)

    def path(self, key: str) -> Path:
        return self.root / key

    def lookup(self, key: str) -> KickPlan | None:
        """The cached plan for ``key``, or None (missing or unreadable entries are misses)."""
        d = self.path(key)
        try:
            doc = json.loads((d / RESULT_FILE).read_text())
            if doc.get("interrupted") or doc.get("cache_key") != key:
                return None
            return load_plan(d / PLAN_FILE)
        except (OSError, ValueError, PlanError):  # missing or damaged: a miss, not a crash
            return None

    def store(self, key: str, outcome: RunOutcome) -> Path | None:
        """Store a finished run (interrupted runs are not stored). Returns its folder."""
        if outcome.result.interrupted:
            return None
        outcome.summary["cache_key"] = key
        d = self.path(key)
        tmp = self.root / f".{key}.{os.getpid()}.tmp"
        write_run(outcome, tmp)
        try:
            if d.exists():
                shutil.rmtree(d)
            tmp.replace(d)
        except OSError as exc:
            raise OptimizeOutputError(f"cache {self.root}: cannot store a run ({exc.strerror or exc})") from None
        return d

    def get_or_run(self, case: str, settings: OptimizerSettings, *, seed: int,
                   params: RobotParams | None = None, workers: int | None = None,
                   progress: Callable[[GenerationInfo], None] | None = None,
                   ) -> tuple[KickPlan, bool]:
        """(plan, hit): the cached plan if there is one, else a fresh run (stored)."""
        key = cache_key(case, settings, seed, params)
        plan = self.lookup(key)
        if plan is not None:
            return plan, True
        outcome = run_optimize(case, settings, seed=seed, workers=workers, params=params,
                               progress=progress)
        self.store(key, outcome)
        return outcome.plan, False
