"""Which Fast DDS transport the kick_ros executables use, and why not shared memory.

Fast DDS's shared-memory transport checks a peer's port when it opens it and waits up to
its health-check timeout (1 s) when the peer does not answer -- a peer that was SIGKILLed.
Measured here (bench/crash_trials.py, docs/reliability.md, 60 kills each way): on shared
memory the monitor's zeros reached the actuators 1.0-3.0 s late (once blocked in the monitor
itself) and the simulator's own command timeout fired 1.1 s late, in 4 trials, and 20
attempts had a new optimiser's first command over 1 s late; over UDP alone, none. So every
kick_ros entry point (:func:`kick_ros.nodes.process.start_ros`) asks Fast DDS for UDPv4 only
(``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``) unless the transports are configured already.

Jazzy's rmw_fastrtps installs shared memory + UDP itself at
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and ignores that variable (and XML profiles);
there :func:`prefer_udp` can only warn. UDP only needs the SUBNET range (ROS 2's default)
and a domain id of its own.
"""
from __future__ import annotations

import os
from typing import MutableMapping

__all__ = ["UDP_ONLY", "prefer_udp"]

#: The value of ``FASTDDS_BUILTIN_TRANSPORTS`` set here.
UDP_ONLY = "UDPv4"
_FASTDDS_RMWS = ("rmw_fastrtps_cpp", "rmw_fastrtps_dynamic_cpp")
#: Variables by which a user has chosen Fast DDS transports already.
_USER_CHOICE = ("FASTDDS_BUILTIN_TRANSPORTS", "FASTRTPS_DEFAULT_PROFILES_FILE",
                "FASTDDS_DEFAULT_PROFILES_FILE", "RMW_FASTRTPS_USE_QOS_FROM_XML")


def prefer_udp(environ: MutableMapping[str, str] | None = None) -> str | None:
    """Ask Fast DDS for UDPv4 only in ``environ`` (default ``os.environ``), before
    ``rclpy.init``; returns a one-line warning when shared memory stays in use, else None.

    Nothing changes under another RMW implementation or when the user configured the
    transports (any of ``FASTDDS_BUILTIN_TRANSPORTS``, a profiles file, QoS from XML).
    """
    env = os.environ if environ is None else environ
    if env.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp") not in _FASTDDS_RMWS:
        return None
    if any(env.get(name) for name in _USER_CHOICE):
        return None
    env["FASTDDS_BUILTIN_TRANSPORTS"] = UDP_ONLY
    if env.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "").upper() == "LOCALHOST":
        return ("ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST: rmw_fastrtps uses shared memory, "
                "and a peer killed mid-run can stall this node's publishing for up to 1 s; "
                "on the leg use the SUBNET range (UDP only): docs/reliability.md")
    return None
