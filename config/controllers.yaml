# ros2_control controllers of the leg (launch/hardware.launch.py), the same contract as
# sim_node and motor_bridge: the monitor publishes on /effort_controller/commands, the
# broadcasters publish /joint_states and /toe_force/wrench (frame wall).
# Note: JointGroupEffortController holds its last command forever (no timeout): the
# hardware interface must have its own command timeout (README, "Hardware").
controller_manager:
  ros__parameters:
    update_rate: 1000  # Hz
    joint_state_broadcaster:
      type: joint_state_broadcaster/JointStateBroadcaster
    effort_controller:
      type: effort_controllers/JointGroupEffortController
    toe_force:
      type: force_torque_sensor_broadcaster/ForceTorqueSensorBroadcaster

effort_controller:
  ros__parameters:
    joints: [ankle, knee, hip]

toe_force:
  ros__parameters:
    frame_id: wall
    interface_names:
      force:
        x: toe_force/force.x
        y: toe_force/force.y
        z: toe_force/force.z
