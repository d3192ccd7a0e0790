"""The simulator node's logic, free of rclpy: when ``sim_node`` steps the leg (hold,
lockstep, real-time pacing, pause, stop). The stepping itself is the science core's
:class:`kick_ros.core.simulate.LegStepper`."""
from .schedule import SimMode, SimSchedule

__all__ = ["SimMode", "SimSchedule"]
