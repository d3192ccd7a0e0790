# An elastic toe that dissipates (issue 15, item 1): both cases with a Hunt-Crossley damping
# c = 0.25 s/m (restitution ~0.5 at the optimum's 2.8 m/s toe speed into the wall) at five
# stiffnesses, quick preset at J == alpha = 0.12 exactly, t_f <= 0.1 s, seeds 1-2.
# Run: kick sweep results/open_questions/sweep_damped_toe.yaml --out results/open_questions/sweep_damped_toe
grid:
  case: [impact, push]
  K: [1.0e4, 5.0e4, 1.7e5, 1.7e6, 1.7e7]  # N/m
  seed: [1, 2]
fixed:
  preset: quick
  exact_budget: true
  alpha: 0.12
  t_f_max_s: 0.1
  contact_damping_s_per_m: 0.25
