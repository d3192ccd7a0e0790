# Parameters of the optimiser node (ros2 run kick_ros optimizer --ros-args --params-file config/optimizer_node.yaml).
# The DE presets themselves are in config/optimizer.yaml (presets_file; that file may also be
# passed as a params file: its presets.<name>.<setting> entries override the presets).
# test/test_optimizer_node.py checks these values equal the node's defaults.
optimizer:
  ros__parameters:
    case: impact                 # impact (Case 1) or push (Case 2)
    preset: quick                # optimiser preset: quick or paper
    presets_file: ""             # empty = the package's config/optimizer.yaml
    seed: 1                      # DE seed
    workers: 0                   # simulator threads (0 = all cores)
    plan_file: ""                # run this plan instead of optimising
    use_cache: true              # reuse a finished run with the same settings
    cache_dir: ""                # empty = $XDG_CACHE_HOME/kick_ros/optimizer
    output_file: ""              # also write the plan here
    control_rate_hz: 1000.0      # torque commands per second (node clock: sim time in simulation)
    plan_rate_hz: 1000.0         # points per second of /kick/plan
    execution: stream            # stream (one request per period) | timed (the plan in advance, executed by the actuators' clock)
    arm_monitor: true            # call /monitor/arm (false: wait for the monitor's diagnostics to say ARMED)
    arm_retry_period_s: 0.2      # between arm attempts while refused (s of wall time)
    arm_timeout_s: 60.0          # give up arming after this (s of wall time)
    stream_tail_s: 0.01          # zeros after the plan's torque, before disarming
    stream_duration_s: 0.0       # whole stream length from arming (0 = t_f + stream_tail_s)
    disarm_when_done: true       # call /monitor/disarm at the end of the stream
    diagnostics_rate_hz: 1.0     # /diagnostics (Hz of wall time)
    robot_file: ""               # robot YAML (config/robot.yaml format); empty = the paper's leg
    use_sim_time: true           # simulation: sim_node is the clock
