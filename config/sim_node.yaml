# Parameters of the simulated leg (ros2 run kick_ros sim_node --ros-args --params-file config/sim_node.yaml).
# All are read-only: change them by restarting the node. docs/nodes.md describes each one.
# test/test_sim_node.py checks these values equal the node's defaults.
sim_node:
  ros__parameters:
    autostart: true                    # configure + activate on start
    publish_rate_hz: 1000.0            # integration period and rate of /clock, /joint_states, /toe_force/wrench (Hz of sim time)
    real_time_factor: 1.0              # sim s per wall s; 0 = lockstep (each period waits for its command)
    lockstep_timeout_s: 0.1            # at RTF 0: longest wall wait for a command before running free
    command_timeout_s: 0.05            # held non-zero torque drops to zero after this long without a command (s of wall time; 0 = never)
    heartbeat_timeout_s: 0.2           # timed plan cancelled (zero torque) after this long without a monitor heartbeat (s of wall time; 0 = never)
    hold_until_command: true           # sim time stays 0 (leg at rest) until the first non-zero command
    initial_phi_rad: [1.2, -0.6, 0.6]  # absolute initial angles phi_1..3 until /kick/plan gives point 0
    stop_time_s: 0.0                   # stop at this sim time (0 = never)
    idle_publish_rate_hz: 20.0         # republish the state while held/paused/stopped (Hz of wall time)
    marker_rate_hz: 50.0               # /sim_node/markers per second of sim time (0 = off)
    diagnostics_rate_hz: 2.0           # /diagnostics (Hz of wall time)
    allowed_commanders: [monitor]      # nodes allowed on /effort_controller/commands
    foreign_command_policy: report     # report | reject (ignore every command while a foreign publisher is seen)
    publisher_check_period_s: 0.5      # how often to look for foreign publishers (s of wall time)
    robot_file: ""                     # robot YAML (config/robot.yaml format); empty = the paper's leg
