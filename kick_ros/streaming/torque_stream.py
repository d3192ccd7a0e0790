"""The optimiser's torque stream on the node clock (no rclpy).

A :class:`TorqueStream` holds one command per control period, ``torques[j]`` for
``[t0 + j / rate, t0 + (j + 1) / rate)``, from the instant ``t0`` the monitor armed. At
each clock event (a ``/clock`` tick in simulation, a timer on hardware) :meth:`due`
returns the command of the period that has started, once; periods the clock jumped over
are counted as skipped, never sent late. The stream is finished when the clock reaches
the end of the last period.
"""
from __future__ import annotations

import math
from enum import Enum

import numpy as np

__all__ = ["StreamState", "TorqueStream"]


class StreamState(str, Enum):
    """Where the stream stands (the value is what diagnostics say)."""

    WAITING = "waiting for arm"
    STREAMING = "streaming"
    DONE = "done"
    ABORTED = "aborted"


class TorqueStream:
    """Commands of a plan, one per period (see the module docstring).

    Args:
        torques: (n, 3) commands in N m, ankle, knee, hip.
        rate_hz: control rate, Hz.
    """

    def __init__(self, torques: np.ndarray, rate_hz: float) -> None:
        torques = np.asarray(torques, dtype=float)
        if torques.ndim != 2 or torques.shape[1] != 3 or torques.shape[0] < 1:
            raise ValueError(f"torques: expected shape (n >= 1, 3), got {torques.shape}")
        if not np.all(np.isfinite(torques)):
            raise ValueError("torques: contains non-finite values")
        if not (math.isfinite(rate_hz) and rate_hz > 0.0):
            raise ValueError(f"rate_hz: expected a positive number, got {rate_hz!r}")
        self.torques = torques
        self.rate_hz = float(rate_hz)
        self.state = StreamState.WAITING
        self.t0_ns: int | None = None
        self.sent = 0
        self.skipped = 0
        self.last_index = -1

    def __len__(self) -> int:
        return int(self.torques.shape[0])

    def start(self, t0_ns: int) -> tuple[int, tuple[float, float, float]]:
        """Start at ``t0_ns`` (node clock, ns); returns period 0's command (send it now)."""
        self.t0_ns = int(t0_ns)
        self.state = StreamState.STREAMING
        self.last_index = 0
        self.sent = 1
        return 0, self._tau(0)

    def period_index(self, now_ns: int) -> int:
        """Index of the period containing ``now_ns`` (may be >= len, or < 0); a clock
        stamped to the nanosecond is taken at its nearest period boundary within 0.5 ns."""
        assert self.t0_ns is not None
        return int(math.floor((int(now_ns) - self.t0_ns + 0.5) * 1e-9 * self.rate_hz))

    def due(self, now_ns: int) -> tuple[int, tuple[float, float, float]] | None:
        """The command to send at ``now_ns`` (index, tau), or None; sets DONE at the end."""
        if self.state is not StreamState.STREAMING:
            return None
        j = self.period_index(now_ns)
        if j <= self.last_index:
            return None
        if j >= len(self):
            self.skipped += max(0, len(self) - 1 - self.last_index)
            self.last_index = len(self)
            self.state = StreamState.DONE
            return None
        self.skipped += j - self.last_index - 1
        self.last_index = j
        self.sent += 1
        return j, self._tau(j)

    def abort(self) -> None:
        """Stop sending (the monitor faulted or went away)."""
        if self.state in (StreamState.WAITING, StreamState.STREAMING):
            self.state = StreamState.ABORTED

    def _tau(self, j: int) -> tuple[float, float, float]:
        row = self.torques[j]
        return float(row[0]), float(row[1]), float(row[2])
