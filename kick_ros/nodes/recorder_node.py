"""``recorder``: the contract's topics into an MCAP rosbag2 bag, in a process of its own.

``ros2 run kick_ros recorder --ros-args -p bag:=DIR [-p use_sim_time:=true]`` records
every topic of the wire contract (:data:`kick_ros.nodes.bag_recorder.CONTRACT_TOPICS`,
or the ``topics`` given) with the package's recorder and writer
(:class:`~kick_ros.nodes.bag_recorder.BagRecorder`), as the monitor does in ``kick run``:
on the leg the recorder runs beside the monitor, so that a crash of either leaves the
other running. Log times are sim time under ``use_sim_time`` (continued across a clock
that goes back), else reception times. The bag opens as it is at every instant (rosbags,
mcap); a clean stop (Ctrl-C, SIGTERM) also writes its summary.
"""
from __future__ import annotations

from typing import Any, Sequence

from rclpy.node import Node

from ..core.errors import KickError, ParameterError
from .bag_recorder import CONTRACT_TOPICS, BagRecorder
from .common import ParamSpec, declare_parameters, read_parameters, run_node

__all__ = ["PARAMS", "RecorderNode", "main"]

NODE_NAME = "recorder"

PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec("bag", "", "bag folder to create, must be new or empty (required)"),
    ParamSpec("topics", "", "comma-separated contract topics to record; empty = all of them"),
    ParamSpec("flush_period_s", 0.2, "wall-clock age at which the chunk in progress is "
              "written to the file (a SIGKILL loses at most 1.25 x this)", "s", (0.001, 60.0)),
    ParamSpec("match_timeout_s", 1.0, "longest wait at start for the subscriptions to match "
              "the publishers already up", "s", (0.0, 60.0)),
)


class RecorderNode(Node):
    """Records into the ``bag`` parameter's folder from construction to ``destroy_node``.

    Raises ParameterError (after destroying itself) on a bad parameter, an unknown topic or
    a bag folder that cannot be created.

    Args:
        **node_kwargs: passed to ``rclpy.node.Node``.
    """

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__(NODE_NAME, **node_kwargs)
        self.recorder: BagRecorder | None = None
        try:
            errors = declare_parameters(self, PARAMS)
            if errors:
                for err in errors[1:]:
                    self.get_logger().error(err)
                raise ParameterError(errors[0])
            v = read_parameters(self, PARAMS)
            if not v["bag"]:
                raise ParameterError("parameter bag: required (the bag folder to create)")
            known = {t.name: t for t in CONTRACT_TOPICS}
            wanted = [t.strip() for t in v["topics"].split(",") if t.strip()]
            unknown = [t for t in wanted if t not in known]
            if unknown:
                raise ParameterError(f"parameter topics: not contract topics: "
                                     f"{', '.join(unknown)} (known: {', '.join(known)})")
            topics = [known[t] for t in dict.fromkeys(wanted)] or list(CONTRACT_TOPICS)
            try:
                self.recorder = BagRecorder(self, v["bag"], topics=topics,
                                            match_timeout_s=v["match_timeout_s"],
                                            flush_period_s=v["flush_period_s"])
            except KickError as exc:
                raise ParameterError(f"parameter bag: {exc}") from None
        except ParameterError:
            self.destroy_node()
            raise
        self.values = v

    def destroy_node(self) -> None:
        """Finish the bag (summary, metadata.yaml), then destroy the node."""
        recorder, self.recorder = self.recorder, None
        if recorder is not None:
            recorder.close()
        super().destroy_node()


def main(args: Sequence[str] | None = None) -> int:
    """``ros2 run kick_ros recorder --ros-args -p bag:=DIR``."""
    return run_node(RecorderNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
