"""The actuator side's logic, free of rclpy: what ``sim_node`` and the leg's ``motor_bridge``
both run between the monitor's messages and the motors."""
from .command_timeout import CommandTimeout
from .effort_command import EffortCheck, check_effort_command
from .timed_executor import ExecutionState, HeldProfile, ProfileError, TimedTorqueExecutor

__all__ = ["CommandTimeout", "EffortCheck", "ExecutionState", "HeldProfile", "ProfileError",
           "TimedTorqueExecutor", "check_effort_command"]
