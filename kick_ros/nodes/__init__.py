"""The ROS 2 nodes of kick_ros (rclpy): thin adapters over the core and the safety logic.

``common`` holds the helpers every node uses (parameters, QoS, diagnostics, ``main()``).
"""
