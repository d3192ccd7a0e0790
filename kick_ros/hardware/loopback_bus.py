"""A python-can bus between processes on one machine: UDP datagrams on the loopback.

The emulated rig and the motor bridge run in separate processes, so python-can's
``virtual`` interface (one process) does not join them. Its ``udp_multicast`` interface
does, but it delivers every frame to every socket on the group, the sender's own included,
and packs each one with msgpack: at 1 kHz the rig and the bridge each spend most of a core
on 8 frames a period, two thirds of them their own echoes. This bus sends each frame once
to each other bus on the same channel, packed in 22 bytes, so a frame costs one
``sendto`` per peer and one ``recvfrom``.

The channel is a directory (one per run; created if missing). Every bus binds a UDP
socket on 127.0.0.1 and names its port in that directory (a file ``<port>.port``); a bus
sends each frame to every port named there (the directory is listed again whenever its
modification time changes: a bus opened or shut). It is CAN-like where
it matters to the emulation: every bus hears every other one, frames from one sender keep
their order, a bus that is not reading loses frames once its receive buffer
(:data:`RECEIVE_BUFFER_BYTES`) is full, and a peer that is gone costs nothing. Classic CAN
frames only (up to 8 data bytes, 11 or 29 bit ids); registered with python-can as the
interface ``kick_loopback`` (``can.Bus(interface="kick_loopback", channel=DIR)``).
"""
from __future__ import annotations

import os
import socket
import struct
import time
from pathlib import Path
from typing import Any, Optional

import can

from .canbus import LOOPBACK_INTERFACE as INTERFACE

__all__ = ["INTERFACE", "LoopbackBus", "RECEIVE_BUFFER_BYTES"]

#: Receive buffer asked for on each socket, bytes (the kernel caps it at net.core.rmem_max).
RECEIVE_BUFFER_BYTES = 4 * 1024 * 1024

# timestamp (s), arbitration id, flags, dlc, data
_FRAME = struct.Struct("<dIBB8s")
_EXTENDED, _REMOTE, _ERROR = 1, 2, 4


class LoopbackBus(can.BusABC):
    """See the module docstring. ``channel``: the run's directory."""

    def __init__(self, channel: Any = None, *, receive_own_messages: bool = False,
                 **kwargs: Any) -> None:
        if receive_own_messages:
            raise can.CanInitializationError(f"{INTERFACE}: receive_own_messages is not "
                                             "supported (a bus never hears itself)")
        if not channel:
            raise can.CanInitializationError(
                f"{INTERFACE}: channel must be a directory path, got {channel!r}")
        self._dir = Path(str(channel))
        try:
            self._dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise can.CanInitializationError(f"{INTERFACE}: cannot create channel "
                                             f"directory {self._dir}: {exc}") from exc
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER_BYTES)
            self._sock.bind(("127.0.0.1", 0))
        except OSError as exc:
            self._sock.close()
            raise can.CanInitializationError(f"{INTERFACE}: cannot bind: {exc}") from exc
        self._port = int(self._sock.getsockname()[1])
        self._marker = self._dir / f"{self._port}.port"
        self._marker.touch()
        self._peers: set[tuple[str, int]] = set()
        self._dir_mtime = -1
        self._scan()
        self._timeout: Optional[float] = -1.0  # the socket's current timeout (-1: unset)
        self.channel_info = f"{INTERFACE} {self._dir} (port {self._port})"
        super().__init__(channel=str(channel), **kwargs)

    @property
    def port(self) -> int:
        """This bus's UDP port on 127.0.0.1."""
        return self._port

    def _scan(self) -> None:
        """Refresh the peers from the directory when it has changed (a bus opened or shut)."""
        try:
            mtime = os.stat(self._dir).st_mtime_ns
            if mtime == self._dir_mtime:
                return
            names = os.listdir(self._dir)
        except OSError:
            return
        self._dir_mtime = mtime
        self._peers = {p for p in self._peers if f"{p[1]}.port" in names}
        for name in names:
            if name.endswith(".port") and name[:-5].isdigit():
                port = int(name[:-5])
                if port != self._port:
                    self._peers.add(("127.0.0.1", port))

    def send(self, msg: can.Message, timeout: Optional[float] = None) -> None:
        """Send ``msg`` to every peer (never blocks: a full peer loses it, as on CAN)."""
        if msg.is_fd or msg.dlc > 8:
            raise can.CanOperationError(f"{INTERFACE}: classic CAN frames only "
                                        f"(dlc {msg.dlc}, fd {msg.is_fd})")
        self._scan()
        flags = ((_EXTENDED if msg.is_extended_id else 0) |
                 (_REMOTE if msg.is_remote_frame else 0) |
                 (_ERROR if msg.is_error_frame else 0))
        frame = _FRAME.pack(time.time(), msg.arbitration_id, flags, msg.dlc, bytes(msg.data))
        for peer in tuple(self._peers):
            try:
                self._sock.sendto(frame, peer)
            except (BlockingIOError, ConnectionRefusedError):
                pass  # a full or closed peer: the frame is lost to it, not to the others
            except OSError as exc:
                raise can.CanOperationError(f"{INTERFACE}: send to {peer[1]}: {exc}") from exc

    def _recv_internal(self, timeout: Optional[float]) -> tuple[Optional[can.Message], bool]:
        if timeout != self._timeout:
            self._sock.settimeout(timeout)
            self._timeout = timeout
        try:
            frame = self._sock.recv(64)
        except (BlockingIOError, socket.timeout):
            return None, False
        except OSError as exc:
            raise can.CanOperationError(f"{INTERFACE}: receive: {exc}") from exc
        if len(frame) != _FRAME.size:
            return None, False  # not a frame of this bus's: nothing here sends one
        return self._decode(frame), False

    def _decode(self, frame: bytes) -> can.Message:
        stamp, ident, flags, dlc, data = _FRAME.unpack(frame)
        return can.Message(timestamp=stamp, arbitration_id=ident,
                           is_extended_id=bool(flags & _EXTENDED),
                           is_remote_frame=bool(flags & _REMOTE),
                           is_error_frame=bool(flags & _ERROR), dlc=dlc, data=data[:dlc],
                           channel=self.channel_info, check=False)

    def fileno(self) -> int:
        return self._sock.fileno()

    def shutdown(self) -> None:
        """Close the socket and remove this bus's port file."""
        if self._is_shutdown:
            return
        super().shutdown()
        try:
            self._marker.unlink()
        except OSError:
            pass
        self._sock.close()
