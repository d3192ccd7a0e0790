"""The optimiser node's logic, free of rclpy: the torque stream it sends one command per
control period on the node clock."""
from .torque_stream import StreamState, TorqueStream

__all__ = ["StreamState", "TorqueStream"]
