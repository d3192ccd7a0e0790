"""/monitor/budget carries the monitor's budget and state as numbers, and the recorder
records it and /robot_description with the contract's topics."""
from __future__ import annotations

import pytest

pytest.importorskip("rclpy")

from kick_ros.nodes.bag_recorder import CONTRACT_TOPICS  # noqa: E402
from kick_ros.nodes.budget_topic import BUDGET_TOPIC, FIELDS, budget_msg  # noqa: E402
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


def test_recorder_records_the_new_topics():
    names = {t.name: t.type_name for t in CONTRACT_TOPICS}
    assert names[BUDGET_TOPIC] == "std_msgs/msg/Float64MultiArray"
    assert names["/robot_description"] == "std_msgs/msg/String"
