"""A log-binned latency histogram: O(1) to add to, a few hundred bins to read (no ROS)."""
from __future__ import annotations

import math

__all__ = ["LatencyHistogram"]


class LatencyHistogram:
    """Counts of latencies in geometric bins from ``low_s`` up by factors of ``1 + step``
    to ``high_s`` (below: the first bin, above: the last).

    Args:
        low_s: upper edge of the first bin, s.
        high_s: latencies above it share the last bin (its percentile is the maximum), s.
        step: relative bin width (a percentile is exact to this fraction).
    """

    def __init__(self, *, low_s: float = 1e-6, high_s: float = 10.0,
                 step: float = 0.02) -> None:
        self.low_s = float(low_s)
        self._log_ratio = math.log1p(step)
        self._ratio = 1.0 + step
        self._n = int(math.ceil(math.log(high_s / low_s) / self._log_ratio)) + 2
        self._bins = [0] * self._n
        self.count = 0
        self.max_s = 0.0

    def add(self, latency_s: float) -> None:
        """One latency, s (negative values count as 0: clocks of two hosts)."""
        x = max(0.0, latency_s)
        k = 0 if x <= self.low_s else 1 + int(math.log(x / self.low_s) / self._log_ratio)
        self._bins[min(k, self._n - 1)] += 1
        self.count += 1
        if x > self.max_s:
            self.max_s = x

    def percentile(self, q: float) -> float | None:
        """The ``q``-quantile (0..1) as the upper edge of its bin (at most the maximum), s;
        None if empty."""
        if not self.count:
            return None
        rank = q * self.count
        seen = 0
        for k, n in enumerate(self._bins):
            seen += n
            if n and seen >= rank:
                if k == self._n - 1:
                    return self.max_s
                return min(self.max_s, self.low_s * self._ratio ** k)
        return self.max_s
