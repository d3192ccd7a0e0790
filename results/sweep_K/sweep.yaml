grid:
  case:
  - impact
  - push
  K:
  - 1.7e5
  - 1.7e6
  - 1.7e7
  - 1.7e8
  seed:
  - 1
  - 2
  - 3
  - 4
  - 5
fixed:
  preset: quick
  exact_budget: true
  alpha: 0.12
  t_f_max_s: 0.1
