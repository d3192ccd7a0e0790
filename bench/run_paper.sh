#!/bin/sh
# Paper-preset reproduction: kick optimize on Case 1 and Case 2 over seeds, one run at a time
# (each run uses both cores). Usage: bench/run_paper.sh [OUT_ROOT] [SEEDS...]
# Writes OUT_ROOT/case1/seedS/{plan.yaml,history.csv,result.json,log.txt}, same for case2.
set -u
cd "$(dirname "$0")/.."
OUT=${1:-results/paper}
shift 2>/dev/null || true
SEEDS=${*:-1 2 3 4 5 6 7 8 9 10}
KICK=${KICK:-.venv/bin/kick}
for pair in "case1 impact" "case2 push"; do
  set -- $pair
  for s in $SEEDS; do
    d="$OUT/$1/seed$s"
    mkdir -p "$d"
    start=$(date +%s.%N)
    $KICK optimize --case "$2" --preset paper --seed "$s" --workers 2 --out "$d" --progress lines > "$d/log.txt" 2>&1
    rc=$?
    end=$(date +%s.%N)
    echo "$1 seed $s rc $rc process_wall_s $(echo "$end - $start" | bc)" | tee -a "$OUT/runs.log"
  done
done
