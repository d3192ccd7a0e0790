# Repeated hits at paper size (issue 15, item 4): Case 1 judged after its last contact within
# 0.3 s (last_contact), paper preset (N = L = 200) with C = 0.5 at J == alpha = 0.12 exactly,
# t_f <= 0.1 s, seeds 1-3: the settings of the single-hit runs in results/best/impact_J0.12
# (bench/run_best.sh), so the two compare at equal J, preset and seeds.
# Run: kick sweep results/open_questions/sweep_repeated_paper.yaml --out results/open_questions/sweep_repeated_paper
grid:
  case: [impact]
  seed: [1, 2, 3]
fixed:
  preset: paper
  exact_budget: true
  crossover_rate: 0.5
  alpha: 0.12
  t_f_max_s: 0.1
  last_contact: true
  horizon_s: 0.3
