# The leg and the wall (shared/design/model.md); every node reads these.
# The same values are the defaults of kick_ros.core.params.RobotParams;
# test/test_params.py checks the two agree.
/**:
  ros__parameters:
    robot:
      lengths_m: [0.07, 0.30, 0.30, 0.20]     # foot, lower leg, thigh, torso
      masses_kg: [0.40, 1.58, 1.58, 1.42]
      # Centre of gravity distance from O_i and inertia about it; empty = uniform bar
      # (s_i = l_i / 2, I_i = m_i l_i^2 / 12).
      com_offsets_m: []
      inertias_kg_m2: []
      contact_stiffness_n_per_m: 17000000.0     # K in (9), 1.7e7
      friction_coefficient: 0.1                 # mu in (10)
