"""kick_ros: impact kicks of a four-link leg (science core in :mod:`kick_ros.core`)."""

__version__ = "0.1.0"
