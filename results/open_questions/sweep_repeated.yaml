# Repeated hits (issue 15, item 4): Case 1 judged after its last contact within 0.3 s
# (last_contact), quick preset at J == alpha = 0.12 exactly, t_f <= 0.1 s, seeds 1-5.
# The single-hit reference at the same settings: the alpha = 0.12 cells of results/sweep_alpha.
# Run: kick sweep results/open_questions/sweep_repeated.yaml --out results/open_questions/sweep_repeated
grid:
  case: [impact]
  seed: [1, 2, 3, 4, 5]
fixed:
  preset: quick
  exact_budget: true
  alpha: 0.12
  t_f_max_s: 0.1
  last_contact: true
  horizon_s: 0.3
