"""A node's lean input path: one topic taken by a dedicated thread, not by executor callbacks.

:class:`Intake` subscribes to one topic on a private node that no executor spins
(:mod:`kick_ros.nodes.taking`), and its thread sleeps in rcl's wait on that subscription
alone (plus a guard condition to stop it): a message wakes it at once, with no polling
period and no queue of other callbacks in front. It takes every waiting message with its
DDS message info, counts transport losses from the publication sequence numbers
(:class:`kick_ros.nodes.sequence_gaps.SequenceGaps`) and hands each message to
``handler(msg, info)`` under ``lock``: the lock the node's executor callbacks hold too, so
the node's logic still runs one event at a time. Whatever garbage collection is due runs
after the handler, before the thread sleeps again (:func:`gc_policy.collect_if_due`).

Under sim time the node's clock follows ``/clock`` as its executor gets to it, which can be
after a request that came later; with ``clock_topic`` the intake takes ``/clock`` too, first,
and :attr:`Intake.clock_ns` is the sim time of the last one taken before the request in
hand (what the node's clock would read had one thread handled both in order).

:func:`serialized` marks the node's executor-side methods that take that lock.
"""
from __future__ import annotations

import contextlib
import functools
import threading
import time
from typing import Any, Callable, TypeVar

from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile
from rosgraph_msgs.msg import Clock

from ..contract import CLOCK
from . import gc_policy
from .fifo_priority import take_fifo
from .common import qos_profile
from .latency_histogram import LatencyHistogram
from .sequence_gaps import SequenceGaps
from .taking import clock_ns, never_called, private_node, take

__all__ = ["INTAKE_DEPTH", "Intake", "IntakeTimer", "serialized", "with_depth"]

#: History depth of an intake's subscription: 1 s of requests at 1 kHz; a burst queues
#: there instead of overwriting what the thread has not taken yet.
INTAKE_DEPTH = 1000
_CLOCK_QOS = qos_profile(CLOCK)
#: How long the thread sleeps in one wait when nothing comes, ns (it re-checks the context).
_WAIT_NS = 100_000_000

F = TypeVar("F", bound=Callable[..., Any])


def serialized(method: F) -> F:
    """Run a node method under the node's ``_intake_lock`` (shared with its :class:`Intake`)."""
    @functools.wraps(method)
    def locked(self: Any, *args: Any, **kwargs: Any) -> Any:
        with self._intake_lock:
            return method(self, *args, **kwargs)
    return locked  # type: ignore[return-value]


def with_depth(qos: QoSProfile, depth: int = INTAKE_DEPTH) -> QoSProfile:
    """``qos`` with a KEEP_LAST history of ``depth`` (reliability, durability kept)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=int(depth),
                      reliability=qos.reliability, durability=qos.durability)


class IntakeTimer:
    """A periodic call on an :class:`Intake`'s thread, under its lock: the interface of an
    rclpy timer (``timer_period_ns``, ``reset``, ``cancel``, ``is_canceled``), created
    cancelled. The intake's wait times out at the next call, so a 1 kHz check costs no
    executor wake-ups (each one rebuilds the executor's whole wait set, ~0.3 ms of the GIL
    that the intake's requests then wait for)."""

    def __init__(self, intake: "Intake", period_s: float, callback: Callable[[], None]) -> None:
        self._intake = intake
        self._callback = callback
        self._period_ns = max(1, int(round(period_s * 1e9)))
        self._due_ns: int | None = None

    @property
    def timer_period_ns(self) -> int:
        return self._period_ns

    @timer_period_ns.setter
    def timer_period_ns(self, value: int) -> None:
        self._period_ns = max(1, int(value))

    def reset(self, *, extra_ns: int = 0) -> None:
        """The next call one period (plus ``extra_ns``) from now, then one period apart."""
        self._due_ns = time.monotonic_ns() + self._period_ns + max(0, int(extra_ns))
        self._intake._poke()

    def cancel(self) -> None:
        self._due_ns = None

    def is_canceled(self) -> bool:
        return self._due_ns is None

    def _until_due_ns(self, now_ns: int) -> int | None:
        due = self._due_ns
        return None if due is None else max(0, due - now_ns)

    def _fire_if_due(self, now_ns: int) -> None:
        due = self._due_ns
        if due is None or now_ns < due:
            return
        # the next call one period after this one's due time; after a stall, one period
        # from now (as rcl skips the calls a late timer missed)
        nxt = due + self._period_ns
        self._due_ns = nxt if nxt > now_ns else now_ns + self._period_ns
        self._callback()


class Intake:
    """Takes ``topic``'s messages in a thread and calls ``handler(msg, info)`` under ``lock``.

    Args:
        owner: the node the intake serves (its context; the private node is named
            ``<owner>_intake``).
        msg_type: message class of ``topic``.
        topic: topic name.
        qos: the subscription's QoS (its depth must hold a burst: the reader's history is
            the one place this side can drop).
        handler: called with each message and its info dict, under ``lock``.
        lock: shared with the owner's executor callbacks.
        clock_topic: also take this ``rosgraph_msgs/Clock`` topic, before each message
            (:attr:`clock_ns`); None: no clock.
        raw: hand ``handler`` the message's CDR bytes instead of a message object (a
            generated message costs tens of microseconds to fill from the wire here).
        priority: SCHED_FIFO priority (1-99) the thread asks for itself, as ros2_control's
            controller_manager does for its update loop; 0: normal scheduling. Refused
            (no CAP_SYS_NICE or rtprio limit): :attr:`priority_error` says why, and the
            thread runs at normal priority.
        name: suffix of the private node's name (``<owner>_<name>``: one per intake).
    """

    def __init__(self, owner: Node, msg_type: type, topic: str, qos: QoSProfile,
                 handler: Callable[[Any, dict], None], *, lock: Any,
                 clock_topic: str | None = None, raw: bool = False,
                 priority: int = 0, name: str = "intake") -> None:
        self.topic = topic
        self.gaps = SequenceGaps()
        self.taken = 0
        #: Where a request's time goes, from its DDS source timestamp: to its reception by
        #: the RMW, to its take by this thread, and to the handler's return.
        self.transport = LatencyHistogram()
        self.wake = LatencyHistogram()
        self.handle = LatencyHistogram()
        self.error: BaseException | None = None
        self._handler = handler
        self._lock = lock
        self._stop = threading.Event()
        self._node = private_node(owner, name)
        self._raw = bool(raw)
        self._sub = self._node.create_subscription(msg_type, topic, never_called, qos,
                                                   raw=self._raw)
        self._wake = self._node.create_guard_condition(never_called)
        #: Sim time of the latest ``clock_topic`` message taken, ns (None: none yet).
        self.clock_ns: int | None = None
        self._clock_sub = None if clock_topic is None else self._node.create_subscription(
            Clock, clock_topic, never_called, _CLOCK_QOS, raw=True)
        self._timers: list[IntakeTimer] = []
        self.priority = int(priority)
        #: Why the thread could not take SCHED_FIFO ``priority`` (None: it did, or none asked).
        self.priority_error: str | None = None
        self._started = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"intake{topic}", daemon=True)
        self._thread.start()
        self._started.wait(5.0)

    def timer(self, period_s: float, callback: Callable[[], None]) -> IntakeTimer:
        """A periodic ``callback`` on this thread, under ``lock`` (cancelled until reset)."""
        timer = IntakeTimer(self, period_s, callback)
        self._timers.append(timer)
        return timer

    def _poke(self) -> None:
        """Wake the thread to recompute its wait (not needed from the thread itself)."""
        if threading.current_thread() is not self._thread and not self._stop.is_set():
            try:
                self._wake.trigger()
            except Exception:  # noqa: BLE001  (torn down: the thread is ending)
                pass

    def publisher_count(self) -> int:
        """Writers matched with the intake's subscription."""
        return self._sub.get_publisher_count()

    def values(self) -> dict[str, Any]:
        """Diagnostic values (``requests_taken``, ``requests_lost``, ...)."""
        out: dict[str, Any] = {"requests_taken": self.taken,
                               "intake_priority": 0 if self.priority_error else self.priority,
                               "requests_lost": self.gaps.lost,
                               "requests_lost_gaps": self.gaps.gaps,
                               "request_publishers": self.gaps.streams}
        for stage, hist in (("transport", self.transport), ("wake", self.wake),
                            ("handle", self.handle)):
            p99 = hist.percentile(0.99)
            out[f"request_{stage}_p99_ms"] = None if p99 is None else p99 * 1e3
            out[f"request_{stage}_max_ms"] = hist.max_s * 1e3
        return out

    def _take_priority(self) -> None:
        self.priority_error = take_fifo(self.priority)
        self._started.set()

    def _run(self) -> None:
        self._take_priority()
        context = self._node.context
        subs = [self._sub] + ([] if self._clock_sub is None else [self._clock_sub])
        wait_set = _rclpy.WaitSet(len(subs), 1, 0, 0, 0, 0, context.handle)
        try:
            with contextlib.ExitStack() as handles:
                for entity in (*subs, self._wake):
                    handles.enter_context(entity.handle)
                while not self._stop.is_set() and context.ok():
                    wait_set.clear_entities()
                    for sub in subs:
                        wait_set.add_subscription(sub.handle)
                    wait_set.add_guard_condition(self._wake.handle)
                    wait_set.wait(self._wait_ns())
                    if self._stop.is_set():
                        break
                    self._drain()
                    self._fire_timers()
        except BaseException as exc:  # noqa: BLE001  (reported by the owner; zeros are its job)
            self.error = exc
            if not self._stop.is_set() and context.ok():
                self._node.get_logger().error(f"{self.topic} intake stopped: {exc!r}")

    def _wait_ns(self) -> int:
        now = time.monotonic_ns()
        waits = [w for w in (t._until_due_ns(now) for t in self._timers) if w is not None]
        return min([_WAIT_NS, *waits])

    def _fire_timers(self) -> None:
        if not self._timers:
            return
        now = time.monotonic_ns()
        for timer in self._timers:
            if timer._until_due_ns(now) == 0:
                with self._lock:
                    timer._fire_if_due(now)

    def _drain_clock(self) -> None:
        while self._clock_sub is not None:
            got = take(self._clock_sub, raw=True)
            if got is None:
                return
            ns = clock_ns(got[0])
            if ns is not None:
                self.clock_ns = ns         # the latest, as a clock follows it (a reset too)

    def _drain(self) -> None:
        while True:
            self._drain_clock()
            got = take(self._sub, raw=self._raw)
            if got is None:
                break
            taken_ns = time.time_ns()
            msg, info = got
            self.taken += 1
            seq = info.get("publication_sequence_number")
            with self._lock:
                self.gaps.observe(seq, publishers=self._sub.get_publisher_count)
                self._handler(msg, info)
            done_ns = time.time_ns()
            source = int(info.get("source_timestamp") or 0)
            received = int(info.get("received_timestamp") or 0)
            if source and received:
                self.transport.add((received - source) * 1e-9)
                self.wake.add((taken_ns - received) * 1e-9)
            self.handle.add((done_ns - taken_ns) * 1e-9)
        gc_policy.collect_if_due()

    def close(self) -> None:
        """Stop the thread (the message in hand is handled first) and release the
        subscription. Idempotent; never call it while holding ``lock``."""
        if self._stop.is_set():
            return
        self._stop.set()
        try:
            self._wake.trigger()
        except Exception:  # the context may already be going down
            pass
        self._thread.join(timeout=5.0)
        try:
            self._node.destroy_node()
        except Exception:
            pass
