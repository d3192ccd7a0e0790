"""/monitor/budget carries the monitor's budget and state as numbers and is recorded with
the contract's topics; the Foxglove layout plots recorded topics."""
from __future__ import annotations

import pytest

pytest.importorskip("rclpy")

from kick_ros.nodes.bag_recorder import CONTRACT_TOPICS  # noqa: E402
from kick_ros.contract import MONITOR_BUDGET  # noqa: E402
from kick_ros.nodes.budget_topic import FIELDS, budget_msg  # noqa: E402
from kick_ros.safety.limits import MonitorLimits  # noqa: E402
from kick_ros.safety.monitor_logic import MonitorLogic  # noqa: E402


def test_budget_message_follows_the_logic():
    logic = MonitorLogic(MonitorLimits(), steady_clock=lambda: 0.0)
    msg = budget_msg(logic)
    assert msg.layout.dim[0].label.split(",") == list(FIELDS)
    used, left, budget, state = msg.data
    assert budget == pytest.approx(0.132) and used == 0.0 and left == pytest.approx(0.132)
    assert state == 0.0  # DISARMED
    logic.estop()
    assert budget_msg(logic).data[3] == 2.0  # FAULT


def test_recorder_records_the_budget_topic():
    names = {t.name: t.type_name for t in CONTRACT_TOPICS}
    assert names[MONITOR_BUDGET.name] == "std_msgs/msg/Float64MultiArray"


def test_foxglove_layout_plots_only_recorded_topics():
    import json
    import re
    from pathlib import Path

    layout = json.loads((Path(__file__).resolve().parents[1] / "config" /
                         "foxglove_layout.json").read_text())
    recorded = {t.name for t in CONTRACT_TOPICS}
    panels = layout["configById"]
    paths = [p["value"] for cfg in panels.values() for p in cfg.get("paths", [])]
    assert paths, "the layout plots something"
    for value in paths:
        topic = re.match(r"(/[\w/]+)\.", value).group(1)
        assert topic in recorded, value
    # the three torques planned and applied, the budget used, f_N
    assert {f"/kick/torque_request.data[{i}]" for i in range(3)} <= set(paths)
    assert {f"/joint_states.effort[{i}]" for i in range(3)} <= set(paths)
    assert "/monitor/budget.data[0]" in paths and "/toe_force/wrench.wrench.force.y" in paths
    leg = panels["3D!leg"]
    assert "/sim_node/markers" in leg["topics"]
    assert leg["layers"]["urdf"]["topic"] == "/robot_description"


def test_budget_publisher_writes_at_most_every_period_and_at_each_state_change():
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import Float64MultiArray

    from kick_ros.nodes.budget_topic import BudgetPublisher

    sent: list[bytes] = []

    class Node:
        def create_publisher(self, *args):
            return type("Pub", (), {"publish": staticmethod(sent.append)})()

    now = [100.0]
    pub = BudgetPublisher(Node(), period_s=0.0095, clock=lambda: now[0])
    logic = MonitorLogic(MonitorLimits(), steady_clock=lambda: 0.0)
    published = []
    for k in range(30):                       # 1 kHz for 30 ms in one state: every 10th
        now[0] = 100.0 + k * 1e-3
        published.append(pub.publish(logic))
    assert [k for k, p in enumerate(published) if p] == [0, 10, 20]
    logic.estop()                             # a state change goes out at once
    assert pub.publish(logic)
    msg = deserialize_message(sent[-1], Float64MultiArray)
    assert msg.layout.dim[0].label.split(",") == list(FIELDS)
    assert list(msg.data) == list(budget_msg(logic).data) and msg.data[3] == 2.0
    assert not pub.publish(logic)
