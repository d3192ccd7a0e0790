"""The actuators' own command timeout (no rclpy).

A motor driver that holds its set-point must drop it when its commander goes silent, or a
dead monitor leaves the last torque on the leg for good. ``sim_node`` and the leg's
``motor_bridge`` both hold their command through :class:`CommandTimeout`.
"""
from __future__ import annotations

__all__ = ["CommandTimeout"]


class CommandTimeout:
    """Drop a held non-zero command after ``timeout_s`` of silence (wall clock).

    The expiry must be seen on two consecutive ticks: a node that was itself stalled
    wakes with its tick and its waiting commands ready together, and the executor may run
    the tick first; by the next tick those commands have had their turn, so only the
    commander's silence counts, not the node's own. The cost is at most one tick.

    Args:
        timeout_s: silence after which the held command is dropped, s; 0 = never.
    """

    def __init__(self, timeout_s: float) -> None:
        self.timeout_s = float(timeout_s)
        self.timeouts = 0
        self.tripped = False
        self._last_s: float | None = None
        self._seen = False

    def command(self, tau: tuple[float, float, float], now_s: float) -> None:
        """A command was applied: a non-zero one starts the clock, zeros stop it."""
        self._last_s = now_s if any(tau) else None
        self._seen = False
        self.tripped = False

    def clear(self) -> None:
        """Zero torque held for another reason (reset, rejection): nothing to time out."""
        self._last_s, self._seen, self.tripped = None, False, False

    def tick(self, now_s: float) -> bool:
        """True once, at the tick that drops the held command."""
        if self.timeout_s <= 0.0 or self._last_s is None:
            return False
        if now_s - self._last_s <= self.timeout_s:
            self._seen = False
            return False
        if not self._seen:
            self._seen = True
            return False
        self._last_s, self._seen, self.tripped = None, False, True
        self.timeouts += 1
        return True
