"""Count messages the transport dropped, from DDS publication sequence numbers (no ROS).

Every DDS writer numbers its samples 1, 2, 3, ... (``publication_sequence_number`` in the
message info rclpy's ``take_message`` returns; rmw_fastrtps fills it in). A reliable reader
sees each writer's samples in order, so a jump from ``n`` to ``n + k`` means ``k - 1``
samples of that writer never reached the reader (e.g. the writer's KEEP_LAST history
overwrote them before they were acknowledged).

rclpy 7.1 gives no publisher gid with a sample, so :class:`SequenceGaps` tells writers
apart by their numbers: a sample continues the stream whose last number is one below it;
otherwise it opens a new stream while fewer streams are known than publishers are matched
(a writer that joins mid-way starts wherever it is: nothing lost), or else is a gap in
the stream with the largest last number below it. A number at or below every stream's
last (a writer that restarted, or replaced one that left) restarts that stream.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

__all__ = ["SequenceGaps"]


@dataclass
class SequenceGaps:
    """Loss counter over the publication sequence numbers of one subscription.

    Attributes:
        lost: samples counted as dropped before the reader, over all writers.
        gaps: how many jumps those were.
        samples: sequence numbers seen.
        restarts: streams restarted (a number at or below every stream's last).
        unnumbered: samples without a sequence number (the RMW did not give one).
    """

    lost: int = 0
    gaps: int = 0
    samples: int = 0
    restarts: int = 0
    unnumbered: int = 0
    _last: list[int] = field(default_factory=list)

    @property
    def streams(self) -> int:
        """Writers told apart so far."""
        return len(self._last)

    def observe(self, seq: int | None, *, publishers: int | Callable[[], int] = 1) -> int:
        """Account for one sample numbered ``seq`` while ``publishers`` writers are
        matched (a count, or a function asked only when the sample continues no stream);
        returns how many samples this one shows were lost (0 normally)."""
        if seq is None or seq <= 0:
            self.unnumbered += 1
            return 0
        self.samples += 1
        last = self._last
        for k, n in enumerate(last):
            if n == seq - 1:
                last[k] = seq
                return 0
        matched = publishers() if callable(publishers) else publishers
        if len(last) < max(1, matched):
            last.append(seq)
            return 0
        below = [k for k, n in enumerate(last) if n < seq]
        if not below:
            k = max(range(len(last)), key=last.__getitem__)
            last[k] = seq
            self.restarts += 1
            return 0
        k = max(below, key=last.__getitem__)
        missing = seq - last[k] - 1
        last[k] = seq
        self.lost += missing
        self.gaps += 1
        return missing
