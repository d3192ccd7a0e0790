"""Keep Python's garbage collector off a node's hot path, and measure its pauses.

A collection stops every thread of the process while it runs. Left automatic, it starts at
whatever allocation crosses a generation's threshold: inside a torque request's handling
as likely as anywhere. :func:`take_over` (called by an entry point, before start-up) turns
automatic collection off; the hot path then calls :func:`collect_if_due` right after it
has done its work (a request forwarded: the next one is a period away), and a slow periodic
callback calls it too (so that garbage does not pile up while no request comes); it runs the
collection the thresholds call for, young generations first, as CPython's own scheme
would. ``kick_ros.nodes.common.run_node`` freezes everything built at start-up
(``gc.freeze()``), so even the oldest generation holds only what the run allocated since.

:class:`GcPauses` times every collection of the process (``gc.callbacks``).
"""
from __future__ import annotations

import gc
import threading
import time
from typing import Any

__all__ = ["GcPauses", "collect_if_due", "give_back", "manual", "next_generation",
           "take_over"]

#: Young-generation allocations before a collection, and the generation-1 and -2 ratios
#: (CPython's defaults).
THRESHOLDS = (700, 10, 10)

_state = {"manual": False, "young": 0, "middle": 0}
_lock = threading.Lock()


def take_over() -> None:
    """Turn automatic collection off for the process: from now on only
    :func:`collect_if_due` (and explicit ``gc.collect()``) collects."""
    gc.disable()
    _state["manual"] = True


def give_back() -> None:
    """Automatic collection on again (undoes :func:`take_over`)."""
    _state["manual"] = False
    gc.enable()


def manual() -> bool:
    """True after :func:`take_over`."""
    return bool(_state["manual"])


def collect_if_due() -> int | None:
    """Run the collection the thresholds call for, if any (only after :func:`take_over`);
    the generation collected, or None. Call it where a pause costs nothing."""
    if not _state["manual"] or gc.get_count()[0] < THRESHOLDS[0]:
        return None
    if not _lock.acquire(blocking=False):
        return None                        # another thread is collecting
    try:
        generation = next_generation(_state)
        gc.collect(generation)
        return generation
    finally:
        _lock.release()


def next_generation(state: dict[str, Any]) -> int:
    """The generation the next collection takes, as CPython's thresholds would have it
    (every ``THRESHOLDS[1]``-th a middle one, every ``THRESHOLDS[2]``-th of those an old
    one); advances the counters in ``state`` (keys ``young``, ``middle``)."""
    generation = 0
    state["young"] += 1
    if state["young"] >= THRESHOLDS[1]:
        state["young"] = 0
        state["middle"] += 1
        generation = 1
        if state["middle"] >= THRESHOLDS[2]:
            state["middle"] = 0
            generation = 2
    return generation


class GcPauses:
    """Times every garbage collection of the process while open (a context manager;
    :meth:`close` unregisters). Durations on ``time.perf_counter``, s.

    Once the process has frozen its start-up heap (``gc.freeze()``), the figures start
    again from the first collection after it: start-up's own collections are not the hot
    path's pauses.
    """

    def __init__(self) -> None:
        self.count = 0
        self.total_s = 0.0
        self.max_s = 0.0
        self.by_generation = [0, 0, 0]
        self._started = 0.0
        self._frozen = gc.get_freeze_count() > 0
        gc.callbacks.append(self._callback)

    def _callback(self, phase: str, info: dict[str, Any]) -> None:
        if phase == "start":
            self._started = time.perf_counter()
            return
        pause = time.perf_counter() - self._started
        if not self._frozen and gc.get_freeze_count() > 0:
            self._frozen = True
            self.count, self.total_s, self.max_s = 0, 0.0, 0.0
            self.by_generation = [0, 0, 0]
        self.count += 1
        self.total_s += pause
        self.max_s = max(self.max_s, pause)
        gen = int(info.get("generation", 0))
        if 0 <= gen < 3:
            self.by_generation[gen] += 1

    def values(self) -> dict[str, Any]:
        """Diagnostic values: collections, longest and total pause (ms), automatic or not."""
        return {"gc_collections": self.count,
                "gc_pause_max_ms": self.max_s * 1e3,
                "gc_pause_total_ms": self.total_s * 1e3,
                "gc_automatic": not manual()}

    def close(self) -> None:
        """Stop timing (idempotent)."""
        if self._callback in gc.callbacks:
            gc.callbacks.remove(self._callback)

    def __enter__(self) -> "GcPauses":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
