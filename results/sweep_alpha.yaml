# The budget-velocity curve: both cases, 5 budgets, 5 seeds (50 cells), quick preset at
# J == alpha exactly, t_f <= 0.1 s. Run: kick sweep results/sweep_alpha.yaml --out results/sweep_alpha
grid:
  case: [impact, push]
  alpha: [0.03, 0.06, 0.12, 0.24, 0.48]   # N^2 m^2 s
  seed: [1, 2, 3, 4, 5]
fixed:
  preset: quick
  exact_budget: true
  t_f_max_s: 0.1
