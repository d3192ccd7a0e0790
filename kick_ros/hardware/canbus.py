"""Opening the CAN buses of a :class:`~kick_ros.hardware.motors.HardwareConfig`.

On the leg: ``socketcan`` (``can0``...), or any python-can interface. Between processes
without hardware (the emulated rig): :mod:`kick_ros.hardware.loopback_bus`
(``kick_loopback``, UDP datagrams on the loopback, a directory per bus), or python-can's
``udp_multicast`` interface (python-can's ``virtual`` interface only connects buses inside
one process). A multicast bus delivers every frame to every bus on the group and port,
including the sender's own frames, so readers must drop their own (the bridge and the rig
tell them by id) and each run needs a port of its own. Its socket's receive buffer is
raised to :data:`MULTICAST_RCVBUF` (the kernel caps it at ``net.core.rmem_max``): with the
default ~200 kB a reader that the scheduler keeps off the CPU for ~50 ms (a loaded
machine) loses frames, and a lost reply looks like a silent motor.
"""
from __future__ import annotations

from typing import Any

from .motors import BusConfig, HardwareConfig

__all__ = ["DEFAULT_MULTICAST_GROUP", "LOOPBACK_INTERFACE", "MULTICAST_RCVBUF", "open_bus", "open_buses"]

#: The python-can interface name of :class:`kick_ros.hardware.loopback_bus.LoopbackBus`.
LOOPBACK_INTERFACE = "kick_loopback"
#: python-can's default IPv4 group of the udp_multicast interface.
DEFAULT_MULTICAST_GROUP = "239.74.163.2"
#: Receive buffer asked for on a udp_multicast socket, bytes.
MULTICAST_RCVBUF = 4 * 1024 * 1024


def open_bus(bus: BusConfig, *, port: int = 0) -> Any:
    """A ``can.Bus`` for ``bus`` (``port``: the udp_multicast port, 0 = its default)."""
    import can

    if bus.interface == LOOPBACK_INTERFACE:  # ours, whether or not its entry point is installed
        from .loopback_bus import LoopbackBus

        return LoopbackBus(bus.channel)
    kwargs: dict[str, Any] = {"interface": bus.interface, "channel": bus.channel}
    if bus.interface == "udp_multicast":
        if port:
            kwargs["port"] = int(port)
    elif bus.interface != "virtual" and bus.bitrate:
        kwargs["bitrate"] = bus.bitrate
    opened = can.Bus(**kwargs)
    sock = getattr(getattr(opened, "_multicast", None), "_socket", None)
    if sock is not None:  # python-can's private attribute: best effort, else its default
        import socket

        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, MULTICAST_RCVBUF)
    return opened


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
