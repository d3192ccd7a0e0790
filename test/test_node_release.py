"""destroy_node() of the lifecycle nodes releases the rcl node at once, not at the next
garbage collection (kick_ros.nodes.common.ReleasingLifecycleNode).

rclpy 7 leaves the lifecycle state machine, which holds the node's handle, to the
collector; a collection that ran inside another node's constructor once finalised a dead
node's DDS participant there and hung test_bad_config.py. Checked on the graph: with the
collector off, the destroyed node's name must leave a probe's view. Waits are hang
guards, not timing claims.
"""
from __future__ import annotations

import gc
import os
import time

import pytest

from conftest import domain_id  # noqa: E402
DOMAIN_ID = domain_id("node_release")
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.node import Node  # noqa: E402

from kick_ros.nodes.monitor_node import MonitorNode  # noqa: E402
from kick_ros.nodes.sim_node import SimNode  # noqa: E402


def _names(probe: Node) -> set[str]:
    return set(probe.get_node_names())


@pytest.mark.parametrize("cls, name", [(SimNode, "sim_node"), (MonitorNode, "monitor")])
def test_destroy_node_releases_the_rcl_node_without_the_garbage_collector(cls, name):
    ctx = Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_ID)
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        probe = Node("probe", context=ctx)
        node = cls(context=ctx)
        deadline = time.monotonic() + 15.0
        while name not in _names(probe):
            assert time.monotonic() < deadline, f"{name} never appeared"
            time.sleep(0.01)
        node.destroy_node()
        deadline = time.monotonic() + 15.0
        while name in _names(probe):
            assert time.monotonic() < deadline, f"{name} still in the graph after destroy_node"
            time.sleep(0.01)
        del node
        probe.destroy_node()
    finally:
        if was_enabled:
            gc.enable()
        rclpy.try_shutdown(context=ctx)
