"""A node's real-time threads: SCHED_FIFO from its ``thread_priority`` parameter.

The monitor's request intake and the motor bridge's control loop each run on one thread
that must wake within a millisecond on a shared machine; the threads that hold the GIL it
needs (the executor's) and Fast DDS's reception threads come just below it
(:mod:`kick_ros.nodes.fifo_priority`). A refusal (no CAP_SYS_NICE or rtprio limit) is one
warning and normal scheduling.
"""
from __future__ import annotations

import sys
import threading
from typing import Callable, Sequence

from .fifo_priority import take_fifo, take_fifo_for_dds_threads

__all__ = ["ThreadPriority", "run_with_priority"]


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


def run_with_priority(node_class: Callable[[], "ThreadPriority"], args: Sequence[str] | None,
                      *, gil_switch_interval_s: float) -> int:
    """The ``main()`` of a node with a real-time thread (:func:`common.run_node`): garbage
    collection only where the node allows it (:mod:`kick_ros.nodes.gc_policy`), a GIL switch
    interval of ``gil_switch_interval_s`` (s; the real-time thread waits at most that long
    for the GIL while another thread runs Python, not Python's default 5 ms), and the
    executor's thread (this one) under SCHED_FIFO one below the node's ``thread_priority``
    (it holds the GIL the real-time thread needs, and at normal priority a busy machine
    preempts it while it does: the monitor's intake then waited up to 10 ms), Fast DDS's
    reception threads two below."""
    from . import gc_policy
    from .common import run_node

    gc_policy.take_over()
    sys.setswitchinterval(gil_switch_interval_s)

    def build() -> "ThreadPriority":
        node = node_class()
        node.take_thread_priority(offset=-1)
        node.take_dds_thread_priority(offset=-2)
        return node
    return run_node(build, args, warn_shared_memory=True)
