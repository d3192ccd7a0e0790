grid:
  case:
  - impact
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
  last_contact: true
  horizon_s: 0.3
