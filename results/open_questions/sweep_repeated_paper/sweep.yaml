grid:
  case:
  - impact
  seed:
  - 1
  - 2
  - 3
fixed:
  preset: paper
  exact_budget: true
  crossover_rate: 0.5
  alpha: 0.12
  t_f_max_s: 0.1
  last_contact: true
  horizon_s: 0.3
