"""Log times of a recording: non-decreasing, on sim time, across clock resets.

A bag's messages must be in non-decreasing log time in the file (rosbags reads a file
without a summary in file order and refuses one that goes back; Foxglove, PlotJuggler and
``ros2 bag play`` order by log time). :class:`LogTimeline` turns what a recorder knows at
each message -- the reception time, and under sim time the ``/clock`` values received so
far -- into such a log time, in ns:

* On sim time the log time is the sim time of the last ``/clock`` received before the
  message (what a callback run at the reception would read from the node's clock), plus an
  *offset*. The offset starts at 0, so a recording of one kick has log time = sim time.
  When ``/clock`` goes back (a ``/sim_node/reset``, a second kick, a restarted simulator),
  the offset grows by the step back plus one clock period (the last step between two
  ``/clock`` values), so the log time goes on one period after where it was instead of
  going back: a second kick follows the first on the bag's timeline. Within one
  *segment* (between two steps back) log time minus sim time is constant, and every
  ``/clock`` message in the bag carries its sim time, so a reader finds each segment's
  offset (:func:`clock_segments`); the messages' header stamps keep the sim time.
* Without sim time the log time is the reception time (system clock, ns since the epoch),
  as ``ros2 bag record`` writes.
* In both, a message that would be logged before the previous one (taken late: a
  reception the recorder saw after a later one, or a system clock stepped back) is logged
  at the previous message's time, and counted (:attr:`LogTimeline.held_back`).
"""
from __future__ import annotations

from bisect import bisect_right
from dataclasses import dataclass
from typing import Iterable, List, Optional, Tuple

__all__ = ["LogTimeline", "ClockSegment", "clock_segments", "place_stamp"]


class LogTimeline:
    """Non-decreasing log times for one recording (see the module docstring).

    Args:
        sim_time: log on sim time (the ``/clock`` values) rather than on reception times.
    """

    def __init__(self, *, sim_time: bool) -> None:
        self.sim_time = sim_time
        self.offset_ns = 0
        self.clock_steps_back = 0
        self.held_back = 0
        self._clock: Optional[int] = None
        self._step = 0
        self._last = 0

    @property
    def last_ns(self) -> int:
        """The newest log time given, ns (0 before the first)."""
        return self._last

    @property
    def waiting_for_clock(self) -> bool:
        """On sim time and no ``/clock`` yet (:meth:`log_time` then uses its fallback)."""
        return self.sim_time and self._clock is None

    def clock(self, sim_ns: int) -> None:
        """A ``/clock`` of ``sim_ns`` was received (call in reception order, before
        :meth:`log_time` of the messages received after it)."""
        if self._clock is not None and sim_ns < self._clock:
            # one clock period on, as if the clock had ticked once more instead
            self.offset_ns += self._clock - sim_ns + self._step
            self.clock_steps_back += 1
            self._step = 0
        elif self._clock is not None:
            self._step = sim_ns - self._clock
        self._clock = sim_ns

    def log_time(self, received_ns: int, *, fallback_ns: int = 0) -> int:
        """The log time of a message received at ``received_ns`` (system clock), ns.

        ``fallback_ns``: on sim time before any ``/clock``, the node clock's time.
        """
        if not self.sim_time:
            t = received_ns
        elif self._clock is None:
            t = fallback_ns
        else:
            t = self._clock + self.offset_ns
        if t < self._last:
            self.held_back += 1
            t = self._last
        self._last = max(0, t)
        return self._last


@dataclass(frozen=True)
class ClockSegment:
    """A stretch of a bag over which log time - sim time is constant (ns).

    Attributes:
        start_log_ns: log time of the segment's first ``/clock``.
        offset_ns: log time minus sim time within the segment.
    """

    start_log_ns: int
    offset_ns: int


def clock_segments(clocks: Iterable[Tuple[int, int]]) -> List[ClockSegment]:
    """The segments of a bag from its ``/clock`` messages as ``(log_ns, sim_ns)`` in log
    order: a new segment where the sim time goes back. Empty without ``/clock``. A
    segment's offset is the least log - sim of its ``/clock`` messages (a held-back
    message is logged late, never early)."""
    out: List[ClockSegment] = []
    prev: Optional[int] = None
    for log_ns, sim_ns in clocks:
        if prev is None or sim_ns < prev:
            out.append(ClockSegment(start_log_ns=log_ns, offset_ns=log_ns - sim_ns))
        elif log_ns - sim_ns < out[-1].offset_ns:
            out[-1] = ClockSegment(start_log_ns=out[-1].start_log_ns, offset_ns=log_ns - sim_ns)
        prev = sim_ns
    return out


def place_stamp(segments: List[ClockSegment], stamp_ns: int, log_ns: int) -> int:
    """A header stamp (sim time) of a message logged at ``log_ns``, on the log timeline, ns:
    ``stamp + offset`` of the segment (the one at ``log_ns`` or the next: a state can be
    received just before the first ``/clock`` of its segment) that puts it nearest to its
    log time. ``stamp_ns`` itself without segments."""
    if not segments:
        return stamp_ns
    starts = [s.start_log_ns for s in segments]
    k = max(0, bisect_right(starts, log_ns) - 1)
    best = min(segments[k:k + 2], key=lambda s: abs(stamp_ns + s.offset_ns - log_ns))
    return stamp_ns + best.offset_ns
