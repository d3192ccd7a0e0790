grid:
  case:
  - impact
  - push
  alpha:
  - 0.03
  - 0.06
  - 0.12
  - 0.24
  - 0.48
  seed:
  - 1
  - 2
  - 3
  - 4
  - 5
fixed:
  preset: quick
  exact_budget: true
  t_f_max_s: 0.1
