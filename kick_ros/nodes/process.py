"""How every kick_ros process starts and stops ROS: :func:`start_ros`.

Each entry point (the node executables through :func:`kick_ros.nodes.common.run_node`,
``bringup``, ``playback``, ``kick run`` and ``kick run --realtime``) starts rclpy here, so
that all of them:

* ask Fast DDS for UDP only (:func:`kick_ros.nodes.transport.prefer_udp`), before
  ``rclpy.init``;
* run without rclpy's signal handlers, which would shut the context down before the
  nodes' ``destroy_node()``: a node that drives actuators must still send its last (zero)
  command there. SIGINT and SIGTERM raise ``KeyboardInterrupt`` instead (SIGINT set
  explicitly: a process started with SIGINT ignored, a background job of a
  non-interactive shell or nohup, would keep ignoring it and could only be SIGKILLed);
* turn ``--ros-args`` that rcl cannot parse into one line (:class:`RosArgumentsError`).

:meth:`RosProcess.close` shuts the context down and puts the previous handlers back.
"""
from __future__ import annotations

import signal
import threading
from typing import Any, Sequence

import rclpy
from rclpy.context import Context
from rclpy.impl.implementation_singleton import rclpy_implementation as _impl
from rclpy.signals import SignalHandlerOptions

from ..core.errors import KickError
from .transport import prefer_udp

__all__ = ["RosArgumentsError", "RosProcess", "spin_once", "start_ros"]

#: Signals seen since the last :func:`start_ros`: the ``KeyboardInterrupt`` a handler raises
#: is swallowed where it lands in code whose exceptions Python ignores (a gc callback, a
#: ``__del__``), so loops also check :attr:`RosProcess.interrupted`.
_received: list[int] = []
_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class RosArgumentsError(KickError):
    """rcl refused the ``--ros-args``; the message is one line naming what is wrong."""


def _interrupt(signum: int, frame: Any) -> None:
    _received.append(signum)
    raise KeyboardInterrupt(f"signal {signum}")


class RosProcess:
    """rclpy initialised by :func:`start_ros`; a context manager that :meth:`close`\\ s.

    Attributes:
        context: the context initialised (None: rclpy's default context).
        transport_warning: one line when Fast DDS keeps shared memory (see
            :func:`~kick_ros.nodes.transport.prefer_udp`), else None.
    """

    def __init__(self, context: Context | None, transport_warning: str | None,
                 previous: dict[int, Any]) -> None:
        self.context = context
        self.transport_warning = transport_warning
        self._previous = previous
        self._closed = False

    @property
    def interrupted(self) -> bool:
        """True once SIGINT or SIGTERM arrived."""
        return bool(_received)

    def close(self) -> None:
        """``rclpy.try_shutdown`` and the previous signal handlers back; idempotent."""
        if self._closed:
            return
        self._closed = True
        try:
            rclpy.try_shutdown(context=self.context)
        finally:
            for signum, handler in self._previous.items():
                signal.signal(signum, handler)

    def __enter__(self) -> RosProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def spin_once(executor: Any, timeout_sec: float) -> None:
    """``executor.spin_once(timeout_sec=timeout_sec)``, with a signal that lands inside
    rclpy's C++ raised as ``KeyboardInterrupt``: there the handler's exception fails the
    Python call pybind11 is making (taking a message builds it in Python), and pybind11
    raises ``RuntimeError: Unable to convert call argument ...`` in its place (seen on
    SIGINT at shutdown on a loaded machine; also ros/joint_state_publisher#117). An error
    while no signal has been received propagates unchanged."""
    try:
        executor.spin_once(timeout_sec=timeout_sec)
    except KeyboardInterrupt:
        raise
    except Exception as exc:
        if not _received:
            raise
        raise KeyboardInterrupt(f"signal {_received[0]} (inside rclpy: {exc})") from exc


def start_ros(args: Sequence[str] | None = None, *,
              context: Context | None = None) -> RosProcess:
    """Ask Fast DDS for UDP only, ``rclpy.init(args=args, context=context)`` without rclpy's
    signal handlers, and make SIGINT and SIGTERM raise ``KeyboardInterrupt`` (from the
    main thread only: Python runs handlers there). Raises :class:`RosArgumentsError` for
    ``--ros-args`` rcl cannot parse (nothing is left initialised then)."""
    from .common import ros_arguments_error

    warning = prefer_udp()
    try:
        rclpy.init(args=args, context=context, signal_handler_options=SignalHandlerOptions.NO)
    except _impl.RCLError as exc:
        raise RosArgumentsError(ros_arguments_error(exc)) from None
    _received.clear()
    previous: dict[int, Any] = {}
    if threading.current_thread() is threading.main_thread():
        for signum in _SIGNALS:
            previous[signum] = signal.signal(signum, _interrupt)
    return RosProcess(context, warning, previous)
