"""The actuator side's logic, free of rclpy: what ``sim_node`` and the leg's ``motor_bridge``
both run between the monitor's messages and the motors."""
from .timed_executor import ExecutionState, HeldProfile, ProfileError, TimedTorqueExecutor

__all__ = ["ExecutionState", "HeldProfile", "ProfileError", "TimedTorqueExecutor"]
