# Parameters of the safety monitor (ros2 run kick_ros monitor --ros-args --params-file config/monitor.yaml).
# All are read-only: change them by restarting the node. Units in the names.
monitor:
  ros__parameters:
    autostart: true                      # configure + activate on start
    alpha_n2m2s: 0.12                    # torque budget alpha, int sum tau^2 dt (N^2 m^2 s)
    budget_tolerance: 0.1                # plan and stream may use alpha * (1 + 0.1) = 0.132
    torque_limit_nm: [10.0, 10.0, 10.0]  # per-joint |tau| limit, ankle, knee, hip (N m)
    watchdog_timeout_s: 0.010            # longest gap between valid commands while armed (steady clock)
    arm_timeout_s: 1.0                   # first command must come this soon after arming
    check_period_s: 0.001                # watchdog/budget check period = one control period
    posture_tolerance_rad: 0.05          # measured vs plan point 0, per joint
    joint_state_max_age_s: 1.0           # posture check needs a joint state this recent
    diagnostics_rate_hz: 10.0
    budget_clock: ros                    # ros (sim time under use_sim_time) or steady
    actuator_timeout_s: 0.05             # the actuators' own command timeout (sim_node command_timeout_s)
    hold_time_scale: 1.0                 # budget-clock s per steady s at most (the sim's real-time factor); 0 = lockstep
    feedback_timeout_s: 0.5              # timed plan: longest gap between joint states (steady clock)
    heartbeat_period_s: 0.005            # /kick/monitor_heartbeat while armed (steady clock)
    thread_priority: 50                  # SCHED_FIFO priority of the request intake thread; 0 = normal
    use_sim_time: false                  # true in simulation (sim_node publishes /clock)
