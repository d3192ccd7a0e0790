"""The leg's motor drivers: the MIT-mode CAN protocol, the motor description
(config/motors.yaml) and the emulated rig (no rclpy here; the ROS side is
:mod:`kick_ros.nodes.motor_bridge`)."""
