#!/bin/sh
# "Better than the paper": the DE with the budget met exactly (J == alpha) and C = 0.5 at the
# paper's size (N = L = 200, 40,200 simulations), at alpha = 0.12 (the paper's budget) and at
# alpha = 0.132 = alpha + eps (the most the paper's tolerance lets J reach at the end).
# Usage: bench/run_best.sh [OUT_ROOT] [SEEDS...]; one run at a time (each uses both cores).
set -u
cd "$(dirname "$0")/.."
OUT=${1:-results/best}
shift 2>/dev/null || true
SEEDS=${*:-1 2 3 4 5}
KICK=${KICK:-.venv/bin/kick}
for case in impact push; do
  for alpha in 0.12 0.132; do
    for s in $SEEDS; do
      d="$OUT/${case}_J$alpha/seed$s"
      mkdir -p "$d"
      start=$(date +%s.%N)
      $KICK optimize --case "$case" --preset paper --exact-budget --set crossover_rate=0.5 \
        --set alpha=$alpha --seed "$s" --workers 2 --out "$d" --progress lines > "$d/log.txt" 2>&1
      rc=$?
      end=$(date +%s.%N)
      echo "${case}_J$alpha seed $s rc $rc process_wall_s $(echo "$end - $start" | bc) load $(cut -d' ' -f1 /proc/loadavg)" | tee -a "$OUT/runs.log"
    done
  done
done
