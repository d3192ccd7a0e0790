# An elastic toe (issue 15, item 1): the contact's stiffness K below the stiffest walls of
# results/sweep_K.yaml (1.7e5-1.7e8 N/m, 5 seeds), both cases, quick preset at J == alpha =
# 0.12 exactly, t_f <= 0.1 s, seeds 1-3.
# Run: kick sweep results/open_questions/sweep_soft_toe.yaml --out results/open_questions/sweep_soft_toe
grid:
  case: [impact, push]
  K: [1.0e4, 2.0e4, 5.0e4, 1.0e5]         # N/m
  seed: [1, 2, 3]
fixed:
  preset: quick
  exact_budget: true
  alpha: 0.12
  t_f_max_s: 0.1
