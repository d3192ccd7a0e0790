# The leg's motor drivers (MIT-mode CAN protocol: mini-cheetah drivers, CubeMars AK series).
# Read by motor_bridge (parameter motors_file) and by the emulated rig; format and the
# joint <-> motor maps: kick_ros/hardware/motors.py. Angles rad, rates rad/s, torques N m.
#
# The ranges are the driver's firmware constants (P_MAX, V_MAX, T_MAX): the protocol maps
# each field linearly over them, 16 bits for position, 12 for velocity and torque. They are
# chosen here to cover the paper's leg: the best Case 1 kick spins the ankle to 212 rad/s
# and turns it by -6.1 rad; its torques stay below 2.1 N m. (An AK80-6 reports +-76 rad/s
# and could not follow the foot; a lab sets its own drivers' constants here.)
bus:
  interface: socketcan      # python-can interface (socketcan on Linux; the emulated rig overrides it)
  channel: can0
  bitrate: 1000000
master_id: 0                # the drivers reply to this id (0 on the AK series)
motors:
  ankle:
    can_id: 1
    direction: 1            # +1: the motor's positive sense is the joint's
    gear_ratio: 1.0         # motor turns per joint turn (1: the driver reports the output shaft)
    zero_offset_rad: 0.0    # joint angle at which the motor reads 0
    p_max_rad: 12.5
    v_max_radps: 250.0
    t_max_nm: 12.0
    torque_limit_nm: 10.0   # the bridge clamps every command to this (joint torque)
  knee:
    can_id: 2
    direction: 1
    gear_ratio: 1.0
    zero_offset_rad: 0.0
    p_max_rad: 12.5
    v_max_radps: 250.0
    t_max_nm: 12.0
    torque_limit_nm: 10.0
  hip:
    can_id: 3
    direction: 1
    gear_ratio: 1.0
    zero_offset_rad: 0.0
    p_max_rad: 12.5
    v_max_radps: 250.0
    t_max_nm: 12.0
    torque_limit_nm: 10.0
