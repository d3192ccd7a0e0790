# Optimiser presets (shared/paper section III; shared/design/model.md). ROS 2 parameter-file
# form: nested keys become dotted parameter names (presets.paper.population_size, ...).
# kick_ros.core.design.PRESETS holds the same values in code; test/test_de.py checks they agree.
# A preset lists every setting; kick_ros.core.design.load_presets fills an omitted key with
# the paper value. Units: coefficients N m, times s, angles rad, alpha and eps N^2 m^2 s.
optimizer:
  ros__parameters:
    preset: quick                  # used when none is asked for
    presets:
      paper:                       # the paper's settings (section IV.A)
        population_size: 200       # N
        generations: 200           # L
        harmonics: 10              # h: design vector has 3 h + 4 = 34 elements
        scale_factor: 0.6          # F in (15)
        crossover_rate: 0.9        # C in (16)
        coef_range_nm: [-2.5, 2.5] # [a_min, a_max]: initial draw of the coefficients only
        t_f_range_s: [0.02, 0.1]   # not in the paper; model.md: upper bound near 0.1 s
        phi0_low_rad: [0.0, -1.5707963267948966, 0.0]   # bound (19)
        phi0_high_rad: [1.5707963267948966, 0.0, 1.5707963267948966]
        horizon_s: 0.2             # take-off after this counts as none
        alpha: 0.12                # torque budget
        eps: 0.012                 # final tolerance: beta(L) = eps
        rho: 10.0                  # beta(1) = rho eps
        exact_budget: false        # true: rescale every individual to J == alpha
        bound_coefficients: false  # true: coef_range_nm is a hard bound (half-way rule)
        distinct_from_target: false  # true: also r1, r2 != k
      quick:                       # demos and tests (docs/optimizer.md): Case 1 >= 1.2 m/s on 47
        population_size: 40        # of 48 seeds, median 1.484 m/s at J == alpha; 4,040 kicks,
        generations: 100           # 1-3 s on 2 cores
        harmonics: 10
        scale_factor: 0.6
        crossover_rate: 0.5        # C = 0.9 at this size: 0.62 to 1.49 m/s (5 of 8 seeds >= 1.2)
        coef_range_nm: [-2.5, 2.5]
        t_f_range_s: [0.02, 0.1]
        phi0_low_rad: [0.0, -1.5707963267948966, 0.0]
        phi0_high_rad: [1.5707963267948966, 0.0, 1.5707963267948966]
        horizon_s: 0.2
        alpha: 0.12
        eps: 0.012
        rho: 10.0
        exact_budget: true         # J == alpha: the tolerance scheme at this size reaches 0.25 m/s
        bound_coefficients: false
        distinct_from_target: false
