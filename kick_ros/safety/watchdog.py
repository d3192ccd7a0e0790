"""Watchdog on the steady clock: commands must keep coming while armed.

Two deadlines: after arming, the first command must arrive within ``first_timeout_s``
(the output is zero until then, so this only stops an armed-but-idle monitor from
starting a motor minutes later); after each valid command, the next one within
``timeout_s``. The caller passes steady-clock times (``time.monotonic``), never sim time.
"""
from __future__ import annotations

import math

__all__ = ["Watchdog"]


class Watchdog:
    """Deadline tracker.

    Args:
        timeout_s: longest gap between valid commands, s (> 0).
        first_timeout_s: longest wait for the first command after :meth:`start`, s (> 0).
    """

    def __init__(self, timeout_s: float, first_timeout_s: float) -> None:
        for name, value in (("timeout_s", timeout_s), ("first_timeout_s", first_timeout_s)):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name}: must be a finite number > 0 s, got {value!r}")
        self.timeout_s = float(timeout_s)
        self.first_timeout_s = float(first_timeout_s)
        self.t_start: float | None = None
        self.t_last: float | None = None
        self.max_gap_s = 0.0

    def start(self, now: float) -> None:
        """Arm at steady time ``now`` (s): no command seen yet."""
        self.t_start = float(now)
        self.t_last = None
        self.max_gap_s = 0.0

    def stop(self) -> None:
        """Disarm: no deadline."""
        self.t_start = None
        self.t_last = None

    @property
    def running(self) -> bool:
        """True between :meth:`start` and :meth:`stop`."""
        return self.t_start is not None

    def feed(self, now: float) -> None:
        """A valid command arrived at steady time ``now`` (s)."""
        if self.t_last is not None:
            self.max_gap_s = max(self.max_gap_s, float(now) - self.t_last)
        self.t_last = float(now)

    def deadline(self) -> float | None:
        """Steady time (s) from which on :meth:`expired` is true, or None when not running."""
        if self.t_start is None:
            return None
        if self.t_last is None:
            return self.t_start + self.first_timeout_s
        return self.t_last + self.timeout_s

    def expired(self, now: float) -> bool:
        """True when running and ``now`` has reached the deadline (a whole timeout without a
        valid command)."""
        deadline = self.deadline()
        return deadline is not None and float(now) >= deadline

    def age(self, now: float) -> float | None:
        """Seconds since the last valid command (or since start), None when not running."""
        if self.t_start is None:
            return None
        return float(now) - (self.t_last if self.t_last is not None else self.t_start)
