grid:
  case:
  - impact
  - push
  K:
  - 1.0e4
  - 5.0e4
  - 1.7e5
  - 1.7e6
  - 1.7e7
  seed:
  - 1
  - 2
fixed:
  preset: quick
  exact_budget: true
  alpha: 0.12
  t_f_max_s: 0.1
  contact_damping_s_per_m: 0.25
