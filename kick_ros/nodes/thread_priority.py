"""A node's real-time threads: SCHED_FIFO from its ``thread_priority`` parameter.

The monitor's request intake and the motor bridge's control loop each run on one thread
that must wake within a millisecond on a shared machine; the threads that hold the GIL it
needs (the executor's) and Fast DDS's reception threads come just below it
(:mod:`kick_ros.nodes.fifo_priority`). A refusal (no CAP_SYS_NICE or rtprio limit) is one
warning and normal scheduling.
"""
from __future__ import annotations

import threading

from .fifo_priority import take_fifo, take_fifo_for_dds_threads

__all__ = ["ThreadPriority"]


class ThreadPriority:
    """Mixin for a node that declares an int parameter ``thread_priority`` (0 = none)."""

    def take_thread_priority(self, *, offset: int = 0) -> str | None:
        """Put the calling thread under SCHED_FIFO ``thread_priority + offset`` (at least
        1; nothing when thread_priority is 0); a refusal is one warning, and returned."""
        base = self._thread_priority()
        refused = take_fifo(max(1, base + offset)) if base > 0 else None
        if refused:
            self.get_logger().warning(f"{threading.current_thread().name}: {refused}")
        return refused

    def take_dds_thread_priority(self, *, offset: int = 0) -> None:
        """This process's Fast DDS reception and event threads under SCHED_FIFO
        ``thread_priority + offset`` (at least 1; nothing when thread_priority is 0)."""
        base = self._thread_priority()
        if base > 0:
            n, refused = take_fifo_for_dds_threads(max(1, base + offset))
            if refused:
                self.get_logger().warning(refused)
            else:
                self.get_logger().info(f"{n} Fast DDS threads under SCHED_FIFO "
                                       f"{max(1, base + offset)}")

    def _thread_priority(self) -> int:
        """``thread_priority``, or 0 when it was not declared (a bad value: configure
        reports it)."""
        if not self.has_parameter("thread_priority"):
            return 0
        return int(self.get_parameter("thread_priority").value)
