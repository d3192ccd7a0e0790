"""Warnings throttled per key, so that a flood of bad input costs one line a second."""
from __future__ import annotations

import time
from typing import Any, Callable

__all__ = ["ThrottledLog"]


class ThrottledLog:
    """Warnings throttled per key: the first one at once, then at most one per period,
    each saying how many were suppressed since the last one.

    Args:
        logger: an rclpy logger (anything with ``warning(str)``).
        period_s: least steady-clock time between two lines of one key, s.
        clock: steady time source in s.
    """

    def __init__(self, logger: Any, *, period_s: float = 1.0,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self._logger = logger
        self._period = float(period_s)
        self._clock = clock
        self._last: dict[str, float] = {}
        self._suppressed: dict[str, int] = {}

    def warning(self, key: str, message: str) -> bool:
        """Log ``message`` under ``key`` unless one was logged within the period; True if
        logged."""
        now = self._clock()
        last = self._last.get(key)
        if last is not None and now - last < self._period:
            self._suppressed[key] = self._suppressed.get(key, 0) + 1
            return False
        n = self._suppressed.pop(key, 0)
        self._last[key] = now
        self._logger.warning(message + (f" (+{n} more like it since the last report)" if n else ""))
        return True
