"""Opening the CAN buses of a :class:`~kick_ros.hardware.motors.HardwareConfig`.

On the leg: ``socketcan`` (``can0``...), or any python-can interface. Between processes
without hardware: python-can's ``udp_multicast`` interface (UDP multicast on the
loopback, python-can >= 4; its ``virtual`` interface only connects buses inside one
process). A multicast bus delivers every frame to every bus on the group and port,
including the sender's own frames, so readers must drop their own (the bridge and the rig
tell them by id) and each run needs a port of its own.
"""
from __future__ import annotations

from typing import Any

from .motors import BusConfig, HardwareConfig

__all__ = ["DEFAULT_MULTICAST_GROUP", "open_bus", "open_buses"]

#: python-can's default IPv4 group of the udp_multicast interface.
DEFAULT_MULTICAST_GROUP = "239.74.163.2"


def open_bus(bus: BusConfig, *, port: int = 0) -> Any:
    """A ``can.Bus`` for ``bus`` (``port``: the udp_multicast port, 0 = its default)."""
    import can

    kwargs: dict[str, Any] = {"interface": bus.interface, "channel": bus.channel}
    if bus.interface == "udp_multicast":
        if port:
            kwargs["port"] = int(port)
    elif bus.interface != "virtual" and bus.bitrate:
        kwargs["bitrate"] = bus.bitrate
    return can.Bus(**kwargs)


def open_buses(config: HardwareConfig, *, port: int = 0) -> dict[tuple[str, str], Any]:
    """One open bus per distinct (interface, channel) of the motors and the default bus."""
    out: dict[tuple[str, str], Any] = {}
    try:
        for bus in [config.bus, *(m.bus for m in config.motors)]:
            if bus.key() not in out:
                out[bus.key()] = open_bus(bus, port=port)
    except BaseException:
        for b in out.values():
            b.shutdown()
        raise
    return out
