#!/bin/sh
# The measured scaling of kick sweep and of one run's population on Dask (docs/optimizer.md,
# "Scaling"), one command: every sub-command of bench/sweep_scaling.py with its JSON, then the
# model from them. Usage: bench/run_sweep_scaling.sh [OUT_DIR] (default results/sweep_scaling).
# Timings: run it on a quiet machine, not niced; `uptime` is printed before and after each step.
# SEEDS=40 CASES=impact (the 40-cell sweep), PRESET=paper; SMOKE=1 shrinks every run to a few
# seconds to check the commands (the figures are then meaningless).
set -eu
cd "$(dirname "$0")/.."
OUT=${1:-results/sweep_scaling}
PY=${PY:-.venv/bin/python}
SEEDS=${SEEDS:-40}
CASES=${CASES:-impact}
PRESET=${PRESET:-paper}
mkdir -p "$OUT"
if [ "${SMOKE:-0}" = 1 ]; then
  printf 'grid:\n  case: [impact]\n  seed: [1, 2, 3, 4]\nfixed:\n  preset: quick\n  exact_budget: true\n  generations: 2\n' > "$OUT/smoke_spec.yaml"
  SWEEP="--spec $OUT/smoke_spec.yaml"; GEN="--generations 3"; PRESET=quick; TASKS=20
else
  SWEEP="--seeds $SEEDS --cases $CASES"; GEN=""; TASKS=200
fi
step() { echo "== $* (uptime: $(uptime))"; "$@"; echo "   (uptime after: $(uptime))"; }
step $PY bench/sweep_scaling.py --out "$OUT/overhead.json" overhead --workers 2 --tasks $TASKS
step $PY bench/sweep_scaling.py --out "$OUT/sweep.json" sweep $SWEEP --workers 1 2
step $PY bench/sweep_scaling.py --out "$OUT/population.json" population --preset $PRESET --case impact --seed 1 --workers 2 $GEN
step $PY bench/sweep_scaling.py --out "$OUT/population_exact.json" population --preset $PRESET --case impact --seed 1 --workers 2 --exact-budget $GEN
step $PY bench/sweep_scaling.py --out "$OUT/cli.json" cli --preset $PRESET --case impact --seed 1 --workers 2 $GEN
step $PY bench/sweep_scaling.py --out "$OUT/cli_exact.json" cli --preset $PRESET --case impact --seed 1 --workers 2 --exact-budget $GEN
step $PY bench/sweep_scaling.py --out "$OUT/model.json" model --overhead "$OUT/overhead.json" --sweep "$OUT/sweep.json" --population "$OUT/population_exact.json"
