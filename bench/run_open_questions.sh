#!/usr/bin/env bash
# The optimiser runs behind the README's "The paper's open questions": Case 1 at three
# joint-force bounds and without, and both cases at three knee-bend bounds and without,
# quick preset (N = 40, L = 100, C = 0.5, J == alpha exactly), seeds given.
#   bench/run_open_questions.sh results/open_questions/runs 1 2 3
# Then: .venv/bin/python bench/open_questions.py table 'results/open_questions/runs/*'
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:?usage: run_open_questions.sh OUT_DIR SEED...}
shift
kick() { nice -n 19 .venv/bin/kick "$@"; }
for seed in "$@"; do
  kick optimize --case impact --preset quick --seed "$seed" --progress none --out "$out/impact_free_s$seed"
  for bound in 8000 5000 2000; do
    kick optimize --case impact --preset quick --seed "$seed" --progress none \
      --set joint_force_limit_n="$bound" --out "$out/impact_force${bound}_s$seed"
  done
  kick optimize --case push --preset quick --seed "$seed" --progress none --out "$out/push_free_s$seed"
  for case in impact push; do
    for knee in 0.5 1.0 1.5; do
      kick optimize --case "$case" --preset quick --seed "$seed" --progress none \
        --set knee_bend_min_rad="$knee" --out "$out/${case}_knee${knee}_s$seed"
    done
  done
done
