"""``playback``: republish a recorded bag with its timing and ``/clock``.

``ros2 run kick_ros playback --ros-args -p bag:=PATH -p rate:=1.0`` reads the bag (a
rosbag2 MCAP folder or ``.mcap`` file, :func:`kick_ros.bag.read_bag_raw`) in log-time
order and publishes each message's recorded CDR bytes on its topic when
``(log_time - first_log_time) / rate`` of wall time has passed since the start, so the
monitor, a plot or Foxglove see the kick as if live. ``/clock``: a bag recorded from the
simulator holds it, and it is republished as recorded; a bag without ``/clock`` gets one
generated from the log times at ``clock_rate_hz`` (the nodes listening should use sim
time). The node exits when the bag has been played (``exit_when_done``).

QoS: reliable, keep last 1000 (so a subscriber that keeps up on average loses nothing),
transient local for ``/kick/plan`` and ``/kick/trajectory_request`` (latched, as live).
"""
from __future__ import annotations

import sys
import threading
import time
from typing import Any, Iterator, Sequence

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from ..contract import CLOCK, TOPICS
from ..core.errors import KickError, ParameterError
from .common import LATCHED_QOS, ParamSpec, declare_parameters, read_parameters
from .messages import clock_msg, message_class

__all__ = ["PARAMS", "PlaybackNode", "main"]

NODE_NAME = "playback"
#: Topics played transient local, as their publishers offer them live.
LATCHED_TOPICS = tuple(t.name for t in TOPICS if t.qos.transient_local)
PLAY_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)

PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec("bag", "", "bag to play: rosbag2 folder or .mcap file (required)"),
    ParamSpec("rate", 1.0, "playback speed: bag seconds per wall second; 0 = as fast as "
              "possible", "", (0.0, 1000.0)),
    ParamSpec("topics", "", "comma-separated topics to play; empty = all"),
    ParamSpec("start_delay_s", 0.5, "wall time between start-up and the first message (lets "
              "subscribers connect)", "s", (0.0, 60.0)),
    ParamSpec("clock_rate_hz", 100.0, f"rate of the generated {CLOCK.name} (bags without one), "
              "per second of bag time", "Hz", (1.0, 100000.0)),
    ParamSpec("exit_when_done", True, "shut the process down when the bag has been played"),
)


class PlaybackNode(Node):
    """Plays one bag (see the module docstring). Raises ParameterError (after destroying
    itself) on a bad parameter or an unreadable bag.

    Args:
        **node_kwargs: passed to ``rclpy.node.Node``.
    """

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__(NODE_NAME, **node_kwargs)
        try:
            errors = declare_parameters(self, PARAMS)
            if errors:
                for err in errors[1:]:
                    self.get_logger().error(err)
                raise ParameterError(errors[0])
            v = read_parameters(self, PARAMS)
            if not v["bag"]:
                raise ParameterError("parameter bag: required (the bag folder or .mcap file)")
            from ..bag import bag_info, read_bag_raw

            info = bag_info(v["bag"])
            wanted = [t.strip() for t in v["topics"].split(",") if t.strip()]
            topics = {t.name: t.type for t in info.topics}
            unknown = [t for t in wanted if t not in topics]
            if unknown:
                raise ParameterError(f"parameter topics: not in the bag: {', '.join(unknown)} "
                                     f"(it has {', '.join(sorted(topics))})")
            if wanted:
                topics = {t: topics[t] for t in wanted}
            self._pubs = {name: self.create_publisher(
                message_class(type_name), name,
                LATCHED_QOS if name in LATCHED_TOPICS else PLAY_QOS)
                for name, type_name in topics.items()}
            self._messages: Iterator[Any] = read_bag_raw(v["bag"], topics=list(topics))
        except (KickError, ValueError) as exc:
            self.destroy_node()
            if isinstance(exc, ParameterError):
                raise
            raise ParameterError(f"parameter bag: {exc}") from None
        self.values = v
        self.rate = float(v["rate"])
        self.generate_clock = CLOCK.name not in topics
        if self.generate_clock:
            self._clock_pub = self.create_publisher(Clock, CLOCK.name, PLAY_QOS)
        self._clock_period_ns = int(round(1e9 / v["clock_rate_hz"]))
        self._next_clock_ns: int | None = None
        self.published = 0
        self.counts: dict[str, int] = {name: 0 for name in topics}
        self.finished = False
        self._t0_ns: int | None = None
        self._start = threading.Event()
        self._stop = threading.Event()
        self._wall0 = time.monotonic() + v["start_delay_s"]
        self._thread = threading.Thread(target=self._play, name="playback", daemon=True)
        self._thread.start()
        self.get_logger().info(
            f"playing {v['bag']} ({info.message_count} messages, "
            f"{(info.end_ns - info.start_ns) * 1e-9:.3f} s) at rate {self.rate:g}"
            f"{' (as fast as possible)' if self.rate == 0 else ''}; /clock "
            f"{'generated' if self.generate_clock else 'from the bag'}")

    def start(self) -> None:
        """Start playing now (instead of ``start_delay_s`` after start-up)."""
        self._start.set()

    def subscriptions_matched(self, topics: Sequence[str]) -> bool:
        """Every topic in ``topics`` has at least one matched subscription."""
        return all(self._pubs[t].get_subscription_count() > 0 for t in topics)

    def _sleep_until(self, wall_s: float) -> bool:
        """Sleep until ``wall_s`` (steady); False if stopped meanwhile."""
        while not self._stop.is_set():
            left = wall_s - time.monotonic()
            if left <= 0.0:
                return True
            self._stop.wait(min(left, 0.05))
        return False

    def _play(self) -> None:
        """The player thread: sleeps until each message is due and publishes its bytes
        (a thread rather than an executor timer: it sleeps with the GIL released)."""
        self._start.wait(max(0.0, self._wall0 - time.monotonic()))
        self._wall0 = time.monotonic()
        try:
            for msg in self._messages:
                if self._t0_ns is None:
                    self._t0_ns = msg.timestamp_ns
                    self._wall0 = time.monotonic()
                if self.rate > 0.0:
                    due = self._wall0 + (msg.timestamp_ns - self._t0_ns) * 1e-9 / self.rate
                    if self.generate_clock:
                        self._clock_until(msg.timestamp_ns, due)
                    if not self._sleep_until(due):
                        return
                if not self.context.ok():
                    return
                self._emit_clock(msg.timestamp_ns)
                self._pubs[msg.topic].publish(msg.data)
                self.counts[msg.topic] += 1
                self.published += 1
        except Exception as exc:  # an unreadable bag part, or the context went down
            if self.context.ok():
                self.get_logger().error(f"playback stopped: {exc}")
        finally:
            self.finished = True
            if self.context.ok():
                self.get_logger().info(f"done: {self.published} messages played")

    def _clock_until(self, ns: int, due_wall: float) -> None:
        """Generated /clock ticks between the last one and bag time ``ns``, each on time."""
        assert self._t0_ns is not None
        while self._next_clock_ns is not None and self._next_clock_ns < ns:
            at = self._wall0 + (self._next_clock_ns - self._t0_ns) * 1e-9 / self.rate
            if not self._sleep_until(min(at, due_wall)):
                return
            self._emit_clock(self._next_clock_ns)

    def _emit_clock(self, ns: int) -> None:
        if not self.generate_clock:
            return
        if self._next_clock_ns is None or ns >= self._next_clock_ns:
            self._clock_pub.publish(clock_msg(ns))
            self._next_clock_ns = ns + self._clock_period_ns

    def stop(self) -> None:
        """Stop the player thread (also done by destroy_node)."""
        self._stop.set()
        self._start.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=5.0)

    def destroy_node(self) -> None:
        """Stop playing, then destroy the node."""
        if hasattr(self, "_thread"):
            self.stop()
        super().destroy_node()


def main(args: Sequence[str] | None = None) -> int:
    """``ros2 run kick_ros playback --ros-args -p bag:=PATH [-p rate:=1.0]``."""
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    from .process import spin_once, start_ros

    try:
        ros = start_ros(args)
    except KickError as exc:
        print(f"playback: error: {exc}", file=sys.stderr)
        return 1
    node: PlaybackNode | None = None
    code = 0
    try:
        node = PlaybackNode()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while (rclpy.ok() and not ros.interrupted
               and not (node.finished and node.values["exit_when_done"])):
            spin_once(executor, 0.1)
        if node.finished:  # let reliable subscribers take the last messages
            end = time.monotonic() + 0.5
            while rclpy.ok() and not ros.interrupted and time.monotonic() < end:
                spin_once(executor, 0.05)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except KickError as exc:
        print(f"playback: error: {exc}", file=sys.stderr)
        code = 1
    finally:
        if node is not None:
            node.destroy_node()
        ros.close()
    return code


if __name__ == "__main__":
    raise SystemExit(main())
