grid:
  case:
  - impact
  - push
  K:
  - 1.0e4
  - 2.0e4
  - 5.0e4
  - 1.0e5
  seed:
  - 1
  - 2
  - 3
fixed:
  preset: quick
  exact_budget: true
  alpha: 0.12
  t_f_max_s: 0.1
