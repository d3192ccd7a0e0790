# The wall's stiffness: both cases, 4 stiffnesses, 5 seeds (40 cells), quick preset at
# J == alpha = 0.12 exactly, t_f <= 0.1 s. Run: kick sweep results/sweep_K.yaml --out results/sweep_K
grid:
  case: [impact, push]
  K: [1.7e5, 1.7e6, 1.7e7, 1.7e8]          # N/m
  seed: [1, 2, 3, 4, 5]
fixed:
  preset: quick
  exact_budget: true
  alpha: 0.12
  t_f_max_s: 0.1
